"""The study file of ``hydro-press-study``: its shape, its validation, its parsed form.

A study file (YAML)::

    name: press_robustness          # optional: title of the report
    description: ...                # optional
    samples: 200                    # draws per (governor, profile) and grid point
    seed: 1
    profiles: [violent, mild]       # built-in names or profile files (relative to this file)
    governors: [smooth]             # modes of reference_governor
    params: my_press.yaml           # optional, as hydro-press-sim --params (relative to this file)
    noise_seeds: true               # optional: each sample draws press_plant.noise_seed
    corners: false                  # optional: run the corners of the box (see below)
    uncertainty:                    # <node section>.<parameter>: distribution
      press_plant.pump_flow_gain: {relative: 0.2}                # nominal x U[0.8, 1.2]
      press_plant.leakage_coefficient: {uniform: [0.0, 2.0e-11]}
      press_plant.dead_volume: {normal: [5.43e-3, 2.0e-4]}       # mean, standard deviation
      press_plant.valve_flow_gain: {values: [1.5e-4, 1.782e-4]}  # a grid axis

The distributions:

``relative: r``
    Uniform in ``nominal * [1 - r, 1 + r]``, ``0 < r < 1``; the nominal value is the one of
    ``params`` (or the package default).
``uniform: [low, high]``
    Uniform in ``[low, high]``.
``normal: [mean, std]``
    Normal; a draw outside the parameter's range makes that run a recorded failure.
``values: [v1, v2, ...]``
    A grid axis: every value is run.  Several axes form their Cartesian product, and each grid
    point gets ``samples`` draws of the random parameters (the same draws at every grid point,
    so that the grid compares like with like).

``corners: true`` turns every ``relative`` and ``uniform`` distribution into a grid axis of its
two ends (``nominal * (1 - r)``, ``nominal * (1 + r)``; ``low``, ``high``): the grid is then every
corner of the box (2^n points for n such parameters, times the ``values`` axes), and each corner
gets ``samples`` draws of the ``normal`` parameters (and of the noise seed).

A ``tune`` mapping is the search of ``hydro-press-tune`` (:mod:`hydro_press_control.study.tune`
validates it); ``hydro-press-study`` ignores it.

The size of a study (``samples`` x grid points x governors x profiles) is computed from the file
before anything is built, and a study of more than ``max_runs`` runs (default
:data:`DEFAULT_MAX_RUNS`; ``hydro-press-study --max-runs`` raises it), or one whose run plan and run
table would need more than half the memory available, is refused with the numbers.

Only ``press_plant.*`` draws change the true press; the controller and the governor keep their
nominal model (``pressure_controller.*`` and ``reference_governor.*`` draws are tuning sweeps).
Integer and string parameters take ``values`` only; ``reference_governor.mode`` is chosen with
``governors``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydro_press_control.parameters import (
    GOVERNOR_MODES,
    ControllerParameters,
    GovernorParameters,
    ParameterError,
    ParameterSet,
    PlantParameters,
    load_parameter_sets,
)
from hydro_press_control.profiles import ProfileError, SetpointProfile, load_profile
from hydro_press_control.ros_yaml import read_yaml

#: Node sections whose parameters a study may draw, and their parameter sets.
SECTIONS: dict[str, type[ParameterSet]] = {
    PlantParameters.NODE_NAME: PlantParameters,
    ControllerParameters.NODE_NAME: ControllerParameters,
    GovernorParameters.NODE_NAME: GovernorParameters,
}

#: The distributions of ``uncertainty`` (see the module docstring).
DISTRIBUTIONS = ("relative", "uniform", "normal", "values")

#: The grid axes' kinds: a ``values`` axis, and the two ends of a distribution with ``corners``.
GRID_KINDS = ("values", "corners")

#: The keys of a study file.
SPEC_KEYS = (
    "name",
    "description",
    "samples",
    "seed",
    "profiles",
    "governors",
    "params",
    "noise_seeds",
    "corners",
    "uncertainty",
    "tune",
)

#: Largest ``samples`` of a study file.
MAX_RUNS = 10_000_000

#: Most runs a study may have unless the caller raises the limit (``--max-runs``): about half a
#: day of runs on two cores, and a run table of a few hundred MB.
DEFAULT_MAX_RUNS = 100_000

#: Memory one run of a study takes at its peak [bytes]: its task in the run plan and its row of
#: the run table when the summary reads it as Python columns (measured with tracemalloc on
#: robustness_default.yaml: 0.5 kB per task, 2.8 kB per row of 63 columns), with room for the
#: summary's copies of the columns.
BYTES_PER_RUN = 8_000

NOISE_SEED_KEY = "press_plant.noise_seed"


class StudySpecError(ParameterError):
    """A study file is invalid; the message names the file and the key."""


@dataclass(frozen=True)
class Uncertain:
    """One drawn parameter.

    Attributes
    ----------
    key : str
        ``<node section>.<parameter>``, e.g. ``press_plant.pump_flow_gain``.
    kind : str
        One of :data:`DISTRIBUTIONS`, or ``corners`` (a ``relative`` or ``uniform`` distribution
        of a study with ``corners: true``: a grid axis of its two ends).
    args : tuple
        ``(r,)``, ``(low, high)``, ``(mean, std)`` or the grid values (``(low, high)`` for
        ``corners``).
    nominal : float or int or str or bool
        The value of ``params`` (or the package default).
    """

    key: str
    kind: str
    args: tuple[Any, ...]
    nominal: Any

    @property
    def section(self) -> str:
        """The node section (``press_plant``, ...)."""
        return self.key.split(".", 1)[0]

    @property
    def name(self) -> str:
        """The parameter name within its section."""
        return self.key.split(".", 1)[1]

    @property
    def is_grid(self) -> bool:
        """True for a grid axis (``values`` or ``corners``)."""
        return self.kind in GRID_KINDS

    def describe(self) -> str:
        """The distribution as written in a study file, e.g. ``relative 0.2``."""
        if self.kind == "relative":
            return f"nominal {self.nominal:.4g} x U[{1 - self.args[0]:g}, {1 + self.args[0]:g}]"
        if self.kind == "uniform":
            return f"U[{self.args[0]:.4g}, {self.args[1]:.4g}]"
        if self.kind == "normal":
            return f"N({self.args[0]:.4g}, {self.args[1]:.4g}^2)"
        if self.kind == "corners":
            return f"corners {self.args[0]:.4g}, {self.args[1]:.4g}"
        return "grid " + ", ".join(_short(v) for v in self.args)

    def as_corners(self) -> Uncertain:
        """A ``relative`` or ``uniform`` distribution as the grid axis of its two ends."""
        if self.kind == "relative":
            (r,) = self.args
            ends = (self.nominal * (1.0 - r), self.nominal * (1.0 + r))
        elif self.kind == "uniform":
            ends = (self.args[0], self.args[1])
        else:
            raise ValueError(f"{self.key}: a {self.kind} distribution has no corners")
        return Uncertain(self.key, "corners", (float(ends[0]), float(ends[1])), self.nominal)

    def bounds(self) -> tuple[float, float] | None:
        """The range of the values drawn: ends of a box or a grid; None for ``normal``."""
        if self.kind == "relative":
            (r,) = self.args
            return self.nominal * (1.0 - r), self.nominal * (1.0 + r)
        if self.kind in ("uniform", "corners"):
            return float(self.args[0]), float(self.args[1])
        if self.kind == "values" and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in self.args
        ):
            return float(min(self.args)), float(max(self.args))
        return None


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class StudySpec:
    """A validated study.

    Attributes
    ----------
    name, description : str
        Title and description of the report.
    samples : int
        Draws per (governor, profile) and grid point.
    seed : int
        Seed of every draw (see :mod:`hydro_press_control.study.sampling`).
    profiles : tuple of SetpointProfile
        The setpoint profiles, loaded.
    profile_sources : tuple of str
        How each profile was named: a built-in name, or the resolved path of its file.
    governors : tuple of str
        Governor modes.
    plant, controller, governor : ParameterSet
        The nominal parameter sets (package defaults overridden by ``params``).
    params_file : str or None
        The resolved path of ``params``.
    uncertainty : tuple of Uncertain
        The drawn parameters, in the file's order.
    noise_seeds : bool
        Whether each sample draws ``press_plant.noise_seed``.
    corners : bool
        Whether the ``relative`` and ``uniform`` distributions were turned into corners.
    source : str
        The file the spec came from (for messages).
    """

    samples: int
    seed: int
    profiles: tuple[SetpointProfile, ...]
    profile_sources: tuple[str, ...]
    governors: tuple[str, ...]
    plant: PlantParameters
    controller: ControllerParameters
    governor: GovernorParameters
    uncertainty: tuple[Uncertain, ...] = ()
    noise_seeds: bool = False
    corners: bool = False
    params_file: str | None = None
    name: str = "study"
    description: str = ""
    source: str = "<spec>"
    raw: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def grid_axes(self) -> tuple[Uncertain, ...]:
        """The ``values`` axes."""
        return tuple(u for u in self.uncertainty if u.is_grid)

    @property
    def random(self) -> tuple[Uncertain, ...]:
        """The randomly drawn parameters."""
        return tuple(u for u in self.uncertainty if not u.is_grid)

    @property
    def grid_points(self) -> list[tuple[Any, ...]]:
        """The grid's points (one empty point without axes), first axis slowest."""
        return list(itertools.product(*(u.args for u in self.grid_axes)))

    @property
    def grid_size(self) -> int:
        """The number of grid points, computed without building them."""
        return math.prod(len(u.args) for u in self.grid_axes)

    def grid_point(self, index: int) -> tuple[Any, ...]:
        """Grid point ``index`` (as ``grid_points[index]``, without building the others)."""
        if not 0 <= index < self.grid_size:
            raise IndexError(f"grid point {index} of {self.grid_size}")
        values = []
        for u in reversed(self.grid_axes):  # the last axis fastest
            index, i = divmod(index, len(u.args))
            values.append(u.args[i])
        return tuple(reversed(values))

    @property
    def runs_per_group(self) -> int:
        """Runs per (governor, profile): ``samples`` times the number of grid points."""
        return self.samples * self.grid_size

    @property
    def total_runs(self) -> int:
        """Runs of the whole study."""
        return self.runs_per_group * len(self.governors) * len(self.profiles)

    @property
    def parameter_keys(self) -> tuple[str, ...]:
        """The keys of the drawn parameters, the noise seed last (when drawn)."""
        keys = tuple(u.key for u in self.uncertainty)
        return (*keys, NOISE_SEED_KEY) if self.noise_seeds else keys

    def nominal_set(self, section: str) -> ParameterSet:
        """The nominal parameter set of a node section."""
        return {
            PlantParameters.NODE_NAME: self.plant,
            ControllerParameters.NODE_NAME: self.controller,
            GovernorParameters.NODE_NAME: self.governor,
        }[section]

    def fingerprint(self) -> str:
        """A hash of everything that decides the runs (for ``--resume``)."""
        payload = {
            "samples": self.samples,
            "seed": self.seed,
            "governors": self.governors,
            "profiles": [p.to_dict() for p in self.profiles],
            "plant": self.plant.to_dict(),
            "controller": self.controller.to_dict(),
            "governor": self.governor.to_dict(),
            "noise_seeds": self.noise_seeds,
            "corners": self.corners,
            "uncertainty": [[u.key, u.kind, list(u.args)] for u in self.uncertainty],
        }
        text = json.dumps(payload, sort_keys=True, default=repr)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# -- validation --------------------------------------------------------------------------------


def _fail(where: str, message: str) -> StudySpecError:
    return StudySpecError(f"{where}: {message}")


def _number(value: Any, where: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _fail(where, f"{key} = {value!r} must be a finite number")
    return float(value)


def _integer(value: Any, where: str, key: str, minimum: int, maximum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(where, f"{key} = {value!r} must be an integer")
    if not minimum <= value <= maximum:
        raise _fail(where, f"{key} = {value!r} is out of range [{minimum}, {maximum}]")
    return value


def _str_list(value: Any, where: str, key: str) -> list[str]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise _fail(where, f"{key} must be a non-empty list of names")
    if len(set(value)) != len(value):
        raise _fail(where, f"{key} names an entry twice: {value}")
    return value


def _resolve(path: str, base: Path) -> Path:
    p = Path(os.path.expanduser(path))
    return p if p.is_absolute() else base / p


def load_profiles(
    names: list[str], where: str, base: Path
) -> tuple[tuple[SetpointProfile, ...], tuple[str, ...]]:
    """The profiles ``names`` (built-in names, or files relative to ``base``) and their sources.

    Raises
    ------
    StudySpecError
        Naming ``where`` and the profile that cannot be loaded, or two of one name.
    """
    profiles, sources = [], []
    for i, name in enumerate(names):
        looks_like_file = name.endswith((".yaml", ".yml")) or "/" in name
        source = str(_resolve(name, base)) if looks_like_file else name
        try:
            profiles.append(load_profile(source))
        except ProfileError as err:
            raise _fail(where, f"profiles[{i}] = {name!r}: {err}") from err
        sources.append(source)
    seen: dict[str, str] = {}
    for profile, name in zip(profiles, names, strict=True):
        if profile.name in seen:
            raise _fail(
                where,
                f"profiles: {seen[profile.name]!r} and {name!r} are both named "
                f"{profile.name!r}; rename one (its 'name' key)",
            )
        seen[profile.name] = name
    return tuple(profiles), tuple(sources)


def _parse_distribution(
    key: str, value: Any, nominal: Any, spec_kind: type, where: str, check: Any
) -> Uncertain:
    label = f"uncertainty.{key}"
    if not isinstance(value, Mapping) or len(value) != 1:
        raise _fail(
            where,
            f"{label} must be one of {{relative: r}}, {{uniform: [low, high]}}, "
            "{normal: [mean, std]}, {values: [...]}",
        )
    ((kind, args),) = value.items()
    if kind not in DISTRIBUTIONS:
        raise _fail(
            where, f"{label}: unknown distribution {kind!r} (use {', '.join(DISTRIBUTIONS)})"
        )
    dist = f"{label}.{kind}"

    def checked(v: Any, what: str) -> Any:
        try:
            return check(v)
        except ParameterError as err:
            raise _fail(where, f"{dist}: {what} {err}") from err

    if kind == "values":
        if not isinstance(args, list) or not args:
            raise _fail(where, f"{dist} must be a non-empty list")
        values = tuple(checked(v, f"values[{i}]:") for i, v in enumerate(args))
        if len(set(values)) != len(values):
            raise _fail(where, f"{dist} lists a value twice")
        return Uncertain(key, kind, values, nominal)
    if spec_kind is not float:
        what = {int: "an integer", str: "a string", bool: "a boolean"}.get(spec_kind, "a")
        raise _fail(where, f"{label}: {key} is {what} parameter; give a grid {{values: [...]}}")
    if kind == "relative":
        r = _number(args, where, dist)
        if not 0.0 < r < 1.0:
            raise _fail(where, f"{dist} = {r!r} must lie in (0, 1) (a fraction of the nominal)")
        checked(nominal * (1.0 - r), f"nominal x (1 - {r:g}):")
        checked(nominal * (1.0 + r), f"nominal x (1 + {r:g}):")
        return Uncertain(key, kind, (r,), nominal)
    if not isinstance(args, list) or len(args) != 2:
        pair = "[low, high]" if kind == "uniform" else "[mean, std]"
        raise _fail(where, f"{dist} must be a list {pair}")
    a, b = (_number(v, where, f"{dist}[{i}]") for i, v in enumerate(args))
    if kind == "uniform":
        if not a < b:
            raise _fail(where, f"{dist} = [{a:g}, {b:g}]: low must be below high")
        checked(a, "low:")
        checked(b, "high:")
    else:
        if not b > 0.0:
            raise _fail(where, f"{dist}: std = {b:g} must be positive")
        checked(a, "mean:")
    return Uncertain(key, kind, (a, b), nominal)


def _uncertainties(
    raw_unc: Mapping[Any, Any],
    nominal_sets: Mapping[str, ParameterSet],
    noise_seeds: bool,
    where: str,
) -> list[Uncertain]:
    """The ``uncertainty`` mapping's distributions, each checked against its parameter."""
    uncertainty = []
    for key, value in raw_unc.items():
        key = str(key)
        section, dot, name = key.partition(".")
        if not dot or section not in SECTIONS:
            raise _fail(
                where,
                f"uncertainty.{key}: the key must be <node section>.<parameter> "
                f"with a section of {', '.join(SECTIONS)}",
            )
        specs = SECTIONS[section].specs()
        if name not in specs:
            raise _fail(
                where,
                f"uncertainty.{key}: {section} has no parameter {name!r} "
                f"(known: {', '.join(specs)})",
            )
        if key == f"{GovernorParameters.NODE_NAME}.mode":
            raise _fail(where, f"uncertainty.{key}: choose governor modes with 'governors'")
        if key == NOISE_SEED_KEY and noise_seeds:
            raise _fail(where, f"uncertainty.{key}: noise_seeds: true draws it already")
        spec = specs[name]
        uncertainty.append(
            _parse_distribution(
                key,
                value,
                getattr(nominal_sets[section], name),
                spec.kind,
                where,
                lambda v, spec=spec, section=section: spec.check(v, section),
            )
        )
    return uncertainty


def _parameter_sets(
    params: Any, where: str, base: Path
) -> tuple[str | None, tuple[PlantParameters, ControllerParameters, GovernorParameters]]:
    """The ``params`` file (resolved, or None) and the parameter sets it gives."""
    if params is None:
        return None, load_parameter_sets(None)
    if not isinstance(params, str):
        raise _fail(where, f"params = {params!r} must be a file name")
    params_file = str(_resolve(params, base))
    try:
        return params_file, load_parameter_sets(params_file)
    except ParameterError as err:
        raise _fail(where, f"params: {err}") from err


def parse_spec(
    data: Any,
    base_dir: str | os.PathLike[str] = ".",
    source: str = "<spec>",
    *,
    max_runs: int = DEFAULT_MAX_RUNS,
) -> StudySpec:
    """Validate a study's YAML content and load its profiles and parameter files.

    Parameters
    ----------
    data : Any
        The parsed YAML.
    base_dir : path
        Directory that relative ``profiles`` and ``params`` paths are relative to.
    source : str
        Name of the file, for messages.
    max_runs : int
        Most runs the study may have (see :func:`check_size`).

    Raises
    ------
    StudySpecError
        Naming the file and the key that is wrong, or the study's size and the limit it
        exceeds.
    """
    where = source
    base = Path(base_dir)
    if not isinstance(data, Mapping):
        raise _fail(
            where,
            "a study file is a mapping with samples, seed, profiles, governors and uncertainty",
        )
    unknown = sorted(set(map(str, data)) - set(SPEC_KEYS))
    if unknown:
        raise _fail(where, f"unknown key(s) {', '.join(unknown)} (known: {', '.join(SPEC_KEYS)})")
    for key in ("samples", "seed", "profiles", "governors"):
        if key not in data:
            raise _fail(where, f"missing key '{key}'")
    samples = _integer(data["samples"], where, "samples", 1, MAX_RUNS)
    seed = _integer(data["seed"], where, "seed", 0, 2**63 - 1)
    governors = _str_list(data["governors"], where, "governors")
    bad = [g for g in governors if g not in GOVERNOR_MODES]
    if bad:
        raise _fail(
            where, f"governors: unknown mode(s) {', '.join(bad)} (use {', '.join(GOVERNOR_MODES)})"
        )
    profiles, sources = load_profiles(_str_list(data["profiles"], where, "profiles"), where, base)
    params_file, (plant, controller, governor) = _parameter_sets(data.get("params"), where, base)
    nominal_sets: dict[str, ParameterSet] = {
        PlantParameters.NODE_NAME: plant,
        ControllerParameters.NODE_NAME: controller,
        GovernorParameters.NODE_NAME: governor,
    }
    noise_seeds = data.get("noise_seeds", False)
    if not isinstance(noise_seeds, bool):
        raise _fail(where, f"noise_seeds = {noise_seeds!r} must be true or false")
    corners = data.get("corners", False)
    if not isinstance(corners, bool):
        raise _fail(where, f"corners = {corners!r} must be true or false")
    raw_unc = data.get("uncertainty") or {}
    if not isinstance(raw_unc, Mapping):
        raise _fail(
            where, "uncertainty must be a mapping '<node section>.<parameter>: distribution'"
        )
    uncertainty = _uncertainties(raw_unc, nominal_sets, noise_seeds, where)
    if corners:
        uncertainty = [
            u.as_corners() if u.kind in ("relative", "uniform") else u for u in uncertainty
        ]
    result = StudySpec(
        samples=samples,
        seed=seed,
        profiles=profiles,
        profile_sources=sources,
        governors=tuple(governors),
        plant=plant,
        controller=controller,
        governor=governor,
        uncertainty=tuple(uncertainty),
        noise_seeds=noise_seeds,
        corners=corners,
        params_file=params_file,
        name=str(data.get("name", Path(source).stem)),
        description=str(data.get("description", "")),
        source=source,
        raw=dict(data),
    )
    check_size(result, max_runs)
    return result


def size_text(spec: StudySpec) -> str:
    """``samples x grid points x governors x profiles = runs``, with the grid's axes."""
    axes = spec.grid_axes
    grid = f"{spec.grid_size}"
    if len(axes) > 1:
        grid += " (" + " x ".join(str(len(u.args)) for u in axes) + ")"
    return (
        f"{spec.samples} samples x {grid} grid points x {len(spec.governors)} governor(s) x "
        f"{len(spec.profiles)} profile(s) = {spec.total_runs:,} runs"
    )


def check_size(
    spec: StudySpec, max_runs: int = DEFAULT_MAX_RUNS, available: int | None = None
) -> None:
    """Refuse a study too large to run, from its size alone (nothing of it is built).

    Parameters
    ----------
    spec : StudySpec
        The study.
    max_runs : int
        Most runs allowed (``--max-runs``).
    available : int, optional
        Memory available [bytes]; default: what the system reports now
        (:func:`hydro_press_control.simulation.available_memory`).

    Raises
    ------
    StudySpecError
        With the study's size and the limit: more than ``max_runs`` runs, or a run plan and run
        table (:data:`BYTES_PER_RUN` per run) larger than half the memory available.
    """
    from hydro_press_control.simulation import available_memory

    runs = spec.total_runs
    if runs > max_runs:
        raise _fail(
            spec.source,
            f"{size_text(spec)}, more than the limit of {max_runs:,}: reduce samples, grid "
            "values or corners, or raise the limit on purpose (--max-runs)",
        )
    memory = available if available is not None else available_memory()
    needed = runs * BYTES_PER_RUN
    if memory is not None and needed > memory // 2:
        raise _fail(
            spec.source,
            f"{size_text(spec)}, whose run plan and run table need about "
            f"{needed / 1e9:.3g} GB; {memory / 1e9:.3g} GB of memory is available: run it in "
            "parts (fewer samples or grid values per file)",
        )


def load_spec(path: str | os.PathLike[str], *, max_runs: int = DEFAULT_MAX_RUNS) -> StudySpec:
    """Read and validate a study file (relative paths in it are relative to the file)."""
    path = Path(path)
    try:
        data = read_yaml(path)
    except ParameterError as err:
        raise StudySpecError(str(err)) from err
    return parse_spec(data, base_dir=path.parent, source=str(path), max_runs=max_runs)
