"""The press's nodes in one process: plant, controller, governor (and profile), one executor.

The same nodes as the separate executables, started from the same plan
(:func:`~hydro_press_control.nodes.launch_plan.press_nodes`: parameter files, parameters,
namespace) as the launch file and the demo, on one rclpy context and one EventsExecutor: the
fastest way to run the loop through real ROS topics (the benchmarks and the node tests use it).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter

from hydro_press_control.nodes.launch_plan import LOCKSTEP, NodeLaunch, press_nodes
from hydro_press_control.nodes.press_plant import PressPlantNode
from hydro_press_control.nodes.pressure_controller import PressureControllerNode
from hydro_press_control.nodes.pressure_profile import PressureProfileNode
from hydro_press_control.nodes.reference_governor import ReferenceGovernorNode
from hydro_press_control.nodes.spinning import make_executor


def overrides(values: Mapping[str, Any]) -> list[Parameter]:
    """``parameter_overrides`` for a node from a name -> value mapping."""
    return [Parameter(name, value=value) for name, value in values.items()]


@dataclass
class InProcessSystem:
    """Nodes spun together by one executor (see :func:`start_system`)."""

    context: Context
    executor: Executor
    plant: PressPlantNode
    controller: PressureControllerNode
    governor: ReferenceGovernorNode
    profile: PressureProfileNode | None = None
    extra: list[Node] = field(default_factory=list)

    @property
    def nodes(self) -> list[Node]:
        """Every node of the system."""
        core: list[Node] = [self.plant, self.controller, self.governor]
        return core + ([self.profile] if self.profile else []) + self.extra

    def add(self, node: Node) -> None:
        """Spin ``node`` with the system (a test's probe, a user's publisher)."""
        self.extra.append(node)
        self.executor.add_node(node)

    def replace(
        self, role: str, node_class: Callable[..., Node], values: Mapping[str, Any]
    ) -> Node:
        """Replace the ``role`` node (``plant``, ``controller``, ``governor``) by a new one.

        The old node is destroyed; the new ``node_class`` gets the parameters ``values`` and is
        spun with the system (a restarted or upgraded node in a running loop).
        """
        if role not in ("plant", "controller", "governor"):
            raise ValueError(f"role {role!r}: choose 'plant', 'controller' or 'governor'")
        old = getattr(self, role)
        self.executor.remove_node(old)
        old.destroy_node()
        new = node_class(context=self.context, parameter_overrides=overrides(values))
        setattr(self, role, new)
        self.executor.add_node(new)
        return new

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Spin until ``done()`` is true or ``timeout_s`` [s] passed; returns ``done()``."""
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
        return done()

    def run_until_stopped(self, timeout_s: float) -> bool:
        """Spin until the plant reached its ``stop_time`` (lockstep); True if it did."""
        self.executor.spin_until_future_complete(self.plant.stop_reached, timeout_sec=timeout_s)
        return self.plant.stopped

    def destroy(self) -> None:
        """Destroy the nodes and the executor (the context stays up)."""
        spun = set(self.executor.get_nodes())
        for node in self.nodes:
            if node in spun:
                self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()


def node_arguments(
    context: Context, launch: NodeLaunch, values: Mapping[str, Any] | None
) -> dict[str, Any]:
    """``Node`` keyword arguments for ``launch`` in this process: its command line, ``values``.

    The command line is the one the launch file and the demo give the executable (namespace,
    parameter files, parameters); ``values`` override it.
    """
    return {
        "context": context,
        "cli_args": launch.ros_arguments(),
        "parameter_overrides": overrides(dict(values or {})),
    }


def start_system(
    context: Context,
    *,
    governor_mode: str = "smooth",
    case: str | None = "violent",
    stop_time: float = 0.0,
    plant: Mapping[str, Any] | None = None,
    controller: Mapping[str, Any] | None = None,
    governor: Mapping[str, Any] | None = None,
    profile: Mapping[str, Any] | None = None,
    executor: Executor | None = None,
    extra: Sequence[Node] = (),
    namespace: str | None = None,
    timing: str = LOCKSTEP,
) -> InProcessSystem:
    """Create plant, controller, governor and (with ``case``) the profile publisher.

    The nodes, parameter files and parameters are those of the launch file
    (:func:`~hydro_press_control.nodes.launch_plan.press_nodes`); the mappings below override
    them.

    Parameters
    ----------
    context : Context
        An initialised rclpy context.
    governor_mode : str
        The governor's ``mode``.
    case : str or None
        The profile's ``case`` (``mild``, ``violent``, ...); None: no profile node (the
        governor then holds the pressure until someone publishes a setpoint).
    stop_time : float
        The plant's ``stop_time`` [s] (0: run on).
    plant, controller, governor, profile : mapping, optional
        More parameter overrides per node.
    executor : Executor, optional
        Default: the nodes' EventsExecutor.
    extra : sequence of Node
        Further nodes to spin (created on ``context``).
    namespace : str, optional
        Namespace of the nodes (several presses in one domain: each namespace has its own
        topics and its own ``clock``).
    timing : str
        ``lockstep`` or ``realtime`` (every node's timing, as launch's ``mode:=``).
    """
    executor = executor or make_executor(context)
    plan = {
        launch.executable: launch
        for launch in press_nodes(
            case=case or "violent",
            governor_mode=governor_mode,
            timing=timing,
            stop_time=stop_time,
            namespace=namespace or "",
        )
    }
    if case is None:  # no profile: the governor holds the pressure until a setpoint comes
        del plan["pressure_profile"]
        plan["reference_governor"].parameters["wait_for_setpoint"] = False
    system = InProcessSystem(
        context=context,
        executor=executor,
        plant=PressPlantNode(**node_arguments(context, plan["press_plant"], plant)),
        controller=PressureControllerNode(
            **node_arguments(context, plan["pressure_controller"], controller)
        ),
        governor=ReferenceGovernorNode(
            **node_arguments(context, plan["reference_governor"], governor)
        ),
        profile=None
        if case is None
        else PressureProfileNode(**node_arguments(context, plan["pressure_profile"], profile)),
    )
    for node in system.nodes:
        executor.add_node(node)
    for node in extra:
        system.add(node)
    return system
