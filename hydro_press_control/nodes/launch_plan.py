"""Which nodes a run starts, with which parameter files and parameters.

One plan serves ``launch/press.launch.py`` (ROS 2 launch) and ``hydro-press-demo`` (plain OS
processes), so the demo starts the nodes exactly as the launch file does.  No rclpy, no launch.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from hydro_press_control.node_parameters import NODES_CONFIG_FILE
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
from hydro_press_control.profiles import load_profile
from hydro_press_control.ros_yaml import check_structure, sections_for

LOCKSTEP, REALTIME = TIMING_MODES


#: The values of ``use_sim_time``: ``auto`` gives it to the nodes that follow the plant's clock
#: in lockstep (profile, recorder), the others set it on every node but the plant (the clock).
USE_SIM_TIME_CHOICES = ("auto", "true", "false")


@dataclass(frozen=True)
class NodeLaunch:
    """One node of a run: its executable, parameter files, extra parameters and namespace."""

    executable: str
    params_file: Path | None = None
    parameters: dict[str, Any] = field(default_factory=dict)
    namespace: str = ""
    extra_params_files: tuple[Path, ...] = ()

    @property
    def params_files(self) -> list[Path]:
        """Every parameter file of the node, in order (later ones override earlier ones)."""
        first = [self.params_file] if self.params_file is not None else []
        return first + list(self.extra_params_files)

    @property
    def fully_qualified_name(self) -> str:
        """The node's full name (``/press1/press_plant``)."""
        return (
            f"{self.namespace.rstrip('/')}/{self.executable}"
            if self.namespace
            else (f"/{self.executable}")
        )

    def ros_arguments(self) -> list[str]:
        """The node's ``--ros-args`` command line (``-r __ns:=``, ``--params-file``, ``-p``)."""
        args = ["--ros-args"]
        if self.namespace:
            args += ["-r", f"__ns:={self.namespace}"]
        for path in self.params_files:
            args += ["--params-file", str(path)]
        for name, value in self.parameters.items():
            args += ["-p", f"{name}:={_yaml_scalar(value)}"]
        return args


def normalise_namespace(namespace: str) -> str:
    """``press1``, ``/press1/`` -> ``/press1``; empty or ``/`` -> ``""`` (the root).

    Raises
    ------
    ParameterError
        If a token is not a valid ROS name token (letters, digits, underscores, not starting
        with a digit).
    """
    tokens = [t for t in namespace.strip().split("/") if t]
    for token in tokens:
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", token):
            raise ParameterError(
                f"namespace {namespace!r}: {token!r} is not a valid name "
                "token (letters, digits, underscores; no leading digit)"
            )
    return "/" + "/".join(tokens) if tokens else ""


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
    namespace: str = "",
    use_sim_time: str = "auto",
    params_file: Path | None = None,
) -> list[NodeLaunch]:
    """The nodes of one run, in start order (the plant, the time source, last).

    Parameters
    ----------
    case : str
        The profile (``mild``, ``violent``, a file in ``config/profiles/``, or a YAML path).
    governor_mode : str
        A name of ``registries.GOVERNOR_MODES``.
    timing : str
        A name of ``registries.TIMING_MODES``.
    stop_time : float
        Lockstep: the plant stops advancing at this simulated time [s] (0: never).
    config : Path, optional
        Directory of ``plant.yaml``, ``controller.yaml``, ``governor.yaml``, ``profile.yaml``
        and ``nodes.yaml`` (the node parameters; when absent, the package's values apply)
        (default: the package's ``config/``).
    recorder_output : Path, optional
        Also start ``bag_recorder`` writing this bag (first, so that it misses nothing).
    wait_for_subscribers : int
        The plant starts once ``pressure`` has this many subscribers (controller and governor;
        the recorder is added).  The profile waits for the governor and the recorder.
    namespace : str
        Namespace of every node (several presses in one domain; each then has its own topics
        and clock).  Empty: the root.
    use_sim_time : str
        ``auto`` (lockstep: profile and recorder follow the plant's clock), ``true`` or
        ``false`` (every node but the plant).
    params_file : Path, optional
        A further ROS parameters file (e.g. ``config/paper.yaml``) given, after the package's
        file, to each node it has a section for (matched as rcl matches them).

    Raises
    ------
    ParameterError
        If a choice or the profile ``case`` is unknown, the namespace invalid, or
        ``params_file`` missing (see :func:`resolve_params_file`), unreadable or without a
        section for any node of the run.
    """
    GOVERNOR_MODES.check(governor_mode, "governor mode")
    TIMING_MODES.check(timing, "timing")
    if use_sim_time not in USE_SIM_TIME_CHOICES:
        raise ParameterError(
            f"use_sim_time {use_sim_time!r} is not one of {', '.join(USE_SIM_TIME_CHOICES)}"
        )
    namespace = normalise_namespace(namespace)
    config = config or config_dir()
    load_profile(case)  # an unknown case is named here, before any node starts
    lockstep = timing == LOCKSTEP
    controller_file = config / ControllerParameters.CONFIG_FILE
    profile_case = (
        {"case": case}
        if not case.endswith((".yaml", ".yml"))
        else {"case": "file", "profile_file": case}
    )
    recording = int(recorder_output is not None)
    nodes = []
    if recording:
        nodes.append(
            NodeLaunch(
                "bag_recorder", None, {"output": str(recorder_output), "use_sim_time": lockstep}
            )
        )
    nodes += [
        NodeLaunch("pressure_controller", controller_file, {"timing_mode": timing}),
        NodeLaunch(
            "reference_governor",
            config / GovernorParameters.CONFIG_FILE,
            {
                "mode": governor_mode,
                "timing_mode": timing,
                "controller_parameters_file": str(controller_file),
                "wait_for_setpoint": lockstep,
            },
        ),
        NodeLaunch(
            "pressure_profile",
            config / ProfileParameters.CONFIG_FILE,
            {
                **profile_case,
                "use_sim_time": lockstep,
                "wait_for_subscribers": 1 + recording,
            },
        ),
        NodeLaunch(
            "press_plant",
            config / PlantParameters.CONFIG_FILE,
            {
                "timing_mode": timing,
                "stop_time": stop_time if lockstep else 0.0,
                "wait_for_subscribers": wait_for_subscribers + recording,
            },
        ),
    ]
    if use_sim_time != "auto":
        for node in nodes:
            if node.executable != "press_plant":
                node.parameters["use_sim_time"] = use_sim_time == "true"
    node_values = config / NODES_CONFIG_FILE  # the node sets' values (absent: the package's)
    if node_values.is_file():
        nodes = [
            node
            if node.executable == "bag_recorder"
            else replace(node, extra_params_files=(*node.extra_params_files, node_values))
            for node in nodes
        ]
    nodes = [replace(node, namespace=namespace) for node in nodes]
    if params_file is not None:
        nodes = _with_params_file(nodes, resolve_params_file(params_file))
    return nodes


def resolve_params_file(path: str | Path) -> Path:
    """``path`` as given if it exists, else relative to the package's share directory.

    So ``params_file:=config/paper.yaml`` works from the source tree and from an install
    (``share/hydro_press_control/config/paper.yaml``) alike.

    Raises
    ------
    ParameterError
        Naming both places looked at.
    """
    given = Path(path)
    if given.is_file():
        return given
    share = config_dir().parent
    candidates = [share / given] + ([config_dir() / given] if len(given.parts) == 1 else [])
    for candidate in candidates:
        if not given.is_absolute() and candidate.is_file():
            return candidate
    raise ParameterError(
        f"params_file {path}: no such file (looked in the working directory and in {share})"
    )


def _with_params_file(nodes: list[NodeLaunch], path: Path) -> list[NodeLaunch]:
    """Give ``path`` to the nodes it has a section for (as rcl matches them)."""
    sections = check_structure(path)
    out = []
    for node in nodes:
        matched = [
            s
            for s in sections_for(sections, node.fully_qualified_name)
            if s.base_name == node.executable or s.wildcard
        ]
        if matched:
            node = replace(node, extra_params_files=(*node.extra_params_files, path))
        out.append(node)
    if all(n.extra_params_files == o.extra_params_files for n, o in zip(out, nodes, strict=True)):
        found = ", ".join(s.key for s in sections)
        hint = (
            (
                "; rcl reads 'name:' as '/name', in the root namespace only: key the sections "
                "'/**/name' to reach the nodes in any namespace"
            )
            if any(n.namespace for n in nodes)
            else ""
        )
        raise ParameterError(
            f"params_file {path} has no section for any node of the run "
            f"({', '.join(n.fully_qualified_name for n in nodes)}; found: "
            f"{found}){hint}"
        )
    return out
