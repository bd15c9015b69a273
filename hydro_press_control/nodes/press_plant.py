"""``press_plant``: the simulated press of the paper's (1)-(10) as a ROS 2 node.

It stands where the hardware drivers will stand, and in ``realtime`` it is the reference
implementation of the driver contract, ``docs/driver_contract.md`` (what a driver of a real
press must do; ``hydro-press-driver-check`` checks one): it publishes what the press's sensors would
(``pressure``: cap-side pressure P1, **gauge** [Pa]; ``actuator_state``: piston, swashplate and
spool position and velocity) and applies ``actuator_command`` (u_alpha [rad], u_v [V]) with a
zero-order hold.  The physics is the core's :class:`~hydro_press_control.plant.PressPlant`.

Timing (parameter ``timing_mode``, as on the controller and the governor):

- ``lockstep`` (default): the plant is the time source.  It publishes ``/clock`` = t_k, then
  ``pressure`` and ``actuator_state`` stamped t_k, and integrates one period Ts only when the
  ``actuator_command`` stamped t_k arrives; then it publishes step k+1.  A step that gets no
  command within ``republish_period`` of wall time is published again (so the loop starts once
  the other nodes are discovered, and survives their restart); repeated steps change nothing
  downstream.  ``/clock`` goes out every ``clock_period`` of simulated time (default 10 ms,
  as Gazebo's ``publish_rate``; 0: every step): rclpy's TimeSource costs some 90 us per
  message, a quarter of a step, and the nodes that follow ``/clock`` (profile, recorder) need
  no finer time, every message being stamped exactly.  With ``stop_time`` > 0 it stops
  advancing after the step at that time, so a recording of a case study has a fixed number of
  steps.
- ``realtime``: it steps on the steady clock with the latest command (zero-order hold), step
  k due k Ts after the first tick and stamped epoch + k Ts (epoch: the system time of step 0),
  so each sample carries the system time at which it was taken.  A tick that comes late (an
  overloaded machine) integrates every period that passed, the command held, and publishes
  the step now due: the press keeps real time and its stamps never fall behind the system
  clock (by more than the time since the last tick).  It counts, on ``plant_status`` every
  ``status_period``: the steps, the *missed* steps (integrated without their own command), the
  *late* commands (arrived after their step), all from the first command on, and the
  *overruns* (periods integrated without a sample: it fell behind the wall clock); overruns
  also raise ``/diagnostics`` (``loop`` WARN/ERROR from ``overrun_*_fraction``) and a log line
  (at most every 5 s).  No
  ``/clock``: the other nodes run on system time.  When no finite command arrived for
  ``command_timeout`` [s] of wall time (a controller that died or hangs), the plant applies the
  safe command u_alpha = 0, u_v = 0 (valve centred, zero pump flow; as ros2_control's
  ``cmd_timeout``), warns once and says when commands resume.

``/clock`` is the namespace's ``clock`` (every node remaps it, so presses in different
namespaces keep their own time).  ``/diagnostics``: loop rate and period jitter, late and
missed commands against ``late_*_fraction`` / ``missed_*_fraction``, overruns and the stamps'
lag behind the system clock, the command watchdog.

Parameters: the plant set ``PLANT_SPECS`` (``config/plant.yaml``, section ``press_plant``) and
``timing_mode``, ``republish_period``, ``wait_for_subscribers``, ``clock_period``, ``stop_time``,
``status_period``, ``command_timeout``, the diagnostics thresholds, and the real-time
scheduling of the process (``thread_priority``, ``cpu_affinity``, ``lock_memory``).

Hostile input: a message on ``actuator_command`` that is not a JointState of the contract is
dropped, counted and logged (throttled); in realtime a command stamped more than 1 s ahead of
the plant's current step, or older than the newest applied one, is refused (counted; after ten
refusals in a row the stream is followed again), so one bad stamp cannot latch the plant; in
lockstep only the command stamped with the current step advances it, and a second command for a
step already taken is counted and logged (another publisher on ``actuator_command``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.bag import cdr
from hydro_press_control.bag import progress as bag_progress
from hydro_press_control.diagnostics import FractionMonitor, Level, PeriodMonitor, Status, age_s
from hydro_press_control.loop.plant_steppers import (
    ADVANCE,
    DUPLICATE,
    LockstepStepper,
    RealtimeStepper,
    RecorderPacer,
)
from hydro_press_control.loop.problems import InputProblems, Throttle
from hydro_press_control.loop.statistics import RealtimeStatistics
from hydro_press_control.node_parameters import LOCKSTEP, REALTIME, PlantNodeParameters
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.configured_node import ConfiguredNode
from hydro_press_control.nodes.diagnostics import NodeDiagnostics
from hydro_press_control.nodes.qos import (
    CLOCK_QOS,
    DRIVER_QOS_OVERRIDES,
    STATE_PUB_QOS,
    STATE_QOS,
    own,
)
from hydro_press_control.nodes.ros_parameters import (
    NodeConfig,
)
from hydro_press_control.nodes.spinning import run_node
from hydro_press_control.parameters import PlantParameters
from hydro_press_control.plant import PressPlant
from hydro_press_control.records import Measurement
from hydro_press_control.stamp_gate import FUTURE, PAST

NODE_NAME = PlantParameters.NODE_NAME
#: The node's validated parameters: the plant set and the node set.
PlantConfig = NodeConfig[PlantParameters, PlantNodeParameters]

#: Lockstep: ``/diagnostics`` WARN once the loop has stood still this long [s] after its start
#: (a dead or hanging controller or governor; a busy machine stalls it for a second at times).
STALL_WARN_S = 3.0


class PressPlantNode(ConfiguredNode[PlantParameters, PlantNodeParameters]):
    """The simulated press (see the module docstring for topics, timing and parameters).

    ``parameter_files`` and the keyword arguments: see
    :class:`~hydro_press_control.nodes.configured_node.ConfiguredNode`.

    Raises
    ------
    NodeStartupError
        If a parameter or parameter file is invalid.
    """

    def __init__(self, *, parameter_files: Sequence[Path] = (), **kwargs: Any) -> None:
        super().__init__(
            PlantParameters, PlantNodeParameters, parameter_files=parameter_files, **kwargs
        )
        config = self.parameters.config
        own_config = config.node
        self.plant = PressPlant(config.core)
        self.mode = own_config.timing_mode
        self.lockstep: LockstepStepper | None = None
        self.realtime: RealtimeStepper | None = None
        if self.mode == LOCKSTEP:
            self.lockstep = LockstepStepper(
                self.plant, own_config.stop_time, own_config.clock_period
            )
        else:  # the grid's origin is set just before the tick timer starts
            self.realtime = RealtimeStepper(self.plant, 0, own_config.command_timeout)
        self.stepper = self.lockstep or self.realtime
        self.pacer = RecorderPacer(
            own_config.wait_for_recorder, own_config.recorder_lead, self.plant.period
        )
        self._problems = InputProblems(self.get_logger())
        #: Done when the plant reaches ``stop_time`` (lockstep): spin until it, see in_process.
        self.stop_reached = Future()
        self._first = True  # lockstep: step 0 not published yet
        self._published_at = -math.inf
        self._warn = Throttle(2.0)
        self._overrun_warn = Throttle(5.0)

        self._pressure_pub = self.create_publisher(
            FluidPressure,
            topics.PRESSURE,
            own(STATE_PUB_QOS),
            qos_overriding_options=DRIVER_QOS_OVERRIDES,
        )
        self._state_pub = self.create_publisher(
            JointState,
            topics.ACTUATOR_STATE,
            own(STATE_PUB_QOS),
            qos_overriding_options=DRIVER_QOS_OVERRIDES,
        )
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.lockstep is not None:
            self._command_sub = self.create_subscription(
                JointState,
                topics.ACTUATOR_COMMAND,
                self._on_lockstep_command,
                own(STATE_QOS),
                raw=True,
                qos_overriding_options=DRIVER_QOS_OVERRIDES,
            )
            self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK_TOPIC, CLOCK_QOS)
            self._progress_sub = self.create_subscription(
                JointState,
                topics.RECORDER_PROGRESS,
                self._on_recorder_progress,
                STATE_QOS,
                raw=True,
            )
            self.create_timer(own_config.republish_period, self._on_stall_check, clock=steady)
        else:
            self._command_sub = self.create_subscription(
                JointState,
                topics.ACTUATOR_COMMAND,
                self._on_realtime_command,
                own(STATE_QOS),
                raw=True,
                qos_overriding_options=DRIVER_QOS_OVERRIDES,
            )
            self._status_pub = self.create_publisher(JointState, topics.PLANT_STATUS, STATE_PUB_QOS)
            # step k is due at start + k Ts, stamped epoch + k Ts: the origin is taken just
            # before the timer (whose ticks come at its creation + k Ts, or a little later)
            assert self.realtime is not None
            self.realtime.start_s = time.monotonic()
            self.realtime.epoch_ns = self.get_clock().now().nanoseconds
            self.create_timer(config.core.step_period, self._on_tick, clock=steady)
            self.create_timer(own_config.status_period, self._publish_status, clock=steady)
        self._no_stats = RealtimeStatistics(capacity=1)  # lockstep: nothing is late or missed
        self._setup_diagnostics(config)
        self.get_logger().info(
            f"{self.mode} at Ts = {config.core.step_period * 1e3:g} ms, starting at "
            f"{config.core.initial_pressure / 1e5:g} bar (gauge)"
            + (f", stopping at t = {own_config.stop_time:g} s" if own_config.stop_time > 0 else "")
        )

    # ---------------------------------------------------------------- state

    @property
    def stamp_ns(self) -> int:
        """Stamp of the current step [ns]: t_k in lockstep, epoch + t_k in realtime."""
        assert self.stepper is not None
        return self.stepper.stamp_ns

    @property
    def stopped(self) -> bool:
        """Lockstep: the plant reached ``stop_time`` and no longer advances."""
        return self.stop_reached.done()

    @property
    def stats(self) -> RealtimeStatistics:
        """Realtime timing statistics (empty in lockstep)."""
        return self.realtime.stats if self.realtime is not None else self._no_stats

    @stats.setter
    def stats(self, stats: RealtimeStatistics) -> None:
        if self.realtime is not None:
            self.realtime.stats = stats
        else:
            self._no_stats = stats

    @property
    def waiting_for_recorder(self) -> bool:
        """Lockstep: a computed step is held back until a recorder has caught up."""
        return self.pacer.held_since is not None

    def recorder_allows(self, step: int) -> bool:
        """Lockstep: whether step ``step`` may be published (the recorders are close enough)."""
        return self.pacer.allows(step, self._progress_sub.get_publisher_count())

    # ---------------------------------------------------------------- callbacks

    def _on_lockstep_command(self, data: bytes) -> None:
        """Lockstep: the current step's command integrates it; the new step goes out."""
        try:
            stamp, u_alpha, u_v = messages.decode_command(data)
        except messages.MessageError as err:
            self._problems.malformed(topics.ACTUATOR_COMMAND, err)
            return
        assert self.lockstep is not None
        verdict = self.lockstep.command(stamp)
        if verdict == ADVANCE:
            self._advance(u_alpha, u_v)
            self._publish_when_recorded()
        elif verdict == FUTURE:
            self._problems.report(
                topics.ACTUATOR_COMMAND,
                "future",
                f"actuator_command stamped {stamp * 1e-9:.6f} s is ahead of the "
                f"current step {self.stamp_ns * 1e-9:.6f} s: ignored (another plant?)",
            )
        elif verdict == DUPLICATE:
            publishers = self.count_publishers(self._command_sub.topic_name)
            if publishers > 1:
                self._problems.report(
                    topics.ACTUATOR_COMMAND,
                    "duplicate",
                    f"a second actuator_command for t = {stamp * 1e-9:.6f} s, a step "
                    f"already taken: ignored ({publishers} publishers on actuator_command)",
                )
            else:  # the one controller answered a re-sent step again: nothing to warn about
                self._problems.count(topics.ACTUATOR_COMMAND, "resent")

    def _on_realtime_command(self, data: bytes) -> None:
        """Realtime: the newest command is applied at the next tick."""
        try:
            stamp, u_alpha, u_v = messages.decode_command(data)
        except messages.MessageError as err:
            self._problems.malformed(topics.ACTUATOR_COMMAND, err)
            return
        assert self.realtime is not None
        verdict = self.realtime.command(stamp, u_alpha, u_v, time.monotonic())
        if verdict in (FUTURE, PAST):
            self._problems.report(
                topics.ACTUATOR_COMMAND,
                verdict,
                self.realtime.gate.describe(stamp, verdict, self.stamp_ns),
            )
        elif self.realtime.resumed_after is not None:
            self.get_logger().info(
                f"actuator_command resumed after {self.realtime.resumed_after:.3f} s: applying "
                "the commands again"
            )

    def _on_tick(self) -> None:
        """Realtime: integrate the periods elapsed with the latest command, publish the step."""
        assert self.realtime is not None
        now = time.monotonic()
        tick = self.realtime.tick(now)
        if not tick.periods:
            return  # the next period is not due yet
        if tick.timeout_entered:
            self.get_logger().warning(
                f"no finite actuator_command within command_timeout = "
                f"{self.realtime.timeout.timeout_s:g} s: safe "
                "command (u_alpha = 0, u_v = 0: valve centred, zero pump flow)"
            )
        if not tick.finite:
            self._warn_held(*self.realtime.next_command)
        if tick.periods > 1 and self._overrun_warn.ready(now):
            hint = "" if self.parameters.config.node.thread_priority else " (thread_priority helps)"
            self.get_logger().warning(
                f"behind the wall clock: {tick.periods} periods integrated at once with the "
                f"command held ({self.realtime.stats.overruns} periods without a sample so "
                f"far): the machine is overloaded{hint}"
            )
        self.publish_step()

    def _on_recorder_progress(self, data: bytes) -> None:
        try:
            progress = bag_progress.decode_progress(data)
        except (cdr.CdrError, ValueError) as err:
            if self._warn.ready(time.monotonic()):
                self.get_logger().warning(f"recorder_progress ignored: {err}")
            return
        self.pacer.note(progress)
        if self.pacer.release_held(self.plant.step_index, self._progress_sub.get_publisher_count()):
            self.publish_step()

    def _on_stall_check(self) -> None:
        """Lockstep: publish the current step again if its command has not come."""
        if self.stopped:
            return
        publishers = self._progress_sub.get_publisher_count()
        if self.pacer.held_since is not None:  # waiting for a recorder (or one that has gone)
            if self.pacer.release_held(self.plant.step_index, publishers):
                self.publish_step()
            elif time.monotonic() - self.pacer.held_since > 5.0 and self._warn.ready(
                time.monotonic()
            ):
                slowest = self.pacer.slowest()
                self.get_logger().warning(
                    f"step t = {self.plant.time:.3f} s waits for "
                    + (
                        f"{slowest.recorder}, which has written up to "
                        f"{slowest.stamp_ns * 1e-9:.3f} s"
                        if slowest
                        else "a bag_recorder"
                    )
                    + " (wait_for_recorder:=false to run without it)"
                )
            return
        node = self.parameters.config.node
        needed = node.wait_for_subscribers if self._first else 1
        if self._pressure_pub.get_subscription_count() < needed:
            return
        self._first = False
        if time.monotonic() - self._published_at >= node.republish_period:
            if self.pacer.may_repeat(publishers):
                self.publish_step(repeat=True)

    # ---------------------------------------------------------------- publishing

    def _advance(self, u_alpha: float, u_v: float) -> None:
        """Lockstep: integrate the current step with its command (a non-finite one: held)."""
        assert self.stepper is not None
        if not self.stepper.advance(u_alpha, u_v):
            self._warn_held(u_alpha, u_v)

    def _warn_held(self, u_alpha: float, u_v: float) -> None:
        if self._warn.ready(time.monotonic()):
            self.get_logger().warning(
                f"non-finite actuator command u_alpha={u_alpha!r}, u_v={u_v!r} at "
                f"t={self.plant.time - self.plant.period:.3f} s: holding the last valid command"
            )

    def _publish_when_recorded(self) -> None:
        """Lockstep: publish the new step now, or once the recorders have caught up."""
        if self.pacer.release(
            self.plant.step_index, self._progress_sub.get_publisher_count(), time.monotonic()
        ):
            self.publish_step()

    def publish_step(self, repeat: bool = False) -> None:
        """Publish the current step: /clock, pressure, actuator_state.

        ``/clock`` (lockstep only) every ``clock_period`` and on repeats.
        """
        stamp = self.stamp_ns
        m = self.plant.measurement()
        lockstep = self.lockstep
        if (
            lockstep is not None
            and lockstep.clock_due(repeat)
            and self._clock_pub.get_subscription_count()
        ):
            self._clock_pub.publish(messages.encode_clock(stamp))
        variance = self.plant.pressure_variance
        self._pressure_pub.publish(messages.encode_pressure(stamp, m.pressure, variance))
        self._state_pub.publish(messages.encode_actuator_state(stamp, m))
        now = time.monotonic()
        self._published_at = now
        if not repeat:
            self._loop.tick(now)
        if lockstep is None:
            assert self.realtime is not None
            self.realtime.published(stamp, now)
        elif lockstep.reached_stop(stamp):
            self.stop_reached.set_result(stamp)
            self.get_logger().info(f"stop_time reached at t = {self.plant.time:.3f} s: holding")

    def advance(self, u_alpha: float, u_v: float) -> Measurement:
        """Integrate one period with the commands held and return the new measurement.

        A non-finite command is not applied: the last valid one is held instead.
        """
        self._advance(u_alpha, u_v)
        return self.plant.measurement()

    def _publish_status(self) -> None:
        s = self.stats
        self._status_pub.publish(
            messages.encode_plant_status(self.stamp_ns, s.late, s.steps, s.missed, s.overruns)
        )

    def _apply_parameters(self, config: PlantConfig, changed: frozenset[str]) -> None:
        self.plant.set_parameters(config.core)
        node = config.node
        if self.lockstep is not None:
            self.lockstep.stop_time_s = node.stop_time
        if self.realtime is not None:
            self.realtime.timeout.timeout_s = node.command_timeout
        self.pacer.enabled = node.wait_for_recorder
        for what, monitor in (
            ("late", self._late),
            ("missed", self._missed),
            ("overrun", self._overruns),
        ):
            monitor.warn = getattr(node, f"{what}_warn_fraction")
            monitor.error = getattr(node, f"{what}_error_fraction")

    # ---------------------------------------------------------------- /diagnostics

    def _setup_diagnostics(self, config: PlantConfig) -> None:
        node = config.node
        self._loop = PeriodMonitor(config.core.step_period if self.mode == REALTIME else None)
        self._late = FractionMonitor(node.late_warn_fraction, node.late_error_fraction)
        self._missed = FractionMonitor(node.missed_warn_fraction, node.missed_error_fraction)
        self._overruns = FractionMonitor(node.overrun_warn_fraction, node.overrun_error_fraction)
        self._steps_seen = 0
        self._advanced_at = time.monotonic()
        self.diagnostics = NodeDiagnostics(self, node.diagnostic_period)
        self.diagnostics.add("loop", self._diagnose_loop)
        self.diagnostics.add("commands", self._diagnose_commands)
        self.diagnostics.add("watchdog", self._diagnose_watchdog)

    def _diagnose_loop(self, status: Status) -> None:
        window = self._loop.window(self.diagnostics.window_s)
        status.add("timing_mode", self.mode)
        status.add("time", self.plant.time)
        status.add("steps", self.plant.step_index)
        status.add("rate", window["rate"])
        status.add("step_period", self.plant.period)
        for key in ("period_mean", "period_jitter_std", "period_max"):
            if key in window:
                status.add(key, window[key])
        now = time.monotonic()
        if self.plant.step_index != self._steps_seen:
            self._steps_seen, self._advanced_at = self.plant.step_index, now
        waiting = now - self._advanced_at
        status.add("waiting_for", waiting)
        if self.realtime is not None:
            self._diagnose_realtime(status)
        if self.stopped:
            status.summary(Level.OK, f"stop_time reached at t = {self.plant.time:.3f} s")
        elif self.mode == LOCKSTEP and waiting >= min(self.diagnostics.window_s, 1.0):
            what = (
                "waiting for subscribers on pressure"
                if self._first
                else f"waiting for actuator_command of t = {self.plant.time:.3f} s for "
                f"{waiting:.1f} s"
            )
            # waiting at start-up or for a moment is normal; a loop that stands still is not
            level = Level.WARN if self.plant.step_index and waiting >= STALL_WARN_S else Level.OK
            status.summary(level, f"lockstep: {what}")
        elif status.level == Level.OK:
            status.summary(Level.OK, f"{window['rate']:.0f} steps/s")

    def _diagnose_realtime(self, status: Status) -> None:
        """Realtime: overruns (periods without a sample) and how far the stamps trail."""
        assert self.realtime is not None
        overruns = self.realtime.stats.overruns
        self._overruns.set(overruns, self.plant.step_index)
        level, fraction, events, periods = self._overruns.window()
        status.add("overruns", overruns)
        status.add("overrun_fraction", fraction)
        status.add("overrun_warn_fraction", self._overruns.warn)
        status.add("overrun_error_fraction", self._overruns.error)
        # the latest sample's stamp against the system clock (a few Ts at most)
        status.add("stamp_lag", (self.get_clock().now().nanoseconds - self.stamp_ns) * 1e-9)
        if level > Level.OK:
            status.summary(
                level,
                f"overloaded: {fraction:.1%} of the periods without a sample ({events} of "
                f"{periods}); the press keeps real time, the loop runs slower",
            )

    def _diagnose_commands(self, status: Status) -> None:
        self._diagnose_command_timing(status)
        # one controller commands a press: a second publisher is another controller, a test
        # tool or an intruder, and the plant cannot tell whose command it applies
        publishers = self.count_publishers(self._command_sub.topic_name)
        status.add("command_publishers", publishers)
        if publishers > 1:
            status.merge_summary(
                Level.WARN,
                f"{publishers} publishers on actuator_command: another node commands this press",
            )

    def _diagnose_command_timing(self, status: Status) -> None:
        s = self.stats
        self._late.set(s.late, s.steps)
        self._missed.set(s.missed, s.steps)
        if self.mode == LOCKSTEP:
            status.add("late_commands", 0)
            status.add("missed_commands", 0)
            status.summary(Level.OK, "lockstep: every step waits for its command")
            return
        for what, monitor in (("late", self._late), ("missed", self._missed)):
            level, fraction, events, steps = monitor.window()
            status.add(f"{what}_fraction", fraction)
            status.add(f"{what}_commands_window", events)
            status.add(
                f"{what}_commands" if what == "late" else "missed_commands", monitor.total_events
            )
            status.add(f"{what}_warn_fraction", monitor.warn)
            status.add(f"{what}_error_fraction", monitor.error)
            noun = "late commands" if what == "late" else "missed steps"
            if level > Level.OK:
                status.merge_summary(level, f"{fraction:.1%} {noun} ({events} of {steps} steps)")
        status.add("steps_window", steps)
        status.add("steps_counted", s.steps)
        if status.level == Level.OK:
            status.summary(Level.OK, "commands in time" if s.steps else "no command yet")

    def _diagnose_watchdog(self, status: Status) -> None:
        timeout = self.parameters.config.node.command_timeout
        watchdog = self.realtime.timeout if self.realtime is not None else None
        commanded_at = watchdog.commanded_at if watchdog is not None else None
        timed_out = watchdog is not None and watchdog.timed_out
        status.add("command_timeout", timeout)
        status.add("safe_command", timed_out)
        status.add(
            "last_command_age",
            age_s(time.monotonic(), commanded_at if commanded_at is not None else -math.inf),
        )
        if timed_out:
            status.summary(
                Level.ERROR,
                "no finite actuator_command within command_timeout: "
                "safe command (u_alpha = 0, u_v = 0)",
            )
        elif self.mode == LOCKSTEP:
            status.summary(Level.OK, "lockstep: no timeout (the plant waits for each command)")
        else:
            status.summary(
                Level.OK,
                "commands arriving" if commanded_at is not None else "no command yet",
            )

    def destroy_node(self) -> None:
        """Destroy the node, then log the realtime statistics.

        Logged after destroying: at Ctrl-C the context is down already and the node's rosout
        publisher with it; once the node is gone its logger writes to the console only.
        """
        logger = self.get_logger()
        summary = (
            self.stats.summary(self.plant.period)
            if self.mode == REALTIME and self.stats.steps
            else None
        )
        super().destroy_node()
        if summary is not None:
            logger.info("realtime: " + ", ".join(f"{k} = {v:.6g}" for k, v in summary.items()))


def main(args: list[str] | None = None) -> None:
    """Run the ``press_plant`` node (``ros2 run hydro_press_control press_plant``)."""
    run_node(PressPlantNode, NODE_NAME, args)


if __name__ == "__main__":
    main()
