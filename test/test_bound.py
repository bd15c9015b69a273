"""The physical bound: the LP against closed forms and monotonicity, the replay, the CLI."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from hydro_press_control.bound import (
    BoundError,
    NominalModel,
    compute_bound,
    discretise,
    plan_transition,
    simulate_nominal,
)
from hydro_press_control.cli import bound as bound_cli
from hydro_press_control.parameters import ControllerParameters, GovernorParameters
from hydro_press_control.profiles import SetpointProfile, load_profile

VIOLATION_KEYS = {"u_alpha", "du_alpha", "u_v", "du_v"}


def nominal(**changes: float) -> NominalModel:
    """The default nominal model with some fields or limits changed."""
    model = NominalModel.from_parameters(
        ControllerParameters.default(), GovernorParameters.default()
    )
    limit_changes = {k: v for k, v in changes.items() if hasattr(model.limits, k)}
    other = {k: v for k, v in changes.items() if k not in limit_changes}
    return dataclasses.replace(
        model, limits=dataclasses.replace(model.limits, **limit_changes), **other
    )


def at_rest(pressure: float) -> np.ndarray:
    return np.array([pressure, 0.0, 0.0, 0.0, 0.0])


def test_discretisation_matches_the_nonlinear_model_for_a_pump_alone() -> None:
    # with the valve closed the nominal model is linear: ZOH steps and RK4 must agree
    model = nominal()
    h = model.effective_capacitance(0.0)
    n = 200
    u = np.column_stack([np.minimum(np.arange(n) * 3e-4, 0.05), np.zeros(n)])
    a, b = discretise(model, h, np.zeros(n))
    z = at_rest(1e6)
    for k in range(n):
        z = a[k] @ z + b[k] @ u[k]
    exact = simulate_nominal(model, h, at_rest(1e6), u[:, 0], u[:, 1], substeps=8)[-1]
    assert z[0] == pytest.approx(exact[0], rel=1e-7)
    assert z[1] == pytest.approx(exact[1], rel=1e-6)


def test_pump_only_bound_is_the_rate_limited_triangle() -> None:
    """Valve shut, a fast swashplate: the pressure is an integrator of a rate-limited flow.

    Accelerate at the rate limit R for t1, decelerate for t1 so that the pressure stops at the
    band's far edge ``S + b``: ``h k_p R t1^2 = S + b``; it enters the band when the remaining
    rise is ``2 b``: ``t_in = 2 t1 - sqrt(4 b / (h k_p R))``.
    """
    model = nominal(valve_gain=0.0, omega_a=2000.0)
    h = model.effective_capacitance(0.0)
    rate = model.limits.du_alpha_max
    size, band = 2.0e6, 0.02 * 2.0e6
    t1 = math.sqrt((size + band) / (h * model.pump_gain * rate))
    t_in = 2.0 * t1 - math.sqrt(4.0 * band / (h * model.pump_gain * rate))
    assert rate * t1 < model.limits.u_alpha_max  # the magnitude limit does not bind
    plan = plan_transition(model, at_rest(1e6), np.zeros(2), 0.0, 1e6, 3e6, 2000)
    assert plan.settle_step is not None
    # the swashplate lags the command by 2 zeta / w = 1 ms; steps are 1 ms
    assert plan.settle_step * model.ts == pytest.approx(t_in, abs=3e-3)
    assert np.max(np.abs(np.diff(plan.u[:, 0]))) <= rate * model.ts * (1 + 1e-9)


@pytest.mark.parametrize(
    "field,factor", [("du_v_max", 2.0), ("u_v_max", 1.5), ("du_alpha_max", 3.0)]
)
def test_looser_limits_never_give_a_slower_bound(field: str, factor: float) -> None:
    base = nominal()
    looser = nominal(**{field: getattr(base.limits, field) * factor})
    tighter = nominal(**{field: getattr(base.limits, field) / factor})
    steps = [
        plan_transition(m, at_rest(1e6), np.zeros(2), 0.0, 1e6, 3e6, 2500).settle_step
        for m in (tighter, base, looser)
    ]
    assert None not in steps
    assert steps[0] >= steps[1] >= steps[2], steps


def test_plan_keeps_the_limits_and_rests_in_the_band() -> None:
    model = nominal()
    plan = plan_transition(model, at_rest(1e6), np.zeros(2), 0.0, 1e6, 3e6, 2500)
    lim = model.limits
    u = plan.u
    assert np.all(u[:, 0] <= lim.u_alpha_max + 1e-9) and np.all(u[:, 1] <= lim.u_v_max + 1e-9)
    du = np.diff(np.vstack([[0.0, 0.0], u]), axis=0)
    assert np.all(np.abs(du[:, 0]) <= lim.du_alpha_max * model.ts * (1 + 1e-7))
    assert np.all(np.abs(du[:, 1]) <= lim.du_v_max * model.ts * (1 + 1e-7))
    # the nonlinear nominal model under the commands: in the 2 % band from the settling step
    x = plan.z_nominal[:, 0]
    assert np.max(np.abs(x[plan.settle_step :] - 3e6)) <= 0.02 * 2e6 * 1.05
    assert abs(plan.z_nominal[-1, 2]) < 1e-3 and abs(plan.z_nominal[-1, 4]) < 1.0  # at rest


def test_replay_of_case_2_rises_in_about_82_ms_without_violations() -> None:
    result = compute_bound(load_profile("violent")).to_dict()
    assert result["rise_time_s"] == pytest.approx(0.082, abs=0.002)
    assert result["settling_time_s"] < 0.13
    assert set(result["violations"]) == VIOLATION_KEYS
    assert all(set(v) == {"count", "max_ratio"} for v in result["violations"].values())
    assert all(v["count"] == 0 for v in result["violations"].values())
    assert abs(result["steady_state_error_bar"]) < 0.02 * 60
    (tr,) = result["transitions"]
    assert tr["nominal_rise_time_s"] == pytest.approx(tr["rise_time_s"], abs=2e-3)


def test_a_profile_gets_one_bound_per_transition() -> None:
    profile = SetpointProfile(
        name="updown", initial=1e6, duration=1.2, segments=(_seg(0.1, 3e6), _seg(0.6, 1.5e6))
    )
    result = compute_bound(profile).to_dict()
    assert [t["to_bar"] for t in result["transitions"]] == [30.0, 15.0]
    assert result["summary"]["transitions"] == 2
    assert result["summary"]["unsettled"] == 0
    assert all(t["settling_time_s"] < 0.2 for t in result["transitions"])
    assert all(v["count"] == 0 for v in result["violations"].values())


def test_a_profile_without_a_change_is_refused() -> None:
    with pytest.raises(BoundError, match="no setpoint change"):
        compute_bound(SetpointProfile(name="flat", initial=1e6, duration=0.5))


def _seg(at: float, to: float):
    from hydro_press_control.profiles import Segment

    return Segment(at=at, to=to)


def test_cli_json_keys(capsys: pytest.CaptureFixture[str]) -> None:
    assert bound_cli.main(["--case", "mild", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {
        "rise_time_s",
        "settling_time_s",
        "violations",
        "transitions",
        "summary",
        "wall_s",
    } <= set(out)
    assert set(out["violations"]) == VIOLATION_KEYS
    assert out["rise_time_s"] == pytest.approx(0.0295, abs=0.002)


def test_cli_table_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    figure = tmp_path / "bound.png"
    assert bound_cli.main(["--case", "mild", "--plot", str(figure)]) == 0
    captured = capsys.readouterr()
    assert "bound for mild" in captured.out and "violations (replay)" in captured.out
    assert figure.stat().st_size > 1000


@pytest.mark.parametrize(
    "args,message",
    [
        (["--case", "tornado"], "unknown profile 'tornado'"),
        (["--params", "/nonexistent/press.yaml"], "/nonexistent/press.yaml"),
    ],
)
def test_cli_errors_exit_2_with_a_message(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert bound_cli.main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_cli_bad_parameter_and_flat_profile(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    params = tmp_path / "p.yaml"
    params.write_text("pressure_controller:\n  ros__parameters:\n    du_v_max: -1.0\n")
    assert bound_cli.main(["--case", "mild", "--params", str(params)]) == 2
    assert "du_v_max" in capsys.readouterr().err
    flat = tmp_path / "flat.yaml"
    flat.write_text("initial: 1.0e+6\nduration: 0.5\n")
    assert bound_cli.main(["--profile", str(flat)]) == 2
    assert "no setpoint change" in capsys.readouterr().err


def test_cli_usage_error_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        bound_cli.main(["--case", "mild", "--profile", "x.yaml"])
    assert exc.value.code == 2
    assert "not allowed with" in capsys.readouterr().err


def test_sim_bound_flag_gives_the_bound_ratio(capsys: pytest.CaptureFixture[str]) -> None:
    from hydro_press_control.cli import sim

    assert sim.main(["--case", "mild", "--governor", "smooth", "--bound", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (ratio,) = out["bound_ratios"]
    assert ratio["bound_rise_time_s"] == pytest.approx(0.0295, abs=0.002)
    assert out["bound_ratio"] == pytest.approx(out["rise_time_s"] / ratio["bound_rise_time_s"])
    assert out["bound_ratio"] > 1.0  # no governed run beats the bound


def test_a_plateau_too_short_to_settle_is_tracked_and_the_next_change_starts_from_it() -> None:
    profile = SetpointProfile(
        name="short", initial=1e6, duration=0.45, segments=(_seg(0.05, 3e6), _seg(0.07, 5e6))
    )
    bound = compute_bound(profile)
    first, second = bound.plans
    assert first.settle_step is None and len(first.u) == 20  # the whole 20 ms window
    assert second.settle_step is not None
    result = bound.to_dict()
    assert result["summary"]["unsettled"] == 1
    # the second plan continues from the first's last commands: rates stay admissible
    assert all(v["count"] == 0 for v in result["violations"].values())
    assert result["transitions"][1]["settling_time_s"] < 0.1
