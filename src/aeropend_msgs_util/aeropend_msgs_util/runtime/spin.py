"""The one ``main()`` every aeropend executable shares, in the ros2/demos pattern, and the
container that hosts several nodes in one process.

The executor is rclpy's EventsExecutor driven by ``spin_once(timeout_sec=...)``: it is the
fastest here, while its plain ``spin()`` busy-loops without running callbacks in this
rclpy, and the multi-threaded executor stalls at 1 kHz.

Shutdown: SIGINT and SIGTERM only set a flag (rclpy's own handler would shut the context
down under running callbacks: "publisher's context is invalid" tracebacks from timers);
the loop then lets each node finish (``finish(executor)``: the recorder drains its
queue and closes its bag), destroys the nodes and shuts down. Exit code 0, within
about a second. A second signal stops at once.
"""

from __future__ import annotations

import faulthandler
import gc
import os
import re
import signal
import sys
import threading
from collections.abc import Callable, Iterable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from threadpoolctl import threadpool_limits

from .matching import MatchReporter
from .params import ParameterError, undeclared_overrides

#: wall seconds between checks of the stop flag while nothing else happens
SPIN_PERIOD_S = 0.1
#: wall seconds a stopping process may take before it is ended regardless
STOP_DEADLINE_S = 5.0


class StartError(ValueError):
    """An executable that cannot start with what it was given (reported in one line)."""


def _end_if_stuck(name: str, deadline: float) -> threading.Timer:
    """A last resort for a teardown that hangs in the middleware, after the nodes have
    finished their work (the bag is closed): after ``deadline`` seconds, say where the
    main thread is (one line) and exit with code 1. Should the main thread hold the
    interpreter while it hangs, faulthandler dumps every thread's stack 2 s later and
    exits (what it says is where to look).
    """

    def end() -> None:
        frame = sys._current_frames().get(threading.main_thread().ident)
        where = 'unknown'
        while frame is not None:
            where = (
                f'{os.path.basename(frame.f_code.co_filename)}:{frame.f_lineno} '
                f'{frame.f_code.co_name}'
            )
            if 'aeropend' in frame.f_code.co_filename:
                break
            frame = frame.f_back
        print(
            f'[ERROR] {name}: tearing down took over {deadline:g} s (stuck in {where}): exiting',
            file=sys.stderr,
            flush=True,
        )
        os._exit(1)

    timer = threading.Timer(deadline, end)
    timer.daemon = True
    timer.start()
    faulthandler.dump_traceback_later(deadline + 2.0, exit=True)
    return timer


class StopOnSignal:
    """SIGINT/SIGTERM set ``stopped``; a second one raises KeyboardInterrupt. Restores the
    previous handlers on exit (a context manager).
    """

    def __init__(self) -> None:
        self.stopped = threading.Event()
        self._previous: dict = {}

    def _on_signal(self, signum, frame) -> None:
        if self.stopped.is_set():
            raise KeyboardInterrupt
        self.stopped.set()

    def __enter__(self) -> StopOnSignal:
        if threading.current_thread() is threading.main_thread():
            self._previous = {
                s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)
            }
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)


def check_arguments(args: list[str] | None) -> None:
    """Refuse, in one line, ``--params-file`` paths that do not exist or are not YAML
    (rcl would print a parser trace for them).
    """
    import yaml

    argv = list(sys.argv if args is None else args)
    for i, a in enumerate(argv):
        path = argv[i + 1] if a == '--params-file' and i + 1 < len(argv) else None
        if path is None:
            continue
        try:
            with open(path, encoding='utf-8') as f:
                yaml.safe_load(f)
        except OSError as exc:
            raise StartError(f'--params-file {path}: {exc.strerror or exc}') from None
        except yaml.YAMLError as exc:
            where = getattr(exc, 'problem_mark', None)
            at = f' (line {where.line + 1})' if where is not None else ''
            raise StartError(
                f'--params-file {path}: not valid YAML{at}: {getattr(exc, "problem", exc)}'
            ) from None


def _rcl_reason(exc: Exception) -> str:
    """The first sentence of an rcl error, without its source locations."""
    return re.split(r', at /', str(exc), maxsplit=1)[0].removeprefix('failed to initialize rcl: ')


def spin_until_stopped(
    executor,
    context,
    should_stop: Callable[[], bool] = lambda: False,
    period: float = SPIN_PERIOD_S,
) -> None:
    """Spin until ``should_stop()`` (checked every ``period`` wall seconds) or shutdown.

    ``spin_until_future_complete`` on a future that never completes runs the
    EventsExecutor's event loop in C++ for the whole period; ``spin_once`` would come
    back to Python after every callback (at 1 kHz, a fifth of the loop's time went to
    checking whether to stop).
    """
    never = Future()
    while context.ok() and not should_stop():
        executor.spin_until_future_complete(never, timeout_sec=period)


def run_nodes(make_nodes: Callable[[], Iterable[Node]], args=None, name: str = '') -> int:
    """Init, build the nodes, spin them in one EventsExecutor until SIGINT/SIGTERM (or
    until every node that sets ``exit_when_finished`` reports ``finished``), finish them
    and shut down. A start-up problem is one line on stderr and exit code 2.
    """
    name = name or os.path.basename(sys.argv[0]) or 'aeropend'
    with StopOnSignal() as signals:
        try:
            check_arguments(args)
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except StartError as exc:
            print(f'[ERROR] {name}: {exc}', file=sys.stderr)
            return 2
        except RuntimeError as exc:  # rcl's argument parser
            print(f'[ERROR] {name}: {_rcl_reason(exc)}', file=sys.stderr)
            return 2
        nodes: list[Node] = []
        executor = None
        failed = False
        try:
            try:
                for node in make_nodes():
                    nodes.append(node)
                unknown = undeclared_overrides(nodes)
                if unknown:
                    raise StartError(unknown)
            except (ParameterError, ParameterException, ValueError) as exc:
                print(f'[ERROR] {name}: {exc}', file=sys.stderr)
                return 2
            executor = EventsExecutor()
            for node in nodes:
                MatchReporter(node)  # lets a supervisor start the loop once all matched
                executor.add_node(node)
            # What start-up made (numpy, scipy, control, cvxpy: 100+ MB of objects) is never
            # garbage: out of the collector's sight, a full collection no longer walks it
            # and stalls the loop for milliseconds.
            gc.collect()
            gc.freeze()
            # numpy's OpenBLAS keeps a pool of threads that spin after each call: on two
            # cores shared by five nodes, a 4x4 product then costs twice its CPU. A node
            # computes one sample at a time: one thread.
            threadpool_limits(limits=1)
            finishing = [n for n in nodes if getattr(n, 'exit_when_finished', False)]
            spin_until_stopped(
                executor,
                nodes[0].context if nodes else rclpy.get_default_context(),
                should_stop=lambda: (
                    signals.stopped.is_set()
                    # (a node that failed for good, e.g. a recorder on a full disk)
                    or any(getattr(n, 'failed', False) for n in nodes)
                    or (bool(finishing) and all(getattr(n, 'finished', False) for n in finishing))
                ),
            )
            for node in nodes:
                finish = getattr(node, 'finish', None)
                if finish is not None:
                    finish(executor)
            failed = any(getattr(n, 'failed', False) for n in nodes)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            if executor is not None:  # it ran: its teardown must end
                _end_if_stuck(name, STOP_DEADLINE_S)
                # The executor lets go of the nodes' entities first, then they are
                # destroyed, as ros2/examples' executors do. Either way round, one stop
                # in about 200 hangs inside rclpy/Fast DDS holding the GIL (measured:
                # in executor.shutdown releasing an event handler, and in the rcl node's
                # destruction): the timer above cannot run then, faulthandler ends it.
                executor.shutdown(1.0)
            for node in reversed(nodes):
                node.destroy_node()
            rclpy.try_shutdown()
    return 1 if failed else 0


def node_main(make_node: Callable[[], Node], args=None) -> int:
    """``main()`` of a one-node executable."""
    return run_nodes(lambda: [make_node()], args)
