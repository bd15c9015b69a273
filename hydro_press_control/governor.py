"""Reference governors: none, low-pass baseline, nominal RG (23)-(25) and smooth RG (26)-(27).

The nominal and smooth governors choose alpha_k in (23) by bisection, each candidate checked by a
prediction over the horizon T_p: the reduced model (11) with the quasi-static piston, the
controller replicated exactly (:func:`controller.controller_law`, i.e. (12), (16), (17), (21),
(22)) and the actuator models (5), (8) with their saturations, from the true current state of the
plant and the controller, the reference held at the candidate over ``[k Ts, k Ts + T_p]``.

Prediction model (Section 3.3):

    x' = h(x_p) [Q_in(x, alpha, x_v) - A1 x_p' + d],   x_p' = (A1 / k_load) x'   (quasi-static)

so ``x' = h (Q_in + d) / (1 + h A1^2 / k_load)``, x_p held at its measured value in h(x_p) and the
spool predicted in volts (x_v / k_x).  The predicted actuators saturate at the command limits of
(24)-(25) (magnitude in S_M, rate in S_R): the controller's set has no separate physical limits,
so these must describe the actuators (as config/controller.yaml and config/plant.yaml do).

The predicted observer starts from the current d_hat; the predicted plant's own disturbance ``d``
is chosen by ``prediction_disturbance``:

- ``zero`` (the paper's design): the nominal model is taken as exact beyond what d_hat already
  compensates, so d = 0 over the horizon (with leakage the prediction then disagrees with the
  observer and can hold alpha_k = 0 for good: a stall, reported by ``stalled``);
- ``observer`` (the default): d = d_hat(k) held.  With ``observer_flow: measured`` d_hat is the
  press's own disturbance and this is consistent with the observer; with the paper's observer
  (``demand``) d_hat also contains the actuators' current flow error, which the prediction then
  counts twice;
- ``flow_balance``: d = d_hat(k) - (Q_in(k) - Q_in,d(k-1)), the observer's estimate less the flow
  error of the actuators, computed from the measured swashplate and spool.

Checked are the commands of (24)-(25), and with the constraint-aware allocator (which limits its
commands itself) the valve's *demand* before that limit, each limit divided by the command growth
the declared uncertainty allows (:func:`uncertainty_factors`); the declared leakage's growth
above the current pressure is added to the predicted disturbance.  See docs/beyond_the_paper.md.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import NamedTuple

from hydro_press_control._jit import entry_point, njit
from hydro_press_control.controller import (
    ControllerConstants,
    Feedback,
    controller_constants,
    controller_law,
    feedback_of,
)
from hydro_press_control.model import (
    actuator_acceleration,
    actuator_gains,
    capacitance,
    supply_flow,
    valve_flow,
)
from hydro_press_control.parameters import (
    GOVERNOR_MODES,
    PREDICTION_DISTURBANCES,
    ControllerParameters,
    GovernorParameters,
    clamp_setpoint,
)
from hydro_press_control.records import (
    CONSTRAINED,
    ControllerState,
    GovernorOutput,
    Measurement,
    record_builder,
)
from hydro_press_control.rk4 import rk4_stepper

__all__ = [
    "CONSTRAINT_NAMES",
    "GovernorOutput",
    "PredictionConstants",
    "ReferenceGovernor",
    "Violation",
    "bisect_alpha",
    "first_violation",
    "make_governor",
    "predict_next_step",
    "prediction_constants",
    "prediction_is_feasible",
    "uncertainty_factors",
    "warm_up",
]

#: ``prediction_disturbance`` codes (``registries.PREDICTION_DISTURBANCES``).
DISTURBANCE_ZERO = PREDICTION_DISTURBANCES.code("zero")
DISTURBANCE_OBSERVER = PREDICTION_DISTURBANCES.code("observer")
DISTURBANCE_FLOW_BALANCE = PREDICTION_DISTURBANCES.code("flow_balance")
#: The names the prediction has a branch for (``test_registries.py`` checks the registry).
IMPLEMENTED_DISTURBANCES = ("zero", "observer", "flow_balance")
#: The constraints of (24)-(25) the prediction checks, in the order it checks them (the code a
#: violation is reported with is the index here); ``u_v`` is the valve's demand.
CONSTRAINT_NAMES = tuple(f"{what}_{end}" for what in CONSTRAINED for end in ("max", "min"))
(
    U_ALPHA_MAX,
    U_ALPHA_MIN,
    DU_ALPHA_MAX,
    DU_ALPHA_MIN,
    U_V_MAX,
    U_V_MIN,
    DU_V_MAX,
    DU_V_MIN,
) = range(len(CONSTRAINT_NAMES))
#: :func:`first_violation`'s step and constraint when the horizon is feasible.
NO_VIOLATION = -1

# Relative slack on the constraint checks, so that a command exactly at a limit is admissible.
_SLACK = 1e-9
#: Stall detection: the reference counts as stalled when, for ``stall_time``, it has not closed
#: this fraction of its distance to the accepted setpoint ...
STALL_PROGRESS = 0.1
#: ... while that distance exceeds this [Pa] (0.01 bar).
STALL_TOLERANCE = 1.0e3


class PredictionConstants(NamedTuple):
    """The governor's prediction constants, built once per pair of parameter sets.

    The prediction takes the controller's :class:`~hydro_press_control.controller.
    ControllerConstants` too (its nominal model, period and limits); this record holds only
    what the governor adds.

    Attributes
    ----------
    steps : int
        Control periods predicted, ``round(T_p / Ts)`` (at least 1).
    iterations : int
        Bisection iterations of :func:`bisect_alpha`.
    pump_bandwidth, pump_velocity_gain, valve_bandwidth, valve_velocity_gain : float
        :func:`~hydro_press_control.model.actuator_gains` of the controller set's actuator
        models [1/s].
    compliance : float
        A1 / k_load [m/Pa]: the quasi-static piston's x_p' per x'.
    disturbance : int
        ``DISTURBANCE_*`` code of ``prediction_disturbance``.
    u_alpha_lo, u_alpha_hi, du_alpha_lo, du_alpha_hi : float
        The pump's limits (24)-(25) checked, the rates over one period, tightened by the
        declared uncertainty [rad].
    u_v_lo, u_v_hi, du_v_lo, du_v_hi : float
        The same for the valve's demand [V].
    slack_alpha, slack_valve : float
        Absolute slack of the checks [rad], [V].
    leakage : float
        Declared leakage uncertainty [m^3/(s Pa)].
    """

    steps: int
    iterations: int
    pump_bandwidth: float
    pump_velocity_gain: float
    valve_bandwidth: float
    valve_velocity_gain: float
    compliance: float
    disturbance: int
    u_alpha_lo: float
    u_alpha_hi: float
    du_alpha_lo: float
    du_alpha_hi: float
    u_v_lo: float
    u_v_hi: float
    du_v_lo: float
    du_v_hi: float
    slack_alpha: float
    slack_valve: float
    leakage: float


def prediction_constants(g: GovernorParameters, c: ControllerParameters) -> PredictionConstants:
    """The prediction's record from the governor's and the controller's sets."""
    if g.prediction_disturbance not in IMPLEMENTED_DISTURBANCES:
        PREDICTION_DISTURBANCES.require_implemented(IMPLEMENTED_DISTURBANCES, "governor")
    ts = c.Ts
    pump, valve = uncertainty_factors(g, c)
    margin_pump = 1.0 / pump
    if c.allocator == "constraint_aware":
        # the allocator limits the pump's command to (24) itself, on every press, and the valve
        # makes up the shortfall: only the valve's demand needs the margin
        margin_pump = 1.0
    margin_valve = 1.0 / valve
    # the constraint-aware allocator keeps the valve command's rate itself: the rate of its
    # demand may go unchecked (bounds at the largest float); the mid-range allocator's demand
    # is its command
    valve_rate = g.check_valve_demand_rate or c.allocator != "constraint_aware"
    # the constraints (24)-(25), tightened by the declared uncertainty (the actuator models keep
    # the full ones)
    ua_lo, ua_hi = c.u_alpha_min * margin_pump, c.u_alpha_max * margin_pump
    uv_lo, uv_hi = c.u_v_min * margin_valve, c.u_v_max * margin_valve
    pump_bandwidth, pump_velocity_gain = actuator_gains(c.pump_natural_frequency, c.pump_damping)
    valve_bandwidth, valve_velocity_gain = actuator_gains(
        c.valve_natural_frequency, c.valve_damping
    )
    return PredictionConstants(
        steps=int(max(1, round(g.prediction_horizon / ts))),
        iterations=int(g.bisection_iterations),
        pump_bandwidth=float(pump_bandwidth),
        pump_velocity_gain=float(pump_velocity_gain),
        valve_bandwidth=float(valve_bandwidth),
        valve_velocity_gain=float(valve_velocity_gain),
        compliance=c.area_cap / g.load_stiffness,
        disturbance=PREDICTION_DISTURBANCES.code(g.prediction_disturbance),
        u_alpha_lo=float(ua_lo),
        u_alpha_hi=float(ua_hi),
        du_alpha_lo=c.du_alpha_min * ts * margin_pump,
        du_alpha_hi=c.du_alpha_max * ts * margin_pump,
        u_v_lo=float(uv_lo),
        u_v_hi=float(uv_hi),
        du_v_lo=c.du_v_min * ts * margin_valve if valve_rate else -sys.float_info.max,
        du_v_hi=c.du_v_max * ts * margin_valve if valve_rate else sys.float_info.max,
        slack_alpha=_SLACK * (ua_hi - ua_lo),
        slack_valve=_SLACK * (uv_hi - uv_lo),
        leakage=float(g.uncertainty_leakage),
    )


def uncertainty_factors(g: GovernorParameters, c: ControllerParameters) -> tuple[float, float]:
    """How much larger than predicted a pump and a valve command can be on a declared press.

    The controller asks for the flow the *true* press needs, and its observer learns whatever
    the nominal model misses, so for the same reference the commands scale with the true
    press's effective compliance (oil column in series with the load) relative to the nominal
    one, and inversely with the true actuator gain:

        f = max over the box of (1/h + A1^2/k) / (1/h_nom + A1^2/k_nom) / (1 - delta_gain)

    with ``h = beta / V01`` at contact.  The largest compliance is at the low bulk modulus,
    the large dead volume and the soft load (a corner of the box: the ratio is monotone in
    each).  The prediction checks the limits divided by these factors (first order in the
    deviations: exact for a constant-ratio mismatch).

    Returns
    -------
    tuple of float
        ``(pump factor, valve factor)``, both >= 1 (1 when nothing is declared).
    """
    a1 = c.area_cap
    nominal = c.dead_volume / c.bulk_modulus + a1 * a1 / g.load_stiffness
    worst = c.dead_volume * (1.0 + g.uncertainty_dead_volume) / (
        c.bulk_modulus * (1.0 - g.uncertainty_bulk_modulus)
    ) + a1 * a1 / (g.load_stiffness * (1.0 - g.uncertainty_load_stiffness))
    compliance = worst / nominal
    return (
        compliance / (1.0 - g.uncertainty_pump_gain),
        compliance / (1.0 - g.uncertainty_valve_gain),
    )


class _PredictionModel(NamedTuple):
    """What the prediction model's right-hand side needs, gathered once per prediction.

    Taken from the controller's and the prediction's records: a handful of scalars rather than
    both records make a shorter argument list for the four derivative calls of each RK4 step
    (measured: the prediction is 10 % slower with both records).  ``h_eff`` [Pa/m^3] is
    h / (1 + h A1^2 / k_load), ``disturbance`` d [m^3/s], ``p0`` the pressure at the start of
    the horizon [Pa].
    """

    pump_flow_gain: float
    valve_flow_gain: float
    supply_pressure: float
    tank_pressure: float
    pump_bandwidth: float
    pump_velocity_gain: float
    valve_bandwidth: float
    valve_velocity_gain: float
    u_alpha_min: float
    u_alpha_max: float
    du_alpha_min: float
    du_alpha_max: float
    u_v_min: float
    u_v_max: float
    du_v_min: float
    du_v_max: float
    leakage: float
    h_eff: float
    disturbance: float
    p0: float


@njit
def _prediction_model(
    cc: ControllerConstants, gc: PredictionConstants, h_eff: float, disturbance: float, p0: float
) -> _PredictionModel:
    return _PredictionModel(
        pump_flow_gain=cc.pump_flow_gain,
        valve_flow_gain=cc.valve_flow_gain,
        supply_pressure=cc.supply_pressure,
        tank_pressure=cc.tank_pressure,
        pump_bandwidth=gc.pump_bandwidth,
        pump_velocity_gain=gc.pump_velocity_gain,
        valve_bandwidth=gc.valve_bandwidth,
        valve_velocity_gain=gc.valve_velocity_gain,
        u_alpha_min=cc.u_alpha_min,
        u_alpha_max=cc.u_alpha_max,
        du_alpha_min=cc.du_alpha_min,
        du_alpha_max=cc.du_alpha_max,
        u_v_min=cc.u_v_min,
        u_v_max=cc.u_v_max,
        du_v_min=cc.du_v_min,
        du_v_max=cc.du_v_max,
        leakage=gc.leakage,
        h_eff=h_eff,
        disturbance=disturbance,
        p0=p0,
    )


@njit
def _prediction_derivatives(
    state: tuple[float, float, float, float, float],
    u_alpha: float,
    u_v: float,
    pm: _PredictionModel,
) -> tuple[float, float, float, float, float]:
    """Right-hand side of the prediction model: (11) with quasi-static piston, (5), (8).

    ``state`` is ``(x [Pa], alpha [rad], alpha' [rad/s], x_v / k_x [V], x_v' / k_x [V/s])``.
    The disturbance is ``d`` less the declared leakage's growth above the current pressure
    ``p0``, ``uncertainty_leakage * max(p - p0, 0)`` (d_hat holds the leakage at p0 already).
    """
    p, alpha, alpha_rate, spool, spool_rate = state
    disturbance = pm.disturbance
    if p > pm.p0:
        disturbance -= pm.leakage * (p - pm.p0)
    q_in = supply_flow(
        p,
        alpha,
        spool,
        pm.pump_flow_gain,
        pm.valve_flow_gain,
        pm.supply_pressure,
        pm.tank_pressure,
    )
    a_alpha = actuator_acceleration(
        alpha,
        alpha_rate,
        u_alpha,
        pm.pump_bandwidth,
        pm.pump_velocity_gain,
        pm.u_alpha_min,
        pm.u_alpha_max,
        pm.du_alpha_min,
        pm.du_alpha_max,
    )
    a_spool = actuator_acceleration(
        spool,
        spool_rate,
        u_v,
        pm.valve_bandwidth,
        pm.valve_velocity_gain,
        pm.u_v_min,
        pm.u_v_max,
        pm.du_v_min,
        pm.du_v_max,
    )
    return pm.h_eff * (q_in + disturbance), alpha_rate, a_alpha, spool_rate, a_spool


_prediction_rk4_step = rk4_stepper(_prediction_derivatives)


@njit
def _violated_constraint(
    u_alpha: float, du_alpha: float, u_v_demand: float, du_v: float, gc: PredictionConstants
) -> int:
    """The first constraint of ``CONSTRAINT_NAMES`` the commands violate, or ``NO_VIOLATION``."""
    if u_alpha > gc.u_alpha_hi + gc.slack_alpha:
        return U_ALPHA_MAX
    if u_alpha < gc.u_alpha_lo - gc.slack_alpha:
        return U_ALPHA_MIN
    if du_alpha > gc.du_alpha_hi + gc.slack_alpha:
        return DU_ALPHA_MAX
    if du_alpha < gc.du_alpha_lo - gc.slack_alpha:
        return DU_ALPHA_MIN
    if u_v_demand > gc.u_v_hi + gc.slack_valve:
        return U_V_MAX
    if u_v_demand < gc.u_v_lo - gc.slack_valve:
        return U_V_MIN
    if du_v > gc.du_v_hi + gc.slack_valve:
        return DU_V_MAX
    if du_v < gc.du_v_lo - gc.slack_valve:
        return DU_V_MIN
    return NO_VIOLATION


@partial(njit, forceinline=True)
def _prediction_start(
    state: ControllerState, m: Measurement, cc: ControllerConstants, gc: PredictionConstants
) -> tuple[tuple[float, ...], Feedback, _PredictionModel]:
    """The prediction's initial state, the control law's feedback and the model, from step k.

    ``(x, feedback, model)``: ``x`` is ``(x [Pa], alpha [rad], alpha' [rad/s], x_v / k_x [V],
    x_v' / k_x [V/s])`` as measured, the disturbance as ``prediction_disturbance`` chooses.
    """
    feedback = feedback_of(m, cc)
    pressure = feedback.pressure
    h = capacitance(feedback.piston_position, cc.bulk_modulus, cc.area_cap, cc.dead_volume)
    h_eff = h / (1.0 + h * cc.area_cap * gc.compliance)
    disturbance = 0.0
    if gc.disturbance == DISTURBANCE_OBSERVER:
        disturbance = state.disturbance
    elif gc.disturbance == DISTURBANCE_FLOW_BALANCE:
        # d_hat lumps the actuators' flow error Q_in - Q_in,d(k-1) with d; remove it
        q_actual = supply_flow(
            pressure,
            feedback.swashplate_angle,
            feedback.spool_volts,
            cc.pump_flow_gain,
            cc.valve_flow_gain,
            cc.supply_pressure,
            cc.tank_pressure,
        )
        q_commanded = cc.pump_flow_gain * state.u_alpha_prev + valve_flow(
            pressure, state.u_v_prev, cc.valve_flow_gain, cc.supply_pressure, cc.tank_pressure
        )
        disturbance = state.disturbance - (q_actual - q_commanded)
    x: tuple[float, ...] = (
        pressure,
        feedback.swashplate_angle,
        feedback.swashplate_rate,
        feedback.spool_volts,
        m.valve_velocity / cc.valve_position_gain,
    )
    return x, feedback, _prediction_model(cc, gc, h_eff, disturbance, pressure)


@partial(njit, forceinline=True)
def _prediction_advance(
    x: tuple[float, ...],
    feedback: Feedback,
    u_alpha: float,
    u_v: float,
    pm: _PredictionModel,
    cc: ControllerConstants,
    gc: PredictionConstants,
) -> tuple[tuple[float, ...], Feedback]:
    """One period Ts of the prediction model with the commands held; the next feedback.

    One RK4 step; the piston is quasi-static, ``x_p' = (A1 / k_load) x'`` from the pressure
    rate at the new state, its position held.
    """
    x = _prediction_rk4_step(x, cc.ts, (u_alpha, u_v, pm))
    p, al, dal, xv, _dxv = x
    q_in = supply_flow(
        p,
        al,
        xv,
        cc.pump_flow_gain,
        cc.valve_flow_gain,
        cc.supply_pressure,
        cc.tank_pressure,
    )
    piston_velocity = gc.compliance * pm.h_eff * (q_in + pm.disturbance)
    return x, Feedback(p, feedback.piston_position, piston_velocity, al, dal, xv)


@njit
def predict_next_step(
    reference: float,
    state: ControllerState,
    m: Measurement,
    cc: ControllerConstants,
    gc: PredictionConstants,
) -> tuple[Measurement, ControllerState]:
    """The plant's and the controller's state at step k+1, predicted from step k.

    The controller's step k with ``reference`` (exactly the controller's kernel), then one
    period of the prediction model with its commands held, as the first step of
    :func:`first_violation`.  For a governor whose reference takes effect one step after the
    state it is computed from (realtime: the controller has answered step k with the reference
    it held before the governor's answer for step k comes), so that its prediction starts from
    the step its reference applies to.

    Returns
    -------
    tuple
        ``(measurement, controller state)`` of step k+1: the pressure, swashplate and spool
        predicted, the piston where it is (its velocity quasi-static); the state as the
        controller computes it.
    """
    x, feedback, pm = _prediction_start(state, m, cc, gc)
    (u_alpha, u_v, _q_in, _q_pump, _q_valve), _demand, nxt = controller_law(
        state, feedback, reference, cc
    )
    x, feedback = _prediction_advance(x, feedback, u_alpha, u_v, pm, cc, gc)
    kx = cc.valve_position_gain
    measurement = Measurement(
        pressure=feedback.pressure,
        piston_position=feedback.piston_position,
        piston_velocity=feedback.piston_velocity,
        swashplate_angle=feedback.swashplate_angle,
        swashplate_rate=feedback.swashplate_rate,
        valve_position=x[3] * kx,
        valve_velocity=x[4] * kx,
    )
    return measurement, nxt


@njit
def first_violation(
    reference: float,
    state: ControllerState,
    m: Measurement,
    cc: ControllerConstants,
    gc: PredictionConstants,
) -> tuple[int, int]:
    """Where holding ``reference`` over the horizon first violates the constraints (24)-(25).

    Simulates ``gc.steps`` control periods from the current state: at each step the controller
    kernel computes the commands from the predicted pressure (the first step is exactly this
    step's real command), the commands are checked against (24)-(25), and the prediction model
    is advanced by one RK4 step of Ts with the commands held.  Stops at the first violation.

    Parameters
    ----------
    reference : float
        The candidate reference x_d^rev [Pa], held over the horizon.
    state : ControllerState
        The controller's state at step k (not modified).
    m : Measurement
        The plant's state at step k.
    cc, gc : ControllerConstants, PredictionConstants
        The controller's and the prediction's constants.

    Returns
    -------
    tuple of int
        ``(step, constraint)``: the step of the horizon (0 = this step's command) and the index
        into ``CONSTRAINT_NAMES`` of the first violation, checked in that order; both
        ``NO_VIOLATION`` when the whole horizon is feasible.
    """
    x, feedback, pm = _prediction_start(state, m, cc, gc)
    for step in range(gc.steps):
        (u_alpha, u_v, _q_in, _q_pump, _q_valve), u_v_demand, nxt = controller_law(
            state, feedback, reference, cc
        )
        # the valve's demand (= u_v for the mid-range allocator; before the constraint-aware
        # allocator's limits otherwise): the reference must not ask the valve for more
        violated = _violated_constraint(
            u_alpha, u_alpha - state.u_alpha_prev, u_v_demand, u_v_demand - state.u_v_prev, gc
        )
        if violated != NO_VIOLATION:
            return step, violated
        state = nxt
        x, feedback = _prediction_advance(x, feedback, u_alpha, u_v, pm, cc, gc)
    return NO_VIOLATION, NO_VIOLATION


@njit
def prediction_is_feasible(
    reference: float,
    state: ControllerState,
    m: Measurement,
    cc: ControllerConstants,
    gc: PredictionConstants,
) -> bool:
    """Whether holding ``reference`` meets (24)-(25) over the horizon (:func:`first_violation`)."""
    return first_violation(reference, state, m, cc, gc)[0] == NO_VIOLATION


@njit
def bisect_alpha(
    target: float,
    previous: float,
    state: ControllerState,
    m: Measurement,
    cc: ControllerConstants,
    gc: PredictionConstants,
) -> tuple[float, int, bool, bool]:
    """Largest admissible alpha_k of (23) found by bisection on [0, 1] (Figure 2).

    Tries alpha_k = 1 first (the reference ``target``); if its prediction violates a
    constraint, halves the interval ``gc.iterations`` times keeping the largest feasible value
    found.  If no alpha_k > 0 is feasible the reference is held (alpha_k = 0, the reference
    ``previous``) and holding itself is checked.

    A non-finite input (state or measurement) cannot be predicted from: the reference is held
    and the step reported as infeasible.

    Returns
    -------
    tuple
        ``(alpha_k, predictions run, violation foreseen at alpha_k = 1, holding infeasible)``.
    """
    kx = cc.valve_position_gain
    total = (
        m.pressure
        + m.piston_position
        + m.piston_velocity
        + m.swashplate_angle
        + m.swashplate_rate
        + m.valve_position / kx
        + m.valve_velocity / kx
        + target
        + previous
    )
    for value in state:
        total += value
    if not math.isfinite(total):
        return 0.0, 0, True, True
    if prediction_is_feasible(target, state, m, cc, gc):
        return 1.0, 1, False, False
    if target == previous:  # every alpha_k gives the same reference: holding is infeasible
        return 0.0, 1, True, True
    lo, hi = 0.0, 1.0
    runs = 1
    for _ in range(gc.iterations):
        mid = 0.5 * (lo + hi)
        runs += 1
        if prediction_is_feasible(previous + mid * (target - previous), state, m, cc, gc):
            lo = mid
        else:
            hi = mid
    hold_infeasible = False
    if lo == 0.0:
        runs += 1
        hold_infeasible = not prediction_is_feasible(previous, state, m, cc, gc)
    return lo, runs, True, hold_infeasible


class Violation(NamedTuple):
    """Where a prediction first violates the constraints (see :func:`first_violation`).

    ``step`` of the horizon (0: this step's command), ``time`` = step Ts [s] after now, and the
    ``constraint`` (one of ``CONSTRAINT_NAMES``; ``u_v`` is the valve's demand).
    """

    step: int
    time: float
    constraint: str


class ReferenceGovernor:
    """All four governor modes behind one interface, switchable at run time.

    Parameters
    ----------
    params : GovernorParameters
        Mode, horizon, filter and rate-limiter settings.
    controller_params : ControllerParameters
        The controller's set: its gains and nominal model are the prediction model.
    mode : str, optional
        Overrides ``params.mode``.

    Notes
    -----
    - ``none``: x_d^rev = x_d.
    - ``lowpass``: first-order filter of time constant ``lowpass_time_constant``, discretised
      exactly: ``x_f += (1 - exp(-Ts/tau)) (x_d - x_f)``.
    - ``nominal``: the same filter, then the RG (23)-(25) on its output.
    - ``smooth``: the dynamic rate limiter (26)-(27) replaces the filter:
      ``x_df += Ts S_Mf[K_f' (x_d - x_df)]`` with ``K_f' = (1 - exp(-K_f Ts)) / Ts`` (exact for the
      unsaturated filter, so with the limiter inactive it is the low-pass of time constant 1/K_f)
      and the bound ``alpha_{k-1} M_f``: (27) with alpha_k inside the same step is an algebraic
      loop, so the previous step's alpha is used.  Then the RG on x_df.
    """

    def __init__(
        self,
        params: GovernorParameters,
        controller_params: ControllerParameters,
        mode: str | None = None,
    ) -> None:
        self._mode = params.mode
        self._mode_filter = _mode_filter(params.mode)
        self._configure(params, controller_params)
        self.reset(0.0)
        if mode is not None:
            self.mode = mode

    def _configure(
        self, params: GovernorParameters, controller_params: ControllerParameters
    ) -> None:
        self.params = params
        self.controller_params = controller_params
        self._cc = controller_constants(controller_params)
        self._gc = prediction_constants(params, controller_params)
        self._bisect = entry_point(
            bisect_alpha, 0.0, 0.0, ControllerState(), _ZERO_MEASUREMENT, self._cc, self._gc
        )
        self._next_step = entry_point(
            predict_next_step, 0.0, ControllerState(), _ZERO_MEASUREMENT, self._cc, self._gc
        )
        ts = controller_params.Ts
        self._lowpass_gain = 1.0 - math.exp(-ts / params.lowpass_time_constant)
        self._limiter_gain = (1.0 - math.exp(-params.feedback_gain * ts)) / ts
        self._stall_steps = max(1, math.ceil(params.stall_time / ts - 1e-9))

    def set_parameters(
        self,
        params: GovernorParameters | None = None,
        controller_params: ControllerParameters | None = None,
    ) -> None:
        """Use new governor and/or controller (prediction model) parameters from the next step.

        The filter, reference and alpha_{k-1} are kept; a change of ``params.mode`` switches the
        mode bumplessly.
        """
        mode = self._mode if params is None else params.mode
        self._configure(params or self.params, controller_params or self.controller_params)
        self.mode = mode

    @property
    def mode(self) -> str:
        """The active mode (a name of ``registries.GOVERNOR_MODES``)."""
        return self._mode

    @mode.setter
    def mode(self, mode: str) -> None:
        mode_filter = _mode_filter(mode)
        if mode != self._mode:
            # bumpless: the new mode starts from the reference in force
            self._filtered = self._reference
            self._alpha_prev = 1.0
        self._mode = mode
        self._mode_filter = mode_filter

    def reset(self, pressure: float) -> None:
        """Hold ``pressure`` [Pa] until a setpoint arrives (a non-finite one is ignored)."""
        if not math.isfinite(pressure):
            return
        self._setpoint = float(pressure)
        self._filtered = float(pressure)
        self._reference: float = float(pressure)
        self._alpha_prev = 1.0
        self._idle_steps = 0
        self._stall_setpoint = float(pressure)
        self._stall_gap = 0.0

    @property
    def reference(self) -> float:
        """The reference in force, x_d^rev(k-1) [Pa]."""
        return self._reference

    def _accept_setpoint(self, setpoint: float) -> tuple[float, bool, bool]:
        if not math.isfinite(setpoint):
            return self._setpoint, True, False
        clamped = clamp_setpoint(setpoint, self.params.setpoint_min, self.params.setpoint_max)
        self._setpoint = clamped
        return clamped, False, clamped != setpoint

    def first_violation(
        self,
        reference: float,
        measurement: Measurement,
        controller_state: ControllerState | Sequence[float],
    ) -> Violation | None:
        """Where holding ``reference`` [Pa] from this state first violates (24)-(25), if at all.

        The prediction of the nominal and smooth modes on its own (:func:`first_violation`).
        """
        step, constraint = first_violation(
            float(reference),
            _controller_state(controller_state),
            Measurement._make(map(float, measurement)),
            self._cc,
            self._gc,
        )
        if step == NO_VIOLATION:
            return None
        return Violation(step, step * self._cc.ts, CONSTRAINT_NAMES[constraint])

    def predict_next_step(
        self,
        measurement: Measurement,
        controller_state: ControllerState | Sequence[float],
        reference: float | None = None,
    ) -> tuple[Measurement, ControllerState]:
        """The plant's and the controller's state one step ahead (:func:`predict_next_step`).

        The controller's step k with ``reference`` (default: the reference in force, the one
        this governor gave last), then one period of the prediction model.
        """
        return self._next_step(
            self._reference if reference is None else float(reference),
            _controller_state(controller_state),
            Measurement._make(map(float, measurement)),
            self._cc,
            self._gc,
        )

    def step(
        self,
        setpoint: float,
        measurement: Measurement,
        controller_state: ControllerState | Sequence[float],
    ) -> GovernorOutput:
        """Revise the operator's ``setpoint`` [Pa] for this step.

        Parameters
        ----------
        setpoint : float
            x_d(k) [Pa]; a non-finite value is ignored (the last valid one is used), one outside
            ``[setpoint_min, setpoint_max]`` is clamped.
        measurement : Measurement
            The plant's state at step k.
        controller_state : ControllerState or sequence of float
            The controller's state for step k (in the order of ``ControllerState``, which is
            that of ``topics.CONTROLLER_STATE_NAMES``).
        """
        start = time.perf_counter()
        x_d, rejected, clamped = self._accept_setpoint(float(setpoint))
        setpoint_filter, predictive = self._mode_filter
        alpha, runs, foreseen, hold_infeasible = 1.0, 0, False, False
        self._filtered = setpoint_filter(self, x_d)
        if not predictive:
            reference = self._filtered
        else:
            previous = self._reference
            # a non-finite measurement or state holds the last admissible reference (alpha = 0)
            alpha, runs, foreseen, hold_infeasible = self._bisect(
                self._filtered,
                previous,
                _controller_state(controller_state),
                measurement,
                self._cc,
                self._gc,
            )
            reference = previous + alpha * (self._filtered - previous)
        # stall: within stall_time the reference has not closed STALL_PROGRESS of its gap to the
        # accepted setpoint (a new setpoint starts a new window)
        gap = abs(x_d - reference)
        if (
            gap <= STALL_TOLERANCE
            or x_d != self._stall_setpoint
            or gap <= (1.0 - STALL_PROGRESS) * self._stall_gap
        ):
            self._stall_setpoint = x_d
            self._stall_gap = gap
            self._idle_steps = 0
        else:
            self._idle_steps += 1
        self._alpha_prev = alpha
        self._reference = reference
        stalled = self._idle_steps >= self._stall_steps
        return _STEP_OUTPUT(
            (
                reference,
                alpha,
                self._filtered,
                foreseen,
                hold_infeasible,
                runs,
                time.perf_counter() - start,
                rejected,
                clamped,
                stalled,
                x_d,
            )
        )


#: A step's values -> :class:`GovernorOutput`, field by name (the values in this order).
_STEP_OUTPUT = record_builder(
    GovernorOutput,
    (
        "reference",
        "alpha",
        "filtered_setpoint",
        "violation_foreseen",
        "hold_infeasible",
        "iterations",
        "compute_time",
        "setpoint_rejected",
        "setpoint_clamped",
        "stalled",
        "accepted_setpoint",
    ),
    "ReferenceGovernor.step",
)


def _unfiltered(governor: ReferenceGovernor, setpoint: float) -> float:
    """``none``: x_d^rev = x_d."""
    return setpoint


def _lowpass(governor: ReferenceGovernor, setpoint: float) -> float:
    """``lowpass`` and ahead of ``nominal``: ``x_f + (1 - exp(-Ts/tau)) (x_d - x_f)``."""
    return governor._filtered + governor._lowpass_gain * (setpoint - governor._filtered)


def _rate_limited(governor: ReferenceGovernor, setpoint: float) -> float:
    """``smooth``: the dynamic rate limiter (26)-(27), ``x_df + Ts S_Mf[K_f' (x_d - x_df)]``."""
    params = governor.params
    bound = max(governor._alpha_prev, params.rate_bound_floor) * params.rate_bound
    rate = min(max(governor._limiter_gain * (setpoint - governor._filtered), -bound), bound)
    return governor._filtered + governor.controller_params.Ts * rate


#: The implementation of each governor mode (the names of ``registries.GOVERNOR_MODES``, no
#: more, no fewer: ``test_registries.py``): its setpoint filter, and whether the prediction's
#: bisection (23)-(25) then revises the filter's output.
MODE_FILTERS: dict[str, tuple[Callable[[ReferenceGovernor, float], float], bool]] = {
    "smooth": (_rate_limited, True),
    "nominal": (_lowpass, True),
    "lowpass": (_lowpass, False),
    "none": (_unfiltered, False),
}


def _mode_filter(mode: str) -> tuple[Callable[[ReferenceGovernor, float], float], bool]:
    """The implementation of ``mode``; a name unknown or without one is refused."""
    GOVERNOR_MODES.check(mode)
    if mode not in MODE_FILTERS:
        GOVERNOR_MODES.require_implemented(MODE_FILTERS, "governor.MODE_FILTERS")
    return MODE_FILTERS[mode]


_ZERO_MEASUREMENT = Measurement.zero()


def _controller_state(state: ControllerState | Sequence[float]) -> ControllerState:
    """``state`` as a :class:`ControllerState` of floats (a decoded topic gives an array)."""
    if type(state) is ControllerState:
        return state
    return ControllerState._make([float(value) for value in state])


def warm_up() -> None:
    """Compile (or load from numba's cache) the governor's and controller's kernels now.

    The first call of a numba kernel compiles it; calling this at start-up keeps that time out
    of the first control step.
    """
    controller = ControllerParameters.default()
    governor = ReferenceGovernor(GovernorParameters.default(), controller, mode="nominal")
    state = ControllerState(observer_pressure=1e6, reference_prev=1e6)
    governor.reset(1e6)
    at_rest = _ZERO_MEASUREMENT._replace(pressure=1e6)
    governor.step(1.1e6, *governor.predict_next_step(at_rest, state))


def make_governor(
    params: GovernorParameters, controller_params: ControllerParameters, mode: str | None = None
) -> ReferenceGovernor:
    """The governor for ``params`` (``mode`` overrides ``params.mode``)."""
    return ReferenceGovernor(params, controller_params, mode=mode)
