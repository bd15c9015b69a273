"""Faulty sensors, a dead controller and a controller started first, through real rclpy.

A ``Sensor`` node stands in for the press's drivers where a test needs a measurement the
simulated press cannot produce (a NaN from a broken pressure transducer).
"""

from __future__ import annotations

import math

import pytest
from helpers import Log, Spinner, record
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.command_guard import command_is_finite
from hydro_press_control.controller import PressureController
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.in_process import overrides, start_system
from hydro_press_control.nodes.press_plant import PressPlantNode
from hydro_press_control.nodes.pressure_controller import PressureControllerNode
from hydro_press_control.nodes.qos import STATE_PUB_QOS, STATE_QOS
from hydro_press_control.nodes.reference_governor import ReferenceGovernorNode
from hydro_press_control.parameters import ControllerParameters
from hydro_press_control.records import Measurement

TS_NS = 1_000_000  # the controller's default Ts = 1 ms
PRESSURE = 2.0e6  # Pa (gauge)


def at_rest(pressure: float) -> Measurement:
    """A press standing still at ``pressure`` [Pa]."""
    return Measurement(
        pressure=pressure,
        piston_position=0.1,
        piston_velocity=0.0,
        swashplate_angle=0.0,
        swashplate_rate=0.0,
        valve_position=0.0,
        valve_velocity=0.0,
    )


class Sensor(Node):
    """Publishes measurements (and controller states) as the drivers would; records outputs."""

    def __init__(self, context) -> None:
        super().__init__("sensor", context=context)
        self.pressure = self.create_publisher(FluidPressure, topics.PRESSURE, STATE_PUB_QOS)
        self.joints = self.create_publisher(JointState, topics.ACTUATOR_STATE, STATE_PUB_QOS)
        self.state = self.create_publisher(JointState, topics.CONTROLLER_STATE, STATE_PUB_QOS)
        self.commands: list[tuple[int, float, float]] = record(
            self, JointState, topics.ACTUATOR_COMMAND, messages.decode_command
        )
        self.references: list[tuple[int, float]] = record(
            self, FluidPressure, topics.PRESSURE_REFERENCE, messages.decode_pressure
        )

    def measure(self, stamp_ns: int, m: Measurement) -> None:
        self.pressure.publish(messages.encode_pressure(stamp_ns, m.pressure))
        self.joints.publish(messages.encode_actuator_state(stamp_ns, m))


@pytest.fixture
def loop_without_plant(ros_context):
    """Lockstep controller and governor, measured by a ``Sensor``."""
    sensor = Sensor(ros_context)
    controller = PressureControllerNode(context=ros_context)
    governor = ReferenceGovernorNode(context=ros_context)
    spinner = Spinner(ros_context, [sensor, controller, governor])
    assert spinner.until(
        lambda: (
            sensor.pressure.get_subscription_count() >= 2
            and sensor.joints.get_subscription_count() >= 2
            and sensor.count_publishers(topics.ACTUATOR_COMMAND) >= 1
            and sensor.count_publishers(topics.PRESSURE_REFERENCE) >= 1
        ),
        120.0,
    )
    yield spinner, sensor, controller, governor
    spinner.destroy()


def test_nan_first_measurement_waits_then_controls(loop_without_plant, capfd) -> None:
    spinner, sensor, controller, _governor = loop_without_plant
    log = Log(capfd)
    broken = at_rest(math.nan)
    for _ in range(3):  # the plant re-publishes a step that got no command
        sensor.measure(0, broken)
        spinner.until(lambda: False, 0.1)
    assert sensor.commands == []  # nothing is commanded from a NaN
    assert sensor.references == []
    assert not controller.controller.initialized
    assert spinner.until(lambda: log.has("waiting for a finite one"), 120.0)
    for k in range(1, 51):
        sensor.measure(k * TS_NS, at_rest(PRESSURE))
        assert spinner.until(
            lambda k=k: sensor.commands and sensor.commands[-1][0] == k * TS_NS, 120.0
        ), f"no command for step {k}"
    assert controller.controller.initialized
    assert [c[0] for c in sensor.commands] == [k * TS_NS for k in range(1, 51)]
    assert all(command_is_finite(ua, uv) for _s, ua, uv in sensor.commands)
    assert math.isfinite(controller.controller.state[0])
    # the governor started holding the first finite pressure
    assert all(math.isfinite(r) for _s, r in sensor.references)
    assert abs(sensor.references[-1][1] - PRESSURE) < 1e3


def test_nan_measurement_while_running_commands_only_finite_values(
    loop_without_plant, capfd
) -> None:
    spinner, sensor, _controller, _governor = loop_without_plant
    for k in range(20):
        m = at_rest(math.nan) if 5 <= k < 10 else at_rest(PRESSURE)
        sensor.measure(k * TS_NS, m)
        assert spinner.until(
            lambda k=k: sensor.commands and sensor.commands[-1][0] == k * TS_NS, 120.0
        ), f"no command for step {k}"
    assert len(sensor.commands) == 20
    assert all(command_is_finite(ua, uv) for _s, ua, uv in sensor.commands)
    # NaN samples are steps too: no false warning about the plant's period
    assert "measurement stamps advance" not in capfd.readouterr().err


def test_non_finite_command_is_replaced_by_the_safe_command(loop_without_plant, capfd) -> None:
    _spinner, _sensor, controller, _governor = loop_without_plant
    finite = controller.controller.hold_output()._replace(u_alpha=0.05, u_v=1.0)
    assert controller.checked_command(0, finite) == finite
    broken = finite._replace(u_v=math.nan)
    assert controller.checked_command(0, broken) == controller.controller.hold_output()
    assert "non-finite command u_alpha = 0.05 rad, u_v = nan V" in capfd.readouterr().err


def test_governor_with_nan_first_pressure_recovers(ros_context) -> None:
    """Realtime: the governor holds the first finite pressure, not the NaN before it.

    Each measurement comes with the controller's state of its step; the realtime governor
    answers step k with the reference of step k+1.
    """
    sensor = Sensor(ros_context)
    governor = ReferenceGovernorNode(
        context=ros_context, parameter_overrides=overrides({"timing_mode": "realtime"})
    )
    spinner = Spinner(ros_context, [sensor, governor])
    try:
        assert spinner.until(
            lambda: (
                sensor.state.get_subscription_count() >= 1
                and sensor.joints.get_subscription_count() >= 1
                and sensor.count_publishers(topics.PRESSURE_REFERENCE) >= 1
            ),
            120.0,
        )
        core = PressureController(ControllerParameters.default())
        core.reset(at_rest(PRESSURE))
        sensor.state.publish(messages.encode_controller_state(TS_NS, core.state))
        sensor.measure(TS_NS, at_rest(math.nan))
        spinner.until(lambda: False, 0.3)
        assert sensor.references == []  # no reference from a NaN
        for k in range(2, 22):
            sensor.state.publish(messages.encode_controller_state(k * TS_NS, core.state))
            sensor.measure(k * TS_NS, at_rest(PRESSURE))
            assert spinner.until(
                lambda k=k: sensor.references and sensor.references[-1][0] == (k + 1) * TS_NS,
                120.0,
            )
        assert len(sensor.references) == 20
        assert all(abs(r - PRESSURE) < 1e3 for _s, r in sensor.references)
    finally:
        spinner.destroy()


def test_realtime_plant_applies_the_safe_command_after_command_timeout(ros_context, capfd) -> None:
    plant = PressPlantNode(
        context=ros_context,
        parameter_overrides=overrides({"timing_mode": "realtime", "command_timeout": 0.2}),
    )
    driver = Node("driver", context=ros_context)
    command = driver.create_publisher(JointState, topics.ACTUATOR_COMMAND, STATE_QOS)
    spinner = Spinner(ros_context, [plant, driver])
    log = Log(capfd)
    u_alpha = 0.05  # rad, half the swashplate range

    def swashplate() -> float:
        return plant.plant.measurement().swashplate_angle

    def drive(steps: int) -> None:
        """Command ``u_alpha`` for ``steps`` plant steps, once per step."""
        end = plant.plant.step_index + steps
        sent = [-1]

        def commanded() -> bool:
            if plant.stamp_ns != sent[0]:
                sent[0] = plant.stamp_ns
                command.publish(messages.encode_command(sent[0], u_alpha, 0.0))
            return plant.plant.step_index >= end

        assert spinner.until(commanded, 120.0)

    try:
        assert spinner.until(lambda: command.get_subscription_count() >= 1, 120.0)
        drive(300)
        assert swashplate() > 0.9 * u_alpha  # the command is applied
        assert not log.has("command_timeout")
        assert spinner.until(
            lambda: log.has("no finite actuator_command within command_timeout = 0.2 s"), 120.0
        )
        assert spinner.until(lambda: abs(swashplate()) < 1e-3 * u_alpha, 120.0)
        k = plant.plant.step_index
        assert spinner.until(lambda: plant.plant.step_index > k + 100, 120.0)
        assert abs(swashplate()) < 1e-3 * u_alpha  # held at zero flow
        assert log.text.count("no finite actuator_command") == 1  # warned once
        drive(300)
        assert log.has("actuator_command resumed")
        assert swashplate() > 0.9 * u_alpha
    finally:
        spinner.destroy()


def test_governor_follows_the_effective_parameters_of_a_controller_started_first(
    ros_context, capfd
) -> None:
    """start_system creates the controller before the governor: its parameter events are
    gone when the governor subscribes, its latched effective_parameters are not."""
    default = ControllerParameters.default().c1
    c1 = 2.5 * default
    log = Log(capfd)
    system = start_system(ros_context, case=None, controller={"c1": c1})
    try:
        assert system.governor.controller_parameters.c1 == default  # from the file at start
        assert system.spin_until(lambda: system.governor.controller_parameters.c1 == c1, 120.0)
        assert system.spin_until(
            lambda: log.has("(from /pressure_controller/effective_parameters): c1 = "), 120.0
        )
        assert system.governor.governor.controller_params.c1 == c1
    finally:
        system.destroy()


def test_lockstep_controller_warns_once_when_the_plant_steps_at_another_period(
    loop_without_plant, capfd
) -> None:
    spinner, sensor, _controller, _governor = loop_without_plant
    log = Log(capfd)
    for k in range(10):
        stamp = 2 * k * TS_NS  # a plant with step_period = 2 ms
        sensor.measure(stamp, at_rest(PRESSURE))
        assert spinner.until(
            lambda s=stamp: sensor.commands and sensor.commands[-1][0] == s, 120.0
        ), f"no command for t = {stamp} ns"
    warning = "measurement stamps advance by 2 ms but the controller's Ts is 1 ms"
    assert log.has(warning)
    assert log.text.count(warning) == 1


def test_lockstep_controller_is_silent_at_its_own_period(loop_without_plant, capfd) -> None:
    spinner, sensor, _controller, _governor = loop_without_plant
    for k in range(10):
        sensor.measure(k * TS_NS, at_rest(PRESSURE))
        assert spinner.until(
            lambda k=k: sensor.commands and sensor.commands[-1][0] == k * TS_NS, 120.0
        )
    assert "measurement stamps advance" not in capfd.readouterr().err
