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
from typing import NamedTuple

import numpy as np

from hydro_press_control._jit import njit
from hydro_press_control.rk4 import rk4_stepper

#: Gauge pressure at which the oil cavitates (absolute zero, about -1 atm gauge) [Pa].
CAVITATION_PRESSURE = -1.0e5

# Plant state layout, the paper's x = [x_p, x_p', P1, alpha, alpha', x_v, x_v'] of (9).
X_P, V_P, P1, ALPHA, ALPHA_RATE, X_V, V_V = range(7)
PLANT_STATE_SIZE = 7


class PlantConstants(NamedTuple):
    """The plant's constants as the kernels take them, built once per parameter set.

    See :func:`hydro_press_control.plant.plant_constants` and
    :class:`~hydro_press_control.parameters.PlantParameters` for the meaning and units.
    ``*_bandwidth`` and ``*_velocity_gain`` are :func:`actuator_gains` of the actuator's
    natural frequency and damping; ``inv_mass`` is ``1 / mass``.
    """

    mass: float
    area_cap: float
    area_rod: float
    rod_pressure: float
    supply_pressure: float
    tank_pressure: float
    leakage_coefficient: float
    bulk_modulus: float
    dead_volume: float
    pump_flow_gain: float
    valve_flow_gain: float
    valve_position_gain: float
    pump_bandwidth: float
    pump_velocity_gain: float
    valve_bandwidth: float
    valve_velocity_gain: float
    swashplate_angle_max: float
    swashplate_rate_max: float
    valve_position_max: float
    valve_velocity_max: float
    contact_stiffness: float
    contact_damping: float
    gravity: float
    relief_pressure: float
    relief_flow_gain: float
    inv_mass: float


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
    state: tuple[float, float, float, float, float, float, float],
    u_alpha: float,
    u_v: float,
    pc: PlantConstants,
) -> tuple[float, float, float, float, float, float, float]:
    """Right-hand side of the 7th-order press model (9)-(10) with rod side, load and relief.

    Parameters
    ----------
    state : tuple of float
        ``(x_p, x_p', P1, alpha, alpha', x_v, x_v')``: piston position [m] (0 at contact with
        the workpiece, positive pressing) and velocity [m/s], cap-side pressure [Pa],
        swashplate angle [rad] and rate [rad/s], spool position [m] and velocity [m/s].
    u_alpha, u_v : float
        Swashplate command [rad] and valve command [V].
    pc : PlantConstants
        The plant.

    Notes
    -----
    Load force of (1): ``F_l = F_contact - m g`` with a one-sided contact
    ``F_contact = max(0, k x_p + c x_p')`` for ``x_p > 0``: the press pushes a workpiece and
    the ram's weight presses too.  Pressure (2) with leakage ``Ct (P1 - P2)`` and a relief valve
    ``K_r max(0, P1 - P_relief)``.  The pressure does not fall below ``CAVITATION_PRESSURE``
    (vacuum: the oil cavitates).
    """
    x_p, v_p, p1, alpha, alpha_rate, x_v, v_v = state
    contact = 0.0
    if x_p > 0.0:
        contact = pc.contact_stiffness * x_p + pc.contact_damping * v_p
        if contact < 0.0:
            contact = 0.0
    load = contact - pc.mass * pc.gravity
    a_p = (pc.area_cap * p1 - pc.area_rod * pc.rod_pressure - load) * pc.inv_mass
    q_in = supply_flow(
        p1,
        alpha,
        x_v,
        pc.pump_flow_gain,
        pc.valve_flow_gain,
        pc.supply_pressure,
        pc.tank_pressure,
    )
    q_relief = 0.0
    if p1 > pc.relief_pressure:
        q_relief = pc.relief_flow_gain * (p1 - pc.relief_pressure)
    h = capacitance(x_p, pc.bulk_modulus, pc.area_cap, pc.dead_volume)
    dp1 = h * (
        q_in - pc.area_cap * v_p - pc.leakage_coefficient * (p1 - pc.rod_pressure) - q_relief
    )
    if p1 <= CAVITATION_PRESSURE and dp1 < 0.0:
        dp1 = 0.0  # the oil cavitates: the pressure does not fall below vacuum
    a_alpha = actuator_acceleration(
        alpha,
        alpha_rate,
        u_alpha,
        pc.pump_bandwidth,
        pc.pump_velocity_gain,
        -pc.swashplate_angle_max,
        pc.swashplate_angle_max,
        -pc.swashplate_rate_max,
        pc.swashplate_rate_max,
    )
    a_v = actuator_acceleration(
        x_v,
        v_v,
        pc.valve_position_gain * u_v,
        pc.valve_bandwidth,
        pc.valve_velocity_gain,
        -pc.valve_position_max,
        pc.valve_position_max,
        -pc.valve_velocity_max,
        pc.valve_velocity_max,
    )
    return v_p, a_p, dp1, alpha_rate, a_alpha, v_v, a_v


#: One RK4 step of the plant model: ``plant_rk4_step(state, dt, (u_alpha, u_v, pc))``.
plant_rk4_step = rk4_stepper(plant_derivatives)


@njit
def plant_advance(
    state: np.ndarray, u_alpha: float, u_v: float, pc: PlantConstants, period: float, substeps: int
) -> None:
    """Advance the plant state in place by ``period`` [s] with the commands held (ZOH).

    Classical fourth-order Runge-Kutta (:func:`~hydro_press_control.rk4.rk4_stepper`) with
    ``substeps`` equal substeps.
    """
    dt = period / substeps
    x: tuple[float, ...] = (state[0], state[1], state[2], state[3], state[4], state[5], state[6])
    for _ in range(substeps):
        x = plant_rk4_step(x, dt, (u_alpha, u_v, pc))
    for i in range(PLANT_STATE_SIZE):
        state[i] = x[i]
