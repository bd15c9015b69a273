"""Deterministic draws: every run's parameters follow from (seed, sample, parameter) alone.

The runs of a study are numbered ``run = 0 .. total_runs - 1`` in the order governor, profile,
grid point, draw (the last fastest).  Within a (governor, profile) group, run ``sample`` is grid
point ``sample // samples`` with draw ``draw = sample % samples``.

Each random parameter of draw ``draw`` comes from its own generator,
``numpy.random.SeedSequence(seed, spawn_key=(draw, crc32(key)))`` (the child that
``SeedSequence(seed).spawn`` would make, one level deeper per parameter).  So:

* the result does not depend on how runs are spread over workers, nor on their order;
* every governor, profile and grid point sees the same presses for the same draw (paired
  comparisons);
* adding or removing a parameter in the study file leaves the draws of the others unchanged.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydro_press_control.study.spec import NOISE_SEED_KEY, StudySpec, Uncertain

#: Largest sensor-noise seed drawn (the range of ``press_plant.noise_seed``).
NOISE_SEED_MAX = 2**31 - 1


@dataclass(frozen=True)
class RunTask:
    """One run of a study.

    Attributes
    ----------
    run : int
        Index over the whole study.
    governor : str
        Governor mode.
    profile_index : int
        Index into ``StudySpec.profiles``.
    sample : int
        Index within the (governor, profile) group.
    grid_point : int
        Index of the grid point (``StudySpec.grid_point``).
    draw : int
        Index of the random draw (shared by every group and grid point).
    parameters : dict
        ``<section>.<parameter>`` -> value of every drawn parameter.
    """

    run: int
    governor: str
    profile_index: int
    sample: int
    grid_point: int
    draw: int
    parameters: dict[str, Any]


def generator(seed: int, draw: int, key: str) -> np.random.Generator:
    """The generator of parameter ``key`` in draw ``draw``."""
    return np.random.default_rng(
        np.random.SeedSequence(seed, spawn_key=(draw, zlib.crc32(key.encode())))
    )


def draw_value(u: Uncertain, seed: int, draw: int) -> float:
    """One random value of ``u`` (not a grid axis)."""
    rng = generator(seed, draw, u.key)
    if u.kind == "relative":
        (r,) = u.args
        return float(u.nominal * (1.0 + r * rng.uniform(-1.0, 1.0)))
    if u.kind == "uniform":
        return float(rng.uniform(u.args[0], u.args[1]))
    if u.kind == "normal":
        return float(u.args[0] + u.args[1] * rng.standard_normal())
    raise ValueError(f"{u.key}: {u.kind} is not a random distribution")


def draw_parameters(spec: StudySpec, sample: int) -> tuple[int, int, dict[str, Any]]:
    """Grid point, draw and parameters of sample ``sample`` of any group."""
    grid_point, draw = divmod(sample, spec.samples)
    point = spec.grid_point(grid_point)
    axes = {u.key: value for u, value in zip(spec.grid_axes, point, strict=True)}
    values: dict[str, Any] = {}
    for u in spec.uncertainty:
        values[u.key] = axes[u.key] if u.is_grid else draw_value(u, spec.seed, draw)
    if spec.noise_seeds:
        rng = generator(spec.seed, draw, NOISE_SEED_KEY)
        values[NOISE_SEED_KEY] = int(rng.integers(0, NOISE_SEED_MAX, endpoint=True))
    return grid_point, draw, values


def plan_runs(spec: StudySpec) -> list[RunTask]:
    """Every run of the study, in run order."""
    per_sample = [draw_parameters(spec, s) for s in range(spec.runs_per_group)]
    tasks = []
    run = 0
    for governor in spec.governors:
        for p in range(len(spec.profiles)):
            for s, (grid_point, draw, values) in enumerate(per_sample):
                tasks.append(RunTask(run, governor, p, s, grid_point, draw, dict(values)))
                run += 1
    return tasks
