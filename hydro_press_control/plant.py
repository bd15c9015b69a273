"""The simulated press: the 7th-order model (9)-(10) stepped at the control period."""

from __future__ import annotations

import math

import numpy as np

from hydro_press_control import model
from hydro_press_control._jit import entry_point
from hydro_press_control.parameters import PlantParameters
from hydro_press_control.records import Measurement

__all__ = ["Measurement", "PressPlant", "equilibrium_state", "plant_constants"]


def plant_constants(p: PlantParameters) -> model.PlantConstants:
    """The kernels' record of the plant ``p`` (a :class:`model.PlantConstants`)."""
    pump_bandwidth, pump_velocity_gain = model.actuator_gains(
        p.pump_natural_frequency, p.pump_damping
    )
    valve_bandwidth, valve_velocity_gain = model.actuator_gains(
        p.valve_natural_frequency, p.valve_damping
    )
    return model.PlantConstants(
        mass=float(p.mass),
        area_cap=float(p.area_cap),
        area_rod=float(p.area_rod),
        rod_pressure=float(p.rod_pressure),
        supply_pressure=float(p.supply_pressure),
        tank_pressure=float(p.tank_pressure),
        leakage_coefficient=float(p.leakage_coefficient),
        bulk_modulus=float(p.bulk_modulus),
        dead_volume=float(p.dead_volume),
        pump_flow_gain=float(p.pump_flow_gain),
        valve_flow_gain=float(p.valve_flow_gain),
        valve_position_gain=float(p.valve_position_gain),
        pump_bandwidth=float(pump_bandwidth),
        pump_velocity_gain=float(pump_velocity_gain),
        valve_bandwidth=float(valve_bandwidth),
        valve_velocity_gain=float(valve_velocity_gain),
        swashplate_angle_max=float(p.swashplate_angle_max),
        swashplate_rate_max=float(p.swashplate_rate_max),
        valve_position_max=float(p.valve_position_max),
        valve_velocity_max=float(p.valve_velocity_max),
        contact_stiffness=float(p.contact_stiffness),
        contact_damping=float(p.contact_damping),
        gravity=float(p.gravity),
        relief_pressure=float(p.relief_pressure),
        relief_flow_gain=float(p.relief_flow_gain),
        inv_mass=1.0 / p.mass,
    )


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
        self._pc = plant_constants(params)
        self._rng = np.random.default_rng(params.noise_seed if seed is None else seed)
        self.state = equilibrium_state(params, params.initial_pressure)
        self.step_index = 0
        self._noise = self._draw_noise()
        self._advance = entry_point(
            model.plant_advance, self.state, 0.0, 0.0, self._pc, params.step_period, 1
        )

    def set_parameters(self, params: PlantParameters) -> None:
        """Use new parameters from the next step on, keeping the state, step and noise stream."""
        self.params = params
        self._pc = plant_constants(params)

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
        self._advance(
            self.state,
            float(u_alpha),
            float(u_v),
            self._pc,
            float(self.params.step_period),
            int(self.params.substeps),
        )
        self.step_index += 1
        self._noise = self._draw_noise()

    def measurement(self) -> Measurement:
        """The sensors at the current step (pressure with the optional noise)."""
        x_p, v_p, p1, alpha, alpha_rate, x_v, v_v = self.state.tolist()
        # tuple.__new__: the record without its Python-level constructor (once per step)
        return tuple.__new__(Measurement, (p1 + self._noise, x_p, v_p, alpha, alpha_rate, x_v, v_v))
