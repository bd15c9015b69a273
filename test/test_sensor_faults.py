"""Pressure sensor checks by analytical redundancy: unit cases with explicit times, closed loops.

The closed-loop cases run the offline simulator with the checks on (as the controller node
runs them) and a frozen or biased reading injected through ``simulate(sensor=...)``.
"""

from __future__ import annotations

import itertools
import math

import pytest

from hydro_press_control.controller import PressureController
from hydro_press_control.node_parameters import ControllerNodeParameters
from hydro_press_control.parameters import (
    ControllerParameters,
    ParameterError,
    PlantParameters,
    config_dir,
)
from hydro_press_control.plant import equilibrium_state
from hydro_press_control.profiles import Segment, SetpointProfile
from hydro_press_control.records import Measurement
from hydro_press_control.sensor_faults import (
    SensorFaultDetector,
    SensorFaultSettings,
    model_flows,
)
from hydro_press_control.simulation import simulate

TS = 1e-3
SETTINGS = ControllerNodeParameters.default().sensor_fault_settings()
PLANT = PlantParameters.default()


def _detector(settings: SensorFaultSettings = SETTINGS) -> SensorFaultDetector:
    return SensorFaultDetector(
        settings, PressureController(ControllerParameters.default()).constants
    )


def _at_rest(pressure: float) -> Measurement:
    """The press at rest in contact at ``pressure`` (plant.yaml's load)."""
    x_p = float(equilibrium_state(PLANT, pressure)[0])
    return Measurement(pressure, x_p, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_defaults_match_the_plant_they_describe() -> None:
    p = PLANT
    assert SETTINGS.enabled
    assert SETTINGS.load_stiffness == p.contact_stiffness
    contact = (p.area_rod * p.rod_pressure - p.mass * p.gravity) / p.area_cap
    assert SETTINGS.contact_pressure == pytest.approx(contact, rel=1e-4)


def test_a_bad_setting_is_named() -> None:
    with pytest.raises(ParameterError, match="frozen_ratio"):
        SensorFaultSettings(frozen_ratio=1.5)
    with pytest.raises(ParameterError, match="window"):
        SensorFaultSettings(window=math.nan)


def test_frozen_reading_under_pump_flow_latches_after_window_and_confirm() -> None:
    det = _detector()
    rest = _at_rest(30e5)
    # the swashplate at 0.05 rad delivers 0.33 l/s: with the piston still, h Q Ts = 0.6 bar/step
    pumping = rest._replace(swashplate_angle=0.05)
    hts, q_pump, _, _ = model_flows(pumping, det.constants)
    assert hts * q_pump == pytest.approx(0.6e5, rel=0.05)
    latched = None
    for k in range(100):
        st = det.update(k * TS, pumping)
        if st.frozen and latched is None:
            latched = k * TS
    # full window (30 steps) first, then 3 confirming steps: latched at step 32
    assert latched == pytest.approx((det.steps + SETTINGS.frozen_confirm - 1) * TS)
    assert det.frozen_at == latched
    message = det.describe()
    assert message is not None and "pressure sensor frozen" in message
    det.reset()
    assert not det.frozen and det.describe() is None


def test_pressure_moving_as_the_model_says_is_not_frozen() -> None:
    det = _detector()
    m = _at_rest(30e5)._replace(swashplate_angle=0.05)
    for k in range(200):
        hts, q_pump, _, _ = model_flows(m, det.constants)
        assert not det.update(k * TS, m).frozen
        # the true press: h 30 % stiffer than nominal, pump 20 % weaker, as the box allows
        m = m._replace(pressure=m.pressure + 0.7 * 0.8 * hts * q_pump)


def test_still_reading_at_rest_is_not_a_fault() -> None:
    det = _detector()
    m = _at_rest(30e5)
    assert not any(det.update(k * TS, m).frozen for k in range(500))
    assert not det.load_mismatch


def test_bias_against_the_load_relation_warns_after_the_hold() -> None:
    det = _detector()
    true = _at_rest(10e5)
    biased = true._replace(pressure=true.pressure + 20e5)
    warned = [k * TS for k in range(600) if det.update(k * TS, biased).load_mismatch]
    # beyond the bound from the first sample (step 0) on: the WARN after the 0.2 s hold
    assert warned and warned[0] == pytest.approx(SETTINGS.load_hold)
    assert "load relation" in (det.describe() or "")
    healthy = _detector()
    assert not any(healthy.update(k * TS, true).load_mismatch for k in range(600))


def test_bias_at_high_load_is_within_the_stiffness_uncertainty() -> None:
    """The honest limit: 20 bar at 100 bar lies inside +-30 % of the load's spring force."""
    det = _detector()
    biased = _at_rest(80e5)._replace(pressure=100e5)
    assert not any(det.update(k * TS, biased).load_mismatch for k in range(600))


class _Freeze:
    """The pressure reading held at its value of ``at`` [s] from then on."""

    def __init__(self, at: float) -> None:
        self.at = at
        self.value: float | None = None

    def __call__(self, t: float, m: Measurement) -> Measurement:
        if t < self.at:
            return m
        if self.value is None:
            self.value = m.pressure
        return m._replace(pressure=self.value)


FREEZE_PROFILE = SetpointProfile("freeze", 1e6, 2.0, (Segment(0.1, 30e5), Segment(1.2, 40e5)))
NOISY = PLANT.replace(pressure_noise_std=2.0e4)
SENSOR_EFFECTS = NOISY.replace(
    measurement_delay=1e-3, command_delay=1e-3, pressure_resolution=1525.9
)


@pytest.mark.parametrize("plant", [NOISY, SENSOR_EFFECTS], ids=["noise", "noise+delays+adc"])
def test_frozen_sensor_then_setpoint_step_goes_to_the_safe_state(plant: PlantParameters) -> None:
    run = simulate(FREEZE_PROFILE, plant, sensor_faults=SETTINGS, sensor=_Freeze(1.0))
    faults = run.metadata["sensor_faults"]
    assert faults["frozen_at"] is not None
    # caught within 0.1 s of the actuators moving (the setpoint step at 1.2 s)
    assert 1.2 < faults["frozen_at"] < 1.3
    # valve centred at the rate limit (3 V per step from at most 10 V: 4 steps), and held
    after = run.t > faults["frozen_at"] + 4 * TS
    assert (run.u_v[after] == 0.0).all()
    assert abs(run.u_alpha[-1]) < 1e-12  # pump at zero flow once the rate limit allows
    # the press stays far from relief (without the checks: 214 bar, next test)
    assert faults["true_pressure_peak"] < 70e5


def test_frozen_sensor_without_the_checks_drives_the_press_to_relief() -> None:
    run = simulate(FREEZE_PROFILE, NOISY, sensor=_Freeze(1.0))
    assert run.metadata["sensor_faults"]["true_pressure_peak"] > 200e5


def test_checks_on_leave_a_healthy_run_bit_identical() -> None:
    profile = SetpointProfile.from_file(config_dir() / "profiles" / "staircase.yaml")
    plain = simulate(profile, NOISY)
    checked = simulate(profile, NOISY, sensor_faults=SETTINGS)
    assert checked.metadata["sensor_faults"]["frozen_at"] is None
    for name in ("pressure", "u_alpha", "u_v", "reference"):
        assert (getattr(plain, name) == getattr(checked, name)).all()


BOX = {
    "pump_flow_gain": 0.2,
    "valve_flow_gain": 0.2,
    "bulk_modulus": 0.3,
    "dead_volume": 0.3,
    "contact_stiffness": 0.3,
}
#: steps, a staircase, ramps and reversals (``benchmarks/bench_sensor_faults.py --box`` runs
#: every profile of config/profiles/, without and with the sensor effects on all 64 corners)
PROFILES = ["fast_reversals", "ramp_then_step", "staircase"]


def _corners() -> list[PlantParameters]:
    presses = []
    for signs in itertools.product((-1.0, 1.0), repeat=len(BOX) + 1):
        *gains, leak = signs
        # half the corners (an odd number of upper values) with the delays and the ADC
        base = SENSOR_EFFECTS if sum(s > 0 for s in signs) % 2 else NOISY
        changes = {
            n: getattr(base, n) * (1.0 + s * r)
            for (n, r), s in zip(BOX.items(), gains, strict=True)
        }
        presses.append(base.replace(leakage_coefficient=2.8e-11 if leak > 0 else 0.0, **changes))
    return presses


@pytest.mark.parametrize("profile_name", PROFILES)
def test_no_false_alarm_on_the_corners_of_the_declared_box(profile_name: str) -> None:
    profile = SetpointProfile.from_file(config_dir() / "profiles" / f"{profile_name}.yaml")
    alarms = []
    for press in _corners():
        faults = simulate(profile, press, sensor_faults=SETTINGS).metadata["sensor_faults"]
        if faults["frozen_at"] is not None or faults["load_mismatches"]:
            alarms.append((press, faults))
    assert alarms == []


def test_controller_node_latches_the_safe_state_with_an_error_naming_the_sensor(
    ros_context, capfd
) -> None:
    """The node's hook: a frozen reading under pump flow, the ERROR, the re-arm by a parameter."""
    from rclpy.parameter import Parameter

    from hydro_press_control.diagnostics import Level, Status
    from hydro_press_control.nodes.pressure_controller import PressureControllerNode

    node = PressureControllerNode(context=ros_context)
    try:
        frozen = _at_rest(30e5)._replace(swashplate_angle=0.05)
        outs = [node.update(k * 1_000_000, frozen, 30e5) for k in range(60)]
        detector = node._sensor_faults
        assert detector is not None and detector.frozen
        latched = round(detector.frozen_at / TS)
        assert latched == detector.steps + SETTINGS.frozen_confirm - 1
        assert all(o.u_v == 0.0 and o.q_in == 0.0 for o in outs[latched + 4 :])
        sensor, safe = Status("pressure_sensor"), Status("safe_state")
        node._diagnose_pressure_sensor(sensor)
        node._diagnose_safe_state(safe)
        assert sensor.level == Level.ERROR and "pressure sensor frozen" in sensor.message
        assert safe.level == Level.ERROR and "pressure sensor frozen" in safe.message
        assert "pressure sensor frozen" in capfd.readouterr().err
        # the operator re-arms the checks by setting one of their parameters
        node.set_parameters([Parameter("sensor_fault_window", value=0.03)])
        assert node._sensor_faults is not None and not node._sensor_faults.frozen
    finally:
        node.destroy_node()


def test_an_operator_resets_a_latched_sensor_fault_through_the_service(ros_context) -> None:
    """``~/reset_sensor_fault`` (std_srvs/Trigger) through a real client: refused, then reset."""
    from rclpy.node import Node
    from std_srvs.srv import Trigger

    from hydro_press_control.nodes.pressure_controller import PressureControllerNode
    from hydro_press_control.nodes.spinning import make_executor

    node = PressureControllerNode(context=ros_context)
    operator = Node("operator", context=ros_context)
    executor = make_executor(ros_context)
    for n in (node, operator):
        executor.add_node(n)
    client = operator.create_client(Trigger, "/pressure_controller/reset_sensor_fault")

    def call() -> Trigger.Response:
        assert client.wait_for_service(timeout_sec=30.0)
        future = client.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=30.0)
        assert future.done()
        return future.result()

    try:
        refused = call()
        assert not refused.success and refused.message == "no latched sensor fault"
        frozen = _at_rest(30e5)._replace(swashplate_angle=0.05)
        for k in range(60):
            node.update(k * 1_000_000, frozen, 30e5)
        assert node._sensor_faults is not None and node._sensor_faults.frozen
        reset = call()
        assert reset.success and "pressure sensor frozen" in reset.message, reset.message
        assert node._sensor_faults is not None and not node._sensor_faults.frozen
        assert not node.controller.initialized  # it starts again from rest
        # controlling again: a healthy measurement gives a command that is not the safe one
        out = node.update(60 * 1_000_000, _at_rest(30e5), 31e5)
        assert node.controller.initialized and out.q_in != 0.0
    finally:
        for n in (node, operator):
            executor.remove_node(n)
            n.destroy_node()
