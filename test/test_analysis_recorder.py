"""The analysis reads what the recorder says: its losses, late matches and gaps, apart from the
loop's own misses and rate violations; it needs no plant_status; steady state per plateau."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml

from hydro_press_control import topics
from hydro_press_control.bag import BagReader, write_run_bag
from hydro_press_control.bag.progress import (
    GAPS_KEY,
    LOST_KEY,
    MISSED_AT_START_KEY,
    header_stamp_ns,
)
from hydro_press_control.bag.reader import RawMessage
from hydro_press_control.bag.writer import BagWriter
from hydro_press_control.cli.analyze import (
    analyze_bag,
    format_table,
    plateau_steady_state_errors,
)
from hydro_press_control.parameters import ControllerParameters
from hydro_press_control.profiles import load_profile
from hydro_press_control.series import RunSeries
from hydro_press_control.simulation import simulate

MS = 1_000_000
STEP_TOPICS = {f"/{spec.name}" for spec in topics.SIGNAL_TOPICS if spec.per_step}


@pytest.fixture(scope="module")
def mild_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The mild profile simulated (3001 steps of 1 ms), as a bag without plant_status."""
    series = simulate(load_profile("mild"))
    assert series.late_commands is None  # the simulator knows no late commands: no plant_status
    return write_run_bag(series, tmp_path_factory.mktemp("mild") / "bag")


def step_of(data: bytes) -> int:
    return round((header_stamp_ns(data) or 0) / MS)


def copy_bag(
    source: Path,
    target: Path,
    drop: Callable[[RawMessage], bool],
    custom: dict[str, object] | None = None,
) -> Path:
    """``source`` written again without the messages ``drop`` picks, with recorder custom data."""
    with BagReader(source) as reader:
        writer = BagWriter(target, "mcap")
        for name, info in reader.topics.items():
            writer.add_topic(name, info.msgtype)
        for message in reader.messages():
            if not drop(message):
                writer.write(message.topic, message.data, message.timestamp_ns)
        for key, value in (custom or {}).items():
            writer.set_custom_data(key, yaml.safe_dump(value, default_flow_style=True).strip())
        writer.close()
    return target


def test_the_bag_needs_no_plant_status(mild_bag: Path) -> None:
    with BagReader(mild_bag) as reader:
        assert "/plant_status" not in reader.topics
    _run, result = analyze_bag(str(mild_bag), None, None)
    assert result["timing"]["late_commands"] is None
    assert result["timing"]["timing_reliable"] is True
    assert result["timing"]["unanswered_steps"] == 0
    assert result["rise_time_s"] is not None
    assert "late commands      -" in format_table(result)


def test_commands_the_recorder_lost_are_neither_missed_steps_nor_rate_violations(
    mild_bag: Path, tmp_path: Path
) -> None:
    """Every tenth command lost by the recorder (10 % of the steps): the timing stays reliable,
    and the held commands' jumps are rate violations across missing steps, not the loop's."""
    lossy = copy_bag(
        mild_bag,
        tmp_path / "lossy",
        lambda m: m.topic == "/actuator_command" and step_of(m.data) % 10 == 3,
        {LOST_KEY: {"/actuator_command": 300}},
    )
    _run, result = analyze_bag(str(lossy), None, None)
    timing = result["timing"]
    assert timing["steps_without_command"] == 300
    assert timing["commands_lost_by_recorder"] == 300 and timing["unanswered_steps"] == 0
    assert timing["timing_reliable"] is True  # 10 % missing, all of them the recorder's
    rates = result["rate_violations"]
    assert result["violations"]["du_alpha"]["count"] >= 1  # what the held samples look like
    assert rates["du_alpha"]["between_recorded"] == 0
    assert rates["du_alpha"]["across_missing"] == result["violations"]["du_alpha"]["count"]
    assert any("not the controller's rate" in w for w in result["warnings"])
    assert "300 lost by the recorder, 0 unanswered by the loop" in format_table(result)


def test_commands_missing_without_a_recorder_loss_are_the_loops(
    mild_bag: Path, tmp_path: Path
) -> None:
    unanswered = copy_bag(
        mild_bag,
        tmp_path / "unanswered",
        lambda m: m.topic == "/actuator_command" and step_of(m.data) % 10 == 3,
        {LOST_KEY: {}},
    )
    _run, result = analyze_bag(str(unanswered), None, None)
    assert result["timing"]["unanswered_steps"] == 300
    assert result["timing"]["commands_lost_by_recorder"] == 0
    assert result["timing"]["timing_reliable"] is False
    assert result["warnings"][0].startswith("WARNING: 10% of the 3001 steps")


def blackout(m: RawMessage) -> bool:
    """300 ms without any per-step message (steps 1000..1299), as a driver's blackout."""
    return m.topic in STEP_TOPICS and 1000 <= step_of(m.data) < 1300


@pytest.mark.parametrize("recorder", [False, True], ids=["another-recorder", "bag_recorder"])
def test_a_blackout_is_listed_with_its_cause(
    mild_bag: Path, tmp_path: Path, recorder: bool
) -> None:
    """Found on the step grid in any bag; the recorder's own list where it wrote one.  The
    blackout's steps without a command are no unanswered steps (there was nothing to answer)."""
    gaps = [{"topic": "/pressure", "after_ns": 999 * MS, "before_ns": 1300 * MS, "periods": 301}]
    custom = {LOST_KEY: {}, GAPS_KEY: gaps, MISSED_AT_START_KEY: {}} if recorder else {}
    bag = copy_bag(mild_bag, tmp_path / "blackout", blackout, custom)
    _run, result = analyze_bag(str(bag), None, None)
    found = result["gaps"]
    if recorder:
        assert [(g["topic"], g["found_by"]) for g in found] == [("/pressure", "recorder")]
        assert "a blackout" in found[0]["cause"]
    else:
        assert {g["topic"] for g in found} >= {"/pressure", "/actuator_command"}
        assert {g["found_by"] for g in found} == {"steps"}
        assert all(g["cause"].startswith("unknown") for g in found)
    pressure = next(g for g in found if g["topic"] == "/pressure")
    assert (pressure["from_s"], pressure["to_s"], pressure["periods"]) == pytest.approx(
        (0.999, 1.3, 301)
    )
    assert result["timing"]["unanswered_steps"] == 0
    assert result["timing"]["timing_reliable"] is True
    assert any(
        w.startswith("gap in /pressure: no message from 0.999 s") for w in result["warnings"]
    )
    table = format_table(result)
    line = next(x for x in table.splitlines() if x.startswith("  gaps  "))
    assert line.startswith("  gaps               0.999-1.300 s ") and "/pressure" in line


def test_messages_the_recorder_matched_late_are_reported(mild_bag: Path, tmp_path: Path) -> None:
    late = copy_bag(
        mild_bag,
        tmp_path / "late",
        lambda m: m.topic == "/actuator_command" and step_of(m.data) < 40,
        {LOST_KEY: {}, MISSED_AT_START_KEY: {"/actuator_command": 40}},
    )
    _run, result = analyze_bag(str(late), None, None)
    assert result["missed_at_start"] == {"/actuator_command": 40}
    assert result["timing"]["commands_lost_by_recorder"] == 40
    assert result["timing"]["unanswered_steps"] == 0
    assert any(
        w.startswith("/actuator_command: 40 message(s) published before the recorder's first")
        for w in result["warnings"]
    )


def test_the_steady_state_error_is_taken_per_plateau_of_the_accepted_setpoint() -> None:
    """A staircase whose plateaus settle at known offsets, after 20 ms transients: each
    plateau's error is its own (the run's last 10 % knows only the last one's)."""
    ts = 1e-3
    t = np.arange(3300) * ts
    levels, offsets = [10e5, 30e5, 50e5], [0.1e5, -0.2e5, 0.3e5]
    starts = [0.0, 1.0, 2.0]
    setpoint = np.select([t >= s for s in starts[::-1]], levels[::-1])
    target = np.select(
        [t >= s for s in starts[::-1]], [o + x for o, x in zip(offsets, levels, strict=True)][::-1]
    )
    pressure = target.copy()
    for start in starts[1:]:  # first-order transients of 20 ms after each step
        k = round(start / ts)
        pressure[k:] = target[k:] + (target[k - 1] - target[k]) * np.exp(-(t[k:] - start) / 0.02)
    series = RunSeries(
        ts=ts,
        t=t,
        setpoint=setpoint,
        reference=setpoint.copy(),
        pressure=pressure,
        u_alpha=np.zeros_like(t),
        u_v=np.zeros_like(t),
        limits=ControllerParameters.default().limits,
    )
    plateaus = plateau_steady_state_errors(series)
    assert [p["setpoint_bar"] for p in plateaus] == [10.0, 30.0, 50.0]
    assert [p["error_bar"] for p in plateaus] == pytest.approx([0.1, -0.2, 0.3], abs=1e-6)
    assert [v for p in plateaus for v in (p["from_s"], p["to_s"])] == pytest.approx(
        [0.0, 0.999, 1.0, 1.999, 2.0, 3.299]
    )
