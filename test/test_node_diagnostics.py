"""``/diagnostics``: the ROS-free updater and monitors, every node's statuses, overload WARN."""

from __future__ import annotations

import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from helpers import Log, Spinner
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.diagnostics import (
    FractionMonitor,
    Level,
    LevelLog,
    PeriodMonitor,
    Status,
    Updater,
)
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.in_process import overrides, start_system
from hydro_press_control.nodes.press_plant import PressPlantNode

FAST = {"diagnostic_period": 0.2}

# ------------------------------------------------------------------------------ ROS-free core


def test_fraction_monitor_levels_per_window() -> None:
    m = FractionMonitor(warn=0.05, error=0.25)
    m.set(events=1, steps=100)
    assert m.window() == (Level.OK, 0.01, 1, 100)
    m.set(events=11, steps=200)  # 10 of the window's 100 steps
    assert m.window() == (Level.WARN, 0.1, 10, 100)
    m.set(events=61, steps=300)
    assert m.window()[0] == Level.ERROR
    m.set(events=61, steps=300)  # nothing happened: OK, not a division by zero
    assert m.window() == (Level.OK, 0.0, 0, 0)


def test_period_monitor_rate_and_jitter() -> None:
    m = PeriodMonitor(expected_period_s=1e-3)
    for t in (0.0, 1e-3, 3e-3, 4e-3, 5e-3):  # periods 1, 2, 1, 1 ms
        m.tick(t)
    w = m.window(0.5)
    assert w["rate"] == pytest.approx(10.0)
    assert w["period_mean"] == pytest.approx(1.25e-3)
    assert w["period_max"] == pytest.approx(2e-3)
    assert w["period_jitter_std"] == pytest.approx(math.sqrt(0.25e-6))  # one 1 ms deviation of 4
    assert m.window(1.0) == {"rate": 0.0}  # a new window


def test_updater_and_level_log() -> None:
    updater = Updater(prefix="press_plant: ", hardware_id="/")

    def broken(_status: Status) -> None:
        raise RuntimeError("boom")

    level = [Level.OK]
    updater.add("commands", lambda s: s.summary(level[0], "late"))
    updater.add("broken", broken)
    log = LevelLog()
    statuses = updater.update()
    assert [s.name for s in statuses] == ["press_plant: commands", "press_plant: broken"]
    assert statuses[1].level == Level.ERROR and "boom" in statuses[1].message
    assert list(log.changes(statuses)) == [
        (Level.ERROR, "press_plant: broken: ERROR: diagnostic task failed: RuntimeError: boom")
    ]
    level[0] = Level.WARN
    lines = list(log.changes(updater.update()))
    assert lines == [(Level.WARN, "press_plant: commands: WARN: late")]
    assert list(log.changes(updater.update())) == []  # logged once, not at every update
    level[0] = Level.OK
    assert next(iter(log.changes(updater.update())))[1].startswith(
        "press_plant: commands: back to OK (was WARN)"
    )


def test_merge_summary_keeps_the_worst() -> None:
    s = Status("x")
    s.merge_summary(Level.WARN, "late")
    s.merge_summary(Level.OK, "fine")
    s.merge_summary(Level.WARN, "missed")
    assert (s.level, s.message) == (Level.WARN, "late; missed")
    s.merge_summary(Level.ERROR, "timeout")
    assert (s.level, s.message) == (Level.ERROR, "timeout")


# ------------------------------------------------------------------------------ through ROS


class DiagnosticsListener(Node):
    """Keeps the latest status of every name seen on /diagnostics."""

    def __init__(self, context) -> None:
        super().__init__("diagnostics_listener", context=context)
        self.latest: dict[str, DiagnosticStatus] = {}
        self.history: dict[str, list[int]] = {}
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_array, 100)

    def _on_array(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.latest[status.name] = status
            self.history.setdefault(status.name, []).append(status.level[0])

    def keys(self, name: str) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.latest[name].values}


EXPECTED = {
    "press_plant: loop": {"timing_mode", "time", "steps", "rate", "step_period"},
    "press_plant: commands": {"late_commands", "missed_commands"},
    "press_plant: watchdog": {"command_timeout", "safe_command", "last_command_age"},
    "pressure_controller: loop": {"timing_mode", "steps", "time", "rate", "period_jitter_std"},
    "pressure_controller: inputs": {
        "pressure_age",
        "pressure_reference_age",
        "input_timeout",
        "stale",
    },
    "pressure_controller: safe_state": {"active", "entries"},
    "reference_governor: loop": {"timing_mode", "steps", "rate", "period_jitter_std"},
    "reference_governor: inputs": {"pressure_age", "controller_state_age", "setpoint_age"},
    "reference_governor: governor": {
        "mode",
        "alpha",
        "infeasible_holds",
        "stalled",
        "setpoint",
        "reference",
        "filtered_setpoint",
        "iterations_max",
    },
    "pressure_profile: profile": {
        "profile",
        "started",
        "samples_published",
        "clock_backward_jumps",
    },
}


def test_every_node_reports_its_statuses_with_their_keys(ros_context) -> None:
    listener = DiagnosticsListener(ros_context)
    system = start_system(
        ros_context,
        case="mild",
        plant=FAST,
        controller=FAST,
        governor=FAST,
        profile=FAST,
        extra=[listener],
    )
    try:

        def complete() -> bool:
            return all(
                name in listener.latest and keys <= set(listener.keys(name))
                for name, keys in EXPECTED.items()
            )

        assert system.spin_until(complete, 60.0), {
            name: sorted(set(keys) - set(listener.keys(name)) if name in listener.latest else keys)
            for name, keys in EXPECTED.items()
        }
        # the loop runs: the governor reports a step with an alpha in [0, 1]
        assert system.spin_until(
            lambda: listener.keys("reference_governor: governor").get("alpha") not in (None,), 30.0
        )
        alpha = float(listener.keys("reference_governor: governor")["alpha"])
        assert 0.0 <= alpha <= 1.0
        assert listener.latest["press_plant: commands"].level == DiagnosticStatus.OK
        assert listener.latest["press_plant: loop"].hardware_id == "/"
        _check_aggregator_config(set(listener.latest))
    finally:
        system.destroy()


def _check_aggregator_config(published: set[str]) -> None:
    """config/diagnostic_aggregator.yaml groups every published status once, expects only those.

    Matching as diagnostic_aggregator's GenericAnalyzer does: ``name``/``expected`` equal,
    ``startswith`` a prefix, ``contains`` a substring, ``regex`` a full match.
    """
    import re

    import yaml

    from hydro_press_control.parameters import config_dir

    config = yaml.safe_load((config_dir() / "diagnostic_aggregator.yaml").read_text())
    analyzers = {
        key: value
        for key, value in config["analyzers"]["ros__parameters"].items()
        if isinstance(value, dict)
    }
    assert all(a["type"] == "diagnostic_aggregator/GenericAnalyzer" for a in analyzers.values())

    def matches(analyzer: dict, name: str) -> bool:
        return (
            name in analyzer.get("name", []) + analyzer.get("expected", [])
            or any(name.startswith(p) for p in analyzer.get("startswith", []))
            or any(c in name for c in analyzer.get("contains", []))
            or any(re.fullmatch(r, name) for r in analyzer.get("regex", []))
        )

    for name in published:
        owners = [key for key, analyzer in analyzers.items() if matches(analyzer, name)]
        assert len(owners) == 1, (name, owners)
        # and a press in a namespace goes to the same analyzer
        namespaced = [key for key, a in analyzers.items() if matches(a, f"/press1/{name}")]
        assert namespaced == owners, name
    expected = {name for a in analyzers.values() for name in a.get("expected", [])}
    assert expected <= published, sorted(expected - published)


class LateController(Node):
    """Answers every measurement with the command of the step before: always late."""

    def __init__(self, context) -> None:
        super().__init__("late_controller", context=context)
        self._pub = self.create_publisher(JointState, topics.ACTUATOR_COMMAND, 10)
        self._previous: int | None = None
        self.create_subscription(FluidPressure, topics.PRESSURE, self._on_pressure, 10, raw=True)

    def _on_pressure(self, data: bytes) -> None:
        stamp, _value = messages.decode_pressure(data)
        if self._previous is not None:
            self._pub.publish(messages.encode_command(self._previous, 0.0, 0.0))
        self._previous = stamp


def test_realtime_late_commands_raise_warn_and_log_it(ros_context, capfd) -> None:
    log = Log(capfd)
    plant = PressPlantNode(
        context=ros_context,
        parameter_overrides=overrides(
            {
                "timing_mode": "realtime",
                "diagnostic_period": 0.2,
                "late_warn_fraction": 0.05,
                # every command is late and every step missed, but on a busy machine the
                # periods the plant integrates without a sample (overruns) have no command at
                # all: ERROR for both, so that the message names both
                "late_error_fraction": 0.06,
                "missed_warn_fraction": 0.05,
                "missed_error_fraction": 1.0,
            }
        ),
    )
    listener = DiagnosticsListener(ros_context)
    spinner = Spinner(ros_context, [plant, LateController(ros_context), listener])
    name = "press_plant: commands"
    try:
        spinner.until(
            lambda: name in listener.latest and listener.latest[name].level[0] >= Level.WARN, 60.0
        )
        status = listener.latest[name]
        assert status.level[0] >= Level.WARN, status
        keys = listener.keys(name)
        assert float(keys["late_fraction"]) >= 0.05
        assert int(keys["late_commands"]) > 0
        assert "late commands" in status.message
        spinner.until(lambda: log.has("press_plant: commands: "), 10.0)
        assert "late commands" in log.text  # the crossing is logged when it happens
    finally:
        spinner.destroy()


def test_recorder_reports_messages_and_drops(ros_context, tmp_path) -> None:
    from rclpy.parameter import Parameter

    from hydro_press_control.nodes.bag_recorder import BagRecorder

    node = BagRecorder(
        context=ros_context,
        parameter_overrides=[
            Parameter("output", value=str(tmp_path / "bag")),
            Parameter("diagnostic_period", value=0.0),
        ],
    )
    try:
        (status,) = node.diagnostics.update()
    finally:
        node.destroy_node()
    assert status.name == "bag_recorder: recorder" and status.level == Level.OK
    assert {"bag", "messages", "topics", "awaiting_type", "dropped"} <= set(status.values)
    assert status.values["dropped"] == "0"


class StoppingController(Node):
    """Answers the first ``steps`` lockstep steps in time, then nothing (a hung controller)."""

    def __init__(self, context, steps: int) -> None:
        super().__init__("stopping_controller", context=context)
        self._pub = self.create_publisher(JointState, topics.ACTUATOR_COMMAND, 10)
        self._left = steps
        self.create_subscription(FluidPressure, topics.PRESSURE, self._on_pressure, 10, raw=True)

    def _on_pressure(self, data: bytes) -> None:
        stamp, _value = messages.decode_pressure(data)
        if self._left > 0:
            self._left -= 1
            self._pub.publish(messages.encode_command(stamp, 0.0, 0.0))


def test_a_lockstep_loop_that_stands_still_is_a_warn(ros_context) -> None:
    plant = PressPlantNode(
        context=ros_context, parameter_overrides=overrides({"diagnostic_period": 0.2})
    )
    listener = DiagnosticsListener(ros_context)
    spinner = Spinner(ros_context, [plant, StoppingController(ros_context, steps=5), listener])
    name = "press_plant: loop"
    try:
        spinner.until(
            lambda: name in listener.latest and listener.latest[name].level[0] == Level.WARN, 60.0
        )
        status = listener.latest[name]
        assert status.level[0] == Level.WARN, status
        assert "waiting for actuator_command of t = 0.005 s" in status.message
        assert float(listener.keys(name)["waiting_for"]) >= 3.0
        assert Level.OK in listener.history[name]  # before: running, then waiting briefly
    finally:
        spinner.destroy()


def test_a_second_publisher_on_actuator_command_is_a_plant_warn(ros_context) -> None:
    """The plant reports how many nodes publish on actuator_command; more than one is a WARN."""
    listener = DiagnosticsListener(ros_context)
    intruder = Node("intruder", context=ros_context)
    system = start_system(
        ros_context,
        case="mild",
        plant=FAST,
        controller=FAST,
        governor=FAST,
        profile=FAST,
        extra=[listener, intruder],
    )
    name = "press_plant: commands"
    try:
        assert system.spin_until(
            lambda: name in listener.latest and "command_publishers" in listener.keys(name), 60.0
        )
        assert listener.keys(name)["command_publishers"] == "1"
        assert listener.latest[name].level == DiagnosticStatus.OK
        publisher = intruder.create_publisher(JointState, topics.ACTUATOR_COMMAND, 10)

        def warned() -> bool:
            status = listener.latest[name]
            return status.level == DiagnosticStatus.WARN and "2 publishers" in status.message

        assert system.spin_until(warned, 60.0), listener.latest[name]
        assert listener.keys(name)["command_publishers"] == "2"
        intruder.destroy_publisher(publisher)
    finally:
        system.destroy()
