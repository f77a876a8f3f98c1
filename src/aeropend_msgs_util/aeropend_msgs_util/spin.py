"""The one ``main()`` every aeropend executable shares, in the ros2/demos pattern.

The executor is rclpy's EventsExecutor driven by ``spin_once(timeout_sec=...)``: it is the
fastest here (about 50 µs a hop between processes), while its plain ``spin()`` busy-loops
without running callbacks in this rclpy, and the multi-threaded executor stalls at 1 kHz.
"""

from __future__ import annotations

import sys
from typing import Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from .matching import MatchReporter
from .params import ParameterError


def spin_until_shutdown(executor, context, should_stop: Callable[[], bool] = lambda: False,
                        period: float = 0.1) -> None:
    while context.ok() and not should_stop():
        executor.spin_once(timeout_sec=period)


def node_main(make_node: Callable[[], Node], args=None) -> int:
    """Init, build the node, spin until Ctrl-C/SIGTERM (or until a node that sets
    ``exit_when_finished`` reports ``finished``)."""
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = make_node()
        except (ParameterError, ParameterException, ValueError) as exc:
            print(f'[ERROR] {exc}', file=sys.stderr)
            return 2
        MatchReporter(node)   # lets a supervisor start the loop once everything matched
        executor = EventsExecutor(context=node.context)
        executor.add_node(node)
        spin_until_shutdown(executor, node.context,
                            should_stop=lambda: (getattr(node, 'exit_when_finished', False)
                                                 and getattr(node, 'finished', False)))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
