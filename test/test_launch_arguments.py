"""Launch arguments checked before any node starts; a failed node ends the launch.

The plan's checks run everywhere; the launch-file cases need ``launch`` and ``launch_ros``
(a ROS 2 installation, or the jazzy sources in the venv) and are skipped without them.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hydro_press_control.nodes.launch_plan import press_nodes, resolve_params_file
from hydro_press_control.parameters import ParameterError, config_dir

REPO = Path(__file__).resolve().parents[1]


def test_params_file_is_found_in_the_package_share_outside_the_source_tree(
    tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert resolve_params_file("config/paper.yaml") == config_dir() / "paper.yaml"
    assert resolve_params_file("paper.yaml") == config_dir() / "paper.yaml"
    with pytest.raises(ParameterError, match=r"params_file nowhere/x.yaml: no such file"):
        resolve_params_file("nowhere/x.yaml")
    mine = tmp_path / "config" / "paper.yaml"  # the working directory's file comes first
    mine.parent.mkdir()
    mine.write_text("/**/pressure_controller:\n  ros__parameters:\n    k1: 300.0\n")
    assert resolve_params_file("config/paper.yaml") == Path("config/paper.yaml")


def test_an_unknown_case_is_named_before_any_node_starts() -> None:
    with pytest.raises(ParameterError, match=r"unknown profile 'Mild' \(built-in: .*mild"):
        press_nodes(case="Mild")


def _launch(arguments: list[tuple[str, str]], seen: list[str]) -> int:
    launch = pytest.importorskip("launch")
    pytest.importorskip("launch_ros")
    from launch.actions import (
        EmitEvent,
        IncludeLaunchDescription,
        RegisterEventHandler,
        TimerAction,
    )
    from launch.event_handlers import OnProcessIO
    from launch.events import Shutdown
    from launch.launch_description_sources import PythonLaunchDescriptionSource

    def on_output(event):
        seen.append(event.text.decode(errors="replace"))

    description = launch.LaunchDescription(
        [
            IncludeLaunchDescription(
                PythonLaunchDescriptionSource(str(REPO / "launch" / "press.launch.py")),
                launch_arguments=arguments,
            ),
            RegisterEventHandler(OnProcessIO(on_stdout=on_output, on_stderr=on_output)),
            TimerAction(period=240.0, actions=[EmitEvent(event=Shutdown(reason="deadline"))]),
        ]
    )
    service = launch.LaunchService(noninteractive=True)
    service.include_launch_description(description)
    return service.run()


def _logged(capfd, caplog) -> str:
    """What launch logged: to pytest's log capture, or to stdout once it set up its own."""
    out, err = capfd.readouterr()
    return out + err + caplog.text


def test_a_bad_stop_time_names_the_argument(ament_prefix, capfd, caplog) -> None:
    seen: list[str] = []
    assert _launch([("stop_time", "abc")], seen) != 0
    text = _logged(capfd, caplog)
    assert "launch argument stop_time:='abc' must be a number of seconds" in text
    assert not seen  # no node started


def test_a_node_that_fails_shuts_the_launch_down_and_says_which(
    ament_prefix, tmp_path, capfd, caplog
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**/pressure_controller:\n  ros__parameters:\n    k1: -1.0\n")
    seen: list[str] = []
    _launch([("params_file", str(bad)), ("namespace", f"p{os.getpid()}")], seen)
    text = "".join(seen) + _logged(capfd, caplog)
    assert "'k1'" in text
    assert "shutting down: pressure_controller exited with status 2" in text
    assert "deadline" not in text
