"""Watchdogs on wall time: the controller's stale inputs, the plant's command timeout.

Both follow ros2_control's ``cmd_timeout``: when an input has not been fresh for a timeout, the
node applies a safe state and says so once; it leaves it when the input is fresh again.  Times
are monotonic seconds passed in by the caller, so a test drives them directly.  Pure Python.
"""

from __future__ import annotations

import math
from enum import Enum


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
