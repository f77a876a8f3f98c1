r"""bridge: serve a running graph's topics live over the Foxglove WebSocket protocol.

Built on Foxglove's own Python SDK (``foxglove-sdk``)::

    ros2 run aeropend_msgs_util bridge --ros-args -r __ns:=/breganon_pi_step \
        -r /clock:=/breganon_pi_step/clock -p use_sim_time:=true

then, in Foxglove: *Open connection* → *Foxglove WebSocket* → ``ws://127.0.0.1:8765``.

As foxglove_bridge does, each topic is a channel (encoding ``cdr``, its full ``ros2msg``
schema) and every message goes out as the exact CDR bytes received. The topics are those
of ``topics`` (default: every topic of the node's namespace and its /clock, found again
every 0.2 s, as the recorder takes them). With ``use_sim_time`` the server also tells
clients the sim time (the *Time* capability), and a message's log time is the newest
/clock received before it (0 before the first one).

Streams are taken best-effort (latched ones reliably), so that clients never make the
graph's writers keep samples for them. What is lost is counted on ``diagnostics`` and
said: what the SDK drops for a slow client (:mod:`.foxglove_loss`), and gaps in a
writer's sequence numbers before the bridge (per topic, while it has one writer).

The server also offers the graph's *parameters* (:mod:`.foxglove_params`), *services*
(:mod:`.foxglove_services`), *connection graph* (:mod:`.foxglove_graph`) and, only with
``client_publish`` true, *client publishing* on the ``publish_topics`` and no other
(:mod:`.foxglove_publish`). What it refuses a client is said to the clients in a status
message and counted on ``diagnostics``. The subprotocol and the SDK's limits:
docs/notes/foxglove-bridge.md.

Parameters: ``host`` (default 127.0.0.1: this host only), ``port`` (8765; 0 takes any
free port and logs it), ``backlog``, ``topics``, ``client_publish`` (false),
``publish_topics`` (['reference']).
"""

from __future__ import annotations

import threading
import time

from foxglove.websocket import Capability, StatusLevel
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
from .foxglove_graph import connection_graph, graph_nodes, graph_picture
from .foxglove_loss import unwatch, watch_outboxes
from .foxglove_params import GraphParameters
from .foxglove_publish import ClientPublishing
from .foxglove_services import GraphServices

#: what the SDK's server negotiates (the foxglove.websocket.v1 protocol, renamed)
SUBPROTOCOL = 'foxglove.sdk.v1'
DISCOVERY_PERIOD_S = 0.2
DEPTH = 100
#: sim-time nanoseconds between the time broadcasts to clients (not on every 1 ms tick)
TIME_PERIOD_NS = 20_000_000
#: discovery periods between readings of the graph (its services offered, the connection
#: graph sent while a client watches it)
GRAPH_EVERY = 5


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
    """The SDK's server listener: which client is subscribed to which channel.

    Called from the server's threads and read from the node's: under a lock. Parameters
    and client messages go to ``parameters`` and ``publishing`` (set once the node has
    them).
    """

    def __init__(self) -> None:
        self._pairs: set[tuple[int, int]] = set()
        self._lock = threading.Lock()
        self.parameters: GraphParameters | None = None
        self.publishing: ClientPublishing | None = None
        self.graph_watched = False

    def on_get_parameters(self, client, param_names, request_id=None):
        return self.parameters.get(list(param_names)) if self.parameters else []

    def on_set_parameters(self, client, parameters, request_id=None):
        return self.parameters.set(list(parameters)) if self.parameters else []

    def on_client_advertise(self, client, channel) -> None:
        if self.publishing is not None:
            self.publishing.on_client_advertise(client, channel)

    def on_client_unadvertise(self, client, client_channel_id) -> None:
        if self.publishing is not None:
            self.publishing.on_client_unadvertise(client, client_channel_id)

    def on_message_data(self, client, client_channel_id, data) -> None:
        if self.publishing is not None:
            self.publishing.on_message_data(client, client_channel_id, data)

    def on_connection_graph_subscribe(self) -> None:
        self.graph_watched = True

    def on_connection_graph_unsubscribe(self) -> None:
        self.graph_watched = False

    def on_subscribe(self, client, channel) -> None:
        with self._lock:
            self._pairs.add((client.id, channel.id))

    def on_unsubscribe(self, client, channel) -> None:
        with self._lock:
            self._pairs.discard((client.id, channel.id))

    def pairs(self) -> set[tuple[int, int]]:
        with self._lock:
            return set(self._pairs)


def _topic_names(names) -> str | None:
    bad = [n for n in names if not n or n != n.strip() or ' ' in n or n.endswith('/')]
    return f"'publish_topics' must hold topic names, got {bad}" if bad else None


class BridgeNode(ValidatedParameters, Node):
    """The bridge node: a Foxglove WebSocket server for the graph of its namespace.

    Raises
    ------
    ParameterError
        A bad parameter, or an address the server cannot serve on (in use, not an
        address).
    """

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
                Spec(
                    'client_publish',
                    False,
                    'let clients publish, on the publish_topics only',
                    read_only=True,
                ),
                Spec(
                    'publish_topics',
                    ['reference'],
                    'the only topics clients may publish on, with client_publish '
                    '(relative names are in the namespace)',
                    read_only=True,
                    check=_topic_names,
                ),
            ]
        )
        self.topics = TopicSelection(self, 'serve')
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self.set_sim_time = follow_sim_time(self)
        self.foxglove = foxglove.Context()
        self.listener = _Subscriptions()
        self.said = 0
        self._log = Throttle(self.get_logger())
        capabilities = [Capability.Parameters, Capability.ConnectionGraph, Capability.Services]
        if self.sim_time:
            capabilities.append(Capability.Time)
        if p['client_publish']:
            capabilities.append(Capability.ClientPublish)
        self.server = None
        self.backlog = p['backlog']
        self.outboxes = watch_outboxes()
        self.listener.parameters = GraphParameters(self, lambda: graph_nodes(self), self._say)
        if p['client_publish']:
            self.listener.publishing = ClientPublishing(
                self, [self.resolve_topic_name(t) for t in p['publish_topics']], self._say
            )
        try:
            self.server = foxglove.start_server(
                name=f'aeropend {self.get_namespace()}',
                host=p['host'],
                port=p['port'],
                capabilities=capabilities,
                server_listener=self.listener,
                supported_encodings=['cdr'],
                context=self.foxglove,
                message_backlog_size=p['backlog'],
            )
        except Exception as exc:  # the SDK says why (address in use, not an address)
            unwatch(self.outboxes)
            super().destroy_node()
            raise ParameterError(f'cannot serve on {p["host"]}:{p["port"]}: {exc}') from None
        try:
            self._start(p)
        except BaseException:
            self.destroy_node()  # (the server too)
            raise

    def _start(self, p) -> None:
        self.url = f'ws://{p["host"]}:{self.server.port}'
        self.graph_services = GraphServices(self, lambda: self.server)
        self.channels: dict[str, foxglove.Channel] = {}
        self._subs: dict = {}
        self.forwarded: dict[str, int] = {}
        self.lost: dict[str, int] = {}
        self.bad_clock = 0
        self._graph_ticks = 0
        self._graph_sent = None
        self._sequences: dict[str, int] = {}
        self._sim_now: int | None = None
        self._time_sent = -TIME_PERIOD_NS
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
                **self._client_counts(),
            },
        )
        self.get_logger().info(
            f'serving {self.topics} on {self.url} (Foxglove WebSocket '
            f'protocol, {SUBPROTOCOL}); in Foxglove: Open connection > '
            f'Foxglove WebSocket > {self.url}'
        )

    def _say(self, text: str) -> None:
        """Say a refusal to every client (a status message) and in the log."""
        self.said += 1
        self._log.warn(f'said:{text[:40]}', text)
        if self.server is not None:
            self.server.publish_status(text, StatusLevel.Warning)

    def _client_counts(self) -> dict:
        publishing = self.listener.publishing
        out = {'told clients (refusals, losses)': self.said}
        out.update(
            {
                f'client {a}: outbox overflows (dropped)': n
                for a, n in self.outboxes.counts().items()
            }
        )
        if publishing is not None:
            out.update({f'{t} published by clients': n for t, n in publishing.published.items()})
            out.update(
                {f'client messages refused ({w})': n for w, n in publishing.refused.items()}
            )
        return out

    @property
    def client_subscriptions(self) -> int:
        """Client subscriptions to channels, over all clients."""
        return len(self.listener.pairs())

    def watched(self, topic: str) -> bool:
        """Tell whether a client is subscribed to ``topic``'s channel."""
        channel = self.channels.get(self.resolve_topic_name(topic))
        return channel is not None and any(c == channel.id() for _, c in self.listener.pairs())

    def not_served(self, topics) -> str | None:
        """Return the first of ``topics`` the bridge does not serve yet, or None.

        Not served: no channel yet, or its subscription has not matched a writer.
        """
        for topic in topics:
            sub = self._subs.get(self.resolve_topic_name(topic))
            if sub is None or sub.get_publisher_count() < 1:
                return topic
        return None

    def _discover(self) -> None:
        for address in self.outboxes.new():
            self._say(
                f'messages dropped for client {address}: it reads more slowly than the graph '
                f'publishes (the server keeps {self.backlog} per client, then drops the oldest; '
                f'{self.outboxes.counts()[address]} overflow(s) so far)'
            )
        self.listener.parameters.refresh()
        self._graph_ticks += 1
        if self._graph_ticks % GRAPH_EVERY == 1:
            picture = graph_picture(self)
            types = {n: t[0] for n, t in self.get_service_names_and_types() if len(t) == 1}
            self.graph_services.refresh(picture[2], types)
            if self.listener.graph_watched and picture != self._graph_sent:
                self._graph_sent = picture
                self.server.publish_connection_graph(connection_graph(picture))
        if not self.listener.graph_watched:
            self._graph_sent = None  # (a client that subscribes again gets it all)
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
        """Stop the server and the client publishers, then destroy the node."""
        server = getattr(self, 'server', None)
        if server is not None:
            self.server = None
            server.stop()
        if getattr(self, 'outboxes', None) is not None:
            unwatch(self.outboxes)
        listener = getattr(self, 'listener', None)
        if listener is not None and listener.publishing is not None:
            listener.publishing.close()
        super().destroy_node()


def main(args=None):
    """Run the bridge node (the ``bridge`` executable)."""
    return node_main(BridgeNode, args)


if __name__ == '__main__':
    main()
