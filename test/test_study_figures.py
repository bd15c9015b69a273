"""The study figures show every series: coinciding groups stay visible, legends beside the data."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hydro_press_control.study.report import violation_axes_figure
from hydro_press_control.study.run import CONSTRAINTS
from hydro_press_control.study.spec import parse_spec


def _spec(tmp_path: Path) -> Any:
    data = {
        "name": "figures",
        "samples": 16,
        "seed": 3,
        "profiles": ["mild", "violent"],
        "governors": ["smooth", "nominal"],
        "uncertainty": {"press_plant.pump_flow_gain": {"relative": 0.2}},
    }
    return parse_spec(data, tmp_path)


def _columns(spec: Any) -> dict[str, list[Any]]:
    """16 runs per group; every group violates nothing except (nominal, mild) at high gains."""
    rng = np.random.default_rng(0)
    columns: dict[str, list[Any]] = {"run": [], "governor": [], "profile": [], "status": []}
    key = "press_plant.pump_flow_gain"
    columns[key] = []
    for c in CONSTRAINTS:
        columns[f"violations.{c}.count"] = []
    run = 0
    for governor in spec.governors:
        for profile in spec.profiles:
            for gain in rng.uniform(0.0056, 0.0077, 16):
                columns["run"].append(run)
                columns["governor"].append(governor)
                columns["profile"].append(profile.name)
                columns["status"].append("ok")
                columns[key].append(float(gain))
                bad = governor == "nominal" and profile.name == "mild" and gain > 0.007
                for c in CONSTRAINTS:
                    columns[f"violations.{c}.count"].append(3 if bad else 0)
                run += 1
    return columns


def test_coinciding_groups_all_show_with_the_legend_outside(tmp_path: Path) -> None:
    spec = _spec(tmp_path)
    figure = violation_axes_figure(spec, _columns(spec), "press_plant.pump_flow_gain")
    axis = figure.axes[0]
    containers = list(axis.containers)
    lines = [container.lines[0] for container in containers]
    assert sorted(container.get_label() for container in containers) == [
        "nominal/mild",
        "nominal/violent",
        "smooth/mild",
        "smooth/violent",
    ]
    # three groups lie at 0 throughout: each has its own marker and dash pattern, and its own x
    styles = {(line.get_marker(), str(line.get_linestyle())) for line in lines}
    assert len(styles) == 4
    zero = [line for line in lines if not np.any(np.asarray(line.get_ydata()) > 0)]
    assert len(zero) == 3
    firsts = {float(np.asarray(line.get_xdata())[0]) for line in zero}
    assert len(firsts) == 3
    figure.canvas.draw()
    legend = axis.get_legend().get_window_extent()
    assert legend.x0 >= axis.get_window_extent().x1
    assert "study figures" in figure._suptitle.get_text()
