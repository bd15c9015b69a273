"""Conversions between the core's values and the contract's messages, as CDR bytes.

The nodes publish and subscribe *serialised* messages (rclpy's ``raw=True`` subscriptions and
``Publisher.publish(bytes)``): a lockstep step moves some fifteen messages, and rclpy's own
conversion between Python message objects and CDR costs 20-40 us per message, more than the
control step itself.  The bytes are those of :mod:`hydro_press_control.bag.cdr` (what Fast
DDS puts on the wire and ``ros2 bag`` records, padding zeroed).  The contract's messages have
fixed layouts (names, array lengths), so each layout is compiled once into a single ``struct``
format (:class:`JointLayout`, checked against ``bag.cdr`` when built): one C call per message.
A message that does not match its layout byte for byte (other names or lengths, padding that is
not zero) goes through ``bag.cdr``'s generic decoder, and any other encoding a foreign publisher
may use (big-endian CDR, XCDR2) through rclpy's deserialiser, so every conforming publisher is
understood.

Message layouts are the topic contract of :mod:`hydro_press_control.topics`:

- ``pressure``, ``pressure_setpoint``, ``pressure_reference``: ``sensor_msgs/FluidPressure``,
  **gauge** pressure [Pa] (the message documents absolute pressure; the whole package works in
  gauge pressure, tank = 0 Pa), ``variance`` the sensor noise variance [Pa^2] (0: unknown).
- ``actuator_state``: JointState ``piston, swashplate, valve``; position [m, rad, m], velocity
  [m/s, rad/s, m/s].  Decoding maps by name, so a driver may order or extend the joints freely.
- ``actuator_command``: JointState ``swashplate, valve``, position = (u_alpha [rad], u_v [V]).
- ``controller_state``, ``flow_command``, ``governor_status``, ``plant_status``: JointState with
  the names of :mod:`topics`, the values in ``position``.
- ``/clock``: ``rosgraph_msgs/Clock``.

Every stamp is an integer number of nanoseconds (lockstep step ``k``: ``topics.step_stamp_ns``).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Sequence
from functools import lru_cache
from typing import Any

import numpy as np
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String

from hydro_press_control import topics
from hydro_press_control.bag import cdr
from hydro_press_control.records import ControllerOutput, GovernorOutput, Measurement

_NS_PER_S = 1_000_000_000
_CLOCK = struct.Struct("<4siI")
_CDR_LE = b"\x00\x01\x00\x00"


class MessageError(ValueError):
    """A received message does not carry what the contract says (missing joint, short array)."""


# --------------------------------------------------------------------------------------------
# Generic layer: bytes <-> (stamp, values), with the rclpy fallback for foreign encodings
# --------------------------------------------------------------------------------------------


def _deserialize(data: bytes, message_type: type) -> Any:
    """Deserialise with rclpy, raising :class:`MessageError` for bytes that are not a message."""
    try:
        return deserialize_message(data, message_type)
    except (RuntimeError, ValueError, TypeError) as err:  # rclpy's RMWError is a RuntimeError
        raise MessageError(
            f"not a valid {message_type.__name__} ({len(data)} bytes): {err}"
        ) from err


def _stamp_ns(stamp: object) -> int:
    return int(stamp.sec) * _NS_PER_S + int(stamp.nanosec)  # type: ignore[attr-defined]


class JointLayout:
    """A JointState of fixed frame_id, names and array lengths, packed as one ``struct``.

    Parameters
    ----------
    names : tuple of str
        Joint names.
    n_velocity : int
        Length of ``velocity`` (0 or ``len(names)``); ``position`` has one value per name and
        ``effort`` is empty.
    frame_id : str
        ``header.frame_id``.
    """

    def __init__(self, names: tuple[str, ...], n_velocity: int = 0, frame_id: str = "") -> None:
        self.names = names
        n = len(names)
        zeros = (0.0,) * n
        template = cdr.encode_joint_state(0, names, zeros, zeros[:n_velocity], frame_id=frame_id)
        # CDR offsets (alignment relative to the body after the 4-byte encapsulation header)
        body = 8 + 4 + len(frame_id.encode()) + 1
        body += -body % 4 + 4
        for name in names:
            body += -body % 4 + 4 + len(name.encode()) + 1
        body += -body % 4 + 4
        pos_at = body + (-body % 8 if n else 0)
        body = pos_at + 8 * n
        body += -body % 4 + 4
        vel_at = body + (-body % 8 if n_velocity else 0)
        body = vel_at + 8 * n_velocity
        body += -body % 4 + 4
        if body + 4 != len(template):
            raise AssertionError(f"JointLayout of {names} disagrees with bag.cdr")
        a, b, c = pos_at + 4, vel_at + 4, body + 4
        self._mid = template[12:a]
        self._gap = template[a + 8 * n : b]
        self._tail = template[b + 8 * n_velocity : c]
        self._n, self._nv = n, n_velocity
        self._struct = struct.Struct(
            f"<4siI{len(self._mid)}s{n}d{len(self._gap)}s{n_velocity}d{len(self._tail)}s"
        )
        self.size = self._struct.size
        if self.encode(0, zeros, zeros[:n_velocity]) != template:
            raise AssertionError(f"JointLayout of {names} disagrees with bag.cdr")

    def encode(
        self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float] = ()
    ) -> bytes:
        """The serialised message."""
        sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
        return self._struct.pack(
            _CDR_LE, sec, nanosec, self._mid, *position, self._gap, *velocity, self._tail
        )

    def decode(self, data: bytes) -> tuple[int, tuple[float, ...], tuple[float, ...]] | None:
        """``(stamp [ns], position, velocity)``, or None if ``data`` is not of this layout."""
        if len(data) < self.size:
            return None
        fields = self._struct.unpack_from(data)
        n, nv = self._n, self._nv
        if (
            fields[0] != _CDR_LE
            or fields[3] != self._mid
            or fields[4 + n] != self._gap
            or fields[-1] != self._tail
        ):
            return None
        return (fields[1] * _NS_PER_S + fields[2], fields[4 : 4 + n], fields[5 + n : 5 + n + nv])


@lru_cache(maxsize=32)
def joint_layout(names: tuple[str, ...], n_velocity: int = 0, frame_id: str = "") -> JointLayout:
    """The (cached) :class:`JointLayout` of a contract message."""
    return JointLayout(names, n_velocity, frame_id)


#: FluidPressure with an empty frame_id: stamp, frame_id "" (length 1, NUL, padding), 2 doubles.
_PRESSURE = struct.Struct("<4siI8sdd")
_PRESSURE_FRAME = b"\x01\x00\x00\x00\x00\x00\x00\x00"


def decode_pressure(data: bytes) -> tuple[int, float]:
    """``(stamp [ns], pressure [Pa])`` of a serialised FluidPressure.

    Raises
    ------
    MessageError
        If ``data`` is not a FluidPressure.
    """
    if len(data) >= _PRESSURE.size:
        enc, sec, nanosec, frame, pressure, _variance = _PRESSURE.unpack_from(data)
        if enc == _CDR_LE and frame == _PRESSURE_FRAME:
            return sec * _NS_PER_S + nanosec, pressure
    try:
        stamp, _frame, pressure = cdr.decode_fluid_pressure(data)
    except (cdr.CdrError, struct.error):
        msg = _deserialize(data, FluidPressure)
        return _stamp_ns(msg.header.stamp), float(msg.fluid_pressure)
    return stamp, pressure


def encode_pressure(stamp_ns: int, pressure: float, variance: float = 0.0) -> bytes:
    """A serialised FluidPressure of ``pressure`` [Pa] (gauge) stamped ``stamp_ns``."""
    sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
    return _PRESSURE.pack(_CDR_LE, sec, nanosec, _PRESSURE_FRAME, pressure, variance)


def decode_joints(
    data: bytes, names: tuple[str, ...], with_velocity: bool = False
) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
    """``(stamp [ns], positions, velocities)`` of a JointState, ordered as ``names``.

    Raises
    ------
    MessageError
        If a name is missing or its position (or velocity, with ``with_velocity``) is absent,
        or ``data`` is not a JointState.
    """
    fast = joint_layout(names, len(names) if with_velocity else 0).decode(data)
    if fast is not None:
        return fast
    try:
        stamp, _frame, got, position, velocity = cdr.decode_joint_state(data)
    except (cdr.CdrError, struct.error):
        msg = _deserialize(data, JointState)
        stamp = _stamp_ns(msg.header.stamp)
        got, position, velocity = tuple(msg.name), tuple(msg.position), tuple(msg.velocity)
    index = {name: i for i, name in enumerate(got)}
    missing = [name for name in names if name not in index]
    if missing:
        raise MessageError(
            f"JointState lacks joint(s) {', '.join(missing)} (has: {', '.join(got) or 'none'})"
        )
    try:
        pos = tuple(position[index[name]] for name in names)
        vel = tuple(velocity[index[name]] for name in names) if with_velocity else ()
    except IndexError as err:
        raise MessageError(
            f"JointState has {len(got)} names but {len(position)} positions and "
            f"{len(velocity)} velocities"
        ) from err
    return stamp, pos, vel


def decode_string(data: bytes) -> str:
    """The text of a serialised ``std_msgs/String``; raises :class:`MessageError`."""
    return _deserialize(data, String).data


def encode_clock(stamp_ns: int) -> bytes:
    """A serialised ``rosgraph_msgs/Clock`` at ``stamp_ns``."""
    sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
    return _CLOCK.pack(_CDR_LE, sec, nanosec)


def decode_clock(data: bytes) -> int:
    """The time [ns] of a serialised Clock."""
    if len(data) >= _CLOCK.size and data[:2] == _CDR_LE[:2]:
        _enc, sec, nanosec = _CLOCK.unpack_from(data)
        return sec * _NS_PER_S + nanosec
    return _stamp_ns(_deserialize(data, Clock).clock)


# --------------------------------------------------------------------------------------------
# The contract's messages
# --------------------------------------------------------------------------------------------


_STATE = joint_layout(topics.ACTUATOR_STATE_NAMES, len(topics.ACTUATOR_STATE_NAMES))
_COMMAND = joint_layout(topics.ACTUATOR_COMMAND_NAMES)
_CONTROLLER_STATE = joint_layout(topics.CONTROLLER_STATE_NAMES)
_FLOW = joint_layout(topics.FLOW_COMMAND_NAMES)
_PLANT_STATUS = joint_layout(topics.PLANT_STATUS_NAMES)


def encode_actuator_state(stamp_ns: int, m: Measurement) -> bytes:
    """``actuator_state`` of a measurement: piston, swashplate, valve position and velocity."""
    return _STATE.encode(
        stamp_ns,
        (m.piston_position, m.swashplate_angle, m.valve_position),
        (m.piston_velocity, m.swashplate_rate, m.valve_velocity),
    )


def decode_actuator_state(data: bytes) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
    """``(stamp [ns], positions, velocities)`` of ``actuator_state`` (piston, swashplate, valve)."""
    return decode_joints(data, topics.ACTUATOR_STATE_NAMES, with_velocity=True)


def measurement_from(
    pressure: float, position: Sequence[float], velocity: Sequence[float]
) -> Measurement:
    """The core's :class:`Measurement` from ``pressure`` and ``actuator_state``'s arrays."""
    return Measurement(
        pressure, position[0], velocity[0], position[1], velocity[1], position[2], velocity[2]
    )


def encode_command(stamp_ns: int, u_alpha: float, u_v: float) -> bytes:
    """``actuator_command``: swashplate u_alpha [rad], valve u_v [V]."""
    return _COMMAND.encode(stamp_ns, (u_alpha, u_v))


def decode_command(data: bytes) -> tuple[int, float, float]:
    """``(stamp [ns], u_alpha [rad], u_v [V])`` of ``actuator_command``."""
    stamp, (u_alpha, u_v), _vel = decode_joints(data, topics.ACTUATOR_COMMAND_NAMES)
    return stamp, u_alpha, u_v


def encode_controller_state(stamp_ns: int, state: Iterable[float]) -> bytes:
    """``controller_state`` (``topics.CONTROLLER_STATE_NAMES``) for the step ``stamp_ns``."""
    return _CONTROLLER_STATE.encode(stamp_ns, [float(value) for value in state])


def decode_controller_state(data: bytes) -> tuple[int, np.ndarray]:
    """``(stamp [ns], state)`` of ``controller_state``."""
    stamp, state, _vel = decode_joints(data, topics.CONTROLLER_STATE_NAMES)
    return stamp, np.array(state, dtype=float)


def encode_flow_command(stamp_ns: int, out: ControllerOutput) -> bytes:
    """``flow_command``: Q_in,d, Q_p,d, Q_v,d [m^3/s] of (16)-(17)."""
    return _FLOW.encode(stamp_ns, (out.q_in, out.q_pump, out.q_valve))


def encode_governor_status(stamp_ns: int, mode: str, out: GovernorOutput) -> bytes:
    """``governor_status`` (``topics.GOVERNOR_STATUS_NAMES``), frame_id = the governor mode."""
    return joint_layout(topics.GOVERNOR_STATUS_NAMES, 0, mode).encode(
        stamp_ns,
        (
            out.alpha,
            out.filtered_setpoint,
            1.0 if out.violation_foreseen else 0.0,
            1.0 if out.hold_infeasible else 0.0,
            float(out.iterations),
            out.compute_time_s,
            1.0 if out.stalled else 0.0,
        ),
    )


def encode_plant_status(stamp_ns: int, late: int, steps: int, missed: int) -> bytes:
    """``plant_status`` (``topics.PLANT_STATUS_NAMES``): late, steps, missed command counts."""
    return _PLANT_STATUS.encode(stamp_ns, (float(late), float(steps), float(missed)))


def is_finite(*values: float) -> bool:
    """True when every value is finite (a NaN or inf never reaches the actuators)."""
    return all(math.isfinite(v) for v in values)
