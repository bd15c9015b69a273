"""The package's default design (docs/beyond_the_paper.md): targets on the paper's cases, on
invented profiles, on presses that differ from the nominal model, after saturation, and stalls."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest

from hydro_press_control.cli.sim import load_parameter_sets
from hydro_press_control.controller import PressureController
from hydro_press_control.governor import make_governor
from hydro_press_control.metrics import compute_metrics
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    PlantParameters,
    config_dir,
)
from hydro_press_control.plant import PressPlant
from hydro_press_control.profiles import Segment, SetpointProfile, load_profile
from hydro_press_control.simulation import simulate

CONSTRAINTS = ("u_alpha", "du_alpha", "u_v", "du_v")
BAR = 1e5
NOMINAL = PlantParameters.default()
#: Pump's largest flow at 70 bar [m^3/s] and the leakage that takes 30 % of it [m^3/(s Pa)].
LEAKAGE_30PCT = 0.3 * NOMINAL.pump_flow_gain * NOMINAL.swashplate_angle_max / 7e6


def violation_count(m: dict[str, Any]) -> int:
    return sum(m["violations"][c]["count"] for c in CONSTRAINTS)


def worst_ratio(m: dict[str, Any]) -> float:
    return max(m["violations"][c]["max_ratio"] for c in CONSTRAINTS)


def profile(
    name: str, initial_bar: float, segments: list[tuple[float, float, float]], duration: float
) -> SetpointProfile:
    return SetpointProfile(
        name,
        initial_bar * BAR,
        duration,
        tuple(Segment(at, to * BAR, ramp) for at, to, ramp in segments),
    )


#: Profiles made up for the default design (config/profiles/): staircases, ramps then steps,
#: fast reversals, the setpoint at setpoint_max and above it, many small steps.
INVENTED = (
    "staircase",
    "ramp_then_step",
    "fast_reversals",
    "setpoint_max",
    "above_setpoint_max",
    "small_steps",
)


@pytest.mark.parametrize("case", ["mild", "violent"])
def test_default_meets_the_targets_on_the_papers_cases(case: str) -> None:
    m = compute_metrics(simulate(load_profile(case)))
    assert violation_count(m) == 0
    assert m["rise_time_s"] <= 0.25
    assert m["overshoot_pct"] <= 3.0
    assert abs(m["steady_state_error_bar"]) <= 0.05


def test_default_is_at_least_three_times_faster_than_the_papers_smooth_rg() -> None:
    _, controller, governor = load_parameter_sets(str(config_dir() / "paper.yaml"))
    paper = compute_metrics(simulate(load_profile("violent"), None, controller, governor))
    default = compute_metrics(simulate(load_profile("violent")))
    assert default["rise_time_s"] * 3.0 < paper["rise_time_s"]


@pytest.mark.parametrize("name", INVENTED)
def test_default_on_invented_profiles(name: str) -> None:
    run = simulate(load_profile(name))
    m = compute_metrics(run)
    assert violation_count(m) == 0
    g = GovernorParameters.default()
    accepted = min(max(run.setpoint[-1], g.setpoint_min), g.setpoint_max)
    assert abs(run.pressure[-1] - accepted) <= 0.05 * BAR
    assert m["stall_count"] == 0
    assert run.pressure.max() <= g.setpoint_max + 0.5 * BAR
    # the limiter never freezes: at most one short hold (14 ms on fast_reversals, where the
    # valve cannot follow a reversal sooner; on above_setpoint_max the reference ends below the
    # unclamped setpoint, which the metric counts)
    assert m["reference_intermediate_steps"] <= 1


# a 10 -> 70 bar step, short enough to run every corner in a few seconds
SHORT_STEP = profile("short_step", 10, [(0.05, 70, 0.0)], 1.8)


def mismatched(
    pump: float, valve: float, bulk: float, volume: float, stiffness: float, leakage: float
) -> PlantParameters:
    """The nominal press with relative deviations (and a leakage coefficient)."""
    return NOMINAL.replace(
        pump_flow_gain=NOMINAL.pump_flow_gain * (1 + pump),
        valve_flow_gain=NOMINAL.valve_flow_gain * (1 + valve),
        bulk_modulus=NOMINAL.bulk_modulus * (1 + bulk),
        dead_volume=NOMINAL.dead_volume * (1 + volume),
        contact_stiffness=NOMINAL.contact_stiffness * (1 + stiffness),
        leakage_coefficient=leakage,
    )


def check_robust(plant: PlantParameters) -> None:
    run = simulate(SHORT_STEP, plant_params=plant)
    m = compute_metrics(run)
    assert worst_ratio(m) <= 1.02
    assert m["stall_count"] == 0
    assert abs(run.pressure[-100:].mean() - 70 * BAR) <= 0.5 * BAR


@pytest.mark.parametrize("leakage", [0.0, LEAKAGE_30PCT])
@pytest.mark.parametrize("pump,valve", list(itertools.product((-0.2, 0.2), repeat=2)))
def test_default_on_the_corners_of_the_declared_uncertainty(
    pump: float, valve: float, leakage: float
) -> None:
    for bulk, volume, stiffness in itertools.product((-0.3, 0.3), repeat=3):
        check_robust(mismatched(pump, valve, bulk, volume, stiffness, leakage))


def test_default_on_random_presses_inside_the_bounds() -> None:
    rng = np.random.default_rng(2024)
    for _ in range(8):
        pump, valve = rng.uniform(-0.2, 0.2, 2)
        bulk, volume, stiffness = rng.uniform(-0.3, 0.3, 3)
        check_robust(
            mismatched(pump, valve, bulk, volume, stiffness, float(rng.uniform(0.0, LEAKAGE_30PCT)))
        )


def mode_switch_run(
    controller: ControllerParameters, governor: GovernorParameters, mode: str
) -> tuple[np.ndarray, int]:
    """30 bar; at 0.5 s the governor switches to ``mode`` with a 120 bar step; at 3 s back to
    smooth with 30 bar.  Returns the pressure [bar] and the out-of-limit command count."""
    plant, ctrl = PressPlant(NOMINAL), PressureController(controller)
    gov = make_governor(governor, controller, mode="smooth")
    m = plant.measurement()
    ctrl.reset(m)
    gov.reset(m.pressure)
    pressure, u_alpha, u_v = [], [], []
    for k in range(6000):
        if k == 500:
            gov.mode = mode
        if k == 3000:
            gov.mode = "smooth"
        setpoint = 120 * BAR if 500 <= k < 3000 else 30 * BAR
        m = plant.measurement()
        out = ctrl.step(m, gov.step(setpoint, m, ctrl.state).reference)
        pressure.append(m.pressure / BAR)
        u_alpha.append(out.u_alpha)
        u_v.append(out.u_v)
        plant.step(out.u_alpha, out.u_v)
    c = controller
    ua, uv = np.array(u_alpha), np.array(u_v)
    tol = 1e-9
    bad = (
        (ua > c.u_alpha_max + tol)
        | (ua < c.u_alpha_min - tol)
        | (uv > c.u_v_max + tol)
        | (uv < c.u_v_min - tol)
    )
    dua, duv = np.diff(ua), np.diff(uv)
    bad[1:] |= (
        (dua > c.du_alpha_max * c.Ts + tol)
        | (dua < c.du_alpha_min * c.Ts - tol)
        | (duv > c.du_v_max * c.Ts + tol)
        | (duv < c.du_v_min * c.Ts - tol)
    )
    return np.array(pressure), int(bad.sum())


@pytest.mark.parametrize("mode", ["none", "lowpass"])
def test_default_recovers_from_saturation_after_a_mode_switch(mode: str) -> None:
    pressure, out_of_limit = mode_switch_run(
        ControllerParameters.default(), GovernorParameters.default(), mode
    )
    assert out_of_limit == 0
    # no limit cycle on the 120 bar plateau, within 0.5 bar 2 s after the step
    assert np.all(np.abs(pressure[2500:3000] - 120) <= 0.5)
    # back on smooth: at the 30 bar setpoint, not held at an infeasible reference
    assert np.all(np.abs(pressure[5000:] - 30) <= 0.5)


def test_papers_design_does_not_recover_from_that_switch() -> None:
    # what the default fixes: the paper's observer integrates the demand and winds up
    _, controller, governor = load_parameter_sets(str(config_dir() / "paper.yaml"))
    pressure, out_of_limit = mode_switch_run(controller, governor, "none")
    assert out_of_limit > 100  # rate limits (its guard keeps the magnitudes only)
    assert np.ptp(pressure[1500:3000]) > 50


def test_a_stall_is_flagged_and_counted() -> None:
    # the paper's prediction (d = 0) against a leaking press: alpha_k stays at 0
    leaking = NOMINAL.replace(leakage_coefficient=LEAKAGE_30PCT)
    _, controller, governor = load_parameter_sets(str(config_dir() / "paper.yaml"))
    run = simulate(load_profile("violent"), leaking, controller, governor)
    m = compute_metrics(run)
    assert m["stall_count"] >= 1 and m["stalled_time_s"] > 0.1
    first = int(np.argmax(run.stalled))
    assert np.all(run.alpha[first - int(governor.stall_time / run.ts) + 1 : first + 1] < 1.0)
    # the default's prediction takes d = d_hat: no stall on the same press
    m = compute_metrics(simulate(load_profile("violent"), leaking))
    assert m["stall_count"] == 0 and m["stalled_time_s"] == 0.0
    assert abs(m["steady_state_error_bar"]) <= 0.05


DECLARED = {
    "uncertainty_pump_gain": 0.2,
    "uncertainty_valve_gain": 0.2,
    "uncertainty_bulk_modulus": 0.3,
    "uncertainty_dead_volume": 0.3,
    "uncertainty_load_stiffness": 0.3,
    "uncertainty_leakage": LEAKAGE_30PCT,
}


def test_uncertainty_factors_are_the_worst_compliance_over_the_weakest_actuator() -> None:
    from hydro_press_control.governor import uncertainty_factors

    c, g = ControllerParameters.default(), GovernorParameters.default()
    assert uncertainty_factors(g, c) == (1.0, 1.0)
    pump, valve = uncertainty_factors(g.replace(**DECLARED), c)
    a2 = c.area_cap**2
    nominal = c.dead_volume / c.bulk_modulus + a2 / g.load_stiffness
    worst = 1.3 * c.dead_volume / (0.7 * c.bulk_modulus) + a2 / (0.7 * g.load_stiffness)
    assert pump == pytest.approx(worst / nominal / 0.8)
    assert valve == pytest.approx(worst / nominal / 0.8)


def test_declared_uncertainty_keeps_the_valve_off_its_limits_on_the_worst_corner() -> None:
    # soft oil, large dead volume, soft load, weak valve: the valve works hardest
    plant = mismatched(0.0, -0.2, -0.3, 0.3, -0.3, LEAKAGE_30PCT)
    plain = compute_metrics(simulate(SHORT_STEP, plant_params=plant))
    declared = compute_metrics(
        simulate(
            SHORT_STEP,
            plant_params=plant,
            # the valve demand's rate is kept off its limit only where it is checked (the
            # default leaves the valve command's rate to the allocator)
            governor_params=GovernorParameters.default().replace(
                **DECLARED, check_valve_demand_rate=True
            ),
        )
    )
    assert plain["violations"]["u_v"]["max_ratio"] > 0.95
    assert declared["violations"]["u_v"]["max_ratio"] < 0.9
    assert declared["violations"]["du_v"]["max_ratio"] < 0.8
    assert violation_count(declared) == 0 and declared["stall_count"] == 0
