"""Speed of the ROS 2 nodes: lockstep throughput and realtime timing (prints numbers).

    python benchmarks/bench_nodes.py            # everything (about a minute)
    python benchmarks/bench_nodes.py --only lockstep-1p
    python benchmarks/bench_nodes.py --realtime-seconds 10

- ``lockstep-1p``: plant, controller, governor (smooth) and profile as nodes of one process
  (one EventsExecutor, real DDS topics), the paper's case 2 (3001 steps at Ts = 1 ms); also with
  the SingleThreadedExecutor and with /clock on every step; then where the time goes (cProfile,
  shares scaled to the unprofiled run).
- ``lockstep-3p``: plant, controller and governor as three OS processes, started as the demo
  starts them; the setpoints (10 bar, 70 bar from t = 0.5 s) come from this process.
- ``realtime``: the plant in this process at 1 kHz on the wall clock, controller and governor
  as two processes: late / missed commands, command round trip, period jitter.

Every process gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS domain claimed by lock.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hydro_press_control.cli.demo import NodeProcesses, isolated_environment
from hydro_press_control.ros_domain import claim_domain

DOMAIN_ID, _LOCK = claim_domain()
os.environ.update(isolated_environment(DOMAIN_ID))

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import FluidPressure  # noqa: E402

from hydro_press_control import topics  # noqa: E402
from hydro_press_control.governor import warm_up  # noqa: E402
from hydro_press_control.loop.statistics import RealtimeStatistics  # noqa: E402
from hydro_press_control.nodes import messages  # noqa: E402
from hydro_press_control.nodes.in_process import overrides, start_system  # noqa: E402
from hydro_press_control.nodes.launch_plan import NodeLaunch, press_nodes  # noqa: E402
from hydro_press_control.nodes.press_plant import PressPlantNode  # noqa: E402
from hydro_press_control.nodes.qos import SETPOINT_PUB_QOS  # noqa: E402
from hydro_press_control.nodes.spinning import EXECUTOR_ENV, make_executor  # noqa: E402

CASE_STEPS = 3001


def new_context() -> Context:
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    return context


def lockstep_in_process(profile: bool = False, **plant) -> tuple[float, pstats.Stats | None]:
    """Steps per second of the case-2 run in one process (from step 5 to the end)."""
    context = new_context()
    system = start_system(
        context, governor_mode="smooth", case="violent", stop_time=3.0, plant=plant
    )
    try:
        assert system.spin_until(lambda: system.plant.plant.step_index >= 5, 30.0)
        k0, t0 = system.plant.plant.step_index, time.perf_counter()
        profiler = cProfile.Profile() if profile else None
        if profiler:
            profiler.enable()
        assert system.run_until_stopped(120.0)
        if profiler:
            profiler.disable()
        wall = time.perf_counter() - t0
        steps = system.plant.plant.step_index - k0
        return steps / wall, pstats.Stats(profiler) if profiler else None
    finally:
        system.destroy()
        context.try_shutdown()


GROUPS = {
    "executor (take, dispatch, DDS delivery)": ("spin_until_future_complete", "spin_once"),
    "publish (rclpy + DDS write)": ("publish_raw", "publisher.py", "get_subscription_count"),
    "serialisation (CDR codecs, /clock time source)": (
        "nodes/messages.py",
        "struct",
        "bag/cdr.py",
        "_clock.py",
        "_time.py",
        "time.py",
        "time_source.py",
        "clock.py",
    ),
    "governor (core)": ("governor.py",),
    "plant (core)": ("plant.py", "model.py"),
    "controller (core)": ("controller.py",),
}


def breakdown(stats: pstats.Stats) -> dict[str, float]:
    """Share of the profiled time per group (by the functions' own time)."""
    totals = dict.fromkeys(GROUPS, 0.0)
    totals["node logic (nodes/*.py) and the rest"] = 0.0
    all_time = 0.0
    for (filename, _line, function), (_cc, _nc, tottime, _ct, _callers) in stats.stats.items():
        all_time += tottime
        where = f"{filename}:{function}"
        for group, keys in GROUPS.items():
            if any(k in where for k in keys):
                totals[group] += tottime
                break
        else:
            totals["node logic (nodes/*.py) and the rest"] += tottime
    return {group: value / all_time for group, value in totals.items()}


def core_costs() -> dict[str, float]:
    """Mean time per step of the core alone [us] (the offline simulator's loop, case 2)."""
    from hydro_press_control.profiles import load_profile
    from hydro_press_control.simulation import simulate

    warm_up()
    simulate(load_profile("violent"), mode="smooth")
    run = simulate(load_profile("violent"), mode="smooth")
    return {
        "core loop (plant + governor + controller)": run.metadata["wall_s"] / run.t.size * 1e6,
        "governor step (mean)": float(run.compute_time.mean() * 1e6),
    }


def report_in_process() -> None:
    print(
        "== lockstep, one process (plant, controller, governor smooth, profile; case 2, Ts = 1 ms)"
    )
    rates = [lockstep_in_process()[0] for _ in range(3)]
    print(
        f"  EventsExecutor, /clock every 10 ms: {' '.join(f'{r:.0f}' for r in rates)} steps/s "
        f"(best {max(rates):.0f})"
    )
    every = lockstep_in_process(clock_period=0.0)[0]
    print(f"  EventsExecutor, /clock every step:  {every:.0f} steps/s")
    os.environ[EXECUTOR_ENV] = "single"
    try:
        single = lockstep_in_process()[0]
    finally:
        os.environ.pop(EXECUTOR_ENV)
    print(f"  SingleThreadedExecutor:             {single:.0f} steps/s")
    _rate, stats = lockstep_in_process(profile=True)
    step_us = 1e6 / max(rates)
    print(f"  where the time goes ({step_us:.0f} us per step unprofiled; cProfile shares):")
    for group, share in breakdown(stats).items():
        print(f"    {group:<42} {share * 100:5.1f} %  ~{share * step_us:4.0f} us")
    for name, us in core_costs().items():
        print(f"  offline, no ROS: {name:<40} {us:6.1f} us/step")


class SetpointUser(Node):
    """Publishes the case-2 setpoints as a user would and watches /clock."""

    def __init__(self, context: Context) -> None:
        super().__init__("bench_user", context=context)
        self.publisher = self.create_publisher(
            FluidPressure, topics.PRESSURE_SETPOINT, SETPOINT_PUB_QOS
        )
        self.clock: list[tuple[float, int]] = []
        self.create_subscription(Clock, topics.CLOCK_TOPIC, self._on_clock, 10, raw=True)

    def _on_clock(self, data: bytes) -> None:
        self.clock.append((time.perf_counter(), messages.decode_clock(data)))

    def send_case_2(self) -> None:
        self.publisher.publish(messages.encode_pressure(0, 1.0e6))
        self.publisher.publish(messages.encode_pressure(500_000_000, 7.0e6))


def three_nodes(timing: str, stop_time: float) -> list[NodeLaunch]:
    """Controller, governor (waiting for a setpoint) and plant of the demo's plan."""
    plan = {
        n.executable: n
        for n in press_nodes(
            case="violent", governor_mode="smooth", timing=timing, stop_time=stop_time
        )
    }
    return [plan["pressure_controller"], plan["reference_governor"], plan["press_plant"]]


def lockstep_processes(env: dict[str, str], logs: Path) -> float:
    context = new_context()
    executor = make_executor(context)
    user = SetpointUser(context)
    executor.add_node(user)
    processes = NodeProcesses(env, logs)
    try:
        for node in three_nodes("lockstep", 3.0):
            processes.start(node)
        deadline = time.monotonic() + 60.0
        while user.publisher.get_subscription_count() == 0:
            processes.check_alive()
            assert time.monotonic() < deadline, "the governor did not come up"
            executor.spin_once(timeout_sec=0.05)
        user.send_case_2()
        while not user.clock or user.clock[-1][1] < 3_000_000_000:
            processes.check_alive()
            assert time.monotonic() < deadline + 120.0, "the run did not finish"
            executor.spin_once(timeout_sec=0.05)
        (t0, s0), (t1, s1) = next(c for c in user.clock if c[1] > 0), user.clock[-1]
        return (s1 - s0) / 1e6 / (t1 - t0)
    finally:
        processes.stop()
        user.destroy_node()
        executor.shutdown()
        context.try_shutdown()


def report_processes() -> None:
    print("== lockstep, three processes (plant, controller, governor smooth; case 2)")
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as tmp:
        rates = [lockstep_processes(env, Path(tmp) / f"run{i}") for i in range(3)]
        print(
            f"  EventsExecutor:         {' '.join(f'{r:.0f}' for r in rates)} steps/s "
            f"(best {max(rates):.0f})"
        )
        env[EXECUTOR_ENV] = "single"
        single = lockstep_processes(env, Path(tmp) / "single")
        print(f"  SingleThreadedExecutor: {single:.0f} steps/s")


def realtime(seconds: float, env: dict[str, str], logs: Path) -> dict[str, float]:
    context = new_context()
    executor = make_executor(context)
    plant = PressPlantNode(
        context=context, parameter_overrides=overrides({"timing_mode": "realtime"})
    )
    user = Node("bench_user", context=context)
    setpoint = user.create_publisher(FluidPressure, topics.PRESSURE_SETPOINT, SETPOINT_PUB_QOS)
    for node in (plant, user):
        executor.add_node(node)
    processes = NodeProcesses(env, logs)
    try:
        for node in three_nodes("realtime", 0.0)[:2]:
            processes.start(node)
        deadline = time.monotonic() + 60.0
        while plant.stats.steps < 1000 or setpoint.get_subscription_count() == 0:
            processes.check_alive()
            assert time.monotonic() < deadline, "controller and governor did not come up"
            executor.spin_once(timeout_sec=0.01)
        plant.stats = RealtimeStatistics()  # count from here
        setpoint.publish(messages.encode_pressure(0, 3.0e6))
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        summary = plant.stats.summary(plant.plant.period)
        summary["final_pressure_bar"] = plant.plant.measurement().pressure / 1e5
        return summary
    finally:
        processes.stop()
        for node in (plant, user):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        context.try_shutdown()


def report_realtime(seconds: float) -> None:
    print(
        f"== realtime at 1 kHz for {seconds:g} s (plant here, controller and governor as two "
        "processes; setpoint 10 -> 30 bar)"
    )
    with tempfile.TemporaryDirectory() as tmp:
        s = realtime(seconds, dict(os.environ), Path(tmp))
    print(
        f"  steps {s['steps']:.0f}, late commands {s['late_commands']:.0f} "
        f"({s['late_fraction'] * 100:.2f} %), missed steps {s['missed_commands']:.0f} "
        f"({s['missed_fraction'] * 100:.2f} %)"
    )
    if "round_trip_median_s" in s:
        print(
            f"  command round trip: median {s['round_trip_median_s'] * 1e3:.3f} ms, "
            f"p99 {s['round_trip_p99_s'] * 1e3:.3f} ms, max {s['round_trip_max_s'] * 1e3:.3f} ms"
        )
    print(
        f"  period: mean {s['period_mean_s'] * 1e3:.4f} ms, jitter std "
        f"{s['period_jitter_std_s'] * 1e6:.1f} us, p99 |jitter| "
        f"{s['period_jitter_p99_s'] * 1e6:.1f} us, max period {s['period_max_s'] * 1e3:.3f} ms"
    )
    print(f"  pressure at the end: {s['final_pressure_bar']:.2f} bar")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("lockstep-1p", "lockstep-3p", "realtime"))
    parser.add_argument("--realtime-seconds", type=float, default=10.0)
    args = parser.parse_args()
    print(f"ROS_DOMAIN_ID={DOMAIN_ID}, {os.cpu_count()} CPUs, python {sys.version.split()[0]}")
    if args.only in (None, "lockstep-1p"):
        report_in_process()
    if args.only in (None, "lockstep-3p"):
        report_processes()
    if args.only in (None, "realtime"):
        report_realtime(args.realtime_seconds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
