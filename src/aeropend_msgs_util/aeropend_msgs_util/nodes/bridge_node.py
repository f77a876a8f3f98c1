"""bridge: serves a running graph's topics live over the Foxglove WebSocket protocol, on
Foxglove's own Python SDK (``foxglove-sdk``).

    ros2 run aeropend_msgs_util bridge --ros-args -r __ns:=/breganon_pi_step \\
        -r /clock:=/breganon_pi_step/clock -p use_sim_time:=true

then, in Foxglove: *Open connection* → *Foxglove WebSocket* → ``ws://127.0.0.1:8765``.

The SDK's server negotiates the subprotocol ``foxglove.sdk.v1``: the protocol of
``foxglove.websocket.v1`` under the name foxglove_bridge 3.x and the Foxglove app use
(Foxglove's word: "identical to foxglove.websocket.v1"). A client that offers only the old
name is refused by the SDK (HTTP 400); current Foxglove and Lichtblick clients offer both.

As foxglove_bridge does, each topic is a channel with message encoding ``cdr`` and its
``ros2msg`` schema (the full message definition, as in our bags), and every message goes
out as the exact CDR bytes received: Foxglove decodes them as it would from a ROS robot.
The topics are those of ``topics`` (default: every topic of the node's namespace and its
/clock, found again every 0.2 s, as the recorder takes them). With ``use_sim_time`` the
server also tells clients the sim time (the *Time* capability), and a message's log time
is the newest /clock received before it (0 before the first one).

Clients come and go without touching the loop. The bridge takes every stream best-effort
(latched ones reliably, so a late joiner still gets them): a reliable reader would have
the graph's writers keep and resend samples for it. Between the bridge and each client the
SDK keeps ``backlog`` messages at most and drops the oldest when a client reads too
slowly (the SDK does not say how many: those drops are not counted); messages that never
reached the bridge (a gap in a writer's sequence numbers) are
counted per topic on ``diagnostics`` and said in the log.

Parameters: ``host`` (default 127.0.0.1: this host only), ``port`` (8765; 0 takes any
free port and logs it), ``backlog``, ``topics``.
"""

from __future__ import annotations

import threading
import time

from foxglove.websocket import Capability
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

import foxglove

from ..bag import message_definition
from ..cdr import CdrError, decode_clock
from ..runtime.inputs import follow_sim_time, with_message_info
from ..runtime.params import ParameterError, Spec, ValidatedParameters
from ..runtime.spin import node_main
from ..runtime.status import Diagnostics, Throttle
from ..runtime.topic_selection import TopicSelection, import_message, sanitize_overrides

#: what the SDK's server negotiates (the foxglove.websocket.v1 protocol, renamed)
SUBPROTOCOL = 'foxglove.sdk.v1'
DISCOVERY_PERIOD_S = 0.2
DEPTH = 100
#: sim-time nanoseconds between the time broadcasts to clients (not on every 1 ms tick)
TIME_PERIOD_NS = 20_000_000


def _qos(offers) -> QoSProfile:
    latched = bool(offers) and all(
        o.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if latched else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class _Subscriptions:
    """The SDK's server listener: which client is subscribed to which channel (called from
    the server's threads, read from the node's: under a lock).
    """

    def __init__(self) -> None:
        self._pairs: set[tuple[int, int]] = set()
        self._lock = threading.Lock()

    def on_subscribe(self, client, channel) -> None:
        with self._lock:
            self._pairs.add((client.id, channel.id))

    def on_unsubscribe(self, client, channel) -> None:
        with self._lock:
            self._pairs.discard((client.id, channel.id))

    def pairs(self) -> set[tuple[int, int]]:
        with self._lock:
            return set(self._pairs)


class BridgeNode(ValidatedParameters, Node):
    def __init__(self, **kwargs):
        sanitize_overrides(kwargs)
        super().__init__('bridge', **kwargs)
        p = self.declare_validated(
            [
                Spec(
                    'host',
                    '127.0.0.1',
                    'address to serve on (127.0.0.1: this host only)',
                    read_only=True,
                    check=lambda v: None if v.strip() else "'host' must not be empty",
                ),
                Spec(
                    'port',
                    8765,
                    'TCP port to serve on; 0: any free port (logged)',
                    min=0,
                    max=65535,
                    read_only=True,
                ),
                Spec(
                    'backlog',
                    1024,
                    'messages kept per client before the oldest is dropped',
                    min=1,
                    max=1_000_000,
                    read_only=True,
                ),
            ]
        )
        self.topics = TopicSelection(self, 'serve')
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self.set_sim_time = follow_sim_time(self)
        self.foxglove = foxglove.Context()
        self.listener = _Subscriptions()
        try:
            self.server = foxglove.start_server(
                name=f'aeropend {self.get_namespace()}',
                host=p['host'],
                port=p['port'],
                capabilities=[Capability.Time] if self.sim_time else [],
                server_listener=self.listener,
                supported_encodings=['cdr'],
                context=self.foxglove,
                message_backlog_size=p['backlog'],
            )
        except Exception as exc:  # the SDK says why (address in use, not an address)
            super().destroy_node()
            raise ParameterError(f'cannot serve on {p["host"]}:{p["port"]}: {exc}') from None
        try:
            self._start(p)
        except BaseException:
            self.destroy_node()  # (the server too)
            raise

    def _start(self, p) -> None:
        self.url = f'ws://{p["host"]}:{self.server.port}'
        self.channels: dict[str, foxglove.Channel] = {}
        self._subs: dict = {}
        self.forwarded: dict[str, int] = {}
        self.lost: dict[str, int] = {}
        self.bad_clock = 0
        self._sequences: dict[str, int] = {}
        self._sim_now: int | None = None
        self._time_sent = -TIME_PERIOD_NS
        self._log = Throttle(self.get_logger())
        self._discover()
        self._timer = self.create_timer(
            DISCOVERY_PERIOD_S, self._discover, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.diagnostics = Diagnostics(
            self,
            lambda: {
                'url': self.url,
                'channels': len(self.channels),
                'subscriptions': self.client_subscriptions,
                **{f'{t} forwarded': n for t, n in sorted(self.forwarded.items())},
                **{f'{t} lost before the bridge': n for t, n in sorted(self.lost.items()) if n},
                **({'clock samples not read': self.bad_clock} if self.bad_clock else {}),
            },
        )
        self.get_logger().info(
            f'serving {self.topics} on {self.url} (Foxglove WebSocket '
            f'protocol, {SUBPROTOCOL}); in Foxglove: Open connection > '
            f'Foxglove WebSocket > {self.url}'
        )

    @property
    def client_subscriptions(self) -> int:
        """Client subscriptions to channels, over all clients."""
        return len(self.listener.pairs())

    def watched(self, topic: str) -> bool:
        """Whether a client is subscribed to ``topic``'s channel."""
        channel = self.channels.get(self.resolve_topic_name(topic))
        return channel is not None and any(c == channel.id() for _, c in self.listener.pairs())

    def not_served(self, topics) -> str | None:
        """The first of ``topics`` the bridge does not serve yet (no channel, or its
        subscription has not matched a writer), or None.
        """
        for topic in topics:
            sub = self._subs.get(self.resolve_topic_name(topic))
            if sub is None or sub.get_publisher_count() < 1:
                return topic
        return None

    def _discover(self) -> None:
        for name, type_name in self.topics.new_topics():
            try:
                msg_type = import_message(type_name)
                schema = foxglove.Schema(
                    name=type_name, encoding='ros2msg', data=message_definition(type_name).encode()
                )
            except Exception as exc:  # a type not installed here, a .msg file missing
                self.get_logger().error(f'cannot serve {name} ({type_name}): {exc}')
                continue
            self.channels[name] = foxglove.Channel(
                name, schema=schema, message_encoding='cdr', context=self.foxglove
            )
            self.forwarded[name] = self.lost[name] = 0
            is_clock = name == self.topics.clock_topic
            self._subs[name] = self.create_subscription(
                msg_type,
                name,
                with_message_info(
                    lambda data, info, n=name, c=is_clock: self._forward(n, data, info, c)
                ),
                _qos(self.get_publishers_info_by_topic(name)),
                raw=True,
            )
            self.get_logger().info(f'serving {name} [{type_name}]')
        if (
            self.sim_time
            and self._sim_now is None
            and self.topics.clock_topic not in self._subs
            and not self.topics.wanted(self.topics.clock_topic)
        ):
            # log times need the clock even when it is not served
            from rosgraph_msgs.msg import Clock as ClockMsg

            self._subs[self.topics.clock_topic] = self.create_subscription(
                ClockMsg,
                self.topics.clock_topic,
                with_message_info(lambda data, info: self._tick(data)),
                _qos([]),
                raw=True,
            )

    def _tick(self, data: bytes) -> None:
        try:
            ns = decode_clock(data)
        except CdrError as exc:  # forwarded as it is; the time is not taken from it
            self.bad_clock += 1
            self._log.warn(
                'clock', f'{self.topics.clock_topic}: not a Clock ({exc}); {self.bad_clock} so far'
            )
            return
        self._sim_now = ns
        self.set_sim_time(ns)
        if not 0 <= ns - self._time_sent < TIME_PERIOD_NS:
            self._time_sent = ns
            self.server.broadcast_time(ns)

    def _forward(self, topic: str, data: bytes, info: dict, is_clock: bool) -> None:
        seq = info.get('publication_sequence_number')
        last = self._sequences.get(topic)
        if seq is not None:
            self._sequences[topic] = seq
            if (
                last is not None
                and seq > last + 1
                and self._subs[topic].get_publisher_count() == 1
            ):
                self.lost[topic] += seq - last - 1
                self._log.warn(
                    f'lost:{topic}',
                    f'{topic}: {seq - last - 1} message(s) lost '
                    f'before reaching the bridge; {self.lost[topic]} so far',
                )
        if is_clock and self.sim_time:
            self._tick(data)
        # (with sim time, what comes before the first /clock goes out at time 0)
        log_time = (self._sim_now or 0) if self.sim_time else time.time_ns()
        self.channels[topic].log(data, log_time=log_time)
        self.forwarded[topic] += 1

    def destroy_node(self) -> None:
        server = getattr(self, 'server', None)
        if server is not None:
            self.server = None
            server.stop()
        super().destroy_node()


def main(args=None):
    return node_main(BridgeNode, args)


if __name__ == '__main__':
    main()
