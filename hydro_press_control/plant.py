"""The simulated press: the 7th-order model (9)-(10) stepped at the control period."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hydro_press_control import model
from hydro_press_control.parameters import PlantParameters


class Measurement(NamedTuple):
    """What the press's sensors report at one step (the ``pressure`` and ``actuator_state`` topics).

    Pressure in Pa (gauge); piston in m, m/s; swashplate in rad, rad/s; spool in m, m/s.
    """

    pressure: float
    piston_position: float
    piston_velocity: float
    swashplate_angle: float
    swashplate_rate: float
    valve_position: float
    valve_velocity: float

    def is_finite(self) -> bool:
        """True when every value is finite."""
        return math.isfinite(sum(self))


def plant_parameter_array(p: PlantParameters) -> np.ndarray:
    """The plant parameters in the kernels' ``model.PP_*`` layout."""
    arr = np.empty(model.PLANT_PARAMETER_SIZE)
    arr[model.PP_MASS] = p.mass
    arr[model.PP_A1] = p.area_cap
    arr[model.PP_A2] = p.area_rod
    arr[model.PP_P2] = p.rod_pressure
    arr[model.PP_PS] = p.supply_pressure
    arr[model.PP_PT] = p.tank_pressure
    arr[model.PP_CT] = p.leakage_coefficient
    arr[model.PP_BETA] = p.bulk_modulus
    arr[model.PP_V01] = p.dead_volume
    arr[model.PP_KP] = p.pump_flow_gain
    arr[model.PP_KQ] = p.valve_flow_gain
    arr[model.PP_KX] = p.valve_position_gain
    arr[model.PP_BW_A], arr[model.PP_VG_A] = model.actuator_gains(
        p.pump_natural_frequency, p.pump_damping
    )
    arr[model.PP_BW_V], arr[model.PP_VG_V] = model.actuator_gains(
        p.valve_natural_frequency, p.valve_damping
    )
    arr[model.PP_ALPHA_MAX] = p.swashplate_angle_max
    arr[model.PP_ALPHA_RATE_MAX] = p.swashplate_rate_max
    arr[model.PP_XV_MAX] = p.valve_position_max
    arr[model.PP_XV_RATE_MAX] = p.valve_velocity_max
    arr[model.PP_K_CONTACT] = p.contact_stiffness
    arr[model.PP_C_CONTACT] = p.contact_damping
    arr[model.PP_GRAVITY] = p.gravity
    arr[model.PP_P_RELIEF] = p.relief_pressure
    arr[model.PP_K_RELIEF] = p.relief_flow_gain
    arr[model.PP_INV_MASS] = 1.0 / p.mass
    return arr


def equilibrium_state(p: PlantParameters, pressure: float) -> np.ndarray:
    """Plant state at rest at cap-side ``pressure`` [Pa]: actuators centred, ram in equilibrium.

    The piston rests where the contact force balances (1): ``k x_p = A1 P1 - A2 P2 + m g``; with
    no net pressing force it rests at the contact point ``x_p = 0``.  Holding the pressure then
    needs no flow when the leakage is zero (Table 1); with leakage the pump must make it up, which
    the controller's disturbance observer finds.
    """
    net = p.area_cap * pressure - p.area_rod * p.rod_pressure + p.mass * p.gravity
    state = np.zeros(model.PLANT_STATE_SIZE)
    state[model.X_P] = max(net, 0.0) / p.contact_stiffness
    state[model.P1] = pressure
    return state


class PressPlant:
    """The press cylinder with pump, valve and workpiece, stepped at ``step_period``.

    Parameters
    ----------
    params : PlantParameters
        The true plant.
    seed : int, optional
        Seed of the sensor noise; defaults to ``params.noise_seed``.
    """

    def __init__(self, params: PlantParameters, seed: int | None = None) -> None:
        self.params = params
        self._pp = plant_parameter_array(params)
        self._rng = np.random.default_rng(params.noise_seed if seed is None else seed)
        self.state = equilibrium_state(params, params.initial_pressure)
        self.step_index = 0
        self._noise = self._draw_noise()

    def set_parameters(self, params: PlantParameters) -> None:
        """Use new parameters from the next step on, keeping the state, step and noise stream."""
        self.params = params
        self._pp = plant_parameter_array(params)

    @property
    def period(self) -> float:
        """Step period Ts [s]."""
        return self.params.step_period

    @property
    def time(self) -> float:
        """Simulated time of the current step [s]."""
        return self.step_index * self.params.step_period

    def _draw_noise(self) -> float:
        std = self.params.pressure_noise_std
        return float(self._rng.normal(0.0, std)) if std > 0.0 else 0.0

    def step(self, u_alpha: float, u_v: float) -> None:
        """Advance one period with the commands held (zero-order hold).

        Parameters
        ----------
        u_alpha : float
            Swashplate angle command [rad].
        u_v : float
            Valve command [V].

        Raises
        ------
        ValueError
            If a command is not finite (nothing is integrated).
        """
        if not (math.isfinite(u_alpha) and math.isfinite(u_v)):
            raise ValueError(f"non-finite actuator command u_alpha={u_alpha!r}, u_v={u_v!r}")
        model.plant_advance(
            self.state,
            float(u_alpha),
            float(u_v),
            self._pp,
            self.params.step_period,
            self.params.substeps,
        )
        self.step_index += 1
        self._noise = self._draw_noise()

    def measurement(self) -> Measurement:
        """The sensors at the current step (pressure with the optional noise)."""
        x_p, v_p, p1, alpha, alpha_rate, x_v, v_v = self.state.tolist()
        return Measurement(p1 + self._noise, x_p, v_p, alpha, alpha_rate, x_v, v_v)
