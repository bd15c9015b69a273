"""How the plant advances: one stepper per timing mode, and the pacing by a recorder.

- :class:`LockstepStepper`: the plant is the time source; it integrates one period only on the
  command stamped with the current step, and stops after ``stop_time``.
- :class:`RealtimeStepper`: it integrates the periods of the steady clock that really passed
  with the latest command (zero-order hold; a late tick catches up, so the press keeps real
  time), counts late and missed commands, overruns and round trips, refuses commands with
  implausible stamps, and applies the safe command after ``command_timeout``.
- :class:`RecorderPacer`: lockstep, a recorder that reports its progress holds the plant at
  most ``recorder_lead`` steps ahead of what it has written.

The node (``nodes/press_plant.py``) decodes a command, hands it to its stepper and publishes what
the stepper says; monotonic times are passed in, so tests drive the steppers directly.  No ROS.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import NamedTuple

from hydro_press_control import topics
from hydro_press_control.bag import progress as bag_progress
from hydro_press_control.command_guard import command_is_finite
from hydro_press_control.loop.statistics import RealtimeStatistics
from hydro_press_control.loop.watchdogs import CommandTimeout
from hydro_press_control.plant import PressPlant
from hydro_press_control.stamp_gate import FUTURE, PAST, REPEAT, StampGate

#: Verdicts on a command (besides the stamp gate's ``future``, ``past``, ``repeat``).
ADVANCE, DUPLICATE, IGNORED, TAKEN = "advance", "duplicate", "ignored", "taken"
#: The safe command: valve centred (u_v = 0), zero pump flow (u_alpha = 0).
SAFE_COMMAND = (0.0, 0.0)


def _ns(seconds: float) -> int:
    return round(seconds * 1_000_000_000)


class PlantStepper:
    """The plant, its step stamps and the command it holds.

    Parameters
    ----------
    plant : PressPlant
        The simulated press.
    epoch_ns : int
        Stamp of step 0 [ns] (lockstep 0, realtime the system time at start).

    Attributes
    ----------
    applied : tuple of float
        The last command applied ``(u_alpha [rad], u_v [V])``.
    """

    def __init__(self, plant: PressPlant, epoch_ns: int = 0) -> None:
        self.plant = plant
        self.epoch_ns = epoch_ns
        self.applied = SAFE_COMMAND

    @property
    def stamp_ns(self) -> int:
        """Stamp of the current step [ns]: epoch + t_k."""
        return self.epoch_ns + topics.step_stamp_ns(self.plant.step_index, self.plant.period)

    def advance(self, u_alpha: float, u_v: float) -> bool:
        """Integrate one period with the command held; False if it was not finite.

        A non-finite command is not applied: the last valid one is held instead.
        """
        finite = command_is_finite(u_alpha, u_v)
        if finite:
            self.applied = (u_alpha, u_v)
        self.plant.step(*self.applied)
        return finite


class LockstepStepper(PlantStepper):
    """Lockstep: advance on the command of the current step, stop after ``stop_time_s``.

    Parameters
    ----------
    plant : PressPlant
        The simulated press.
    stop_time_s : float
        Stop advancing after the step at this simulated time [s] (0: never).
    clock_period_s : float
        Period of ``/clock`` in simulated time [s], rounded to whole steps (0: every step).
    """

    def __init__(self, plant: PressPlant, stop_time_s: float, clock_period_s: float) -> None:
        super().__init__(plant)
        self.clock_steps = max(1, round(clock_period_s / plant.params.step_period))
        self.stop_time_s = stop_time_s
        self.stopped = False

    def command(self, stamp_ns: int) -> str:
        """The verdict on a command stamped ``stamp_ns``.

        ``advance`` (the current step's: integrate it), ``future`` (ahead of the current step:
        another plant?), ``duplicate`` (a second command for the step just taken: another
        publisher?), ``ignored`` (older, or the plant has stopped).
        """
        current = self.stamp_ns
        if stamp_ns == current and not self.stopped:
            return ADVANCE
        if stamp_ns > current:
            return FUTURE
        if stamp_ns == current - _ns(self.plant.period) and not self.stopped:
            return DUPLICATE
        return IGNORED

    def clock_due(self, repeat: bool) -> bool:
        """Whether ``/clock`` goes out with the current step (every ``clock_period``, repeats)."""
        return repeat or self.plant.step_index % self.clock_steps == 0

    def reached_stop(self, stamp_ns: int) -> bool:
        """Whether publishing step ``stamp_ns`` reaches ``stop_time`` (the plant stops there)."""
        if self.stopped or self.stop_time_s <= 0.0 or stamp_ns < _ns(self.stop_time_s):
            return False
        self.stopped = True
        return True


class Tick(NamedTuple):
    """What one realtime tick did.

    Attributes
    ----------
    timeout_entered : bool
        The command timeout began with this tick (the safe command is applied).
    finite : bool
        The command integrated was finite (a non-finite one is not applied: the last valid
        one holds).
    periods : int
        Periods Ts integrated (0: the tick came before the next period was due, nothing to
        publish; more than 1: the plant fell behind the wall clock and caught up, the
        command held over the periods it could not publish).
    """

    timeout_entered: bool
    finite: bool
    periods: int


class RealtimeStepper(PlantStepper):
    """Realtime: the time that really passed, with the latest command; late, missed, timeout.

    The plant's steps are the periods of the steady clock since ``start_s``: step k is due at
    ``start_s + k Ts`` and stamped ``epoch + k Ts`` (the system time of that instant).  Each
    tick integrates every period elapsed since the previous one, the command held (zero-order
    hold): a tick that comes late (an overloaded machine) integrates the missed periods as
    well, so the press keeps real time and its stamps never fall behind the system clock; the
    periods it could not publish are counted as *overruns*.

    Parameters
    ----------
    plant : PressPlant
        The simulated press.
    epoch_ns : int
        Stamp of step 0 [ns] (the system time at ``start_s``).
    command_timeout_s : float
        Safe command when no finite command arrived within this time [s].
    start_s : float, optional
        Monotonic time of step 0 [s] (at most the tick timer's start: ticks come at whole
        periods from it); default: one period before the first tick.

    Attributes
    ----------
    next_command : tuple of float
        The command the next tick applies.
    command_stamp : int
        Stamp of the latest command taken (-1: none yet; steps are counted from the first).
    stats : RealtimeStatistics
        Periods, round trips, steps, late and missed commands, overruns.
    timeout : CommandTimeout
        The command timeout.
    resumed_after : float or None
        Set by :meth:`command`: the length [s] of the command timeout the command ended.
    """

    def __init__(
        self,
        plant: PressPlant,
        epoch_ns: int,
        command_timeout_s: float,
        start_s: float | None = None,
    ) -> None:
        super().__init__(plant, epoch_ns)
        self.next_command = SAFE_COMMAND
        self.command_stamp = -1
        self.gate = StampGate(topics.ACTUATOR_COMMAND)
        self.stats = RealtimeStatistics()
        self.timeout = CommandTimeout(command_timeout_s)
        self.start_s = start_s
        self._sent: OrderedDict[int, float] = OrderedDict()  # stamp -> monotonic publish time
        self._last_tick: float | None = None
        self.resumed_after: float | None = None

    def command(self, stamp_ns: int, u_alpha: float, u_v: float, now_s: float) -> str:
        """Take a command for the next tick; returns the verdict.

        ``future`` / ``past`` (refused by the stamp gate: one far-future stamp must not latch
        the plant), ``repeat`` (a second command for a step: the first one stands), ``taken``.
        A finite command taken ends a command timeout (:attr:`resumed_after` says how long it
        lasted; a NaN command does not keep the plant going).
        """
        self.resumed_after = None
        verdict = self.gate.admit(stamp_ns, self.stamp_ns)
        if verdict in (FUTURE, PAST, REPEAT):
            return verdict
        sent = self._sent.get(stamp_ns)
        if sent is not None:
            self.stats.add_round_trip(now_s - sent)
        if stamp_ns < self.stamp_ns:
            self.stats.late += 1
        self.command_stamp = stamp_ns
        self.next_command = (u_alpha, u_v)
        if math.isfinite(u_alpha) and math.isfinite(u_v):
            self.resumed_after = self.timeout.command(now_s)
        return TAKEN

    def due_step(self, now_s: float) -> int:
        """The step due at monotonic time ``now_s``: whole periods since step 0.

        The first call starts the plant: step 1 is due then (the grid moves by whole periods,
        the stamps with it, so the time before the first tick, spent starting up, is neither
        integrated nor counted as overruns).
        """
        period = self.plant.period
        if self.start_s is None:
            self.start_s = now_s - period
        # a tick fires at its period or a little after; the tolerance absorbs rounding only
        due = math.floor((now_s - self.start_s) / period + 1e-6)
        if self._last_tick is None and self.plant.step_index == 0 and due > 1:
            self.start_s += (due - 1) * period
            self.epoch_ns += (due - 1) * _ns(period)
            due = 1
        return due

    def tick(self, now_s: float) -> Tick:
        """Integrate the periods elapsed up to ``now_s`` with the latest command; count them.

        The command timeout is checked first (an expired one applies the safe command).  The
        first period is the one the latest sample was published for (missed if its command
        has not come); the others had no sample (overruns, missed).
        """
        periods = self.due_step(now_s) - self.plant.step_index
        if periods <= 0:
            return Tick(False, True, 0)
        if self._last_tick is not None:
            self.stats.add_period(now_s - self._last_tick)
        self._last_tick = now_s
        if self.command_stamp >= 0:  # counted once the controller has answered
            self.stats.steps += periods
            self.stats.missed += periods - 1 + (self.command_stamp != self.stamp_ns)
        self.stats.overruns += periods - 1
        expired, entered = self.timeout.check(now_s)
        if expired:
            self.next_command = SAFE_COMMAND
        finite = self.advance(*self.next_command)
        for _ in range(periods - 1):
            self.plant.step(*self.applied)
        return Tick(entered, finite, periods)

    def published(self, stamp_ns: int, now_s: float) -> None:
        """Step ``stamp_ns`` went out at ``now_s`` (for the round trip of its command)."""
        self._sent[stamp_ns] = now_s
        if len(self._sent) > 64:
            self._sent.popitem(last=False)


class RecorderPacer:
    """Lockstep: hold the plant at most ``lead`` steps ahead of the slowest recorder.

    Parameters
    ----------
    enabled : bool
        ``wait_for_recorder``.
    lead : int
        ``recorder_lead``: steps the plant may run ahead of a recorder.
    period_s : float
        Step period [s].

    Attributes
    ----------
    recorders : dict
        Recorder name -> its latest :class:`~hydro_press_control.bag.progress.Progress`.
    held_since : float or None
        Monotonic time [s] since which a computed step is held back (None: not held).
    """

    def __init__(self, enabled: bool, lead: int, period_s: float) -> None:
        self.enabled = enabled
        self.lead = lead
        self.period_s = period_s
        self.recorders: dict[str, bag_progress.Progress] = {}
        self.held_since: float | None = None
        self._written_at_repeat = -2  # written count at the last repetition (-2: none yet)

    def progress_ns(self, publishers: int) -> int | None:
        """The slowest recorder's progress [ns] (-1: none yet), None if none is waited for.

        ``publishers``: how many publish ``recorder_progress`` now.
        """
        if not self.enabled:
            return None
        if publishers == 0:
            self.recorders.clear()
            return None
        if len(self.recorders) > publishers:  # a recorder has gone: the others report again
            self.recorders.clear()
        if len(self.recorders) < publishers:
            return -1
        return min(p.stamp_ns for p in self.recorders.values())

    def allows(self, step: int, publishers: int) -> bool:
        """Whether step ``step`` may be published (the recorders are close enough)."""
        recorded = self.progress_ns(publishers)
        return recorded is None or bag_progress.may_publish(
            step, recorded, self.lead, self.period_s
        )

    def release(self, step: int, publishers: int, now_s: float) -> bool:
        """Whether step ``step`` goes out now; if not, it is held from ``now_s`` on."""
        if self.allows(step, publishers):
            self.held_since = None
            return True
        if self.held_since is None:
            self.held_since = now_s
        return False

    def release_held(self, step: int, publishers: int) -> bool:
        """A step is held and may now go out (its hold ends)."""
        if self.held_since is not None and self.allows(step, publishers):
            self.held_since = None
            return True
        return False

    def note(self, progress: bag_progress.Progress) -> None:
        """A recorder reported its progress."""
        self.recorders[progress.recorder] = progress

    def slowest(self) -> bag_progress.Progress | None:
        """The recorder furthest behind (None: none reported)."""
        return min(self.recorders.values(), key=lambda p: p.stamp_ns, default=None)

    def may_repeat(self, publishers: int) -> bool:
        """Whether the current step may be published again (one repetition per write).

        A repetition adds to the publishers' histories: with a recorder, one at a time.
        """
        if self.progress_ns(publishers) is None:
            return True
        written = min((p.written for p in self.recorders.values()), default=-1)
        if written == self._written_at_repeat:
            return False
        self._written_at_repeat = written
        return True
