"""``reference_governor``: the paper's reference governors (23)-(27) as a ROS 2 node.

It revises the operator's setpoint x_d so that the actuator constraints (24)-(25) are not
violated, with the core's :class:`~hydro_press_control.governor.ReferenceGovernor` in one of the
modes ``smooth`` (the smooth RG (26)-(27)), ``nominal`` (RG (23) behind the 0.17 s filter),
``lowpass`` (the filter alone, the paper's baseline) or ``none``.  ``mode`` can be switched at
run time (``ros2 param set /reference_governor mode nominal``); the switch is bumpless.

Topics

- in: ``pressure_setpoint`` (FluidPressure, gauge Pa, the operator's x_d), ``pressure`` and
  ``actuator_state`` (the plant's state at step k), ``controller_state`` (the controller's state
  for step k: observer, d_hat, allocator filters, previous commands).  The prediction starts
  from these true current states, never from a guess.
- out: ``pressure_reference`` (x_d^rev(k)) and ``governor_status`` (``GOVERNOR_STATUS_NAMES``,
  frame_id = the mode), both stamped t_k.

Timing (``timing_mode``): in ``lockstep`` step k is answered from the measurement and the
controller state stamped t_k, and the controller waits for that answer, as in the offline loop.
In ``realtime`` the controller answers each measurement at once, with the reference it holds,
so a reference computed from step k can only apply from step k+1: the node pairs the
measurement of step k with the controller state stamped t_k (kept by stamp: the state of the
next step may already be there; after steps the plant skipped, the newest one before t_k, the
one the controller answers from), predicts both one period ahead (the controller's step k with
the reference this node gave for it, then the prediction model:
:func:`~hydro_press_control.governor.predict_next_step`), and answers with x_d^rev(k+1),
stamped t_{k+1}; the controller applies the newest reference stamped at or before its step.
Its prediction so starts from the step its reference applies to, as offline; predicting from
step k a reference that first applies at k+1 counts every increment twice (the prediction
charges the step-k command with it, the controller applies it a step later) and made the
realtime governor hold with no feasible reference on every other step of a rise.

Setpoints take effect from their stamp on (a profile sends its samples ahead of time, so a
step's timing does not depend on message latency); stamp 0, a past stamp, or one more than
``max_setpoint_lead`` ahead takes effect at the next step.  A non-finite setpoint is refused, one
outside ``[setpoint_min, setpoint_max]`` is clamped; both are logged (throttled) and never reach
the actuators.  Before the first setpoint the governor holds the first measured pressure; with
``wait_for_setpoint`` (lockstep) it does not answer the first step until a setpoint arrived, so
a run through a profile starts deterministically.

The prediction model is the controller's parameter set: ``controller_parameters_file`` (empty:
the package's ``config/controller.yaml``), section ``pressure_controller``, kept in sync with
the node ``controller_node`` through its latched ``effective_parameters``, which the controller
publishes at start-up and again after every ``ros2 param set`` (so a controller started before
the governor, with its own parameter file, is followed too).  A set is followed only if it
passes the checks of a parameter file (bounded size and depth, one section named for the
controller node, the whole set present and valid) and the topic has no publisher but the
controller node itself.  ``/parameter_events`` is not followed: any participant can publish an
event naming any node.

Hostile input: a message that is not the contract's on any input is dropped, counted and
logged (throttled); stamps more than 1 s ahead (realtime: of the system clock; lockstep: of the
newest accepted stamp) or older than the newest accepted of their input are refused per input
(counted; after ten refusals in a row the stream is followed again).

The initial pressure (held before the first setpoint) is the first *finite* measured pressure:
no step is answered before one arrived.

A stall is never silent: when for ``stall_time`` the reference has not closed 10 % of its
distance to the accepted setpoint, ``governor_status.stalled`` is 1 and the node warns
(throttled to once every 5 s).

An operator's setpoint that cannot be lost: ``ros2 param set /reference_governor setpoint
3.0e6`` is acknowledged (a service call: ``Set parameter successful``), refused with the reason
outside ``[setpoint_min, setpoint_max]``, and takes effect at the next step, as a setpoint
stamped 0 on the topic would; it stays in force until the next one set or received.  The
setpoint the governor follows is ``governor_status/accepted_setpoint`` (so in a recording).

Parameters: the governor set ``GOVERNOR_SPECS`` (``config/governor.yaml``, section
``reference_governor``) and ``timing_mode``, ``controller_parameters_file``,
``controller_node``, ``wait_for_setpoint``, ``max_setpoint_lead``, ``setpoint``.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String

from hydro_press_control import topics
from hydro_press_control.diagnostics import Level, PeriodMonitor, Status, age_s
from hydro_press_control.governor import make_governor, warm_up
from hydro_press_control.loop.prediction_model import PredictionModel, RefusedParametersError
from hydro_press_control.loop.problems import InputProblems, Throttle
from hydro_press_control.loop.setpoints import DuplicateFilter, SetpointSchedule
from hydro_press_control.node_parameters import LOCKSTEP, GovernorNodeParameters
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.configured_node import ConfiguredNode, period_ns
from hydro_press_control.nodes.diagnostics import NodeDiagnostics
from hydro_press_control.nodes.inputs import (
    GatedInput,
    MeasurementInputs,
    MeasurementRouter,
    StepAnswers,
)
from hydro_press_control.nodes.qos import (
    SETPOINT_PUB_QOS,
    SETPOINT_QOS,
    SETPOINT_QOS_OVERRIDES,
    STATE_PUB_QOS,
    STATE_QOS,
    own,
)
from hydro_press_control.nodes.ros_parameters import (
    LATCHED_QOS,
    NodeConfig,
    NodeStartupError,
)
from hydro_press_control.nodes.spinning import run_node
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    ParameterError,
    config_dir,
)
from hydro_press_control.plausibility import implausibility
from hydro_press_control.records import ControllerState, GovernorOutput, Measurement
from hydro_press_control.ros_yaml import parse_node_parameters

NODE_NAME = GovernorParameters.NODE_NAME
#: Wall time [s] the latched setpoint subscription exists after start-up: long enough for a
#: transient-local publisher's history to arrive (discovery takes well under a second), short
#: enough that an operator's volatile publisher never meets an incompatible subscription.
LATCHED_CATCH_UP_S = 5.0
#: The node's validated parameters: the governor set and the node set.
GovernorConfig = NodeConfig[GovernorParameters, GovernorNodeParameters]
#: Realtime: controller states kept by stamp, to pair each measurement with its step's state
#: (one arrives before its measurement, the next one may overtake it).
PAIRED_STATES = 8
#: ``<node>`` + this is the node's latched parameter topic (``topics.EFFECTIVE_PARAMETERS``).
EFFECTIVE_PARAMETERS_SUFFIX = topics.EFFECTIVE_PARAMETERS_SUFFIX


def parse_effective_parameters(text: str, topic: str) -> tuple[str, dict[str, Any]]:
    """``(node name, flat parameters)`` of one node's ROS parameter YAML received on ``topic``.

    The one place where this node reads ROS parameter YAML.

    Raises
    ------
    RefusedParametersError
        If the text is not one node's ``node: ros__parameters: {...}``.
    """
    try:
        return parse_node_parameters(text, topic)
    except ParameterError as err:
        raise RefusedParametersError(str(err)) from err


def load_controller_parameters(path: str) -> ControllerParameters:
    """The prediction model: ``path`` (empty: the package default), section pressure_controller."""
    if not path:
        return ControllerParameters.default()
    return ControllerParameters.from_file(path)


class ReferenceGovernorNode(ConfiguredNode[GovernorParameters, GovernorNodeParameters]):
    """The reference governor (see the module docstring for topics, timing and parameters).

    ``parameter_files`` and the keyword arguments: see
    :class:`~hydro_press_control.nodes.configured_node.ConfiguredNode`.

    Raises
    ------
    NodeStartupError
        If a parameter, parameter file or the controller parameters file is invalid.
    """

    def __init__(self, *, parameter_files: Sequence[Path] = (), **kwargs: Any) -> None:
        super().__init__(
            GovernorParameters,
            GovernorNodeParameters,
            parameter_files=parameter_files,
            validate=self._check_setpoint_parameter,
            **kwargs,
        )
        config = self.parameters.config
        node = config.node
        try:
            model = load_controller_parameters(node.controller_parameters_file)
        except ParameterError as err:
            raise NodeStartupError(
                f"{self.get_fully_qualified_name()}: controller_parameters_file: {err}"
            ) from err
        warm_up()  # compile the prediction kernels now, not in the first step
        self.governor = make_governor(config.core, model)
        self.lockstep = node.timing_mode == LOCKSTEP
        self.setpoints = SetpointSchedule(period_ns(node.max_setpoint_lead))
        self._controller_node = self._resolve(node.controller_node)
        self.model = PredictionModel(model, self._controller_node)
        self._problems = InputProblems(self.get_logger())
        self._inputs = MeasurementInputs(None if self.lockstep else self._clock_ns)
        self._router = MeasurementRouter(
            self._inputs, self._problems, self.lockstep, self._resynchronise, self._try_step
        )
        self._state_input = GatedInput(
            topics.CONTROLLER_STATE,
            messages.decode_controller_state,
            self._problems,
            self._inputs.clock,
        )
        self._controller_state: tuple[int, ControllerState] | None = None
        #: realtime: the controller's latest states by stamp, to pair each with its measurement
        self._states: OrderedDict[int, ControllerState] = OrderedDict()
        self._initial_pressure: float | None = None
        self._gate = StepAnswers()  # the last step answered, what was sent
        self._waiting_logged = False
        self._stall_warn = Throttle(5.0)
        self._warn = Throttle(2.0)

        self._reference_pub = self.create_publisher(
            FluidPressure, topics.PRESSURE_REFERENCE, STATE_PUB_QOS
        )
        self._status_pub = self.create_publisher(JointState, topics.GOVERNOR_STATUS, STATE_PUB_QOS)
        self.create_subscription(
            FluidPressure,
            topics.PRESSURE_SETPOINT,
            self._on_setpoint,
            own(SETPOINT_QOS),
            raw=True,
            qos_overriding_options=SETPOINT_QOS_OVERRIDES,
        )
        # the same topic latched, for LATCHED_CATCH_UP_S after start-up: the setpoints a
        # transient-local publisher (the profile) sent before this node started.  A volatile
        # publisher (ros2 topic pub) cannot match it and would warn of an incompatible QoS for
        # as long as it exists, so it goes once the history had time to arrive.
        self._duplicates = DuplicateFilter()
        self._latched_setpoints: Any = self.create_subscription(
            FluidPressure,
            topics.PRESSURE_SETPOINT,
            self._on_latched_setpoint,
            SETPOINT_PUB_QOS,
            raw=True,
            # no event handlers at all (no incompatible-QoS log of its own): a subscription
            # with one cannot be destroyed under a running EventsExecutor
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False),
        )
        self._catch_up_timer = self.create_timer(
            LATCHED_CATCH_UP_S, self._end_catch_up, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self._router.subscribe(self)
        self._state_input.subscribe(self, JointState, STATE_QOS, self._on_controller_state)
        self.create_subscription(
            String,
            self._controller_node + EFFECTIVE_PARAMETERS_SUFFIX,
            self._on_effective_parameters,
            LATCHED_QOS,
            raw=True,
        )
        self._setup_diagnostics(config)
        if node.setpoint >= 0.0:
            self._take_parameter_setpoint(node.setpoint)
        self.get_logger().info(
            f"mode {self.governor.mode}, {node.timing_mode}, prediction model from "
            f"{node.controller_parameters_file or config_dir() / 'controller.yaml'}, "
            f"following {self._controller_node}"
        )

    def _resolve(self, name: str) -> str:
        if name.startswith("/"):
            return name
        namespace = self.get_namespace().rstrip("/")
        return f"{namespace}/{name}"

    # ---------------------------------------------------------------- per-step work (no ROS)

    def update(
        self,
        stamp_ns: int,
        setpoint: float,
        measurement: Measurement,
        controller_state: ControllerState,
    ) -> GovernorOutput:
        """One governor step at ``stamp_ns``: the revised reference for ``setpoint`` [Pa]."""
        out = self.governor.step(setpoint, measurement, controller_state)
        if out.setpoint_rejected:
            self._refuse_setpoint(setpoint)
        elif out.setpoint_clamped and self._warn.ready(time.monotonic()):
            p = self.governor.params
            self.get_logger().warning(
                f"setpoint {setpoint!r} Pa at t = {stamp_ns * 1e-9:.3f} s is outside "
                f"[{p.setpoint_min:g}, {p.setpoint_max:g}] Pa: clamped"
            )
        if out.stalled and self._stall_warn.ready(time.monotonic()):
            self.get_logger().warning(
                f"stalled at t = {stamp_ns * 1e-9:.3f} s: the reference "
                f"({out.reference:.6g} Pa) has not moved towards the setpoint for more than "
                f"{self.governor.params.stall_time:g} s (alpha_k = {out.alpha:g}, holding "
                f"{'infeasible' if out.hold_infeasible else 'feasible'})"
            )
        return out

    def _refuse_setpoint(self, value: float) -> None:
        """Log (throttled) that a non-finite setpoint is not used."""
        if self._warn.ready(time.monotonic()):
            self.get_logger().warning(
                f"setpoint {value!r} refused: not finite; the last valid setpoint stays"
            )

    # ---------------------------------------------------------------- ROS wiring

    def _clock_ns(self) -> int:
        """The node's clock [ns] (realtime: system time, which the plant's stamps follow)."""
        return self.get_clock().now().nanoseconds

    def _on_setpoint(self, data: bytes, source: str = "volatile") -> None:
        try:
            stamp, value = messages.decode_pressure(data)
        except messages.MessageError as err:
            self._problems.malformed(topics.PRESSURE_SETPOINT, err)
            return
        if not self._duplicates.accept((stamp, value), source):
            return  # the copy the other setpoint subscription delivered too
        self._setpoint_at = time.monotonic()
        if not math.isfinite(value):
            self._refuse_setpoint(value)
            return
        self.setpoints.add(stamp, value, self._now_ns())

    def _check_setpoint_parameter(self, config: GovernorConfig) -> None:
        """Refuse a ``setpoint`` parameter outside the governor's setpoint range.

        Only a new value is checked (the range may be changed later without touching it).
        """
        value = config.node.setpoint
        previous = getattr(self, "parameters", None)
        if value < 0.0 or (previous is not None and previous.config.node.setpoint == value):
            return
        p = config.core
        if not p.setpoint_min <= value <= p.setpoint_max:
            raise ParameterError(
                f"setpoint = {value!r} Pa is outside the governor's setpoint range "
                f"[setpoint_min, setpoint_max] = [{p.setpoint_min:g}, {p.setpoint_max:g}] Pa: "
                "refused (the setpoint in force stays)"
            )

    def _take_parameter_setpoint(self, value: float) -> None:
        """The ``setpoint`` parameter: x_d from the next step on (stamp 0 on the schedule)."""
        self._setpoint_at = time.monotonic()
        self.setpoints.add(0, value, self._now_ns())
        self.get_logger().info(
            f"setpoint {value:g} Pa ({value / 1e5:g} bar) from the setpoint parameter: "
            "in force from the next step"
        )

    def _end_catch_up(self) -> None:
        """Drop the latched setpoint subscription: the history it was for has come."""
        self._catch_up_timer.cancel()
        self.destroy_timer(self._catch_up_timer)
        if self._latched_setpoints is not None:
            self.destroy_subscription(self._latched_setpoints)
            self._latched_setpoints = None

    def _on_latched_setpoint(self, data: bytes) -> None:
        self._on_setpoint(data, "latched")

    def _now_ns(self) -> int | None:
        """The current step's stamp, the latest measurement's.

        Before any measurement: None in lockstep (the setpoint waits for the first step: a
        governor started in the middle of a run may get latched setpoints first), the system
        clock in realtime (close to the realtime plant's stamps, epoch + k Ts).
        """
        latest = self._inputs.latest_stamp
        if latest is not None:
            return latest
        return None if self.lockstep else self.get_clock().now().nanoseconds

    def _resynchronise(self) -> None:
        """Lockstep: the plant's time went back (it restarted): start again as a fresh node.

        The prediction model, the mode and the setpoint waiting for the next step stay; the
        governor holds the setpoint in force (or, before any, the measured pressure) until a
        new one arrives.  With ``wait_for_setpoint`` it waits for a setpoint again, as at
        start-up (the profile restarts with the plant's clock).
        """
        old = self._inputs.latest_stamp or 0
        self._inputs.rewind()
        self._state_input.gate.forget()  # the controller restarted its stamps with the plant
        new = self._inputs.latest_stamp or 0
        self._restarts += 1
        kept = self.setpoints.restart()
        if kept is not None and not self.parameters.config.node.wait_for_setpoint:
            self.setpoints.current = kept
        self._controller_state = None
        self._states.clear()
        self._initial_pressure = None
        self._gate.reset()
        self._waiting_logged = False
        self.get_logger().warning(
            f"pressure stamps went back from t = {old * 1e-9:.3f} s to t = {new * 1e-9:.3f} s "
            "(the plant restarted): resynchronised, starting again from this step"
            + (
                f", holding the setpoint {kept / 1e5:g} bar"
                if kept is not None and self.setpoints.current is not None
                else ""
            )
        )

    def _on_controller_state(self, state: tuple[int, ControllerState]) -> None:
        self._controller_state = state
        if not self.lockstep:
            self._states[state[0]] = state[1]
            while len(self._states) > PAIRED_STATES:
                self._states.popitem(last=False)
        self._controller_state_at = time.monotonic()
        self._try_step(False)

    def _try_step(self, repeated: bool) -> None:
        """Answer the latest measurement's step once its inputs are complete."""
        stamp = self._inputs.stamp
        if stamp is None or self._controller_state is None:
            return
        gate = self._gate
        if gate.replayed(stamp, repeated):
            return
        state_stamp, state = self._controller_state
        if self.lockstep and state_stamp <= gate.done:
            return  # the controller's state for this step has not come yet
        if not self.lockstep:
            paired = self._paired_state(stamp)
            if paired is None:
                return  # the controller's state of this step has not come (yet)
            state = paired
        if self._initial_pressure is None:
            if implausibility(self._inputs.measurement(), self.controller_parameters):
                return  # never start holding a faulty sensor value: wait for a plausible one
            # held until a setpoint comes: the measured pressure, within the setpoint range
            self._initial_pressure = self.governor.params.clamp_setpoint(self._inputs.pressure)
            self.governor.reset(self._initial_pressure)
        measurement = self._inputs.measurement()
        target = stamp
        if not self.lockstep:
            # the controller answers step k with the reference it holds (the one this node gave
            # for step k): this answer is for step k+1, predicted from the true state of step k
            measurement, state = self.governor.predict_next_step(measurement, state)
            target = stamp + period_ns(self.controller_parameters.Ts)
        self.setpoints.start(stamp)
        setpoint = self.setpoints.at(target)
        if setpoint is None:
            if self.lockstep and self.parameters.config.node.wait_for_setpoint:
                if not self._waiting_logged:
                    self._waiting_logged = True
                    self.get_logger().info("waiting for the first setpoint")
                return
            setpoint = self._initial_pressure
        out = self.update(target, setpoint, measurement, state)
        self._note_output(setpoint, out)
        outputs = [(self._reference_pub, messages.encode_pressure(target, out.reference))]
        if self._status_pub.get_subscription_count():  # informational: only for listeners
            outputs.append(
                (self._status_pub, messages.encode_governor_status(target, self.governor.mode, out))
            )
        gate.send(stamp, outputs)

    def _paired_state(self, stamp: int) -> ControllerState | None:
        """Realtime: the controller state the controller answers measurement ``stamp`` from.

        The newest state stamped at or before ``stamp``: t_k's own when the controller keeps
        up (it comes a period before its measurement), an older one after steps the plant
        skipped or the controller did not answer (it answers from the newest state it has);
        None before any (the step is answered when one comes).
        """
        for state_stamp in reversed(self._states):
            if state_stamp <= stamp:
                return self._states[state_stamp]
        return None

    def _on_effective_parameters(self, data: bytes) -> None:
        """Follow the controller's latched parameter set (also one published before we started).

        Only a whole, valid set for the controller node, on a topic that no other node
        publishes on, is followed.
        """
        topic = self._controller_node + EFFECTIVE_PARAMETERS_SUFFIX
        try:
            node, values = parse_effective_parameters(messages.decode_string(data), topic)
            publishers = [
                f"{info.node_namespace.rstrip('/')}/{info.node_name}"
                for info in self.get_publishers_info_by_topic(topic)
            ]
            self.model.check(topic, node, values, publishers)
        except (RefusedParametersError, messages.MessageError) as err:
            self._problems.report(topic, "refused", f"{topic} not followed: {err}")
            return
        try:
            differing = self.model.follow(values)
        except ParameterError as err:
            self.get_logger().warning(
                f"{self._controller_node} parameters from {topic} not followed: {err}"
            )
            return
        if differing:
            updated = self.model.parameters
            self.governor.set_parameters(controller_params=updated)
            self.get_logger().info(
                f"prediction model follows {self._controller_node} (from {topic}): "
                + ", ".join(f"{n} = {getattr(updated, n)!r}" for n in differing)
            )

    @property
    def controller_parameters(self) -> ControllerParameters:
        """The prediction model's controller parameters in force."""
        return self.model.parameters

    # ---------------------------------------------------------------- /diagnostics

    def _setup_diagnostics(self, config: GovernorConfig) -> None:
        self._loop = PeriodMonitor()
        self._last_output: tuple[float, GovernorOutput] | None = None
        self._infeasible = [0, 0]  # holds: total, in this window
        self._foreseen = [0, 0]
        self._iterations_max = 0
        self._compute_max = 0.0
        self._setpoint_at = -math.inf
        self._restarts = 0
        self._controller_state_at = -math.inf
        self.diagnostics = NodeDiagnostics(self, config.node.diagnostic_period)
        self.diagnostics.add("loop", self._diagnose_loop)
        self.diagnostics.add("inputs", self._diagnose_inputs)
        self.diagnostics.add("governor", self._diagnose_governor)

    def _note_output(self, setpoint: float, out: GovernorOutput) -> None:
        self._loop.tick(time.monotonic())
        self._last_output = (setpoint, out)
        if out.hold_infeasible:
            self._infeasible[0] += 1
            self._infeasible[1] += 1
        if out.violation_foreseen:
            self._foreseen[0] += 1
            self._foreseen[1] += 1
        self._iterations_max = max(self._iterations_max, out.iterations)
        self._compute_max = max(self._compute_max, out.compute_time)

    def _diagnose_loop(self, status: Status) -> None:
        window = self._loop.window(self.diagnostics.window_s)
        status.add("timing_mode", self.parameters.config.node.timing_mode)
        status.add("steps", self._loop.total)
        status.add("time", max(self._gate.done, 0) * 1e-9)
        status.add("rate", window["rate"])
        for key in ("period_mean", "period_jitter_std", "period_max"):
            if key in window:
                status.add(key, window[key])
        if self._waiting_logged and self._gate.done < 0:
            status.summary(Level.OK, "waiting for the first setpoint")
        elif self._gate.done < 0:
            status.summary(Level.OK, "waiting for pressure, actuator_state and controller_state")
        else:
            status.summary(Level.OK, f"{window['rate']:.0f} steps/s")

    def _diagnose_inputs(self, status: Status) -> None:
        now = time.monotonic()
        status.add("pressure_age", age_s(now, self._router.pressure_at))
        status.add("controller_state_age", age_s(now, self._controller_state_at))
        status.add("setpoint_age", age_s(now, self._setpoint_at))
        status.add("plant_restarts", self._restarts)
        if self._restarts:
            status.summary(
                Level.WARN, f"the plant restarted {self._restarts} time(s): resynchronised"
            )
        else:
            status.summary(Level.OK, "")

    def _diagnose_governor(self, status: Status) -> None:
        status.add("mode", self.governor.mode)
        p = self.governor.params
        status.add("setpoint_min", p.setpoint_min)
        status.add("setpoint_max", p.setpoint_max)
        status.add("infeasible_holds", self._infeasible[0])
        status.add("infeasible_holds_window", self._infeasible[1])
        status.add("violations_foreseen_window", self._foreseen[1])
        status.add("iterations_max", self._iterations_max)
        status.add("compute_time_max", self._compute_max)
        window_holds = self._infeasible[1]
        self._infeasible[1] = self._foreseen[1] = 0
        self._iterations_max, self._compute_max = 0, 0.0
        if self._last_output is None:
            status.add("stalled", False)
            status.summary(Level.OK, "no step yet")
            return
        setpoint, out = self._last_output
        stalled = bool(getattr(out, "stalled", False))
        status.add("setpoint", setpoint)
        status.add("filtered_setpoint", out.filtered_setpoint)
        status.add("reference", out.reference)
        status.add("alpha", out.alpha)
        status.add("stalled", stalled)
        if stalled:
            status.summary(
                Level.WARN,
                f"reference stalled at {out.reference / 1e5:.3g} bar, "
                f"setpoint {setpoint / 1e5:.3g} bar",
            )
        elif window_holds:
            status.summary(Level.WARN, f"{window_holds} step(s) holding with no feasible reference")
        else:
            status.summary(Level.OK, f"alpha = {out.alpha:.3g}")

    def _apply_parameters(self, config: GovernorConfig, changed: frozenset[str]) -> None:
        previous = self.governor.mode
        self.governor.set_parameters(params=config.core)
        self.setpoints.max_lead_ns = period_ns(config.node.max_setpoint_lead)
        if "setpoint" in changed and config.node.setpoint >= 0.0:
            self._take_parameter_setpoint(config.node.setpoint)
        if self.governor.mode != previous:
            self.get_logger().info(f"mode {previous} -> {self.governor.mode} (bumpless)")


def main(args: list[str] | None = None) -> None:
    """Run the ``reference_governor`` node."""
    run_node(ReferenceGovernorNode, NODE_NAME, args)


if __name__ == "__main__":
    main()
