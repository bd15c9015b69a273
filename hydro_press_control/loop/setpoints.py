"""Setpoints that take effect from their stamp, and the copies two subscriptions both deliver.

The governor's setpoint handling, pure Python, no ROS.
"""

from __future__ import annotations

import bisect
import itertools


class SetpointSchedule:
    """Setpoints that take effect from their stamp on.

    A setpoint stamped in the future (within ``max_lead_ns`` of the current step) waits for
    its step: the profile publisher sends its samples ahead of time, so the step at which a
    change takes effect does not depend on message latency.  A setpoint stamped at or before
    the current step, with stamp 0, or further ahead than ``max_lead_ns`` (a stamp from another
    clock, e.g. wall time in a simulation) takes effect at the next step.

    Parameters
    ----------
    max_lead_ns : int
        Largest accepted lead of a stamp over the current step [ns].
    """

    def __init__(self, max_lead_ns: int) -> None:
        self.max_lead_ns = max_lead_ns
        self._pending: list[tuple[int, int, float]] = []
        self._order = itertools.count()
        self._early: list[tuple[int, float]] = []  # received before the current step was known
        self.current: float | None = None

    def add(self, stamp_ns: int, value: float, now_ns: int | None) -> None:
        """Queue ``value`` [Pa] stamped ``stamp_ns``; ``now_ns`` is the current step's stamp.

        ``now_ns`` None (no step seen yet, e.g. latched setpoints delivered to a governor that
        has just started): kept until :meth:`start` gives the current step.
        """
        if now_ns is None:
            self._early.append((stamp_ns, value))
            return
        if stamp_ns <= now_ns or stamp_ns - now_ns > self.max_lead_ns:
            stamp_ns = -1  # at the next step
        bisect.insort(self._pending, (stamp_ns, next(self._order), value))

    def start(self, now_ns: int) -> None:
        """Queue the setpoints received before the first step, against step ``now_ns``."""
        early, self._early = self._early, []
        for stamp_ns, value in early:
            self.add(stamp_ns, value, now_ns)

    def restart(self) -> float | None:
        """The plant's time went back: forget the old timeline; return the setpoint in force.

        Setpoints stamped ahead in the old time are dropped; those waiting for the next step
        stay; :attr:`current` is cleared (a restarted run starts like a fresh one) and returned
        so that the caller can keep holding it.
        """
        previous, self.current = self.current, None
        self._pending = [entry for entry in self._pending if entry[0] == -1]
        return previous

    def at(self, stamp_ns: int) -> float | None:
        """The setpoint in force at step ``stamp_ns`` (None before the first one)."""
        while self._pending and self._pending[0][0] <= stamp_ns:
            self.current = self._pending.pop(0)[2]
        return self.current


class DuplicateFilter:
    """Drops the second copy of a message that two subscriptions of one topic both deliver.

    A message is identified by ``key`` (its stamp and value) and counted per ``source`` (the
    subscription it came through): it is new when its source has now seen it more often than
    any other source, so that a copy arriving through the second subscription (in either
    order) is dropped, while a value that really is published again (a restarted profile
    sends its first samples again) is taken, and a message only one subscription can deliver
    (a latched history, a volatile publisher) is always new.  The last ``capacity`` keys are
    kept.
    """

    def __init__(self, capacity: int = 4096) -> None:
        self.capacity = capacity
        self._counts: dict[object, dict[str, int]] = {}

    def accept(self, key: object, source: str) -> bool:
        """Count ``key`` from ``source``; True if it is not a copy of one already taken."""
        counts = self._counts.pop(key, None) or {}
        counts[source] = counts.get(source, 0) + 1
        self._counts[key] = counts  # most recent last
        if len(self._counts) > self.capacity:
            del self._counts[next(iter(self._counts))]
        return counts[source] > max((n for k, n in counts.items() if k != source), default=0)
