"""Every test that touches DDS gets a domain of its own and stays on this host."""

import itertools
import os

import pytest

_domains = itertools.count()


@pytest.fixture
def ros_domain(monkeypatch):
    """A ROS_DOMAIN_ID (10..99) no other aeropend run on this host holds, and LOCALHOST
    discovery, for in- and multi-process tests alike; AMENT_PREFIX_PATH set as sourcing
    a workspace would."""
    from aeropend_msgs_util.runtime.isolation import claim_domain, release_domain

    domain = claim_domain(os.getpid() + next(_domains))
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import sys

    monkeypatch.setenv('AMENT_PREFIX_PATH', os.environ.get('AMENT_PREFIX_PATH', sys.prefix))
    yield domain
    release_domain(domain)


@pytest.fixture
def context(ros_domain):
    """An rclpy Context of the test's own, initialized on its domain."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    yield ctx
    rclpy.try_shutdown(context=ctx)
