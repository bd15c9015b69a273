"""Metrics beyond the paper, in closed form: accepted setpoint, plateau ends, valve loss, bound."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_press_control.metrics import (
    ValveOrifice,
    compute_metrics,
    plateau_end_errors,
    valve_power_loss,
    valve_throttling_power,
)
from hydro_press_control.records import ConstraintLimits
from hydro_press_control.series import RunSeries

TS = 1e-3
BAR = 1e5
LIMITS = ConstraintLimits(-0.1, 0.1, -0.35, 0.35, -10.0, 10.0, -3000.0, 3000.0)
KQ = 1.782e-4  # m^3/(s m sqrt(Pa))
PS = 2.0e7


def series(setpoint: np.ndarray, pressure: np.ndarray, **extra: object) -> RunSeries:
    n = len(setpoint)
    metadata = extra.pop("metadata", {})
    return RunSeries(
        ts=TS,
        t=np.arange(n) * TS,
        setpoint=np.asarray(setpoint, dtype=float),
        reference=np.asarray(setpoint, dtype=float),
        pressure=np.asarray(pressure, dtype=float),
        u_alpha=np.zeros(n),
        u_v=np.zeros(n),
        limits=LIMITS,
        metadata=metadata,
        **extra,
    )


def governor_range(lo: float, hi: float) -> dict:
    return {"parameters": {"reference_governor": {"setpoint_min": lo, "setpoint_max": hi}}}


def test_tracking_against_the_accepted_setpoint() -> None:
    # the operator asks for 250 bar, the governor accepts 190; P1 rises to 190 in first order
    tau, n, k0 = 0.05, 2001, 500
    t = np.arange(n) * TS
    setpoint = np.where(np.arange(n) >= k0, 250 * BAR, 10 * BAR)
    rel = np.clip(t - t[k0], 0.0, None)
    pressure = 10 * BAR + 180 * BAR * (1.0 - np.exp(-rel / tau))
    m = compute_metrics(series(setpoint, pressure, metadata=governor_range(0.0, 190 * BAR)))
    assert m["rise_time_s"] is None  # never 90 % of the way to 250 bar
    acc = m["accepted_setpoint"]
    assert acc["range_bar"] == [0.0, 190.0]
    assert acc["clamped_samples"] == n - k0
    assert acc["rise_time_s"] == pytest.approx(tau * math.log(9), abs=TS**2 / tau)
    assert acc["settling_time_s"] == pytest.approx(tau * math.log(50), abs=1e-4)
    assert acc["steps"][0]["to_bar"] == 190.0
    final = 180 * math.exp(-(t[-1] - t[k0]) / tau)
    assert acc["plateau_end_errors"][-1]["error_bar"] == pytest.approx(-final, abs=1e-9)
    # without the governor's range the setpoint is taken as accepted
    plain = compute_metrics(series(setpoint, pressure))["accepted_setpoint"]
    assert plain["range_bar"] is None and plain["clamped_samples"] == 0
    assert plain["rise_time_s"] is None


def test_error_at_the_end_of_every_plateau() -> None:
    n = 1500
    k = np.arange(n)
    setpoint = np.select([k < 500, k < 1000], [10 * BAR, 30 * BAR], 50 * BAR)
    error = np.select([k < 500, k < 1000], [0.0, 0.3 * BAR], -0.1 * BAR)
    # the last 10 ms of each plateau carry a constant error, earlier samples something else
    pressure = setpoint + np.where(k % 500 >= 490, error, 5 * BAR)
    ends = plateau_end_errors(k * TS, setpoint, pressure)
    assert [e["t_s"] for e in ends] == pytest.approx([0.499, 0.999, 1.499])
    assert [e["setpoint_bar"] for e in ends] == [10.0, 30.0, 50.0]
    assert [e["error_bar"] for e in ends] == pytest.approx([0.0, 0.3, -0.1])
    assert [e["duration_s"] for e in ends] == pytest.approx([0.499, 0.499, 0.499])
    m = compute_metrics(series(setpoint, pressure))
    assert m["plateau_end_error_max_bar"] == pytest.approx(0.3)
    assert len(m["accepted_setpoint"]["plateau_end_errors"]) == 3


def test_a_ramp_is_no_plateau() -> None:
    setpoint = np.concatenate(
        [np.full(100, 10 * BAR), np.linspace(10, 20, 50)[1:] * BAR, np.full(100, 20 * BAR)]
    )
    ends = plateau_end_errors(np.arange(len(setpoint)) * TS, setpoint, setpoint)
    assert len(ends) == 2 and [e["setpoint_bar"] for e in ends] == [10.0, 20.0]


def test_valve_throttling_power_in_closed_form() -> None:
    valve = ValveOrifice(KQ, PS, 0.0)
    pressure = np.array([10 * BAR, 10 * BAR, 70 * BAR, 70 * BAR])
    spool = np.array([5e-4, -5e-4, 1e-3, 0.0])
    power = valve_throttling_power(pressure, spool, valve)
    expected = [
        KQ * 5e-4 * (190 * BAR) ** 1.5,
        KQ * 5e-4 * (10 * BAR) ** 1.5,
        KQ * 1e-3 * (130 * BAR) ** 1.5,
        0.0,
    ]
    assert power == pytest.approx(expected, rel=1e-12)
    # flow times drop: the orifice law's Q_v = k_q x_v sqrt(dP)
    assert power[0] == pytest.approx(KQ * 5e-4 * math.sqrt(190 * BAR) * 190 * BAR)


def test_valve_power_loss_uses_the_run_parameters() -> None:
    n = 1000
    p = np.full(n, 10 * BAR)
    spool = np.full(n, 2e-4)
    plant = {"press_plant": {"valve_flow_gain": KQ, "supply_pressure": PS, "tank_pressure": 0.0}}
    run = series(p, p, valve_position=spool, metadata={"parameters": plant})
    loss = valve_power_loss(run)
    watts = KQ * 2e-4 * (190 * BAR) ** 1.5
    assert loss["mean_kw"] == pytest.approx(watts / 1e3)
    assert loss["peak_kw"] == pytest.approx(watts / 1e3)
    assert loss["energy_kj"] == pytest.approx(watts * n * TS / 1e3)
    assert loss["source"] == "press_plant parameters"
    # the controller's nominal k_q k_x per volt gives the same valve
    ctrl = {
        "pressure_controller": {
            "valve_flow_gain": KQ * 1e-4,
            "valve_position_gain": 1e-4,
            "supply_pressure": PS,
            "tank_pressure": 0.0,
        }
    }
    nominal = valve_power_loss(series(p, p, valve_position=spool, metadata={"parameters": ctrl}))
    assert nominal["mean_kw"] == pytest.approx(loss["mean_kw"])
    assert valve_power_loss(series(p, p)) is None  # no spool position
    assert compute_metrics(series(p, p, valve_position=spool))["valve_power_loss"] is None


def test_bound_ratio_matches_steps_by_time() -> None:
    tau, n, k0 = 0.1, 2001, 500
    t = np.arange(n) * TS
    setpoint = np.where(np.arange(n) >= k0, 70 * BAR, 10 * BAR)
    pressure = 10 * BAR + 60 * BAR * (1.0 - np.exp(-np.clip(t - t[k0], 0, None) / tau))
    run = series(setpoint, pressure)
    m = compute_metrics(run, bound={"steps": [{"t_s": 0.5, "rise_time_s": 0.05}]})
    assert m["bound_ratio"] == pytest.approx(tau * math.log(9) / 0.05, abs=TS**2 / tau / 0.05)
    assert m["bound_ratios"][0]["bound_rise_time_s"] == 0.05
    other = compute_metrics(run, bound={"steps": [{"t_s": 0.7, "rise_time_s": 0.05}]})
    assert other["bound_ratio"] is None
    assert compute_metrics(run)["bound_ratio"] is None


def test_simulated_run_reports_the_new_metrics() -> None:
    from hydro_press_control.profiles import load_profile
    from hydro_press_control.simulation import simulate

    m = compute_metrics(simulate(load_profile("mild")))
    assert m["accepted_setpoint"]["range_bar"] == [0.0, 190.0]
    assert m["accepted_setpoint"]["rise_time_s"] == m["rise_time_s"]
    loss = m["valve_power_loss"]
    assert loss["source"] == "press_plant parameters"
    assert 0.0 < loss["mean_kw"] <= loss["peak_kw"] < KQ * 1e-3 * PS**1.5 / 1e3
    assert len(m["accepted_setpoint"]["plateau_end_errors"]) == 2
