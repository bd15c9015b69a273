"""``pressure_controller``: the DOB pressure controller with mid-range allocator as a ROS 2 node.

The control law is the core's :class:`~hydro_press_control.controller.PressureController`:
disturbance observer (12), virtual flow (16), allocator (17), pump command (21) and valve
inversion (22).  The node only moves values between topics and the core.

Topics

- in: ``pressure`` (FluidPressure, gauge Pa), ``actuator_state`` (JointState), and
  ``pressure_reference`` (FluidPressure, the governor's x_d^rev).
- out: ``actuator_command`` (u_alpha [rad], u_v [V]) and ``flow_command`` (Q_in,d, Q_p,d, Q_v,d
  [m^3/s]) stamped with the step they belong to; ``controller_state``
  (``topics.CONTROLLER_STATE_NAMES``) stamped with the *next* step: the state from which the
  governor predicts that step.  On the first finite measurement the controller starts at rest
  and publishes its initial state; it waits (sends nothing) while the measurements are not
  finite.

Timing (``timing_mode``): in ``lockstep`` step k is computed once pressure, actuator_state and
pressure_reference stamped t_k are all there; in ``realtime`` on each measurement with the
newest reference stamped at or before it (the realtime governor answers step k with the
reference of step k+1, stamped t_{k+1}; before the first one: holding the first measured
pressure).

A non-finite measurement (a sensor fault) makes the core command its safe state
``hold_output`` for that step, a non-finite reference makes it use the last valid one.

Stale inputs (realtime): when no finite measurement, or no reference after a first one, arrived
within ``input_timeout`` [s] of wall time, the node warns and commands the safe state of the
core's ``hold_output``: valve centred (u_v = 0), swashplate at zero flow (u_alpha = 0), so the
press holds its pressure (a leaking one loses it slowly: the safe direction).  Control resumes
(from rest) when both are fresh again.  In lockstep the simulated press stands still while the
loop waits, so a late input only makes the node say what it waits for: a slow machine never
changes a lockstep run; the node warns once if the measurement stamps advance by anything
but its ``Ts`` (a plant with another ``step_period``).  Nothing non-finite is ever published
on ``actuator_command``: a non-finite command is replaced by ``hold_output`` (and logged).

The watch on the driver (realtime; ``docs/driver_contract.md`` states the rules):

- measurement watchdog: when no complete measurement (pressure and actuator_state of one stamp)
  arrived within ``measurement_timeout_periods`` Ts of wall time (default 20: 20 ms; checked on
  a timer every timeout), the node commands the safe state, each command stamped newer than the
  last one and approached at the rate limits, then every ``SAFE_REPEAT_S``, and says so (a
  throttled WARN log, ERROR on ``/diagnostics``); the next complete measurement resumes control
  from rest.  A driver that
  holds the last command forever (no command timeout of its own) therefore still stops the
  pump and centres the valve within a few periods of a sensor blackout.  Lockstep: off (the
  plant waits for each command: a slow machine slows the simulated press as well);
- unpaired stamps: a pressure or actuator_state overtaken by a newer one of its topic before a
  message of the other topic with the same stamp came (a driver stamping each topic on its
  own, a lost message) is never computed; it is counted per topic with the reason (throttled
  log, ``/diagnostics``);
- sample period: the median interval of the stamps over 100 samples against Ts.  Faster than
  Ts / 1.5 is refused (the per-step rate limits would be exceeded in time): every measurement
  gets the safe command, with an ERROR naming the two periods, until the stamps show Ts again.
  Slower than 1.5 Ts is accepted and reported (WARN on ``/diagnostics``, logged once): the
  per-step limits then move the commands slower than designed, the safe direction, as with an
  overloaded driver, which must degrade, not stop;
- the loop's health: samples unanswered, or answered more than Ts after their stamp, against
  ``step_warn_fraction`` / ``step_error_fraction`` on ``/diagnostics``, with the measurement's
  age and its stamp-to-command latency.

Command integrity and hostile input (docs/faults.md): every command passes the core's command
guard (finite, inside (24) and (25)); an implausible measurement (range, rate of change) or
reference is refused like a non-finite one, with a throttled warning; a message that is not the
contract's is dropped, counted and logged; stamps more than 1 s ahead (realtime: of the system
clock; lockstep: of the newest accepted stamp) or older than the newest accepted of their input
are refused per input; in lockstep, a plant that stepped past a step this controller had not
commanded (a foreign ``actuator_command``) is followed, so the loop does not stall.  In the safe
state every measurement, and every watchdog check, gets the safe command, each stamped newer
than the last command (the realtime plant applies only newer ones).

The pressure sensor is checked against the model and the load every step
(:mod:`hydro_press_control.sensor_faults`, ``sensor_fault_*``): a frozen reading while the
measured actuators must move the pressure by several bar latches the safe state, with an ERROR
in the log and on ``/diagnostics`` (``pressure_sensor``, ``safe_state``) naming the sensor,
until a plant restart or until a ``sensor_fault_*`` parameter is set (the operator re-arms); a
reading that disagrees with the load relation (bias, drift) is a WARN.

Parameters: the controller set ``CONTROLLER_SPECS`` (``config/controller.yaml``, section
``pressure_controller``) and ``timing_mode``, ``input_timeout``,
``measurement_timeout_periods``, ``step_warn_fraction``, ``step_error_fraction`` and the
``sensor_fault_*`` checks.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import FluidPressure, JointState
from std_srvs.srv import Trigger

from hydro_press_control import topics
from hydro_press_control.command_guard import command_is_finite
from hydro_press_control.controller import PressureController
from hydro_press_control.diagnostics import FractionMonitor, Level, PeriodMonitor, Status, age_s
from hydro_press_control.loop.problems import InputProblems, Throttle
from hydro_press_control.loop.step_gate import SKIPPED, WAIT, lockstep_reference
from hydro_press_control.loop.watchdogs import (
    InputWatchdog,
    MeasurementWatchdog,
    SafeState,
    SamplePeriod,
    StampPairing,
    StepTiming,
)
from hydro_press_control.node_parameters import LOCKSTEP, ControllerNodeParameters
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.configured_node import ConfiguredNode, period_ns
from hydro_press_control.nodes.diagnostics import NodeDiagnostics
from hydro_press_control.nodes.inputs import (
    GatedInput,
    MeasurementInputs,
    MeasurementRouter,
    StepAnswers,
)
from hydro_press_control.nodes.qos import DRIVER_QOS_OVERRIDES, STATE_PUB_QOS, STATE_QOS, own
from hydro_press_control.nodes.ros_parameters import NodeConfig
from hydro_press_control.nodes.spinning import run_node
from hydro_press_control.parameters import ControllerParameters
from hydro_press_control.plausibility import implausibility
from hydro_press_control.records import ControllerOutput, Measurement
from hydro_press_control.sensor_faults import SensorFaultDetector

NODE_NAME = ControllerParameters.NODE_NAME
#: In the measurement watchdog's safe state, once the safe command is reached, it is sent again
#: this often [s] (the driver holds it; before, at every check, to approach it at the limits).
SAFE_REPEAT_S = 0.05
#: The node's validated parameters: the controller set and the node set.
ControllerConfig = NodeConfig[ControllerParameters, ControllerNodeParameters]


class PressureControllerNode(ConfiguredNode[ControllerParameters, ControllerNodeParameters]):
    """The pressure controller (see the module docstring for topics, timing and parameters).

    ``parameter_files`` and the keyword arguments: see
    :class:`~hydro_press_control.nodes.configured_node.ConfiguredNode`.

    Raises
    ------
    NodeStartupError
        If a parameter or parameter file is invalid.
    """

    def __init__(self, *, parameter_files: Sequence[Path] = (), **kwargs: Any) -> None:
        super().__init__(
            ControllerParameters,
            ControllerNodeParameters,
            parameter_files=parameter_files,
            **kwargs,
        )
        config = self.parameters.config
        node = config.node
        self.controller = PressureController(config.core)
        self._sensor_faults = self._sensor_fault_detector(node)
        self.create_service(Trigger, "~/reset_sensor_fault", self._on_reset_sensor_fault)
        self.lockstep = node.timing_mode == LOCKSTEP
        self._ts_ns = period_ns(config.core.Ts)
        self._problems = InputProblems(self.get_logger())
        self._inputs = MeasurementInputs(None if self.lockstep else self._clock_ns)
        self._router = MeasurementRouter(
            self._inputs, self._problems, self.lockstep, self._resynchronise, self._try_step
        )
        self._reference_input = GatedInput(
            topics.PRESSURE_REFERENCE, messages.decode_pressure, self._problems, self._inputs.clock
        )
        self._reference: tuple[int, float] | None = None
        #: realtime: references received for steps to come (the governor answers ahead)
        self._references: deque[tuple[int, float]] = deque(maxlen=8)
        self._sent_at = time.monotonic()  # when the latest command was sent
        self._watchdog = InputWatchdog(node.input_timeout)
        self._measured_stamp = -1  # stamp of the latest complete measurement
        self._hold_reference = 0.0  # realtime, before the first reference: the first pressure
        self._gate = StepAnswers()  # the last step commanded, what was sent
        self._state_msg = b""  # the last controller_state published
        self._period_warned = False
        self._waiting_warned = False
        self._warn = Throttle(2.0)
        self._command_warn = Throttle(2.0)
        self._stall_warn = Throttle(10.0)
        self._skip_warn = Throttle(2.0)
        self._pair_warn = Throttle(2.0)
        self._blackout_warn = Throttle(2.0)
        self._resume_info = Throttle(2.0)
        ts = config.core.Ts
        # the watch on the driver (realtime only: in lockstep the plant waits for each command)
        self._driver_watch = MeasurementWatchdog(
            ts, 0.0 if self.lockstep else node.measurement_timeout_periods
        )
        self._pairing = StampPairing(ts, (topics.PRESSURE, topics.ACTUATOR_STATE))
        self._sample_period = SamplePeriod(ts)
        self._timing = StepTiming(ts)
        self._resume: str | None = None  # why control resumes from rest at the next step

        pub = STATE_PUB_QOS
        self._command_pub = self.create_publisher(
            JointState,
            topics.ACTUATOR_COMMAND,
            own(pub),
            qos_overriding_options=DRIVER_QOS_OVERRIDES,
        )
        self._flow_pub = self.create_publisher(JointState, topics.FLOW_COMMAND, pub)
        self._state_pub = self.create_publisher(JointState, topics.CONTROLLER_STATE, pub)
        self._router.subscribe(self)
        self._reference_input.subscribe(self, FluidPressure, STATE_QOS, self._on_reference)
        if node.input_timeout > 0.0:
            self.create_timer(
                min(node.input_timeout / 4.0, 0.05),
                self._on_watchdog,
                clock=Clock(clock_type=ClockType.STEADY_TIME),
            )
        if not self.lockstep:
            self.create_timer(
                self._driver_check_period(),
                self._on_driver_watchdog,
                clock=Clock(clock_type=ClockType.STEADY_TIME),
            )
        self._setup_diagnostics(config)
        self.get_logger().info(
            f"{node.timing_mode}, Ts = {config.core.Ts * 1e3:g} ms, input_timeout = "
            f"{node.input_timeout:g} s"
            + (
                ""
                if self.lockstep
                else f", measurement timeout = {self._driver_watch.timeout_s * 1e3:g} ms"
            )
        )

    # ---------------------------------------------------------------- per-step work (no ROS)

    def update(self, stamp_ns: int, measurement: Measurement, reference: float) -> ControllerOutput:
        """One control step at ``stamp_ns``: the commands for ``measurement`` and ``reference``.

        A non-finite measurement is not used: the core commands its safe state
        (``hold_output``); a non-finite reference is replaced by the last valid one.
        """
        finite_measurement = measurement.is_finite()
        if not (finite_measurement and math.isfinite(reference)) and self._warn.ready(
            time.monotonic()
        ):
            what = "measurement" if not finite_measurement else "reference"
            action = (
                "safe command (valve centred, zero pump flow)"
                if not finite_measurement
                else "the last valid reference is used"
            )
            self.get_logger().warning(
                f"non-finite {what} at t = {stamp_ns * 1e-9:.3f} s (pressure "
                f"{measurement.pressure!r}, reference {reference!r}): {action}"
            )
        detector = self._sensor_faults
        if detector is not None and finite_measurement:
            frozen, mismatch = detector.frozen, detector.load_mismatch
            detector.update(stamp_ns * 1e-9, measurement)
            if detector.frozen and not frozen:
                self.get_logger().error(
                    f"{detector.describe()}: safe state (valve centred, zero pump flow), "
                    "latched until a plant restart, a call of ~/reset_sensor_fault or a "
                    "sensor_fault_* parameter set"
                )
            if detector.load_mismatch and not mismatch:
                self.get_logger().warning(f"at t = {stamp_ns * 1e-9:.3f} s: {detector.describe()}")
        if detector is not None and detector.frozen:
            return self.controller.safe_output()
        out = self.controller.step(measurement, reference)
        if (
            finite_measurement
            and self.controller.refusal is not None
            and self._warn.ready(time.monotonic())
        ):
            self.get_logger().warning(
                f"implausible measurement at t = {stamp_ns * 1e-9:.3f} s refused "
                f"({self.controller.refusal}): safe command (valve centred, zero pump flow); "
                f"{self.controller.measurement_check.refused} refused so far"
            )
        if self.controller.guard_flags and self._command_warn.ready(time.monotonic()):
            n = self.controller.guard_counts
            self.get_logger().warning(
                f"command at t = {stamp_ns * 1e-9:.3f} s limited by the command guard to "
                f"u_alpha = {out.u_alpha:.6g} rad, u_v = {out.u_v:.6g} V (so far: "
                f"{n.magnitude} magnitude, {n.rate} rate, {n.non_finite} non-finite)"
            )
        return out

    def checked_command(self, stamp_ns: int, out: ControllerOutput) -> ControllerOutput:
        """``out``, or the safe ``hold_output`` if its actuator command is not finite."""
        if command_is_finite(out.u_alpha, out.u_v):
            return out
        if self._command_warn.ready(time.monotonic()):
            self.get_logger().warning(
                f"non-finite command u_alpha = {out.u_alpha!r} rad, u_v = {out.u_v!r} V at "
                f"t = {stamp_ns * 1e-9:.3f} s replaced by the safe command (valve centred, "
                "zero pump flow)"
            )
        return self.controller.hold_output()

    # ---------------------------------------------------------------- ROS wiring

    def _clock_ns(self) -> int:
        """The node's clock [ns] (realtime: system time, which the plant's stamps follow)."""
        return self.get_clock().now().nanoseconds

    def _resynchronise(self) -> None:
        """Lockstep: the plant's time went back (it restarted): start again as a fresh node.

        The controller is reset from the next complete measurement (observer at the measured
        pressure, d_hat = 0), as at start-up; the parameters stay.
        """
        old = self._inputs.latest_stamp or 0
        self._inputs.rewind()
        self._reference_input.gate.forget()  # the governor restarts its stamps with the plant
        new = self._inputs.latest_stamp or 0
        self._restarts += 1
        self.controller.initialized = False
        self._reference = None
        self._references.clear()
        self._watchdog.forget_reference()
        self._measured_stamp = -1
        self._pairing.paired = -1
        self._gate.reset()
        if self._sensor_faults is not None:
            self._sensor_faults.reset()
        self.get_logger().warning(
            f"pressure stamps went back from t = {old * 1e-9:.3f} s to t = {new * 1e-9:.3f} s "
            "(the plant restarted): resynchronised, the controller starts again from rest"
        )

    def _take_measurement(self, stamp: int, m: Measurement) -> None:
        """Note a complete measurement: only a finite one refreshes the stale-input watchdog.

        Lockstep: warn once if the stamps advance by anything but the controller's Ts.
        """
        if stamp <= self._measured_stamp:
            return
        previous, self._measured_stamp = self._measured_stamp, stamp
        now = time.monotonic()
        self._watchdog.measurement(now, m.is_finite())
        if self.lockstep:
            self._driver_watch.measurement(now)
        else:
            gap = now - self._driver_watch.measured_at
            if self._driver_watch.measurement(now):
                self._resume = f"measurements again after {gap * 1e3:.1f} ms"
            period = self._sample_period
            changed = period.stamp(stamp)
            if changed is True:
                self.get_logger().error(period.describe())
            elif changed is False:
                median = (period.median_s or 0.0) * 1e3
                self._resume = f"the sample period is Ts again ({median:.3g} ms)"
            if period.slow and not self._period_warned:
                self._period_warned = True
                self.get_logger().warning(period.describe())
        if (
            self.lockstep
            and previous >= 0
            and not self._period_warned
            and abs(stamp - previous - self._ts_ns) > 1
        ):
            self._period_warned = True
            self.get_logger().warning(
                f"measurement stamps advance by {(stamp - previous) * 1e-6:g} ms but the "
                f"controller's Ts is {self._ts_ns * 1e-6:g} ms: the plant's step_period "
                "differs from Ts (the control law is tuned for Ts)"
            )

    def _on_reference(self, reference: tuple[int, float]) -> None:
        if self.lockstep:
            self._reference = reference
        else:  # applied from its stamp on (the realtime governor answers step k for step k+1)
            self._references.append(reference)
        self._watchdog.reference(time.monotonic())
        self._try_step(False)

    def _watch_pairing(self) -> None:
        """Count the samples one of whose two messages stayed without a partner (with why)."""
        inputs = self._inputs
        latest = inputs.latest_stamp
        for unpaired in self._pairing.observe(latest, inputs.joints_stamp):
            self._problems.count(unpaired.topic, "unpaired")
            if self._pair_warn.ready(time.monotonic()):
                counts = self._pairing.counts
                self.get_logger().warning(
                    f"{unpaired.topic} stamped {unpaired.stamp_ns * 1e-9:.6f} s never computed: "
                    f"{unpaired.reason}; unpaired so far: "
                    + ", ".join(f"{n} {topic}" for topic, n in counts.items())
                )
        if not self.lockstep:
            self._driver_watch.heard(time.monotonic())
            if latest is not None:
                self._timing.sample(latest)

    def _realtime_reference(self, stamp: int) -> float:
        """Realtime: the newest reference stamped at or before step ``stamp`` [Pa].

        Before the first one: the first measured pressure.
        """
        pending = self._references
        while pending and pending[0][0] <= stamp:
            self._reference = pending.popleft()
        return self._hold_reference if self._reference is None else self._reference[1]

    def _try_step(self, repeated: bool) -> None:
        """Compute the step of the latest measurement once its inputs are complete."""
        self._watch_pairing()
        stamp = self._inputs.stamp
        if stamp is None:
            return
        m = self._inputs.measurement()
        self._take_measurement(stamp, m)
        if not self.controller.initialized:
            refusal = implausibility(m, self.controller.params)
            if refusal is not None:  # never start from a faulty sensor value: wait
                if not self._waiting_warned:
                    self._waiting_warned = True
                    what = "non-finite" if not m.is_finite() else "implausible"
                    self.get_logger().warning(
                        f"{what} measurement at t = {stamp * 1e-9:.3f} s ({refusal}): "
                        f"waiting for a {'finite' if what == 'non-finite' else 'plausible'} "
                        "one to start"
                    )
                return
            self.controller.reset(m)
            self._hold_reference = m.pressure
            self._state_msg = messages.encode_controller_state(stamp, self.controller.state)
            self._state_pub.publish(self._state_msg)
        gate = self._gate
        if gate.replayed(stamp, repeated):
            return
        if self.lockstep:
            held = self._reference
            verdict = lockstep_reference(stamp, None if held is None else held[0], gate.done)
            if held is None or verdict == WAIT:
                if repeated:  # the governor may have missed the state it waits for
                    self._state_pub.publish(self._state_msg)
                return
            if verdict == SKIPPED:
                self._skipped_step(stamp)
            reference = held[1]
        else:
            reference = self._realtime_reference(stamp)
        if self._sample_period.refused:  # realtime: a driver at another rate than Ts
            self._finish_step(stamp, self.controller.safe_output(time.monotonic() - self._sent_at))
            return
        if self._resume is not None and not self._watchdog.safe:
            self.controller.reset(m, reference if math.isfinite(reference) else None)
            if self._resume_info.ready(time.monotonic()):
                self.get_logger().info(f"{self._resume}: control resumes from rest")
            self._resume = None
        if self._watchdog.safe:  # realtime, after stale inputs
            state = self._watchdog.on_step(time.monotonic(), m.is_finite())
            if state is SafeState.HOLD:
                # keep the safe state coming with every measurement (the watchdog sends it
                # when none come): the plant applies only commands newer than the last one
                self._finish_step(
                    stamp, self.controller.safe_output(time.monotonic() - self._sent_at)
                )
                return
            self.controller.reset(m, reference if math.isfinite(reference) else None)
            self.get_logger().info("inputs fresh again: control resumes from rest")
        out = self.update(stamp, m, reference)
        self._loop.tick(time.monotonic())
        self._finish_step(stamp, out)

    def _skipped_step(self, stamp: int) -> None:
        """Lockstep: the plant took a step this controller had not commanded (a foreign command).

        The step of the reference in hand is gone; computing this one with it keeps the loop
        going (the governor waits for this step's controller_state, which only comes from here).
        """
        assert self._reference is not None
        if self._skip_warn.ready(time.monotonic()):
            self.get_logger().warning(
                f"the plant advanced to t = {stamp * 1e-9:.6f} s without this controller's "
                f"command for t = {self._reference[0] * 1e-9:.6f} s (another publisher on "
                f"{topics.ACTUATOR_COMMAND}?): computing t = {stamp * 1e-9:.6f} s with that "
                "step's reference"
            )
        self._problems.count(topics.ACTUATOR_COMMAND, "skipped")

    def _finish_step(self, stamp: int, out: ControllerOutput) -> None:
        """Publish step ``stamp``'s outputs.

        The state for the next step goes first (the governor waits for it), then the command
        and the flows.
        """
        self._sent_at = time.monotonic()
        out = self.checked_command(stamp, out)
        self._state_msg = messages.encode_controller_state(
            stamp + self._ts_ns, self.controller.state
        )
        outputs = [
            (self._state_pub, self._state_msg),
            (self._command_pub, messages.encode_command(stamp, out.u_alpha, out.u_v)),
        ]
        if self._flow_pub.get_subscription_count():  # informational: only for listeners
            outputs.append((self._flow_pub, messages.encode_flow_command(stamp, out)))
        self._gate.send(stamp, outputs)
        if not self.lockstep and stamp == self._measured_stamp:
            self._timing.answer(stamp, self._clock_ns())

    def _driver_check_period(self) -> float:
        """Period [s] of the measurement watchdog's timer: its timeout, 1 Ts to 50 ms.

        The safe state then begins between one and two timeouts after the last measurement;
        a shorter period would cost a loaded machine more than it gains.
        """
        timeout = self._driver_watch.timeout_s
        if timeout <= 0.0:
            return SAFE_REPEAT_S  # off: the timer only idles
        return min(max(timeout, self._driver_watch.period_s), SAFE_REPEAT_S)

    def _on_driver_watchdog(self) -> None:
        """Realtime: the safe state while no complete measurement comes (the driver stopped).

        Also before the first complete one, once a measurement message came: a driver whose
        stamps never pair is never controlled, but its actuators get the safe state.
        """
        now = time.monotonic()
        expired, entered = self._driver_watch.check(now)
        if not expired:
            return
        if entered and self._blackout_warn.ready(now):
            watch = self._driver_watch
            self.get_logger().warning(
                f"no complete measurement (pressure and actuator_state of one stamp) for "
                f"{watch.age_s(now) * 1e3:.1f} ms (measurement timeout "
                f"{watch.timeout_s * 1e3:g} ms): safe state (valve centred, zero pump flow) "
                f"until the driver's measurements come again ({watch.entries} times so far)"
            )
        state = self.controller.state
        reached = state.u_alpha_prev == 0.0 and state.u_v_prev == 0.0
        # towards the safe command at every check; once there, now and then (the driver holds
        # it): a stalled machine is not loaded further by the watchdog
        if entered or not reached or now - self._sent_at >= SAFE_REPEAT_S:
            self._send_safe()

    def _send_safe(self) -> None:
        """Send the safe command, approached at the rate limits since the last command.

        Stamped newer than the last command: the driver applies only newer ones.
        """
        latest = max(self._inputs.latest_stamp or -1, self._gate.done + 1)
        self._finish_step(latest, self.controller.safe_output(time.monotonic() - self._sent_at))

    def _on_watchdog(self) -> None:
        """Realtime: enter (and hold) the safe state when an input went stale.

        Lockstep: simulated time stands still while the loop waits, so there is nothing to
        protect; the node only says that it waits for the governor.
        """
        if not self.controller.initialized:
            return
        now = time.monotonic()
        timeout = self._watchdog.timeout_s
        if self.lockstep:
            stale = self._watchdog.stale(now)
            stamp = self._inputs.stamp
            waiting = stamp is not None and stamp > self._gate.done
            if (
                stamp is not None
                and waiting
                and "pressure_reference" in stale
                and self._stall_warn.ready(now)
            ):
                self.get_logger().warning(
                    f"lockstep loop waiting: no pressure_reference for t = {stamp * 1e-9:.3f} s "
                    f"within {timeout:g} s (is the governor running?)"
                )
            return
        stale, entered = self._watchdog.expire(now)
        if not stale:
            return
        if entered:
            self.get_logger().warning(
                f"no fresh {' and '.join(stale)} within input_timeout = {timeout:g} s: safe "
                "state (valve centred, zero pump flow)"
            )
        # the plant holds the latest command, so the safe one is sent on every check (unless
        # the measurement watchdog sends it already), each stamped newer than the last command
        # (the plant applies only newer ones), approached at the rate limits
        if not self._driver_watch.safe:
            self._send_safe()

    def _sensor_fault_detector(self, node: ControllerNodeParameters) -> SensorFaultDetector | None:
        """The pressure sensor checks of ``node``'s ``sensor_fault_*`` parameters (None: off)."""
        settings = node.sensor_fault_settings()
        if not settings.enabled:
            return None
        return SensorFaultDetector(settings, self.controller.constants)

    def _on_reset_sensor_fault(
        self, _request: Trigger.Request, response: Trigger.Response
    ) -> Trigger.Response:
        """``~/reset_sensor_fault`` (std_srvs/Trigger): release a latched sensor fault.

        Refused (``success`` false, with the reason) when the checks are off or nothing is
        latched.  Otherwise the checks start afresh and the controller starts again from rest
        at the next measurement (observer at the measured pressure, as after a plant restart):
        its state is that of the moment the fault latched.  A sensor still frozen latches again
        as soon as the actuators move without effect.
        """
        detector = self._sensor_faults
        if detector is None:
            response.success = False
            response.message = "the pressure sensor checks are off (sensor_fault_detection false)"
        elif not detector.frozen:
            response.success = False
            response.message = "no latched sensor fault"
        else:
            what = detector.describe()
            why = f"reset by a service call ({what})"
            self._rearm_sensor_checks(self.parameters.config.node, why)
            response.success = True
            response.message = f"reset: {what}"
        return response

    def _rearm_sensor_checks(self, node: ControllerNodeParameters, why: str) -> None:
        """New sensor checks from ``node``'s settings; after a latched fault, start from rest."""
        latched = self._sensor_faults is not None and self._sensor_faults.frozen
        self._sensor_faults = self._sensor_fault_detector(node)
        if latched:
            self.controller.initialized = False
        self.get_logger().info(
            "pressure sensor checks "
            + ("re-armed" if self._sensor_faults is not None else "off")
            + f": {why}"
            + ("; the controller starts again from rest" if latched else "")
        )

    def _apply_parameters(self, config: ControllerConfig, changed: frozenset[str]) -> None:
        self.controller.set_parameters(config.core)
        node = config.node
        if any(name.startswith("sensor_fault_") for name in changed):
            self._rearm_sensor_checks(node, "a sensor_fault_* parameter was set")
        elif self._sensor_faults is not None:
            self._sensor_faults.constants = self.controller.constants
        self._watchdog.timeout_s = node.input_timeout
        for monitor in (self._unanswered, self._late):
            monitor.warn, monitor.error = node.step_warn_fraction, node.step_error_fraction

    # ---------------------------------------------------------------- /diagnostics

    def _setup_diagnostics(self, config: ControllerConfig) -> None:
        self._loop = PeriodMonitor(None if self.lockstep else config.core.Ts)
        node = config.node
        self._unanswered = FractionMonitor(node.step_warn_fraction, node.step_error_fraction)
        self._late = FractionMonitor(node.step_warn_fraction, node.step_error_fraction)
        self._unpaired_seen = 0
        self._restarts = 0
        self.diagnostics = NodeDiagnostics(self, config.node.diagnostic_period)
        self.diagnostics.add("loop", self._diagnose_loop)
        self.diagnostics.add("inputs", self._diagnose_inputs)
        self.diagnostics.add("safe_state", self._diagnose_safe_state)
        self.diagnostics.add("pressure_sensor", self._diagnose_pressure_sensor)

    def _diagnose_loop(self, status: Status) -> None:
        window = self._loop.window(self.diagnostics.window_s)
        status.add("timing_mode", self.parameters.config.node.timing_mode)
        status.add("steps", self._loop.total)
        status.add("time", max(self._gate.done, 0) * 1e-9)
        status.add("rate", window["rate"])
        for key in ("period_mean", "period_jitter_std", "period_max"):
            if key in window:
                status.add(key, window[key])
        if not self.controller.initialized:
            status.summary(Level.OK, "waiting for a finite measurement to start")
            return
        status.summary(Level.OK, f"{window['rate']:.0f} steps/s")
        if self.lockstep:
            return
        timing = self._timing
        self._unanswered.set(timing.unanswered, timing.samples)
        self._late.set(timing.late, timing.samples)
        status.add("samples", timing.samples)
        status.add("unanswered_samples", timing.unanswered)
        status.add("late_answers", timing.late)
        status.add("latency", timing.latency_s)
        period = self._sample_period
        status.add("sample_period_median", period.median_s or math.nan)
        status.add("sample_period_mean", period.mean_s or math.nan)
        status.add("step_warn_fraction", self._unanswered.warn)
        status.add("step_error_fraction", self._unanswered.error)
        for what, monitor in (("unanswered", self._unanswered), ("late", self._late)):
            level, fraction, events, samples = monitor.window()
            status.add(f"{what}_fraction", fraction)
            if level > Level.OK:
                noun = "samples unanswered" if what == "unanswered" else "answered late (> Ts)"
                status.merge_summary(level, f"{fraction:.1%} {noun} ({events} of {samples})")
        if period.slow:
            status.merge_summary(Level.WARN, period.describe())

    def _diagnose_inputs(self, status: Status) -> None:
        now = time.monotonic()
        watchdog = self._watchdog
        status.add("pressure_age", age_s(now, watchdog.measured_at))
        status.add("pressure_reference_age", age_s(now, watchdog.referenced_at))
        status.add("input_timeout", watchdog.timeout_s)
        stale = watchdog.stale(now) if self.controller.initialized else []
        status.add("stale", ", ".join(stale))
        status.add("plant_restarts", self._restarts)
        measured = self._inputs.stamp
        status.add("measurement_age", age_s(now, self._driver_watch.measured_at))
        status.add(
            "measurement_stamp_age",
            math.nan if measured is None or self.lockstep else (self._clock_ns() - measured) * 1e-9,
        )
        pairing = self._pairing
        for topic, n in pairing.counts.items():
            status.add(f"unpaired_{topic}", n)
        status.add("unpaired_reason", pairing.last.reason if pairing.last else "")
        new_unpaired = pairing.total - self._unpaired_seen
        self._unpaired_seen = pairing.total
        if stale and self.lockstep:  # simulated time stands still: nothing to protect
            status.summary(Level.OK, f"lockstep: waiting for {' and '.join(stale)}")
        elif stale:
            status.summary(Level.WARN, f"stale: {', '.join(stale)}")
        else:
            status.summary(Level.OK, "inputs fresh")
        if new_unpaired and pairing.last is not None:
            status.merge_summary(
                Level.WARN,
                f"{new_unpaired} unpaired measurement message(s): {pairing.last.reason}",
            )

    def _diagnose_safe_state(self, status: Status) -> None:
        watch = self._driver_watch
        frozen = self._sensor_faults is not None and self._sensor_faults.frozen
        status.add(
            "active",
            self._watchdog.safe or watch.safe or self._sample_period.refused or frozen,
        )
        status.add("entries", self._watchdog.entries)
        status.add("measurement_timeout", watch.timeout_s)
        status.add("measurement_watchdog_active", watch.safe)
        status.add("measurement_watchdog_entries", watch.entries)
        status.add("longest_measurement_gap", watch.longest_gap_s)
        status.add("sample_period_refused", self._sample_period.refused)
        status.summary(Level.OK, "controlling")
        if self._watchdog.safe:
            status.merge_summary(
                Level.ERROR, "safe state: valve centred, zero pump flow (stale inputs)"
            )
        if watch.safe:
            status.merge_summary(
                Level.ERROR,
                "safe state: valve centred, zero pump flow (no measurement for "
                f"{watch.age_s(time.monotonic()) * 1e3:.0f} ms)",
            )
        if self._sample_period.refused:
            status.merge_summary(Level.ERROR, self._sample_period.describe())
        if frozen:
            status.merge_summary(
                Level.ERROR, "safe state: valve centred, zero pump flow (pressure sensor frozen)"
            )

    def _diagnose_pressure_sensor(self, status: Status) -> None:
        detector = self._sensor_faults
        status.add("checks", detector is not None)
        if detector is None:
            status.summary(Level.OK, "checks off (sensor_fault_detection false)")
            return
        st = detector.status
        status.add("frozen", detector.frozen)
        status.add("frozen_at", math.nan if detector.frozen_at is None else detector.frozen_at)
        status.add("predicted_change", st.predicted_change)
        status.add("measured_change", st.measured_change)
        status.add("load_residual", st.load_residual)
        status.add("load_bound", st.load_bound)
        status.add("load_mismatches", detector.load_mismatches)
        status.summary(Level.OK, "consistent with the model and the load")
        message = detector.describe()
        if detector.frozen and message:
            status.summary(Level.ERROR, message)
        elif message:
            status.summary(Level.WARN, message)


def main(args: list[str] | None = None) -> None:
    """Run the ``pressure_controller`` node."""
    run_node(PressureControllerNode, NODE_NAME, args)


if __name__ == "__main__":
    main()
