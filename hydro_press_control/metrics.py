"""Metrics of one closed-loop run: tracking, constraint violations, reference shape, timing.

One implementation serves the offline simulator (``hydro-press-sim --json``) and the analysis of
recordings (``hydro-press-analyze``): :func:`compute_metrics` takes a
:class:`~hydro_press_control.series.RunSeries` and returns a JSON-ready dict (plain floats,
ints, None; never NaN).  docs/metrics.md documents every definition; the docstrings below are
the reference.

Pressures in the output are in bar (1 bar = 1e5 Pa), times in s, integrals in bar*s.

Setpoint changes ("steps")
--------------------------
The setpoint x_d *moves* at sample k when ``|x_d(k) - x_d(k-1)| > move_tolerance_pa``.  A
setpoint change is a maximal run of consecutive moving samples that move in one direction: one
sample for a step, several for a ramp; where the direction reverses (a ramp up followed at once
by a ramp or a step down) a new change begins.  It counts as a step of the run when its net
size ``S = x_d(end) - x_d(start - 1)`` exceeds ``step_tolerance_pa`` in magnitude.  Its time
``t0`` is the time of its first moving sample; its window reaches to the next step's first
moving sample (or the end of the run).
Per-step metrics use that window; the top-level step metrics are those of the largest |S|
(the first of equals).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, SupportsFloat

import numpy as np

from hydro_press_control.parameters import clamp_setpoint
from hydro_press_control.records import ConstraintLimits
from hydro_press_control.series import VALUE_SIGNALS, RunSeries

#: Pascal per bar.
PA_PER_BAR = 1e5


class MetricsError(ValueError):
    """The series cannot be evaluated (lengths differ, non-finite samples, too short)."""


@dataclass(frozen=True)
class MetricsOptions:
    """Tolerances and definitions of :func:`compute_metrics`.

    Attributes
    ----------
    move_tolerance_pa : float
        A per-sample setpoint change above this [Pa] is a movement (0.01 Pa: profiles are exact;
        ramps slower than 10 Pa/s at 1 kHz are not seen).
    step_tolerance_pa : float
        Least net size [Pa] of a setpoint change that counts as a step (0.1 bar).
    rise_low, rise_high : float
        Fractions of the step for the rise time (0.1, 0.9).
    settling_band : float
        Half width of the settling band as a fraction of |S| (0.02).
    steady_state_fraction : float
        Final fraction of the run averaged for the steady-state error (0.1).
    plateau_min_steps : int
        Least number of samples of a plateau of the revised reference (5).
    plateau_flat_fraction : float
        A sample-to-sample change of the reference below this fraction of |S| is "constant"
        (1e-7: 0.6 Pa on a 60 bar step).
    plateau_band_fraction : float
        A plateau must be farther than this fraction of |S| from the step's initial and final
        values and from the setpoint (0.02).
    violation_rtol : float
        Relative tolerance of the limit checks: a value violates a limit only if it exceeds it
        by more than ``violation_rtol * |limit|`` (1e-6), so that a command sitting on its
        saturation is not counted because of rounding.
    plateau_end_window_s : float
        The error at a plateau's end is averaged over this last stretch of it [s] (0.01 s).
    """

    move_tolerance_pa: float = 0.01
    step_tolerance_pa: float = 1e4
    rise_low: float = 0.1
    rise_high: float = 0.9
    settling_band: float = 0.02
    steady_state_fraction: float = 0.1
    plateau_min_steps: int = 5
    plateau_flat_fraction: float = 1e-7
    plateau_band_fraction: float = 0.02
    violation_rtol: float = 1e-6
    plateau_end_window_s: float = 0.01


DEFAULT_OPTIONS = MetricsOptions()


@dataclass(frozen=True)
class SetpointChange:
    """One step or ramp of the setpoint.

    Attributes
    ----------
    start : int
        Index of the first moving sample (the step's time is ``t[start]``).
    end : int
        Index of the last moving sample (``== start`` for a step).
    window_end : int
        Exclusive end of the step's evaluation window.
    initial, final : float
        Setpoint before and after the change [Pa].
    """

    start: int
    end: int
    window_end: int
    initial: float
    final: float

    @property
    def size(self) -> float:
        """Net size S [Pa]."""
        return self.final - self.initial

    @property
    def kind(self) -> str:
        """``"step"`` for a one-sample jump, ``"ramp"`` otherwise."""
        return "step" if self.end == self.start else "ramp"


# -- helpers -----------------------------------------------------------------------------------


def _f(value: SupportsFloat | None) -> float | None:
    """A plain float, None for None/NaN/inf (JSON has no NaN)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _check(series: RunSeries) -> int:
    n = len(series.t)
    if n < 2:
        raise MetricsError(f"series has {n} sample(s); metrics need at least 2")
    if not (math.isfinite(series.ts) and series.ts > 0):
        raise MetricsError(f"series.ts = {series.ts!r} is not a positive control period")
    for name in ("t", "setpoint", "reference", "pressure", "u_alpha", "u_v"):
        values = np.asarray(getattr(series, name), dtype=np.float64)
        if len(values) != n:
            raise MetricsError(f"series.{name} has {len(values)} samples, series.t has {n}")
        if name in ("u_alpha", "u_v"):
            continue  # non-finite commands are violations (see violations()), not an error
        bad = ~np.isfinite(values)
        if bad.any():
            first = int(np.argmax(bad))
            raise MetricsError(
                f"series.{name} has {int(bad.sum())} non-finite sample(s), the first at "
                f"step {first} (t = {float(series.t[first]):.6g} s)"
            )
    return n


def find_setpoint_changes(
    setpoint: np.ndarray, options: MetricsOptions = DEFAULT_OPTIONS
) -> list[SetpointChange]:
    """The setpoint's steps and ramps (see the module docstring for the definition)."""
    x = np.asarray(setpoint, dtype=np.float64)
    diff = np.diff(x)
    moving = np.abs(diff) > options.move_tolerance_pa
    if not moving.any():
        return []
    # Runs of consecutive moving differences of one sign; difference i moves sample i + 1.
    sign = np.where(moving, np.sign(diff), 0.0).astype(np.int8)
    padded = np.concatenate([[0], sign, [0]])
    change = padded[1:] != padded[:-1]  # change[i]: the sign differs between i - 1 and i
    run_starts = np.flatnonzero(change[:-1] & moving)
    run_ends = np.flatnonzero(change[1:] & moving)
    runs = [
        (int(a) + 1, int(b) + 1)
        for a, b in zip(run_starts, run_ends, strict=True)
        if abs(x[b + 1] - x[a]) > options.step_tolerance_pa
    ]
    changes = []
    for i, (start, end) in enumerate(runs):
        window_end = runs[i + 1][0] if i + 1 < len(runs) else len(x)
        changes.append(SetpointChange(start, end, window_end, float(x[start - 1]), float(x[end])))
    return changes


def _first_crossing(t_rel: np.ndarray, y: np.ndarray, level: float) -> float | None:
    """Time at which ``y`` first reaches ``level`` (linear interpolation between samples)."""
    above = np.flatnonzero(y >= level)
    if len(above) == 0:
        return None
    i = int(above[0])
    if i == 0:
        return float(t_rel[0])
    y0, y1 = y[i - 1], y[i]
    return float(t_rel[i - 1] + (level - y0) / (y1 - y0) * (t_rel[i] - t_rel[i - 1]))


def _settling(t_rel: np.ndarray, err: np.ndarray, band: float) -> float | None:
    """Time after which ``err`` stays within ``band`` (None if the window ends outside)."""
    outside = np.flatnonzero(err > band)
    if len(outside) == 0:
        return 0.0
    j = int(outside[-1])
    if j == len(err) - 1:
        return None
    e0, e1 = err[j], err[j + 1]
    return float(t_rel[j] + (e0 - band) / (e0 - e1) * (t_rel[j + 1] - t_rel[j]))


def _overshoot(progress: np.ndarray) -> float:
    """Overshoot [%] of ``progress`` (1 = final value) after it first reaches 1.

    P1 reaches the final value at the first sample at which ``progress - 1`` is zero or has the
    opposite sign of its value at the step's time: a pressure still on its way to the target
    (from either side) does not overshoot it.
    """
    error = progress - 1.0
    side = np.sign(error[0])
    reached = np.flatnonzero(error * side <= 0.0) if side != 0 else np.array([0])
    if len(reached) == 0:
        return 0.0
    return max(0.0, float(np.max(error[int(reached[0]) :]))) * 100.0


def step_metrics(
    series: RunSeries, change: SetpointChange, options: MetricsOptions = DEFAULT_OPTIONS
) -> dict[str, Any]:
    """Metrics of one setpoint change, over its window.

    Returns
    -------
    dict
        ``t_s`` step time, ``kind`` ("step"/"ramp"), ``from_bar``, ``to_bar``, ``size_bar``,
        ``duration_s`` (of the change itself: 0 for a step), ``window_s``; ``t10_s`` and
        ``t90_s`` (first times, from the step's time, at which P1 has covered 10 % and 90 % of
        S; None if P1 is beyond the final value at the step's time: it has nothing to rise
        through), ``rise_time_s = t90_s - t10_s``, ``settling_time_s`` (from the step's time until
        |P1 - x_d,final| stays within 2 % of |S| to the end of the window; None if it does not),
        ``overshoot_pct`` (largest excursion of P1 beyond the final value in the step's
        direction, in % of |S|, from the first sample at which P1 reaches the final value, i.e.
        is at it or has crossed it from the side where it was at the step's time; 0 if P1 does
        not reach it within the window or never goes beyond it), ``iae_bar_s`` and
        ``iae_reference_bar_s`` over the window.
    """
    k0, k1 = change.start, change.window_end
    t = np.asarray(series.t, dtype=np.float64)
    p = np.asarray(series.pressure, dtype=np.float64)[k0:k1]
    size = change.size
    direction = 1.0 if size > 0 else -1.0
    t_rel = t[k0:k1] - t[k0]
    progress = (p - change.initial) * direction / abs(size)
    beyond_at_start = progress[0] > 1.0
    t10 = None if beyond_at_start else _first_crossing(t_rel, progress, options.rise_low)
    t90 = None if beyond_at_start else _first_crossing(t_rel, progress, options.rise_high)
    settle = _settling(t_rel, np.abs(p - change.final) / abs(size), options.settling_band)
    overshoot = _overshoot(progress)
    ts = series.ts
    setpoint = np.asarray(series.setpoint, dtype=np.float64)[k0:k1]
    reference = np.asarray(series.reference, dtype=np.float64)[k0:k1]
    return {
        "t_s": _f(t[k0]),
        "kind": change.kind,
        "from_bar": _f(change.initial / PA_PER_BAR),
        "to_bar": _f(change.final / PA_PER_BAR),
        "size_bar": _f(size / PA_PER_BAR),
        "duration_s": _f(t[change.end] - t[k0]),
        "window_s": _f((k1 - k0) * ts),
        "t10_s": _f(t10),
        "t90_s": _f(t90),
        "rise_time_s": _f(t90 - t10) if t10 is not None and t90 is not None else None,
        "settling_time_s": _f(settle),
        "overshoot_pct": _f(overshoot),
        "iae_bar_s": _f(np.sum(np.abs(p - setpoint)) * ts / PA_PER_BAR),
        "iae_reference_bar_s": _f(np.sum(np.abs(p - reference)) * ts / PA_PER_BAR),
    }


def _side_ratio(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """|value| / limit on the value's side of zero (see :func:`violations`)."""
    ratio = np.zeros_like(values)
    span = hi - lo
    pos, neg = values > 0, values < 0
    if hi > 0:
        ratio[pos] = values[pos] / hi
    else:
        ratio[pos] = 1.0 + (values[pos] - hi) / span
    if lo < 0:
        ratio[neg] = values[neg] / lo
    else:
        ratio[neg] = 1.0 + (lo - values[neg]) / span
    return ratio


def _check_limit(
    values: np.ndarray, lo: float, hi: float, rtol: float, *, rate: bool = False
) -> dict[str, int | float | None]:
    """``{count, max_ratio}`` of one constraint (see :func:`violations`)."""
    finite = np.isfinite(values)
    non_finite = int(len(values) - np.count_nonzero(finite))
    values = values[finite]
    count = 0 if rate else non_finite
    if len(values):
        over = values > hi + rtol * abs(hi)
        under = values < lo - rtol * abs(lo)
        count += int(np.count_nonzero(over | under))
    if non_finite and not rate:
        return {"count": count, "max_ratio": None}
    ratio = float(np.max(_side_ratio(values, lo, hi))) if len(values) else 0.0
    return {"count": count, "max_ratio": _f(ratio)}


def violations(
    u_alpha: np.ndarray,
    u_v: np.ndarray,
    limits: ConstraintLimits,
    ts: float,
    options: MetricsOptions = DEFAULT_OPTIONS,
) -> dict[str, dict[str, int | float | None]]:
    """Violations of the constraints (24) by the commands.

    ``u_alpha`` and ``u_v`` are checked against their magnitude limits at every step; the rates
    ``u(k) - u(k-1)`` (k >= 1) against ``[du_min Ts, du_max Ts]``.  ``count`` is the number of
    violating steps; ``max_ratio`` the worst ``|value| / limit`` over all steps, with the
    limit on the value's side of zero (``u_max`` for positive values, ``|u_min|`` for
    negative ones; rates the same with ``du_max Ts``, ``|du_min| Ts``).  A ratio above 1 is a
    violation (beyond the tolerance ``violation_rtol``).  Should a limit not lie on the value's
    side of zero (``u_max <= 0 < u``), the ratio is ``1 + distance / (u_max - u_min)``.

    A non-finite command sample (NaN, inf: a faulty controller, seen in a recording) violates
    its magnitude constraint: it is counted, and ``max_ratio`` of that constraint is None (the
    worst ratio is unbounded; the count says how many).  Rates to and from a non-finite sample
    are undefined and left out of the rate constraint (count and ratio over the other steps).
    """
    u_alpha = np.asarray(u_alpha, dtype=np.float64)
    u_v = np.asarray(u_v, dtype=np.float64)
    rtol = options.violation_rtol
    with np.errstate(invalid="ignore"):  # inf - inf: a rate left out as non-finite
        du_alpha, du_v = np.diff(u_alpha), np.diff(u_v)
    return {
        "u_alpha": _check_limit(u_alpha, limits.u_alpha_min, limits.u_alpha_max, rtol),
        "du_alpha": _check_limit(
            du_alpha,
            limits.du_alpha_min * ts,
            limits.du_alpha_max * ts,
            rtol,
            rate=True,
        ),
        "u_v": _check_limit(u_v, limits.u_v_min, limits.u_v_max, rtol),
        "du_v": _check_limit(du_v, limits.du_v_min * ts, limits.du_v_max * ts, rtol, rate=True),
    }


def count_reference_plateaus(
    series: RunSeries,
    changes: list[SetpointChange],
    options: MetricsOptions = DEFAULT_OPTIONS,
) -> int:
    """Intermediate plateaus (staircase steps) of the revised reference.

    Within each setpoint change's window, a plateau is a maximal run of at least
    ``plateau_min_steps`` samples over which the reference stays constant (sample-to-sample
    change at most ``plateau_flat_fraction * |S|``) while it is farther than
    ``plateau_band_fraction * |S|`` from the change's initial value, from its final value and
    from the setpoint: the reference stopped part way.  A governor that holds its reference
    because no admissible step exists (the nominal RG of Fig. 8) makes such plateaus; a smooth
    or filtered reference, or none at all, makes none.
    """
    reference = np.asarray(series.reference, dtype=np.float64)
    setpoint = np.asarray(series.setpoint, dtype=np.float64)
    count = 0
    for change in changes:
        k0, k1 = change.start, change.window_end
        r, x = reference[k0:k1], setpoint[k0:k1]
        if len(r) < 2:
            continue
        scale = abs(change.size)
        band = options.plateau_band_fraction * scale
        flat_tol = max(options.plateau_flat_fraction * scale, 1e-9)
        between = (
            (np.abs(r - change.initial) > band)
            & (np.abs(r - change.final) > band)
            & (np.abs(x - r) > band)
        )
        pair = (np.abs(np.diff(r)) <= flat_tol) & between[:-1] & between[1:]
        edges = np.diff(np.concatenate([[0], pair.astype(np.int8), [0]]))
        lengths = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
        count += int(np.count_nonzero(lengths + 1 >= options.plateau_min_steps))
    return count


def governor_step_ms(compute_s: np.ndarray | None) -> dict[str, float | None] | None:
    """Median, 99th percentile and maximum of the governor's compute time per step [ms]."""
    if compute_s is None:
        return None
    values = np.asarray(compute_s, dtype=np.float64)
    values = values[np.isfinite(values)] * 1e3
    if len(values) == 0:
        return None
    return {
        "median": _f(np.median(values)),
        "p99": _f(np.percentile(values, 99)),
        "max": _f(np.max(values)),
    }


# -- what the governor accepted, plateau ends, valve losses, the bound ---------------------------


def parameter_values(series: RunSeries, node: str) -> Mapping[str, Any] | None:
    """The parameters of ``node`` the run used, as a mapping; None if the run does not say.

    The simulator puts ``node -> dict`` into ``metadata["parameters"]``; a recording read back
    puts the parsed values into ``metadata["parameter_values"]`` (``metadata["parameters"]``
    holds the recorded YAML text there).
    """
    for key in ("parameter_values", "parameters"):
        values = (series.metadata.get(key) or {}).get(node)
        if isinstance(values, Mapping):
            return values
    return None


def setpoint_range(series: RunSeries) -> tuple[float, float] | None:
    """``(setpoint_min, setpoint_max)`` [Pa] of the run's governor; None if unknown."""
    values = parameter_values(series, "reference_governor")
    if values is None or "setpoint_min" not in values or "setpoint_max" not in values:
        return None
    return float(values["setpoint_min"]), float(values["setpoint_max"])


def accepted_setpoint(series: RunSeries) -> np.ndarray:
    """The setpoint as the governor accepted it [Pa], per step.

    Where the run recorded it (``governor_status/accepted_setpoint``) that is the truth: the
    setpoint in force at the governor, whether it came on the topic or as the ``setpoint``
    parameter, clamped, and the held one before the first (a setpoint the governor never got
    is not in it).  Elsewhere (older recordings, steps without a status) the recorded
    setpoint clamped to the governor's range, ``x_a(k) = min(max(x_d(k), setpoint_min),
    setpoint_max)``; ``x_d`` itself when the run does not say what the range was.
    """
    setpoint = np.asarray(series.setpoint, dtype=np.float64)
    bounds = setpoint_range(series)
    clamped = setpoint if bounds is None else clamp_setpoint(setpoint, *bounds)
    if series.accepted_setpoint is None:
        return clamped
    governed = np.asarray(series.accepted_setpoint, dtype=np.float64)
    return np.where(np.isfinite(governed), governed, clamped)


def plateau_end_errors(
    t: np.ndarray,
    setpoint: np.ndarray,
    pressure: np.ndarray,
    options: MetricsOptions = DEFAULT_OPTIONS,
) -> list[dict[str, float | None]]:
    """The tracking error at the end of every plateau of the setpoint [bar].

    A plateau is a maximal run of at least two samples over which the setpoint does not move
    (no sample-to-sample change above ``move_tolerance_pa``): the hold before the first change,
    between changes, and after the last.  Its end error is the mean of ``P1 - x`` over its last
    ``plateau_end_window_s`` (at least one sample, at most the plateau): what the press has
    reached when the setpoint moves on, or when the run ends.

    Returns
    -------
    list of dict
        ``{"t_s": time of the plateau's last sample, "duration_s", "setpoint_bar",
        "error_bar"}`` in time order.
    """
    x = np.asarray(setpoint, dtype=np.float64)
    p = np.asarray(pressure, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if len(x) < 2:
        return []
    still = np.abs(np.diff(x)) <= options.move_tolerance_pa  # still[i]: samples i, i + 1 equal
    edges = np.diff(np.concatenate([[0], still.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)  # samples [a, b]
    ts = float(t[1] - t[0])
    tail = max(1, round(options.plateau_end_window_s / ts))
    result = []
    for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
        first = max(a, b - tail + 1)
        result.append(
            {
                "t_s": _f(t[b]),
                "duration_s": _f(t[b] - t[a]),
                "setpoint_bar": _f(x[b] / PA_PER_BAR),
                "error_bar": _f(np.mean(p[first : b + 1] - x[first : b + 1]) / PA_PER_BAR),
            }
        )
    return result


@dataclass(frozen=True)
class ValveOrifice:
    """The valve's orifice law (3) as the throttling loss needs it.

    Attributes
    ----------
    flow_gain : float
        k_q [m^3/(s m sqrt(Pa))], flow per metre of spool and root pascal.
    supply_pressure, tank_pressure : float
        Ps, Pt [Pa].
    source : str
        Where the values came from (``press_plant`` or ``pressure_controller`` parameters).
    """

    flow_gain: float
    supply_pressure: float
    tank_pressure: float
    source: str = ""

    @classmethod
    def of(cls, series: RunSeries) -> ValveOrifice | None:
        """The run's valve: the plant's parameters, else the controller's nominal model."""
        plant = parameter_values(series, "press_plant")
        keys = ("valve_flow_gain", "supply_pressure", "tank_pressure")
        if plant is not None and all(k in plant for k in keys):
            return cls(
                float(plant["valve_flow_gain"]),
                float(plant["supply_pressure"]),
                float(plant["tank_pressure"]),
                "press_plant parameters",
            )
        ctrl = parameter_values(series, "pressure_controller")
        if ctrl is not None and all(k in ctrl for k in (*keys, "valve_position_gain")):
            # the controller's k_q k_x is per volt; per metre of spool divide by k_x
            return cls(
                float(ctrl["valve_flow_gain"]) / float(ctrl["valve_position_gain"]),
                float(ctrl["supply_pressure"]),
                float(ctrl["tank_pressure"]),
                "pressure_controller parameters (nominal model)",
            )
        return None


def valve_throttling_power(
    pressure: np.ndarray, spool: np.ndarray, valve: ValveOrifice
) -> np.ndarray:
    """Hydraulic power dissipated across the valve's metering edge [W], per sample.

    With the spool open to supply (``x_v > 0``) the oil drops from Ps to P1, open to tank
    (``x_v < 0``) from P1 to Pt; the orifice law (3) gives the flow
    ``|Q_v| = k_q |x_v| sqrt(|dP|)``, and the power turned into heat is

        P_loss = |Q_v| |dP| = k_q |x_v| |dP|^(3/2),   dP = Ps - P1 (x_v > 0), P1 - Pt (x_v < 0)

    in W = Pa m^3/s.  A pump's flow costs no such loss: this is the price of using the valve.
    """
    p = np.asarray(pressure, dtype=np.float64)
    x_v = np.asarray(spool, dtype=np.float64)
    drop = np.abs(np.where(x_v > 0, valve.supply_pressure - p, p - valve.tank_pressure))
    return valve.flow_gain * np.abs(x_v) * drop**1.5


def valve_power_loss(
    series: RunSeries, valve: ValveOrifice | None = None
) -> dict[str, float | str | None] | None:
    """Energy, mean and peak of :func:`valve_throttling_power` over the run.

    ``energy_kj = Ts sum_k P_loss(k) / 1e3``, ``mean_kw`` over the run's ``n Ts``, ``peak_kw``
    the largest sample; ``source`` names the valve's parameters.  None without the spool
    position or without a valve (``valve`` not given and not in the run's parameters).
    """
    valve = valve or ValveOrifice.of(series)
    if valve is None or series.valve_position is None:
        return None
    power = valve_throttling_power(series.pressure, series.valve_position, valve)
    if not np.all(np.isfinite(power)):
        return None
    energy = float(np.sum(power)) * series.ts
    return {
        "energy_kj": _f(energy / 1e3),
        "mean_kw": _f(energy / (len(power) * series.ts) / 1e3),
        "peak_kw": _f(np.max(power) / 1e3),
        "source": valve.source,
    }


def bound_ratios(
    steps: list[dict[str, Any]], bound: Mapping[str, Any], ts: float
) -> list[dict[str, float | None]]:
    """Rise time of each step over the bound's rise time for the same setpoint change.

    ``bound`` is the output of ``hydro-press-bound --json`` (or
    :meth:`hydro_press_control.bound.BoundResult.to_dict`): its ``steps`` are matched to
    ``steps`` by their time ``t_s`` (within Ts / 2).  ``ratio = rise_time_s /
    bound_rise_time_s`` (1 = as fast as the actuator limits allow); None where either is unknown.
    """
    theirs = [s for s in bound.get("steps") or [] if s.get("t_s") is not None]
    result = []
    for step in steps:
        match = next((b for b in theirs if abs(b["t_s"] - step["t_s"]) <= 0.5 * ts), None)
        ours = step.get("rise_time_s")
        best = match.get("rise_time_s") if match else None
        ratio = ours / best if ours is not None and best else None
        result.append(
            {"t_s": step["t_s"], "rise_time_s": ours, "bound_rise_time_s": best, "ratio": _f(ratio)}
        )
    return result


def _accepted_metrics(series: RunSeries, options: MetricsOptions) -> dict[str, Any]:
    """Tracking metrics against the accepted setpoint (see :func:`compute_metrics`)."""
    n = len(series.t)
    accepted = accepted_setpoint(series)
    raw = np.asarray(series.setpoint, dtype=np.float64)
    bounds = setpoint_range(series)
    run = replace(series, setpoint=accepted)
    changes = find_setpoint_changes(accepted, options)
    steps = [step_metrics(run, change, options) for change in changes]
    largest = steps[int(np.argmax([abs(c.size) for c in changes]))] if changes else None
    pressure = np.asarray(series.pressure, dtype=np.float64)
    tail = max(1, math.ceil(options.steady_state_fraction * n))
    ends = plateau_end_errors(series.t, accepted, pressure, options)
    worst = max((abs(e["error_bar"]) for e in ends if e["error_bar"] is not None), default=None)
    return {
        "range_bar": ([bounds[0] / PA_PER_BAR, bounds[1] / PA_PER_BAR] if bounds else None),
        "clamped_samples": int(np.count_nonzero(accepted != raw)),
        "rise_time_s": largest["rise_time_s"] if largest else None,
        "settling_time_s": largest["settling_time_s"] if largest else None,
        "overshoot_pct": largest["overshoot_pct"] if largest else None,
        "iae_bar_s": _f(np.sum(np.abs(pressure - accepted)) * series.ts / PA_PER_BAR),
        "steady_state_error_bar": _f(np.mean(pressure[-tail:] - accepted[-tail:]) / PA_PER_BAR),
        "plateau_end_errors": ends,
        "plateau_end_error_max_bar": _f(worst),
        "steps": steps,
    }


def compute_metrics(
    series: RunSeries,
    *,
    wall_s: float | None = None,
    options: MetricsOptions = DEFAULT_OPTIONS,
    bound: Mapping[str, Any] | None = None,
    valve: ValveOrifice | None = None,
) -> dict[str, Any]:
    """All metrics of one run (docs/metrics.md).

    Parameters
    ----------
    series : RunSeries
        The run; ``t``, ``setpoint``, ``reference``, ``pressure``, ``u_alpha`` and ``u_v`` must
        be of equal length, and all but the commands finite (non-finite ``u_alpha``, ``u_v``
        samples count as violations, see :func:`violations`).
    wall_s : float, optional
        Wall-clock duration of the run [s]; the key ``wall_s`` is present only if given.
    options : MetricsOptions
        Tolerances.
    bound : mapping, optional
        The physical bound for the run's profile (``hydro-press-bound --json``), for
        ``bound_ratio``.
    valve : ValveOrifice, optional
        The valve for ``valve_power_loss``; default: from the run's parameters.

    Returns
    -------
    dict
        ``rise_time_s``, ``settling_time_s``, ``overshoot_pct`` (of the largest step, None if
        the run has no step), ``iae_bar_s`` (``Ts * sum |P1 - x_d|`` over the run, bar*s),
        ``iae_reference_bar_s`` (same against the revised reference), ``steady_state_error_bar``
        (mean of ``P1 - x_d`` over the last 10 % of the samples), ``violations`` (see
        :func:`violations`), ``reference_total_variation_bar`` (``sum |x_rev(k) - x_rev(k-1)|``),
        ``reference_intermediate_steps`` (see :func:`count_reference_plateaus`),
        ``governor_step_ms`` (see :func:`governor_step_ms`, None without compute times),
        ``late_commands`` (None if unknown), ``stall_count`` and ``stalled_time_s`` (see
        :func:`stall_metrics`), ``sim_s`` (``n * Ts``), ``steps`` (one dict per
        setpoint change, see :func:`step_metrics`) and, if given, ``wall_s``.  Beyond the
        paper: ``accepted_setpoint`` (the tracking metrics again, against the setpoint the
        governor accepted, with the error at every plateau's end, see
        :func:`accepted_setpoint`, :func:`plateau_end_errors`), ``plateau_end_error_max_bar``
        (the worst of those), ``valve_power_loss`` (see :func:`valve_power_loss`),
        ``bound_ratio`` (rise time against the accepted setpoint over the bound's, largest
        step; None without ``bound``) and ``bound_ratios`` (per step, see
        :func:`bound_ratios`; None without ``bound``).

    Raises
    ------
    MetricsError
        If the series is inconsistent or has non-finite samples other than commands.
    """
    n = _check(series)
    ts = float(series.ts)
    pressure = np.asarray(series.pressure, dtype=np.float64)
    setpoint = np.asarray(series.setpoint, dtype=np.float64)
    reference = np.asarray(series.reference, dtype=np.float64)
    changes = find_setpoint_changes(setpoint, options)
    steps = [step_metrics(series, change, options) for change in changes]
    largest = steps[int(np.argmax([abs(c.size) for c in changes]))] if changes else None
    tail = max(1, math.ceil(options.steady_state_fraction * n))
    result: dict[str, Any] = {
        "rise_time_s": largest["rise_time_s"] if largest else None,
        "settling_time_s": largest["settling_time_s"] if largest else None,
        "overshoot_pct": largest["overshoot_pct"] if largest else None,
        "iae_bar_s": _f(np.sum(np.abs(pressure - setpoint)) * ts / PA_PER_BAR),
        "iae_reference_bar_s": _f(np.sum(np.abs(pressure - reference)) * ts / PA_PER_BAR),
        "steady_state_error_bar": _f(np.mean(pressure[-tail:] - setpoint[-tail:]) / PA_PER_BAR),
        "violations": violations(series.u_alpha, series.u_v, series.limits, ts, options),
        "reference_total_variation_bar": _f(np.sum(np.abs(np.diff(reference))) / PA_PER_BAR),
        "reference_intermediate_steps": count_reference_plateaus(series, changes, options),
        "governor_step_ms": governor_step_ms(series.compute_time),
        "late_commands": int(series.late_commands) if series.late_commands is not None else None,
        **stall_metrics(series.stalled, ts),
        "sim_s": _f(n * ts),
        "steps": steps,
    }
    accepted = _accepted_metrics(series, options)
    result["accepted_setpoint"] = accepted
    result["plateau_end_error_max_bar"] = accepted["plateau_end_error_max_bar"]
    result["valve_power_loss"] = valve_power_loss(series, valve)
    ratios = bound_ratios(accepted["steps"], bound, ts) if bound is not None else None
    result["bound_ratios"] = ratios
    result["bound_ratio"] = None
    if ratios:
        sizes = [abs(s["size_bar"] or 0.0) for s in accepted["steps"]]
        result["bound_ratio"] = ratios[int(np.argmax(sizes))]["ratio"]
    if wall_s is not None:
        result["wall_s"] = _f(wall_s)
    return result


def stall_metrics(stalled: np.ndarray | None, ts: float) -> dict[str, Any]:
    """``stall_count`` (rising edges of the stall flag) and ``stalled_time_s`` (flagged time).

    ``stalled_time_s`` is the number of flagged steps times Ts; both are None without the flag.

    The flag rises once the governor has not moved the reference towards the setpoint for
    ``stall_time`` (``GovernorParameters``), so every episode is at least that long.
    """
    if stalled is None:
        return {"stall_count": None, "stalled_time_s": None}
    flag = np.asarray(stalled, dtype=bool)
    rises = int(flag[0]) + int(np.count_nonzero(flag[1:] & ~flag[:-1])) if flag.size else 0
    return {"stall_count": rises, "stalled_time_s": _f(np.count_nonzero(flag) * ts)}


# -- comparing two runs ------------------------------------------------------------------------

#: Signals that :func:`compare_series` compares when both runs have them: every float signal
#: of the contract but the governor's compute time (wall-clock time, different in every run).
COMPARED_SIGNALS: tuple[str, ...] = tuple(n for n in VALUE_SIGNALS if n != "compute_time")


@dataclass(frozen=True)
class SignalDifference:
    """How one signal of two runs differs: largest |a - b|, where, and the RMS difference."""

    max_abs: float
    index_of_max: int
    rms: float
    scale: float

    @property
    def relative(self) -> float:
        """``max_abs`` over the signal's largest magnitude in run ``a`` (0 if that is 0)."""
        return self.max_abs / self.scale if self.scale > 0 else self.max_abs


def compare_series(
    a: RunSeries, b: RunSeries, signals: tuple[str, ...] = COMPARED_SIGNALS
) -> dict[str, SignalDifference]:
    """Compare two runs step by step (e.g. a lockstep recording with the offline simulator).

    The runs are compared over their common length; signals missing from either run are
    skipped.  ``a`` sets the scale for :attr:`SignalDifference.relative`.

    Raises
    ------
    MetricsError
        If the control periods differ by more than 1e-9 relative.
    """
    if not math.isclose(a.ts, b.ts, rel_tol=1e-9):
        raise MetricsError(f"control periods differ: {a.ts!r} s and {b.ts!r} s")
    n = min(len(a.t), len(b.t))
    result: dict[str, SignalDifference] = {}
    for name in signals:
        va, vb = getattr(a, name, None), getattr(b, name, None)
        if va is None or vb is None:
            continue
        xa = np.asarray(va, dtype=np.float64)[:n]
        xb = np.asarray(vb, dtype=np.float64)[:n]
        diff = np.abs(xa - xb)
        i = int(np.argmax(diff)) if n else 0
        result[name] = SignalDifference(
            max_abs=float(diff[i]) if n else 0.0,
            index_of_max=i,
            rms=float(np.sqrt(np.mean(diff**2))) if n else 0.0,
            scale=float(np.max(np.abs(xa))) if n else 0.0,
        )
    return result
