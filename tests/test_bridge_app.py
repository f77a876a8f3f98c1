"""The bridge as the Foxglove app uses it, with a client speaking the Foxglove WebSocket
protocol: parameters listed and set (the controller swapped from the app, bumplessly, as
the bag shows), the connection graph, and client publishing (off by default; on, only on
the allow-list)."""

import dataclasses
import re
import threading

import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from aeropend_bringup.bagtools.analysis import bag_metrics, load_series, switch_stamps
from aeropend_bringup.scenario import Live, load_scenario, run
from aeropend_msgs_util.bag import BagReader
from aeropend_msgs_util.cdr import decode_joint_state

from foxglove_client import Client


def _stamp_s(data) -> float:
    f = decode_joint_state(data)
    return f.sec + f.nanosec * 1e-9


class _LiveRun:
    """A scenario run in process with the bridge, in a thread; ``client`` connects to
    the URL the runner logs."""

    def __init__(self, sc, out, topics, **live):
        self.client = None
        self.bag = None
        self.error = None
        self._url = threading.Event()

        def log(text, *_):
            m = re.search(r'live: (ws://\S+)', str(text))
            if m and self.client is None:
                self.client = Client(m.group(1), topics=topics)
                self._url.set()

        def main():
            try:
                self.bag = run(
                    sc,
                    out,
                    in_process=True,
                    log=log,
                    live=Live(port=0, wait_for_client=True, **live),
                )
            except BaseException as exc:  # said by finish()
                self.error = exc

        self._thread = threading.Thread(target=main, daemon=True)
        self._thread.start()
        assert self._url.wait(120), 'the runner never said where it serves'

    def finish(self, timeout=300):
        self._thread.join(timeout)
        assert not self._thread.is_alive(), 'the run did not end'
        if self.error is not None:
            raise self.error
        return self.client.close()


def _swap_scenario(duration):
    sc = load_scenario('breganon-swap')
    nodes = {k: dict(v) for k, v in sc.nodes.items()}
    nodes['selector'] = {'active_controller': 'hinf'}  # no schedule: the app swaps
    return dataclasses.replace(
        sc, duration=duration, nodes=nodes, metrics={'kind': 'swap', 'switch_times': []}
    )


def _answer(client, request_id, timeout=30):
    found = []

    def got(s):
        found[:] = [d for d in s.parameter_values if d.get('id') == request_id]
        return bool(found)

    assert client.wait(got, timeout), f'no parameterValues for {request_id}'
    return {p['name']: p.get('value') for p in found[0]['parameters']}


def test_the_app_lists_parameters_and_swaps_the_controller_bumplessly(tmp_path, ros_domain):
    sc = _swap_scenario(duration=7.0)
    ns = sc.namespace
    live = _LiveRun(sc, tmp_path / 'run', [f'{ns}/encoder'])
    client = live.client
    assert client.wait(lambda s: f'{ns}/encoder' in s.subscribed, 120)
    caps = client.session.server_info['capabilities']
    assert {'parameters', 'parametersSubscribe', 'connectionGraph', 'time'} <= set(caps)
    assert 'clientPublish' not in caps  # off by default

    # every node's parameters, named as foxglove_bridge names them
    client.send({'op': 'getParameters', 'parameterNames': [], 'id': 'all'})
    every = _answer(client, 'all')
    selector = f'{ns}/selector.active_controller'
    assert every[selector] == 'hinf'
    nodes = {name.split('.')[0] for name in every}
    assert {f'{ns}/{n}' for n in ('plant', 'motor', 'hinf', 'switched', 'selector')} <= nodes
    assert isinstance(every[f'{ns}/plant.rate_hz'], float)

    client.send({'op': 'subscribeConnectionGraph'})
    assert client.wait(
        lambda s: any(
            t['name'] == f'{ns}/torque_command' and f'{ns}/selector' in t['publisherIds']
            for u in s.graph_updates
            for t in u.get('publishedTopics', [])
        ),
        30,
    ), client.session.graph_updates[-1:]
    services = {
        svc['name']
        for u in client.session.graph_updates
        for svc in u.get('advertisedServices', [])
    }
    assert f'{ns}/selector/set_parameters' in services

    # once the rod is up and settled (r steps to π/4 at 1 s), swap from the app
    assert client.wait(
        lambda s: any(_stamp_s(d) > 4.0 for _, d in s.messages.get(f'{ns}/encoder', [])[-5:]),
        120,
    )
    # a refusal carries the selector's own reason, and nothing changes
    client.send(
        {'op': 'setParameters', 'parameters': [{'name': selector, 'value': 'pid'}], 'id': 'bad'}
    )
    assert _answer(client, 'bad')[selector] == 'hinf'
    assert client.wait(
        lambda s: any('unknown controller' in st['message'] for st in s.statuses), 10
    ), client.session.statuses
    # a read-only parameter: the node's reason too
    client.send(
        {
            'op': 'setParameters',
            'parameters': [{'name': f'{ns}/plant.rate_hz', 'value': 10.0}],
            'id': 'ro',
        }
    )
    assert _answer(client, 'ro')[f'{ns}/plant.rate_hz'] == every[f'{ns}/plant.rate_hz']
    assert client.wait(lambda s: any('read-only' in st['message'] for st in s.statuses), 10)
    client.send(
        {
            'op': 'setParameters',
            'parameters': [{'name': selector, 'value': 'switched'}],
            'id': 'ok',
        }
    )
    assert _answer(client, 'ok')[selector] == 'switched'
    live.finish()

    series = load_series(live.bag)
    assert list(series['active_controller'].v) == ['hinf', 'switched']
    (t_switch,) = switch_stamps(series)
    assert 4.0 < t_switch < 6.5
    m = bag_metrics(live.bag, {'kind': 'swap', 'switch_times': [t_switch]})
    # bumpless: the torque jump under 2 % of the run's peak (test_swap's bound), on a
    # settled loop (no warning that the jump says nothing)
    (switch,) = m['switches']
    assert switch['jump_percent_of_peak'] < 2.0, switch
    assert not [w for w in m['warnings'] if 'switch' in w], m['warnings']


def _joint_state_cdr(position: float) -> bytes:
    msg = JointState()
    msg.name = ['pivot']
    msg.position = [position]
    return serialize_message(msg)


@pytest.mark.parametrize('allowed', [False, True], ids=['default', 'client_publish'])
def test_client_publishing_is_off_by_default_and_never_reaches_torque(
    tmp_path, ros_domain, allowed
):
    """Default: the server offers no client publishing, and an advertisement is refused
    with a message. With ``client_publish``: ``reference`` is taken, ``torque_command``
    is still refused with the reason."""
    sc = dataclasses.replace(load_scenario('breganon-pi-step'), duration=3.0)
    ns = sc.namespace
    live = _LiveRun(sc, tmp_path / 'run', [f'{ns}/encoder'], client_publish=allowed)
    client = live.client
    assert client.wait(lambda s: f'{ns}/encoder' in s.subscribed, 120)
    assert ('clientPublish' in client.session.server_info['capabilities']) == allowed
    client.send(
        {
            'op': 'advertise',
            'channels': [
                {
                    'id': 7,
                    'topic': f'{ns}/torque_command',
                    'encoding': 'cdr',
                    'schemaName': 'sensor_msgs/msg/JointState',
                }
            ],
        }
    )
    client.publish(7, _joint_state_cdr(0.3))
    assert client.wait(lambda s: len(s.statuses) > 0, 20)
    live.finish()
    text = ' | '.join(st['message'] for st in client.session.statuses)
    if allowed:
        assert f'publishing on {ns}/torque_command refused' in text and 'reference' in text
    else:
        assert 'clientPublish' in text or 'client publish' in text.lower(), text
    # nothing the client sent reached the graph: no torque_command in the bag is a
    # JointState with a position (the controllers' hold an effort only)
    commands = [
        decode_joint_state(m.data) for m in BagReader(live.bag).messages([f'{ns}/torque_command'])
    ]
    assert len(commands) > 1000 and not any(len(c.position) for c in commands)
