"""What the bridge's Foxglove clients may publish into the graph (*ClientPublish*).

Only the topics of an allow-list, each with its graph type, in CDR.

A web client must not reach ``torque_command``, ``applied_torque`` or the motors unless
the user names them: the bridge offers client publishing only with ``client_publish``
true, and then takes only the topics ``publish_topics`` names (default ``reference``).
Everything else is refused and the client is told why (a status message): a topic not
on the list, another encoding than ``cdr``, a schema that is not the topic's type in the
graph, bytes that are not a message of it. Refusals are counted per reason.

The app's Publish panel sends the message it is given, header stamp 0: a zero
``header.stamp`` is set to the bridge's clock (sim time when the bridge follows
``/clock``) before the message is published, so the graph's stamp checks take it as a
sample of now; a message stamped by the client goes out as it came.
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from ..runtime.topic_selection import import_message

#: what a client publishes with: RELIABLE (matches reliable and best-effort readers),
#: TRANSIENT_LOCAL only if a reader of the topic asks for it
DEPTH = 10


def _type_name(schema_name: str) -> str:
    """Normalize a client's schema name to ``pkg/msg/Type``.

    ``sensor_msgs/JointState`` (ROS 1 style, as some clients send) and
    ``sensor_msgs/msg/JointState`` both give ``sensor_msgs/msg/JointState``.
    """
    parts = schema_name.split('/')
    return f'{parts[0]}/msg/{parts[1]}' if len(parts) == 2 else schema_name


@dataclass
class _ClientTopic:
    topic: str
    publisher: Any
    msg_type: Any


class ClientPublishing:
    """The SDK listener's client-publishing half.

    Parameters
    ----------
    node : rclpy.node.Node
        The bridge: it makes the publishers and reads the graph's types.
    allowed : list of str
        The full topic names a client may publish on.
    say : callable
        ``say(text)`` sends a status message to the clients.
    """

    def __init__(self, node, allowed: list[str], say: Callable[[str], None]) -> None:
        self._node = node
        self.allowed = sorted(allowed)
        self._say = say
        self._channels: dict[tuple[int, int], _ClientTopic] = {}
        self._lock = threading.Lock()
        self.published: Counter[str] = Counter()
        self.refused: Counter[str] = Counter()

    def _refuse(self, why: str, text: str) -> None:
        self.refused[why] += 1
        self._say(text)

    def _graph_type(self, topic: str) -> tuple[str | None, bool]:
        """Return the topic's type in the graph and whether a reader asks for TRANSIENT_LOCAL.

        The type is None when nobody uses the topic, or when it has several.
        """
        types = {
            t for name, ts in self._node.get_topic_names_and_types() if name == topic for t in ts
        }
        latched = any(
            s.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
            for s in self._node.get_subscriptions_info_by_topic(topic)
        )
        return (types.pop() if len(types) == 1 else None), latched

    def on_client_advertise(self, client, channel) -> None:
        """Take a client's channel (make its publisher) or refuse it, saying why."""
        topic = self._node.resolve_topic_name(channel.topic)
        if topic not in self.allowed:
            self._refuse(
                'not allowed',
                f'publishing on {topic} refused: the bridge takes client messages only on '
                f'{", ".join(self.allowed) or "no topic"} (parameter publish_topics)',
            )
            return
        if channel.encoding != 'cdr':
            self._refuse(
                'encoding',
                f'publishing on {topic} refused: encoding {channel.encoding!r}, the bridge '
                f"takes 'cdr'",
            )
            return
        wanted = _type_name(channel.schema_name)
        graph_type, latched = self._graph_type(topic)
        if graph_type is not None and graph_type != wanted:
            self._refuse(
                'type',
                f'publishing on {topic} refused: {wanted} is not its type in the graph '
                f'({graph_type})',
            )
            return
        try:
            msg_type = import_message(wanted)
        except (ImportError, AttributeError, ValueError) as exc:
            self._refuse('type', f'publishing on {topic} refused: {wanted}: {exc}')
            return
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=DEPTH,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=(
                DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
            ),
        )
        publisher = self._node.create_publisher(msg_type, topic, qos)
        with self._lock:
            self._channels[(client.id, channel.id)] = _ClientTopic(topic, publisher, msg_type)
        self._node.get_logger().info(f'client {client.id} publishes on {topic} [{wanted}]')

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        """Drop a client's channel and its publisher."""
        with self._lock:
            gone = self._channels.pop((client.id, client_channel_id), None)
        if gone is not None:
            self._node.destroy_publisher(gone.publisher)

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        """Publish a client's message, stamped now if its stamp is zero, or refuse it."""
        with self._lock:
            target = self._channels.get((client.id, client_channel_id))
        if target is None:  # (its advertisement was refused, and said so)
            self.refused['not advertised'] += 1
            return
        try:
            msg = deserialize_message(bytes(data), target.msg_type)
        except Exception as exc:  # the client's bytes: never a traceback in the bridge
            self._refuse(
                'not a message',
                f'a message on {target.topic} refused: not a {target.msg_type.__name__} '
                f'in CDR ({exc})',
            )
            return
        stamp = getattr(getattr(msg, 'header', None), 'stamp', None)
        if stamp is not None and stamp.sec == 0 and stamp.nanosec == 0:
            msg.header.stamp = self._node.get_clock().now().to_msg()
        target.publisher.publish(msg)
        self.published[target.topic] += 1

    def close(self) -> None:
        """Destroy the publishers of every client channel."""
        with self._lock:
            channels, self._channels = list(self._channels.values()), {}
        for c in channels:
            self._node.destroy_publisher(c.publisher)
