"""Re-evaluation: a controller fed the encoder and reference of a recorded bag, open loop.

The recorded samples are replayed into the controller node (the real node, in the bag's
namespace), and what it *would have* commanded is recorded on
``<ns>/open_loop/torque_command`` into a bag labelled ``open_loop=true`` in its
metadata: the plant never felt these torques, so they say how two controllers differ on
the same measured data, not how either would have closed the loop.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aeropend_control.nodes import NODES
from aeropend_msgs_util.bag import BagError, BagReader
from aeropend_msgs_util.nodes.replay import replay
from aeropend_msgs_util.nodes.replay_node import clock_topics

OUTPUT = 'open_loop/torque_command'


def bag_graph(bag: str | Path) -> tuple[str, dict[str, str]]:
    """Return the bag's graph namespace and its metadata labels (custom_data).

    Raises
    ------
    BagError
        When the bag has not exactly one encoder and one reference topic.
    """
    with BagReader(bag) as reader:
        encoders = [t for t in reader.topics() if t.rsplit('/', 1)[-1] == 'encoder']
        refs = [t for t in reader.topics() if t.rsplit('/', 1)[-1] == 'reference']
        if len(encoders) != 1 or len(refs) != 1:
            raise BagError(
                f'{bag}: re-evaluation needs one encoder and one reference topic; '
                f'topics are {sorted(reader.topics())}'
            )
        labels = (reader.metadata or {}).get('custom_data') or {}
    return encoders[0].rsplit('/', 1)[0], dict(labels)


def check_settings(make, parameters: dict, controller: str) -> None:
    """Refuse, before anything runs, ``parameters`` the controller node does not take.

    rclpy ignores an override of a parameter a node does not declare; here it is an
    error (why: docs/notes/bagtools.md).

    Parameters
    ----------
    make : callable
        ``make(context)`` builds the node, as a one-item list.
    parameters : dict
        The ``--set`` parameters, name to value.
    controller : str
        The controller's name, for the message.

    Raises
    ------
    ValueError
        When a name is not one of the node's parameters (the message lists those it
        has), or the node refuses a value.
    """
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        (node,) = make(context)  # (a value the node refuses raises here, named)
        try:
            unknown = sorted(k for k in parameters if not node.has_parameter(k))
            known = sorted(
                n
                for n in node.list_parameters([], 0).names
                if not n.startswith('rig.') and n not in _NOT_SETTINGS
            )
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()
    if unknown:
        raise ValueError(
            f'--set {", ".join(unknown)}: no such parameter of the {controller} node '
            f'(it has {", ".join(known)} and rig.*)'
        )


def one_timeline(bag: str | Path) -> None:
    """Refuse a bag whose encoder stamps hold several timelines (a plant restarted).

    A replay publishes in log-time order, and a sim-time recorder's log times went back
    with the stamps: the controller would be fed the runs interleaved, start over
    hundreds of times, and its commands be compared with the wrong run's (a by-hand bag
    with one plant restart gave 622 start-overs, minutes of stalls and exit 0).

    Raises
    ------
    BagError
        Naming how many timelines, where each is, and what to do instead.
    """
    from .analysis import load_series

    series = load_series(bag)
    if series.timelines > 1:
        raise BagError(
            f'{bag}: cannot re-evaluate a bag of {series.timelines} timelines (the '
            f'stamps went back: a plant restarted or a replay looped; '
            f'{"; ".join(series.timeline_spans)}): '
            f'a replay goes by log time, which went back too, and would feed the '
            f'controller the runs interleaved; re-evaluate a bag of one run '
            f'(`aeropend metrics` measures the last timeline)'
        )


#: parameters every node has that are no setting of the controller
_NOT_SETTINGS = ('use_sim_time', 'start_type_description_service')


def reevaluate(
    bag: str | Path,
    controller: str,
    out_dir: str | Path,
    *,
    rig: str | None = None,
    parameters: dict | None = None,
    rate: float = 1.0,
    log=print,
) -> Path:
    """Replay encoder and reference of ``bag`` into ``controller``; return the new bag.

    Parameters
    ----------
    bag : str or Path
        The recorded run.
    controller : {'hinf', 'switched'}
        The controller node to feed, in lockstep, without bumpless tracking or
        anti-windup (open loop, nothing was applied).
    out_dir : str or Path
        The new bag is ``out_dir/bag``.
    rig : str, optional
        The rig, by default the bag's ``custom_data`` ``rig``.
    parameters : dict, optional
        Parameters of the controller node, checked first (:func:`check_settings`).
    rate : float, optional
        Replay speed, as ``aeropend replay --rate``.
    log : callable, optional
        Where progress lines go.

    Returns
    -------
    Path
        The bag of the would-be commands, on ``<ns>/open_loop/torque_command``.

    Raises
    ------
    ValueError
        When ``controller`` or a parameter is not one of the node's.
    BagError
        When the bag does not say its rig and none is given, has not one encoder
        and one reference topic, or holds several timelines (:func:`one_timeline`).
    """
    import importlib

    from rclpy.parameter import Parameter

    if controller not in ('hinf', 'switched'):
        raise ValueError(f"controller must be 'hinf' or 'switched', got {controller!r}")
    ns, labels = bag_graph(bag)
    one_timeline(bag)
    rig = rig or labels.get('rig')
    if not rig:
        raise BagError(
            f'{bag}: the bag does not say which rig it is (no custom_data rig=); give one'
        )
    out = Path(out_dir) / 'bag'
    _, _, module, cls = NODES[controller]
    node_cls = getattr(importlib.import_module(module), cls)
    # lockstep: pair each recorded sample with its reference by stamp, as recorded; open
    # loop, nothing was applied: no bumpless tracking, no anti-windup
    overrides = {
        'rig.name': rig,
        'use_sim_time': True,
        'output_topic': OUTPUT,
        'mode': 'lockstep',
        'bumpless': False,
        'anti_windup': False,
        **(parameters or {}),
    }
    with BagReader(bag) as reader:
        clocks = clock_topics(reader.topics())[:1]
    remap = ['--ros-args', '-r', f'/clock:={clocks[0]}'] if clocks else []

    def make(context):
        return [
            node_cls(
                context=context,
                namespace=ns,
                cli_args=remap,
                parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
            )
        ]

    if parameters:
        check_settings(make, parameters, controller)

    topics = [f'{ns}/encoder', f'{ns}/reference'] + clocks
    replay(
        bag,
        rate=rate,
        topics=topics,
        record=out,
        record_topics=[f'{ns}/{OUTPUT}'],
        custom_data={
            'open_loop': 'true',
            'source_bag': str(bag),
            'controller': controller,
            'rig': rig,
        },
        extra_nodes=make,
        # one answer per encoder sample: pace on the encoder samples not yet answered
        backlog=lambda rep, rec: rep.published_on[f'{ns}/encoder'] - rec.message_count,
        log=log,
    )
    return out


def open_loop_comparison(reevaluated: str | Path, source: str | Path | None = None) -> dict:
    """Compare a re-evaluation's commands with the run they were fed from.

    ``reevaluated``: a bag :func:`reevaluate` wrote (``open_loop: true``); ``source``:
    the bag it replayed (default: its ``source_bag`` label). On the stamps both have,
    the re-evaluated command against the recorded ``torque_command`` (what drove the
    motor): ``compared``, ``max_abs_difference`` and ``rms_difference`` [N m]; and what
    is left out of it, in ``warnings``: encoder samples the controller did not answer,
    recorded commands with no re-evaluated one (and the reverse), a source that is gone.
    ``reevaluated_commands``, ``peak_torque`` are the re-evaluation's own.
    """
    from .analysis import load_series

    with BagReader(reevaluated) as reader:
        labels = reader.custom_data()
        topics = [t for t in reader.topics() if t.endswith('/' + OUTPUT)]
    if labels.get('open_loop') != 'true' or len(topics) != 1:
        raise BagError(
            f'{reevaluated}: not a re-evaluation (no open_loop label and one {OUTPUT} topic)'
        )
    ns = topics[0][: -len(OUTPUT) - 1]
    new = load_series(reevaluated, namespace=ns or '/')[OUTPUT]
    out = {
        'kind': 'open_loop',
        'controller': labels.get('controller'),
        'source_bag': str(source or labels.get('source_bag')),
        'reevaluated_commands': int(len(new.t)),
        'peak_torque': float(np.max(np.abs(new.v))) if len(new.t) else None,
        'warnings': [
            'open loop: the plant never felt these torques, so there is no '
            'response to measure, only commands to compare with the run '
            '(`aeropend metrics` on the source bag measures the run itself)'
        ],
    }
    source = source or labels.get('source_bag')
    if not source or not Path(source).exists():
        out['warnings'].append(
            f'the source bag {source!r} is not there: no comparison with the recorded commands'
        )
        return out
    src = load_series(source)
    out['warnings'] += src.left_out
    recorded = src.get('torque_command')
    if recorded is None or not len(recorded.t):
        out['warnings'].append(f'{source}: no torque_command recorded: nothing to compare')
        return out
    _, i, j = np.intersect1d(recorded.t, new.t, assume_unique=False, return_indices=True)
    diff = new.v[j] - recorded.v[i]
    out.update(
        compared=int(len(i)),
        max_abs_difference=float(np.max(np.abs(diff))) if len(i) else None,
        rms_difference=float(np.sqrt(np.mean(diff**2))) if len(i) else None,
    )
    unanswered = int(len(src['encoder'].t) - np.isin(src['encoder'].t, new.t).sum())
    if unanswered:
        out['warnings'].append(
            f'{unanswered} of the {len(src["encoder"].t)} encoder '
            f'samples got no re-evaluated command (left out)'
        )
    if len(recorded.t) - len(i):
        out['warnings'].append(
            f'{len(recorded.t) - len(i)} recorded commands have no '
            f're-evaluated one at their stamp (left out of the comparison)'
        )
    if len(new.t) - len(j):
        out['warnings'].append(
            f'{len(new.t) - len(j)} re-evaluated commands have no '
            f'recorded one at their stamp (left out of the comparison)'
        )
    return out
