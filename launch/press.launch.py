"""Launch the press: controller, governor, setpoint profile and plant (optionally a recorder).

    ros2 launch hydro_press_control press.launch.py
    ros2 launch hydro_press_control press.launch.py governor_mode:=nominal case:=mild
    ros2 launch hydro_press_control press.launch.py mode:=realtime
    ros2 launch hydro_press_control press.launch.py stop_time:=3.0 record:=/tmp/run1
    ros2 launch hydro_press_control press.launch.py namespace:=press1   # several presses
    ros2 launch hydro_press_control press.launch.py params_file:=config/paper.yaml

The nodes, their parameter files (the package's ``config/*.yaml``) and parameters come from
:func:`hydro_press_control.nodes.launch_plan.press_nodes`, which ``hydro-press-demo`` uses too:
the demo starts exactly these processes.  ``config:=DIR`` takes the YAML files from DIR;
``params_file:=FILE`` adds a ROS parameters file (given after the package's, to each node it has
a section for); ``namespace:=NS`` puts every node (and its clock) under NS, so that several
presses share a domain; ``use_sim_time:=auto|true|false`` (auto: the profile and the recorder
follow the plant's clock in lockstep).  ``params_file`` is looked up in the working directory,
then in the package's share directory (so ``config/paper.yaml`` works from an install).

A bad argument (an unknown ``case``, ``stop_time:=abc``) stops the launch before any node
starts, naming the argument.  A node that exits with an error, or the plant, the controller or
the governor ending at all, shuts the whole launch down and says which node and why.
"""

import math
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from hydro_press_control.nodes.launch_plan import USE_SIM_TIME_CHOICES, press_nodes
from hydro_press_control.parameters import GOVERNOR_MODES, TIMING_MODES, ParameterError

#: Nodes that never end by themselves: their exit, with any status, ends the launch.
REQUIRED = ("press_plant", "pressure_controller", "reference_governor")

ARGUMENTS = (
    ("mode", "lockstep", f"timing: {' | '.join(TIMING_MODES)}"),
    ("governor_mode", "smooth", f"reference governor: {' | '.join(GOVERNOR_MODES)}"),
    ("case", "violent", "setpoint profile: mild, violent, a file of config/profiles, or a path"),
    (
        "stop_time",
        "0.0",
        "lockstep: the plant stops advancing at this simulated time [s] (0: never)",
    ),
    ("record", "", "bag directory to record into with bag_recorder (empty: no recording)"),
    (
        "config",
        "",
        "directory of plant.yaml, controller.yaml, governor.yaml, profile.yaml, nodes.yaml "
        "(empty: the package's config/)",
    ),
    (
        "params_file",
        "",
        "a further ROS parameters file (e.g. config/paper.yaml), given after "
        "the package's file to each node it has a section for",
    ),
    (
        "namespace",
        "",
        "namespace of every node and of its clock (several presses in one domain); empty: the root",
    ),
    (
        "use_sim_time",
        "auto",
        f"{' | '.join(USE_SIM_TIME_CHOICES)}: auto = the profile and the "
        "recorder follow the plant's clock in lockstep",
    ),
)


def _seconds(name: str, text: str) -> float:
    """A launch argument in seconds; the error names the argument."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0.0:
        raise ParameterError(f"launch argument {name}:={text!r} must be a number of seconds >= 0")
    return value


def _end_launch(executable: str):
    """``on_exit`` of a node: a failed node, or a required one ending, shuts the launch down."""

    def on_exit(event, context):
        if context.is_shutdown or (event.returncode == 0 and executable not in REQUIRED):
            return None
        why = (
            f"exited with status {event.returncode} (its error is above)"
            if event.returncode
            else "exited"
        )
        reason = f"{executable} {why}: the press cannot run without it"
        return [LogInfo(msg=f"shutting down: {reason}"), EmitEvent(event=Shutdown(reason=reason))]

    return on_exit


def _nodes(context, *_args, **_kwargs):
    value = {name: LaunchConfiguration(name).perform(context) for name, _d, _h in ARGUMENTS}
    plan = press_nodes(
        case=value["case"],
        governor_mode=value["governor_mode"],
        timing=value["mode"],
        stop_time=_seconds("stop_time", value["stop_time"]),
        config=Path(value["config"]) if value["config"] else None,
        recorder_output=Path(value["record"]) if value["record"] else None,
        namespace=value["namespace"],
        use_sim_time=value["use_sim_time"],
        params_file=Path(value["params_file"]) if value["params_file"] else None,
    )
    return [
        Node(
            package="hydro_press_control",
            executable=node.executable,
            name=node.executable,
            namespace=node.namespace,
            output="screen",
            emulate_tty=True,
            parameters=[str(path) for path in node.params_files] + [node.parameters],
            on_exit=_end_launch(node.executable),
        )
        for node in plan
    ]


def generate_launch_description() -> LaunchDescription:
    """The launch description: the arguments, then the nodes of the plan."""
    return LaunchDescription(
        [
            DeclareLaunchArgument(name, default_value=default, description=help_text)
            for name, default, help_text in ARGUMENTS
        ]
        + [OpaqueFunction(function=_nodes)]
    )
