"""The CDR wire layout of the contract's messages, written once (no rclpy).

Both the nodes (``nodes/messages.py``, over DDS) and the bags (``bag/``) use these codecs.
A lockstep run at 1 kHz makes some 9000 messages per simulated second; the generic ``rosbags``
(de)serialiser costs 7-20 us per message, these dedicated codecs a third of that or less
(``benchmarks/bench_analysis.py``).  They produce the bytes that Fast DDS puts on the wire and
``rosbags`` writes (little-endian CDR, encapsulation ``00 01 00 00``, zeroed padding, alignment
relative to the end of the 4-byte encapsulation header, no alignment after the count of an
empty sequence); the tests check them byte for byte against ``rosbags`` and against messages
received from rclpy.

A JointState of fixed frame_id, names and array lengths (every topic of the contract) is
compiled once into a :class:`JointLayout`: a single ``struct`` format, one C call per message,
built from the same blocks as the generic :func:`encode_joint_state`.  FluidPressure and Clock
have fixed layouts as well.

Decoding accepts trailing bytes (``rclpy.serialization.serialize_message`` appends some) and
raises :class:`CdrError` on anything it does not understand (big-endian data, short buffers,
strings that are not UTF-8);
callers then fall back to a generic decoder (``rosbags``, rclpy), whose error message is precise.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

_ENCAPSULATION_LE = b"\x00\x01\x00\x00"
_HEADER = 4
_NS_PER_S = 1_000_000_000
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_TWO_F64 = struct.Struct("<dd")


class CdrError(ValueError):
    """The bytes are not a little-endian CDR message of the expected layout."""


def _pad(offset: int, alignment: int) -> int:
    """Padding bytes that bring body ``offset`` to a multiple of ``alignment``."""
    return -offset % alignment


def _string(text: str, offset: int) -> bytes:
    """A CDR string (aligned length incl. NUL, bytes, NUL) starting at body ``offset``."""
    data = text.encode() + b"\x00"
    return b"\x00" * _pad(offset, 4) + _U32.pack(len(data)) + data


@lru_cache(maxsize=64)
def _frame_block(frame_id: str) -> bytes:
    """The header's frame_id string, at body offset 8 (after the stamp)."""
    return _string(frame_id, 8)


@lru_cache(maxsize=64)
def _names_block(frame_id: str, names: tuple[str, ...]) -> bytes:
    """frame_id and the JointState name sequence, from body offset 8."""
    out = bytearray(_frame_block(frame_id))
    offset = 8 + len(out)
    count = b"\x00" * _pad(offset, 4) + _U32.pack(len(names))
    out += count
    offset += len(count)
    for name in names:
        block = _string(name, offset)
        out += block
        offset += len(block)
    return bytes(out)


def _stamp(stamp_ns: int) -> bytes:
    sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
    return _STAMP.pack(sec, nanosec)


#: Encapsulation header of little-endian CDR.
ENCAPSULATION_LE = _ENCAPSULATION_LE
#: An empty frame_id with the padding before a FluidPressure's doubles.
EMPTY_FRAME = _frame_block("") + b"\x00" * _pad(8 + len(_frame_block("")), 8)
#: FluidPressure with an empty frame_id: encapsulation, stamp, :data:`EMPTY_FRAME`, 2 doubles.
FIXED_FLUID_PRESSURE = struct.Struct(f"<4siI{len(EMPTY_FRAME)}sdd")
_EMPTY_FRAME, _FIXED_PRESSURE = EMPTY_FRAME, FIXED_FLUID_PRESSURE
_CLOCK = struct.Struct("<4siI")


def encode_fluid_pressure(
    stamp_ns: int, pressure: float, frame_id: str = "", variance: float = 0.0
) -> bytes:
    """``sensor_msgs/msg/FluidPressure`` as CDR bytes."""
    if not frame_id:
        sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
        return _FIXED_PRESSURE.pack(
            _ENCAPSULATION_LE, sec, nanosec, _EMPTY_FRAME, float(pressure), float(variance)
        )
    frame = _frame_block(frame_id)
    offset = 8 + len(frame)
    return b"".join(
        (
            _ENCAPSULATION_LE,
            _stamp(stamp_ns),
            frame,
            b"\x00" * _pad(offset, 8),
            _TWO_F64.pack(float(pressure), float(variance)),
        )
    )


def _sequence_head(count: int, offset: int) -> bytes:
    """Count of a float64 sequence at body ``offset`` and the padding before its first value."""
    head = b"\x00" * _pad(offset, 4) + _U32.pack(count)
    if count:
        head += b"\x00" * _pad(offset + len(head), 8)
    return head


class JointLayout:
    """A JointState of fixed frame_id, names and array lengths, packed as one ``struct``.

    Parameters
    ----------
    names : tuple of str
        Joint names.
    n_velocity : int
        Length of ``velocity``; ``effort`` is empty.
    frame_id : str
        ``header.frame_id``.
    n_position : int, optional
        Length of ``position``; default: one value per name.
    """

    def __init__(
        self,
        names: tuple[str, ...],
        n_velocity: int = 0,
        frame_id: str = "",
        n_position: int | None = None,
    ) -> None:
        n = len(names) if n_position is None else n_position
        self.names = names
        head = _names_block(frame_id, names)
        offset = 8 + len(head)
        position_head = _sequence_head(n, offset)
        offset += len(position_head) + 8 * n
        velocity_head = _sequence_head(n_velocity, offset)
        offset += len(velocity_head) + 8 * n_velocity
        # the blocks between the arrays: names and position count, velocity count, effort count
        self._mid = head + position_head
        self._gap = velocity_head
        self._tail = _sequence_head(0, offset)
        self._n, self._nv = n, n_velocity
        self._struct = struct.Struct(
            f"<4siI{len(self._mid)}s{n}d{len(self._gap)}s{n_velocity}d{len(self._tail)}s"
        )
        self.size = self._struct.size

    def encode(
        self,
        stamp_ns: int,
        position: Sequence[float] | np.ndarray,
        velocity: Sequence[float] | np.ndarray = (),
    ) -> bytes:
        """The serialised message."""
        sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
        return self._struct.pack(
            _ENCAPSULATION_LE, sec, nanosec, self._mid, *position, self._gap, *velocity, self._tail
        )

    def decode(
        self, data: bytes | memoryview
    ) -> tuple[int, tuple[float, ...], tuple[float, ...]] | None:
        """``(stamp [ns], position, velocity)``, or None if ``data`` is not of this layout."""
        if len(data) < self.size:
            return None
        fields = self._struct.unpack_from(data)
        n, nv = self._n, self._nv
        if (
            fields[0] != _ENCAPSULATION_LE
            or fields[3] != self._mid
            or fields[4 + n] != self._gap
            or fields[-1] != self._tail
        ):
            return None
        return (fields[1] * _NS_PER_S + fields[2], fields[4 : 4 + n], fields[5 + n : 5 + n + nv])


@lru_cache(maxsize=64)
def joint_layout(
    names: tuple[str, ...], n_velocity: int = 0, frame_id: str = "", n_position: int | None = None
) -> JointLayout:
    """The (cached) :class:`JointLayout` of a JointState."""
    return JointLayout(names, n_velocity, frame_id, n_position)


def encode_joint_state(
    stamp_ns: int,
    names: Sequence[str],
    position: Sequence[float] | np.ndarray,
    velocity: Sequence[float] | np.ndarray = (),
    effort: Sequence[float] | np.ndarray = (),
    frame_id: str = "",
) -> bytes:
    """``sensor_msgs/msg/JointState`` as CDR bytes."""
    layout = joint_layout(tuple(names), len(velocity), frame_id, len(position))
    if len(effort) == 0:
        return layout.encode(stamp_ns, position, velocity)
    data = layout.encode(stamp_ns, position, velocity)[: -len(layout._tail)]
    offset = len(data) - _HEADER
    return data + _sequence_head(len(effort), offset) + _doubles(len(effort)).pack(*effort)


def _check_encapsulation(buf: bytes | memoryview) -> None:
    if len(buf) < _HEADER + 12 or bytes(buf[:2]) != _ENCAPSULATION_LE[:2]:
        raise CdrError("not little-endian CDR (encapsulation header 00 01 expected)")


def _read_string(buf: bytes | memoryview, pos: int, end: int) -> tuple[str, int]:
    """String at absolute ``pos`` (aligned already): (text, absolute position after it)."""
    (size,) = _U32.unpack_from(buf, pos)
    stop = pos + 4 + size
    if size == 0 or stop > end:
        raise CdrError(f"string of {size} bytes at byte {pos} does not fit the message")
    try:
        return bytes(buf[pos + 4 : stop - 1]).decode(), stop
    except UnicodeDecodeError as err:
        raise CdrError(f"string at byte {pos} is not UTF-8: {err}") from err


def _align_abs(pos: int, alignment: int) -> int:
    """Absolute position ``pos`` aligned in body terms (the body starts at byte 4)."""
    return pos + _pad(pos - _HEADER, alignment)


def _header(buf: bytes | memoryview) -> tuple[int, str, int]:
    """(stamp [ns], frame_id, absolute position after the header)."""
    _check_encapsulation(buf)
    sec, nanosec = _STAMP.unpack_from(buf, _HEADER)
    frame_id, pos = _read_string(buf, _HEADER + 8, len(buf))
    return sec * _NS_PER_S + nanosec, frame_id, pos


def decode_fixed_fluid_pressure(buf: bytes | memoryview) -> tuple[int, float] | None:
    """``(stamp [ns], fluid_pressure [Pa])`` of a FluidPressure with frame_id "", else None."""
    if len(buf) >= _FIXED_PRESSURE.size:
        enc, sec, nanosec, frame, pressure, _variance = _FIXED_PRESSURE.unpack_from(buf)
        if enc == _ENCAPSULATION_LE and frame == _EMPTY_FRAME:
            return sec * _NS_PER_S + nanosec, pressure
    return None


def encode_clock(stamp_ns: int) -> bytes:
    """``rosgraph_msgs/msg/Clock`` as CDR bytes."""
    sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
    return _CLOCK.pack(_ENCAPSULATION_LE, sec, nanosec)


def decode_clock(buf: bytes | memoryview) -> int:
    """The time [ns] of a Clock message."""
    if len(buf) < _CLOCK.size or bytes(buf[:2]) != _ENCAPSULATION_LE[:2]:
        raise CdrError("not a little-endian CDR Clock message")
    _enc, sec, nanosec = _CLOCK.unpack_from(buf)
    return sec * _NS_PER_S + nanosec


def decode_fluid_pressure(buf: bytes | memoryview) -> tuple[int, str, float]:
    """``(stamp [ns], frame_id, fluid_pressure [Pa])`` of a FluidPressure message."""
    stamp, frame_id, pos = _header(buf)
    pos = _align_abs(pos, 8)
    if pos + 16 > len(buf):
        raise CdrError("FluidPressure message too short")
    pressure, _variance = _TWO_F64.unpack_from(buf, pos)
    return stamp, frame_id, pressure


#: Recently seen JointState name blocks: (start position, bytes incl. leading padding, names).
#: A topic keeps its names, so after its first message they are matched, not parsed.
_NAME_BLOCKS: list[tuple[int, bytes, tuple[str, ...]]] = []
_NAME_BLOCKS_MAX = 16


def _names(buf: bytes | memoryview, start: int) -> tuple[tuple[str, ...], int]:
    """The name sequence from absolute ``start`` (unaligned): (names, position after it)."""
    for pos, block, names in _NAME_BLOCKS:
        if pos == start and buf[start : start + len(block)] == block:
            return names, start + len(block)
    end = len(buf)
    pos = _align_abs(start, 4)
    if pos + 4 > end:
        raise CdrError("JointState message too short")
    (count,) = _U32.unpack_from(buf, pos)
    pos += 4
    parsed = []
    for _ in range(count):
        pos = _align_abs(pos, 4)
        if pos + 4 > end:
            raise CdrError("JointState names do not fit the message")
        name, pos = _read_string(buf, pos, end)
        parsed.append(name)
    names = tuple(parsed)
    if len(_NAME_BLOCKS) >= _NAME_BLOCKS_MAX:
        del _NAME_BLOCKS[0]
    _NAME_BLOCKS.append((start, bytes(buf[start:pos]), names))
    return names, pos


@lru_cache(maxsize=64)
def _doubles(count: int) -> struct.Struct:
    return struct.Struct(f"<{count}d")


def _f64_sequence_at(buf: bytes | memoryview, pos: int) -> tuple[tuple[float, ...], int]:
    pos = _align_abs(pos, 4)
    if pos + 4 > len(buf):
        raise CdrError("JointState message too short")
    (count,) = _U32.unpack_from(buf, pos)
    pos += 4
    if count == 0:
        return (), pos
    pos = _align_abs(pos, 8)
    stop = pos + 8 * count
    if stop > len(buf):
        raise CdrError(f"sequence of {count} doubles at byte {pos} does not fit the message")
    return _doubles(count).unpack_from(buf, pos), stop


def decode_joint_state(
    buf: bytes | memoryview,
) -> tuple[int, str, tuple[str, ...], tuple[float, ...], tuple[float, ...]]:
    """``(stamp [ns], frame_id, names, position, velocity)`` of a JointState message."""
    stamp, frame_id, pos = _header(buf)
    names, pos = _names(buf, pos)
    position, pos = _f64_sequence_at(buf, pos)
    velocity, pos = _f64_sequence_at(buf, pos)
    _effort, pos = _f64_sequence_at(buf, pos)  # checks the layout to the end
    return stamp, frame_id, names, position, velocity
