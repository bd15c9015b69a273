"""The simulated press: the 7th-order model (9)-(10) stepped at the control period."""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from hydro_press_control import model
from hydro_press_control._jit import entry_point
from hydro_press_control.command_guard import command_is_finite
from hydro_press_control.parameters import PlantParameters, delay_steps
from hydro_press_control.records import Measurement, record_builder

__all__ = ["INITIAL_COMMAND", "Measurement", "PressPlant", "equilibrium_state", "plant_constants"]

#: The command the actuators hold before the first delayed command arrives: ``(u_alpha [rad],
#: u_v [V])`` = swashplate and spool centred, as at rest in :func:`equilibrium_state`.
INITIAL_COMMAND = (0.0, 0.0)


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


#: The sensors' reading -> :class:`Measurement`, field by name (the values in this order).
_READING = record_builder(
    Measurement,
    (
        "pressure",
        "piston_position",
        "piston_velocity",
        "swashplate_angle",
        "swashplate_rate",
        "valve_position",
        "valve_velocity",
    ),
    "PressPlant's sensors",
)


class PressPlant:
    """The press cylinder with pump, valve and workpiece, stepped at ``step_period``.

    Sensors and actuators as a real press has them (each off at 0, the paper's ideal plant):

    - ``pressure_noise_std``: white Gaussian noise on the pressure reading, drawn every step;
    - ``pressure_resolution`` q: the pressure reading (with the noise) is rounded to the nearest
      multiple of q, as an ADC does (error <= q/2);
    - ``measurement_delay`` = n_m Ts: :meth:`measurement` at step k returns the sensors' reading
      of step k - n_m (all of them: pressure, piston, swashplate, spool); before step n_m it
      returns the reading of step 0 (the press was at rest before it);
    - ``command_delay`` = n_c Ts: the command given at step k acts during step k + n_c; the
      actuators hold :data:`INITIAL_COMMAND` for the first n_c steps.

    Both delays are whole numbers of step periods (:func:`~hydro_press_control.parameters.
    delay_steps` refuses others); the two queues hold the readings and commands in flight.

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
        self._readings: deque[Measurement] = deque()
        self._commands: deque[tuple[float, float]] = deque()
        self._applied = INITIAL_COMMAND  # the command integrated in the last step
        self._measurement_steps = self._command_steps = 0
        self._configure_delays(params)
        self._advance = entry_point(
            model.plant_advance, self.state, 0.0, 0.0, self._pc, params.step_period, 1
        )

    def set_parameters(self, params: PlantParameters) -> None:
        """Use new parameters from the next step on, keeping the state, step and noise stream.

        A longer delay holds the reading last returned (the command last applied) for the extra
        steps, a shorter one drops the oldest in flight: nothing is invented.
        """
        self.params = params
        self._pc = plant_constants(params)
        self._configure_delays(params)

    def _configure_delays(self, params: PlantParameters) -> None:
        ts = params.step_period
        if not self._measurement_steps:  # the queue is not kept without a delay
            self._readings = deque([self._sensor_reading()])
        self._measurement_steps = delay_steps(
            params.measurement_delay, ts, "press_plant.measurement_delay"
        )
        self._command_steps = delay_steps(params.command_delay, ts, "press_plant.command_delay")
        _resize(self._readings, self._measurement_steps + 1, self._readings[0])
        _resize(self._commands, self._command_steps, self._applied)

    @property
    def period(self) -> float:
        """Step period Ts [s]."""
        return self.params.step_period

    @property
    def time(self) -> float:
        """Simulated time of the current step [s]."""
        return self.step_index * self.params.step_period

    @property
    def pressure_variance(self) -> float:
        """Variance of the pressure reading's error [Pa^2]: noise std^2 + q^2 / 12 of the ADC."""
        p = self.params
        return p.pressure_noise_std**2 + p.pressure_resolution**2 / 12.0

    def _draw_noise(self) -> float:
        std = self.params.pressure_noise_std
        return float(self._rng.normal(0.0, std)) if std > 0.0 else 0.0

    def step(self, u_alpha: float, u_v: float) -> None:
        """Advance one period with the commands held (zero-order hold).

        With ``command_delay`` the command integrated is the one given ``command_delay`` earlier
        (the one given now waits in the queue).

        Parameters
        ----------
        u_alpha : float
            Swashplate angle command [rad].
        u_v : float
            Valve command [V].

        Raises
        ------
        ValueError
            If a command is not finite (nothing is integrated, nothing queued).
        """
        if not command_is_finite(u_alpha, u_v):
            raise ValueError(f"non-finite actuator command u_alpha={u_alpha!r}, u_v={u_v!r}")
        if self._command_steps:
            self._commands.append((float(u_alpha), float(u_v)))
            u_alpha, u_v = self._commands.popleft()
        self._applied = (u_alpha, u_v)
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
        if self._measurement_steps:
            self._readings.append(self._sensor_reading())
            self._readings.popleft()

    def _sensor_reading(self) -> Measurement:
        """The sensors' reading of the current state (noise, then the ADC's rounding)."""
        x_p, v_p, p1, alpha, alpha_rate, x_v, v_v = self.state.tolist()
        pressure = p1 + self._noise
        q = self.params.pressure_resolution
        if q > 0.0:
            pressure = round(pressure / q) * q
        return _READING((pressure, x_p, v_p, alpha, alpha_rate, x_v, v_v))

    def measurement(self) -> Measurement:
        """The sensors' reading at the current step (``measurement_delay`` old, if set)."""
        if self._measurement_steps:
            return self._readings[0]
        return self._sensor_reading()


def _resize(queue: deque[Any], length: int, hold: Any) -> None:
    """Make ``queue`` ``length`` long: drop its oldest entries, or put ``hold`` in front."""
    while len(queue) > length:
        queue.popleft()
    while len(queue) < length:
        queue.appendleft(hold)
