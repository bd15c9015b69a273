"""What a study leaves in ``--out``: worst-case parameter files, figures and ``report.md``.

* ``worst/<governor>_<profile>_<rank>_run<run>.yaml``: the worst completed runs of each group
  (largest violation severity, then largest IAE), each a ROS parameters file with the three node
  sections (the drawn true press, the controller and the governor), starting with comments that
  name the profile and the governor and give the ``hydro-press-sim`` command that replays it to
  the same metrics.
* ``figures/histograms.png`` (severity, IAE, overshoot, rise time per group),
  ``figures/violation_vs_<parameter>.png`` (violation probability against the two most
  influential parameters), ``figures/worst_run.png`` (the traces of the worst run).
* ``report.md`` linking them, with the tables of ``summary.json``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hydro_press_control.ros_yaml import dump_parameter_file
from hydro_press_control.study.run import parameter_sets, simulate_task
from hydro_press_control.study.sampling import RunTask
from hydro_press_control.study.spec import StudySpec
from hydro_press_control.study.summary import Columns, _float_array, severity

#: Worst runs written per group.
WORST_PER_GROUP = 3

#: Metrics in the histograms and the report's quantile table.
KEY_METRICS = ("rise_time_s", "overshoot_pct", "iae_bar_s", "steady_state_error_bar")


def _group_rows(columns: Columns, governor: str, profile: str) -> np.ndarray:
    return np.array(
        [
            i
            for i, (g, p, s) in enumerate(
                zip(columns["governor"], columns["profile"], columns["status"], strict=True)
            )
            if g == governor and p == profile and s == "ok"
        ],
        dtype=np.int64,
    )


def worst_rows(columns: Columns, rows: np.ndarray, count: int = WORST_PER_GROUP) -> list[int]:
    """Indices of the worst ``count`` rows: largest severity, then largest IAE, then run."""
    if not len(rows):
        return []
    sev = np.nan_to_num(severity(columns, rows), nan=-np.inf)
    iae = np.nan_to_num(_float_array(columns["iae_bar_s"])[rows], nan=-np.inf)
    order = sorted(range(len(rows)), key=lambda j: (-sev[j], -iae[j], columns["run"][int(rows[j])]))
    return [int(rows[j]) for j in order[:count]]


def task_of(spec: StudySpec, columns: Columns, i: int) -> RunTask:
    """The :class:`RunTask` of table row ``i`` (to replay it)."""
    names = [p.name for p in spec.profiles]
    return RunTask(
        run=int(columns["run"][i]),
        governor=columns["governor"][i],
        profile_index=names.index(columns["profile"][i]),
        sample=int(columns["sample"][i]),
        grid_point=int(columns["grid_point"][i]),
        draw=int(columns["draw"][i]),
        parameters={k: columns[k][i] for k in spec.parameter_keys},
    )


def replay_command(spec: StudySpec, task: RunTask, path: str) -> str:
    """The ``hydro-press-sim`` command that replays ``task`` from its parameter file."""
    source = spec.profile_sources[task.profile_index]
    where = f"--profile {source}" if source.endswith((".yaml", ".yml")) else f"--case {source}"
    return f"hydro-press-sim {where} --governor {task.governor} --params {path} --json"


def parameter_file_text(spec: StudySpec, task: RunTask, header: Sequence[str]) -> str:
    """The ROS parameters file of a run: the drawn true press, the controller, the governor."""
    plant, controller, governor = parameter_sets(spec, task.parameters)
    governor_values = {**governor.to_dict(), "mode": task.governor}
    text = dump_parameter_file(
        {
            plant.NODE_NAME: plant.to_dict(),
            controller.NODE_NAME: controller.to_dict(),
            governor.NODE_NAME: governor_values,
        }
    )
    lines = [f"# {line}" if line else "#" for line in header]
    return "\n".join(lines) + "\n" + text


def write_worst(spec: StudySpec, columns: Columns, out_dir: Path) -> list[dict[str, Any]]:
    """Write ``worst/*.yaml`` for every group; returns their descriptions."""
    directory = out_dir / "worst"
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for governor in spec.governors:
        for profile in spec.profiles:
            rows = _group_rows(columns, governor, profile.name)
            for rank, i in enumerate(worst_rows(columns, rows), start=1):
                task = task_of(spec, columns, i)
                name = f"{governor}_{profile.name}_{rank}_run{task.run:06d}.yaml"
                sev = severity(columns, np.array([i]))[0]
                drawn = ", ".join(f"{k} = {_fmt(v)}" for k, v in task.parameters.items())
                header = [
                    f"hydro-press-study {spec.name}: worst run {rank} of profile "
                    f"{profile.name}, governor {governor}",
                    f"run {task.run}, sample {task.sample} (grid point {task.grid_point}, "
                    f"draw {task.draw}); study seed {spec.seed}",
                    f"worst constraint ratio {_fmt(sev)}, IAE {_fmt(columns['iae_bar_s'][i])} "
                    "bar s",
                    f"drawn: {drawn or 'nothing'}",
                    f"replay: {replay_command(spec, task, f'worst/{name}')}",
                    "",
                ]
                (directory / name).write_text(
                    parameter_file_text(spec, task, header), encoding="utf-8"
                )
                written.append(
                    {
                        "file": f"worst/{name}",
                        "run": task.run,
                        "governor": governor,
                        "profile": profile.name,
                        "severity": _num(sev),
                        "iae_bar_s": columns["iae_bar_s"][i],
                    }
                )
    return written


def _num(value: Any) -> float | None:
    return None if value is None or not math.isfinite(float(value)) else float(value)


def _fmt(value: Any, fmt: str = ".4g") -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and not math.isfinite(value):
        return "-"
    if isinstance(value, bool) or isinstance(value, int):
        return str(value)  # a seed or a count, in full
    return format(value, fmt) if isinstance(value, float) else str(value)


# -- figures -----------------------------------------------------------------------------------


def _figure(rows: int, cols: int, width: float = 4.0, height: float = 2.6) -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width * cols, height * rows), layout="constrained")
    FigureCanvasAgg(figure)
    return figure, np.atleast_1d(figure.subplots(rows, cols, squeeze=False))


#: Markers and line styles by series: series that coincide still all show (nested markers of
#: decreasing size, each its own dash pattern, a small sideways offset).
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
_LINESTYLES: tuple[Any, ...] = ("-", "--", "-.", ":", (0, (8, 2, 2, 2)), (0, (1, 1)))


def _series_style(index: int, count: int) -> dict[str, Any]:
    """The style of the ``index``-th of ``count`` series of a study figure."""
    return {
        "color": f"C{index % 10}",
        "marker": _MARKERS[index % len(_MARKERS)],
        "linestyle": _LINESTYLES[index % len(_LINESTYLES)],
        "markersize": 4.0 + 3.0 * (count - 1 - index) / max(count - 1, 1),
        "markerfacecolor": "none" if index % 2 else f"C{index % 10}",
    }


def _outside_legend(axis: Any) -> None:
    """The legend to the right of the data (it never hides a series)."""
    axis.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize="small")


def _study_title(spec: StudySpec, what: str, width_in: float = 6.4) -> str:
    """``study NAME: WHAT (design)``, wrapped to a figure ``width_in`` inches wide."""
    import textwrap

    design = Path(spec.params_file).name if spec.params_file else "package defaults"
    text = f"study {spec.name}: {what}  ({design})"
    return "\n".join(textwrap.wrap(text, max(30, round(width_in * 10))))


def histograms_figure(spec: StudySpec, columns: Columns, path: Path) -> Path:
    """Histograms of the severity and the key metrics, one curve per group.

    The axis of each metric spans the 1st to 99th percentile of all groups' values; the values
    beyond are counted in the outer bins (heavy tails would squeeze the rest into one bin).
    Each group has its own colour and dash pattern, so groups with equal counts all show.
    """
    metrics = ("severity", *KEY_METRICS)
    figure, axes = _figure(1, len(metrics), 3.2, 2.6)
    groups = [
        (g, p.name, _group_rows(columns, g, p.name)) for g in spec.governors for p in spec.profiles
    ]
    n = len(columns["run"])
    for axis, metric in zip(axes[0], metrics, strict=True):
        per_group = []
        for governor, profile, rows in groups:
            values = (
                severity(columns, rows)
                if metric == "severity"
                else _float_array(columns.get(metric, [None] * n))[rows]
            )
            per_group.append((governor, profile, values[np.isfinite(values)]))
        pooled = np.concatenate([v for _, _, v in per_group]) if per_group else np.zeros(0)
        if not len(pooled):
            continue
        low, high = np.percentile(pooled, [1.0, 99.0])
        if not high > low:
            low, high = low - 0.5, high + 0.5
        for index, (governor, profile, values) in enumerate(per_group):
            if len(values):
                style = _series_style(index, len(per_group))
                axis.hist(
                    np.clip(values, low, high),
                    bins=25,
                    range=(low, high),
                    histtype="step",
                    color=style["color"],
                    linestyle=style["linestyle"],
                    linewidth=1.0 + 1.2 * (len(per_group) - 1 - index) / max(len(per_group) - 1, 1),
                    label=f"{governor}/{profile}",
                )
        axis.set_xlabel(("worst |u|/limit" if metric == "severity" else metric) + " (p1-p99)")
        axis.set_ylabel("runs")
        axis.ticklabel_format(axis="x", useOffset=False)
        if metric == "severity" and low < 1.0 < high:
            axis.axvline(1.0, color="0.4", linestyle="--", linewidth=0.8)
    _outside_legend(axes[0][-1])
    figure.suptitle(
        _study_title(spec, "distributions per governor/profile", figure.get_figwidth()),
        fontsize="medium",
    )
    figure.savefig(path, dpi=90)
    return path


def violation_figure(spec: StudySpec, columns: Columns, parameter: str, path: Path) -> Path:
    """Write :func:`violation_axes_figure` to ``path``."""
    violation_axes_figure(spec, columns, parameter).savefig(path, dpi=90)
    return path


def violation_axes_figure(spec: StudySpec, columns: Columns, parameter: str) -> Any:
    """Violation probability (any constraint) against ``parameter``, in bins, per group.

    Each point is the fraction of a group's runs in one of eight quantile bins of ``parameter``
    that violated any constraint, with its Wilson 95 % interval as an error bar.  The groups are
    offset sideways by a small fraction of the axis and drawn with their own marker and dash
    pattern, so coinciding groups (all at 0, say) each show.
    """
    from hydro_press_control.study.run import CONSTRAINTS
    from hydro_press_control.study.summary import violated, wilson_interval

    figure, axes = _figure(1, 1, 6.4, 3.2)
    axis = axes[0][0]
    groups = [
        (governor, profile.name, _group_rows(columns, governor, profile.name))
        for governor in spec.governors
        for profile in spec.profiles
    ]
    groups = [g for g in groups if len(g[2]) >= 2]
    values = _float_array(columns[parameter])
    finite = values[np.isfinite(values)]
    span = float(np.ptp(finite)) if len(finite) else 0.0
    for index, (governor, profile, rows) in enumerate(groups):
        x = values[rows]
        hit = np.zeros(len(rows), dtype=bool)
        for c in CONSTRAINTS:
            hit |= violated(columns, c, rows)
        edges = np.unique(np.quantile(x, np.linspace(0.0, 1.0, 9)))
        if len(edges) < 2:
            continue
        which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
        bins = [b for b in range(len(edges) - 1) if np.any(which == b)]
        offset = span * 0.012 * (index - (len(groups) - 1) / 2.0)
        centres = np.array([float(np.mean(x[which == b])) for b in bins]) + offset
        counts = [(int(np.sum(hit[which == b])), int(np.sum(which == b))) for b in bins]
        p = np.array([k / m for k, m in counts])
        intervals = np.array([wilson_interval(k, m) for k, m in counts])
        style = _series_style(index, len(groups))
        axis.errorbar(
            centres,
            p,
            yerr=np.vstack([p - intervals[:, 0], intervals[:, 1] - p]),
            capsize=2.0,
            elinewidth=0.7,
            label=f"{governor}/{profile}",
            **style,
        )
    axis.set_xlabel(parameter)
    axis.set_ylabel("P(violation), Wilson 95 %")
    axis.set_ylim(-0.03, 1.03)
    _outside_legend(axis)
    figure.suptitle(
        _study_title(spec, f"violations against {parameter}", figure.get_figwidth()),
        fontsize="medium",
    )
    return figure


def worst_run_figure(spec: StudySpec, columns: Columns, i: int, path: Path) -> Path | None:
    """The traces of run ``i``, simulated again (None, with a warning, if that run fails).

    The study's table already holds the run's error (``study.run.run_task``); the report then
    goes without the figure and says why on stderr.
    """
    from hydro_press_control.plots import save_overview

    task = task_of(spec, columns, i)
    try:
        series, _ = simulate_task(spec, task)
    except Exception as err:  # any failure of the simulated run: the study's rows record it
        warnings.warn(
            f"worst run {task.run} could not be simulated again, no figure: "
            f"{type(err).__name__}: {err}",
            stacklevel=2,
        )
        return None
    series.label = f"run {task.run}"
    return save_overview(
        [series], path, title=f"worst run {task.run}: {task.governor} / {columns['profile'][i]}"
    )


# -- report.md ---------------------------------------------------------------------------------


def _p(entry: dict[str, Any]) -> str:
    if entry.get("estimate") is None:
        return "n/a" if entry.get("available") is False else "-"
    low, high = entry["ci95"]
    return f"{entry['estimate']:.3f} [{low:.3f}, {high:.3f}]"


def _drivers_markdown(groups: list[dict[str, Any]]) -> list[str]:
    """The report's "What drives them" section: rank correlations and grid points."""
    lines = [
        "",
        "## What drives them",
        "",
        "Spearman rank correlation of each drawn parameter with the run's worst "
        "constraint ratio (violations) and with its IAE (tracking).",
        "",
    ]
    for g in groups:
        if not g["ranking"]:
            continue
        lines += [
            f"**{g['governor']} / {g['profile']}**",
            "",
            "| parameter | rho violation | rho IAE |",
            "|---|---|---|",
        ]
        for r in g["ranking"]:
            lines.append(
                f"| `{r['parameter']}` | {_fmt(r['rho_violation'], '+.2f')} | "
                f"{_fmt(r['rho_iae'], '+.2f')} |"
            )
        lines.append("")
        for key, entries in g["grid"].items():
            lines.append(
                f"grid `{key}`: "
                + ", ".join(f"{_fmt(e['value'])}: {_p(e['p_violation_any'])}" for e in entries)
            )
            lines.append("")
    return lines


def report_markdown(
    spec: StudySpec, summary: dict[str, Any], figures: dict[str, str], worst: list[dict[str, Any]]
) -> str:
    """The text of ``report.md``."""
    lines = [f"# Study {spec.name}", ""]
    if spec.description:
        lines += [spec.description, ""]
    lines += [
        f"{summary['runs']} runs ({summary['failed']} failed): {spec.samples} draws x "
        f"{spec.grid_size} grid point(s) per governor and profile; seed {spec.seed}; "
        f"parameters {spec.params_file or 'package defaults'}.",
        "",
    ]
    if spec.uncertainty or spec.noise_seeds:
        lines += ["| parameter | nominal | distribution |", "|---|---|---|"]
        for u in spec.uncertainty:
            lines.append(f"| `{u.key}` | {_fmt(u.nominal)} | {u.describe()} |")
        if spec.noise_seeds:
            lines.append(
                f"| `press_plant.noise_seed` | {spec.plant.noise_seed} | drawn per sample |"
            )
        lines.append("")
    lines += [
        "## Violation and stall probabilities",
        "",
        "Estimates over the completed runs with Wilson 95 % intervals.",
        "",
        "| governor | profile | runs | failed | any | u_alpha | du_alpha | u_v | du_v | stall |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g in summary["groups"]:
        pv = g["p_violation"]
        lines.append(
            f"| {g['governor']} | {g['profile']} | {g['runs']} | {g['failed']} | "
            f"{_p(pv['any'])} | {_p(pv['u_alpha'])} | {_p(pv['du_alpha'])} | "
            f"{_p(pv['u_v'])} | {_p(pv['du_v'])} | {_p(g['p_stall'])} |"
        )
    if any(g["p_stall"].get("available") is False for g in summary["groups"]):
        lines += ["", "stall n/a: the simulator reports no `stall_count` metric."]
    if any(g.get("p_guarded") for g in summary["groups"]):
        lines += [
            "",
            "Runs in which the controller's command guard cut a demand (the sent "
            "commands then meet the limits; these are the violations the governor asked "
            "for):",
            "",
            "| governor | profile | rate | magnitude | non-finite |",
            "|---|---|---|---|---|",
        ]
        for g in summary["groups"]:
            pg = g.get("p_guarded") or {}
            cells = [_p(pg[k]) if k in pg else "-" for k in ("rate", "magnitude", "non_finite")]
            lines.append(f"| {g['governor']} | {g['profile']} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Tracking (p5 / p50 / p95 / p99)",
        "",
        "| governor | profile | " + " | ".join(KEY_METRICS) + " |",
        "|---|---|" + "---|" * len(KEY_METRICS),
    ]
    for g in summary["groups"]:
        cells = []
        for m in KEY_METRICS:
            q = g["quantiles"].get(m) or {}
            cells.append(" / ".join(_fmt(q.get(k), ".3g") for k in ("p5", "p50", "p95", "p99")))
        lines.append(f"| {g['governor']} | {g['profile']} | " + " | ".join(cells) + " |")
    lines += _drivers_markdown(summary["groups"])
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{name}]({path})" for name, path in figures.items()]
        lines.append("")
    if worst:
        lines += ["## Worst runs", "", "Each file replays with the command in its header.", ""]
        lines += [
            f"- [{w['file']}]({w['file']}): {w['governor']} / {w['profile']}, run "
            f"{w['run']}, worst ratio {_fmt(w['severity'])}"
            for w in worst
        ]
        lines.append("")
    if summary["failures"]:
        lines += ["## Failed runs", ""]
        lines += [
            f"- run {f['run']} ({f['governor']} / {f['profile']}): {f['error']}"
            for f in summary["failures"][:20]
        ]
        lines.append("")
    return "\n".join(lines)


def write_report(
    spec: StudySpec, columns: Columns, summary: dict[str, Any], out_dir: Path, figures: bool = True
) -> dict[str, Any]:
    """Write worst/*.yaml, figures/*.png and report.md; returns what was written."""
    worst = write_worst(spec, columns, out_dir)
    made: dict[str, str] = {}
    if figures and any(s == "ok" for s in columns["status"]):
        directory = out_dir / "figures"
        directory.mkdir(parents=True, exist_ok=True)
        histograms_figure(spec, columns, directory / "histograms.png")
        made["histograms"] = "figures/histograms.png"
        ranked: list[str] = []
        for g in summary["groups"]:
            for r in g["ranking"]:
                if r["rho_violation"] is not None and r["parameter"] not in ranked:
                    ranked.append(r["parameter"])
        # the two parameters with the largest |rho| over all groups
        best = sorted(
            ranked,
            key=lambda k: (
                -max(
                    abs(r["rho_violation"] or 0.0)
                    for g in summary["groups"]
                    for r in g["ranking"]
                    if r["parameter"] == k
                )
            ),
        )
        for key in best[:2]:
            name = f"violation_vs_{key.replace('.', '_')}.png"
            violation_figure(spec, columns, key, directory / name)
            made[f"violation vs {key}"] = f"figures/{name}"
        if worst:
            overall = max(worst, key=lambda w: (w["severity"] or -1.0, w["iae_bar_s"] or 0.0))
            i = list(columns["run"]).index(overall["run"])
            if worst_run_figure(spec, columns, i, directory / "worst_run.png") is not None:
                made["worst run"] = "figures/worst_run.png"
    (out_dir / "report.md").write_text(
        report_markdown(spec, summary, made, worst), encoding="utf-8"
    )
    return {"worst": worst, "figures": made}
