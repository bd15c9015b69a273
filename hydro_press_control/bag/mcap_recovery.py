"""Reading an MCAP storage file that was cut short, up to its last intact record.

An MCAP file is read through its summary (at the end of the file); a recording whose writer was
killed, or a file truncated in a copy, has none, and ``rosbags`` refuses it whole.  Its data
section is a sequence of records, though, each with its length up front: :func:`recover`
reads them from the start, decompresses and checks each chunk (its CRC), and stops at the
first record that is incomplete or invalid.  Everything before it is intact and is returned
as a :class:`RecoveredMcap`, which offers the two things :class:`~hydro_press_control.bag.
reader.BagReader` uses of a ``rosbags`` reader: ``connections`` and ``messages()``.

Record layouts: https://mcap.dev/spec (Header 0x01, Schema 0x03, Channel 0x04, Message 0x05,
Chunk 0x06, Data End 0x0F; other records are skipped).
"""

from __future__ import annotations

import struct
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

from rosbags.interfaces import Connection, ConnectionExtRosbag2
from rosbags.rosbag2.storage_mcap import Schema, decompress, get_msgdef, get_qos

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_DATA_END = (
    0x01,
    0x03,
    0x04,
    0x05,
    0x06,
    0x0F,
)
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MESSAGE = struct.Struct("<HIQQ")
_CHUNK = struct.Struct("<QQQI")


class _InvalidRecordError(ValueError):
    """A record that does not parse: the intact part ends before it."""


def _string(buf: BytesIO) -> str:
    raw = buf.read(4)
    if len(raw) < 4:
        raise _InvalidRecordError("short string length")
    (size,) = _U32.unpack(raw)
    data = buf.read(size)
    if len(data) < size:
        raise _InvalidRecordError("short string")
    try:
        return data.decode()
    except UnicodeDecodeError as err:
        raise _InvalidRecordError(f"string is not UTF-8: {err}") from err


def _bytes(buf: BytesIO, width: struct.Struct) -> bytes:
    raw = buf.read(width.size)
    if len(raw) < width.size:
        raise _InvalidRecordError("short byte array length")
    (size,) = width.unpack(raw)
    data = buf.read(size)
    if len(data) < size:
        raise _InvalidRecordError("short byte array")
    return data


@dataclass
class RecoveredMcap:
    """The intact part of an MCAP file: its channels and messages (in bag-time order)."""

    path: Path
    size: int  # bytes of the file
    intact: int  # bytes read as intact records
    complete: bool  # the data section ended properly (Data End record reached)
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, tuple[int, str, str, bytes]] = field(default_factory=dict)
    records: list[tuple[int, int, bytes]] = field(default_factory=list)  # (time, channel, data)

    @property
    def connections(self) -> list[Connection]:
        """The channels as ``rosbags`` connections (with the message counts recovered)."""
        counts: dict[int, int] = {}
        for _time, channel, _data in self.records:
            counts[channel] = counts.get(channel, 0) + 1
        result = []
        for cid, (schema_id, topic, encoding, metadata) in sorted(self.channels.items()):
            schema = self.schemas.get(schema_id)
            result.append(
                Connection(
                    cid,
                    topic,
                    schema.name if schema else "",
                    get_msgdef(schema),
                    "",
                    counts.get(cid, 0),
                    ConnectionExtRosbag2(encoding, get_qos(metadata)),
                    self,
                )
            )
        return result

    def messages(
        self, connections: Collection[Connection] | None = None
    ) -> Iterator[tuple[Connection, int, bytes]]:
        """``(connection, bag time [ns], data)`` of the recovered messages, in time order."""
        by_id = {c.id: c for c in (connections or self.connections)}
        for timestamp, channel, data in sorted(self.records, key=lambda r: r[0]):
            connection = by_id.get(channel)
            if connection is not None:
                yield connection, timestamp, data

    def close(self) -> None:
        """Nothing to close (the file was read whole); for the reader interface."""


def recover(path: str | Path) -> RecoveredMcap:
    """Read the intact records of the MCAP file ``path``.

    Raises
    ------
    ValueError
        If the file does not even start like an MCAP file of the ``ros2`` profile.
    """
    path = Path(path)
    data = path.read_bytes()
    if not data.startswith(MAGIC):
        raise ValueError("not an MCAP file (no magic at its start)")
    result = RecoveredMcap(path, len(data), len(MAGIC), False)
    pos = len(MAGIC)
    while pos + 9 <= len(data):
        op = data[pos]
        (length,) = _U64.unpack_from(data, pos + 1)
        end = pos + 9 + length
        if end > len(data):
            break  # cut short inside this record
        body = data[pos + 9 : end]
        if op == _OP_HEADER:
            try:
                profile = _string(BytesIO(body))
            except _InvalidRecordError as err:
                raise ValueError(f"unreadable MCAP header: {err}") from err
            if profile != "ros2":
                raise ValueError(f"MCAP profile is {profile!r}, not ros2")
        elif op == _OP_DATA_END:
            result.intact = end
            result.complete = True
            break
        else:
            try:
                _take(op, body, result)
            except (_InvalidRecordError, struct.error):
                break
        result.intact = end
        pos = end
    return result


def _take(op: int, body: bytes, result: RecoveredMcap, nested: bool = False) -> None:
    """Take one record (a chunk's records with it) into ``result``; raises on invalid data."""
    buf = BytesIO(body)
    if op == _OP_SCHEMA:
        (sid,) = _U16.unpack(buf.read(2))
        name, encoding = _string(buf), _string(buf)
        schema_data = _bytes(buf, _U32)
        try:
            text = schema_data.decode()
        except UnicodeDecodeError as err:
            raise _InvalidRecordError(f"schema {name} is not UTF-8") from err
        result.schemas[sid] = Schema(sid, name, encoding, text)
    elif op == _OP_CHANNEL:
        if len(body) < 4:
            raise _InvalidRecordError("short channel record")
        cid, sid = struct.unpack_from("<HH", body)
        buf.seek(4)
        topic, encoding = _string(buf), _string(buf)
        metadata = _bytes(buf, _U32)
        result.channels[cid] = (sid, topic, encoding, metadata)
    elif op == _OP_MESSAGE:
        if len(body) < _MESSAGE.size:
            raise _InvalidRecordError("short message record")
        channel, _sequence, log_time, _publish = _MESSAGE.unpack_from(body)
        result.records.append((log_time, channel, body[_MESSAGE.size :]))
    elif op == _OP_CHUNK and not nested:
        if len(body) < _CHUNK.size:
            raise _InvalidRecordError("short chunk record")
        _start, _end, size, crc = _CHUNK.unpack_from(body)
        buf.seek(_CHUNK.size)
        compression = _string(buf)
        compressed = _bytes(buf, _U64)
        try:
            raw = decompress(compressed, compression, size, crc)
        except Exception as err:
            raise _InvalidRecordError(f"chunk does not decompress: {err}") from err
        staged = RecoveredMcap(
            result.path, 0, 0, False, dict(result.schemas), dict(result.channels)
        )
        pos = 0
        while pos < len(raw):
            if pos + 9 > len(raw):
                raise _InvalidRecordError("chunk ends inside a record header")
            inner = raw[pos]
            (length,) = _U64.unpack_from(raw, pos + 1)
            end = pos + 9 + length
            if end > len(raw):
                raise _InvalidRecordError("chunk ends inside a record")
            _take(inner, raw[pos + 9 : end], staged, nested=True)
            pos = end
        # the whole chunk is intact: keep what it holds
        result.schemas.update(staged.schemas)
        result.channels.update(staged.channels)
        result.records.extend(staged.records)
