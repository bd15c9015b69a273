"""A recorder whose disk fills: a clear error, a readable bag, an honest loss count, exit 2.

Faults are injected at the storage writer, under the real node and real rclpy: the MCAP file
accepts a byte budget and then fails with ``OSError(ENOSPC)`` (part of the failing chunk is
written, as on a real disk); the sqlite3 cursor fails with ``database or disk is full`` after
a number of inserts.  Where this process may mount a tmpfs (root), a real full disk is used too.
"""

from __future__ import annotations

import contextlib
import errno
import os
import sqlite3
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import FluidPressure

from hydro_press_control.bag import BagReader
from hydro_press_control.bag.cdr import decode_fluid_pressure
from hydro_press_control.bag.progress import LOST_KEY
from hydro_press_control.bag.recorder_process import RecorderProcess
from hydro_press_control.bag.writer import RESERVE_NAME
from hydro_press_control.nodes.bag_recorder import STORAGE_ERROR_KEY, BagRecorder
from hydro_press_control.nodes.in_process import start_system

ACKED = Duration(seconds=120)
ENOSPC = "No space left on device (ENOSPC)"
SQLITE_FULL = "sqlite3: database or disk is full"


class FullFile:
    """A storage file that takes ``budget`` more bytes, then fails like a full disk."""

    def __init__(self, real: Any, budget: int, error: int = errno.ENOSPC) -> None:
        self._real = real
        self.budget = budget
        self.error = error

    def write(self, data: Any) -> int:
        data = bytes(data)
        if len(data) > self.budget:
            self._real.write(data[: self.budget])  # a full disk takes what fits
            self.budget = 0
            raise OSError(self.error, os.strerror(self.error))
        self.budget -= len(data)
        return int(self._real.write(data))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)


class FullCursor:
    """An sqlite3 cursor whose message inserts fail once ``inserts`` more have been made."""

    def __init__(self, real: sqlite3.Cursor, inserts: int, error: str) -> None:
        self._real = real
        self.left = inserts
        self.error = error

    def execute(self, sql: str, parameters: Any = ()) -> Any:
        if sql.startswith("INSERT INTO messages"):
            if self.left == 0:
                raise sqlite3.OperationalError(self.error)
            self.left -= 1
        return self._real.execute(sql, parameters)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)


#: (storage, fault) -> the reason the recorder must give.
FAULTS = {
    ("mcap", "full"): ENOSPC,
    ("mcap", "io"): "Input/output error (EIO)",
    ("sqlite3", "full"): SQLITE_FULL,
    ("sqlite3", "io"): "sqlite3: disk I/O error",
}


def fill_disk(node: BagRecorder, storage: str, fault: str = "full") -> None:
    """From now on the recorder's storage fails (MCAP: after 500 bytes; sqlite3: 100 inserts)."""
    backend: Any = node._bag._writer.storage
    if storage == "mcap":
        backend.bio = FullFile(backend.bio, 500, errno.ENOSPC if fault == "full" else errno.EIO)
    else:
        error = "database or disk is full" if fault == "full" else "disk I/O error"
        backend.cursor = FullCursor(backend.cursor, 100, error)


def pressure_msg(k: int) -> FluidPressure:
    msg = FluidPressure()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
    msg.fluid_pressure = float(k)
    return msg


def spin_until(executor: SingleThreadedExecutor, done: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + 120.0
    while not done():
        assert time.monotonic() < deadline, what
        executor.spin_once(timeout_sec=0.05)


def bag_values(path: Path) -> tuple[list[float], dict[str, str]]:
    with BagReader(path) as bag:
        values = [decode_fluid_pressure(m.data)[2] for m in bag.messages(["/pressure"])]
        return values, dict(bag.custom_data)


@pytest.mark.parametrize(("storage", "fault"), list(FAULTS), ids=[f"{s}-{f}" for s, f in FAULTS])
def test_a_full_disk_keeps_the_flushed_bag_and_counts_what_was_not_written(
    ros_context: Context, tmp_path: Path, storage: str, fault: str
) -> None:
    first, second = 300, 500
    node = BagRecorder(
        context=ros_context,
        parameter_overrides=[
            Parameter("output", value=str(tmp_path / "bag")),
            Parameter("storage", value=storage),
            Parameter("topics", value=["/pressure"]),
        ],
    )
    talker = Node("talker", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        publisher = talker.create_publisher(
            FluidPressure,
            "/pressure",
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
        )
        while publisher.get_subscription_count() == 0:
            executor.spin_once(timeout_sec=0.05)
        for k in range(first):
            publisher.publish(pressure_msg(k))
        spin_until(executor, lambda: node.message_count == first, "first batch not written")
        node._flush()  # the first batch is on disk
        fill_disk(node, storage, fault)
        for k in range(first, first + second):
            publisher.publish(pressure_msg(k))
        assert publisher.wait_for_all_acked(ACKED)
        spin_until(executor, node.finished.done, "the recorder did not stop on a full disk")
        assert node.failure is not None
        node.close()
    finally:
        executor.remove_node(node)
        executor.shutdown()
        talker.destroy_node()
        node.destroy_node()
    reason = FAULTS[storage, fault]
    assert node.failure.reason == reason
    values, custom = bag_values(tmp_path / "bag")
    kept = len(values)  # the first batch, and what a commit of the second may have added
    assert first <= kept < first + second
    assert kept == first or storage == "sqlite3"  # (an MCAP flush fails at once here)
    assert values == [float(k) for k in range(kept)]  # a valid bag up to the last flush
    # every message acknowledged is in the bag or counted, none silently gone
    assert node.unwritten == {"/pressure": first + second - kept}
    assert yaml.safe_load(custom[LOST_KEY]) == {"/pressure": first + second - kept}
    assert custom[STORAGE_ERROR_KEY] == reason
    assert not (tmp_path / "bag" / RESERVE_NAME).exists()


def test_the_lockstep_plant_is_released_by_a_recorder_whose_disk_fills(
    ros_context: Context, tmp_path: Path
) -> None:
    """The recorder fails at step ~200 of 1000; the plant (waiting for it) still runs to the end."""
    node = BagRecorder(
        context=ros_context,
        parameter_overrides=[Parameter("output", value=str(tmp_path / "bag"))],
    )
    system = None
    try:
        system = start_system(
            ros_context,
            case="violent",
            stop_time=1.0,
            plant={"wait_for_subscribers": 3, "wait_for_recorder": True},
            extra=[node],
            # the recorder's own executor kind (it takes raw messages in its callbacks)
            executor=SingleThreadedExecutor(context=ros_context),
        )
        assert system.spin_until(lambda: system.plant.plant.step_index >= 200, 120.0)
        assert system.plant._progress_sub.get_publisher_count() == 1  # it waits for this one
        fill_disk(node, "mcap")
        assert system.spin_until(lambda: node.failure is not None, 120.0)
        failed_at = system.plant.plant.step_index
        assert system.run_until_stopped(timeout_s=120.0), (
            f"the plant stalled at step {system.plant.plant.step_index} after the recorder "
            f"failed at step {failed_at}"
        )
        assert system.plant.plant.step_index > failed_at + 500
    finally:
        node.close()
        if system is not None:
            system.destroy()
        else:
            node.destroy_node()
    with BagReader(tmp_path / "bag") as bag:
        pressure = bag.topics["/pressure"].count
        lost = yaml.safe_load(bag.custom_data[LOST_KEY])
    assert 0 < pressure < 1000
    assert lost["/pressure"] > 0


@contextlib.contextmanager
def tmpfs(mount: Path, size: str) -> Iterator[Path]:
    """A tmpfs of ``size`` at ``mount``; the test is skipped where mounting is refused."""
    mount.mkdir()
    if os.geteuid() != 0:
        pytest.skip("a real full disk needs root to mount a tmpfs")
    result = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mount)],
        capture_output=True,
        text=True,
        check=False,
    )
    if result.returncode != 0:
        pytest.skip(f"mounting a tmpfs is not allowed here: {result.stderr.strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 1.5 MiB tmpfs (the recorder's reserve takes 1 MiB)."""
    with tmpfs(tmp_path / "disk", "1536k") as mount:
        yield mount


def test_a_disk_without_room_for_the_reserve_is_refused_at_start(tmp_path: Path) -> None:
    with tmpfs(tmp_path / "disk", "512k") as mount:
        process = RecorderProcess(mount / "bag", log_path=tmp_path / "log").start()
        assert process.wait(timeout=60) == 2, process.log()
        assert "no room for its 1048576 byte reserve" in process.log(), process.log()
        assert "No space left on device (ENOSPC)" in process.log()
        assert not (mount / "bag").exists()


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_real_full_disk_ends_the_recorder_with_status_2_and_a_readable_bag(
    ros_context: Context, small_disk: Path, storage: str
) -> None:
    n = 30000  # some 3 MB of records: twice the disk
    output = small_disk / "bag"
    talker = Node("talker", context=ros_context)
    try:
        publisher = talker.create_publisher(
            FluidPressure, "/pressure", QoSProfile(depth=n, reliability=ReliabilityPolicy.RELIABLE)
        )
        process = RecorderProcess(
            output, topics=["/pressure"], storage=storage, log_path=small_disk.parent / "log"
        )
        with process:
            process.wait_until_subscribed(talker, ["/pressure"])
            deadline = time.monotonic() + 120.0
            while publisher.get_subscription_count() == 0:
                assert time.monotonic() < deadline
                time.sleep(0.02)
            for k in range(n):
                publisher.publish(pressure_msg(k))
            status = process.wait(timeout=120.0)
        log = process.log()
        assert status == 2, log
        values, custom = bag_values(output)
    finally:
        talker.destroy_node()
    assert "recording stopped" in log and str(output) in log, log
    assert "No space left on device" in log or "database or disk is full" in log, log
    assert "no message lost" not in log
    assert "Traceback" not in log, log
    assert 0 < len(values) < n
    assert values == [float(k) for k in range(len(values))]  # up to the last flush, no hole
    lost = yaml.safe_load(custom[LOST_KEY])
    assert lost["/pressure"] > 0 and len(values) + lost["/pressure"] <= n
    assert custom[STORAGE_ERROR_KEY]
