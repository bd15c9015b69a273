"""One sample of a study: the offline closed loop of ``hydro-press-sim`` on a drawn press.

:func:`run_task` builds the true press (and any drawn controller or governor values) from the
nominal sets and the sample's draws, runs :func:`~hydro_press_control.simulation.simulate` with
the sample's governor mode and profile, and computes the metrics exactly as
``hydro-press-sim --json`` does.  A draw the parameter checks reject, a run that raises, or a run
whose pressure or commands are not finite is a *failed* row (``status = "failed"`` and the
``error``), never an exception out of the study.

A row holds: ``run``, ``governor``, ``profile``, ``sample``, ``grid_point``, ``draw``,
``status``, ``error``, one column per drawn parameter (``press_plant.pump_flow_gain``, ...) and
one column per metric of ``hydro-press-sim --json``, nested keys joined with dots
(``violations.u_alpha.count``, ``governor_step_ms.p99``); the list ``steps`` is stored as JSON
text in ``steps``.  :data:`TIMING_COLUMNS` vary between runs of the same sample (wall clock); every
other column is a function of the study file alone.
"""

from __future__ import annotations

import json
import math
import traceback
from collections.abc import Iterable
from typing import Any

import numpy as np

from hydro_press_control.metrics import compute_metrics
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    ParameterError,
    PlantParameters,
)
from hydro_press_control.records import CONSTRAINED
from hydro_press_control.series import RunSeries
from hydro_press_control.simulation import simulate
from hydro_press_control.study.sampling import RunTask
from hydro_press_control.study.spec import StudySpec

#: Columns that describe a run rather than measure it.
ID_COLUMNS = ("run", "governor", "profile", "sample", "grid_point", "draw", "status", "error")

#: Columns measured by the wall clock: they differ between two runs of the same sample.
TIMING_COLUMNS = (
    "wall_s",
    "governor_step_ms.median",
    "governor_step_ms.p99",
    "governor_step_ms.max",
)

#: The constraints of (24), as named in the metrics' ``violations``.
CONSTRAINTS = CONSTRAINED

#: The metric of the stall flag; runs without it (a simulator that does not report stalls) have
#: no ``stall_count`` column, and the summary reports the stall probability as unknown.
STALL_KEY = "stall_count"

#: Length of the error text kept per failed run.
MAX_ERROR_CHARS = 2000


def parameter_sets(
    spec: StudySpec, values: dict[str, Any]
) -> tuple[PlantParameters, ControllerParameters, GovernorParameters]:
    """The nominal sets with the drawn ``values`` applied (validated: may raise ParameterError)."""
    changes: dict[str, dict[str, Any]] = {}
    for key, value in values.items():
        section, _, name = key.partition(".")
        changes.setdefault(section, {})[name] = value
    plant = spec.plant.replace(**changes.get(PlantParameters.NODE_NAME, {}))
    controller = spec.controller.replace(**changes.get(ControllerParameters.NODE_NAME, {}))
    governor = spec.governor.replace(**changes.get(GovernorParameters.NODE_NAME, {}))
    return plant, controller, governor


def flatten_metrics(metrics: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested metric dicts joined with dots; lists as JSON text."""
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten_metrics(value, f"{name}."))
        elif isinstance(value, (list, tuple)):
            out[name] = json.dumps(value)
        else:
            out[name] = value
    return out


def _check_finite(series: RunSeries) -> None:
    for name in ("pressure", "u_alpha", "u_v"):
        values = np.asarray(getattr(series, name), dtype=np.float64)
        bad = np.flatnonzero(~np.isfinite(values))
        if len(bad):
            k = int(bad[0])
            raise FloatingPointError(
                f"non-finite {name} = {float(values[k])!r} at step {k} (t = {series.t[k]:.4f} s)"
            )


#: Counters of the simulator's run metadata kept as columns (when the simulator reports them):
#: ``commands_guarded.<reason>`` counts the demands the controller's command guard had to cut
#: (non_finite, magnitude, rate), i.e. the violations the governor asked for that the guard kept
#: from the plant.
METADATA_COUNTERS = ("commands_guarded", "setpoints_clamped", "setpoints_rejected")


def simulate_task(spec: StudySpec, task: RunTask) -> tuple[RunSeries, dict[str, Any]]:
    """Run one sample and return its series and metrics (exceptions propagate).

    The metrics are those of ``hydro-press-sim --json`` plus the counters of
    :data:`METADATA_COUNTERS` found in the run's metadata.
    """
    plant, controller, governor = parameter_sets(spec, task.parameters)
    series = simulate(
        spec.profiles[task.profile_index], plant, controller, governor, mode=task.governor
    )
    _check_finite(series)
    metrics = compute_metrics(series, wall_s=series.metadata["wall_s"])
    for key in METADATA_COUNTERS:
        if key in series.metadata and key not in metrics:
            metrics[key] = series.metadata[key]
    return series, metrics


def _error_text(err: BaseException) -> str:
    kind = type(err).__name__
    text = f"{kind}: {err}"
    if not isinstance(err, (ParameterError, FloatingPointError)):
        frames = traceback.extract_tb(err.__traceback__)
        if frames:
            last = frames[-1]
            text += f" (at {last.filename.rsplit('/', 1)[-1]}:{last.lineno})"
    return text[:MAX_ERROR_CHARS]


def task_row(
    spec: StudySpec, task: RunTask, status: str = "ok", error: str | None = None
) -> dict[str, Any]:
    """The :data:`ID_COLUMNS` of ``task``'s row and its drawn parameters (no metrics yet)."""
    row: dict[str, Any] = {
        "run": task.run,
        "governor": task.governor,
        "profile": spec.profiles[task.profile_index].name,
        "sample": task.sample,
        "grid_point": task.grid_point,
        "draw": task.draw,
        "status": status,
        "error": None if error is None else error[:MAX_ERROR_CHARS],
    }
    row.update(task.parameters)
    return row


def run_task(spec: StudySpec, task: RunTask) -> dict[str, Any]:
    """The table row of one sample; never raises for a failing run (see the module docstring)."""
    row = task_row(spec, task)
    try:
        _, metrics = simulate_task(spec, task)
        flat = flatten_metrics(metrics)
        bad = [k for k, v in flat.items() if isinstance(v, float) and not math.isfinite(v)]
        if bad:
            raise FloatingPointError(f"non-finite metric(s) {', '.join(bad)}")
    except Exception as err:
        row["status"] = "failed"
        row["error"] = _error_text(err)
        return row
    row.update(flat)
    return row


def run_batch(spec: StudySpec, tasks: Iterable[RunTask]) -> list[dict[str, Any]]:
    """Rows of several samples, in the given order (one Dask task runs one batch)."""
    return [run_task(spec, task) for task in tasks]


def warm_up() -> None:
    """Compile (or load from numba's on-disk cache) every kernel a run uses, once per process."""
    from hydro_press_control.governor import warm_up as governor_warm_up
    from hydro_press_control.plant import PressPlant

    governor_warm_up()
    PressPlant(PlantParameters.default()).step(0.0, 0.0)
