"""Message types without a ROS installation: the ``rosbags`` type store of ROS 2 Jazzy.

The contract's messages (``sensor_msgs/msg/FluidPressure``, ``sensor_msgs/msg/JointState``,
``std_msgs/msg/String``, ``rosgraph_msgs/msg/Clock``) decode here from CDR; the two data types
have fast dedicated codecs in :mod:`hydro_press_control.bag.cdr`.  The module also turns the QoS
profiles of :mod:`hydro_press_control.qos` into the offered profiles that the bags record.
"""

from __future__ import annotations

from functools import cache
from typing import Any

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime as _QosTime
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from hydro_press_control import qos, topics
from hydro_press_control.bag.errors import UnknownMessageTypeError

_NS_PER_S = 1_000_000_000
_UNSPECIFIED = _QosTime(0, 0)
_RELIABILITY = {"reliable": QosReliability.RELIABLE, "best_effort": QosReliability.BEST_EFFORT}
_DURABILITY = {"volatile": QosDurability.VOLATILE, "transient_local": QosDurability.TRANSIENT_LOCAL}


def offered(spec: qos.QosSpec) -> Qos:
    """``spec`` as the offered QoS profile that a bag's metadata records."""
    return Qos(
        QosHistory.KEEP_LAST,
        spec.depth,
        _RELIABILITY[spec.reliability],
        _DURABILITY[spec.durability],
        _UNSPECIFIED,
        _UNSPECIFIED,
        QosLiveliness.AUTOMATIC,
        _UNSPECIFIED,
        False,
    )


#: Offered QoS of the contract's data topics (:data:`hydro_press_control.qos.RECORDED_DATA`).
DATA_QOS = offered(qos.RECORDED_DATA)
#: Offered QoS of ``~/effective_parameters`` (:data:`hydro_press_control.qos.LATCHED`).
LATCHED_QOS = offered(qos.LATCHED)


@cache
def jazzy_typestore() -> Typestore:
    """The type store of ROS 2 Jazzy (every message of the standard interface packages)."""
    return get_typestore(Stores.ROS2_JAZZY)


def check_known(msgtype: str, store: Typestore | None = None) -> None:
    """Raise :class:`UnknownMessageTypeError` unless ``msgtype`` is in the type store."""
    store = store or jazzy_typestore()
    if msgtype not in store.types:
        raise UnknownMessageTypeError(
            f"message type {msgtype!r} is not in the ROS 2 Jazzy type store; "
            "only standard interface types can be recorded and read without a ROS installation"
        )


def message_definition(msgtype: str) -> tuple[str, str]:
    """The ``ros2msg`` definition text and the RIHS01 type hash of ``msgtype``.

    These go into the bag (MCAP schema, sqlite3 ``message_definitions``, ``metadata.yaml``) so
    that any reader can decode the messages without the type on its machine.
    """
    store = jazzy_typestore()
    check_known(msgtype, store)
    definition, _ = store.generate_msgdef(msgtype, ros_version=2)
    return definition, store.hash_rihs01(msgtype)


def deserialize(raw: bytes | memoryview, msgtype: str) -> Any:
    """Decode one CDR message of type ``msgtype`` (a Jazzy type)."""
    return jazzy_typestore().deserialize_cdr(raw, msgtype)


def stamp_to_ns(stamp: Any) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * _NS_PER_S + int(stamp.nanosec)


def _serialize(message: Any, msgtype: str) -> bytes:
    return bytes(jazzy_typestore().serialize_cdr(message, msgtype))


def string_cdr(text: str) -> bytes:
    """A ``std_msgs/msg/String`` as CDR bytes."""
    return _serialize(jazzy_typestore().types[topics.STRING](data=text), topics.STRING)
