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
from typing import NamedTuple

from hydro_press_control.parameters import ControllerParameters
from hydro_press_control.records import Measurement

#: Least cap-side volume, as a fraction of V01, that a plausible piston position leaves.
MIN_VOLUME_FRACTION = 0.1
#: How far beyond their command limits (24) plausible actuator readings may lie.
ACTUATOR_FACTOR = 2.0


class PlausibleRange(NamedTuple):
    """The bounds of the range checks for one controller parameter set (see the module notes).

    Built once per parameter set (:meth:`of`); :meth:`why` checks a measurement against them.
    Pressures [Pa], piston speed [m/s] and stroke [m], volumes [m^3], area [m^2], swashplate
    angle [rad] and rate [rad/s], spool position [m].
    """

    pressure_low: float
    pressure_high: float
    piston_speed: float
    piston_stroke: float
    dead_volume: float
    area_cap: float
    min_volume: float
    swashplate_angle: float
    swashplate_rate: float
    spool_position: float

    @classmethod
    def of(cls, p: ControllerParameters) -> PlausibleRange:
        """The bounds of ``p``: its supply and tank pressure, margins, nominal A1 and V01."""
        margin = p.plausible_pressure_margin
        return cls(
            pressure_low=p.tank_pressure - margin,
            pressure_high=p.supply_pressure + margin,
            piston_speed=p.plausible_piston_speed,
            piston_stroke=p.plausible_piston_stroke,
            dead_volume=p.dead_volume,
            area_cap=p.area_cap,
            min_volume=MIN_VOLUME_FRACTION * p.dead_volume,
            swashplate_angle=ACTUATOR_FACTOR * max(-p.u_alpha_min, p.u_alpha_max),
            swashplate_rate=ACTUATOR_FACTOR * max(-p.du_alpha_min, p.du_alpha_max),
            spool_position=ACTUATOR_FACTOR * max(-p.u_v_min, p.u_v_max) * p.valve_position_gain,
        )

    def why(self, m: Measurement) -> str | None:
        """Why ``m`` is not plausible on its own (range checks), or None if it is."""
        if not m.is_finite():
            return "not finite"
        if not self.pressure_low <= m.pressure <= self.pressure_high:
            return (
                f"pressure {m.pressure:.6g} Pa outside [{self.pressure_low:g}, "
                f"{self.pressure_high:g}] Pa"
            )
        if abs(m.piston_velocity) > self.piston_speed:
            return f"piston velocity {m.piston_velocity:.6g} m/s beyond {self.piston_speed:g} m/s"
        if (
            abs(m.piston_position) > self.piston_stroke
            or self.dead_volume + self.area_cap * m.piston_position < self.min_volume
        ):
            return f"piston position {m.piston_position:.6g} m implausible"
        if abs(m.swashplate_angle) > self.swashplate_angle:
            return (
                f"swashplate angle {m.swashplate_angle:.6g} rad beyond "
                f"{self.swashplate_angle:g} rad"
            )
        if abs(m.swashplate_rate) > self.swashplate_rate:
            return (
                f"swashplate rate {m.swashplate_rate:.6g} rad/s beyond "
                f"{self.swashplate_rate:g} rad/s"
            )
        if abs(m.valve_position) > self.spool_position:
            return f"spool position {m.valve_position:.6g} m beyond {self.spool_position:g} m"
        return None


def implausibility(m: Measurement, p: ControllerParameters) -> str | None:
    """Why ``m`` is not plausible on its own (range checks), or None if it is.

    Parameters
    ----------
    m : Measurement
        The sensors at one step.
    p : ControllerParameters
        The controller's set (supply and tank pressure, margins, nominal A1 and V01).
    """
    return PlausibleRange.of(p).why(m)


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
        self._range = PlausibleRange.of(params)
        self._last_pressure: float | None = None
        self._steps_since = 0
        #: Measurements refused so far.
        self.refused = 0

    def set_parameters(self, params: ControllerParameters) -> None:
        """Check against ``params`` from the next step on."""
        self.params = params
        self._range = PlausibleRange.of(params)

    def reset(self, m: Measurement) -> None:
        """Take ``m`` (a plausible measurement) as the last plausible one."""
        self._last_pressure = m.pressure
        self._steps_since = 0

    def check(self, m: Measurement) -> str | None:
        """Why this step's ``m`` is refused, or None (then it becomes the last plausible one)."""
        self._steps_since += 1
        reason = self._range.why(m)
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
