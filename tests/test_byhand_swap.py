"""The README's swap block by hand, in realtime: hinf -> switched -> hinf as separate
processes, the rod staying up (issue 26: a realtime swap to switched ran the rod away on
a loaded machine).

As the README says: the by-hand graph runs (plant, motor, reference, hinf, recorder) and
holds the rod at pi; the selector and the switched node start (switched designs its LMIs
for breganon2021 at theta0 = pi); the first hinf is stopped (Ctrl-C) and hinf starts
again with its output behind the selector (the rod sags meanwhile, and is brought back
up); once the rod is up, ``ros2 param set /selector active_controller switched`` (a
parameter-service call, as ros2 param set makes) and, ``HOLD_S`` later, back to hinf.

Checked: a request for an unknown controller is refused with its reason in one line;
both swaps are accepted; over the ``HOLD_S`` after each the rod stays within
``STAY_BAND`` of pi and ends within ``END_BAND``; the bag's swap metrics see both
switches, every sample driven after each, with a torque jump under ``MAX_JUMP``, and the
loop settled before the swap back; every process stops on SIGINT with code 0, no
traceback.

A realtime test measures the machine as much as the graph: judged as test_byhand's are
(``aeropend_bringup.byhand.HeadroomMonitor`` over the stretch from the first swap request),
where the machine could not hold the rate the test is skipped with the measured figures rather
than failed or passed. Marked ``realtime``; about a minute and a half.
"""

from __future__ import annotations

import math
import os
import time

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from aeropend_bringup.bagtools.analysis import bag_metrics
from aeropend_bringup.byhand import README_ORDER, ByHandGraph

from test_byhand import (
    RATE_HZ,
    Observer,
    _finish,
    _judging_timeouts,
    byhand,  # noqa: F401  (the fixture)
)

pytestmark = pytest.mark.realtime

#: the switched node's linearization for the pi step (breganon2021 has no theta0 of its
#: own: the node's default pi/4 is the rod 135 degrees from where it is held;
#: AEROPEND_SWAP_THETA0=0.7853981633974483 shows that this test fails then)
THETA0 = float(os.environ.get('AEROPEND_SWAP_THETA0', math.pi))
#: the rod up before a swap: within this of pi [rad] for UP_S. Not the swap metrics'
#: settled band (0.05): back up from the fall while hinf restarts, the published K can
#: hold the rod still 0.07-0.1 rad off pi for minutes (its K(0) is 0.0016 N m/rad, the
#: closed loop's slow pole at -3e-4 /s: README, *By hand*); switched, with integral
#: action, takes it to pi, so the swap back is measured settled
UP_BAND, UP_S = 0.15, 1.0
#: after each swap, for HOLD_S of sim time: never beyond STAY_BAND [rad] of pi, nor at the
#: end (a rod run away is radians off, issue 26's spun to -12.5 rad). Back under hinf the
#: rod drifts to a new rest 0.02-0.08 rad off in a few seconds: the published K's slow
#: mode carries a memory the bumpless projection leaves alone (README, *Runtime swap*:
#: 14 mrad in the lockstep scenario; more here, after the fall and its recovery)
HOLD_S = float(os.environ.get('AEROPEND_SWAP_HOLD', '6'))
STAY_BAND = END_BAND = 0.2
#: torque jump at each switch [N m]: under the selector's bump tolerance on this rig
#: (5 % of 2.195 N m); a tracking standby is a few mN m off at most
MAX_JUMP = 0.05


@pytest.fixture
def swap_graph(byhand):
    """test_byhand's graph (plant, hinf at RATE_HZ, the step at STEP_S, a recorder), and
    the switched node's parameters."""
    graph, observer, bag = byhand
    graph.params['switched'] = {
        'rate_hz': RATE_HZ,
        'theta0': THETA0,
        'output_topic': 'switched/torque_command',
    }
    return graph, observer, bag


def _wait_up(observer: Observer, graph: ByHandGraph, what: str, timeout: float = 90.0):
    """Until the rod has been within UP_BAND of pi for UP_S of sim time."""
    since = [None]

    def up():
        assert not graph.dead(), f'a node died: {graph.dead()}'
        if not abs(observer.theta - math.pi) < UP_BAND:  # (NaN before the first sample)
            since[0] = None
        elif since[0] is None:
            since[0] = observer.sim_ns
        return since[0] is not None and observer.sim_ns - since[0] >= UP_S * 1e9

    observer.wait(up, what, timeout)


def _hold(observer: Observer, graph: ByHandGraph, seconds: float) -> float:
    """Sim time ``seconds`` on; the largest |theta - pi| seen meanwhile."""
    worst = [0.0]
    end = observer.sim_ns + seconds * 1e9

    def done():
        assert not graph.dead(), f'a node died: {graph.dead()}'
        worst[0] = max(worst[0], abs(observer.theta - math.pi))
        return observer.sim_ns >= end

    observer.wait(done, f'{seconds} s of sim time', timeout=seconds * 5 + 30)
    return worst[0]


def test_a_realtime_swap_hinf_switched_hinf_keeps_the_rod_up(swap_graph):
    graph, observer, bag = swap_graph
    with _judging_timeouts(graph, observer):
        worst, start, start_sim = _swap_block(graph, observer)
    headroom = _finish(graph, observer, start, start_sim)
    for target, (stayed, end) in worst.items():
        why = headroom.miss_reason(stayed, STAY_BAND)
        if why:
            pytest.skip(f'under {target}: {why}')
        assert stayed < STAY_BAND, f'under {target} the rod went {stayed:.3f} rad from pi'
        assert end < END_BAND, f'under {target} the rod ends {end:.3f} rad from pi'
    switches = bag_metrics(bag, {'kind': 'swap'})['switches']
    assert len(switches) == 2, switches
    for sw in switches:
        assert sw['forwarded_after'] > 0.95 and abs(sw['torque_jump']) < MAX_JUMP, sw
    assert switches[1]['settled_before'], switches[1]  # (switched held it at pi)
    print(
        f'swap: rod off pi at most / at the end {worst}, jumps '
        f'{[round(s["torque_jump"], 5) for s in switches]} N m, headroom '
        f'{headroom.describe()}, load {os.getloadavg()}'
    )


def _swap_block(graph: ByHandGraph, observer: Observer):
    """The README's swap block, from the by-hand graph holding the rod up; returns, for
    each swap made (none after one that lost the rod), the largest |theta - pi| over
    HOLD_S after it and the one at the end, and where the stretch judged began (a
    headroom mark, and its sim time: the first swap request). The graph is left
    running, for ``_finish`` to stop and judge."""
    graph.start(*README_ORDER)
    _wait_up(observer, graph, 'the rod up at pi (the first block)')
    graph.start('selector', 'switched')
    observer.wait(
        lambda: 'commanding: first command' in graph.logs().get('switched', ''),
        "switched's first command (its LMI design first)",
        timeout=120,
    )
    graph.interrupt(['hinf'])  # (Ctrl-C: else two /hinf nodes, and a second writer)
    graph.params['hinf'] = {**graph.params['hinf'], 'output_topic': 'hinf/torque_command'}
    graph.start('hinf')
    _wait_up(observer, graph, 'the rod up again under the selector', timeout=180)
    client = AsyncParameterClient(observer.node, '/selector')
    assert client.wait_for_services(timeout_sec=60.0)

    def set_active(value):
        # as `ros2 param set` re-run by hand if an answer was lost while the loaded
        # graph's service endpoints matched (setting the same value twice changes nothing)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            future = client.set_parameters([Parameter('active_controller', value=value)])
            observer.executor.spin_until_future_complete(future, timeout_sec=5.0)
            if future.done():
                return future.result().results[0]
        pytest.fail(f'no answer to active_controller:={value} within 60 s')

    refused = set_active('pid')
    assert not refused.successful and 'unknown controller' in refused.reason
    assert '\n' not in refused.reason
    worst = {}
    start = observer.judged_from = observer.headroom.mark()
    start_sim = observer.sim_ns * 1e-9
    for target in ('switched', 'hinf'):
        _wait_up(observer, graph, f'the rod settled before the swap to {target}')
        result = set_active(target)
        assert result.successful, f'swap to {target}: {result.reason}'
        worst[target] = (_hold(observer, graph, HOLD_S), abs(observer.theta - math.pi))
        if max(worst[target]) >= STAY_BAND:
            break  # (the rod is not up: nothing to swap back from)
    return worst, start, start_sim
