"""hydro-press-study without Dask: the study file's validation, the draws, one run, the summary."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from hydro_press_control.study import run as study_run
from hydro_press_control.study.sampling import draw_parameters, plan_runs
from hydro_press_control.study.spec import StudySpecError, load_spec, parse_spec
from hydro_press_control.study.summary import group_summary, summarize, wilson_interval

#: The example of the study file's documented shape (docs/robustness_study.md).
DOCUMENTED = """
samples: 200                 # draws per (governor, profile)
seed: 1
profiles: [violent, mild]    # built-in names or profile files
governors: [smooth]
uncertainty:                 # <node section>.<parameter>: distribution
  press_plant.pump_flow_gain: {relative: 0.2}                # uniform in nominal x [0.8, 1.2]
  press_plant.leakage_coefficient: {uniform: [0.0, 2.0e-11]}
  press_plant.dead_volume: {normal: [5.43e-3, 2.0e-4]}       # mean, standard deviation
  press_plant.valve_flow_gain: {values: [1.5e-4, 1.782e-4]}  # a grid axis
"""

BASE = {"samples": 4, "seed": 3, "profiles": ["mild"], "governors": ["smooth"]}


def spec_of(tmp_path: Path, **changes: object) -> object:
    data = {**BASE, **changes}
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return load_spec(path)


def test_the_documented_example_parses(tmp_path: Path) -> None:
    path = tmp_path / "study.yaml"
    path.write_text(DOCUMENTED, encoding="utf-8")
    spec = load_spec(path)
    assert spec.samples == 200 and spec.seed == 1
    assert [p.name for p in spec.profiles] == ["violent", "mild"]
    assert len(spec.grid_points) == 2
    assert spec.runs_per_group == 400 and spec.total_runs == 800
    assert spec.parameter_keys[0] == "press_plant.pump_flow_gain"


@pytest.mark.parametrize(
    "changes,message",
    [
        ({"sampels": 3}, "unknown key(s) sampels"),
        ({"seed": None}, "seed = None must be an integer"),
        ({"samples": 0}, "samples = 0 is out of range"),
        ({"governors": ["fast"]}, "governors: unknown mode(s) fast"),
        ({"profiles": ["tornado"]}, "profiles[0] = 'tornado': unknown profile 'tornado'"),
        ({"profiles": []}, "profiles must be a non-empty list"),
        ({"params": "missing.yaml"}, "params: cannot read parameter file"),
        ({"noise_seeds": "yes"}, "noise_seeds = 'yes' must be true or false"),
        (
            {"uncertainty": {"press_plant.pump_gain": {"relative": 0.1}}},
            "uncertainty.press_plant.pump_gain: press_plant has no parameter 'pump_gain'",
        ),
        (
            {"uncertainty": {"plant.mass": {"relative": 0.1}}},
            "uncertainty.plant.mass: the key must be <node section>.<parameter>",
        ),
        (
            {"uncertainty": {"press_plant.mass": {"gauss": [1, 2]}}},
            "uncertainty.press_plant.mass: unknown distribution 'gauss'",
        ),
        (
            {"uncertainty": {"press_plant.mass": {"relative": 1.5}}},
            "uncertainty.press_plant.mass.relative = 1.5 must lie in (0, 1)",
        ),
        (
            {"uncertainty": {"press_plant.mass": {"uniform": [2000.0, 1000.0]}}},
            "uncertainty.press_plant.mass.uniform = [2000, 1000]: low must be below high",
        ),
        (
            {"uncertainty": {"press_plant.mass": {"uniform": [1000.0]}}},
            "uncertainty.press_plant.mass.uniform must be a list [low, high]",
        ),
        (
            {"uncertainty": {"press_plant.mass": {"normal": [1000.0, -1.0]}}},
            "uncertainty.press_plant.mass.normal: std = -1 must be positive",
        ),
        (
            {"uncertainty": {"press_plant.mass": {"values": [1000.0, -5.0]}}},
            "uncertainty.press_plant.mass.values: values[1]: "
            "press_plant.mass = -5.0 is out of range",
        ),
        (
            {"uncertainty": {"press_plant.mass": {"uniform": [1000.0, 2.0e6]}}},
            "uncertainty.press_plant.mass.uniform: high: "
            "press_plant.mass = 2000000.0 is out of range",
        ),
        (
            {"uncertainty": {"press_plant.substeps": {"relative": 0.2}}},
            "press_plant.substeps is an integer parameter; give a grid {values: [...]}",
        ),
        (
            {"uncertainty": {"reference_governor.mode": {"values": ["none"]}}},
            "choose governor modes with 'governors'",
        ),
        (
            {"noise_seeds": True, "uncertainty": {"press_plant.noise_seed": {"values": [1, 2]}}},
            "noise_seeds: true draws it already",
        ),
    ],
)
def test_invalid_spec_names_the_key(tmp_path: Path, changes: dict, message: str) -> None:
    with pytest.raises(StudySpecError) as caught:
        spec_of(tmp_path, **changes)
    assert message in str(caught.value)
    assert str(tmp_path / "study.yaml") in str(caught.value)


def test_missing_key_and_non_mapping(tmp_path: Path) -> None:
    with pytest.raises(StudySpecError, match="missing key 'governors'"):
        parse_spec({"samples": 1, "seed": 1, "profiles": ["mild"]})
    with pytest.raises(StudySpecError, match="a study file is a mapping"):
        parse_spec([1, 2])


def test_relative_paths_are_relative_to_the_study_file(tmp_path: Path) -> None:
    sub = tmp_path / "studies"
    sub.mkdir()
    (sub / "short.yaml").write_text(
        "name: short\ninitial: 1.0e+6\nduration: 0.2\nsegments:\n  - {at: 0.05, to: 2.0e+6}\n"
    )
    (sub / "press.yaml").write_text("press_plant:\n  ros__parameters:\n    mass: 1500.0\n")
    (sub / "s.yaml").write_text(
        yaml.safe_dump({**BASE, "profiles": ["short.yaml"], "params": "press.yaml"})
    )
    spec = load_spec(sub / "s.yaml")
    assert spec.profiles[0].name == "short"
    assert spec.plant.mass == 1500.0


def test_draws_are_deterministic_bounded_and_independent(tmp_path: Path) -> None:
    unc = {
        "press_plant.pump_flow_gain": {"relative": 0.2},
        "press_plant.valve_flow_gain": {"values": [1.5e-4, 1.782e-4]},
    }
    spec = spec_of(tmp_path, uncertainty=unc, noise_seeds=True)
    first = [draw_parameters(spec, s) for s in range(spec.runs_per_group)]
    assert first == [draw_parameters(spec, s) for s in range(spec.runs_per_group)]
    gains = [v["press_plant.pump_flow_gain"] for _, _, v in first]
    nominal = spec.plant.pump_flow_gain
    assert all(0.8 * nominal <= g <= 1.2 * nominal for g in gains)
    assert len(set(gains[:4])) == 4
    # grid point 1 repeats the draws of grid point 0 (paired comparison)
    assert gains[:4] == gains[4:]
    assert [v["press_plant.valve_flow_gain"] for _, _, v in first] == [1.5e-4] * 4 + [1.782e-4] * 4
    # adding a parameter leaves the others' draws alone; another seed changes them
    more = spec_of(
        tmp_path, uncertainty={**unc, "press_plant.mass": {"relative": 0.1}}, noise_seeds=True
    )
    assert [draw_parameters(more, s)[2]["press_plant.pump_flow_gain"] for s in range(8)] == gains
    other = spec_of(tmp_path, uncertainty=unc, noise_seeds=True, seed=4)
    assert draw_parameters(other, 0)[2] != first[0][2]


def test_plan_numbers_runs_by_governor_profile_sample(tmp_path: Path) -> None:
    spec = spec_of(tmp_path, governors=["smooth", "none"], profiles=["mild", "violent"], samples=2)
    tasks = plan_runs(spec)
    assert [t.run for t in tasks] == list(range(8))
    assert [(t.governor, t.profile_index, t.sample) for t in tasks[:3]] == [
        ("smooth", 0, 0),
        ("smooth", 0, 1),
        ("smooth", 1, 0),
    ]
    assert tasks[0].parameters == tasks[6].parameters


def test_a_run_that_raises_or_goes_non_finite_is_a_failed_row(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = spec_of(tmp_path, samples=1)
    task = plan_runs(spec)[0]

    def explode(*args: object, **kwargs: object) -> None:
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(study_run, "simulate", explode)
    row = study_run.run_task(spec, task)
    assert row["status"] == "failed" and "RuntimeError: solver exploded" in row["error"]
    monkeypatch.undo()

    real = study_run.simulate

    def nan_pressure(*args: object, **kwargs: object) -> object:
        series = real(*args, **kwargs)
        series.pressure[100] = math.nan
        return series

    monkeypatch.setattr(study_run, "simulate", nan_pressure)
    row = study_run.run_task(spec, task)
    assert row["status"] == "failed"
    assert "non-finite pressure = nan at step 100" in row["error"]
    assert "iae_bar_s" not in row


def test_wilson_interval_matches_scipy() -> None:
    from scipy.stats import binomtest

    for k, n in [(0, 10), (3, 10), (10, 10), (17, 1000), (1, 1)]:
        ci = binomtest(k, n).proportion_ci(0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)
    with pytest.raises(ValueError):
        wilson_interval(1, 0)


def _columns(n: int, stall: list | None = None) -> dict:
    x = list(np.linspace(0.0, 1.0, n))
    cols = {
        "run": list(range(n)),
        "governor": ["smooth"] * n,
        "profile": ["mild"] * n,
        "status": ["ok"] * (n - 1) + ["failed"],
        "error": [None] * (n - 1) + ["boom"],
        "p.x": x,
        "p.y": list(np.cos(np.arange(n))),
        "iae_bar_s": [2.0 * v for v in x],
    }
    for c in ("u_alpha", "du_alpha", "u_v", "du_v"):
        cols[f"violations.{c}.count"] = [0] * n
        cols[f"violations.{c}.max_ratio"] = [0.5 + v for v in x] if c == "u_v" else [0.1] * n
    cols["violations.u_v.count"] = [1 if 0.5 + v > 1.0 else 0 for v in x]
    if stall is not None:
        cols["stall_count"] = stall
    return cols


def test_group_summary_probabilities_quantiles_and_ranking() -> None:
    cols = _columns(11)
    g = group_summary(cols, np.arange(11), ["p.x", "p.y"])
    assert (g["runs"], g["completed"], g["failed"]) == (11, 10, 1)
    # x = 0, 0.1, ..., 0.9 over the completed runs: u_v violated where x > 0.5
    assert g["p_violation"]["u_v"]["estimate"] == pytest.approx(0.4)
    assert g["p_violation"]["any"] == g["p_violation"]["u_v"]
    assert g["p_violation"]["u_alpha"]["estimate"] == 0.0
    assert g["p_stall"] == {"estimate": None, "ci95": None, "available": False}
    assert g["quantiles"]["iae_bar_s"]["p50"] == pytest.approx(0.9)
    assert set(g["quantiles"]["iae_bar_s"]) == {"p5", "p50", "p95", "p99"}
    assert g["ranking"][0]["parameter"] == "p.x"
    assert g["ranking"][0]["rho_violation"] == pytest.approx(1.0)
    assert g["ranking"][0]["rho_iae"] == pytest.approx(1.0)


def test_stall_probability_when_the_metric_exists() -> None:
    cols = _columns(5, stall=[0, 2, 0, 1, 7])
    summary = summarize(cols, ["smooth"], ["mild"], ["p.x"])
    stall = summary["groups"][0]["p_stall"]
    assert stall["available"] and stall["estimate"] == pytest.approx(0.5)  # 2 of 4 completed
    assert stall["ci95"][0] < 0.5 < stall["ci95"][1]
    assert summary["failed"] == 1 and summary["failures"][0]["error"] == "boom"
    assert summary["failures"][0]["parameters"] == {"p.x": 1.0}


def test_the_core_imports_no_dask() -> None:
    code = (
        "import sys, hydro_press_control.cli.sim, hydro_press_control.study.spec, "
        "hydro_press_control.study.run; "
        "assert not [m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')]"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_cli_without_dask_names_the_extra(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(BASE))
    code = (
        "import sys; sys.modules['distributed'] = None; "  # as if Dask were not installed
        "from hydro_press_control.cli import study; "
        f"sys.exit(study.main([{str(path)!r}, '--out', {str(tmp_path / 'o')!r}]))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 2, done.stderr
    assert "pip install hydro_press_control[study]" in done.stderr
    assert "Traceback" not in done.stderr


def test_cli_spec_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from hydro_press_control.cli import study as study_cli

    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({**BASE, "samples": -1}))
    assert study_cli.main([str(path)]) == 2
    err = capsys.readouterr().err
    assert "samples = -1 is out of range" in err and "Traceback" not in err
    assert study_cli.main([str(path), "--workers", "0"]) == 2
    assert "--workers 0" in capsys.readouterr().err


@pytest.mark.parametrize(
    "name",
    sorted(
        p.name for p in (Path(__file__).resolve().parents[1] / "config" / "studies").glob("*.yaml")
    ),
)
def test_shipped_study_files_are_valid(name: str) -> None:
    path = Path(__file__).resolve().parents[1] / "config" / "studies" / name
    params = yaml.safe_load(path.read_text(encoding="utf-8")).get("params")
    if params and not (path.parent / params).is_file():
        pytest.skip(f"{name} studies {params}, which this tree does not have")
    spec = load_spec(path)
    assert spec.total_runs > 0
    if name.startswith("robustness_"):  # the true press only: the controller stays nominal
        assert all(u.section == "press_plant" for u in spec.uncertainty)


# -- corners and bounded sizes --------------------------------------------------------------------


def test_corners_make_every_end_of_the_box_a_grid_point(tmp_path: Path) -> None:
    unc = {
        "press_plant.pump_flow_gain": {"relative": 0.2},
        "press_plant.leakage_coefficient": {"uniform": [0.0, 1.0e-11]},
        "press_plant.dead_volume": {"normal": [5.43e-3, 1.0e-4]},
        "press_plant.valve_flow_gain": {"values": [1.5e-4, 1.6e-4, 1.782e-4]},
    }
    spec = spec_of(tmp_path, uncertainty=unc, corners=True, samples=2)
    assert spec.corners
    kinds = {u.key: u.kind for u in spec.uncertainty}
    assert kinds["press_plant.pump_flow_gain"] == "corners"
    assert kinds["press_plant.leakage_coefficient"] == "corners"
    assert kinds["press_plant.dead_volume"] == "normal"  # stays a draw
    assert spec.grid_size == 2 * 2 * 3 == len(spec.grid_points)
    assert spec.total_runs == 2 * 12
    k = spec.plant.pump_flow_gain
    axes = [u.key for u in spec.grid_axes]
    gain, leakage = (
        axes.index("press_plant.pump_flow_gain"),
        axes.index("press_plant.leakage_coefficient"),
    )
    assert sorted({p[gain] / k for p in spec.grid_points}) == pytest.approx([0.8, 1.2])
    assert {p[leakage] for p in spec.grid_points} == {0.0, 1.0e-11}
    # grid_point(i) is grid_points[i] without building the product
    assert [spec.grid_point(i) for i in range(spec.grid_size)] == spec.grid_points
    # each corner gets the same draws of the normal parameter (paired)
    tasks = plan_runs(spec)
    volumes = [t.parameters["press_plant.dead_volume"] for t in tasks]
    assert volumes[:2] == volumes[2:4] and volumes[0] != volumes[1]
    assert spec.grid_axes[gain].describe().startswith("corners ")
    # the fingerprint tells a corner study from the random one
    assert spec.fingerprint() != spec_of(tmp_path, uncertainty=unc, samples=2).fingerprint()


def test_corners_must_be_a_boolean(tmp_path: Path) -> None:
    with pytest.raises(StudySpecError, match="corners = 'all' must be true or false"):
        spec_of(tmp_path, corners="all")


def _explosive(tmp_path: Path, axes: int = 6, entries: int = 100) -> Path:
    names = [
        ("pump_flow_gain", 6.56e-3),
        ("valve_flow_gain", 1.782e-4),
        ("bulk_modulus", 1.0e9),
        ("dead_volume", 5.43e-3),
        ("contact_stiffness", 2.0e8),
        ("mass", 1200.0),
    ][:axes]
    unc = {
        f"press_plant.{name}": {"values": [nominal * (0.5 + 0.01 * i) for i in range(entries)]}
        for name, nominal in names
    }
    path = tmp_path / "explosive.yaml"
    path.write_text(yaml.safe_dump({**BASE, "uncertainty": unc}), encoding="utf-8")
    return path


def test_a_study_too_large_is_refused_at_once_with_its_size(tmp_path: Path) -> None:
    import time

    from hydro_press_control.study.spec import DEFAULT_MAX_RUNS

    spec_of(tmp_path)  # the imports and the default sets, loaded once
    path = _explosive(tmp_path)
    started = time.perf_counter()
    with pytest.raises(StudySpecError) as caught:
        load_spec(path)
    took = time.perf_counter() - started
    text = str(caught.value)
    assert "4 samples x 1000000000000 (100 x 100 x 100 x 100 x 100 x 100) grid points" in text
    assert "= 4,000,000,000,000 runs" in text
    assert f"more than the limit of {DEFAULT_MAX_RUNS:,}" in text and "--max-runs" in text
    assert took < 1.0, f"the refusal took {took:.2f} s"
    # raising the run limit leaves the memory limit: refused as fast, with the numbers
    started = time.perf_counter()
    with pytest.raises(StudySpecError, match=r"need about 3\.2e\+07 GB; .* GB of memory"):
        load_spec(path, max_runs=10**15)
    assert time.perf_counter() - started < 1.0


def test_max_runs_raises_the_limit_on_purpose(tmp_path: Path) -> None:
    from hydro_press_control.study.spec import BYTES_PER_RUN, check_size

    path = _explosive(tmp_path, axes=2, entries=60)  # 4 x 3600 = 14,400 runs
    with pytest.raises(StudySpecError, match="14,400 runs, more than the limit of 10,000"):
        load_spec(path, max_runs=10_000)
    spec = load_spec(path, max_runs=20_000)
    assert spec.total_runs == 14_400 and spec.grid_size == 3600
    with pytest.raises(StudySpecError, match=r"need about 0\.115 GB; 0\.2 GB of memory"):
        check_size(spec, 20_000, available=200_000_000)
    check_size(spec, 20_000, available=4 * 14_400 * BYTES_PER_RUN)


def test_cli_refuses_an_explosive_study_fast_and_max_runs_is_an_option(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from hydro_press_control.cli import study as study_cli

    path = _explosive(tmp_path)
    assert study_cli.main([str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "4,000,000,000,000 runs, more than the limit" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
    assert study_cli.main([str(path), "--max-runs", "0"]) == 2
    assert "--max-runs 0: need at least 1" in capsys.readouterr().err
