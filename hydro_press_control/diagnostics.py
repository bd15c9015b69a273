"""Health reporting in the style of ROS's ``diagnostic_updater``, without ROS.

A node owns one :class:`Updater`; each concern (loop rate, commands, inputs, governor, ...) is a
*task*: a function that fills a :class:`Status` (a level, a message and key-values).  Once per
``diagnostic_period`` the node's ROS glue (``nodes/diagnostics_glue.py``) calls
:meth:`Updater.update` and publishes the statuses as one ``diagnostic_msgs/DiagnosticArray`` on
``/diagnostics``, as ``diagnostic_updater`` does (status name ``"<node>: <task>"``, the
hardware id the node's namespace).  Nothing here imports rclpy, so the logic is tested with
plain numbers.

Levels are those of ``diagnostic_msgs/DiagnosticStatus``: OK 0, WARN 1, ERROR 2, STALE 3.

The monitors below keep what a task reports over one update window (the time between two
updates), so that a status says what happens *now*, not averaged since start:

- :class:`PeriodMonitor`: the loop's rate and period jitter (mean, standard deviation, largest
  period) from the monotonic times of its steps;
- :class:`FractionMonitor`: a fraction (late commands per step, missed steps per step) against
  a WARN and an ERROR threshold, with the totals;
- :class:`LevelLog`: remembers each task's level and yields one log line when it changes, so
  that an overload is logged when it starts and when it ends, not only in a summary at
  shutdown.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from enum import IntEnum


class Level(IntEnum):
    """``diagnostic_msgs/DiagnosticStatus`` levels."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


def _format(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


@dataclass
class Status:
    """One concern's status: level, message, key-values (``DiagnosticStatus``)."""

    name: str
    hardware_id: str = ""
    level: Level = Level.OK
    message: str = ""
    values: dict[str, str] = field(default_factory=dict)

    def summary(self, level: Level, message: str) -> None:
        """Set the level and the message."""
        self.level = Level(level)
        self.message = message

    def merge_summary(self, level: Level, message: str) -> None:
        """Raise the level to ``level`` if higher and append ``message`` (as diagnostic_updater).

        At equal level the messages are joined with ``"; "``.
        """
        level = Level(level)
        if level > self.level:
            self.level, self.message = level, message
        elif level == self.level and message:
            self.message = f"{self.message}; {message}" if self.message else message

    def add(self, key: str, value: object) -> None:
        """Add a key-value (numbers with 6 significant digits, booleans as true/false)."""
        self.values[key] = _format(value)


Task = Callable[[Status], None]


class Updater:
    """A node's diagnostic tasks, run together once per update.

    Parameters
    ----------
    prefix : str
        Put before each task's name (``"<node>: "``, as diagnostic_updater names statuses).
    hardware_id : str
        The ``hardware_id`` of every status.
    """

    def __init__(self, prefix: str = "", hardware_id: str = "") -> None:
        self.prefix = prefix
        self.hardware_id = hardware_id
        self._tasks: list[tuple[str, Task]] = []

    def add(self, name: str, task: Task) -> None:
        """Add the task ``name``: ``task(status)`` fills the status at every update."""
        self._tasks.append((name, task))

    def update(self) -> list[Status]:
        """Run every task; a task that raises gives an ERROR status naming the exception."""
        statuses = []
        for name, task in self._tasks:
            status = Status(f"{self.prefix}{name}", self.hardware_id)
            try:
                task(status)
            except Exception as err:
                status.summary(Level.ERROR, f"diagnostic task failed: {type(err).__name__}: {err}")
            statuses.append(status)
        return statuses


class PeriodMonitor:
    """Rate and period jitter of a loop over one window (``diagnostic_updater``'s FrequencyStatus).

    Parameters
    ----------
    expected_period_s : float or None
        The nominal period [s]; the jitter is the deviation from it (from the window's mean
        period when None).
    """

    def __init__(self, expected_period_s: float | None = None) -> None:
        self.expected_period_s = expected_period_s
        self.total = 0
        self._last: float | None = None
        self._reset_window()

    def _reset_window(self) -> None:
        self._count = 0
        self._sum = 0.0
        self._sum_sq = 0.0
        self._max = 0.0
        self._ticks = 0

    def tick(self, now_s: float) -> None:
        """One step of the loop at monotonic time ``now_s`` [s]."""
        self.total += 1
        self._ticks += 1
        if self._last is not None:
            period = now_s - self._last
            self._count += 1
            self._sum += period
            self._sum_sq += period * period
            self._max = max(self._max, period)
        self._last = now_s

    def window(self, window_s: float) -> dict[str, float]:
        """The window's figures, then start a new window.

        Parameters
        ----------
        window_s : float
            Length of the window [s] (time since the previous call).

        Returns
        -------
        dict
            ``rate`` [1/s] (steps in the window per second), and once two steps were seen
            ``period_mean``, ``period_jitter_std`` (standard deviation of the period's deviation
            from the expected one), ``period_max`` [s].
        """
        out: dict[str, float] = {"rate": self._ticks / window_s if window_s > 0 else 0.0}
        if self._count:
            mean = self._sum / self._count
            nominal = mean if self.expected_period_s is None else self.expected_period_s
            # E[(p - nominal)^2] from the sums, never negative by rounding
            var = max(self._sum_sq / self._count - 2 * nominal * mean + nominal * nominal, 0.0)
            out.update(period_mean=mean, period_jitter_std=math.sqrt(var), period_max=self._max)
        self._reset_window()
        return out


class FractionMonitor:
    """Events per step (late commands, missed steps) over a window, against two thresholds.

    Parameters
    ----------
    warn : float
        Fraction of the window's steps from which the status is WARN (0 ... 1).
    error : float
        Fraction from which it is ERROR (>= ``warn``).
    """

    def __init__(self, warn: float, error: float) -> None:
        self.warn = warn
        self.error = error
        self.total_events = 0
        self.total_steps = 0
        self._events_mark = 0
        self._steps_mark = 0

    def set(self, events: int, steps: int) -> None:
        """The running totals (events so far, steps so far)."""
        self.total_events = events
        self.total_steps = steps

    def window(self) -> tuple[Level, float, int, int]:
        """``(level, fraction, events, steps)`` of the window since the last call.

        No step in the window: OK with fraction 0.
        """
        events = self.total_events - self._events_mark
        steps = self.total_steps - self._steps_mark
        self._events_mark, self._steps_mark = self.total_events, self.total_steps
        fraction = events / steps if steps > 0 else 0.0
        return self.level_of(fraction), fraction, events, steps

    def level_of(self, fraction: float) -> Level:
        """The level of ``fraction``."""
        if fraction >= self.error:
            return Level.ERROR
        if fraction >= self.warn:
            return Level.WARN
        return Level.OK


class LevelLog:
    """Yields one log line per status whose level changed since the previous update."""

    def __init__(self) -> None:
        self._levels: dict[str, Level] = {}

    def changes(self, statuses: list[Status]) -> Iterator[tuple[Level, str]]:
        """``(level, line)`` for each status whose level differs from the last one seen.

        The first report of a status yields a line only when it is not OK.
        """
        for status in statuses:
            previous = self._levels.get(status.name, Level.OK)
            self._levels[status.name] = status.level
            if status.level == previous:
                continue
            if status.level > previous:
                yield status.level, (f"{status.name}: {status.level.name}: {status.message}")
            else:
                yield (
                    status.level,
                    (
                        f"{status.name}: back to {status.level.name} (was {previous.name})"
                        + (f": {status.message}" if status.message else "")
                    ),
                )


def age_s(now_s: float, then_s: float) -> float:
    """Seconds since ``then_s`` (inf when never: ``then_s`` is -inf)."""
    return now_s - then_s if math.isfinite(then_s) else math.inf
