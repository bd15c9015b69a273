"""The bound's replay is never slower than a closed loop that keeps the same limits (pid_ff)."""

from __future__ import annotations

import numpy as np
import pytest

from hydro_press_control.bound import (
    BoundResult,
    NominalModel,
    compute_bound,
    reach_lower_bound,
    simulate_nominal,
)
from hydro_press_control.cli.sim import load_parameter_sets
from hydro_press_control.metrics import compute_metrics
from hydro_press_control.parameters import ControllerParameters, GovernorParameters, config_dir
from hydro_press_control.profiles import Segment, SetpointProfile
from hydro_press_control.series import RunSeries
from hydro_press_control.simulation import simulate

#: A step up whose plateau is too short to settle and come to rest (0.3 s), then a step down
#: with 0.2 s to get there: the second change starts where the first left the press.
STEPS = SetpointProfile("up_down", 1e6, 0.6, (Segment(0.1, 7e6), Segment(0.4, 1e6)))
#: A ramp 10 -> 60 bar in 0.2 s from rest.
RAMP = SetpointProfile("ramp", 1e6, 0.8, (Segment(0.1, 6e6, ramp=0.2),))
#: Fractions of each change whose first crossing is compared.
LEVELS = (0.1, 0.5, 0.9)
#: Slack of a crossing time [s]: one control period.
SLACK_S = 1e-3


def first_crossing(pressure: np.ndarray, start: float, final: float, level: float) -> int | None:
    progress = (pressure - start) / (final - start)
    hits = np.flatnonzero(progress >= level)
    return int(hits[0]) if hits.size else None


@pytest.fixture(scope="module")
def runs() -> dict[str, tuple[BoundResult, RunSeries]]:
    """The bound (package defaults) and the pid_ff closed loop on each profile."""
    plant, controller, governor = load_parameter_sets(str(config_dir() / "pid_ff.yaml"))
    default_plant, default_controller, default_governor = load_parameter_sets(None)
    return {
        profile.name: (
            compute_bound(profile, default_plant, default_controller, default_governor),
            simulate(profile, plant, controller, governor),
        )
        for profile in (STEPS, RAMP)
    }


@pytest.mark.parametrize("profile", ["up_down", "ramp"])
def test_the_closed_loop_keeps_the_limits(
    runs: dict[str, tuple[BoundResult, RunSeries]], profile: str
) -> None:
    for series in runs[profile]:
        replay = series.replay if isinstance(series, BoundResult) else series
        m = compute_metrics(replay)
        assert all(v["count"] == 0 for v in m["violations"].values())


@pytest.mark.parametrize(
    ("profile", "index"),
    [("up_down", 0), ("up_down", 1), ("ramp", 0)],
    ids=["step up", "step down", "ramp"],
)
def test_the_replay_is_never_slower_than_the_closed_loop(
    runs: dict[str, tuple[BoundResult, RunSeries]], profile: str, index: int
) -> None:
    bound, closed = runs[profile]
    change = bound.changes[index]
    window = slice(change.start, change.window_end)
    ours, theirs = bound.replay.pressure[window], closed.pressure[window]
    # both start the change from (nearly) the same pressure, so the times compare
    assert abs(ours[0] - theirs[0]) < 0.02 * abs(change.final - change.initial)
    for level in LEVELS:
        b = first_crossing(ours, change.initial, change.final, level)
        c = first_crossing(theirs, change.initial, change.final, level)
        if c is None:
            continue  # the closed loop never got there
        assert b is not None, f"the bound never reaches {level:.0%}, the closed loop does"
        assert b * bound.replay.ts <= c * closed.ts + SLACK_S, (
            f"{level:.0%} of {change.initial / 1e5:g} -> {change.final / 1e5:g} bar: the "
            f"bound at {b * bound.replay.ts:.4f} s, the closed loop at {c * closed.ts:.4f} s"
        )
    # and at the window's end the bound is at least as close to the new setpoint
    tolerance = 0.002 * abs(change.final - change.initial)
    assert abs(ours[-1] - change.final) <= abs(theirs[-1] - change.final) + tolerance


def test_a_step_down_after_a_short_plateau_reaches_its_setpoint(
    runs: dict[str, tuple[BoundResult, RunSeries]],
) -> None:
    # the plan of a plateau too short to settle ends at rest, so the step down after it is not
    # held back by a pump left running against the valve (it was: 49 bar at the end)
    bound, _closed = runs["up_down"]
    change = bound.changes[1]
    end = bound.replay.pressure[change.window_end - 1]
    assert abs(end - change.final) < 0.05 * abs(change.final - change.initial)
    first = bound.changes[0]
    assert abs(bound.replay.u_alpha[first.window_end - 1]) < 1e-9  # the first plan ends at rest


def test_the_lower_bound_of_the_time_to_90_percent_holds_for_random_admissible_commands() -> None:
    # reach_lower_bound is a bound by comparison: no command sequence inside (24)-(25) brings
    # the nominal model to 10 % or 90 % sooner; random sequences (rates anywhere within their
    # limits) never do
    model = NominalModel.from_parameters(
        ControllerParameters.default(), GovernorParameters.default()
    )
    h = model.effective_capacitance(0.0)
    lim = model.limits
    rng = np.random.default_rng(7)
    for start, target in ((1e6, 7e6), (7e6, 1e6)):
        z0 = np.array([start, 0.0, 0.0, 0.0, 0.0])
        lower = reach_lower_bound(model, h, z0, np.zeros(2), start, target, (0.1, 0.9), 400)
        assert None not in lower
        for _ in range(20):
            # a random walk of the rates, biased towards the target, clipped to (24)-(25)
            bias = 1.0 if target > start else -1.0
            rates = np.clip(rng.normal(0.6 * bias, 0.6, (400, 2)), -1.0, 1.0)
            ua, uv = np.zeros(400), np.zeros(400)
            a = v = 0.0
            for k in range(400):
                up = rates[k] > 0
                a = a + rates[k, 0] * (lim.du_alpha_max if up[0] else -lim.du_alpha_min) * model.ts
                v = v + rates[k, 1] * (lim.du_v_max if up[1] else -lim.du_v_min) * model.ts
                a = min(max(a, lim.u_alpha_min), lim.u_alpha_max)
                v = min(max(v, lim.u_v_min), lim.u_v_max)
                ua[k], uv[k] = a, v
            x = simulate_nominal(model, h, z0, ua, uv)[:, 0]
            for level, bound in zip((0.1, 0.9), lower, strict=True):
                reached = first_crossing(x, start, target, level)
                if reached is not None:
                    assert reached * model.ts >= bound - 1e-4


def test_the_plan_meets_the_lower_bound_to_90_percent_and_the_closed_loop_does_not_beat_it(
    runs: dict[str, tuple[BoundResult, RunSeries]],
) -> None:
    bound, closed = runs["up_down"]
    result = bound.to_dict()
    measured = compute_metrics(closed)["steps"]
    for transition, step in zip(result["transitions"], measured, strict=True):
        lower = transition["t90_lower_bound_s"]
        assert lower is not None
        # the replay runs on the full plant, which the nominal model of the lower bound
        # approximates (the piston's inertia: a fraction of a millisecond)
        assert transition["t90_s"] == pytest.approx(lower, abs=1e-3)
        if step["t90_s"] is not None:  # None: the closed loop did not get to 90 % at all
            assert step["t90_s"] >= lower - 1e-3
