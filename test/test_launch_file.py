"""``launch/press.launch.py`` through ``launch.LaunchService``, as ``ros2 launch`` runs it.

``launch`` and ``launch_ros`` are not on PyPI: this test runs only where they are importable
(a ROS 2 installation, or the jazzy sources installed into the venv) and is skipped otherwise.
The package's executables are found through a scratch ament index pointing at the console
scripts next to the Python that runs the tests.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hydro_press_control.bag.run_reader import read_run
from hydro_press_control.profiles import load_profile
from hydro_press_control.simulation import simulate

launch = pytest.importorskip("launch")
pytest.importorskip("launch_ros")

REPO = Path(__file__).resolve().parents[1]


def test_namespaced_launch_records_a_run_equal_to_the_offline_simulator(
    ament_prefix, tmp_path
) -> None:
    from launch.actions import (
        EmitEvent,
        IncludeLaunchDescription,
        RegisterEventHandler,
        TimerAction,
    )
    from launch.event_handlers import OnProcessIO
    from launch.events import Shutdown
    from launch.launch_description_sources import PythonLaunchDescriptionSource

    bag = tmp_path / "bag"
    seen: list[str] = []

    def on_output(event):
        text = event.text.decode(errors="replace")
        seen.append(text)
        if "stop_time reached" in text:
            return [
                TimerAction(
                    period=1.0, actions=[EmitEvent(event=Shutdown(reason="stop_time reached"))]
                )
            ]
        return None

    description = launch.LaunchDescription(
        [
            IncludeLaunchDescription(
                PythonLaunchDescriptionSource(str(REPO / "launch" / "press.launch.py")),
                launch_arguments=[
                    ("namespace", "press9"),
                    ("case", "mild"),
                    ("stop_time", "1.0"),
                    ("record", str(bag)),
                    ("governor_mode", "smooth"),
                ],
            ),
            RegisterEventHandler(OnProcessIO(on_stdout=on_output, on_stderr=on_output)),
            TimerAction(period=240.0, actions=[EmitEvent(event=Shutdown(reason="deadline"))]),
        ]
    )
    service = launch.LaunchService(noninteractive=True)
    service.include_launch_description(description)
    assert service.run() == 0, "".join(seen)[-3000:]
    output = "".join(seen)
    assert "stop_time reached" in output, output[-3000:]
    assert "[press9.press_plant]" in output  # the nodes run in the namespace
    run = read_run(bag)
    assert run.metadata["namespace"] == "/press9"
    offline = simulate(load_profile("mild"), mode="smooth")
    n = run.pressure.size
    assert n == 1001
    np.testing.assert_allclose(run.pressure, offline.pressure[:n], rtol=1e-12, atol=1e-12)
