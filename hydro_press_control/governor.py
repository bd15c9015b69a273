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
import time
from typing import NamedTuple

import numpy as np

from hydro_press_control._jit import njit
from hydro_press_control.controller import (
    CONTROLLER_STATE_SIZE,
    CS_D_HAT,
    CS_REF_PREV,
    CS_U_ALPHA_PREV,
    CS_U_V_PREV,
    CS_X_HAT,
    CS_Z1,
    CS_Z2,
    controller_law,
    controller_parameter_array,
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
    ParameterError,
)
from hydro_press_control.plant import Measurement

# Prediction parameter array layout.
(
    GP_TS,
    GP_STEPS,
    GP_BW_A,
    GP_VG_A,
    GP_BW_V,
    GP_VG_V,
    GP_UA_MIN,
    GP_UA_MAX,
    GP_DUA_MIN,
    GP_DUA_MAX,
    GP_UV_MIN,
    GP_UV_MAX,
    GP_DUV_MIN,
    GP_DUV_MAX,
    GP_KP,
    GP_KQKX,
    GP_PS,
    GP_PT,
    GP_A1,
    GP_BETA,
    GP_V01,
    GP_STIFFNESS,
    GP_DISTURBANCE,
    GP_MARGIN_PUMP,
    GP_MARGIN_VALVE,
    GP_LEAKAGE,
) = range(26)
PREDICTION_PARAMETER_SIZE = 26
DISTURBANCE_ZERO, DISTURBANCE_OBSERVER, DISTURBANCE_FLOW_BALANCE = 0.0, 1.0, 2.0

# Relative slack on the constraint checks, so that a command exactly at a limit is admissible.
_SLACK = 1e-9
#: Stall detection: the reference counts as stalled when, for ``stall_time``, it has not closed
#: this fraction of its distance to the accepted setpoint ...
STALL_PROGRESS = 0.1
#: ... while that distance exceeds this [Pa] (0.01 bar).
STALL_TOLERANCE = 1.0e3


def prediction_parameter_array(g: GovernorParameters, c: ControllerParameters) -> np.ndarray:
    """Prediction parameters (``GP_*`` layout) from the governor's and controller's sets."""
    arr = np.empty(PREDICTION_PARAMETER_SIZE)
    arr[GP_TS] = c.Ts
    arr[GP_STEPS] = max(1, round(g.prediction_horizon / c.Ts))
    arr[GP_BW_A], arr[GP_VG_A] = actuator_gains(c.pump_natural_frequency, c.pump_damping)
    arr[GP_BW_V], arr[GP_VG_V] = actuator_gains(c.valve_natural_frequency, c.valve_damping)
    arr[GP_UA_MIN] = c.u_alpha_min
    arr[GP_UA_MAX] = c.u_alpha_max
    arr[GP_DUA_MIN] = c.du_alpha_min
    arr[GP_DUA_MAX] = c.du_alpha_max
    arr[GP_UV_MIN] = c.u_v_min
    arr[GP_UV_MAX] = c.u_v_max
    arr[GP_DUV_MIN] = c.du_v_min
    arr[GP_DUV_MAX] = c.du_v_max
    arr[GP_KP] = c.pump_flow_gain
    arr[GP_KQKX] = c.valve_flow_gain
    arr[GP_PS] = c.supply_pressure
    arr[GP_PT] = c.tank_pressure
    arr[GP_A1] = c.area_cap
    arr[GP_BETA] = c.bulk_modulus
    arr[GP_V01] = c.dead_volume
    arr[GP_STIFFNESS] = g.load_stiffness
    arr[GP_DISTURBANCE] = PREDICTION_DISTURBANCES.index(g.prediction_disturbance)
    pump, valve = uncertainty_factors(g, c)
    arr[GP_MARGIN_PUMP] = 1.0 / pump
    arr[GP_MARGIN_VALVE] = 1.0 / valve
    if c.allocator == "constraint_aware":
        # the allocator limits the pump's command to (24) itself, on every press, and the valve
        # makes up the shortfall: only the valve's demand needs the margin
        arr[GP_MARGIN_PUMP] = 1.0
    arr[GP_LEAKAGE] = g.uncertainty_leakage
    return arr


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


@njit
def _prediction_derivatives(
    p: float,
    alpha: float,
    alpha_rate: float,
    spool: float,
    spool_rate: float,
    u_alpha: float,
    u_v: float,
    h_eff: float,
    disturbance: float,
    p0: float,
    gp: np.ndarray,
) -> tuple[float, float, float, float, float]:
    """Right-hand side of the prediction model: (11) with quasi-static piston, (5), (8).

    The disturbance is ``d`` less the declared leakage's growth above the current pressure
    ``p0``, ``uncertainty_leakage * max(p - p0, 0)`` (d_hat holds the leakage at p0 already).
    """
    if p > p0:
        disturbance -= gp[GP_LEAKAGE] * (p - p0)
    q_in = supply_flow(p, alpha, spool, gp[GP_KP], gp[GP_KQKX], gp[GP_PS], gp[GP_PT])
    a_alpha = actuator_acceleration(
        alpha,
        alpha_rate,
        u_alpha,
        gp[GP_BW_A],
        gp[GP_VG_A],
        gp[GP_UA_MIN],
        gp[GP_UA_MAX],
        gp[GP_DUA_MIN],
        gp[GP_DUA_MAX],
    )
    a_spool = actuator_acceleration(
        spool,
        spool_rate,
        u_v,
        gp[GP_BW_V],
        gp[GP_VG_V],
        gp[GP_UV_MIN],
        gp[GP_UV_MAX],
        gp[GP_DUV_MIN],
        gp[GP_DUV_MAX],
    )
    return h_eff * (q_in + disturbance), alpha_rate, a_alpha, spool_rate, a_spool


@njit
def prediction_is_feasible(
    reference: float,
    cs0: np.ndarray,
    pressure: float,
    piston_position: float,
    piston_velocity: float,
    alpha: float,
    alpha_rate: float,
    spool_volts: float,
    spool_rate_volts: float,
    cp: np.ndarray,
    gp: np.ndarray,
) -> bool:
    """Whether holding ``reference`` over the horizon meets the constraints (24)-(25).

    Simulates ``GP_STEPS`` control periods from the current state: at each step the controller
    kernel computes the commands from the predicted pressure (the first step is exactly this
    step's real command), the commands are checked against (24)-(25), and the prediction model
    is advanced by one RK4 step of Ts with the commands held.  Returns at the first violation.

    ``cs0`` (the controller state, ``CS_*`` layout) is not modified.
    """
    ts = gp[GP_TS]
    n_steps = int(gp[GP_STEPS])
    # the constraints (24)-(25), tightened by the declared uncertainty (the actuator models keep
    # the full ones)
    margin = gp[GP_MARGIN_PUMP]
    ua_lo, ua_hi = gp[GP_UA_MIN] * margin, gp[GP_UA_MAX] * margin
    dua_lo, dua_hi = gp[GP_DUA_MIN] * ts * margin, gp[GP_DUA_MAX] * ts * margin
    margin = gp[GP_MARGIN_VALVE]
    uv_lo, uv_hi = gp[GP_UV_MIN] * margin, gp[GP_UV_MAX] * margin
    duv_lo, duv_hi = gp[GP_DUV_MIN] * ts * margin, gp[GP_DUV_MAX] * ts * margin
    slack_a = _SLACK * (ua_hi - ua_lo)
    slack_v = _SLACK * (uv_hi - uv_lo)
    h = capacitance(piston_position, gp[GP_BETA], gp[GP_A1], gp[GP_V01])
    compliance = gp[GP_A1] / gp[GP_STIFFNESS]
    h_eff = h / (1.0 + h * gp[GP_A1] * compliance)
    disturbance = 0.0
    if gp[GP_DISTURBANCE] == DISTURBANCE_OBSERVER:
        disturbance = cs0[CS_D_HAT]
    elif gp[GP_DISTURBANCE] == DISTURBANCE_FLOW_BALANCE:
        # d_hat lumps the actuators' flow error Q_in - Q_in,d(k-1) with d; remove it
        q_actual = supply_flow(
            pressure, alpha, spool_volts, gp[GP_KP], gp[GP_KQKX], gp[GP_PS], gp[GP_PT]
        )
        q_commanded = gp[GP_KP] * cs0[CS_U_ALPHA_PREV] + valve_flow(
            pressure, cs0[CS_U_V_PREV], gp[GP_KQKX], gp[GP_PS], gp[GP_PT]
        )
        disturbance = cs0[CS_D_HAT] - (q_actual - q_commanded)
    u_alpha_prev = cs0[CS_U_ALPHA_PREV]
    u_v_prev = cs0[CS_U_V_PREV]
    p, al, dal, xv, dxv = pressure, alpha, alpha_rate, spool_volts, spool_rate_volts
    vp = piston_velocity
    x_hat, d_hat, z1, z2 = cs0[CS_X_HAT], cs0[CS_D_HAT], cs0[CS_Z1], cs0[CS_Z2]
    reference_prev = cs0[CS_REF_PREV]
    for _ in range(n_steps):
        (u_alpha, u_v, _q_in, _q_pump, _q_valve, x_hat, d_hat, z1, z2, u_v_demand) = controller_law(
            x_hat,
            d_hat,
            z1,
            z2,
            reference_prev,
            u_alpha_prev,
            u_v_prev,
            p,
            piston_position,
            vp,
            al,
            dal,
            xv,
            reference,
            cp,
        )
        reference_prev = reference
        du_alpha = u_alpha - u_alpha_prev
        # the valve's demand (= u_v for the mid-range allocator; before the constraint-aware
        # allocator's limits otherwise): the reference must not ask the valve for more
        du_v = u_v_demand - u_v_prev
        if (
            u_alpha > ua_hi + slack_a
            or u_alpha < ua_lo - slack_a
            or du_alpha > dua_hi + slack_a
            or du_alpha < dua_lo - slack_a
            or u_v_demand > uv_hi + slack_v
            or u_v_demand < uv_lo - slack_v
            or du_v > duv_hi + slack_v
            or du_v < duv_lo - slack_v
        ):
            return False
        u_alpha_prev = u_alpha
        u_v_prev = u_v
        k0 = _prediction_derivatives(
            p, al, dal, xv, dxv, u_alpha, u_v, h_eff, disturbance, pressure, gp
        )
        hs = 0.5 * ts
        k1 = _prediction_derivatives(
            p + hs * k0[0],
            al + hs * k0[1],
            dal + hs * k0[2],
            xv + hs * k0[3],
            dxv + hs * k0[4],
            u_alpha,
            u_v,
            h_eff,
            disturbance,
            pressure,
            gp,
        )
        k2 = _prediction_derivatives(
            p + hs * k1[0],
            al + hs * k1[1],
            dal + hs * k1[2],
            xv + hs * k1[3],
            dxv + hs * k1[4],
            u_alpha,
            u_v,
            h_eff,
            disturbance,
            pressure,
            gp,
        )
        k3 = _prediction_derivatives(
            p + ts * k2[0],
            al + ts * k2[1],
            dal + ts * k2[2],
            xv + ts * k2[3],
            dxv + ts * k2[4],
            u_alpha,
            u_v,
            h_eff,
            disturbance,
            pressure,
            gp,
        )
        w = ts / 6.0
        p += w * (k0[0] + 2.0 * k1[0] + 2.0 * k2[0] + k3[0])
        al += w * (k0[1] + 2.0 * k1[1] + 2.0 * k2[1] + k3[1])
        dal += w * (k0[2] + 2.0 * k1[2] + 2.0 * k2[2] + k3[2])
        xv += w * (k0[3] + 2.0 * k1[3] + 2.0 * k2[3] + k3[3])
        dxv += w * (k0[4] + 2.0 * k1[4] + 2.0 * k2[4] + k3[4])
        # quasi-static piston: x_p' = (A1 / k_load) x', from the pressure rate at the new state
        q_in = supply_flow(p, al, xv, gp[GP_KP], gp[GP_KQKX], gp[GP_PS], gp[GP_PT])
        vp = compliance * h_eff * (q_in + disturbance)
    return True


@njit
def bisect_alpha(
    target: float,
    previous: float,
    cs0: np.ndarray,
    pressure: float,
    piston_position: float,
    piston_velocity: float,
    alpha: float,
    alpha_rate: float,
    spool_volts: float,
    spool_rate_volts: float,
    cp: np.ndarray,
    gp: np.ndarray,
    iterations: int,
) -> tuple[float, int, bool, bool]:
    """Largest admissible alpha_k of (23) found by bisection on [0, 1] (Figure 2).

    Tries alpha_k = 1 first; if its prediction violates a constraint, halves the interval
    ``iterations`` times keeping the largest feasible value found.  If no alpha_k > 0 is feasible
    the reference is held (alpha_k = 0) and holding itself is checked.

    A non-finite input (state or measurement) cannot be predicted from: the reference is held
    and the step reported as infeasible.

    Returns
    -------
    tuple
        ``(alpha_k, predictions run, violation foreseen at alpha_k = 1, holding infeasible)``.
    """
    total = (
        pressure
        + piston_position
        + piston_velocity
        + alpha
        + alpha_rate
        + spool_volts
        + spool_rate_volts
        + target
        + previous
    )
    for i in range(cs0.shape[0]):
        total += cs0[i]
    if not math.isfinite(total):
        return 0.0, 0, True, True
    if prediction_is_feasible(
        target,
        cs0,
        pressure,
        piston_position,
        piston_velocity,
        alpha,
        alpha_rate,
        spool_volts,
        spool_rate_volts,
        cp,
        gp,
    ):
        return 1.0, 1, False, False
    if target == previous:  # every alpha_k gives the same reference: holding is infeasible
        return 0.0, 1, True, True
    lo, hi = 0.0, 1.0
    runs = 1
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        runs += 1
        if prediction_is_feasible(
            previous + mid * (target - previous),
            cs0,
            pressure,
            piston_position,
            piston_velocity,
            alpha,
            alpha_rate,
            spool_volts,
            spool_rate_volts,
            cp,
            gp,
        ):
            lo = mid
        else:
            hi = mid
    hold_infeasible = False
    if lo == 0.0:
        runs += 1
        hold_infeasible = not prediction_is_feasible(
            previous,
            cs0,
            pressure,
            piston_position,
            piston_velocity,
            alpha,
            alpha_rate,
            spool_volts,
            spool_rate_volts,
            cp,
            gp,
        )
    return lo, runs, True, hold_infeasible


class GovernorOutput(NamedTuple):
    """One governor step.

    Attributes
    ----------
    reference : float
        Revised reference x_d^rev(k) [Pa] for the controller.
    alpha : float
        alpha_k of (23) (1 for the modes without a prediction).
    filtered_setpoint : float
        x_df [Pa]: the RG's input (the filtered or rate-limited setpoint).
    violation_foreseen : bool
        The prediction at alpha_k = 1 violated a constraint.
    hold_infeasible : bool
        Not even holding the previous reference was feasible.
    iterations : int
        Predictions run.
    compute_time : float
        Wall time of the step [s].
    setpoint_rejected : bool
        The setpoint was not finite and the last valid one was used.
    setpoint_clamped : bool
        The setpoint was outside [setpoint_min, setpoint_max] and was clamped.
    stalled : bool
        For more than ``stall_time`` the reference has not closed ``STALL_PROGRESS`` (10 %) of
        its distance to the accepted setpoint, which is more than ``STALL_TOLERANCE`` away.
    """

    reference: float
    alpha: float
    filtered_setpoint: float
    violation_foreseen: bool
    hold_infeasible: bool
    iterations: int
    compute_time: float
    setpoint_rejected: bool = False
    setpoint_clamped: bool = False
    stalled: bool = False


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
        self._configure(params, controller_params)
        self.reset(0.0)
        if mode is not None:
            self.mode = mode

    def _configure(
        self, params: GovernorParameters, controller_params: ControllerParameters
    ) -> None:
        self.params = params
        self.controller_params = controller_params
        self._cp = controller_parameter_array(controller_params)
        self._gp = prediction_parameter_array(params, controller_params)
        self._kx = controller_params.valve_position_gain
        self._iterations = params.bisection_iterations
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
        """The active mode: smooth, nominal, lowpass or none."""
        return self._mode

    @mode.setter
    def mode(self, mode: str) -> None:
        if mode not in GOVERNOR_MODES:
            raise ParameterError(
                f"reference_governor.mode = {mode!r} must be one of {', '.join(GOVERNOR_MODES)}"
            )
        if mode != self._mode:
            # bumpless: the new mode starts from the reference in force
            self._filtered = self._reference
            self._alpha_prev = 1.0
        self._mode = mode

    def reset(self, pressure: float) -> None:
        """Hold ``pressure`` [Pa] until a setpoint arrives (a non-finite one is ignored)."""
        if not math.isfinite(pressure):
            return
        self._setpoint = float(pressure)
        self._filtered = float(pressure)
        self._reference = float(pressure)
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
        clamped = min(max(setpoint, self.params.setpoint_min), self.params.setpoint_max)
        self._setpoint = clamped
        return clamped, False, clamped != setpoint

    def step(
        self, setpoint: float, measurement: Measurement, controller_state: np.ndarray
    ) -> GovernorOutput:
        """Revise the operator's ``setpoint`` [Pa] for this step.

        Parameters
        ----------
        setpoint : float
            x_d(k) [Pa]; a non-finite value is ignored (the last valid one is used), one outside
            ``[setpoint_min, setpoint_max]`` is clamped.
        measurement : Measurement
            The plant's state at step k.
        controller_state : ndarray
            The controller's state for step k (``topics.CONTROLLER_STATE_NAMES``).
        """
        start = time.perf_counter()
        x_d, rejected, clamped = self._accept_setpoint(float(setpoint))
        mode = self._mode
        alpha, runs, foreseen, hold_infeasible = 1.0, 0, False, False
        if mode == "none":
            self._filtered = x_d
            reference = x_d
        elif mode == "lowpass":
            self._filtered += self._lowpass_gain * (x_d - self._filtered)
            reference = self._filtered
        else:
            if mode == "nominal":
                self._filtered += self._lowpass_gain * (x_d - self._filtered)
            else:
                bound = max(self._alpha_prev, self.params.rate_bound_floor) * self.params.rate_bound
                rate = min(max(self._limiter_gain * (x_d - self._filtered), -bound), bound)
                self._filtered += self.controller_params.Ts * rate
            previous = self._reference
            kx = self._kx
            # a non-finite measurement or state holds the last admissible reference (alpha = 0)
            alpha, runs, foreseen, hold_infeasible = bisect_alpha(
                self._filtered,
                previous,
                controller_state,
                measurement.pressure,
                measurement.piston_position,
                measurement.piston_velocity,
                measurement.swashplate_angle,
                measurement.swashplate_rate,
                measurement.valve_position / kx,
                measurement.valve_velocity / kx,
                self._cp,
                self._gp,
                self._iterations,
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
        return GovernorOutput(
            reference,
            alpha,
            self._filtered,
            foreseen,
            hold_infeasible,
            runs,
            time.perf_counter() - start,
            rejected,
            clamped,
            self._idle_steps >= self._stall_steps,
        )


def warm_up() -> None:
    """Compile (or load from numba's cache) the governor's and controller's kernels now.

    The first call of a numba kernel compiles it; calling this at start-up keeps that time out
    of the first control step.
    """
    controller = ControllerParameters.default()
    governor = ReferenceGovernor(GovernorParameters.default(), controller, mode="nominal")
    state = np.zeros(CONTROLLER_STATE_SIZE)
    state[0] = state[6] = 1e6
    governor.reset(1e6)
    governor.step(1.1e6, Measurement(1e6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), state)


def make_governor(
    params: GovernorParameters, controller_params: ControllerParameters, mode: str | None = None
) -> ReferenceGovernor:
    """The governor for ``params`` (``mode`` overrides ``params.mode``)."""
    return ReferenceGovernor(params, controller_params, mode=mode)
