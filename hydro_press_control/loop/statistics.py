"""Timing of a realtime plant: periods, command round trips, late and missed commands, overruns.

Pure numpy, no ROS.
"""

from __future__ import annotations

import numpy as np


class RealtimeStatistics:
    """Timing of a realtime run: step periods, command round trips, late and missed commands.

    Round trip: from publishing step k's measurement to receiving its command [s].  Up to
    ``capacity`` samples are kept (the most recent ones).

    Attributes
    ----------
    steps : int
        Steps counted (from the first command on).
    missed : int
        Steps integrated without their own command.
    late : int
        Commands that arrived after their step.
    overruns : int
        Periods integrated without a sample published (the plant fell behind the wall clock
        and caught up; counted from the start).
    """

    def __init__(self, capacity: int = 1 << 17) -> None:
        self._periods = np.zeros(capacity)
        self._round_trips = np.zeros(capacity)
        self._n_periods = 0
        self._n_round_trips = 0
        self.steps = 0
        self.missed = 0
        self.late = 0
        self.overruns = 0

    def add_period(self, seconds: float) -> None:
        """Record the wall time between two steps [s]."""
        self._periods[self._n_periods % self._periods.size] = seconds
        self._n_periods += 1

    def add_round_trip(self, seconds: float) -> None:
        """Record one command round trip [s]."""
        self._round_trips[self._n_round_trips % self._round_trips.size] = seconds
        self._n_round_trips += 1

    @property
    def periods(self) -> np.ndarray:
        """Recorded step periods [s]."""
        return self._periods[: min(self._n_periods, self._periods.size)]

    @property
    def round_trips(self) -> np.ndarray:
        """Recorded command round trips [s]."""
        return self._round_trips[: min(self._n_round_trips, self._round_trips.size)]

    def summary(self, period_s: float) -> dict[str, float]:
        """Counts and percentiles (round trip and period jitter in seconds)."""
        out: dict[str, float] = {
            "steps": self.steps,
            "missed_commands": self.missed,
            "late_commands": self.late,
            "late_fraction": self.late / self.steps if self.steps else 0.0,
            "missed_fraction": self.missed / self.steps if self.steps else 0.0,
            "overruns": self.overruns,
        }
        if self.round_trips.size:
            rt = self.round_trips
            out.update(
                round_trip_median_s=float(np.median(rt)),
                round_trip_p99_s=float(np.percentile(rt, 99)),
                round_trip_max_s=float(rt.max()),
            )
        if self.periods.size:
            jitter = self.periods - period_s
            out.update(
                period_mean_s=float(self.periods.mean()),
                period_jitter_std_s=float(jitter.std()),
                period_jitter_p99_s=float(np.percentile(np.abs(jitter), 99)),
                period_max_s=float(self.periods.max()),
            )
        return out
