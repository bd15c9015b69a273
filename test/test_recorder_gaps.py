"""Blackouts in per-step topics are found from the stamps, and stored in the recorder's bag."""

from __future__ import annotations

import time
from pathlib import Path

import yaml
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure

from hydro_press_control.bag import BagReader
from hydro_press_control.bag.progress import GAPS_KEY, StampGaps
from hydro_press_control.nodes.bag_recorder import BagRecorder

MS = 1_000_000


def test_a_stream_that_stops_for_more_than_ten_periods_is_a_gap() -> None:
    gaps = StampGaps()
    stamps = [k * MS for k in range(100)] + [k * MS for k in range(400, 500)]
    found = [g for s in stamps if (g := gaps.take("/pressure", s)) is not None]
    assert [(g.after_ns, g.before_ns, g.periods) for g in found] == [(99 * MS, 400 * MS, 301)]
    # ten periods are not a gap; a repetition or a restart (stamps backwards) is none either
    quiet = StampGaps()
    for s in [0, MS, 2 * MS, 12 * MS, 12 * MS, 0, MS]:
        assert quiet.take("/pressure", s) is None
    assert quiet.count == 0


def test_the_recorder_stores_a_blackout_in_the_bag(ros_context: Context, tmp_path: Path) -> None:
    node = BagRecorder(
        context=ros_context,
        parameter_overrides=[
            Parameter("output", value=str(tmp_path / "bag")),
            Parameter("topics", value=["/pressure"]),
        ],
    )
    talker = Node("talker", context=ros_context)
    try:
        publisher = talker.create_publisher(
            FluidPressure,
            "/pressure",
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
        )
        deadline = time.monotonic() + 120.0
        while publisher.get_subscription_count() == 0:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        for k in [*range(200), *range(500, 700)]:  # 300 ms without a sample
            msg = FluidPressure()
            msg.header.stamp.sec, msg.header.stamp.nanosec = 1, k * MS
            publisher.publish(msg)
        assert publisher.wait_for_all_acked(Duration(seconds=120))
        node.close()  # drains
    finally:
        talker.destroy_node()
        node.destroy_node()
    with BagReader(tmp_path / "bag") as bag:
        stored = yaml.safe_load(bag.custom_data[GAPS_KEY])
    second = 1_000_000_000
    assert stored == [
        {
            "topic": "/pressure",
            "after_ns": second + 199 * MS,
            "before_ns": second + 500 * MS,
            "periods": 301,
        }
    ]
