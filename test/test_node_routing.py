"""Routing the plant's measurements into a node's step (no ROS graph: bytes in, calls out)."""

from __future__ import annotations

from hydro_press_control.loop.problems import InputProblems
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.inputs import GatedInput, MeasurementInputs, MeasurementRouter
from hydro_press_control.parameters import PlantParameters
from hydro_press_control.plant import PressPlant
from hydro_press_control.records import ControllerState

TS_NS = 1_000_000


class Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, text: str) -> None:
        self.lines.append(text)


class Node:
    """What the controller and the governor give the router: a step and a resynchronisation."""

    def __init__(self) -> None:
        self.logger = Logger()
        self.problems = InputProblems(self.logger)
        self.inputs = MeasurementInputs()
        self.steps: list[tuple[int | None, bool]] = []
        self.restarts = 0
        self.router = MeasurementRouter(
            self.inputs, self.problems, True, self._resynchronise, self._step
        )

    def _resynchronise(self) -> None:
        self.restarts += 1
        self.inputs.rewind()

    def _step(self, repeated: bool) -> None:
        self.steps.append((self.inputs.stamp, repeated))

    def send(self, k: int) -> None:
        m = PressPlant(PlantParameters.default()).measurement()
        self.router.on_pressure(messages.encode_pressure(k * TS_NS, m.pressure))
        self.router.on_joints(messages.encode_actuator_state(k * TS_NS, m))


def test_each_step_is_tried_once_complete_and_a_repeat_says_so() -> None:
    node = Node()
    node.send(0)
    node.send(1)
    node.send(1)  # the plant re-publishes a step
    assert node.steps == [
        (None, False),  # pressure of step 0: the actuator state is not there yet
        (0, False),
        (None, False),
        (TS_NS, False),
        (TS_NS, True),  # the repeated pressure: replay
        (TS_NS, False),
    ]
    assert node.restarts == 0 and node.problems.total() == 0


def test_a_restarted_plant_resynchronises_and_a_malformed_message_is_counted() -> None:
    node = Node()
    for k in range(5):
        node.send(k)
    node.steps.clear()
    node.send(0)  # the plant restarted: its time went back
    assert node.restarts == 1  # on the actuator state: the whole older step came
    assert node.steps[-1] == (0, False)
    assert node.problems.counts == {("pressure", "stamp"): 1}  # alone, it was refused as past
    node.router.on_pressure(b"\x00\x01\x00\x00garbage")
    node.router.on_joints(b"")
    assert node.problems.counts == {
        ("pressure", "stamp"): 1,
        ("pressure", "malformed"): 1,
        ("actuator_state", "malformed"): 1,
    }
    assert len(node.logger.lines) == 2  # throttled per input


def test_a_gated_input_passes_admitted_messages_and_reports_the_rest() -> None:
    logger = Logger()
    problems = InputProblems(logger)
    clock_ns = [10 * TS_NS]
    reference = GatedInput(
        "pressure_reference", messages.decode_pressure, problems, lambda: clock_ns[0]
    )
    assert reference.take(messages.encode_pressure(10 * TS_NS, 5e6)) == (10 * TS_NS, 5e6)
    assert reference.take(messages.encode_pressure(10 * TS_NS, 6e6)) == (10 * TS_NS, 6e6)  # repeat
    assert reference.take(messages.encode_pressure(9 * TS_NS, 5e6)) is None  # past
    far = clock_ns[0] + 2_000_000_000  # 2 s ahead of the node's clock
    assert reference.take(messages.encode_pressure(far, 5e6)) is None  # future
    assert reference.take(b"\x00\x01\x00\x00garbage") is None
    assert problems.counts == {
        ("pressure_reference", "stamp"): 2,
        ("pressure_reference", "malformed"): 1,
    }
    assert "ignored: past" in logger.lines[0] and len(logger.lines) == 1  # throttled per input
    assert reference.gate.latest == 10 * TS_NS  # nothing refused moved the gate
    state = GatedInput("controller_state", messages.decode_controller_state, problems)
    sent = ControllerState(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)
    assert state.take(messages.encode_controller_state(TS_NS, sent)) == (TS_NS, sent)
