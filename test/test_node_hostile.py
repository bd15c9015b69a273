"""Hostile input through real rclpy: a second participant in the domain cannot take a press down.

One test per row of the hostile-input table of docs/faults.md.  Each runs the three nodes (in
one process, on one executor), brings the press to a setpoint, sends the hostile message(s) from
an ``Attacker`` node, and asserts that every node keeps running, the message was dropped and
counted, and the press keeps its setpoint; every command seen stays inside (24).
"""

from __future__ import annotations

import math
import os

import pytest
from helpers import Log, commands_within_limits
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterEvent, ParameterType, ParameterValue
from rclpy.node import Node
from rclpy.qos import qos_profile_parameter_events
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String

from hydro_press_control import topics
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.in_process import overrides, start_system
from hydro_press_control.nodes.launch_plan import REALTIME
from hydro_press_control.nodes.press_plant import PressPlantNode
from hydro_press_control.nodes.qos import SETPOINT_QOS, STATE_PUB_QOS
from hydro_press_control.nodes.ros_parameters import LATCHED_QOS, NodeStartupError
from hydro_press_control.parameters import ControllerParameters, PlantParameters

SETPOINT = 3.0e6  # Pa
TOLERANCE = 0.5e5  # Pa: the press keeps its setpoint to within 0.5 bar
GARBAGE = b"\x00\x01\x00\x00" + bytes(range(7, 250, 3))  # a CDR header, then no message
LIMITS = ControllerParameters.default().limits
EFFECTIVE = "/pressure_controller/effective_parameters"

TYPES = {
    topics.PRESSURE_SETPOINT: FluidPressure,
    topics.PRESSURE_REFERENCE: FluidPressure,
    topics.PRESSURE: FluidPressure,
    topics.ACTUATOR_COMMAND: JointState,
    topics.ACTUATOR_STATE: JointState,
    topics.CONTROLLER_STATE: JointState,
    EFFECTIVE: String,
}


class Attacker(Node):
    """Publishes setpoints as a user would, and hostile messages; records pressure, commands."""

    def __init__(self, context) -> None:
        super().__init__("attacker", context=context)
        self.setpoint = self.create_publisher(FluidPressure, topics.PRESSURE_SETPOINT, SETPOINT_QOS)
        self.publishers_by_topic = {}
        self.sent: set[tuple[int, float]] = set()  # the hostile pressure messages sent
        self.settled_at = 0  # index of the first pressure sample after settling
        self.pressure: list[tuple[int, float]] = []
        self.commands: list[tuple[int, float, float]] = []
        self.create_subscription(FluidPressure, topics.PRESSURE, self._on_pressure, 100, raw=True)
        self.create_subscription(
            JointState, topics.ACTUATOR_COMMAND, self._on_command, 100, raw=True
        )

    def _on_pressure(self, data: bytes) -> None:
        try:
            stamp, value = messages.decode_pressure(data)
        except messages.MessageError:
            return  # our own garbage
        if (stamp, value) not in self.sent:  # not our own hostile messages
            self.pressure.append((stamp, value))

    def _on_command(self, data: bytes) -> None:
        try:
            self.commands.append(messages.decode_command(data))
        except messages.MessageError:
            pass  # our own garbage

    def publisher(self, topic: str):
        if topic not in self.publishers_by_topic:
            qos = LATCHED_QOS if topic == EFFECTIVE else STATE_PUB_QOS
            self.publishers_by_topic[topic] = self.create_publisher(TYPES[topic], topic, qos)
        return self.publishers_by_topic[topic]

    def set_point(self, pressure: float) -> None:
        self.setpoint.publish(messages.encode_pressure(0, pressure))

    @property
    def latest(self) -> float:
        return self.pressure[-1][1] if self.pressure else math.nan


def settle(system, attacker, steps: int = 1500) -> None:
    attacker.set_point(SETPOINT)
    assert system.spin_until(lambda: abs(attacker.latest - SETPOINT) < 0.2 * TOLERANCE, 60.0)
    k = system.plant.plant.step_index
    assert system.spin_until(lambda: system.plant.plant.step_index > k + steps, 60.0)
    attacker.settled_at = len(attacker.pressure)


def keeps_setpoint(system, attacker, steps: int = 1000) -> None:
    k = system.plant.plant.step_index
    assert system.spin_until(lambda: system.plant.plant.step_index > k + steps, 60.0), (
        "the loop stopped"
    )
    assert abs(attacker.latest - SETPOINT) < TOLERANCE, attacker.latest
    assert commands_within_limits(attacker.commands)
    excursion = max(abs(p - SETPOINT) for _s, p in attacker.pressure[attacker.settled_at :])
    report(f"largest excursion {excursion / 1e5:.4f} bar after the hostile input")


def report(text: str) -> None:
    """Print a measured number; also append it to $HYDRO_PRESS_EXCURSIONS (capfd hides prints)."""
    line = f"{os.environ.get('PYTEST_CURRENT_TEST', '').split(' ')[0]}: {text}"
    print("\n" + line)
    path = os.environ.get("HYDRO_PRESS_EXCURSIONS")
    if path:
        with open(path, "a", encoding="utf-8") as out:
            out.write(line + "\n")


@pytest.fixture
def lockstep(ros_context):
    attacker = Attacker(ros_context)
    system = start_system(ros_context, case=None, extra=[attacker])
    assert system.spin_until(lambda: attacker.setpoint.get_subscription_count() > 0, 10.0)
    yield system, attacker
    system.destroy()


@pytest.fixture
def realtime(ros_context):
    attacker = Attacker(ros_context)
    system = start_system(ros_context, case=None, timing=REALTIME, extra=[attacker])
    assert system.spin_until(lambda: attacker.setpoint.get_subscription_count() > 0, 10.0)
    yield system, attacker
    system.destroy()


def hostile_publisher(system, attacker, topic: str):
    """The attacker's publisher on ``topic``, once the nodes' subscriptions matched it."""
    publisher = attacker.publisher(topic)
    assert system.spin_until(lambda: publisher.get_subscription_count() > 0, 10.0)
    return publisher


def send_until_counted(system, attacker, topic: str, message: bytes) -> None:
    """Publish the serialised ``message`` on ``topic`` until a node counted a dropped one.

    The loop's subscriptions keep one message (depth 1): a hostile one can be overwritten by
    the next real one before the node takes it, so it is sent once per 10 ms until one arrives.
    """
    publisher = hostile_publisher(system, attacker, topic)
    for _ in range(500):
        publisher.publish(message)
        if system.spin_until(lambda: problems(system, topic) > 0, 0.01):
            return
    raise AssertionError(f"no dropped message counted on {topic}")


def problems(system, topic: str) -> int:
    """Messages of ``topic`` the nodes dropped (malformed or refused stamps), summed."""
    return sum(
        n
        for node in (system.plant, system.controller, system.governor)
        for (t, _kind), n in node._problems.counts.items()
        if t == topic
    )


@pytest.mark.parametrize("topic", list(TYPES))
def test_malformed_message_is_dropped_counted_and_logged(lockstep, capfd, topic) -> None:
    system, attacker = lockstep
    settle(system, attacker)
    log = Log(capfd)
    publisher = hostile_publisher(system, attacker, topic)
    for _ in range(20):
        publisher.publish(GARBAGE)
        system.spin_until(lambda: False, 0.01)
    assert system.spin_until(lambda: problems(system, topic) > 0, 10.0)
    keeps_setpoint(system, attacker)
    assert log.has("message dropped") or log.has("not followed")


def test_far_future_command_does_not_latch_the_realtime_plant(realtime, capfd) -> None:
    system, attacker = realtime
    settle(system, attacker)
    log = Log(capfd)
    far = system.plant.stamp_ns + 10**17  # 3 years ahead
    send_until_counted(
        system, attacker, topics.ACTUATOR_COMMAND, messages.encode_command(far, 0.1, 10.0)
    )
    keeps_setpoint(system, attacker)
    assert system.plant.realtime.command_stamp < far
    assert log.has("future")


def test_future_pressure_does_not_blind_the_realtime_controller(realtime, capfd) -> None:
    system, attacker = realtime
    settle(system, attacker)
    log = Log(capfd)
    far = system.plant.stamp_ns + 10**15  # 11 days ahead
    attacker.sent.add((far, 1.5e7))
    send_until_counted(system, attacker, topics.PRESSURE, messages.encode_pressure(far, 1.5e7))
    keeps_setpoint(system, attacker)
    assert log.has("ignored: future")
    assert system.controller._inputs.pressure_gate.latest < far  # never latched
    assert not system.controller._watchdog.safe


@pytest.mark.parametrize(
    "topic", [topics.PRESSURE, topics.PRESSURE_REFERENCE, topics.CONTROLLER_STATE]
)
def test_future_stamp_in_lockstep_is_refused_or_outlived(lockstep, topic) -> None:
    """Lockstep has no clock but the stamps: a far-future stamp is refused, or (as the first
    message of an input) outlived after ten refusals of the real ones."""
    system, attacker = lockstep
    settle(system, attacker)
    far = system.plant.stamp_ns + 10**15
    state = system.controller.controller.state
    attacker.sent.add((far, 1.5e7))
    send_until_counted(
        system,
        attacker,
        topic,
        messages.encode_controller_state(far, state)
        if topic == topics.CONTROLLER_STATE
        else messages.encode_pressure(far, 1.5e7),
    )
    keeps_setpoint(system, attacker)


def test_past_stamp_is_refused(lockstep) -> None:
    system, attacker = lockstep
    settle(system, attacker)
    publisher = hostile_publisher(system, attacker, topics.PRESSURE)
    attacker.sent.add((0, 1.5e7))
    for _ in range(5):  # a stale 150 bar reading, stamped at the start of the run
        publisher.publish(messages.encode_pressure(0, 1.5e7))
        system.spin_until(lambda: False, 0.01)
    assert system.spin_until(lambda: problems(system, topics.PRESSURE) >= 5, 10.0)
    keeps_setpoint(system, attacker)


def test_a_flood_of_stale_pressure_never_becomes_the_measurement(lockstep) -> None:
    """2000 readings of 150 bar stamped 0, in bursts of 20 between the real ones: all refused.

    (A gate that followed any 10 refusals in a row would take the stale stream as a restarted
    plant and control on 150 bar.)
    """
    system, attacker = lockstep
    settle(system, attacker)
    publisher = hostile_publisher(system, attacker, topics.PRESSURE)
    attacker.sent.add((0, 1.5e7))
    for _ in range(100):
        for _ in range(20):
            publisher.publish(messages.encode_pressure(0, 1.5e7))
        system.spin_until(lambda: False, 0.005)
    assert system.spin_until(lambda: problems(system, topics.PRESSURE) >= 100, 10.0)
    assert system.controller._inputs.pressure_gate.counts["resync"] == 0
    keeps_setpoint(system, attacker)


def test_foreign_command_stamped_with_the_current_step_does_not_stall_lockstep(
    lockstep, capfd
) -> None:
    system, attacker = lockstep
    settle(system, attacker)
    log = Log(capfd)
    command = hostile_publisher(system, attacker, topics.ACTUATOR_COMMAND)
    sent = set()

    def interfere() -> bool:
        """Answer each new step at once with a foreign command (zero flow), 200 times."""
        stamp = system.plant.stamp_ns
        if stamp not in sent:
            sent.add(stamp)
            command.publish(messages.encode_command(stamp, 0.0, 0.0))
        return len(sent) >= 200

    assert system.spin_until(interfere, 60.0), "the loop stalled under foreign commands"
    keeps_setpoint(system, attacker, steps=2000)
    # the plant names the second publisher it sees (a re-sent answer of one controller is quiet)
    assert log.has("2 publishers on actuator_command"), log.text[-2000:]


def test_spoofed_parameter_event_does_not_change_the_governors_model(lockstep) -> None:
    system, attacker = lockstep
    settle(system, attacker)
    events = attacker.create_publisher(
        ParameterEvent, "/parameter_events", qos_profile_parameter_events
    )
    event = ParameterEvent(node="/pressure_controller")
    for name, value in (("u_alpha_max", 1.0), ("u_alpha_min", -1.0), ("du_alpha_max", 3.5)):
        event.changed_parameters.append(
            ParameterMsg(
                name=name,
                value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value),
            )
        )
    before = system.governor.controller_parameters
    for _ in range(5):
        events.publish(event)
        system.spin_until(lambda: False, 0.05)
    keeps_setpoint(system, attacker)
    assert system.governor.controller_parameters == before


def test_foreign_effective_parameters_are_not_followed(lockstep, capfd) -> None:
    """A second publisher on the controller's effective_parameters, with a valid but widened
    set: the governor refuses the topic while it has a publisher that is not the controller."""
    system, attacker = lockstep
    settle(system, attacker)
    log = Log(capfd)
    widened = ControllerParameters.default().replace(u_alpha_max=1.0, u_alpha_min=-1.0)
    text = widened.to_ros_yaml().replace("pressure_controller:", "/pressure_controller:", 1)
    hostile_publisher(system, attacker, EFFECTIVE).publish(String(data=text))
    assert system.spin_until(lambda: log.has("not followed"), 10.0)
    keeps_setpoint(system, attacker)
    assert system.governor.controller_parameters.u_alpha_max == LIMITS.u_alpha_max


def test_deeply_nested_yaml_on_effective_parameters_is_refused(lockstep, capfd) -> None:
    system, attacker = lockstep
    settle(system, attacker)
    log = Log(capfd)
    nested = "/pressure_controller:\n  ros__parameters:\n    k1: " + "[" * 100_000 + "]" * 100_000
    hostile_publisher(system, attacker, EFFECTIVE).publish(String(data=nested))
    assert system.spin_until(lambda: log.has("not followed"), 10.0)
    keeps_setpoint(system, attacker)
    before = system.governor.controller_parameters
    assert before == ControllerParameters.default()


def test_dead_controller_sends_the_realtime_plant_to_the_safe_state(realtime, capfd) -> None:
    """The controller dies while pumping (setpoint 30 -> 80 bar): the plant's command_timeout
    (0.1 s) applies zero flow; the largest pressure after the death is reported."""
    system, attacker = realtime
    settle(system, attacker, steps=500)
    log = Log(capfd)
    attacker.set_point(8.0e6)
    assert system.spin_until(lambda: attacker.latest > 5.0e6, 30.0)
    system.executor.remove_node(system.controller)
    died = len(attacker.pressure)
    assert system.spin_until(
        lambda: log.has("no finite actuator_command within command_timeout = 0.1 s"), 5.0
    )
    k = system.plant.plant.step_index
    assert system.spin_until(lambda: system.plant.plant.step_index > k + 500, 10.0)
    peak = max(p for _s, p in attacker.pressure[died:])
    report(
        f"dead controller at {attacker.pressure[died][1] / 1e5:.2f} bar rising to 80 bar: "
        f"peak {peak / 1e5:.2f} bar"
    )
    assert system.plant.realtime.next_command == (0.0, 0.0)
    # no runaway to the relief: the default design rises at up to ~600 bar/s, so the 0.1 s of the
    # last command may carry it past the setpoint, but not far; then the press holds
    assert peak < 0.75 * PlantParameters.default().relief_pressure
    held = [p for _s, p in attacker.pressure[-200:]]
    assert max(held) - min(held) < 2.0e5
    system.executor.add_node(system.controller)  # the fixture destroys it


def test_stale_reference_safe_state_reaches_the_realtime_plant(realtime, capfd) -> None:
    """The governor hangs: the controller's safe commands are stamped newer than its last one,
    so the plant applies them."""
    system, attacker = realtime
    settle(system, attacker, steps=500)
    log = Log(capfd)
    system.executor.remove_node(system.governor)
    assert system.spin_until(lambda: log.has("safe state"), 10.0)
    since = system.plant.realtime.command_stamp
    # the plant takes the controller's safe commands (stamped newer than the last one)
    assert system.spin_until(
        lambda: (
            system.plant.realtime.command_stamp > since + 100 * 10**6
            and system.plant.realtime.next_command == (0.0, 0.0)
        ),
        10.0,
    )
    assert attacker.commands[-1][1:] == (0.0, 0.0)
    system.executor.add_node(system.governor)


@pytest.mark.parametrize("timeout", [0.0, -1.0])
def test_command_timeout_zero_is_refused(ros_context, timeout) -> None:
    with pytest.raises(NodeStartupError, match="command_timeout"):
        PressPlantNode(
            context=ros_context, parameter_overrides=overrides({"command_timeout": timeout})
        )
