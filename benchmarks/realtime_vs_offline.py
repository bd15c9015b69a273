"""Realtime against offline: the rise of case 2 through the nodes on the wall clock and offline.

    python benchmarks/realtime_vs_offline.py                  # one realtime run
    python benchmarks/realtime_vs_offline.py --runs 3 --priority 80

Rows, all the default design with its smooth governor on the paper's case 2 (10 -> 70 bar):

- ``offline``: :func:`~hydro_press_control.simulation.simulate` (``hydro-press-sim --case
  violent``): the governor answers step k before the controller computes it.
- ``order, as before``: the same core objects in the realtime nodes' order as it was: the
  controller answers measurement k at once with the reference it holds (the governor's answer
  of step k-1), the governor predicts from step k as if its reference applied at k.
- ``order, one ahead``: the realtime nodes' order now: the governor answers step k with the
  reference of step k+1, predicted from the state one step ahead
  (:func:`~hydro_press_control.governor.predict_next_step`).
- ``realtime N``: the demo's run (``hydro-press-demo --timing realtime``): recorder,
  controller, governor, profile and plant as separate processes, the plant at 1 kHz on the
  wall clock, analysed as ``hydro-press-analyze`` does; ``--priority`` gives the plant,
  controller and governor that SCHED_FIFO ``thread_priority``.

Columns: rise (10-90 %), the ratio to offline, overshoot, the steps the governor held with no
feasible reference (``hold_infeasible``), violations foreseen, and for the realtime runs the
plant's late commands and the steps with no command.

Every process gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS domain claimed by lock.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hydro_press_control.cli.analyze import analyze_bag
from hydro_press_control.cli.demo import RunMonitor, isolated_environment, run_once
from hydro_press_control.controller import PressureController
from hydro_press_control.governor import make_governor
from hydro_press_control.metrics import _first_crossing, _overshoot, find_setpoint_changes
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    PlantParameters,
)
from hydro_press_control.plant import PressPlant
from hydro_press_control.profiles import load_profile
from hydro_press_control.ros_domain import claim_domain
from hydro_press_control.series import RunSeries
from hydro_press_control.simulation import simulate

CASE = "violent"


def _row(
    run: str,
    t: np.ndarray,
    setpoint: np.ndarray,
    pressure: np.ndarray,
    hold_infeasible: np.ndarray,
    foreseen: np.ndarray,
    **extra: Any,
) -> dict[str, Any]:
    """Rise and overshoot of the largest setpoint change (as ``metrics.step_metrics``)."""
    changes = find_setpoint_changes(setpoint)
    counts = {
        "hold_infeasible": int(np.sum(hold_infeasible > 0.5)),
        "foreseen": int(np.sum(foreseen > 0.5)),
    }
    if not changes:  # a recording that missed the step (an overloaded machine)
        return {"run": run, "rise": None, "overshoot": float("nan"), **counts, **extra}
    change = max(changes, key=lambda c: abs(c.size))
    window = slice(change.start, change.window_end)
    progress = (pressure[window] - change.initial) / change.size
    t_rel = t[window] - t[change.start]
    t10, t90 = _first_crossing(t_rel, progress, 0.1), _first_crossing(t_rel, progress, 0.9)
    return {
        "run": run,
        "rise": None if t10 is None or t90 is None else t90 - t10,
        "overshoot": _overshoot(progress),
        **counts,
        **extra,
    }


def _series_row(run: str, series: RunSeries, **extra: Any) -> dict[str, Any]:
    assert series.hold_infeasible is not None and series.violation_foreseen is not None
    return _row(
        run,
        np.asarray(series.t),
        np.asarray(series.setpoint),
        np.asarray(series.pressure),
        series.hold_infeasible,
        series.violation_foreseen,
        **extra,
    )


def offline() -> dict[str, Any]:
    """The offline run of case 2."""
    return _series_row("offline", simulate(load_profile(CASE)))


def realtime_order(ahead: bool) -> dict[str, Any]:
    """Case 2 with the core objects in the realtime nodes' order, timing ideal (no latency).

    The controller answers measurement k with the reference it holds; the governor answers
    from step k's measurement and controller state: for step k+1 through the prediction one
    step ahead (``ahead``), or as if its reference applied at k (the order as it was).
    """
    profile = load_profile(CASE)
    pp, cp, gp = (
        PlantParameters.default(),
        ControllerParameters.default(),
        GovernorParameters.default(),
    )
    plant, controller, governor = PressPlant(pp), PressureController(cp), make_governor(gp, cp)
    first = plant.measurement()
    controller.reset(first)
    governor.reset(first.pressure)
    ts = cp.Ts
    n = round(profile.duration / ts) + 1
    t = np.arange(n) * ts
    setpoints = profile.values(np.append(t, n * ts))
    held = first.pressure  # the reference the controller holds
    pressure, hold, foreseen = np.zeros(n), np.zeros(n), np.zeros(n)
    for k in range(n):
        m = plant.measurement()
        state = controller.state  # stamped t_k: the state the controller answers m_k from
        out = controller.step(m, held)
        if ahead:
            g = governor.step(setpoints[k + 1], *governor.predict_next_step(m, state, held))
        else:
            g = governor.step(setpoints[k], m, state)
        held = g.reference
        pressure[k], hold[k], foreseen[k] = m.pressure, g.hold_infeasible, g.violation_foreseen
        plant.step(out.u_alpha, out.u_v)
    run = "order, one ahead" if ahead else "order, as before"
    return _row(run, t, setpoints[:n], pressure, hold, foreseen)


def realtime(run: int, out: Path, ros_args: list[str], monitor: RunMonitor, env: dict) -> dict:
    """One realtime run of case 2 through the nodes (the demo's run)."""
    args = argparse.Namespace(case=CASE, timing="realtime", ros_args=ros_args, timeout=120.0)
    duration = load_profile(CASE).duration
    bag = run_once("default", "smooth", args, monitor, env, out / f"run{run}", duration)
    series, metrics = analyze_bag(str(bag), None, None)
    late = series.late_commands
    missing = metrics["missing_samples"].get("/actuator_command", -1)
    return _series_row(
        f"realtime {run}",
        series,
        late=-1 if late is None else int(late),
        no_command=missing,
        steps=len(series.t),
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1, help="realtime runs (default 1)")
    parser.add_argument(
        "--priority",
        type=int,
        default=0,
        help="thread_priority of plant, controller and governor (SCHED_FIFO; 0: normal)",
    )
    args = parser.parse_args()
    domain_id, _lock = claim_domain()
    env = isolated_environment(domain_id)
    os.environ.update(env)
    ros_args = ["--ros-args", "-p", f"thread_priority:={args.priority}"] if args.priority else []
    print(
        f"ROS_DOMAIN_ID={domain_id}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}, "
        f"realtime nodes at {'SCHED_FIFO ' + str(args.priority) if args.priority else 'normal'}"
        " priority"
    )
    rows = [offline(), realtime_order(ahead=False), realtime_order(ahead=True)]
    monitor = RunMonitor(domain_id)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for run in range(1, args.runs + 1):
                rows.append(realtime(run, Path(tmp), ros_args, monitor, env))
    finally:
        monitor.close()
    base = rows[0]["rise"]
    print(
        f"{'run':<17} {'rise [s]':>8} {'x offl.':>7} {'oversh.':>7} {'hold_inf':>8} "
        f"{'foreseen':>8} {'late':>6} {'no cmd':>6} {'steps':>6}"
    )
    for r in rows:
        rise = r["rise"]
        rise_text = f"{rise:8.4f} {rise / base:7.3f}" if rise is not None else f"{'-':>8} {'-':>7}"
        print(
            f"{r['run']:<17} {rise_text} {r['overshoot']:6.2f}% {r['hold_infeasible']:8d} "
            f"{r['foreseen']:8d} {r.get('late', ''):>6} {r.get('no_command', ''):>6} "
            f"{r.get('steps', ''):>6}"
        )
    print(
        "late: commands that came after their step (plant_status); no cmd: steps of the "
        "recording with no actuator_command"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
