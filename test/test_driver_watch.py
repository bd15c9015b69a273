"""The realtime controller watches its driver: blackouts, unpaired stamps, another rate.

The drivers are :mod:`driver_doubles` (the package's plant model behind the topic contract),
spun with the controller (and the governor) in one process.  Every wait has a deadline; the
assertions are about the press (its true pressure) and what the controller says.
"""

from __future__ import annotations

import re
import time

from driver_doubles import ContractDriver
from helpers import Log, Spinner
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure

from hydro_press_control import topics
from hydro_press_control.diagnostics import Level, Status
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.in_process import overrides
from hydro_press_control.nodes.pressure_controller import PressureControllerNode
from hydro_press_control.nodes.qos import SETPOINT_PUB_QOS
from hydro_press_control.nodes.reference_governor import ReferenceGovernorNode

REALTIME = {"timing_mode": "realtime"}


class Operator(Node):
    """Publishes one setpoint, latched, stamped with the system time."""

    def __init__(self, context, setpoint: float) -> None:
        super().__init__("operator", context=context)
        pub = self.create_publisher(FluidPressure, topics.PRESSURE_SETPOINT, SETPOINT_PUB_QOS)
        pub.publish(messages.encode_pressure(time.time_ns(), setpoint))
        self.pub = pub


def status(task, name: str) -> Status:
    out = Status(name)
    task(out)
    return out


def test_a_blackout_during_a_rise_stays_near_the_setpoint(ros_context) -> None:
    """300 ms without pressure and actuator_state at 30 bar on the way to 70 bar.

    The driver holds the last command forever (no command timeout): only the controller's
    measurement watchdog stops the pump and centres the valve.  Without it
    (``measurement_timeout_periods`` 0, the controller before the watchdog) the same run peaked
    at 83-86 bar on a loaded machine (164 bar simulated with ideal timing); how far depends on
    how fast the machine lets the rise go, so the suite runs the watched case only.
    """
    driver = ContractDriver(ros_context, command_timeout_s=None)
    driver.blackout_when_rising_past(30e5, 300)
    controller = PressureControllerNode(
        context=ros_context, parameter_overrides=overrides(REALTIME)
    )
    governor = ReferenceGovernorNode(context=ros_context, parameter_overrides=overrides(REALTIME))
    operator = Operator(ros_context, 70e5)
    spinner = Spinner(ros_context, [driver, controller, governor, operator])
    try:
        assert spinner.until(lambda: driver.blackouts == 1, 60.0), "no rise past 30 bar"
        end = driver.ticks + driver.blackout_ticks
        # the blackout, then 0.3 s of the press's time to come back (or overshoot)
        assert spinner.until(lambda: driver.ticks >= end + 300, 60.0)
        peak = driver.peak_pressure
        entries = controller._driver_watch.entries
        gap = controller._driver_watch.longest_gap_s
    finally:
        spinner.destroy()
    assert gap >= 0.25  # the controller saw the blackout (300 samples of the driver)
    assert peak <= 75e5, f"peak {peak / 1e5:.1f} bar with the measurement watchdog"
    assert entries >= 1


def test_unpaired_stamps_are_counted_named_and_get_the_safe_state(ros_context) -> None:
    driver = ContractDriver(ros_context, paired=False)
    driver.command = (0.02, 1.0)  # what the actuators held before: the safe state must undo it
    controller = PressureControllerNode(
        context=ros_context, parameter_overrides=overrides(REALTIME)
    )
    spinner = Spinner(ros_context, [driver, controller])
    try:
        assert spinner.until(lambda: controller._pairing.total >= 20 and driver.commands >= 5, 60.0)
        inputs = status(controller._diagnose_inputs, "inputs")
        safe = status(controller._diagnose_safe_state, "safe_state")
    finally:
        spinner.destroy()
    assert not controller.controller.initialized  # never a complete measurement
    assert driver.command == (0.0, 0.0)  # the safe state reached the actuators
    assert inputs.level == Level.WARN
    assert "the two topics carry different stamps" in inputs.message
    assert int(inputs.values["unpaired_pressure"]) >= 10
    assert safe.level == Level.ERROR and "no measurement for" in safe.message


def test_a_slower_driver_is_reported(ros_context, capfd) -> None:
    """A 500 Hz driver: controlled (the per-step limits make it slower), WARN naming both."""
    driver = ContractDriver(ros_context, rate_hz=500.0)
    controller = PressureControllerNode(
        context=ros_context, parameter_overrides=overrides(REALTIME)
    )
    log = Log(capfd)
    spinner = Spinner(ros_context, [driver, controller])
    try:
        assert spinner.until(lambda: controller._sample_period.slow, 60.0)
        loop = status(controller._diagnose_loop, "loop")
        assert spinner.until(lambda: log.has("slower than Ts"), 10.0)
    finally:
        spinner.destroy()
    assert not controller._sample_period.refused
    assert loop.level >= Level.WARN  # (an ERROR for late answers on a loaded machine wins)
    assert float(loop.values["sample_period_median"]) > 1.5e-3  # 2 ms, more on a loaded machine
    assert re.search(r"samples every [\d.]+ ms .*Ts is 1 ms: slower than Ts", log.text)


def test_a_faster_driver_is_refused(ros_context) -> None:
    """A 1 kHz driver for a controller designed at Ts = 2 ms: safe state, ERROR naming both."""
    driver = ContractDriver(ros_context, rate_hz=1000.0)
    driver.command = (0.02, 1.0)  # the safe state must undo what the actuators held
    controller = PressureControllerNode(
        context=ros_context, parameter_overrides=overrides({**REALTIME, "Ts": 2e-3})
    )
    spinner = Spinner(ros_context, [driver, controller])
    try:
        assert spinner.until(lambda: controller._sample_period.refused, 60.0)
        applied = driver.applied_stamp
        assert spinner.until(lambda: driver.applied_stamp > applied, 10.0)
        safe = status(controller._diagnose_safe_state, "safe_state")
    finally:
        spinner.destroy()
    assert driver.command == (0.0, 0.0)
    assert safe.level == Level.ERROR
    assert "faster than Ts, measurements refused" in safe.message
    assert "Ts is 2 ms" in safe.message
