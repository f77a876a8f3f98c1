"""What every aeropend node shares: the node runtime, bag storage and the tool nodes.

Three levels, as in every aeropend package:

* the top level is ROS-free (what the math and the offline tools may import):
  ``checks`` (input checks the math uses), ``oserrors`` (an OSError in one line),
  ``streams`` (one writer by sequence numbers, stamps in line), ``plausible`` (values a
  rig can have), ``loopstats`` (late periods, latency) and ``cdr`` (direct CDR
  decoding); ``bag/`` (rosbag2-compatible MCAP bags, one public API) is ROS-free too;
* ``runtime/`` holds the rclpy helpers every node uses (spin, params, inputs, status,
  matching, isolation, qos, messages, topic_selection);
* ``nodes/`` holds the recorder, replay and bridge nodes and the replay engine.
"""
