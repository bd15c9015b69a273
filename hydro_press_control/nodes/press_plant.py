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
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.lockstep import (
    CLOCK_QOS,
    LOCKSTEP,
    REALTIME,
    STATE_PUB_QOS,
    STATE_QOS,
    InputProblems,
    Throttle,
    period_ns,
    run_node,
)
from hydro_press_control.nodes.ros_parameters import (
    DeclaredParameters,
    check_values,
    parameter_files_in,
)
from hydro_press_control.parameters import (
    PLANT_SPECS,
    TIMING_MODES,
    ParamSpec,
    PlantParameters,
)
from hydro_press_control.plant import Measurement, PressPlant
from hydro_press_control.stamp_gate import FUTURE, PAST, REPEAT, StampGate

NODE_NAME = PlantParameters.NODE_NAME

NODE_SPECS = {
    "mode": ParamSpec(
        "mode", str, "-", "timing: lockstep (the plant is the time source and waits for each "
        "command) or realtime (wall clock, zero-order hold)", choices=TIMING_MODES),
    "republish_period": ParamSpec(
        "republish_period", float, "s", "lockstep: publish the current step again when its "
        "command has not come within this wall time", 1e-3, 60.0),
    "wait_for_subscribers": ParamSpec(
        "wait_for_subscribers", int, "-", "lockstep: publish the first step once pressure has "
        "this many subscribers (controller, governor, recorder)", 1, 1000),
    "clock_period": ParamSpec(
        "clock_period", float, "s", "lockstep: period of /clock in simulated time, rounded to "
        "whole steps (0: every step)", 0.0, 10.0),
    "stop_time": ParamSpec(
        "stop_time", float, "s", "lockstep: stop advancing after the step at this simulated "
        "time (0: never)", 0.0, 1e9),
    "status_period": ParamSpec(
        "status_period", float, "s", "realtime: period of plant_status", 1e-2, 3600.0),
    "command_timeout": ParamSpec(
        "command_timeout", float, "s", "realtime: apply the safe command (u_alpha = 0, u_v = 0) "
        "when no finite actuator_command arrived within this wall time", 1e-3, 10.0),
}
NODE_DEFAULTS: dict[str, Any] = {
    "mode": LOCKSTEP,
    "republish_period": 0.1,
    "wait_for_subscribers": 1,
    "clock_period": 0.01,
    "stop_time": 0.0,
    "status_period": 0.5,
    "command_timeout": 0.1,
}
READ_ONLY = ("mode", "republish_period", "wait_for_subscribers", "clock_period",
             "status_period", "step_period", "initial_pressure", "noise_seed")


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


def build_config(values: Mapping[str, Any]) -> PlantConfig:
    """Validate the node's parameter values (raises :class:`ParameterError`)."""
    plant = PlantParameters.from_dict({name: values[name] for name in PLANT_SPECS})
    return PlantConfig(plant=plant, **check_values(NODE_SPECS, values, NODE_NAME))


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
            out.update(round_trip_median_s=float(np.median(rt)),
                       round_trip_p99_s=float(np.percentile(rt, 99)),
                       round_trip_max_s=float(rt.max()))
        if self.periods.size:
            jitter = self.periods - period_s
            out.update(period_mean_s=float(self.periods.mean()),
                       period_jitter_std_s=float(jitter.std()),
                       period_jitter_p99_s=float(np.percentile(np.abs(jitter), 99)),
                       period_max_s=float(self.periods.max()))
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
        super().__init__(NODE_NAME, **kwargs)
        files = [*parameter_files,
                 *parameter_files_in(kwargs.get("cli_args") or [])]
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

        self._pressure_pub = self.create_publisher(FluidPressure, topics.PRESSURE, STATE_PUB_QOS)
        self._state_pub = self.create_publisher(JointState, topics.ACTUATOR_STATE, STATE_PUB_QOS)
        self.create_subscription(JointState, topics.ACTUATOR_COMMAND, self._on_command,
                                 STATE_QOS, raw=True)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.mode == LOCKSTEP:
            self._clock_pub = self.create_publisher(ClockMsg, topics.CLOCK_TOPIC, CLOCK_QOS)
            self.create_timer(config.republish_period, self._on_stall_check, clock=steady)
        else:
            self._status_pub = self.create_publisher(JointState, topics.PLANT_STATUS, STATE_PUB_QOS)
            self._last_tick = None
            self.create_timer(config.plant.step_period, self._on_tick, clock=steady)
            self.create_timer(config.status_period, self._publish_status, clock=steady)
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
                    f"t={self.plant.time:.3f} s: holding the last valid command")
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
        if (self.mode == LOCKSTEP and (repeat or self.plant.step_index % self._clock_steps == 0)
                and self._clock_pub.get_subscription_count()):
            self._clock_pub.publish(messages.encode_clock(stamp))
        variance = self.plant.params.pressure_noise_std ** 2
        self._pressure_pub.publish(messages.encode_pressure(stamp, m.pressure, variance))
        self._state_pub.publish(messages.encode_actuator_state(stamp, m))
        now = time.monotonic()
        self._published_at = now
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
                        topics.ACTUATOR_COMMAND, "future",
                        f"actuator_command stamped {stamp * 1e-9:.6f} s is ahead of the "
                        f"current step {current * 1e-9:.6f} s: ignored (another plant?)")
                elif (stamp == current - period_ns(self.plant.period) and not self.stopped):
                    self._problems.report(
                        topics.ACTUATOR_COMMAND, "duplicate",
                        f"a second actuator_command for t = {stamp * 1e-9:.6f} s, a step "
                        "already taken: ignored (another publisher on actuator_command?)")
                return
            self.advance(u_alpha, u_v)
            self.publish_step()
            return
        # realtime: the newest command is applied at the next tick (advance() refuses a
        # non-finite one)
        verdict = self._command_gate.admit(stamp, self.stamp_ns)
        if verdict in (FUTURE, PAST):  # one far-future stamp must not latch the plant
            self._problems.report(topics.ACTUATOR_COMMAND, verdict,
                                  self._command_gate.describe(stamp, verdict, self.stamp_ns))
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
                "the commands again")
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
                "command (u_alpha = 0, u_v = 0: valve centred, zero pump flow)")
        return True

    def _on_stall_check(self) -> None:
        """Lockstep: publish the current step again if its command has not come."""
        if self.stopped:
            return
        needed = self.parameters.config.wait_for_subscribers if self._first else 1
        if self._pressure_pub.get_subscription_count() < needed:
            return
        self._first = False
        if time.monotonic() - self._published_at >= self.parameters.config.republish_period:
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
        self._status_pub.publish(messages.encode_plant_status(self.stamp_ns, s.late, s.steps,
                                                              s.missed))

    def _apply_parameters(self, config: PlantConfig, changed: frozenset[str]) -> None:
        self.plant.set_parameters(config.plant)

    def destroy_node(self) -> None:
        """Log the realtime statistics, then destroy the node."""
        if self.mode == REALTIME and self.stats.steps:
            summary = self.stats.summary(self.plant.period)
            self.get_logger().info(
                "realtime: " + ", ".join(f"{k} = {v:.6g}" for k, v in summary.items()))
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run the ``press_plant`` node (``ros2 run hydro_press_control press_plant``)."""
    run_node(PressPlantNode, NODE_NAME, args)


if __name__ == "__main__":
    main()
