"""Realtime under load: late and missed commands with CPU burners, normal or real-time priority.

    python benchmarks/realtime_load.py                       # the table (8 runs of ~10 s)
    python benchmarks/realtime_load.py --seconds 5 --burners 2 --governor-below 0
    python benchmarks/realtime_load.py --overload            # 4 burners, normal priority, 50 bar

Each run starts plant, controller and governor in realtime as OS processes (``separate``, as the
launch file does) or the plant alone and controller and governor in one process on one executor
(``composed``, as ROS 2 composition would), each with ``thread_priority`` (0: normal
scheduling, else SCHED_FIFO), plus ``--burners`` CPU burners (``python3 -c 'while True:
pass'``, stopped afterwards).  This process sends a 30 bar setpoint (10 -> 30 bar) and reads
``plant_status`` and ``pressure`` over ``--seconds`` once the loop runs: late commands (came
after their step), missed steps (integrated without their own command), overruns (periods the
plant integrated without a sample: it fell behind the wall clock and caught up), the pressure
at the end and the stamps' lag behind the system clock when they arrive here.

``--overload``: 4 burners, normal priority, separate processes, setpoint 50 bar for 20 s: the
realtime plant must keep real time and the stack must still reach and hold the setpoint.

Every process gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS domain claimed by lock.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hydro_press_control.cli.demo import NodeProcesses, isolated_environment
from hydro_press_control.nodes.launch_plan import NodeLaunch, press_nodes
from hydro_press_control.ros_domain import claim_domain

BURNER = [sys.executable, "-c", "while True: pass"]
LOOP = ("pressure_controller", "reference_governor", "press_plant")


def loop_nodes(priority: int, governor_below: int = 0) -> dict[str, NodeLaunch]:
    """Controller, governor and plant in realtime (the launch file's plan) at ``priority``.

    The governor ``governor_below`` lower (plant and controller carry every step's round trip;
    the governor has a whole period for its answer).
    """
    plan = {n.executable: n for n in press_nodes(timing="realtime")}
    below = {"reference_governor": governor_below if priority else 0}
    return {
        name: NodeLaunch(
            plan[name].executable,
            plan[name].params_file,
            {**plan[name].parameters, "thread_priority": priority - below.get(name, 0)},
            plan[name].namespace,
            plan[name].extra_params_files,
        )
        for name in LOOP
    }


def composed_child(priority: int) -> None:
    """Controller and governor as two nodes of this process on one executor (composition)."""
    import rclpy

    from hydro_press_control.nodes.in_process import node_arguments
    from hydro_press_control.nodes.pressure_controller import PressureControllerNode
    from hydro_press_control.nodes.reference_governor import ReferenceGovernorNode
    from hydro_press_control.nodes.spinning import make_executor

    nodes = loop_nodes(priority)
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    executor = make_executor(context)
    controller = PressureControllerNode(
        **node_arguments(context, nodes["pressure_controller"], None)
    )
    governor = ReferenceGovernorNode(**node_arguments(context, nodes["reference_governor"], None))
    for node in (controller, governor):
        executor.add_node(node)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    while not stop:
        executor.spin_once(timeout_sec=0.1)
    for node in (controller, governor):
        executor.remove_node(node)
        node.destroy_node()
    context.try_shutdown()


class Observer:
    """This process's node: sends the setpoint, reads plant_status and pressure."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.node import Node
        from sensor_msgs.msg import FluidPressure, JointState

        from hydro_press_control import topics
        from hydro_press_control.nodes import messages
        from hydro_press_control.nodes.qos import SETPOINT_PUB_QOS, STATE_QOS
        from hydro_press_control.nodes.spinning import make_executor

        self._messages = messages
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node("load_observer", context=self.context, enable_rosout=False)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self.status: tuple[float, ...] | None = None
        self.pressure: list[tuple[int, float]] = []  # stamp, value
        self._setpoint_args = (FluidPressure, topics.PRESSURE_SETPOINT, SETPOINT_PUB_QOS)
        self.setpoint = self.node.create_publisher(*self._setpoint_args)
        names = topics.PLANT_STATUS_NAMES
        self.node.create_subscription(
            JointState,
            topics.PLANT_STATUS,
            lambda d: setattr(self, "status", messages.decode_joints(d, names)[1]),
            STATE_QOS,
            raw=True,
        )
        self.node.create_subscription(
            FluidPressure, topics.PRESSURE, self._on_pressure, 1000, raw=True
        )
        from diagnostic_msgs.msg import DiagnosticArray

        from hydro_press_control.nodes.qos import DIAGNOSTICS_QOS

        self.stamp_lags: list[float] = []  # the plant's own: system time - latest stamp [s]
        self.node.create_subscription(
            DiagnosticArray, "/diagnostics", self._on_diagnostics, DIAGNOSTICS_QOS
        )

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            if status.name == "press_plant: loop":
                values = {kv.key: kv.value for kv in status.values}
                if "stamp_lag" in values:
                    self.stamp_lags.append(float(values["stamp_lag"]))

    def _on_pressure(self, data: bytes) -> None:
        self.pressure.append(self._messages.decode_pressure(data))

    def new_setpoint_publisher(self) -> None:
        """A fresh (latched) setpoint publisher: the next run's governor gets no old setpoint."""
        self.node.destroy_publisher(self.setpoint)
        self.setpoint = self.node.create_publisher(*self._setpoint_args)

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.node.destroy_node()
        self.executor.shutdown()
        self.context.try_shutdown()


@contextlib.contextmanager
def normal_priority() -> Iterator[None]:
    """This thread at normal scheduling meanwhile: the processes it starts inherit that."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    try:
        yield
    finally:
        os.sched_setscheduler(0, policy, param)


def start_burners(n: int) -> list[subprocess.Popen[bytes]]:
    with normal_priority():
        return [subprocess.Popen(BURNER) for _ in range(n)]


def stop_burners(burners: list[subprocess.Popen[bytes]]) -> None:
    for burner in burners:
        burner.kill()
        burner.wait()


def run(
    observer: Observer,
    env: dict[str, str],
    logs: Path,
    *,
    burners: int,
    priority: int,
    composed: bool,
    seconds: float,
    setpoint: float,
    governor_below: int,
) -> dict[str, Any]:
    """One run; the counts over ``seconds`` once the loop runs."""
    nodes = loop_nodes(priority, governor_below)
    processes = NodeProcesses(env, logs)
    observer.status = None  # from this run's plant only
    observer.pressure.clear()
    observer.new_setpoint_publisher()
    child: subprocess.Popen[bytes] | None = None
    load = start_burners(burners)
    try:
        with normal_priority():
            if composed:
                log = open(logs / "composed.log", "wb")
                child = subprocess.Popen(
                    [sys.executable, __file__, "--composed-child", str(priority)],  # one priority
                    env=env,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                )
            else:
                processes.start(nodes["pressure_controller"])
                processes.start(nodes["reference_governor"])
        deadline = time.monotonic() + 120.0
        while observer.setpoint.get_subscription_count() == 0:
            processes.check_alive()
            assert time.monotonic() < deadline, "controller and governor did not come up"
            observer.spin(0.1)
        with normal_priority():
            processes.start(nodes["press_plant"])
        while (
            observer.status is None
            or observer.status[1] < 500  # 0.5 s of steps answered
            or not observer.pressure
        ):
            processes.check_alive()
            assert time.monotonic() < deadline, "the loop did not start"
            observer.spin(0.05)
        observer.setpoint.publish(observer._messages.encode_pressure(0, setpoint))
        first = observer.status
        observer.pressure.clear()
        observer.stamp_lags.clear()
        observer.spin(seconds)
        last = observer.status
        if not observer.pressure:
            raise RuntimeError(
                f"no pressure received ({observer.node.count_publishers('/pressure')} "
                f"publishers, status {observer.status}):\n{processes.log_tail('press_plant')}"
            )
    finally:
        stop_burners(load)
        processes.stop()
        if child is not None:
            child.send_signal(signal.SIGINT)
            child.wait(timeout=20)
    late, steps, missed, overruns = (b - a for a, b in zip(first, last, strict=True))
    if steps <= 0:
        raise RuntimeError("no plant_status came during the run (this process was starved?)")
    stamps = np.array([s for s, _v in observer.pressure])
    values = np.array([v for _s, v in observer.pressure])
    lag = np.array(observer.stamp_lags or [float("nan")])
    end = stamps >= stamps[-1] - 2e9  # the last 2 s
    return {
        "steps": steps,
        "late": late / steps,
        "missed": missed / steps,
        "overruns": overruns / steps,
        "end_bar": values[-1] / 1e5,
        "end_ripple_bar": (values[end].max() - values[end].min()) / 1e5,
        "reached_s": float((stamps[np.argmax(np.abs(values - setpoint) < 1e5)] - stamps[0]) * 1e-9)
        if np.any(np.abs(values - setpoint) < 1e5)
        else float("nan"),
        "lag_median_ms": float(np.median(lag)) * 1e3,
        "lag_max_ms": float(lag.max()) * 1e3,
    }


def header() -> str:
    return (
        f"{'burners':>7} {'priority':>8} {'layout':>9} {'steps':>6} {'late':>7} {'missed':>7} "
        f"{'overrun':>7} {'end bar':>7} {'reached':>7} {'ripple':>6} {'lag med':>7} {'lag max':>7}"
    )


def line(burners: int, priority: int, layout: str, r: dict[str, Any]) -> str:
    return (
        f"{burners:7d} {priority or 'normal':>8} {layout:>9} {r['steps']:6.0f} "
        f"{r['late']:7.2%} {r['missed']:7.2%} {r['overruns']:7.2%} {r['end_bar']:7.2f} "
        f"{r['reached_s']:6.2f}s {r['end_ripple_bar']:6.3f} {r['lag_median_ms']:6.1f}ms "
        f"{r['lag_max_ms']:6.1f}ms"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="measured time per run")
    parser.add_argument("--burners", default="0,2", help="CPU burners per run (default 0,2)")
    parser.add_argument("--priorities", default="0,80", help="thread_priority (default 0,80)")
    parser.add_argument(
        "--layouts", default="separate,composed", help="separate and/or composed (default both)"
    )
    parser.add_argument(
        "--governor-below",
        type=int,
        default=10,
        help="the governor's thread_priority this much below the others' (default 10)",
    )
    parser.add_argument("--overload", action="store_true", help="4 burners, normal, 50 bar")
    parser.add_argument("--composed-child", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.composed_child is not None:
        composed_child(args.composed_child)
        return 0
    domain_id, _lock = claim_domain()
    env = isolated_environment(domain_id)
    os.environ.update(env)
    print(
        f"ROS_DOMAIN_ID={domain_id}, {os.cpu_count()} CPUs, load average "
        f"{os.getloadavg()[0]:.1f} before the runs"
    )
    # this process reads 1000 pressure samples a second: at the lowest real-time priority it
    # is not starved by the burners (it then runs before the normal-priority loop's nodes)
    from hydro_press_control.loop.scheduling import SchedulingRequest, apply_scheduling

    result = apply_scheduling(SchedulingRequest(priority=1))
    print("observer:", "; ".join(result.applied + result.refused))
    observer = Observer(domain_id)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            if args.overload:
                seconds = max(args.seconds, 20.0)
                print(f"overload: 4 burners, normal priority, setpoint 50 bar, {seconds:g} s")
                print(header())
                r = run(
                    observer,
                    env,
                    Path(tmp),
                    burners=4,
                    priority=0,
                    composed=False,
                    seconds=seconds,
                    setpoint=5.0e6,
                    governor_below=0,
                )
                print(line(4, 0, "separate", r))
                return 0
            print(
                f"setpoint 10 -> 30 bar, {args.seconds:g} s measured per run; with a priority "
                f"the governor {args.governor_below} below (composed: one process, one priority)"
            )
            print(header())
            for burners in (int(b) for b in args.burners.split(",")):
                for priority in (int(p) for p in args.priorities.split(",")):
                    for layout in args.layouts.split(","):
                        logs = Path(tmp) / f"{burners}_{priority}_{layout}"
                        logs.mkdir()
                        r = run(
                            observer,
                            env,
                            logs,
                            burners=burners,
                            priority=priority,
                            composed=layout == "composed",
                            seconds=args.seconds,
                            setpoint=3.0e6,
                            governor_below=args.governor_below,
                        )
                        print(line(burners, priority, layout, r), flush=True)
    finally:
        observer.close()
    print(
        "late: commands after their step; missed: steps integrated without their own command; "
        "overrun: periods without a sample (fractions of the steps); reached: first within "
        "1 bar of the setpoint; ripple: peak-to-peak over the last 2 s; lag: the plant's "
        "stamp_lag on /diagnostics (system time minus the latest sample's stamp, once a second)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
