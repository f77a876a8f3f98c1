"""The scenario supervisor: the runner's own node that brings a graph up and follows it.

It starts the graph's loop, follows it to the scenario's duration and lets the recorder
drain.

Its states (:class:`SupervisorState`), in order:

- DISCOVERING: waiting until every node is up and the recorder subscribes to every
  topic; a graph stuck on the same missing piece fails, one that keeps growing is waited
  for;
- SETTLING: waiting until every endpoint has matched its peers (the executables report
  their matches), then unpausing the plant;
- RUNNING: following /clock to the duration; a clock that stops is a stall;
- DRAINING: the duration is reached; the motor's answer to the last step has gone out
  and the recorder gets a moment more;
- DONE.

At any state but DRAINING, a node or publisher on the run's names that is not the run's
stops it.
"""

from __future__ import annotations

import enum
import json
import os
import time
from collections.abc import Callable

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from aeropend_msgs_util.cdr import PIVOT, decode_clock, joint_value
from aeropend_msgs_util.runtime.matching import MATCHED_TOPIC, compatible
from aeropend_msgs_util.runtime.qos import CLOCK_QOS, CONTROL_QOS, LATCHED_QOS

from .model import Scenario


class SupervisorState(enum.Enum):
    """Where a supervised run is; it only moves forward."""

    DISCOVERING = 'discovering'
    SETTLING = 'settling'
    RUNNING = 'running'
    DRAINING = 'draining'
    DONE = 'done'


class Supervisor:
    """Drives a scenario's graph from a node of its own; used by both run modes.

    Parameters
    ----------
    node : rclpy.node.Node
        The supervisor's node, in the scenario's namespace (the caller spins it).
    scenario : Scenario
    mode : str
        One of :data:`~.model.MODES`.
    discovery_timeout : float
        Seconds the graph may stay stuck on one missing piece (or on an unmatched
        endpoint); five times that in all.
    stall_timeout : float
        Seconds without /clock that are a stalled simulation.
    drain_time : float
        Seconds the recorder gets after the last step's answer.
    match_reports : bool
        The graph runs as executables, each reporting what its endpoints matched
        (``aeropend_msgs_util.runtime.matching``); the loop starts only once every endpoint the
        graph shows is matched. In one process matching is synchronous: without reports a
        short settle suffices.
    hold : callable
        What the start still waits for besides the graph (a live client), or None.
    clock : callable
        Monotonic seconds (a test's own).
    plant_parameters : rclpy.parameter_client.AsyncParameterClient, optional
        The plant's parameter client, which unpauses it (default: one on ``node``; a
        test passes its own).

    Attributes
    ----------
    state : SupervisorState
    error : str or None
        Why the run is over before its end, once :meth:`step` says it is.
    missing : str or None
        What the graph still lacks, while discovering.
    loop_wall : list
        Wall times (``clock``) of the first and the last step of the loop: its speed,
        start-up and analysis excluded (``aeropend bench``).
    """

    def __init__(
        self,
        node: Node,
        scenario: Scenario,
        mode: str,
        *,
        discovery_timeout: float = 60.0,
        stall_timeout: float = 30.0,
        drain_time: float = 1.0,
        match_reports: bool = True,
        hold: Callable[[], str | None] = lambda: None,
        clock: Callable[[], float] = time.monotonic,
        plant_parameters: AsyncParameterClient | None = None,
    ):
        self.node, self.scenario, self.mode = node, scenario, mode
        self.hold = hold
        self.clock = clock
        self.members = scenario.graph + ['recorder']
        self.reports: dict[str, dict] | None = {} if match_reports else None
        if match_reports:
            for name in self.members:
                node.create_subscription(
                    String,
                    f'{scenario.namespace}/{name}/{MATCHED_TOPIC}',
                    lambda msg, n=name: self.reports.__setitem__(n, json.loads(msg.data)),
                    LATCHED_QOS,
                )
        self.params = plant_parameters or AsyncParameterClient(node, f'{scenario.namespace}/plant')
        self.clock_ns = -1
        self.end_ns = int(round(scenario.duration * 1e9))
        self.discovery_timeout, self.stall_timeout = discovery_timeout, stall_timeout
        self.drain_time = drain_time
        self.state = SupervisorState.DISCOVERING
        self.t_state = self.clock()
        self.missing: str | None = ''
        self.t_discovered = self.t_state  # when the missing piece last changed
        self.t_progress = self.clock()
        self.unpause_future = None
        self.error: str | None = None
        self.t_checked = 0.0
        self.loop_wall: list[float | None] = [None, None]

        def on_clock(data):
            self.clock_ns = decode_clock(data)
            self.t_progress = self.clock()
            if self.loop_wall[0] is None:
                self.loop_wall[0] = self.t_progress
            if self.clock_ns >= self.end_ns and self.loop_wall[1] is None:
                self.loop_wall[1] = self.t_progress

        node.create_subscription(Clock, scenario.clock_topic, on_clock, CLOCK_QOS, raw=True)

        # The last message of a step is the motor's answer: the run is over only once the
        # one for the final step has gone out (then the recorder gets a moment more).
        self.applied_ns = -1

        # (raw: the supervisor must not slow the loop it watches)
        def on_applied(data):
            self.applied_ns = max(self.applied_ns, joint_value(data, PIVOT, 'effort')[0])

        node.create_subscription(JointState, 'applied_torque', on_applied, CONTROL_QOS, raw=True)

    def _intruder(self) -> str | None:
        """Name a node or publisher on this run's names that is not this run's, or None.

        Another run of the same scenario on this domain, a stray ``ros2 topic pub``: it
        would silently mix its samples into this run; the run stops instead.
        """
        ns = self.scenario.namespace
        names = [(n, s) for n, s in self.node.get_node_names_and_namespaces() if s == ns]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            return (
                f'two nodes named {ns}/{twice[0][0]} on ROS_DOMAIN_ID '
                f'{os.environ.get("ROS_DOMAIN_ID", "0")}: another run of '
                f'{self.scenario.name} shares this domain (run one at a time, or give '
                f'each its own ROS_DOMAIN_ID)'
            )
        members = set(self.members) | {self.node.get_name()}
        for topic in self.scenario.topics():
            for info in self.node.get_publishers_info_by_topic(topic):
                if info.node_name == '_NODE_NAME_UNKNOWN_':
                    continue  # a participant whose node names are not discovered yet
                if info.node_namespace != ns or info.node_name not in members:
                    return (
                        f'a foreign publisher on {topic}: node '
                        f'{info.node_namespace.rstrip("/")}/{info.node_name} is not part of '
                        f'this run'
                    )
        return None

    def _graph_ready(self) -> str | None:
        """Name what is still missing from the graph, or return None."""
        ns = self.scenario.namespace
        present = {(n, s) for n, s in self.node.get_node_names_and_namespaces()}
        for name in self.scenario.graph + ['recorder']:
            if (name, ns) not in present:
                return f'node {ns}/{name}'
        for topic in self.scenario.topics():
            if not self.node.get_publishers_info_by_topic(topic):
                return f'a publisher on {topic}'
            subs = self.node.get_subscriptions_info_by_topic(topic)
            # (not rclpy's own best-effort /clock subscription of the sim-time recorder:
            # the recording one is reliable, as the plant publishes /clock)
            if not any(
                s.node_name == 'recorder'
                and s.node_namespace == ns
                and s.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                for s in subs
            ):
                return f'the recorder on {topic}'
        return None

    def _unmatched(self) -> str | None:
        """Name an endpoint that has not matched every compatible peer, or return None.

        Every peer the graph shows, from the reports of the nodes themselves.
        """
        ns = self.scenario.namespace

        def ours(infos):
            return [i for i in infos if i.node_namespace == ns and i.node_name in self.members]

        for topic in self.scenario.topics():
            pubs = ours(self.node.get_publishers_info_by_topic(topic))
            subs = ours(self.node.get_subscriptions_info_by_topic(topic))
            for mine, peers, kind, what in (
                (pubs, subs, 'pub', 'readers'),
                (subs, pubs, 'sub', 'writers'),
            ):
                for e in mine:
                    want = sum(
                        1
                        for p in peers
                        if (
                            compatible(e.qos_profile, p.qos_profile)
                            if kind == 'pub'
                            else compatible(p.qos_profile, e.qos_profile)
                        )
                    )
                    have = self.reports.get(e.node_name, {}).get(kind, {}).get(topic)
                    if have is None or have < want:
                        return f'{e.node_name} on {topic}: {have or 0} of {want} {what} matched'
        return None

    def step(self) -> bool:
        """Advance the state machine.

        Returns
        -------
        bool
            True once the run is over: done, or failed (``error`` says why).
        """
        now = self.clock()
        waited = now - self.t_state
        if now - self.t_checked > 0.5 and self.state is not SupervisorState.DRAINING:
            self.t_checked = now
            intruder = self._intruder()
            if intruder is not None:
                self.error = intruder
                return True
        return self._STEPS[self.state](self, now, waited)

    def _discovering(self, now: float, waited: float) -> bool:
        missing = self._graph_ready()
        if missing != self.missing:
            self.missing, self.t_discovered = missing, now
        if missing is None:
            self._enter(SupervisorState.SETTLING)
        elif (
            now - self.t_discovered > self.discovery_timeout or waited > 5 * self.discovery_timeout
        ):
            # Slow start-ups on a loaded machine keep making progress (another node,
            # another topic): only a graph stuck on the same missing piece fails.
            self.error = f'graph not ready after {waited:.0f} s: no {missing}'
            return True
        return False

    def _settling(self, now: float, waited: float) -> bool:
        if self.reports is None:
            if waited <= 0.5:  # one process: matching is synchronous; a moment
                return False
        else:
            # Discovery is not simultaneous across processes: start only once every
            # endpoint has matched its peers, or a lost step-0 sample stalls the loop.
            unmatched = self._unmatched()
            if unmatched is not None:
                if waited > self.discovery_timeout:
                    self.error = f'graph not matched after {waited:.0f} s: {unmatched}'
                    return True
                return False
        if not self.params.wait_for_services(timeout_sec=0.0):
            return False
        if self.hold() is not None:  # (a user's client: no timeout)
            return False
        self.unpause_future = self.params.set_parameters([Parameter('paused', value=False)])
        self._enter(SupervisorState.RUNNING)
        self.t_progress = now
        return False

    def _running(self, now: float, waited: float) -> bool:
        if self.clock_ns >= self.end_ns:
            self._enter(SupervisorState.DRAINING)
        elif now - self.t_progress > self.stall_timeout:
            self.error = (
                f'simulation stalled at t = {max(self.clock_ns, 0) / 1e9:g} s '
                f'(no /clock for {now - self.t_progress:.0f} s)'
            )
            return True
        return False

    def _draining(self, now: float, waited: float) -> bool:
        if (self.applied_ns >= self.end_ns and waited > self.drain_time) or (
            waited > self.drain_time + 10.0
        ):
            self._enter(SupervisorState.DONE)
            return True
        return False

    def _done(self, now: float, waited: float) -> bool:
        return False

    #: what :meth:`step` does in each state
    _STEPS = {
        SupervisorState.DISCOVERING: _discovering,
        SupervisorState.SETTLING: _settling,
        SupervisorState.RUNNING: _running,
        SupervisorState.DRAINING: _draining,
        SupervisorState.DONE: _done,
    }

    def _enter(self, state: SupervisorState) -> None:
        self.state, self.t_state = state, self.clock()
