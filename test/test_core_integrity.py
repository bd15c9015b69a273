"""Command guard, measurement plausibility, stamp gates and bounded YAML, one scenario each.

The scenarios are the rows of docs/faults.md (hostile input and command integrity) that the
core decides; test_property_integrity.py drives the same blocks with arbitrary input.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hydro_press_control.command_guard import MAGNITUDE, NON_FINITE, RATE, guard_command
from hydro_press_control.controller import PressureController
from hydro_press_control.metrics import compute_metrics
from hydro_press_control.nodes.spinning import default_discovery_range
from hydro_press_control.parameters import (
    ControllerParameters,
    ParameterError,
    PlantParameters,
)
from hydro_press_control.plant import PressPlant
from hydro_press_control.profiles import load_profile
from hydro_press_control.records import Measurement
from hydro_press_control.ros_yaml import YamlBoundsError, load_parameter_file, parse_yaml
from hydro_press_control.simulation import simulate
from hydro_press_control.stamp_gate import FUTURE, NEW, PAST, REPEAT, StampGate

SETPOINT = 3.0e6
PARAMS = ControllerParameters.default()
LIMITS = PARAMS.limits


def hold(n: int, hostile, steps_after: int = 2000) -> tuple[PressureController, float, float]:
    """The press at rest at SETPOINT; ``hostile(m) -> (m, reference)`` for n steps.

    Returns the controller, the largest |pressure - SETPOINT| and the error at the end [Pa];
    asserts every command against (24)-(25).
    """
    plant = PressPlant(PlantParameters.default().replace(initial_pressure=SETPOINT))
    controller = PressureController(PARAMS)
    controller.reset(plant.measurement())
    previous = (0.0, 0.0)
    worst = 0.0
    for k in range(n + steps_after):
        m, reference = plant.measurement(), SETPOINT
        if k < n:
            m, reference = hostile(m)
        out = controller.step(m, reference)
        assert LIMITS.u_alpha_min <= out.u_alpha <= LIMITS.u_alpha_max
        assert LIMITS.u_v_min <= out.u_v <= LIMITS.u_v_max
        assert abs(out.u_alpha - previous[0]) <= LIMITS.du_alpha_max * PARAMS.Ts + 1e-12
        assert abs(out.u_v - previous[1]) <= LIMITS.du_v_max * PARAMS.Ts + 1e-12
        previous = (out.u_alpha, out.u_v)
        plant.step(out.u_alpha, out.u_v)
        worst = max(worst, abs(plant.measurement().pressure - SETPOINT))
    return controller, worst, plant.measurement().pressure - SETPOINT


@pytest.mark.parametrize(
    ("what", "n", "change"),
    [
        ("pressure burst at 1e12 Pa", 1000, {"pressure": 1e12}),
        ("one pressure sample at 3e7 Pa", 1, {"pressure": 3e7}),
        ("piston velocity 1e3 m/s", 1000, {"piston_velocity": 1e3}),
        ("piston position -1 m (no cap volume left)", 1000, {"piston_position": -1.0}),
        ("swashplate angle 1e58 rad", 1000, {"swashplate_angle": 1e58}),
        ("spool position 1 m", 1000, {"valve_position": 1.0}),
        ("pressure NaN", 1000, {"pressure": math.nan}),
    ],
)
def test_implausible_measurement_is_refused_and_the_press_holds(what, n, change) -> None:
    controller, worst, error = hold(n, lambda m: (m._replace(**change), SETPOINT))
    assert controller.measurement_check.refused == n, what
    assert worst < 1e3, f"{what}: {worst / 1e5:.4f} bar"  # safe state: the press holds
    assert abs(error) < 1e3


def test_a_plausible_lie_is_refused_until_the_allowed_rate_covers_it() -> None:
    """150 bar reported while the press is at 30 bar: refused while the jump exceeds
    plausible_pressure_rate times the time since the last plausible sample, then followed
    (a steady lie inside the ranges cannot be told from the truth); the commands stay in
    (24)-(25) throughout and the press recovers."""
    controller, worst, error = hold(1000, lambda m: (m._replace(pressure=1.5e7), SETPOINT))
    jump = 1.5e7 - SETPOINT
    steps = math.ceil(jump / (PARAMS.plausible_pressure_rate * PARAMS.Ts))
    # refused while the lie begins (and again when the truth returns, a jump back)
    assert controller.measurement_check.refused >= steps - 1
    assert worst < SETPOINT + 2e5  # driven down towards the tank pressure, never beyond
    assert abs(error) < 0.5e5


def test_implausible_reference_is_replaced_by_the_last_valid_one() -> None:
    controller, worst, _error = hold(1000, lambda m: (m, 1e12))
    assert worst < 1e3
    assert controller.guard_counts.total == 0


def test_the_guard_limits_magnitude_rate_and_finiteness() -> None:
    g = guard_command(5.0, -50.0, 0.0, 0.0, 1e-3, LIMITS)
    assert (g.u_alpha, g.u_v) == (LIMITS.du_alpha_max * 1e-3, LIMITS.du_v_min * 1e-3)
    assert g.flags == RATE
    g = guard_command(5.0, -50.0, 0.0999, -9.0, 1e-3, LIMITS)
    assert (g.u_alpha, g.u_v) == (LIMITS.u_alpha_max, -10.0)
    assert g.flags == RATE | MAGNITUDE
    g = guard_command(math.nan, math.inf, 0.05, 5.0, 1e-3, LIMITS)
    assert g.u_alpha == pytest.approx(0.05 - 0.35e-3) and g.u_v == pytest.approx(2.0)
    assert g.flags & NON_FINITE
    g = guard_command(math.nan, 50.0, 0.05, 5.0, 1e-3, LIMITS, limit_rate=False)
    assert (g.u_alpha, g.u_v) == (0.0, 10.0)  # the safe state at once, magnitude kept


def test_safe_output_ramps_at_the_rate_limits_and_the_state_records_what_was_sent() -> None:
    controller = PressureController(PARAMS)
    m = Measurement(SETPOINT, 6e-4, 0.0, 0.0, 0.0, 0.0, 0.0)
    controller.reset(m)
    controller.state = controller.state._replace(u_alpha_prev=0.05, u_v_prev=6.0)
    out = controller.safe_output()
    assert out.u_alpha == pytest.approx(0.05 - 0.35e-3) and out.u_v == pytest.approx(3.0)
    assert controller.state.u_alpha_prev == out.u_alpha
    assert controller.state.u_v_prev == out.u_v
    out = controller.safe_output(dt=1.0)  # a watchdog 1 s later: reached at once
    assert (out.u_alpha, out.u_v) == (0.0, 0.0)


def test_reset_keeps_the_commands_sent_last() -> None:
    controller = PressureController(PARAMS)
    m = Measurement(SETPOINT, 6e-4, 0.0, 0.0, 0.0, 0.0, 0.0)
    controller.reset(m)
    controller.state = controller.state._replace(u_alpha_prev=0.05)
    controller.reset(m)  # control resumes from rest: the swashplate is still at 0.05
    assert controller.state.u_alpha_prev == 0.05
    out = controller.step(m, SETPOINT)
    assert abs(out.u_alpha - 0.05) <= 0.35e-3 + 1e-15


def test_default_run_sends_no_out_of_limit_command_even_without_a_governor() -> None:
    run = simulate(load_profile("violent"), mode="none")
    m = compute_metrics(run)
    assert all(m["violations"][c]["count"] == 0 for c in ("u_alpha", "du_alpha", "u_v", "du_v"))
    assert np.all(np.isfinite(run.u_alpha)) and np.all(np.isfinite(run.u_v))


def test_stamp_gate_refuses_future_and_past_and_resyncs() -> None:
    gate = StampGate("pressure", max_lead_ns=10, resync_after=3)
    assert gate.admit(100) == NEW
    assert gate.admit(100) == REPEAT
    assert gate.admit(10**18) == FUTURE
    assert gate.admit(50) == PAST
    assert gate.admit(105) == NEW
    assert gate.admit(200, clock_ns=100) == FUTURE  # against a clock
    for _ in range(5):  # never resynced to a stamp a clock says is in the future
        assert gate.admit(200, clock_ns=100) == FUTURE
    assert [gate.admit(k) for k in (1, 2, 3)] == [PAST, PAST, NEW]  # a source that restarted
    assert gate.counts["resync"] == 1
    assert (gate.counts[FUTURE], gate.counts[PAST]) == (7, 4)


@pytest.mark.parametrize("stale", [0, 1, 104])
def test_a_flood_of_stale_stamps_never_becomes_the_input(stale: int) -> None:
    """Zero or constant stale stamps, 50 for every real message: all refused, the real accepted."""
    gate = StampGate("pressure", max_lead_ns=10**9, resync_after=10)
    assert gate.admit(105) == NEW
    for k in range(1, 200):
        assert [gate.admit(stale) for _ in range(50)] == [PAST] * 50
        assert gate.admit(105 + k) == NEW
    assert gate.counts["resync"] == 0 and gate.counts[PAST] == 199 * 50
    # two stale sources interleaved do not advance either
    for _ in range(20):
        assert (gate.admit(3), gate.admit(2)) == (PAST, PAST)
    assert gate.counts["resync"] == 0


def test_discovery_range_defaults_to_localhost_but_the_users_choice_stays(monkeypatch) -> None:
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    assert default_discovery_range() == "LOCALHOST"
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    assert default_discovery_range() == "SUBNET"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a: " + "[" * 5000 + "]" * 5000, "nested deeper than 16"),
        ("a: &x [1, 2]\nb: *x\n", "aliases"),
        ("a: " + "1" * (1 << 21), "exceeds"),
    ],
)
def test_parameter_yaml_is_bounded(text, message, tmp_path: Path) -> None:
    with pytest.raises(YamlBoundsError, match=message):
        parse_yaml(text)
    path = tmp_path / "params.yaml"
    path.write_text("pressure_controller:\n  ros__parameters:\n    " + text.replace("\n", " "))
    with pytest.raises(ParameterError, match=str(path)):
        load_parameter_file(path, "pressure_controller")
