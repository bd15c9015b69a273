"""The hold band (a gain schedule on the tracking error) and the tracked pressure of (16).

``tracking_pressure_weight`` lambda: (16) tracks ``x_hat + lambda (x - x_hat)``; ``hold_band``
b, ``hold_gain_ratio`` r, ``hold_observer``, ``hold_valve_band``: near the reference c1 (and
the observer's poles) fall to r times theirs.  Behaviour checked here: the schedule's law on one
step, the paper's law untouched when off, and what it is for on the closed loop (sensor noise,
a delayed sensor) with the governor's prediction still exact.
"""

from __future__ import annotations

import numpy as np
import pytest

from hydro_press_control.controller import controller_constants, controller_law, feedback_of
from hydro_press_control.parameters import ControllerParameters, ParameterError, PlantParameters
from hydro_press_control.profiles import Segment, SetpointProfile
from hydro_press_control.records import ControllerState, Measurement
from hydro_press_control.simulation import simulate

BAR = 1e5
DEFAULT = ControllerParameters.default()
#: The default law with constant gains and the measured pressure in (16).
CONSTANT = DEFAULT.replace(hold_band=0.0, tracking_pressure_weight=1.0)
AT_40_BAR = Measurement(40 * BAR, 2.3e-4, 0.0, 0.0, 0.0, 0.0, 0.0)
#: A step to 40 bar at 0.2 s and a 2 s hold.
HOLD = SetpointProfile("hold", 10 * BAR, 2.2, (Segment(0.2, 40 * BAR),))


def q_in(params: ControllerParameters, error: float, spool_volts: float = 0.0) -> float:
    """Q_in,d of one step at rest at 40 bar, the reference ``error`` [Pa] above the pressure."""
    cc = controller_constants(params)
    m = AT_40_BAR._replace(valve_position=spool_volts * params.valve_position_gain)
    reference = AT_40_BAR.pressure + error
    state = ControllerState(observer_pressure=AT_40_BAR.pressure, reference_prev=reference)
    (_u_alpha, _u_v, flow, _q_p, _q_v), _demand, _next = controller_law(
        state, feedback_of(m, cc), reference, cc
    )
    return flow


def test_the_band_scales_c1_linearly_from_the_ratio_to_one() -> None:
    params = DEFAULT.replace(tracking_pressure_weight=1.0)
    band, ratio = params.hold_band, params.hold_gain_ratio
    full = q_in(CONSTANT.replace(c1=params.c1), 2.0 * band)  # outside the band: full c1
    assert q_in(params, 2.0 * band) == pytest.approx(full, rel=1e-12)
    small = 1e-3 * band
    # near zero error: about r c1; halfway: (r + (1 - r) / 2) c1; the flow is linear in c1
    near = q_in(params, small) / (full * small / (2.0 * band))
    assert near == pytest.approx(ratio + (1.0 - ratio) * 1e-3, rel=1e-9)
    half = q_in(params, 0.5 * band) / (full * 0.25)
    assert half == pytest.approx(ratio + (1.0 - ratio) * 0.5, rel=1e-9)
    # an open spool (beyond hold_valve_band) keeps the full gain at any error
    open_spool = 2.0 * params.hold_valve_band
    assert q_in(params, small, open_spool) == pytest.approx(full * small / (2.0 * band), rel=1e-9)


def test_the_tracked_pressure_blends_the_observer_and_the_measurement() -> None:
    params = CONSTANT.replace(tracking_pressure_weight=0.3)
    cc = controller_constants(params)
    state = ControllerState(observer_pressure=40 * BAR, reference_prev=40 * BAR)
    m = AT_40_BAR._replace(pressure=41 * BAR)  # the sensor 1 bar above x_hat
    blended = controller_law(state, feedback_of(m, cc), 40 * BAR, cc)[0][2]
    measured_cc = controller_constants(CONSTANT)
    measured = controller_law(state, feedback_of(m, measured_cc), 40 * BAR, measured_cc)[0][2]
    # the tracking term sees 0.3 bar of the 1 bar the sensor reads above x_hat
    assert blended == pytest.approx(0.3 * measured, rel=1e-12)


def test_hold_parameters_are_checked() -> None:
    with pytest.raises(ParameterError, match="hold_gain_ratio"):
        DEFAULT.replace(hold_gain_ratio=0.0)
    with pytest.raises(ParameterError, match="tracking_pressure_weight"):
        DEFAULT.replace(tracking_pressure_weight=1.5)
    with pytest.raises(ParameterError, match="hold_band"):
        DEFAULT.replace(hold_band=-1.0)


def hold_statistics(params: ControllerParameters, **sensors: object) -> tuple[float, float, float]:
    """Valve total variation [V/s], mean and p2p of the reading [Pa] from 1 s after the step."""
    plant = PlantParameters.default().replace(**sensors)
    run = simulate(HOLD, plant, params)
    hold = run.t >= 1.2
    u_v, t = run.u_v[hold], run.t[hold]
    tv = float(np.sum(np.abs(np.diff(u_v))) / (t[-1] - t[0]))
    reading = run.pressure[hold]
    return tv, float(np.mean(reading) - 40 * BAR), float(np.ptp(reading))


def test_under_sensor_noise_the_band_moves_the_valve_a_tenth_as_much() -> None:
    noise = {"pressure_noise_std": 2e4, "noise_seed": 3}  # 0.2 bar rms
    band_tv, band_bias, _ = hold_statistics(DEFAULT, **noise)
    constant_tv, _, _ = hold_statistics(CONSTANT, **noise)
    # measured: 17-19 V/s against 190 V/s with constant gains (control_axes: 0.2 bar noise)
    assert band_tv < 30.0
    assert constant_tv > 5.0 * band_tv
    assert abs(band_bias) < 0.1 * BAR  # the reading's mean (its noise: 0.2 bar / sqrt(1000))


def test_a_20_ms_sensor_delay_does_not_make_the_hold_cycle() -> None:
    _tv, _bias, p2p = hold_statistics(DEFAULT, measurement_delay=0.02)
    assert p2p < 0.5 * BAR  # measured 0.36 bar; c1 60 with constant gains: 13.7 bar
    _tv, _bias, p2p = hold_statistics(
        DEFAULT.replace(hold_band=0.0, c1=60.0), measurement_delay=0.02
    )
    assert p2p > 5.0 * BAR


@pytest.mark.parametrize("error, spool_volts", [(0.2 * BAR, 0.0), (0.2 * BAR, 3.0), (5 * BAR, 0.0)])
def test_the_governors_prediction_follows_the_scheduled_gains(
    error: float, spool_volts: float
) -> None:
    from hydro_press_control.controller import PressureController
    from hydro_press_control.governor import make_governor
    from hydro_press_control.parameters import GovernorParameters

    m = AT_40_BAR._replace(valve_position=spool_volts * DEFAULT.valve_position_gain)
    reference = m.pressure + error
    state = ControllerState(
        observer_pressure=m.pressure - 0.1 * BAR, disturbance=-1e-5, reference_prev=reference
    )
    governor = make_governor(GovernorParameters.default(), DEFAULT)
    _measurement, predicted = governor.predict_next_step(m, state, reference)
    controller = PressureController(DEFAULT)
    controller.reset(m)
    controller.state = state
    controller.step(m, reference)
    assert predicted == pytest.approx(controller.state, rel=1e-12, abs=1e-15)
