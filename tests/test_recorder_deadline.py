"""Issue 25 item 5: a SIGKILLed recorder lost 0.725 s on a loaded machine, where its
flush timer fired late while the executor worked through a backlog. The write that
finds the wall-clock deadline (FLUSH_PERIOD_S) passed completes the chunk itself: what
is on disk then lags the recording by at most that, whatever the timer does."""

import shutil
import time
from types import SimpleNamespace

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from aeropend_msgs_util.bag import BagReader
from aeropend_msgs_util.nodes import recorder_node
from aeropend_msgs_util.nodes.recorder_node import FLUSH_PERIOD_S, Recorder
from aeropend_msgs_util.runtime.messages import joint_state

from inprocess import local_context, spin_until


def on_disk(bag, copy) -> int:
    """Messages a SIGKILL now would leave: those in complete chunks of the file as it is."""
    shutil.rmtree(copy, ignore_errors=True)
    shutil.copytree(bag, copy)
    with BagReader(copy) as reader:
        assert reader.unfinished
        return reader.message_count


def test_a_late_flush_timer_does_not_hold_back_the_chunks(tmp_path, monkeypatch):
    wall = [1000.0]
    monkeypatch.setattr(
        recorder_node, 'time', SimpleNamespace(monotonic=lambda: wall[0], time_ns=time.time_ns)
    )
    ctx = local_context()
    executor = SingleThreadedExecutor(context=ctx)
    talker = rclpy.create_node('talker', context=ctx)
    recorder = Recorder(
        context=ctx,
        parameter_overrides=[
            Parameter('bag_dir', value=str(tmp_path / 'bag')),
            Parameter('topics', value=['/encoder']),
        ],
    )
    recorder._flush_timer.cancel()  # a timer that never gets its turn
    try:
        pub = talker.create_publisher(JointState, '/encoder', 100)
        for n in (talker, recorder):
            executor.add_node(n)
        spin_until(executor, lambda: recorder.matched(['/encoder']), 'the match')
        for k in range(10):  # within the deadline: still in the open chunk
            pub.publish(joint_state(k * 1_000_000, position=[0.01 * k]))
            spin_until(executor, lambda k=k: recorder.message_count == k + 1, 'recorded')
        assert on_disk(tmp_path / 'bag', tmp_path / 'copy') == 0
        wall[0] += FLUSH_PERIOD_S  # the deadline passes: the next write ends the chunk
        pub.publish(joint_state(10_000_000, position=[0.1]))
        spin_until(executor, lambda: recorder.message_count == 11, 'recorded')
        assert on_disk(tmp_path / 'bag', tmp_path / 'copy') == 11
        for k in range(11, 20):
            pub.publish(joint_state(k * 1_000_000, position=[0.01 * k]))
            spin_until(executor, lambda k=k: recorder.message_count == k + 1, 'recorded')
        assert on_disk(tmp_path / 'bag', tmp_path / 'copy') == 11  # not before the next
    finally:
        recorder.destroy_node()
        talker.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)
