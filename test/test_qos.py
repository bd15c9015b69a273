"""The QoS table: the rclpy profiles and the bags' offered profiles are the same facts."""

from __future__ import annotations

import subprocess
import sys

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosReliability

from hydro_press_control import qos
from hydro_press_control.bag import typestore
from hydro_press_control.nodes import inputs, ros_parameters
from hydro_press_control.nodes import qos as node_qos

#: Each rclpy profile of the nodes and the table entry it comes from.
RCLPY = {
    "STATE_QOS": qos.STATE,
    "STATE_PUB_QOS": qos.STATE_PUB,
    "SETPOINT_QOS": qos.SETPOINT,
    "SETPOINT_PUB_QOS": qos.SETPOINT_PUB,
    "CLOCK_QOS": qos.CLOCK,
    "LATCHED_QOS": qos.LATCHED,
    "DIAGNOSTICS_QOS": qos.DIAGNOSTICS,
    "RECORDER_PROGRESS_QOS": qos.RECORDER_PROGRESS,
}


@pytest.mark.parametrize("name", sorted(RCLPY))
def test_rclpy_profiles_follow_the_table(name: str) -> None:
    spec, profile = RCLPY[name], getattr(node_qos, name)
    assert profile.history == HistoryPolicy.KEEP_LAST
    assert profile.depth == spec.depth
    reliable = profile.reliability == ReliabilityPolicy.RELIABLE
    assert reliable == (spec.reliability == "reliable")
    latched = profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert latched == spec.latched
    assert latched or profile.durability == DurabilityPolicy.VOLATILE


def test_the_documented_values_of_the_contract() -> None:
    assert (qos.STATE.depth, qos.STATE_PUB.depth, qos.SETPOINT.depth) == (1, 100, 1000)
    assert qos.SETPOINT_PUB.latched and qos.LATCHED.latched and qos.LATCHED.depth == 1
    assert not any(s.latched for s in (qos.STATE, qos.STATE_PUB, qos.SETPOINT, qos.CLOCK))
    assert {s.reliability for s in RCLPY.values()} == {"reliable"}


def test_the_nodes_import_the_same_profile_objects() -> None:
    assert inputs.STATE_QOS is node_qos.STATE_QOS
    assert ros_parameters.LATCHED_QOS is node_qos.LATCHED_QOS


def test_own_copies_so_an_override_stays_with_its_entity() -> None:
    mine = node_qos.own(node_qos.STATE_QOS)
    mine.depth = 7
    assert mine is not node_qos.STATE_QOS and node_qos.STATE_QOS.depth == 1


def test_override_options_are_rclpy_defaults_plus_durability_for_setpoints() -> None:
    default = QoSOverridingOptions.with_default_policies()
    assert list(node_qos.DRIVER_QOS_OVERRIDES.policy_kinds) == list(default.policy_kinds)
    extra = set(node_qos.SETPOINT_QOS_OVERRIDES.policy_kinds) - set(default.policy_kinds)
    assert {p.name for p in extra} == {"DURABILITY"}


@pytest.mark.parametrize(
    ("offered", "spec"),
    [(typestore.DATA_QOS, qos.RECORDED_DATA), (typestore.LATCHED_QOS, qos.LATCHED)],
)
def test_bag_offered_profiles_follow_the_table(offered: Qos, spec: qos.QosSpec) -> None:
    assert offered == typestore.offered(spec)
    assert offered.history == QosHistory.KEEP_LAST
    assert offered.depth == spec.depth
    assert offered.reliability == QosReliability.RELIABLE
    durability = QosDurability.TRANSIENT_LOCAL if spec.latched else QosDurability.VOLATILE
    assert offered.durability == durability


def test_the_table_and_the_bag_side_import_no_rclpy() -> None:
    code = (
        "import sys, hydro_press_control.qos, hydro_press_control.bag.typestore; "
        "assert not [m for m in sys.modules if m.split('.')[0] == 'rclpy'], 'rclpy imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
