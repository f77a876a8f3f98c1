"""Every test that touches DDS gets a domain of its own and stays on this host."""

import itertools
import os

import pytest

_domains = itertools.count()


@pytest.fixture
def ros_domain(monkeypatch):
    """A fresh ROS_DOMAIN_ID (10..99) and LOCALHOST discovery, for in- and multi-process
    tests alike; AMENT_PREFIX_PATH set as sourcing a workspace would."""
    domain = 10 + (os.getpid() + next(_domains)) % 90
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import sys
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.environ.get('AMENT_PREFIX_PATH', sys.prefix))
    return domain


@pytest.fixture
def context(ros_domain):
    """An rclpy Context of the test's own, initialized on its domain."""
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    yield ctx
    rclpy.try_shutdown(context=ctx)
