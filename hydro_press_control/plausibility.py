"""Measurement plausibility: what the controller refuses to take as feedback.

A measurement reaches the disturbance observer (12) and the flow law (16) only when it is
plausible for the controller's parameter set:

- every value finite;
- pressure within ``[Pt - m, Ps + m]``, ``m`` = ``plausible_pressure_margin`` (the pump cannot
  raise the pressure above the supply pressure Ps, nor the valve lower it below the tank
  pressure Pt, by more than the relief valve's and the sensor's errors);
- pressure change since the last plausible sample at most ``plausible_pressure_rate`` times the
  time since it (``n`` control periods after ``n - 1`` refused samples, so a press that moved
  while its sensor was refused is accepted again: the check never blinds the controller);
- piston speed ``|x_p'| <= plausible_piston_speed``; piston position ``|x_p| <=
  plausible_piston_stroke`` and leaving a cap-side volume ``V01 + A1 x_p`` of at least a tenth
  of V01 (so the capacitance h(x_p) of (12) stays positive and bounded);
- swashplate angle and rate, spool position (in V, ``x_v / k_x``) within ``ACTUATOR_FACTOR``
  times the largest magnitude of their command limits (24) (angle, rate; spool): the actuators
  follow their commands, which never leave (24), with at most a second-order overshoot.

The controller's reaction (:meth:`hydro_press_control.controller.PressureController.step`) to a
refused measurement is that of a non-finite one: the safe state for that step (through the
command guard, so the rate limits hold), the controller state unchanged; control goes on at the
next plausible measurement.
Pure Python, no ROS.
"""

from __future__ import annotations

import math

from hydro_press_control.parameters import ControllerParameters
from hydro_press_control.records import Measurement

#: Least cap-side volume, as a fraction of V01, that a plausible piston position leaves.
MIN_VOLUME_FRACTION = 0.1
#: How far beyond their command limits (24) plausible actuator readings may lie.
ACTUATOR_FACTOR = 2.0


def implausibility(m: Measurement, p: ControllerParameters) -> str | None:
    """Why ``m`` is not plausible on its own (range checks), or None if it is.

    Parameters
    ----------
    m : Measurement
        The sensors at one step.
    p : ControllerParameters
        The controller's set (supply and tank pressure, margins, nominal A1 and V01).
    """
    if not m.is_finite():
        return "not finite"
    margin = p.plausible_pressure_margin
    if not p.tank_pressure - margin <= m.pressure <= p.supply_pressure + margin:
        return (
            f"pressure {m.pressure:.6g} Pa outside [{p.tank_pressure - margin:g}, "
            f"{p.supply_pressure + margin:g}] Pa"
        )
    if abs(m.piston_velocity) > p.plausible_piston_speed:
        return (
            f"piston velocity {m.piston_velocity:.6g} m/s beyond {p.plausible_piston_speed:g} m/s"
        )
    if (
        abs(m.piston_position) > p.plausible_piston_stroke
        or p.dead_volume + p.area_cap * m.piston_position < MIN_VOLUME_FRACTION * p.dead_volume
    ):
        return f"piston position {m.piston_position:.6g} m implausible"
    angle = ACTUATOR_FACTOR * max(-p.u_alpha_min, p.u_alpha_max)
    if abs(m.swashplate_angle) > angle:
        return f"swashplate angle {m.swashplate_angle:.6g} rad beyond {angle:g} rad"
    rate = ACTUATOR_FACTOR * max(-p.du_alpha_min, p.du_alpha_max)
    if abs(m.swashplate_rate) > rate:
        return f"swashplate rate {m.swashplate_rate:.6g} rad/s beyond {rate:g} rad/s"
    volts = ACTUATOR_FACTOR * max(-p.u_v_min, p.u_v_max)
    if abs(m.valve_position) > volts * p.valve_position_gain:
        return f"spool position {m.valve_position:.6g} m beyond {volts * p.valve_position_gain:g} m"
    return None


def reference_implausibility(reference: float, p: ControllerParameters) -> str | None:
    """Why a revised reference [Pa] is not plausible (not finite, outside the pressure range)."""
    margin = p.plausible_pressure_margin
    if not p.tank_pressure - margin <= reference <= p.supply_pressure + margin:
        return f"reference {reference!r} Pa not finite or outside the plausible pressure range"
    return None


class MeasurementCheck:
    """The range and rate-of-change checks, stepped once per control period.

    Parameters
    ----------
    params : ControllerParameters
        The controller's set.
    """

    def __init__(self, params: ControllerParameters) -> None:
        self.params = params
        self._last_pressure: float | None = None
        self._steps_since = 0
        #: Measurements refused so far.
        self.refused = 0

    def set_parameters(self, params: ControllerParameters) -> None:
        """Check against ``params`` from the next step on."""
        self.params = params

    def reset(self, m: Measurement) -> None:
        """Take ``m`` (a plausible measurement) as the last plausible one."""
        self._last_pressure = m.pressure
        self._steps_since = 0

    def check(self, m: Measurement) -> str | None:
        """Why this step's ``m`` is refused, or None (then it becomes the last plausible one)."""
        self._steps_since += 1
        reason = implausibility(m, self.params)
        if reason is None and self._last_pressure is not None:
            allowed = self.params.plausible_pressure_rate * self.params.Ts * self._steps_since
            change = m.pressure - self._last_pressure
            if not math.fabs(change) <= allowed:
                reason = (
                    f"pressure changed by {change:.6g} Pa in {self._steps_since} step(s), "
                    f"more than {allowed:.6g} Pa"
                )
        if reason is not None:
            self.refused += 1
            return reason
        self._last_pressure = m.pressure
        self._steps_since = 0
        return None
