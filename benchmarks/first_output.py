"""Time to first output of each node: wall seconds from the start of its process (the
installed executable, as ``ros2 run`` starts it) to its first message on its output
topic, with the inputs it needs already flowing, on a quiet machine and a loaded one.

    python benchmarks/first_output.py [--quick] [--json]     (also part of aeropend bench)

A restarted hinf took 5-24 s on a loaded machine before its first command (issue 26): the
rod falls for that long. Each node is fed by this process (a 250 Hz sim clock, encoder,
reference and commands, stamped alike), one node at a time; ``loaded`` runs one CPU-bound
process per core beside it. A figure is the median of the runs; a node that says nothing
within ``TIMEOUT_S`` is reported as None. The figures include Fast DDS matching the
node's endpoints with this process's (a user's node meets the graph's the same way); the
recorder's is its first diagnostics counting a written message (once a second: up to a
second late). Prints figures, asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RATE_HZ = 250.0
TIMEOUT_S = 120.0
#: node -> (its parameters, topics fed to it, its output topic)
NODES = {
    'plant': ({'rate_hz': RATE_HZ}, (), '/encoder'),
    'motor': ({}, ('/clock', '/torque_command'), '/applied_torque'),
    'reference': ({}, ('/clock',), '/reference'),
    'hinf': (
        {'rate_hz': RATE_HZ, 'design': 'published'},
        ('/encoder', '/reference'),
        '/torque_command',
    ),
    'hinf integral': (
        {'rate_hz': RATE_HZ, 'design': 'integral'},
        ('/encoder', '/reference'),
        '/torque_command',
    ),
    'switched': (
        {'rate_hz': RATE_HZ, 'theta0': math.pi},
        ('/encoder', '/reference'),
        '/torque_command',
    ),
    'selector': ({}, ('/hinf/torque_command',), '/torque_command'),
    'viz': ({}, ('/encoder', '/reference'), '/markers'),
    # (the first message it wrote, from its diagnostics; it logs by /clock: fed too)
    'recorder': ({'topics': ['/encoder', '/clock']}, ('/clock', '/encoder'), None),
}


class _Feeder:
    """Publishes the inputs of one node at RATE_HZ of sim time and notes when the first
    message on its output comes."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('first_output_feeder', context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    def measure(self, graph, name: str, fed: tuple[str, ...], output: str | None) -> float | None:
        """Seconds from the start of node ``name``'s process (``graph``: a ByHandGraph) to
        its first output."""
        from diagnostic_msgs.msg import DiagnosticArray
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        from aeropend_msgs_util.runtime.messages import ClockSample, JointSample
        from aeropend_msgs_util.runtime.qos import CLOCK_QOS, CONTROL_QOS

        first: list[float] = []
        node = self.node
        if output is None:  # the recorder: the first message it says it wrote

            def on_diagnostics(msg):
                for status in msg.status:
                    if status.name == '/recorder' and any(
                        kv.key == 'messages' and kv.value not in ('0', '') for kv in status.values
                    ):
                        first.append(time.monotonic())

            sub = node.create_subscription(
                DiagnosticArray, '/diagnostics', on_diagnostics, CONTROL_QOS
            )
        else:
            msg_type = ({'/markers': _marker_array()}).get(output, JointState)
            sub = node.create_subscription(
                msg_type, output, lambda msg: first.append(time.monotonic()), CONTROL_QOS
            )
        pubs = {
            t: node.create_publisher(
                Clock if t == '/clock' else JointState,
                t,
                CLOCK_QOS if t == '/clock' else CONTROL_QOS,
            )
            for t in fed
        }
        joint = {
            '/encoder': (JointSample(), 0.1),
            '/reference': (JointSample(), 0.5),
            '/torque_command': (JointSample(field='effort'), 0.0),
            '/hinf/torque_command': (JointSample(field='effort'), 0.0),
        }
        tick = ClockSample()
        k = [0]
        dt_ns = int(1e9 / RATE_HZ)

        alive = [True]  # (an EventsExecutor may run a tick queued before the timer went)

        def publish():
            if not alive[0]:
                return
            ns = k[0] * dt_ns
            k[0] += 1
            for topic, pub in pubs.items():
                if topic == '/clock':
                    pub.publish(tick.fill(ns))
                else:
                    sample, value = joint[topic]
                    pub.publish(sample.fill(ns, value))

        timer = node.create_timer(1.0 / RATE_HZ, publish)
        try:
            t0 = time.monotonic()
            graph.start(name)
            try:
                while not first and time.monotonic() - t0 < TIMEOUT_S and graph.alive(name):
                    self.executor.spin_once(timeout_sec=0.002)
                return first[0] - t0 if first else None
            finally:
                graph.interrupt([name], timeout=20.0)
        finally:
            alive[0] = False
            node.destroy_timer(timer)
            node.destroy_subscription(sub)
            for pub in pubs.values():
                node.destroy_publisher(pub)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _marker_array():
    from visualization_msgs.msg import MarkerArray

    return MarkerArray


def _load(on: bool) -> list[subprocess.Popen]:
    """One CPU-bound process per core (the loaded machine), or none."""
    if not on:
        return []
    return [
        subprocess.Popen([sys.executable, '-c', 'while True: pass'])
        for _ in range(os.cpu_count() or 2)
    ]


def measure(domain: int, repeats: int = 1, nodes=tuple(NODES)) -> dict:
    """``{'quiet': {node: s}, 'loaded': {node: s}}`` (medians; None: no output), with the
    load average at the start of each half."""
    from aeropend_bringup.byhand import ByHandGraph

    out: dict = {}
    feeder = _Feeder(domain)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            graph = ByHandGraph(
                Path(tmp) / 'logs',
                {},
                {'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'},
            )
            for condition in ('quiet', 'loaded'):
                hogs = _load(condition == 'loaded')
                try:
                    time.sleep(1.0 if hogs else 0.0)
                    figures = {'load_average': round(os.getloadavg()[0], 2)}
                    for name in nodes:
                        params, fed, output = NODES[name]
                        node = name.split()[0]  # ('hinf integral': hinf, other params)
                        runs = []
                        for k in range(repeats):
                            graph.params[node] = dict(params)
                            if node == 'recorder':
                                graph.params[node]['bag_dir'] = str(
                                    Path(tmp) / f'bag-{condition}-{k}'
                                )
                            runs.append(feeder.measure(graph, node, fed, output))
                        got = [r for r in runs if r is not None]
                        figures[name] = (
                            round(statistics.median(got), 2) if len(got) == len(runs) else None
                        )
                    out[condition] = figures
                finally:
                    for h in hogs:
                        h.kill()
                        h.wait()
                print(
                    f'time to first output, {condition} (load {figures["load_average"]}) [s]: '
                    + ', '.join(f'{k} {v}' for k, v in figures.items() if k != 'load_average')
                )
            graph.close()
    finally:
        feeder.close()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--quick', action='store_true', help='one run per node (default 3)')
    ap.add_argument('--json', action='store_true', help='the JSON line only')
    ap.add_argument(
        '--nodes', nargs='+', choices=list(NODES), default=list(NODES), help='only these nodes'
    )
    args = ap.parse_args(argv)
    from aeropend_msgs_util.runtime.isolation import claim_domain

    if args.json:
        sys.stdout = open(os.devnull, 'w')
    result = measure(claim_domain(), 1 if args.quick else 3, args.nodes)
    sys.stdout = sys.__stdout__
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
