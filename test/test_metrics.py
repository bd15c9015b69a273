"""compute_metrics on signals whose metrics are known in closed form."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import METRIC_KEYS

from hydro_press_control.metrics import (
    MetricsError,
    compare_series,
    compute_metrics,
    find_setpoint_changes,
    violations,
)
from hydro_press_control.records import ConstraintLimits
from hydro_press_control.series import RunSeries

TS = 1e-3
BAR = 1e5
LIMITS = ConstraintLimits(
    u_alpha_min=-0.10,
    u_alpha_max=0.10,
    du_alpha_min=-0.35,
    du_alpha_max=0.35,
    u_v_min=-10.0,
    u_v_max=10.0,
    du_v_min=-3000.0,
    du_v_max=3000.0,
)


def make_series(
    setpoint: np.ndarray,
    pressure: np.ndarray,
    reference: np.ndarray | None = None,
    u_alpha: np.ndarray | None = None,
    u_v: np.ndarray | None = None,
    limits: ConstraintLimits = LIMITS,
    **extra: object,
) -> RunSeries:
    n = len(setpoint)
    return RunSeries(
        ts=TS,
        t=np.arange(n) * TS,
        setpoint=np.asarray(setpoint, dtype=float),
        reference=np.asarray(setpoint if reference is None else reference, dtype=float),
        pressure=np.asarray(pressure, dtype=float),
        u_alpha=np.zeros(n) if u_alpha is None else np.asarray(u_alpha, dtype=float),
        u_v=np.zeros(n) if u_v is None else np.asarray(u_v, dtype=float),
        limits=limits,
        **extra,
    )


def first_order_run(tau: float, t_step: float = 0.5, duration: float = 3.0) -> RunSeries:
    """Setpoint 10 -> 70 bar at t_step, P1 = first-order response with time constant tau."""
    t = np.arange(round(duration / TS) + 1) * TS
    k0 = round(t_step / TS)
    setpoint = np.where(np.arange(len(t)) >= k0, 70 * BAR, 10 * BAR)
    rel = np.clip(t - t[k0], 0.0, None)
    pressure = 10 * BAR + 60 * BAR * (1.0 - np.exp(-rel / tau))
    return make_series(setpoint, pressure)


def second_order_run(zeta: float, wn: float, t_step: float = 0.2, duration: float = 3.0):
    t = np.arange(round(duration / TS) + 1) * TS
    k0 = round(t_step / TS)
    setpoint = np.where(np.arange(len(t)) >= k0, 30 * BAR, 10 * BAR)
    rel = np.clip(t - t[k0], 0.0, None)
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    y = 1.0 - np.exp(-zeta * wn * rel) * np.sin(wd * rel + phi) / math.sqrt(1 - zeta**2)
    return make_series(setpoint, 10 * BAR + 20 * BAR * y)


@pytest.mark.parametrize("tau", [0.05, 0.1, 0.3])
def test_first_order_rise_settling_overshoot(tau: float) -> None:
    m = compute_metrics(first_order_run(tau))
    assert m["rise_time_s"] == pytest.approx(tau * math.log(9.0), abs=TS**2 / tau)  # 2.197 tau
    # Linear interpolation between samples of the exponential: error below Ts^2 / tau.
    assert m["settling_time_s"] == pytest.approx(tau * math.log(50.0), abs=TS**2 / tau)
    assert m["overshoot_pct"] == 0.0
    step = m["steps"][0]
    assert step["t10_s"] == pytest.approx(tau * math.log(1 / 0.9), abs=2e-6)
    assert step["t90_s"] == pytest.approx(tau * math.log(10.0), abs=2e-6)
    assert step["kind"] == "step"
    assert (step["from_bar"], step["to_bar"], step["size_bar"]) == (10.0, 70.0, 60.0)
    assert step["t_s"] == pytest.approx(0.5)


def test_first_order_iae_is_the_discrete_sum() -> None:
    tau = 0.1
    m = compute_metrics(first_order_run(tau))
    # Ts * sum_k 60 bar * exp(-k Ts / tau) over the 2501 samples from the step on.
    k = np.arange(2501)
    expected = TS * 60.0 * np.sum(np.exp(-k * TS / tau))
    assert m["iae_bar_s"] == pytest.approx(expected, rel=1e-12)
    assert m["iae_bar_s"] == pytest.approx(60.0 * tau, rel=6e-3)  # continuous-time S tau
    assert m["iae_reference_bar_s"] == pytest.approx(expected, rel=1e-12)  # reference = x_d
    assert abs(m["steady_state_error_bar"]) < 60.0 * math.exp(-2.2 / tau)


@pytest.mark.parametrize("zeta", [0.2, 0.4, 0.7])
def test_second_order_overshoot(zeta: float) -> None:
    m = compute_metrics(second_order_run(zeta, wn=20.0))
    expected = 100.0 * math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))
    # Sampling at 1 ms misses the peak of wn = 20 rad/s by at most (wn Ts)^2-order terms.
    assert m["overshoot_pct"] == pytest.approx(expected, abs=0.02)
    assert m["settling_time_s"] is not None
    # The 2 % envelope bound: settling no later than ln(50 / sqrt(1 - zeta^2)) / (zeta wn).
    assert m["settling_time_s"] <= math.log(50 / math.sqrt(1 - zeta**2)) / (zeta * 20.0) + TS


def test_never_settled_is_none_and_json_null() -> None:
    n = 2001
    setpoint = np.where(np.arange(n) >= 100, 30 * BAR, 10 * BAR)
    t = np.arange(n) * TS
    # Still ringing +-2 bar (10 % of the step) at the end of the run (cos = 1 at t = 2 s).
    pressure = setpoint + np.where(np.arange(n) >= 100, 2 * BAR * np.cos(2 * np.pi * 5 * t), 0)
    m = compute_metrics(make_series(setpoint, pressure))
    assert m["settling_time_s"] is None
    text = json.dumps(m, allow_nan=False)
    assert '"settling_time_s": null' in text


def test_keys_are_exact_and_wall_s_only_when_given() -> None:
    run = first_order_run(0.1)
    assert set(compute_metrics(run)) == METRIC_KEYS
    with_wall = compute_metrics(run, wall_s=1.25)
    assert set(with_wall) == METRIC_KEYS | {"wall_s"}
    assert with_wall["wall_s"] == 1.25
    assert compute_metrics(run)["sim_s"] == pytest.approx(3001 * TS)


def test_magnitude_and_rate_violations_counts_and_ratios() -> None:
    n = 1000
    u_alpha = np.zeros(n)
    # Magnitude: 7 samples above +0.10 (worst 0.13), 4 below -0.10 (worst -0.12); the values
    # change slowly there (0.0003 rad per step < 0.35 mrad) so no rate violation is added.
    u_alpha[100:107] = 0.1003 + 0.0003 * np.arange(7)  # 0.1003 .. 0.1021
    u_alpha[99] = 0.1000  # exactly on the limit: not a violation
    u_alpha[98] = 0.0997
    u_v = np.zeros(n)
    # Rate: 5 jumps of 4.5 V per 1 ms step (1.5 x the 3 V/step limit), up and down.
    u_v[200:205] = 4.5 * np.array([1, 0, 1, 0, 1])
    u_v[500] = -10.5  # magnitude violation 1.05 on the negative side; rates 3.5x both ways
    m = compute_metrics(make_series(np.full(n, BAR), np.full(n, BAR), u_alpha=u_alpha, u_v=u_v))
    v = m["violations"]
    assert v["u_alpha"]["count"] == 7
    assert v["u_alpha"]["max_ratio"] == pytest.approx(1.021)
    assert v["u_v"]["count"] == 1
    assert v["u_v"]["max_ratio"] == pytest.approx(1.05)
    assert v["du_v"]["count"] == 6 + 2  # 5 jumps up/down plus the final drop, and -10.5 twice
    assert v["du_v"]["max_ratio"] == pytest.approx(10.5 / 3.0)
    assert v["du_alpha"]["count"] == 2  # onto 0.0997 from 0 and off 0.1021 to 0
    assert v["du_alpha"]["max_ratio"] == pytest.approx(0.1021 / 0.35e-3)


def test_saturated_command_on_its_limits_is_not_a_violation() -> None:
    n = 400
    # A rate-limited ramp at exactly du_max * Ts per step into the magnitude limit.
    u = np.minimum(np.arange(n) * 0.35 * TS, 0.10)
    v = violations(u, np.zeros(n), LIMITS, TS)
    assert v["u_alpha"] == {"count": 0, "max_ratio": pytest.approx(1.0)}
    assert v["du_alpha"]["count"] == 0
    assert v["du_alpha"]["max_ratio"] == pytest.approx(1.0)


def test_asymmetric_limits_use_the_side_of_the_value() -> None:
    limits = ConstraintLimits(-0.05, 0.10, -0.2, 0.35, -5.0, 10.0, -1000.0, 3000.0)
    u_alpha = np.array([0.0, 0.08, 0.0, -0.06, -0.06])
    u_v = np.array([0.0, 0.0, -6.0, -6.0, 0.0])
    v = violations(u_alpha, u_v, limits, TS)
    assert v["u_alpha"]["count"] == 2  # -0.06 < -0.05 twice; 0.08 is fine
    assert v["u_alpha"]["max_ratio"] == pytest.approx(0.06 / 0.05)
    assert v["u_v"]["max_ratio"] == pytest.approx(6.0 / 5.0)
    # Rates: 0.08 up (0.08/0.35e-3 = 228x), 0.08 down vs 0.2e-3 (400x), 0.06 down (300x).
    assert v["du_alpha"]["max_ratio"] == pytest.approx(0.08 / 0.2e-3)
    assert v["du_v"]["max_ratio"] == pytest.approx(6.0 / 1.0)  # -6 V in a step vs 1 V/step
    assert v["du_v"]["count"] == 2  # down by 6 (6x) and up by 6 (2x)


def test_reference_plateaus_of_a_staircase() -> None:
    n = 3000
    setpoint = np.where(np.arange(n) >= 500, 70 * BAR, 10 * BAR)
    reference = np.full(n, 10 * BAR)
    # 500-699 ramps to 30 bar, holds 700-799 (plateau 1), ramps to 45, holds 900-902 (3
    # samples: too short), ramps to 50, holds 1000-1099 (plateau 2), ramps to 70 and stays.
    level = 10 * BAR
    segments = [(200, 30), (100, None), (100, 45), (3, None), (97, 50), (100, None), (200, 70)]
    k = 500
    for length, target in segments:
        if target is None:
            reference[k : k + length] = level
        else:
            reference[k : k + length] = np.linspace(level, target * BAR, length + 1)[1:]
            level = target * BAR
        k += length
    reference[k:] = 70 * BAR
    m = compute_metrics(make_series(setpoint, reference, reference=reference))
    assert m["reference_intermediate_steps"] == 2
    assert m["reference_total_variation_bar"] == pytest.approx(60.0)


def test_smooth_reference_and_raw_setpoint_have_no_plateaus() -> None:
    run = first_order_run(0.17)
    smooth = make_series(run.setpoint, run.pressure, reference=run.pressure)
    assert compute_metrics(smooth)["reference_intermediate_steps"] == 0
    assert compute_metrics(run)["reference_intermediate_steps"] == 0  # reference = setpoint


def test_steps_and_ramps_and_the_largest_is_reported() -> None:
    n = 4001
    k = np.arange(n)
    setpoint = np.full(n, 10 * BAR)
    setpoint[k >= 500] = 30 * BAR  # step +20 bar at 0.5 s
    ramp = (k >= 1500) & (k < 2000)
    setpoint[ramp] = 30 * BAR + 40 * BAR * (k[ramp] - 1499) / 500  # ramp to 70 bar
    setpoint[k >= 2000] = 70 * BAR
    setpoint[k >= 3000] = 70 * BAR + 0.05 * BAR  # 0.05 bar: below the step tolerance
    changes = find_setpoint_changes(setpoint)
    assert [(c.start, c.end, c.kind) for c in changes] == [(500, 500, "step"), (1500, 1999, "ramp")]
    m = compute_metrics(make_series(setpoint, setpoint))
    assert len(m["steps"]) == 2
    assert m["steps"][1]["duration_s"] == pytest.approx(0.499)
    assert m["steps"][1]["size_bar"] == pytest.approx(40.0)
    # P1 = x_d: the ramp's P1 reaches 10 % (34 bar) 49 samples after its start.
    assert m["steps"][1]["t10_s"] == pytest.approx(0.049, abs=1e-9)
    assert m["rise_time_s"] == m["steps"][1]["rise_time_s"]  # the largest |S| is the ramp
    # The 0.05 bar change is no step: it stays in the ramp's window, and P1 (= x_d) goes
    # 0.05 bar beyond the ramp's final value: 0.125 % of its 40 bar.
    assert m["overshoot_pct"] == pytest.approx(0.125)
    assert m["steps"][0]["overshoot_pct"] == 0.0


def test_no_setpoint_change_gives_none() -> None:
    m = compute_metrics(make_series(np.full(100, BAR), np.full(100, 1.5 * BAR)))
    assert m["steps"] == []
    assert m["rise_time_s"] is None and m["settling_time_s"] is None
    assert m["overshoot_pct"] is None
    assert m["steady_state_error_bar"] == pytest.approx(0.5)
    assert m["iae_bar_s"] == pytest.approx(0.5 * 100 * TS)


def test_governor_timing_and_late_commands() -> None:
    n = 1000
    compute = np.full(n, 20e-6)
    compute[::100] = 1e-3  # 10 slow steps of 1 ms
    compute[7] = 3e-3
    run = make_series(np.full(n, BAR), np.full(n, BAR), compute_time=compute, late_commands=4)
    m = compute_metrics(run)
    assert m["governor_step_ms"]["median"] == pytest.approx(0.02)
    assert m["governor_step_ms"]["max"] == pytest.approx(3.0)
    assert 0.02 < m["governor_step_ms"]["p99"] <= 1.0
    assert m["late_commands"] == 4
    plain = make_series(np.full(n, BAR), np.full(n, BAR))
    assert compute_metrics(plain)["governor_step_ms"] is None


def test_non_finite_and_inconsistent_series_are_refused() -> None:
    pressure = np.full(50, BAR)
    pressure[17] = np.nan
    with pytest.raises(MetricsError, match=r"pressure has 1 non-finite sample.*step 17"):
        compute_metrics(make_series(np.full(50, BAR), pressure))
    bad = make_series(np.full(50, BAR), np.full(50, BAR))
    bad.u_v = np.zeros(49)
    with pytest.raises(MetricsError, match="u_v has 49 samples"):
        compute_metrics(bad)
    with pytest.raises(MetricsError, match="at least 2"):
        compute_metrics(make_series(np.full(1, BAR), np.full(1, BAR)))


def test_compare_series_locates_the_largest_difference() -> None:
    a = first_order_run(0.1)
    b = first_order_run(0.1)
    assert all(d.max_abs == 0.0 for d in compare_series(a, b).values())
    b.u_v = b.u_v.copy()
    b.u_v[1234] = 0.5
    diff = compare_series(a, b)
    assert diff["u_v"].max_abs == 0.5 and diff["u_v"].index_of_max == 1234
    assert diff["pressure"].max_abs == 0.0
    assert "q_in" not in diff  # absent from both


def test_overshoot_counts_only_after_the_pressure_reaches_the_target() -> None:
    n = 1000
    k = np.arange(n)
    # 10 -> 100 bar at step 100, 100 -> 90 bar at step 300 while P1 is still near 35 bar.
    setpoint = np.where(k >= 300, 90 * BAR, np.where(k >= 100, 100 * BAR, 10 * BAR))
    pressure = np.full(n, 10 * BAR)
    pressure[100:300] = np.linspace(10 * BAR, 35 * BAR, 200)
    # Up to 90.3 bar (crossing 90 at step 398), down to 89.5 bar (0.5 bar beyond 90), hold.
    pressure[300:401] = np.linspace(35 * BAR, 90.3 * BAR, 101)
    pressure[401:451] = np.linspace(90.3 * BAR, 89.5 * BAR, 51)[1:]
    pressure[451:] = 89.5 * BAR
    m = compute_metrics(make_series(setpoint, pressure))
    up, down = m["steps"]
    assert up["overshoot_pct"] == 0.0  # never reached 100 bar in its window
    assert up["settling_time_s"] is None
    # Before 90 bar is reached, P1 is 55 bar "beyond" it in the step's direction: no overshoot.
    assert down["overshoot_pct"] == pytest.approx(5.0)  # 0.5 bar of 10 after the crossing
    assert down["t10_s"] is None and down["rise_time_s"] is None  # started below the target
    assert m["overshoot_pct"] == 0.0  # the largest step is the 90 bar one
    still_rising = pressure.copy()
    still_rising[401:] = 90.3 * BAR  # stays above 90 bar: never beyond it downwards
    assert compute_metrics(make_series(setpoint, still_rising))["steps"][1]["overshoot_pct"] == 0.0


def test_a_reversal_of_the_setpoint_starts_a_new_change() -> None:
    n = 3000
    k = np.arange(n)
    up = np.clip(10 * BAR + 0.1 * BAR * (k - 99), 10 * BAR, 100 * BAR)  # 100..999 up to 100
    setpoint = up.copy()
    setpoint[1000:1800] = 100 * BAR - 0.1 * BAR * (k[1000:1800] - 999)  # 1000..1799 to 20
    setpoint[1800:] = 20 * BAR
    changes = find_setpoint_changes(setpoint)
    assert [(c.start, c.end, c.kind) for c in changes] == [
        (100, 999, "ramp"),
        (1000, 1799, "ramp"),
    ]
    assert [c.size / BAR for c in changes] == pytest.approx([90.0, -80.0])
    m = compute_metrics(make_series(setpoint, setpoint))
    assert [s["overshoot_pct"] for s in m["steps"]] == [0.0, 0.0]
    # A ramp up to 100 bar followed at once by a step back to 10 bar: a ramp and a step.
    back = up.copy()
    back[1000:] = 10 * BAR
    changes = find_setpoint_changes(back)
    assert [(c.start, c.end, c.kind, c.initial / BAR, c.final / BAR) for c in changes] == [
        (100, 999, "ramp", 10.0, 100.0),
        (1000, 1000, "step", 100.0, 10.0),
    ]


def test_non_finite_commands_are_magnitude_violations() -> None:
    n = 1000
    u_v = np.zeros(n)
    u_v[100:200] = np.nan
    u_v[300:400] = np.inf
    u_v[500] = 10.5  # one finite violation
    u_alpha = np.zeros(n)
    u_alpha[700] = -np.inf
    m = compute_metrics(make_series(np.full(n, BAR), np.full(n, BAR), u_alpha=u_alpha, u_v=u_v))
    v = m["violations"]
    assert v["u_v"] == {"count": 201, "max_ratio": None}
    assert v["u_alpha"] == {"count": 1, "max_ratio": None}
    # Rates to/from non-finite samples are left out; 0 -> 10.5 -> 0 V are 3.5x the rate limit.
    assert v["du_v"]["count"] == 2
    assert v["du_v"]["max_ratio"] == pytest.approx(10.5 / 3.0)
    assert v["du_alpha"] == {"count": 0, "max_ratio": 0.0}
    json.dumps(m, allow_nan=False)  # JSON-safe
