"""Model blocks shared by the plant, the controller and the governor's prediction.

Each block is written once, as a numba kernel over floats (see :mod:`hydro_press_control._jit`):
the simulated press (:mod:`plant`) and the governor's prediction (:mod:`governor`) call the same
saturation, actuator, flow and capacitance functions, with their own parameters.

Sign convention (used everywhere in the package): the load pressure obeys

    x' = h(x_p) [Q_in - A1 x_p' + d]

with the lumped disturbance flow ``d`` [m^3/s] *added* to the supply flow; the paper's (11) writes
``-d`` but its observer (12) and flow law (16) use ``+d_hat`` and ``-d_hat``, which is this
convention.  The observer error then obeys s^2 + k1 s + k2 h = 0.
"""

from __future__ import annotations

import math

import numpy as np

from hydro_press_control._jit import njit

#: Gauge pressure at which the oil cavitates (absolute zero, about -1 atm gauge) [Pa].
CAVITATION_PRESSURE = -1.0e5

# Plant state layout, the paper's x = [x_p, x_p', P1, alpha, alpha', x_v, x_v'] of (9).
X_P, V_P, P1, ALPHA, ALPHA_RATE, X_V, V_V = range(7)
PLANT_STATE_SIZE = 7

# Plant parameter array layout (see plant.plant_parameter_array).
(
    PP_MASS,
    PP_A1,
    PP_A2,
    PP_P2,
    PP_PS,
    PP_PT,
    PP_CT,
    PP_BETA,
    PP_V01,
    PP_KP,
    PP_KQ,
    PP_KX,
    PP_BW_A,
    PP_VG_A,
    PP_BW_V,
    PP_VG_V,
    PP_ALPHA_MAX,
    PP_ALPHA_RATE_MAX,
    PP_XV_MAX,
    PP_XV_RATE_MAX,
    PP_K_CONTACT,
    PP_C_CONTACT,
    PP_GRAVITY,
    PP_P_RELIEF,
    PP_K_RELIEF,
    PP_INV_MASS,
) = range(26)
PLANT_PARAMETER_SIZE = 26


@njit
def saturate(value: float, lower: float, upper: float) -> float:
    """Magnitude saturation S_M of (6), with separate lower and upper bounds."""
    if value > upper:
        return upper
    if value < lower:
        return lower
    return value


@njit
def actuator_acceleration(
    position: float,
    velocity: float,
    command: float,
    bandwidth: float,
    velocity_gain: float,
    position_min: float,
    position_max: float,
    rate_min: float,
    rate_max: float,
) -> float:
    """Second derivative of a rate- and magnitude-limited second-order actuator, (5) and (8).

    ``a'' = 2 zeta omega [S_R(omega^2 / (2 zeta omega) (S_M(u) - a)) - a']``: the velocity demand
    is limited to ``[rate_min, rate_max]`` and the command to ``[position_min, position_max]``.
    In the linear region this is the transfer function (7).  (8) writes ``- x_v`` in the last
    term where (9) has the spool velocity ``x_7``; (9) is right and used here.

    ``bandwidth`` is 2 zeta omega [1/s] and ``velocity_gain`` omega / (2 zeta) [1/s] (see
    :func:`actuator_gains`).  Units follow the arguments: rad and rad/s for the swashplate; m and
    m/s (plant) or V and V/s (the governor's prediction) for the spool.
    """
    demand = velocity_gain * (saturate(command, position_min, position_max) - position)
    return bandwidth * (saturate(demand, rate_min, rate_max) - velocity)


def actuator_gains(omega: float, zeta: float) -> tuple[float, float]:
    """``(2 zeta omega, omega / (2 zeta))`` for :func:`actuator_acceleration` [1/s]."""
    return 2.0 * zeta * omega, omega / (2.0 * zeta)


@njit
def signed_sqrt(value: float) -> float:
    """``sign(value) sqrt(|value|)``: the orifice law, also for a reversed pressure drop."""
    if value >= 0.0:
        return math.sqrt(value)
    return -math.sqrt(-value)


@njit
def valve_flow(
    pressure: float, spool: float, flow_gain: float, supply_pressure: float, tank_pressure: float
) -> float:
    """Valve flow into the cap side, Q_in,v of (3) with s_g of (4) [m^3/s].

    ``k_q x_v [s_g(x_v) sqrt(Ps - P1) + s_g(-x_v) sqrt(P1 - Pt)]``; a reversed drop
    (``P1 > Ps`` with the valve open to supply) reverses the flow instead of taking the root of a
    negative number.
    """
    if spool >= 0.0:
        return flow_gain * spool * signed_sqrt(supply_pressure - pressure)
    return flow_gain * spool * signed_sqrt(pressure - tank_pressure)


@njit
def supply_flow(
    pressure: float,
    swashplate: float,
    spool: float,
    pump_gain: float,
    valve_gain: float,
    supply_pressure: float,
    tank_pressure: float,
) -> float:
    """Total supply flow Q_in = k_p alpha + Q_in,v of (3) and (10) [m^3/s]."""
    return pump_gain * swashplate + valve_flow(
        pressure, spool, valve_gain, supply_pressure, tank_pressure
    )


@njit
def capacitance(
    piston_position: float, bulk_modulus: float, area_cap: float, dead_volume: float
) -> float:
    """Hydraulic capacitance factor h(x_p) = beta_e / (A1 x_p + V01) of (10) [Pa/m^3].

    The chamber volume is kept above 1 % of V01 so that a far-retracted ram stays finite.
    """
    volume = area_cap * piston_position + dead_volume
    return bulk_modulus / max(volume, 0.01 * dead_volume)


@njit
def plant_derivatives(
    x_p: float,
    v_p: float,
    p1: float,
    alpha: float,
    alpha_rate: float,
    x_v: float,
    v_v: float,
    u_alpha: float,
    u_v: float,
    pp: np.ndarray,
) -> tuple[float, float, float, float, float, float, float]:
    """Right-hand side of the 7th-order press model (9)-(10) with rod side, load and relief.

    Parameters
    ----------
    x_p, v_p : float
        Piston position [m] (0 at contact with the workpiece, positive pressing) and velocity.
    p1 : float
        Cap-side pressure [Pa].
    alpha, alpha_rate : float
        Swashplate angle [rad] and rate [rad/s].
    x_v, v_v : float
        Spool position [m] and velocity [m/s].
    u_alpha, u_v : float
        Swashplate command [rad] and valve command [V].
    pp : ndarray
        Plant parameters in the ``PP_*`` layout.

    Notes
    -----
    Load force of (1): ``F_l = F_contact - m g`` with a one-sided contact
    ``F_contact = max(0, k x_p + c x_p')`` for ``x_p > 0``: the press pushes a workpiece and
    the ram's weight presses too.  Pressure (2) with leakage ``Ct (P1 - P2)`` and a relief valve
    ``K_r max(0, P1 - P_relief)``.  The pressure does not fall below ``CAVITATION_PRESSURE``
    (vacuum: the oil cavitates).
    """
    contact = 0.0
    if x_p > 0.0:
        contact = pp[PP_K_CONTACT] * x_p + pp[PP_C_CONTACT] * v_p
        if contact < 0.0:
            contact = 0.0
    load = contact - pp[PP_MASS] * pp[PP_GRAVITY]
    a_p = (pp[PP_A1] * p1 - pp[PP_A2] * pp[PP_P2] - load) * pp[PP_INV_MASS]
    q_in = supply_flow(p1, alpha, x_v, pp[PP_KP], pp[PP_KQ], pp[PP_PS], pp[PP_PT])
    q_relief = 0.0
    if p1 > pp[PP_P_RELIEF]:
        q_relief = pp[PP_K_RELIEF] * (p1 - pp[PP_P_RELIEF])
    h = capacitance(x_p, pp[PP_BETA], pp[PP_A1], pp[PP_V01])
    dp1 = h * (q_in - pp[PP_A1] * v_p - pp[PP_CT] * (p1 - pp[PP_P2]) - q_relief)
    if p1 <= CAVITATION_PRESSURE and dp1 < 0.0:
        dp1 = 0.0  # the oil cavitates: the pressure does not fall below vacuum
    a_alpha = actuator_acceleration(
        alpha,
        alpha_rate,
        u_alpha,
        pp[PP_BW_A],
        pp[PP_VG_A],
        -pp[PP_ALPHA_MAX],
        pp[PP_ALPHA_MAX],
        -pp[PP_ALPHA_RATE_MAX],
        pp[PP_ALPHA_RATE_MAX],
    )
    a_v = actuator_acceleration(
        x_v,
        v_v,
        pp[PP_KX] * u_v,
        pp[PP_BW_V],
        pp[PP_VG_V],
        -pp[PP_XV_MAX],
        pp[PP_XV_MAX],
        -pp[PP_XV_RATE_MAX],
        pp[PP_XV_RATE_MAX],
    )
    return v_p, a_p, dp1, alpha_rate, a_alpha, v_v, a_v


@njit
def plant_advance(
    state: np.ndarray, u_alpha: float, u_v: float, pp: np.ndarray, period: float, substeps: int
) -> None:
    """Advance the plant state in place by ``period`` [s] with the commands held (ZOH).

    Classical fourth-order Runge-Kutta with ``substeps`` equal substeps.
    """
    dt = period / substeps
    s0, s1, s2, s3, s4, s5, s6 = (
        state[0],
        state[1],
        state[2],
        state[3],
        state[4],
        state[5],
        state[6],
    )
    for _ in range(substeps):
        a0, a1, a2, a3, a4, a5, a6 = plant_derivatives(s0, s1, s2, s3, s4, s5, s6, u_alpha, u_v, pp)
        h = 0.5 * dt
        b0, b1, b2, b3, b4, b5, b6 = plant_derivatives(
            s0 + h * a0,
            s1 + h * a1,
            s2 + h * a2,
            s3 + h * a3,
            s4 + h * a4,
            s5 + h * a5,
            s6 + h * a6,
            u_alpha,
            u_v,
            pp,
        )
        c0, c1, c2, c3, c4, c5, c6 = plant_derivatives(
            s0 + h * b0,
            s1 + h * b1,
            s2 + h * b2,
            s3 + h * b3,
            s4 + h * b4,
            s5 + h * b5,
            s6 + h * b6,
            u_alpha,
            u_v,
            pp,
        )
        d0, d1, d2, d3, d4, d5, d6 = plant_derivatives(
            s0 + dt * c0,
            s1 + dt * c1,
            s2 + dt * c2,
            s3 + dt * c3,
            s4 + dt * c4,
            s5 + dt * c5,
            s6 + dt * c6,
            u_alpha,
            u_v,
            pp,
        )
        w = dt / 6.0
        s0 += w * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
        s1 += w * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        s2 += w * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        s3 += w * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
        s4 += w * (a4 + 2.0 * b4 + 2.0 * c4 + d4)
        s5 += w * (a5 + 2.0 * b5 + 2.0 * c5 + d5)
        s6 += w * (a6 + 2.0 * b6 + 2.0 * c6 + d6)
    state[0] = s0
    state[1] = s1
    state[2] = s2
    state[3] = s3
    state[4] = s4
    state[5] = s5
    state[6] = s6
