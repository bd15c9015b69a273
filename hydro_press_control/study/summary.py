"""The numbers of a study: probabilities with intervals, quantiles, rankings of the parameters.

Everything here works on the run table as plain columns (``dict`` of name -> list), so it needs
neither Dask nor pyarrow.

Definitions (docs/robustness_study.md):

* A run *violates* constraint ``c`` when ``violations.<c>.count > 0``; ``any`` when it violates
  at least one of ``u_alpha``, ``du_alpha``, ``u_v``, ``du_v``.  A run *stalls* when
  ``stall_count > 0``.  Probabilities are over the group's completed runs (failed runs are
  counted apart, in ``failed``), with the Wilson score interval at 95 %.
* ``p_guarded`` (per reason ``non_finite``, ``magnitude``, ``rate``): the fraction of runs in
  which the controller's command guard cut at least one demand (``commands_guarded.<reason> >
  0``).  With the guard on (the default) the sent commands never violate (24)-(25), so this is
  where a governor's violations show; empty when the simulator reports no guard counts.
* Without a ``stall_count`` column (a simulator that does not report stalls) ``p_stall`` is
  ``{"estimate": null, "ci95": null, "available": false}``.
* Quantiles are numpy's linear-interpolation percentiles over the completed runs' non-null values
  of each numeric metric (``null`` when a metric has no value in the group).
* The *severity* of a run is its worst ``violations.<c>.max_ratio`` over the four constraints
  (above 1: a violation).  The ranking orders the drawn parameters by ``|rho|``, Spearman's rank
  correlation (scipy.stats) between the parameter and the severity, and between the parameter and
  ``iae_bar_s`` (tracking); the sensor-noise seed is left out (a seed has no order).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from hydro_press_control.study.run import CONSTRAINTS, ID_COLUMNS, STALL_KEY, TIMING_COLUMNS
from hydro_press_control.study.spec import NOISE_SEED_KEY

Columns = Mapping[str, Sequence[Any]]

#: z of the two-sided 95 % interval.
Z95 = 1.959963984540054

#: The quantiles of ``summary.json``.
QUANTILES = {"p5": 5.0, "p50": 50.0, "p95": 95.0, "p99": 99.0}

#: Reasons of the controller's command guard (``commands_guarded.<reason>`` columns).
GUARD_REASONS = ("non_finite", "magnitude", "rate")

#: The tracking metric of the ranking.
TRACKING_KEY = "iae_bar_s"


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    r"""Wilson score interval of a binomial proportion.

    .. math::

        \frac{\hat p + z^2/2n \pm z \sqrt{\hat p (1 - \hat p)/n + z^2/4n^2}}{1 + z^2/n}

    Parameters
    ----------
    successes, n : int
        Count and number of trials, ``0 <= successes <= n``, ``n > 0``.
    z : float
        Standard normal quantile (1.96 for 95 %).
    """
    if n <= 0 or not 0 <= successes <= n:
        raise ValueError(f"wilson_interval: need 0 <= successes <= n, n > 0 ({successes}, {n})")
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denom
    low, high = max(0.0, centre - half), min(1.0, centre + half)
    if successes == 0:
        low = 0.0
    if successes == n:
        high = 1.0
    return low, high


def proportion(successes: int, n: int) -> dict[str, Any]:
    """``{estimate, ci95: [low, high]}``; nulls when ``n == 0``."""
    if n == 0:
        return {"estimate": None, "ci95": None}
    low, high = wilson_interval(successes, n)
    return {"estimate": successes / n, "ci95": [low, high]}


def _float_array(values: Sequence[Any]) -> np.ndarray:
    return np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)


def _is_numeric(values: Sequence[Any]) -> bool:
    present = [v for v in values if v is not None]
    return bool(present) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in present
    )


def metric_columns(columns: Columns, parameter_keys: Sequence[str]) -> list[str]:
    """The numeric metric columns (not ids, parameters, nor the JSON text of ``steps``)."""
    skip = set(ID_COLUMNS) | set(parameter_keys) | {"steps"}
    return [name for name, values in columns.items() if name not in skip and _is_numeric(values)]


def severity(columns: Columns, rows: np.ndarray) -> np.ndarray:
    """Worst ``max_ratio`` over the four constraints of the selected rows (NaN if unknown)."""
    stacked = np.full((len(CONSTRAINTS), len(rows)), np.nan)
    for j, c in enumerate(CONSTRAINTS):
        key = f"violations.{c}.max_ratio"
        if key in columns:
            stacked[j] = _float_array(columns[key])[rows]
    return np.fmax.reduce(stacked, axis=0) if len(rows) else np.zeros(0)


def violated(columns: Columns, constraint: str, rows: np.ndarray) -> np.ndarray:
    """Whether each selected run violates ``constraint`` (``count > 0``)."""
    counts = _float_array(columns[f"violations.{constraint}.count"])[rows]
    return np.nan_to_num(counts, nan=0.0) > 0


def spearman(x: np.ndarray, y: np.ndarray) -> float | None:
    """Spearman's rho over the pairs where both are finite; None if undefined (constant)."""
    from scipy.stats import spearmanr

    keep = np.isfinite(x) & np.isfinite(y)
    if np.count_nonzero(keep) < 3:
        return None
    xs, ys = x[keep], y[keep]
    if np.ptp(xs) == 0 or np.ptp(ys) == 0:
        return None
    rho = float(spearmanr(xs, ys).statistic)
    return rho if math.isfinite(rho) else None


def ranking(
    columns: Columns, rows: np.ndarray, parameter_keys: Sequence[str]
) -> list[dict[str, Any]]:
    """Drawn parameters by their rank correlation with violation severity and with IAE."""
    sev = severity(columns, rows)
    iae = (
        _float_array(columns[TRACKING_KEY])[rows]
        if TRACKING_KEY in columns
        else np.full(len(rows), np.nan)
    )
    out: list[dict[str, Any]] = []
    for key in parameter_keys:
        if key == NOISE_SEED_KEY:  # a seed has no order: its rank correlation means nothing
            continue
        values = columns.get(key)
        if values is None or not _is_numeric(values):
            continue
        x = _float_array(values)[rows]
        out.append(
            {"parameter": key, "rho_violation": spearman(x, sev), "rho_iae": spearman(x, iae)}
        )
    out.sort(
        key=lambda r: (-abs(r["rho_violation"] or 0.0), -abs(r["rho_iae"] or 0.0), r["parameter"])
    )
    return out


def grid_effects(
    columns: Columns, rows: np.ndarray, grid_keys: Sequence[str]
) -> dict[str, list[dict[str, Any]]]:
    """For each grid axis: per value, the violation probability (any) over the group's runs."""
    out: dict[str, list[dict[str, Any]]] = {}
    if not grid_keys or not len(rows):
        return out
    any_violation = np.zeros(len(rows), dtype=bool)
    for c in CONSTRAINTS:
        any_violation |= violated(columns, c, rows)
    for key in grid_keys:
        values = [columns[key][i] for i in rows]
        entries = []
        for value in dict.fromkeys(values):
            mask = np.array([v == value for v in values])
            entries.append(
                {
                    "value": value,
                    "runs": int(mask.sum()),
                    "p_violation_any": proportion(int(any_violation[mask].sum()), int(mask.sum())),
                }
            )
        out[key] = entries
    return out


def quantiles(values: np.ndarray) -> dict[str, float | None]:
    """``{p5, p50, p95, p99}`` of the finite values (nulls if none)."""
    finite = values[np.isfinite(values)]
    if not len(finite):
        return dict.fromkeys(QUANTILES)
    return {name: float(np.percentile(finite, q)) for name, q in QUANTILES.items()}


def group_summary(
    columns: Columns, rows: np.ndarray, parameter_keys: Sequence[str], grid_keys: Sequence[str] = ()
) -> dict[str, Any]:
    """The summary of one (governor, profile) group; ``rows`` index every run of the group."""
    status = [columns["status"][i] for i in rows]
    ok = rows[np.array([s == "ok" for s in status], dtype=bool)] if len(rows) else rows
    n_ok = len(ok)
    p_violation: dict[str, Any] = {}
    any_violation = np.zeros(n_ok, dtype=bool)
    for c in CONSTRAINTS:
        v = violated(columns, c, ok) if n_ok else np.zeros(0, dtype=bool)
        any_violation |= v
        p_violation[c] = proportion(int(v.sum()), n_ok)
    p_violation["any"] = proportion(int(any_violation.sum()), n_ok)
    if STALL_KEY in columns and _is_numeric(columns[STALL_KEY]):
        stalls = np.nan_to_num(_float_array(columns[STALL_KEY])[ok], nan=0.0) > 0
        p_stall: dict[str, Any] = {**proportion(int(stalls.sum()), n_ok), "available": True}
    else:
        p_stall = {"estimate": None, "ci95": None, "available": False}
    p_guarded: dict[str, Any] = {}
    for reason in GUARD_REASONS:
        key = f"commands_guarded.{reason}"
        if key in columns and _is_numeric(columns[key]):
            hit = np.nan_to_num(_float_array(columns[key])[ok], nan=0.0) > 0
            p_guarded[reason] = proportion(int(hit.sum()), n_ok)
    names = metric_columns(columns, parameter_keys)
    q = {name: quantiles(_float_array(columns[name])[ok]) for name in names if name not in ("run",)}
    return {
        "runs": len(rows),
        "completed": n_ok,
        "failed": len(rows) - n_ok,
        "p_violation": p_violation,
        "p_stall": p_stall,
        "p_guarded": p_guarded,
        "quantiles": q,
        "ranking": ranking(columns, ok, parameter_keys) if n_ok else [],
        "grid": grid_effects(columns, ok, grid_keys),
    }


def summarize(
    columns: Columns,
    governors: Sequence[str],
    profiles: Sequence[str],
    parameter_keys: Sequence[str],
    grid_keys: Sequence[str] = (),
    max_failures_listed: int = 50,
) -> dict[str, Any]:
    """The content of ``summary.json`` (see the module docstring and docs/robustness_study.md)."""
    n = len(columns["run"])
    gov = list(columns["governor"])
    prof = list(columns["profile"])
    groups = []
    for g in governors:
        for p in profiles:
            rows = np.array([i for i in range(n) if gov[i] == g and prof[i] == p], dtype=np.int64)
            groups.append(
                {
                    "governor": g,
                    "profile": p,
                    **group_summary(columns, rows, parameter_keys, grid_keys),
                }
            )
    failed_rows = [i for i in range(n) if columns["status"][i] != "ok"]
    failures = [
        {
            "run": columns["run"][i],
            "governor": gov[i],
            "profile": prof[i],
            "error": columns["error"][i],
            "parameters": {k: columns[k][i] for k in parameter_keys if k in columns},
        }
        for i in failed_rows[:max_failures_listed]
    ]
    return {
        "runs": n,
        "failed": len(failed_rows),
        "groups": groups,
        "failures": failures,
        "timing_columns": list(TIMING_COLUMNS),
    }
