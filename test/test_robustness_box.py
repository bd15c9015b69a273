"""Overshoot on presses that differ from the model: the measured piston velocity in (16).

The box: pump and valve gain +-20 %, bulk modulus, dead volume and load stiffness +-30 %,
leakage 0 or 2.8e-11 m^3/(s Pa) (64 corners); the staircase 10-25-45-65-40-15 bar, 0.4 s per
step.  Fed forward in (16), the measured piston flow A1 x_p' is a positive feedback of the
pressure's rate through the load's compliance: on a soft press with a weak valve the staircase
overshoots by a quarter of each step.  The default takes the piston's flow from the
quasi-static piston instead (``piston_feedforward: 0``, docs/beyond_the_paper.md).
"""

from __future__ import annotations

import itertools

from hydro_press_control.metrics import compute_metrics
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    PlantParameters,
)
from hydro_press_control.profiles import Segment, SetpointProfile, load_profile
from hydro_press_control.simulation import simulate

BAR = 1e5
NOMINAL = PlantParameters.default()
STAIRCASE = SetpointProfile(
    "stair",
    10 * BAR,
    2.4,
    tuple(Segment(0.4 * (i + 1), v * BAR) for i, v in enumerate((25, 45, 65, 40, 15))),
)
#: Relative deviations of the box (leakage: absolute).
BOX = {
    "pump_flow_gain": 0.2,
    "valve_flow_gain": 0.2,
    "bulk_modulus": 0.3,
    "dead_volume": 0.3,
    "contact_stiffness": 0.3,
}
LEAKAGES = (0.0, 2.8e-11)
#: The corner where the default overshoots most: strong pump, weak valve, soft oil and load.
SOFT_CORNER = {
    "pump_flow_gain": 0.2,
    "valve_flow_gain": -0.2,
    "bulk_modulus": -0.3,
    "dead_volume": 0.3,
    "contact_stiffness": -0.3,
}


def press(deviation: dict[str, float], leakage: float = 0.0) -> PlantParameters:
    changes = {name: getattr(NOMINAL, name) * (1.0 + d) for name, d in deviation.items()}
    return NOMINAL.replace(leakage_coefficient=leakage, **changes)


def measured_piston() -> tuple[ControllerParameters, GovernorParameters]:
    """The default with (16)'s measured piston flow (the design before the quasi-static piston)."""
    return (
        ControllerParameters.default().replace(piston_feedforward=1.0),
        GovernorParameters.default().replace(feedback_gain=20.0, check_valve_demand_rate=True),
    )


def staircase_metrics(
    plant: PlantParameters, controller: ControllerParameters, governor: GovernorParameters
) -> tuple[float, int]:
    """Worst overshoot of any step [%] and the violations of (24)-(25)."""
    m = compute_metrics(simulate(STAIRCASE, plant, controller, governor))
    worst = max(step["overshoot_pct"] for step in m["accepted_setpoint"]["steps"])
    return worst, sum(v["count"] for v in m["violations"].values())


def test_the_measured_piston_velocity_makes_the_soft_corner_overshoot() -> None:
    plant = press(SOFT_CORNER)
    assert staircase_metrics(plant, *measured_piston())[0] > 20.0  # measured: 27.7 %
    worst, violations = staircase_metrics(
        plant, ControllerParameters.default(), GovernorParameters.default()
    )
    assert worst < 5.0
    assert violations == 0


def test_default_on_the_64_corners_of_the_box() -> None:
    controller, governor = ControllerParameters.default(), GovernorParameters.default()
    overshoots = []
    for signs in itertools.product((-1.0, 1.0), repeat=len(BOX)):
        deviation = {name: s * d for (name, d), s in zip(BOX.items(), signs, strict=True)}
        for leakage in LEAKAGES:
            worst, violations = staircase_metrics(press(deviation, leakage), controller, governor)
            assert violations == 0, (deviation, leakage)
            overshoots.append(worst)
    # with the measured piston flow: 27.7 % worst, 34 of 64 corners above 3 %; c1 30 without
    # the hold band: 11.0 % worst; measured here: 7.43 % worst, 7 corners above 3 %
    assert max(overshoots) <= 8.0
    assert sum(o > 3.0 for o in overshoots) <= 7


def test_default_case_2_rises_within_1_2_times_the_bound() -> None:
    m = compute_metrics(simulate(load_profile("violent")))
    # the bound's 0.0824 s (docs/bound.md); measured 0.0957 s (1.16x; c1 30: 1.13x)
    assert m["rise_time_s"] < 1.2 * 0.0824
    assert m["overshoot_pct"] < 1.0
    assert sum(v["count"] for v in m["violations"].values()) == 0
