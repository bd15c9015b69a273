"""The signal table of ``topics`` against the codecs, the bags, the simulator and the docs.

Each topic's layout is written once (``topics.CONTRACT_TOPICS``); these tests fail when the
node codecs, the bag columns written and read, the simulator's series or the topic tables of
README.md and docs/nodes.md disagree with it.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from hydro_press_control import topics
from hydro_press_control.bag import cdr, read_run, write_run_bag
from hydro_press_control.bag.reader import BagReader
from hydro_press_control.controller import ControllerOutput
from hydro_press_control.governor import GovernorOutput
from hydro_press_control.nodes import messages
from hydro_press_control.parameters import ControllerParameters
from hydro_press_control.plant import Measurement
from hydro_press_control.records import ControllerState
from hydro_press_control.series import RunSeries

ROOT = Path(__file__).resolve().parents[1]
JOINT_TOPICS = [s for s in topics.CONTRACT_TOPICS if s.msgtype == topics.JOINT_STATE]
STEP_SIGNALS = [s.name for _spec, s in topics.series_signals()]
#: Signals a recording may lack (newer than it: each topic's ``optional``).
OPTIONAL = {name for spec in topics.SIGNAL_TOPICS for name in spec.optional}


def test_every_series_signal_is_a_runseries_field_and_back() -> None:
    fields = {f.name for f in dataclasses.fields(RunSeries)}
    assert set(STEP_SIGNALS) <= fields
    assert len(set(STEP_SIGNALS)) == len(STEP_SIGNALS)  # one name, one signal
    # every per-step array field of RunSeries is a signal of the table
    arrays = fields - {"ts", "t", "limits", "label", "metadata", "late_commands"}
    assert arrays == set(STEP_SIGNALS)
    last = [s.name for spec in topics.SIGNAL_TOPICS for s in spec.signals if s.series == "last"]
    assert last == ["late_commands"]


def test_record_fields_carry_the_signal_names() -> None:
    """The core's records name their fields as the contract's signals (no second name)."""
    spec = topics.TOPIC_SPECS
    assert set(spec[topics.ACTUATOR_STATE].signal_names) <= set(Measurement._fields)
    assert set(spec[topics.FLOW_COMMAND].signal_names) <= set(ControllerOutput._fields)
    assert set(spec[topics.ACTUATOR_COMMAND].signal_names) <= set(ControllerOutput._fields)
    assert set(spec[topics.GOVERNOR_STATUS].signal_names) <= set(GovernorOutput._fields)
    # the controller's state is the topic itself: the same names in the same order
    assert spec[topics.CONTROLLER_STATE].signal_names == ControllerState._fields


def test_a_broken_layout_is_refused() -> None:
    bad = topics.TopicSpec(
        "bad",
        topics.JOINT_STATE,
        "velocity of a joint without position",
        (topics.Signal("a", "m", "a"), topics.Signal("b_rate", "m/s", "b", "b", "velocity")),
    )
    topics.TOPIC_SPECS["bad"] = bad
    try:
        with pytest.raises(
            ValueError, match=r"topic bad: position signals \('a',\) are not one per joint"
        ):
            topics._check_layouts()
    finally:
        del topics.TOPIC_SPECS["bad"]


def test_a_second_signal_on_a_pressure_topic_is_refused_by_name() -> None:
    spec = topics.TOPIC_SPECS[topics.PRESSURE]
    grown = dataclasses.replace(
        spec, signals=(*spec.signals, topics.Signal("pressure_rod", "Pa", "rod-side pressure"))
    )
    topics.TOPIC_SPECS[topics.PRESSURE] = grown
    try:
        with pytest.raises(
            ValueError,
            match=r"topic pressure: a sensor_msgs/msg/FluidPressure carries one signal, not 2 "
            r"\(pressure, pressure_rod\); put the others on a sensor_msgs/msg/JointState topic",
        ):
            topics._check_layouts()
    finally:
        topics.TOPIC_SPECS[topics.PRESSURE] = spec


def _records() -> dict[str, object]:
    """A record per JointState topic with distinct values per signal."""
    m = Measurement(3e6, 0.01, 0.02, 0.03, 0.04, 0.005, 0.006)
    out = ControllerOutput(0.1, 2.5, 1e-3, 2e-3, -1e-3)
    gov = GovernorOutput(
        7e6, 0.5, 6.9e6, True, False, 11, 4e-5, stalled=True, accepted_setpoint=7.1e6
    )
    return {topics.ACTUATOR_STATE: m, topics.FLOW_COMMAND: out, topics.GOVERNOR_STATUS: gov}


@pytest.mark.parametrize(
    "topic", [topics.ACTUATOR_STATE, topics.FLOW_COMMAND, topics.GOVERNOR_STATUS]
)
def test_codecs_follow_the_table(topic: str) -> None:
    spec = topics.TOPIC_SPECS[topic]
    record = _records()[topic]
    encode = {
        topics.ACTUATOR_STATE: lambda: messages.encode_actuator_state(5, record),
        topics.FLOW_COMMAND: lambda: messages.encode_flow_command(5, record),
        topics.GOVERNOR_STATUS: lambda: messages.encode_governor_status(5, "smooth", record),
    }[topic]
    msg = deserialize_message(encode(), JointState)
    assert tuple(msg.name) == spec.joint_names
    got = dict(
        zip([s.name for s in spec.array_signals("position")], msg.position, strict=True)
    ) | dict(zip([s.name for s in spec.array_signals("velocity")], msg.velocity, strict=True))
    assert got == {name: float(getattr(record, name)) for name in spec.signal_names}


def test_other_joint_codecs_use_the_table_names() -> None:
    state = deserialize_message(
        messages.encode_controller_state(5, ControllerState._make(np.arange(7.0))), JointState
    )
    assert tuple(state.name) == topics.TOPIC_SPECS[topics.CONTROLLER_STATE].joint_names
    command = deserialize_message(messages.encode_command(5, 0.1, 2.0), JointState)
    assert tuple(command.name) == topics.TOPIC_SPECS[topics.ACTUATOR_COMMAND].joint_names
    status = deserialize_message(messages.encode_plant_status(5, 1, 2, 3), JointState)
    assert tuple(status.name) == topics.TOPIC_SPECS[topics.PLANT_STATUS].joint_names
    m = messages.measurement_from(3e6, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    assert m == Measurement(3e6, 1.0, 4.0, 2.0, 5.0, 3.0, 6.0)


def _full_series(n: int = 12) -> RunSeries:
    """Every per-step signal with its own values (value + 0.001 * signal index)."""
    signals: dict[str, np.ndarray] = {}
    for i, (_spec, signal) in enumerate(topics.series_signals()):
        base = np.arange(n) + 0.001 * (i + 1)
        if signal.kind == "flag":
            signals[signal.name] = (np.arange(n) + i) % 2 == 0
        elif signal.kind == "count":
            signals[signal.name] = np.arange(n, dtype=np.int64) + i
        else:
            signals[signal.name] = base
    return RunSeries.from_signals(
        1e-3,
        np.arange(n) * 1e-3,
        ControllerParameters.default().limits,
        signals,
        label="smooth",
        late_commands=3,
        metadata={"governor_mode": "smooth"},
    )


def test_bag_columns_follow_the_table(tmp_path: Path) -> None:
    series = _full_series()
    path = write_run_bag(series, tmp_path / "bag", parameters_yaml={})
    with BagReader(path) as reader:
        recorded = {name.lstrip("/"): info.msgtype for name, info in reader.topics.items()}
        for spec in topics.SIGNAL_TOPICS:
            if spec.name == topics.CONTROLLER_STATE:
                assert spec.name not in recorded  # not a RunSeries signal: not written
                continue
            assert recorded[spec.name] == spec.msgtype
        first: dict[str, object] = {}
        for message in reader.messages(["/" + s.name for s in topics.SIGNAL_TOPICS]):
            first.setdefault(message.topic.lstrip("/"), reader.decode(message))
    for spec in topics.SIGNAL_TOPICS:
        msg = first.get(spec.name)
        if msg is None:
            continue
        if spec.msgtype == topics.FLUID_PRESSURE:
            assert isinstance(msg, object)
            assert msg.fluid_pressure == getattr(series, spec.signals[0].name)[0]  # type: ignore[attr-defined]
            continue
        assert tuple(msg.name) == spec.joint_names  # type: ignore[attr-defined]
        values = list(msg.position) + list(msg.velocity)  # type: ignore[attr-defined]
        for signal, value in zip(spec.signals, values, strict=True):
            if signal.series == "steps":
                assert value == float(getattr(series, signal.name)[0]), signal.name
    assert first[topics.GOVERNOR_STATUS].header.frame_id == "smooth"  # type: ignore[attr-defined]
    back = read_run(path)
    for name in STEP_SIGNALS:
        np.testing.assert_array_equal(getattr(back, name), getattr(series, name), err_msg=name)
        assert getattr(back, name).dtype == getattr(series, name).dtype, name
    assert back.late_commands == 3


def test_the_reader_keys_warnings_by_signal_name(tmp_path: Path) -> None:
    series = _full_series()
    series.compute_time[4] = np.nan
    back = read_run(write_run_bag(series, tmp_path / "bag", parameters_yaml={}))
    assert back.metadata["non_finite_samples"] == {"/governor_status/compute_time": 1}
    # the step holds the previous finite value, like every signal but the commands
    assert back.compute_time[4] == series.compute_time[3]


def test_a_recording_without_an_optional_signal_reads(tmp_path: Path) -> None:
    """A governor_status without ``stalled`` (recordings made before it existed) reads."""
    n = 5
    path = tmp_path / "old"
    from hydro_press_control.bag.writer import BagWriter

    old_joints = {
        topics.ACTUATOR_COMMAND: ("swashplate", "valve"),
        # recordings before ``stalled`` existed
        topics.GOVERNOR_STATUS: (
            "alpha",
            "filtered_setpoint",
            "violation_foreseen",
            "hold_infeasible",
            "iterations",
            "compute_time",
        ),
    }
    with BagWriter(path, "mcap") as bag:
        for name in (topics.PRESSURE, topics.PRESSURE_SETPOINT, topics.PRESSURE_REFERENCE):
            bag.add_topic("/" + name, topics.FLUID_PRESSURE)
        for name in old_joints:
            bag.add_topic("/" + name, topics.JOINT_STATE)
        for k in range(n):
            stamp = topics.step_stamp_ns(k, 1e-3)
            for name in (topics.PRESSURE, topics.PRESSURE_SETPOINT, topics.PRESSURE_REFERENCE):
                bag.write("/" + name, cdr.encode_fluid_pressure(stamp, 1e6 + k), stamp)
            bag.write(
                "/" + topics.GOVERNOR_STATUS,
                cdr.encode_joint_state(
                    stamp,
                    old_joints[topics.GOVERNOR_STATUS],
                    (0.5, 2e6, 0.0, 1.0, 3.0, 2e-5),
                    frame_id="nominal",
                ),
                stamp,
            )
            bag.write(
                "/" + topics.ACTUATOR_COMMAND,
                cdr.encode_joint_state(stamp, old_joints[topics.ACTUATOR_COMMAND], (0.1, 1.0)),
                stamp,
            )
    run = read_run(path)
    assert run.label == "nominal"
    np.testing.assert_array_equal(run.alpha, np.full(n, 0.5))
    np.testing.assert_array_equal(run.compute_time, np.full(n, 2e-5))
    np.testing.assert_array_equal(run.hold_infeasible, np.ones(n, dtype=bool))
    np.testing.assert_array_equal(run.iterations, np.full(n, 3))
    assert run.stalled is None


def test_a_bag_written_by_the_previous_version_reads() -> None:
    """test/data/run_before_signal_table: ``write_run_bag`` of the version before the table.

    It simulated this profile then (7 steps, ``late_commands`` set to 2) with that version's
    default design; the run is deterministic, so today's simulator with that design gives the
    same values but the governor's wall time.
    """
    from hydro_press_control.parameters import ControllerParameters, GovernorParameters
    from hydro_press_control.profiles import SetpointProfile
    from hydro_press_control.simulation import simulate

    recorded = read_run(ROOT / "test/data/run_before_signal_table")
    profile = SetpointProfile.from_dict(
        {
            "name": "fixture",
            "initial": 1e6,
            "duration": 0.006,
            "segments": [{"at": 0.002, "to": 2e6}],
        }
    )
    # the default design of that version: the measured piston flow in (16), c1 30 1/s with
    # constant gains, K_f 20 1/s, the valve demand's rate checked by the governor
    controller = ControllerParameters.default().replace(
        piston_feedforward=1.0, c1=30.0, tracking_pressure_weight=1.0, hold_band=0.0
    )
    governor = GovernorParameters.default().replace(
        feedback_gain=20.0, check_valve_demand_rate=True
    )
    today = simulate(profile, None, controller, governor)
    assert len(recorded.t) == len(today.t) == 7
    for name in STEP_SIGNALS:
        if name == "compute_time":
            assert np.all((recorded.compute_time > 0) & (recorded.compute_time < 1))
            continue
        if getattr(recorded, name) is None:  # only a signal newer than that version
            assert name in OPTIONAL, name
            continue
        np.testing.assert_array_equal(getattr(recorded, name), getattr(today, name), err_msg=name)
    assert recorded.accepted_setpoint is None  # optional, newer than that version
    assert recorded.late_commands == 2
    assert recorded.metadata["warnings"] == []


def test_the_simulator_fills_every_series_signal() -> None:
    from hydro_press_control.profiles import SetpointProfile
    from hydro_press_control.simulation import simulate

    profile = SetpointProfile.from_dict(
        {"initial": 1e6, "duration": 0.03, "segments": [{"at": 0.01, "to": 2e6}]}
    )
    run = simulate(profile)
    for name in STEP_SIGNALS:
        values = getattr(run, name)
        assert values is not None and len(values) == len(run.t), name
    assert run.iterations.dtype == np.int64 and run.stalled.dtype == bool


# -- the docs ---------------------------------------------------------------------------------


def _rows(text: str, topic: str) -> list[str]:
    name = topic.lstrip("/")
    return [line for line in text.splitlines() if line.startswith(f"| `{name}`")]


def _joint_tokens(row: str) -> list[str]:
    """Backticked names after the first cell, comma lists split, types and paths left out."""
    rest = row.split("|", 2)[2]
    tokens = []
    for quoted in re.findall(r"`([^`]+)`", rest):
        for token in quoted.split(","):
            token = token.strip()
            if token and "/" not in token and "." not in token:
                tokens.append(token)
    return tokens


@pytest.mark.parametrize("doc", ["README.md", "docs/nodes.md"])
def test_docs_topic_tables_follow_the_table(doc: str) -> None:
    text = (ROOT / doc).read_text().split("<!-- signal table")[0]
    for spec in topics.CONTRACT_TOPICS:
        rows = _rows(text, spec.name)
        assert len(rows) == 1, f"{doc}: one row for {spec.name} expected, found {len(rows)}"
        row = rows[0]
        assert spec.msgtype.rsplit("/", 1)[-1] in row, f"{doc}: {spec.name} is a {spec.msgtype}"
        if spec.msgtype == topics.JOINT_STATE:
            tokens = [t for t in _joint_tokens(row) if not t.endswith(("_profile", "_plant"))]
            assert tokens == list(spec.joint_names), f"{doc}: {spec.name} row lists {tokens}"
    # the effective parameters, the one topic outside the table
    assert len(_rows(text, topics.EFFECTIVE_PARAMETERS)) == 1


def test_docs_signal_table_is_the_generated_one() -> None:
    text = (ROOT / "docs/nodes.md").read_text()
    start = text.index("<!-- signal table: generated from topics.CONTRACT_TOPICS")
    start = text.index("\n", start) + 1
    end = text.index("<!-- end of signal table -->")
    assert text[start:end] == topics.signal_table_markdown(), (
        "docs/nodes.md's signal table differs from topics.signal_table_markdown(): paste it"
    )
