"""A Foxglove client drives the reference of a by-hand graph (plant, motor, hinf, bridge as
separate processes, realtime, no reference node), as the layout's Publish panel does:
with ``client_publish`` on, the rod goes to the published angle; off (the default), the
advertisement is refused with a message and the rod stays down.

Marked ``realtime`` (the graph runs in real time): only coarse checks, that hold on a
loaded machine (the rod within 0.1 rad of r, given a minute of wall time).
"""

from __future__ import annotations

import re
import time

import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from aeropend_bringup.byhand import ByHandGraph
from aeropend_bringup.scenario import executable
from aeropend_msgs_util.cdr import decode_joint_state

from foxglove_client import Client

pytestmark = pytest.mark.realtime

RATE_HZ = 250.0
R = 0.5  # rad: the reference the client publishes
CHANNEL = 3


def _reference(position: float) -> bytes:
    msg = JointState()  # (header stamp 0: as the app's Publish panel sends it)
    msg.name = ['pivot']
    msg.position = [position]
    return serialize_message(msg)


def _bridge_url(graph: ByHandGraph, timeout: float = 60.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = re.search(r'on (ws://\S+) \(Foxglove', graph.logs().get('bridge', ''))
        if m:
            return m.group(1)
        time.sleep(0.1)
    raise AssertionError(f'the bridge never said where it serves: {graph.logs().get("bridge")}')


def _angles(client) -> list[float]:
    return [
        decode_joint_state(d).position[0] for _, d in client.session.messages.get('/encoder', [])
    ]


@pytest.mark.parametrize('allowed', [True, False], ids=['client_publish', 'default'])
def test_a_client_publishing_the_reference_moves_the_rod_only_when_allowed(
    tmp_path, ros_domain, allowed
):
    bridge = {'port': 0}
    if allowed:
        bridge['client_publish'] = True
    graph = ByHandGraph(
        tmp_path / 'logs',
        {
            'plant': {'rate_hz': RATE_HZ},
            'hinf': {'rate_hz': RATE_HZ, 'design': 'published'},
            'bridge': bridge,
        },
        {'ROS_DOMAIN_ID': str(ros_domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'},
        programs={'bridge': [str(executable('aeropend_msgs_util', 'bridge'))]},
    )
    client = None
    try:
        graph.start('plant', 'motor', 'hinf', 'bridge')
        client = Client(_bridge_url(graph), topics=['/encoder'])
        assert client.wait(lambda s: len(s.messages.get('/encoder', [])) > 50, 120)
        caps = client.session.server_info['capabilities']
        assert ('clientPublish' in caps) == allowed
        client.send(
            {
                'op': 'advertise',
                'channels': [
                    {
                        'id': CHANNEL,
                        'topic': '/reference',
                        'encoding': 'cdr',
                        'schemaName': 'sensor_msgs/msg/JointState',
                    }
                ],
            }
        )
        deadline = time.monotonic() + (60.0 if allowed else 8.0)
        reached = False
        while time.monotonic() < deadline and not reached:
            client.publish(CHANNEL, _reference(R))
            time.sleep(0.1)
            reached = any(abs(a - R) < 0.1 for a in _angles(client)[-10:])
        angles = _angles(client)
        if allowed:
            assert reached, f'the rod did not reach r = {R} (last θ {angles[-1:]})'
            # (the SDK's subscription race, 'Unknown channel ID', is the client's to retry)
            refusals = [st for st in client.session.statuses if 'refused' in st['message']]
            assert not refusals, refusals
        else:
            assert not reached and max(abs(a) for a in angles) < 0.05, max(angles)
            assert client.wait(lambda s: bool(s.statuses), 10)
            text = ' | '.join(st['message'] for st in client.session.statuses)
            assert 'clientPublish' in text or 'client publish' in text.lower(), text
    finally:
        if client is not None:
            client.close()
        graph.interrupt(timeout=10.0)
        graph.close()
    for name, text in graph.logs().items():
        assert 'Traceback' not in text, f'{name}:\n{text[-2000:]}'
