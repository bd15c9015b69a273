"""Bags that cannot be analysed give clear errors; what can be read still is."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import add_loop_topics, small_run
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from hydro_press_control import topics
from hydro_press_control.bag import (
    BagError,
    BagExistsError,
    BagNotFoundError,
    BagReader,
    BagWriter,
    CorruptBagError,
    MissingTopicError,
    TopicTypeError,
    read_run,
    write_run_bag,
)
from hydro_press_control.bag.cdr import encode_fluid_pressure, encode_joint_state
from hydro_press_control.parameters import ControllerParameters
from hydro_press_control.series import RunSeries

FOREIGN = Path("/work/shared/testdata/foreign-bags")
REQUIRED = ("/pressure", "/pressure_setpoint", "/pressure_reference", "/actuator_command")
TALKERS = ("talker_mcap", "talker_sqlite3")


def foreign(name: str) -> Path:
    path = FOREIGN / name
    if not path.exists():
        pytest.fail(f"test data {path} is missing (see /work/shared/testdata/README.md)")
    return path


@pytest.mark.parametrize("name", [*TALKERS, "split_mcap"])
def test_foreign_bags_name_the_missing_topics(name: str) -> None:
    with pytest.raises(MissingTopicError) as info:
        read_run(foreign(name))
    message = str(info.value)
    for topic in REQUIRED:
        assert topic in message
    assert "is it a recording of hydro_press_control?" in message
    assert info.value.missing == topics_missing()
    if name in TALKERS:
        assert set(info.value.present) == {"/topic", "/rosout", "/parameter_events"}
    else:
        assert len(info.value.present) == 8


def topics_missing() -> tuple[str, ...]:
    return (
        topics.PRESSURE,
        topics.PRESSURE_SETPOINT,
        topics.PRESSURE_REFERENCE,
        topics.ACTUATOR_COMMAND,
    )


@pytest.mark.parametrize("name", TALKERS)
def test_talker_bags_yield_their_messages_despite_the_qos_mismatch(name: str) -> None:
    path = foreign(name)
    # rosbags' directory reader pairs metadata and storage topics including QoS: none pair.
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        assert reader.message_count == 20
        assert sum(1 for _ in reader.messages()) == 0
    with BagReader(path) as bag:
        info = bag.topics
        assert (info["/topic"].count, info["/topic"].metadata_count) == (10, 10)
        assert (info["/rosout"].count, info["/parameter_events"].count) == (10, 0)
        assert any("QoS profiles in metadata.yaml differ" in w for w in bag.warnings)
        texts = [bag.decode(m).data for m in bag.messages(["/topic"])]
        logs = [bag.decode(m) for m in bag.messages(["/rosout"])]
    assert texts == [f"Hello, world! {i}" for i in range(10)]
    assert len(logs) == 10 and all(log.name for log in logs)


def test_split_bag_reads_every_file_in_time_order() -> None:
    with BagReader(foreign("split_mcap")) as bag:
        messages = list(bag.messages())
        assert bag.warnings == []
        assert sum(info.count for info in bag.topics.values()) == 6074
        first = bag.decode(messages[0]).data
    assert len(messages) == 6074
    stamps = [m.timestamp_ns for m in messages]
    assert stamps == sorted(stamps)
    assert first.startswith("Hello, world!")


@pytest.mark.parametrize("keep", [0.01, 0.1])
def test_mcap_cut_short_before_its_first_chunk_is_a_clear_error(
    tmp_path: Path, keep: float
) -> None:
    write_run_bag(small_run(), tmp_path / "bag")
    storage = tmp_path / "bag" / "bag.mcap"
    data = storage.read_bytes()
    storage.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(CorruptBagError, match=r"bag\.mcap is unreadable \(truncated or corrupt\)"):
        read_run(tmp_path / "bag")


@pytest.mark.parametrize("keep", [0.5, 0.8, 0.98])
def test_mcap_cut_short_is_read_up_to_its_last_intact_chunk(tmp_path: Path, keep: float) -> None:
    n = 12000  # about 5 chunks of 1 MiB
    run = small_run(n)
    run.pressure = 1e6 + np.arange(n, dtype=float)
    write_run_bag(run, tmp_path / "bag")
    storage = tmp_path / "bag" / "bag.mcap"
    data = storage.read_bytes()
    storage.write_bytes(data[: int(len(data) * keep)])
    back = read_run(tmp_path / "bag")
    cut = [w for w in back.metadata["warnings"] if "is cut short" in w]
    assert len(cut) == 1 and "up to the last intact record; the rest is lost" in cut[0]
    m = len(back.t)
    assert (keep - 0.3) * n < m <= n  # whole chunks only (the summary at the end may go)
    assert np.array_equal(back.pressure, run.pressure[:m])


@pytest.mark.parametrize("keep", [0.01, 0.3, 0.9])
def test_truncated_sqlite3_is_a_clear_error(tmp_path: Path, keep: float) -> None:
    write_run_bag(small_run(2000), tmp_path / "bag", storage="sqlite3")
    storage = tmp_path / "bag" / "bag.db3"
    data = storage.read_bytes()
    storage.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(CorruptBagError, match=r"bag .*(bag\.db3 is unreadable|is corrupt)"):
        read_run(tmp_path / "bag")


def test_missing_storage_file_and_bad_metadata(tmp_path: Path) -> None:
    write_run_bag(small_run(), tmp_path / "bag")
    shutil.copytree(tmp_path / "bag", tmp_path / "nofile")
    (tmp_path / "nofile" / "bag.mcap").unlink()
    with pytest.raises(CorruptBagError, match="missing"):
        read_run(tmp_path / "nofile")
    shutil.copytree(tmp_path / "bag", tmp_path / "badmeta")
    (tmp_path / "badmeta" / "metadata.yaml").write_text("rosbag2_bagfile_information: [1, 2\n")
    with pytest.raises(CorruptBagError, match="metadata"):
        read_run(tmp_path / "badmeta")


def test_unclosed_recording_without_metadata(tmp_path: Path) -> None:
    write_run_bag(small_run(), tmp_path / "bag")
    (tmp_path / "bag" / "metadata.yaml").unlink()
    run = read_run(tmp_path / "bag")  # an intact storage file is still read
    assert len(run.t) == 300
    assert any("has no metadata.yaml" in w for w in run.metadata["warnings"])
    storage = tmp_path / "bag" / "bag.mcap"
    storage.write_bytes(storage.read_bytes()[:-100])
    with pytest.raises(CorruptBagError, match=r"lacks metadata.yaml.*not closed"):
        read_run(tmp_path / "bag")


def test_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(BagNotFoundError, match="does not exist"):
        read_run(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagNotFoundError, match=r"no metadata.yaml and no"):
        read_run(tmp_path / "empty")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(BagNotFoundError, match="is not a bag"):
        read_run(tmp_path / "notes.txt")


def test_bare_storage_file_is_readable(tmp_path: Path) -> None:
    write_run_bag(small_run(), tmp_path / "bag", storage="sqlite3")
    run = read_run(tmp_path / "bag" / "bag.db3")
    assert len(run.t) == 300 and run.metadata["storage"] == "sqlite3"


def test_wrong_types_and_joint_names_are_named(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "types") as bag:
        for name in ("pressure", "pressure_setpoint", "pressure_reference"):
            bag.add_topic(f"/{name}", topics.FLUID_PRESSURE)
        bag.add_topic("/actuator_command", topics.FLUID_PRESSURE)
    expected = (
        "/actuator_command has type sensor_msgs/msg/FluidPressure, "
        "the contract's is sensor_msgs/msg/JointState"
    )
    with pytest.raises(TopicTypeError, match=expected):
        read_run(tmp_path / "types")

    with BagWriter(tmp_path / "names") as bag:
        for name in ("pressure", "pressure_setpoint", "pressure_reference"):
            bag.add_topic(f"/{name}", topics.FLUID_PRESSURE)
            bag.write(f"/{name}", encode_fluid_pressure(0, 1e6), 0)
        bag.add_topic("/actuator_command", topics.JOINT_STATE)
        bag.write("/actuator_command", encode_joint_state(0, ("pump", "valve"), [0, 0]), 0)
    with pytest.raises(TopicTypeError, match=r"lack the joint name\(s\) swashplate.*pump, valve"):
        read_run(tmp_path / "names")


def test_topic_without_messages_is_missing(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "bag") as bag:
        for name in ("pressure", "pressure_setpoint", "pressure_reference"):
            bag.add_topic(f"/{name}", topics.FLUID_PRESSURE)
            bag.write(f"/{name}", encode_fluid_pressure(0, 1e6), 0)
        bag.add_topic("/actuator_command", topics.JOINT_STATE)
    with pytest.raises(MissingTopicError, match="has no messages on /actuator_command") as info:
        read_run(tmp_path / "bag")
    assert info.value.missing == (topics.ACTUATOR_COMMAND,)


def test_writer_refuses_to_overwrite_and_unknown_storage(tmp_path: Path) -> None:
    (tmp_path / "exists").mkdir()
    with pytest.raises(BagExistsError, match="exists already"):
        BagWriter(tmp_path / "exists")
    with pytest.raises(BagError, match="unknown bag storage 'rosbag1'"):
        BagWriter(tmp_path / "new", storage="rosbag1")
    with BagWriter(tmp_path / "ok") as bag:
        bag.add_topic("/pressure", topics.FLUID_PRESSURE)
        with pytest.raises(BagError, match="registered already"):
            bag.add_topic("/pressure", topics.FLUID_PRESSURE)
        with pytest.raises(BagError, match="not registered"):
            bag.write("/other", b"", 0)
        with pytest.raises(BagError, match="not in the ROS 2 Jazzy type store"):
            bag.add_topic("/custom", "my_msgs/msg/Thing")
    with pytest.raises(BagError, match="closed"):
        bag.write("/pressure", encode_fluid_pressure(0, 1.0), 0)


def test_non_finite_commands_stay_visible_and_are_warned(tmp_path: Path) -> None:
    n = 500
    t = np.arange(n) * 1e-3
    u_v = np.zeros(n)
    u_v[100:200] = np.nan
    u_v[300:350] = np.inf
    u_alpha = np.zeros(n)
    u_alpha[400] = -np.inf
    pressure = np.full(n, 1e6)
    pressure[50:53] = np.nan
    run = RunSeries(
        ts=1e-3,
        t=t,
        setpoint=np.full(n, 1e6),
        reference=np.full(n, 1e6),
        pressure=pressure,
        u_alpha=u_alpha,
        u_v=u_v,
        limits=ControllerParameters.default().limits,
        label="faulty",
    )
    back = read_run(write_run_bag(run, tmp_path / "faulty"))
    # The commands keep their non-finite values; the pressure holds the previous value.
    assert np.isnan(back.u_v).sum() == 100 and np.isposinf(back.u_v).sum() == 50
    assert np.isneginf(back.u_alpha).sum() == 1 and np.isneginf(back.u_alpha[400])
    assert np.isfinite(back.pressure).all() and back.pressure[51] == 1e6
    assert back.metadata["non_finite_samples"] == {
        "/pressure/pressure": 3,
        "/actuator_command/u_alpha": 1,
        "/actuator_command/u_v": 150,
    }
    warnings = "\n".join(back.metadata["warnings"])
    assert "/actuator_command/u_v: 150 non-finite command sample(s)" in warnings
    assert "/pressure/pressure: 3 non-finite sample(s); they hold" in warnings
    assert back.metadata["held_samples"]["/pressure"] == 3
    assert back.metadata["held_samples"]["/actuator_command"] == 0


def test_steps_without_messages_are_warned(tmp_path: Path) -> None:
    t0 = 1_000_000_000
    with BagWriter(tmp_path / "gaps") as bag:
        add_loop_topics(bag)
        bag.write("/pressure_setpoint", encode_fluid_pressure(t0, 3e6), t0)  # once: no warning
        for k in range(10):
            stamp = t0 + k * 1_000_000
            bag.write("/pressure", encode_fluid_pressure(stamp, 1e6), stamp)
            if k not in (4, 5, 6):
                bag.write("/pressure_reference", encode_fluid_pressure(stamp, 2e6), stamp)
            bag.write(
                "/actuator_command",
                encode_joint_state(stamp, ("swashplate", "valve"), [0.0, 0.0]),
                stamp,
            )
    back = read_run(tmp_path / "gaps")
    assert back.metadata["warnings"] == [
        "/pressure_reference: 3 of 10 steps have no message (missing samples); they hold the "
        "previous value"
    ]
    assert back.metadata["missing_samples"] == {
        "/pressure": 0,
        "/pressure_reference": 3,
        "/actuator_command": 0,
    }
    assert back.metadata["lost_messages"] is None  # not a bag_recorder bag: no count
    assert back.metadata["held_samples"]["/pressure_setpoint"] == 9
    assert back.metadata["non_finite_samples"] == {}


def test_a_setpoint_stamped_zero_in_a_lockstep_run_goes_by_reception_time(tmp_path: Path) -> None:
    # lockstep stamps start at 0; a user's `ros2 topic pub` setpoint is stamped 0 too, at any step
    wall0 = 1_700_000_000_000_000_000  # bag (reception) times
    with BagWriter(tmp_path / "user") as bag:
        add_loop_topics(bag)
        bag.write("/pressure_setpoint", encode_fluid_pressure(0, 1e6), wall0 - 1000)
        for k in range(1000):
            stamp, received = k * 1_000_000, wall0 + k * 300_000  # 3300 steps/s
            bag.write("/pressure", encode_fluid_pressure(stamp, 1e6), received)
            if k == 400:  # the user's setpoint arrives while step 400 runs
                bag.write("/pressure_setpoint", encode_fluid_pressure(0, 3e6), received + 1)
            bag.write("/pressure_reference", encode_fluid_pressure(stamp, 1e6), received + 2)
            bag.write(
                "/actuator_command",
                encode_joint_state(stamp, ("swashplate", "valve"), [0.0, 0.0]),
                received + 3,
            )
    back = read_run(tmp_path / "user")
    assert back.setpoint[399] == 1e6 and back.setpoint[400] == 3e6 and back.setpoint[-1] == 3e6
    assert back.setpoint[0] == 1e6
