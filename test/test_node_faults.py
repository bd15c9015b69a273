"""Bad inputs and faults: nothing non-finite or unchecked reaches the actuators.

The setpoint is published as a user would (``ros2 topic pub``: stamp 0, default QoS).
"""

from __future__ import annotations

import math

import pytest
from helpers import Log, Spinner, commands_within_limits, record
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.in_process import start_system
from hydro_press_control.nodes.launch_plan import REALTIME
from hydro_press_control.nodes.press_plant import PressPlantNode
from hydro_press_control.nodes.qos import STATE_QOS


class User(Node):
    """Publishes setpoints and records pressure and commands."""

    def __init__(self, context) -> None:
        super().__init__("user", context=context)
        self.setpoint = self.create_publisher(FluidPressure, topics.PRESSURE_SETPOINT, 10)
        self.pressure: list[tuple[int, float]] = record(
            self, FluidPressure, topics.PRESSURE, messages.decode_pressure
        )
        self.commands: list[tuple[int, float, float]] = record(
            self, JointState, topics.ACTUATOR_COMMAND, messages.decode_command
        )
        self.references: list[float] = record(
            self, FluidPressure, topics.PRESSURE_REFERENCE, lambda d: messages.decode_pressure(d)[1]
        )

    def publish(self, pressure: float) -> None:
        msg = FluidPressure()
        msg.fluid_pressure = pressure
        self.setpoint.publish(msg)

    @property
    def latest_pressure(self) -> float:
        return self.pressure[-1][1] if self.pressure else math.nan


@pytest.fixture
def loop(ros_context):
    user = User(ros_context)
    system = start_system(
        ros_context,
        case=None,
        governor={"setpoint_max": 4.0e6},
        controller={"input_timeout": 0.3},
        extra=[user],
    )
    assert system.spin_until(lambda: user.setpoint.get_subscription_count() > 0, 120.0)
    yield system, user
    system.destroy()


def test_non_finite_setpoints_are_refused_and_logged(loop, capfd) -> None:
    system, user = loop
    user.publish(3.0e6)
    assert system.spin_until(lambda: user.latest_pressure > 2.5e6, 120.0)
    for bad in (math.nan, math.inf, -math.inf):
        user.publish(bad)
    k = system.plant.plant.step_index
    assert system.spin_until(lambda: system.plant.plant.step_index > k + 1500, 120.0)
    assert abs(user.latest_pressure - 3.0e6) < 0.5e5  # still tracking the last valid setpoint
    assert all(math.isfinite(r) for r in user.references)
    assert commands_within_limits(user.commands)
    assert "refused: not finite" in capfd.readouterr().err


def test_out_of_range_setpoint_is_clamped_and_logged(loop, capfd) -> None:
    system, user = loop
    user.publish(5.0e8)  # 5000 bar; this governor accepts up to setpoint_max = 40 bar
    assert system.spin_until(lambda: user.latest_pressure > 3.9e6, 120.0)
    k = system.plant.plant.step_index
    assert system.spin_until(lambda: system.plant.plant.step_index > k + 1000, 120.0)
    assert max(user.references) <= 4.0e6
    assert user.latest_pressure < 4.1e6
    assert commands_within_limits(user.commands)
    assert "clamped" in capfd.readouterr().err


def test_stale_reference_sends_the_actuators_to_the_safe_state(ros_context, capfd) -> None:
    """Realtime: the governor stops answering; the controller holds the press and resumes."""
    user = User(ros_context)
    system = start_system(
        ros_context, case=None, timing=REALTIME, controller={"input_timeout": 0.3}, extra=[user]
    )
    try:
        assert system.spin_until(lambda: user.setpoint.get_subscription_count() > 0, 120.0)
        user.publish(3.0e6)
        assert system.spin_until(lambda: user.latest_pressure > 2.95e6, 120.0)
        k = system.plant.plant.step_index
        assert system.spin_until(lambda: system.plant.plant.step_index > k + 2000, 120.0)
        # settled; now the governor stops answering (hangs): no reference any more
        system.executor.remove_node(system.governor)
        held = user.latest_pressure
        log = Log(capfd)
        assert system.spin_until(lambda: log.has("safe state"), 120.0)

        # Commands sent before the safe state may still wait in the queue of a busy machine;
        # they arrive in order (one reliable publisher): once five safe ones came in a row,
        # every later one must be safe too.
        def safe(commands: list) -> bool:
            # valve centred, pump at zero flow
            return all(u_v == 0.0 and u_alpha == 0.0 for _stamp, u_alpha, u_v in commands)

        assert system.spin_until(
            lambda: len(user.commands) >= 5 and safe(user.commands[-5:]), 120.0
        )
        n = len(user.commands)
        assert system.spin_until(lambda: len(user.commands) > n + 20, 120.0)
        assert safe(user.commands[n:]), user.commands[n:]
        k = system.plant.plant.step_index
        assert system.spin_until(lambda: system.plant.plant.step_index > k + 500, 120.0)
        # the press (no leakage, Table 1) holds its pressure with no supply flow
        assert abs(user.latest_pressure - held) < 0.2e5
        # the governor answers again: control resumes
        system.executor.add_node(system.governor)
        assert system.spin_until(lambda: log.has("control resumes"), 120.0)
        k = system.plant.plant.step_index
        assert system.spin_until(lambda: system.plant.plant.step_index > k + 500, 120.0)
        assert abs(user.latest_pressure - 3.0e6) < 0.2e5
        assert commands_within_limits(user.commands)
    finally:
        system.destroy()


def test_lockstep_waits_for_a_late_governor_without_commanding(loop, capfd) -> None:
    """Lockstep: simulated time stands still; no safe command changes the run."""
    system, user = loop
    user.publish(3.0e6)
    assert system.spin_until(lambda: system.plant.plant.step_index > 200, 120.0)
    system.executor.remove_node(system.governor)
    system.spin_until(lambda: False, 0.5)  # > input_timeout = 0.3 s
    step, n = system.plant.plant.step_index, len(user.commands)
    log = Log(capfd)
    assert system.spin_until(lambda: log.has("lockstep loop waiting"), 120.0)
    assert system.plant.plant.step_index == step  # the plant waits
    assert len(user.commands) == n  # and the controller sends nothing
    system.executor.add_node(system.governor)
    assert system.spin_until(lambda: system.plant.plant.step_index > step + 200, 120.0)


def test_non_finite_command_is_not_applied_by_the_plant(ros_context, capfd) -> None:
    plant = PressPlantNode(context=ros_context)
    driver = Node("driver", context=ros_context)
    command = driver.create_publisher(JointState, topics.ACTUATOR_COMMAND, STATE_QOS)
    seen = record(driver, FluidPressure, topics.PRESSURE, messages.decode_pressure, 10)
    spinner = Spinner(ros_context, [plant, driver])
    try:
        assert spinner.until(lambda: seen, 120.0), "the plant never published step 0"
        command.publish(messages.encode_command(seen[-1][0], math.nan, 5.0))
        spinner.until(lambda: plant.plant.step_index >= 1, 120.0)
        assert plant.plant.step_index == 1  # the step was taken, with the last valid command
        assert plant.plant.measurement().is_finite()
        assert plant.plant.measurement().valve_position == 0.0  # 5 V was not applied
        assert "non-finite actuator command" in capfd.readouterr().err
    finally:
        spinner.destroy()
