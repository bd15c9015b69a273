"""Watchdogs on wall time: the controller's stale inputs and its driver, the plant's timeout.

The timeouts follow ros2_control's ``cmd_timeout``: when an input has not been fresh for a
timeout, the node applies a safe state and says so once; it leaves it when the input is fresh
again.  Times are monotonic seconds (and stamps integer nanoseconds) passed in by the caller, so
a test drives them directly.  Pure Python.

- :class:`InputWatchdog`: the controller's stale inputs (``input_timeout``, measurement and
  reference).
- :class:`MeasurementWatchdog`: the controller's watch on its driver, in control periods
  (``measurement_timeout_periods``): no complete measurement for a few Ts is the safe state.
- :class:`StampPairing`: samples whose ``pressure`` and ``actuator_state`` never carried the
  same stamp (never computed), with the reason.
- :class:`SamplePeriod`: the driver's sample period from the stamps, against the controller's
  Ts (a faster driver is refused, a slower one reported).
- :class:`StepTiming`: samples answered late or not at all, for the loop's diagnostics.
- :class:`CommandTimeout`: the realtime plant's command timeout.

``docs/driver_contract.md`` states the rules these implement.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from enum import Enum
from typing import NamedTuple


class SafeState(Enum):
    """What the controller does with a measurement (:meth:`InputWatchdog.on_step`)."""

    CONTROL = "control"  #: compute the control law
    HOLD = "hold"  #: stay in the safe state: send the safe command
    RESUME = "resume"  #: inputs fresh again: leave the safe state, restart from rest


class InputWatchdog:
    """The controller's stale-input watchdog and safe-state machine (realtime).

    An input is stale when it has not arrived within ``timeout_s``: the measurement counts only
    when finite (a sensor stuck at NaN is stale), the reference only after a first one.

    Parameters
    ----------
    timeout_s : float
        ``input_timeout`` [s]; 0: never stale.

    Attributes
    ----------
    safe : bool
        In the safe state.
    entries : int
        Times the safe state was entered.
    measured_at, referenced_at : float
        Arrival [s] of the latest finite measurement and of the latest reference (-inf: none).
    """

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.measured_at = -math.inf
        self.referenced_at = -math.inf
        self.has_reference = False
        self.safe = False
        self.entries = 0

    def measurement(self, now_s: float, finite: bool) -> None:
        """A complete measurement arrived (only a finite one is fresh)."""
        if finite:
            self.measured_at = now_s

    def reference(self, now_s: float) -> None:
        """A reference arrived."""
        self.has_reference = True
        self.referenced_at = now_s

    def forget_reference(self) -> None:
        """No reference in hand any more (the plant restarted)."""
        self.has_reference = False

    def stale(self, now_s: float) -> list[str]:
        """The inputs not received within the timeout (``pressure``, ``pressure_reference``)."""
        if self.timeout_s <= 0.0:
            return []
        out = []
        if now_s - self.measured_at > self.timeout_s:
            out.append("pressure")
        if self.has_reference and now_s - self.referenced_at > self.timeout_s:
            out.append("pressure_reference")
        return out

    def expire(self, now_s: float) -> tuple[list[str], bool]:
        """Watchdog check: the stale inputs, and whether the safe state was entered now.

        With a stale input the safe state holds (entered once, counted).
        """
        stale = self.stale(now_s)
        if not stale or self.safe:
            return stale, False
        self.safe = True
        self.entries += 1
        return stale, True

    def on_step(self, now_s: float, measurement_finite: bool) -> SafeState:
        """What to do with a measurement: control, hold the safe state, or resume."""
        if not self.safe:
            return SafeState.CONTROL
        if self.stale(now_s) or not measurement_finite:
            return SafeState.HOLD
        self.safe = False
        return SafeState.RESUME


class CommandTimeout:
    """The realtime plant's command timeout: the safe command when no finite command came.

    Parameters
    ----------
    timeout_s : float
        ``command_timeout`` [s].

    Attributes
    ----------
    commanded_at : float or None
        Arrival [s] of the latest finite command (None: none yet, no timeout before the first).
    timed_out : bool
        The safe command applies.
    """

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.commanded_at: float | None = None
        self.timed_out = False

    def command(self, now_s: float) -> float | None:
        """A finite command arrived; returns how long commands were out if a timeout ended."""
        outage = None
        if self.timed_out and self.commanded_at is not None:
            self.timed_out = False
            outage = now_s - self.commanded_at
        self.commanded_at = now_s
        return outage

    def check(self, now_s: float) -> tuple[bool, bool]:
        """``(expired, entered)``: the safe command applies; the timeout began with this check."""
        if self.commanded_at is None or now_s - self.commanded_at <= self.timeout_s:
            return False, False
        entered = not self.timed_out
        self.timed_out = True
        return True, entered


class MeasurementWatchdog:
    """The controller's watch on its driver: the safe state when measurements stop (realtime).

    A driver whose ``pressure`` and ``actuator_state`` stop (a sensor blackout, a dead driver
    process, a cable) leaves the actuators holding the last command, and the controller gets no
    measurement to answer: this watchdog, checked on a timer, says when no complete measurement
    (any, finite or not: a non-finite one is answered with the safe command by the control law)
    arrived within ``timeout_periods`` control periods.  Realtime only: in lockstep the plant
    waits for each command, so a slow machine stops the simulated press too.

    Parameters
    ----------
    period_s : float
        The controller's Ts [s].
    timeout_periods : float
        ``measurement_timeout_periods``: the timeout in periods (0: never).

    Attributes
    ----------
    safe : bool
        In the safe state (measurements stopped).
    entries : int
        Times the safe state was entered.
    measured_at : float
        Arrival [s] of the latest complete measurement, or of the first measurement message
        (:meth:`heard`) before the first complete one (-inf: none yet; no timeout before it).
    longest_gap_s : float
        The longest time [s] without a complete measurement seen so far (between arrivals, or
        up to a check).
    """

    def __init__(self, period_s: float, timeout_periods: float) -> None:
        self.period_s = period_s
        self.timeout_periods = timeout_periods
        self.measured_at = -math.inf
        self.safe = False
        self.entries = 0
        self.complete = False  # a complete measurement came
        self.longest_gap_s = 0.0

    @property
    def timeout_s(self) -> float:
        """The timeout [s] (0: never)."""
        return self.timeout_periods * self.period_s

    def measurement(self, now_s: float) -> bool:
        """A complete measurement arrived; True if it ends the safe state (resume from rest)."""
        if self.complete:
            self.longest_gap_s = max(self.longest_gap_s, now_s - self.measured_at)
        self.measured_at = now_s
        self.complete = True
        if not self.safe:
            return False
        self.safe = False
        return True

    def heard(self, now_s: float) -> None:
        """A measurement message (complete or not) arrived: a driver is there.

        Arms the watchdog before the first complete measurement, so that a driver whose two
        topics never carry the same stamp still gets the safe state.
        """
        if self.measured_at == -math.inf:
            self.measured_at = now_s

    def age_s(self, now_s: float) -> float:
        """Time [s] since the latest complete measurement (inf: none yet)."""
        return now_s - self.measured_at

    def check(self, now_s: float) -> tuple[bool, bool]:
        """``(expired, entered)``: the safe state applies; it began with this check."""
        timeout = self.timeout_s
        if timeout <= 0.0 or self.measured_at == -math.inf:
            return False, False
        gap = now_s - self.measured_at
        if gap <= timeout:
            return False, False
        self.longest_gap_s = max(self.longest_gap_s, gap)
        entered = not self.safe
        if entered:
            self.safe = True
            self.entries += 1
        return True, entered


class Unpaired(NamedTuple):
    """A sample never computed: one topic's message had no partner of the same stamp."""

    topic: str  #: the topic whose message stayed alone
    stamp_ns: int  #: its stamp
    reason: str  #: why, in words


class StampPairing:
    """Samples whose ``pressure`` and ``actuator_state`` never carried the same stamp.

    A control step is computed only when both topics carry the identical stamp: a driver that
    stamps each topic with its own reading of the clock, or loses one of the two messages, is
    never answered for that sample.  :meth:`observe` is called with the latest stamp of each
    topic after every accepted message; a message overtaken by a newer one of its topic before
    a complete measurement of its stamp is *unpaired*, counted per topic with the reason.

    Parameters
    ----------
    period_s : float
        The controller's Ts [s] (tells a different stamp from a lost message).
    topics : tuple of str
        The two topic names (pressure first), for the reasons.

    Attributes
    ----------
    counts : dict
        Unpaired messages per topic.
    last : Unpaired or None
        The latest one.
    """

    def __init__(self, period_s: float, topics: tuple[str, str]) -> None:
        self.period_ns = round(period_s * 1e9)
        self.topics = topics
        self.counts = dict.fromkeys(topics, 0)
        self.paired = -1  # stamp of the latest complete measurement
        self._latest: list[int | None] = [None, None]
        self._previous: list[int | None] = [None, None]  # each topic's stamp before the latest
        self.last: Unpaired | None = None

    @property
    def total(self) -> int:
        """Unpaired messages so far (both topics)."""
        return sum(self.counts.values())

    def observe(self, pressure_ns: int | None, joints_ns: int | None) -> list[Unpaired]:
        """Note the latest stamp of each topic; returns the messages found unpaired now."""
        found: list[Unpaired] = []
        latest = (pressure_ns, joints_ns)
        for i in (0, 1):
            old, new = self._latest[i], latest[i]
            if old is not None and new is not None and new > old:
                if old > self.paired:
                    other = (self._latest[1 - i], self._previous[1 - i], latest[1 - i])
                    found.append(self._unpaired(i, old, other))
                self._previous[i] = old
            self._latest[i] = new
        if pressure_ns is not None and pressure_ns == joints_ns:
            self.paired = max(self.paired, pressure_ns)
        for u in found:
            self.counts[u.topic] += 1
            self.last = u
        return found

    def _unpaired(self, i: int, stamp: int, others: tuple[int | None, ...]) -> Unpaired:
        topic, partner = self.topics[i], self.topics[1 - i]
        seen = [o for o in others if o is not None]
        if not seen:
            return Unpaired(topic, stamp, f"no {partner} received yet")
        nearest = min(seen, key=lambda o: abs(o - stamp))
        offset = (nearest - stamp) * 1e-6
        if abs(nearest - stamp) < self.period_ns:
            reason = (
                f"{partner} stamped {offset:+.3f} ms from it: the two topics carry different "
                "stamps (one stamp per sample on both)"
            )
        else:
            reason = (
                f"no {partner} of its stamp (the nearest is {offset:+.3f} ms from it: lost or late)"
            )
        return Unpaired(topic, stamp, reason)


class SamplePeriod:
    """The driver's sample period from its stamps, against the controller's Ts (realtime).

    The controller's discrete law (its observer, the allocator's filter and the per-step rate
    limits) is designed for Ts.  The median interval between the stamps of complete
    measurements over a window of ``window`` intervals (jitter and the odd skipped sample do
    not move it) judges the driver's rate:

    - *faster* (median below Ts / ``tolerance``): refused.  The command guard limits the change
      per step to ``du_max Ts``; at a shorter period the commands would move faster in time than
      the limits (25) allow.  Every measurement gets the safe command until the stamps show Ts.
    - *slower* (median beyond ``tolerance`` Ts): accepted and reported.  The per-step limits
      then make the commands move slower in time than designed, the safe direction; the loop is
      slower by the ratio (the same as an overloaded driver or machine, which must degrade,
      not stop).

    Parameters
    ----------
    period_s : float
        The controller's Ts [s].
    window : int
        Intervals per judgement.
    tolerance : float
        Factor (> 1) beyond which the median is another rate.

    Attributes
    ----------
    refused : bool
        The latest full window shows a faster rate.
    slow : bool
        The latest full window shows a slower rate.
    refusals : int
        Times a refusal began.
    """

    def __init__(self, period_s: float, window: int = 100, tolerance: float = 1.5) -> None:
        if window < 2 or tolerance <= 1.0:
            raise ValueError(f"SamplePeriod: window {window} must be >= 2, tolerance > 1")
        self.period_s = period_s
        self.tolerance = tolerance
        self._intervals: deque[float] = deque(maxlen=window)
        self._last: int | None = None
        self.refused = False
        self.slow = False
        self.refusals = 0

    def stamp(self, stamp_ns: int) -> bool | None:
        """Note a complete measurement's stamp; returns True/False when a refusal begins/ends."""
        last, self._last = self._last, stamp_ns
        if last is None or stamp_ns <= last:
            return None
        self._intervals.append((stamp_ns - last) * 1e-9)
        if len(self._intervals) < (self._intervals.maxlen or 0):
            return None
        median = statistics.median(self._intervals)
        self.slow = median > self.tolerance * self.period_s
        faster = median < self.period_s / self.tolerance
        if faster == self.refused:
            return None
        self.refused = faster
        self.refusals += faster
        return faster

    def restart(self) -> None:
        """Forget the intervals (the driver restarted)."""
        self._intervals.clear()
        self._last = None
        self.refused = self.slow = False

    @property
    def median_s(self) -> float | None:
        """The median interval [s] of the window (None: fewer than two stamps)."""
        return statistics.median(self._intervals) if self._intervals else None

    @property
    def mean_s(self) -> float | None:
        """The mean interval [s] of the window (None: fewer than two stamps)."""
        return statistics.fmean(self._intervals) if self._intervals else None

    def describe(self) -> str:
        """The judgement in words (refused, slower or at Ts)."""
        median = self.median_s or 0.0
        head = (
            f"the driver samples every {median * 1e3:.3g} ms (median stamp interval), the "
            f"controller's Ts is {self.period_s * 1e3:g} ms"
        )
        if self.refused:
            return (
                f"{head}: faster than Ts, measurements refused, safe state (declare the "
                "driver's period as the controller's Ts)"
            )
        if self.slow:
            return (
                f"{head}: slower than Ts, the loop is slower by {median / self.period_s:.3g} "
                "(an overloaded driver, or one at another rate: declare its period as Ts)"
            )
        return head


class StepTiming:
    """Samples answered late or not at all (realtime): the loop's health.

    Every distinct ``pressure`` stamp accepted is a sample the driver expects an answer to; a
    sample is *answered* when a command stamped with it is sent, *late* when that happens more
    than ``late_after_s`` after its stamp on the clock the stamps follow (the driver's next
    sample is due: the command misses it).

    Attributes
    ----------
    samples, answered, late : int
        Running totals.
    latency_s : float
        Stamp-to-command time [s] of the latest answered sample (nan: none yet).
    """

    def __init__(self, late_after_s: float) -> None:
        self.late_after_ns = round(late_after_s * 1e9)
        self.samples = 0
        self.answered = 0
        self.late = 0
        self.latency_s = math.nan
        self._sampled = -1

    def sample(self, stamp_ns: int) -> None:
        """A pressure stamped ``stamp_ns`` was accepted (each stamp counts once)."""
        if stamp_ns > self._sampled:
            self._sampled = stamp_ns
            self.samples += 1

    def answer(self, stamp_ns: int, clock_ns: int) -> None:
        """A command for the sample stamped ``stamp_ns`` went out at ``clock_ns``."""
        self.answered += 1
        latency = clock_ns - stamp_ns
        self.latency_s = latency * 1e-9
        if latency > self.late_after_ns:
            self.late += 1

    @property
    def unanswered(self) -> int:
        """Samples without a command (never below zero: safe-state commands count as answers)."""
        return max(self.samples - self.answered, 0)
