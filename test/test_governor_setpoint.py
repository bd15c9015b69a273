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
