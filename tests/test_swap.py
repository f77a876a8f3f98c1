"""Runtime swap of controllers behind the selector, with and without bumpless transfer."""

import dataclasses
import math
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import String

from aeropend_bringup.bagtools.analysis import bag_metrics, load_series
from aeropend_bringup.scenario import (
    Supervisor,
    load_scenario,
    run,
    start_processes,
    stop_processes,
)
from aeropend_control import hinf, switched
from aeropend_control.nodes.selector_node import SelectorNode
from aeropend_msgs_util.runtime.messages import joint_state
from aeropend_msgs_util.runtime.qos import CONTROL_QOS, LATCHED_QOS
from aeropend_plant.rig import load_rig


def test_hinf_tracking_makes_the_next_output_the_applied_one():
    rig = load_rig('breganon2021')
    k = hinf.DiscreteController(*hinf.discretize(hinf.published_design(), 1e-3))
    for e in np.linspace(0.5, 0.1, 50):
        k.step(e)
    k.track(0.123)
    # The state now reproduces the applied command with the last error: D = 0 here, so
    # the very next output (same error) is the applied one.
    assert k.step(0.1) == pytest.approx(0.123, abs=1e-12)
    assert rig.J > 0


def test_switched_tracking_sets_the_integrator():
    c = switched.SwitchedController(switched.published_design(), dt=1e-3)
    for k in range(200):
        u, sigma = c.step(0.40 - 0.0002 * k, None, 0.349)
    x1, x2, xi_used = c.last_state
    c.track(u + 0.01)
    # The integrator the last output used now gives the applied torque with the gain the
    # switching law picks at that state.
    x1n, x2n, xi_new = c.last_state
    assert (x1n, x2n) == (x1, x2) and xi_new != xi_used
    K = switched.published_gains()[c.sigma]
    assert c.u0 - K @ np.array([x1, x2, xi_new]) == pytest.approx(u + 0.01, abs=1e-12)
    f = switched.switching_functions(np.array([x1, x2, xi_new]), c.P, switched.published_gains())
    assert c.sigma == int(np.argmin(f))
    before = c.xi
    c.track(u + 0.01)  # already consistent: nothing moves
    assert c.xi == before


def test_selector_refuses_unknown_and_not_ready_controllers(context):
    sel = SelectorNode(context=context)
    probe = rclpy.create_node('probe', context=context)
    hinf_pub = probe.create_publisher(type(joint_state(0)), 'hinf/torque_command', CONTROL_QOS)
    forwarded, announced = [], []
    probe.create_subscription(
        type(joint_state(0)),
        'torque_command',
        lambda m: forwarded.append(m.effort[0]),
        CONTROL_QOS,
    )
    probe.create_subscription(
        String, 'active_controller', lambda m: announced.append(m.data), LATCHED_QOS
    )
    ex = EventsExecutor(context=context)
    for n in (sel, probe):
        ex.add_node(n)
    try:
        deadline = time.monotonic() + 5
        while (
            not announced or sel.count_subscribers('torque_command') < 1
        ) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        assert announced == ['hinf']  # latched: a late joiner hears it
        for k in range(100):  # hinf commands, switched never does
            hinf_pub.publish(joint_state(k * 1_000_000, effort=[0.1 * k]))
            ex.spin_once(timeout_sec=0.0)  # never a full depth-100 queue
        deadline = time.monotonic() + 5
        while len(forwarded) < 100 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        assert forwarded == pytest.approx([0.1 * k for k in range(100)])
        (r,) = sel.set_parameters([Parameter('active_controller', value='pid')])
        assert not r.successful and 'unknown controller' in r.reason
        (r,) = sel.set_parameters([Parameter('active_controller', value='switched')])
        assert not r.successful and 'not ready' in r.reason
        assert sel.active == 'hinf'
    finally:
        sel.destroy_node()
        probe.destroy_node()


def _short_swap(name: str, duration: float, switch_times):
    sc = load_scenario(name)
    nodes = {k: dict(v) for k, v in sc.nodes.items()}
    nodes['selector']['switch_times'] = list(switch_times)
    return dataclasses.replace(
        sc,
        duration=duration,
        nodes=nodes,
        metrics={'kind': 'swap', 'switch_times': list(switch_times)},
    )


@pytest.mark.parametrize('rig_name', ['breganon', 'yamanaka'])
def test_bumpless_switches_do_not_jump_and_naive_ones_do(tmp_path, ros_domain, rig_name):
    """hinf -> switched -> hinf, measured from the bags: the torque jump at each switch is
    under 2 % of the run's peak torque with bumpless transfer, and larger without."""
    times = (2.5, 4.5) if rig_name == 'breganon' else (1.0, 2.5)
    duration = times[1] + 1.0
    jumps = {}
    for suffix in ('', '-naive'):
        sc = _short_swap(f'{rig_name}-swap{suffix}', duration, times)
        bag = run(sc, tmp_path / (suffix or 'bumpless'), in_process=True, log=lambda *_: None)
        m = bag_metrics(bag, sc.metrics)
        jumps[suffix] = [abs(s['torque_jump']) / m['peak_torque'] for s in m['switches']]
        # the latched choice was recorded, once per change
        active = load_series(bag)['active_controller'].v
        assert list(active) == ['hinf', 'switched', 'hinf']
    assert all(j < 0.02 for j in jumps['']), jumps
    assert max(jumps['-naive']) > 3 * max(jumps['']), jumps


def test_param_set_swaps_a_running_graph_of_separate_processes(tmp_path, ros_domain):
    """`ros2 param set /ns/selector active_controller switched`, as a parameter-service
    call from a client, on the installed executables running as separate processes."""
    sc = _short_swap('yamanaka-swap', 600.0, ())
    sc = dataclasses.replace(sc, nodes={**sc.nodes, 'selector': {'active_controller': 'hinf'}})
    procs = start_processes(sc, 'lockstep', tmp_path / 'bag', tmp_path, {})
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    node = rclpy.create_node('client', namespace=sc.namespace, context=ctx)
    announced = []
    node.create_subscription(
        String, 'active_controller', lambda m: announced.append(m.data), LATCHED_QOS
    )
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    try:
        sup = Supervisor(node, sc, 'lockstep')
        deadline = time.monotonic() + 60
        while sup.state != 'running' and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
            assert not sup.step() or sup.error is None, sup.error
        deadline = time.monotonic() + 30
        while sup.clock_ns < 500_000_000 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        assert sup.clock_ns >= 500_000_000, 'the graph did not run'
        client = AsyncParameterClient(node, f'{sc.namespace}/selector')
        assert client.wait_for_services(timeout_sec=60.0)

        def set_active(value):
            # As ros2 param set would be re-run by hand: a response lost while the loaded
            # graph's service endpoints were still matching is asked for again (setting
            # the same value twice is idempotent).
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                future = client.set_parameters([Parameter('active_controller', value=value)])
                ex.spin_until_future_complete(future, timeout_sec=5.0)
                if future.done():
                    return future.result().results[0]
            pytest.fail(f'no answer to setting active_controller:={value} within 60 s')

        refused = set_active('pid')
        assert not refused.successful and 'unknown controller' in refused.reason
        accepted = set_active('switched')
        assert accepted.successful, accepted.reason
        deadline = time.monotonic() + 10
        while announced[-1:] != ['switched'] and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        assert announced[0] == 'hinf' and announced[-1] == 'switched'
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        stop_processes(procs, tmp_path)
        # the whole graph was started and is stopped (a 600 s run left behind would load
        # every test after it)
        assert sorted(procs) == sorted(['recorder'] + sc.graph)
        assert all(p.poll() is not None for p in procs.values())
        assert math.isfinite(sup.clock_ns)


def test_switching_away_from_a_dead_controller_resumes_the_loop(context):
    """hinf stops mid-run (after stamp 49) while switched keeps answering; a switch to
    switched is accepted and its pending answer is forwarded at once: the loop goes on."""
    sel = SelectorNode(context=context)
    probe = rclpy.create_node('probe', context=context)
    JointState = type(joint_state(0))
    pubs = {
        c: probe.create_publisher(JointState, f'{c}/torque_command', CONTROL_QOS)
        for c in ('hinf', 'switched')
    }
    forwarded = []
    probe.create_subscription(
        JointState,
        'torque_command',
        lambda m: forwarded.append((m.header.stamp.nanosec, m.effort[0])),
        CONTROL_QOS,
    )
    ex = EventsExecutor(context=context)
    for n in (sel, probe):
        ex.add_node(n)
    try:
        deadline = time.monotonic() + 5
        while (
            sel.count_subscribers('torque_command') < 1
            or pubs['hinf'].get_subscription_count() < 1
            or pubs['switched'].get_subscription_count() < 1
        ):
            ex.spin_once(timeout_sec=0.01)
            assert time.monotonic() < deadline
        for k in range(50):  # (switched tracking hinf, as a bumpless standby does)
            pubs['hinf'].publish(joint_state(k * 1_000_000, effort=[1.0]))
            pubs['switched'].publish(joint_state(k * 1_000_000, effort=[1.01]))
        pubs['switched'].publish(joint_state(50 * 1_000_000, effort=[1.05]))  # hinf is dead
        deadline = time.monotonic() + 5
        while len(forwarded) < 50 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        for _ in range(20):
            ex.spin_once(timeout_sec=0.01)
        assert len(forwarded) == 50 and all(v == 1.0 for _, v in forwarded)
        (r,) = sel.set_parameters([Parameter('active_controller', value='switched')])
        assert r.successful, r.reason
        deadline = time.monotonic() + 5
        while len(forwarded) < 51 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        assert forwarded[-1] == (50_000_000, 1.05)
    finally:
        sel.destroy_node()
        probe.destroy_node()


@pytest.mark.parametrize('name', ['hinf', 'switched'])
def test_a_realtime_standby_tracks_commands_of_samples_it_did_not_answer(context, name):
    """Under load each controller drops its own late encoder samples, so the active one's
    forwarded commands may be for samples the standby never answered (issue 26: waiting
    for a stamp both had answered left the switched node untracked while the rod was off,
    and it wound up to 369.9 N m). The standby here answers the even milliseconds, the
    active one's 0.05 N m is forwarded for the odd ones, the rod 0.3 rad off: the
    standby's output stays on the forwarded command."""
    from aeropend_control.nodes.hinf_node import HinfNode
    from aeropend_control.nodes.switched_node import SwitchedNode

    from inprocess import Capture, Feed, joint_bytes, params

    make = {
        'hinf': lambda: HinfNode(
            context=context,
            parameter_overrides=params(use_sim_time=True, output_topic='hinf/torque_command'),
        ),
        'switched': lambda: SwitchedNode(
            context=context,
            parameter_overrides=params(
                use_sim_time=True,
                output_topic='switched/torque_command',
                gains='published',
                hysteresis=0.01,
                **{'rig.name': 'yamanaka2024'},
            ),
        ),
    }  # (as yamanaka-swap)
    node = make[name]()
    try:
        out = node.torque_pub = Capture('effort')
        feed = Feed()
        for k in range(200):
            ns = k * 1_000_000
            feed.send(node.reference_in.sub, joint_bytes(ns, position=[0.5235]), 'graph')
            if k % 2 == 0:
                feed.send(node.encoder_in.sub, joint_bytes(ns, position=[0.2235]), 'graph')
            else:
                feed.send(node.forwarded_in.sub, joint_bytes(ns, effort=[0.05]), 'graph')
        tail = [tau for _, tau in out.out[-50:]]
        assert max(abs(tau - 0.05) for tau in tail) < 1e-3, tail[-5:]
    finally:
        node.destroy_node()


def test_a_swap_to_a_wound_up_or_untracking_controller_is_refused_with_its_reason(context):
    """Issue 26: the selector accepted a swap to a switched node wound up to 369.9 N m,
    then refused all its commands as implausible, and the rod spun down. Now the swap is
    refused, in one line with the reason (the parameter's refusal: what `ros2 param
    set` prints), while the controller's newest command was refused, is beyond what the
    motors give (breganon2021: 2.195 N m, both propellers at 24 V), or differs from the
    forwarded one by more than bump_tolerance (5 %: 0.11 N m); accepted once it tracks,
    or with bumpless off."""
    from inprocess import Capture, Feed, joint_bytes

    sel = SelectorNode(context=context)
    try:
        sel.out = Capture('effort')
        subs = {i.name.split('/')[-2]: i.sub for i in sel.inputs}
        feed = Feed()
        k = 0

        def commands(switched_tau, n=5):
            nonlocal k
            for _ in range(n):
                feed.send(subs['hinf'], joint_bytes(k * 1_000_000, effort=[0.3]), 'hinf')
                feed.send(
                    subs['switched'], joint_bytes(k * 1_000_000, effort=[switched_tau]), 'switched'
                )
                k += 1

        def swap():
            (r,) = sel.set_parameters([Parameter('active_controller', value='switched')])
            return r

        for tau, why in (
            (369.9, 'its newest command was refused'),
            (-3.4, 'beyond what the motors give'),
            (0.3 + 0.12, 'is not tracking'),
        ):
            commands(tau)
            r = swap()
            assert not r.successful and why in r.reason and '\n' not in r.reason, r.reason
            assert sel.active == 'hinf'
        commands(0.3 + 0.1)  # within 0.11 N m: a bump it accepts
        r = swap()
        assert r.successful, r.reason
        assert sel.active == 'switched'
        (r,) = sel.set_parameters([Parameter('active_controller', value='hinf')])
        assert r.successful, r.reason  # hinf forwarded 0.3, switched 0.4
        commands(1.0)
        assert not swap().successful
        (r,) = sel.set_parameters([Parameter('bumpless', value=False)])
        assert r.successful and swap().successful  # a naive swap, asked for
        # hinf active again, then silent (dead) for ready_timeout while switched, not
        # tracking, answers on: the swap that brings the motors back is not refused
        (r,) = sel.set_parameters([Parameter('bumpless', value=True)])
        (r,) = sel.set_parameters([Parameter('active_controller', value='hinf')])
        assert r.successful, r.reason
        commands(1.0)
        assert not swap().successful
        for _ in range(60):  # 60 ms of switched alone
            feed.send(subs['switched'], joint_bytes(k * 1_000_000, effort=[1.0]), 'switched')
            k += 1
        r = swap()
        assert r.successful, r.reason
    finally:
        sel.destroy_node()
