"""Shared glue of the nodes: QoS, measurement inputs, setpoint scheduling, executor, spinning.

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

import bisect
import contextlib
import io
import itertools
import math
import os
import sys
import time
from collections.abc import Callable, Iterable
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from hydro_press_control import topics
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.ros_parameters import (
    NodeStartupError,
    check_yaml_syntax,
    parameter_files_in,
)
from hydro_press_control.parameters import TIMING_MODES, ParameterError, ParamSpec
from hydro_press_control.plant import Measurement
from hydro_press_control.stamp_gate import FUTURE, PAST, REPEAT, StampGate

LOCKSTEP, REALTIME = TIMING_MODES

#: Measurements, commands and states: reliable (in lockstep a lost message would stall the
#: loop until the plant re-publishes), keep last 1 (only the newest value of a signal matters;
#: a deeper queue only delivers stale values later; in lockstep exactly one message per topic
#: is in flight at a time).
STATE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: Publishers of measurements, commands and states: the same, with a history of 10 samples so
#: that a slower reader (a recorder) can still take every sample after a short stall; the
#: subscriptions of the loop itself keep depth 1.
STATE_PUB_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: Setpoints: reliable and deep enough for a profile's preview window (one sample per step of a
#: ramp, published in bursts) to arrive complete.
SETPOINT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
#: ``/clock``: rclpy's and rclcpp's TimeSource subscribe best effort, depth 1; a reliable
#: publisher serves both best-effort and reliable subscribers.
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: The ``timing_mode`` parameter of the controller and the governor (the plant's is ``mode``).
TIMING_MODE_SPEC = ParamSpec(
    name="timing_mode",
    kind=str,
    unit="-",
    description="lockstep: compute step k from the inputs stamped t_k; realtime: on each "
    "measurement, with the latest other inputs",
    choices=TIMING_MODES,
)

NS_PER_S = 1_000_000_000


def period_ns(period_s: float) -> int:
    """A period [s] in integer nanoseconds."""
    return int(round(period_s * NS_PER_S))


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
    """

    def __init__(self, clock: Callable[[], int] | None = None) -> None:
        self._pressure: tuple[int, float] | None = None
        self._joints: tuple[int, tuple[float, ...], tuple[float, ...]] | None = None
        self._clock = clock
        self.pressure_gate = StampGate(topics.PRESSURE)
        self.joints_gate = StampGate(topics.ACTUATOR_STATE)
        #: Why the latest refused message was refused.
        self.refusal = ""

    def _admit(self, gate: StampGate, stamp: int) -> str:
        clock = None if self._clock is None else self._clock()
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
            return None
        self._pressure = (stamp, value)
        return verdict == REPEAT

    def put_joints(self, data: bytes) -> bool:
        """Take an ``actuator_state`` message; False if refused.

        Raises
        ------
        messages.MessageError
            If the message lacks a joint or is not a JointState (nothing is stored).
        """
        stamp, position, velocity = messages.decode_actuator_state(data)
        if self._admit(self.joints_gate, stamp) in (FUTURE, PAST):
            return False
        self._joints = (stamp, position, velocity)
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
    def pressure(self) -> float:
        """The latest pressure [Pa]."""
        assert self._pressure is not None
        return self._pressure[1]

    def measurement(self) -> Measurement:
        """The latest complete measurement (check :attr:`stamp` first)."""
        assert self._pressure is not None and self._joints is not None
        return messages.measurement_from(self._pressure[1], self._joints[1], self._joints[2])


class SetpointSchedule:
    """Setpoints that take effect from their stamp on.

    A setpoint stamped in the future (within ``max_lead_ns`` of the current step) waits for
    its step: the profile publisher sends its samples ahead of time, so the step at which a
    change takes effect does not depend on message latency.  A setpoint stamped at or before
    the current step, with stamp 0, or further ahead than ``max_lead_ns`` (a stamp from another
    clock, e.g. wall time in a simulation) takes effect at the next step.

    Parameters
    ----------
    max_lead_ns : int
        Largest accepted lead of a stamp over the current step [ns].
    """

    def __init__(self, max_lead_ns: int) -> None:
        self.max_lead_ns = max_lead_ns
        self._pending: list[tuple[int, int, float]] = []
        self._order = itertools.count()
        self.current: float | None = None

    def add(self, stamp_ns: int, value: float, now_ns: int) -> None:
        """Queue ``value`` [Pa] stamped ``stamp_ns``; ``now_ns`` is the current step's stamp."""
        if stamp_ns <= now_ns or stamp_ns - now_ns > self.max_lead_ns:
            stamp_ns = -1  # at the next step
        bisect.insort(self._pending, (stamp_ns, next(self._order), value))

    def at(self, stamp_ns: int) -> float | None:
        """The setpoint in force at step ``stamp_ns`` (None before the first one)."""
        while self._pending and self._pending[0][0] <= stamp_ns:
            self.current = self._pending.pop(0)[2]
        return self.current


class InputProblems:
    """Counts the messages a node drops, by input and kind, and logs them throttled per input.

    Kinds: ``malformed`` (not the contract's message), ``future``, ``past`` (stamp refused),
    and whatever else a node reports.

    Parameters
    ----------
    logger : rclpy logger
        Where the warnings go.
    period_s : float
        Least time between two warnings about one input [s].
    """

    def __init__(self, logger: Any, period_s: float = 2.0) -> None:
        self._logger = logger
        self._period_s = period_s
        self._throttles: dict[str, Throttle] = {}
        #: ``(input, kind) -> count``.
        self.counts: dict[tuple[str, str], int] = {}

    def count(self, topic: str, kind: str) -> int:
        """Count one event of ``kind`` on ``topic``; returns the count so far."""
        key = (topic, kind)
        self.counts[key] = self.counts.get(key, 0) + 1
        return self.counts[key]

    def report(self, topic: str, kind: str, text: str) -> None:
        """Count one dropped message on ``topic`` and log ``text`` unless throttled."""
        key = (topic, kind)
        self.count(topic, kind)
        throttle = self._throttles.setdefault(topic, Throttle(self._period_s))
        if throttle.ready(time.monotonic()):
            self._logger.warning(f"{text} ({self.counts[key]} {kind} on {topic} so far)")

    def malformed(self, topic: str, err: Exception) -> None:
        """Report a message of ``topic`` that could not be decoded."""
        self.report(topic, "malformed", f"{topic}: message dropped: {err}")

    def total(self, kind: str | None = None) -> int:
        """Messages dropped (of ``kind``, or all)."""
        return sum(n for (_topic, k), n in self.counts.items() if kind is None or k == kind)


class Throttle:
    """Lets a log message through at most once per ``period_s`` of monotonic time."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._last = -math.inf

    def ready(self, now_s: float) -> bool:
        """True if a message may be emitted at monotonic time ``now_s`` [s]."""
        if now_s - self._last >= self.period_s:
            self._last = now_s
            return True
        return False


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


def spin(nodes: Node | Iterable[Node], executor: Executor | None = None) -> None:
    """Spin ``nodes`` until their context shuts down (Ctrl-C, SIGTERM, ``rclpy.shutdown``).

    Raises ``KeyboardInterrupt`` or ``ExternalShutdownException`` as ``rclpy.spin`` does.
    ``EventsExecutor.spin()`` of Jazzy never returns once a signal shut the context down (it
    busy-loops), so the executor is spun in slices of 0.25 s while the context is ok.
    """
    nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
    context = nodes[0].context
    executor = executor or make_executor(context)
    for node in nodes:
        executor.add_node(node)
    never = Future()
    try:
        while context.ok():
            executor.spin_until_future_complete(never, timeout_sec=0.25)
    finally:
        for node in nodes:
            executor.remove_node(node)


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
    initialises rclpy, builds the node and spins it until Ctrl-C or SIGTERM, then destroys it
    and shuts down.  A bad parameter or parameter file prints the message, naming the key, and
    exits with status 2.
    """
    default_discovery_range()
    files = parameter_files_in(args)
    try:
        check_yaml_syntax(files)
        rclpy.init(args=args)
        node = node_class(parameter_files=files)
    except (NodeStartupError, ParameterError) as err:
        print(f"{name}: {err}", file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(2)
    try:
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
