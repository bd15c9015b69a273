"""The bound's replay is never slower than a closed loop that keeps the same limits (pid_ff)."""

from __future__ import annotations

import numpy as np
import pytest

from hydro_press_control.bound import BoundResult, compute_bound
from hydro_press_control.cli.sim import load_parameter_sets
from hydro_press_control.metrics import compute_metrics
from hydro_press_control.parameters import config_dir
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
