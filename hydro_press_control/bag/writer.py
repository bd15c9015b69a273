"""Writing rosbag2 recordings (MCAP or sqlite3) of already serialised messages.

:class:`BagWriter` is a thin, typed layer over ``rosbags.rosbag2.Writer`` (metadata version 9,
the version of ROS 2 Jazzy's rosbag2) that takes care of what ``ros2 bag info`` and
``ros2 bag play`` need: serialization format ``cdr``, the offered QoS profiles of each topic,
the full message type names, and the message definitions with their RIHS01 hashes (MCAP
schemas, the sqlite3 ``message_definitions`` table), so that the bag decodes on a machine that
lacks the types.  Messages are written as the CDR bytes given, never re-serialised.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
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
        BagError
            If the topic is registered already, the bag is closed, or the type is unknown.
        """
        if self._closed:
            raise BagError(f"bag {self.path} is closed; cannot add topic {topic}")
        if topic in self._connections:
            raise BagError(f"topic {topic} is registered already in bag {self.path}")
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
        self._connections[topic] = connection
        self._counts[topic] = 0

    def write(self, topic: str, data: bytes | memoryview, stamp_ns: int) -> None:
        """Append one serialised (CDR) message of a registered topic at bag time ``stamp_ns``.

        Raises
        ------
        BagError
            If the topic is not registered or the bag is closed.
        """
        if self._closed:
            raise BagError(f"bag {self.path} is closed; cannot write to {topic}")
        connection = self._connections.get(topic)
        if connection is None:
            raise BagError(f"topic {topic} is not registered in bag {self.path}")
        self._writer.write(connection, int(stamp_ns), data)
        self._counts[topic] += 1
        self._dirty = True
        now = time.monotonic()
        if now - self._committed_at >= FLUSH_PERIOD_S:
            self._committed_at = now
            self.flush()
        self._newest = max(self._newest, int(stamp_ns))

    def flush(self) -> None:
        """Make what was written so far survive a crash of this process.

        sqlite3: commit.  MCAP: close the pending chunk (``rosbags`` buffers up to 1 MiB) and
        flush the file; a file cut short is read up to its last chunk (``bag.mcap_recovery``).
        """
        if self._closed or not self._dirty:
            return
        self._dirty = False
        if self._sqlite is not None:
            self._sqlite.commit()
            return
        storage = self._writer.storage
        chunk = getattr(storage, "chunk", None)
        if chunk is not None and chunk.bio.tell() and hasattr(storage, "close_chunk"):
            mcap: Any = storage  # the MCAP writer: close_chunk and bio are not in its base class
            mcap.close_chunk()
            mcap.bio.flush()

    def set_custom_data(self, key: str, value: str) -> None:
        """Store a ``custom_data`` entry in ``metadata.yaml`` (written on close)."""
        self._writer.set_custom_data(key, value)

    def close(self) -> None:
        """Finish the storage file and write ``metadata.yaml``; further calls do nothing.

        Raises
        ------
        BagError
            If the files cannot be written.
        """
        if self._closed:
            return
        self._closed = True
        storage = self._writer.storage
        if storage is not None:
            close_storage = storage.close

            def close_with_distro(version: int, metadata: str) -> None:
                close_storage(version, _with_distro(metadata))

            storage.close = close_with_distro  # type: ignore[method-assign]
        try:
            self._writer.close()
            meta = self.path / "metadata.yaml"
            meta.write_text(_with_distro(meta.read_text(encoding="utf-8")), encoding="utf-8")
        except (OSError, WriterError) as err:
            raise BagError(f"cannot finish bag {self.path}: {err}") from err
