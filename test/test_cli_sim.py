"""hydro-press-sim: JSON contract, profiles and parameter files, errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import METRIC_KEYS

from hydro_press_control.cli import sim
from hydro_press_control.parameters import config_dir


def run_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict:
    assert sim.main([*args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_json_has_the_documented_keys(capsys: pytest.CaptureFixture[str]) -> None:
    out = run_json(capsys, "--case", "violent", "--governor", "smooth")
    assert METRIC_KEYS | {"wall_s"} <= set(out)
    assert set(out["violations"]) == {"u_alpha", "du_alpha", "u_v", "du_v"}
    assert all(set(v) == {"count", "max_ratio"} for v in out["violations"].values())
    assert set(out["governor_step_ms"]) == {"median", "p99", "max"}
    assert out["sim_s"] == pytest.approx(3.0, abs=2e-3)
    assert out["violations"]["du_alpha"]["count"] == 0


def test_several_governors_give_an_object_keyed_by_mode(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = run_json(capsys, "--case", "mild", "--governor", "lowpass,none")
    assert set(out) == {"lowpass", "none"}
    # the default keeps the rate limits (allocator and command guard), whatever the governor asks
    assert out["none"]["violations"]["du_alpha"]["count"] == 0
    paper = str(config_dir() / "paper.yaml")  # the paper's baselines: rates not guarded
    out = run_json(capsys, "--case", "mild", "--governor", "none", "--params", paper)
    assert out["violations"]["du_alpha"]["count"] > 0


def test_profile_and_params_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    profile = tmp_path / "ramp.yaml"
    profile.write_text(
        "initial: 1.0e+6\nduration: 2.0\nsegments:\n  - {at: 0.2, to: 4.0e+6, ramp: 0.5}\n"
    )
    params = tmp_path / "params.yaml"
    params.write_text(
        "press_plant:\n  ros__parameters:\n    leakage_coefficient: 1.0e-12\n"
        "reference_governor:\n  ros__parameters:\n    rate_bound: 4.0e+6\n"
    )
    out = run_json(
        capsys, "--profile", str(profile), "--params", str(params), "--governor", "smooth"
    )
    assert out["sim_s"] == pytest.approx(2.0, abs=2e-3)
    assert abs(out["steady_state_error_bar"]) < 0.5


@pytest.mark.parametrize(
    "args,message",
    [
        (["--case", "tornado"], "unknown profile 'tornado'"),
        (["--governor", "fast"], "unknown mode"),
    ],
)
def test_errors_exit_2_with_a_message(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert sim.main(args) == 2
    assert message in capsys.readouterr().err


def test_bad_params_file_names_the_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    params = tmp_path / "bad.yaml"
    params.write_text("pressure_controller:\n  ros__parameters:\n    k1: -5.0\n")
    assert sim.main(["--params", str(params)]) == 2
    assert "pressure_controller.k1" in capsys.readouterr().err


def test_table_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert sim.main(["--case", "mild", "--governor", "smooth"]) == 0
    out = capsys.readouterr().out
    assert "case mild" in out and "smooth" in out and "x real time" in out


def test_bag_is_written_and_an_existing_one_is_refused_before_running(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from hydro_press_control.bag.run_reader import read_run

    bag = tmp_path / "run"
    assert sim.main(["--case", "mild", "--governor", "lowpass", "--bag", str(bag)]) == 0
    assert len(read_run(bag).t) == 3001
    capsys.readouterr()
    assert sim.main(["--case", "mild", "--governor", "lowpass", "--bag", str(bag)]) == 2
    assert "exists already" in capsys.readouterr().err


def test_a_mode_named_twice_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert sim.main(["--governor", "smooth,smooth"]) == 2
    assert "names a mode twice" in capsys.readouterr().err
