"""Dropped input counted per input and kind, logged throttled.  Pure Python, no ROS."""

from __future__ import annotations

import math
import time
from typing import Any


class InputProblems:
    """Counts the messages a node drops, by input and kind, and logs them throttled per input.

    Kinds: ``malformed`` (not the contract's message), ``future``, ``past`` (stamp refused),
    and whatever else a node reports.

    Parameters
    ----------
    logger : rclpy logger
        Where the warnings go.
    period_s : float
        Least time between two warnings about one input [s].
    """

    def __init__(self, logger: Any, period_s: float = 2.0) -> None:
        self._logger = logger
        self._period_s = period_s
        self._throttles: dict[str, Throttle] = {}
        #: ``(input, kind) -> count``.
        self.counts: dict[tuple[str, str], int] = {}

    def count(self, topic: str, kind: str) -> int:
        """Count one event of ``kind`` on ``topic``; returns the count so far."""
        key = (topic, kind)
        self.counts[key] = self.counts.get(key, 0) + 1
        return self.counts[key]

    def report(self, topic: str, kind: str, text: str) -> None:
        """Count one dropped message on ``topic`` and log ``text`` unless throttled."""
        key = (topic, kind)
        self.count(topic, kind)
        throttle = self._throttles.setdefault(topic, Throttle(self._period_s))
        if throttle.ready(time.monotonic()):
            self._logger.warning(f"{text} ({self.counts[key]} {kind} on {topic} so far)")

    def malformed(self, topic: str, err: Exception) -> None:
        """Report a message of ``topic`` that could not be decoded."""
        self.report(topic, "malformed", f"{topic}: message dropped: {err}")

    def total(self, kind: str | None = None) -> int:
        """Messages dropped (of ``kind``, or all)."""
        return sum(n for (_topic, k), n in self.counts.items() if kind is None or k == kind)


class Throttle:
    """Lets a log message through at most once per ``period_s`` of monotonic time."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._last = -math.inf

    def ready(self, now_s: float) -> bool:
        """True if a message may be emitted at monotonic time ``now_s`` [s]."""
        if now_s - self._last >= self.period_s:
            self._last = now_s
            return True
        return False
