"""The acknowledged setpoint path: ``ros2 param set /reference_governor setpoint <Pa>``.

Through the governor's real parameter services (as ``ros2 param`` calls them), on a running
lockstep loop without a profile: the value is confirmed, takes effect at the next step, shows in
``governor_status/accepted_setpoint`` and drives the press; a value outside the governor's
range is refused with the reason and changes nothing.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState

from hydro_press_control import topics
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.in_process import start_system

ACCEPTED = topics.GOVERNOR_STATUS_NAMES.index("accepted_setpoint")


class Operator(Node):
    """A parameter client of the governor and a listener of its status."""

    def __init__(self, context) -> None:
        super().__init__("operator", context=context)
        self.client = AsyncParameterClient(self, "/reference_governor")
        self.accepted: list[float] = []
        self.create_subscription(JointState, topics.GOVERNOR_STATUS, self._on_status, 100, raw=True)

    def _on_status(self, data: bytes) -> None:
        _stamp, values, _velocities = messages.decode_joints(data, topics.GOVERNOR_STATUS_NAMES)
        self.accepted.append(values[ACCEPTED])


def set_setpoint(system, operator: Operator, value: float):
    future = operator.client.set_parameters([Parameter("setpoint", value=value)])
    assert system.spin_until(future.done, 120.0), "no answer from the parameter service"
    return future.result().results[0]


def test_setpoint_parameter_is_acknowledged_followed_and_refused_outside_the_range(
    ros_context,
) -> None:
    operator = Operator(ros_context)
    system = start_system(ros_context, case=None, extra=[operator])
    try:
        assert system.spin_until(lambda: operator.client.services_are_ready(), 120.0)
        assert system.spin_until(lambda: len(operator.accepted) > 10, 120.0)
        held = operator.accepted[-1]
        assert abs(held - 1.0e6) < 1e3  # the press's initial 10 bar, held

        result = set_setpoint(system, operator, 3.0e6)
        assert result.successful, result.reason
        assert system.spin_until(lambda: operator.accepted[-1] == 3.0e6, 120.0)
        pressure = system.plant.plant.measurement
        assert system.spin_until(lambda: abs(pressure().pressure - 3.0e6) < 2e4, 120.0)

        refused = set_setpoint(system, operator, 5.0e7)  # above setpoint_max (190 bar)
        assert not refused.successful
        assert "setpoint" in refused.reason and "setpoint_max" in refused.reason
        n = len(operator.accepted)
        assert system.spin_until(lambda: len(operator.accepted) > n + 50, 120.0)
        assert operator.accepted[-1] == 3.0e6
        assert system.governor.get_parameter("setpoint").value == 3.0e6
    finally:
        system.destroy()


def test_an_ordinary_publisher_meets_no_incompatible_subscription_after_catch_up(
    ros_context, monkeypatch
) -> None:
    """``ros2 topic pub`` (volatile) is warned only while the latched catch-up exists."""
    import time

    from rclpy.event_handler import PublisherEventCallbacks
    from rclpy.qos import DurabilityPolicy
    from sensor_msgs.msg import FluidPressure

    from hydro_press_control.nodes import reference_governor
    from hydro_press_control.nodes.spinning import make_executor

    monkeypatch.setattr(reference_governor, "LATCHED_CATCH_UP_S", 600.0)
    governor = reference_governor.ReferenceGovernorNode(context=ros_context)
    user = Node("user", context=ros_context)
    executor = make_executor(ros_context)
    for node in (governor, user):
        executor.add_node(node)
    incompatible = {"early": 0, "late": 0}

    def publisher(name: str):
        events = PublisherEventCallbacks(
            incompatible_qos=lambda _e, n=name: incompatible.__setitem__(n, incompatible[n] + 1)
        )
        return user.create_publisher(
            FluidPressure, topics.PRESSURE_SETPOINT, 10, event_callbacks=events
        )

    def spin_until(done, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        return done()

    try:
        early = publisher("early")  # kept: a publisher collected under the executor crashes it
        assert spin_until(lambda: incompatible["early"] > 0, 120.0)  # the warning users saw
        governor._end_catch_up()

        def latched_readers() -> int:
            infos = user.get_subscriptions_info_by_topic("/" + topics.PRESSURE_SETPOINT)
            return sum(
                info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for info in infos
            )

        assert spin_until(lambda: latched_readers() == 0, 120.0)  # gone from the graph
        late = publisher("late")
        assert spin_until(lambda: late.get_subscription_count() >= 1, 120.0)
        spin_until(lambda: False, 1.0)
        assert incompatible["late"] == 0
        assert governor._latched_setpoints is None
        assert early.get_subscription_count() >= 1  # the volatile subscription stays
    finally:
        for node in (user, governor):
            executor.remove_node(node)  # an EventsExecutor must let go of a node first
            node.destroy_node()
        executor.shutdown()
