"""A recorder on a full disk (issue 25, item 6): it keeps what it has (a readable bag),
says so in one line and with ERROR on diagnostics, counts what it no longer writes, and
stops its executable non-zero, where it died with a traceback in a timer callback and
left the graph running unrecorded.

The full disk is a fake one: the bag writer's ``write`` raises ``OSError(ENOSPC)`` once
the first messages are on disk (RLIMIT_FSIZE gives EFBIG, not ENOSPC, and a tmpfs of
its own needs root)."""

import errno
import os
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from aeropend_msgs_util.bag import BagReader
from aeropend_msgs_util.nodes.recorder_node import Recorder
from aeropend_msgs_util.runtime.messages import joint_state
from aeropend_msgs_util.runtime.status import ERROR, OK, WARN

from inprocess import local_context, spin_until


def test_a_full_disk_stops_the_recorder_with_a_readable_bag(tmp_path):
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
    try:
        pub = talker.create_publisher(JointState, '/encoder', 10)
        for n in (talker, recorder):
            executor.add_node(n)
        spin_until(executor, lambda: recorder.matched(['/encoder']), 'the match')
        for k in range(20):
            pub.publish(joint_state(k * 1_000_000, position=[0.01 * k]))
            spin_until(executor, lambda: recorder.message_count == k + 1, 'recorded')
        recorder.flush()  # these 20 are in a complete chunk on disk
        assert recorder.diagnostics.status().level == OK

        def full(*args, **kwargs):
            raise OSError(errno.ENOSPC, 'No space left on device', str(recorder.bag_path))

        recorder._bag.write = full
        for k in range(20, 30):
            pub.publish(joint_state(k * 1_000_000, position=[0.01 * k]))
        deadline = time.monotonic() + 10
        while getattr(recorder, 'dropped', 0) < 10:  # (without the fix: the OSError escapes)
            assert time.monotonic() < deadline, recorder.dropped
            executor.spin_once(timeout_sec=0.02)
        recorder.flush()  # (nothing to flush any more: no second failure)
        assert recorder.failed  # spin.run_nodes stops on it and exits 1
        assert 'No space left on device' in recorder.write_error
        status = recorder.diagnostics.status()
        assert status.level == ERROR and 'recording stopped' in status.message
        assert {v.key: v.value for v in status.values}['not written (write failed)'] == '10'
    finally:
        recorder.destroy_node()
        talker.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=ctx)
    with BagReader(tmp_path / 'bag') as reader:  # unfinished, and read as such
        got = [m.log_time_ns for m in reader.messages(['/encoder'])]
    assert len(got) == 20


def test_the_recorder_warns_before_the_disk_is_full(tmp_path):
    """Issue 25 item 6: the recorder warns (diagnostics WARN, one log line) while the free
    space where the bag is written is under ``min_free_mb``; 0 never warns; a bad
    threshold is refused before a bag is created."""
    ctx = local_context()
    free_mb = os.statvfs(tmp_path).f_bavail * os.statvfs(tmp_path).f_frsize / 1e6
    made = []
    try:
        for name, threshold, level in (
            ('over', free_mb * 10 + 1e6, WARN),  # more than this disk has free
            ('never', 0.0, OK),
            ('under', max(free_mb / 10, 1e-3), OK),
        ):
            recorder = Recorder(
                context=ctx,
                parameter_overrides=[
                    Parameter('bag_dir', value=str(tmp_path / name)),
                    Parameter('topics', value=['/encoder']),
                    Parameter('min_free_mb', value=threshold),
                ],
            )
            made.append(recorder)
            status = recorder.diagnostics.status()
            assert status.level == level, (name, status.message)
            values = {v.key: float(v.value) for v in status.values if v.key == 'free disk [MB]'}
            assert values['free disk [MB]'] == pytest.approx(free_mb, rel=0.05, abs=50)
            if level == WARN:
                assert status.message.startswith(f'{values["free disk [MB]"]:.0f} MB free where')
                assert f'under min_free_mb {threshold:g}' in status.message
            else:
                assert status.message == ''
        for bad in (-1.0, float('nan'), float('inf')):
            with pytest.raises(ValueError, match="'min_free_mb' must be a finite number"):
                Recorder(
                    context=ctx,
                    parameter_overrides=[
                        Parameter('bag_dir', value=str(tmp_path / 'bad')),
                        Parameter('min_free_mb', value=bad),
                    ],
                )
            assert not (tmp_path / 'bad').exists()
    finally:
        for recorder in made:
            recorder.destroy_node()
        rclpy.try_shutdown(context=ctx)
