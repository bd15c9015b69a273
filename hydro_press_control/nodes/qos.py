"""The ``rclpy`` QoS profiles of the nodes, built from :mod:`hydro_press_control.qos`."""

from __future__ import annotations

import copy

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions, QoSPolicyKind

from hydro_press_control import qos

_RELIABILITY = {
    "reliable": ReliabilityPolicy.RELIABLE,
    "best_effort": ReliabilityPolicy.BEST_EFFORT,
}
_DURABILITY = {
    "volatile": DurabilityPolicy.VOLATILE,
    "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
}
_POLICY = {
    "history": QoSPolicyKind.HISTORY,
    "depth": QoSPolicyKind.DEPTH,
    "reliability": QoSPolicyKind.RELIABILITY,
    "durability": QoSPolicyKind.DURABILITY,
}


def profile(spec: qos.QosSpec) -> QoSProfile:
    """The ``rclpy`` profile of ``spec`` (keep last ``spec.depth``)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=spec.depth,
        reliability=_RELIABILITY[spec.reliability],
        durability=_DURABILITY[spec.durability],
    )


def overriding_options(policies: tuple[qos.Policy, ...]) -> QoSOverridingOptions:
    """``qos_overriding_options`` making ``policies`` ``qos_overrides.*`` parameters."""
    return QoSOverridingOptions([_POLICY[p] for p in policies])


def own(profile: QoSProfile) -> QoSProfile:
    """A copy of ``profile`` for one entity with ``qos_overriding_options``.

    rclpy writes the overridden policies into the profile it is given: a shared module-level
    profile would carry one node's override to every entity created after it.
    """
    return copy.copy(profile)


STATE_QOS = profile(qos.STATE)
STATE_PUB_QOS = profile(qos.STATE_PUB)
SETPOINT_QOS = profile(qos.SETPOINT)
SETPOINT_PUB_QOS = profile(qos.SETPOINT_PUB)
CLOCK_QOS = profile(qos.CLOCK)
LATCHED_QOS = profile(qos.LATCHED)
DIAGNOSTICS_QOS = profile(qos.DIAGNOSTICS)
RECORDER_PROGRESS_QOS = profile(qos.RECORDER_PROGRESS)
DRIVER_QOS_OVERRIDES = overriding_options(qos.DRIVER_OVERRIDABLE)
SETPOINT_QOS_OVERRIDES = overriding_options(qos.SETPOINT_OVERRIDABLE)
