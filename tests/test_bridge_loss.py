"""No silent loss per client: a Foxglove client that stops reading overflows its queue in
the SDK's server, and the bridge says so (a status message to the clients, a count per
client for ``diagnostics``), while a client that reads is not reported."""

import threading
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from aeropend_msgs_util.nodes.bridge_node import BridgeNode
from aeropend_msgs_util.runtime.qos import CONTROL_QOS

from foxglove_client import Client

NS = '/lossy'
TOPIC = f'{NS}/encoder'
BACKLOG = 1000
MESSAGES = 4000
FLOATS = 5000  # 40 kB a message: a paused client's socket buffers hold few


def test_a_client_that_stops_reading_is_reported_and_counted(ros_domain):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    source = rclpy.create_node('source', namespace=NS, context=ctx)
    pub = source.create_publisher(JointState, 'encoder', CONTROL_QOS)
    bridge = BridgeNode(
        context=ctx,
        namespace=NS,
        parameter_overrides=[
            rclpy.parameter.Parameter('port', value=0),
            rclpy.parameter.Parameter('backlog', value=BACKLOG),
        ],
    )
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(source)
    ex.add_node(bridge)
    spinning = threading.Thread(target=ex.spin, daemon=True)
    spinning.start()
    reader = stalled = None
    try:
        deadline = time.monotonic() + 30
        while bridge.not_served(['encoder']) and time.monotonic() < deadline:
            pub.publish(JointState(name=['pivot'], position=[0.0]))
            time.sleep(0.05)
        assert not bridge.not_served(['encoder'])
        reader = Client(bridge.url, topics=[TOPIC])
        stalled = Client(bridge.url, topics=[TOPIC])
        for c in (reader, stalled):
            assert c.wait(lambda s: TOPIC in s.subscribed and s.local_address, 30)
        assert reader.wait(lambda s: bridge.client_subscriptions == 2, 30)
        stalled.pause()
        msg = JointState(name=['pivot'], position=[0.5] * FLOATS)
        for _ in range(MESSAGES):
            pub.publish(msg)
            time.sleep(0.002)
        address = stalled.session.local_address
        # the reader is told, by a status message naming the stalled client
        assert reader.wait(
            lambda s: any(
                f'messages dropped for client {address}' in st['message'] for st in s.statuses
            ),
            30,
        ), reader.session.statuses
        counts = bridge._client_counts()
        assert counts.get(f'client {address}: outbox overflows (dropped)', 0) >= 1, counts
        assert f'client {reader.session.local_address}: outbox overflows (dropped)' not in counts
        # the stalled client, reading again, got less than the reader and is told too
        stalled.pause(False)
        assert stalled.wait(
            lambda s: any(f'client {address}' in st['message'] for st in s.statuses), 30
        )
        got = {c: len(c.session.messages.get(TOPIC, [])) for c in (reader, stalled)}
        assert got[stalled] < got[reader] - BACKLOG, got
    finally:
        for c in (reader, stalled):
            if c is not None:
                c.close()
        ex.shutdown()
        bridge.destroy_node()
        source.destroy_node()
        rclpy.try_shutdown(context=ctx)
