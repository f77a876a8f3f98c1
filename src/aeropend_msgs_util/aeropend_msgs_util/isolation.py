"""Isolation of a run's DDS traffic: this host only, a domain of its own."""

import os
import sys


def isolate_environment() -> int:
    """Keep DDS traffic on this host and on a domain of this run's own; return the id.

    Respects ROS_AUTOMATIC_DISCOVERY_RANGE and ROS_DOMAIN_ID when already set (tests set
    their own); otherwise LOCALHOST and a domain derived from the process id. Also puts
    the interpreter's prefix on AMENT_PREFIX_PATH, which nothing else sets here.
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if 'ROS_DOMAIN_ID' not in os.environ:
        os.environ['ROS_DOMAIN_ID'] = str(10 + os.getpid() % 90)
    os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    return int(os.environ['ROS_DOMAIN_ID'])
