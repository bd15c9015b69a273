"""Pressure sensor faults by analytical redundancy: the model and the piston check the sensor.

Two redundant relations tell how the measured cap pressure x = P1 must behave:

1. **Flow balance** (the model (10) the observer (12) runs on): over a window of N periods the
   measured actuators change the pressure by

   ``dP_pred = sum_j Ts h(x_p,j) [k_p alpha_j + Q_v(x_j, x_v,j) - A1 x_p',j]``

   with the measured swashplate alpha, spool x_v, piston x_p, x_p' and the nominal model.
   What the declared press can make of it differently is bounded by

   ``spread = sum_j Ts h(x_p,j) [u_q (|k_p alpha_j| + |Q_v,j|) + C_max |x_j|]``

   (pump and valve gains +-u_q, leakage up to C_max), so the press must have changed its
   pressure by at least ``dP_min = |dP_pred| - spread`` times h_true / h_nom, which the box's
   bulk modulus and dead volume (+-30 %) keep above 0.54.  A sensor is **frozen** when
   ``dP_min >= frozen_change`` while the measured change over the same window is below
   ``frozen_ratio dP_min`` for ``frozen_confirm`` steps in a row: the actuators deliver a large
   net flow without effect.  The observer's d_hat is not used: it absorbs a frozen reading
   within its error time constant (about 2 / k1), so it cannot be the reference.  Undetectable
   by construction: a freeze while the actuators are at rest (nothing must move), which is
   harmless until the next setpoint change, and is then caught.  Steps the loop missed
   (realtime) make the window longer than N Ts while dP_pred counts N periods: the test then
   sees less evidence than there is and errs towards no alarm.

2. **Load relation** (in contact, quasi-static): ``A1 P1 = k x_p + A2 P2 - m g``, i.e.
   ``P1 = P_c + (k / A1) x_p`` with the contact pressure ``P_c = (A2 P2 - m g) / A1``.  With
   the stiffness known to +-u_k, the low-passed residual
   ``r = P1_meas - P_c - (k / A1) x_p`` of a healthy sensor lies within
   ``u_k (k / A1) x_p + load_margin``; beyond it a **bias** or accumulated **drift** is
   reported (WARN).  This is the only relation that sees a constant offset: with an
   integrating plant a bias changes no flow, so the observer's innovation and d_hat do not
   see it (the loop regulates the biased reading to the setpoint).  It sees a bias b when
   ``|b| > u_k (k / A1) x_p + load_margin``: at low load only (20 bar at 30 bar setpoint is
   caught, 20 bar at 100 bar is not, with u_k = 0.3).  A drift of 1 bar/s is caught once its
   accumulated offset exceeds that bound.

No ROS here; :class:`SensorFaultDetector` is stepped once per control period with the
measurement, before the controller's step (a latched frozen fault replaces that step by the
safe state).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

from hydro_press_control.controller import ControllerConstants
from hydro_press_control.model import capacitance, valve_flow
from hydro_press_control.parameters import ParameterError
from hydro_press_control.records import Measurement

__all__ = [
    "FaultStatus",
    "SensorFaultDetector",
    "SensorFaultSettings",
    "model_flows",
]


@dataclass(frozen=True)
class SensorFaultSettings:
    """Thresholds of the pressure sensor checks (the node's ``sensor_fault_*`` parameters).

    Attributes
    ----------
    enabled : bool
        Run the checks at all.
    window : float
        Length of the flow-balance window [s] (whole periods).
    frozen_change : float
        Least model-predicted pressure change over the window for the frozen test [Pa].
    frozen_ratio : float
        Frozen when |measured change| < frozen_ratio |predicted change| [-].
    frozen_confirm : int
        Consecutive steps the frozen condition must hold before the fault latches [-].
    flow_uncertainty : float
        Relative uncertainty of the pump and valve flow gains [-].
    leakage_max : float
        Largest leakage coefficient C_l of the declared press [m^3/(s Pa)].
    load_stiffness : float
        Nominal load stiffness k [N/m]; 0 disables the load relation.
    contact_pressure : float
        P_c = (A2 P2 - m g) / A1: the cap pressure at which the contact begins [Pa].
    load_uncertainty : float
        Relative uncertainty u_k of the load stiffness [-].
    load_margin : float
        Pressure margin of the load relation for noise and the unmodelled dynamics [Pa].
    load_filter : float
        Time constant of the residual's first-order low-pass [s].
    load_hold : float
        The residual must stay beyond its bound this long before the WARN [s].
    """

    enabled: bool = True
    window: float = 0.03
    frozen_change: float = 2.0e5
    frozen_ratio: float = 0.2
    frozen_confirm: int = 3
    flow_uncertainty: float = 0.2
    leakage_max: float = 2.8e-11
    load_stiffness: float = 0.0
    contact_pressure: float = 0.0
    load_uncertainty: float = 0.3
    load_margin: float = 3.0e5
    load_filter: float = 0.1
    load_hold: float = 0.2

    def __post_init__(self) -> None:
        """Refuse thresholds that make no sense, naming the field."""
        checks = {
            "window": self.window > 0.0,
            "frozen_change": self.frozen_change > 0.0,
            "frozen_ratio": 0.0 < self.frozen_ratio < 1.0,
            "frozen_confirm": self.frozen_confirm >= 1,
            "flow_uncertainty": 0.0 <= self.flow_uncertainty < 1.0,
            "leakage_max": self.leakage_max >= 0.0,
            "load_stiffness": self.load_stiffness >= 0.0,
            "load_uncertainty": 0.0 <= self.load_uncertainty < 1.0,
            "load_margin": self.load_margin >= 0.0,
            "load_filter": self.load_filter > 0.0,
            "load_hold": self.load_hold >= 0.0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not ok or (isinstance(value, float) and not math.isfinite(value)):
                raise ParameterError(f"sensor fault setting {name} = {value!r} is out of range")


class FaultStatus(NamedTuple):
    """One step's verdict.

    Attributes
    ----------
    frozen : bool
        The frozen-sensor fault is latched (the controller must hold its safe state).
    load_mismatch : bool
        The load relation has disagreed beyond its bound for ``load_hold`` (WARN).
    predicted_change, measured_change : float
        The flow balance over the last window [Pa] (nan until the window is full).
    load_residual, load_bound : float
        The low-passed load residual r and its bound [Pa] (nan out of contact / disabled).
    """

    frozen: bool
    load_mismatch: bool
    predicted_change: float
    measured_change: float
    load_residual: float
    load_bound: float


def model_flows(m: Measurement, cc: ControllerConstants) -> tuple[float, float, float, float]:
    """The nominal model's flows of (10) at the measured state.

    Returns
    -------
    tuple of float
        ``(Ts h(x_p), k_p alpha, Q_v(x, x_v), A1 x_p')``: the pressure change per m^3/s of net
        flow over one period [Pa s/m^3], then the pump's and the valve's flow and the flow the
        piston displaces [m^3/s].  Over one period the model changes the pressure by
        ``Ts h (k_p alpha + Q_v - A1 x_p' + d)``.
    """
    h = capacitance(m.piston_position, cc.bulk_modulus, cc.area_cap, cc.dead_volume)
    q_valve = valve_flow(
        m.pressure,
        m.valve_position / cc.valve_position_gain,
        cc.valve_flow_gain,
        cc.supply_pressure,
        cc.tank_pressure,
    )
    return (
        h * cc.ts,
        cc.pump_flow_gain * m.swashplate_angle,
        q_valve,
        cc.area_cap * m.piston_velocity,
    )


class SensorFaultDetector:
    """The frozen-sensor latch and the load-relation check, stepped once per period.

    Parameters
    ----------
    settings : SensorFaultSettings
        The thresholds.
    constants : ControllerConstants
        The controller's nominal model (``PressureController.constants``).

    Notes
    -----
    The frozen fault is latched until :meth:`reset` (the node calls it on a plant restart and
    when any ``sensor_fault_*`` parameter is set: the operator re-arms after checking the
    sensor).  The load mismatch is not latched: it clears when the residual is back in its
    bound.
    """

    def __init__(self, settings: SensorFaultSettings, constants: ControllerConstants) -> None:
        self.settings = settings
        self.constants = constants
        self.steps = max(1, round(settings.window / constants.ts))
        self.hold_steps = round(settings.load_hold / constants.ts)
        self.load_gain = constants.ts / (settings.load_filter + constants.ts)
        self.frozen_count = 0
        self.load_mismatches = 0
        self.frozen_at: float | None = None
        self.load_mismatch_at: float | None = None  # the first WARN [s]
        self.frozen_margin = math.inf
        self.load_margin = 0.0
        self.reset()

    def reset(self) -> None:
        """Forget the history and release the latch."""
        n = self.steps
        self._changes: deque[float] = deque(maxlen=n + 1)
        self._spreads: deque[float] = deque(maxlen=n + 1)
        self._pressures: deque[float] = deque(maxlen=n + 1)
        self._run = 0
        self.frozen = False
        self.frozen_at = None
        self.frozen_evidence = (math.nan, math.nan)
        self._residual = self._spring = math.nan
        self._beyond = 0
        self.load_mismatch = False
        self.status = FaultStatus(False, False, math.nan, math.nan, math.nan, math.nan)

    def update(self, time: float, m: Measurement) -> FaultStatus:
        """Take the measurement of step ``time`` [s]; the verdict after it.

        Non-finite input is skipped (the plausibility check refuses it anyway).
        """
        if not m.is_finite():
            return self.status
        s = self.settings
        hts, q_pump, q_valve, q_piston = model_flows(m, self.constants)
        self._changes.append(hts * (q_pump + q_valve - q_piston))
        self._spreads.append(
            hts
            * (s.flow_uncertainty * (abs(q_pump) + abs(q_valve)) + s.leakage_max * abs(m.pressure))
        )
        self._pressures.append(m.pressure)
        predicted = measured = math.nan
        if len(self._pressures) > self.steps:
            # the window's first N steps predict the change up to this step
            predicted = sum(self._changes) - self._changes[-1]
            spread = sum(self._spreads) - self._spreads[-1]
            measured = m.pressure - self._pressures[0]
            evidence = abs(predicted) - spread  # the least |change| the declared press gives
            run = 0
            if evidence >= s.frozen_change:
                ratio = abs(measured) / evidence
                self.frozen_margin = min(self.frozen_margin, ratio)
                if ratio < s.frozen_ratio:
                    run = self._run + 1
            self._run = run
            if self._run >= s.frozen_confirm and not self.frozen:
                self.frozen = True
                self.frozen_at = time
                self.frozen_evidence = (predicted, measured)
                self.frozen_count += 1

        residual = bound = math.nan
        if s.load_stiffness > 0.0 and m.piston_position > 0.0:
            spring = s.load_stiffness / self.constants.area_cap * m.piston_position
            raw = m.pressure - s.contact_pressure - spring
            if math.isnan(self._residual):
                self._residual, self._spring = raw, spring
            else:
                self._residual += self.load_gain * (raw - self._residual)
                self._spring += self.load_gain * (spring - self._spring)
            residual = self._residual
            bound = s.load_uncertainty * abs(self._spring) + s.load_margin
            self.load_margin = max(self.load_margin, abs(residual) / bound)
            self._beyond = self._beyond + 1 if abs(residual) > bound else 0
        else:
            self._residual = math.nan
            self._beyond = 0
        mismatch = self._beyond > self.hold_steps
        if mismatch and not self.load_mismatch:
            self.load_mismatches += 1
            if self.load_mismatch_at is None:
                self.load_mismatch_at = time
        self.load_mismatch = mismatch
        self.status = FaultStatus(self.frozen, mismatch, predicted, measured, residual, bound)
        return self.status

    def describe(self) -> str | None:
        """A line for the log and /diagnostics naming the sensor, or None when healthy."""
        st = self.status
        if self.frozen:
            predicted, measured = self.frozen_evidence
            return (
                f"pressure sensor frozen at t = {self.frozen_at:.3f} s: the measured swashplate, "
                f"spool and piston must change the pressure by "
                f"{predicted * 1e-5:+.1f} bar over {self.settings.window * 1e3:g} ms, "
                f"the pressure sensor reads {measured * 1e-5:+.2f} bar"
            )
        if st.load_mismatch:
            return (
                f"pressure sensor disagrees with the load relation by "
                f"{st.load_residual * 1e-5:+.1f} bar (bound {st.load_bound * 1e-5:.1f} bar): "
                "bias or drift of the pressure sensor (or a changed load)"
            )
        return None
