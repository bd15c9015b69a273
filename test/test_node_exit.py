"""Node processes stop cleanly: on SIGINT / SIGTERM within 2 s of the signal, status 0, no
traceback, no rosout error; a command-line mistake ends with status 2 and a message.

The whole stack runs (the demo's processes and parameters) so that callbacks are busy when the
signal lands.  Deadlines other than the 2 s from the signal are generous (start-up on a loaded
machine takes tens of seconds).
"""

from __future__ import annotations

import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState

from hydro_press_control import topics
from hydro_press_control.cli.demo import NodeProcesses, executable_command, isolated_environment
from hydro_press_control.nodes import shutdown
from hydro_press_control.nodes.launch_plan import press_nodes
from hydro_press_control.nodes.spinning import StopRequest, make_executor

EXIT_WITHIN_S = 2.0
STOP_ORDER = (
    "bag_recorder",
    "pressure_profile",
    "reference_governor",
    "pressure_controller",
    "press_plant",
)
BAD_OUTPUT = (
    "Traceback",
    "[FATAL]",
    "Failed to publish log message to rosout",
    "KeyboardInterrupt",
    "Exception in",
)


def _wait_exit(child: subprocess.Popen, deadline_s: float) -> float | None:
    """Seconds until ``child`` exits, None if it still runs after ``deadline_s``."""
    start = time.monotonic()
    try:
        child.wait(timeout=deadline_s)
    except subprocess.TimeoutExpired:
        return None
    return time.monotonic() - start


@pytest.mark.parametrize(
    ("sig", "timing"),
    [(signal.SIGINT, "lockstep"), (signal.SIGTERM, "realtime")],
    ids=["SIGINT-lockstep", "SIGTERM-realtime"],
)
def test_every_node_stops_within_2_s_of_a_signal(
    ros_context, ros_domain_id, tmp_path, sig, timing
) -> None:
    nodes = press_nodes(timing=timing, recorder_output=tmp_path / "bag")
    processes = NodeProcesses(isolated_environment(ros_domain_id), tmp_path / "logs")
    probe = Node("probe", context=ros_context)
    commands: list[int] = []
    probe.create_subscription(
        JointState,
        topics.ACTUATOR_COMMAND,
        lambda msg: commands.append(msg.header.stamp.nanosec),
        100,
    )
    executor = make_executor(ros_context)
    executor.add_node(probe)
    exits: dict[str, tuple[int | None, float | None]] = {}
    try:
        for node in nodes:
            processes.start(node)
        deadline = time.monotonic() + 180.0
        while len(commands) < 200:  # the loop runs: every node is busy in its callbacks
            processes.check_alive()
            assert time.monotonic() < deadline, "the loop did not start"
            executor.spin_once(timeout_sec=0.05)
        for name in STOP_ORDER:  # one at a time, the others still running
            child = processes.children[name]
            child.send_signal(sig)
            took = _wait_exit(child, EXIT_WITHIN_S)
            if took is None:  # the log gets the stacks of the node's threads
                child.send_signal(shutdown.STACKS_SIGNAL)
                took = _wait_exit(child, 30.0)
                took = None if took is None else EXIT_WITHIN_S + took
            exits[name] = (child.poll(), took)
    finally:
        executor.remove_node(probe)
        probe.destroy_node()
        executor.shutdown()
        processes.stop(timeout_s=5.0)
    for name, (status, took) in exits.items():
        log = (tmp_path / "logs" / f"{name}.log").read_text(errors="replace")
        assert took is not None and took <= EXIT_WITHIN_S, (name, took, log[-3000:])
        assert status == 0, (name, status, log[-3000:])
        for bad in BAD_OUTPUT:
            assert bad not in log, (name, bad, log[-3000:])
    recorder_log = (tmp_path / "logs" / "bag_recorder.log").read_text()
    if timing == "lockstep":  # the plant waits for the recorder: nothing may be lost
        assert "no message lost" in recorder_log, recorder_log[-3000:]
    else:  # realtime waits for nobody: a busy recorder may lose messages, and says how many
        assert re.search(r"closed: \d+ message\(s\).*(no message lost|lost: /)", recorder_log), (
            recorder_log[-3000:]
        )


def recorder_command(tmp_path: Path, *args: str) -> list[str]:
    """The ``bag_recorder`` executable writing to ``tmp_path / "bag"``, with more ROS arguments."""
    return [
        *executable_command("bag_recorder"),
        "--ros-args",
        "-p",
        f"output:={tmp_path / 'bag'}",
        *args,
    ]


def run_to_end(ros_domain_id: int, command: list[str]) -> subprocess.CompletedProcess[str]:
    """``command`` run in the isolated environment until it ends, its output captured."""
    return subprocess.run(
        command,
        env=isolated_environment(ros_domain_id),
        capture_output=True,
        text=True,
        timeout=120,
    )


def _catches(pid: int, sig: int) -> bool:
    """Whether process ``pid`` has a handler for ``sig`` (``SigCgt`` of /proc/<pid>/status)."""
    try:
        with open(f"/proc/{pid}/status") as status:
            for line in status:
                if line.startswith("SigCgt:"):
                    return bool(int(line.split()[1], 16) >> (sig - 1) & 1)
    except OSError:
        pass
    return False


def kill_if_running(child: subprocess.Popen) -> None:
    if child.poll() is None:
        child.kill()
        child.wait()


def assert_ended_cleanly(child: subprocess.Popen, text: str) -> None:
    """``child`` exited with status 0, and ``text`` (its output) shows no traceback."""
    assert child.returncode == 0, text
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text


def wait_catching(child: subprocess.Popen, sig: int, timeout_s: float = 60.0) -> None:
    """Wait (polling /proc) until the running ``child`` has a handler for ``sig``."""
    deadline = time.monotonic() + timeout_s
    while not _catches(child.pid, sig):
        assert child.poll() is None and time.monotonic() < deadline
        time.sleep(0.005)


@pytest.mark.parametrize("name", ["press_plant", "bag_recorder"])
def test_a_signal_while_starting_ends_the_node_quietly(ros_domain_id, tmp_path, name) -> None:
    """Ctrl-C while the node still imports numba and rclpy: status 0, no traceback."""
    child = subprocess.Popen(
        recorder_command(tmp_path) if name == "bag_recorder" else executable_command(name),
        env=isolated_environment(ros_domain_id),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        wait_catching(child, signal.SIGTERM)  # the package's handlers are in place
        child.send_signal(signal.SIGINT)
        output, _ = child.communicate(timeout=60)
    finally:
        kill_if_running(child)
    assert_ended_cleanly(child, output.decode(errors="replace"))


def test_sigusr1_prints_the_stacks_and_the_node_goes_on(ros_domain_id, tmp_path) -> None:
    """``kill -USR1`` shows where a node is (every thread's stack); SIGINT still stops it."""
    log_path = tmp_path / "recorder.log"
    with log_path.open("wb") as log:
        child = subprocess.Popen(
            recorder_command(tmp_path),
            env=isolated_environment(ros_domain_id),
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    try:
        wait_catching(child, shutdown.STACKS_SIGNAL)
        child.send_signal(shutdown.STACKS_SIGNAL)
        deadline = time.monotonic() + 60.0
        while "most recent call first" not in log_path.read_text(errors="replace"):
            assert child.poll() is None, "SIGUSR1 ended the node"
            assert time.monotonic() < deadline, "no stacks printed"
            time.sleep(0.01)
        assert child.poll() is None, "SIGUSR1 ended the node"
        child.send_signal(signal.SIGINT)
        child.wait(timeout=60)
    finally:
        kill_if_running(child)
    assert_ended_cleanly(child, log_path.read_text(errors="replace"))


@pytest.mark.parametrize(
    "name",
    [
        "press_plant",
        "pressure_controller",
        "reference_governor",
        "pressure_profile",
        "bag_recorder",
    ],
)
def test_an_unknown_ros_argument_is_a_clean_error(ros_domain_id, name) -> None:
    done = run_to_end(ros_domain_id, [*executable_command(name), "--ros-args", "--bogus-flag"])
    assert done.returncode == 2, done.stderr
    assert "--bogus-flag" in done.stderr and "invalid command line" in done.stderr
    assert "Traceback" not in done.stderr + done.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-p", "qos_depth:=0"], "parameter qos_depth"),
        (["-p", "qos_depth:=many"], "parameter qos_depth"),
        (["-p", "storage:=zip"], "parameter storage='zip'"),
        (["-p", "log_time:=later"], "parameter log_time='later'"),
        (["-p", "output:=/proc/no/such/bag"], "cannot create bag /proc/no/such/bag"),
        (["-p", "topics:=['bad name!']"], "invalid topic name"),
    ],
)
def test_bad_recorder_parameters_are_clean_errors(ros_domain_id, tmp_path, args, message) -> None:
    done = run_to_end(ros_domain_id, recorder_command(tmp_path, *args))
    assert done.returncode == 2, done.stderr
    assert message in done.stderr, done.stderr
    assert "Traceback" not in done.stderr + done.stdout


def test_a_stop_requested_while_the_main_thread_holds_the_futures_lock_completes() -> None:
    """A signal that lands inside ``Future.add_done_callback`` (every executor slice calls it)
    finds the future's lock taken by the thread it interrupted: the request must return at
    once and complete the future when the lock is free (it used to wait for it forever)."""
    stop = StopRequest()
    forwarded = Future()
    stop.forward(forwarded)
    with stop.future._lock:  # as the interrupted main thread holds it
        stop.request(signal.SIGTERM)
        assert not stop.future.done()
    deadline = time.monotonic() + 30.0
    while not (stop.future.done() and forwarded.done()):
        assert time.monotonic() < deadline, "the stop never completed"
        time.sleep(0.001)
    assert stop.future.result() == forwarded.result() == signal.SIGTERM
    late = Future()
    stop.forward(late)  # forwarded after the stop: completed at once
    assert late.done() and late.result() == signal.SIGTERM
