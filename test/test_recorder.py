"""bag_recorder with the real rclpy: in-process, and as a process stopped by SIGTERM / SIGINT."""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String

from hydro_press_control import topics
from hydro_press_control.bag import BagError, BagReader, read_run
from hydro_press_control.bag.cdr import decode_fluid_pressure, encode_fluid_pressure
from hydro_press_control.bag.progress import LOST_KEY, MISSED_AT_START_KEY
from hydro_press_control.bag.recorder_process import RecorderProcess
from hydro_press_control.nodes.bag_recorder import BagRecorder, RecorderError, _received_after
from hydro_press_control.parameters import ControllerParameters

DATA_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
ACKED = Duration(seconds=120)


def recorder(context: Context, output: Path, **params: object) -> BagRecorder:
    overrides = [Parameter("output", value=str(output))]
    overrides += [Parameter(name, value=value) for name, value in params.items()]
    return BagRecorder(context=context, parameter_overrides=overrides)


def wait_matched(publishers, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while any(p.get_subscription_count() == 0 for p in publishers):
        assert time.monotonic() < deadline, "the recorder never matched the publishers"
        time.sleep(0.02)


def pressure_msg(k: int, value: float) -> FluidPressure:
    msg = FluidPressure()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
    msg.fluid_pressure = value
    return msg


def publish_acked(talker: Node, count: int) -> None:
    """Publish ``count`` pressures (step k: k bar) on ``pressure`` once the recorder matched the
    publisher, and wait until the recorder acknowledged every one."""
    publisher = talker.create_publisher(FluidPressure, "pressure", DATA_QOS)
    wait_matched([publisher])
    for k in range(count):
        publisher.publish(pressure_msg(k, 1e5 * k))
    assert publisher.wait_for_all_acked(ACKED)


def command_msg(k: int, u_alpha: float, u_v: float) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
    msg.name = list(topics.ACTUATOR_COMMAND_NAMES)
    msg.position = [u_alpha, u_v]
    return msg


def test_default_topics_resolve_in_the_namespace(ros_context: Context, tmp_path: Path) -> None:
    node = BagRecorder(
        context=ros_context,
        namespace="/press1",
        parameter_overrides=[Parameter("output", value=str(tmp_path / "bag"))],
    )
    try:
        subscribed = set(node._subscriptions_by_topic)
    finally:
        node.destroy_node()
    assert "/press1/pressure" in subscribed and "/press1/actuator_command" in subscribed
    assert "/press1/clock" in subscribed  # the press's own clock (nodes remap /clock)
    assert "/press1/pressure_controller/effective_parameters" in subscribed
    assert "/press1/press_plant/effective_parameters" in subscribed
    assert len(subscribed) == len(topics.CONTRACT_TOPICS) + 4


def test_write_method_makes_a_readable_bag(ros_context: Context, tmp_path: Path) -> None:
    node = recorder(ros_context, tmp_path / "bag", storage="sqlite3", max_messages=5)
    try:
        for k in range(5):
            assert not node.finished.done()
            node.write("/pressure", encode_fluid_pressure(k * 1_000_000, 1e6 + k), 10 + k)
        assert node.finished.done() and node.message_count == 5
        with pytest.raises(RecorderError, match="no known message type"):
            node.write("/not_subscribed", b"", 0)
    finally:
        node.destroy_node()
    with BagReader(tmp_path / "bag") as bag:
        assert bag.storage_identifier == "sqlite3"
        values = [decode_fluid_pressure(m.data)[2] for m in bag.messages()]
        assert [m.timestamp_ns for m in bag.messages()] == [10, 11, 12, 13, 14]
    assert values == [1e6 + k for k in range(5)]


def test_refuses_existing_output_and_bad_storage(ros_context: Context, tmp_path: Path) -> None:
    (tmp_path / "exists").mkdir()
    with pytest.raises(RecorderError, match="exists already; not overwriting"):
        recorder(ros_context, tmp_path / "exists")
    with pytest.raises(RecorderError, match="storage='zip' is not one of: mcap, sqlite3"):
        recorder(ros_context, tmp_path / "new", storage="zip")


def test_messages_waiting_at_shutdown_are_drained(ros_context: Context, tmp_path: Path) -> None:
    """Messages acknowledged by the middleware but never taken still reach the bag."""
    node = recorder(ros_context, tmp_path / "bag")
    talker = Node("talker", context=ros_context)
    try:
        publish_acked(talker, 200)
        ros_context.shutdown()  # as on SIGTERM: no callback has run
        node.close()
    finally:
        talker.destroy_node()
        node.destroy_node()
    with BagReader(tmp_path / "bag") as bag:
        values = [decode_fluid_pressure(m.data)[2] for m in bag.messages(["/pressure"])]
    assert values == [1e5 * k for k in range(200)]


def test_draining_at_shutdown_stops_at_its_deadline(ros_context: Context, tmp_path: Path) -> None:
    """A stop is not held up by messages that keep coming: drain() ends at its deadline, and
    what it leaves is counted as not written, in the log and in the bag."""
    node = recorder(ros_context, tmp_path / "bag")
    talker = Node("talker", context=ros_context)
    try:
        publish_acked(talker, 600)
        # one batch of one topic, then the deadline: the rest is taken, counted, not written
        assert node.drain(deadline_s=0.0) == 600
        written = node.message_count
        assert written < 600
        assert node.unwritten == {"/pressure": 600 - written}
        assert node.drain() == 0  # nothing twice
        node.close()
    finally:
        talker.destroy_node()
        node.destroy_node()
    with BagReader(tmp_path / "bag") as bag:
        assert bag.topics["/pressure"].count == written
        assert yaml.safe_load(bag.custom_data[LOST_KEY]) == {"/pressure": 600 - written}


def test_a_publisher_that_goes_on_does_not_hold_the_stop_up(
    ros_context: Context, tmp_path: Path
) -> None:
    """The drain ends at the stop instant: everything acknowledged before it is written, a
    stream that keeps coming (a realtime plant) ends each topic's drain at its first message
    received after the stop, which is counted, not recorded and not lost."""
    node = recorder(ros_context, tmp_path / "bag")
    talker = Node("talker", context=ros_context)
    publisher = talker.create_publisher(FluidPressure, "pressure", DATA_QOS)
    running = threading.Event()
    running.set()
    published = [0]

    def keep_publishing() -> None:
        k = published[0]
        while running.is_set():
            publisher.publish(pressure_msg(k, float(k)))
            k += 1
            published[0] = k
            time.sleep(0.0002)

    try:
        wait_matched([publisher])
        for k in range(2000):
            publisher.publish(pressure_msg(k, float(k)))
        published[0] = 2000
        assert publisher.wait_for_all_acked(ACKED)
        thread = threading.Thread(target=keep_publishing, daemon=True)
        thread.start()
        deadline = time.monotonic() + 60.0
        while published[0] < 2500:  # the stream runs while the recorder stops
            assert time.monotonic() < deadline
            time.sleep(0.01)
        started = time.monotonic()
        node.close()
        took = time.monotonic() - started
        assert thread.is_alive() and running.is_set()  # it kept publishing throughout
    finally:
        running.clear()
        talker.destroy_node()
        node.destroy_node()
    assert took < 30.0  # writes what had arrived; a loaded machine's pace, not the stream's
    assert node.after_stop == {"/pressure": 1}
    with BagReader(tmp_path / "bag") as bag:
        values = [decode_fluid_pressure(m.data)[2] for m in bag.messages(["/pressure"])]
        lost = yaml.safe_load(bag.custom_data[LOST_KEY])
    assert len(values) >= 2000 and values == [float(k) for k in range(len(values))]
    assert lost == {}


def test_what_is_received_after_the_stop() -> None:
    """The reception time decides, else the source time; no time, or one not on the system
    clock (an hour past the stop), is taken as received before: written, never dropped."""
    stop = 1_800_000_000 * 10**9
    assert _received_after({"received_timestamp": stop + 1, "source_timestamp": 1}, stop)
    assert not _received_after({"received_timestamp": stop, "source_timestamp": stop + 9}, stop)
    assert _received_after({"received_timestamp": 0, "source_timestamp": stop + 5}, stop)
    assert not _received_after({"received_timestamp": stop + 2 * 3600 * 10**9}, stop)
    assert not _received_after({"received_timestamp": 0, "source_timestamp": 0}, stop)
    assert not _received_after(None, stop) and not _received_after({}, stop)


def test_a_slow_disk_does_not_cut_the_drain_short(ros_context: Context, tmp_path: Path) -> None:
    """The stop is bounded by completeness: 2 x 1500 messages at 0.5 ms each (1.5 s) all kept."""
    n = 1500
    node = recorder(ros_context, tmp_path / "bag")
    talker = Node("talker", context=ros_context)
    write = node._bag.write

    def slow_write(topic: str, data: bytes, stamp_ns: int) -> None:
        time.sleep(0.0005)
        write(topic, data, stamp_ns)

    try:
        pressure = talker.create_publisher(FluidPressure, "pressure", DATA_QOS)
        command = talker.create_publisher(JointState, "actuator_command", DATA_QOS)
        wait_matched([pressure, command])
        for k in range(n):
            pressure.publish(pressure_msg(k, float(k)))
            command.publish(command_msg(k, 0.0, float(k)))
        assert pressure.wait_for_all_acked(ACKED) and command.wait_for_all_acked(ACKED)
        ros_context.shutdown()  # as on SIGTERM: no callback has run
        node._bag.write = slow_write  # type: ignore[method-assign]
        started = time.monotonic()
        node.close()
        took = time.monotonic() - started
    finally:
        talker.destroy_node()
        node.destroy_node()
    assert took > 1.0  # longer than the old fixed 1 s deadline
    with BagReader(tmp_path / "bag") as bag:
        assert bag.topics["/pressure"].count == n and bag.topics["/actuator_command"].count == n
        assert yaml.safe_load(bag.custom_data[LOST_KEY]) == {}


def test_topics_outside_the_contract_are_typed_from_the_graph(
    ros_context: Context, tmp_path: Path
) -> None:
    node = recorder(ros_context, tmp_path / "bag", topics=["/custom", "pressure"])
    talker = Node("talker", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        assert set(node._subscriptions_by_topic) == {"/pressure"}
        publisher = talker.create_publisher(String, "/custom", DATA_QOS)
        deadline = time.monotonic() + 120
        while node.message_count == 0:
            assert time.monotonic() < deadline, "/custom was never recorded"
            publisher.publish(String(data="hello"))
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        talker.destroy_node()
        node.destroy_node()
    with BagReader(tmp_path / "bag") as bag:
        assert bag.topics["/custom"].msgtype == topics.STRING
        assert {bag.decode(m).data for m in bag.messages(["/custom"])} == {"hello"}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_killed_recorder_leaves_a_complete_bag(
    ros_context: Context, tmp_path: Path, sig: int, storage: str
) -> None:
    n = 400
    talker = Node("talker", context=ros_context)
    try:
        params = talker.create_publisher(
            String, "pressure_controller/effective_parameters", LATCHED_QOS
        )
        changed = ControllerParameters.default().replace(du_alpha_max=0.5)
        params.publish(String(data=changed.to_ros_yaml()))  # before the recorder exists
        publishers = {
            name: talker.create_publisher(FluidPressure, name, DATA_QOS)
            for name in ("pressure", "pressure_setpoint", "pressure_reference")
        }
        command = talker.create_publisher(JointState, "actuator_command", DATA_QOS)
        with RecorderProcess(tmp_path / "bag", storage=storage) as process:
            process.wait_until_subscribed(talker, ["/pressure", "/actuator_command"])
            wait_matched([*publishers.values(), command, params])
            for k in range(n):
                publishers["pressure"].publish(pressure_msg(k, 1e6 + 100.0 * k))
                publishers["pressure_setpoint"].publish(pressure_msg(k, 3e6))
                publishers["pressure_reference"].publish(pressure_msg(k, 2e6 + k))
                command.publish(command_msg(k, 1e-4 * k, -0.01 * k))
            for publisher in (*publishers.values(), command, params):
                assert publisher.wait_for_all_acked(ACKED)
            status = process.stop(sig)
        assert status == 0, process.log()
        type_hash = str(talker.get_publishers_info_by_topic("/pressure")[0].topic_type_hash)
    finally:
        talker.destroy_node()

    assert "closed" in process.log()
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    counts = {
        t["topic_metadata"]["name"]: t["message_count"]
        for t in meta["rosbag2_bagfile_information"]["topics_with_message_count"]
    }
    assert counts == {
        "/pressure": n,
        "/pressure_setpoint": n,
        "/pressure_reference": n,
        "/actuator_command": n,
        "/pressure_controller/effective_parameters": 1,
    }
    with BagReader(tmp_path / "bag") as bag:
        assert bag.topics["/pressure"].type_hash == type_hash  # what rclpy's graph reports
        offered = bag.topics["/pressure_controller/effective_parameters"].qos[0]
        assert offered.durability.name == "TRANSIENT_LOCAL"
    run = read_run(tmp_path / "bag")
    assert np.array_equal(run.pressure, 1e6 + 100.0 * np.arange(n))
    assert np.array_equal(run.reference, 2e6 + np.arange(n))
    assert np.array_equal(run.u_alpha, 1e-4 * np.arange(n))
    assert np.array_equal(run.u_v, -0.01 * np.arange(n))
    assert run.limits.du_alpha_max == 0.5
    assert run.metadata["limits_source"].startswith("bag parameters")
    assert set(run.metadata["held_samples"].values()) == {0}


def test_a_stalled_recorder_catches_up_without_loss(ros_context: Context, tmp_path: Path) -> None:
    """Stopped (SIGSTOP) while 2 x 3000 messages go out, the recorder still records them all.

    The publishers keep their whole history (reliable, depth 3000), as the nodes' publishers
    must for a recording to be complete when the recorder falls behind.
    """
    n = 3000
    qos = QoSProfile(depth=n, reliability=ReliabilityPolicy.RELIABLE)
    talker = Node("talker", context=ros_context)
    try:
        pressure = talker.create_publisher(FluidPressure, "pressure", qos)
        command = talker.create_publisher(JointState, "actuator_command", qos)
        with RecorderProcess(tmp_path / "bag") as process:
            process.wait_until_subscribed(talker, ["/pressure", "/actuator_command"])
            wait_matched([pressure, command])
            process.pause()
            try:
                for k in range(n):
                    pressure.publish(pressure_msg(k, float(k)))
                    command.publish(command_msg(k, 0.0, float(k)))
            finally:
                process.resume()
            assert pressure.wait_for_all_acked(ACKED) and command.wait_for_all_acked(ACKED)
            assert process.stop(signal.SIGTERM) == 0, process.log()
    finally:
        talker.destroy_node()
    with BagReader(tmp_path / "bag") as bag:
        assert bag.topics["/pressure"].count == n and bag.topics["/actuator_command"].count == n
        values = [decode_fluid_pressure(m.data)[2] for m in bag.messages(["/pressure"])]
    assert values == [float(k) for k in range(n)]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_recorder_killed_with_sigkill_keeps_what_it_flushed(
    ros_context: Context, tmp_path: Path, storage: str
) -> None:
    """SIGKILL: no close, no metadata.yaml; the bag holds everything up to the last flush."""
    n = 500
    talker = Node("talker", context=ros_context)
    try:
        pressure = talker.create_publisher(FluidPressure, "pressure", DATA_QOS)
        with RecorderProcess(tmp_path / "bag", storage=storage) as process:
            process.wait_until_subscribed(talker, ["/pressure"])
            wait_matched([pressure])
            for k in range(n):
                pressure.publish(pressure_msg(k, float(k)))
            assert pressure.wait_for_all_acked(ACKED)
            deadline = time.monotonic() + 120.0
            while _stored(tmp_path / "bag", "/pressure") < n:  # flushed every 0.25 s
                assert time.monotonic() < deadline, process.log()
                time.sleep(0.1)
            assert process.stop(signal.SIGKILL) == -signal.SIGKILL
    finally:
        talker.destroy_node()
    assert not (tmp_path / "bag" / "metadata.yaml").exists()
    with BagReader(tmp_path / "bag") as bag:
        assert any("no metadata.yaml" in w for w in bag.warnings)
        values = [decode_fluid_pressure(m.data)[2] for m in bag.messages(["/pressure"])]
    assert values == [float(k) for k in range(n)]


def _stored(path: Path, topic: str) -> int:
    """Messages of ``topic`` readable in the (open) bag at ``path`` now."""
    try:
        with BagReader(path) as bag:
            info = bag.topics.get(topic)
            return info.count if info else 0
    except BagError:
        return 0


def test_a_recorder_that_cannot_start_leaves_no_bag(ros_context: Context, tmp_path: Path) -> None:
    with pytest.raises(RecorderError, match="invalid topic name 'bad name!'"):
        recorder(ros_context, tmp_path / "bag", topics=["pressure", "bad name!"])
    assert not (tmp_path / "bag").exists()


def test_recorder_process_refuses_an_existing_output(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    process = RecorderProcess(tmp_path / "bag", log_path=tmp_path / "recorder.log").start()
    assert process.wait(timeout=60) == 2
    assert "bag_recorder: error: bag output" in process.log()
    assert "exists already; not overwriting it" in process.log()


def test_stop_after_s_ends_the_recording_by_itself(tmp_path: Path) -> None:
    process = RecorderProcess(
        tmp_path / "bag", storage="sqlite3", ros_args=["-p", "stop_after_s:=0.5"]
    ).start()
    assert process.wait(timeout=60) == 0, process.log()
    assert "stop_after_s = 0.5 s reached" in process.log()
    with BagReader(tmp_path / "bag") as bag:
        assert bag.storage_identifier == "sqlite3" and bag.warnings == []


def test_latched_setpoints_published_before_the_recorder_reach_the_bag(
    ros_context: Context, tmp_path: Path
) -> None:
    """A transient-local setpoint publisher (the profile's QoS): its history and what follows,
    each sample once."""
    talker = Node("talker", context=ros_context)
    latched = QoSProfile(
        depth=100,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    setpoint = talker.create_publisher(FluidPressure, "pressure_setpoint", latched)
    for k in range(3):  # before the recorder exists
        setpoint.publish(pressure_msg(k, 1e6 * (k + 1)))
    node = recorder(ros_context, tmp_path / "bag", topics=["/pressure_setpoint"])
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 120.0
        while node.message_count < 3:
            assert time.monotonic() < deadline, "the latched setpoints never arrived"
            executor.spin_once(timeout_sec=0.05)
        for k in range(3, 5):
            setpoint.publish(pressure_msg(k, 1e6 * (k + 1)))
        assert setpoint.wait_for_all_acked(ACKED)
        deadline = time.monotonic() + 120.0
        while node.message_count < 5:
            assert time.monotonic() < deadline, "the live setpoints never arrived"
            executor.spin_once(timeout_sec=0.05)
        for _ in range(20):  # a duplicate would come now
            executor.spin_once(timeout_sec=0.01)
    finally:
        executor.remove_node(node)
        executor.shutdown()
        talker.destroy_node()
        node.destroy_node()
    with BagReader(tmp_path / "bag") as bag:
        values = sorted(decode_fluid_pressure(m.data)[2] for m in bag.messages())
        lost = yaml.safe_load(bag.custom_data[LOST_KEY])
    assert values == [1e6 * (k + 1) for k in range(5)]
    assert lost == {}


def test_messages_published_before_the_recorder_matched_are_reported(
    ros_context: Context, tmp_path: Path
) -> None:
    """A volatile publisher that started first: its early samples never reach the recorder,
    and the bag says how many (not "no message lost" alone)."""
    talker = Node("talker", context=ros_context)
    pressure = talker.create_publisher(FluidPressure, "pressure", DATA_QOS)
    for k in range(50):  # nobody subscribes yet
        pressure.publish(pressure_msg(k, float(k)))
    node = recorder(ros_context, tmp_path / "bag", topics=["/pressure"])
    try:
        wait_matched([pressure])
        for k in range(50, 60):
            pressure.publish(pressure_msg(k, float(k)))
        assert pressure.wait_for_all_acked(ACKED)
        node.close()
    finally:
        talker.destroy_node()
        node.destroy_node()
    with BagReader(tmp_path / "bag") as bag:
        assert bag.topics["/pressure"].count == 10
        missed = yaml.safe_load(bag.custom_data[MISSED_AT_START_KEY])
    assert missed == {"/pressure": 50}
