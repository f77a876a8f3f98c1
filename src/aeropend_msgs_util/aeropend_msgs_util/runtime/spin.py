"""The ``main()`` every aeropend executable shares, and the container for several nodes.

:func:`run_nodes` follows ros2/demos: init, build the nodes, spin them in one
EventsExecutor, finish them, shut down; a start-up problem is one line and exit code 2.
The loop (:func:`spin_until_stopped`) calls the executor's ``spin_until_future_complete``
on a future that never completes, with a timeout of ``SPIN_PERIOD_S``: the event loop
runs in C++ between two checks of whether to stop. The loop never calls ``spin_once``
or ``spin`` (a node's ``finish`` may: the recorder's drain spins once at a time).

Shutdown: SIGINT and SIGTERM only set a flag (:class:`StopOnSignal`); the loop then lets
each node finish (``finish(executor)``: the recorder drains its queue and closes its
bag), destroys the nodes and shuts down, exit code 0 within about a second. A second
signal stops at once. The teardown runs with every thread on one CPU
(:func:`share_one_cpu`: a Fast DDS spin in participant deletion ends there); a teardown
that hangs all the same is ended after ``STOP_DEADLINE_S``.

Why this executor, this loop and these signal handlers (the alternatives measured):
docs/notes/node-runtime.md.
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
    """End the process if its teardown is still running after ``deadline`` seconds.

    A last resort for a teardown that hangs in the middleware, after the nodes have
    finished their work (the bag is closed): say where the main thread is (one line) and
    exit with code 1. Should the main thread hold the interpreter while it hangs,
    faulthandler dumps every thread's stack 2 s later and exits (what it says is where
    to look).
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


def share_one_cpu() -> None:
    """Put every thread of this process on one CPU, for the middleware's teardown.

    Fast DDS 2.14 deletes a participant with ``set_listener(nullptr)`` and its default,
    infinite timeout, which busy-waits for a discovery callback in flight while holding
    the mutex that callback needs to end (eProsima/Fast-DDS#6513, open). It happens when
    peers leave as this process does, as when Ctrl-C stops the whole graph. On two cores
    the callback's thread, woken on the other core, loses the mutex to the spinning thread
    each time, and the stop hangs for good (about one stop in 150 beside ``stress-ng``;
    the gdb stacks: docs/notes/node-runtime.md). On one CPU the spinning thread is
    preempted, sooner or later, while the mutex is free: the callback ends, so does the
    wait. The process is ending; one CPU is all its teardown needs. Threads started
    later inherit the CPU. Not Linux, or not allowed: nothing changes.
    """
    try:
        cpu = {min(os.sched_getaffinity(0))}
        threads = os.listdir('/proc/self/task')
    except (AttributeError, OSError):
        return
    for tid in threads:
        try:
            os.sched_setaffinity(int(tid), cpu)
        except OSError:  # (a thread that ended meanwhile)
            pass


class StopOnSignal:
    """Turn SIGINT and SIGTERM into a flag, ``stopped``, within a ``with`` block.

    A second signal raises KeyboardInterrupt. The handlers are installed only in the main
    thread, and the previous ones are restored on exit.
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
    """Refuse, in one line, ``--params-file`` paths that do not exist or are not YAML.

    rcl would print a parser trace for them.

    Parameters
    ----------
    args : list of str or None
        The command line (None: ``sys.argv``).

    Raises
    ------
    StartError
        A ``--params-file`` that cannot be read or is not valid YAML.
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
    """Return the first sentence of an rcl error, without its source locations."""
    return re.split(r', at /', str(exc), maxsplit=1)[0].removeprefix('failed to initialize rcl: ')


def spin_until_stopped(
    executor,
    context,
    should_stop: Callable[[], bool] = lambda: False,
    period: float = SPIN_PERIOD_S,
) -> None:
    """Spin until ``should_stop()`` (checked every ``period`` wall seconds) or shutdown.

    Each round is ``spin_until_future_complete`` on a future that never completes, with
    ``timeout_sec=period``: the EventsExecutor's event loop runs in C++ for the whole
    period, and Python checks ``should_stop`` once per period, not once per callback
    (why: docs/notes/node-runtime.md).

    Parameters
    ----------
    executor : rclpy.executors.Executor
        The executor the nodes were added to.
    context : rclpy.context.Context
        Spinning ends when it is shut down.
    should_stop : callable
        ``should_stop() -> bool``, checked between rounds.
    period : float
        Wall seconds of one round.
    """
    never = Future()
    while context.ok() and not should_stop():
        executor.spin_until_future_complete(never, timeout_sec=period)


def run_nodes(make_nodes: Callable[[], Iterable[Node]], args=None, name: str = '') -> int:
    """Run nodes in one process, one EventsExecutor, until they are stopped.

    Init, build the nodes, spin them until SIGINT/SIGTERM, a node that reports
    ``failed``, or every node that sets ``exit_when_finished`` reporting ``finished``;
    then call each node's ``finish(executor)`` if it has one, destroy the nodes and shut
    down.

    Parameters
    ----------
    make_nodes : callable
        ``make_nodes() -> iterable of Node``, called once rclpy is initialized.
    args : list of str, optional
        The command line for ``rclpy.init`` (None: ``sys.argv``).
    name : str
        How the executable is named in its messages (default: ``sys.argv[0]``'s name).

    Returns
    -------
    int
        The exit code: 0, 1 if a node failed, 2 for a start-up problem (said in one line
        on stderr: a bad argument or parameter, an unknown parameter override).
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
            share_one_cpu()  # (before the middleware tears down: why in its docstring)
            if executor is not None:  # it ran: its teardown must end
                _end_if_stuck(name, STOP_DEADLINE_S)
                # The executor lets go of the nodes' entities first, then they are
                # destroyed, as ros2/examples' executors do. A teardown stuck in
                # rclpy/Fast DDS holds the GIL: the timer above cannot run then, and
                # faulthandler ends it.
                executor.shutdown(1.0)
            for node in reversed(nodes):
                node.destroy_node()
            rclpy.try_shutdown()
    return 1 if failed else 0


def node_main(make_node: Callable[[], Node], args=None) -> int:
    """Run one node as an executable's ``main()``; see :func:`run_nodes`."""
    return run_nodes(lambda: [make_node()], args)
