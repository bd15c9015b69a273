"""The nodes' message conversions against rclpy's own (de)serialisation."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.bag import cdr
from hydro_press_control.nodes import messages
from hydro_press_control.records import (
    ControllerOutput,
    ControllerState,
    GovernorOutput,
    Measurement,
)

STAMP = 3 * 1_000_000_000 + 123_456_789


def test_pressure_round_trip_through_rclpy() -> None:
    data = messages.encode_pressure(STAMP, 7.0e6, variance=4.0e8)
    msg = deserialize_message(data, FluidPressure)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 123_456_789)
    assert msg.header.frame_id == ""
    assert (msg.fluid_pressure, msg.variance) == (7.0e6, 4.0e8)
    assert messages.decode_pressure(data) == (STAMP, 7.0e6)
    assert data == cdr.encode_fluid_pressure(STAMP, 7.0e6, variance=4.0e8)


def test_pressure_from_a_typed_publisher_with_a_frame_id() -> None:
    msg = FluidPressure()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 5
    msg.header.frame_id = "cap_chamber"
    msg.fluid_pressure = 2.5e6
    assert messages.decode_pressure(serialize_message(msg)) == (12_000_000_005, 2.5e6)


def test_actuator_state_round_trip() -> None:
    m = Measurement(1e6, 3.5e-3, -1e-4, 0.05, 0.2, 4e-4, -0.01)
    data = messages.encode_actuator_state(STAMP, m)
    msg = deserialize_message(data, JointState)
    assert list(msg.name) == list(topics.ACTUATOR_STATE_NAMES)
    assert list(msg.position) == [3.5e-3, 0.05, 4e-4]
    assert list(msg.velocity) == [-1e-4, 0.2, -0.01]
    assert list(msg.effort) == []
    stamp, position, velocity = messages.decode_actuator_state(data)
    assert stamp == STAMP
    assert messages.measurement_from(m.pressure, position, velocity) == m


def test_actuator_state_of_a_driver_with_other_joint_order_and_extra_joints() -> None:
    msg = JointState()
    msg.header.stamp.sec = 7
    msg.name = ["valve", "extra", "piston", "swashplate"]
    msg.position = [3.0, 99.0, 1.0, 2.0]
    msg.velocity = [30.0, 99.0, 10.0, 20.0]
    stamp, position, velocity = messages.decode_actuator_state(serialize_message(msg))
    assert stamp == 7_000_000_000
    assert position == (1.0, 2.0, 3.0)
    assert velocity == (10.0, 20.0, 30.0)


def test_a_missing_joint_is_an_error_naming_it() -> None:
    msg = JointState()
    msg.name = ["piston", "valve"]
    msg.position = [1.0, 2.0]
    msg.velocity = [1.0, 2.0]
    with pytest.raises(messages.MessageError, match="swashplate"):
        messages.decode_actuator_state(serialize_message(msg))


def test_missing_velocities_are_an_error() -> None:
    msg = JointState()
    msg.name = list(topics.ACTUATOR_STATE_NAMES)
    msg.position = [1.0, 2.0, 3.0]
    with pytest.raises(messages.MessageError, match="velocities"):
        messages.decode_actuator_state(serialize_message(msg))


def test_command_round_trip_and_typed_command() -> None:
    data = messages.encode_command(STAMP, 0.01, -2.5)
    msg = deserialize_message(data, JointState)
    assert list(msg.name) == ["swashplate", "valve"]
    assert list(msg.position) == [0.01, -2.5]
    assert messages.decode_command(data) == (STAMP, 0.01, -2.5)
    msg.position = [0.02, 1.0]
    assert messages.decode_command(serialize_message(msg)) == (STAMP, 0.02, 1.0)


def test_controller_state_flow_and_status_layouts() -> None:
    state = ControllerState._make(np.arange(7, dtype=float) * 1.5)
    stamp, decoded = messages.decode_controller_state(
        messages.encode_controller_state(STAMP, state)
    )
    assert stamp == STAMP
    assert type(decoded) is ControllerState and decoded == state

    flow = deserialize_message(
        messages.encode_flow_command(STAMP, ControllerOutput(0.1, 0.2, 1e-3, 2e-3, -1e-3)),
        JointState,
    )
    assert list(flow.name) == list(topics.FLOW_COMMAND_NAMES)
    assert list(flow.position) == [1e-3, 2e-3, -1e-3]

    out = GovernorOutput(
        7e6, 0.5, 6.9e6, True, False, 11, 4e-5, stalled=True, accepted_setpoint=7.1e6
    )
    status = deserialize_message(messages.encode_governor_status(STAMP, "nominal", out), JointState)
    assert status.header.frame_id == "nominal"
    assert list(status.name) == list(topics.GOVERNOR_STATUS_NAMES)
    sent = dict(zip(status.name, status.position, strict=True))
    assert sent == {name: float(getattr(out, name)) for name in topics.GOVERNOR_STATUS_NAMES}
    assert {k: sent[k] for k in ("alpha", "violation_foreseen", "iterations", "stalled")} == {
        "alpha": 0.5,
        "violation_foreseen": 1.0,
        "iterations": 11.0,
        "stalled": 1.0,
    }

    plant = deserialize_message(messages.encode_plant_status(STAMP, 3, 1000, 5, 7), JointState)
    assert list(plant.name) == list(topics.PLANT_STATUS_NAMES)
    assert dict(zip(plant.name, plant.position, strict=True)) == {
        "late_commands": 3.0,
        "steps": 1000.0,
        "missed_commands": 5.0,
        "overruns": 7.0,
    }


def test_compiled_layouts_equal_the_bag_codec_and_take_the_fast_path() -> None:
    layout = messages.joint_layout(topics.ACTUATOR_STATE_NAMES, 3)
    data = layout.encode(STAMP, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    assert data == cdr.encode_joint_state(
        STAMP, topics.ACTUATOR_STATE_NAMES, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0)
    )
    assert layout.decode(data) == (STAMP, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    # another layout's bytes are refused by the fast path (and decoded by the generic one)
    other = cdr.encode_joint_state(STAMP, ("piston",), (1.0,), (2.0,))
    assert layout.decode(other) is None


def test_clock_round_trip() -> None:
    data = messages.encode_clock(STAMP)
    msg = deserialize_message(data, Clock)
    assert (msg.clock.sec, msg.clock.nanosec) == (3, 123_456_789)
    assert messages.decode_clock(data) == STAMP
    assert messages.decode_clock(serialize_message(msg)) == STAMP
