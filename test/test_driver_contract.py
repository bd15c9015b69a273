"""docs/driver_contract.md against the code: topics, types, QoS, signals, the checks' names.

The contract's tables are written for a vendor; these tests fail when they disagree with
``topics.CONTRACT_TOPICS``, the QoS table of ``qos.py``, what the reference implementation
(``press_plant``, realtime) really offers, or the checks ``hydro-press-driver-check`` runs.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from hydro_press_control import qos, topics

ROOT = Path(__file__).resolve().parents[1]
CONTRACT = ROOT / "docs" / "driver_contract.md"
DIAGNOSTICS = "/diagnostics"
DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
#: The QoS of each of the driver's entities, by topic: the profile of qos.py the package uses
#: for it (``press_plant``: publishers STATE_PUB, the command subscription STATE).
DRIVER_QOS = {
    topics.PRESSURE: ("publisher", qos.STATE_PUB),
    topics.ACTUATOR_STATE: ("publisher", qos.STATE_PUB),
    topics.ACTUATOR_COMMAND: ("subscription", qos.STATE),
    topics.PLANT_STATUS: ("publisher", qos.STATE_PUB),
    DIAGNOSTICS: ("publisher", qos.DIAGNOSTICS),
}


def table(marker: str) -> list[list[str]]:
    """The rows (cells without backticks) of the table after ``<!-- marker``."""
    text = CONTRACT.read_text()
    start = text.index(f"<!-- {marker}")
    end = text.index("<!-- end of", start)
    rows = [line for line in text[start:end].splitlines() if line.startswith("| ")]
    cells = [[c.strip().strip("`") for c in row.strip("|").split("|")] for row in rows]
    return cells[1:]  # the header; the |---| line does not start with "| "


def qos_text(role: str, spec: qos.QosSpec) -> str:
    return (
        f"{role}: {spec.reliability.replace('_', ' ')}, {spec.durability.replace('_', ' ')}, "
        f"keep last {spec.depth}"
    )


def test_the_topic_table_gives_the_contracts_names_types_and_qos() -> None:
    rows = table("driver topics")
    assert [r[0] for r in rows] == list(DRIVER_QOS)
    for name, msgtype, _direction, offered in rows:
        expected = DIAGNOSTICS_TYPE if name == DIAGNOSTICS else topics.TOPIC_SPECS[name].msgtype
        assert msgtype == expected, f"{name}: {msgtype} is not {expected}"
        role, spec = DRIVER_QOS[name]
        assert offered == qos_text(role, spec), f"{name}: {offered!r}"


def test_the_signal_table_is_the_topic_layout() -> None:
    rows = table("driver signals")
    driver_topics = (
        topics.PRESSURE,
        topics.ACTUATOR_STATE,
        topics.ACTUATOR_COMMAND,
        topics.PLANT_STATUS,
    )
    expected = []
    for name in driver_topics:
        spec = topics.TOPIC_SPECS[name]
        for s in spec.signals:
            fluid = spec.msgtype == topics.FLUID_PRESSURE
            where = "fluid_pressure" if fluid else (s.joint or s.name)
            expected.append((name, where, "-" if fluid else s.array, s.name, s.unit))
    got = [tuple(r[:5]) for r in rows]
    assert got == expected
    assert all(r[5] for r in rows), "every signal says its zero and sign"


def test_the_readme_topic_table_points_to_the_contract() -> None:
    readme = (ROOT / "README.md").read_text()
    topics_section = readme.split("## Topics", 1)[1].split("\n## ", 1)[0]
    assert "docs/driver_contract.md" in topics_section


def test_press_plant_is_named_the_reference_and_points_back() -> None:
    text = CONTRACT.read_text()
    assert "The **reference implementation** is `press_plant`" in text
    from hydro_press_control.nodes import press_plant

    assert "docs/driver_contract.md" in (press_plant.__doc__ or "")


def test_the_conformance_table_names_the_checks_of_the_tool() -> None:
    """Every check the tool can report is in the table, at its level, and no other."""
    from hydro_press_control import conformance

    rows = table("driver checks")
    documented = {}
    for row in rows:
        for name in row[0].split(", "):
            documented[name] = row[2]
    produced = dict(conformance.CHECKS)
    produced.pop("samples")  # no driver at all: the one result then
    assert documented == produced


@pytest.mark.parametrize("name", list(DRIVER_QOS))
def test_the_reference_driver_offers_the_documented_qos(ros_context, name: str) -> None:
    """A realtime press_plant's publishers and subscription have the QoS the table gives."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from hydro_press_control.nodes.in_process import overrides
    from hydro_press_control.nodes.press_plant import PressPlantNode

    plant = PressPlantNode(
        context=ros_context, parameter_overrides=overrides({"timing_mode": "realtime"})
    )
    try:
        role, _spec = DRIVER_QOS[name]
        topic = name if name.startswith("/") else f"/{name}"
        entities = plant.publishers if role == "publisher" else plant.subscriptions
        mine = [e for e in entities if e.topic_name == topic]
        assert len(mine) == 1
        profile = mine[0].qos_profile
        reliability = {
            ReliabilityPolicy.RELIABLE: "reliable",
            ReliabilityPolicy.BEST_EFFORT: "best_effort",
        }
        durability = {
            DurabilityPolicy.VOLATILE: "volatile",
            DurabilityPolicy.TRANSIENT_LOCAL: "transient_local",
        }
        offered = qos.QosSpec(
            profile.depth, reliability[profile.reliability], durability[profile.durability]
        )
    finally:
        plant.destroy_node()
    assert offered == DRIVER_QOS[name][1]
