"""ConfiguredNode: a node of the package with its stack's clock and its declared parameters."""

from __future__ import annotations

import re
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, Generic, TypeVar

from rclpy.node import Node

from hydro_press_control.loop.scheduling import SchedulingRequest, apply_scheduling
from hydro_press_control.node_parameters import RealtimeNodeParameters
from hydro_press_control.nodes.ros_parameters import (
    DeclaredParameters,
    NodeConfig,
    parameter_files_in,
)
from hydro_press_control.parameters import ParameterSet

CoreT = TypeVar("CoreT", bound=ParameterSet)
OwnT = TypeVar("OwnT", bound=ParameterSet)

NS_PER_S = 1_000_000_000

#: Every node of the package reads and writes its own stack's clock: ``/clock`` is remapped to
#: the relative ``clock`` (``/clock`` in the root namespace, ``/press1/clock`` under
#: ``__ns:=/press1``), so that presses in different namespaces of one domain never follow each
#: other's simulated time.  A remap of ``/clock`` given on the command line wins.
CLOCK_REMAP = "/clock:=clock"
_CLOCK_RULE = re.compile(r"^(?:[^:=]+:)?(?:rostopic://)?/?clock:=")


def _remaps_clock(args: Iterable[str]) -> bool:
    return any(_CLOCK_RULE.match(arg) for arg in args)


def stack_clock(kwargs: dict[str, Any]) -> dict[str, Any]:
    """``Node`` keyword arguments with the node-local remap :data:`CLOCK_REMAP` added.

    Not added when the node's ``cli_args`` or the process's command line remap ``/clock``
    already (the user's rule then applies).
    """
    cli = list(kwargs.get("cli_args") or [])
    if _remaps_clock(cli) or _remaps_clock(sys.argv):
        return kwargs
    return {**kwargs, "cli_args": [*cli, "--ros-args", "-r", CLOCK_REMAP]}


class ConfiguredNode(Node, Generic[CoreT, OwnT]):
    """A node of the package: its stack's clock and its declared, validated parameters.

    Named after the core set's ``NODE_NAME``; ``/clock`` remapped by :func:`stack_clock`;
    :attr:`parameters` declares the core set and the node set in one
    :class:`~hydro_press_control.nodes.ros_parameters.DeclaredParameters`, and an accepted
    ``ros2 param set`` calls :meth:`_apply_parameters`.

    Parameters
    ----------
    core : type of ParameterSet
        The core set (``PlantParameters``, ...); a parameter file for the node gives all of it.
    own : type of ParameterSet
        The node set (``hydro_press_control.node_parameters``).
    parameter_files : sequence of path
        The ``--params-file`` files of the command line (unknown keys refused); files in
        ``cli_args`` are found by the node itself.
    validate : callable, optional
        ``validate(config)``: further checks of a candidate configuration.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``cli_args``, ``parameter_overrides``).

    Raises
    ------
    NodeStartupError
        If a parameter or parameter file is invalid.
    """

    def __init__(
        self,
        core: type[CoreT],
        own: type[OwnT],
        *,
        parameter_files: Sequence[Path] = (),
        validate: Callable[[NodeConfig[CoreT, OwnT]], None] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(core.NODE_NAME, **stack_clock(kwargs))
        files = [*parameter_files, *parameter_files_in(kwargs.get("cli_args") or [])]
        self.parameters = DeclaredParameters(
            self, core, own, self._apply_parameters, validate=validate, parameter_files=files
        )
        node = self.parameters.config.node
        if isinstance(node, RealtimeNodeParameters):
            self._apply_scheduling(SchedulingRequest.of(node))

    def _apply_scheduling(self, request: SchedulingRequest) -> None:
        """Real-time scheduling of this process (``thread_priority``, ...): log what took.

        What the system refuses is a warning, and the process keeps normal scheduling for it.
        """
        if request.empty:
            return
        result = apply_scheduling(request)
        logger = self.get_logger()
        for line in result.applied:
            logger.info(f"real-time scheduling: {line}")
        for line in result.refused:
            logger.warning(f"real-time scheduling: {line}")

    def _apply_parameters(self, config: NodeConfig[CoreT, OwnT], changed: frozenset[str]) -> None:
        """Take an accepted parameter change (``changed``: the names that changed)."""


def period_ns(period_s: float) -> int:
    """A period [s] in integer nanoseconds."""
    return round(period_s * NS_PER_S)
