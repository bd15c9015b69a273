"""Shared glue of the nodes: measurement inputs and their routing, executor, spinning.

Timing modes (``topics`` documents the stamps):

- ``lockstep``: the plant is the time source.  Every message of step ``k`` carries the stamp
  ``t_k`` of that step; a node computes step ``k`` once it holds all its inputs of step ``k``
  and only once: a repeated input (the plant re-publishes a step that got no command, e.g.
  while the other nodes are still being discovered) makes it re-publish what it already
  computed, so repetitions never change the result and the run is deterministic.
- ``realtime``: the plant steps on the wall clock; the controller and governor compute on each
  new measurement with the latest of their other inputs (zero-order hold).
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, Generic, TypeVar

import rclpy
from rclpy.context import Context
from rclpy.exceptions import NameValidationException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.loop.problems import InputProblems
from hydro_press_control.loop.scheduling import SchedulingRequest, apply_scheduling
from hydro_press_control.loop.step_gate import StepGate
from hydro_press_control.node_parameters import RealtimeNodeParameters
from hydro_press_control.nodes import messages, shutdown
from hydro_press_control.nodes.qos import (  # the profiles the nodes import from here
    CLOCK_QOS as CLOCK_QOS,
)
from hydro_press_control.nodes.qos import DRIVER_QOS_OVERRIDES as DRIVER_QOS_OVERRIDES
from hydro_press_control.nodes.qos import SETPOINT_PUB_QOS as SETPOINT_PUB_QOS
from hydro_press_control.nodes.qos import SETPOINT_QOS as SETPOINT_QOS
from hydro_press_control.nodes.qos import SETPOINT_QOS_OVERRIDES as SETPOINT_QOS_OVERRIDES
from hydro_press_control.nodes.qos import STATE_PUB_QOS as STATE_PUB_QOS
from hydro_press_control.nodes.qos import STATE_QOS as STATE_QOS
from hydro_press_control.nodes.qos import own as own
from hydro_press_control.nodes.ros_parameters import (
    DeclaredParameters,
    NodeConfig,
    NodeStartupError,
    check_yaml_syntax,
    parameter_files_in,
)
from hydro_press_control.nodes.usage import exit_if_help
from hydro_press_control.parameters import TIMING_MODES, ParameterError, ParameterSet
from hydro_press_control.records import Measurement
from hydro_press_control.stamp_gate import FUTURE, PAST, REPEAT, StampGate

LOCKSTEP, REALTIME = TIMING_MODES

CoreT = TypeVar("CoreT", bound=ParameterSet)
OwnT = TypeVar("OwnT", bound=ParameterSet)

#: A decoded message whose first field is its stamp [ns].
StampedT = TypeVar("StampedT", bound=tuple[Any, ...])

NS_PER_S = 1_000_000_000

#: Every node of the package reads and writes its own stack's clock: ``/clock`` is remapped to
#: the relative ``clock`` (``/clock`` in the root namespace, ``/press1/clock`` under
#: ``__ns:=/press1``), so that presses in different namespaces of one domain never follow each
#: other's simulated time.  A remap of ``/clock`` given on the command line wins.
CLOCK_REMAP = "/clock:=clock"
_CLOCK_RULE = re.compile(r"^(?:[^:=]+:)?(?:rostopic://)?/?clock:=")


def _remaps_clock(args: Iterable[str]) -> bool:
    return any(_CLOCK_RULE.match(arg) for arg in args)


def stack_clock(kwargs: dict[str, Any]) -> dict[str, Any]:
    """``Node`` keyword arguments with the node-local remap :data:`CLOCK_REMAP` added.

    Not added when the node's ``cli_args`` or the process's command line remap ``/clock``
    already (the user's rule then applies).
    """
    cli = list(kwargs.get("cli_args") or [])
    if _remaps_clock(cli) or _remaps_clock(sys.argv):
        return kwargs
    return {**kwargs, "cli_args": [*cli, "--ros-args", "-r", CLOCK_REMAP]}


class ConfiguredNode(Node, Generic[CoreT, OwnT]):
    """A node of the package: its stack's clock and its declared, validated parameters.

    Named after the core set's ``NODE_NAME``; ``/clock`` remapped by :func:`stack_clock`;
    :attr:`parameters` declares the core set and the node set in one
    :class:`~hydro_press_control.nodes.ros_parameters.DeclaredParameters`, and an accepted
    ``ros2 param set`` calls :meth:`_apply_parameters`.

    Parameters
    ----------
    core : type of ParameterSet
        The core set (``PlantParameters``, ...); a parameter file for the node gives all of it.
    own : type of ParameterSet
        The node set (``hydro_press_control.node_parameters``).
    parameter_files : sequence of path
        The ``--params-file`` files of the command line (unknown keys refused); files in
        ``cli_args`` are found by the node itself.
    validate : callable, optional
        ``validate(config)``: further checks of a candidate configuration.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``cli_args``, ``parameter_overrides``).

    Raises
    ------
    NodeStartupError
        If a parameter or parameter file is invalid.
    """

    def __init__(
        self,
        core: type[CoreT],
        own: type[OwnT],
        *,
        parameter_files: Sequence[Path] = (),
        validate: Callable[[NodeConfig[CoreT, OwnT]], None] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(core.NODE_NAME, **stack_clock(kwargs))
        files = [*parameter_files, *parameter_files_in(kwargs.get("cli_args") or [])]
        self.parameters = DeclaredParameters(
            self, core, own, self._apply_parameters, validate=validate, parameter_files=files
        )
        node = self.parameters.config.node
        if isinstance(node, RealtimeNodeParameters):
            self._apply_scheduling(SchedulingRequest.of(node))

    def _apply_scheduling(self, request: SchedulingRequest) -> None:
        """Real-time scheduling of this process (``thread_priority``, ...): log what took.

        What the system refuses is a warning, and the process keeps normal scheduling for it.
        """
        if request.empty:
            return
        result = apply_scheduling(request)
        logger = self.get_logger()
        for line in result.applied:
            logger.info(f"real-time scheduling: {line}")
        for line in result.refused:
            logger.warning(f"real-time scheduling: {line}")

    def _apply_parameters(self, config: NodeConfig[CoreT, OwnT], changed: frozenset[str]) -> None:
        """Take an accepted parameter change (``changed``: the names that changed)."""


def period_ns(period_s: float) -> int:
    """A period [s] in integer nanoseconds."""
    return round(period_s * NS_PER_S)


class MeasurementInputs:
    """The plant's latest ``pressure`` and ``actuator_state``, one measurement once stamps match.

    Each input passes a :class:`~hydro_press_control.stamp_gate.StampGate`: a message older
    than the newest of its kind is dropped (an out-of-date step overtaken by a newer one), one
    stamped more than a second ahead of ``clock`` (realtime: the node's clock; lockstep: the
    newest accepted stamp) too; :attr:`refusal` says why.

    Parameters
    ----------
    clock : callable, optional
        Returns the node's clock [ns] the stamps follow (realtime); None in lockstep.

    A pressure and an actuator state of one step older than the newest (refused as past)
    are kept aside: in lockstep both mean that the plant restarted (its time starts again), see
    :attr:`rewound` and :meth:`rewind`.
    """

    def __init__(self, clock: Callable[[], int] | None = None) -> None:
        self._pressure: tuple[int, float] | None = None
        self._joints: tuple[int, tuple[float, ...], tuple[float, ...]] | None = None
        self._older_pressure: tuple[int, float] | None = None
        self._older_joints: tuple[int, tuple[float, ...], tuple[float, ...]] | None = None
        self._measurement: Measurement | None = None  # of the latest pressure and joints
        #: The clock the stamps follow (None in lockstep), for the node's other inputs too.
        self.clock = clock
        self.pressure_gate = StampGate(topics.PRESSURE)
        self.joints_gate = StampGate(topics.ACTUATOR_STATE)
        #: Why the latest refused message was refused.
        self.refusal = ""

    def _admit(self, gate: StampGate, stamp: int) -> str:
        clock = None if self.clock is None else self.clock()
        verdict = gate.admit(stamp, clock)
        if verdict in (FUTURE, PAST):
            self.refusal = gate.describe(stamp, verdict, clock)
        return verdict

    def put_pressure(self, data: bytes) -> bool | None:
        """Take a ``pressure`` message: None if refused, else whether it repeats the stamp.

        Raises
        ------
        messages.MessageError
            If the message is not a FluidPressure (nothing is stored).
        """
        stamp, value = messages.decode_pressure(data)
        verdict = self._admit(self.pressure_gate, stamp)
        if verdict in (FUTURE, PAST):
            if verdict == PAST:
                self._older_pressure = (stamp, value)
            return None
        self._pressure, self._measurement = (stamp, value), None
        return verdict == REPEAT

    @property
    def rewound(self) -> int | None:
        """Stamp of a whole older step (pressure and actuator state) refused as past, else None.

        A single old-stamped message (hostile, or late) does not count: a restarted plant
        publishes both of its step.
        """
        p, j = self._older_pressure, self._older_joints
        return p[0] if p is not None and j is not None and p[0] == j[0] else None

    def rewind(self) -> None:
        """Start again from the older step kept aside (the plant's time went back)."""
        assert self._older_pressure is not None and self._older_joints is not None
        self._pressure, self._older_pressure = self._older_pressure, None
        self._joints, self._older_joints = self._older_joints, None
        self._measurement = None
        self.pressure_gate.latest = self._pressure[0]
        self.joints_gate.latest = self._joints[0]

    def put_joints(self, data: bytes) -> bool:
        """Take an ``actuator_state`` message; False if refused.

        Raises
        ------
        messages.MessageError
            If the message lacks a joint or is not a JointState (nothing is stored).
        """
        stamp, position, velocity = messages.decode_actuator_state(data)
        verdict = self._admit(self.joints_gate, stamp)
        if verdict in (FUTURE, PAST):
            if verdict == PAST:
                self._older_joints = (stamp, position, velocity)
            return False
        self._joints, self._measurement = (stamp, position, velocity), None
        return True

    @property
    def stamp(self) -> int | None:
        """Stamp of the latest complete measurement, None while the two do not match."""
        if self._pressure is None or self._joints is None or self._joints[0] != self._pressure[0]:
            return None
        return self._pressure[0]

    @property
    def latest_stamp(self) -> int | None:
        """Stamp of the latest pressure (complete or not)."""
        return None if self._pressure is None else self._pressure[0]

    @property
    def joints_stamp(self) -> int | None:
        """Stamp of the latest actuator state (complete or not)."""
        return None if self._joints is None else self._joints[0]

    @property
    def pressure(self) -> float:
        """The latest pressure [Pa]."""
        assert self._pressure is not None
        return self._pressure[1]

    def measurement(self) -> Measurement:
        """The latest complete measurement (check :attr:`stamp` first), built once per input."""
        if self._measurement is None:
            assert self._pressure is not None and self._joints is not None
            self._measurement = messages.measurement_from(
                self._pressure[1], self._joints[1], self._joints[2]
            )
        return self._measurement


#: What a node publishes for one step: (publisher, serialised message) pairs, in order.
Outputs = tuple[tuple[Publisher, bytes], ...]


class StepAnswers(StepGate[Outputs]):
    """A node's :class:`~hydro_press_control.loop.step_gate.StepGate` that also publishes.

    Compute once per stamp, replay on repeat: :meth:`replayed` says whether a step was answered
    already (and sends a repeated step's outputs again), :meth:`send` publishes a new step's
    outputs and keeps them for a repeat.
    """

    def replayed(self, stamp_ns: int, repeated: bool) -> bool:
        """Whether step ``stamp_ns`` (or a later one) was answered; a repeat is sent again."""
        if not self.answered(stamp_ns):
            return False
        replay = self.replay(stamp_ns, repeated)
        if replay is not None:
            for publisher, data in replay:  # the plant repeats a step: repeat the answer
                publisher.publish(data)
        return True

    def send(self, stamp_ns: int, outputs: Iterable[tuple[Publisher, bytes]]) -> None:
        """Publish step ``stamp_ns``'s ``outputs`` in order and keep them for a repeat."""
        recorded = tuple(outputs)
        self.record(stamp_ns, recorded)
        for publisher, data in recorded:
            publisher.publish(data)


class GatedInput(Generic[StampedT]):
    """One stamped input of a node besides the measurements: decode, check the stamp, report.

    The controller's ``pressure_reference`` and the governor's ``controller_state``: a
    malformed message or one whose stamp its :class:`~hydro_press_control.stamp_gate.StampGate`
    refuses is counted and logged by ``problems`` and :meth:`take` returns None; else the
    decoded message, whose first field is its stamp [ns].

    Parameters
    ----------
    topic : str
        The input's topic (for the gate and the problem reports).
    decode : callable
        ``decode(data)``: the message, or :class:`messages.MessageError`.
    problems : InputProblems
        Where dropped messages are counted and logged.
    clock : callable, optional
        Returns the node's clock [ns] the stamps follow (realtime); None in lockstep.
    """

    def __init__(
        self,
        topic: str,
        decode: Callable[[bytes], StampedT],
        problems: InputProblems,
        clock: Callable[[], int] | None = None,
    ) -> None:
        self.topic = topic
        self.gate = StampGate(topic)
        self._decode = decode
        self._problems = problems
        self._clock = clock

    def subscribe(
        self,
        node: Node,
        msgtype: type,
        qos: QoSProfile,
        on_message: Callable[[StampedT], None],
    ) -> None:
        """Subscribe ``node`` to the input (raw): each message :meth:`take` admits goes on."""

        def receive(data: bytes) -> None:
            message = self.take(data)
            if message is not None:
                on_message(message)

        node.create_subscription(msgtype, self.topic, receive, qos, raw=True)

    def take(self, data: bytes) -> StampedT | None:
        """The decoded message if it is well formed and its stamp admitted, else None."""
        try:
            message = self._decode(data)
        except messages.MessageError as err:
            self._problems.malformed(self.topic, err)
            return None
        clock = None if self._clock is None else self._clock()
        stamp = message[0]
        verdict = self.gate.admit(stamp, clock)
        if verdict in (FUTURE, PAST):
            self._problems.report(self.topic, "stamp", self.gate.describe(stamp, verdict, clock))
            return None
        return message


class MeasurementRouter:
    """Routes the plant's ``pressure`` and ``actuator_state`` into a node's step.

    The one callback pair of the controller and the governor: decode into
    :class:`MeasurementInputs` (a malformed message or a refused stamp is reported), resynchronise
    when the plant's time went back (lockstep: a restarted plant), then try the step.

    Parameters
    ----------
    inputs : MeasurementInputs
        Where the measurements go.
    problems : InputProblems
        Where dropped messages are counted and logged.
    lockstep : bool
        Lockstep timing (only then does a time that went back mean a restarted plant).
    resynchronise : callable
        ``resynchronise()``: start again from the older step kept aside.
    step : callable
        ``step(repeated)``: compute (or repeat) the step of the latest measurement.

    Attributes
    ----------
    pressure_at : float
        Monotonic arrival time [s] of the latest ``pressure`` message (any).
    """

    def __init__(
        self,
        inputs: MeasurementInputs,
        problems: InputProblems,
        lockstep: bool,
        resynchronise: Callable[[], None],
        step: Callable[[bool], None],
    ) -> None:
        self._inputs = inputs
        self._problems = problems
        self._lockstep = lockstep
        self._resynchronise = resynchronise
        self._step = step
        self.pressure_at = -math.inf

    def subscribe(self, node: Node) -> None:
        """Subscribe ``node`` to ``pressure`` and ``actuator_state`` through this router.

        Raw (CDR) subscriptions with the state QoS, whose policies a hardware driver may need
        to change are overridable (``qos_overriding_options``).
        """
        for msgtype, topic, callback in (
            (FluidPressure, topics.PRESSURE, self.on_pressure),
            (JointState, topics.ACTUATOR_STATE, self.on_joints),
        ):
            node.create_subscription(
                msgtype,
                topic,
                callback,
                own(STATE_QOS),
                raw=True,
                qos_overriding_options=DRIVER_QOS_OVERRIDES,
            )

    def on_pressure(self, data: bytes) -> None:
        """A ``pressure`` message: decode, check its stamp, step (or repeat the step)."""
        self.pressure_at = time.monotonic()
        inputs = self._inputs
        try:
            repeated = inputs.put_pressure(data)
        except messages.MessageError as err:
            self._problems.malformed(topics.PRESSURE, err)
            return
        if repeated is None and self._lockstep and inputs.rewound is not None:
            self._resynchronise()
            repeated = False
        if repeated is None:
            self._problems.report(topics.PRESSURE, "stamp", inputs.refusal)
            return
        self._step(repeated)

    def on_joints(self, data: bytes) -> None:
        """An ``actuator_state`` message: decode, check its stamp, step."""
        inputs = self._inputs
        try:
            fresh = inputs.put_joints(data)
        except messages.MessageError as err:
            self._problems.malformed(topics.ACTUATOR_STATE, err)
            return
        if not fresh and self._lockstep and inputs.rewound is not None:
            self._resynchronise()  # the restarted plant's state came after its pressure
            fresh = True
        if not fresh:
            self._problems.report(topics.ACTUATOR_STATE, "stamp", inputs.refusal)
            return
        self._step(False)


#: Environment variable choosing the nodes' executor: ``events`` (default) or ``single``.
EXECUTOR_ENV = "HYDRO_PRESS_EXECUTOR"


def make_executor(context: Context | None = None) -> Executor:
    """The executor of the nodes: rclpy's EventsExecutor, or ``HYDRO_PRESS_EXECUTOR=single``.

    The EventsExecutor runs the lockstep loop 3 times faster than the SingleThreadedExecutor
    as three processes and more than 10 times faster in one (see docs/nodes.md); timers,
    parameter services and ``use_sim_time`` work with it in Jazzy.  It is still marked
    experimental, hence the way back.
    """
    choice = os.environ.get(EXECUTOR_ENV, "events")
    if choice == "single":
        return SingleThreadedExecutor(context=context)
    if choice != "events":
        raise ValueError(f"{EXECUTOR_ENV}={choice!r}: choose 'events' or 'single'")
    try:
        sys.stderr.fileno()
    except (AttributeError, ValueError, io.UnsupportedOperation):
        # EventsExecutor enables faulthandler on sys.stderr, which then needs a file descriptor
        # (not so under pytest's capsys or in a notebook): give it the process's stderr
        with contextlib.redirect_stderr(sys.__stderr__):
            return EventsExecutor(context=context)
    return EventsExecutor(context=context)


class StopRequest:
    """A stop asked for from a signal handler, carried out by the executor between callbacks.

    :meth:`request` completes :attr:`future`, on which :func:`spin` waits.  A Python signal
    handler runs in the main thread between two bytecodes, possibly while that thread holds a
    lock of rclpy's (``Future.add_done_callback``, which every executor slice calls, holds the
    future's lock; ``create_task`` the executor's): completing the future right there would wait
    for that lock forever.  So :meth:`request` only notes the signal and hands the completion
    to a short-lived thread, which takes the locks once the handler has returned; the executor
    wakes and stops between callbacks, and the context stays valid until the node has been
    destroyed (see ``nodes.shutdown``).  (Jazzy's EventsExecutor supports no guard conditions.)

    Parameters
    ----------
    future : Future, optional
        The future to complete (default: a new one).
    """

    def __init__(self, future: Future | None = None) -> None:
        self.future = future if future is not None else Future()
        self.signal: int | None = None
        self._forwarded: list[Future] = []

    def request(self, signum: int = 0) -> None:
        """Ask for the stop; callable from a signal handler.

        The futures complete soon after, in a thread of their own (see the class).
        """
        self.signal = signum
        threading.Thread(target=self._complete, args=(signum,), daemon=True).start()

    def _complete(self, signum: int) -> None:
        for future in (self.future, *self._forwarded):
            if not future.done():
                future.set_result(signum)

    def forward(self, future: Future) -> None:
        """Complete ``future`` too on a stop (at once if one was asked for already)."""
        self._forwarded.append(future)
        if self.signal is not None and not future.done():
            future.set_result(self.signal)


def spin(
    nodes: Node | Iterable[Node],
    executor: Executor | None = None,
    until: Future | None = None,
) -> None:
    """Spin ``nodes`` until ``until`` is done or their context shuts down.

    Raises ``KeyboardInterrupt`` or ``ExternalShutdownException`` as ``rclpy.spin`` does.
    ``EventsExecutor.spin()`` of Jazzy never returns once a signal shut the context down (it
    busy-loops), so the executor is spun in slices of 0.25 s while the context is ok.
    """
    nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
    context = nodes[0].context
    executor = executor or make_executor(context)
    for node in nodes:
        executor.add_node(node)
    done = until if until is not None else Future()
    try:
        while context.ok() and not done.done():
            executor.spin_until_future_complete(done, timeout_sec=0.25)
    finally:
        for node in nodes:
            executor.remove_node(node)


@contextlib.contextmanager
def shutdown_is_a_stop() -> Iterator[None]:
    """Let Ctrl-C, SIGTERM or a context shut down elsewhere end :func:`spin` quietly.

    ``KeyboardInterrupt`` and ``ExternalShutdownException`` are absorbed, and so is any error
    raised once the context is no longer valid: a signal that lands while the executor builds
    its wait set makes rclpy raise ``RCLError`` ("context is not valid") instead of
    ``ExternalShutdownException``.  Anything raised while the context is still valid is a real
    error and goes on.
    """
    try:
        yield
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise


def init_rclpy(name: str, args: list[str] | None) -> None:
    """``rclpy.init(args=args)``; a command line rcl refuses exits with status 2 and says why.

    rcl refuses unknown ``--ros-args`` flags (``UnknownROSArgsError``) and malformed rules
    (``-r`` without ``:=``, ``-p`` without a value, an unreadable ``--params-file``) with
    ``RCLError``.
    """
    try:
        # Signals are handled by the process (nodes.shutdown), not by rclpy: see there.
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as err:  # UnknownROSArgsError and RCLError are RuntimeErrors
        text = str(err).strip() or type(err).__name__
        if type(err).__name__ == "UnknownROSArgsError":
            text = f"unknown ROS argument(s) {text} (see `ros2 run --help`, '--ros-args')"
        print(f"{name}: error: invalid command line: {text}", file=sys.stderr)
        sys.exit(2)


#: The DDS discovery range the nodes use unless the environment sets one (README, "Networks").
DISCOVERY_RANGE_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"
DEFAULT_DISCOVERY_RANGE = "LOCALHOST"


def default_discovery_range() -> str:
    """Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the user set it; return the range.

    ROS 2's own default (SUBNET) makes a press reachable from every machine of the subnet on
    its domain; the nodes stay on this machine unless told otherwise (``SUBNET`` or
    ``SYSTEM_DEFAULT``, with ``ROS_STATIC_PEERS`` for chosen peers).
    """
    return os.environ.setdefault(DISCOVERY_RANGE_ENV, DEFAULT_DISCOVERY_RANGE)


def run_node(node_class: Callable[..., Node], name: str, args: list[str] | None = None) -> None:
    """The ``main`` of a node executable, in the demo_nodes_py pattern.

    Checks the ``--params-file`` files, sets the discovery range (:func:`default_discovery_range`),
    initialises rclpy, builds the node and spins it until Ctrl-C or SIGTERM, then destroys it,
    shuts down and exits with status 0 (at once: see :mod:`hydro_press_control.nodes.shutdown`).
    A bad parameter or parameter file prints the message, naming the key, and exits with status 2.
    ``-h`` / ``--help`` prints the usage and the parameters and exits 0 before anything starts.
    """
    exit_if_help(name, sys.modules[node_class.__module__].__doc__, args)
    default_discovery_range()
    files = parameter_files_in(args)
    shutdown.stop_quietly_while_starting()
    try:
        check_yaml_syntax(files)
    except (NodeStartupError, ParameterError) as err:
        print(f"{name}: {err}", file=sys.stderr)
        sys.exit(2)
    init_rclpy(name, args)
    try:
        node = node_class(parameter_files=files)
    except (NodeStartupError, ParameterError, NameValidationException) as err:
        print(f"{name}: {err}", file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(2)
    except Exception:
        # The context shut down under the constructor's feet (rclpy.shutdown from elsewhere;
        # a signal ends a starting node at once): a stop, not an error.
        if rclpy.ok():
            raise
        shutdown.exit_now(0)
        return
    stop = StopRequest()
    shutdown.on_signal(stop.request)
    try:
        with shutdown_is_a_stop():
            spin(node, until=stop.future)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    shutdown.exit_now(0)
