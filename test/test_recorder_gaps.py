"""Blackouts in per-step topics are found from the stamps, and stored in the recorder's bag."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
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


def test_a_stream_that_stops_for_more_than_twenty_periods_is_a_gap() -> None:
    gaps = StampGaps()
    stamps = [k * MS for k in range(100)] + [k * MS for k in range(400, 500)]
    found = [g for s in stamps if (g := gaps.take("/pressure", s)) is not None]
    assert [(g.after_ns, g.before_ns, g.periods) for g in found] == [(99 * MS, 400 * MS, 301)]
    assert gaps.period_ns("/pressure") == MS
    # twenty periods are not a gap; a repetition or a restart (stamps backwards) is none either
    quiet = StampGaps()
    stamps = [k * MS for k in range(20)] + [39 * MS, 39 * MS, 0, MS]
    for s in stamps:
        assert quiet.take("/pressure", s) is None
    assert quiet.count == 0
    with pytest.raises(ValueError, match="gap periods must be > 1, not 1"):
        StampGaps(1)


def realtime_stamps(rng: np.random.Generator, seconds: float, start_ns: int = 0) -> list[int]:
    """Stamps of a realtime 1 kHz topic on a loaded computer: jitter of +-0.4 ms, 2 % of the
    steps skipped (in runs of up to 8), and 1 % answered twice 1 ns apart (a safe-state
    command stamped just after the measurement's answer)."""
    stamps = []
    k = 0
    while k < seconds * 1000:
        stamp = start_ns + k * MS + int(rng.uniform(-0.4, 0.4) * MS)
        stamps.append(stamp)
        if rng.random() < 0.01:
            stamps.append(stamp + 1)
        k += 1 + (int(rng.integers(1, 9)) if rng.random() < 0.02 else 0)
    return stamps


def test_realtime_jitter_skips_and_close_pairs_are_no_gap_but_a_blackout_is() -> None:
    """The period is learned per topic (a 2 ms topic next to a 1 ms one), robust to a healthy
    realtime run's jitter; a 300 ms blackout is found, once, with its length in periods."""
    rng = np.random.default_rng(7)
    gaps = StampGaps()
    healthy = realtime_stamps(rng, 10.0)
    for s in healthy:
        assert gaps.take("/pressure", s) is None
    for k in range(5000):
        assert gaps.take("/slow", k * 2 * MS + int(rng.uniform(-0.5, 0.5) * MS)) is None
    assert gaps.count == 0
    assert gaps.period_ns("/pressure") == pytest.approx(MS, rel=0.1)
    assert gaps.period_ns("/slow") == pytest.approx(2 * MS, rel=0.1)
    before = realtime_stamps(rng, 2.0, start_ns=healthy[-1] + MS)
    after = realtime_stamps(rng, 2.0, start_ns=before[-1] + 300 * MS)
    found = [g for s in [*before, *after] if (g := gaps.take("/pressure", s)) is not None]
    assert len(found) == 1 and gaps.count == 1
    assert (found[0].after_ns, found[0].before_ns) == (before[-1], after[0])
    assert 270 <= found[0].periods <= 330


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
