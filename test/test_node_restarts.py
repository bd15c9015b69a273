"""Restarts end in a known state: a restarted plant, a restarted governor (lockstep)."""

from __future__ import annotations

from typing import Any

import numpy as np
from helpers import Log, Probe, Spinner, assert_equals_offline, record
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.controller import PressureController
from hydro_press_control.loop.setpoints import DuplicateFilter, SetpointSchedule
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.in_process import InProcessSystem, start_system
from hydro_press_control.nodes.press_plant import PressPlantNode
from hydro_press_control.nodes.reference_governor import ReferenceGovernorNode
from hydro_press_control.parameters import ControllerParameters, GovernorParameters
from hydro_press_control.profiles import load_profile
from hydro_press_control.records import Measurement
from hydro_press_control.simulation import simulate

TS = 1e-3


def restart_and_finish(
    system: InProcessSystem,
    probe: Probe,
    role: str,
    node_class: type[Node],
    values: dict[str, Any],
    duration: float,
) -> int:
    """Replace the system's ``role`` node (``"plant"``, ``"controller"``, ``"governor"``) by a
    new ``node_class`` with the parameters ``values`` and run the loop to ``duration`` [s],
    until ``probe`` recorded the last step's reference and command; returns its stamp [ns]."""
    system.replace(role, node_class, values)
    assert system.run_until_stopped(120.0), f"the loop did not resume with the new {role}"
    last = topics.step_stamp_ns(round(duration / TS), TS)
    assert system.spin_until(lambda: last in probe.reference and last in probe.command, 10.0)
    return last


def test_duplicate_filter_drops_the_second_copy_in_either_order() -> None:
    f = DuplicateFilter(capacity=8)
    assert f.accept((5, 1.0), "volatile") and not f.accept((5, 1.0), "latched")
    assert f.accept((6, 2.0), "latched") and not f.accept((6, 2.0), "volatile")
    assert f.accept((7, 3.0), "latched")  # latched history: the volatile one never comes
    # published again (a restarted profile): taken once more, its copy dropped
    assert f.accept((5, 1.0), "latched") and not f.accept((5, 1.0), "volatile")
    assert all(f.accept((0, 9.0), "volatile") for _ in range(3))  # one source only: all new


def test_setpoint_schedule_restart_keeps_what_waits_for_the_next_step() -> None:
    s = SetpointSchedule(max_lead_ns=10**9)
    s.add(5, 1.0, None)  # before any step: kept until the first one
    assert s.at(0) is None
    s.start(0)
    assert s.at(5) == 1.0
    s.add(900, 2.0, 800)  # ahead in the old timeline
    s.add(0, 3.0, 800)  # unset stamp: at the next step
    assert s.restart() == 1.0 and s.current is None
    assert s.at(0) == 3.0  # the next-step one stays, the old timeline's is gone
    assert s.at(10**6) == 3.0


def test_a_restarted_plant_resynchronises_the_loop_to_the_offline_simulator(
    ros_context, capfd
) -> None:
    """The plant stops at 0.3 s and is replaced by a new one, which starts again at t = 0.

    Controller, governor and profile detect the jump back and start again as fresh nodes: the
    run of the new plant equals ``simulate()`` step for step.
    """
    log = Log(capfd)
    case = "mild"
    duration = load_profile(case).duration
    probe = Probe(ros_context)
    system = start_system(ros_context, case=case, stop_time=0.3, extra=[probe])
    try:
        assert system.run_until_stopped(60.0)
        for recorded in (probe.pressure, probe.reference, probe.command, probe.alpha):
            recorded.clear()
        restart_and_finish(
            system, probe, "plant", PressPlantNode, {"stop_time": duration}, duration
        )
        got = probe.series(TS, duration)
    finally:
        system.destroy()
    offline = simulate(load_profile(case), mode="smooth")
    assert_equals_offline(got, offline, "after the plant restart")
    assert log.has("(the plant restarted): resynchronised, the controller starts again")
    assert log.has("[reference_governor]: pressure stamps went back from t = 0.300 s")
    assert log.has("profile 'mild' starts again")


def test_a_restarted_governor_takes_the_latched_setpoint(ros_context, capfd) -> None:
    """The governor dies at 0.51 s (30 bar since 0.5 s, the pressure at about 11.4 bar).

    The new one takes the profile's latched setpoints (its second, transient-local setpoint
    subscription) instead of holding the pressure it finds, and waits for them: with
    ``wait_for_setpoint`` a governor that got nothing would stall the loop.
    """
    case = "mild"
    duration = load_profile(case).duration
    probe = Probe(ros_context)
    system = start_system(ros_context, case=case, stop_time=duration, extra=[probe])
    try:
        assert system.spin_until(lambda: topics.step_stamp_ns(510, TS) in probe.command, 60.0)
        restart = max(probe.command)
        last = restart_and_finish(
            system, probe, "governor", ReferenceGovernorNode, {"wait_for_setpoint": True}, duration
        )
    finally:
        system.destroy()
    after = np.array([v for s, v in sorted(probe.reference.items()) if s > restart])
    assert after.size > 1000
    final = load_profile(case).values(np.array([duration]))[0]
    assert probe.pressure[restart] < 0.5 * final  # what a forgetful governor would hold
    assert abs(after[-1] - final) < 1e3  # the operator's setpoint
    assert after.min() >= GovernorParameters.default().setpoint_min
    assert abs(probe.pressure[last] - final) < 0.5e5


class FakeLoop(Node):
    """Publishes one step of a depressurised press (-1 bar gauge) and its controller state."""

    def __init__(self, context) -> None:
        super().__init__("fake_loop", context=context)
        self.pressure = self.create_publisher(FluidPressure, topics.PRESSURE, 10)
        self.state = self.create_publisher(JointState, topics.ACTUATOR_STATE, 10)
        self.cstate = self.create_publisher(JointState, topics.CONTROLLER_STATE, 10)
        self.references: list[float] = record(
            self,
            FluidPressure,
            topics.PRESSURE_REFERENCE,
            lambda d: messages.decode_pressure(d)[1],
            10,
        )
        self.create_timer(0.05, self._publish)
        m = Measurement(-1e5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        controller = PressureController(ControllerParameters.default())
        controller.reset(m)
        self._m, self._cstate = m, controller.state

    def _publish(self) -> None:
        stamp = topics.step_stamp_ns(5000, TS)
        self.cstate.publish(messages.encode_controller_state(stamp, self._cstate))
        self.pressure.publish(messages.encode_pressure(stamp, self._m.pressure, 0.0))
        self.state.publish(messages.encode_actuator_state(stamp, self._m))


def test_a_governor_started_below_the_setpoint_range_holds_setpoint_min(ros_context) -> None:
    loop = FakeLoop(ros_context)
    spinner = Spinner(ros_context, [loop, ReferenceGovernorNode(context=ros_context)])
    try:
        spinner.until(lambda: loop.references, 30.0)
    finally:
        spinner.destroy()
    assert loop.references, "the governor did not answer"
    assert loop.references[0] >= GovernorParameters.default().setpoint_min  # not -1 bar


def test_a_restarted_controller_resumes_from_rest(ros_context) -> None:
    """The controller dies at 0.8 s; a new one starts from rest at the step the plant waits in."""
    from hydro_press_control.nodes.pressure_controller import PressureControllerNode

    case = "mild"
    duration = load_profile(case).duration
    probe = Probe(ros_context)
    system = start_system(ros_context, case=case, stop_time=duration, extra=[probe])
    try:
        assert system.spin_until(lambda: topics.step_stamp_ns(800, TS) in probe.command, 60.0)
        restart_and_finish(system, probe, "controller", PressureControllerNode, {}, duration)
        got = probe.series(TS, duration)  # every step has its pressure, reference, command
    finally:
        system.destroy()
    final = load_profile(case).values(np.array([duration]))[0]
    assert abs(got["pressure"][-1] - final) < 0.5e5
    assert np.all(np.isfinite(got["u_alpha"])) and np.all(np.isfinite(got["u_v"]))
