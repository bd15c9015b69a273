"""hydro-press-tune: its settings and space, the presses it evaluates, its constraints, a search.

A tiny study (one 0.35 s step, two uncertain press parameters: 4 corners and 1 drawn press)
is tuned for a few trials in this process and on local Dask clusters of one and two workers,
which must write the same file.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hydro_press_control.cli.common import load_parameter_sets
from hydro_press_control.parameters import ControllerParameters, GovernorParameters
from hydro_press_control.study import tune as search
from hydro_press_control.study.run import run_batch
from hydro_press_control.study.spec import StudySpecError, load_spec

PROFILE = """name: short
description: step 10 -> 40 bar, 0.35 s
initial: 1.0e+6
duration: 0.35
segments:
  - {at: 0.05, to: 4.0e+6}
"""

STUDY = {
    "name": "tiny",
    "samples": 50,
    "seed": 5,
    "profiles": ["short.yaml"],
    "governors": ["smooth"],
    "uncertainty": {
        "press_plant.pump_flow_gain": {"relative": 0.2},
        "press_plant.bulk_modulus": {"relative": 0.3},
    },
    "tune": {"trials": 5, "samples": 1},
}


def write_study(directory: Path, **changes: object) -> Path:
    (directory / "short.yaml").write_text(PROFILE, encoding="utf-8")
    path = directory / "study.yaml"
    path.write_text(yaml.safe_dump({**STUDY, **changes}), encoding="utf-8")
    return path


@pytest.fixture
def spec(tmp_path: Path):
    return load_spec(write_study(tmp_path))


def test_default_settings_and_the_files_tune_mapping(spec) -> None:
    settings = search.parse_settings(spec.raw.get("tune"), spec)
    assert settings.trials == 5 and settings.samples == 1 and settings.seed == STUDY["seed"]
    assert settings.corners and settings.objective == "mean"
    assert settings.overshoot_max_pct == 3.0
    assert {d.key for d in settings.space} == set(search.DEFAULT_SPACE)
    dims = {d.key: d for d in settings.space}
    c1 = spec.controller.c1  # the ranges follow the study's own design
    assert (dims["pressure_controller.c1"].low, dims["pressure_controller.c1"].high) == (
        pytest.approx(c1 / 3.0),
        pytest.approx(4.0 * c1),
    )
    assert dims[search.GOVERNOR_MARGIN].form == "uniform"
    assert search.baseline_point(settings, spec) is not None
    more = search.parse_settings(
        {"space": {"pressure_controller.c1": {"fixed": 40.0}}},
        spec,
        {"trials": 9, "space": {"reference_governor.feedback_gain": {"log": [5.0, 50.0]}}},
    )
    assert more.trials == 9
    dims = {d.key: d for d in more.space}
    assert not dims["pressure_controller.c1"].searched
    assert (
        dims["reference_governor.feedback_gain"].low,
        dims["reference_governor.feedback_gain"].high,
    ) == (5.0, 50.0)
    assert "pressure_controller.c1" not in {d.key for d in more.searched}


@pytest.mark.parametrize(
    ("tune", "message"),
    [
        ({"trails": 3}, "tune: unknown key(s) trails"),
        ({"trials": 0}, "tune.trials = 0 must be an integer in [1, 100000]"),
        ({"objective": "median"}, "tune.objective = 'median'"),
        ({"space": {"pressure_controller.c9": {"log": [1, 2]}}}, "has no parameter 'c9'"),
        ({"space": {"press_plant.mass": {"log": [1, 2]}}}, "a design parameter is"),
        ({"space": {"pressure_controller.c1": {"log": [0, 2]}}}, "a log range is positive"),
        ({"space": {"pressure_controller.c1": {"grid": [1, 2]}}}, "unknown form 'grid'"),
        ({"space": {"pressure_controller.c1": {"uniform": [3, 2]}}}, "low must be below high"),
        ({"space": {"pressure_controller.allocator": {"fixed": 1}}}, "not a numeric"),
        ({"space": {"pressure_controller.k1": {"log": [10, 500]}}}, "sets k1 and k2"),
        (
            {"space": {"reference_governor.uncertainty_pump_gain": {"uniform": [0, 0.5]}}},
            "give it or the margins",
        ),
        ({"corners": False, "samples": 0}, "leave no press to evaluate"),
    ],
)
def test_invalid_settings_name_the_key(spec, tune: dict, message: str) -> None:
    with pytest.raises(StudySpecError) as caught:
        search.parse_settings(tune, spec)
    assert message in str(caught.value)
    assert spec.source in str(caught.value)


def test_search_options() -> None:
    assert search.space_from_options(["a.b=1:2:log", "c.d=0.5:1", "e.f=3"]) == {
        "a.b": {"log": [1.0, 2.0]},
        "c.d": {"uniform": [0.5, 1.0]},
        "e.f": {"fixed": 3.0},
    }
    for bad in ("c1", "a.b=1:2:cubic", "a.b=x", "a.b=1:2:3:4"):
        with pytest.raises(search.TuneError, match="--search"):
            search.space_from_options([bad])


def test_observer_bandwidth_places_a_double_pole() -> None:
    controller = ControllerParameters.default()
    k1, k2 = search.observer_gains(150.0, controller)
    h = controller.bulk_modulus / controller.dead_volume
    poles = np.roots([1.0, k1, k2 * h])
    assert poles == pytest.approx([-150.0, -150.0], abs=1e-3)


def test_the_governor_margin_follows_the_box(spec) -> None:
    deviations = search.box_deviations(spec)
    # the package's nominal model equals the nominal press: the box's relative half widths
    assert deviations["uncertainty_pump_gain"] == pytest.approx(0.2)
    assert deviations["uncertainty_bulk_modulus"] == pytest.approx(0.3)
    assert deviations["uncertainty_valve_gain"] == pytest.approx(0.0)
    settings = search.parse_settings(None, spec)
    values = search.design_values(
        {search.GOVERNOR_MARGIN: 0.5, search.OBSERVER_BANDWIDTH: 100.0}, settings, spec
    )
    assert values["reference_governor.uncertainty_pump_gain"] == pytest.approx(0.1)
    assert values["reference_governor.uncertainty_bulk_modulus"] == pytest.approx(0.15)
    assert values["pressure_controller.k1"] == pytest.approx(200.0)
    controller, governor = search.design_sets(spec, values)
    assert governor.uncertainty_pump_gain == pytest.approx(0.1)
    assert controller.k1 == pytest.approx(200.0)


def test_evaluated_presses_are_the_corners_and_the_draws(spec) -> None:
    settings = search.parse_settings({"samples": 3}, spec)
    tasks = search.evaluation_tasks(spec, settings)
    assert [t.run for t in tasks] == list(range(4 + 3))
    k, beta = spec.plant.pump_flow_gain, spec.plant.bulk_modulus
    corners = {
        (
            round(t.parameters["press_plant.pump_flow_gain"] / k, 6),
            round(t.parameters["press_plant.bulk_modulus"] / beta, 6),
        )
        for t in tasks[:4]
    }
    assert corners == {(0.8, 0.7), (0.8, 1.3), (1.2, 0.7), (1.2, 1.3)}
    inside = [t.parameters["press_plant.pump_flow_gain"] / k for t in tasks[4:]]
    assert all(0.8 < g < 1.2 for g in inside)
    assert search.check_tuning_size(spec, settings) == 7


def test_a_search_too_large_is_refused_before_any_run(spec) -> None:
    settings = search.parse_settings({"trials": 1000, "samples": 200}, spec)
    with pytest.raises(
        StudySpecError,
        match=r"204 runs per design x \(1000 trials \+ the baseline\) = 204,204 runs",
    ):
        search.check_tuning_size(spec, settings)
    assert search.check_tuning_size(spec, settings, max_runs=300_000) == 204


def _row(**changes: object) -> dict:
    row = {
        "status": "ok",
        "stall_count": 0,
        "steps": json.dumps([{"rise_time_s": 0.05, "overshoot_pct": 1.0}]),
        "accepted_setpoint.steps": json.dumps(
            [
                {"rise_time_s": 0.04, "overshoot_pct": 1.0},
                {"rise_time_s": 0.06, "overshoot_pct": 2.5},
            ]
        ),
    }
    for c in ("u_alpha", "du_alpha", "u_v", "du_v"):
        row[f"violations.{c}.count"] = 0
    row.update(changes)
    return row


def test_the_constraints_of_one_run() -> None:
    ok = search.score_row(_row(), 3.0)
    assert ok.feasible and ok.rise_s == pytest.approx(0.05) and ok.overshoot_pct == 2.5
    assert not search.score_row(_row(), 2.0).feasible  # overshoot 2.5 % > 2 %
    assert not search.score_row(_row(**{"violations.du_v.count": 3}), 3.0).feasible
    guarded = search.score_row(_row(**{"commands_guarded.rate": 1}), 3.0)
    assert not guarded.feasible and guarded.violations == 1
    assert not search.score_row(_row(stall_count=1), 3.0).feasible
    unreached = _row(
        **{"accepted_setpoint.steps": json.dumps([{"rise_time_s": None, "overshoot_pct": 0.0}])}
    )
    score = search.score_row(unreached, 3.0)
    assert not score.feasible and score.unreached == 1 and score.rise_s is None
    failed = search.score_row({"status": "failed", "error": "ParameterError: x"}, 3.0)
    assert failed.failed and not failed.feasible


def test_an_infeasible_chunk_ends_the_trial_and_the_order_is_kept(spec) -> None:
    settings = search.parse_settings({"chunk": 2, "samples": 2}, spec)
    tasks = search.evaluation_tasks(spec, settings)
    seen: list[list[int]] = []

    def fake(batch):
        seen.append([t.run for t in batch])
        return [_row(stall_count=1 if t.run == 3 else 0) for t in batch]

    e = search.evaluate_design(fake, tasks, {}, settings, order=[5, 3, 0, 1, 2, 4])
    assert seen == [[5, 3]] and e.runs == 2 and not e.complete and not e.feasible
    seen.clear()
    full = search.evaluate_design(fake, tasks, {}, settings, stop_early=False)
    assert len(seen) == 3 and full.complete and full.runs == 6
    assert full.constraints(3.0) == [0.0, 1.0, 0.0, -0.5]
    assert full.objective("mean") == pytest.approx(0.05)


def test_the_search_never_ends_slower_than_a_study_design_that_meets_the_constraints(
    spec,
) -> None:
    pytest.importorskip("optuna")
    settings = search.parse_settings({"trials": 6}, spec)
    gain = "reference_governor.feedback_gain"

    def fake(batch):
        # the study's own design (no design values in its tasks) rises fastest, all meet
        rows = []
        for task in batch:
            rise = 0.04 if gain not in task.parameters else 0.06
            steps = json.dumps([{"rise_time_s": rise, "overshoot_pct": 1.0}])
            rows.append(_row(**{"accepted_setpoint.steps": steps}))
        return rows

    result = search.tune(spec, settings, fake)
    assert result.best is not None and result.best.number == search.BEFORE
    assert result.after is result.before
    assert result.after.objective("mean") == pytest.approx(0.04)
    assert (result.controller, result.governor) == (spec.controller, spec.governor)
    assert "the study's own design (no trial was faster)" in search.parameter_file_text(
        result, spec
    )
    # the study's design met the constraints: its governor faster next
    base = result.trials[0].point[gain]
    assert [t.point[gain] / base for t in result.trials[1:4]] == pytest.approx(
        list(search.FASTER_FACTORS)
    )


def test_a_tiny_search_in_process_is_deterministic_and_better_than_before(spec, tmp_path) -> None:
    pytest.importorskip("optuna")
    settings = search.parse_settings(spec.raw.get("tune"), spec)

    def run(tasks):
        return run_batch(spec, tasks)

    first = search.tune(spec, settings, run)
    again = search.tune(spec, settings, run)
    assert [t.point for t in first.trials] == [t.point for t in again.trials]
    assert len(first.trials) == settings.trials
    # trial 0 is the study's own design
    assert first.trials[0].values == {k: pytest.approx(v) for k, v in first.before_values.items()}
    if first.best is not None:
        kind = settings.objective
        assert first.after is not None and first.after.feasible
        assert (
            first.after.objective(kind) <= first.trials[0].evaluation.objective(kind)
            or not first.trials[0].feasible
        )
        text = search.parameter_file_text(first, spec)
        assert text == search.parameter_file_text(again, spec)
        out = tmp_path / "tuned.yaml"
        out.write_text(text, encoding="utf-8")
        _, controller, governor = load_parameter_sets(str(out))
        assert controller == first.controller
        assert governor.mode == "smooth"
        assert isinstance(governor, GovernorParameters)


def test_cli_writes_the_same_file_with_one_and_two_workers(tmp_path, capsys) -> None:
    pytest.importorskip("distributed")
    pytest.importorskip("optuna")
    from hydro_press_control.cli import tune as tune_cli

    path = write_study(tmp_path)
    outputs = []
    for workers in (1, 2):
        out = tmp_path / f"tuned_{workers}.yaml"
        code = tune_cli.main([str(path), "--out", str(out), "--workers", str(workers), "--quiet"])
        captured = capsys.readouterr()
        assert code == 0, captured.err
        assert "before" in captured.out and "after" in captured.out
        outputs.append(out.read_text(encoding="utf-8"))
    assert outputs[0] == outputs[1]
    assert "/**/pressure_controller:" in outputs[0] and "/**/reference_governor:" in outputs[0]
    # usable as hydro-press-sim --params
    from hydro_press_control.cli import sim

    assert (
        sim.main(
            [
                "--profile",
                str(tmp_path / "short.yaml"),
                "--params",
                str(tmp_path / "tuned_1.yaml"),
                "--json",
            ]
        )
        == 0
    )
    metrics = json.loads(capsys.readouterr().out)
    assert isinstance(metrics, (dict, list))


def test_cli_refuses_a_too_large_search_at_once(tmp_path, capsys) -> None:
    from hydro_press_control.cli import tune as tune_cli

    path = write_study(tmp_path, tune={"trials": 5000, "samples": 100})
    code = tune_cli.main([str(path), "--out", str(tmp_path / "t.yaml")])
    assert code == 2
    err = capsys.readouterr().err
    assert "more than the limit of 100,000" in err and "--max-runs" in err
    assert not (tmp_path / "t.yaml").exists()
