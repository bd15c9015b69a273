"""Helpers shared by the test modules (imported by them, not a test module; fixtures are in
conftest.py).

Runs and metrics: the keys of ``compute_metrics``, a small step run.  ROS helpers for the node
tests: what the nodes logged, an executor spun until a condition holds, a topic recorded into a
list, the lockstep probe and its comparison with the offline simulator, the actuator limits
check.  Bags: the loop's topics declared in a hand-written bag.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.spinning import make_executor
from hydro_press_control.parameters import ControllerParameters
from hydro_press_control.series import RunSeries

# the keys of compute_metrics' result (and ``wall_s``, only when given)
METRIC_KEYS = frozenset(
    {
        "rise_time_s",
        "settling_time_s",
        "overshoot_pct",
        "iae_bar_s",
        "iae_reference_bar_s",
        "steady_state_error_bar",
        "violations",
        "reference_total_variation_bar",
        "reference_intermediate_steps",
        "governor_step_ms",
        "late_commands",
        "stall_count",
        "stalled_time_s",
        "sim_s",
        "steps",
        "accepted_setpoint",
        "plateau_end_error_max_bar",
        "valve_power_loss",
        "bound_ratio",
        "bound_ratios",
    }
)

# the signals a lockstep run shares with simulate(), compared to 1e-12
LOCKSTEP_SIGNALS = ("pressure", "reference", "u_alpha", "u_v")


def small_run(n: int = 300) -> RunSeries:
    """``n`` steps of 1 ms: setpoint 10 -> 30 bar at step 100, tracked exactly, no commands."""
    t = np.arange(n) * 1e-3
    x = np.where(np.arange(n) >= 100, 3e6, 1e6)
    return RunSeries(
        ts=1e-3,
        t=t,
        setpoint=x,
        reference=x.copy(),
        pressure=x.copy(),
        u_alpha=np.zeros(n),
        u_v=np.zeros(n),
        limits=ControllerParameters.default().limits,
    )


class Log:
    """What the nodes logged on stderr so far (captured by pytest's ``capfd``)."""

    def __init__(self, capfd) -> None:
        self._capfd = capfd
        self.text = ""

    def has(self, fragment: str) -> bool:
        self.text += self._capfd.readouterr().err
        return fragment in self.text


class Spinner:
    """An executor over some nodes, spun until a condition holds."""

    def __init__(self, context, nodes: Iterable[Node]) -> None:
        self.nodes = list(nodes)
        self.executor = make_executor(context)
        for node in self.nodes:
            self.executor.add_node(node)

    def until(self, done: Callable[[], Any], timeout_s: float) -> bool:
        """Spin until ``done()`` is true or ``timeout_s`` [s] passed; returns ``done()``."""
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
        return bool(done())

    def destroy(self) -> None:
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()


def record(
    node: Node, msg_type: type, topic: str, decode: Callable[[bytes], Any], depth: int = 100
) -> list[Any]:
    """A list to which ``node`` appends ``decode(message)`` of every message on ``topic``."""
    received: list[Any] = []
    node.create_subscription(
        msg_type, topic, lambda data: received.append(decode(data)), depth, raw=True
    )
    return received


class Probe(Node):
    """Records the loop's topics by stamp, and how often each step's pressure arrived."""

    def __init__(self, context, **kwargs) -> None:
        super().__init__("probe", context=context, **kwargs)
        self.pressure: dict[int, float] = {}
        self.reference: dict[int, float] = {}
        self.command: dict[int, tuple[float, float]] = {}
        self.alpha: dict[int, float] = {}
        self.pressure_count: dict[int, int] = {}
        self.create_subscription(FluidPressure, topics.PRESSURE, self._on_pressure, 100, raw=True)
        self.create_subscription(
            FluidPressure, topics.PRESSURE_REFERENCE, self._on_reference, 100, raw=True
        )
        self.create_subscription(
            JointState, topics.ACTUATOR_COMMAND, self._on_command, 100, raw=True
        )
        self.create_subscription(JointState, topics.GOVERNOR_STATUS, self._on_status, 100, raw=True)

    def _on_pressure(self, data: bytes) -> None:
        stamp, value = messages.decode_pressure(data)
        self.pressure[stamp] = value
        self.pressure_count[stamp] = self.pressure_count.get(stamp, 0) + 1

    def _on_reference(self, data: bytes) -> None:
        stamp, value = messages.decode_pressure(data)
        self.reference[stamp] = value

    def _on_command(self, data: bytes) -> None:
        stamp, u_alpha, u_v = messages.decode_command(data)
        self.command[stamp] = (u_alpha, u_v)

    def _on_status(self, data: bytes) -> None:
        stamp, values, _vel = messages.decode_joints(data, topics.GOVERNOR_STATUS_NAMES)
        self.alpha[stamp] = values[0]

    def series(self, ts: float, duration: float) -> dict[str, np.ndarray]:
        """The recorded steps 0..n as arrays (every step must have been seen)."""
        n = round(duration / ts) + 1
        stamps = [topics.step_stamp_ns(k, ts) for k in range(n)]
        return {
            "pressure": np.array([self.pressure[s] for s in stamps]),
            "reference": np.array([self.reference[s] for s in stamps]),
            "u_alpha": np.array([self.command[s][0] for s in stamps]),
            "u_v": np.array([self.command[s][1] for s in stamps]),
            "alpha": np.array([self.alpha[s] for s in stamps]),
        }


def assert_equals_offline(got: dict[str, np.ndarray], offline, what: str) -> None:
    """``got`` (a :meth:`Probe.series`) equals the offline run to 1e-12 in every shared signal."""
    for name in LOCKSTEP_SIGNALS:
        np.testing.assert_allclose(
            got[name],
            getattr(offline, name),
            rtol=1e-12,
            atol=1e-12,
            err_msg=f"{what}: {name} differs from simulate()",
        )


def commands_within_limits(commands: Iterable[tuple[int, float, float]]) -> bool:
    """Every ``(stamp, u_alpha, u_v)`` is finite and inside the default magnitude limits (24)."""
    lim = ControllerParameters.default().limits
    return all(
        math.isfinite(ua)
        and math.isfinite(uv)
        and lim.u_alpha_min <= ua <= lim.u_alpha_max
        and lim.u_v_min <= uv <= lim.u_v_max
        for _stamp, ua, uv in commands
    )


# the topics read_run needs, as a recorder writes them: (name, message type)
LOOP_TOPICS = (
    (topics.PRESSURE, topics.FLUID_PRESSURE),
    (topics.PRESSURE_SETPOINT, topics.FLUID_PRESSURE),
    (topics.PRESSURE_REFERENCE, topics.FLUID_PRESSURE),
    (topics.ACTUATOR_COMMAND, topics.JOINT_STATE),
)


def add_loop_topics(bag, prefix: str = "") -> None:
    """Declare the loop's four topics (in namespace ``prefix``) in a ``BagWriter``."""
    for name, msgtype in LOOP_TOPICS:
        bag.add_topic(f"{prefix}/{name}", msgtype)
