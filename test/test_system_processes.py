"""The three nodes as separate OS processes over DDS, started as ``hydro-press-demo`` starts them.

The test drives them as a user would: one setpoint on ``pressure_setpoint`` (a typed message
with default QoS, as ``ros2 topic pub`` sends it), then watches ``pressure`` and
``actuator_command``.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.cli.demo import NodeProcesses, isolated_environment
from hydro_press_control.nodes.launch_plan import press_nodes
from hydro_press_control.nodes.spinning import make_executor
from hydro_press_control.parameters import ControllerParameters


class Operator(Node):
    def __init__(self, context) -> None:
        super().__init__("operator", context=context)
        self.setpoint = self.create_publisher(FluidPressure, topics.PRESSURE_SETPOINT, 10)
        self.pressure: dict[int, float] = {}
        self.commands: dict[int, tuple[float, float]] = {}
        self.create_subscription(FluidPressure, topics.PRESSURE, self._on_pressure, 1000)
        self.create_subscription(JointState, topics.ACTUATOR_COMMAND, self._on_command, 1000)

    def _on_pressure(self, msg: FluidPressure) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self.pressure[stamp] = msg.fluid_pressure

    def _on_command(self, msg: JointState) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        command = dict(zip(msg.name, msg.position, strict=True))
        self.commands[stamp] = (command["swashplate"], command["valve"])


@pytest.mark.parametrize("timing", ["lockstep", "realtime"])
def test_three_processes_follow_a_users_setpoint(
    ros_context, ros_domain_id, tmp_path, timing
) -> None:
    plan = {n.executable: n for n in press_nodes(governor_mode="smooth", timing=timing)}
    processes = NodeProcesses(isolated_environment(ros_domain_id), tmp_path / "logs")
    executor = make_executor(ros_context)
    operator = Operator(ros_context)
    executor.add_node(operator)

    def spin_until(done, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not done():
            processes.check_alive()
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            executor.spin_once(timeout_sec=0.05)

    try:
        for name in ("pressure_controller", "reference_governor", "press_plant"):
            processes.start(plan[name])
        spin_until(lambda: operator.setpoint.get_subscription_count() > 0, 60.0, "the governor")
        spin_until(lambda: len(operator.pressure) > 0, 60.0, "the plant")
        msg = FluidPressure()
        msg.fluid_pressure = 3.0e6  # 30 bar
        operator.setpoint.publish(msg)
        spin_until(
            lambda: (
                abs(operator.pressure[max(operator.pressure)] - 3.0e6) < 0.3e5
                and len(operator.commands) > 1500
            ),
            120.0,
            "the pressure to reach 30 bar",
        )
    finally:
        codes = processes.stop()
        operator.destroy_node()
        executor.shutdown()
    assert codes == {"press_plant": 0, "reference_governor": 0, "pressure_controller": 0}, {
        name: processes.log_tail(name) for name in codes
    }

    params = ControllerParameters.default()
    lim = params.limits
    stamps = sorted(operator.commands)
    u = np.array([operator.commands[s] for s in stamps])
    assert np.all(np.isfinite(u))
    assert np.all((lim.u_alpha_min <= u[:, 0]) & (u[:, 0] <= lim.u_alpha_max))
    assert np.all((lim.u_v_min <= u[:, 1]) & (u[:, 1] <= lim.u_v_max))
    if timing == "lockstep":  # every step is there: the rate limits (25) can be checked
        steps = np.diff(np.array(stamps)) * 1e-9
        assert np.allclose(steps, params.Ts)
        du = np.diff(u, axis=0)
        slack = 1e-9
        assert np.all(np.abs(du[:, 0]) <= lim.du_alpha_max * params.Ts + slack)
        assert np.all(np.abs(du[:, 1]) <= lim.du_v_max * params.Ts + slack)
