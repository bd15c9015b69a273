"""Launch the press: controller, governor, setpoint profile and plant (optionally a recorder).

    ros2 launch hydro_press_control press.launch.py
    ros2 launch hydro_press_control press.launch.py governor_mode:=nominal case:=mild
    ros2 launch hydro_press_control press.launch.py mode:=realtime
    ros2 launch hydro_press_control press.launch.py stop_time:=3.0 record:=/tmp/run1

The nodes, their parameter files (the package's ``config/*.yaml``) and parameters come from
:func:`hydro_press_control.nodes.launch_plan.press_nodes`, which ``hydro-press-demo`` uses too:
the demo starts exactly these processes.  ``config:=DIR`` takes the four YAML files from DIR.
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from hydro_press_control.nodes.launch_plan import press_nodes
from hydro_press_control.parameters import GOVERNOR_MODES, TIMING_MODES

ARGUMENTS = (
    ("mode", "lockstep", f"timing: {' | '.join(TIMING_MODES)}"),
    ("governor_mode", "smooth", f"reference governor: {' | '.join(GOVERNOR_MODES)}"),
    ("case", "violent", "setpoint profile: mild, violent, a file of config/profiles, or a path"),
    ("stop_time", "0.0", "lockstep: the plant stops advancing at this simulated time [s] "
                         "(0: never)"),
    ("record", "", "bag directory to record into with bag_recorder (empty: no recording)"),
    ("config", "", "directory of plant.yaml, controller.yaml, governor.yaml, profile.yaml "
                   "(empty: the package's config/)"),
)


def _nodes(context, *_args, **_kwargs):
    value = {name: LaunchConfiguration(name).perform(context) for name, _d, _h in ARGUMENTS}
    plan = press_nodes(
        case=value["case"],
        governor_mode=value["governor_mode"],
        timing=value["mode"],
        stop_time=float(value["stop_time"]),
        config=Path(value["config"]) if value["config"] else None,
        recorder_output=Path(value["record"]) if value["record"] else None,
    )
    return [
        Node(
            package="hydro_press_control",
            executable=node.executable,
            name=node.executable,
            output="screen",
            emulate_tty=True,
            parameters=([str(node.params_file)] if node.params_file else []) + [node.parameters],
        )
        for node in plan
    ]


def generate_launch_description() -> LaunchDescription:
    """The launch description: the arguments, then the nodes of the plan."""
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=help_text)
         for name, default, help_text in ARGUMENTS]
        + [OpaqueFunction(function=_nodes)]
    )
