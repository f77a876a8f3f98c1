"""The ROS graph as the bridge shows it to Foxglove clients.

Which nodes it offers parameters of, and the *ConnectionGraph* capability's picture (who
publishes, subscribes to and serves what), read from the DDS graph as ``ros2
node/topic/service list`` read it.

The bridge's own namespace is its graph (a scenario's namespace; ``/`` for a bridge run
at the root: every node). Hidden nodes and topics (a ``_`` name part) are left out, as
``ros2 node list`` leaves them out.
"""

from __future__ import annotations

import foxglove

from ..runtime.topic_selection import is_hidden


def _inside(name: str, namespace: str) -> bool:
    ns = namespace.rstrip('/')
    return not ns or name == ns or name.startswith(ns + '/')


def graph_nodes(node) -> list[str]:
    """Full names of the graph's nodes in ``node``'s namespace, sorted."""
    out = set()
    for name, ns in node.get_node_names_and_namespaces():
        fqn = f'{ns.rstrip("/")}/{name}'
        if not is_hidden(fqn) and _inside(fqn, node.get_namespace()):
            out.add(fqn)
    return sorted(out)


def graph_picture(node) -> tuple[dict, dict, dict]:
    """Read who publishes, subscribes to and serves what in ``node``'s namespace.

    Returns
    -------
    published, subscribed, services : dict
        Topic (or service) name -> sorted full node names, for the graph in ``node``'s
        namespace (its /clock too), hidden names left out.
    """
    ns = node.get_namespace()
    published: dict[str, list[str]] = {}
    subscribed: dict[str, list[str]] = {}
    for topic, _ in node.get_topic_names_and_types():
        if is_hidden(topic) or not (_inside(topic, ns) or topic == '/clock'):
            continue
        for into, infos in (
            (published, node.get_publishers_info_by_topic(topic)),
            (subscribed, node.get_subscriptions_info_by_topic(topic)),
        ):
            ids = sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos})
            ids = [i for i in ids if not is_hidden(i)]
            if ids:
                into[topic] = ids
    services: dict[str, list[str]] = {}
    for fqn in graph_nodes(node):
        parent, _, name = fqn.rpartition('/')
        for service, _ in node.get_service_names_and_types_by_node(name, parent or '/'):
            if not is_hidden(service):
                services.setdefault(service, []).append(fqn)
    return published, subscribed, {s: sorted(ids) for s, ids in services.items()}


def connection_graph(picture: tuple[dict, dict, dict]) -> foxglove.ConnectionGraph:
    """Build the SDK's connection graph of a :func:`graph_picture`."""
    published, subscribed, services = picture
    graph = foxglove.ConnectionGraph()
    for topic, ids in published.items():
        graph.set_published_topic(topic, ids)
    for topic, ids in subscribed.items():
        graph.set_subscribed_topic(topic, ids)
    for service, ids in services.items():
        graph.set_advertised_service(service, ids)
    return graph
