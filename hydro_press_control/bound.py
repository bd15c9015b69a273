"""The physical bound: the fastest admissible transition for the actuator limits (24)-(25).

For each setpoint change a linear program chooses the pump and valve command sequences
``u_alpha(k)``, ``u_v(k)`` that bring the load pressure into the settling band (2 % of the step)
soonest and hold it there, within the magnitude and rate limits (24)-(25), on the linearised
*nominal* model (the controller's parameter set, as the reference governor's prediction uses it):

    x'        = h_eff Q_in,                 h_eff = h(x_p0) / (1 + h(x_p0) A1^2 / k_load)
    Q_in      = k_p alpha + g_k x_v,        g_k = k_q k_x sqrt(Ps - x~(k))   (3), x_v > 0
    alpha''   = w_a^2 (u_alpha - alpha) - 2 zeta_a w_a alpha'          (5), (7)
    x_v''     = w_v^2 (u_v - x_v) - 2 zeta_v w_v x_v'                  (8), x_v in V

with the quasi-static piston of the governor's prediction (``load_stiffness``), ``h`` of (10)
at the piston position where the change starts, and the valve's orifice law (3) with its
pressure-dependent gain evaluated along a trajectory ``x~`` (``sqrt(x - Pt)`` for a spool open
to tank).  The actuators' velocity demand ``w / (2 zeta) (u - a)``, averaged over each step, is
kept inside the rate saturation S_R of (5), (8), so the linear actuator model holds where the LP
uses it.

The orifice gain is refined by sequential linear programming: the first LP takes ``g`` along a
straight line to the target at the valve's full flow; the optimal commands are then simulated
on the nonlinear nominal model (:func:`simulate_nominal`), ``g`` is evaluated again at each
step's midpoint along that trajectory, and the LP is solved again, until the nonlinear
trajectory agrees with the linear one (or stops getting closer).  The minimum settling step is
found by an exponential search and bisection over feasibility LPs; at that step an LP minimises
the L1 tracking error ``Ts sum |x(k) - x_d|`` (so the rise is also as fast as the limits allow).
The plan ends at rest, both actuators centred.  Solver: HiGHS through
:func:`scipy.optimize.linprog`.

The commands are then replayed, open loop, on the full nonlinear plant (:mod:`plant`, the plant's
parameter set) and the run is evaluated like a closed-loop run (:func:`metrics.compute_metrics`).
Each setpoint change is planned from the replayed plant's state at its start, without knowing
the next one; a change whose window is too short to settle and come to rest still ends it at
rest when another change follows (so the next plan does not start with the pump running
against the valve), and the profile's last change ends free.

What this is and is not:

- The plan is a **local optimum**, not a proven lower bound: sequential linear programming over
  the orifice gain finds a local optimum of the nonlinear nominal problem, and each change is
  planned on its own (a plan over the whole profile could be faster on a later change).
- :func:`reach_lower_bound` is a **true lower bound** of a narrower quantity: the earliest
  times from the change at which any command sequence inside (24)-(25) can bring the nominal
  model (``h_eff`` frozen, quasi-static piston, no leakage, linear actuators with
  ``zeta >= 1``) to 10 % and 90 % of the change (the metrics' t10, t90), by comparison with
  both commands pushed as fast as the limits allow.  It is reported beside each plan
  (``t10_lower_bound_s``, ``t90_lower_bound_s``); where the plan's t90 meets it, the plan is
  as fast to 90 % as anything can be on that model.  It does not bound the rise t90 - t10 (a
  loop that starts late can rise faster between the two) or a press unlike the model.

Units: SI (Pa, rad, V, s) unless a name says otherwise.  docs/bound.md explains the assumptions.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.optimize import linprog

from hydro_press_control.metrics import (
    DEFAULT_OPTIONS,
    PA_PER_BAR,
    MetricsOptions,
    SetpointChange,
    compute_metrics,
    find_setpoint_changes,
    step_metrics,
)
from hydro_press_control.model import actuator_acceleration, capacitance, valve_flow
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    PlantParameters,
    check_compatible,
    clamp_setpoint,
)
from hydro_press_control.plant import PressPlant
from hydro_press_control.profiles import SetpointProfile
from hydro_press_control.records import ConstraintLimits
from hydro_press_control.series import RunSeries

#: Nominal-model state layout of the LP: pressure, swashplate angle and rate, spool and rate.
ZX, ZA, ZDA, ZV, ZDV = range(5)
STATE_SIZE = 5

#: Scaling of the LP variables (pressure in bar, angle in mrad, spool in V, rate in 100 V/s).
_STATE_SCALE = np.array([1.0 / PA_PER_BAR, 1e3, 1e3, 1.0, 1e-2])
_INPUT_SCALE = np.array([1e3, 1.0])


#: HiGHS solvers tried in turn until one decides: interior point (with crossover; on these LPs
#: it needs 10-20 iterations where the simplex needs thousands), then the dual simplex.
_METHODS = ("highs-ipm", "highs-ds")


class BoundError(ValueError):
    """The bound cannot be computed (no setpoint change, an LP the solver cannot solve)."""


@dataclass(frozen=True)
class NominalModel:
    """The controller's nominal model as the LP and :func:`simulate_nominal` use it.

    Attributes
    ----------
    ts : float
        Control period Ts [s].
    pump_gain : float
        k_p [m^3/(s rad)].
    valve_gain : float
        k_q k_x [m^3/(s V sqrt(Pa))].
    supply_pressure, tank_pressure : float
        Ps, Pt [Pa].
    pressure_margin : float
        Least pressure drop [Pa] used in the derivative of the orifice law.
    omega_a, zeta_a, omega_v, zeta_v : float
        Swashplate and spool natural frequency [rad/s] and damping [-].
    area_cap, bulk_modulus, dead_volume : float
        A1 [m^2], beta_e [Pa], V01 [m^3].
    load_stiffness : float
        Stiffness of the quasi-static piston [N/m].
    limits : ConstraintLimits
        The constraints (24)-(25).
    """

    ts: float
    pump_gain: float
    valve_gain: float
    supply_pressure: float
    tank_pressure: float
    pressure_margin: float
    omega_a: float
    zeta_a: float
    omega_v: float
    zeta_v: float
    area_cap: float
    bulk_modulus: float
    dead_volume: float
    load_stiffness: float
    limits: ConstraintLimits

    @classmethod
    def from_parameters(
        cls, controller: ControllerParameters, governor: GovernorParameters
    ) -> NominalModel:
        """The nominal model of the controller's set and the governor's ``load_stiffness``."""
        return cls(
            ts=controller.Ts,
            pump_gain=controller.pump_flow_gain,
            valve_gain=controller.valve_flow_gain,
            supply_pressure=controller.supply_pressure,
            tank_pressure=controller.tank_pressure,
            pressure_margin=controller.pressure_margin,
            omega_a=controller.pump_natural_frequency,
            zeta_a=controller.pump_damping,
            omega_v=controller.valve_natural_frequency,
            zeta_v=controller.valve_damping,
            area_cap=controller.area_cap,
            bulk_modulus=controller.bulk_modulus,
            dead_volume=controller.dead_volume,
            load_stiffness=governor.load_stiffness,
            limits=controller.limits,
        )

    def effective_capacitance(self, piston_position: float) -> float:
        """h_eff = h(x_p) / (1 + h(x_p) A1^2 / k_load) [Pa/m^3]: (10) with the quasi-static load.

        With ``x_p' = (A1 / k_load) x'`` the piston takes ``A1^2 / k_load`` of volume per pascal,
        in parallel with the oil's compressibility ``1 / h``.
        """
        h = capacitance(piston_position, self.bulk_modulus, self.area_cap, self.dead_volume)
        return h / (1.0 + h * self.area_cap**2 / self.load_stiffness)


@dataclass(frozen=True)
class BoundOptions:
    """Settings of the bound's LPs.

    Attributes
    ----------
    tail_s : float
        Time [s] after the settling step within which the LP must also come to rest inside the
        band (actuators still and centred, commands zero) so that the zero commands after it
        hold the pressure (0.25 s: the rate-limited, lagging swashplate needs about 0.2 s to
        return from the angles the fast transitions use).
    max_settle_s : float
        Longest settling time [s] searched for (2 s); beyond it (or beyond the change's window)
        the LP only minimises the tracking error over the window.
    slp_iterations : int
        Most LP solutions along which the orifice gain is evaluated (6).
    slp_tolerance_pa : float
        See ``slp_tolerance_fraction``.
    slp_tolerance_fraction : float
        The refinement stops when the nonlinear nominal trajectory is within the larger of
        ``slp_tolerance_pa`` (0.05 bar) and this fraction of the step (0.1 %) of the LP's
        linear one, or when an iteration no longer shrinks that gap by 30 %.
    metrics : MetricsOptions
        Band (``settling_band``) and the rest of the metric definitions.
    """

    tail_s: float = 0.25
    max_settle_s: float = 2.0
    slp_iterations: int = 6
    slp_tolerance_pa: float = 5e3
    slp_tolerance_fraction: float = 1e-3
    metrics: MetricsOptions = DEFAULT_OPTIONS


DEFAULT_BOUND_OPTIONS = BoundOptions()


# -- the nominal model -------------------------------------------------------------------------


def orifice_gain(
    model: NominalModel, pressure: np.ndarray, spool: np.ndarray, rising: bool
) -> np.ndarray:
    """Valve flow per volt of spool, ``g = Q_v / x_v`` of (3) at ``pressure`` [m^3/(s V)].

    ``Q_v = k_q k_x x_v sqrt(Ps - x)`` for ``x_v > 0`` (to supply) and
    ``k_q k_x x_v sqrt(x - Pt)`` for ``x_v < 0`` (to tank), so ``Q_v = g(x, sign x_v) x_v``
    exactly.  With the spool (nearly) closed, within 0.1 % of its range, the side is the one the
    transition needs (supply when ``rising``).
    The drop is taken at least ``pressure_margin`` (the guard of (22)).
    """
    x = np.asarray(pressure, dtype=np.float64)
    v = np.asarray(spool, dtype=np.float64)
    # a spool within 0.1 % of its range counts as closed: the transition's side
    closed = np.abs(v) <= 1e-3 * max(model.limits.u_v_max, -model.limits.u_v_min)
    supply_side = np.where(closed, rising, v > 0)
    drop = np.where(supply_side, model.supply_pressure - x, x - model.tank_pressure)
    return model.valve_gain * np.sqrt(np.maximum(drop, model.pressure_margin))


def discretise(
    model: NominalModel, h_eff: float, gain: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of the nominal model with the orifice gain ``gain[k]``.

    Continuous model, state ``z = (x, alpha, alpha', x_v, x_v')``, input ``u = (u_alpha, u_v)``::

        x'      = h_eff (k_p alpha + g_k x_v)
        alpha'' = w_a^2 (u_alpha - alpha) - 2 zeta_a w_a alpha'
        x_v''   = w_v^2 (u_v - x_v) - 2 zeta_v w_v x_v'

    The pressure row feeds back into nothing, so over one step ``x(k+1) - x(k)`` is
    ``h_eff`` times the integrals of ``alpha`` and ``x_v``, which the (linear, time-invariant)
    actuators fix: the discrete matrices are affine in ``g_k``.  Two matrix exponentials of the
    augmented ``[[A, B], [0, 0]] Ts`` (for ``g = 0`` and ``g = 1``) give every step exactly.

    Returns
    -------
    tuple of ndarray
        ``A`` (n, 5, 5) and ``B`` (n, 5, 2), SI units: ``z(k+1) = A_k z(k) + B_k u(k)``.
    """
    wa2, wv2 = model.omega_a**2, model.omega_v**2
    m = np.zeros((2, 7, 7))
    m[:, ZX, ZA] = h_eff * model.pump_gain
    m[1, ZX, ZV] = h_eff
    m[:, ZA, ZDA] = 1.0
    m[:, ZDA, ZA] = -wa2
    m[:, ZDA, ZDA] = -2.0 * model.zeta_a * model.omega_a
    m[:, ZV, ZDV] = 1.0
    m[:, ZDV, ZV] = -wv2
    m[:, ZDV, ZDV] = -2.0 * model.zeta_v * model.omega_v
    m[:, ZDA, 5] = wa2
    m[:, ZDV, 6] = wv2
    e0 = scipy.linalg.expm(m[0] * model.ts)
    e1 = scipy.linalg.expm(m[1] * model.ts)
    g = np.asarray(gain, dtype=np.float64)[:, None, None]
    e = e0[None] + g * (e1 - e0)[None]
    return e[:, :5, :5], e[:, :5, 5:7]


def simulate_nominal(
    model: NominalModel,
    h_eff: float,
    z0: np.ndarray,
    u_alpha: np.ndarray,
    u_v: np.ndarray,
    substeps: int = 4,
) -> np.ndarray:
    """The nonlinear nominal model driven by the commands (RK4, ``substeps`` per Ts).

    The governor's prediction model: ``x' = h_eff (k_p alpha + Q_v(x, x_v))`` with (3) and the
    actuators (5), (8) with their saturations (the command limits of (24)-(25)).

    Returns
    -------
    ndarray
        States (len(u) + 1, 5), the first ``z0``.
    """
    lim = model.limits
    bw_a, vg_a = 2.0 * model.zeta_a * model.omega_a, model.omega_a / (2.0 * model.zeta_a)
    bw_v, vg_v = 2.0 * model.zeta_v * model.omega_v, model.omega_v / (2.0 * model.zeta_v)
    kp, kq, ps, pt = model.pump_gain, model.valve_gain, model.supply_pressure, model.tank_pressure

    def rhs(z: np.ndarray, ua: float, uv: float) -> np.ndarray:
        x, a, da, v, dv = z
        return np.array(
            [
                h_eff * (kp * a + valve_flow(x, v, kq, ps, pt)),
                da,
                actuator_acceleration(
                    a,
                    da,
                    ua,
                    bw_a,
                    vg_a,
                    lim.u_alpha_min,
                    lim.u_alpha_max,
                    lim.du_alpha_min,
                    lim.du_alpha_max,
                ),
                dv,
                actuator_acceleration(
                    v, dv, uv, bw_v, vg_v, lim.u_v_min, lim.u_v_max, lim.du_v_min, lim.du_v_max
                ),
            ]
        )

    out = np.empty((len(u_alpha) + 1, STATE_SIZE))
    z = np.asarray(z0, dtype=np.float64).copy()
    out[0] = z
    dt = model.ts / substeps
    for k, (ua, uv) in enumerate(zip(u_alpha.tolist(), u_v.tolist(), strict=True)):
        for _ in range(substeps):
            k1 = rhs(z, ua, uv)
            k2 = rhs(z + 0.5 * dt * k1, ua, uv)
            k3 = rhs(z + 0.5 * dt * k2, ua, uv)
            k4 = rhs(z + dt * k3, ua, uv)
            z = z + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out[k + 1] = z
    return out


def reach_lower_bound(
    model: NominalModel,
    h_eff: float,
    z0: np.ndarray,
    u_prev: np.ndarray,
    initial: float,
    target: float,
    levels: tuple[float, ...],
    steps: int,
    substeps: int = 8,
) -> tuple[float | None, ...]:
    """Earliest times [s] at which *any* admissible commands bring x to each level of a change.

    A true lower bound, by comparison, not an optimisation: both commands pushed towards the
    target as fast as (24)-(25) allow, ``u(k) = min(u(-1) + (k + 1) du_max Ts, u_max)``
    (rising; the mirror image falling), are the pointwise largest admissible sequences; linear
    actuators (5), (8) with ``zeta >= 1`` have a non-negative impulse response, so their
    swashplate angle and spool are the largest too at every instant; the orifice flow (3)
    grows with the spool, so by the comparison theorem for the scalar ODE
    ``x' = h_eff (k_p alpha + Q_v(x, x_v))`` their pressure is the highest of all at every
    instant, and no admissible command sequence reaches a level sooner.

    Assumptions (those of the LP's model): the nominal model with ``h_eff`` frozen and the
    quasi-static piston, no leakage or disturbance, actuators linear (their rate saturation
    S_R unreached; it can only slow them further if it is reached) from the state ``z0``, the
    commands of (24)-(25) starting from ``u_prev``.  Integrated by RK4 with ``substeps`` per
    Ts; the crossing is interpolated linearly between substeps.

    Parameters
    ----------
    levels : tuple of float
        Fractions of the change ``target - initial`` (the metrics' 0.1, 0.9 for t10, t90).
    steps : int
        Horizon [control periods]; a level not reached within it gives None.

    Returns
    -------
    tuple
        One time per level, from the change [s], or None (not reached, or ``zeta < 1``:
        an overshooting actuator's response is not monotone in its command, so no bound).
    """
    if model.zeta_a < 1.0 or model.zeta_v < 1.0:
        return tuple(None for _ in levels)
    lim = model.limits
    rising = target >= initial
    sign = 1.0 if rising else -1.0
    k = np.arange(1, steps + 1) * model.ts
    if rising:
        u_alpha = np.minimum(u_prev[0] + k * lim.du_alpha_max, lim.u_alpha_max)
        u_v = np.minimum(u_prev[1] + k * lim.du_v_max, lim.u_v_max)
    else:
        u_alpha = np.maximum(u_prev[0] + k * lim.du_alpha_min, lim.u_alpha_min)
        u_v = np.maximum(u_prev[1] + k * lim.du_v_min, lim.u_v_min)
    wa2, wv2 = model.omega_a**2, model.omega_v**2
    ba, bv = 2.0 * model.zeta_a * model.omega_a, 2.0 * model.zeta_v * model.omega_v
    kp, kq, ps, pt = model.pump_gain, model.valve_gain, model.supply_pressure, model.tank_pressure

    def rhs(z: np.ndarray, ua: float, uv: float) -> np.ndarray:
        x, a, da, v, dv = z
        return np.array(
            [
                h_eff * (kp * a + valve_flow(x, v, kq, ps, pt)),
                da,
                wa2 * (ua - a) - ba * da,
                dv,
                wv2 * (uv - v) - bv * dv,
            ]
        )

    goals = [initial + level * (target - initial) for level in levels]
    times: list[float | None] = [None] * len(levels)
    z = np.asarray(z0, dtype=np.float64).copy()
    for i, goal in enumerate(goals):
        if sign * (z[ZX] - goal) >= 0.0:
            times[i] = 0.0
    dt = model.ts / substeps
    t = 0.0
    for ua, uv in zip(u_alpha.tolist(), u_v.tolist(), strict=True):
        for _ in range(substeps):
            x_before = z[ZX]
            k1 = rhs(z, ua, uv)
            k2 = rhs(z + 0.5 * dt * k1, ua, uv)
            k3 = rhs(z + 0.5 * dt * k2, ua, uv)
            k4 = rhs(z + dt * k3, ua, uv)
            z = z + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            for i, goal in enumerate(goals):
                if times[i] is None and sign * (z[ZX] - goal) >= 0.0:
                    times[i] = t + dt * (goal - x_before) / (z[ZX] - x_before)
            t += dt
        if all(time_ is not None for time_ in times):
            break
    return tuple(times)


# -- the linear program ------------------------------------------------------------------------


@dataclass
class LpSolution:
    """One LP's answer: commands, the linear model's states, and the objective.

    ``u`` is (H, 2) [rad, V]; ``z`` is (H + 1, 5) with ``z[0]`` the start state; ``l1_pa_s`` the
    objective ``Ts sum |x(k) - x_d|`` [Pa s].
    """

    u: np.ndarray
    z: np.ndarray
    l1_pa_s: float


def _dynamics_equalities(
    a_s: np.ndarray,
    b_s: np.ndarray,
    zs0: np.ndarray,
    iu: np.ndarray,
    iz: np.ndarray,
    n_var: int,
) -> tuple[sp.csr_array, list[float]]:
    """The scaled dynamics as equality rows of :func:`solve_lp`'s LP.

    ``zs(k+1) - A_k zs(k) - B_k us(k) = 0`` (``+ A_0 zs0`` on the right for ``k = 0``), one
    row per state and step; ``iu``, ``iz`` are the columns of ``u(k)`` and ``z(k+1)``.
    """
    horizon = len(iz)
    n_z = STATE_SIZE * horizon
    rows, cols, vals = [], [], []
    r = np.arange(horizon)[:, None] * STATE_SIZE + np.arange(STATE_SIZE)[None, :]
    rows.append(r.ravel())
    cols.append(iz.ravel())
    vals.append(np.ones(n_z))
    rr = np.repeat(r[:, :, None], 2, axis=2)
    rows.append(rr.ravel())
    cols.append(np.repeat(iu[:, None, :], STATE_SIZE, axis=1).ravel())
    vals.append(-b_s.ravel())
    if horizon > 1:
        rr = np.repeat(r[1:, :, None], STATE_SIZE, axis=2)
        rows.append(rr.ravel())
        cols.append(np.repeat(iz[:-1, None, :], STATE_SIZE, axis=1).ravel())
        vals.append(-a_s[1:].ravel())
    b_eq_first = np.zeros((horizon, STATE_SIZE))
    b_eq_first[0] += a_s[0] @ zs0
    a_eq = sp.csr_array(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_z, n_var)
    )
    return a_eq, list(b_eq_first.ravel())


def solve_lp(
    model: NominalModel,
    dynamics: tuple[np.ndarray, np.ndarray],
    z0: np.ndarray,
    u_prev: np.ndarray,
    target: float,
    band: float | None,
    settle_step: int,
    horizon: int,
    *,
    rest_at_end: bool = True,
    l1: bool = True,
    time_limit_s: float = 60.0,
) -> LpSolution | None:
    """Minimise the L1 tracking error over ``horizon`` steps; None if infeasible.

    Constraints: the dynamics ``z(k+1) = A_k z(k) + B_k u(k)`` (``dynamics = (A, B)`` of
    :func:`discretise`, at least ``horizon`` steps); the magnitudes
    ``u_min <= u(k) <= u_max`` and rates ``du_min Ts <= u(k) - u(k-1) <= du_max Ts`` of
    (24)-(25) with ``u(-1) = u_prev``; the actuators' velocity demand over each step,
    ``w / (2 zeta) (u(k) - (a(k) + a(k+1)) / 2)``, within ``[du_min, du_max]`` (the linear
    region of S_R: a command ramp at the rate limit demands exactly the limit on average);
    ``|x(j) - target| <= band`` for ``settle_step <= j <= horizon`` (if ``band`` is given); and,
    with ``rest_at_end``, rest at the end with both actuators centred:
    ``alpha(H) = alpha'(H) = x_v(H) = x_v'(H) = 0`` and ``u(H-1) = 0``, so that the zero commands
    that follow hold the pressure (the nominal model has no leakage).  A rest with the pump's
    flow cancelled by the valve's would hold too, but only as long as the two gains are exactly
    known, and it throttles the pump's whole flow.

    ``l1=False`` solves for feasibility only (no objective, no slack variables);
    ``time_limit_s`` bounds each HiGHS run (a guard against a solver that does not end).
    """
    a_d, b_d = dynamics[0][:horizon], dynamics[1][:horizon]
    dz, du = _STATE_SCALE, _INPUT_SCALE
    a_s = a_d * dz[None, :, None] / dz[None, None, :]
    b_s = b_d * dz[None, :, None] / du[None, None, :]
    zs0 = np.asarray(z0) * dz
    lim = model.limits
    ts = model.ts
    n_u, n_z = 2 * horizon, STATE_SIZE * horizon
    iu = np.arange(horizon)[:, None] * 2 + np.arange(2)[None, :]  # u(k) columns
    iz = n_u + np.arange(horizon)[:, None] * STATE_SIZE + np.arange(STATE_SIZE)[None, :]
    ie = n_u + n_z + np.arange(horizon if l1 else 0)  # |x(k+1) - target| slacks
    n_var = n_u + n_z + len(ie)

    a_eq, b_eq = _dynamics_equalities(a_s, b_s, zs0, iu, iz, n_var)

    # inequalities: rates, velocity demand, |x - target| <= e
    rows, cols, vals, b_ub = [], [], [], []
    n_ub = 0

    def add(terms: list[tuple[np.ndarray, np.ndarray, np.ndarray]], rhs: np.ndarray) -> None:
        """Rows ``n_ub + local`` with entries ``(local rows, columns, values)`` <= ``rhs``."""
        nonlocal n_ub
        for local, cc, vv in terms:
            rows.append(n_ub + local)
            cols.append(cc)
            vals.append(vv)
        b_ub.append(rhs)
        n_ub += len(rhs)

    steps = np.arange(horizon)
    ones = np.ones(horizon)
    us_prev = np.asarray(u_prev) * du
    rate_lo = np.array([lim.du_alpha_min, lim.du_v_min]) * ts * du
    rate_hi = np.array([lim.du_alpha_max, lim.du_v_max]) * ts * du
    for j in range(2):
        # +-(u(k) - u(k-1)) within the rate limits; u(-1) = u_prev is a constant
        cur = iu[:, j]
        for sign, rhs in ((1.0, rate_hi[j]), (-1.0, -rate_lo[j])):
            b = np.full(horizon, rhs)
            b[0] += sign * us_prev[j]
            add([(steps, cur, sign * ones), (steps[1:], cur[:-1], -sign * ones[1:])], b)
    vg = np.array([model.omega_a / (2 * model.zeta_a), model.omega_v / (2 * model.zeta_v)])
    demand_hi = np.array([lim.du_alpha_max, lim.du_v_max])
    demand_lo = np.array([lim.du_alpha_min, lim.du_v_min])
    for j, pos in ((0, ZA), (1, ZV)):
        # vg (u(k) - (a(k) + a(k+1)) / 2) within [du_min, du_max]; a(0) is known
        cu = iu[:, j]
        su, sz = vg[j] / du[j], 0.5 * vg[j] / dz[pos]
        for sign, rhs in ((1.0, demand_hi[j]), (-1.0, -demand_lo[j])):
            b = np.full(horizon, rhs)
            b[0] += sign * 0.5 * vg[j] * z0[pos]
            add(
                [
                    (steps, cu, sign * su * ones),
                    (steps, iz[:, pos], -sign * sz * ones),
                    (steps[1:], iz[:-1, pos], -sign * sz * ones[1:]),
                ],
                b,
            )
    if l1:
        target_s = target * dz[ZX]
        add([(steps, iz[:, ZX], ones), (steps, ie, -ones)], np.full(horizon, target_s))
        add([(steps, iz[:, ZX], -ones), (steps, ie, -ones)], np.full(horizon, -target_s))
    a_ub = sp.csr_array(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_ub, n_var)
    )

    bounds = np.empty((n_var, 2))
    bounds[:, 0], bounds[:, 1] = -np.inf, np.inf
    bounds[iu[:, 0]] = (lim.u_alpha_min * du[0], lim.u_alpha_max * du[0])
    bounds[iu[:, 1]] = (lim.u_v_min * du[1], lim.u_v_max * du[1])
    bounds[ie] = (0.0, np.inf)
    if rest_at_end:  # both actuators still and centred, their commands zero
        bounds[iu[-1]] = 0.0
        bounds[iz[-1, ZA:]] = 0.0
    if band is not None:
        held = iz[max(settle_step, 1) - 1 :, ZX]  # x(j) for j >= settle_step
        bounds[held] = ((target - band) * dz[ZX], (target + band) * dz[ZX])
    objective = np.zeros(n_var)
    objective[ie] = ts
    b_ub_all, b_eq_all = np.concatenate(b_ub), np.asarray(b_eq)
    result = None
    for method in _METHODS:
        result = linprog(
            objective,
            A_ub=a_ub,
            b_ub=b_ub_all,
            A_eq=a_eq,
            b_eq=b_eq_all,
            bounds=bounds,
            method=method,
            options={"time_limit": time_limit_s},
        )
        if result.status in (0, 2):
            break
    assert result is not None
    if result.status == 2:  # infeasible
        return None
    if result.status != 0:
        # HiGHS ends undecided at times on a nearly infeasible LP (status 4, or out of time,
        # status 1): count it as infeasible, which can only make the bound slower
        if result.status in (1, 4):
            return None
        raise BoundError(f"HiGHS could not solve the bound's LP: {result.message}")
    x = result.x
    u = x[iu] / du
    z = np.vstack([z0, x[iz] / dz])
    return LpSolution(u=u, z=z, l1_pa_s=float(result.fun) / dz[ZX])


# -- one transition ----------------------------------------------------------------------------


@dataclass
class TransitionPlan:
    """The bound's commands for one setpoint change, with what the LPs found.

    Attributes
    ----------
    u : ndarray
        Commands (H, 2) [rad, V] from the change's first sample; hold the last ones afterwards.
    z_linear, z_nominal : ndarray
        The LP's linear-model states and the nonlinear nominal model's under ``u`` (H + 1, 5).
    settle_step : int or None
        First step from which the LP holds the band (None: not within the window).
    lp_solves, slp_iterations : int
        LPs solved; linearisations used.
    solve_s : float
        Wall time [s].
    """

    u: np.ndarray
    z_linear: np.ndarray
    z_nominal: np.ndarray
    settle_step: int | None
    lp_solves: int
    slp_iterations: int
    solve_s: float
    info: dict[str, Any] = field(default_factory=dict)


def _smallest_feasible(feasible: Any, start: int, lo: int, hi: int) -> int | None:
    """Smallest n in [lo, hi] with ``feasible(n)`` (monotone in n), searching out from ``start``.

    Steps of 1, 2, 4, ... away from ``start`` bracket the answer, then bisection; None if even
    ``hi`` is infeasible.
    """
    start = min(max(start, lo), hi)
    if feasible(start):
        good, bad, step = start, lo - 1, 1
        while good - step >= lo:
            if not feasible(good - step):
                bad = good - step
                break
            good -= step
            step *= 2
        else:
            if good > lo:
                if feasible(lo):
                    return lo
                bad = lo
    else:
        bad, step = start, 1
        while True:
            if bad >= hi:
                return None
            cand = min(bad + step, hi)
            if feasible(cand):
                good = cand
                break
            bad, step = cand, step * 2
    while good - bad > 1:
        mid = (good + bad) // 2
        if feasible(mid):
            good = mid
        else:
            bad = mid
    return good


def plan_transition(
    model: NominalModel,
    z0: np.ndarray,
    u_prev: np.ndarray,
    piston_position: float,
    initial: float,
    target: float,
    window: int,
    options: BoundOptions = DEFAULT_BOUND_OPTIONS,
    rest_at_end: bool = True,
) -> TransitionPlan:
    """The fastest admissible transition from state ``z0`` to ``target`` [Pa].

    Parameters
    ----------
    model : NominalModel
        Nominal model and limits.
    z0 : ndarray
        Start state (x [Pa], alpha [rad], alpha' [rad/s], x_v [V], x_v' [V/s]).
    u_prev : ndarray
        The commands of the step before (u_alpha [rad], u_v [V]) for the rate limits.
    piston_position : float
        x_p [m] for h(x_p).
    initial, target : float
        Setpoint before and after the change [Pa]; the band is ``settling_band |S|``.
    window : int
        Steps until the next change (the plan is at most this long).
    options : BoundOptions
        Tail, search range, refinement.
    rest_at_end : bool
        Another change follows: a plan that cannot settle within the window still ends it at
        rest, both actuators centred, if it can (the least tracking error under that
        condition); otherwise, and for the profile's last change, the window's end is free.
    """
    start_wall = time.perf_counter()
    h_eff = model.effective_capacitance(piston_position)
    band = options.metrics.settling_band * abs(target - initial)
    rising = target >= z0[ZX]
    tail = max(2, round(options.tail_s / model.ts))
    length = min(window, round(options.max_settle_s / model.ts) + tail)
    max_settle = length - tail
    solves = 0

    settle: int | None = None
    # first guess: the valve's full flow (its gain halfway; the pump's, rate-limited and
    # lagging, only without a valve), plus the valve's lag; the first orifice gains along a
    # straight line to the target at that flow
    lim = model.limits
    v_full = lim.u_v_max if rising else lim.u_v_min
    halfway = np.array([0.5 * (z0[ZX] + target)])
    full_flow = abs(float(orifice_gain(model, halfway, np.array([v_full]), rising)[0]) * v_full)
    if full_flow <= 0.0:
        full_flow = model.pump_gain * (lim.u_alpha_max if rising else -lim.u_alpha_min)
    ramp_steps = int(min(abs(target - z0[ZX]) / max(h_eff * full_flow, 1e-300) / model.ts, length))
    ramp_steps = max(1, ramp_steps)
    guess = ramp_steps + int(2.0 / model.omega_v / model.ts)
    fraction = np.minimum(np.arange(length + 1) / ramp_steps, 1.0)
    lin_x = z0[ZX] + fraction * (target - z0[ZX])
    lin_v = np.where(fraction < 1.0, v_full, 0.0)
    tolerance = max(
        options.slp_tolerance_pa, options.slp_tolerance_fraction * abs(target - initial)
    )
    last_gap = np.inf
    best: tuple[float, LpSolution, np.ndarray, int | None] | None = None
    iterations = 0
    while iterations < options.slp_iterations:
        iterations += 1
        # each step's orifice gain at its midpoint
        step_gain = orifice_gain(
            model, 0.5 * (lin_x[:-1] + lin_x[1:]), 0.5 * (lin_v[:-1] + lin_v[1:]), rising
        )
        dynamics = discretise(model, h_eff, step_gain)
        found: dict[int, LpSolution | None] = {}

        def feasible(
            n: int,
            dynamics: tuple[np.ndarray, np.ndarray] = dynamics,
            found: dict[int, LpSolution | None] = found,
        ) -> bool:
            nonlocal solves
            if n in found:
                return found[n] is not None
            solves += 1
            sol = solve_lp(model, dynamics, z0, u_prev, target, band, n, n + tail, l1=False)
            found[n] = sol
            return sol is not None

        settle = (
            _smallest_feasible(feasible, settle or guess, 1, max_settle)
            if max_settle >= 1
            else None
        )
        if settle is None:
            # no settling within the window: the least tracking error over it, ending at rest
            # when another change follows (the next plan starts from that state), else free
            solution = None
            for rest in (True, False) if rest_at_end else (False,):
                solves += 1
                solution = solve_lp(
                    model, dynamics, z0, u_prev, target, None, length, length, rest_at_end=rest
                )
                if solution is not None:
                    break
            if solution is None:
                raise BoundError("the bound's LP without band is infeasible (check the limits)")
        else:
            solves += 1
            solution = solve_lp(model, dynamics, z0, u_prev, target, band, settle, settle + tail)
            if solution is None:  # feasible without the objective, so only numerically
                solution = found[settle]
            assert solution is not None  # feasible() found it for this settle
        horizon = len(solution.u)
        nominal = simulate_nominal(model, h_eff, z0, solution.u[:, 0], solution.u[:, 1])
        gap = float(np.max(np.abs(nominal[:, ZX] - solution.z[:, ZX])))
        if best is None or gap < best[0]:
            best = (gap, solution, nominal, settle)
        if gap <= tolerance or gap > 0.7 * last_gap:
            break  # the nominal model does what the LP planned, or as near as it gets
        last_gap = gap
        lin_x = np.concatenate([nominal[:, ZX], np.full(length - horizon, nominal[-1, ZX])])
        lin_v = np.concatenate([nominal[:, ZV], np.full(length - horizon, nominal[-1, ZV])])
    assert best is not None
    gap, solution, nominal, settle = best  # the plan the nominal model follows most closely
    lower = reach_lower_bound(
        model,
        h_eff,
        z0,
        u_prev,
        initial,
        target,
        (options.metrics.rise_low, options.metrics.rise_high),
        length,
    )
    return TransitionPlan(
        u=solution.u,
        z_linear=solution.z,
        z_nominal=nominal,
        settle_step=settle,
        lp_solves=solves,
        slp_iterations=iterations,
        solve_s=time.perf_counter() - start_wall,
        info={
            "linear_vs_nominal_bar": gap / PA_PER_BAR,
            "l1_bar_s": solution.l1_pa_s / PA_PER_BAR,
            "band_bar": band / PA_PER_BAR,
            "t10_lower_bound_s": lower[0],
            "t90_lower_bound_s": lower[1],
        },
    )


# -- a whole profile ---------------------------------------------------------------------------


@dataclass
class BoundResult:
    """The bound for a profile: the replay on the full plant and one plan per change."""

    replay: RunSeries
    plans: list[TransitionPlan]
    changes: list[SetpointChange]
    nominal_pressure: np.ndarray
    wall_s: float
    options: BoundOptions = DEFAULT_BOUND_OPTIONS

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready metrics of the bound.

        The replay's metrics as ``hydro-press-sim --json`` prints them, the bound's details per
        setpoint change under ``transitions`` and a ``summary``.
        """
        metrics = compute_metrics(self.replay, options=self.options.metrics)
        transitions = []
        for change, plan, step in zip(self.changes, self.plans, metrics["steps"], strict=True):
            nominal = _nominal_step_metrics(self.replay, change, plan, self.options.metrics)
            transitions.append(
                {
                    **step,
                    "nominal_rise_time_s": nominal["rise_time_s"],
                    "nominal_settling_time_s": nominal["settling_time_s"],
                    "lp_settle_step": plan.settle_step,
                    "lp_solves": plan.lp_solves,
                    "slp_iterations": plan.slp_iterations,
                    "linear_vs_nominal_bar": plan.info["linear_vs_nominal_bar"],
                    "t10_lower_bound_s": _opt(plan.info["t10_lower_bound_s"]),
                    "t90_lower_bound_s": _opt(plan.info["t90_lower_bound_s"]),
                    "solve_s": plan.solve_s,
                }
            )
        rises = [t["rise_time_s"] for t in transitions if t["rise_time_s"] is not None]
        settles = [t["settling_time_s"] for t in transitions]
        metrics["transitions"] = transitions
        metrics["summary"] = {
            "transitions": len(transitions),
            "max_rise_time_s": max(rises) if rises else None,
            "sum_rise_time_s": sum(rises) if rises else None,
            "max_settling_time_s": (max(settles) if settles and None not in settles else None),
            "unsettled": sum(1 for s in settles if s is None),
            "lp_solves": sum(p.lp_solves for p in self.plans),
        }
        metrics["wall_s"] = self.wall_s
        return metrics


def _opt(value: float | None) -> float | None:
    """``value`` as a JSON float (None stays None)."""
    return None if value is None else float(value)


def _nominal_step_metrics(
    replay: RunSeries, change: SetpointChange, plan: TransitionPlan, options: MetricsOptions
) -> dict[str, Any]:
    """Rise and settling of the nonlinear nominal model under the plan (from the change on)."""
    p = plan.z_nominal[:, ZX]
    n = len(p)
    t = replay.t[change.start : change.start + n] - replay.t[change.start]
    n = len(t)
    setpoint = np.full(n + 1, change.final)
    setpoint[0] = change.initial
    pressure = np.concatenate([[change.initial], p[:n]])
    t = np.concatenate([[-replay.ts], t])
    series = RunSeries(
        ts=replay.ts,
        t=t,
        setpoint=setpoint,
        reference=setpoint,
        pressure=pressure,
        u_alpha=np.zeros(n + 1),
        u_v=np.zeros(n + 1),
        limits=replay.limits,
    )
    one = SetpointChange(1, 1, n + 1, change.initial, change.final)
    return step_metrics(series, one, options)


def compute_bound(
    profile: SetpointProfile,
    plant_params: PlantParameters | None = None,
    controller_params: ControllerParameters | None = None,
    governor_params: GovernorParameters | None = None,
    options: BoundOptions = DEFAULT_BOUND_OPTIONS,
) -> BoundResult:
    """The bound for every setpoint change of ``profile``, replayed on the full plant.

    The setpoint is clamped as the governor clamps it (the replay's ``setpoint`` is the clamped
    one, ``metadata["setpoint_requested"]`` the profile's); before the first change the commands
    hold the plant's start (zero); each change is planned from the replayed plant's measured
    state at its first sample, with the commands of the sample before for the rate limits;
    after a plan ends its last commands are held until the next change.

    Raises
    ------
    BoundError
        If the profile has no setpoint change, or an LP fails.
    """
    plant_params = plant_params or PlantParameters.default()
    controller_params = controller_params or ControllerParameters.default()
    governor_params = governor_params or GovernorParameters.default()
    check_compatible(plant_params, controller_params)
    start_wall = time.perf_counter()
    model = NominalModel.from_parameters(controller_params, governor_params)
    ts = controller_params.Ts
    n = round(profile.duration / ts) + 1
    t = np.arange(n) * ts
    raw = profile.values(t)
    low, high = governor_params.setpoint_min, governor_params.setpoint_max
    accepted = clamp_setpoint(np.asarray(raw, dtype=np.float64), low, high)
    changes = find_setpoint_changes(accepted, options.metrics)
    if not changes:
        raise BoundError(
            f"profile '{profile.name}' has no setpoint change (after clamping to "
            f"[{governor_params.setpoint_min:g}, {governor_params.setpoint_max:g}] "
            "Pa): there is no transition to bound"
        )
    kx = controller_params.valve_position_gain
    plant = PressPlant(plant_params)
    commands = np.zeros((n, 2))
    nominal_pressure = np.full(n, np.nan)
    measurements = []
    plans: list[TransitionPlan] = []
    starts = {c.start: c for c in changes}
    plan_u, plan_start = None, 0
    hold = np.zeros(2)
    for k in range(n):
        m = plant.measurement()
        measurements.append(m)
        if k in starts:
            change = starts[k]
            z0 = np.array(
                [
                    m.pressure,
                    m.swashplate_angle,
                    m.swashplate_rate,
                    m.valve_position / kx,
                    m.valve_velocity / kx,
                ]
            )
            u_prev = commands[k - 1] if k > 0 else np.zeros(2)
            plan = plan_transition(
                model,
                z0,
                u_prev,
                m.piston_position,
                change.initial,
                change.final,
                change.window_end - k,
                options,
                rest_at_end=change is not changes[-1],
            )
            plans.append(plan)
            plan_u, plan_start = plan.u, k
            hold = plan.u[-1]
            stop = min(n, k + len(plan.z_nominal))
            nominal_pressure[k:stop] = plan.z_nominal[: stop - k, ZX]
        if plan_u is not None and k - plan_start < len(plan_u):
            commands[k] = plan_u[k - plan_start]
        else:
            commands[k] = hold
        plant.step(float(commands[k, 0]), float(commands[k, 1]))
    table = np.array(measurements)
    replay = RunSeries(
        ts=ts,
        t=t,
        setpoint=accepted,
        reference=accepted,
        pressure=table[:, 0],
        u_alpha=commands[:, 0],
        u_v=commands[:, 1],
        limits=controller_params.limits,
        label="bound",
        piston_position=table[:, 1],
        piston_velocity=table[:, 2],
        swashplate_angle=table[:, 3],
        swashplate_rate=table[:, 4],
        valve_position=table[:, 5],
        valve_velocity=table[:, 6],
        metadata={
            "source": "physical bound (LP on the nominal model, replayed on the plant)",
            "profile": profile.to_dict(),
            "setpoint_requested": raw,
            "parameters": {
                "press_plant": plant_params.to_dict(),
                "pressure_controller": controller_params.to_dict(),
                "reference_governor": governor_params.to_dict(),
            },
        },
    )
    return BoundResult(
        replay=replay,
        plans=plans,
        changes=changes,
        nominal_pressure=nominal_pressure,
        wall_s=time.perf_counter() - start_wall,
        options=options,
    )


__all__ = [
    "BoundError",
    "BoundOptions",
    "BoundResult",
    "NominalModel",
    "compute_bound",
    "discretise",
    "orifice_gain",
    "plan_transition",
    "reach_lower_bound",
    "simulate_nominal",
    "solve_lp",
]
