"""QoS profiles of the aeropend graph, chosen on purpose.

- Control topics (encoder, reference, torque_command, applied_torque, motor_voltages,
  switching_index) are RELIABLE: lockstep runs wait for each sample, so a lost one would
  stall the loop for a watchdog period. KEEP_LAST 100 rather than KEEP_ALL bounds memory
  while giving a recorder 100 ms of slack at 1 kHz. VOLATILE: a late joiner wants the
  current sample, not history.
- /clock is published RELIABLE (compatible with rclpy's BEST_EFFORT TimeSource
  subscription, and our own nodes subscribe to it reliably when they act on every tick).
- LATCHED (TRANSIENT_LOCAL, depth 1) is for state that a late joiner must see at once:
  the active controller.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

CONTROL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
