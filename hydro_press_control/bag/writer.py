"""Writing rosbag2 recordings (MCAP or sqlite3) of already serialised messages.

:class:`BagWriter` is a thin, typed layer over ``rosbags.rosbag2.Writer`` (metadata version 9,
the version of ROS 2 Jazzy's rosbag2) that takes care of what ``ros2 bag info`` and
``ros2 bag play`` need: serialization format ``cdr``, the offered QoS profiles of each topic,
the full message type names, and the message definitions with their RIHS01 hashes (MCAP
schemas, the sqlite3 ``message_definitions`` table), so that the bag decodes on a machine that
lacks the types.  Messages are written as the CDR bytes given, never re-serialised.

Storage failures (a full disk, an I/O error: ``OSError`` from MCAP, ``sqlite3.Error`` from
sqlite3) raise :class:`BagWriteError` naming the bag, the reason and the messages not written.
The bag is then rolled back to its last flush (MCAP: the file is cut back to the end of its last
complete chunk; sqlite3: the transaction is rolled back) and :meth:`BagWriter.close` still
finishes it, readable, with what was flushed: a reserve file (:data:`RESERVE_BYTES`, in the bag
directory, deleted at close) is given back first, so that the summary and ``metadata.yaml`` fit
on a disk that is full.  If even that fails, the storage file is left cut at its last flush
(readable without ``metadata.yaml``, see ``bag.reader``).
"""

from __future__ import annotations

import errno
import os
import sqlite3
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, Literal

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

from hydro_press_control.bag.closing import Closing
from hydro_press_control.bag.errors import BagError, BagExistsError
from hydro_press_control.bag.typestore import DATA_QOS, message_definition

#: Storage plugins by the name used on command lines and in parameters.
STORAGES: dict[str, StoragePlugin] = {
    "mcap": StoragePlugin.MCAP,
    "sqlite3": StoragePlugin.SQLITE3,
}
#: rosbag2 metadata version written (ROS 2 Jazzy's).
METADATA_VERSION: Literal[9] = 9
#: ``ros_distro`` written into the metadata (``rosbags`` writes its own name there).
ROS_DISTRO = "jazzy"
#: A bag's storage is flushed at least this often [s] (sqlite3: a commit; MCAP: the pending
#: chunk is closed and written), so that a killed recorder keeps what it wrote up to then.
FLUSH_PERIOD_S = 0.25
#: Bytes kept free on the bag's disk while recording (a reserve file in the bag directory,
#: deleted at close): room for the MCAP summary (some 200 bytes per chunk: about 1.5 h of
#: recording at one chunk per flush) or the sqlite3 metadata, and ``metadata.yaml``, when the
#: disk fills.
RESERVE_BYTES = 1 << 20
#: Name of the reserve file in the bag directory.
RESERVE_NAME = ".reserve"
#: Errors of the storage itself (full disk, I/O error), as opposed to misuse of the writer.
STORAGE_ERRORS: tuple[type[Exception], ...] = (OSError, sqlite3.Error)
#: What closing a bag may raise: the storage's errors and ``rosbags``' own.
_CLOSE_ERRORS: tuple[type[Exception], ...] = (*STORAGE_ERRORS, WriterError)


def storage_error_reason(err: BaseException) -> str:
    """A storage error as a short reason: ``"No space left on device (ENOSPC)"``."""
    if isinstance(err, OSError) and err.errno:
        name = errno.errorcode.get(err.errno, str(err.errno))
        return f"{err.strerror or os.strerror(err.errno)} ({name})"
    text = str(err) or type(err).__name__
    if isinstance(err, sqlite3.Error):
        return f"sqlite3: {text}"
    return text


def _allocate(path: Path, size: int) -> None:
    """Create ``path`` with ``size`` bytes really allocated on its disk (OSError if no room)."""
    with path.open("xb") as file:
        try:
            os.posix_fallocate(file.fileno(), 0, size)
            return
        except OSError as err:
            if err.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                raise
        file.write(b"\xff" * size)  # a file system without fallocate: written blocks
        file.flush()
        os.fsync(file.fileno())


class BagWriteError(BagError):
    """The storage failed (disk full, I/O error); the bag keeps what was flushed before.

    Attributes
    ----------
    reason : str
        The storage's reason (:func:`storage_error_reason`).
    lost : dict
        Topic -> messages handed to the writer but not in the bag (since the last flush).
    """

    def __init__(self, message: str, reason: str, lost: dict[str, int]) -> None:
        super().__init__(message)
        self.reason = reason
        self.lost = lost


@dataclass
class _Checkpoint:
    """The writer's state at its last successful flush (what a rollback returns to)."""

    counts: dict[str, int] = field(default_factory=dict)
    newest: int = -1
    writer_counts: dict[int, int] = field(default_factory=dict)
    min_timestamp: int = 0
    max_timestamp: int = 0
    topics: tuple[str, ...] = ()
    offset: int = 0  # MCAP: file size
    chunks: int = 0
    channel_stats: dict[int, int] = field(default_factory=dict)
    message_start_time: int = 0
    message_end_time: int = 0


def _with_distro(metadata: str) -> str:
    return metadata.replace("ros_distro: rosbags", f"ros_distro: {ROS_DISTRO}")


def storage_plugin(storage: str) -> StoragePlugin:
    """The rosbags storage plugin for ``"mcap"`` or ``"sqlite3"``; :class:`BagError` otherwise."""
    try:
        return STORAGES[storage]
    except KeyError:
        raise BagError(
            f"unknown bag storage {storage!r} (choose one of: {', '.join(STORAGES)})"
        ) from None


class BagWriter(Closing):
    """A new rosbag2 bag directory, written one serialised message at a time.

    Use as a context manager or call :meth:`close`; the bag is readable only after closing
    (``metadata.yaml`` and the MCAP summary are written then).  The context manager closes the
    bag on an exception too, so that what was written before it is kept.

    Parameters
    ----------
    path : path-like
        Bag directory to create; it must not exist.
    storage : {"mcap", "sqlite3"}
        Storage plugin.

    Raises
    ------
    BagExistsError
        If ``path`` exists.
    BagError
        If the storage is unknown or the directory cannot be created.
    """

    def __init__(self, path: str | os.PathLike[str], storage: str = "mcap") -> None:
        self.path = Path(path)
        self.storage = storage
        plugin = storage_plugin(storage)
        if self.path.exists():
            raise BagExistsError(f"bag output {self.path} exists already; not overwriting it")
        self._writer = Writer(self.path, version=METADATA_VERSION, storage_plugin=plugin)
        try:
            self._writer.open()
        except WriterError as err:
            raise BagExistsError(f"cannot create bag {self.path}: {err}") from err
        except OSError as err:
            raise BagError(f"cannot create bag {self.path}: {err.strerror}") from err
        self._connections: dict[str, Connection] = {}
        self._committed_at = time.monotonic()
        self._sqlite = getattr(self._writer.storage, "conn", None) if storage == "sqlite3" else None
        if self._sqlite is not None:
            self._sqlite.execute("UPDATE schema SET ros_distro = ?", (ROS_DISTRO,))
            self._sqlite.commit()
        self._counts: dict[str, int] = {}
        self._newest = -1
        self._dirty = False
        self._closed = False
        self.failure: BagWriteError | None = None
        storage_ = self._writer.storage
        if storage_ is not None:
            close_storage = storage_.close

            def close_with_distro(version: int, metadata: str) -> None:
                close_storage(version, _with_distro(metadata))

            storage_.close = close_with_distro  # type: ignore[method-assign]
        self._reserve = self.path / RESERVE_NAME
        try:
            _allocate(self._reserve, RESERVE_BYTES)
        except OSError as err:
            self._closed = True
            self._writer.abort()
            for file in self.path.iterdir():
                file.unlink()
            self.path.rmdir()
            raise BagError(
                f"cannot create bag {self.path}: no room for its {RESERVE_BYTES} byte reserve: "
                f"{storage_error_reason(err)}"
            ) from err
        self._checkpoint = self._take_checkpoint()

    @property
    def topics(self) -> tuple[str, ...]:
        """Topics registered so far, in registration order."""
        return tuple(self._connections)

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return dict(self._counts)

    @property
    def newest_time(self) -> int | None:
        """The largest bag time written so far [ns] (None before the first message)."""
        return self._newest if self._newest >= 0 else None

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    def has_topic(self, topic: str) -> bool:
        """Whether ``topic`` is registered."""
        return topic in self._connections

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos] = (DATA_QOS,)) -> None:
        """Register ``topic`` with message type ``msgtype`` and its offered QoS profiles.

        Raises
        ------
        BagWriteError
            If the storage fails.
        BagError
            If the topic is registered already, the bag is closed, or the type is unknown.
        """
        if self._closed:
            raise BagError(f"bag {self.path} is closed; cannot add topic {topic}")
        if topic in self._connections:
            raise BagError(f"topic {topic} is registered already in bag {self.path}")
        if self.failure is not None:
            raise BagError(f"bag {self.path}: storage failed ({self.failure.reason}); cannot write")
        definition, type_hash = message_definition(msgtype)
        try:
            connection = self._writer.add_connection(
                topic,
                msgtype,
                msgdef=definition,
                rihs01=type_hash,
                serialization_format="cdr",
                offered_qos_profiles=list(qos),
            )
        except WriterError as err:
            raise BagError(f"cannot add topic {topic} to bag {self.path}: {err}") from err
        except STORAGE_ERRORS as err:
            raise self._fail(err, {}) from err
        self._connections[topic] = connection
        self._counts[topic] = 0

    def write(self, topic: str, data: bytes | memoryview, stamp_ns: int) -> None:
        """Append one serialised (CDR) message of a registered topic at bag time ``stamp_ns``.

        Raises
        ------
        BagWriteError
            If the storage fails (full disk, I/O error): the bag is rolled back to its last
            flush, and the error says what was not written.
        BagError
            If the topic is not registered, the bag is closed or its storage failed before.
        """
        if self._closed:
            raise BagError(f"bag {self.path} is closed; cannot write to {topic}")
        if self.failure is not None:
            raise BagError(f"bag {self.path}: storage failed ({self.failure.reason}); cannot write")
        connection = self._connections.get(topic)
        if connection is None:
            raise BagError(f"topic {topic} is not registered in bag {self.path}")
        try:
            self._writer.write(connection, int(stamp_ns), data)
        except STORAGE_ERRORS as err:
            raise self._fail(err, {topic: 1}) from err
        self._counts[topic] += 1
        self._dirty = True
        self._newest = max(self._newest, int(stamp_ns))
        now = time.monotonic()
        if now - self._committed_at >= FLUSH_PERIOD_S:
            self._committed_at = now
            self.flush()

    def flush(self) -> None:
        """Make what was written so far survive a crash of this process.

        sqlite3: commit.  MCAP: close the pending chunk (``rosbags`` buffers up to 1 MiB) and
        flush the file; a file cut short is read up to its last chunk (``bag.mcap_recovery``).

        Raises
        ------
        BagWriteError
            If the storage fails (the bag is rolled back to the previous flush).
        """
        if self._closed or not self._dirty or self.failure is not None:
            return
        try:
            self._flush_storage()
        except STORAGE_ERRORS as err:
            raise self._fail(err, {}) from err
        self._dirty = False
        self._committed_at = time.monotonic()
        self._checkpoint = self._take_checkpoint()

    def _flush_storage(self) -> None:
        if self._sqlite is not None:
            self._sqlite.commit()
            return
        mcap = self._mcap()
        if mcap is not None:
            if mcap.chunk.bio.tell():
                mcap.close_chunk()
            mcap.bio.flush()

    def _mcap(self) -> Any:
        """The MCAP storage writer (None for sqlite3): its chunk, bio are not in its base."""
        storage = self._writer.storage
        return storage if hasattr(storage, "close_chunk") else None

    # -- storage failures ---------------------------------------------------------------------

    def _take_checkpoint(self) -> _Checkpoint:
        writer: Any = self._writer
        point = _Checkpoint(
            dict(self._counts),
            self._newest,
            dict(writer.counts),
            writer.min_timestamp,
            writer.max_timestamp,
            tuple(self._connections),
        )
        mcap = self._mcap()
        if mcap is not None:
            point.offset = mcap.bio.tell()
            point.chunks = len(mcap.chunks)
            point.channel_stats = dict(mcap.channel_stats)
            point.message_start_time = mcap.message_start_time
            point.message_end_time = mcap.message_end_time
        return point

    def _fail(self, err: BaseException, pending: dict[str, int]) -> BagWriteError:
        """Roll the bag back to its last flush; the error that says what was not written."""
        point = self._checkpoint
        lost = {
            topic: count - point.counts.get(topic, 0) + pending.get(topic, 0)
            for topic, count in self._counts.items()
        }
        lost = {topic: n for topic, n in lost.items() if n > 0}
        reason = storage_error_reason(err)
        self._rollback()
        kept = sum(self._counts.values())
        self.failure = BagWriteError(
            f"bag {self.path}: cannot write: {reason}; the bag keeps the {kept} message(s) "
            "flushed before; not written: "
            + (", ".join(f"{t} {n}" for t, n in sorted(lost.items())) or "none"),
            reason,
            lost,
        )
        return self.failure

    def _rollback(self) -> None:
        """Return storage and counts to the last checkpoint (what is really in the file)."""
        point = self._checkpoint
        writer: Any = self._writer
        self._counts = {t: point.counts.get(t, 0) for t in self._counts}
        self._newest = point.newest
        writer.min_timestamp, writer.max_timestamp = point.min_timestamp, point.max_timestamp
        writer.counts = {cid: point.writer_counts.get(cid, 0) for cid in writer.counts}
        self._dirty = False
        if self._sqlite is not None:
            try:
                self._sqlite.rollback()
            except sqlite3.Error:
                pass
            # topics registered since the commit were rolled back with it: forget them
            for topic in [t for t in self._connections if t not in point.topics]:
                connection = self._connections.pop(topic)
                del self._counts[topic]
                writer.connections.remove(connection)
                del writer.counts[connection.id]
                writer.added_types.discard(connection.msgtype)
            return
        mcap = self._mcap()
        if mcap is None:
            return
        try:
            mcap.bio.close()  # its buffer cannot be written: the raw file is closed anyway
        except OSError:
            pass
        os.truncate(mcap.path, point.offset)
        mcap.bio = mcap.path.open("r+b")
        mcap.bio.seek(point.offset)
        del mcap.chunks[point.chunks :]
        mcap.channel_stats = {c: point.channel_stats.get(c, 0) for c in mcap.channel_stats}
        mcap.message_start_time = point.message_start_time
        mcap.message_end_time = point.message_end_time
        mcap.chunk = type(mcap.chunk)(2**63 - 1, 0, BytesIO(), defaultdict(list))

    def _release_reserve(self) -> None:
        try:
            self._reserve.unlink()
        except FileNotFoundError:
            pass

    def set_custom_data(self, key: str, value: str) -> None:
        """Store a ``custom_data`` entry in ``metadata.yaml`` (written on close)."""
        self._writer.set_custom_data(key, value)

    def close(self, on_failure: Callable[[BagWriteError], None] | None = None) -> None:
        """Finish the storage file and write ``metadata.yaml``; further calls do nothing.

        After a storage failure it closes the bag as rolled back (what was flushed); a failure
        while closing rolls back to the last flush, calls ``on_failure`` with the error (to
        update the custom data, say) and tries once more.

        Raises
        ------
        BagError
            If the files cannot be written (the storage file is then left cut at its last
            flush, readable without ``metadata.yaml``).
        """
        if self._closed:
            return
        self._closed = True
        self._release_reserve()
        try:
            self._finish()
        except _CLOSE_ERRORS as err:
            if self.failure is None and not isinstance(err, WriterError):
                failure = self._fail(err, {})  # the last chunk or the summary did not fit
                if on_failure is not None:
                    on_failure(failure)
                try:
                    self._finish()
                    return
                except _CLOSE_ERRORS as again:
                    err = again
            self._abandon()
            raise BagError(
                f"cannot finish bag {self.path}: {storage_error_reason(err)}; its storage file "
                "is left as of the last flush, without metadata.yaml"
            ) from err

    def _finish(self) -> None:
        self._writer.close()
        meta = self.path / "metadata.yaml"
        meta.write_text(_with_distro(meta.read_text(encoding="utf-8")), encoding="utf-8")

    def _abandon(self) -> None:
        """Leave the storage file as of the last flush, without metadata (best effort)."""
        for name in ("metadata.yaml", "metadata.yaml.tmp"):
            (self.path / name).unlink(missing_ok=True)
        try:
            if self._sqlite is not None:
                self._writer.abort()
                return
            mcap = self._mcap()
            if mcap is not None:
                try:
                    mcap.bio.close()
                except OSError:
                    pass
                os.truncate(mcap.path, self._checkpoint.offset)
        except _CLOSE_ERRORS:
            pass
