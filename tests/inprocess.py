"""Helpers of the in-process node tests: parameter overrides, spinning until a condition,
and a context that cannot discover anything outside this process."""

from __future__ import annotations

import os
import struct
import time
from collections import defaultdict

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from aeropend_control.nodes.hinf_node import HinfNode
from aeropend_msgs_util import cdr
from aeropend_msgs_util.runtime.messages import stamp_ns
from aeropend_msgs_util.runtime.qos import CONTROL_QOS


def params(**kw) -> list[Parameter]:
    """``parameter_overrides`` from keyword arguments."""
    return [Parameter(k, value=v) for k, v in kw.items()]


def spin_until(executor, condition, what: str, timeout: float = 20.0) -> None:
    """Spin ``executor`` until ``condition()``; fail naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f'timed out waiting for {what}'
        executor.spin_once(timeout_sec=0.01)


def local_context() -> Context:
    """An initialized context with discovery OFF: only this process's nodes meet."""
    old = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    ctx = Context()
    try:
        rclpy.init(context=ctx)
    finally:
        if old is None:
            os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE')
        else:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = old
    return ctx


# -- samples straight into a node's subscriptions (an order DDS cannot be asked for) --------

_S = 1_000_000_000


class Feed:
    """Serialized samples into a node's subscriptions, through each one's own callback,
    with the message info the executor gives it (DDS numbers each writer's samples)."""

    def __init__(self) -> None:
        self.seq: dict = defaultdict(int)

    def send(self, sub, data: bytes, writer: str) -> None:
        self.seq[(sub.topic_name, writer)] += 1
        now = time.time_ns()
        sub.callback(
            data,
            {
                'publication_sequence_number': self.seq[(sub.topic_name, writer)],
                'source_timestamp': now,
                'received_timestamp': now,
            },
        )


def joint_bytes(ns: int, **field) -> bytes:
    """A serialized JointState of joint ``pivot`` stamped ``ns``."""
    return cdr.encode_joint_state(*divmod(ns, _S), name=['pivot'], **field)


def clock_bytes(ns: int) -> bytes:
    """A serialized rosgraph_msgs/Clock at ``ns``."""
    return b'\x00\x01\x00\x00' + struct.pack('<iI', *divmod(ns, _S))


class Capture:
    """Stands in for a node's publisher: keeps (stamp, first value) of what it publishes."""

    def __init__(self, field: str) -> None:
        self.field, self.out = field, []

    def publish(self, msg) -> None:
        stamp = msg.header.stamp.sec * _S + msg.header.stamp.nanosec
        self.out.append((stamp, float(getattr(msg, self.field)[0])))


class ProbedHinf:
    """An H-infinity controller node (lockstep unless ``mode`` says otherwise) with a probe
    that publishes its encoder and reference and hears its commands as (stamp, torque) in
    ``out``; returns once each side has discovered the other."""

    def __init__(self, context, **overrides):
        overrides.setdefault('mode', 'lockstep')
        self.node = HinfNode(
            context=context, parameter_overrides=params(use_sim_time=True, **overrides)
        )
        self.probe = rclpy.create_node('probe', context=context)
        self.out: list[tuple[int, float]] = []
        self.probe.create_subscription(
            JointState,
            'torque_command',
            lambda m: self.out.append((stamp_ns(m), m.effort[0])),
            CONTROL_QOS,
        )
        self.encoder = self.probe.create_publisher(JointState, 'encoder', CONTROL_QOS)
        self.reference = self.probe.create_publisher(JointState, 'reference', CONTROL_QOS)
        self.executor = SingleThreadedExecutor(context=context)
        for n in (self.node, self.probe):
            self.executor.add_node(n)
        spin_until(
            self.executor,
            lambda: (
                self.encoder.get_subscription_count()
                and self.reference.get_subscription_count()
                and self.probe.count_publishers('torque_command')
            ),
            'discovery',
        )
