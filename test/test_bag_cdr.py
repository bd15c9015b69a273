"""The fast CDR codecs against rosbags' generic serialiser and rclpy's own serialisation."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.bag.cdr import (
    CdrError,
    decode_fluid_pressure,
    decode_joint_state,
    encode_fluid_pressure,
    encode_joint_state,
)

STORE = get_typestore(Stores.ROS2_JAZZY)
FRAMES = ["", "a", "ab", "abc", "abcd", "smooth", "nominal", "lowpass"]
NAME_SETS = [
    (),
    ("a",),
    topics.ACTUATOR_COMMAND_NAMES,
    topics.ACTUATOR_STATE_NAMES,
    topics.FLOW_COMMAND_NAMES,
    topics.GOVERNOR_STATUS_NAMES,
]


def rosbags_joint_state(stamp_ns, names, position, velocity, frame_id):
    types = STORE.types
    message = types[topics.JOINT_STATE](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](
                sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9
            ),
            frame_id=frame_id,
        ),
        name=list(names),
        position=np.asarray(position, dtype=float),
        velocity=np.asarray(velocity, dtype=float),
        effort=np.empty(0),
    )
    return bytes(STORE.serialize_cdr(message, topics.JOINT_STATE))


@pytest.mark.parametrize("frame_id", FRAMES)
@pytest.mark.parametrize("names", NAME_SETS)
@pytest.mark.parametrize("with_velocity", [False, True])
def test_joint_state_bytes_equal_rosbags(frame_id, names, with_velocity) -> None:
    rng = np.random.default_rng(len(frame_id) * 31 + len(names))
    stamp = int(rng.integers(0, 2**40))
    position = rng.normal(size=len(names))
    velocity = rng.normal(size=len(names)) if with_velocity else np.empty(0)
    ours = encode_joint_state(stamp, names, position, velocity, frame_id=frame_id)
    assert ours == rosbags_joint_state(stamp, names, position, velocity, frame_id)
    decoded = decode_joint_state(ours)
    assert decoded[:3] == (stamp, frame_id, tuple(names))
    assert decoded[3] == tuple(position) and decoded[4] == tuple(velocity)


@pytest.mark.parametrize("frame_id", FRAMES)
def test_fluid_pressure_bytes_equal_rosbags(frame_id) -> None:
    types = STORE.types
    message = types[topics.FLUID_PRESSURE](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=12, nanosec=345),
            frame_id=frame_id,
        ),
        fluid_pressure=6.5e6,
        variance=0.0,
    )
    expected = bytes(STORE.serialize_cdr(message, topics.FLUID_PRESSURE))
    assert encode_fluid_pressure(12_000_000_345, 6.5e6, frame_id) == expected
    assert decode_fluid_pressure(expected) == (12_000_000_345, frame_id, 6.5e6)


def test_rclpy_serialised_messages_decode_and_round_trip() -> None:
    state = JointState()
    state.header.stamp.sec, state.header.stamp.nanosec = 3, 4
    state.header.frame_id = "nominal"
    state.name = list(topics.GOVERNOR_STATUS_NAMES)
    state.position = [0.5, 7e6, 1.0, 0.0, 11.0, 2.5e-5]
    raw = serialize_message(state)  # rclpy appends padding bytes to JointState
    assert len(raw) > len(encode_joint_state(0, state.name, state.position, frame_id="nominal"))
    stamp, frame, names, position, velocity = decode_joint_state(raw)
    assert (stamp, frame, names) == (3_000_000_004, "nominal", topics.GOVERNOR_STATUS_NAMES)
    assert position == tuple(state.position) and velocity == ()

    ours = encode_joint_state(3_000_000_004, state.name, state.position, frame_id="nominal")
    back = deserialize_message(ours, JointState)
    assert list(back.name) == state.name and list(back.position) == list(state.position)

    pressure = FluidPressure()
    pressure.header.stamp.sec = 7
    pressure.fluid_pressure = 2.5e6
    assert decode_fluid_pressure(serialize_message(pressure)) == (7_000_000_000, "", 2.5e6)
    back_pressure = deserialize_message(encode_fluid_pressure(5, 1.5e6, "cap"), FluidPressure)
    assert (back_pressure.fluid_pressure, back_pressure.header.frame_id) == (1.5e6, "cap")


def test_malformed_data_is_refused() -> None:
    good = encode_joint_state(1, topics.ACTUATOR_STATE_NAMES, [1.0, 2.0, 3.0])
    with pytest.raises(CdrError, match="little-endian"):
        decode_joint_state(b"\x00\x00\x00\x00" + good[4:])  # big-endian encapsulation
    for cut in (10, 30, len(good) - 9):
        with pytest.raises(CdrError):
            decode_joint_state(good[:cut])
    with pytest.raises(CdrError):
        decode_fluid_pressure(encode_fluid_pressure(1, 2.0)[:-12])
