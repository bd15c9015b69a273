"""The model blocks one at a time: actuators (5)-(8), flow (3), allocator (17), (22), DOB (12)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_press_control import model
from hydro_press_control._jit import njit
from hydro_press_control.controller import (
    Feedback,
    PressureController,
    allocator_coefficients,
    controller_constants,
    controller_law,
    valve_inversion,
)
from hydro_press_control.parameters import ControllerParameters, PlantParameters, config_dir
from hydro_press_control.plant import PressPlant
from hydro_press_control.records import ControllerState, Measurement
from hydro_press_control.rk4 import rk4_stepper


def _actuator_derivatives(
    state: tuple[float, float],
    command: float,
    bw: float,
    vg: float,
    lo: float,
    hi: float,
    rate: float,
) -> tuple[float, float]:
    position, velocity = state
    return velocity, model.actuator_acceleration(
        position, velocity, command, bw, vg, lo, hi, -rate, rate
    )


# the package's one RK4 (the plant's and the prediction's), on the actuator block alone
_actuator_step = rk4_stepper(njit(_actuator_derivatives, cache=False))


def simulate_actuator(
    command: float,
    omega: float,
    zeta: float,
    lo: float,
    hi: float,
    rate: float,
    t_end: float,
    dt: float = 1e-4,
) -> tuple[np.ndarray, ...]:
    """RK4 of the actuator block alone, from rest, for a step command."""
    bw, vg = model.actuator_gains(omega, zeta)
    n = round(t_end / dt)
    state = (0.0, 0.0)
    t = np.arange(n + 1) * dt
    states = [state]
    args = (float(command), bw, vg, float(lo), float(hi), float(rate))
    for _ in range(n):
        state = _actuator_step(state, dt, args)
        states.append(state)
    positions, velocities = np.array(states).T
    return t, positions, velocities


@pytest.mark.parametrize("omega,zeta", [(25.0, 1.0), (200.0, 1.0), (200.0, 0.5)])
def test_actuator_linear_region_matches_transfer_function_7(omega: float, zeta: float) -> None:
    # small step: the velocity demand omega/(2 zeta) u stays well inside the rate limit
    u = 1e-3
    t, pos, _ = simulate_actuator(u, omega, zeta, -1.0, 1.0, 10.0, 8.0 / omega, dt=0.02 / omega)
    if zeta == 1.0:
        expected = u * (1.0 - (1.0 + omega * t) * np.exp(-omega * t))
    else:
        wd = omega * math.sqrt(1 - zeta**2)
        phi = math.acos(zeta)
        expected = u * (
            1 - np.exp(-zeta * omega * t) / math.sqrt(1 - zeta**2) * np.sin(wd * t + phi)
        )
    assert np.max(np.abs(pos - expected)) < 1e-6 * u


def test_actuator_respects_magnitude_and_rate_limits_outside_linear_region() -> None:
    # the pump: a huge command saturates at 0.1 rad, moving no faster than 0.35 rad/s
    t, pos, vel = simulate_actuator(5.0, 25.0, 1.0, -0.1, 0.1, 0.35, 1.5, dt=1e-4)
    assert np.max(vel) <= 0.35 + 1e-9
    assert np.max(vel) > 0.34  # the rate limit binds
    assert pos[-1] == pytest.approx(0.1, abs=1e-4)
    assert np.max(pos) <= 0.1 + 1e-6
    # rate-limited: it takes at least 0.1 / 0.35 s to get there
    assert t[np.argmax(pos >= 0.099)] >= 0.1 / 0.35


def test_valve_flow_and_inversion_round_trip_3_22() -> None:
    c = ControllerParameters.default()
    for pressure in (1e5, 3e6, 7e6, 1.5e7, 1.95e7):
        for q in (-6e-4, -1e-5, 0.0, 2e-6, 3e-4):
            u_v = valve_inversion(
                q,
                pressure,
                c.valve_flow_gain,
                c.supply_pressure,
                c.tank_pressure,
                c.pressure_margin,
            )
            back = model.valve_flow(
                pressure, u_v, c.valve_flow_gain, c.supply_pressure, c.tank_pressure
            )
            assert back == pytest.approx(q, rel=1e-12, abs=1e-18)


def test_valve_inversion_is_guarded_near_supply_and_tank_pressure() -> None:
    c = ControllerParameters.default()
    bound = 1e-4 / (c.valve_flow_gain * math.sqrt(c.pressure_margin))
    for pressure, q in (
        (c.supply_pressure, 1e-4),
        (c.supply_pressure + 1e6, 1e-4),
        (c.tank_pressure, -1e-4),
        (c.tank_pressure - 1e5, -1e-4),
    ):
        u_v = valve_inversion(
            q, pressure, c.valve_flow_gain, c.supply_pressure, c.tank_pressure, c.pressure_margin
        )
        assert math.isfinite(u_v)
        assert abs(u_v) == pytest.approx(bound)


def test_reversed_pressure_drop_reverses_valve_flow() -> None:
    # P1 above Ps with the valve open to supply: oil flows back, no NaN
    q = model.valve_flow(2.1e7, 1e-3, 1.782e-4, 2.0e7, 0.0)
    assert q < 0.0 and math.isfinite(q)


def allocator_response(coeffs: tuple[float, ...], omega: float, ts: float) -> complex:
    b0, b1, b2, a1, a2 = coeffs
    z = np.exp(1j * omega * ts)
    return (b0 + b1 / z + b2 / z**2) / (1 + a1 / z + a2 / z**2)


def test_discrete_allocator_pair_sums_to_one_and_matches_17_at_low_frequency() -> None:
    c = ControllerParameters.default()
    coeffs = allocator_coefficients(c.T_da, c.zeta_da, c.Ts)
    assert allocator_response(coeffs, 0.0, c.Ts) == pytest.approx(1.0, abs=1e-9)
    for omega in (0.1, 1.0, 6.67, 30.0, 300.0):
        hp = allocator_response(coeffs, omega, c.Ts)
        s = 1j * omega
        den = c.T_da**2 * s**2 + 2 * c.zeta_da * c.T_da * s + 1
        hp_c = (2 * c.zeta_da * c.T_da * s + 1) / den
        hv_c = c.T_da**2 * s**2 / den
        assert abs(hp - hp_c) < 1e-3 * max(1.0, abs(hp_c))
        assert abs((1 - hp) - hv_c) < 1e-3 * max(1.0, abs(hv_c))


def test_controller_splits_flow_so_pump_and_valve_sum_to_the_virtual_flow() -> None:
    c = ControllerParameters.default().replace(
        allocator="midrange", limit_command_rate=False
    )  # (21) unguarded
    ctrl = PressureController(c)
    rest = Measurement(1e6, 2.3e-4, 0.0, 0.0, 0.0, 0.0, 0.0)
    ctrl.reset(rest)
    rng = np.random.default_rng(1)
    for reference in 1e6 + rng.normal(0, 2e5, 200):
        out = ctrl.step(rest, float(reference))
        assert out.q_pump + out.q_valve == pytest.approx(out.q_in, rel=1e-12, abs=1e-20)
        assert out.u_alpha == pytest.approx(out.q_pump / c.pump_flow_gain)


def test_constraint_aware_allocator_gives_the_valve_what_the_swashplate_does_not_deliver() -> None:
    c = ControllerParameters.default().replace(allocator="constraint_aware")
    cc = controller_constants(c)
    rng = np.random.default_rng(1)
    state = ControllerState(observer_pressure=1e6, reference_prev=1e6)
    for reference in 1e6 + rng.normal(0, 3e6, 300):
        swashplate, rate = float(rng.uniform(-0.1, 0.1)), float(rng.normal(0, 0.2))
        pressure = float(rng.uniform(0.5e6, 1.5e7))
        feedback = Feedback(
            pressure,
            2.3e-4,
            float(rng.normal(0, 1e-3)),
            swashplate,
            rate,
            float(rng.uniform(-10, 10)),
        )
        out, _demand, nxt = controller_law(state, feedback, float(reference), cc)
        u_alpha, u_v, q_in, q_pump, q_valve = out
        u_alpha_prev, u_v_prev = state.u_alpha_prev, state.u_v_prev
        # the next state holds the commands and the reference as the previous ones
        assert (nxt.u_alpha_prev, nxt.u_v_prev, nxt.reference_prev) == (u_alpha, u_v, reference)
        state = nxt
        tau_v = 2 * c.valve_damping / c.valve_natural_frequency
        assert q_valve + c.pump_flow_gain * (swashplate + tau_v * rate) == pytest.approx(
            q_in, rel=1e-9, abs=1e-15
        )
        assert q_pump == pytest.approx(c.pump_flow_gain * u_alpha)
        # both commands inside the magnitude and the per-step rate limits of (24)
        assert c.u_alpha_min <= u_alpha <= c.u_alpha_max
        assert c.u_v_min <= u_v <= c.u_v_max
        assert c.du_alpha_min * c.Ts - 1e-15 <= u_alpha - u_alpha_prev
        assert u_alpha - u_alpha_prev <= c.du_alpha_max * c.Ts + 1e-15
        assert c.du_v_min * c.Ts - 1e-12 <= u_v - u_v_prev <= c.du_v_max * c.Ts + 1e-12


def test_non_finite_measurement_gives_the_safe_state_and_keeps_the_state() -> None:
    c = ControllerParameters.default()
    ctrl = PressureController(c)
    good = Measurement(1e6, 2.3e-4, 0.0, 0.0, 0.0, 0.0, 0.0)
    ctrl.reset(good)
    assert ctrl.step(good, 1.2e6).u_alpha != 0.0
    state = ctrl.state
    for bad in (good._replace(pressure=math.nan), good._replace(piston_velocity=math.inf)):
        out = ctrl.step(bad, 1.2e6)
        # one rate-limited step of the guard reaches the safe state from the first command
        assert out == ctrl.hold_output() == (0.0, 0.0, 0.0, 0.0, 0.0)
        assert ctrl.refusal == "not finite"
        # the observer and allocator keep their state; the state records the command sent
        keep = [
            "observer_pressure",
            "disturbance",
            "allocator_z1",
            "allocator_z2",
            "reference_prev",
        ]
        np.testing.assert_array_equal(
            [getattr(ctrl.state, name) for name in keep], [getattr(state, name) for name in keep]
        )
        assert ctrl.state.u_alpha_prev == ctrl.state.u_v_prev == 0.0


def test_non_finite_reference_is_replaced_by_the_last_valid_one() -> None:
    c = ControllerParameters.default()
    a, b = PressureController(c), PressureController(c)
    good = Measurement(1e6, 2.3e-4, 0.0, 0.0, 0.0, 0.0, 0.0)
    a.reset(good)
    b.reset(good)
    a.step(good, 1.2e6)
    b.step(good, 1.2e6)
    for bad in (math.nan, -math.inf):
        out = a.step(good, bad)
        assert out == b.step(good, 1.2e6)  # as if the reference had stayed at 1.2e6
        assert all(math.isfinite(v) for v in out)


def test_controller_never_initialises_from_a_non_finite_measurement() -> None:
    ctrl = PressureController(ControllerParameters.default())
    nan_first = Measurement(math.nan, 2.3e-4, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert ctrl.step(nan_first, 1e6) == ctrl.hold_output()
    assert not ctrl.initialized
    out = ctrl.step(nan_first._replace(pressure=1e6), 1.1e6)
    assert ctrl.initialized and all(math.isfinite(v) for v in out)
    assert np.all(np.isfinite(ctrl.state))


def closed_loop(
    plant_params: PlantParameters, c: ControllerParameters, reference: float, steps: int
) -> tuple[PressPlant, PressureController, np.ndarray]:
    plant = PressPlant(plant_params)
    ctrl = PressureController(c)
    ctrl.reset(plant.measurement())
    d_hat = np.empty(steps)
    for k in range(steps):
        out = ctrl.step(plant.measurement(), reference)
        plant.step(out.u_alpha, out.u_v)
        d_hat[k] = ctrl.state.disturbance
    return plant, ctrl, d_hat


def test_observer_converges_to_constant_leakage_disturbance_theorem_1() -> None:
    # leakage Ct (P1 - P2) is a disturbance the nominal model does not have: d = -Ct (P1 - P2)
    ct = 2e-12
    plant_params = PlantParameters.default().replace(leakage_coefficient=ct)
    c = ControllerParameters.default()
    plant, _, d_hat = closed_loop(plant_params, c, 1e6, 8000)
    d_true = -ct * (plant.state[model.P1] - plant_params.rod_pressure)
    assert d_hat[-1] == pytest.approx(d_true, rel=1e-3)
    assert plant.state[model.P1] == pytest.approx(1e6, abs=500.0)
    # the pump makes up the leakage the observer found, the valve is back at the centre
    assert plant.state[model.ALPHA] * plant_params.pump_flow_gain == pytest.approx(
        -d_true, rel=1e-3
    )
    assert abs(plant.state[model.X_V]) < 1e-9


def test_observer_error_poles_are_stable_and_well_damped() -> None:
    c = ControllerParameters.default()
    h = c.bulk_modulus / c.dead_volume
    poles = np.roots([1.0, c.k1, c.k2 * h])
    assert np.all(poles.real < 0)
    zeta = -poles.real[0] / abs(poles[0])
    assert zeta > 0.7


def test_tracking_under_model_mismatch() -> None:
    # plant with 20 % softer oil, 10 % weaker pump and leakage; controller keeps the nominal set
    plant_params = PlantParameters.default().replace(
        bulk_modulus=0.8e9, pump_flow_gain=0.9 * 6.56e-3, leakage_coefficient=1e-12
    )
    c = ControllerParameters.default()
    plant, _, _ = closed_loop(plant_params, c, 2.0e6, 4000)
    assert plant.state[model.P1] == pytest.approx(2.0e6, abs=2e3)


def test_plant_integration_converges_when_the_step_is_halved() -> None:
    base = PlantParameters.default()
    # the paper's controller: the default's converges to round-off already at 5 substeps
    c = ControllerParameters.from_file(config_dir() / "paper.yaml")
    finals = []
    for substeps in (5, 10, 20):
        plant = PressPlant(base.replace(substeps=substeps))
        ctrl = PressureController(c)
        ctrl.reset(plant.measurement())
        traj = []
        for k in range(600):
            ref = 1e6 + min(k, 300) * 2e4  # a 60 bar ramp in 0.3 s, then hold
            out = ctrl.step(plant.measurement(), ref)
            plant.step(out.u_alpha, out.u_v)
            traj.append(plant.state[model.P1])
        finals.append(np.array(traj))
    err_10 = np.max(np.abs(finals[1] - finals[2]))
    err_5 = np.max(np.abs(finals[0] - finals[2]))
    assert err_10 < 1.0  # Pa: 10 substeps are converged
    assert err_10 < err_5  # and halving the step reduces the error


def test_plant_starts_in_static_equilibrium_and_stays() -> None:
    p = PlantParameters.default()
    plant = PressPlant(p)
    x0 = plant.state.copy()
    for _ in range(500):
        plant.step(0.0, 0.0)
    assert plant.state[model.P1] == pytest.approx(x0[model.P1], abs=1e-3)
    assert plant.state[model.X_P] == pytest.approx(x0[model.X_P], abs=1e-12)
    # the contact carries A1 P1 - A2 P2 + m g
    force = p.area_cap * p.initial_pressure - p.area_rod * p.rod_pressure + p.mass * p.gravity
    assert p.contact_stiffness * x0[model.X_P] == pytest.approx(force)


def test_plant_relief_valve_caps_the_pressure() -> None:
    p = PlantParameters.default()
    plant = PressPlant(p)
    for _ in range(4000):  # pump fully open, valve to supply: pressure rises to the relief
        plant.step(0.1, 10.0)
    assert plant.state[model.P1] < p.relief_pressure + 1.5e6
    assert plant.state[model.P1] > p.supply_pressure


def test_plant_refuses_non_finite_commands_and_noise_is_seeded() -> None:
    p = PlantParameters.default().replace(pressure_noise_std=2e4, noise_seed=7)
    a, b = PressPlant(p), PressPlant(p)
    with pytest.raises(ValueError, match="non-finite"):
        a.step(math.nan, 0.0)
    assert a.step_index == 0
    seq_a, seq_b = [], []
    for _ in range(50):
        a.step(0.0, 0.0)
        b.step(0.0, 0.0)
        seq_a.append(a.measurement().pressure)
        seq_b.append(b.measurement().pressure)
    assert seq_a == seq_b
    assert 1e4 < np.std(np.array(seq_a)) < 4e4


def test_pressure_never_falls_below_vacuum() -> None:
    from hydro_press_control.cli.sim import load_parameter_sets
    from hydro_press_control.parameters import config_dir
    from hydro_press_control.profiles import Segment, SetpointProfile
    from hydro_press_control.simulation import simulate

    # the paper's controller without a governor drives the valve to tank hard
    _, paper, _ = load_parameter_sets(str(config_dir() / "paper.yaml"))
    run = simulate(
        SetpointProfile("zero", 1e6, 1.5, (Segment(0.2, 0.0),)),
        controller_params=paper,
        mode="none",
    )
    assert run.pressure.min() >= model.CAVITATION_PRESSURE - 1e3
    assert run.pressure.min() < 0.0  # the valve to tank does pull it down to vacuum
