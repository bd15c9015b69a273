"""The governor's prediction on its own: where it first violates (24)-(25), and which constraint."""

from __future__ import annotations

import math

import pytest

from hydro_press_control.controller import PressureController, controller_constants
from hydro_press_control.governor import (
    NO_VIOLATION,
    ReferenceGovernor,
    Violation,
    first_violation,
    make_governor,
    prediction_constants,
    prediction_is_feasible,
)
from hydro_press_control.parameters import ControllerParameters, GovernorParameters
from hydro_press_control.records import ControllerState, Measurement

#: The default controller with (16)'s measured piston flow and constant gains: the expected
#: violations below are that law's (the quasi-static piston's larger rate feedforward breaks
#: other limits first; with the hold band the gains, low at rest, jump as soon as the valve
#: takes the disturbance, and the paper's allocator hands the pump that jump at once).
CONTROLLER = ControllerParameters.default().replace(
    piston_feedforward=1.0, c1=30.0, tracking_pressure_weight=1.0, hold_band=0.0
)

AT_REST = Measurement(1e6, 2.3e-4, 0.0, 0.0, 0.0, 0.0, 0.0)
# the paper's allocator with a valve that never binds: the pump's limits decide
WIDE_VALVE = CONTROLLER.replace(
    allocator="midrange", u_v_min=-100.0, u_v_max=100.0, du_v_min=-1e6, du_v_max=1e6
)
# ... and with a pump whose rate never binds either: its magnitude decides
WIDE_VALVE_AND_PUMP_RATE = WIDE_VALVE.replace(du_alpha_min=-100.0, du_alpha_max=100.0)


def governor_for(
    controller: ControllerParameters, horizon: float = 1.0, **governor: object
) -> ReferenceGovernor:
    params = GovernorParameters.default().replace(prediction_horizon=horizon, **governor)
    return make_governor(params, controller, mode="nominal")


def rest_state(controller: ControllerParameters) -> ControllerState:
    ctrl = PressureController(controller)
    ctrl.reset(AT_REST)
    return ctrl.state


def test_a_small_request_is_feasible_over_the_whole_horizon() -> None:
    c = CONTROLLER
    g = governor_for(c, horizon=0.3)
    state = rest_state(c)
    assert g.first_violation(1.001e6, AT_REST, state) is None
    # the kernels say the same, with the records built once per parameter set
    cc = controller_constants(c)
    gc = prediction_constants(g.params, c)
    assert gc.steps == 300
    assert first_violation(1.001e6, state, AT_REST, cc, gc) == (NO_VIOLATION, NO_VIOLATION)
    assert prediction_is_feasible(1.001e6, state, AT_REST, cc, gc)
    g.reset(1e6)
    assert g.step(1.001e6, AT_REST, state).alpha == 1.0


@pytest.mark.parametrize(
    "state_change, constraint",
    [
        ({"u_alpha_prev": 0.09}, "du_alpha_min"),  # the pump cannot fall to ~0 in one period
        ({"u_alpha_prev": -0.09}, "du_alpha_max"),
        ({"u_v_prev": 5.0}, "du_v_min"),
        ({"u_v_prev": -5.0}, "du_v_max"),
    ],
)
def test_the_commands_of_this_step_are_step_zero(
    state_change: dict[str, float], constraint: str
) -> None:
    c = CONTROLLER.replace(allocator="midrange")
    g = governor_for(c, horizon=0.05)
    state = rest_state(c)._replace(**state_change)
    assert g.first_violation(1e6, AT_REST, state) == Violation(0, 0.0, constraint)


@pytest.mark.parametrize(
    "reference, constraint", [(1.05e6, "du_v_max"), (2e6, "du_alpha_max"), (9e5, "u_v_min")]
)
def test_a_reference_step_is_refused_at_once_for_the_constraint_it_breaks(
    reference: float, constraint: str
) -> None:
    # the backward difference of a step in the reference is x_d' = step / Ts at step 0
    c = CONTROLLER.replace(allocator="midrange")
    violation = governor_for(c, horizon=0.05).first_violation(reference, AT_REST, rest_state(c))
    assert violation == Violation(0, 0.0, constraint)


@pytest.mark.parametrize(
    "controller, share, constraint",
    [
        (WIDE_VALVE, 0.12, "du_alpha_max"),
        (WIDE_VALVE, -0.12, "du_alpha_min"),
        (WIDE_VALVE_AND_PUMP_RATE, 0.12, "u_alpha_max"),
        (WIDE_VALVE_AND_PUMP_RATE, -0.12, "u_alpha_min"),
    ],
)
def test_a_disturbance_the_pump_takes_over_violates_later_and_exactly_there(
    controller: ControllerParameters, share: float, constraint: str
) -> None:
    # the observer holds a disturbance that needs the pump at ``share`` rad (beyond its 0.1 rad
    # limit): the valve takes it at once, the allocator hands it to the pump over T_da, and the
    # pump's command ramps (rate limit) or settles (magnitude limit) beyond its limits later
    state = rest_state(controller)._replace(disturbance=-share * controller.pump_flow_gain)
    ts = controller.Ts
    violation = governor_for(controller).first_violation(1e6, AT_REST, state)
    assert violation is not None
    assert violation.constraint == constraint
    assert violation.step > 10
    assert violation.time == pytest.approx(violation.step * ts)
    # the horizon up to that step is feasible; one step more finds the very same violation
    before = governor_for(controller, horizon=violation.step * ts)
    assert before.first_violation(1e6, AT_REST, state) is None
    after = governor_for(controller, horizon=(violation.step + 1) * ts)
    assert after.first_violation(1e6, AT_REST, state) == violation
    # a smaller share that the pump can hold is feasible over the whole horizon
    small = rest_state(controller)._replace(disturbance=-0.5 * share * controller.pump_flow_gain)
    assert governor_for(controller).first_violation(1e6, AT_REST, small) is None


def test_the_prediction_ignores_a_disturbance_when_told_to() -> None:
    # prediction_disturbance = zero (the paper's design): the predicted press has no disturbance
    # of its own, and the same state is now predicted to violate earlier (the controller's
    # -d_hat then drives the pressure away, which it fights with ever larger commands)
    state = rest_state(WIDE_VALVE)._replace(disturbance=-0.12 * WIDE_VALVE.pump_flow_gain)
    observer = governor_for(WIDE_VALVE).first_violation(1e6, AT_REST, state)
    zero = governor_for(WIDE_VALVE, prediction_disturbance="zero").first_violation(
        1e6, AT_REST, state
    )
    assert observer is not None and zero is not None
    assert zero.constraint == observer.constraint == "du_alpha_max"
    assert zero.step < observer.step


def test_the_state_may_come_as_an_array_and_a_broken_one_is_refused_upstream() -> None:
    c = CONTROLLER
    g = governor_for(c, horizon=0.05)
    state = rest_state(c)
    # a decoded controller_state topic is a sequence of floats in ControllerState's order
    assert g.first_violation(1.05e6, AT_REST, list(state)) == g.first_violation(
        1.05e6, AT_REST, state
    )
    # bisect_alpha checks finiteness before predicting: the step holds the reference
    g.reset(1e6)
    out = g.step(3e6, AT_REST, state._replace(disturbance=math.nan))
    assert out.alpha == 0.0 and out.hold_infeasible and out.reference == 1e6


@pytest.mark.parametrize(
    "controller, share, constraint",
    [(WIDE_VALVE, 0.12, "du_alpha_max"), (WIDE_VALVE_AND_PUMP_RATE, -0.12, "u_alpha_min")],
)
def test_the_next_step_is_the_first_step_of_the_prediction(
    controller: ControllerParameters, share: float, constraint: str
) -> None:
    # the controller's own step k: the state of step k+1 is exactly the controller's
    state = rest_state(controller)._replace(disturbance=-share * controller.pump_flow_gain)
    governor = governor_for(controller)
    measurement, next_state = governor.predict_next_step(AT_REST, state, 1e6)
    ctrl = PressureController(controller)
    ctrl.reset(AT_REST)
    ctrl.state = state
    ctrl.step(AT_REST, 1e6)
    assert next_state == pytest.approx(ctrl.state, rel=1e-12, abs=1e-15)
    # the plant one period on: the spool has moved towards its command, the piston stays
    assert measurement.piston_position == AT_REST.piston_position
    assert measurement.valve_position != 0.0 and measurement.pressure != AT_REST.pressure
    # from there the horizon sees the violation one step earlier, for the same constraint
    violation = governor.first_violation(1e6, AT_REST, state)
    ahead = governor.first_violation(1e6, measurement, next_state)
    assert violation is not None and ahead is not None
    assert ahead.constraint == violation.constraint == constraint
    assert ahead.step == violation.step - 1
    # by default the reference is the one in force (the controller holds the governor's last)
    governor.reset(1e6)
    assert governor.predict_next_step(AT_REST, state) == (measurement, next_state)
