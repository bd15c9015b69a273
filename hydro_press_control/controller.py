"""DOB pressure controller with mid-range allocation: the paper's (12), (16), (17), (21), (22).

The per-step computation is one numba kernel, :func:`controller_law`, which the node-facing
:class:`PressureController` calls and which the reference governor's prediction replicates
exactly by calling it too.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hydro_press_control._jit import njit
from hydro_press_control.command_guard import GuardCounts, guard_command
from hydro_press_control.model import capacitance, saturate, valve_flow
from hydro_press_control.parameters import ALLOCATORS, OBSERVER_FLOWS, ControllerParameters
from hydro_press_control.plant import Measurement
from hydro_press_control.plausibility import (
    MeasurementCheck,
    implausibility,
    reference_implausibility,
)
from hydro_press_control.topics import CONTROLLER_STATE_NAMES

# Controller state layout (topics.CONTROLLER_STATE_NAMES).
CS_X_HAT, CS_D_HAT, CS_Z1, CS_Z2, CS_U_ALPHA_PREV, CS_U_V_PREV, CS_REF_PREV = range(7)
CONTROLLER_STATE_SIZE = len(CONTROLLER_STATE_NAMES)

# Controller parameter array layout (see controller_parameter_array).
(
    CP_TS,
    CP_K1,
    CP_K2,
    CP_C1,
    CP_A1,
    CP_BETA,
    CP_V01,
    CP_KP,
    CP_KQKX,
    CP_PS,
    CP_PT,
    CP_MARGIN,
    CP_B0,
    CP_B1,
    CP_B2,
    CP_A1F,
    CP_A2F,
    CP_INV_TS,
    CP_INV_KP,
    CP_ALLOCATOR,
    CP_OBSERVER_FLOW,
    CP_UA_MIN,
    CP_UA_MAX,
    CP_DUA_MIN,
    CP_DUA_MAX,
    CP_UV_MIN,
    CP_UV_MAX,
    CP_DUV_MIN,
    CP_DUV_MAX,
    CP_VALVE_LAG,
) = range(30)
CONTROLLER_PARAMETER_SIZE = 30
#: ``allocator`` codes: the paper's mid-range split (17), the constraint-aware split.
ALLOCATOR_MIDRANGE, ALLOCATOR_CONSTRAINT_AWARE = 0.0, 1.0
#: ``observer_flow`` codes: (12) driven by Q_in,d (the paper) or by the measured actuators' flow.
OBSERVER_DEMAND, OBSERVER_MEASURED, OBSERVER_LIMITED = 0.0, 1.0, 2.0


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


def controller_parameter_array(p: ControllerParameters) -> np.ndarray:
    """The controller parameters in the kernel's ``CP_*`` layout."""
    arr = np.empty(CONTROLLER_PARAMETER_SIZE)
    arr[CP_TS] = p.Ts
    arr[CP_K1] = p.k1
    arr[CP_K2] = p.k2
    arr[CP_C1] = p.c1
    arr[CP_A1] = p.area_cap
    arr[CP_BETA] = p.bulk_modulus
    arr[CP_V01] = p.dead_volume
    arr[CP_KP] = p.pump_flow_gain
    arr[CP_KQKX] = p.valve_flow_gain
    arr[CP_PS] = p.supply_pressure
    arr[CP_PT] = p.tank_pressure
    arr[CP_MARGIN] = p.pressure_margin
    b0, b1, b2, a1, a2 = allocator_coefficients(p.T_da, p.zeta_da, p.Ts)
    arr[CP_B0], arr[CP_B1], arr[CP_B2], arr[CP_A1F], arr[CP_A2F] = b0, b1, b2, a1, a2
    arr[CP_INV_TS] = 1.0 / p.Ts
    arr[CP_INV_KP] = 1.0 / p.pump_flow_gain
    arr[CP_ALLOCATOR] = ALLOCATORS.index(p.allocator)
    arr[CP_OBSERVER_FLOW] = OBSERVER_FLOWS.index(p.observer_flow)
    # per-step rate limits (the constraint-aware allocator keeps its commands inside (24))
    arr[CP_UA_MIN], arr[CP_UA_MAX] = p.u_alpha_min, p.u_alpha_max
    arr[CP_DUA_MIN], arr[CP_DUA_MAX] = p.du_alpha_min * p.Ts, p.du_alpha_max * p.Ts
    arr[CP_UV_MIN], arr[CP_UV_MAX] = p.u_v_min, p.u_v_max
    arr[CP_DUV_MIN], arr[CP_DUV_MAX] = p.du_v_min * p.Ts, p.du_v_max * p.Ts
    arr[CP_VALVE_LAG] = 2.0 * p.valve_damping / p.valve_natural_frequency
    return arr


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


@njit
def controller_law(
    x_hat: float,
    d_hat: float,
    z1: float,
    z2: float,
    reference_prev: float,
    u_alpha_prev: float,
    u_v_prev: float,
    pressure: float,
    piston_position: float,
    piston_velocity: float,
    swashplate: float,
    swashplate_rate: float,
    spool_volts: float,
    reference: float,
    cp: np.ndarray,
) -> tuple[float, float, float, float, float, float, float, float, float, float]:
    """One control period as a pure function: commands, flows and the next state.

    Parameters
    ----------
    x_hat, d_hat : float
        Observer state: pressure estimate [Pa] and disturbance estimate [m^3/s].
    z1, z2 : float
        Allocator filter state [m^3/s].
    reference_prev : float
        x_d^rev(k-1) [Pa].
    u_alpha_prev, u_v_prev : float
        The previous step's commands [rad], [V] (the constraint-aware allocator's rate limits).
    pressure : float
        Measured load pressure x = P1 [Pa].
    piston_position, piston_velocity : float
        Measured x_p [m] and x_p' [m/s].
    swashplate, swashplate_rate, spool_volts : float
        Measured swashplate angle alpha [rad], its rate [rad/s] and the spool position
        x_v / k_x [V] (used by the constraint-aware allocator and the measured-flow observer;
        ignored by the paper's blocks).
    reference : float
        Revised reference x_d^rev(k) [Pa].
    cp : ndarray
        Controller parameters (``CP_*`` layout).

    Returns
    -------
    tuple of float
        ``(u_alpha [rad], u_v [V], Q_in,d, Q_p,d, Q_v,d [m^3/s], x_hat, d_hat, z1, z2,
        u_v demand [V])``: x_hat ... z2 for step k+1; the valve demand is u_v before the
        constraint-aware allocator's limits (= u_v for the mid-range allocator).

    Notes
    -----
    - (16), with ``a`` read as h(x_p) and x_d' the backward difference of the revised reference:
      ``Q_in,d = A1 x_p' - d_hat + (x_d' - c1 (x - x_d)) / h(x_p)``.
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
    """
    ts = cp[CP_TS]
    h = capacitance(piston_position, cp[CP_BETA], cp[CP_A1], cp[CP_V01])
    reference_rate = (reference - reference_prev) * cp[CP_INV_TS]
    q_in = (
        cp[CP_A1] * piston_velocity
        - d_hat
        + (reference_rate - cp[CP_C1] * (pressure - reference)) / h
    )
    q_pump = cp[CP_B0] * q_in + z1
    z1_next = cp[CP_B1] * q_in - cp[CP_A1F] * q_pump + z2
    z2_next = cp[CP_B2] * q_in - cp[CP_A2F] * q_pump
    if cp[CP_ALLOCATOR] == ALLOCATOR_MIDRANGE:
        q_valve = q_in - q_pump
        u_alpha = q_pump * cp[CP_INV_KP]
        u_v = valve_inversion(q_valve, pressure, cp[CP_KQKX], cp[CP_PS], cp[CP_PT], cp[CP_MARGIN])
        u_v_demand = u_v
    else:
        u_alpha = saturate(
            q_pump * cp[CP_INV_KP],
            max(cp[CP_UA_MIN], u_alpha_prev + cp[CP_DUA_MIN]),
            min(cp[CP_UA_MAX], u_alpha_prev + cp[CP_DUA_MAX]),
        )
        q_pump = cp[CP_KP] * u_alpha
        q_valve = q_in - cp[CP_KP] * (swashplate + cp[CP_VALVE_LAG] * swashplate_rate)
        u_v_demand = valve_inversion(
            q_valve, pressure, cp[CP_KQKX], cp[CP_PS], cp[CP_PT], cp[CP_MARGIN]
        )
        u_v = saturate(
            u_v_demand,
            max(cp[CP_UV_MIN], u_v_prev + cp[CP_DUV_MIN]),
            min(cp[CP_UV_MAX], u_v_prev + cp[CP_DUV_MAX]),
        )
    if cp[CP_OBSERVER_FLOW] == OBSERVER_DEMAND:
        q_observer = q_in
    elif cp[CP_OBSERVER_FLOW] == OBSERVER_MEASURED:
        q_observer = cp[CP_KP] * swashplate + valve_flow(
            pressure, spool_volts, cp[CP_KQKX], cp[CP_PS], cp[CP_PT]
        )
    else:
        q_observer = cp[CP_KP] * swashplate + valve_flow(
            pressure, u_v, cp[CP_KQKX], cp[CP_PS], cp[CP_PT]
        )
    error = pressure - x_hat
    x_hat_next = x_hat + ts * (
        h * (q_observer - cp[CP_A1] * piston_velocity + d_hat) + cp[CP_K1] * error
    )
    d_hat_next = d_hat + ts * cp[CP_K2] * error
    return (
        u_alpha,
        u_v,
        q_in,
        q_pump,
        q_valve,
        x_hat_next,
        d_hat_next,
        z1_next,
        z2_next,
        u_v_demand,
    )


@njit
def controller_step(
    cs: np.ndarray,
    pressure: float,
    piston_position: float,
    piston_velocity: float,
    swashplate: float,
    swashplate_rate: float,
    spool_volts: float,
    reference: float,
    cp: np.ndarray,
) -> tuple[float, float, float, float, float]:
    """:func:`controller_law` on the state array ``cs`` (``CS_*`` layout), updated in place.

    Returns ``(u_alpha [rad], u_v [V], Q_in,d, Q_p,d, Q_v,d [m^3/s])``.
    """
    out = controller_law(
        cs[CS_X_HAT],
        cs[CS_D_HAT],
        cs[CS_Z1],
        cs[CS_Z2],
        cs[CS_REF_PREV],
        cs[CS_U_ALPHA_PREV],
        cs[CS_U_V_PREV],
        pressure,
        piston_position,
        piston_velocity,
        swashplate,
        swashplate_rate,
        spool_volts,
        reference,
        cp,
    )
    cs[CS_X_HAT] = out[5]
    cs[CS_D_HAT] = out[6]
    cs[CS_Z1] = out[7]
    cs[CS_Z2] = out[8]
    cs[CS_U_ALPHA_PREV] = out[0]
    cs[CS_U_V_PREV] = out[1]
    cs[CS_REF_PREV] = reference
    return out[0], out[1], out[2], out[3], out[4]


class ControllerOutput(NamedTuple):
    """One step's commands and flows: u_alpha [rad], u_v [V], Q_in,d, Q_p,d, Q_v,d [m^3/s]."""

    u_alpha: float
    u_v: float
    q_in: float
    q_pump: float
    q_valve: float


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
        self._cp = controller_parameter_array(params)
        self._kx = params.valve_position_gain
        self._limits = params.limits
        self.state = np.zeros(CONTROLLER_STATE_SIZE)
        self.initialized = False
        self.measurement_check = MeasurementCheck(params)
        #: Commands the guard changed, by reason.
        self.guard_counts = GuardCounts()
        #: The guard's flags of the latest command (0: sent as computed).
        self.guard_flags = 0
        #: Why the latest step's measurement was refused (None: it was used).
        self.refusal: str | None = None

    def set_parameters(self, params: ControllerParameters) -> None:
        """Use new parameters from the next step on, keeping the controller state."""
        self.params = params
        self._cp = controller_parameter_array(params)
        self._kx = params.valve_position_gain
        self._limits = params.limits
        self.measurement_check.set_parameters(params)

    @property
    def parameter_array(self) -> np.ndarray:
        """The kernel's parameter array (read-only use)."""
        return self._cp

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
        sent = self.state[[CS_U_ALPHA_PREV, CS_U_V_PREV]].copy()
        self.state[:] = 0.0
        self.state[CS_X_HAT] = measurement.pressure
        self.state[CS_REF_PREV] = start
        self.state[[CS_U_ALPHA_PREV, CS_U_V_PREV]] = sent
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
            reference = float(self.state[CS_REF_PREV])
        sent = (float(self.state[CS_U_ALPHA_PREV]), float(self.state[CS_U_V_PREV]))
        out = controller_step(
            self.state,
            measurement.pressure,
            measurement.piston_position,
            measurement.piston_velocity,
            measurement.swashplate_angle,
            measurement.swashplate_rate,
            measurement.valve_position / self._kx,
            float(reference),
            self._cp,
        )
        return self._send(ControllerOutput._make(out), previous=sent)

    def safe_output(self, dt: float | None = None) -> ControllerOutput:
        """The safe state :meth:`hold_output` through the command guard.

        With the rate limits enforced it is approached as fast as they allow over ``dt`` [s]
        since the command sent last (default: one period Ts).
        """
        return self._send(self.hold_output(), dt)

    def _send(
        self,
        out: ControllerOutput,
        dt: float | None = None,
        previous: tuple[float, float] | None = None,
    ) -> ControllerOutput:
        """``out`` with its command guarded; the guarded command is recorded as sent.

        ``previous``: the commands sent last (default: the state's ``u_*_prev``).
        """
        state = self.state
        if previous is None:
            previous = (float(state[CS_U_ALPHA_PREV]), float(state[CS_U_V_PREV]))
        guarded = guard_command(
            out.u_alpha,
            out.u_v,
            previous[0],
            previous[1],
            self.params.Ts if dt is None else dt,
            self._limits,
            self.params.limit_command_rate,
        )
        self.guard_flags = guarded.flags
        state[CS_U_ALPHA_PREV] = guarded.u_alpha
        state[CS_U_V_PREV] = guarded.u_v
        if not guarded.flags:
            return out
        self.guard_counts.add(guarded.flags)
        return out._replace(u_alpha=guarded.u_alpha, u_v=guarded.u_v)

    def hold_output(self) -> ControllerOutput:
        """The safe state: valve centred, swashplate at zero flow; the press holds its pressure.

        No supply flow at all, whatever the (possibly stale) estimates say: a leaking press then
        loses pressure slowly, which is the safe direction, and nothing can drive it up.
        """
        return ControllerOutput(0.0, 0.0, 0.0, 0.0, 0.0)
