"""Conversions between the core's values and the contract's messages, as CDR bytes.

The nodes publish and subscribe *serialised* messages (rclpy's ``raw=True`` subscriptions and
``Publisher.publish(bytes)``): a lockstep step moves some fifteen messages, and rclpy's own
conversion between Python message objects and CDR costs 20-40 us per message, more than the
control step itself.  The bytes are those of :mod:`hydro_press_control.bag.cdr` (what Fast
DDS puts on the wire and ``ros2 bag`` records, padding zeroed).  The contract's messages have
fixed layouts (names, array lengths), so each layout is compiled once into a single ``struct``
format (``bag.cdr.JointLayout``, built from the generic codec's blocks): one C call per message.
A message that does not match its layout byte for byte (other names or lengths, padding that is
not zero) goes through ``bag.cdr``'s generic decoder, and any other encoding a foreign publisher
may use (big-endian CDR, XCDR2) through rclpy's deserialiser, so every conforming publisher is
understood.

Message layouts are the topic contract of :mod:`hydro_press_control.topics`, whose table
(``CONTRACT_TOPICS``) the codecs here are built from (:data:`CODECS`: a record's fields named as
the topic's signals are packed in the table's order):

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

import struct
from collections.abc import Callable, Sequence
from operator import attrgetter, itemgetter
from typing import Any

from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String

from hydro_press_control import topics
from hydro_press_control.bag import cdr
from hydro_press_control.records import (
    ControllerOutput,
    ControllerState,
    GovernorOutput,
    Measurement,
    record_builder,
)

_NS_PER_S = 1_000_000_000
_PRESSURE, _EMPTY_FRAME, _CDR_LE = cdr.FIXED_FLUID_PRESSURE, cdr.EMPTY_FRAME, cdr.ENCAPSULATION_LE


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


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * _NS_PER_S + int(stamp.nanosec)


#: The compiled JointState layouts (``bag.cdr``, the one wire module), re-exported for the nodes.
JointLayout = cdr.JointLayout
joint_layout = cdr.joint_layout


def decode_pressure(data: bytes) -> tuple[int, float]:
    """``(stamp [ns], pressure [Pa])`` of a serialised FluidPressure.

    Raises
    ------
    MessageError
        If ``data`` is not a FluidPressure.
    """
    if len(data) >= _PRESSURE.size:  # cdr's fixed layout, inlined: the most frequent message
        enc, sec, nanosec, frame, pressure, _variance = _PRESSURE.unpack_from(data)
        if enc == _CDR_LE and frame == _EMPTY_FRAME:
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
    return _PRESSURE.pack(_CDR_LE, sec, nanosec, _EMPTY_FRAME, pressure, variance)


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
    return str(_deserialize(data, String).data)


#: A serialised ``rosgraph_msgs/Clock`` at ``stamp_ns``.
encode_clock = cdr.encode_clock


def decode_clock(data: bytes) -> int:
    """The time [ns] of a serialised Clock."""
    try:
        return cdr.decode_clock(data)
    except cdr.CdrError:
        return _stamp_ns(_deserialize(data, Clock).clock)


# --------------------------------------------------------------------------------------------
# The contract's messages
# --------------------------------------------------------------------------------------------


class JointCodec:
    """The codec of one JointState topic of the contract, generated from its ``TopicSpec``.

    ``encode`` takes a record (``Measurement``, ``ControllerOutput``, ``GovernorOutput``) whose
    fields are named as the topic's signals and packs them with the topic's compiled layout.
    """

    def __init__(self, spec: topics.TopicSpec, frame_id: str = "") -> None:
        self.spec = spec
        self.names = spec.joint_names
        position = [s.name for s in spec.array_signals("position")]
        velocity = [s.name for s in spec.array_signals("velocity")]
        self.with_velocity = bool(velocity)
        self.position_of = _getter(position)
        self.velocity_of = _getter(velocity)
        self.layout = joint_layout(self.names, len(velocity), frame_id)
        self._framed: dict[str, JointLayout] = {frame_id: self.layout}

    def encode(self, stamp_ns: int, record: object) -> bytes:
        """The message of ``record``'s signals stamped ``stamp_ns``."""
        return self.layout.encode(stamp_ns, self.position_of(record), self.velocity_of(record))

    def with_frame(self, frame_id: str) -> JointLayout:
        """The layout of this topic with ``header.frame_id`` = ``frame_id`` (cached)."""
        layout = self._framed.get(frame_id)
        if layout is None:
            n_velocity = len(self.spec.array_signals("velocity"))
            layout = self._framed[frame_id] = joint_layout(self.names, n_velocity, frame_id)
        return layout

    def decode(self, data: bytes) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
        """``(stamp [ns], positions, velocities)`` in the topic's joint order."""
        fast = self.layout.decode(data)  # the contract's own layout: no lookup by name
        if fast is not None:
            return fast
        return decode_joints(data, self.names, self.with_velocity)


def _no_values(_record: object) -> tuple[float, ...]:
    return ()


def _same(values: tuple[float, ...]) -> tuple[float, ...]:
    return values


def _in_table_order(
    topic: str, arguments: tuple[str, ...], function: str
) -> Callable[[tuple[float, ...]], tuple[float, ...]]:
    """``values in the order of arguments -> values in topic's table order``, fixed once.

    Raises
    ------
    TypeError
        If the topic's signals are not the function's arguments (a signal added to the table
        needs its argument, and the code that produces it, in ``function``).
    """
    names = topics.TOPIC_SPECS[topic].signal_names
    if sorted(names) != sorted(arguments):
        raise TypeError(
            f"messages.{function} takes {', '.join(arguments)} but topic {topic} carries "
            f"{', '.join(names)}: give {function} an argument per signal"
        )
    order = [arguments.index(name) for name in names]
    if order == list(range(len(order))):
        return _same
    pick: Callable[[tuple[float, ...]], tuple[float, ...]] = itemgetter(*order)
    return pick


def _getter(names: Sequence[str]) -> Callable[[object], tuple[float, ...]]:
    """``record -> tuple of its fields`` (an empty tuple for no names)."""
    if not names:
        return _no_values
    if len(names) == 1:
        get_one = attrgetter(names[0])
        return lambda record: (get_one(record),)
    get: Callable[[object], tuple[float, ...]] = attrgetter(*names)
    return get


#: The codecs of the contract's JointState topics, by topic name.
CODECS: dict[str, JointCodec] = {
    spec.name: JointCodec(spec)
    for spec in topics.TOPIC_SPECS.values()
    if spec.msgtype == topics.JOINT_STATE
}
_STATE = CODECS[topics.ACTUATOR_STATE]
_STATE_LAYOUT, _STATE_POSITION, _STATE_VELOCITY = (
    _STATE.layout,
    _STATE.position_of,
    _STATE.velocity_of,
)
_COMMAND_CODEC = CODECS[topics.ACTUATOR_COMMAND]
_COMMAND = _COMMAND_CODEC.layout
_CONTROLLER_STATE_CODEC = CODECS[topics.CONTROLLER_STATE]
_FLOW = CODECS[topics.FLOW_COMMAND].layout
_FLOW_SIGNALS = CODECS[topics.FLOW_COMMAND].position_of
_GOVERNOR = CODECS[topics.GOVERNOR_STATUS]
_GOVERNOR_SIGNALS = _GOVERNOR.position_of
_PLANT_STATUS = CODECS[topics.PLANT_STATUS].layout


def encode_actuator_state(stamp_ns: int, m: Measurement) -> bytes:
    """``actuator_state`` of a measurement: piston, swashplate, valve position and velocity."""
    return _STATE_LAYOUT.encode(stamp_ns, _STATE_POSITION(m), _STATE_VELOCITY(m))


def decode_actuator_state(data: bytes) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
    """``(stamp [ns], positions, velocities)`` of ``actuator_state`` (piston, swashplate, valve)."""
    return _STATE.decode(data)


#: ``(pressure, *positions, *velocities) -> Measurement``, each field by its signal's name.
_MEASUREMENT = record_builder(
    Measurement,
    (
        *topics.TOPIC_SPECS[topics.PRESSURE].signal_names,
        *(s.name for s in _STATE.spec.array_signals("position")),
        *(s.name for s in _STATE.spec.array_signals("velocity")),
    ),
    f"topics {topics.PRESSURE} and {topics.ACTUATOR_STATE}",
)


def measurement_from(
    pressure: float, position: Sequence[float], velocity: Sequence[float]
) -> Measurement:
    """The core's :class:`Measurement` from ``pressure`` and ``actuator_state``'s arrays.

    Each field takes the signal of its name (``topics.CONTRACT_TOPICS``), so the record's field
    order and the message's order are independent.
    """
    return _MEASUREMENT((pressure, *position, *velocity))


_COMMAND_ORDER = _in_table_order(topics.ACTUATOR_COMMAND, ("u_alpha", "u_v"), "encode_command")
_U_ALPHA, _U_V = (_COMMAND_CODEC.spec.signal_names.index(n) for n in ("u_alpha", "u_v"))


def encode_command(stamp_ns: int, u_alpha: float, u_v: float) -> bytes:
    """``actuator_command``: swashplate u_alpha [rad], valve u_v [V]."""
    return _COMMAND.encode(stamp_ns, _COMMAND_ORDER((u_alpha, u_v)))


def decode_command(data: bytes) -> tuple[int, float, float]:
    """``(stamp [ns], u_alpha [rad], u_v [V])`` of ``actuator_command``."""
    stamp, position, _vel = _COMMAND_CODEC.decode(data)
    return stamp, position[_U_ALPHA], position[_U_V]


#: The decoded ``controller_state`` positions -> :class:`ControllerState`, field by name.
_CONTROLLER_STATE_RECORD = record_builder(
    ControllerState,
    _CONTROLLER_STATE_CODEC.spec.signal_names,
    f"topic {topics.CONTROLLER_STATE}",
)


def encode_controller_state(stamp_ns: int, state: ControllerState) -> bytes:
    """``controller_state`` for the step ``stamp_ns``: ``state``'s fields by signal name."""
    return _CONTROLLER_STATE_CODEC.encode(stamp_ns, state)


def decode_controller_state(data: bytes) -> tuple[int, ControllerState]:
    """``(stamp [ns], state)`` of ``controller_state`` (the record the governor takes)."""
    stamp, state, _vel = _CONTROLLER_STATE_CODEC.decode(data)
    return stamp, _CONTROLLER_STATE_RECORD(state)


def encode_flow_command(stamp_ns: int, out: ControllerOutput) -> bytes:
    """``flow_command``: Q_in,d, Q_p,d, Q_v,d [m^3/s] of (16)-(17)."""
    return _FLOW.encode(stamp_ns, _FLOW_SIGNALS(out))


def encode_governor_status(stamp_ns: int, mode: str, out: GovernorOutput) -> bytes:
    """``governor_status`` (``topics.GOVERNOR_STATUS_NAMES``), frame_id = the governor mode.

    Flags are sent as 0/1 and the count as a float (``struct`` packs bools and ints as doubles).
    """
    return _GOVERNOR.with_frame(mode).encode(stamp_ns, _GOVERNOR_SIGNALS(out))


def encode_plant_status(
    stamp_ns: int, late: int, steps: int, missed: int, overruns: int = 0
) -> bytes:
    """``plant_status`` (``topics.PLANT_STATUS_NAMES``): late, steps, missed, overrun counts."""
    return _PLANT_STATUS.encode(
        stamp_ns, _PLANT_STATUS_ORDER((float(late), float(steps), float(missed), float(overruns)))
    )


_PLANT_STATUS_ORDER = _in_table_order(
    topics.PLANT_STATUS,
    ("late_commands", "steps", "missed_commands", "overruns"),
    "encode_plant_status",
)
