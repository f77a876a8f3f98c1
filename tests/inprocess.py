"""Helpers of the in-process node tests: parameter overrides, spinning until a condition,
and a context that cannot discover anything outside this process."""

from __future__ import annotations

import os
import time

import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter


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
