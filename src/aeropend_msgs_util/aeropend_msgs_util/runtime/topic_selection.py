"""Which topics a node that takes "every topic" takes: the recorder and the live bridge.

``topics`` (string array, read-only): the topics to take (relative names resolve against
the node's namespace). Unset or empty: every topic in the node's namespace plus its
``/clock`` (remaps apply), hidden topics, ``/rosout`` and ``/parameter_events`` excluded,
found again every time the node looks (``TopicSelection.new_topics``).
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.parameter import Parameter

CLOCK_TOPIC = '/clock'
EXCLUDED = frozenset({'/rosout', '/parameter_events'})


def import_message(type_name: str):
    """Import the generated Python message class of ``'pkg/msg/Type'``.

    Raises
    ------
    ValueError
        Not a ``pkg/msg/Type`` name.
    """
    parts = type_name.split('/')
    if len(parts) != 3:
        raise ValueError(f'not a message type name: {type_name!r}')
    module = importlib.import_module(f'{parts[0]}.{parts[1]}')
    return getattr(module, parts[2])


def is_hidden(name: str) -> bool:
    """Tell whether a topic name is hidden (a token starts with ``_``)."""
    return any(token.startswith('_') for token in name.split('/') if token)


def sanitize_overrides(kwargs: dict) -> None:
    """Drop an empty ``topics`` override from a node's keyword arguments, in place.

    Rclpy re-infers an override's type from its value, so ``topics=[]`` would arrive as
    an empty BYTE_ARRAY and clash with the STRING_ARRAY declaration. Dropped, it is unset,
    which means the same: every topic.
    """
    overrides = kwargs.get('parameter_overrides')
    if overrides:
        kwargs['parameter_overrides'] = [
            p for p in overrides if not (p.name == 'topics' and not p.value)
        ]


class TopicSelection:
    """The ``topics`` parameter of ``node``, declared, and what it selects."""

    def __init__(self, node, what: str) -> None:
        self.node = node
        descriptor = ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING_ARRAY,
            read_only=True,
            description=f"Topics to {what}; unset/empty: every topic in the node's "
            f'namespace and /clock.',
        )
        try:
            topics = node.declare_parameter(
                'topics', Parameter.Type.STRING_ARRAY, descriptor
            ).value
        except InvalidParameterTypeException:
            # e.g. `-p topics:=[]` from the command line: an empty list of unknown type
            override = getattr(node, '_parameter_overrides', {}).get('topics')
            if override is None or override.value:
                raise
            topics = node.declare_parameter(
                'topics', Parameter.Type.STRING_ARRAY, descriptor, ignore_override=True
            ).value
        self.requested: set[str] | None = (
            {node.resolve_topic_name(t) for t in topics} if topics else None
        )
        self.clock_topic = node.resolve_topic_name(CLOCK_TOPIC)
        self.taken: set[str] = set()  # topics the node took or gave up on

    def __str__(self) -> str:
        return str(sorted(self.requested)) if self.requested else 'all topics'

    def wanted(self, name: str) -> bool:
        """Tell whether the topic ``name`` is selected."""
        if self.requested is not None:
            return name in self.requested
        if name == self.clock_topic:
            return True
        if name in EXCLUDED or is_hidden(name):
            return False
        ns = self.node.get_namespace().rstrip('/')
        return name.startswith(ns + '/')

    def new_topics(self) -> Iterator[tuple[str, str]]:
        """Yield ``(name, type)`` of each wanted topic not taken yet that has a publisher.

        Waiting for a publisher lets a subscription adapt its QoS to the offers. The
        caller takes the topic or gives up on it: either way it is not offered again.
        """
        node = self.node
        for name, types in node.get_topic_names_and_types():
            if name in self.taken or not self.wanted(name) or node.count_publishers(name) < 1:
                continue
            if len(types) > 1:
                node.get_logger().warning(
                    f'topic {name} has several types {types}; taking {types[0]}'
                )
            self.taken.add(name)
            yield name, types[0]
