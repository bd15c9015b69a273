"""hydro-press-analyze: tables, JSON, limits provenance, figures and CSV."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import METRIC_KEYS

from hydro_press_control.bag import write_run_bag
from hydro_press_control.cli.analyze import main
from hydro_press_control.parameters import ControllerParameters
from hydro_press_control.plots import actuators_figure, overview_figure, tracking_figure
from hydro_press_control.series import RunSeries

TS = 1e-3
TAU = 0.1
FOREIGN = Path("/work/shared/testdata/foreign-bags/talker_mcap")
EXTRA_KEYS = {
    "bag",
    "label",
    "governor_mode",
    "governor_modes",
    "timing",
    "limits_source",
    "storage",
    "ts_s",
    "non_finite_samples",
    "missing_samples",
    "lost_messages",
    "missed_at_start",
    "gaps",
    "rate_violations",
    "steady_state_errors",
    "warnings",
}


def run_of(mode: str, tau: float = TAU, n: int = 1501, u_alpha_peak: float = 0.05) -> RunSeries:
    t = np.arange(n) * TS
    setpoint = np.where(t >= 0.2, 5e6, 1e6)
    pressure = 1e6 + 4e6 * (1 - np.exp(-np.clip(t - 0.2, 0, None) / tau))
    u_alpha = u_alpha_peak * np.sin(2 * np.pi * t)
    return RunSeries(
        ts=TS,
        t=t,
        setpoint=setpoint,
        reference=pressure.copy(),
        pressure=pressure,
        u_alpha=u_alpha,
        u_v=np.zeros(n),
        limits=ControllerParameters.default().limits,
        label=mode,
        metadata={"governor_mode": mode},
        alpha=np.ones(n),
        compute_time=np.full(n, 3e-5),
    )


@pytest.fixture
def bags(tmp_path: Path) -> list[Path]:
    smooth = write_run_bag(run_of("smooth"), tmp_path / "smooth")
    nominal = write_run_bag(run_of("nominal", tau=0.05), tmp_path / "nominal", storage="sqlite3")
    return [smooth, nominal]


def test_table_names_the_numbers_and_the_limit_source(bags, capsys) -> None:
    assert main([str(bags[0])]) == 0
    out = capsys.readouterr().out
    assert "governor smooth" in out and "1501 steps of 1 ms" in out
    assert f"rise time 10-90 %  {TAU * math.log(9):.4f} s" in out
    assert "limits from        bag parameters" not in out  # nothing recorded: defaults
    assert "limits from        package defaults" in out
    assert "du_alpha" in out and "10.00 -> 50.00 bar (step) at 0.200 s" in out


def test_json_has_the_simulator_keys(bags, capsys) -> None:
    assert main([str(bags[0]), "--json"]) == 0
    single = json.loads(capsys.readouterr().out)
    assert isinstance(single, dict)
    assert set(single) == METRIC_KEYS | EXTRA_KEYS
    assert single["rise_time_s"] == pytest.approx(TAU * math.log(9), abs=TS**2 / TAU)
    assert single["governor_mode"] == "smooth"
    assert main([*map(str, bags), "--json"]) == 0
    both = json.loads(capsys.readouterr().out)
    assert [entry["label"] for entry in both] == ["smooth", "nominal"]
    assert both[1]["storage"] == "sqlite3"
    assert both[1]["rise_time_s"] == pytest.approx(0.05 * math.log(9), abs=TS**2 / 0.05)


def test_params_file_sets_the_limits(bags, tmp_path, capsys) -> None:
    params = tmp_path / "tight.yaml"
    params.write_text(
        "pressure_controller:\n  ros__parameters:\n    u_alpha_max: 0.04\n    u_alpha_min: -0.04\n"
    )
    assert main([str(bags[0]), "--json", "--params", str(params)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["limits_source"] == f"file {params}"
    # u_alpha = 0.05 sin(2 pi t) over 1.5 s exceeds 0.04 rad on a known number of samples.
    t = np.arange(1501) * TS
    expected = int(np.count_nonzero(np.abs(0.05 * np.sin(2 * np.pi * t)) > 0.04 * (1 + 1e-6)))
    assert result["violations"]["u_alpha"]["count"] == expected
    assert result["violations"]["u_alpha"]["max_ratio"] == pytest.approx(0.05 / 0.04, rel=1e-5)


def test_bad_params_file_is_a_usage_error(bags, tmp_path, capsys) -> None:
    params = tmp_path / "bad.yaml"
    params.write_text("pressure_controller:\n  ros__parameters:\n    u_alpha_max: -1.0\n")
    assert main([str(bags[0]), "--params", str(params)]) == 2
    assert "u_alpha_max" in capsys.readouterr().err


def test_foreign_bag_fails_alone(bags, capsys) -> None:
    assert main([str(bags[0]), str(FOREIGN), "--json"]) == 1
    results = json.loads(capsys.readouterr().out)
    assert results[0]["label"] == "smooth"
    assert set(results[1]) == {"bag", "error"}
    assert "lacks /pressure" in results[1]["error"]
    assert main([str(FOREIGN)]) == 1
    assert "/topic" in capsys.readouterr().err


def test_plot_and_csv_outputs(bags, tmp_path, capsys) -> None:
    assert (
        main([*map(str, bags), "--plot", str(tmp_path / "fig"), "--csv", str(tmp_path / "csv")])
        == 0
    )
    out = capsys.readouterr().out
    for name in ("tracking", "reference", "actuators", "overview"):
        path = tmp_path / "fig" / f"{name}.png"
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert f"wrote {path}" in out
    table = np.genfromtxt(tmp_path / "csv" / "smooth.csv", delimiter=",", names=True)
    assert len(table) == 1501
    assert table.dtype.names[:6] == (
        "t_s",
        "setpoint_pa",
        "reference_pa",
        "pressure_pa",
        "u_alpha_rad",
        "u_v_v",
    )
    assert table["t_s"][-1] == pytest.approx(1.5)
    assert table["setpoint_pa"][-1] == 5e6


def test_figures_overlay_every_run_with_limits() -> None:
    runs = [run_of("lowpass"), run_of("smooth", tau=0.2)]
    tracking = tracking_figure(runs)
    pressure_axis, error_axis = tracking.axes
    labels = [line.get_label() for line in pressure_axis.get_lines()]
    assert labels == ["setpoint $x_d$", "lowpass", "smooth"]  # one setpoint: they share it
    assert len(error_axis.get_lines()) == 2 + 1  # two errors and the zero line
    actuators = actuators_figure(runs)
    magnitude = actuators.axes[0]
    limit_values = sorted(
        line.get_ydata()[0]
        for line in magnitude.get_lines()
        if line.get_linestyle() == "--" and len(line.get_ydata())
    )
    assert limit_values == [-0.10, 0.10]  # both runs share one pair of limits
    overview = overview_figure(runs, title="case")
    assert len(overview.axes) == 8
    summary = overview.axes[6].texts[0].get_text()
    assert "lowpass" in summary and "smooth" in summary and "rise" in summary


def test_non_finite_commands_are_reported_in_json_and_table(tmp_path, capsys) -> None:
    run = run_of("smooth")
    run.u_v = np.zeros(len(run.t))
    run.u_v[100:300:2] = np.nan  # 100 NaN
    run.u_v[301:500:2] = np.inf  # 100 inf
    bag = write_run_bag(run, tmp_path / "faulty")
    assert main([str(bag), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["non_finite_samples"] == {"/actuator_command/u_v": 200}
    assert result["violations"]["u_v"] == {"count": 200, "max_ratio": None}
    assert any("/actuator_command/u_v: 200 non-finite" in w for w in result["warnings"])
    assert main([str(bag)]) == 0
    out = capsys.readouterr().out
    assert "non-finite samples /actuator_command/u_v 200" in out
    assert "note: /actuator_command/u_v: 200 non-finite command sample(s)" in out
    assert "  u_v                      200   -" in out


@pytest.mark.parametrize("option", ["--plot", "--csv"])
def test_an_output_dir_that_cannot_be_written_is_a_clean_error(
    bags, tmp_path, capsys, option
) -> None:
    existing = tmp_path / "a_file"
    existing.write_text("not a directory")
    assert main([str(bags[0]), option, str(existing)]) == 2
    assert f"{option} {existing}: exists and is not a directory" in capsys.readouterr().err
    assert existing.read_text() == "not a directory"
    assert main([str(bags[0]), option, str(existing / "below")]) == 2
    assert "cannot create the directory" in capsys.readouterr().err
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    if not os.access(locked, os.W_OK):  # (root may write anyway)
        assert main([str(bags[0]), option, str(locked)]) == 2
        assert "not writable" in capsys.readouterr().err


def test_a_closed_pipe_ends_the_output_quietly(bags) -> None:
    reader = subprocess.Popen(["head", "-n", "1"], stdin=subprocess.PIPE, stdout=subprocess.DEVNULL)
    analyze = subprocess.run(
        [sys.executable, "-m", "hydro_press_control.cli.analyze", *map(str, bags * 20)],
        stdout=reader.stdin,
        stderr=subprocess.PIPE,
        text=True,
        timeout=300,
        check=False,
    )
    reader.stdin.close()
    reader.wait(timeout=60)
    assert "Traceback" not in analyze.stderr and "BrokenPipeError" not in analyze.stderr
    assert analyze.returncode == 141, analyze.stderr


def test_bound_file_gives_the_bound_ratio(bags, tmp_path, capsys) -> None:
    bound = tmp_path / "bound.json"
    bound.write_text(json.dumps({"steps": [{"t_s": 0.2, "rise_time_s": 0.1}]}))
    assert main([str(bags[0]), "--json", "--bound", str(bound)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["bound_ratio"] == pytest.approx(TAU * np.log(9) / 0.1, abs=1e-4)
    assert main([str(bags[0]), "--bound", str(bound)]) == 0
    assert "bound ratio        2.197" in capsys.readouterr().out
    bound.write_text('{"rise_time_s": 0.1}')
    assert main([str(bags[0]), "--bound", str(bound)]) == 2
    assert "no 'steps' list" in capsys.readouterr().err
