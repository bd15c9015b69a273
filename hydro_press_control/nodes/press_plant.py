"""``press_plant``: the simulated press of the paper's (1)-(10) as a ROS 2 node.

It stands where the hardware drivers will stand: it publishes what the press's sensors would
(``pressure``: cap-side pressure P1, **gauge** [Pa]; ``actuator_state``: piston, swashplate and
spool position and velocity) and applies ``actuator_command`` (u_alpha [rad], u_v [V]) with a
zero-order hold.  The physics is the core's :class:`~hydro_press_control.plant.PressPlant`.

Timing (parameter ``mode``):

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
- ``realtime``: it steps every Ts on the steady clock with the latest command (zero-order
  hold).  Step k is stamped epoch + k Ts, epoch being the system time at start-up and k the
  number of steps taken: a tick the executor could not take in time is skipped, not made up,
  so after an overrun the stamps fall behind the system clock (they are the plant's simulated
  time, which matches the integration).  It counts, from the first command on, on
  ``plant_status`` every ``status_period``: the steps, the *missed* steps (no command of that
  step when it was integrated) and the *late* commands (arrived after their step).  No
  ``/clock``: the other nodes run on system time.  When no finite command arrived for
  ``command_timeout`` [s] of wall time (a controller that died or hangs), the plant applies the
  safe command u_alpha = 0, u_v = 0 (valve centred, zero pump flow; as ros2_control's
  ``cmd_timeout``), warns once and says when commands resume.

``/clock`` is the namespace's ``clock`` (every node remaps it, so presses in different
namespaces keep their own time).  ``/diagnostics``: loop rate and period jitter, late and
missed commands against ``late_*_fraction`` / ``missed_*_fraction``, the command watchdog.

Parameters: the plant set ``PLANT_SPECS`` (``config/plant.yaml``, section ``press_plant``) and
``mode``, ``republish_period``, ``wait_for_subscribers``, ``clock_period``, ``stop_time``,
``status_period``, ``command_timeout``.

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
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.bag import cdr
from hydro_press_control.bag import progress as bag_progress
from hydro_press_control.diagnostics import FractionMonitor, Level, PeriodMonitor, Status, age_s
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.diagnostics import (
    DIAGNOSTIC_DEFAULTS,
    DIAGNOSTIC_SPECS,
    NodeDiagnostics,
)
from hydro_press_control.nodes.lockstep import (
    CLOCK_QOS,
    DRIVER_QOS_OVERRIDES,
    LOCKSTEP,
    REALTIME,
    STATE_PUB_QOS,
    STATE_QOS,
    InputProblems,
    Throttle,
    own,
    period_ns,
    run_node,
    stack_clock,
)
from hydro_press_control.nodes.ros_parameters import (
    DeclaredParameters,
    check_values,
    parameter_files_in,
)
from hydro_press_control.parameters import (
    PLANT_SPECS,
    TIMING_MODES,
    ParameterError,
    ParamSpec,
    PlantParameters,
)
from hydro_press_control.plant import PressPlant
from hydro_press_control.records import Measurement
from hydro_press_control.stamp_gate import FUTURE, PAST, REPEAT, StampGate

NODE_NAME = PlantParameters.NODE_NAME

NODE_SPECS = {
    "mode": ParamSpec(
        "mode",
        str,
        "-",
        "timing: lockstep (the plant is the time source and waits for each "
        "command) or realtime (wall clock, zero-order hold)",
        choices=TIMING_MODES,
    ),
    "republish_period": ParamSpec(
        "republish_period",
        float,
        "s",
        "lockstep: publish the current step again when its "
        "command has not come within this wall time",
        1e-3,
        60.0,
    ),
    "wait_for_subscribers": ParamSpec(
        "wait_for_subscribers",
        int,
        "-",
        "lockstep: publish the first step once pressure has "
        "this many subscribers (controller, governor, recorder)",
        1,
        1000,
    ),
    "clock_period": ParamSpec(
        "clock_period",
        float,
        "s",
        "lockstep: period of /clock in simulated time, rounded to whole steps (0: every step)",
        0.0,
        10.0,
    ),
    "stop_time": ParamSpec(
        "stop_time",
        float,
        "s",
        "lockstep: stop advancing after the step at this simulated time (0: never)",
        0.0,
        1e9,
    ),
    "status_period": ParamSpec(
        "status_period", float, "s", "realtime: period of plant_status", 1e-2, 3600.0
    ),
    "wait_for_recorder": ParamSpec(
        "wait_for_recorder",
        bool,
        "-",
        "lockstep: while a bag_recorder publishes "
        "recorder_progress, run at most recorder_lead steps ahead of what it has written (no "
        "sample is lost however slow it is)",
    ),
    "recorder_lead": ParamSpec(
        "recorder_lead",
        int,
        "-",
        "lockstep: steps the plant may run ahead of a recorder "
        "(below the publishers' history depth of 100)",
        1,
        90,
    ),
    "command_timeout": ParamSpec(
        "command_timeout",
        float,
        "s",
        "realtime: apply the safe command (u_alpha = 0, u_v = 0) "
        "when no finite actuator_command arrived within this wall time",
        1e-3,
        10.0,
    ),
    **DIAGNOSTIC_SPECS,
    "late_warn_fraction": ParamSpec(
        "late_warn_fraction",
        float,
        "-",
        "realtime: /diagnostics WARN from this fraction of "
        "late commands per step over one diagnostic period",
        0.0,
        1.0,
    ),
    "late_error_fraction": ParamSpec(
        "late_error_fraction",
        float,
        "-",
        "realtime: /diagnostics ERROR from this fraction of late commands per step",
        0.0,
        1.0,
    ),
    "missed_warn_fraction": ParamSpec(
        "missed_warn_fraction",
        float,
        "-",
        "realtime: /diagnostics WARN from this fraction of "
        "steps integrated without their own command",
        0.0,
        1.0,
    ),
    "missed_error_fraction": ParamSpec(
        "missed_error_fraction",
        float,
        "-",
        "realtime: /diagnostics ERROR from this fraction of missed steps",
        0.0,
        1.0,
    ),
}
NODE_DEFAULTS: dict[str, Any] = {
    "mode": LOCKSTEP,
    "republish_period": 0.1,
    "wait_for_subscribers": 1,
    "clock_period": 0.01,
    "stop_time": 0.0,
    "status_period": 0.5,
    "command_timeout": 0.1,
    **DIAGNOSTIC_DEFAULTS,
    "late_warn_fraction": 0.05,
    "late_error_fraction": 0.25,
    "missed_warn_fraction": 0.05,
    "missed_error_fraction": 0.25,
    "wait_for_recorder": True,
    "recorder_lead": 40,
}
#: Lockstep: ``/diagnostics`` WARN once the loop has stood still this long [s] after its start
#: (a dead or hanging controller or governor; a busy machine stalls it for a second at times).
STALL_WARN_S = 3.0
READ_ONLY = (
    "mode",
    "republish_period",
    "wait_for_subscribers",
    "clock_period",
    "recorder_lead",
    "status_period",
    "step_period",
    "initial_pressure",
    "noise_seed",
)


@dataclass(frozen=True)
class PlantConfig:
    """The node's validated parameters: the plant set and the node's own ones."""

    plant: PlantParameters
    mode: str
    republish_period: float
    wait_for_subscribers: int
    clock_period: float
    stop_time: float
    status_period: float
    command_timeout: float
    diagnostic_period: float
    late_warn_fraction: float
    late_error_fraction: float
    missed_warn_fraction: float
    missed_error_fraction: float
    wait_for_recorder: bool
    recorder_lead: int


def build_config(values: Mapping[str, Any]) -> PlantConfig:
    """Validate the node's parameter values (raises :class:`ParameterError`)."""
    plant = PlantParameters.from_dict({name: values[name] for name in PLANT_SPECS})
    config = PlantConfig(plant=plant, **check_values(NODE_SPECS, values, NODE_NAME))
    for what in ("late", "missed"):
        warn, error = (
            getattr(config, f"{what}_warn_fraction"),
            getattr(config, f"{what}_error_fraction"),
        )
        if warn > error:
            raise ParameterError(
                f"{NODE_NAME}: {what}_warn_fraction = {warn:g} must not exceed "
                f"{what}_error_fraction = {error:g}"
            )
    return config


class RealtimeStatistics:
    """Timing of a realtime run: step periods, command round trips, late and missed commands.

    Round trip: from publishing step k's measurement to receiving its command [s].  Up to
    ``capacity`` samples are kept (the most recent ones).
    """

    def __init__(self, capacity: int = 1 << 17) -> None:
        self._periods = np.zeros(capacity)
        self._round_trips = np.zeros(capacity)
        self._n_periods = 0
        self._n_round_trips = 0
        self.steps = 0
        self.missed = 0
        self.late = 0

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


class PressPlantNode(Node):
    """The simulated press (see the module docstring for topics, timing and parameters).

    Parameters
    ----------
    parameter_files : sequence of path
        The ``--params-file`` files of the command line (checked for completeness); files in
        ``cli_args`` are found by the node itself.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``cli_args``, ``parameter_overrides``).

    Raises
    ------
    NodeStartupError
        If a parameter or parameter file is invalid.
    """

    def __init__(self, *, parameter_files: Sequence[Path] = (), **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **stack_clock(kwargs))
        files = [*parameter_files, *parameter_files_in(kwargs.get("cli_args") or [])]
        self.parameters = DeclaredParameters(
            self,
            {**PLANT_SPECS, **NODE_SPECS},
            {**PlantParameters.default().to_dict(), **NODE_DEFAULTS},
            build_config,
            self._apply_parameters,
            required=PLANT_SPECS,
            read_only=READ_ONLY,
            parameter_files=files,
        )
        config = self.parameters.config
        self.plant = PressPlant(config.plant)
        self.mode = config.mode
        self._clock_steps = max(1, round(config.clock_period / config.plant.step_period))
        self._epoch_ns = 0 if self.mode == LOCKSTEP else self.get_clock().now().nanoseconds
        self._command = (0.0, 0.0)  # last applied command
        self._next_command = (0.0, 0.0)  # realtime: latest received, applied at the next tick
        self._command_stamp = -1
        self._command_gate = StampGate(topics.ACTUATOR_COMMAND)  # realtime
        self._problems = InputProblems(self.get_logger())
        self._commanded_at: float | None = None  # realtime: arrival of the latest finite command
        self._timed_out = False
        #: Done when the plant reaches ``stop_time`` (lockstep): spin until it, see in_process.
        self.stop_reached = Future()
        self._first = True  # lockstep: step 0 not published yet
        self._published_at = -math.inf
        self._warn = Throttle(2.0)
        self.stats = RealtimeStatistics()
        self._sent: OrderedDict[int, float] = OrderedDict()  # stamp -> monotonic publish time
        #: lockstep: recorder name -> its latest progress; a step held back for a recorder
        self._recorders: dict[str, bag_progress.Progress] = {}
        self._held_since: float | None = None
        self._written_at_repeat = -2  # written count at the last repetition (-2: none yet)

        qos = {"qos_overriding_options": DRIVER_QOS_OVERRIDES}
        self._pressure_pub = self.create_publisher(
            FluidPressure, topics.PRESSURE, own(STATE_PUB_QOS), **qos
        )
        self._state_pub = self.create_publisher(
            JointState, topics.ACTUATOR_STATE, own(STATE_PUB_QOS), **qos
        )
        self.create_subscription(
            JointState, topics.ACTUATOR_COMMAND, self._on_command, own(STATE_QOS), raw=True, **qos
        )
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.mode == LOCKSTEP:
            self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK_TOPIC, CLOCK_QOS)
            self._progress_sub = self.create_subscription(
                JointState,
                topics.RECORDER_PROGRESS,
                self._on_recorder_progress,
                STATE_QOS,
                raw=True,
            )
            self.create_timer(config.republish_period, self._on_stall_check, clock=steady)
        else:
            self._status_pub = self.create_publisher(JointState, topics.PLANT_STATUS, STATE_PUB_QOS)
            self._last_tick = None
            self.create_timer(config.plant.step_period, self._on_tick, clock=steady)
            self.create_timer(config.status_period, self._publish_status, clock=steady)
        self._setup_diagnostics(config)
        self.get_logger().info(
            f"{self.mode} at Ts = {config.plant.step_period * 1e3:g} ms, starting at "
            f"{config.plant.initial_pressure / 1e5:g} bar (gauge)"
            + (f", stopping at t = {config.stop_time:g} s" if config.stop_time > 0 else "")
        )

    # ---------------------------------------------------------------- per-step work (no ROS)

    @property
    def stamp_ns(self) -> int:
        """Stamp of the current step [ns]: t_k in lockstep, epoch + t_k in realtime."""
        return self._epoch_ns + topics.step_stamp_ns(self.plant.step_index, self.plant.period)

    @property
    def stopped(self) -> bool:
        """Lockstep: the plant reached ``stop_time`` and no longer advances."""
        return self.stop_reached.done()

    def advance(self, u_alpha: float, u_v: float) -> Measurement:
        """Integrate one period with the commands held and return the new measurement.

        A non-finite command is not applied: the last valid one is held instead.
        """
        if not messages.is_finite(u_alpha, u_v):
            if self._warn.ready(time.monotonic()):
                self.get_logger().warning(
                    f"non-finite actuator command u_alpha={u_alpha!r}, u_v={u_v!r} at "
                    f"t={self.plant.time:.3f} s: holding the last valid command"
                )
            u_alpha, u_v = self._command
        self._command = (u_alpha, u_v)
        self.plant.step(u_alpha, u_v)
        return self.plant.measurement()

    # ---------------------------------------------------------------- ROS wiring

    def publish_step(self, repeat: bool = False) -> None:
        """Publish the current step: /clock, pressure, actuator_state.

        ``/clock`` (lockstep only) every ``clock_period`` and on repeats.
        """
        stamp = self.stamp_ns
        m = self.plant.measurement()
        if (
            self.mode == LOCKSTEP
            and (repeat or self.plant.step_index % self._clock_steps == 0)
            and self._clock_pub.get_subscription_count()
        ):
            self._clock_pub.publish(messages.encode_clock(stamp))
        variance = self.plant.params.pressure_noise_std**2
        self._pressure_pub.publish(messages.encode_pressure(stamp, m.pressure, variance))
        self._state_pub.publish(messages.encode_actuator_state(stamp, m))
        now = time.monotonic()
        self._published_at = now
        if not repeat:
            self._loop.tick(now)
        if self.mode == REALTIME:
            self._sent[stamp] = now
            if len(self._sent) > 64:
                self._sent.popitem(last=False)
        elif self._stop_reached(stamp):
            self.stop_reached.set_result(stamp)
            self.get_logger().info(f"stop_time reached at t = {self.plant.time:.3f} s: holding")

    def _stop_reached(self, stamp: int) -> bool:
        stop = self.parameters.config.stop_time
        return stop > 0.0 and stamp >= period_ns(stop)

    def _on_command(self, data: bytes) -> None:
        try:
            stamp, u_alpha, u_v = messages.decode_command(data)
        except messages.MessageError as err:
            self._problems.malformed(topics.ACTUATOR_COMMAND, err)
            return
        if self.mode == LOCKSTEP:
            current = self.stamp_ns
            if stamp != current or self.stopped:
                if stamp > current:
                    self._problems.report(
                        topics.ACTUATOR_COMMAND,
                        "future",
                        f"actuator_command stamped {stamp * 1e-9:.6f} s is ahead of the "
                        f"current step {current * 1e-9:.6f} s: ignored (another plant?)",
                    )
                elif stamp == current - period_ns(self.plant.period) and not self.stopped:
                    self._problems.report(
                        topics.ACTUATOR_COMMAND,
                        "duplicate",
                        f"a second actuator_command for t = {stamp * 1e-9:.6f} s, a step "
                        "already taken: ignored (another publisher on actuator_command?)",
                    )
                return
            self.advance(u_alpha, u_v)
            self._publish_when_recorded()
            return
        # realtime: the newest command is applied at the next tick (advance() refuses a
        # non-finite one)
        verdict = self._command_gate.admit(stamp, self.stamp_ns)
        if verdict in (FUTURE, PAST):  # one far-future stamp must not latch the plant
            self._problems.report(
                topics.ACTUATOR_COMMAND,
                verdict,
                self._command_gate.describe(stamp, verdict, self.stamp_ns),
            )
            return
        if verdict == REPEAT:  # a second command for a step: the first one stands
            return
        sent = self._sent.get(stamp)
        if sent is not None:
            self.stats.add_round_trip(time.monotonic() - sent)
        if stamp < self.stamp_ns:
            self.stats.late += 1
        self._command_stamp = stamp
        self._next_command = (u_alpha, u_v)
        if messages.is_finite(u_alpha, u_v):  # a NaN command does not keep the plant going
            self._command_resumed()

    def _command_resumed(self) -> None:
        """Realtime: a finite command arrived; end a command timeout."""
        now = time.monotonic()
        if self._timed_out:
            self._timed_out = False
            self.get_logger().info(
                f"actuator_command resumed after {now - self._commanded_at:.3f} s: applying "
                "the commands again"
            )
        self._commanded_at = now

    def check_command_timeout(self, now_s: float) -> bool:
        """Realtime: True (and the safe command next) if no finite command came in time.

        Parameters
        ----------
        now_s : float
            Monotonic time [s].
        """
        timeout = self.parameters.config.command_timeout
        if self._commanded_at is None:
            return False
        if now_s - self._commanded_at <= timeout:
            return False
        self._next_command = (0.0, 0.0)
        if not self._timed_out:
            self._timed_out = True
            self.get_logger().warning(
                f"no finite actuator_command within command_timeout = {timeout:g} s: safe "
                "command (u_alpha = 0, u_v = 0: valve centred, zero pump flow)"
            )
        return True

    # ---------------------------------------------------------------- lockstep and a recorder

    def _recorder_progress_ns(self) -> int | None:
        """The slowest recorder's progress [ns] (-1: none yet), None if none is waited for."""
        if not self.parameters.config.wait_for_recorder:
            return None
        publishers = self._progress_sub.get_publisher_count()
        if publishers == 0:
            self._recorders.clear()
            return None
        if len(self._recorders) > publishers:  # a recorder has gone: the others report again
            self._recorders.clear()
        if len(self._recorders) < publishers:
            return -1
        return min(p.stamp_ns for p in self._recorders.values())

    @property
    def waiting_for_recorder(self) -> bool:
        """Lockstep: a computed step is held back until a recorder has caught up."""
        return self._held_since is not None

    def recorder_allows(self, step: int) -> bool:
        """Lockstep: whether step ``step`` may be published (the recorders are close enough)."""
        recorded = self._recorder_progress_ns()
        return recorded is None or bag_progress.may_publish(
            step, recorded, self.parameters.config.recorder_lead, self.plant.period
        )

    def _publish_when_recorded(self) -> None:
        """Lockstep: publish the new step now, or once the recorders have caught up."""
        if self.recorder_allows(self.plant.step_index):
            self._held_since = None
            self.publish_step()
        elif self._held_since is None:
            self._held_since = time.monotonic()

    def _on_recorder_progress(self, data: bytes) -> None:
        try:
            progress = bag_progress.decode_progress(data)
        except (cdr.CdrError, ValueError) as err:
            if self._warn.ready(time.monotonic()):
                self.get_logger().warning(f"recorder_progress ignored: {err}")
            return
        self._recorders[progress.recorder] = progress
        if self._held_since is not None and self.recorder_allows(self.plant.step_index):
            self._held_since = None
            self.publish_step()

    def _on_stall_check(self) -> None:
        """Lockstep: publish the current step again if its command has not come."""
        if self.stopped:
            return
        if self._held_since is not None:  # waiting for a recorder (or one that has gone)
            if self.recorder_allows(self.plant.step_index):
                self._held_since = None
                self.publish_step()
            elif time.monotonic() - self._held_since > 5.0 and self._warn.ready(time.monotonic()):
                slowest = min(self._recorders.values(), key=lambda p: p.stamp_ns, default=None)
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
        needed = self.parameters.config.wait_for_subscribers if self._first else 1
        if self._pressure_pub.get_subscription_count() < needed:
            return
        self._first = False
        if time.monotonic() - self._published_at >= self.parameters.config.republish_period:
            if self._recorder_progress_ns() is not None:
                # a repetition adds to the publishers' histories: one at a time for a recorder
                written = min((p.written for p in self._recorders.values()), default=-1)
                if written == self._written_at_repeat:
                    return
                self._written_at_repeat = written
            self.publish_step(repeat=True)

    def _on_tick(self) -> None:
        """Realtime: integrate one period with the latest command, publish the new step."""
        now = time.monotonic()
        if self._last_tick is not None:
            self.stats.add_period(now - self._last_tick)
        self._last_tick = now
        if self._command_stamp >= 0:  # counted once the controller has answered
            self.stats.steps += 1
            if self._command_stamp != self.stamp_ns:
                self.stats.missed += 1
        self.check_command_timeout(now)
        self.advance(*self._next_command)
        self.publish_step()

    def _publish_status(self) -> None:
        s = self.stats
        self._status_pub.publish(
            messages.encode_plant_status(self.stamp_ns, s.late, s.steps, s.missed)
        )

    def _apply_parameters(self, config: PlantConfig, changed: frozenset[str]) -> None:
        self.plant.set_parameters(config.plant)
        for what, monitor in (("late", self._late), ("missed", self._missed)):
            monitor.warn = getattr(config, f"{what}_warn_fraction")
            monitor.error = getattr(config, f"{what}_error_fraction")

    # ---------------------------------------------------------------- /diagnostics

    def _setup_diagnostics(self, config: PlantConfig) -> None:
        self._loop = PeriodMonitor(config.plant.step_period if self.mode == REALTIME else None)
        self._late = FractionMonitor(config.late_warn_fraction, config.late_error_fraction)
        self._missed = FractionMonitor(config.missed_warn_fraction, config.missed_error_fraction)
        self._steps_seen = 0
        self._advanced_at = time.monotonic()
        self.diagnostics = NodeDiagnostics(self, config.diagnostic_period)
        self.diagnostics.add("loop", self._diagnose_loop)
        self.diagnostics.add("commands", self._diagnose_commands)
        self.diagnostics.add("watchdog", self._diagnose_watchdog)

    def _diagnose_loop(self, status: Status) -> None:
        window = self._loop.window(self.diagnostics.window_s)
        status.add("mode", self.mode)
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
        else:
            status.summary(Level.OK, f"{window['rate']:.0f} steps/s")

    def _diagnose_commands(self, status: Status) -> None:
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
        timeout = self.parameters.config.command_timeout
        status.add("command_timeout", timeout)
        status.add("safe_command", self._timed_out)
        status.add(
            "last_command_age",
            age_s(
                time.monotonic(),
                self._commanded_at if self._commanded_at is not None else -math.inf,
            ),
        )
        if self._timed_out:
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
                "commands arriving" if self._commanded_at is not None else "no command yet",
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
