"""Fast CDR codecs of the contract's two data types: FluidPressure and JointState.

A lockstep run at 1 kHz makes some 9000 messages per simulated second; the generic ``rosbags``
(de)serialiser costs 7-20 us per message, these dedicated codecs a third of that or less
(``benchmarks/bench_analysis.py``).  They
produce the bytes that Fast DDS puts on the wire and ``rosbags`` writes (little-endian CDR,
encapsulation ``00 01 00 00``, zeroed padding, alignment relative to the end of the 4-byte
encapsulation header, no alignment after the count of an empty sequence); the tests check them
byte for byte against ``rosbags`` and against messages received from rclpy.

Decoding accepts trailing bytes (``rclpy.serialization.serialize_message`` appends some) and
raises :class:`CdrError` on anything it does not understand (big-endian data, short buffers,
strings that are not UTF-8);
callers then fall back to the generic ``rosbags`` decoder, whose error message is precise.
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


def encode_fluid_pressure(
    stamp_ns: int, pressure: float, frame_id: str = "", variance: float = 0.0
) -> bytes:
    """``sensor_msgs/msg/FluidPressure`` as CDR bytes."""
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


def _f64_sequence(values: Sequence[float] | np.ndarray, offset: int) -> tuple[bytes, int]:
    count = b"\x00" * _pad(offset, 4) + _U32.pack(len(values))
    offset += len(count)
    if len(values) == 0:
        return count, offset
    pad = b"\x00" * _pad(offset, 8)
    data = struct.pack(f"<{len(values)}d", *values)
    return count + pad + data, offset + len(pad) + len(data)


def encode_joint_state(
    stamp_ns: int,
    names: Sequence[str],
    position: Sequence[float] | np.ndarray,
    velocity: Sequence[float] | np.ndarray = (),
    effort: Sequence[float] | np.ndarray = (),
    frame_id: str = "",
) -> bytes:
    """``sensor_msgs/msg/JointState`` as CDR bytes."""
    head = _names_block(frame_id, tuple(names))
    parts = [_ENCAPSULATION_LE, _stamp(stamp_ns), head]
    offset = 8 + len(head)
    for values in (position, velocity, effort):
        block, offset = _f64_sequence(values, offset)
        parts.append(block)
    return b"".join(parts)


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
