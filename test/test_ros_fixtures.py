"""The test isolation of conftest.py, checked with the real rclpy."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import conftest


def import_conftest(then: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    """A new Python process in ``env`` that imports conftest (claiming a domain), then runs
    ``then``."""
    return subprocess.run(
        [sys.executable, "-c", f"import conftest; {then}"],
        cwd=os.path.dirname(conftest.__file__),
        env=env,
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )


def test_environment_is_isolated(ros_domain_id: int) -> None:
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert os.environ["ROS_DOMAIN_ID"] == str(ros_domain_id)
    assert 1 <= ros_domain_id <= 101 or os.environ.get(conftest.KEEP_DOMAIN_ENV) == "1"
    assert os.environ["NUMBA_CACHE_DIR"]


def test_domain_lock_is_held_against_other_processes(ros_domain_id: int) -> None:
    if conftest._DOMAIN_LOCK is None:  # explicit domain kept: no lock to check
        assert os.environ.get(conftest.KEEP_DOMAIN_ENV) == "1"
        return
    lock_path = conftest.LOCK_DIR / conftest.LOCK_PATTERN.format(ros_domain_id)
    probe = (
        "import fcntl, sys\n"
        f"f = open({str(lock_path)!r}, 'a+')\n"
        "try:\n"
        "    fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)\n"
        "except BlockingIOError:\n"
        "    sys.exit(3)\n"
        "sys.exit(0)\n"
    )
    result = subprocess.run([sys.executable, "-c", probe], check=False, timeout=60)
    assert result.returncode == 3, "another process could take this run's domain lock"
    assert lock_path.read_text(encoding="ascii").strip() == str(os.getpid())


def test_second_process_claims_a_different_domain(ros_domain_id: int) -> None:
    if conftest._DOMAIN_LOCK is None:
        assert os.environ.get(conftest.KEEP_DOMAIN_ENV) == "1"
        return
    env = {k: v for k, v in os.environ.items() if k != conftest.KEEP_DOMAIN_ENV}
    result = import_conftest("print(conftest.DOMAIN_ID)", env)
    assert result.returncode == 0, result.stderr
    other = int(result.stdout.strip().splitlines()[-1])
    assert other != ros_domain_id
    assert 1 <= other <= 101


def test_keep_domain_rejects_invalid_id() -> None:
    env = dict(os.environ, ROS_DOMAIN_ID="seven", **{conftest.KEEP_DOMAIN_ENV: "1"})
    result = import_conftest("", env)
    assert result.returncode != 0
    assert "ROS_DOMAIN_ID='seven'" in result.stderr


def _roundtrip(context) -> list[str]:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String

    received: list[str] = []
    node = Node("conftest_roundtrip", context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        pub = node.create_publisher(String, "conftest_roundtrip", 10)
        node.create_subscription(
            String, "conftest_roundtrip", lambda m: received.append(m.data), 10
        )
        executor.add_node(node)
        deadline = time.monotonic() + 120.0  # guard against a hang, not a speed requirement
        while not received and time.monotonic() < deadline:
            pub.publish(String(data="ping"))
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
    return received


def test_two_contexts_in_sequence(ros_domain_id: int) -> None:
    import rclpy
    from rclpy.context import Context

    seen = []
    for _ in range(2):
        context = Context()
        rclpy.init(context=context, domain_id=ros_domain_id)
        try:
            assert context.ok()
            assert context.get_domain_id() == ros_domain_id
            assert _roundtrip(context)[0] == "ping"
            seen.append(context)
        finally:
            context.try_shutdown()
        assert not context.ok()
    assert seen[0] is not seen[1]


def test_ros_context_fixture(ros_context, ros_domain_id: int) -> None:
    assert ros_context.ok()
    assert ros_context.get_domain_id() == ros_domain_id
    assert _roundtrip(ros_context)[0] == "ping"
