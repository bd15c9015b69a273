"""QoS a driver can meet: a best-effort pressure transducer driver in realtime mode."""

from __future__ import annotations

import math
import time

import numpy as np
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.in_process import overrides
from hydro_press_control.nodes.pressure_controller import PressureControllerNode
from hydro_press_control.nodes.spinning import make_executor
from hydro_press_control.parameters import PlantParameters
from hydro_press_control.plant import PressPlant

BEST_EFFORT_PRESSURE = {"qos_overrides./pressure.subscription.reliability": "best_effort"}


class SensorDriver(Node):
    """A transducer driver: ``pressure`` best effort (``qos_profile_sensor_data``) at 500 Hz."""

    def __init__(self, context) -> None:
        super().__init__("transducer_driver", context=context)
        self.pressure = self.create_publisher(
            FluidPressure, topics.PRESSURE, qos_profile_sensor_data
        )
        self.state = self.create_publisher(JointState, topics.ACTUATOR_STATE, 10)
        self.plant = PressPlant(PlantParameters.default())
        self.commands: list[tuple[float, float]] = []
        self.create_subscription(
            JointState, topics.ACTUATOR_COMMAND, self._on_command, 10, raw=True
        )
        self.create_timer(2e-3, self._publish)

    def _publish(self) -> None:
        stamp = time.time_ns()  # a driver stamps with the system time
        m = self.plant.measurement()
        self.pressure.publish(messages.encode_pressure(stamp, m.pressure, 0.0))
        self.state.publish(messages.encode_actuator_state(stamp, m))

    def _on_command(self, data: bytes) -> None:
        _stamp, u_alpha, u_v = messages.decode_command(data)
        self.commands.append((u_alpha, u_v))


def run(ros_context, controller_overrides: dict, timeout_s: float):
    driver = SensorDriver(ros_context)
    controller = PressureControllerNode(
        context=ros_context,
        parameter_overrides=overrides(
            {"timing_mode": "realtime", "input_timeout": 0.0, **controller_overrides}
        ),
    )
    executor = make_executor(ros_context)
    for node in (driver, controller):
        executor.add_node(node)
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and len(driver.commands) < 50:
            executor.spin_once(timeout_sec=0.01)
        matched = driver.pressure.get_subscription_count()
        reliability = controller.get_parameter(
            "qos_overrides./pressure.subscription.reliability"
        ).value
        return driver.commands, matched, reliability
    finally:
        for node in (driver, controller):
            executor.remove_node(node)
            node.destroy_node()


def test_a_best_effort_sensor_driver_reaches_the_overridden_controller(ros_context) -> None:
    commands, matched, reliability = run(ros_context, BEST_EFFORT_PRESSURE, 60.0)
    assert reliability == "best_effort"
    assert matched == 1
    assert len(commands) >= 50  # the controller computes on the driver's measurements
    assert all(math.isfinite(a) and math.isfinite(v) for a, v in commands)
    assert np.ptp([a for a, _v in commands]) >= 0.0


def test_without_the_override_the_reliable_subscription_does_not_match(ros_context) -> None:
    commands, matched, reliability = run(ros_context, {}, 3.0)
    assert reliability == "reliable"
    assert matched == 0
    # never a pressure, so never a control step: only the measurement watchdog's safe state
    # (the driver's actuator_state arrives, so a driver is there)
    assert set(commands) <= {(0.0, 0.0)}


def test_plant_publishers_and_subscriptions_are_overridable(ros_context) -> None:
    from hydro_press_control.nodes.press_plant import PressPlantNode

    plant = PressPlantNode(
        context=ros_context,
        parameter_overrides=overrides(
            {
                "timing_mode": "realtime",
                "qos_overrides./pressure.publisher.reliability": "best_effort",
            }
        ),
    )
    try:
        info = plant.get_publishers_info_by_topic("/pressure")
        assert [p.qos_profile.reliability for p in info] == [ReliabilityPolicy.BEST_EFFORT]
        names = plant.list_parameters(["qos_overrides"], 10).names
        for name in (
            "qos_overrides./pressure.publisher.depth",
            "qos_overrides./actuator_state.publisher.reliability",
            "qos_overrides./actuator_command.subscription.history",
        ):
            assert name in names
    finally:
        plant.destroy_node()
