"""Largest pressure excursions of the load and restart faults of docs/faults.md (prints numbers).

    python benchmarks/fault_excursions.py                 # every scenario (a few minutes)
    python benchmarks/fault_excursions.py --only plant-restart,governor-restart
    python benchmarks/fault_excursions.py --burners 2     # realtime overload with 2 CPU burners

Scenarios (the nodes in one process, real DDS topics, the ``mild`` profile 10 -> 30 bar):

- ``plant-restart``: lockstep, the plant replaced by a new one at t = 0.3 s; the run of the new
  plant against ``simulate()``.
- ``governor-restart``: lockstep, the governor replaced at t = 0.52 s (setpoint 30 bar since
  0.5 s), the setpoints from the profile (transient local: the new governor gets them) and
  from an operator's one-shot volatile setpoint (``ros2 topic pub``: nothing to get back).
- ``two-presses``: ``/press1`` (mild) and ``/press2`` (violent) at once in one domain, each
  against ``simulate()``.
- ``realtime-overload``: realtime at 1 kHz, idle and with ``--burners`` CPU-burning processes:
  late and missed command fractions, overshoot above 30 bar, largest deviation from the
  setpoint after t = 1.5 s.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hydro_press_control.cli.demo import isolated_environment
from hydro_press_control.ros_domain import claim_domain

DOMAIN_ID, _LOCK = claim_domain()
os.environ.update(isolated_environment(DOMAIN_ID))

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import FluidPressure  # noqa: E402

from hydro_press_control import topics  # noqa: E402
from hydro_press_control.nodes import messages  # noqa: E402
from hydro_press_control.nodes.in_process import (  # noqa: E402
    InProcessSystem,
    start_system,
)
from hydro_press_control.nodes.press_plant import PressPlantNode  # noqa: E402
from hydro_press_control.nodes.reference_governor import ReferenceGovernorNode  # noqa: E402
from hydro_press_control.profiles import load_profile  # noqa: E402
from hydro_press_control.simulation import simulate  # noqa: E402

TS = 1e-3


class Recorder(Node):
    """``pressure`` and ``pressure_reference`` by stamp."""

    def __init__(self, context: Context, namespace: str | None = None) -> None:
        super().__init__(
            "excursion_recorder", context=context, **({"namespace": namespace} if namespace else {})
        )
        self.pressure: dict[int, float] = {}
        self.reference: dict[int, float] = {}
        self.create_subscription(FluidPressure, topics.PRESSURE, self._on_pressure, 1000, raw=True)
        self.create_subscription(
            FluidPressure, topics.PRESSURE_REFERENCE, self._on_reference, 1000, raw=True
        )

    def _on_pressure(self, data: bytes) -> None:
        stamp, value = messages.decode_pressure(data)
        self.pressure[stamp] = value

    def _on_reference(self, data: bytes) -> None:
        stamp, value = messages.decode_pressure(data)
        self.reference[stamp] = value

    def series(self, n: int) -> np.ndarray:
        return np.array([self.pressure[topics.step_stamp_ns(k, TS)] for k in range(n)])


@contextmanager
def new_context() -> Iterator[Context]:
    """An initialised rclpy context on this run's domain, shut down at the end."""
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    try:
        yield context
    finally:
        rclpy.shutdown(context=context)


def restart_and_finish(
    system: InProcessSystem,
    rec: Recorder,
    role: str,
    node_class: type[Node],
    values: dict[str, Any],
    duration: float,
) -> np.ndarray:
    """Replace the system's ``role`` node by a new ``node_class`` with the parameters
    ``values``, run the loop to ``duration`` [s]; the pressure of every step."""
    system.replace(role, node_class, values)
    assert system.run_until_stopped(120.0), f"no resume with the new {role}"
    n = round(duration / TS) + 1
    system.spin_until(lambda: topics.step_stamp_ns(n - 1, TS) in rec.pressure, 5.0)
    return rec.series(n)


def plant_restart() -> None:
    duration = load_profile("mild").duration
    with new_context() as context:
        rec = Recorder(context)
        system = start_system(context, case="mild", stop_time=0.3, extra=[rec])
        try:
            assert system.run_until_stopped(60.0)
            rec.pressure.clear()
            got = restart_and_finish(
                system, rec, "plant", PressPlantNode, {"stop_time": duration}, duration
            )
        finally:
            system.destroy()
    offline = simulate(load_profile("mild"), mode="smooth")
    fresh = (offline.pressure.max() - 3e6) / 1e5
    print(
        f"plant-restart: after the restart max |p - simulate| = "
        f"{np.max(np.abs(got - offline.pressure)):.3g} Pa; overshoot above 30 bar "
        f"{(got.max() - 3e6) / 1e5:.4f} bar (fresh run {fresh:.4f})"
    )


class Operator(Node):
    """Publishes one setpoint, as ``ros2 topic pub --once`` does (volatile, stamp 0)."""

    def __init__(self, context: Context) -> None:
        super().__init__("operator", context=context)
        self.publisher = self.create_publisher(FluidPressure, topics.PRESSURE_SETPOINT, 10)

    def send(self, value: float) -> None:
        self.publisher.publish(messages.encode_pressure(0, value))


def governor_restart(source: str) -> None:
    """The governor replaced at 0.52 s; setpoints from the profile or from an operator."""
    duration = load_profile("mild").duration
    profile = source == "profile"
    with new_context() as context:
        rec = Recorder(context)
        operator = Operator(context)
        system = start_system(
            context, case="mild" if profile else None, stop_time=duration, extra=[rec, operator]
        )
        try:
            if not profile:  # 30 bar from t = 0.5 s, like the profile
                assert system.spin_until(
                    lambda: topics.step_stamp_ns(499, TS) in rec.reference, 60.0
                )
                operator.send(3e6)
            assert system.spin_until(lambda: topics.step_stamp_ns(520, TS) in rec.reference, 60.0)
            restart = max(rec.pressure)
            got = restart_and_finish(
                system,
                rec,
                "governor",
                ReferenceGovernorNode,
                {"wait_for_setpoint": profile},
                duration,
            )
        finally:
            system.destroy()
    offline = simulate(load_profile("mild"), mode="smooth")
    k0 = round(restart * 1e-9 / TS)
    after = got[k0:]
    how = (
        "profile, latched setpoints"
        if profile
        else "operator's volatile one-shot setpoint, as ros2 topic pub"
    )
    deviation = np.max(np.abs(after - offline.pressure[k0:])) / 1e5
    print(
        f"governor-restart ({how}): pressure at the restart {got[k0] / 1e5:.2f} bar, final "
        f"{after[-1] / 1e5:.3f} bar (setpoint 30), overshoot above 30 bar "
        f"{(after.max() - 3e6) / 1e5:.4f} bar, max |p - simulate| after the restart "
        f"{deviation:.3f} bar"
    )


def two_presses() -> None:
    cases = {"/press1": ("mild", "smooth"), "/press2": ("violent", "lowpass")}
    with new_context() as context:
        recs, systems, executor = {}, {}, None
        try:
            for ns, (case, mode) in cases.items():
                recs[ns] = Recorder(context, ns)
                systems[ns] = start_system(
                    context,
                    governor_mode=mode,
                    case=case,
                    namespace=ns,
                    stop_time=load_profile(case).duration,
                    executor=executor,
                    extra=[recs[ns]],
                )
                executor = systems[ns].executor
            first = systems["/press1"]
            assert first.spin_until(lambda: all(s.plant.stopped for s in systems.values()), 240.0)
            for ns, (case, mode) in cases.items():
                n = round(load_profile(case).duration / TS) + 1
                last = topics.step_stamp_ns(n - 1, TS)
                first.spin_until(lambda r=recs[ns], s=last: s in r.pressure, 5.0)
                got = recs[ns].series(n)
                offline = simulate(load_profile(case), mode=mode)
                print(
                    f"two-presses {ns} ({case}/{mode}): max |p - simulate| = "
                    f"{np.max(np.abs(got - offline.pressure)):.3g} Pa"
                )
        finally:
            for system in systems.values():
                system.destroy()


def realtime(burners: int) -> None:
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(burners)]
    try:
        with new_context() as context:
            rec = Recorder(context)
            rt = {"timing_mode": "realtime"}
            system = start_system(
                context,
                case="mild",
                plant={"timing_mode": "realtime"},
                controller=rt,
                governor=rt,
                profile={"use_sim_time": False},
                extra=[rec],
            )
            try:
                # 8 s of wall time (the profile steps to 30 bar 0.5 s after its start)
                start = time.monotonic()
                system.spin_until(lambda: time.monotonic() - start > 8.0, 12.0)
                stats = system.plant.stats.summary(TS)
                stamps = np.array(sorted(rec.pressure))
                p = np.array([rec.pressure[s] for s in stamps])
                t = (stamps - stamps[0]) * 1e-9
            finally:
                system.destroy()
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()
    settled = p[t > t[-1] - 1.0]
    print(
        f"realtime, {burners} burner(s): late {stats['late_fraction']:.1%}, missed "
        f"{stats['missed_fraction']:.1%} of {stats['steps']} steps ({t[-1]:.2f} s of plant "
        f"time in 8 s); overshoot above 30 bar {(p.max() - 3e6) / 1e5:.3f} bar; max "
        f"|p - 30 bar| over the last second {np.max(np.abs(settled - 3e6)) / 1e5:.3f} bar"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default="", help="comma-separated scenarios")
    parser.add_argument("--burners", type=int, default=2)
    args = parser.parse_args()
    wanted = set(filter(None, args.only.split(","))) or {
        "plant-restart",
        "governor-restart",
        "two-presses",
        "realtime-overload",
    }
    if "plant-restart" in wanted:
        plant_restart()
    if "governor-restart" in wanted:
        governor_restart("profile")
        governor_restart("operator")
    if "two-presses" in wanted:
        two_presses()
    if "realtime-overload" in wanted:
        realtime(0)
        realtime(args.burners)


if __name__ == "__main__":
    main()
