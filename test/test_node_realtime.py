"""Realtime mode in one process: the plant on the wall clock, the profile on system time."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import record
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.metrics import compute_metrics
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.in_process import start_system
from hydro_press_control.profiles import load_profile
from hydro_press_control.simulation import simulate

REALTIME = {"timing_mode": "realtime"}


class Watcher(Node):
    def __init__(self, context) -> None:
        super().__init__("watcher", context=context)
        self.pressure: list[tuple[int, float]] = record(
            self, FluidPressure, topics.PRESSURE, messages.decode_pressure, 5000
        )
        self.status: list[tuple[float, ...]] = record(
            self,
            JointState,
            topics.PLANT_STATUS,
            lambda d: messages.decode_joints(d, topics.PLANT_STATUS_NAMES)[1],
        )


def test_realtime_loop_follows_the_profile_and_reports_its_timing(ros_context) -> None:
    watcher = Watcher(ros_context)
    system = start_system(
        ros_context,
        case="mild",
        plant={"timing_mode": "realtime", "status_period": 0.1},
        controller=REALTIME,
        governor=REALTIME,
        profile={"use_sim_time": False},
        extra=[watcher],
    )
    try:
        # the profile (10 -> 30 bar at t = 0.5 s) runs on system time, the plant at 1 kHz
        assert system.spin_until(
            lambda: watcher.pressure and watcher.pressure[-1][1] > 2.95e6, 120.0
        )
        assert system.spin_until(lambda: len(watcher.status) >= 3, 120.0)
        # the stamps are the samples' system time (a late tick catches up), never behind it
        lag_s = (system.plant.get_clock().now().nanoseconds - system.plant.stamp_ns) * 1e-9
    finally:
        system.destroy()
    assert -0.002 < lag_s < 2.0
    stamps = np.array([s for s, _p in watcher.pressure])
    gaps = np.diff(stamps)
    # every sample on the grid epoch + k Ts (a gap of more than one period: an overrun)
    assert np.all(gaps % 1_000_000 == 0) and np.all(gaps >= 1_000_000)
    late, steps, missed, overruns = watcher.status[-1]
    assert 0 <= overruns <= system.plant.stats.overruns
    assert steps > 0
    assert 0 <= late <= steps and 0 <= missed <= steps
    counts = np.array(watcher.status)
    assert np.all(np.diff(counts, axis=0) >= 0)  # counters only grow
    summary = system.plant.stats.summary(1e-3)
    assert summary["steps"] >= steps
    assert 0.0 < summary["round_trip_median_s"] <= summary["round_trip_max_s"]
    assert summary["period_mean_s"] > 0.0


#: The realtime loop counts as overloaded (the test cannot judge the governor) from this share
#: of periods without a sample or steps without their command.
OVERLOAD_OVERRUNS = 0.05
OVERLOAD_MISSED = 0.25


def rise_time(samples: list[tuple[int, float]], low: float, high: float) -> float | None:
    """10-90 % rise [s] of stamped pressure samples from ``low`` to ``high`` [Pa]."""
    stamps = np.array([s for s, _p in samples]) * 1e-9
    pressure = np.array([p for _s, p in samples])
    above_10 = np.flatnonzero(pressure >= low + 0.1 * (high - low))
    above_90 = np.flatnonzero(pressure >= low + 0.9 * (high - low))
    if not len(above_10) or not len(above_90):
        return None
    return float(stamps[above_90[0]] - stamps[above_10[0]])


def test_realtime_case_2_rises_about_as_fast_as_offline_without_infeasible_holds(
    ros_context,
) -> None:
    """The realtime governor predicts from the step its reference applies to (not one early).

    Offline the case-2 rise is 0.110 s with no infeasible hold; a realtime governor whose
    reference took effect a step after the step it predicted from held on every other step
    (rise 0.233 s, 120 holds). Bounds generous for a loaded machine: with both CPUs busy (two
    burners beside the suite) a correct governor measured 1.21x the offline rise and 13 holds,
    from late steps; the bound on the holds is a quarter of the fault's 120.
    """
    offline = compute_metrics(simulate(load_profile("violent")))["rise_time_s"]
    watcher = Watcher(ros_context)
    system = start_system(
        ros_context,
        case="violent",
        plant={"timing_mode": "realtime"},
        controller=REALTIME,
        governor=REALTIME,
        profile={"use_sim_time": False},
        extra=[watcher],
    )
    try:
        # 10 -> 70 bar at t = 0.5 s of the profile (system time)
        assert system.spin_until(
            lambda: watcher.pressure and watcher.pressure[-1][1] > 6.9e6, 120.0
        ), "the realtime loop did not reach 69 bar"
        stats = system.plant.stats
        holds = system.governor._infeasible[0]
    finally:
        system.destroy()
    overruns = stats.overruns / max(system.plant.plant.step_index, 1)
    missed = stats.missed / max(stats.steps, 1)
    if overruns > OVERLOAD_OVERRUNS or missed > OVERLOAD_MISSED:
        pytest.skip(
            f"the realtime loop reports overload ({overruns:.1%} of the periods without a "
            f"sample, {missed:.1%} of the steps without their command): the machine is too "
            "busy to judge the governor's timing"
        )
    rise = rise_time(watcher.pressure, 1e6, 7e6)
    assert rise is not None
    print(f"realtime rise {rise:.4f} s (offline {offline:.4f} s), {holds} infeasible holds")
    assert rise <= 1.5 * offline, (rise, offline)
    assert holds <= 30
