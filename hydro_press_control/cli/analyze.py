"""``hydro-press-analyze``: metrics, figures and CSV of rosbag2 recordings of the press.

Usage::

    hydro-press-analyze BAG [BAG ...] [--json] [--params FILE] [--plot DIR] [--csv DIR]
                        [--namespace NS]

Each BAG is a bag directory (MCAP or sqlite3; ours, the offline simulator's or
``ros2 bag record``'s) or a bare ``.mcap``/``.db3`` file.  Without ``--json`` a metrics table is
printed per bag.  With ``--json`` the output is, for one bag, one JSON object with the keys of
:func:`hydro_press_control.metrics.compute_metrics` (those of ``hydro-press-sim --json``) plus
``bag``, ``label``, ``governor_mode``, ``limits_source``, ``storage``, ``ts_s`` (control
period), ``non_finite_samples`` (``{"<topic>/<signal>": count}`` of NaN/inf samples in the bag),
``missing_samples`` (``{"<topic>": steps without a message}`` of the per-step topics),
``lost_messages`` (``{"<topic>": count}`` the recorder counted as lost, null for a bag of another
recorder), ``missed_at_start`` (``{"<topic>": count}`` published before the recorder's first
message, null likewise), ``gaps`` (blackouts of the per-step topics: :func:`stream_gaps`),
``governor_modes`` (each segment of one mode, ``{"mode", "from_s", "to_s",
"steps"}``; ``governor_mode`` is the mode of the most steps), ``timing`` (steps without a
command, those the recorder lost, those the loop left unanswered, late commands,
``timing_reliable``: false when more than 5 % of the steps went unanswered or late, with a
warning first in ``warnings``; see :func:`step_losses`), ``rate_violations`` (the rate
violations between two recorded commands and those across steps without one:
:func:`rate_violation_causes`), ``steady_state_errors`` (per plateau of the accepted setpoint:
:func:`plateau_steady_state_errors`) and ``warnings`` (held and non-finite samples among them);
for several bags a
JSON list of such objects, in the order given.  A bag that cannot be analysed gives
``{"bag": ..., "error": ...}`` (and a message on stderr without ``--json``).

The analysis needs no ``plant_status`` (a driver other than press_plant may not publish it):
without it late commands are unknown (null) and the timing rests on the steps left
unanswered.

Constraint limits: from ``--params FILE`` (its ``pressure_controller`` section), else from the
controller parameters recorded in the bag, else the package defaults; the output says which.

Exit status: 0 if every bag was analysed, 1 if one could not be, 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from hydro_press_control import topics
from hydro_press_control.bag.errors import BagError, MissingTopicError
from hydro_press_control.bag.progress import GAP_PERIODS
from hydro_press_control.bag.provenance import LimitsChoice, limits_from_file
from hydro_press_control.bag.run_reader import read_run
from hydro_press_control.cli.common import error, output_dir_problem, quiet_broken_pipe
from hydro_press_control.cli.table import num
from hydro_press_control.metrics import (
    DEFAULT_OPTIONS,
    PA_PER_BAR,
    MetricsError,
    MetricsOptions,
    accepted_setpoint,
    compute_metrics,
    violations,
)
from hydro_press_control.series import RunSeries

PROGRAM = "hydro-press-analyze"
#: ``--model`` without FILE: the model recorded in the bag.
RECORDED_MODEL = "recorded"
#: Parameters of ``--model`` shown in the table (the most out of line first).
MODEL_ROWS = 5

#: The CSV column name's unit suffix of each unit of the signal table.
_UNIT_SUFFIX = {
    "Pa": "_pa",
    "m": "_m",
    "m/s": "_m_s",
    "rad": "_rad",
    "rad/s": "_rad_s",
    "V": "_v",
    "m^3/s": "_m3_s",
    "s": "_s",
    "-": "",
}
_UNITS = {signal.name: signal.unit for _topic, signal in topics.series_signals()}
#: CSV columns: (RunSeries field, column name with unit), every per-step signal of the
#: contract (``topics.CONTRACT_TOPICS``), in the order of the ``RunSeries`` fields.
CSV_COLUMNS: tuple[tuple[str, str], ...] = tuple(
    (f.name, f.name + _UNIT_SUFFIX[_UNITS[f.name]]) for f in fields(RunSeries) if f.name in _UNITS
)


def write_series_csv(series: RunSeries, path: str | os.PathLike[str]) -> Path:
    """Write the series' signals as CSV: ``t_s`` and every signal present (SI units).

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = ["t_s"]
    columns = [np.asarray(series.t, dtype=np.float64)]
    for field, column in CSV_COLUMNS:
        values = getattr(series, field)
        if values is not None:
            names.append(column)
            columns.append(np.asarray(values, dtype=np.float64))
    np.savetxt(
        path,
        np.column_stack(columns),
        delimiter=",",
        header=",".join(names),
        comments="",
        fmt="%.10g",
    )
    return path


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    parser = argparse.ArgumentParser(
        prog=PROGRAM,
        description="Metrics and the paper's figures from rosbag2 recordings of the press.",
    )
    parser.add_argument("bags", nargs="+", metavar="BAG", help="bag directory or storage file")
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    parser.add_argument(
        "--params",
        metavar="FILE",
        help="ROS parameters file whose pressure_controller section gives the limits",
    )
    parser.add_argument("--plot", metavar="DIR", help="write the figures into DIR")
    parser.add_argument("--csv", metavar="DIR", help="write each bag's time series as CSV")
    parser.add_argument(
        "--namespace", metavar="NS", help="namespace of the nodes (default: found in the bag)"
    )
    parser.add_argument(
        "--model",
        nargs="?",
        const=RECORDED_MODEL,
        metavar="FILE",
        help="how far is this press from the model in use: run the model from the recorded "
        "commands, report the pressure error and the parameters most out of line (identified "
        "from the bag, docs/identification.md); the model is the bag's recorded "
        "pressure_controller/reference_governor parameters, or FILE (its press_plant section, "
        "else its pressure_controller and reference_governor sections)",
    )
    parser.add_argument(
        "--bound",
        metavar="FILE.json",
        help="the physical bound for the recorded profile (hydro-press-bound --json > FILE), "
        "for bound_ratio",
    )
    return parser


def _unique_labels(runs: list[RunSeries]) -> None:
    """Make labels distinct for the figures' legends (``smooth (bag_a)``)."""
    counts: dict[str, int] = {}
    for run in runs:
        counts[run.label] = counts.get(run.label, 0) + 1
    for run in runs:
        if counts[run.label] > 1:
            run.label = f"{run.label} ({Path(run.metadata.get('source', '')).name})"


def _truth_lines(result: dict[str, Any]) -> list[str]:
    """Lines of the metrics beyond the paper (accepted setpoint, plateau ends, valve, bound)."""
    acc = result.get("accepted_setpoint") or {}
    lines = []
    if acc.get("clamped_samples"):
        lines.append(
            f"  accepted setpoint  {acc['clamped_samples']} sample(s) clamped to "
            f"{acc['range_bar'][0]:g}..{acc['range_bar'][1]:g} bar: rise "
            f"{num(acc['rise_time_s'], '.4f', 's')}, settling "
            f"{num(acc['settling_time_s'], '.4f', 's')}, steady-state error "
            f"{num(acc['steady_state_error_bar'], '.4f', 'bar')}"
        )
    ends = acc.get("plateau_end_errors") or []
    worst = num(result.get("plateau_end_error_max_bar"), ".4f", "bar")
    lines.append(
        f"  plateau ends       worst |error| {worst}"
        + (
            f" over {len(ends)}: "
            + ", ".join(f"{e['error_bar']:+.3f}" for e in ends[:8])
            + (" ..." if len(ends) > 8 else "")
            if ends
            else ""
        )
    )
    loss = result.get("valve_power_loss")
    lines.append(
        "  valve throttling   "
        + (
            f"mean {num(loss['mean_kw'], '.3f', 'kW')}, peak {num(loss['peak_kw'], '.3f', 'kW')}"
            f", {num(loss['energy_kj'], '.3f', 'kJ')} ({loss['source']})"
            if loss
            else "-"
        )
    )
    lines.append(f"  bound ratio        {num(result.get('bound_ratio'), '.3f')}")
    return lines


def format_table(result: dict[str, Any]) -> str:
    """The human-readable metrics table of one analysed bag."""
    ts = result.get("ts_s")
    if "rise_time_s" not in result:  # model_only: a driver's recording, no metrics
        return "\n".join(
            [
                f"{result['bag']}  ({result.get('storage') or '?'}, "
                f"{num(result.get('sim_s'), '.4f', 's')}; no metrics: "
                f"{', '.join(result.get('absent_topics') or [])} not recorded)",
                *model_lines(result["model_check"]),
            ]
        )
    n_steps = round((result["sim_s"] or 0.0) / ts) if ts else 0
    lines = [
        f"{result['bag']}  ({result.get('storage') or '?'}, {n_steps} steps of "
        f"{num(ts * 1e3 if ts else None, '.6g', 'ms')}, governor "
        f"{result.get('governor_mode') or 'unknown'})",
        f"  limits from        {result['limits_source']}",
    ]
    timing = result.get("timing") or {}
    if timing and not timing.get("timing_reliable", True):
        lines.insert(1, "  !! " + result["warnings"][0])
    modes = result.get("governor_modes") or []
    if len(modes) > 1:
        lines.append(
            "  governor modes     "
            + ", ".join(f"{m['mode']} {m['from_s']:.3f}-{m['to_s']:.3f} s" for m in modes)
        )
    steps = result["steps"]
    if steps:
        largest = max(steps, key=lambda s: abs(s["size_bar"] or 0.0))
        lines.append(
            f"  largest step       {largest['from_bar']:.2f} -> {largest['to_bar']:.2f} bar "
            f"({largest['kind']}) at {largest['t_s']:.3f} s"
        )
    else:
        lines.append("  largest step       none (the setpoint does not change)")
    gov = result["governor_step_ms"]
    lines += [
        f"  rise time 10-90 %  {num(result['rise_time_s'], '.4f', 's')}",
        f"  settling time 2 %  {num(result['settling_time_s'], '.4f', 's')}",
        f"  overshoot          {num(result['overshoot_pct'], '.2f', '%')}",
        f"  IAE vs setpoint    {num(result['iae_bar_s'], '.4f', 'bar s')}",
        f"  IAE vs reference   {num(result['iae_reference_bar_s'], '.4f', 'bar s')}",
        f"  steady-state error {num(result['steady_state_error_bar'], '.4f', 'bar')} "
        "(last 10 % of the run)",
        *_plateau_lines(result),
        f"  reference          total variation "
        f"{num(result['reference_total_variation_bar'], '.3f', 'bar')}, "
        f"{result['reference_intermediate_steps']} intermediate step(s)",
        "  governor step      "
        + (
            f"median {num(gov['median'], '.4f')} ms, p99 {num(gov['p99'], '.4f')} ms, "
            f"max {num(gov['max'], '.4f')} ms"
            if gov
            else "-"
        ),
        f"  late commands      {num(result['late_commands'], 'd')}",
        *_truth_lines(result),
        f"  duration           {num(result['sim_s'], '.4f', 's')}",
        "  constraint   violating steps   worst |value|/limit",
    ]
    for name, entry in result["violations"].items():
        lines.append(f"  {name:<10} {entry['count']:>17d}   {num(entry['max_ratio'], '.4f')}")
    non_finite = result.get("non_finite_samples") or {}
    if non_finite:
        lines.append("  non-finite samples " + ", ".join(f"{k} {v}" for k, v in non_finite.items()))
    missing = result.get("missing_samples") or {}
    if missing:
        lines.append("  missing samples    " + ", ".join(f"{k} {v}" for k, v in missing.items()))
    lost = result.get("lost_messages")
    lines.append(
        "  recorder lost      "
        + (
            "(not recorded by bag_recorder)"
            if lost is None
            else ", ".join(f"{k} {v}" for k, v in lost.items()) or "0"
        )
    )
    timing = result.get("timing") or {}
    if timing.get("steps_without_command"):
        lines.append(
            f"  no command         {timing['steps_without_command']} step(s): "
            f"{timing['commands_lost_by_recorder']} lost by the recorder, "
            f"{timing['unanswered_steps']} unanswered by the loop, the rest without a sample"
        )
    gaps = result.get("gaps") or []
    if gaps:
        spans: dict[tuple[float, float], list[str]] = {}
        for gap in gaps:  # one entry per stretch, naming every topic it silenced
            key = (round(gap["from_s"], 3), round(gap["to_s"], 3))
            spans.setdefault(key, []).append(gap["topic"])
        lines.append(
            "  gaps               "
            + "; ".join(
                f"{a:.3f}-{b:.3f} s {', '.join(names)}" for (a, b), names in list(spans.items())[:4]
            )
            + (f" (+{len(spans) - 4} more)" if len(spans) > 4 else "")
        )
    if len(steps) > 1:
        lines.append("  steps: t [s]   from -> to [bar]   rise [s]  settling [s]  overshoot [%]")
        for s in steps:
            lines.append(
                f"         {s['t_s']:<7.3f}{s['from_bar']:>7.2f} -> {s['to_bar']:<8.2f}"
                f"{num(s['rise_time_s'], '10.4f'):>10} {num(s['settling_time_s'], '12.4f'):>12}"
                f"  {num(s['overshoot_pct'], '.2f'):>12}"
            )
    if result.get("model_check"):
        lines += model_lines(result["model_check"])
    for warning in result.get("warnings") or []:
        lines.append(f"  note: {warning}")
    return "\n".join(lines)


def _plateau_lines(result: dict[str, Any]) -> list[str]:
    """The table's line of the steady-state error per plateau of the accepted setpoint."""
    plateaus = result.get("steady_state_errors") or []
    if not plateaus:
        return []
    worst = max(abs(p["error_bar"]) for p in plateaus)
    return [
        f"  per plateau        worst |error| {worst:.4f} bar over {len(plateaus)} (last 10 % "
        "of each): "
        + ", ".join(f"{p['setpoint_bar']:.1f} bar {p['error_bar']:+.4f}" for p in plateaus[:6])
        + (" ..." if len(plateaus) > 6 else "")
    ]


def read_bound(path: str) -> dict[str, Any]:
    """The JSON that ``hydro-press-bound --json`` wrote, checked for its ``steps``.

    Raises
    ------
    MetricsError
        If the file is unreadable, not JSON, or has no list of ``steps``.
    """
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise MetricsError(f"--bound {path}: cannot read the bound's JSON: {err}") from err
    if not isinstance(data, dict) or not isinstance(data.get("steps"), list):
        raise MetricsError(
            f"--bound {path}: not the output of hydro-press-bound --json (no 'steps' list)"
        )
    return data


#: Above this share of steps without a command or late, the timing metrics are not meaningful.
UNRELIABLE_STEP_SHARE = 0.05


def _of_topic(counts: dict[str, int] | None, topic: str) -> int:
    """The count of the recorded topic named ``topic`` (any namespace) in ``counts`` (0)."""
    return next(
        (int(n) for name, n in (counts or {}).items() if name.rsplit("/", 1)[-1] == topic), 0
    )


def _received(series: RunSeries, topic: str) -> np.ndarray | None:
    """Per step, whether a message of the recorded ``topic`` is on it (None: not known)."""
    for name, mask in (series.metadata.get("received_steps") or {}).items():
        if name.rsplit("/", 1)[-1] == topic and len(mask) == len(series.t):
            return np.asarray(mask, dtype=bool)
    return None


def step_losses(
    result: dict[str, Any], n_steps: int, series: RunSeries | None = None
) -> dict[str, Any]:
    """How many steps the loop did not answer, or answered late, and whether that matters.

    A step without an ``actuator_command`` in the bag is one of three things: a command the
    recorder lost (``lost_messages``) or never saw (``missed_at_start``): recorder loss,
    ``commands_lost_by_recorder``; a step without a ``pressure`` sample (a driver's
    blackout: nothing to answer); or a sample the loop left unanswered, ``unanswered_steps``
    = steps with a pressure sample and no command, less the recorder's loss of commands.
    That and the plant's ``late_commands`` (None without ``plant_status``) are counted against
    the run's steps; when either exceeds :data:`UNRELIABLE_STEP_SHARE` the loop did not hold
    its period (an overloaded realtime run) and its rise time, overshoot and IAE describe a
    different controller.  Recorder loss is not a missed step.
    """
    command = topics.ACTUATOR_COMMAND
    missing = _of_topic(result.get("missing_samples"), command)
    by_recorder = _of_topic(result.get("lost_messages"), command) + _of_topic(
        result.get("missed_at_start"), command
    )
    answered = _received(series, command) if series is not None else None
    sampled = _received(series, topics.PRESSURE) if series is not None else None
    without = missing
    if answered is not None and sampled is not None:
        without = int(np.count_nonzero(sampled & ~answered))
    lost_here = min(by_recorder, without)
    unanswered = without - lost_here
    late = result.get("late_commands") or 0
    share = max(unanswered, late) / n_steps if n_steps else 0.0
    return {
        "steps_without_command": int(missing),
        "commands_lost_by_recorder": int(lost_here),
        "unanswered_steps": int(unanswered),
        "late_commands": int(late) if result.get("late_commands") is not None else None,
        "unanswered_share": share,
        "timing_reliable": share <= UNRELIABLE_STEP_SHARE,
    }


def rate_violation_causes(
    series: RunSeries, options: MetricsOptions = DEFAULT_OPTIONS
) -> dict[str, dict[str, int]] | None:
    """The rate violations of the commands, split by whether both commands were recorded.

    Across a step without a recorded command (lost by the recorder, or unanswered) the held
    value jumps to the next command at once: ``u(k+1) - u(k)`` then spans several steps of
    the controller and may exceed the rate limit (24) without the controller ever breaking
    it.  ``between_recorded`` counts the violations of ``du_alpha`` / ``du_v`` between two
    consecutive recorded commands (the controller's), ``across_missing`` the rest.

    Returns
    -------
    dict or None
        ``{"du_alpha": {"between_recorded", "across_missing"}, "du_v": {...}}``; None when the
        bag does not say which steps have a command.
    """
    answered = _received(series, topics.ACTUATOR_COMMAND)
    if answered is None:
        return None
    u_alpha = np.asarray(series.u_alpha, dtype=np.float64)
    u_v = np.asarray(series.u_v, dtype=np.float64)
    everywhere = violations(u_alpha, u_v, series.limits, series.ts, options)
    # a held sample as non-finite: the rates to and from it are left out (see violations)
    recorded = violations(
        np.where(answered, u_alpha, np.nan),
        np.where(answered, u_v, np.nan),
        series.limits,
        series.ts,
        options,
    )
    result = {}
    for name in ("du_alpha", "du_v"):
        own = int(recorded[name]["count"] or 0)
        total = int(everywhere[name]["count"] or 0)
        result[name] = {"between_recorded": own, "across_missing": max(0, total - own)}
    return result


def stream_gaps(series: RunSeries) -> list[dict[str, Any]]:
    """Blackouts of the per-step topics: stretches without a message, in time order.

    From the recorder's own list where the bag has one (``hydro_press_control.gaps``: found
    while recording, the period learned per topic), else from the step grid: a run of at
    least :data:`~hydro_press_control.bag.progress.GAP_PERIODS` steps without a message of a
    per-step topic, between two with one.  ``cause`` says what the recorder knows: none of the
    topic's messages lost (the publisher sent nothing: a blackout), some lost (the gap may be
    the recorder's), or unknown (not a bag_recorder bag).

    Returns
    -------
    list of dict
        ``{"topic", "from_s", "to_s", "duration_s", "periods", "found_by", "cause"}``; times
        from the run's first step [s]: the last message before and the first after.
    """
    meta = series.metadata
    t0 = int(meta.get("t0_stamp_ns") or 0)
    lost = meta.get("lost_messages")
    found: list[tuple[str, float, float, int, str]] = []
    recorded = meta.get("recorder_gaps")
    if recorded is not None:
        for gap in recorded:
            found.append(
                (
                    gap["topic"],
                    (gap["after_ns"] - t0) * 1e-9,
                    (gap["before_ns"] - t0) * 1e-9,
                    int(gap["periods"]),
                    "recorder",
                )
            )
    else:
        t = np.asarray(series.t, dtype=np.float64)
        for topic, mask in (meta.get("received_steps") or {}).items():
            steps = np.flatnonzero(np.asarray(mask, dtype=bool))
            for before, after in zip(steps[:-1].tolist(), steps[1:].tolist(), strict=True):
                if after - before > GAP_PERIODS:
                    found.append(
                        (topic, float(t[before]), float(t[after]), after - before, "steps")
                    )
    result = []
    for topic, start, end, periods, by in sorted(found, key=lambda g: (g[1], g[0])):
        if lost is None:
            cause = "unknown: not recorded by bag_recorder"
        elif lost.get(topic, 0):
            cause = f"the recorder lost {lost[topic]} message(s) of this topic: maybe its own"
        else:
            cause = "no message lost by the recorder: the publisher sent none (a blackout)"
        result.append(
            {
                "topic": topic,
                "from_s": start,
                "to_s": end,
                "duration_s": end - start,
                "periods": periods,
                "found_by": by,
                "cause": cause,
            }
        )
    return result


#: Shortest plateau of the accepted setpoint given a steady-state error [s] (a ramp's samples
#: and a setpoint changed at once again are no plateau).
MIN_PLATEAU_S = 0.1


def plateau_steady_state_errors(
    series: RunSeries, options: MetricsOptions = DEFAULT_OPTIONS
) -> list[dict[str, float]]:
    """The steady-state error of every plateau of the accepted setpoint [bar].

    A plateau is a maximal run of samples over which the accepted setpoint
    (:func:`~hydro_press_control.metrics.accepted_setpoint`) does not move (no change above
    ``move_tolerance_pa``), lasting at least :data:`MIN_PLATEAU_S`.  Its steady-state error is
    the mean of ``P1 - x_a`` over the plateau's last ``steady_state_fraction`` (10 %, at least
    one sample): the paper's last-10 % error taken per setpoint held, so that a long idle
    stretch or a run ending soon after a step does not mix transients into it.

    Returns
    -------
    list of dict
        ``{"from_s", "to_s", "setpoint_bar", "error_bar"}`` per plateau, in time order.
    """
    x = accepted_setpoint(series)
    p = np.asarray(series.pressure, dtype=np.float64)
    t = np.asarray(series.t, dtype=np.float64)
    if len(x) < 2:
        return []
    moves = np.flatnonzero(np.abs(np.diff(x)) > options.move_tolerance_pa) + 1
    starts = np.concatenate([[0], moves])
    ends = np.concatenate([moves, [len(x)]])  # exclusive
    result = []
    for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
        if (b - a) * series.ts < MIN_PLATEAU_S:
            continue
        first = b - max(1, math.ceil(options.steady_state_fraction * (b - a)))
        result.append(
            {
                "from_s": float(t[a]),
                "to_s": float(t[b - 1]),
                "setpoint_bar": float(x[b - 1] / PA_PER_BAR),
                "error_bar": float(np.mean(p[first:b] - x[first:b]) / PA_PER_BAR),
            }
        )
    return result


def recorder_warnings(result: dict[str, Any]) -> list[str]:
    """Sentences on what the recorder missed and on the blackouts (for ``warnings``)."""
    notes = []
    for topic, count in (result.get("missed_at_start") or {}).items():
        notes.append(
            f"{topic}: {count} message(s) published before the recorder's first (it matched "
            "the publisher late); not in the bag, not the loop's fault"
        )
    gaps = result.get("gaps") or []
    for gap in gaps[:10]:
        notes.append(
            f"gap in {gap['topic']}: no message from {gap['from_s']:.3f} s to {gap['to_s']:.3f} s "
            f"({gap['periods']} periods); {gap['cause']}"
        )
    if len(gaps) > 10:
        notes.append(f"{len(gaps) - 10} more gap(s) (see gaps)")
    rates = result.get("rate_violations") or {}
    across = {name: c["across_missing"] for name, c in rates.items() if c["across_missing"]}
    if across:
        notes.append(
            "rate violations across steps without a recorded command (the held value jumps "
            "to the next; not the controller's rate): "
            + ", ".join(f"{name} {n}" for name, n in across.items())
            + "; between recorded commands: "
            + ", ".join(f"{name} {c['between_recorded']}" for name, c in rates.items())
        )
    return notes


def model_in_use(series: RunSeries, model: str) -> tuple[Any, str]:
    """The press model of ``--model``: (PlantParameters, where it came from).

    Raises
    ------
    BagError
        If FILE has none of the sections, or its values are invalid.
    """
    from hydro_press_control.identification import plant_of_nominal
    from hydro_press_control.parameters import (
        ControllerParameters,
        GovernorParameters,
        ParameterError,
        PlantParameters,
    )

    try:
        if model != RECORDED_MODEL:
            from hydro_press_control.ros_yaml import check_structure, sections_for

            sections = check_structure(model)
            if sections_for(sections, f"/{PlantParameters.NODE_NAME}"):
                return PlantParameters.from_file(model, base=PlantParameters.default()), (
                    f"{model} (press_plant)"
                )
            controller = ControllerParameters.from_file(model, base=ControllerParameters.default())
            governor = GovernorParameters.default()
            if sections_for(sections, f"/{GovernorParameters.NODE_NAME}"):
                governor = GovernorParameters.from_file(model, base=governor)
            return plant_of_nominal(controller, governor), f"{model} (nominal model)"
        recorded = series.metadata.get("parameter_values") or {}
        values = recorded.get(ControllerParameters.NODE_NAME)
        if values is None:
            return plant_of_nominal(
                ControllerParameters.default(), GovernorParameters.default()
            ), "package defaults (the bag records no pressure_controller parameters)"
        known = ControllerParameters.specs()
        controller = ControllerParameters.from_dict(
            {k: v for k, v in values.items() if k in known}, base=ControllerParameters.default()
        )
        gov_values = recorded.get(GovernorParameters.NODE_NAME) or {}
        governor = GovernorParameters.default().replace(
            **{k: v for k, v in gov_values.items() if k == "load_stiffness"}
        )
        return plant_of_nominal(controller, governor), "recorded in the bag (nominal model)"
    except ParameterError as err:
        raise BagError(f"--model: {err}") from err


def check_model(series: RunSeries, model: str) -> dict[str, Any]:
    """``--model``: the pressure error of the model in use and the parameters out of line.

    Raises
    ------
    BagError
        If the model cannot be read or the bag cannot identify anything.
    """
    from hydro_press_control.identification import IdentificationError, model_check

    plant, source = model_in_use(series, model)
    try:
        return model_check([series], plant, source=source)
    except IdentificationError as err:
        raise BagError(f"--model: {err}") from err


def model_lines(check: dict[str, Any]) -> list[str]:
    """The table lines of ``--model``."""
    lines = [
        f"  model in use       {check['model']}",
        f"  model vs press     pressure rms {check['pressure_rms_pa'] / 1e5:.4f} bar, max "
        f"{check['pressure_max_pa'] / 1e5:.4f} bar over {check['windows']} windows of "
        f"{check['window_s']:g} s from the commands (identified model: rms "
        f"{check['identified_pressure_rms_pa'] / 1e5:.4f} bar)",
        "  most out of line   parameter                  model      identified  deviation  sigmas",
    ]
    for row in check["out_of_line"][:MODEL_ROWS]:
        dev = row["deviation"]
        lines.append(
            f"                     {row['parameter']:<24} {row['model']:>11.5g} "
            f"{row['identified']:>11.5g}  {num(100 * dev if dev is not None else None, '+8.2f')}%"
            f"  {row['sigmas']:>6.1f}"
        )
    return lines


#: Topics a press driver's recording lacks that ``--model`` does without (it reads the driver's
#: topics only: ``identification.NEEDED_TOPICS``); the metrics need them.
DRIVER_ONLY_ABSENT = (topics.PRESSURE_SETPOINT, topics.PRESSURE_REFERENCE)


def model_only(
    bag: str, limits: LimitsChoice | None, namespace: str | None, model: str
) -> tuple[RunSeries, dict[str, Any]]:
    """``--model`` on a bag of the driver's topics alone: the model check, no metrics.

    Raises
    ------
    BagError
        If the bag lacks a topic the identification needs, or identifies nothing.
    """
    from hydro_press_control.identification import NEEDED_TOPICS

    series = read_run(bag, limits=limits, namespace=namespace, require=NEEDED_TOPICS)
    meta = series.metadata
    result = {
        "bag": bag,
        "label": series.label,
        "storage": meta.get("storage"),
        "ts_s": series.ts,
        "sim_s": float(series.t[-1] + series.ts) if series.t.size else 0.0,
        "absent_topics": list(meta.get("absent_topics") or []),
        "warnings": list(meta.get("warnings") or []),
        "model_check": check_model(series, model),
    }
    return series, result


def analyze_bag(
    bag: str,
    limits: LimitsChoice | None,
    namespace: str | None,
    bound: dict[str, Any] | None = None,
    model: str | None = None,
) -> tuple[RunSeries, dict[str, Any]]:
    """Read one bag and compute its metrics.

    Returns
    -------
    tuple of (RunSeries, dict)
        The run, and the metrics with ``bag``, ``label``, ``governor_mode``, ``limits_source``,
        ``storage``, ``ts_s``, ``non_finite_samples``, ``missing_samples``,
        ``lost_messages``, ``missed_at_start``, ``gaps``, ``timing``, ``rate_violations``,
        ``steady_state_errors`` and ``warnings`` added.

    Raises
    ------
    BagError, MetricsError
        If the bag cannot be read or analysed.
    """
    try:
        series = read_run(bag, limits=limits, namespace=namespace)
    except MissingTopicError as err:
        if model is None or not set(err.missing) <= set(DRIVER_ONLY_ABSENT):
            raise
        return model_only(bag, limits, namespace, model)
    metrics = compute_metrics(series, bound=bound)
    meta = series.metadata
    result = {
        "bag": bag,
        "label": series.label,
        "governor_mode": meta.get("governor_mode"),
        "limits_source": meta.get("limits_source"),
        "storage": meta.get("storage"),
        "ts_s": series.ts,
        "non_finite_samples": dict(meta.get("non_finite_samples") or {}),
        "missing_samples": dict(meta.get("missing_samples") or {}),
        "lost_messages": meta.get("lost_messages"),
        "missed_at_start": meta.get("missed_at_start"),
        "warnings": list(meta.get("warnings") or []),
        "governor_modes": list(meta.get("governor_modes") or []),
        **metrics,
    }
    result["gaps"] = stream_gaps(series)
    result["rate_violations"] = rate_violation_causes(series)
    result["steady_state_errors"] = plateau_steady_state_errors(series)
    result["warnings"] += recorder_warnings(result)
    losses = step_losses(result, len(series.t), series)
    result["timing"] = losses
    if not losses["timing_reliable"]:
        result["warnings"].insert(
            0,
            f"WARNING: {losses['unanswered_share']:.0%} of the {len(series.t)} steps had no "
            "command or a late one: the loop did not hold its period (an overloaded realtime "
            "run?); rise time, overshoot and IAE are not meaningful for this run",
        )
    if model is not None:
        result["model_check"] = check_model(series, model)
    return series, result


def _write_outputs(args: argparse.Namespace, runs: list[RunSeries]) -> None:
    """The ``--csv`` files and ``--plot`` figures (raises OSError)."""
    if args.csv:
        for series in runs:
            name = Path(series.metadata["source"]).name or "run"
            path = write_series_csv(series, Path(args.csv) / f"{name}.csv")
            if not args.json:
                print(f"wrote {path}")
    if args.plot and runs:
        from hydro_press_control.plots import write_figures  # matplotlib only when plotting

        _unique_labels(runs)
        for path in write_figures(runs, args.plot):
            if not args.json:
                print(f"wrote {path}")


@quiet_broken_pipe
def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    args = build_parser().parse_args(argv)
    for option, directory in (("--plot", args.plot), ("--csv", args.csv)):
        problem = directory and output_dir_problem(directory, option)
        if problem:
            return error(PROGRAM, problem)
    try:
        limits = limits_from_file(args.params) if args.params else None
        bound = read_bound(args.bound) if args.bound else None
    except (BagError, MetricsError) as err:
        return error(PROGRAM, err)
    runs: list[RunSeries] = []
    results: list[dict[str, Any]] = []
    status = 0
    for bag in args.bags:
        try:
            series, result = analyze_bag(bag, limits, args.namespace, bound, args.model)
        except (BagError, MetricsError) as err:
            status = 1
            results.append({"bag": bag, "error": str(err)})
            if not args.json:
                print(f"{PROGRAM}: {bag}: {err}", file=sys.stderr)
            continue
        runs.append(series)
        results.append(result)
        if not args.json:
            print(format_table(result))
            print()
    try:
        _write_outputs(args, runs)
    except OSError as err:
        return error(
            PROGRAM, f"cannot write {err.filename or 'an output file'}: {err.strerror or err}"
        )
    if args.json:
        payload: Any = results[0] if len(results) == 1 else results
        print(json.dumps(payload, indent=2))
    return status


if __name__ == "__main__":
    sys.exit(main())
