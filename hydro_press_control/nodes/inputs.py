"""The nodes' inputs with their stamp gates, and the step gate that publishes a step's outputs.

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

import math
import time
from collections.abc import Callable, Iterable
from typing import Any, Generic, TypeVar

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.loop.problems import InputProblems
from hydro_press_control.loop.step_gate import StepGate
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.qos import (
    DRIVER_QOS_OVERRIDES,
    STATE_QOS,
    own,
)
from hydro_press_control.records import Measurement
from hydro_press_control.stamp_gate import FUTURE, PAST, REPEAT, StampGate

#: A decoded message whose first field is its stamp [ns].
StampedT = TypeVar("StampedT", bound=tuple[Any, ...])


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
