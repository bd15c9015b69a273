"""Blackouts in per-step topics are found from the stamps, and stored in the recorder's bag."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from driver_doubles import ContractDriver
from helpers import Spinner
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure

from hydro_press_control import topics
from hydro_press_control.bag import BagReader
from hydro_press_control.bag.progress import GAPS_KEY, LOST_KEY, StampGaps
from hydro_press_control.cli.analyze import analyze_bag
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.bag_recorder import BagRecorder
from hydro_press_control.nodes.in_process import overrides
from hydro_press_control.nodes.pressure_controller import PressureControllerNode
from hydro_press_control.nodes.qos import SETPOINT_PUB_QOS
from hydro_press_control.nodes.reference_governor import ReferenceGovernorNode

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


def test_a_realtime_blackout_through_the_nodes_is_marked_and_analysed(
    ros_context: Context, tmp_path: Path
) -> None:
    """A realtime driver stops both measurement topics for 300 samples during a rise: the
    recorder, beside the realtime controller and governor, marks a gap of 300 ms or more on
    each (in periods of the rate the driver really ran at: on a loaded machine in one process
    it managed 2 ms), and the analysis lists it as a blackout (the recorder lost none)."""
    driver = ContractDriver(ros_context, command_timeout_s=None)
    driver.blackout_when_rising_past(30e5, 300)
    realtime = overrides({"timing_mode": "realtime"})
    controller = PressureControllerNode(context=ros_context, parameter_overrides=realtime)
    governor = ReferenceGovernorNode(context=ros_context, parameter_overrides=realtime)
    bag_path = tmp_path / "bag"
    recording = BagRecorder(
        context=ros_context, parameter_overrides=[Parameter("output", value=str(bag_path))]
    )
    operator = Node("operator", context=ros_context)
    setpoint = operator.create_publisher(FluidPressure, topics.PRESSURE_SETPOINT, SETPOINT_PUB_QOS)
    setpoint.publish(messages.encode_pressure(time.time_ns(), 70e5))
    spinner = Spinner(ros_context, [driver, controller, governor, operator])
    # the recorder in an executor and thread of its own, as in its process (SingleThreaded)
    own = SingleThreadedExecutor(context=ros_context)
    own.add_node(recording)
    running = threading.Event()
    running.set()

    def spin_recorder() -> None:
        while running.is_set():
            own.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin_recorder, daemon=True)
    thread.start()
    try:
        assert spinner.until(lambda: driver.blackouts == 1, 120.0), "no rise past 30 bar"
        end = driver.ticks + driver.blackout_ticks
        assert spinner.until(lambda: driver.ticks >= end + 300, 120.0)
    finally:
        running.clear()
        thread.join(timeout=30.0)
        own.remove_node(recording)
        own.shutdown()
        recording.destroy_node()  # drains and closes the bag
        spinner.destroy()
    with BagReader(bag_path) as bag:
        stored = yaml.safe_load(bag.custom_data[GAPS_KEY])
        lost = yaml.safe_load(bag.custom_data[LOST_KEY])
    longest: dict[str, int] = {}  # [ns]; the driver may run slower than 1 kHz when loaded
    for gap in stored:
        span = gap["before_ns"] - gap["after_ns"]
        longest[gap["topic"]] = max(longest.get(gap["topic"], 0), span)
    assert longest.get("/pressure", 0) >= 280 * MS and longest.get("/actuator_state", 0) >= 280 * MS
    assert lost.get("/pressure", 0) == 0
    _run, result = analyze_bag(str(bag_path), None, None)
    blackout = max(
        (g for g in result["gaps"] if g["topic"] == "/pressure"), key=lambda g: g["periods"]
    )
    assert blackout["found_by"] == "recorder" and "a blackout" in blackout["cause"]
    assert blackout["duration_s"] >= 0.28
