"""``--help`` on every node executable: usage and parameters, exit 0, nothing started or written."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hydro_press_control.nodes.usage import help_requested, summary_of, usage_text

REPO = Path(__file__).resolve().parents[1]
NODES = ("press_plant", "pressure_controller", "reference_governor", "pressure_profile")


@pytest.mark.parametrize("name", [*NODES, "bag_recorder"])
def test_help_prints_usage_and_parameters_and_starts_nothing(name: str, tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    run = subprocess.run(
        [sys.executable, "-m", f"hydro_press_control.nodes.{name}", "--help"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith(f"usage: {name} [-h] [--ros-args"), run.stdout
    assert "diagnostic_period [s] = " in run.stdout
    assert list(tmp_path.iterdir()) == []  # no bag, no log directory
    assert run.stderr == ""


def test_help_is_read_outside_ros_arguments_only() -> None:
    assert help_requested(["--help"])
    assert help_requested(["--ros-args", "-p", "k1:=3.0", "--", "-h"])
    assert not help_requested(["--ros-args", "-r", "__node:=x"])
    assert not help_requested([])


def test_usage_lists_the_core_parameters_with_unit_default_and_range() -> None:
    text = usage_text("pressure_controller", "The controller.")
    assert "  k1 [1/s] = " in text
    assert "model (ControllerParameters):" in text
    assert "node parameters (ControllerNodeParameters):" in text


def test_summary_is_the_module_docstrings_first_paragraph() -> None:
    doc = "``press_plant``: the simulated press as a ``ROS 2`` node.\n\nMore text."
    assert summary_of("press_plant", doc) == "The simulated press as a ROS 2 node."
