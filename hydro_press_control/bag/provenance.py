"""What a recording says about its run: recorded parameters, constraint limits, governor mode.

Every node publishes its effective parameters as ROS-format YAML text
(``node_name: ros__parameters: {...}``) on ``~/effective_parameters``; a recording keeps them.
The analysis takes the constraint limits (24) from the controller's recorded parameters when no
parameters file is given, and the package defaults otherwise, and says which it used.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hydro_press_control import topics
from hydro_press_control.bag.errors import BagError
from hydro_press_control.parameters import (
    ControllerParameters,
    ParameterError,
)
from hydro_press_control.records import ConstraintLimits
from hydro_press_control.ros_yaml import parse_node_parameters

#: Suffix of the parameter topics (``/<node>/effective_parameters``).
EFFECTIVE_PARAMETERS_SUFFIX = topics.EFFECTIVE_PARAMETERS_SUFFIX


@dataclass(frozen=True)
class LimitsChoice:
    """Constraint limits and where they came from (``"file <path>"``, ``"bag parameters"``...)."""

    limits: ConstraintLimits
    source: str
    ts: float | None = None


def parse_parameters_yaml(text: str, where: str = "parameters") -> tuple[str, dict[str, Any]]:
    """One recorded node's parameter set (:func:`.ros_yaml.parse_node_parameters`).

    Raises
    ------
    BagError
        If the text is not YAML of the form ``node: ros__parameters: {...}`` with one node.
    """
    try:
        return parse_node_parameters(text, where)
    except ParameterError as err:
        raise BagError(str(err)) from err


def node_of_parameter_topic(topic: str) -> str | None:
    """``/ns/press_plant/effective_parameters`` -> ``press_plant``; None for other topics."""
    if not topic.endswith(EFFECTIVE_PARAMETERS_SUFFIX):
        return None
    head = topic[: -len(EFFECTIVE_PARAMETERS_SUFFIX)].rstrip("/")
    return head.rsplit("/", 1)[-1] or None


def controller_parameters_from(values: Mapping[str, Any], where: str) -> ControllerParameters:
    """Validated controller parameters from recorded values (unknown names ignored).

    Values missing from ``values`` take the package defaults.

    Raises
    ------
    BagError
        If a recorded value is invalid (the message names it).
    """
    known = ControllerParameters.specs()
    subset = {k: v for k, v in values.items() if k in known}
    try:
        return ControllerParameters.from_dict(subset, base=ControllerParameters.default())
    except ParameterError as err:
        raise BagError(f"{where}: invalid recorded controller parameters: {err}") from err


def governor_mode_from(values: Mapping[str, Any]) -> str | None:
    """The governor mode among recorded ``reference_governor`` parameters (None if absent)."""
    mode = values.get("mode")
    return str(mode) if mode is not None else None


def limits_from_file(path: str | os.PathLike[str]) -> LimitsChoice:
    """Limits from the ``pressure_controller`` section of a ROS parameters file.

    The file may give only some values; the others take the package defaults.

    Raises
    ------
    BagError
        If the file is unreadable or its values are invalid.
    """
    try:
        params = ControllerParameters.from_file(path, base=ControllerParameters.default())
    except ParameterError as err:
        raise BagError(f"--params: {err}") from err
    return LimitsChoice(params.limits, f"file {os.fspath(path)}", params.Ts)


def default_limits() -> LimitsChoice:
    """The package's default limits (``config/controller.yaml``)."""
    params = ControllerParameters.default()
    return LimitsChoice(params.limits, "package defaults", params.Ts)
