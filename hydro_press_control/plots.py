"""The paper's figures from RunSeries: tracking (Figs 5, 7), reference (Fig 8), actuators (6, 9).

Every function takes a list of runs (one per governor, say) and overlays them, labelled by
``RunSeries.label``; the offline simulator and the bag analysis share them.  Figures are built
on :class:`matplotlib.figure.Figure` directly (Agg canvas, no pyplot state, no display needed).

Units: time [s], pressure [bar], swashplate angle [rad] and rate [rad/s], valve command [V] and
rate [V/s]; the constraint limits (24) are drawn as dashed lines.
"""

from __future__ import annotations

import os
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hydro_press_control.metrics import MetricsError, compute_metrics
from hydro_press_control.series import RunSeries

PA_PER_BAR = 1e5
_LIMIT_STYLE: dict[str, Any] = {"color": "0.35", "linestyle": "--", "linewidth": 0.9}
_SETPOINT_STYLE: dict[str, Any] = {"color": "black", "linestyle": ":", "linewidth": 1.2}

#: File names written by :func:`write_figures`.
FIGURE_FILES = {
    "tracking": "tracking.png",
    "reference": "reference.png",
    "actuators": "actuators.png",
    "overview": "overview.png",
}


class PlotError(ValueError):
    """Nothing to plot (no runs)."""


def _new_figure(rows: int, cols: int, height_per_row: float = 2.4) -> tuple[Figure, np.ndarray]:
    figure = Figure(figsize=(6.0 * cols, height_per_row * rows + 0.6), layout="constrained")
    FigureCanvasAgg(figure)
    axes = np.atleast_1d(figure.subplots(rows, cols, sharex=True, squeeze=False)).ravel()
    return figure, axes


def _labels(runs: Sequence[RunSeries]) -> list[str]:
    labels = []
    for i, run in enumerate(runs):
        label = run.label or str(run.metadata.get("governor_mode") or f"run {i + 1}")
        labels.append(label)
    return labels


#: Line styles by run: two runs that coincide still both show (a dash-dot line over a solid
#: one); plain dashes are the limits' (``_LIMIT_STYLE``).
_DASHES: tuple[Any, ...] = ("-", "-.", ":", (0, (8, 2, 2, 2, 2, 2)))


def _run_style(index: int, width: float) -> dict[str, Any]:
    """The line style of the ``index``-th run: its own dash pattern, earlier runs wider."""
    return {
        "linestyle": _DASHES[index % len(_DASHES)],
        "linewidth": width * (1.6 if index == 0 else 1.0),
    }


def _legend(axis: Axes) -> None:
    """The axis' legend outside the data, to the right (it never hides a trace)."""
    axis.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize="small")


def profile_title(name: str, description: str = "") -> str:
    """``name: description``, or the name alone when the profile has no description."""
    return f"{name}: {description}" if description else name


def runs_title(runs: Sequence[RunSeries]) -> str:
    """What a figure of ``runs`` shows: the profile and the design (control law, governors).

    From the runs' metadata (the simulator's ``profile``, the parameters a run or recording
    used); a recording without a profile is named by its source.
    """
    first = runs[0].metadata
    profile = first.get("profile")
    if isinstance(profile, dict) and profile.get("name"):
        what = profile_title(str(profile["name"]), str(profile.get("description") or ""))
    else:
        what = Path(str(first.get("source") or "run")).name
    laws = []
    for run in runs:
        parameters = run.metadata.get("parameter_values") or run.metadata.get("parameters") or {}
        controller = parameters.get("pressure_controller") if isinstance(parameters, dict) else None
        law = controller.get("control_law") if isinstance(controller, dict) else None
        if law and law not in laws:
            laws.append(str(law))
    files = [str(run.metadata["design"]) for run in runs if run.metadata.get("design")]
    design = f"{', '.join(dict.fromkeys(files))}: " if files else ""
    design += f"control law {', '.join(laws)}; " if laws else ""
    return f"{what}  ({design}governor {', '.join(_labels(runs))})"


def _titled(figure: Figure, runs: Sequence[RunSeries], title: str | None) -> Figure:
    """``title`` (default :func:`runs_title`) wrapped to the figure's width."""
    text = title if title is not None else runs_title(runs)
    width = max(40, round(figure.get_figwidth() * 11))  # characters of a medium font per line
    figure.suptitle("\n".join(textwrap.wrap(text, width)), fontsize="medium")
    return figure


def _check(runs: Sequence[RunSeries]) -> None:
    if not runs:
        raise PlotError("no runs to plot")


def _rate(run: RunSeries, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-step rate ``(u(k) - u(k-1)) / Ts`` at ``t[1:]``."""
    return run.t[1:], np.diff(np.asarray(values, dtype=np.float64)) / run.ts


def _limit_lines(axis: Axes, runs: Sequence[RunSeries], lower: str, upper: str) -> None:
    """Dashed lines at each distinct pair of limits among the runs."""
    drawn: set[tuple[float, float]] = set()
    for run in runs:
        pair = (float(getattr(run.limits, lower)), float(getattr(run.limits, upper)))
        if pair in drawn:
            continue
        drawn.add(pair)
        for value in pair:
            axis.axhline(value, **_LIMIT_STYLE)
    if drawn:
        axis.plot([], [], label="limits", **_LIMIT_STYLE)


def _setpoints(axis: Axes, runs: Sequence[RunSeries]) -> None:
    """The operator's setpoint, once per distinct setpoint signal."""
    shown: list[np.ndarray] = []
    for run in runs:
        x = np.asarray(run.setpoint, dtype=np.float64)
        if any(len(s) == len(x) and np.array_equal(s, x) for s in shown):
            continue
        shown.append(x)
        axis.plot(
            run.t,
            x / PA_PER_BAR,
            label="setpoint $x_d$" if len(shown) == 1 else None,
            **_SETPOINT_STYLE,
        )


def _with_setpoints(axis: Axes, runs: Sequence[RunSeries], signal: str, ylabel: str) -> None:
    """The pressure signal ``signal`` of each run and the setpoint [bar]."""
    _setpoints(axis, runs)
    for i, (run, label) in enumerate(zip(runs, _labels(runs), strict=True)):
        axis.plot(run.t, getattr(run, signal) / PA_PER_BAR, label=label, **_run_style(i, 1.1))
    axis.set_ylabel(ylabel)
    _legend(axis)


def draw_pressure(axis: Axes, runs: Sequence[RunSeries]) -> None:
    """Measured pressure P1 of each run and the setpoint [bar] (Figs 5a, 7a)."""
    _with_setpoints(axis, runs, "pressure", "pressure $P_1$ [bar]")


def draw_tracking_error(axis: Axes, runs: Sequence[RunSeries]) -> None:
    """Tracking error P1 - x_d of each run [bar] (Figs 5b, 7b)."""
    for i, (run, label) in enumerate(zip(runs, _labels(runs), strict=True)):
        error = (run.pressure - run.setpoint) / PA_PER_BAR
        axis.plot(run.t, error, label=label, **_run_style(i, 1.0))
    axis.axhline(0.0, color="0.6", linewidth=0.6)
    axis.set_ylabel("error $P_1 - x_d$ [bar]")
    _legend(axis)


def draw_reference(axis: Axes, runs: Sequence[RunSeries]) -> None:
    """Revised reference x_d^rev of each run and the setpoint [bar] (Fig 8)."""
    _with_setpoints(axis, runs, "reference", "reference $x_d^{rev}$ [bar]")


def draw_actuator(magnitude: Axes, rate: Axes, runs: Sequence[RunSeries], which: str) -> None:
    """Command and rate of the swashplate (``which="alpha"``) or valve (``"v"``) with limits."""
    unit, name = ("rad", "swashplate $u_\\alpha$") if which == "alpha" else ("V", "valve $u_v$")
    for i, (run, label) in enumerate(zip(runs, _labels(runs), strict=True)):
        values = run.u_alpha if which == "alpha" else run.u_v
        magnitude.plot(run.t, values, label=label, **_run_style(i, 1.0))
        rate.plot(*_rate(run, values), label=label, **_run_style(i, 0.8))
    _limit_lines(magnitude, runs, f"u_{which}_min", f"u_{which}_max")
    _limit_lines(rate, runs, f"du_{which}_min", f"du_{which}_max")
    magnitude.set_ylabel(f"{name} [{unit}]")
    rate.set_ylabel(f"rate [{unit}/s]")
    _legend(magnitude)


def _summary_line(run: RunSeries, label: str) -> str:
    try:
        m = compute_metrics(run)
    except MetricsError as err:
        return f"{label}: no metrics ({err})"

    def num(value: float | None, fmt: str) -> str:
        return "-" if value is None else format(value, fmt)

    worst = max(m["violations"].items(), key=lambda item: item[1]["max_ratio"] or 0.0)
    return (
        f"{label:<10} rise {num(m['rise_time_s'], '.3f')} s  overshoot "
        f"{num(m['overshoot_pct'], '.1f')} %  IAE {num(m['iae_bar_s'], '.2f')} bar s  "
        f"worst {worst[0]} {num(worst[1]['max_ratio'], '.2f')}x ({worst[1]['count']} steps)"
    )


def draw_summary(axis: Axes, runs: Sequence[RunSeries]) -> None:
    """Key metrics of each run as text (rise, overshoot, IAE, worst constraint ratio)."""
    axis.axis("off")
    lines = [_summary_line(run, label) for run, label in zip(runs, _labels(runs), strict=True)]
    axis.text(
        0.0,
        1.0,
        "\n".join(lines),
        family="monospace",
        fontsize="x-small",
        va="top",
        transform=axis.transAxes,
    )


def tracking_figure(runs: Sequence[RunSeries], title: str | None = None) -> Figure:
    """(a) pressure and setpoint, (b) tracking error: the paper's Figs 5 and 7.

    ``title`` defaults to :func:`runs_title` (the profile and the design), as in every figure.
    """
    _check(runs)
    figure, axes = _new_figure(2, 1)
    draw_pressure(axes[0], runs)
    draw_tracking_error(axes[1], runs)
    axes[-1].set_xlabel("time [s]")
    return _titled(figure, runs, title)


def reference_figure(runs: Sequence[RunSeries], title: str | None = None) -> Figure:
    """The revised reference of each governor: the paper's Fig 8."""
    _check(runs)
    figure, axes = _new_figure(1, 1, 3.2)
    draw_reference(axes[0], runs)
    axes[0].set_xlabel("time [s]")
    return _titled(figure, runs, title)


def actuators_figure(runs: Sequence[RunSeries], title: str | None = None) -> Figure:
    """Swashplate angle and rate, valve command and rate, with limits: Figs 6 and 9."""
    _check(runs)
    figure, axes = _new_figure(4, 1, 2.0)
    draw_actuator(axes[0], axes[1], runs, "alpha")
    draw_actuator(axes[2], axes[3], runs, "v")
    axes[-1].set_xlabel("time [s]")
    return _titled(figure, runs, title)


def overview_figure(runs: Sequence[RunSeries], title: str | None = None) -> Figure:
    """Everything on one page: pressure, error, reference; swashplate and valve with rates."""
    _check(runs)
    figure, axes = _new_figure(4, 2, 2.2)
    left, right = axes[0::2], axes[1::2]
    draw_pressure(left[0], runs)
    draw_tracking_error(left[1], runs)
    draw_reference(left[2], runs)
    left[2].tick_params(labelbottom=True)
    draw_summary(left[3], runs)
    draw_actuator(right[0], right[1], runs, "alpha")
    draw_actuator(right[2], right[3], runs, "v")
    for axis in (left[2], right[3]):
        axis.set_xlabel("time [s]")
    return _titled(figure, runs, title)


def save_figure(figure: Figure, path: str | os.PathLike[str], dpi: int = 130) -> Path:
    """Write ``figure`` to ``path`` (format from the suffix, e.g. .png, .pdf, .svg)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=dpi)
    return path


def save_overview(
    runs: Sequence[RunSeries], path: str | os.PathLike[str], title: str | None = None
) -> Path:
    """One overview figure of ``runs`` in one file (the simulator's ``--plot FILE.png``)."""
    return save_figure(overview_figure(runs, title), path)


def write_figures(
    runs: Sequence[RunSeries], directory: str | os.PathLike[str], prefix: str = ""
) -> list[Path]:
    """Write the tracking, reference, actuator and overview figures into ``directory``.

    Returns
    -------
    list of Path
        The files written (``<prefix>tracking.png`` etc., see :data:`FIGURE_FILES`).
    """
    directory = Path(directory)
    makers = {
        "tracking": tracking_figure,
        "reference": reference_figure,
        "actuators": actuators_figure,
        "overview": overview_figure,
    }
    return [
        save_figure(makers[key](runs), directory / f"{prefix}{name}")
        for key, name in FIGURE_FILES.items()
    ]


def bound_figure(
    replay: RunSeries, nominal_pressure: np.ndarray | None = None, title: str | None = None
) -> Figure:
    """The physical bound: pressure (replay, setpoint, nominal model) and both commands.

    ``nominal_pressure`` [Pa] is the nonlinear nominal model's pressure under the bound's
    commands (NaN where no plan ran); the commands are drawn with their magnitude limits (24).
    """
    figure, axes = _new_figure(3, 1, 2.2)
    _setpoints(axes[0], [replay])
    axes[0].plot(replay.t, replay.pressure / PA_PER_BAR, label="plant (replay)", linewidth=1.1)
    if nominal_pressure is not None:
        axes[0].plot(
            replay.t,
            np.asarray(nominal_pressure) / PA_PER_BAR,
            label="nominal model",
            linewidth=0.9,
            linestyle="--",
        )
    axes[0].set_ylabel("pressure $P_1$ [bar]")
    _legend(axes[0])
    for axis, which, unit, name in (
        (axes[1], "alpha", "rad", "swashplate $u_\\alpha$"),
        (axes[2], "v", "V", "valve $u_v$"),
    ):
        axis.plot(
            replay.t, replay.u_alpha if which == "alpha" else replay.u_v, linewidth=1.0, label=name
        )
        _limit_lines(axis, [replay], f"u_{which}_min", f"u_{which}_max")
        axis.set_ylabel(f"{name} [{unit}]")
        _legend(axis)
    axes[-1].set_xlabel("time [s]")
    if title:
        figure.suptitle(title)
    return figure
