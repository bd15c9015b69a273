"""DOB pressure controller with mid-range allocation: the paper's (12), (16), (17), (21), (22).

The per-step computation is one numba kernel, :func:`controller_law`, which the node-facing
:class:`PressureController` calls and which the reference governor's prediction replicates
exactly by calling it too.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial
from typing import NamedTuple

from hydro_press_control._jit import entry_point, njit
from hydro_press_control.command_guard import GuardCounts, guard_command
from hydro_press_control.model import capacitance, saturate, valve_flow
from hydro_press_control.parameters import (
    ALLOCATORS,
    CONTROL_LAWS,
    OBSERVER_FLOWS,
    ControllerParameters,
)
from hydro_press_control.plausibility import (
    MeasurementCheck,
    implausibility,
    reference_implausibility,
)
from hydro_press_control.records import (
    ControllerOutput,
    ControllerState,
    Measurement,
    record_builder,
)

__all__ = [
    "ControllerConstants",
    "ControllerOutput",
    "ControllerState",
    "Feedback",
    "PressureController",
    "allocator_coefficients",
    "controller_constants",
    "controller_law",
    "controller_step",
    "pid_ff_law",
    "valve_inversion",
]

#: ``allocator`` codes (``registries.ALLOCATORS``): the mid-range split (17), the constraint-aware
#: split.
ALLOCATOR_MIDRANGE = ALLOCATORS.code("midrange")
ALLOCATOR_CONSTRAINT_AWARE = ALLOCATORS.code("constraint_aware")
#: ``observer_flow`` codes (``registries.OBSERVER_FLOWS``).
OBSERVER_DEMAND = OBSERVER_FLOWS.code("demand")
OBSERVER_MEASURED = OBSERVER_FLOWS.code("measured")
OBSERVER_LIMITED = OBSERVER_FLOWS.code("limited")
#: ``control_law`` codes (``registries.CONTROL_LAWS``).
CONTROL_LAW_DOB, CONTROL_LAW_PID_FF = CONTROL_LAWS.code("dob"), CONTROL_LAWS.code("pid_ff")
#: The names :func:`controller_law` has a branch for (``test_registries.py``: the registries'
#: names, no more, no fewer; :func:`controller_constants` refuses a name without a branch).
IMPLEMENTED_CONTROL_LAWS = ("dob", "pid_ff")
IMPLEMENTED_ALLOCATORS = ("midrange", "constraint_aware")
IMPLEMENTED_OBSERVER_FLOWS = ("demand", "measured", "limited")


class ControllerConstants(NamedTuple):
    """The controller's constants as the kernels take them, built once per parameter set.

    :func:`controller_constants` builds it from a :class:`~hydro_press_control.parameters.
    ControllerParameters` (see there for the units); the governor's prediction reads the
    nominal model and the limits (24)-(25) from here too.

    Attributes
    ----------
    ts, inv_ts : float
        Control period Ts [s] and 1 / Ts.
    k1, k2, c1 : float
        Observer gains of (12) and the flow law's gain of (16).
    area_cap, bulk_modulus, dead_volume, pump_flow_gain, valve_flow_gain : float
        The nominal model: A1 [m^2], beta_e [Pa], V01 [m^3], k_p [m^3/(s rad)] and
        k_q k_x [m^3/(s V sqrt(Pa))].
    supply_pressure, tank_pressure, pressure_margin : float
        Ps, Pt and the least pressure drop of the valve inversion (22) [Pa].
    valve_position_gain : float
        k_x [m/V]: the spool's measured position in V is ``x_v / k_x``.
    inv_pump_flow_gain : float
        1 / k_p.
    filter_b0, filter_b1, filter_b2, filter_a1, filter_a2 : float
        :func:`allocator_coefficients` of H_p in (17).
    allocator, observer_flow : int
        ``ALLOCATOR_*`` and ``OBSERVER_*`` codes.
    u_alpha_min, u_alpha_max, du_alpha_min, du_alpha_max, u_v_min, u_v_max, du_v_min, du_v_max
        The limits (24)-(25) [rad, rad/s, V, V/s].
    du_alpha_step_min, du_alpha_step_max, du_v_step_min, du_v_step_max : float
        The rate limits over one period, ``du * Ts`` [rad], [V].
    valve_lag : float
        tau_v = 2 zeta_v / omega_v [s] of the constraint-aware allocator (and of pid_ff).
    piston_share, load_compliance : float
        phi = ``piston_feedforward`` and (1 - phi) A1^2 / k_load [m^3/Pa] of (16).
    tracking_weight : float
        lambda = ``tracking_pressure_weight``: (16) tracks ``x_hat + lambda (x - x_hat)``.
    hold_band, hold_gain_ratio, hold_observer, hold_valve_band : float
        Within ``hold_band`` [Pa] of the reference c1 falls linearly to ``hold_gain_ratio``
        times c1 at zero tracking error, and with ``hold_observer`` 1.0 the observer's
        bandwidth as well (k1 r, k2 r^2); not while the measured spool ``|x_v / k_x|`` is
        beyond ``hold_valve_band`` [V] (0: the tracking error alone); ``hold_band`` 0:
        constant gains.
    control_law : int
        ``CONTROL_LAW_*`` code.
    pid_gain, pid_integral_gain : float
        pid_ff: K_c [1/s] and K_c / T_i [1/s^2].
    pid_derivative_time, pid_derivative_filter : float
        pid_ff: T_d and T_f [s].
    pid_integral_band : float
        pid_ff: the integral integrates only while |x_d - x| is within this [Pa].
    """

    ts: float
    inv_ts: float
    k1: float
    k2: float
    c1: float
    area_cap: float
    bulk_modulus: float
    dead_volume: float
    pump_flow_gain: float
    valve_flow_gain: float
    supply_pressure: float
    tank_pressure: float
    pressure_margin: float
    valve_position_gain: float
    inv_pump_flow_gain: float
    filter_b0: float
    filter_b1: float
    filter_b2: float
    filter_a1: float
    filter_a2: float
    allocator: int
    observer_flow: int
    u_alpha_min: float
    u_alpha_max: float
    du_alpha_min: float
    du_alpha_max: float
    u_v_min: float
    u_v_max: float
    du_v_min: float
    du_v_max: float
    du_alpha_step_min: float
    du_alpha_step_max: float
    du_v_step_min: float
    du_v_step_max: float
    valve_lag: float
    piston_share: float
    load_compliance: float
    tracking_weight: float
    hold_band: float
    hold_gain_ratio: float
    hold_observer: float
    hold_valve_band: float
    control_law: int
    pid_gain: float
    pid_integral_gain: float
    pid_derivative_time: float
    pid_derivative_filter: float
    pid_integral_band: float


class Feedback(NamedTuple):
    """The sensors as the control law takes them: the spool in volts.

    Pressure x = P1 [Pa], piston x_p [m] and x_p' [m/s], swashplate alpha [rad] and its rate
    [rad/s], spool position x_v / k_x [V].
    """

    pressure: float
    piston_position: float
    piston_velocity: float
    swashplate_angle: float
    swashplate_rate: float
    spool_volts: float


def allocator_coefficients(t_da: float, zeta_da: float, ts: float) -> tuple[float, ...]:
    """Tustin discretisation of the allocator's low-pass H_p of (17) at period ``ts``.

    ``H_p(s) = (2 zeta T s + 1) / (T^2 s^2 + 2 zeta T s + 1)`` with ``s = (2/Ts)(z-1)/(z+1)``
    gives ``H_p(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)``.  The valve's high-pass
    is taken as ``H_v(z) = 1 - H_p(z)`` so that H_p + H_v = 1 holds exactly for the discrete pair
    (the continuous H_v = T^2 s^2 / (...) = 1 - H_p, so this is also its Tustin image).

    Returns
    -------
    tuple of float
        ``(b0, b1, b2, a1, a2)``; ``H_p(1) = 1`` (unit DC gain).
    """
    k = 2.0 / ts
    a = 2.0 * zeta_da * t_da * k
    b = (t_da * k) ** 2
    d0 = b + a + 1.0
    return ((a + 1.0) / d0, 2.0 / d0, (1.0 - a) / d0, (2.0 - 2.0 * b) / d0, (b - a + 1.0) / d0)


def controller_constants(p: ControllerParameters) -> ControllerConstants:
    """The kernels' record of the controller's set ``p``."""
    for registry, implemented, name in (
        (CONTROL_LAWS, IMPLEMENTED_CONTROL_LAWS, p.control_law),
        (ALLOCATORS, IMPLEMENTED_ALLOCATORS, p.allocator),
        (OBSERVER_FLOWS, IMPLEMENTED_OBSERVER_FLOWS, p.observer_flow),
    ):
        if name not in implemented:
            registry.require_implemented(implemented, "controller.controller_law")
            registry.check(name)
    b0, b1, b2, a1, a2 = allocator_coefficients(p.T_da, p.zeta_da, p.Ts)
    return ControllerConstants(
        ts=float(p.Ts),
        inv_ts=1.0 / p.Ts,
        k1=float(p.k1),
        k2=float(p.k2),
        c1=float(p.c1),
        area_cap=float(p.area_cap),
        bulk_modulus=float(p.bulk_modulus),
        dead_volume=float(p.dead_volume),
        pump_flow_gain=float(p.pump_flow_gain),
        valve_flow_gain=float(p.valve_flow_gain),
        supply_pressure=float(p.supply_pressure),
        tank_pressure=float(p.tank_pressure),
        pressure_margin=float(p.pressure_margin),
        valve_position_gain=float(p.valve_position_gain),
        inv_pump_flow_gain=1.0 / p.pump_flow_gain,
        filter_b0=float(b0),
        filter_b1=float(b1),
        filter_b2=float(b2),
        filter_a1=float(a1),
        filter_a2=float(a2),
        allocator=ALLOCATORS.code(p.allocator),
        observer_flow=OBSERVER_FLOWS.code(p.observer_flow),
        # the constraints (24)-(25), field by field from the one record of them
        **{name: float(value) for name, value in dataclasses.asdict(p.limits).items()},
        # per-step rate limits (the constraint-aware allocator keeps its commands inside (24))
        du_alpha_step_min=p.du_alpha_min * p.Ts,
        du_alpha_step_max=p.du_alpha_max * p.Ts,
        du_v_step_min=p.du_v_min * p.Ts,
        du_v_step_max=p.du_v_max * p.Ts,
        valve_lag=2.0 * p.valve_damping / p.valve_natural_frequency,
        piston_share=float(p.piston_feedforward),
        load_compliance=(1.0 - p.piston_feedforward) * p.area_cap**2 / p.load_stiffness,
        tracking_weight=float(p.tracking_pressure_weight),
        hold_band=float(p.hold_band),
        hold_gain_ratio=float(p.hold_gain_ratio),
        hold_observer=1.0 if p.hold_observer else 0.0,
        hold_valve_band=float(p.hold_valve_band),
        control_law=CONTROL_LAWS.code(p.control_law),
        pid_gain=float(p.pid_gain),
        pid_integral_gain=p.pid_gain / p.pid_integral_time,
        pid_derivative_time=float(p.pid_derivative_time),
        pid_derivative_filter=float(p.pid_derivative_filter),
        pid_integral_band=float(p.pid_integral_band),
    )


@njit
def valve_inversion(
    q_valve: float,
    pressure: float,
    flow_gain: float,
    supply_pressure: float,
    tank_pressure: float,
    margin: float,
) -> float:
    """Valve command u_v [V] for the desired valve flow ``q_valve`` [m^3/s], (22).

    ``u_v = Q_v,d / (k_q k_x sqrt(Ps - x))`` for ``Q_v,d >= 0``, ``/ sqrt(x - Pt)`` otherwise.
    The pressure drop is taken as at least ``margin`` [Pa], so near Ps or Pt the command stays
    bounded instead of dividing by zero.
    """
    if q_valve >= 0.0:
        drop = supply_pressure - pressure
    else:
        drop = pressure - tank_pressure
    if drop < margin:
        drop = margin
    return q_valve / (flow_gain * math.sqrt(drop))


@partial(njit, forceinline=True)
def pid_ff_law(
    state: ControllerState, feedback: Feedback, reference: float, cc: ControllerConstants
) -> tuple[tuple[float, float, float, float, float], float, ControllerState]:
    """The baseline law ``pid_ff``: a saturated PID on the valve in flow units, pump fed forward.

    Same signature and returns as :func:`controller_law`.  The :class:`ControllerState`
    fields keep their DOB names, with these meanings: ``observer_pressure`` is the derivative
    filter's low-passed pressure x_f [Pa], ``disturbance`` minus the integral action's flow
    -Q_I [m^3/s] (the flow the integral ascribes to a disturbance, with d_hat's sign);
    ``allocator_z1`` and ``allocator_z2`` are 0.

    Notes
    -----
    With e = x_d - x, h = h(x_p) the nominal capacitance, K_c, T_i, T_d, T_f the ``pid_*``
    parameters and x_d' the backward difference of the reference:

    - the derivative acts on the pressure (no kick on a reference step), filtered: backward
      Euler of ``s / (T_f s + 1)``, ``x' ~ (x - x_f) / (T_f + Ts)``, ``x_f <- x - T_f x'``;
    - the flow demand, in flow units so that the pressure loop's gain is K_c [1/s] whatever
      the pressure: ``Q_d = (x_d' + K_c (e - T_d x')) / h + Q_I``;
    - the pump is fed forward the flow the reference asks for, ``Q_ff = x_d' / h + Q_I`` (the
      reference's rate and the integral's steady flow: leakage), limited to the magnitude and
      rate limits (24)-(25) of u_alpha;
    - the valve makes up what the *measured* swashplate does not deliver,
      ``Q_v,d = Q_d - k_p (alpha + tau_v alpha')`` (tau_v the valve's lag, as in the
      constraint-aware allocator), inverted by (22) (:func:`valve_inversion`) and limited to
      (24)-(25) of u_v;
    - anti-windup by conditional integration: ``Q_I += Ts K_c / (T_i h) e`` only while
      ``|e|`` is within ``pid_integral_band`` and neither the valve nor the pump is held by a
      limit in the direction the error pushes it.

    The measured piston velocity is not fed forward (unlike A1 x_p' in (16)): through the
    load's compliance it is a positive feedback of the pressure's rate, which the valve's lag
    turns into ringing.  The valve demand returned is u_v before its limits (the governor's
    prediction keeps it inside them).
    """
    ts = cc.ts
    pressure = feedback.pressure
    h = capacitance(feedback.piston_position, cc.bulk_modulus, cc.area_cap, cc.dead_volume)
    error = reference - pressure
    rate = (pressure - state.observer_pressure) / (cc.pid_derivative_filter + ts)
    filtered_next = pressure - cc.pid_derivative_filter * rate
    reference_rate = (reference - state.reference_prev) * cc.inv_ts
    q_feedforward = reference_rate / h - state.disturbance
    q_in = q_feedforward + cc.pid_gain * (error - cc.pid_derivative_time * rate) / h
    alpha_demand = q_feedforward * cc.inv_pump_flow_gain
    u_alpha = saturate(
        alpha_demand,
        max(cc.u_alpha_min, state.u_alpha_prev + cc.du_alpha_step_min),
        min(cc.u_alpha_max, state.u_alpha_prev + cc.du_alpha_step_max),
    )
    q_valve = q_in - cc.pump_flow_gain * (
        feedback.swashplate_angle + cc.valve_lag * feedback.swashplate_rate
    )
    u_v_demand = valve_inversion(
        q_valve,
        pressure,
        cc.valve_flow_gain,
        cc.supply_pressure,
        cc.tank_pressure,
        cc.pressure_margin,
    )
    u_v = saturate(
        u_v_demand,
        max(cc.u_v_min, state.u_v_prev + cc.du_v_step_min),
        min(cc.u_v_max, state.u_v_prev + cc.du_v_step_max),
    )
    disturbance_next = state.disturbance
    held = (error > 0.0 and (u_v < u_v_demand or u_alpha < alpha_demand)) or (
        error < 0.0 and (u_v > u_v_demand or u_alpha > alpha_demand)
    )
    if not held and abs(error) <= cc.pid_integral_band:
        disturbance_next -= ts * cc.pid_integral_gain * error / h
    return (
        (u_alpha, u_v, q_in, cc.pump_flow_gain * u_alpha, q_valve),
        u_v_demand,
        ControllerState(
            observer_pressure=filtered_next,
            disturbance=disturbance_next,
            allocator_z1=0.0,
            allocator_z2=0.0,
            u_alpha_prev=u_alpha,
            u_v_prev=u_v,
            reference_prev=reference,
        ),
    )


@partial(njit, forceinline=True)
def controller_law(
    state: ControllerState, feedback: Feedback, reference: float, cc: ControllerConstants
) -> tuple[tuple[float, float, float, float, float], float, ControllerState]:
    """One control period as a pure function: commands, flows and the next state.

    Parameters
    ----------
    state : ControllerState
        The controller's state at step k: observer, allocator filter, the previous step's
        commands (the constraint-aware allocator's rate limits) and x_d^rev(k-1).
    feedback : Feedback
        The sensors at step k.  The swashplate and the spool are used by the constraint-aware
        allocator and the measured-flow observer only (ignored by the paper's blocks).
    reference : float
        Revised reference x_d^rev(k) [Pa].
    cc : ControllerConstants
        Gains, nominal model and limits.

    Returns
    -------
    tuple
        ``((u_alpha [rad], u_v [V], Q_in,d, Q_p,d, Q_v,d [m^3/s]), u_v demand [V], state at
        k+1)``: the valve demand is u_v before the constraint-aware allocator's limits (= u_v
        for the mid-range allocator); the next state holds this step's commands as sent by the
        kernel and ``reference`` as x_d^rev(k-1).

    Notes
    -----
    - (16), with ``a`` read as h(x_p) and x_d' the backward difference of the revised reference:
      ``Q_in,d = A1 x_p' - d_hat + (x_d' - c1 (x - x_d)) / h(x_p)``.  With
      ``piston_feedforward`` phi < 1 only phi A1 x_p' is the measured piston's, and the rest of
      the piston's flow comes from the quasi-static piston of the nominal load (Section 3.3):
      ``Q_in,d = phi A1 x_p' - d_hat + (x_d' - c1 (x - x_d)) (1 / h + (1 - phi) A1^2 / k_load)``
      (phi = 0: (16) with h_eff = h / (1 + h A1^2 / k_load)).  Fed forward, the measured x_p' is
      a positive feedback of the pressure's rate through the load's compliance, which the valve's
      lag turns into overshoot on a soft press.
    - ``tracking_pressure_weight`` lambda < 1: (16)'s x is ``x_hat + lambda (x - x_hat)``, the
      observer's estimate (12) of step k corrected by a share lambda of the measurement: the
      estimate is the model's prediction from the flows that entered, so it moves with the
      pressure without a lag, while the sensor's noise reaches the tracking term lambda times
      and through x_hat's correction k1 Ts (x - x_hat) only.
    - ``hold_band`` b > 0 (a gain schedule on the tracking error): with
      ``e = |x_track - x_d| / b < 1`` c1 becomes ``c1 (r + (1 - r) e)``, r =
      ``hold_gain_ratio``, and with ``hold_observer`` k1 becomes ``k1 r_e`` and k2 ``k2 r_e^2``
      (the observer's double pole scaled by r_e = r + (1 - r) e); with ``hold_valve_band``
      u_b > 0, e is at least ``|x_v / k_x| / u_b`` (the measured spool).  Far from the
      reference the loop has its full gains (the transients, a mismatched press); holding,
      the sensor's noise moves the valve less and the bias the valve's nonlinearity makes of
      the dither falls, and a delayed sensor no longer makes the hold cycle.  The governor's
      prediction calls this kernel with the controller's state and its predicted sensors, so
      it keeps predicting exactly.
    - ``allocator = midrange``, (17): ``Q_p,d = H_p Q_in,d`` (transposed direct form II) and
      ``Q_v,d = Q_in,d - Q_p,d``; (21): ``u_alpha = Q_p,d / k_p``; (22) through
      :func:`valve_inversion`.  Nothing is limited.
    - ``allocator = constraint_aware`` (a daisy-chain allocation, Johansen and Fossen,
      "Control allocation - a survey", Automatica 49, 2013, Section 2.2.3): the pump's share
      ``H_p Q_in,d / k_p`` is limited to the magnitude and rate limits of (24) before it is
      commanded, and the valve gets the flow the *measured* swashplate does not deliver,
      ``Q_v,d = Q_in,d - k_p (alpha + tau_v alpha')``: the pump's lag and its limits no longer
      reach the pressure (the ringing of the mid-range split against the pump lag goes).  The
      swashplate is taken ``tau_v = 2 zeta_v / w_v`` ahead (the valve's own lag, 10 ms at
      Table 1's values), so the valve's lag does not leave the pump's ramps uncompensated.
      The valve command (22) is then limited to (24) as well; the demand before that limit is
      returned so that the governor can keep it inside the limits.
    - (12), forward Euler over Ts: ``x_hat += Ts [h (-A1 x_p' + Q + d_hat) + k1 (x - x_hat)]``,
      ``d_hat += Ts k2 (x - x_hat)`` with ``Q = Q_in,d`` (``observer_flow = demand``, the
      paper) or ``Q = k_p alpha + Q_v(x, x_v)`` the flow of the measured actuators through the
      nominal model (``observer_flow = measured``): an observer fed with the flow that actually
      enters cannot wind up when a command saturates (anti-windup by the "realizable input" of
      Hanus, Kinnaert and Henrotte, Automatica 23, 1987), and d_hat then holds only the true
      disturbance, which the governor's prediction may use (``prediction_disturbance:
      observer``).  At Table 2's gains the discrete error poles are a double pole at 0.9
      (continuous: e^{-100 Ts} = 0.905).
    - ``control_law = pid_ff``: the baseline :func:`pid_ff_law` instead (the governor's
      prediction, which calls this kernel, follows whichever law runs).
    """
    if cc.control_law == CONTROL_LAW_PID_FF:
        return pid_ff_law(state, feedback, reference, cc)
    ts = cc.ts
    pressure = feedback.pressure
    piston_velocity = feedback.piston_velocity
    h = capacitance(feedback.piston_position, cc.bulk_modulus, cc.area_cap, cc.dead_volume)
    reference_rate = (reference - state.reference_prev) * cc.inv_ts
    tracked = pressure
    if cc.tracking_weight != 1.0:
        tracked = state.observer_pressure + cc.tracking_weight * (
            pressure - state.observer_pressure
        )
    c1, k1, k2 = cc.c1, cc.k1, cc.k2
    if cc.hold_band > 0.0:
        closeness = abs(tracked - reference) / cc.hold_band
        if cc.hold_valve_band > 0.0:
            closeness = max(closeness, abs(feedback.spool_volts) / cc.hold_valve_band)
        if closeness < 1.0:
            ratio = cc.hold_gain_ratio + (1.0 - cc.hold_gain_ratio) * closeness
            c1 = c1 * ratio
            if cc.hold_observer != 0.0:
                k1, k2 = k1 * ratio, k2 * (ratio * ratio)
    if cc.load_compliance == 0.0:
        q_in = (
            cc.area_cap * piston_velocity
            - state.disturbance
            + (reference_rate - c1 * (tracked - reference)) / h
        )
    else:
        q_in = (
            cc.piston_share * cc.area_cap * piston_velocity
            - state.disturbance
            + (reference_rate - c1 * (tracked - reference)) * (1.0 / h + cc.load_compliance)
        )
    q_pump = cc.filter_b0 * q_in + state.allocator_z1
    z1_next = cc.filter_b1 * q_in - cc.filter_a1 * q_pump + state.allocator_z2
    z2_next = cc.filter_b2 * q_in - cc.filter_a2 * q_pump
    midrange = cc.allocator == ALLOCATOR_MIDRANGE
    if midrange:
        q_valve = q_in - q_pump
        u_alpha = q_pump * cc.inv_pump_flow_gain
    else:
        u_alpha = saturate(
            q_pump * cc.inv_pump_flow_gain,
            max(cc.u_alpha_min, state.u_alpha_prev + cc.du_alpha_step_min),
            min(cc.u_alpha_max, state.u_alpha_prev + cc.du_alpha_step_max),
        )
        q_pump = cc.pump_flow_gain * u_alpha
        q_valve = q_in - cc.pump_flow_gain * (
            feedback.swashplate_angle + cc.valve_lag * feedback.swashplate_rate
        )
    u_v_demand = valve_inversion(
        q_valve,
        pressure,
        cc.valve_flow_gain,
        cc.supply_pressure,
        cc.tank_pressure,
        cc.pressure_margin,
    )
    u_v = u_v_demand
    if not midrange:
        u_v = saturate(
            u_v_demand,
            max(cc.u_v_min, state.u_v_prev + cc.du_v_step_min),
            min(cc.u_v_max, state.u_v_prev + cc.du_v_step_max),
        )
    if cc.observer_flow == OBSERVER_DEMAND:
        q_observer = q_in
    elif cc.observer_flow == OBSERVER_MEASURED:
        q_observer = cc.pump_flow_gain * feedback.swashplate_angle + valve_flow(
            pressure, feedback.spool_volts, cc.valve_flow_gain, cc.supply_pressure, cc.tank_pressure
        )
    else:
        q_observer = cc.pump_flow_gain * feedback.swashplate_angle + valve_flow(
            pressure, u_v, cc.valve_flow_gain, cc.supply_pressure, cc.tank_pressure
        )
    error = pressure - state.observer_pressure
    x_hat_next = state.observer_pressure + ts * (
        h * (q_observer - cc.area_cap * piston_velocity + state.disturbance) + k1 * error
    )
    d_hat_next = state.disturbance + ts * k2 * error
    return (
        (u_alpha, u_v, q_in, q_pump, q_valve),
        u_v_demand,
        ControllerState(
            observer_pressure=x_hat_next,
            disturbance=d_hat_next,
            allocator_z1=z1_next,
            allocator_z2=z2_next,
            u_alpha_prev=u_alpha,
            u_v_prev=u_v,
            reference_prev=reference,
        ),
    )


@njit
def feedback_of(m: Measurement, cc: ControllerConstants) -> Feedback:
    """The control law's :class:`Feedback` from the sensors ``m`` (the spool to volts)."""
    return Feedback(
        m.pressure,
        m.piston_position,
        m.piston_velocity,
        m.swashplate_angle,
        m.swashplate_rate,
        m.valve_position / cc.valve_position_gain,
    )


@njit
def controller_step(
    state: ControllerState, m: Measurement, reference: float, cc: ControllerConstants
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """:func:`controller_law` on the sensors ``m``, as called once per control period.

    Returns the commands and flows in the order of :data:`KERNEL_OUTPUT` and the controller's
    state of step k+1 as computed, as plain tuples (numba gives a plain tuple to Python in a
    microsecond less than a record): :class:`PressureController` builds the records by name
    from them (the caller puts the commands it sends into ``u_alpha_prev``, ``u_v_prev``).
    """
    out, _demand, nxt = controller_law(state, feedback_of(m, cc), reference, cc)
    return out, nxt[:]


#: The order of the commands and flows the kernels return: u_alpha [rad], u_v [V], Q_in,d,
#: Q_p,d, Q_v,d [m^3/s] (the :class:`ControllerOutput` is built from it by name).
KERNEL_OUTPUT = ("u_alpha", "u_v", "q_in", "q_pump", "q_valve")
_OUTPUT_RECORD = record_builder(ControllerOutput, KERNEL_OUTPUT, "controller_step")
#: Where the commands sent and x_d^rev(k-1) stand in a ControllerState (found by name).
_U_ALPHA_PREV, _U_V_PREV, _REFERENCE_PREV = (
    ControllerState._fields.index(name) for name in ("u_alpha_prev", "u_v_prev", "reference_prev")
)


class PressureController:
    """The DOB pressure controller with its mid-range allocator.

    Parameters
    ----------
    params : ControllerParameters
        Gains, nominal model and constraints.

    Notes
    -----
    Every command it returns went through :func:`~hydro_press_control.command_guard.
    guard_command` (finite, inside (24), and with ``limit_command_rate`` inside (25) relative
    to the command sent last); ``state``'s ``u_alpha_prev``, ``u_v_prev`` are the commands
    sent.  Every measurement is checked by :class:`~hydro_press_control.plausibility.
    MeasurementCheck` before it reaches the observer.
    """

    def __init__(self, params: ControllerParameters) -> None:
        self.params = params
        self._cc = controller_constants(params)
        self._limits = params.limits
        #: The controller's state for the next step (``u_*_prev``: the commands sent last).
        self.state = ControllerState()
        self.initialized = False
        self.measurement_check = MeasurementCheck(params)
        #: Commands the guard changed, by reason.
        self.guard_counts = GuardCounts()
        #: The guard's flags of the latest command (0: sent as computed).
        self.guard_flags = 0
        #: Why the latest step's measurement was refused (None: it was used).
        self.refusal: str | None = None
        self._step = entry_point(controller_step, self.state, Measurement.zero(), 0.0, self._cc)

    def set_parameters(self, params: ControllerParameters) -> None:
        """Use new parameters from the next step on, keeping the controller state."""
        self.params = params
        self._cc = controller_constants(params)
        self._limits = params.limits
        self.measurement_check.set_parameters(params)

    @property
    def constants(self) -> ControllerConstants:
        """The kernels' record of the parameters in force."""
        return self._cc

    def reset(self, measurement: Measurement, reference: float | None = None) -> None:
        """Start at rest: observer at the measured pressure, d_hat = 0, allocator empty.

        ``reference`` (default: the measured pressure) becomes x_d^rev(k-1), so the first
        backward difference x_d' is zero.  A non-finite or implausible measurement, or a
        non-finite reference, initialises nothing (the controller stays uninitialised until a
        good one comes).  The commands sent last are kept (the actuators are where they are),
        so the command guard's rate limits hold across a restart.
        """
        start = measurement.pressure if reference is None else reference
        if implausibility(measurement, self.params) is not None or not math.isfinite(start):
            return
        self.state = ControllerState(
            observer_pressure=float(measurement.pressure),
            u_alpha_prev=self.state.u_alpha_prev,
            u_v_prev=self.state.u_v_prev,
            reference_prev=float(start),
        )
        self.measurement_check.reset(measurement)
        self.initialized = True

    def step(self, measurement: Measurement, reference: float) -> ControllerOutput:
        """Compute the commands of this step and advance the controller state.

        Bad input never reaches the actuators:

        - a non-finite or implausible measurement (:mod:`~hydro_press_control.plausibility`;
          the reason is in :attr:`refusal`) gives the safe state :meth:`safe_output` (towards
          zero supply flow) and leaves the observer and allocator state as it was;
        - a non-finite reference, or one outside the plausible pressure range, is replaced by
          the last valid one, x_d^rev(k-1), and control goes on;
        - the command passes the command guard (see the class notes).
        """
        if not self.initialized:
            self.reset(measurement)
        self.refusal = (
            self.measurement_check.check(measurement)
            if self.initialized
            else "no plausible measurement yet"
        )
        if self.refusal is not None:
            return self.safe_output()
        if reference_implausibility(reference, self.params) is not None:
            reference = self.state.reference_prev
        reference = float(reference)
        out, estimates = self._step(self.state, measurement, reference, self._cc)
        return self._send(_OUTPUT_RECORD(out), estimates, reference)

    def safe_output(self, dt: float | None = None) -> ControllerOutput:
        """The safe state :meth:`hold_output` through the command guard.

        With the rate limits enforced it is approached as fast as they allow over ``dt`` [s]
        since the command sent last (default: one period Ts).
        """
        state = self.state
        return self._send(self.hold_output(), state, state.reference_prev, dt)

    def _send(
        self,
        out: ControllerOutput,
        estimates: tuple[float, ...],
        reference: float,
        dt: float | None = None,
    ) -> ControllerOutput:
        """``out`` with its command guarded (relative to the commands sent last).

        The next state is ``estimates`` (a state's fields in the record's order: its observer
        and allocator fields are kept) with the guarded command and ``reference`` as
        x_d^rev(k-1).
        """
        guarded = guard_command(
            out.u_alpha,
            out.u_v,
            self.state.u_alpha_prev,
            self.state.u_v_prev,
            self.params.Ts if dt is None else dt,
            self._limits,
            self.params.limit_command_rate,
        )
        self.guard_flags = guarded.flags
        state = list(estimates)
        state[_U_ALPHA_PREV], state[_U_V_PREV] = guarded.u_alpha, guarded.u_v
        state[_REFERENCE_PREV] = reference
        self.state = tuple.__new__(ControllerState, state)
        if not guarded.flags:
            return out
        self.guard_counts.add(guarded.flags)
        return out._replace(u_alpha=guarded.u_alpha, u_v=guarded.u_v)

    def hold_output(self) -> ControllerOutput:
        """The safe state: valve centred, swashplate at zero flow; the press holds its pressure.

        No supply flow at all, whatever the (possibly stale) estimates say: a leaking press then
        loses pressure slowly, which is the safe direction, and nothing can drive it up.
        """
        return ControllerOutput(u_alpha=0.0, u_v=0.0, q_in=0.0, q_pump=0.0, q_valve=0.0)
