"""The nodes' loop protocol objects, driven directly (no ROS): gate, watchdogs, steppers, pacer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_press_control import topics
from hydro_press_control.bag.progress import Progress
from hydro_press_control.loop.plant_steppers import (
    ADVANCE,
    DUPLICATE,
    FUTURE,
    IGNORED,
    PAST,
    REPEAT,
    SAFE_COMMAND,
    TAKEN,
    LockstepStepper,
    RealtimeStepper,
    RecorderPacer,
)
from hydro_press_control.loop.prediction_model import PredictionModel, RefusedParametersError
from hydro_press_control.loop.statistics import RealtimeStatistics
from hydro_press_control.loop.step_gate import SKIPPED, USE, WAIT, StepGate, lockstep_reference
from hydro_press_control.loop.watchdogs import CommandTimeout, InputWatchdog, SafeState
from hydro_press_control.parameters import ControllerParameters, ParameterError, PlantParameters
from hydro_press_control.plant import PressPlant

TS_NS = 1_000_000  # the package's Ts = 1 ms
NON_FINITE = (math.nan, math.inf, -math.inf)


def plant() -> PressPlant:
    return PressPlant(PlantParameters.default())


def state(p: PressPlant) -> np.ndarray:
    return np.array(p.measurement())


# ------------------------------------------------------------------------------ StepGate


def test_step_gate_computes_once_and_replays_only_a_repeat() -> None:
    gate: StepGate[str] = StepGate()
    assert not gate.answered(0)
    gate.record(0, "k0")
    assert gate.answered(0) and not gate.answered(TS_NS)
    assert gate.replay(0, repeated=True) == "k0"
    assert gate.replay(0, repeated=False) is None  # a second copy of another input: nothing
    gate.record(TS_NS, "k1")
    assert gate.answered(0)  # an older step is never computed again
    assert gate.replay(0, repeated=True) is None  # nor answered with the newer outputs
    gate.reset()
    assert (gate.done, gate.outputs) == (-1, None) and not gate.answered(0)


# ------------------------------------------------------------------------------ InputWatchdog


def test_input_watchdog_enters_the_safe_state_once_and_resumes_when_fresh() -> None:
    dog = InputWatchdog(timeout_s=0.5)
    dog.measurement(0.0, finite=True)
    assert dog.stale(0.4) == [] and dog.expire(0.4) == ([], False)
    assert dog.on_step(0.4, True) is SafeState.CONTROL
    assert dog.expire(0.6) == (["pressure"], True)
    assert dog.expire(0.7) == (["pressure"], False)  # entered once
    assert (dog.safe, dog.entries) == (True, 1)
    assert dog.on_step(0.7, True) is SafeState.HOLD  # still stale: hold
    dog.measurement(0.8, finite=True)
    assert dog.on_step(0.8, False) is SafeState.HOLD  # fresh but not finite: hold
    assert dog.on_step(0.8, True) is SafeState.RESUME
    assert dog.on_step(0.8, True) is SafeState.CONTROL and not dog.safe


@pytest.mark.parametrize("value", NON_FINITE)
def test_a_sensor_stuck_at_a_non_finite_value_counts_as_stale(value: float) -> None:
    dog = InputWatchdog(timeout_s=0.5)
    dog.measurement(0.0, finite=True)
    for k in range(1, 10):  # a measurement every 0.1 s, all non-finite
        dog.measurement(0.1 * k, finite=math.isfinite(value))
    assert dog.stale(0.9) == ["pressure"]
    assert dog.expire(0.9) == (["pressure"], True)


def test_the_reference_counts_only_after_a_first_one_and_zero_means_never() -> None:
    dog = InputWatchdog(timeout_s=0.5)
    dog.measurement(10.0, finite=True)
    assert dog.stale(10.1) == []  # no reference yet: not stale
    dog.reference(10.0)
    assert dog.stale(10.6) == ["pressure", "pressure_reference"]
    dog.forget_reference()  # the plant restarted
    assert dog.stale(10.6) == ["pressure"]
    never = InputWatchdog(timeout_s=0.0)
    assert never.stale(1e9) == [] and never.expire(1e9) == ([], False)


# ------------------------------------------------------------------------------ CommandTimeout


def test_command_timeout_starts_with_the_first_command_and_reports_the_outage() -> None:
    timeout = CommandTimeout(0.1)
    assert timeout.check(100.0) == (False, False)  # no command yet: no timeout
    assert timeout.command(1.0) is None
    assert timeout.check(1.05) == (False, False)
    assert timeout.check(1.2) == (True, True)
    assert timeout.check(1.3) == (True, False)
    assert timeout.command(1.5) == pytest.approx(0.5)
    assert timeout.check(1.55) == (False, False) and not timeout.timed_out


# ------------------------------------------------------------------------------ lockstep


def test_lockstep_advances_only_on_the_current_steps_command() -> None:
    stepper = LockstepStepper(plant(), stop_time_s=0.0, clock_period_s=0.01)
    assert stepper.command(0) == ADVANCE
    assert stepper.command(TS_NS) == FUTURE
    stepper.advance(0.01, 1.0)
    assert stepper.stamp_ns == TS_NS
    assert stepper.command(0) == DUPLICATE  # the step just taken
    stepper.advance(0.01, 1.0)
    assert stepper.command(0) == IGNORED  # older
    assert stepper.command(2 * TS_NS) == ADVANCE


@pytest.mark.parametrize("bad", NON_FINITE)
def test_a_non_finite_command_does_not_change_what_the_plant_applies(bad: float) -> None:
    stepper, twin = LockstepStepper(plant(), 0.0, 0.0), plant()
    assert stepper.advance(0.02, 2.0)
    twin.step(0.02, 2.0)
    for u in ((bad, 1.0), (0.01, bad), (bad, bad)):
        assert not stepper.advance(*u)
        twin.step(0.02, 2.0)  # the last valid command, held
        assert stepper.applied == (0.02, 2.0)
    np.testing.assert_array_equal(state(stepper.plant), state(twin))


def test_lockstep_clock_decimation_and_stop_time() -> None:
    stepper = LockstepStepper(plant(), stop_time_s=0.003, clock_period_s=0.002)
    assert stepper.clock_steps == 2
    due = []
    for _ in range(4):
        due.append(stepper.clock_due(repeat=False))
        assert not stepper.reached_stop(stepper.stamp_ns) or stepper.plant.step_index == 3
        stepper.advance(0.0, 0.0)
    assert due == [True, False, True, False]
    assert stepper.stopped and stepper.clock_due(repeat=True)
    assert stepper.command(stepper.stamp_ns) == IGNORED  # stopped: the step is not taken
    assert not stepper.reached_stop(stepper.stamp_ns)  # reached once


# ------------------------------------------------------------------------------ realtime


def realtime_stepper(timeout_s: float = 0.1) -> RealtimeStepper:
    return RealtimeStepper(plant(), epoch_ns=10**18, command_timeout_s=timeout_s)


def test_realtime_counts_steps_late_and_missed_commands_and_round_trips() -> None:
    stepper = realtime_stepper()
    t = 0.0
    stepper.tick(t)  # before any command: not counted
    assert stepper.stats.steps == 0
    stamp = stepper.stamp_ns
    stepper.published(stamp, t)
    assert stepper.command(stamp, 0.01, 1.0, t + 0.0004) == TAKEN  # in time
    stepper.tick(t := t + 0.001)
    stepper.tick(t := t + 0.001)  # no command of this step: missed
    assert stepper.command(stamp, 0.01, 1.0, t) == REPEAT  # a second one for a step
    late = stepper.stamp_ns - TS_NS
    assert stepper.command(late, 0.02, 1.0, t) == TAKEN  # for a step already taken: late
    stepper.tick(t + 0.001)
    summary = stepper.stats.summary(1e-3)
    assert (summary["steps"], summary["late_commands"], summary["missed_commands"]) == (3, 1, 2)
    assert summary["round_trip_max_s"] == pytest.approx(0.0004)
    assert summary["period_mean_s"] == pytest.approx(0.001)


def test_realtime_refuses_a_far_future_stamp_and_keeps_its_command() -> None:
    stepper = realtime_stepper()
    stepper.command(stepper.stamp_ns, 0.01, 1.0, 0.0)
    far = stepper.stamp_ns + 10 * 10**9
    assert stepper.command(far, 0.09, 9.0, 0.0) == FUTURE
    assert stepper.next_command == (0.01, 1.0) and stepper.command_stamp < far
    assert stepper.command(stepper.stamp_ns - 5 * TS_NS, 0.09, 9.0, 0.0) == PAST


@pytest.mark.parametrize("bad", NON_FINITE)
def test_realtime_non_finite_commands_never_reach_the_plant_nor_keep_it_going(bad: float) -> None:
    stepper, twin = realtime_stepper(timeout_s=0.1), plant()
    stepper.command(stepper.stamp_ns, 0.02, 2.0, 0.0)
    stepper.tick(0.001)
    twin.step(0.02, 2.0)
    t = 0.001
    for _ in range(50):  # 50 ms of non-finite commands
        t += 0.001
        assert stepper.command(stepper.stamp_ns, bad, bad, t) == TAKEN
        entered, finite, periods = stepper.tick(t)
        assert not finite and not entered and periods == 1
        twin.step(0.02, 2.0)
    np.testing.assert_array_equal(state(stepper.plant), state(twin))
    entered, _, _ = stepper.tick(0.2)  # no finite command for more than the timeout
    assert entered and stepper.applied == SAFE_COMMAND and stepper.timeout.timed_out
    assert stepper.command(stepper.stamp_ns, 0.01, 1.0, 0.3) == TAKEN
    assert stepper.resumed_after == pytest.approx(0.3)


def test_realtime_keeps_real_time_a_late_tick_integrates_every_period_that_passed() -> None:
    twin = plant()  # step k is due at k Ts
    stepper = RealtimeStepper(plant(), epoch_ns=10**18, command_timeout_s=0.1, start_s=0.0)
    assert stepper.tick(0.0005) == (False, True, 0)  # before step 1 is due: nothing
    assert stepper.tick(0.0012).periods == 1  # step 1, a little late
    twin.step(0.0, 0.0)
    stepper.published(stepper.stamp_ns, 0.0012)
    stepper.command(stepper.stamp_ns, 0.02, 2.0, 0.0015)
    stepper.tick(0.0020)
    twin.step(0.02, 2.0)
    # an overloaded machine: the next tick comes 7.5 periods late
    tick = stepper.tick(0.0095)
    assert tick.periods == 7 and tick.finite
    for _ in range(7):
        twin.step(0.02, 2.0)  # the command held over every period that passed
    np.testing.assert_array_equal(state(stepper.plant), state(twin))
    # the sample is stamped with its real time, never by the count of ticks
    assert stepper.plant.step_index == 9
    assert stepper.stamp_ns == 10**18 + 9 * TS_NS
    s = stepper.stats
    assert (s.steps, s.missed, s.overruns) == (8, 7, 6)  # from the first command on
    assert s.summary(1e-3)["overruns"] == 6
    assert stepper.tick(0.0099).periods == 0  # the rest of that period: nothing again


def test_realtime_starts_at_its_first_tick_however_long_the_start_up() -> None:
    stepper = RealtimeStepper(plant(), epoch_ns=10**18, command_timeout_s=0.1, start_s=0.0)
    assert stepper.tick(0.0503).periods == 1  # 50 ms of start-up are not integrated
    assert stepper.stats.overruns == 0
    assert stepper.stamp_ns == 10**18 + 50 * TS_NS  # the system time of that step
    assert stepper.tick(0.0512).periods == 1  # then on the same grid
    assert stepper.stamp_ns == 10**18 + 51 * TS_NS


# ------------------------------------------------------------------------------ recorder pacing


def progress(name: str, step: int, written: int) -> Progress:
    return Progress(
        recorder=name, stamp_ns=topics.step_stamp_ns(step, 1e-3), written=written, lost=0
    )


def test_recorder_pacer_holds_the_plant_lead_steps_ahead_of_the_slowest() -> None:
    pacer = RecorderPacer(enabled=True, lead=40, period_s=1e-3)
    assert pacer.allows(1000, publishers=0)  # no recorder: never held
    assert not pacer.allows(40, publishers=1)  # one that has not reported yet
    assert pacer.allows(39, publishers=1)
    assert not pacer.release(60, publishers=1, now_s=5.0) and pacer.held_since == 5.0
    pacer.note(progress("a", 19, 20))
    assert not pacer.release_held(60, publishers=1)
    pacer.note(progress("a", 20, 21))
    assert pacer.release_held(60, publishers=1) and pacer.held_since is None
    pacer.note(progress("b", 5, 6))
    assert not pacer.allows(60, publishers=2)  # the slowest counts
    assert pacer.slowest().recorder == "b"
    assert pacer.may_repeat(publishers=2) and not pacer.may_repeat(publishers=2)
    pacer.enabled = False
    assert pacer.allows(10**6, publishers=2)


def test_realtime_statistics_keep_the_latest_samples() -> None:
    stats = RealtimeStatistics(capacity=4)
    for k in range(6):
        stats.add_period(1e-3 * (k + 1))
    assert sorted(stats.periods) == pytest.approx([3e-3, 4e-3, 5e-3, 6e-3])
    assert stats.summary(1e-3)["late_fraction"] == 0.0


# ------------------------------------------------------------------------------ prediction model


def test_prediction_model_follows_only_the_controllers_whole_valid_set() -> None:
    base = ControllerParameters.default()
    model = PredictionModel(base, "/press1/pressure_controller")
    whole = {**base.to_dict(), "k1": 150.0, "timing_mode": "lockstep"}
    model.check("t", "pressure_controller", whole, ["/press1/pressure_controller"])
    with pytest.raises(RefusedParametersError, match="published by /intruder too"):
        model.check("t", "pressure_controller", whole, ["/press1/pressure_controller", "/intruder"])
    with pytest.raises(RefusedParametersError, match="parameters of node 'press_plant'"):
        model.check("t", "press_plant", whole, [])
    with pytest.raises(RefusedParametersError, match="missing Ts, control_law, k2, c1"):
        model.check("t", "pressure_controller", {"k1": 150.0}, [])
    assert model.follow(whole) == ["k1"] and model.parameters.k1 == 150.0
    assert model.follow(whole) == []  # nothing new
    with pytest.raises(ParameterError, match="u_alpha_min must be below u_alpha_max"):
        model.follow({"u_alpha_min": 0.0, "u_alpha_max": 0.0})  # inconsistent for a moment
    assert model.parameters.k1 == 150.0 and model.parameters.u_alpha_max == base.u_alpha_max
    assert model.follow({"u_alpha_min": -0.05}) == ["u_alpha_min", "u_alpha_max"]


def test_lockstep_reference_serves_its_step_or_a_step_the_plant_took_without_us() -> None:
    assert lockstep_reference(5 * TS_NS, 5 * TS_NS, 4 * TS_NS) == USE
    assert lockstep_reference(5 * TS_NS, 4 * TS_NS, 4 * TS_NS) == WAIT  # last step's
    assert lockstep_reference(5 * TS_NS, None, 4 * TS_NS) == WAIT
    assert lockstep_reference(6 * TS_NS, 5 * TS_NS, 4 * TS_NS) == SKIPPED  # step 5 went by
    assert lockstep_reference(5 * TS_NS, 6 * TS_NS, 4 * TS_NS) == WAIT  # ahead: not yet
