"""Start one node executable of an install space the way ``ros2 run`` finds it, and check it.

Used by ``.ci/colcon_check`` after sourcing the colcon install space.  The executable is found
through the ament index (``<prefix>/lib/<package>/<executable>``), started in a namespace of its
own on a ROS domain claimed with ``test/conftest.py``'s lock, awaited in the ROS graph, and
(for ``press_plant``, which runs on the installed default parameters) must publish a finite
``pressure``; then it is stopped with SIGINT and must exit with status 0.  Exit status 1 and a
message on any failure.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

PACKAGE = "hydro_press_control"
NAMESPACE = "/colcon_check"
#: Executables whose output is checked: executable -> relative topic of FluidPressure messages.
PRESSURE_TOPIC = {"press_plant": "pressure"}


class ProbeError(RuntimeError):
    """The installed node did not behave as expected."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Parse the command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repo", type=Path, required=True, help="source checkout (for conftest)")
    parser.add_argument("--prefix", type=Path, required=True, help="expected package prefix")
    parser.add_argument("--executable", default="press_plant", help="node executable to run")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for the node")
    return parser.parse_args(argv)


def _log_tail(path: Path, lines: int = 40) -> str:
    text = path.read_text(encoding="utf-8", errors="replace").splitlines()
    return "\n".join(text[-lines:])


def probe(args: argparse.Namespace) -> None:
    """Run the checks; raise :class:`ProbeError` on the first failure."""
    sys.path.insert(0, str(args.repo / "test"))
    import conftest  # claims a free ROS domain for this process's lifetime
    import rclpy
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import FluidPressure

    prefix = Path(get_package_prefix(PACKAGE))
    if prefix.resolve() != args.prefix.resolve():
        raise ProbeError(f"ament index resolves {PACKAGE} to {prefix}, not {args.prefix}")
    print(f"  ok   ament index: prefix {prefix}, share {get_package_share_directory(PACKAGE)}")

    exe = prefix / "lib" / PACKAGE / args.executable
    log_path = Path.cwd() / f"{args.executable}.log"
    env = dict(os.environ, ROS_DOMAIN_ID=str(conftest.DOMAIN_ID))
    with open(log_path, "wb") as log:
        process = subprocess.Popen(
            [str(exe), "--ros-args", "-r", f"__ns:={NAMESPACE}"],
            stdout=log,
            stderr=subprocess.STDOUT,
            env=env,
        )
    try:
        context = Context()
        rclpy.init(context=context, domain_id=conftest.DOMAIN_ID)
        node = Node("colcon_check_probe", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        pressures: list[float] = []
        topic = PRESSURE_TOPIC.get(args.executable)
        if topic is not None:
            node.create_subscription(
                FluidPressure,
                f"{NAMESPACE}/{topic}",
                lambda msg: pressures.append(msg.fluid_pressure),
                10,
            )
        found: list[str] = []
        deadline = time.monotonic() + args.timeout
        try:
            while time.monotonic() < deadline and process.poll() is None:
                if not found:
                    found = [n for n, ns in node.get_node_names_and_namespaces() if ns == NAMESPACE]
                if found and (topic is None or pressures):
                    break
                executor.spin_once(timeout_sec=0.1)
        finally:
            executor.shutdown()
            node.destroy_node()
            context.try_shutdown()
        if not found:
            status = process.poll()
            why = (
                f"exited with status {status} before it appeared in the ROS graph"
                if status is not None
                else f"never appeared in the ROS graph within {args.timeout:.0f} s"
            )
            raise ProbeError(f"{exe} {why}; its output:\n{_log_tail(log_path)}")
        print(f"  ok   {exe} runs as {found} in ROS domain {conftest.DOMAIN_ID}")
        if topic is not None:
            if not pressures:
                raise ProbeError(
                    f"{args.executable} published nothing on {NAMESPACE}/{topic} within "
                    f"{args.timeout:.0f} s; its output:\n{_log_tail(log_path)}"
                )
            if not all(math.isfinite(p) for p in pressures):
                raise ProbeError(f"{args.executable} published non-finite {topic}: {pressures}")
            print(f"  ok   {NAMESPACE}/{topic}: {pressures[0]:.4g} Pa ({len(pressures)} messages)")
        process.send_signal(signal.SIGINT)
        try:
            status = process.wait(timeout=20.0)
        except subprocess.TimeoutExpired as err:
            raise ProbeError(f"{args.executable} did not stop within 20 s of SIGINT") from err
        if status != 0:
            raise ProbeError(
                f"{args.executable} exited with status {status} after SIGINT (expected 0); "
                f"its output:\n{_log_tail(log_path)}"
            )
        print(f"  ok   {args.executable} stopped cleanly on SIGINT")
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def main(argv: list[str] | None = None) -> int:
    """Entry point: 0 if the node ran and stopped cleanly, 1 otherwise."""
    try:
        probe(parse_args(argv))
    except ProbeError as err:
        print(f"node_probe: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
