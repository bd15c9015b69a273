"""Grey-box identification of the press model (1)-(10) from a recording of the contract's topics.

The fit uses only what every driver publishes: ``pressure`` (P1), ``actuator_state`` (x_p, x_p',
alpha, alpha', x_v, x_v') and ``actuator_command`` (u_alpha, u_v).  It runs in three stages, each
a :func:`scipy.optimize.least_squares` problem whose residuals are a measured signal minus the
model's response:

1. **Actuators** (5)/(8): the swashplate and the spool, each simulated from the recorded
   commands (held over each period, as the press holds them) in short windows that start from the
   measured position and velocity; residual: the measured position.  Parameters: natural
   frequency and damping of each, and the spool's position gain k_x [m/V].  The magnitude and
   rate limits are the base plant's (a data-sheet value, not fitted).
2. **Piston on the workpiece** (1): the force balance ``m x_p'' = A1 P1 - k x_p - c x_p' -
   A2 P2 + m g`` integrated over pairs of periods in contact (Simpson's rule), with P1 the
   measured pressure (the only noisy signal of the balance, so the residual is the sensor's
   noise); parameters: the contact stiffness k and damping c (mass, areas and rod pressure are
   the base plant's).
3. **Pressure** (9)-(10): P1 simulated over windows of ``window`` seconds with the full plant
   right-hand side (:func:`hydro_press_control.model.plant_derivatives`, RK4 as the press), the
   piston and actuator states reset to their measurements at every step (multiple shooting,
   driven by the measured actuators), each window's initial pressure a free parameter;
   residual: the measured pressure.  Parameters: pump flow gain k_p, valve flow gain k_q, bulk
   modulus, dead volume and leakage Ct, fitted in the coordinates of
   :data:`PRESSURE_COORDINATES` (see :func:`compliance` for why).

Uncertainty: the covariance ``s^2 (J^T J)^-1`` of each stage's estimate (s^2 the residual
variance), whose diagonal gives the 95 % intervals; where the cost is not quadratic over that
interval (checked along the linearised profile path of each parameter), the interval is the
likelihood-ratio one, found on that path.  The Jacobian's covariance takes the residuals as
white; in the closed loop the sensor's noise moves the press, and the residuals of a window
correlate.  So a block bootstrap over the pressure fit's windows (and over 0.2 s runs of the
piston balance) resamples whole windows, refitted linearly (:func:`block_bootstrap`), and each
interval is the wider of the two.  A parameter is *identifiable* when its 95 % interval is
narrower than :data:`IDENTIFIABLE_HALF_WIDTH` of its scale; the report says which are not (the
split of the compliance into bulk modulus and dead volume, typically: only their ratio acts
while the ram rests on the workpiece) and which combinations the data determine instead.

Validation: the identified model is simulated from the recorded commands alone (actuators
included) over windows of ``validation_window`` seconds of the part of the recording not used
for fitting, started from the measured state; the pressure error's rms and maximum are reported.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hydro_press_control import model, topics
from hydro_press_control._jit import njit
from hydro_press_control.parameters import (
    PLANT_SPECS,
    ControllerParameters,
    GovernorParameters,
    ParameterError,
    PlantParameters,
)
from hydro_press_control.profiles import Segment, SetpointProfile
from hydro_press_control.rk4 import rk4_stepper
from hydro_press_control.series import RunSeries

__all__ = [
    "IDENTIFIED_PARAMETERS",
    "Estimate",
    "IdentificationError",
    "IdentificationOptions",
    "IdentificationResult",
    "Validation",
    "identification_profile",
    "identify",
    "validate",
]

ProgressCallback = Callable[[str], None]

#: A parameter counts as identifiable when its 95 % interval's half-width is at most this
#: fraction of its scale (its estimate; for the leakage, :data:`LEAKAGE_SCALE`).
IDENTIFIABLE_HALF_WIDTH = 0.05

#: The press_plant parameters the identification estimates, in the order of its reports.
IDENTIFIED_PARAMETERS: tuple[str, ...] = (
    "pump_flow_gain",
    "valve_flow_gain",
    "valve_position_gain",
    "bulk_modulus",
    "dead_volume",
    "leakage_coefficient",
    "contact_stiffness",
    "contact_damping",
    "pump_natural_frequency",
    "pump_damping",
    "valve_natural_frequency",
    "valve_damping",
)


class IdentificationError(ValueError):
    """A recording cannot identify the model; the message names the reason."""


# --------------------------------------------------------------------------------------------
# The excitation profile
# --------------------------------------------------------------------------------------------

#: Levels of the fast steps: every step is 20 to 100 % of the band, up and down in turn.
_FAST_LEVELS = (
    0.9,
    0.1,
    1.0,
    0.0,
    0.8,
    0.2,
    0.95,
    0.05,
    0.7,
    0.3,
    1.0,
    0.1,
    0.6,
    0.0,
    0.9,
    0.4,
    1.0,
    0.0,
    0.5,
    0.85,
    0.15,
    0.75,
    0.25,
    0.9,
)
#: Levels of the small steps (5 % of the band, in a pseudo-random order) and their holds [s].
_SMALL_STEPS = (
    (0.55, 0.1),
    (0.5, 0.2),
    (0.45, 0.1),
    (0.5, 0.1),
    (0.55, 0.2),
    (0.45, 0.2),
    (0.5, 0.1),
    (0.55, 0.2),
)


def _excitation() -> tuple[tuple[float, float, float], ...]:
    """The segments of :data:`EXCITATION` (see there)."""
    segments: list[tuple[float, float, float]] = []
    t = 0.3
    for level in _FAST_LEVELS:
        segments.append((round(t, 3), level, 0.0))
        t += 0.25
    for level, hold in ((0.0, 1.0), (1.0, 1.0), (0.5, 1.0)):
        segments.append((round(t, 3), level, 0.0))
        t += hold
    for level, ramp, hold in ((0.9, 1.5, 0.5), (0.1, 1.0, 0.5), (0.8, 0.5, 0.5)):
        segments.append((round(t, 3), level, ramp))
        t += ramp + hold
    for level in reversed(_FAST_LEVELS):
        segments.append((round(t, 3), level, 0.0))
        t += 0.25
    for level, hold in _SMALL_STEPS:
        segments.append((round(t, 3), level, 0.0))
        t += hold
    t = 21.0  # the pressing cycle: left out of the fit by the default validation fraction
    for level, ramp, hold in (
        (0.7, 1.0, 0.5),
        (0.85, 0.0, 1.0),
        (0.35, 0.0, 1.0),
        (0.95, 0.5, 0.5),
        (0.05, 0.0, 1.0),
        (0.5, 0.0, 1.5),
    ):
        segments.append((t, level, ramp))
        t += ramp + hold
    return tuple(segments)


#: The identification excitation as (at [s], level, ramp [s]); a level is a fraction of the
#: pressure band (0: its low end, 1: its high end).  Why each part is there:
#:
#: - 24 steps of 20 to 100 % of the band, up and down in turn, 0.25 s apart (0.3-6.3 s, again
#:   in the reverse order at 13.8-19.8 s): large flows through the valve in both directions at
#:   its rate and stroke limits, the ram pressed into the workpiece and let back.  The ram's
#:   ringing on oil and workpiece after each valve reversal is what tells the flow gains' scale
#:   from the capacitance (see docs/identification.md); 0.25 s lets it and the governor settle;
#: - holds of 1 s at the band's ends and middle (6.3-9.3 s), where only the leakage flows;
#: - three ramps of 0.5 to 1.6 band/s (9.3-13.8 s): a steady pump flow at three swashplate
#:   angles, up and down;
#: - 5 % steps in a pseudo-random order and rhythm (19.8-21 s): small flows;
#: - a pressing cycle (21-28 s), left out of the fit by the default validation fraction (25 %).
EXCITATION: tuple[tuple[float, float, float], ...] = _excitation()
#: Initial setpoint level and duration [s] of the excitation.
EXCITATION_INITIAL = 0.10
EXCITATION_DURATION = 28.0
#: The band of the built-in ``config/profiles/identification.yaml`` [Pa].
DEFAULT_BAND = (2.0e6, 1.5e7)
#: Narrowest band the excitation is made for [Pa]: below, the flows are too small to separate
#: the valve from the leakage in 0.05 bar of sensor noise.
MIN_BAND_WIDTH = 1.0e6


def identification_profile(
    low: float = DEFAULT_BAND[0],
    high: float = DEFAULT_BAND[1],
    governor: GovernorParameters | None = None,
    name: str = "identification",
) -> SetpointProfile:
    """The identification excitation :data:`EXCITATION` scaled into the band ``[low, high]`` [Pa].

    Parameters
    ----------
    low, high : float
        The pressure band [Pa]: every setpoint lies in it.  The governor keeps every actuator
        command inside its limits (24)-(25) on the way.
    governor : GovernorParameters, optional
        The band must lie within its ``[setpoint_min, setpoint_max]`` (default: the package's).
    name : str
        The profile's name.

    Raises
    ------
    ParameterError
        If the band is not finite, reversed, narrower than :data:`MIN_BAND_WIDTH` or outside
        the governor's setpoint range.
    """
    governor = governor or GovernorParameters.default()
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ParameterError(f"--band {low!r} {high!r}: both ends must be finite")
    if high - low < MIN_BAND_WIDTH:
        raise ParameterError(
            f"--band {low:g} {high:g} Pa: the band must be at least {MIN_BAND_WIDTH:g} Pa "
            f"({MIN_BAND_WIDTH / 1e5:g} bar) wide, low below high"
        )
    if low < governor.setpoint_min or high > governor.setpoint_max:
        raise ParameterError(
            f"--band {low:g} {high:g} Pa: outside the governor's setpoint range "
            f"[{governor.setpoint_min:g}, {governor.setpoint_max:g}] Pa"
        )
    span = high - low

    def level(fraction: float) -> float:
        return float(round(low + fraction * span, 1))

    return SetpointProfile(
        name=name,
        initial=level(EXCITATION_INITIAL),
        duration=EXCITATION_DURATION,
        segments=tuple(Segment(at, level(f), ramp) for at, f, ramp in EXCITATION),
        description=(
            f"identification excitation in {low / 1e5:g}..{high / 1e5:g} bar: 48 steps of "
            "20-100 % of the band both ways, holds, ramps at three rates, 5 % steps, a pressing "
            "cycle for validation"
        ),
    )


# --------------------------------------------------------------------------------------------
# Kernels: the model's response over windows (numba)
# --------------------------------------------------------------------------------------------


@njit
def _actuator_derivatives(
    state: tuple[float, float],
    command: float,
    bandwidth: float,
    velocity_gain: float,
    position_max: float,
    rate_max: float,
) -> tuple[float, float]:
    """``(a', a'')`` of one actuator (5)/(8), symmetric limits."""
    return state[1], model.actuator_acceleration(
        state[0],
        state[1],
        command,
        bandwidth,
        velocity_gain,
        -position_max,
        position_max,
        -rate_max,
        rate_max,
    )


_actuator_rk4 = rk4_stepper(_actuator_derivatives)


@njit
def actuator_response(
    starts: np.ndarray,
    lengths: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    command: np.ndarray,
    gain: float,
    bandwidth: float,
    velocity_gain: float,
    position_max: float,
    rate_max: float,
    period: float,
    substeps: int,
    out: np.ndarray,
) -> None:
    """One actuator (5)/(8) over windows, from the measured state and the held commands.

    Window ``w`` covers the steps ``starts[w] .. starts[w] + lengths[w] - 1``; it starts at the
    measured ``position`` and ``velocity`` and is driven by ``gain * command[k]`` held over each
    period (RK4, ``substeps`` per period, as the press).  ``out[k]`` is the simulated position
    at step k of a window (other entries are left as they are).
    """
    dt = period / substeps
    for w in range(starts.size):
        k0 = starts[w]
        x: tuple[float, ...] = (position[k0], velocity[k0])
        for j in range(lengths[w]):
            k = k0 + j
            out[k] = x[0]
            if j == lengths[w] - 1:
                break
            u = gain * command[k]
            for _ in range(substeps):
                x = _actuator_rk4(x, dt, (u, bandwidth, velocity_gain, position_max, rate_max))


@njit
def pressure_response(
    initial: np.ndarray,
    starts: np.ndarray,
    lengths: np.ndarray,
    measured: np.ndarray,
    u_alpha: np.ndarray,
    u_v: np.ndarray,
    pc: model.PlantConstants,
    period: float,
    substeps: int,
    out: np.ndarray,
) -> None:
    """The cap-side pressure (9)-(10) over windows, driven by the measured piston and actuators.

    ``measured[k]`` is the plant state of (9) at step k as measured (its pressure entry is not
    used).  Window ``w`` starts at the pressure ``initial[w]``; at every step the piston and
    actuator states are reset to their measurements and the full right-hand side
    (:func:`model.plant_derivatives`) is integrated over one period with the recorded commands.
    ``out[k]`` is the simulated pressure at step k of a window.
    """
    state = np.empty(model.PLANT_STATE_SIZE)
    for w in range(starts.size):
        k0 = starts[w]
        p = initial[w]
        for j in range(lengths[w]):
            k = k0 + j
            out[k] = p
            if j == lengths[w] - 1:
                break
            for i in range(model.PLANT_STATE_SIZE):
                state[i] = measured[k, i]
            state[model.P1] = p
            model.plant_advance(state, u_alpha[k], u_v[k], pc, period, substeps)
            p = state[model.P1]


@njit
def plant_response(
    starts: np.ndarray,
    lengths: np.ndarray,
    measured: np.ndarray,
    u_alpha: np.ndarray,
    u_v: np.ndarray,
    pc: model.PlantConstants,
    period: float,
    substeps: int,
    out: np.ndarray,
) -> None:
    """The whole press (9) over windows, from the measured state and the recorded commands only.

    Window ``w`` starts at ``measured[starts[w]]``; ``out[k]`` is the simulated pressure.
    """
    state = np.empty(model.PLANT_STATE_SIZE)
    for w in range(starts.size):
        k0 = starts[w]
        for i in range(model.PLANT_STATE_SIZE):
            state[i] = measured[k0, i]
        for j in range(lengths[w]):
            k = k0 + j
            out[k] = state[model.P1]
            if j == lengths[w] - 1:
                break
            model.plant_advance(state, u_alpha[k], u_v[k], pc, period, substeps)


# --------------------------------------------------------------------------------------------
# The recording
# --------------------------------------------------------------------------------------------

#: The actuator_state signals the fit needs (positions; a missing velocity is differentiated).
NEEDED_SIGNALS = ("piston_position", "swashplate_angle", "valve_position")
#: The topics a recording must hold: what a press driver publishes and what it is commanded
#: (docs/driver_contract.md); the setpoint and reference are not used.
NEEDED_TOPICS = (topics.PRESSURE, topics.ACTUATOR_STATE, topics.ACTUATOR_COMMAND)


@dataclass(frozen=True)
class Record:
    """One recording on its step grid, as the fit reads it.

    ``measured[k]`` is the plant state of (9) at step k (x_p, x_p', P1, alpha, alpha', x_v,
    x_v'); ``valid[k]`` says whether step k and its command are usable (finite); steps below
    ``n_fit`` are fitted, the others validate.
    """

    label: str
    ts: float
    t: np.ndarray
    measured: np.ndarray
    u_alpha: np.ndarray
    u_v: np.ndarray
    valid: np.ndarray
    n_fit: int

    @property
    def pressure(self) -> np.ndarray:
        """The measured pressure [Pa]."""
        return self.measured[:, model.P1]

    @property
    def size(self) -> int:
        """Steps."""
        return int(self.t.size)


def _velocity(position: np.ndarray, velocity: np.ndarray | None, ts: float) -> np.ndarray:
    if velocity is not None and np.isfinite(velocity).all():
        return np.asarray(velocity, dtype=float)
    return np.gradient(np.asarray(position, dtype=float), ts)


def noise_level(pressure: np.ndarray) -> float:
    """Robust estimate of the white noise on ``pressure`` [Pa] from its second differences.

    ``median(|d2|) / 0.6745 / sqrt(6)``: the second difference of white noise has variance
    ``6 sigma^2``; the median ignores the steps' transients.
    """
    d2 = np.diff(np.asarray(pressure, dtype=float), 2)
    d2 = d2[np.isfinite(d2)]
    if d2.size == 0:
        return 0.0
    return float(np.median(np.abs(d2)) / 0.6745 / math.sqrt(6.0))


def record_of(series: RunSeries, validation_fraction: float, label: str = "") -> Record:
    """The :class:`Record` of a recorded run (``pressure``, ``actuator_state``, commands).

    Raises
    ------
    IdentificationError
        If ``actuator_state`` is missing (no piston, swashplate or valve position) or the run
        is too short.
    """
    name = label or str(series.metadata.get("source") or series.label or "run")
    missing = [s for s in NEEDED_SIGNALS if getattr(series, s) is None]
    if missing:
        raise IdentificationError(
            f"{name}: missing topic actuator_state (no {', '.join(missing)}): the "
            "identification needs pressure, actuator_state (piston, swashplate, valve) and "
            "actuator_command"
        )
    ts = float(series.ts)
    x_p = np.asarray(series.piston_position, dtype=float)
    alpha = np.asarray(series.swashplate_angle, dtype=float)
    x_v = np.asarray(series.valve_position, dtype=float)
    measured = np.column_stack(
        [
            x_p,
            _velocity(x_p, series.piston_velocity, ts),
            np.asarray(series.pressure, dtype=float),
            alpha,
            _velocity(alpha, series.swashplate_rate, ts),
            x_v,
            _velocity(x_v, series.valve_velocity, ts),
        ]
    )
    u_alpha = np.asarray(series.u_alpha, dtype=float)
    u_v = np.asarray(series.u_v, dtype=float)
    valid = np.isfinite(measured).all(axis=1) & np.isfinite(u_alpha) & np.isfinite(u_v)
    n = int(series.t.size)
    if n * ts < MIN_RECORDING:
        raise IdentificationError(
            f"{name}: {n * ts:.3g} s recorded; the identification needs at least "
            f"{MIN_RECORDING:g} s"
        )
    n_fit = n - round(validation_fraction * n)
    return Record(
        name,
        ts,
        np.asarray(series.t, dtype=float),
        measured,
        np.where(np.isfinite(u_alpha), u_alpha, 0.0),
        np.where(np.isfinite(u_v), u_v, 0.0),
        valid,
        n_fit,
    )


#: Shortest recording the identification takes [s].
MIN_RECORDING = 2.0


def check_excitation(records: Sequence[Record], base: PlantParameters) -> float:
    """Refuse recordings that cannot identify anything; return the pressure noise level [Pa].

    Raises
    ------
    IdentificationError
        No excitation (the pressure, the valve or the swashplate hardly move over the fitted
        part), or the actuators saturated throughout.
    """
    pressure = np.concatenate([r.pressure[: r.n_fit][r.valid[: r.n_fit]] for r in records])
    names = ", ".join(r.label for r in records)
    if pressure.size < 100:
        raise IdentificationError(f"{names}: fewer than 100 usable steps to fit")
    sigma = noise_level(pressure)
    span = float(np.percentile(pressure, 99) - np.percentile(pressure, 1))
    if span < max(20.0 * sigma, MIN_PRESSURE_SPAN):
        raise IdentificationError(
            f"{names}: no excitation: the pressure spans {span / 1e5:.3g} bar (noise "
            f"{sigma / 1e5:.3g} bar); record the identification profile "
            "(hydro-press-sim --case identification, or the pressure_profile node with "
            "case: identification)"
        )
    for what, column, limit in (
        ("swashplate", model.ALPHA, base.swashplate_angle_max),
        ("valve spool", model.X_V, base.valve_position_max),
    ):
        values = np.concatenate(
            [r.measured[: r.n_fit, column][r.valid[: r.n_fit]] for r in records]
        )
        at_limit = np.abs(values) >= SATURATED * limit
        if at_limit.mean() > MAX_SATURATED_SHARE:
            raise IdentificationError(
                f"{names}: the {what} is saturated throughout ({100 * at_limit.mean():.0f} % "
                f"of the steps at its limit {limit:g}): its flow is not excited"
            )
        if float(np.std(values)) < 1e-3 * limit:
            raise IdentificationError(
                f"{names}: no excitation: the {what} does not move (standard deviation "
                f"{np.std(values):.3g}, limit {limit:g})"
            )
    return sigma


#: Least pressure span of a recording that can identify anything [Pa].
MIN_PRESSURE_SPAN = 5.0e5
#: An actuator within this fraction of its magnitude limit counts as saturated.
SATURATED = 0.99
#: Largest share of saturated steps that still identifies the actuator's flow.
MAX_SATURATED_SHARE = 0.9


def _windows(
    record: Record, length: int, validation: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Start steps and lengths of the windows over the fitted (or validation) part.

    A window holds only valid steps; windows shorter than a quarter of ``length`` are dropped.
    """
    lo, hi = (record.n_fit, record.size) if validation else (0, record.n_fit)
    starts: list[int] = []
    lengths: list[int] = []
    k = lo
    valid = record.valid
    while k < hi:
        if not valid[k]:
            k += 1
            continue
        end = k
        while end < min(k + length, hi) and valid[end]:
            end += 1
        if end - k >= max(length // 4, 3):
            starts.append(k)
            lengths.append(end - k)
        k = end
    return np.asarray(starts, dtype=np.int64), np.asarray(lengths, dtype=np.int64)


# --------------------------------------------------------------------------------------------
# Estimates and their uncertainty
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Estimate:
    """One identified quantity.

    Attributes
    ----------
    name : str
        press_plant parameter name (or a combination such as ``bulk_modulus/dead_volume``).
    estimate : float
        The least-squares estimate, in the parameter's unit.
    ci95 : tuple of float
        95 % interval ``(low, high)``.
    std : float
        Standard error (from the Jacobian) in the parameter's unit.
    identifiable : bool
        Whether the interval's half-width is within :data:`IDENTIFIABLE_HALF_WIDTH` of the
        parameter's scale.
    stage : str
        The fit: ``pump actuator``, ``valve actuator``, ``piston`` or ``pressure``.
    base : float
        The base model's value (the fit's starting point).
    interval : str
        ``jacobian`` (s^2 (J^T J)^-1, checked quadratic along the profile path),
        ``likelihood ratio`` (where the cost was not quadratic: the endpoints where the cost
        rises by chi2(1, 0.95) s^2 along that path) or ``block bootstrap`` (where the
        bootstrap's percentile interval over the windows was wider: :func:`block_bootstrap`).
    """

    name: str
    estimate: float
    ci95: tuple[float, float]
    std: float
    identifiable: bool
    stage: str
    base: float
    interval: str = "jacobian"

    def to_dict(self) -> dict[str, Any]:
        """The entry of ``identified.json``."""
        return {
            "estimate": self.estimate,
            "ci95": [self.ci95[0], self.ci95[1]],
            "identifiable": self.identifiable,
            "std": self.std,
            "base": self.base,
            "stage": self.stage,
            "interval": self.interval,
        }


#: chi-square quantile of one degree of freedom at 95 %.
CHI2_95 = 3.841458820694124
#: The cost along the profile path is taken as quadratic when its rise at the Jacobian's 95 %
#: endpoint is within this fraction of chi2(1, 0.95).
QUADRATIC_TOLERANCE = 0.25


@dataclass(frozen=True)
class _Quantity:
    """A reported quantity as a function of the fit's global coordinates z.

    ``coordinate(z)`` is the quantity in a coordinate where the fit is close to linear (the
    logarithm of a positive parameter, the leakage itself); ``value(u)`` maps it back to the
    parameter's unit.  ``reference`` is the scale of the identifiability test (0: the
    estimate's magnitude).
    """

    name: str
    coordinate: Callable[[np.ndarray], float]
    value: Callable[[float], float]
    base: float
    reference: float = 0.0

    def gradient(self, z: np.ndarray) -> np.ndarray:
        """The coordinate's gradient in z (central differences)."""
        g = np.zeros(z.size)
        for i in range(z.size):
            e = np.zeros(z.size)
            e[i] = 1e-6
            g[i] = (self.coordinate(z + e) - self.coordinate(z - e)) / 2e-6
        return g


def _log_quantity(name: str, index: int, scale: float, base: float) -> _Quantity:
    """``scale * exp(z[index])``."""
    return _Quantity(name, lambda z: float(z[index]), lambda u: scale * math.exp(u), base)


def _linear_quantity(name: str, index: int, scale: float, base: float) -> _Quantity:
    """``scale * z[index]``, tested against ``scale`` for identifiability."""
    return _Quantity(name, lambda z: float(z[index]), lambda u: scale * u, base, abs(scale))


@dataclass
class StageFit:
    """A fitted stage: its estimates and the diagnostics of its Jacobian.

    Attributes
    ----------
    name : str
        Stage name.
    estimates : dict of str to Estimate
        Its quantities.
    residual_rms : float
        Root mean square residual (in the residual's unit: Pa, rad or m).
    residuals : int
        Number of residuals.
    singular_values : list of float
        Of the global Jacobian in the fit's coordinates (nuisance parameters projected out).
    condition : float
        Their ratio, largest over smallest.
    correlations : list of (str, str, float)
        Pairs of fitted quantities whose estimates correlate by more than 0.9.
    weakest : dict of str to float
        The direction of the smallest singular value, by quantity.
    traces : dict
        ``t``, ``measured``, ``simulated`` arrays of the fitted samples (for the figures).
    nfev : int
        Residual evaluations.
    """

    name: str
    estimates: dict[str, Estimate]
    residual_rms: float
    residuals: int
    singular_values: list[float]
    condition: float
    correlations: list[tuple[str, str, float]]
    weakest: dict[str, float]
    traces: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    nfev: int = 0

    def to_dict(self) -> dict[str, Any]:
        """Diagnostics for ``identified.json``."""
        return {
            "residual_rms": self.residual_rms,
            "residuals": self.residuals,
            "singular_values": self.singular_values,
            "condition": self.condition,
            "correlations": [[a, b, r] for a, b, r in self.correlations],
            "weakest_direction": self.weakest,
            "evaluations": self.nfev,
        }


def _schur_information(
    jac: Any, n_global: int, blocks: Sequence[tuple[int, int]] | None
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """``J^T J`` of the global coordinates with the nuisance columns projected out.

    ``blocks[j] = (row_start, row_end)``: the residual rows of nuisance column ``n_global + j``
    (a window's initial pressure acts on its own window only).  Returns the information matrix,
    the dense global Jacobian and the nuisance columns' row vectors.
    """
    if hasattr(jac, "toarray"):
        jac = jac.tocsc()
        jg = jac[:, :n_global].toarray()
    else:
        jg = np.asarray(jac[:, :n_global])
    info = jg.T @ jg
    columns: list[np.ndarray] = []
    for j, (r0, r1) in enumerate(blocks or ()):
        col = jac[r0:r1, n_global + j]
        s = np.asarray(col.toarray()).ravel() if hasattr(col, "toarray") else np.asarray(col)
        columns.append(s)
        ss = float(s @ s)
        if ss > 0.0:
            b = jg[r0:r1].T @ s
            info -= np.outer(b, b) / ss
    return info, jg, columns


def _polish(
    fun: Callable[[np.ndarray], np.ndarray],
    z: np.ndarray,
    r: np.ndarray,
    n_global: int,
    blocks: Sequence[tuple[int, int]] | None,
    info: np.ndarray,
    jg: np.ndarray,
    nuisance: Sequence[np.ndarray],
) -> tuple[np.ndarray, np.ndarray, int]:
    """Up to :data:`POLISH_STEPS` Gauss-Newton steps after the optimiser: ``(z, r, evaluations)``.

    Each step is in the global coordinates with the nuisance eliminated (the trust region's
    iterative solver stops short along the weakest direction), and kept only if it lowers the
    cost.
    """
    evaluations = 0
    for _ in range(POLISH_STEPS):
        grad = jg.T @ r
        for j, (r0, r1) in enumerate(blocks or ()):
            sj = nuisance[j]
            ss = float(sj @ sj)
            if ss > 0.0:
                grad -= (jg[r0:r1].T @ sj) * float(sj @ r[r0:r1]) / ss
        step = np.zeros_like(z)
        step[:n_global] = -np.linalg.pinv(info) @ grad
        for j, (r0, r1) in enumerate(blocks or ()):
            sj = nuisance[j]
            ss = float(sj @ sj)
            if ss > 0.0:
                step[n_global + j] = -float(sj @ (r[r0:r1] + jg[r0:r1] @ step[:n_global])) / ss
        trial = fun(z + step)
        evaluations += 1
        if not float(trial @ trial) < float(r @ r):
            break
        z, r = z + step, trial
    return z, r, evaluations


def _interval_ends(
    path_cost: Callable[[np.ndarray, float], float],
    direction: np.ndarray,
    u: float,
    half: float,
) -> tuple[tuple[float, float], str]:
    """The 95 % interval's ends in the coordinate ``u`` and how they were found.

    Along the linearised profile path ``direction`` (whose unit step reaches the Jacobian's
    endpoint ``u +- half``): where the cost rise there is chi2(95 %) to within
    :data:`QUADRATIC_TOLERANCE`, that endpoint ("jacobian"); else the point where the rise is
    chi2(95 %) ("likelihood ratio"), at most 4 times as far.
    """
    from scipy.optimize import brentq

    how = "jacobian"
    ends = []
    for sign in (-1.0, 1.0):
        rise = path_cost(sign * direction, 1.0)
        if abs(rise / CHI2_95 - 1.0) <= QUADRATIC_TOLERANCE or not math.isfinite(rise):
            ends.append(u + sign * half)
            continue
        how = "likelihood ratio"
        t_max = 4.0
        if path_cost(sign * direction, t_max) < CHI2_95:
            ends.append(u + sign * half * t_max)
            continue
        t = brentq(lambda t, d=sign * direction: path_cost(d, t) - CHI2_95, 1e-3, t_max)
        ends.append(u + sign * half * t)
    return (ends[0], ends[1]), how


def _strong_correlations(
    cov: np.ndarray, coordinate_names: Sequence[str], n_global: int
) -> list[tuple[str, str, float]]:
    """The pairs of global coordinates whose estimates correlate by more than 0.9 in size."""
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    correlations = []
    for i in range(n_global):
        for j in range(i + 1, n_global):
            if sd[i] > 0 and sd[j] > 0:
                rho = float(cov[i, j] / (sd[i] * sd[j]))
                if abs(rho) > 0.9:
                    correlations.append((coordinate_names[i], coordinate_names[j], rho))
    return correlations


def _bootstrap_steps(
    jg: np.ndarray,
    r: np.ndarray,
    blocks: Sequence[tuple[int, int]] | None,
    nuisance: Any,
    bootstrap_rows: int,
    bootstrap_group: int,
) -> np.ndarray | None:
    """The block bootstrap's parameter steps (:func:`block_bootstrap`), None if too few blocks.

    The blocks are the nuisance blocks (the windows) or, without nuisance, runs of
    ``bootstrap_rows`` consecutive rows (0: no bootstrap).
    """
    if blocks:
        boot_blocks: list[tuple[int, int]] = list(blocks)
    elif bootstrap_rows > 0:
        boot_blocks = [
            (a, min(a + bootstrap_rows, r.size)) for a in range(0, r.size, bootstrap_rows)
        ]
    else:
        boot_blocks = []
    if len(boot_blocks) < MIN_BOOTSTRAP_BLOCKS * bootstrap_group:
        return None
    return block_bootstrap(jg, r, boot_blocks, nuisance if blocks else None, group=bootstrap_group)


def _stage_fit(
    name: str,
    fun: Callable[[np.ndarray], np.ndarray],
    z0: np.ndarray,
    n_global: int,
    quantities: Sequence[_Quantity],
    coordinate_names: Sequence[str],
    *,
    blocks: Sequence[tuple[int, int]] | None = None,
    jac_sparsity: Any = None,
    residual_unit: float = 1.0,
    resolution: float = 0.0,
    bootstrap_rows: int = 0,
    bootstrap_group: int = 1,
    progress: ProgressCallback | None = None,
) -> tuple[StageFit, np.ndarray]:
    """Least squares of ``fun`` from ``z0``; estimates with 95 % intervals; diagnostics.

    ``fun(z)`` returns residuals scaled by ``1 / residual_unit``; the first ``n_global``
    coordinates are the parameters, the others nuisance (one per block of rows).
    ``resolution`` [the residual's unit] is the least residual standard deviation the
    intervals assume: a noise-free signal (a simulated actuator) still has a finite resolution.
    The block bootstrap (:func:`block_bootstrap`) resamples the nuisance blocks (the windows,
    ``bootstrap_group`` consecutive ones together) or, without nuisance, runs of
    ``bootstrap_rows`` consecutive rows (0: no bootstrap); each
    interval is the wider of the Jacobian's (or likelihood-ratio) one and the bootstrap's.
    """
    from scipy.optimize import least_squares

    counter = {"n": 0, "shown": time.perf_counter()}

    def counted(z: np.ndarray) -> np.ndarray:
        counter["n"] += 1
        r = fun(z)
        now = time.perf_counter()
        if progress is not None and now - counter["shown"] > PROGRESS_INTERVAL:
            counter["shown"] = now
            progress(
                f"{name}: {counter['n']} evaluations, rms residual "
                f"{residual_unit * math.sqrt(float(r @ r) / r.size):.4g}"
            )
        return r

    kwargs: dict[str, Any] = {"method": "trf", "x_scale": "jac", "max_nfev": MAX_EVALUATIONS}
    if jac_sparsity is not None:
        kwargs.update(
            jac_sparsity=jac_sparsity, tr_solver="lsmr", tr_options={"atol": 1e-12, "btol": 1e-12}
        )
    result = least_squares(counted, z0, **kwargs)
    for _ in range(RESTARTS):
        # the trust region's iterative solver can stall in a weak direction: start it again
        again = least_squares(counted, result.x, **kwargs)
        improved = again.cost < result.cost * (1.0 - 1e-6)
        if again.cost <= result.cost:
            result = again
        if not improved:
            break
    z = result.x
    r = result.fun
    dof = max(r.size - z.size, 1)
    s2 = float(r @ r) / dof
    info, jg, nuisance = _schur_information(result.jac, n_global, blocks)
    z, r, polish_evaluations = _polish(fun, z, r, n_global, blocks, info, jg, nuisance)
    counter["n"] += polish_evaluations
    s2 = max(float(r @ r) / dof, (resolution / residual_unit) ** 2)
    cov = s2 * np.linalg.pinv(info)
    steps = _bootstrap_steps(jg, r, blocks, nuisance, bootstrap_rows, bootstrap_group)
    # singular values of the projected problem: sqrt of the information's eigenvalues
    eig, vec = np.linalg.eigh(info)
    sv = np.sqrt(np.clip(eig[::-1], 0.0, None))
    weakest = vec[:, 0]
    cost0 = float(r @ r)

    def path_cost(direction: np.ndarray, t: float) -> float:
        """The cost rise [s^2 units] at ``z + t * direction``, nuisance adjusted linearly."""
        dz = np.zeros_like(z)
        dz[:n_global] = t * direction
        for j, (r0, r1) in enumerate(blocks or ()):
            s = nuisance[j]
            ss = float(s @ s)
            if ss > 0.0:
                dz[n_global + j] = -float(s @ (jg[r0:r1] @ (t * direction))) / ss
        rr = fun(z + dz)
        return (float(rr @ rr) - cost0) / s2

    estimates: dict[str, Estimate] = {}
    zg = z[:n_global]
    for q in quantities:
        g = q.gradient(zg)
        var = float(g @ cov @ g)
        sd_u = math.sqrt(max(var, 0.0))
        u = q.coordinate(zg)
        half = 1.959963984540054 * sd_u
        lo_u, hi_u = u - half, u + half
        how = "jacobian"
        if var > 0.0:
            direction = (cov @ g) / var * half  # the linearised profile path to the endpoint
            (lo_u, hi_u), how = _interval_ends(path_cost, direction, u, half)
        if steps is not None:
            # the block bootstrap's percentile interval, where it is wider
            shifts = steps @ g
            low_b, high_b = np.percentile(shifts, [2.5, 97.5])
            if u + low_b < lo_u or u + high_b > hi_u:
                how = "block bootstrap"
            lo_u, hi_u = min(lo_u, u + float(low_b)), max(hi_u, u + float(high_b))
        value = q.value(u)
        ci = (q.value(lo_u), q.value(hi_u))
        std = abs(q.value(u + sd_u) - q.value(u - sd_u)) / 2.0
        reference = q.reference or abs(value)
        identifiable = bool(
            math.isfinite(ci[0])
            and math.isfinite(ci[1])
            and abs(ci[1] - ci[0]) / 2.0 <= IDENTIFIABLE_HALF_WIDTH * reference
        )
        estimates[q.name] = Estimate(
            q.name, value, (min(ci), max(ci)), std, identifiable, name, q.base, how
        )
    correlations = _strong_correlations(cov, coordinate_names, n_global)
    stage = StageFit(
        name,
        estimates,
        residual_unit * math.sqrt(float(r @ r) / r.size),
        int(r.size),
        [float(v) for v in sv],
        float(sv[0] / sv[-1]) if sv.size and sv[-1] > 0 else math.inf,
        correlations,
        {coordinate_names[i]: float(weakest[i]) for i in range(n_global)},
        nfev=int(counter["n"]),
    )
    return stage, z


def block_bootstrap(
    jac: np.ndarray,
    residuals: np.ndarray,
    blocks: Sequence[tuple[int, int]],
    nuisance: Sequence[np.ndarray] | None = None,
    replicates: int | None = None,
    seed: int | None = None,
    group: int = 1,
) -> np.ndarray:
    r"""Replicates of the estimate's shift under a block bootstrap (linearised refits).

    The rows of the residuals are cut into ``blocks`` (row ranges: the windows of a fit, or
    runs of consecutive rows), which are resampled with replacement; each replicate is refitted
    by one Gauss-Newton step from the estimate with the blocks' own Jacobians and residuals:

    .. math:: \delta^* = -\Big(\sum_b c_b \tilde J_b^T \tilde J_b\Big)^{-1}
              \sum_b c_b \tilde J_b^T \tilde r_b,

    ``c_b`` the block's count in the replicate.  With ``nuisance`` (block b's column of its own
    nuisance parameter, a window's initial pressure) ``J_b`` and ``r_b`` are projected
    orthogonally to it, as the nuisance is refitted with its window.  Resampling whole blocks
    keeps what the Jacobian interval ``s^2 (J^T J)^{-1}`` assumes away: residuals correlated
    within a block (the closed loop feeds the sensor's noise back into the motion) and noise
    whose level changes along the recording; the spread of the shifts is the sandwich
    covariance's, with its percentiles.

    Parameters
    ----------
    jac : ndarray, shape (rows, n)
        Jacobian of the residuals in the global coordinates.
    residuals : ndarray, shape (rows,)
        Residuals at the estimate.
    blocks : sequence of (start, end)
        Row ranges, disjoint.
    nuisance : sequence of ndarray, optional
        Per block, the nuisance column over its rows.
    replicates, seed : int, optional
        Number of replicates (default :data:`BOOTSTRAP_REPLICATES`) and the seed of the draws
        (default :data:`BOOTSTRAP_SEED`: the identification is deterministic).
    group : int
        Consecutive blocks resampled together (windows of one stretch of the recording: the
        noise of one window moves the press in the next).

    Returns
    -------
    ndarray, shape (replicates, n)
        The shifts ``delta*`` of the global coordinates.
    """
    n = jac.shape[1]
    info = np.empty((len(blocks), n, n))
    grad = np.empty((len(blocks), n))
    for b, (r0, r1) in enumerate(blocks):
        jb, rb = jac[r0:r1], residuals[r0:r1]
        if nuisance is not None:
            col = nuisance[b]
            ss = float(col @ col)
            if ss > 0.0:
                jb = jb - np.outer(col, col @ jb) / ss
                rb = rb - col * float(col @ rb) / ss
        info[b] = jb.T @ jb
        grad[b] = jb.T @ rb
    if group > 1:
        ends = np.arange(0, len(blocks), group)
        info = np.add.reduceat(info, ends, axis=0)
        grad = np.add.reduceat(grad, ends, axis=0)
    rng = np.random.default_rng(BOOTSTRAP_SEED if seed is None else seed)
    count = replicates or BOOTSTRAP_REPLICATES
    draws = rng.multinomial(len(grad), np.full(len(grad), 1.0 / len(grad)), size=count)
    weights = draws.astype(float)
    total_info = np.einsum("rb,bij->rij", weights, info)
    total_grad = weights @ grad
    return -np.einsum("rij,rj->ri", np.linalg.pinv(total_info), total_grad)


#: Replicates of the block bootstrap, and the seed of its draws.
BOOTSTRAP_REPLICATES = 2000
BOOTSTRAP_SEED = 20261
#: Fewest blocks a bootstrap resamples (fewer: the Jacobian's interval alone).
MIN_BOOTSTRAP_BLOCKS = 20
#: Rows of a block of the piston fit's bootstrap: 250 pairs of periods, 0.5 s at 1 kHz.
PISTON_BOOTSTRAP_ROWS = 250
#: Length of the stretches of the pressure fit's windows the bootstrap resamples together [s].
BOOTSTRAP_STRETCH = 1.0

#: The least noise the intervals assume on an actuator position, as a fraction of its limit
#: (no sensor resolves better than a millionth of its range).
RESOLUTION = 1e-6
#: The least noise the intervals assume on the pressure [Pa].
PRESSURE_RESOLUTION = 1.0
#: Most residual evaluations of one fit's optimiser.
MAX_EVALUATIONS = 400
#: Restarts of the optimiser while they lower the cost (by more than a millionth).
RESTARTS = 4
#: Gauss-Newton steps after the optimiser (each kept only if it lowers the cost).
POLISH_STEPS = 2
#: Seconds between progress reports of a long fit.
PROGRESS_INTERVAL = 2.0


# --------------------------------------------------------------------------------------------
# The three stages
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class IdentificationOptions:
    """Settings of :func:`identify`.

    Attributes
    ----------
    window : float
        Length of the pressure fit's windows [s] (multiple shooting).
    actuator_window : float
        Length of the actuator fits' windows [s].
    validation_fraction : float
        Share of each recording, at its end, left out of the fit and used to validate.
    validation_window : float
        Length of the validation's windows [s] (the model run from the commands alone).
    substeps : int or None
        RK4 substeps per period of the simulated response (default: half the base plant's,
        rounded up: 5 for the package's press, whose pressure over a 0.2 s window they give
        within 5 Pa of 20 substeps, a thousandth of a 0.05 bar sensor's noise).
    """

    window: float = 0.2
    actuator_window: float = 0.1
    validation_fraction: float = 0.25
    validation_window: float = 0.5
    substeps: int | None = None

    def __post_init__(self) -> None:
        for name in ("window", "actuator_window", "validation_window"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 < value <= 10.0):
                raise ParameterError(f"{name} = {value!r} s must lie in (0, 10]")
        if not 0.0 <= self.validation_fraction <= 0.8:
            raise ParameterError(
                f"validation_fraction = {self.validation_fraction!r} must lie in [0, 0.8]"
            )
        if self.substeps is not None and not 1 <= self.substeps <= 1000:
            raise ParameterError(f"substeps = {self.substeps!r} must lie in [1, 1000]")

    def fit_substeps(self, base: PlantParameters) -> int:
        """The RK4 substeps per period of the fits (see ``substeps``)."""
        return self.substeps or max(1, math.ceil(base.substeps / 2))


def fit_actuator(
    records: Sequence[Record],
    base: PlantParameters,
    which: str,
    options: IdentificationOptions,
    progress: ProgressCallback | None = None,
) -> StageFit:
    """Fit the swashplate (``which="pump"``) or the spool (``"valve"``) model (5)/(8).

    The spool's fit includes its position gain k_x [m/V]; both keep the base plant's magnitude
    and rate limits.
    """
    substeps = options.fit_substeps(base)
    if which == "pump":
        column, command = model.ALPHA, "u_alpha"
        position_max, rate_max = base.swashplate_angle_max, base.swashplate_rate_max
        names = ["pump_natural_frequency", "pump_damping"]
        base_values = [base.pump_natural_frequency, base.pump_damping]
        unit = 1e-3  # rad
    else:
        column, command = model.X_V, "u_v"
        position_max, rate_max = base.valve_position_max, base.valve_velocity_max
        names = ["valve_natural_frequency", "valve_damping", "valve_position_gain"]
        base_values = [
            base.valve_natural_frequency,
            base.valve_damping,
            base.valve_position_gain,
        ]
        unit = 1e-5  # m
    windows = [_windows(r, max(round(options.actuator_window / r.ts), 4)) for r in records]
    index = [
        np.concatenate([np.arange(k, k + n) for k, n in zip(*w, strict=True)]) for w in windows
    ]
    outs = [np.zeros(r.size) for r in records]

    def residuals(z: np.ndarray) -> np.ndarray:
        omega = base_values[0] * math.exp(z[0])
        zeta = base_values[1] * math.exp(z[1])
        gain = base_values[2] * math.exp(z[2]) if which == "valve" else 1.0
        bandwidth, velocity_gain = model.actuator_gains(omega, zeta)
        parts = []
        for r, (starts, lengths), idx, out in zip(records, windows, index, outs, strict=True):
            actuator_response(
                starts,
                lengths,
                r.measured[:, column],
                r.measured[:, column + 1],
                getattr(r, command),
                gain,
                bandwidth,
                velocity_gain,
                position_max,
                rate_max,
                r.ts,
                substeps,
                out,
            )
            parts.append((out[idx] - r.measured[idx, column]) / unit)
        return np.concatenate(parts)

    n = len(names)
    if sum(i.size for i in index) < 10 * n:
        raise IdentificationError(f"too few valid steps to fit the {which} actuator")
    quantities = [
        _log_quantity(nm, i, base_values[i], base_values[i]) for i, nm in enumerate(names)
    ]
    stage, z = _stage_fit(
        f"{which} actuator",
        residuals,
        np.zeros(n),
        n,
        quantities,
        names,
        residual_unit=unit,
        resolution=RESOLUTION * position_max,
        progress=progress,
    )
    residuals(z)
    stage.traces = _traces(records, index, outs, column)
    return stage


def _traces(
    records: Sequence[Record], index: Sequence[np.ndarray], outs: Sequence[np.ndarray], column: int
) -> dict[str, np.ndarray]:
    """Time, measured and simulated samples of the fitted windows (records end to end)."""
    t, measured, simulated = [], [], []
    offset = 0.0
    for r, idx, out in zip(records, index, outs, strict=True):
        t.append(r.t[idx] + offset)
        measured.append(r.measured[idx, column])
        simulated.append(out[idx].copy())
        offset += r.t[-1] + r.ts
    return {
        "t": np.concatenate(t),
        "measured": np.concatenate(measured),
        "simulated": np.concatenate(simulated),
    }


def fit_piston(
    records: Sequence[Record], base: PlantParameters, progress: ProgressCallback | None = None
) -> StageFit:
    """Fit the contact stiffness and damping from the ram's force balance (1).

    The balance ``m x_p'' = A1 P1 - k x_p - c x_p' - A2 P2 + m g`` integrated over two periods
    ``[t_(k-1), t_(k+1)]``, k odd (the intervals do not overlap; neighbours share an end sample,
    so their residuals correlate by 1/18, which the block bootstrap over 0.5 s runs takes in),
    the integrals by Simpson's rule over the three samples: residual
    ``(k S(x_p) + c S(x_p') + m (v_(k+1) - v_(k-1)) / (2 Ts) + A2 P2 - m g) / A1 - S(P1)`` [Pa],
    ``S`` the Simpson mean, over the fitted steps in contact (x_p > 0).  P1 is the balance's one
    noisy signal; Simpson's error on the ram's ~100 Hz ringing is ~1e-3 of it where a central
    difference of the velocity would make 6 % of the inertia term.
    """

    def simpson(column: np.ndarray, k: np.ndarray) -> np.ndarray:
        return (column[k - 1] + 4.0 * column[k] + column[k + 1]) / 6.0

    rows = []
    for r in records:
        m = r.measured
        k = np.arange(1, r.n_fit - 1, 2)
        x_p = m[:, model.X_P]
        ok = r.valid[k] & r.valid[k - 1] & r.valid[k + 1]
        ok &= (x_p[k - 1] > 0.0) & (x_p[k] > 0.0) & (x_p[k + 1] > 0.0)
        k = k[ok]
        velocity = m[:, model.V_P]
        rows.append(
            np.column_stack(
                [
                    simpson(x_p, k),
                    simpson(velocity, k),
                    (velocity[k + 1] - velocity[k - 1]) / (2.0 * r.ts),
                    simpson(m[:, model.P1], k),
                ]
            )
        )
    data = np.concatenate(rows)
    if data.shape[0] < 100 or float(np.ptp(data[:, 0])) <= 0.0:
        raise IdentificationError(
            "no excitation of the ram: fewer than 200 steps in contact with the workpiece, "
            "or the piston does not move"
        )
    k0, c0 = base.contact_stiffness, max(base.contact_damping, 1.0)
    offset = base.area_rod * base.rod_pressure - base.mass * base.gravity
    unit = 1e4  # Pa

    def residuals(z: np.ndarray) -> np.ndarray:
        force = (
            k0 * math.exp(z[0]) * data[:, 0]
            + c0 * z[1] * data[:, 1]
            + base.mass * data[:, 2]
            + offset
        )
        return (force / base.area_cap - data[:, 3]) / unit

    names = ["contact_stiffness", "contact_damping"]
    quantities = [
        _log_quantity("contact_stiffness", 0, k0, base.contact_stiffness),
        _linear_quantity("contact_damping", 1, c0, base.contact_damping),
    ]
    stage, z = _stage_fit(
        "piston",
        residuals,
        np.array([0.0, 1.0]),
        2,
        quantities,
        names,
        residual_unit=unit,
        resolution=PRESSURE_RESOLUTION,
        bootstrap_rows=PISTON_BOOTSTRAP_ROWS,
        progress=progress,
    )
    stage.traces = {
        "t": np.arange(data.shape[0]) * 2.0 * records[0].ts,
        "measured": data[:, 3],
        "simulated": data[:, 3] + residuals(z) * unit,
    }
    return stage


def leakage_scale(base: PlantParameters) -> float:
    """The leakage that takes the pump's full flow at the supply pressure [m^3/(s Pa)].

    The scale of the leakage coefficient's identifiability test (its truth may be 0).
    """
    return (
        base.pump_flow_gain
        * base.swashplate_angle_max
        / (base.supply_pressure - base.tank_pressure)
    )


#: Coordinates of the pressure fit, relative to the base: log k_p, log k_q, log C (the
#: compliance at contact, see :func:`compliance`), log beta_e, and the leakage rate Ct / C.
PRESSURE_COORDINATES = (
    "pump_flow_gain",
    "valve_flow_gain",
    "compliance",
    "bulk_modulus",
    "leakage_coefficient/compliance",
)


def compliance(p: PlantParameters) -> float:
    """The press's compliance at contact ``C = V01 / beta_e + A1^2 / k`` [m^3/Pa].

    Oil and ram on the workpiece in series: with the ram's quasi-static travel
    ``x_p' = A1 P1' / k`` the pressure (9) is ``P1' = (Q_in - Ct (P1 - P2)) / C``, the
    governor's prediction model.  Scaling k_p, k_q, Ct and C by one factor leaves this
    unchanged: only the ram's departure from quasi-static travel (its ringing after a fast
    valve move) tells that scale.
    """
    return p.dead_volume / p.bulk_modulus + p.area_cap**2 / p.contact_stiffness


def fit_pressure(
    records: Sequence[Record],
    base: PlantParameters,
    options: IdentificationOptions,
    progress: ProgressCallback | None = None,
) -> StageFit:
    """Fit k_p, k_q, the compliance, V01 and Ct from the pressure (9)-(10).

    ``base`` gives the start and every other parameter (the actuators' and the piston's as
    identified before).  Windows of ``options.window`` seconds, each with its initial pressure
    as a nuisance parameter.  The fit's coordinates are :data:`PRESSURE_COORDINATES`: in them
    the scale direction of :func:`compliance` is a straight line, so that the Jacobian's
    intervals hold along it.
    """
    from scipy import sparse

    substeps = options.fit_substeps(base)
    windows = [_windows(r, max(round(options.window / r.ts), 4)) for r in records]
    if sum(w[0].size for w in windows) < 3:
        raise IdentificationError("too few valid windows to fit the pressure")
    index = [
        np.concatenate([np.arange(k, k + n) for k, n in zip(*w, strict=True)]) for w in windows
    ]
    outs = [np.zeros(r.size) for r in records]
    n_global = len(PRESSURE_COORDINATES)
    c0 = compliance(base)
    c_ram = base.area_cap**2 / base.contact_stiffness
    ct_scale = leakage_scale(base)
    pc0 = _plant_constants(base)
    unit = 1e4  # Pa

    def dead_volume(z: np.ndarray) -> float:
        """V01 = beta_e (C - A1^2 / k); a compliance below the ram's alone is a tiny volume."""
        oil = c0 * math.exp(z[2]) - c_ram
        return base.bulk_modulus * math.exp(z[3]) * max(oil, 1e-6 * c0)

    def leakage(z: np.ndarray) -> float:
        return ct_scale * z[4] * math.exp(z[2])

    def constants(z: np.ndarray) -> model.PlantConstants:
        return pc0._replace(
            pump_flow_gain=base.pump_flow_gain * math.exp(z[0]),
            valve_flow_gain=base.valve_flow_gain * math.exp(z[1]),
            bulk_modulus=base.bulk_modulus * math.exp(z[3]),
            dead_volume=dead_volume(z),
            leakage_coefficient=leakage(z),
        )

    def residuals(z: np.ndarray) -> np.ndarray:
        pc = constants(z)
        parts = []
        offset = n_global
        for r, (starts, lengths), idx, out in zip(records, windows, index, outs, strict=True):
            initial = z[offset : offset + starts.size] * 1e5
            offset += starts.size
            pressure_response(
                initial, starts, lengths, r.measured, r.u_alpha, r.u_v, pc, r.ts, substeps, out
            )
            parts.append((out[idx] - r.pressure[idx]) / unit)
        return np.concatenate(parts)

    # nuisance: one initial pressure [bar] per window, acting on its window's rows only
    blocks: list[tuple[int, int]] = []
    row = 0
    for _starts, lengths in windows:
        for n in lengths:
            blocks.append((row, row + int(n)))
            row += int(n)
    rows = np.concatenate([np.arange(a, b) for a, b in blocks])
    cols = np.concatenate([np.full(b - a, j) for j, (a, b) in enumerate(blocks)])
    sparsity = sparse.hstack(
        [
            sparse.csr_matrix(np.ones((row, n_global))),
            sparse.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(row, len(blocks))),
        ]
    ).tocsr()
    z0 = np.zeros(n_global + len(blocks))
    z0[4] = base.leakage_coefficient / ct_scale
    z0[n_global:] = np.concatenate(
        [r.pressure[w[0]] / 1e5 for r, w in zip(records, windows, strict=True)]
    )
    h00 = base.bulk_modulus / base.dead_volume
    quantities = [
        _log_quantity("pump_flow_gain", 0, base.pump_flow_gain, base.pump_flow_gain),
        _log_quantity("valve_flow_gain", 1, base.valve_flow_gain, base.valve_flow_gain),
        _log_quantity("bulk_modulus", 3, base.bulk_modulus, base.bulk_modulus),
        _Quantity("dead_volume", lambda z: math.log(dead_volume(z)), math.exp, base.dead_volume),
        _Quantity(
            "leakage_coefficient",
            lambda z: leakage(z) / ct_scale,
            lambda u: ct_scale * u,
            base.leakage_coefficient,
            ct_scale,
        ),
        _Quantity(
            "bulk_modulus/dead_volume",
            lambda z: math.log(base.bulk_modulus * math.exp(z[3]) / dead_volume(z)),
            math.exp,
            h00,
        ),
        _log_quantity("compliance", 2, c0, c0),
        _Quantity(
            "pump_flow_gain/compliance",
            lambda z: z[0] - z[2],
            lambda u: base.pump_flow_gain / c0 * math.exp(u),
            base.pump_flow_gain / c0,
        ),
        _Quantity(
            "valve_flow_gain/compliance",
            lambda z: z[1] - z[2],
            lambda u: base.valve_flow_gain / c0 * math.exp(u),
            base.valve_flow_gain / c0,
        ),
        _Quantity(
            "leakage_coefficient/compliance",
            lambda z: z[4],
            lambda u: ct_scale / c0 * u,
            base.leakage_coefficient / c0,
            ct_scale / c0,
        ),
    ]
    stage, z = _stage_fit(
        "pressure",
        residuals,
        z0,
        n_global,
        quantities,
        PRESSURE_COORDINATES,
        blocks=blocks,
        jac_sparsity=sparsity,
        residual_unit=unit,
        resolution=PRESSURE_RESOLUTION,
        bootstrap_group=max(1, round(BOOTSTRAP_STRETCH / options.window)),
        progress=progress,
    )
    residuals(z)
    stage.traces = _traces(records, index, outs, model.P1)
    return stage


def _plant_constants(p: PlantParameters) -> model.PlantConstants:
    from hydro_press_control.plant import plant_constants

    return plant_constants(p)


# --------------------------------------------------------------------------------------------
# Validation and the whole identification
# --------------------------------------------------------------------------------------------


@dataclass
class Validation:
    """The pressure error of a model run from the recorded commands alone.

    Attributes
    ----------
    rms, max : float
        Root mean square and largest absolute pressure error [Pa].
    samples, windows : int
        Samples and windows compared.
    window : float
        Window length [s].
    traces : dict
        ``t``, ``measured``, ``simulated`` of the compared samples.
    """

    rms: float
    max: float
    samples: int
    windows: int
    window: float
    traces: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The entry of ``identified.json``."""
        return {
            "pressure_rms_pa": self.rms,
            "pressure_max_pa": self.max,
            "samples": self.samples,
            "windows": self.windows,
            "window_s": self.window,
        }


def validate(
    records: Sequence[Record],
    plant: PlantParameters,
    window: float = 0.5,
    *,
    part: str = "validation",
    substeps: int | None = None,
) -> Validation:
    """Simulate ``plant`` from the recorded commands and compare its pressure with the record.

    Windows of ``window`` seconds start from the measured state (the plant of (9) with its
    actuators, driven by ``actuator_command`` alone).

    Parameters
    ----------
    records : sequence of Record
        The recordings.
    plant : PlantParameters
        The model to validate.
    window : float
        Window length [s].
    part : str
        ``validation`` (the steps not fitted), ``fit`` or ``all``.
    substeps : int, optional
        RK4 substeps per period (default: the plant's).

    Raises
    ------
    IdentificationError
        If the part holds no window.
    """
    pc = _plant_constants(plant)
    t, measured, simulated = [], [], []
    windows = 0
    offset = 0.0
    for r in records:
        length = max(round(window / r.ts), 4)
        if part == "validation":
            starts, lengths = _windows(r, length, validation=True)
        elif part == "fit":
            starts, lengths = _windows(r, length)
        else:
            whole = dataclasses.replace(r, n_fit=r.size)
            starts, lengths = _windows(whole, length)
        if starts.size == 0:
            continue
        out = np.zeros(r.size)
        plant_response(
            starts, lengths, r.measured, r.u_alpha, r.u_v, pc, r.ts, substeps or plant.substeps, out
        )
        idx = np.concatenate([np.arange(k, k + n) for k, n in zip(starts, lengths, strict=True)])
        t.append(r.t[idx] + offset)
        measured.append(r.pressure[idx])
        simulated.append(out[idx])
        windows += int(starts.size)
        offset += r.t[-1] + r.ts
    if not windows:
        raise IdentificationError(
            f"no {part} window of {window:g} s in the recording(s) (validation_fraction 0, "
            "or the part too short)"
        )
    traces = {
        "t": np.concatenate(t),
        "measured": np.concatenate(measured),
        "simulated": np.concatenate(simulated),
    }
    error = traces["simulated"] - traces["measured"]
    return Validation(
        float(np.sqrt(np.mean(error**2))),
        float(np.max(np.abs(error))),
        int(error.size),
        windows,
        window,
        traces,
    )


@dataclass
class IdentificationResult:
    """What :func:`identify` found.

    Attributes
    ----------
    estimates : dict of str to Estimate
        By press_plant name, in :data:`IDENTIFIED_PARAMETERS` order.
    combinations : dict of str to Estimate
        Identified combinations (``bulk_modulus/dead_volume``, the capacitance h(0) [Pa/m^3]).
    plant : PlantParameters
        The base plant with the estimates (leakage clipped at 0) and the estimated noise.
    base : PlantParameters
        The base plant (the start of the fit; the values not identified).
    stages : dict of str to StageFit
        The four fits.
    validation : Validation or None
        The identified model on the part not fitted (None if validation_fraction is 0).
    base_validation : Validation or None
        The base model on the same part (the baseline).
    noise : float
        The pressure noise level [Pa] (the pressure fit's residual rms).
    statements : list of str
        What is not identifiable, and why.
    sources : list of str
        The recordings.
    wall_s : float
        Wall time of the identification [s].
    """

    estimates: dict[str, Estimate]
    combinations: dict[str, Estimate]
    plant: PlantParameters
    base: PlantParameters
    stages: dict[str, StageFit]
    validation: Validation | None
    base_validation: Validation | None
    noise: float
    statements: list[str]
    sources: list[str]
    wall_s: float

    def to_dict(self) -> dict[str, Any]:
        """The content of ``identified.json``."""
        return {
            "sources": self.sources,
            "parameters": {name: e.to_dict() for name, e in self.estimates.items()},
            "combinations": {name: e.to_dict() for name, e in self.combinations.items()},
            "validation": self.validation.to_dict() if self.validation else None,
            "base_validation": self.base_validation.to_dict() if self.base_validation else None,
            "pressure_noise_pa": self.noise,
            "not_identifiable": self.statements,
            "stages": {name: s.to_dict() for name, s in self.stages.items()},
            "identifiable_half_width": IDENTIFIABLE_HALF_WIDTH,
            "wall_s": self.wall_s,
        }


def identify(
    series: Sequence[RunSeries],
    base: PlantParameters | None = None,
    options: IdentificationOptions | None = None,
    progress: ProgressCallback | None = None,
) -> IdentificationResult:
    """Identify the press model from one or more recorded runs (see the module docstring).

    Parameters
    ----------
    series : sequence of RunSeries
        Recordings with ``pressure``, ``actuator_state`` and ``actuator_command``.
    base : PlantParameters, optional
        The starting model and every parameter not identified (mass, areas, rod pressure,
        supply, limits, ...); default: the package's plant.
    options : IdentificationOptions, optional
        Windows, validation part, substeps.
    progress : callable, optional
        Called with a line of text as the fit goes on.

    Raises
    ------
    IdentificationError
        If the recordings cannot identify anything (missing topics, no excitation, saturated
        throughout), naming the reason.
    """
    start = time.perf_counter()
    base = base or PlantParameters.default()
    options = options or IdentificationOptions()
    if not series:
        raise IdentificationError("no recording given")
    records = [record_of(s, options.validation_fraction) for s in series]
    check_excitation(records, base)

    def say(text: str) -> None:
        if progress is not None:
            progress(text)

    stages: dict[str, StageFit] = {}
    say("fitting the swashplate model (5)")
    stages["pump"] = fit_actuator(records, base, "pump", options, progress)
    say("fitting the spool model (8)")
    stages["valve"] = fit_actuator(records, base, "valve", options, progress)
    say("fitting the ram on the workpiece (1)")
    stages["piston"] = fit_piston(records, base, progress)
    found = {n: e.estimate for st in stages.values() for n, e in st.estimates.items()}
    model_so_far = base.replace(**{n: v for n, v in found.items()})
    say("fitting the pressure (9)-(10)")
    stages["pressure"] = fit_pressure(records, model_so_far, options, progress)
    estimates_all = {n: e for st in stages.values() for n, e in st.estimates.items()}
    estimates = {name: estimates_all.pop(name) for name in IDENTIFIED_PARAMETERS}
    combinations = estimates_all
    ratio = combinations["bulk_modulus/dead_volume"]
    noise = stages["pressure"].residual_rms
    values = {n: e.estimate for n, e in estimates.items()}
    values["leakage_coefficient"] = max(values["leakage_coefficient"], 0.0)
    values["contact_damping"] = max(values["contact_damping"], 0.0)
    plant = base.replace(**values, pressure_noise_std=float(noise))
    validation = base_validation = None
    if options.validation_fraction > 0.0:
        say("validating on the part not fitted")
        validation = validate(records, plant, options.validation_window)
        base_validation = validate(records, base, options.validation_window)
    return IdentificationResult(
        estimates,
        combinations,
        plant,
        base,
        stages,
        validation,
        base_validation,
        float(noise),
        _statements(estimates, ratio, stages),
        [r.label for r in records],
        time.perf_counter() - start,
    )


def _half_percent(e: Estimate) -> float:
    """The 95 % interval's half-width in per cent of the estimate."""
    return 50.0 * (e.ci95[1] - e.ci95[0]) / abs(e.estimate) if e.estimate else math.inf


def _statements(
    estimates: dict[str, Estimate], ratio: Estimate, stages: dict[str, StageFit]
) -> list[str]:
    """Sentences on what the data do not identify."""
    lines = []
    for name, e in estimates.items():
        if e.identifiable:
            continue
        if e.name == "leakage_coefficient":
            width = f"+-{(e.ci95[1] - e.ci95[0]) / 2:.3g} m^3/(s Pa)"
        else:
            width = f"+-{50 * (e.ci95[1] - e.ci95[0]) / abs(e.estimate):.3g} %"
        lines.append(
            f"{name} is not identifiable from these data: its 95 % interval is {width} "
            f"(the threshold is {100 * IDENTIFIABLE_HALF_WIDTH:g} %)"
        )
    if (
        not estimates["bulk_modulus"].identifiable or not estimates["dead_volume"].identifiable
    ) and (ratio.identifiable):
        lines.append(
            "bulk_modulus and dead_volume act together as the capacitance h = beta_e / "
            "(V01 + A1 x_p); with the ram on the workpiece x_p stays small and only their "
            f"ratio is identified: {ratio.estimate:.4g} Pa/m^3, 95 % "
            f"[{ratio.ci95[0]:.4g}, {ratio.ci95[1]:.4g}]"
        )
    pressure = stages.get("pressure")
    if pressure is not None and any(
        {a, b} == {"pump_flow_gain", "compliance"} and rho > 0.99
        for a, b, rho in pressure.correlations
    ):
        scale = pressure.estimates["compliance"]
        gain = pressure.estimates["pump_flow_gain/compliance"]
        lines.append(
            "pump_flow_gain, valve_flow_gain, leakage_coefficient and the compliance C = "
            "V01 / beta_e + A1^2 / k share one scale factor, which only the ram's ringing "
            f"tells: it is determined to +-{_half_percent(scale):.3g} %; their ratios (the "
            f"pressure gains, e.g. k_p / C) to +-{_half_percent(gain):.3g} %"
        )
    for stage in stages.values():
        for a, b, rho in stage.correlations:
            lines.append(
                f"{stage.name} fit: {a} and {b} are correlated (r = {rho:+.3f}): the data "
                "determine a combination of the two better than each"
            )
        if stage.condition > 1e6:
            lines.append(
                f"{stage.name} fit: the Jacobian is ill-conditioned (condition "
                f"{stage.condition:.3g}); weakest direction "
                + ", ".join(f"{k} {v:+.2f}" for k, v in stage.weakest.items())
            )
    if not any(e.identifiable for e in estimates.values()):
        raise IdentificationError(
            "nothing is identifiable from these recordings: " + "; ".join(lines)
        )
    return lines


# --------------------------------------------------------------------------------------------
# What the identification writes
# --------------------------------------------------------------------------------------------


def nominal_sections(
    result: IdentificationResult,
    controller: ControllerParameters | None = None,
    governor: GovernorParameters | None = None,
) -> dict[str, dict[str, Any]]:
    """The ``pressure_controller`` and ``reference_governor`` sections of ``nominal.yaml``.

    The controller's nominal model (its keys of ``config/controller.yaml``) and the governor's
    ``load_stiffness`` as identified; the design (gains, limits, modes) stays that of
    ``controller`` and ``governor`` (default: the package's).  Note that the observer's poles
    (s^2 + k1 s + k2 h) move with the identified h = beta_e / V01 unless k2 is retuned.

    Raises
    ------
    ParameterError
        If an identified value lies outside the controller's ranges.
    """
    controller = controller or ControllerParameters.default()
    governor = governor or GovernorParameters.default()
    p = result.plant
    nominal = controller.replace(
        area_cap=p.area_cap,
        bulk_modulus=p.bulk_modulus,
        dead_volume=p.dead_volume,
        pump_flow_gain=p.pump_flow_gain,
        valve_flow_gain=p.valve_flow_gain * p.valve_position_gain,
        valve_position_gain=p.valve_position_gain,
        supply_pressure=p.supply_pressure,
        tank_pressure=p.tank_pressure,
        pump_natural_frequency=p.pump_natural_frequency,
        pump_damping=p.pump_damping,
        valve_natural_frequency=p.valve_natural_frequency,
        valve_damping=p.valve_damping,
    )
    nominal = ControllerParameters.from_dict(nominal.to_dict())  # checks ranges and consistency
    gov = GovernorParameters.from_dict(
        governor.replace(load_stiffness=p.contact_stiffness).to_dict()
    )
    return {
        ControllerParameters.NODE_NAME: {k: nominal.to_dict()[k] for k in NOMINAL_KEYS},
        GovernorParameters.NODE_NAME: {"load_stiffness": gov.load_stiffness},
    }


#: The controller's nominal-model keys (config/controller.yaml) that ``nominal.yaml`` sets.
NOMINAL_KEYS = (
    "area_cap",
    "bulk_modulus",
    "dead_volume",
    "pump_flow_gain",
    "valve_flow_gain",
    "valve_position_gain",
    "supply_pressure",
    "tank_pressure",
    "pump_natural_frequency",
    "pump_damping",
    "valve_natural_frequency",
    "valve_damping",
)


def plant_section(result: IdentificationResult) -> dict[str, dict[str, Any]]:
    """The ``press_plant`` section of ``plant.yaml``: the identified press for simulation.

    Every parameter of the base plant, with the identified ones and the sensor noise found.
    """
    return {PlantParameters.NODE_NAME: result.plant.to_dict()}


#: A parameter whose 95 % interval's half-width is at most this fraction of its estimate (of
#: :func:`leakage_scale` for the leakage) is held at its estimate in ``study.yaml``.
NEGLIGIBLE_HALF_WIDTH = 1e-3

#: Study defaults of ``study.yaml``.
STUDY_SAMPLES = 32
STUDY_PROFILES = ("staircase",)


def study_spec(result: IdentificationResult, params_file: str = "nominal.yaml") -> dict[str, Any]:
    """A study spec (:mod:`hydro_press_control.study.spec`) of the identified uncertainty.

    Each identified press_plant parameter is drawn ``uniform`` over its 95 % interval (the
    leakage's clipped at 0); a parameter not identifiable is drawn over its interval too,
    except the dead volume when only the ratio beta_e / V01 is identified: then it is held at
    its estimate and the bulk modulus drawn over the ratio's interval times that estimate (the
    two act through their ratio; drawn apart, the box would hold capacitances the data
    exclude).  A parameter whose interval's half-width is at most
    :data:`NEGLIGIBLE_HALF_WIDTH` of its estimate (the actuators' and the load stiffness',
    typically a millionth) is held at its estimate: each drawn parameter doubles the corners
    a tuning evaluates, and these change no run.  Parameters of the base plant that differ
    from the package's defaults, and the estimated sensor noise, are held at their values (a
    one-value ``values`` axis).  The controller and governor are ``params_file``
    (``nominal.yaml``, the identified nominal model).
    """
    uncertainty: dict[str, Any] = {}
    estimates = result.estimates
    ratio = result.combinations["bulk_modulus/dead_volume"]
    ratio_only = ratio.identifiable and not estimates["dead_volume"].identifiable
    for name, e in estimates.items():
        key = f"{PlantParameters.NODE_NAME}.{name}"
        low, high = e.ci95
        if name == "dead_volume" and ratio_only:
            uncertainty[key] = {"values": [result.plant.dead_volume]}
            continue
        if name == "bulk_modulus" and ratio_only:
            volume = result.plant.dead_volume
            low, high = ratio.ci95[0] * volume, ratio.ci95[1] * volume
        spec = PLANT_SPECS[name]
        low = max(low, spec.minimum if spec.minimum is not None else low)
        high = min(high, spec.maximum if spec.maximum is not None else high)
        reference = leakage_scale(result.base) if name == "leakage_coefficient" else e.estimate
        if not high > low or (high - low) / 2.0 <= NEGLIGIBLE_HALF_WIDTH * abs(reference):
            uncertainty[key] = {"values": [float(getattr(result.plant, name))]}
        else:
            uncertainty[key] = {"uniform": [float(low), float(high)]}
    default = PlantParameters.default()
    for name, value in result.plant.to_dict().items():
        key = f"{PlantParameters.NODE_NAME}.{name}"
        if key in uncertainty or spec_is_read_only(name):
            continue
        if name == "pressure_noise_std" or value != getattr(default, name):
            uncertainty[key] = {"values": [value]}
    return {
        "name": "identified",
        "description": (
            "the identified press: each identified parameter drawn uniform over its 95 % "
            f"interval (from {', '.join(result.sources)})"
        ),
        "samples": STUDY_SAMPLES,
        "seed": 1,
        "profiles": list(STUDY_PROFILES),
        "governors": ["smooth"],
        "params": params_file,
        "uncertainty": uncertainty,
    }


def spec_is_read_only(name: str) -> bool:
    """Whether the press_plant parameter ``name`` is read-only (a study cannot draw it)."""
    return bool(PLANT_SPECS[name].read_only)


# --------------------------------------------------------------------------------------------
# How far a press is from the model in use (hydro-press-analyze --model)
# --------------------------------------------------------------------------------------------


def plant_of_nominal(
    controller: ControllerParameters,
    governor: GovernorParameters | None = None,
    base: PlantParameters | None = None,
) -> PlantParameters:
    """The press the controller's nominal model (and the governor's load stiffness) describe.

    The nominal keys (:data:`NOMINAL_KEYS`) and ``load_stiffness`` over ``base`` (default: the
    package's plant); the nominal model has no leakage, so the leakage is 0.
    """
    base = base or PlantParameters.default()
    values: dict[str, Any] = {
        "area_cap": controller.area_cap,
        "bulk_modulus": controller.bulk_modulus,
        "dead_volume": controller.dead_volume,
        "pump_flow_gain": controller.pump_flow_gain,
        "valve_flow_gain": controller.valve_flow_gain / controller.valve_position_gain,
        "valve_position_gain": controller.valve_position_gain,
        "supply_pressure": controller.supply_pressure,
        "tank_pressure": controller.tank_pressure,
        "pump_natural_frequency": controller.pump_natural_frequency,
        "pump_damping": controller.pump_damping,
        "valve_natural_frequency": controller.valve_natural_frequency,
        "valve_damping": controller.valve_damping,
        "leakage_coefficient": 0.0,
    }
    if governor is not None:
        values["contact_stiffness"] = governor.load_stiffness
    return base.replace(**values)


def model_check(
    series: Sequence[RunSeries],
    model_in_use: PlantParameters,
    options: IdentificationOptions | None = None,
    progress: ProgressCallback | None = None,
    source: str = "",
) -> dict[str, Any]:
    """How far the recorded press is from ``model_in_use``.

    The model in use is run from the recorded commands alone over the whole recording
    (windows of ``validation_window``, as the validation); the press is identified from the
    same recording (:func:`identify`, started at the model in use), and each parameter's
    deviation is given in standard errors of the identified value.

    Returns
    -------
    dict
        ``model`` (its source), ``pressure_rms_pa`` and ``pressure_max_pa`` of the model in
        use, ``identified_pressure_rms_pa`` (the identified model, same windows), and
        ``out_of_line``: per parameter ``model``, ``identified``, ``ci95``, ``deviation``
        (model / identified - 1) and ``sigmas`` (|model - identified| / std), largest first.
    """
    options = options or IdentificationOptions()
    records = [record_of(s, 0.0) for s in series]
    in_use = validate(records, model_in_use, options.validation_window, part="all")
    result = identify(series, model_in_use, options, progress)
    identified = validate(records, result.plant, options.validation_window, part="all")
    rows: list[dict[str, Any]] = []
    for name, e in result.estimates.items():
        used = float(getattr(model_in_use, name))
        sigmas = abs(used - e.estimate) / e.std if e.std > 0 else math.inf
        if used == e.estimate:
            sigmas = 0.0
        rows.append(
            {
                "parameter": name,
                "model": used,
                "identified": e.estimate,
                "ci95": list(e.ci95),
                "identifiable": e.identifiable,
                "deviation": used / e.estimate - 1.0 if e.estimate else None,
                "sigmas": sigmas,
                "outside_ci95": not e.ci95[0] <= used <= e.ci95[1],
            }
        )
    # the model's values outside the identified interval first, the largest deviation first
    rows.sort(key=lambda r: (not r["outside_ci95"], -abs(r["deviation"] or 0.0)))
    return {
        "model": source,
        "pressure_rms_pa": in_use.rms,
        "pressure_max_pa": in_use.max,
        "identified_pressure_rms_pa": identified.rms,
        "identified_pressure_max_pa": identified.max,
        "windows": in_use.windows,
        "window_s": in_use.window,
        "out_of_line": rows,
    }
