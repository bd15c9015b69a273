"""Stamp sanity of one input stream: one message with a bad stamp never latches or blinds a node.

The nodes keep the newest message of each input and drop older ones (an out-of-date step
overtaken by a newer one).  Taken alone that rule lets one message stamped far in the future
blind the node for good: every real message after it looks old.  A :class:`StampGate` per input
therefore

- refuses a stamp more than ``max_lead_ns`` ahead of the reference time (``future``): the
  node's clock when it has one that the stamps follow (realtime: system time; the plant: its
  own step stamp), else the newest accepted stamp (lockstep: stamps advance one period per
  step);
- refuses a stamp older than the newest accepted one (``past``);
- and, after ``resync_after`` refusals in a row with nothing accepted in between *and stamps
  that advance from one refused message to the next*, accepts the stream as it now is
  (``resync``): if the newest accepted stamp was the bad one, or the source restarted its clock,
  the node follows the source again after a few messages instead of never.  A stamp that does
  not advance (a flood of zero or constant stale stamps, two sources interleaved) starts the
  count again: such a flood is refused for ever and never becomes the input.  A future stamp is
  never resynced to where a clock says it is in the future.

Each verdict is counted.  Pure Python, no ROS.
"""

from __future__ import annotations

from dataclasses import dataclass, field

NEW, REPEAT, FUTURE, PAST = "new", "repeat", "future", "past"

#: Default largest lead of a stamp over the reference time [ns] (1 s).
DEFAULT_MAX_LEAD_NS = 1_000_000_000
#: Default number of consecutive refusals after which the gate follows the stream again.
DEFAULT_RESYNC_AFTER = 10


@dataclass
class StampGate:
    """Stamp checks of one input (see the module docstring).

    Attributes
    ----------
    name : str
        The input (topic) name, for messages.
    max_lead_ns : int
        Largest accepted lead over the reference time [ns].
    resync_after : int
        Consecutive refusals after which the stream is followed again.
    latest : int or None
        Newest accepted stamp [ns].
    counts : dict
        Verdicts so far: ``new``, ``repeat``, ``future``, ``past``, ``resync``.
    """

    name: str
    max_lead_ns: int = DEFAULT_MAX_LEAD_NS
    resync_after: int = DEFAULT_RESYNC_AFTER
    latest: int | None = None
    counts: dict[str, int] = field(
        default_factory=lambda: {NEW: 0, REPEAT: 0, FUTURE: 0, PAST: 0, "resync": 0}
    )
    _refused_run: int = 0
    _refused_last: int | None = None

    def admit(self, stamp_ns: int, clock_ns: int | None = None) -> str:
        """The verdict on a message stamped ``stamp_ns``: NEW, REPEAT (accepted) or FUTURE, PAST.

        Parameters
        ----------
        stamp_ns : int
            The message's stamp [ns].
        clock_ns : int, optional
            The node's clock [ns], if the stamps follow one (else the newest accepted stamp is
            the reference).
        """
        reference = clock_ns if clock_ns is not None else self.latest
        if reference is not None and stamp_ns > reference + self.max_lead_ns:
            verdict = FUTURE
        elif self.latest is not None and stamp_ns < self.latest:
            verdict = PAST
        else:
            verdict = REPEAT if stamp_ns == self.latest else NEW
        if verdict in (NEW, REPEAT):
            self.latest = stamp_ns
            self._refused_run, self._refused_last = 0, None
            self.counts[verdict] += 1
            return verdict
        self.counts[verdict] += 1
        if verdict == FUTURE and clock_ns is not None:
            return verdict  # the clock says so: never followed
        advancing = self._refused_last is None or stamp_ns > self._refused_last
        self._refused_run = self._refused_run + 1 if advancing else 1
        self._refused_last = stamp_ns
        if self._refused_run >= self.resync_after:
            self.latest = stamp_ns
            self._refused_run, self._refused_last = 0, None
            self.counts["resync"] += 1
            return NEW
        return verdict

    def forget(self) -> None:
        """Follow the stream from its next message on (the source is known to have restarted).

        The counts stay.  A node calls it when another input proved the restart (the plant's
        measurement stamps went back), so a restarted source's first message, repeated while the
        loop waits for it, is taken at once instead of refused as past.
        """
        self.latest = None
        self._refused_run, self._refused_last = 0, None

    @property
    def refused(self) -> int:
        """Messages refused so far (future and past)."""
        return self.counts[FUTURE] + self.counts[PAST]

    def describe(self, stamp_ns: int, verdict: str, clock_ns: int | None = None) -> str:
        """A log line for a refused message."""
        reference = clock_ns if clock_ns is not None else self.latest
        where = "the node's clock" if clock_ns is not None else "the newest accepted stamp"
        lead = (
            "" if reference is None else f" ({(stamp_ns - reference) * 1e-9:+.6g} s from {where})"
        )
        return (
            f"{self.name} stamped {stamp_ns * 1e-9:.6f} s ignored: {verdict}{lead}; "
            f"refused so far: {self.counts[FUTURE]} future, {self.counts[PAST]} past"
        )
