"""Which nodes a run starts, with which parameter files and parameters.

One plan serves ``launch/press.launch.py`` (ROS 2 launch) and ``hydro-press-demo`` (plain OS
processes), so the demo starts the nodes exactly as the launch file does.  No rclpy, no launch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydro_press_control.parameters import (
    GOVERNOR_MODES,
    TIMING_MODES,
    ControllerParameters,
    GovernorParameters,
    ParameterError,
    PlantParameters,
    ProfileParameters,
    config_dir,
)

LOCKSTEP, REALTIME = TIMING_MODES


@dataclass(frozen=True)
class NodeLaunch:
    """One node of a run: its executable, parameter file and extra parameters."""

    executable: str
    params_file: Path | None = None
    parameters: dict[str, Any] = field(default_factory=dict)

    def ros_arguments(self) -> list[str]:
        """The node's ``--ros-args`` command line (``--params-file`` and ``-p name:=value``)."""
        args = ["--ros-args"]
        if self.params_file is not None:
            args += ["--params-file", str(self.params_file)]
        for name, value in self.parameters.items():
            args += ["-p", f"{name}:={_yaml_scalar(value)}"]
        return args


def _yaml_scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def press_nodes(
    *,
    case: str = "violent",
    governor_mode: str = "smooth",
    timing: str = LOCKSTEP,
    stop_time: float = 0.0,
    config: Path | None = None,
    recorder_output: Path | None = None,
    wait_for_subscribers: int = 2,
) -> list[NodeLaunch]:
    """The nodes of one run, in start order (the plant, the time source, last).

    Parameters
    ----------
    case : str
        The profile (``mild``, ``violent``, a file in ``config/profiles/``, or a YAML path).
    governor_mode : str
        ``smooth``, ``nominal``, ``lowpass`` or ``none``.
    timing : str
        ``lockstep`` or ``realtime``.
    stop_time : float
        Lockstep: the plant stops advancing at this simulated time [s] (0: never).
    config : Path, optional
        Directory of ``plant.yaml``, ``controller.yaml``, ``governor.yaml``, ``profile.yaml``
        (default: the package's ``config/``).
    recorder_output : Path, optional
        Also start ``bag_recorder`` writing this bag (first, so that it misses nothing).
    wait_for_subscribers : int
        The plant starts once ``pressure`` has this many subscribers (controller and governor;
        the recorder is added).  The profile waits for the governor and the recorder.
    """
    if governor_mode not in GOVERNOR_MODES:
        raise ParameterError(f"governor mode {governor_mode!r} is not one of "
                             f"{', '.join(GOVERNOR_MODES)}")
    if timing not in TIMING_MODES:
        raise ParameterError(f"timing {timing!r} is not one of {', '.join(TIMING_MODES)}")
    config = config or config_dir()
    lockstep = timing == LOCKSTEP
    controller_file = config / ControllerParameters.CONFIG_FILE
    profile_case = {"case": case} if not case.endswith((".yaml", ".yml")) else {
        "case": "file", "profile_file": case}
    recording = int(recorder_output is not None)
    nodes = []
    if recording:
        nodes.append(NodeLaunch("bag_recorder", None, {
            "output": str(recorder_output), "use_sim_time": lockstep}))
    nodes += [
        NodeLaunch("pressure_controller", controller_file, {"timing_mode": timing}),
        NodeLaunch("reference_governor", config / GovernorParameters.CONFIG_FILE, {
            "mode": governor_mode,
            "timing_mode": timing,
            "controller_parameters_file": str(controller_file),
            "wait_for_setpoint": lockstep,
        }),
        NodeLaunch("pressure_profile", config / ProfileParameters.CONFIG_FILE, {
            **profile_case,
            "use_sim_time": lockstep,
            "wait_for_subscribers": 1 + recording,
        }),
        NodeLaunch("press_plant", config / PlantParameters.CONFIG_FILE, {
            "mode": timing,
            "stop_time": stop_time if lockstep else 0.0,
            "wait_for_subscribers": wait_for_subscribers + recording,
        }),
    ]
    return nodes
