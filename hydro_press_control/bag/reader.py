"""Reading rosbag2 recordings (MCAP or sqlite3, ours or ``ros2 bag record``'s) without ROS.

:class:`BagReader` lists a bag's topics and yields its serialised messages in bag-time order,
decoding them with the ROS 2 Jazzy type store (or with the definitions the bag carries, for
types outside it).

Why the storage files are read one by one
-----------------------------------------
``rosbags``' directory reader (and ``AnyReader`` on top of it) pairs each topic of
``metadata.yaml`` with the storage file's topic only when the *whole* connection record matches,
QoS profiles included.  rosbag2 releases that wrote metadata version 4 stored "infinite"
deadline and lease durations as ``0/0`` in ``metadata.yaml`` but as ``2147483647/4294967295``
in the storage file (MCAP channel metadata, sqlite3 ``topics`` table).  The pairing then fails
and the directory reader yields no message at all although both the metadata and the storage
count them (the ``talker`` test bags: 20 messages counted, 0 yielded).  rosbag2 itself takes
the topics from the storage file, and so does this reader: it opens each storage file listed in
``metadata.yaml`` with ``rosbags.rosbag2.Reader`` and reads the messages through the file's own
connections.  ``metadata.yaml`` still provides the claimed counts and type hashes, and a
difference between claimed and stored counts is reported in :attr:`BagReader.warnings`.
Compressed bags (rare; never written by this package) go through the directory reader, which
decompresses, and are checked against the claimed counts.
"""

from __future__ import annotations

import heapq
import os
from collections.abc import Iterable, Iterator
from contextlib import ExitStack, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import yaml
from rosbags.interfaces import Connection, ConnectionExtRosbag2, MessageDefinitionFormat, Qos
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.typesys import Stores as _Stores
from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from hydro_press_control.bag.closing import Closing
from hydro_press_control.bag.errors import (
    BagError,
    BagNotFoundError,
    CorruptBagError,
    UnknownMessageTypeError,
)
from hydro_press_control.bag.mcap_recovery import RecoveredMcap, recover
from hydro_press_control.bag.typestore import jazzy_typestore

#: Suffixes of the storage files that ``rosbags`` reads.
STORAGE_SUFFIXES = {".mcap": "mcap", ".db3": "sqlite3"}


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag.

    Attributes
    ----------
    name : str
        Topic name as recorded (absolute, e.g. ``/pressure``).
    msgtype : str
        Message type, e.g. ``sensor_msgs/msg/FluidPressure``.
    count : int
        Messages the storage files hold (what can be read).
    metadata_count : int or None
        Messages ``metadata.yaml`` claims (None for a bare storage file).
    qos : tuple of Qos
        Offered QoS profiles recorded for the topic.
    type_hash : str
        RIHS01 hash recorded for the type ('' if none).
    """

    name: str
    msgtype: str
    count: int
    metadata_count: int | None
    qos: tuple[Qos, ...]
    type_hash: str


class RawMessage(NamedTuple):
    """One serialised message: topic, type, bag time [ns] and CDR bytes."""

    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes


def _storage_name(path: Path) -> str:
    return STORAGE_SUFFIXES.get(path.suffix, path.suffix.lstrip(".") or "unknown")


class BagReader(Closing):
    """An open rosbag2 recording: a bag directory, or a bare ``.mcap`` / ``.db3`` file.

    Use as a context manager (or call :meth:`close`).

    Parameters
    ----------
    path : path-like
        Bag directory (with ``metadata.yaml``) or storage file.

    Raises
    ------
    BagNotFoundError
        If nothing exists at ``path`` or it holds no bag.
    CorruptBagError
        If the metadata or a storage file cannot be read (truncated, corrupt, unclosed).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        #: Problems found that did not prevent reading (count mismatches, missing metadata).
        self.warnings: list[str] = []
        self.storage_identifier = ""
        #: MCAP files read up to their last intact record (see ``bag.mcap_recovery``).
        self.recovered_files = 0
        #: ``custom_data`` of ``metadata.yaml`` (empty for a bare storage file).
        self.custom_data: dict[str, str] = {}
        self._stack = ExitStack()
        self._files: list[tuple[Path, Reader]] = []
        self._directory_reader: Reader | None = None
        self._topics: dict[str, TopicInfo] = {}
        self._definitions: dict[str, tuple[MessageDefinitionFormat, str]] = {}
        self._private_store: Typestore | None = None
        try:
            self._open()
        except BagError:
            self._stack.close()
            raise
        except Exception as err:
            # Whatever a damaged bag makes rosbags, ruamel.yaml or a codec raise (a length
            # field gone wild, a fake zstd stream, metadata nested too deeply): corruption.
            self._stack.close()
            raise CorruptBagError(
                f"bag {self.path} is unreadable (corrupt or truncated): {type(err).__name__}: "
                f"{str(err)[:300]}"
            ) from err
        except BaseException:
            self._stack.close()
            raise

    # -- opening ------------------------------------------------------------------------------

    def _open(self) -> None:
        path = self.path
        if not path.exists():
            raise BagNotFoundError(f"no bag at {path}: the path does not exist")
        if not (path.is_dir() or path.is_file()):
            raise BagNotFoundError(
                f"{path} is not a bag: neither a directory nor a regular file (a FIFO, device "
                "or socket)"
            )
        if path.is_file():
            if path.suffix not in STORAGE_SUFFIXES:
                raise BagNotFoundError(
                    f"{path} is not a bag: expected a bag directory or a "
                    f"{'/'.join(STORAGE_SUFFIXES)} storage file"
                )
            self.storage_identifier = _storage_name(path)
            self._open_files([path])
            self._topics = self._topics_from_files({})
            return
        if (path / "metadata.yaml").is_file():
            self._open_directory(path)
            return
        candidates = sorted(p for p in path.iterdir() if p.suffix in STORAGE_SUFFIXES)
        if not candidates:
            raise BagNotFoundError(
                f"{path} is not a bag: no metadata.yaml and no "
                f"{'/'.join(STORAGE_SUFFIXES)} storage file in it"
            )
        self.warnings.append(
            f"{path} has no metadata.yaml (a recording that was not closed?); read its storage "
            f"files directly: {', '.join(p.name for p in candidates)}"
        )
        self.storage_identifier = _storage_name(candidates[0])
        try:
            self._open_files(candidates)
        except CorruptBagError as err:
            raise CorruptBagError(
                f"{err}; the bag directory also lacks metadata.yaml, so the recording was "
                "probably not closed (`ros2 bag reindex` can rebuild metadata for intact files)"
            ) from err
        self._topics = self._topics_from_files({})

    def _open_directory(self, path: Path) -> None:
        for file in self._metadata_files(path):
            if file.exists() and not file.is_file():
                raise CorruptBagError(f"bag {path}: storage file {file.name} is not a regular file")
        directory = Reader(path)
        try:
            directory.open()
        except ReaderError as err:
            # Name the storage file at fault, if one is: open each on its own (an MCAP file
            # cut short is then read up to its last intact record).
            self._open_files([f for f in self._metadata_files(path) if f.exists()])
            if not self.recovered_files:
                raise CorruptBagError(f"bag {path} is unreadable: {err}") from err
            self.storage_identifier = self._metadata_storage(path)
            self._read_custom_data(path)
            self._topics = self._topics_from_files({})
            return
        except (
            OSError,
            ValueError,
            KeyError,
            TypeError,
            AttributeError,
            RecursionError,
            EOFError,
        ) as err:
            raise CorruptBagError(f"bag {path} is unreadable: {type(err).__name__}: {err}") from err
        self._stack.callback(directory.close)
        for c in directory.connections:
            if not isinstance(c.topic, str) or not isinstance(c.msgtype, str):
                raise CorruptBagError(
                    f"bag {path}: metadata.yaml: topic {c.topic!r} of type {c.msgtype!r}: "
                    "names must be strings"
                )
        self.storage_identifier = self._metadata_storage(path)
        self._read_custom_data(path)
        claimed = {
            c.topic: (c.msgtype, c.msgcount, c.digest, tuple(self._qos(c)))
            for c in directory.connections
        }
        if directory.compression_mode:
            # Only the directory reader decompresses: read through it and check the counts.
            self._directory_reader = directory
            self._topics = {
                c.topic: TopicInfo(
                    c.topic, c.msgtype, c.msgcount, c.msgcount, tuple(self._qos(c)), c.digest
                )
                for c in directory.connections
            }
            for c in directory.connections:
                self._remember_definition(c)
            return
        files = self._metadata_files(path)
        self._open_files(files)
        self._topics = self._topics_from_files(claimed)
        self._check_pairing(directory)

    def _read_custom_data(self, path: Path) -> None:
        custom = self._metadata_info(path).get("custom_data")
        if isinstance(custom, dict):
            self.custom_data = {str(k): str(v) for k, v in custom.items()}

    @staticmethod
    def _qos(connection: Connection) -> list[Qos]:
        ext = connection.ext
        return list(ext.offered_qos_profiles) if isinstance(ext, ConnectionExtRosbag2) else []

    @staticmethod
    def _metadata_info(path: Path) -> dict[str, Any]:
        try:
            data = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
            return dict(data["rosbag2_bagfile_information"])
        except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as err:
            raise CorruptBagError(f"bag {path}: unreadable metadata.yaml: {err}") from err

    def _metadata_storage(self, path: Path) -> str:
        return str(self._metadata_info(path).get("storage_identifier", ""))

    def _metadata_files(self, path: Path) -> list[Path]:
        info = self._metadata_info(path)
        names = info.get("relative_file_paths") or []
        # Metadata before version 4 stored paths relative to the bag's parent directory.
        return [path / Path(str(name)).name for name in names]

    def _open_files(self, files: Iterable[Path]) -> None:
        for file in files:
            if not file.is_file():
                raise CorruptBagError(
                    f"bag {self.path}: storage file {file.name} is not a regular file"
                )
            try:
                reader = Reader(file)
                reader.open()
            except (
                ReaderError,
                OSError,
                ValueError,
                KeyError,
                IndexError,
                TypeError,
                RecursionError,
                EOFError,
            ) as err:
                text = (
                    str(err) if isinstance(err, ReaderError) else (f"{type(err).__name__}: {err}")
                )
                recovered = self._recover(file, text)
                if recovered is None:
                    raise CorruptBagError(
                        f"bag {self.path}: storage file {file.name} is unreadable (truncated "
                        f"or corrupt): {text}"
                    ) from err
                self._files.append((file, recovered))  # type: ignore[arg-type]
                continue
            self._stack.callback(reader.close)
            self._files.append((file, reader))

    def _recover(self, file: Path, problem: str) -> RecoveredMcap | None:
        """The intact part of an MCAP file ``rosbags`` refused (None if nothing is usable)."""
        if file.suffix != ".mcap":
            return None
        try:
            recovered = recover(file)
        except (OSError, ValueError, MemoryError):
            return None
        if recovered.complete or not recovered.channels:
            return None  # complete but refused: a real corruption; or nothing at all
        self.recovered_files += 1
        self.warnings.append(
            f"bag {self.path}: storage file {file.name} is cut short ({problem}): read "
            f"{len(recovered.records)} message(s) from its first {recovered.intact} of "
            f"{recovered.size} bytes, up to the last intact record; the rest is lost"
        )
        return recovered

    def _topics_from_files(
        self, claimed: dict[str, tuple[str, int, str, tuple[Qos, ...]]]
    ) -> dict[str, TopicInfo]:
        stored: dict[str, list[Connection]] = {}
        for _, reader in self._files:
            for connection in reader.connections:
                stored.setdefault(connection.topic, []).append(connection)
                self._remember_definition(connection)
        result: dict[str, TopicInfo] = {}
        for topic, connections in stored.items():
            msgtype = connections[0].msgtype
            count = sum(c.msgcount for c in connections)
            meta = claimed.get(topic)
            qos = meta[3] if meta and meta[3] else tuple(self._qos(connections[0]))
            result[topic] = TopicInfo(
                topic,
                msgtype,
                count,
                meta[1] if meta else None,
                qos,
                meta[2] if meta else connections[0].digest,
            )
            if meta and meta[1] != count:
                self.warnings.append(
                    f"metadata.yaml claims {meta[1]} messages on {topic} but the storage holds "
                    f"{count}"
                )
        for topic, (msgtype, count, digest, qos) in claimed.items():
            if topic not in result:
                result[topic] = TopicInfo(topic, msgtype, 0, count, qos, digest)
                if count:
                    self.warnings.append(
                        f"metadata.yaml lists {count} messages on {topic}, the storage none"
                    )
        return result

    def _check_pairing(self, directory: Reader) -> None:
        """Note topics that ``rosbags``' directory reader could not pair (see module doc)."""
        stored = [c for _, reader in self._files for c in reader.connections]
        unpaired = sorted(
            str(c.topic)
            for c in directory.connections
            if c.msgcount
            and not any(
                s.topic == c.topic and s.msgtype == c.msgtype and s.ext == c.ext for s in stored
            )
        )
        if unpaired:
            self.warnings.append(
                "the QoS profiles in metadata.yaml differ from the storage file's for "
                f"{', '.join(unpaired)} (rosbag2 metadata v4 wrote infinite durations as 0/0): "
                "rosbags' directory reader yields none of their messages; read from the storage "
                "files directly"
            )

    def _remember_definition(self, connection: Connection) -> None:
        if connection.msgdef.format != MessageDefinitionFormat.NONE:
            self._definitions.setdefault(
                connection.msgtype, (connection.msgdef.format, connection.msgdef.data)
            )

    # -- queries ------------------------------------------------------------------------------

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topic name -> :class:`TopicInfo`, for every topic in metadata or storage."""
        return dict(self._topics)

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
        """Yield the messages of ``topics`` (all if None) in bag-time order.

        Raises
        ------
        CorruptBagError
            If a storage file turns out to be truncated or corrupt while reading.
        """
        wanted = set(self._topics) if topics is None else set(topics)
        try:
            if self._directory_reader is not None:
                connections = [c for c in self._directory_reader.connections if c.topic in wanted]
                if connections:
                    for connection, timestamp, data in self._directory_reader.messages(connections):
                        yield RawMessage(connection.topic, connection.msgtype, timestamp, data)
                return
            generators = []
            for _, reader in self._files:
                connections = [c for c in reader.connections if c.topic in wanted]
                if connections:
                    generators.append(
                        RawMessage(c.topic, c.msgtype, timestamp, data)
                        for c, timestamp, data in reader.messages(connections)
                    )
            yield from heapq.merge(*generators, key=lambda m: m.timestamp_ns)
        except BagError:
            raise
        except Exception as err:
            raise CorruptBagError(
                f"bag {self.path} is corrupt or truncated (failed while reading messages): "
                f"{type(err).__name__}: {err}"
            ) from err

    def typestore_for(self, msgtype: str) -> Typestore:
        """The type store that decodes ``msgtype``: Jazzy's, else the bag's own definition.

        Raises
        ------
        UnknownMessageTypeError
            If the type is not in Jazzy's store and the bag carries no definition of it.
        """
        jazzy = jazzy_typestore()
        if msgtype in jazzy.types:
            return jazzy
        if self._private_store is not None and msgtype in self._private_store.types:
            return self._private_store
        definition = self._definitions.get(msgtype)
        if definition is None:
            raise UnknownMessageTypeError(
                f"bag {self.path}: message type {msgtype!r} is not a ROS 2 Jazzy type and the bag "
                "carries no definition of it"
            )
        fmt, text = definition
        try:
            if fmt == MessageDefinitionFormat.MSG:
                types = get_types_from_msg(text, msgtype)
            else:
                types = {}
                for part in text.split("=" * 80 + "\n"):
                    if part.startswith("IDL: "):
                        part = part.split("\n", 1)[1]
                    if part.strip():
                        types.update(get_types_from_idl(part))
            store = self._private_store or get_typestore(_Stores.EMPTY)
            store.register(types)
        except Exception as err:
            raise UnknownMessageTypeError(
                f"bag {self.path}: cannot parse the recorded definition of {msgtype!r}: {err}"
            ) from err
        self._private_store = store
        return store

    def decode(self, message: RawMessage) -> Any:
        """Deserialise one message.

        Raises
        ------
        CorruptBagError
            If the bytes do not decode as the topic's type.
        UnknownMessageTypeError
            If the type cannot be resolved.
        """
        store = self.typestore_for(message.msgtype)
        try:
            return store.deserialize_cdr(message.data, message.msgtype)
        except Exception as err:
            raise CorruptBagError(
                f"bag {self.path}: a {message.msgtype} message on {message.topic} at bag time "
                f"{message.timestamp_ns} ns does not decode: {type(err).__name__}: {err}"
            ) from err

    # -- lifetime -----------------------------------------------------------------------------

    def close(self) -> None:
        """Close the storage files."""
        with suppress(Exception):
            self._stack.close()
        self._files.clear()
        self._directory_reader = None
