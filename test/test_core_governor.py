"""Reference governors (23)-(27): bisection bounds, the smooth limiter, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_press_control.controller import PressureController
from hydro_press_control.governor import make_governor
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    ParameterError,
    PlantParameters,
)
from hydro_press_control.plant import PressPlant
from hydro_press_control.profiles import SetpointProfile, load_profile
from hydro_press_control.records import GovernorOutput
from hydro_press_control.simulation import simulate


@pytest.fixture()
def at_rest() -> tuple[PressPlant, PressureController]:
    plant = PressPlant(PlantParameters.default())
    ctrl = PressureController(ControllerParameters.default())
    ctrl.reset(plant.measurement())
    return plant, ctrl


def governor(mode: str):
    g = make_governor(GovernorParameters.default(), ControllerParameters.default(), mode=mode)
    g.reset(1e6)
    return g


@pytest.mark.parametrize("mode", ["nominal", "smooth"])
def test_rg_returns_alpha_one_when_nothing_binds(mode: str, at_rest) -> None:
    plant, ctrl = at_rest
    g = governor(mode)
    out = g.step(1.05e6, plant.measurement(), ctrl.state)  # a 0.5 bar request
    assert out.alpha == 1.0
    assert out.iterations == 1
    assert not out.violation_foreseen and not out.hold_infeasible
    assert 1e6 < out.reference <= 1.05e6


@pytest.mark.parametrize("mode", ["nominal", "smooth"])
def test_rg_returns_alpha_zero_when_nothing_is_feasible(mode: str, at_rest) -> None:
    plant, ctrl = at_rest
    # the paper's allocator (the constraint-aware one limits the pump's rate itself)
    midrange = ControllerParameters.default().replace(allocator="midrange")
    g = make_governor(GovernorParameters.default(), midrange, mode=mode)
    g.reset(1e6)
    # the pump was commanded to 0.09 rad last step: whatever the reference, the next command
    # (near 0) breaks the 0.35 mrad-per-step rate limit
    state = ctrl.state._replace(u_alpha_prev=0.09)
    out = g.step(5e6, plant.measurement(), state)
    assert out.alpha == 0.0
    assert out.violation_foreseen and out.hold_infeasible
    assert out.reference == 1e6  # held
    assert out.iterations == 1 + GovernorParameters.default().bisection_iterations + 1


def test_rg_bisection_finds_the_boundary(at_rest) -> None:
    plant, ctrl = at_rest
    g = governor("none")
    g.mode = "nominal"
    # a 60 bar target straight into the RG (no filter in front): it must cut it down
    g._filtered = 7e6
    out = g.step(7e6, plant.measurement(), ctrl.state)
    assert 0.0 < out.alpha < 1.0
    assert out.violation_foreseen
    assert out.iterations == 11


@pytest.mark.parametrize("floor", [0.0, 0.1])
def test_smooth_rate_never_exceeds_alpha_times_m_f(floor: float) -> None:
    params = GovernorParameters.default().replace(rate_bound_floor=floor)
    result = simulate(load_profile("violent"), governor_params=params, mode="smooth")
    m_f = params.rate_bound
    rate = np.diff(result.filtered_setpoint) / result.ts
    bound = np.maximum(result.alpha[:-1], floor) * m_f  # (27) uses alpha_{k-1}
    assert np.all(np.abs(rate) <= bound * (1 + 1e-9) + 1e-6)
    assert np.max(np.abs(rate)) > 0.99 * m_f  # the limiter does bind in case 2


@pytest.mark.parametrize("mode", ["nominal", "smooth"])
def test_revised_reference_stays_between_previous_and_target(mode: str) -> None:
    r = simulate(load_profile("violent"), mode=mode)
    prev, target, ref = r.reference[:-1], r.filtered_setpoint[1:], r.reference[1:]
    lo, hi = np.minimum(prev, target), np.maximum(prev, target)
    assert np.all(ref >= lo - 1e-6) and np.all(ref <= hi + 1e-6)


def test_lowpass_is_the_first_order_filter() -> None:
    profile = SetpointProfile(
        name="step",
        initial=1e6,
        duration=1.0,
        segments=(load_profile("mild").segments[0].__class__(0.1, 3e6),),
    )
    r = simulate(profile, mode="lowpass")
    tau = GovernorParameters.default().lowpass_time_constant
    t = r.t[r.t >= 0.1]
    expected = 3e6 - 2e6 * np.exp(-(t - 0.1 + r.ts) / tau)
    assert np.max(np.abs(r.reference[r.t >= 0.1] - expected)) < 1.0


def test_mode_switch_is_bumpless_and_checked(at_rest) -> None:
    plant, ctrl = at_rest
    g = governor("smooth")
    m = plant.measurement()
    refs = [g.step(3e6, m, ctrl.state).reference for _ in range(50)]
    g.mode = "lowpass"
    after = g.step(3e6, m, ctrl.state).reference
    assert abs(after - refs[-1]) < 0.02 * 2e6  # continues from where it was
    with pytest.raises(ParameterError, match="mode"):
        g.mode = "fast"


def test_non_finite_setpoint_is_ignored_and_out_of_range_is_clamped(at_rest) -> None:
    plant, ctrl = at_rest
    g = governor("none")
    m = plant.measurement()
    assert g.step(2e6, m, ctrl.state).reference == 2e6
    for bad in (math.nan, math.inf, -math.inf):
        out = g.step(bad, m, ctrl.state)
        assert out.setpoint_rejected and out.reference == 2e6
    high = g.step(1e9, m, ctrl.state)
    assert high.setpoint_clamped and high.reference == GovernorParameters.default().setpoint_max
    low = g.step(-5e5, m, ctrl.state)
    assert low.setpoint_clamped and low.reference == 0.0


@pytest.mark.parametrize("mode", ["nominal", "smooth"])
def test_rg_holds_the_reference_on_a_broken_state(mode: str, at_rest) -> None:
    plant, ctrl = at_rest
    g = governor(mode)
    m = plant.measurement()
    state = ctrl.state._replace(observer_pressure=math.nan)
    out: GovernorOutput = g.step(3e6, m, state)
    assert out.alpha == 0.0 and out.hold_infeasible and out.reference == 1e6
    out = g.step(3e6, m._replace(pressure=math.inf), ctrl.state)
    assert out.alpha == 0.0 and out.reference == 1e6
    assert math.isfinite(out.reference)


def test_reset_ignores_a_non_finite_pressure(at_rest) -> None:
    plant, ctrl = at_rest
    for mode in ("smooth", "nominal", "lowpass"):
        g = governor(mode)
        g.reset(math.nan)
        assert g.reference == 1e6
        out = g.step(3e6, plant.measurement(), ctrl.state)
        assert math.isfinite(out.reference) and math.isfinite(out.filtered_setpoint)


def test_set_parameters_keeps_the_reference_and_mode(at_rest) -> None:
    plant, ctrl = at_rest
    g = governor("smooth")
    m = plant.measurement()
    for _ in range(20):
        g.step(3e6, m, ctrl.state)
    ref = g.reference
    g.set_parameters(controller_params=ControllerParameters.default().replace(c1=12.0))
    assert g.reference == ref and g.mode == "smooth"
    g.set_parameters(GovernorParameters.default().replace(mode="nominal"))
    assert g.mode == "nominal" and g.reference == ref
