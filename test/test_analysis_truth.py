"""The analysis tells the truth: modes over time, and a loud warning for an overloaded run."""

from __future__ import annotations

from pathlib import Path

from hydro_press_control.bag.run_reader import main_mode, mode_segments
from hydro_press_control.bag.run_writer import write_run_bag
from hydro_press_control.cli.analyze import analyze_bag, format_table
from hydro_press_control.profiles import load_profile
from hydro_press_control.simulation import simulate

MS = 1_000_000


def test_mode_segments_follow_the_stamps_and_the_label_is_the_mode_of_most_steps() -> None:
    stamps = [k * MS for k in range(10)]
    frames = ["nominal"] * 2 + ["smooth"] * 7 + ["lowpass"]
    # arrival order differs from stamp order: the segments follow the stamps
    segments = mode_segments(stamps[::-1], frames[::-1], t0_ns=0)
    assert [(s["mode"], s["steps"]) for s in segments] == [
        ("nominal", 2),
        ("smooth", 7),
        ("lowpass", 1),
    ]
    assert segments[1]["from_s"] == 0.002 and segments[1]["to_s"] == 0.008
    # alphabetically "lowpass" and "nominal" come first; the run is smooth almost throughout
    assert main_mode(segments) == "smooth"
    assert main_mode([]) is None
    assert mode_segments([0, MS], ["", ""], 0) == []


def test_an_overloaded_run_is_flagged_and_its_timing_metrics_called_meaningless(
    tmp_path: Path,
) -> None:
    series = simulate(load_profile("mild"))
    series.late_commands = len(series.t) // 2  # half the steps answered late
    bag = write_run_bag(series, tmp_path / "late")
    _run, result = analyze_bag(str(bag), None, None)
    assert result["timing"]["timing_reliable"] is False
    assert result["timing"]["unanswered_share"] >= 0.49
    assert result["warnings"][0].startswith("WARNING: ")
    assert "not meaningful" in format_table(result).splitlines()[1]


def test_a_run_that_held_its_period_is_not_flagged(tmp_path: Path) -> None:
    series = simulate(load_profile("mild"))
    series.late_commands = 3
    _run, result = analyze_bag(str(write_run_bag(series, tmp_path / "ok")), None, None)
    assert result["timing"]["timing_reliable"] is True
    assert result["timing"]["late_commands"] == 3
    assert not any(w.startswith("WARNING") for w in result["warnings"])
    assert result["governor_modes"][0]["mode"] == "smooth"
    assert len(result["governor_modes"]) == 1
