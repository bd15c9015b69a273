"""Speed of recording and analysis: bag writing and reading, metrics, CDR codecs, recorder.

Prints numbers; asserts nothing.  Run from the repository root:

    python benchmarks/bench_analysis.py              # synthetic 10 s run at 1 kHz
    python benchmarks/bench_analysis.py --recorder   # also: bag_recorder fed over DDS

What it measures:

1. ``write_run_bag`` of a 10 s, 1 kHz run with every optional signal (9 topics per step), MCAP
   and sqlite3: wall time, messages per second, bag size.
2. ``read_run`` of the same bags, and ``compute_metrics`` of the series.
3. The dedicated CDR codecs against ``rosbags``' generic (de)serialiser, per message.
4. With ``--recorder`` (needs rclpy; set ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE):
   ``bag_recorder`` in a child process receiving the four required topics from a publisher in
   this process as fast as it can publish; reports the publishing rate and how many steps
   reached the bag (the recorder keeps 1000 messages per topic in its queue: a recorder slower
   than the publisher by more would lose the oldest).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hydro_press_control import topics
from hydro_press_control.bag import cdr, read_run, write_run_bag
from hydro_press_control.bag.typestore import jazzy_typestore
from hydro_press_control.metrics import compute_metrics
from hydro_press_control.parameters import ControllerParameters
from hydro_press_control.series import OPTIONAL_VALUE_SIGNALS, RunSeries

OPTIONAL = OPTIONAL_VALUE_SIGNALS


def synthetic_run(seconds: float, ts: float = 1e-3) -> RunSeries:
    n = round(seconds / ts) + 1
    t = np.arange(n) * ts
    setpoint = np.where(t >= 0.5, 7e6, 1e6)
    pressure = 1e6 + 6e6 * (1 - np.exp(-np.clip(t - 0.5, 0, None) / 0.2))
    rng = np.random.default_rng(0)
    extra = {name: rng.normal(size=n) for name in OPTIONAL}
    return RunSeries(
        ts=ts,
        t=t,
        setpoint=setpoint,
        reference=pressure.copy(),
        pressure=pressure,
        u_alpha=0.05 * np.sin(t),
        u_v=np.cos(t),
        limits=ControllerParameters.default().limits,
        label="smooth",
        metadata={"governor_mode": "smooth"},
        violation_foreseen=rng.random(n) > 0.5,
        hold_infeasible=rng.random(n) > 0.9,
        iterations=rng.integers(1, 12, n),
        late_commands=0,
        **extra,
    )


def bench_bags(seconds: float, workdir: Path) -> None:
    run = synthetic_run(seconds)
    steps = len(run.t)
    print(f"run: {seconds:g} s at 1 kHz = {steps} steps")
    for storage in ("mcap", "sqlite3"):
        path = workdir / storage
        t0 = time.perf_counter()
        write_run_bag(run, path, storage=storage)
        t_write = time.perf_counter() - t0
        size = sum(f.stat().st_size for f in path.iterdir())
        t0 = time.perf_counter()
        back = read_run(path)
        t_read = time.perf_counter() - t0
        t0 = time.perf_counter()
        compute_metrics(back)
        t_metrics = time.perf_counter() - t0
        messages = steps * 9 + 1
        print(
            f"  {storage:<8} write {t_write:6.2f} s ({messages / t_write:8.0f} msg/s, "
            f"{size / 1e6:5.1f} MB)  read_run {t_read:6.2f} s ({messages / t_read:8.0f} msg/s)"
            f"  compute_metrics {t_metrics * 1e3:6.1f} ms"
        )


def bench_codecs() -> None:
    store = jazzy_typestore()
    state = cdr.encode_joint_state(5, topics.ACTUATOR_STATE_NAMES, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
    pressure = cdr.encode_fluid_pressure(5, 1e6)
    number = 20000
    rows = [
        ("JointState decode, ours", lambda: cdr.decode_joint_state(state)),
        ("JointState decode, rosbags", lambda: store.deserialize_cdr(state, topics.JOINT_STATE)),
        (
            "JointState encode, ours",
            lambda: cdr.encode_joint_state(
                5, topics.ACTUATOR_STATE_NAMES, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]
            ),
        ),
        ("FluidPressure decode, ours", lambda: cdr.decode_fluid_pressure(pressure)),
        (
            "FluidPressure decode, rosbags",
            lambda: store.deserialize_cdr(pressure, topics.FLUID_PRESSURE),
        ),
        ("FluidPressure encode, ours", lambda: cdr.encode_fluid_pressure(5, 1e6)),
    ]
    print("codecs (per message):")
    for label, call in rows:
        seconds = min(timeit.repeat(call, number=number, repeat=3)) / number
        print(f"  {label:<30} {seconds * 1e6:6.2f} us")


def bench_recorder(workdir: Path, n: int) -> None:
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import FluidPressure, JointState

    from hydro_press_control.bag.recorder_process import RecorderProcess

    rclpy.init()
    node = Node("bench_publisher")
    # History as deep as the run: the publishers never drop a sample the recorder lacks.
    qos = QoSProfile(depth=n, reliability=ReliabilityPolicy.RELIABLE)
    names = ("pressure", "pressure_setpoint", "pressure_reference")
    fluid = {name: node.create_publisher(FluidPressure, name, qos) for name in names}
    command = node.create_publisher(JointState, "actuator_command", qos)
    try:
        with RecorderProcess(workdir / "recorded") as process:
            process.wait_until_subscribed(node, [f"/{name}" for name in names])
            while any(p.get_subscription_count() == 0 for p in (*fluid.values(), command)):
                time.sleep(0.01)
            msg, js = FluidPressure(), JointState()
            js.name = list(topics.ACTUATOR_COMMAND_NAMES)
            t0 = time.perf_counter()
            for k in range(n):
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 10**6, 10**9)
                js.header.stamp = msg.header.stamp
                msg.fluid_pressure = 1e6 + k
                for publisher in fluid.values():
                    publisher.publish(msg)
                js.position = [1e-5 * k, 0.0]
                command.publish(js)
            elapsed = time.perf_counter() - t0
            for publisher in (*fluid.values(), command):
                publisher.wait_for_all_acked(rclpy.duration.Duration(seconds=30))
            process.stop()
        run = read_run(workdir / "recorded")
        print(
            f"recorder: {4 * n} messages published in {elapsed:.2f} s "
            f"({4 * n / elapsed:.0f} msg/s, {n / elapsed:.0f} steps/s); "
            f"{len(run.t)} of {n} steps in the bag, held samples {run.metadata['held_samples']}"
        )
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated run length [s]")
    parser.add_argument("--recorder", action="store_true", help="also time bag_recorder")
    parser.add_argument("--steps", type=int, default=5000, help="steps sent to the recorder")
    args = parser.parse_args()
    workdir = Path(tempfile.mkdtemp(prefix="bench_analysis_"))
    try:
        bench_bags(args.seconds, workdir)
        bench_codecs()
        if args.recorder:
            bench_recorder(workdir, args.steps)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
