"""Run-time parameter changes are bumpless: no excursion beyond the transients of the designs.

The lockstep stack in one process (real rclpy) runs the ``mild`` case (10 -> 30 bar at 0.5 s) on
a leaking press;
20 ms into the rise one controller parameter changes through the node's parameter service (as
``ros2 param set`` does).  The peak over 30 bar may not exceed the larger of the two designs' own
peaks (each run from the start offline, the node equals the simulator) by more than 1 % of the
step; then a new setpoint (40 bar, the governor's ``setpoint`` parameter) is followed within
0.5 bar, and restoring the parameter is bumpless too.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure

from hydro_press_control import topics
from hydro_press_control.cli.common import load_parameter_sets
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.in_process import start_system
from hydro_press_control.profiles import Segment, SetpointProfile
from hydro_press_control.simulation import simulate

#: (parameter, new value): the model, the gains and the named choices of the law.
CHANGES: tuple[tuple[str, Any], ...] = (
    ("pump_flow_gain", 6.56e-3 * 1.2),
    ("bulk_modulus", 0.7e9),
    ("c1", 60.0),
    ("allocator", "midrange"),
    ("hold_band", 0.0),
    ("piston_feedforward", 1.0),
    ("control_law", "pid_ff"),
)
STEP_PA = 2.0e6  # mild: 10 -> 30 bar
#: A leaking press: the observer's disturbance estimate is far from zero (a change that reset it
#: would show as an excursion).
LEAKAGE = 2.8e-11
TOLERANCE_PA = 0.01 * STEP_PA


class PressureLog(Node):
    """Every pressure sample the plant publishes."""

    def __init__(self, context: Any) -> None:
        super().__init__("pressure_log", context=context)
        self.samples: list[tuple[int, float]] = []
        self.create_subscription(FluidPressure, topics.PRESSURE, self._on, 1000, raw=True)

    def _on(self, data: bytes) -> None:
        self.samples.append(messages.decode_pressure(data))

    def peak_after(self, t_ns: int) -> float:
        return max(p for stamp, p in self.samples if stamp >= t_ns)


#: The node test's setpoints offline: mild, then 40 bar at 1.2 s, 30 bar again at 2.0 s.
SEQUENCE = SetpointProfile(
    "bumpless",
    1.0e6,
    2.8,
    (Segment(0.5, 3.0e6), Segment(1.2, 4.0e6), Segment(2.0, 3.0e6)),
)
PHASES = ((0.0, 1.2), (1.2, 2.0), (2.0, 2.8))


def own_extremes(name: str, value: Any) -> list[float]:
    """Peak, peak, trough of the three phases with ``name = value`` from the start (offline)."""
    plant, controller, governor = load_parameter_sets(None)
    changed = dataclasses.replace(controller, **{name: value})
    leaking = dataclasses.replace(plant, leakage_coefficient=LEAKAGE)
    run = simulate(SEQUENCE, leaking, changed, governor)
    extremes = []
    for i, (start, end) in enumerate(PHASES):
        inside = (run.t >= start) & (run.t < end)
        window = run.pressure[inside]
        extremes.append(float(window.min() if i == 2 else window.max()))
    return extremes


@pytest.mark.parametrize(("name", "value"), CHANGES, ids=[c[0] for c in CHANGES])
def test_a_parameter_change_during_a_rise_is_bumpless(ros_context, name, value) -> None:
    log = PressureLog(ros_context)
    system = start_system(
        ros_context, case="mild", extra=[log], plant={"leakage_coefficient": LEAKAGE}
    )
    plant = system.plant.plant
    try:
        default = system.controller.get_parameter(name).value
        new, old = own_extremes(name, value), own_extremes(name, default)
        assert system.spin_until(lambda: plant.time >= 0.52, 120.0)
        result = system.controller.set_parameters([Parameter(name, value=value)])[0]
        assert result.successful, result.reason
        assert system.spin_until(lambda: plant.time >= 1.2, 120.0)
        peak = log.peak_after(0)
        bound = max(new[0], old[0]) + TOLERANCE_PA
        assert peak <= bound, f"{name}: peak {peak / 1e5:.3f} bar > {bound / 1e5:.3f} bar"
        # the governor follows a new setpoint with the new parameters, then with the old again
        for phase, (setpoint, restore) in enumerate(((4.0e6, False), (3.0e6, True)), start=1):
            t_ns = round(plant.time * 1e9)
            ok = system.governor.set_parameters([Parameter("setpoint", value=setpoint)])
            assert ok[0].successful
            if restore:
                ok = system.controller.set_parameters([Parameter(name, value=default)])
                assert ok[0].successful
            until = t_ns * 1e-9 + 0.8
            assert system.spin_until(lambda u=until: plant.time >= u, 120.0)
            final = log.samples[-1][1]
            assert abs(final - setpoint) < 0.5e5, f"{name}: {final / 1e5:.3f} bar"
            after = [p for stamp, p in log.samples if stamp >= t_ns]
            if phase == 1:
                bound = max(new[1], old[1]) + TOLERANCE_PA
                assert max(after) <= bound, f"{name}: {max(after) / 1e5:.3f} > {bound / 1e5:.3f}"
            else:
                bound = min(new[2], old[2]) - TOLERANCE_PA
                assert min(after) >= bound, f"{name}: {min(after) / 1e5:.3f} < {bound / 1e5:.3f}"
    finally:
        system.destroy()
