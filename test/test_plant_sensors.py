"""The plant's sensors and actuators: measurement and command delay, ADC resolution, noise.

Closed-form cases: a delayed reading is the ideal one shifted by exactly d/Ts steps, a delayed
command acts exactly that many steps later, a quantised reading is the nearest multiple of the
resolution; with all of them at 0 the plant reads its state as the ideal plant of the paper.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import Probe, assert_equals_offline

from hydro_press_control import model, topics
from hydro_press_control.loop.plant_steppers import (
    ADVANCE,
    SAFE_COMMAND,
    LockstepStepper,
    RealtimeStepper,
)
from hydro_press_control.nodes.in_process import start_system
from hydro_press_control.parameters import ParameterError, PlantParameters
from hydro_press_control.plant import INITIAL_COMMAND, PressPlant
from hydro_press_control.profiles import load_profile
from hydro_press_control.simulation import simulate

BASE = PlantParameters.default()
TS = BASE.step_period
#: A pump step at step STEP_AT: the swashplate starts to move in the step after it.
STEP_AT = 10


def commands(n: int) -> list[tuple[float, float]]:
    """Swashplate step to 0.05 rad at step STEP_AT, the valve a ramp from step 30 on."""
    return [(0.05 if k >= STEP_AT else 0.0, 0.0 if k < 30 else -0.02 * (k - 30)) for k in range(n)]


def state_reading(plant: PressPlant) -> tuple[float, ...]:
    """The plant's state in the order of a Measurement (pressure first)."""
    x_p, v_p, p1, alpha, alpha_rate, x_v, v_v = plant.state.tolist()
    return (p1, x_p, v_p, alpha, alpha_rate, x_v, v_v)


def readings(plant: PressPlant, cmds: list[tuple[float, float]]) -> np.ndarray:
    """The measurements of steps 0..len(cmds) with ``cmds`` applied."""
    rows = [plant.measurement()]
    for u in cmds:
        plant.step(*u)
        rows.append(plant.measurement())
    return np.array(rows)


def test_the_defaults_are_the_ideal_plant_reading_its_state() -> None:
    assert BASE.measurement_delay == BASE.command_delay == BASE.pressure_resolution == 0.0
    plant = PressPlant(BASE)
    for u in commands(60):
        plant.step(*u)
        assert tuple(plant.measurement()) == state_reading(plant)
    # with noise: the state plus the seed's normal draws, one per step (the plant before delays)
    noisy = PressPlant(BASE.replace(pressure_noise_std=2e4, noise_seed=7))
    rng = np.random.default_rng(7)
    got, expected = [], []
    for u in [*commands(40), (0.0, 0.0)]:
        expected.append(noisy.state[model.P1] + rng.normal(0.0, 2e4))
        got.append(noisy.measurement().pressure)
        noisy.step(*u)
    assert got == expected


@pytest.mark.parametrize("delay_steps", [1, 5, 20])
def test_a_measurement_delay_shifts_every_reading_by_exactly_d_over_ts_steps(
    delay_steps: int,
) -> None:
    cmds = commands(120)
    ideal = readings(PressPlant(BASE.replace(pressure_noise_std=1e4)), cmds)
    delayed_params = BASE.replace(pressure_noise_std=1e4, measurement_delay=delay_steps * TS)
    delayed = readings(PressPlant(delayed_params), cmds)
    n = delay_steps
    # before step n the press was at rest: the reading of step 0 is held
    np.testing.assert_array_equal(delayed[:n], np.repeat(ideal[:1], n, axis=0))
    np.testing.assert_array_equal(delayed[n:], ideal[:-n])  # all seven sensors, noise too
    # the pump step of STEP_AT reaches the swashplate reading in the step after, n steps late
    moved = np.flatnonzero(delayed[:, 3] != delayed[0, 3])[0]
    assert moved == STEP_AT + 1 + n


@pytest.mark.parametrize("delay_steps", [1, 2, 12])
def test_a_command_delay_shifts_the_actuators_response_by_exactly_that_many_steps(
    delay_steps: int,
) -> None:
    n = delay_steps
    cmds = commands(120)
    delayed = PressPlant(BASE.replace(command_delay=n * TS))
    # the same plant without the delay, given the initial command for the first n steps
    shifted = PressPlant(BASE)
    alphas = []
    for u, v in zip(cmds, [INITIAL_COMMAND] * n + cmds[:-n], strict=True):
        delayed.step(*u)
        shifted.step(*v)
        np.testing.assert_array_equal(delayed.state, shifted.state)
        alphas.append(delayed.state[model.ALPHA])
    moved = int(np.flatnonzero(np.array(alphas) != alphas[0])[0]) + 1  # steps taken
    assert moved == STEP_AT + 1 + n


def test_the_two_delays_add_up() -> None:
    cmds = commands(80)
    ideal = readings(PressPlant(BASE), cmds)
    both = readings(PressPlant(BASE.replace(measurement_delay=3 * TS, command_delay=2 * TS)), cmds)
    first = np.flatnonzero(ideal[:, 3] != ideal[0, 3])[0]
    assert np.flatnonzero(both[:, 3] != both[0, 3])[0] == first + 5


def test_a_quantised_ramp_reads_the_nearest_multiple_of_the_resolution() -> None:
    q = 250e5 / 2**14  # a 14-bit ADC over 0-250 bar: 1525.9 Pa
    plant = PressPlant(BASE.replace(pressure_resolution=q))
    reads, truth = [], []
    for _ in range(400):  # the pump ramps the pressure up slowly (< 1 level per step)
        plant.step(1e-3, 0.0)
        reads.append(plant.measurement().pressure)
        truth.append(plant.state[model.P1])
    r, p = np.array(reads), np.array(truth)
    assert p[-1] - p[0] > 1e5
    levels = r / q
    np.testing.assert_allclose(levels, np.round(levels), rtol=0, atol=1e-9)
    assert np.max(np.abs(r - p)) <= q / 2 * (1 + 1e-9)
    np.testing.assert_array_equal(np.round(levels), np.round(p / q))  # the nearest level
    steps = np.diff(np.round(levels))
    assert set(np.unique(steps)) <= {0.0, 1.0} and steps.sum() > 70  # every level passed


def test_the_adc_rounds_the_noisy_reading() -> None:
    q = 1525.9
    noisy = PressPlant(BASE.replace(pressure_noise_std=2e4, noise_seed=3))
    both = PressPlant(BASE.replace(pressure_noise_std=2e4, noise_seed=3, pressure_resolution=q))
    for u in commands(50):
        noisy.step(*u)
        both.step(*u)
        assert both.measurement().pressure == round(noisy.measurement().pressure / q) * q
    assert both.pressure_variance == pytest.approx(2e4**2 + q**2 / 12)


def test_a_delay_that_is_not_whole_step_periods_is_refused() -> None:
    with pytest.raises(
        ParameterError,
        match=r"measurement_delay = 0\.0015 s is not a whole .* "
        r"use 0\.001 or 0\.002 s",
    ):
        BASE.replace(measurement_delay=1.5e-3)
    with pytest.raises(ParameterError, match="command_delay"):
        BASE.replace(command_delay=2.5e-4)
    with pytest.raises(ParameterError, match="measurement_delay"):
        BASE.replace(measurement_delay=-1e-3)
    assert PressPlant(BASE.replace(measurement_delay=0.005))._measurement_steps == 5


def test_changing_a_delay_mid_run_holds_what_was_last_read_and_applied() -> None:
    plant = PressPlant(BASE)
    for u in commands(30):
        plant.step(*u)
    last = plant.measurement()
    plant.set_parameters(BASE.replace(measurement_delay=3 * TS, command_delay=2 * TS))
    assert plant.measurement() == last
    applied = plant._applied
    states = []
    for _ in range(3):  # the reading holds until the delayed ones arrive, 3 steps later
        plant.step(0.0, 0.0)
        states.append(state_reading(plant))
        assert plant.measurement() == last
    plant.step(0.0, 0.0)
    assert tuple(plant.measurement()) == states[0] != tuple(last)
    assert applied == commands(30)[-1] and list(plant._commands) == [(0.0, 0.0)] * 2
    plant.set_parameters(BASE)  # off again: the live reading, the command at once
    assert tuple(plant.measurement()) == state_reading(plant)
    assert len(plant._commands) == 0


def test_both_steppers_of_the_node_apply_the_commands_through_the_delay() -> None:
    params = BASE.replace(command_delay=3 * TS, measurement_delay=2 * TS)
    lock = LockstepStepper(PressPlant(params), stop_time_s=0.0, clock_period_s=0.0)
    real = RealtimeStepper(PressPlant(params), epoch_ns=0, command_timeout_s=10.0)
    reference = PressPlant(params)
    for k, u in enumerate(commands(40)):
        assert lock.command(lock.stamp_ns) == ADVANCE
        lock.advance(*u)
        real.command(real.stamp_ns, *u, now_s=k * TS)
        real.tick(now_s=k * TS)
        reference.step(*u)
        for stepper in (lock, real):
            np.testing.assert_array_equal(stepper.plant.state, reference.state)
            assert stepper.plant.measurement() == reference.measurement()
    assert lock.applied == real.applied == commands(40)[-1]  # handed on; the plant delays them
    assert SAFE_COMMAND == INITIAL_COMMAND


def test_a_delayed_quantised_noisy_plant_node_reproduces_the_offline_simulator(
    ros_context,
) -> None:
    sensors = {
        "measurement_delay": 0.005,
        "command_delay": 0.002,
        "pressure_resolution": 1525.9,
        "pressure_noise_std": 2e4,
    }
    duration = 0.4
    probe = Probe(ros_context)
    system = start_system(
        ros_context, case="violent", stop_time=duration, plant=sensors, extra=[probe]
    )
    try:
        assert system.run_until_stopped(timeout_s=120.0), "the lockstep run did not finish"
        last = topics.step_stamp_ns(round(duration / TS), TS)
        system.spin_until(lambda: last in probe.command, 120.0)
        got = probe.series(TS, duration)
    finally:
        system.destroy()
    offline = simulate(load_profile("violent"), BASE.replace(**sensors))
    n = got["pressure"].size
    offline_part = type("Part", (), {k: getattr(offline, k)[:n] for k in got})
    assert_equals_offline(got, offline_part, "delayed plant")
    assert np.all(np.abs(got["pressure"] / 1525.9 - np.round(got["pressure"] / 1525.9)) < 1e-9)
