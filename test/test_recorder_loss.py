"""A recorder that cannot keep up counts exactly what it lost, says so, and stores it in the bag.

The publisher keeps a history of one sample (as a driver with ``KEEP_LAST 1`` would); the
recorder is frozen (SIGSTOP) while 20000 samples go out, so all but the newest are overwritten
before it can take them.  A loss is seen as a gap in the publication sequence numbers before the
next sample taken (a loss at the very end of a recording, with no sample after it, is not).
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import yaml
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.bag import BagReader
from hydro_press_control.bag.progress import LOST_KEY, Progress, decode_progress
from hydro_press_control.bag.recorder_process import RecorderProcess


def _pressure(k: int) -> FluidPressure:
    msg = FluidPressure()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1, k * 1_000_000
    msg.fluid_pressure = float(k)
    return msg


def test_a_recorder_that_falls_behind_counts_its_losses(
    ros_context: Context, tmp_path: Path
) -> None:
    n = 20000  # more than the shared-memory port of the frozen reader holds
    talker = Node("talker", context=ros_context)
    progress: list[Progress] = []
    talker.create_subscription(
        JointState,
        topics.RECORDER_PROGRESS,
        lambda data: progress.append(decode_progress(data)),
        10,
        raw=True,
    )
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(talker)
    try:
        pressure = talker.create_publisher(
            FluidPressure, "pressure", QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        )
        with RecorderProcess(tmp_path / "bag", topics=["/pressure"]) as process:
            process.wait_until_subscribed(talker, ["/pressure"])
            deadline = time.monotonic() + 120.0
            while pressure.get_subscription_count() == 0:
                assert time.monotonic() < deadline
                time.sleep(0.02)
            pressure.publish(_pressure(0))
            # the recorder has written the first sample (its recorder_progress says so): a
            # loss can only be seen as a gap after a sample taken
            deadline = time.monotonic() + 120.0
            while not progress or progress[-1].written < 1:
                assert time.monotonic() < deadline, process.log()
                executor.spin_once(timeout_sec=0.05)
            process.pause()
            try:
                for k in range(1, n + 1):
                    pressure.publish(_pressure(k))
            finally:
                process.resume()
            # a loss shows as a gap before the next sample taken: send more until it does
            published = n + 1
            deadline = time.monotonic() + 120.0
            while not progress[-1].lost:
                assert time.monotonic() < deadline, process.log()
                pressure.publish(_pressure(published))
                published += 1
                executor.spin_once(timeout_sec=0.1)
            assert pressure.wait_for_all_acked(Duration(seconds=120))
            assert process.stop(signal.SIGINT) == 0, process.log()
    finally:
        executor.remove_node(talker)
        executor.shutdown()
        talker.destroy_node()
    with BagReader(tmp_path / "bag") as bag:
        values = [m.data for m in bag.messages(["/pressure"])]
        lost = yaml.safe_load(bag.custom_data[LOST_KEY])
    received = len(values)
    assert received < published  # the frozen recorder did lose samples
    assert lost == {"/pressure": published - received}, process.log()  # counted exactly those
    log = process.log()
    assert f"lost: /pressure {published - received}" in log
    assert "message(s) lost before this one" in log
