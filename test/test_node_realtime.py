"""Realtime mode in one process: the plant on the wall clock, the profile on system time."""

from __future__ import annotations

import numpy as np
from helpers import record
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.in_process import start_system

REALTIME = {"timing_mode": "realtime"}


class Watcher(Node):
    def __init__(self, context) -> None:
        super().__init__("watcher", context=context)
        self.pressure: list[tuple[int, float]] = record(
            self, FluidPressure, topics.PRESSURE, messages.decode_pressure, 1000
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
        plant={"mode": "realtime", "status_period": 0.1},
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
    finally:
        system.destroy()
    stamps = np.array([s for s, _p in watcher.pressure])
    assert np.all(np.diff(stamps) == 1_000_000)  # every step, stamped epoch + k Ts
    late, steps, missed = watcher.status[-1]
    assert steps > 0
    assert 0 <= late <= steps and 0 <= missed <= steps
    counts = np.array(watcher.status)
    assert np.all(np.diff(counts, axis=0) >= 0)  # counters only grow
    summary = system.plant.stats.summary(1e-3)
    assert summary["steps"] >= steps
    assert 0.0 < summary["round_trip_median_s"] <= summary["round_trip_max_s"]
    assert summary["period_mean_s"] > 0.0
