"""Tuning the controller and the governor for an uncertain press (``hydro-press-tune``).

The problem
-----------
Given a study (:mod:`hydro_press_control.study.spec`: the nominal model in ``params``, the
press's uncertainty, the profiles and the governor mode), find the design ``theta`` (values of
``pressure_controller`` and ``reference_governor`` parameters in a declared search space) that

    minimises   R(theta) = mean (or max) over the presses p of  mean over the steps s of rise(p, s)
    subject to  for every press p of the evaluation set and every step s of every profile:
                    no violation of (24)-(25) (the sent commands, and the demands the command
                    guard had to cut: ``commands_guarded``),
                    overshoot(p, s) <= overshoot_max_pct (3 %),
                    no stall of the governor,
                    every step reached (its 90 % rise crossed), no failed run.

``rise`` is the 10-90 % rise time of :func:`hydro_press_control.metrics.step_metrics` against
the setpoint the governor accepted.  The evaluation set is every corner of the box (the
study's ``relative`` and ``uniform`` distributions at both ends, as ``corners: true`` makes
them, times its ``values`` axes) and ``samples`` presses drawn inside it (the study's own draws).

The search
----------
Optuna's TPE sampler (seeded, with its constraint handling: a trial's constraint values are
the counts of violating runs, stalls, unreached steps and failures, and the worst overshoot
beyond the bound) proposes the designs one after the other; the first trials are the study's
own design (``params`` or the package defaults), then that design with its governor (K_f, M_f)
1.25, 1.6 and 2 times as fast if it met the constraints, else 0.8, 0.64 and 0.5 times
(:func:`seed_points`), where they lie in the space.  Where the study's own design meets the
constraints and no trial is faster, it is the result: the search never ends slower than the
design it starts from.  Each
trial's runs go to the Dask workers (:class:`hydro_press_control.study.engine.Evaluator`) in
chunks of ``chunk`` runs, the presses that failed most often in earlier trials first; a trial
stops at the first chunk with an infeasible run (it is infeasible whatever the rest gives).  Every
quantity is a function of the study, the settings and the seed alone: the chunks do not
depend on the number of workers, and each run's row depends only on its task, so 1 and 2
workers give the same trials and the same file.

The search space
----------------
``tune.space`` in the study file maps a parameter to ``{log: [low, high]}``, ``{uniform: [low,
high]}`` or ``{fixed: value}``.  Parameters are ``pressure_controller.<name>`` and
``reference_governor.<name>``, and two derived ones:

``observer_bandwidth`` [rad/s]
    The double pole ``omega_o`` of the observer error ``s^2 + k1 s + k2 h = 0`` (12):
    ``k1 = 2 omega_o``, ``k2 = omega_o^2 / h`` with ``h = beta_e / V01`` of the nominal model.
``governor_margin`` [-]
    A factor on the box: each ``reference_governor.uncertainty_*`` is ``governor_margin`` times
    the largest relative deviation of the box's ends from the nominal model (pump and valve
    gain, bulk modulus, dead volume, load stiffness; the leakage: its largest value).

:func:`default_space` (:data:`DEFAULT_SPACE`: ranges around the study's own design) is used
where the file gives no ``space``; entries of the file's ``space`` (and ``--search``) replace or
extend it (``{fixed: ...}`` removes a dimension and sets its value).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    ParameterError,
    PlantParameters,
)
from hydro_press_control.records import CONSTRAINED
from hydro_press_control.ros_yaml import dump_parameter_file
from hydro_press_control.study.sampling import RunTask, plan_runs
from hydro_press_control.study.spec import (
    DEFAULT_MAX_RUNS,
    StudySpec,
    StudySpecError,
    check_size,
)

#: The derived dimensions (see the module docstring).
OBSERVER_BANDWIDTH = "observer_bandwidth"
GOVERNOR_MARGIN = "governor_margin"
DERIVED = (OBSERVER_BANDWIDTH, GOVERNOR_MARGIN)

#: Sections whose parameters a design may set.
DESIGN_SECTIONS = (ControllerParameters.NODE_NAME, GovernorParameters.NODE_NAME)

#: The forms of a dimension in ``tune.space``.
FORMS = ("log", "uniform", "fixed")

#: The keys of ``tune``.
TUNE_KEYS = (
    "trials",
    "seed",
    "samples",
    "corners",
    "objective",
    "overshoot_max_pct",
    "chunk",
    "space",
)

#: Optuna's constraint values of a trial (:meth:`Evaluation.constraints`; feasible: all <= 0).
CONSTRAINT_NAMES = ("violating_runs", "stalled_runs", "unreached_or_failed", "overshoot_excess_pct")

#: The aggregates of the rise time over the presses.
OBJECTIVES = ("mean", "worst")

#: Demands cut by the controller's command guard that count as violations.
GUARD_COUNTERS = (
    "commands_guarded.non_finite",
    "commands_guarded.magnitude",
    "commands_guarded.rate",
)

#: The governor's uncertainty margins, the press parameter each one covers, and how the true
#: value compares with the nominal model's (a function of the box's end and the nominal sets).
MARGINS: dict[str, str] = {
    "uncertainty_pump_gain": "pump_flow_gain",
    "uncertainty_valve_gain": "valve_flow_gain",
    "uncertainty_bulk_modulus": "bulk_modulus",
    "uncertainty_dead_volume": "dead_volume",
    "uncertainty_load_stiffness": "contact_stiffness",
    "uncertainty_leakage": "leakage_coefficient",
}


class TuneError(StudySpecError):
    """The tuning cannot run as asked (its settings, its space); the message says why."""


@dataclass(frozen=True)
class Dimension:
    """One searched (or fixed) design parameter.

    Attributes
    ----------
    key : str
        ``<section>.<parameter>`` or a derived name (:data:`DERIVED`).
    form : str
        ``log``, ``uniform`` or ``fixed``.
    low, high : float
        The range (``low == high`` = the value for ``fixed``).
    """

    key: str
    form: str
    low: float
    high: float

    @property
    def searched(self) -> bool:
        """False for a fixed value."""
        return self.form != "fixed"

    def describe(self) -> str:
        """As written in a study file."""
        if self.form == "fixed":
            return f"fixed {self.low:.4g}"
        return f"{self.form} [{self.low:.4g}, {self.high:.4g}]"


#: The search space used where the study file gives none: the design's speed (c1, the
#: observer, the pump share's filter) and the governor's (K_f, M_f, T_p, the margins).  Each
#: entry is ``(form, low, high)`` as factors on the study's own design (so the space follows
#: whatever design the study starts from, which lies inside it), or ``absolute`` values.
DEFAULT_SPACE: dict[str, tuple[str, float, float]] = {
    "pressure_controller.c1": ("log", 1.0 / 3.0, 4.0),
    OBSERVER_BANDWIDTH: ("log", 0.5, 2.0),
    "pressure_controller.T_da": ("log", 0.25, 4.0),
    "reference_governor.feedback_gain": ("log", 0.25, 4.0),
    "reference_governor.rate_bound": ("log", 1.0 / 3.0, 5.0),
    "reference_governor.prediction_horizon": ("uniform", 0.5, 2.0),
    GOVERNOR_MARGIN: ("absolute", 0.0, 1.5),
}


def default_space(spec: StudySpec) -> tuple[Dimension, ...]:
    """:data:`DEFAULT_SPACE` around the study's own design, inside each parameter's range."""
    dims = []
    for key, (form, low, high) in DEFAULT_SPACE.items():
        if form == "absolute":
            dims.append(Dimension(key, "uniform", low, high))
            continue
        if key == OBSERVER_BANDWIDTH:
            base, lo, hi = spec.controller.k1 / 2.0, None, None
        else:
            section, _, name = key.partition(".")
            base = float(getattr(spec.nominal_set(section), name))
            p = {
                ControllerParameters.NODE_NAME: ControllerParameters.specs(),
                GovernorParameters.NODE_NAME: GovernorParameters.specs(),
            }[section][name]
            lo, hi = p.minimum, p.maximum
        a, b = base * low, base * high
        if lo is not None:
            a = max(a, lo)
        if hi is not None:
            b = min(b, hi)
        dims.append(Dimension(key, form, a, b))
    return tuple(dims)


@dataclass(frozen=True)
class TuneSettings:
    """How the search runs (``tune`` of the study file, then the command line).

    Attributes
    ----------
    trials : int
        Designs evaluated (the first is the study's own design).
    seed : int
        Seed of the sampler (default: the study's ``seed``).
    samples : int
        Presses drawn inside the box besides its corners.
    corners : bool
        Evaluate every corner of the box.
    objective : str
        ``mean`` or ``worst`` rise time over the presses.
    overshoot_max_pct : float
        Largest overshoot allowed on any step [%].
    chunk : int
        Runs per chunk of a trial (a trial stops at the first infeasible chunk).
    space : tuple of Dimension
        The search space.
    """

    trials: int = 40
    seed: int = 0
    samples: int = 8
    corners: bool = True
    objective: str = "mean"
    overshoot_max_pct: float = 3.0
    chunk: int = 16
    space: tuple[Dimension, ...] = ()

    @property
    def searched(self) -> tuple[Dimension, ...]:
        """The dimensions searched."""
        return tuple(d for d in self.space if d.searched)


# -- settings ------------------------------------------------------------------------------------


def _fail(where: str, message: str) -> TuneError:
    return TuneError(f"{where}: {message}")


def _known_design_key(key: str, where: str) -> None:
    if key in DERIVED:
        return
    section, dot, name = key.partition(".")
    sets = {c.NODE_NAME: c for c in (ControllerParameters, GovernorParameters)}
    if not dot or section not in sets:
        raise _fail(
            where,
            f"tune.space.{key}: a design parameter is pressure_controller.<name>, "
            f"reference_governor.<name>, {OBSERVER_BANDWIDTH} or {GOVERNOR_MARGIN}",
        )
    spec = sets[section].specs().get(name)
    if spec is None:
        raise _fail(where, f"tune.space.{key}: {section} has no parameter {name!r}")
    if spec.kind not in (float, int) or spec.read_only:
        raise _fail(where, f"tune.space.{key}: not a numeric, writable parameter")
    if key == "reference_governor.mode":
        raise _fail(where, "tune.space: the governor mode is the study's 'governors'")


def parse_dimension(key: str, value: Any, where: str = "tune") -> Dimension:
    """One entry of ``tune.space`` (``{log: [a, b]}``, ``{uniform: [a, b]}``, ``{fixed: v}``)."""
    _known_design_key(key, where)
    if not isinstance(value, Mapping) or len(value) != 1:
        raise _fail(
            where,
            f"tune.space.{key} must be {{log: [low, high]}}, {{uniform: [low, high]}} "
            "or {fixed: value}",
        )
    ((form, args),) = value.items()
    if form not in FORMS:
        raise _fail(where, f"tune.space.{key}: unknown form {form!r} (use {', '.join(FORMS)})")

    def number(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise _fail(where, f"tune.space.{key}.{form}: {v!r} is not a finite number")
        return float(v)

    if form == "fixed":
        v = number(args)
        return Dimension(key, form, v, v)
    if not isinstance(args, list) or len(args) != 2:
        raise _fail(where, f"tune.space.{key}.{form} must be [low, high]")
    low, high = number(args[0]), number(args[1])
    if not low < high:
        raise _fail(where, f"tune.space.{key}.{form} = [{low:g}, {high:g}]: low must be below high")
    if form == "log" and low <= 0.0:
        raise _fail(where, f"tune.space.{key}.log = [{low:g}, {high:g}]: a log range is positive")
    return Dimension(key, form, low, high)


def _merged(
    data: Any, overrides: Mapping[str, Any] | None, where: str
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The file's ``tune`` keys with ``overrides`` over them, and the overrides' extra space."""
    data = {} if data is None else data
    if not isinstance(data, Mapping):
        raise _fail(where, "tune must be a mapping (trials, seed, samples, space, ...)")
    merged: dict[str, Any] = dict(data)
    extra_space: dict[str, Any] = {}
    for key, value in (overrides or {}).items():
        if value is None:
            continue
        if key == "space":
            extra_space.update(value)
        else:
            merged[key] = value
    unknown = sorted(set(map(str, merged)) - set(TUNE_KEYS))
    if unknown:
        raise _fail(
            where, f"tune: unknown key(s) {', '.join(unknown)} (known: {', '.join(TUNE_KEYS)})"
        )
    return merged, extra_space


def _search_space(
    raw_space: Any, extra_space: Mapping[str, Any], spec: StudySpec, where: str
) -> dict[str, Dimension]:
    """The default space with the file's and the overrides' dimensions over it, checked."""
    if raw_space is not None and not isinstance(raw_space, Mapping):
        raise _fail(where, "tune.space must be a mapping '<parameter>: {log|uniform|fixed: ...}'")
    space = {d.key: d for d in default_space(spec)}
    for key, value in {**dict(raw_space or {}), **extra_space}.items():
        space[str(key)] = parse_dimension(str(key), value, where)
    if OBSERVER_BANDWIDTH in space and (
        "pressure_controller.k1" in space or "pressure_controller.k2" in space
    ):
        raise _fail(
            where,
            f"tune.space: {OBSERVER_BANDWIDTH} sets k1 and k2; fix it or the gains, not both",
        )
    if GOVERNOR_MARGIN in space and any(f"reference_governor.{m}" in space for m in MARGINS):
        raise _fail(
            where,
            f"tune.space: {GOVERNOR_MARGIN} sets the uncertainty_* margins; "
            "give it or the margins, not both",
        )
    return space


def parse_settings(
    data: Any, spec: StudySpec, overrides: Mapping[str, Any] | None = None
) -> TuneSettings:
    """The settings from the study file's ``tune`` mapping, then ``overrides``.

    ``overrides`` takes the keys of :data:`TUNE_KEYS` (the command line's; ``space`` as a
    mapping like the file's, merged into it).
    """
    where = spec.source
    merged, extra_space = _merged(data, overrides, where)

    def integer(key: str, default: int, low: int, high: int) -> int:
        v = merged.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or not low <= v <= high:
            raise _fail(where, f"tune.{key} = {v!r} must be an integer in [{low}, {high}]")
        return v

    trials = integer("trials", TuneSettings.trials, 1, 100_000)
    seed = integer("seed", spec.seed, 0, 2**32 - 1)
    samples = integer("samples", TuneSettings.samples, 0, 1_000_000)
    chunk = integer("chunk", TuneSettings.chunk, 1, 100_000)
    corners = merged.get("corners", True)
    if not isinstance(corners, bool):
        raise _fail(where, f"tune.corners = {corners!r} must be true or false")
    if not corners and samples == 0:
        raise _fail(where, "tune: corners: false and samples: 0 leave no press to evaluate")
    objective = merged.get("objective", TuneSettings.objective)
    if objective not in OBJECTIVES:
        raise _fail(where, f"tune.objective = {objective!r} (use {', '.join(OBJECTIVES)})")
    overshoot = merged.get("overshoot_max_pct", TuneSettings.overshoot_max_pct)
    if (
        isinstance(overshoot, bool)
        or not isinstance(overshoot, (int, float))
        or not (0.0 <= overshoot < 100.0)
    ):
        raise _fail(where, f"tune.overshoot_max_pct = {overshoot!r} must lie in [0, 100)")
    space = _search_space(merged.get("space"), extra_space, spec, where)
    settings = TuneSettings(
        trials=trials,
        seed=seed,
        samples=samples,
        corners=corners,
        objective=str(objective),
        overshoot_max_pct=float(overshoot),
        chunk=chunk,
        space=tuple(space.values()),
    )
    if not settings.searched:
        raise _fail(where, "tune.space: every dimension is fixed; nothing to search")
    return settings


def space_from_options(entries: Sequence[str]) -> dict[str, Any]:
    """``--search KEY=LOW:HIGH[:log]`` and ``--search KEY=VALUE`` (fixed) as a space mapping."""
    space: dict[str, Any] = {}
    for entry in entries:
        key, eq, text = entry.partition("=")
        parts = text.split(":")
        try:
            if not eq or not key:
                raise ValueError
            if len(parts) == 1:
                space[key] = {"fixed": float(parts[0])}
            elif len(parts) in (2, 3):
                form = parts[2] if len(parts) == 3 else "uniform"
                if form not in ("log", "uniform"):
                    raise ValueError
                space[key] = {form: [float(parts[0]), float(parts[1])]}
            else:
                raise ValueError
        except ValueError:
            raise TuneError(
                f"--search {entry!r}: give KEY=LOW:HIGH, KEY=LOW:HIGH:log or KEY=VALUE"
            ) from None
    return space


# -- designs -------------------------------------------------------------------------------------


def observer_gains(bandwidth: float, controller: ControllerParameters) -> tuple[float, float]:
    r"""Observer gains for a double pole at ``-omega_o``: :math:`s^2 + k_1 s + k_2 h`.

    Parameters
    ----------
    bandwidth : float
        ``omega_o`` [rad/s].
    controller : ControllerParameters
        The nominal model (``h = beta_e / V01`` [Pa/m^3]).

    Returns
    -------
    (k1, k2)
        ``k1 = 2 omega_o`` [1/s], ``k2 = omega_o^2 / h`` [m^3/(s Pa s)].
    """
    h = controller.bulk_modulus / controller.dead_volume
    return 2.0 * bandwidth, bandwidth * bandwidth / h


def box_deviations(spec: StudySpec) -> dict[str, float]:
    """Per governor margin (:data:`MARGINS`): the box's largest deviation from the model.

    Relative for the gains, the bulk modulus, the dead volume and the load stiffness
    (``max |end / nominal - 1|`` over the box's ends, against the controller's nominal model, or
    the governor's ``load_stiffness``); the largest leakage coefficient for
    ``uncertainty_leakage``.  Parameters the study does not vary give their nominal offset
    (0 where the plant and the model agree).
    """
    plant, model, gov = spec.plant, spec.controller, spec.governor
    ranges: dict[str, tuple[float, float]] = {}
    for name in set(MARGINS.values()) | {"valve_position_gain"}:
        v = float(getattr(plant, name))
        ranges[name] = (v, v)
    for u in spec.uncertainty:
        bounds = u.bounds()
        if u.section == PlantParameters.NODE_NAME and u.name in ranges and bounds is not None:
            ranges[u.name] = bounds
        elif u.section == PlantParameters.NODE_NAME and u.name in ranges and u.kind == "normal":
            mean, std = u.args
            ranges[u.name] = (mean - 2.0 * std, mean + 2.0 * std)

    def relative(ends: Sequence[float], nominal: float) -> float:
        return max(abs(e / nominal - 1.0) for e in ends)

    kx = ranges["valve_position_gain"]
    valve = [q * x for q in ranges["valve_flow_gain"] for x in kx]  # k_q k_x
    return {
        "uncertainty_pump_gain": relative(ranges["pump_flow_gain"], model.pump_flow_gain),
        "uncertainty_valve_gain": relative(valve, model.valve_flow_gain),
        "uncertainty_bulk_modulus": relative(ranges["bulk_modulus"], model.bulk_modulus),
        "uncertainty_dead_volume": relative(ranges["dead_volume"], model.dead_volume),
        "uncertainty_load_stiffness": relative(ranges["contact_stiffness"], gov.load_stiffness),
        "uncertainty_leakage": max(0.0, *ranges["leakage_coefficient"]),
    }


def design_values(
    point: Mapping[str, float], settings: TuneSettings, spec: StudySpec
) -> dict[str, Any]:
    """The ``<section>.<parameter>`` values of a point of the space (fixed dimensions added)."""
    values: dict[str, Any] = {}
    full = {d.key: d.low for d in settings.space if not d.searched}
    full.update(point)
    specs = {
        ControllerParameters.NODE_NAME: ControllerParameters.specs(),
        GovernorParameters.NODE_NAME: GovernorParameters.specs(),
    }
    for key, value in full.items():
        if key == OBSERVER_BANDWIDTH:
            k1, k2 = observer_gains(value, spec.controller)
            values["pressure_controller.k1"] = k1
            values["pressure_controller.k2"] = k2
        elif key == GOVERNOR_MARGIN:
            for name, deviation in box_deviations(spec).items():
                p = GovernorParameters.specs().get(name)
                if p is None:
                    continue
                margin = value * deviation
                top = p.maximum if p.maximum is not None else margin
                values[f"reference_governor.{name}"] = float(min(max(margin, 0.0), top))
        else:
            section, _, name = key.partition(".")
            kind = specs[section][name].kind
            values[key] = round(value) if kind is int else float(value)
    return values


def design_sets(
    spec: StudySpec, values: Mapping[str, Any]
) -> tuple[ControllerParameters, GovernorParameters]:
    """The nominal controller and governor with a design's values (validated)."""
    changes: dict[str, dict[str, Any]] = {s: {} for s in DESIGN_SECTIONS}
    for key, value in values.items():
        section, _, name = key.partition(".")
        changes[section][name] = value
    controller = spec.controller.replace(**changes[ControllerParameters.NODE_NAME])
    governor = spec.governor.replace(**changes[GovernorParameters.NODE_NAME])
    return controller, governor


def baseline_point(settings: TuneSettings, spec: StudySpec) -> dict[str, float] | None:
    """The study's own design as a point of the space (None where it lies outside)."""
    point: dict[str, float] = {}
    for d in settings.searched:
        if d.key == OBSERVER_BANDWIDTH:
            value = spec.controller.k1 / 2.0
        elif d.key == GOVERNOR_MARGIN:
            deviations = box_deviations(spec)
            ratios = [
                getattr(spec.governor, name) / dev
                for name, dev in deviations.items()
                if dev > 0 and hasattr(spec.governor, name)
            ]
            value = max(ratios) if ratios else 0.0
        else:
            section, _, name = d.key.partition(".")
            value = float(getattr(spec.nominal_set(section), name))
        if not d.low <= value <= d.high:
            return None
        point[d.key] = value
    return point


#: The governor's speed parameters and the factors of the first trials on them: the study's own
#: design first; then, if it met the constraints, its governor faster (it has margin to spend),
#: else slower (it overshoots slightly): its nearest faster or feasible neighbours.
SPEED_KEYS = ("reference_governor.feedback_gain", "reference_governor.rate_bound")
SPEED_FACTORS = (1.0,)
FASTER_FACTORS = (1.25, 1.6, 2.0)
SLOWER_FACTORS = (0.8, 0.64, 0.5)


def seed_points(
    settings: TuneSettings, spec: StudySpec, factors: Sequence[float] = SPEED_FACTORS
) -> list[dict[str, float]]:
    """Trials from the study's design with its governor scaled by ``factors``.

    :data:`SPEED_FACTORS` (the design itself) first; :data:`FASTER_FACTORS` or
    :data:`SLOWER_FACTORS` after it, as it met the constraints or not.  Empty when the study's
    design lies outside the space; factors that leave the space (or change nothing, without
    a speed dimension) are skipped.
    """
    start = baseline_point(settings, spec)
    if start is None:
        return []
    dims = {d.key: d for d in settings.searched}
    points: list[dict[str, float]] = []
    for factor in factors:
        point = dict(start)
        for key in SPEED_KEYS:
            if key in dims:
                point[key] = start[key] * factor
        inside = all(dims[k].low <= v <= dims[k].high for k, v in point.items())
        if inside and point not in points:
            points.append(point)
    return points


# -- the presses ---------------------------------------------------------------------------------


def evaluation_tasks(spec: StudySpec, settings: TuneSettings) -> list[RunTask]:
    """The runs of one design: the box's corners and ``samples`` presses inside.

    Every profile and governor of the study, numbered from 0 (a trial adds its design's values
    to each task's parameters).
    """
    tasks: list[RunTask] = []
    if settings.corners:
        corner_axes = tuple(
            u.as_corners() if u.kind in ("relative", "uniform") else u for u in spec.uncertainty
        )
        corners = dataclasses.replace(spec, samples=1, uncertainty=corner_axes, corners=True)
        tasks.extend(plan_runs(corners))
    if settings.samples:
        tasks.extend(plan_runs(dataclasses.replace(spec, samples=settings.samples)))
    return [dataclasses.replace(t, run=i) for i, t in enumerate(tasks)]


def check_tuning_size(
    spec: StudySpec, settings: TuneSettings, max_runs: int = DEFAULT_MAX_RUNS
) -> int:
    """Runs of the whole search (trials x runs per design), refused over ``max_runs``.

    Computed from the sizes alone, before any run is planned.
    """
    per_design = 0
    groups = len(spec.governors) * len(spec.profiles)
    if settings.corners:
        axes = [u for u in spec.uncertainty if u.kind in ("relative", "uniform") or u.is_grid]
        per_design += groups * math.prod(2 if not u.is_grid else len(u.args) for u in axes)
    per_design += groups * settings.samples * spec.grid_size
    total = per_design * (settings.trials + 1)
    if total > max_runs:
        raise _fail(
            spec.source,
            f"tuning: {per_design:,} runs per design x ({settings.trials} trials + the "
            f"baseline) = {total:,} runs, more than the limit of {max_runs:,}: fewer trials, "
            "samples or uncertain parameters, or raise the limit on purpose (--max-runs)",
        )
    check_size(dataclasses.replace(spec, samples=settings.samples or 1), max_runs)
    return per_design


# -- evaluating a design -------------------------------------------------------------------------


@dataclass
class RunScore:
    """What the constraints and the objective take from one run's row."""

    feasible: bool
    rise_s: float | None
    overshoot_pct: float
    violations: int
    stalls: int
    unreached: int
    failed: bool
    error: str | None = None


def _steps(row: Mapping[str, Any]) -> list[dict[str, Any]]:
    text = row.get("accepted_setpoint.steps", row.get("steps"))
    return json.loads(text) if isinstance(text, str) else []


def score_row(row: Mapping[str, Any], overshoot_max_pct: float) -> RunScore:
    """The constraints and the rise time of one run (see the module docstring)."""
    if row.get("status") != "ok":
        return RunScore(False, None, math.inf, 0, 0, 0, True, row.get("error"))
    violations = sum(int(row.get(f"violations.{c}.count") or 0) for c in CONSTRAINED)
    violations += sum(int(row.get(k) or 0) for k in GUARD_COUNTERS)
    stalls = int(row.get("stall_count") or 0)
    steps = _steps(row)
    rises = [s["rise_time_s"] for s in steps if s.get("rise_time_s") is not None]
    unreached = len(steps) - len(rises)
    overshoot = max((float(s.get("overshoot_pct") or 0.0) for s in steps), default=0.0)
    rise = float(np.mean(rises)) if rises else None
    feasible = violations == 0 and stalls == 0 and unreached == 0 and overshoot <= overshoot_max_pct
    return RunScore(feasible, rise, overshoot, violations, stalls, unreached, False)


@dataclass
class Evaluation:
    """A design over the presses (all of them, or up to the first infeasible chunk).

    Attributes
    ----------
    runs : int
        Runs evaluated.
    complete : bool
        All runs of the design were evaluated.
    scores : dict
        Task index -> :class:`RunScore`.
    """

    runs: int
    complete: bool
    scores: dict[int, RunScore]

    def _all(self) -> list[RunScore]:
        return list(self.scores.values())

    @property
    def feasible(self) -> bool:
        """Every run of the design evaluated and feasible."""
        return self.complete and all(s.feasible for s in self._all())

    def objective(self, kind: str) -> float:
        """Mean or worst rise time [s] over the runs evaluated (inf without one)."""
        rises = [s.rise_s for s in self._all() if s.rise_s is not None]
        if not rises:
            return math.inf
        return float(np.max(rises) if kind == "worst" else np.mean(rises))

    def constraints(self, overshoot_max_pct: float) -> list[float]:
        """Optuna's constraint values (feasible when all are <= 0)."""
        s = self._all()
        worst = max((x.overshoot_pct for x in s if not x.failed), default=0.0)
        return [
            float(sum(1 for x in s if x.violations)),
            float(sum(1 for x in s if x.stalls)),
            float(sum(x.unreached for x in s) + sum(1 for x in s if x.failed)),
            worst - overshoot_max_pct,
        ]

    def summary(self, kind: str) -> dict[str, Any]:
        """JSON-ready numbers of the evaluation (the rows of the before/after table)."""
        s = self._all()
        rises = [x.rise_s for x in s if x.rise_s is not None]
        overshoots = [x.overshoot_pct for x in s if not x.failed]
        errors = sorted({x.error for x in s if x.error})
        return {
            "runs": self.runs,
            "complete": self.complete,
            "feasible": self.feasible,
            "failed": sum(1 for x in s if x.failed),
            "violating_runs": sum(1 for x in s if x.violations),
            "stalled_runs": sum(1 for x in s if x.stalls),
            "unreached_steps": sum(x.unreached for x in s),
            "max_overshoot_pct": max(overshoots) if overshoots else None,
            "mean_rise_s": float(np.mean(rises)) if rises else None,
            "worst_rise_s": float(np.max(rises)) if rises else None,
            "objective_s": _finite(self.objective(kind)),
            "errors": errors[:5],
        }


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


RunTasks = Callable[[Sequence[RunTask]], list[dict[str, Any]]]


def evaluate_design(
    run: RunTasks,
    tasks: Sequence[RunTask],
    values: Mapping[str, Any],
    settings: TuneSettings,
    order: Sequence[int] | None = None,
    stop_early: bool = True,
) -> Evaluation:
    """Run a design over ``tasks`` (in ``order``, by chunks; see the module docstring)."""
    order = list(range(len(tasks))) if order is None else list(order)
    scores: dict[int, RunScore] = {}
    for start in range(0, len(order), settings.chunk):
        chunk = order[start : start + settings.chunk]
        batch = [
            dataclasses.replace(tasks[i], parameters={**tasks[i].parameters, **values})
            for i in chunk
        ]
        for i, row in zip(chunk, run(batch), strict=True):
            scores[i] = score_row(row, settings.overshoot_max_pct)
        if stop_early and not all(scores[i].feasible for i in chunk):
            return Evaluation(len(scores), len(scores) == len(order), scores)
    return Evaluation(len(scores), True, scores)


# -- the search ----------------------------------------------------------------------------------


@dataclass
class Trial:
    """One evaluated design."""

    number: int
    point: dict[str, float]
    values: dict[str, Any]
    evaluation: Evaluation | None
    error: str | None = None
    wall_s: float = 0.0

    @property
    def feasible(self) -> bool:
        """Valid and feasible over every press."""
        return self.evaluation is not None and self.evaluation.feasible


@dataclass
class TuneResult:
    """The outcome of :func:`tune`."""

    settings: TuneSettings
    tasks: int
    before: Evaluation
    before_values: dict[str, Any]
    trials: list[Trial] = field(default_factory=list)
    best: Trial | None = None
    after: Evaluation | None = None
    controller: ControllerParameters | None = None
    governor: GovernorParameters | None = None
    wall_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (``--json``)."""
        kind = self.settings.objective
        return {
            "objective": kind,
            "overshoot_max_pct": self.settings.overshoot_max_pct,
            "seed": self.settings.seed,
            "runs_per_design": self.tasks,
            "trials": len(self.trials),
            "feasible_trials": sum(1 for t in self.trials if t.feasible),
            "space": {d.key: d.describe() for d in self.settings.space},
            "before": {"values": self.before_values, **self.before.summary(kind)},
            "after": None
            if self.best is None or self.after is None
            else {
                "trial": self.best.number,
                "values": self.best.values,
                **self.after.summary(kind),
            },
            "history": [
                {
                    "trial": t.number,
                    "point": t.point,
                    "feasible": t.feasible,
                    "objective_s": None
                    if t.evaluation is None
                    else _finite(t.evaluation.objective(kind)),
                    "runs": 0 if t.evaluation is None else t.evaluation.runs,
                    "error": t.error,
                    "wall_s": t.wall_s,
                }
                for t in self.trials
            ],
            "wall_s": self.wall_s,
        }


Progress = Callable[[Trial, Trial | None, int], None]

#: ``Trial.number`` of the study's own design as the result (it met the constraints and no
#: trial was faster): the search never ends slower than the design it started from.
BEFORE = -1


def _suggest(trial: Any, d: Dimension) -> float:
    return float(trial.suggest_float(d.key, d.low, d.high, log=d.form == "log"))


def tune(
    spec: StudySpec,
    settings: TuneSettings,
    run: RunTasks,
    progress: Progress | None = None,
) -> TuneResult:
    """Search the design (see the module docstring); ``run`` computes rows of tasks.

    ``run`` is :meth:`hydro_press_control.study.engine.Evaluator.run` (or any function giving the
    same rows, e.g. :func:`hydro_press_control.study.run.run_batch` in this process).
    """
    import optuna

    started = time.perf_counter()
    tasks = evaluation_tasks(spec, settings)
    before = evaluate_design(run, tasks, {}, settings, stop_early=False)
    before_values = {
        key: getattr(spec.nominal_set(key.partition(".")[0]), key.partition(".")[2])
        for key in design_values({d.key: d.low for d in settings.searched}, settings, spec)
    }
    result = TuneResult(settings, len(tasks), before, before_values)
    failures = np.array(
        [0 if s.feasible else 1 for _, s in sorted(before.scores.items())], dtype=np.int64
    )

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(
        seed=settings.seed,
        n_startup_trials=min(10, max(1, settings.trials // 4)),
        multivariate=True,
    )
    study = optuna.create_study(direction="minimize", sampler=sampler)
    for point in seed_points(settings, spec)[: settings.trials]:
        study.enqueue_trial(point)
    big = 1e3  # objective of a design that cannot be built or reaches no step [s]
    for number in range(settings.trials):
        if number == 1 and result.trials[0].point == baseline_point(settings, spec):
            # the study's design went first: its faster or slower neighbours next
            factors = FASTER_FACTORS if result.trials[0].feasible else SLOWER_FACTORS
            for point in seed_points(settings, spec, factors):
                study.enqueue_trial(point)
        t0 = time.perf_counter()
        trial = study.ask()
        point = {d.key: _suggest(trial, d) for d in settings.searched}
        values = design_values(point, settings, spec)
        record = Trial(number, point, values, None)
        try:
            design_sets(spec, values)
        except ParameterError as err:
            record.error = str(err)
            for name in CONSTRAINT_NAMES:
                trial.set_constraint(name, 1.0)
            study.tell(trial, big)
        else:
            # the presses that failed most often first, then in task order (stable)
            order = [int(i) for i in np.argsort(-failures, kind="stable")]
            evaluation = evaluate_design(run, tasks, values, settings, order=order)
            record.evaluation = evaluation
            for i, s in evaluation.scores.items():
                failures[i] += 0 if s.feasible else 1
            limits = evaluation.constraints(settings.overshoot_max_pct)
            for name, value in zip(CONSTRAINT_NAMES, limits, strict=True):
                trial.set_constraint(name, float(value))
            objective = evaluation.objective(settings.objective)
            study.tell(trial, objective if math.isfinite(objective) else big)
        record.wall_s = time.perf_counter() - t0
        result.trials.append(record)
        feasible = [t for t in result.trials if t.feasible]
        best = (
            min(feasible, key=lambda t: (t.evaluation.objective(settings.objective), t.number))  # type: ignore[union-attr]
            if feasible
            else None
        )
        result.best = best
        if progress is not None:
            progress(record, best, settings.trials)
    if before.feasible and (
        result.best is None
        or before.objective(settings.objective)
        < result.best.evaluation.objective(  # type: ignore[union-attr]
            settings.objective
        )
    ):
        # the study's own design met the constraints and no trial was faster: keep it
        result.best = Trial(BEFORE, {}, dict(before_values), before)
    if result.best is not None:
        result.after = result.best.evaluation
        result.controller, result.governor = design_sets(spec, result.best.values)
    result.wall_s = time.perf_counter() - started
    return result


# -- output --------------------------------------------------------------------------------------


def parameter_file_text(result: TuneResult, spec: StudySpec) -> str:
    """The tuned design as a ROS parameters file (pressure_controller, reference_governor).

    The whole sets: the study's nominal model with the tuned values, and the governor mode of
    the study.  The header says what it was tuned for; it holds nothing that depends on how the
    search ran (workers, wall time), so the same search writes the same file.
    """
    if result.controller is None or result.governor is None or result.best is None:
        raise ValueError("no feasible design: nothing to write")
    assert result.after is not None
    s = result.settings
    after = result.after.summary(s.objective)
    presses = f"every corner of the box and {s.samples}" if s.corners else f"{s.samples}"
    governor = result.governor.replace(mode=spec.governors[0])
    lines = [
        "# Controller and governor tuned by hydro-press-tune for the uncertainty of "
        f"{spec.source}:",
        f"# {presses} presses drawn inside it, on the profiles "
        f"{', '.join(p.name for p in spec.profiles)} ({result.tasks} runs per design).",
        f"# Seed {s.seed}, {len(result.trials)} trials; "
        + (
            "the study's own design (no trial was faster)"
            if result.best.number == BEFORE
            else f"trial {result.best.number}"
        )
        + ": "
        f"{s.objective} rise time {after['objective_s']:.4f} s, max overshoot "
        f"{after['max_overshoot_pct']:.2f} % (bound {s.overshoot_max_pct:g} %), 0 violations, "
        "no stall.",
        "# Tuned: " + ", ".join(f"{k} = {_short(v)}" for k, v in result.best.values.items()),
        "# Use: hydro-press-sim --params FILE, or the nodes' --params-file FILE.",
    ]
    body = dump_parameter_file(
        {
            f"/**/{ControllerParameters.NODE_NAME}": result.controller.to_dict(),
            f"/**/{GovernorParameters.NODE_NAME}": governor.to_dict(),
        }
    )
    return "\n".join(_wrap_comment(line) for line in lines) + "\n" + body


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def _wrap_comment(line: str, width: int = 100) -> str:
    if len(line) <= width:
        return line
    words, out, current = line[2:].split(" "), [], "#"
    for w in words:
        if len(current) + 1 + len(w) > width:
            out.append(current)
            current = "#  "
        current += " " + w
    out.append(current)
    return "\n".join(out)


def print_progress(objective: str = "mean", stream: Any = sys.stderr) -> Progress:
    """A progress callback writing one line per trial (the ``objective`` rise time)."""

    def report(trial: Trial, best: Trial | None, total: int) -> None:
        if trial.evaluation is None:
            state = f"invalid ({trial.error})"
        else:
            e = trial.evaluation
            n = e.summary(objective)
            why = (
                f"max overshoot {n['max_overshoot_pct'] or 0.0:.1f} %, {n['violating_runs']} "
                f"violating, {n['stalled_runs']} stalled, {n['unreached_steps']} unreached, "
                f"{n['failed']} failed"
            )
            state = (
                f"feasible, {objective} rise {e.objective(objective):.4f} s"
                if e.feasible
                else f"infeasible after {e.runs} runs ({why})"
            )
        best_text = (
            "none feasible yet"
            if best is None or best.evaluation is None
            else f"best #{best.number} {best.evaluation.objective(objective):.4f} s"
        )
        print(
            f"trial {trial.number + 1}/{total}: {state}; {best_text} ({trial.wall_s:.1f} s)",
            file=stream,
            flush=True,
        )

    return report
