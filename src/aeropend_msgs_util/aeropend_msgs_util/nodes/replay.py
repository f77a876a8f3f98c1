"""Replay a bag through ROS in one process, optionally recording what is published.

The replayer and the recorder (and any extra nodes, e.g. a controller re-evaluating
recorded data) share one Context; the replay starts only once the recorder listens on
every replayed topic, so nothing published is missed.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from pathlib import Path

from ..bag import BagError
from ..runtime.isolation import isolate_environment

# Messages in flight before the replay holds: well under the depth-100 control queues.
MAX_BACKLOG = 50


def replay(
    bag: str | Path,
    *,
    rate: float = 1.0,
    loop: bool = False,
    topics: Iterable[str] = (),
    start_offset: float = 0.0,
    record: str | Path | None = None,
    record_topics: Iterable[str] | None = None,
    custom_data: dict[str, str] | None = None,
    extra_nodes: Callable | None = None,
    timeout: float | None = None,
    backlog: Callable | None = None,
    start_when: Callable | None = None,
    log=print,
) -> dict:
    """Replay ``bag`` through ROS in this process, optionally recording what is published.

    With a recorder the replay is paced so that nothing is lost: it holds while more than
    ``MAX_BACKLOG`` messages are in flight.

    Parameters
    ----------
    bag : str or Path
        The bag folder or ``.mcap`` file.
    rate, loop, topics, start_offset
        As the replay node's parameters. ``loop`` needs a ``timeout`` to end.
    record : str or Path, optional
        A bag folder to record into: the replayed topics (with /clock when it is
        generated), or ``record_topics``.
    record_topics : iterable of str, optional
        The topics to record instead of the replayed ones.
    custom_data : dict, optional
        Labels for the recorded bag's ``custom_data``.
    extra_nodes : callable, optional
        ``extra_nodes(context)`` returns more nodes to spin alongside (e.g. a controller
        re-evaluating recorded data); the replay then waits for subscribers on every
        replayed topic.
    timeout : float, optional
        Wall seconds after which the replay stops.
    backlog : callable, optional
        ``backlog(replayer, recorder)``: the messages in flight. By default what was
        published minus what was recorded, which is right when the replayed topics are
        the recorded ones; a caller recording other topics says how they count.
    start_when : callable, optional
        ``start_when()`` says what the start still waits for once everything is connected
        (a live client: ``replay --live --wait-for-client``), as a line, or None to start.
        It is waited for without a deadline (Ctrl-C ends the wait).
    log : callable
        Where progress lines go.

    Returns
    -------
    dict
        ``{'published': messages replayed, 'recorded': messages recorded or None}``.

    Raises
    ------
    ValueError
        ``loop`` without a ``timeout``; a bad bag or option, as the replay node's
        :class:`~aeropend_msgs_util.runtime.params.ParameterError` (a ValueError).
    BagError
        Nothing connected to the replayed topics within 30 wall seconds.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.parameter import Parameter

    from .recorder_node import Recorder
    from .replay_node import Replayer, clock_topics

    if loop and timeout is None:
        raise ValueError('a looping replay needs a timeout to end')
    domain = isolate_environment()
    context = Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=None)
    nodes = []
    try:
        selection = list(topics) or ['']
        replayer = Replayer(
            context=context,
            parameter_overrides=[
                Parameter('bag', value=str(bag)),
                Parameter('rate', value=float(rate)),
                Parameter('loop', value=bool(loop)),
                Parameter('topics', value=selection),
                Parameter('start_offset', value=float(start_offset)),
            ],
        )
        replayer.hold = True
        nodes.append(replayer)
        recorder = None
        if record is not None:
            wanted = (
                list(record_topics)
                if record_topics is not None
                else sorted(replayer.types) + (['/clock'] if replayer.generate_clock else [])
            )
            labels = [f'{k}={v}' for k, v in (custom_data or {}).items()] or ['']
            # log times from the bag's own clock (a scenario's lives in its namespace)
            clocks = clock_topics(replayer.types)[:1]
            recorder = Recorder(
                context=context,
                cli_args=(['--ros-args', '-r', f'/clock:={clocks[0]}'] if clocks else None),
                parameter_overrides=[
                    Parameter('bag_dir', value=str(record)),
                    Parameter('topics', value=wanted),
                    # (without a clock in the replay, log times are the wall times of reception)
                    Parameter('use_sim_time', value=bool(clocks) or replayer.generate_clock),
                    Parameter('custom_data', value=labels),
                ],
            )
            nodes.append(recorder)
        if extra_nodes is not None:
            nodes.extend(extra_nodes(context))
        executor = EventsExecutor(context=context)
        for n in nodes:
            executor.add_node(n)
        deadline = time.monotonic() + 30.0
        while (recorder is not None and not recorder.matched(wanted)) or (
            extra_nodes is not None and not replayer.wait_for_subscribers()
        ):
            executor.spin_once(timeout_sec=0.01)
            if time.monotonic() > deadline:
                raise BagError(
                    f'{bag}: replay: nothing connected to {sorted(replayer.types)}'
                    f'{" / recorder to " + str(wanted) if recorder else ""}'
                )
        if extra_nodes is not None:  # let the extra nodes' subscriptions match too
            t_settle = time.monotonic() + 0.5
            while time.monotonic() < t_settle:
                executor.spin_once(timeout_sec=0.01)
        said = None
        while context.ok() and start_when is not None:
            waiting = start_when()
            if waiting is None:
                break
            if waiting != said:
                log(f'  waiting for {waiting}')
                said = waiting
            executor.spin_once(timeout_sec=0.01)
        replayer.hold = False
        if recorder is not None:
            # a batch plus the backlog allowed stays under the depth-100 control queues
            replayer.max_batch = 25
            if backlog is None and record_topics is None:

                def backlog(rep, rec):
                    return rep.published + rep.clock_published - rec.message_count

        t0 = time.monotonic()
        end = None if timeout is None else t0 + timeout
        pacer = _Pacer(recorder, backlog) if recorder is not None and backlog else None
        while context.ok() and not replayer.finished:
            executor.spin_once(timeout_sec=0.01)
            if pacer is not None:
                # Slower when it must be, never lossy: a full keep-last reader queue (the
                # recorder's, or a re-evaluated controller's) would drop samples.
                replayer.hold = pacer.hold(replayer, MAX_BACKLOG, log)
            if end is not None and time.monotonic() > end:
                break
        # Drain what is still in flight: until nothing is owed to the recorder, then a
        # little longer for stragglers. Publishing stops first (after a timeout the replay
        # may not have finished).
        replayer.hold = True
        while context.ok() and pacer is not None and pacer.hold(replayer, 0, log):
            executor.spin_once(timeout_sec=0.01)
        t_drain = time.monotonic() + 0.5
        while context.ok() and time.monotonic() < t_drain:
            executor.spin_once(timeout_sec=0.01)
        log(f'  replayed {replayer.published} messages in {time.monotonic() - t0:.1f} s')
        return {
            'published': replayer.published,
            'recorded': recorder.message_count if recorder is not None else None,
        }
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=context)


class _Pacer:
    """Hold a replay while more than ``limit`` messages are owed to the recorder.

    Owed is ``backlog(replayer, recorder)`` minus what was written off: when the recorder
    takes nothing new for ``STALL_S`` wall seconds while messages are owed, those are
    taken as never coming (a stopped recorder, or samples a re-evaluated controller does
    not answer, such as NaN positions) and written off with a warning, so the replay
    goes on instead of hanging (samples that are never answered cost one stall per
    ``MAX_BACKLOG`` of them).
    """

    STALL_S = 5.0

    def __init__(self, recorder, backlog) -> None:
        self.recorder, self.backlog = recorder, backlog
        self.written_off = 0
        self.count = recorder.message_count
        self.since = time.monotonic()

    def hold(self, replayer, limit: int, log) -> bool:
        now = time.monotonic()
        owed = self.backlog(replayer, self.recorder) - self.written_off
        if owed <= limit or self.recorder.message_count != self.count:
            self.count, self.since = self.recorder.message_count, now
            return owed > limit
        if now - self.since < self.STALL_S:
            return True
        log(
            f'  warning: nothing recorded for {self.STALL_S:g} s with {owed} messages owed; '
            f'taking them as lost and replaying on'
        )
        self.written_off += owed
        self.since = now
        return False
