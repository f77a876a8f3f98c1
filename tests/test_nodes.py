"""Node behaviour: parameter validation, watchdog, fail-safe (in-process, own Context)."""

import math
import time

import pytest
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from aeropend_control.nodes.hinf_node import HinfNode
from aeropend_control.nodes.reference_node import ReferenceNode
from aeropend_msgs_util.runtime.messages import joint_state
from aeropend_msgs_util.runtime.params import ParameterError
from aeropend_msgs_util.runtime.qos import CONTROL_QOS
from aeropend_plant.nodes.motor_node import MotorNode
from aeropend_plant.nodes.plant_node import PlantNode


def _params(**kw):
    return [Parameter(k, value=v) for k, v in kw.items()]


def test_reference_refuses_nan_and_out_of_range_and_keeps_its_profile(context):
    node = ReferenceNode(context=context)
    try:
        before = node.profile
        for bad in (_params(values=[math.nan]), _params(values=[4.0]), _params(times=[1.0, 2.0])):
            (result,) = node.set_parameters(bad)
            assert not result.successful
            assert result.reason  # a reason, not a silent refusal
            assert node.profile == before
        result = node.set_parameters_atomically(_params(times=[1.0, 2.0], values=[0.5, 1.0]))
        assert result.successful, result.reason
        assert node.profile.value(1.5) == 0.5 and node.profile.value(2.0) == 1.0
    finally:
        node.destroy_node()


def test_motor_refuses_inverted_limits(context):
    node = MotorNode(context=context)
    try:
        (result,) = node.set_parameters(_params(v_min=30.0))
        assert not result.successful and 'v_min' in result.reason
        assert node.allocator.v_min == 0.0
        (result,) = node.set_parameters(_params(v_max=12.0))
        assert result.successful
        assert node.allocator.v_max == 12.0
    finally:
        node.destroy_node()


def test_bad_start_parameters_are_clear_errors(context):
    with pytest.raises(ParameterError, match="'m1' must be > 0"):
        PlantNode(context=context, parameter_overrides=_params(**{'rig.m1': -0.1}))
    with pytest.raises(ParameterError, match='unknown rig'):
        PlantNode(context=context, parameter_overrides=_params(**{'rig.name': 'nope'}))
    with pytest.raises(ParameterError, match='as many times as values'):
        PlantNode(
            context=context,
            parameter_overrides=_params(disturbance_times=[0.0, 1.0], disturbance_values=[0.005]),
        )
    with pytest.raises(ParameterError, match="'k_g' must be >= 0"):
        PlantNode(context=context, parameter_overrides=_params(**{'rig.k_g': -1.0}))
    with pytest.raises(ParameterException):  # wrong type: a string where a double goes
        HinfNode(context=context, parameter_overrides=_params(rate_hz='fast'))
    with pytest.raises(ParameterException, match='must be one of'):
        HinfNode(context=context, parameter_overrides=_params(design='best'))


def test_controller_death_leaves_motors_off_and_plant_stepping(context):
    """Plant (lockstep) and motor with no controller: after the plant's lockstep timeout
    it steps on zero torque, the motor's watchdog trips, and zero torque keeps the loop
    going: the rod is left unpowered, nothing hangs."""
    plant = PlantNode(
        context=context,
        parameter_overrides=_params(
            use_sim_time=True, mode='lockstep', lockstep_timeout=0.05, initial_angle=0.5
        ),
    )
    motor = MotorNode(
        context=context, parameter_overrides=_params(use_sim_time=True, watchdog_timeout=0.02)
    )
    probe = rclpy.create_node('probe', context=context)
    applied = []
    probe.create_subscription(
        JointState, 'applied_torque', lambda m: applied.append(m.effort[0]), CONTROL_QOS
    )
    command = probe.create_publisher(JointState, 'torque_command', CONTROL_QOS)
    executor = EventsExecutor(context=context)
    for n in (plant, motor, probe):
        executor.add_node(n)
    try:
        # One command at t = 0, then the "controller" dies.
        deadline = time.monotonic() + 10.0
        while not plant.started and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        command.publish(joint_state(0, effort=[0.3]))
        deadline = time.monotonic() + 10.0
        while plant.k < 300 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        assert plant.k >= 300, 'lockstep hung after the controller died'
        assert motor.tripped
        assert applied[0] == pytest.approx(0.3)
        assert all(a == 0.0 for a in applied[1:]), 'motors must be off once tripped'
        # Unpowered, the rod swings back below its initial angle under gravity.
        assert plant.pendulum.theta < 0.5
    finally:
        for n in (plant, motor, probe):
            n.destroy_node()


def test_lockstep_start_does_not_wait_for_a_reader_that_can_never_match(context):
    # A transient-local reader on encoder (e.g. a mistyped `ros2 topic echo`) is in the
    # graph but cannot match the plant's volatile writer: the start-up wait for matched
    # readers must not count it.
    from rclpy.qos import DurabilityPolicy, QoSProfile

    plant = PlantNode(
        context=context, parameter_overrides=_params(use_sim_time=True, mode='lockstep')
    )
    probe = rclpy.create_node('probe', context=context)
    probe.create_publisher(JointState, 'applied_torque', CONTROL_QOS)
    probe.create_subscription(
        JointState,
        'encoder',
        lambda m: None,
        QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL),
    )
    executor = EventsExecutor(context=context)
    for n in (plant, probe):
        executor.add_node(n)
    try:
        deadline = time.monotonic() + 20.0
        while not plant.started and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        assert plant.started
        assert (
            plant.count_subscribers('encoder') == 1
            and plant.encoder_pub.get_subscription_count() == 0
        )
        assert plant._match_wait_since is None  # never waited on it
    finally:
        for n in (plant, probe):
            n.destroy_node()


def test_integer_values_are_accepted_for_double_parameters(context):
    """`-p rate_hz:=500` or `rate_hz: 500` in a params file mean 500.0."""
    plant = PlantNode(context=context, parameter_overrides=_params(rate_hz=500, **{'rig.g': 10}))
    try:
        assert plant.dt_ns == 2_000_000
        assert plant.rig.params['g'] == 10.0
    finally:
        plant.destroy_node()


def test_hosted_nodes_take_clock_only_where_they_read_it(context):
    """In the one-process graph every /clock subscription is a Python callback in the loop's
    thread: the container and the plant (which publishes /clock) keep none; the motor and
    the reference each read it once, through their own input, not rclpy's TimeSource."""
    from aeropend_control.nodes.graph_node import GraphNode

    sim = _params(use_sim_time=True)
    nodes = {
        'graph': GraphNode(context=context, parameter_overrides=sim),
        'plant': PlantNode(context=context, parameter_overrides=sim),
        'motor': MotorNode(context=context, parameter_overrides=sim),
        'reference': ReferenceNode(context=context, parameter_overrides=sim),
        'hinf': HinfNode(context=context, parameter_overrides=sim),
    }
    try:
        clock = {
            name: sum(s.topic_name == '/clock' for s in node.subscriptions)
            for name, node in nodes.items()
        }
        assert clock == {'graph': 0, 'plant': 0, 'motor': 1, 'reference': 1, 'hinf': 0}
    finally:
        for node in nodes.values():
            node.destroy_node()
