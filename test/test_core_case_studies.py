"""The paper's Section 4, offline, on the paper's design (config/paper.yaml): qualitative results
as assertions on the metrics.

The paper's baselines demand rate-violating commands and the paper counts them: in the paper's
configuration the command guard enforces only the magnitude limits and finiteness
(``limit_command_rate: false`` in ``config/paper.yaml``).
"""

from __future__ import annotations

from typing import Any

import pytest

from hydro_press_control.cli.sim import load_parameter_sets
from hydro_press_control.metrics import compute_metrics
from hydro_press_control.parameters import PlantParameters, config_dir
from hydro_press_control.profiles import load_profile
from hydro_press_control.simulation import simulate as simulate_any

_, PAPER_CONTROLLER, PAPER_GOVERNOR = load_parameter_sets(str(config_dir() / "paper.yaml"))


def simulate(
    profile: Any, plant_params: Any = None, governor_params: Any = None, mode: str | None = None
) -> Any:
    """The closed loop with the paper's controller and governor."""
    return simulate_any(
        profile, plant_params, PAPER_CONTROLLER, governor_params or PAPER_GOVERNOR, mode=mode
    )


CONSTRAINTS = ("u_alpha", "du_alpha", "u_v", "du_v")
_cache: dict[tuple[str, str], dict[str, Any]] = {}


def metrics(case: str, mode: str) -> dict[str, Any]:
    key = (case, mode)
    if key not in _cache:
        _cache[key] = compute_metrics(simulate(load_profile(case), mode=mode))
    return _cache[key]


def violation_count(m: dict[str, Any]) -> int:
    return sum(m["violations"][c]["count"] for c in CONSTRAINTS)


@pytest.mark.parametrize("mode", ["smooth", "nominal", "lowpass"])
def test_case1_every_governed_variant_meets_every_constraint(mode: str) -> None:
    m = metrics("mild", mode)
    assert violation_count(m) == 0
    assert all(m["violations"][c]["max_ratio"] < 1.0 for c in CONSTRAINTS)


def test_case1_the_three_track_alike() -> None:
    ms = [metrics("mild", mode) for mode in ("smooth", "nominal", "lowpass")]
    rises = [m["rise_time_s"] for m in ms]
    iaes = [m["iae_bar_s"] for m in ms]
    assert max(rises) / min(rises) < 1.2
    assert max(iaes) / min(iaes) < 1.25
    assert all(abs(m["steady_state_error_bar"]) < 0.2 for m in ms)


def test_case2_lowpass_baseline_strongly_violates_the_pump_rate_and_overshoots() -> None:
    m = metrics("violent", "lowpass")
    assert m["violations"]["du_alpha"]["count"] > 300
    assert m["violations"]["du_alpha"]["max_ratio"] > 2.0
    assert m["overshoot_pct"] > 5.0


def test_case2_smooth_governor_meets_every_constraint_and_is_smooth() -> None:
    m = metrics("violent", "smooth")
    assert violation_count(m) == 0
    assert m["reference_intermediate_steps"] == 0
    assert m["overshoot_pct"] < 2.0
    assert abs(m["steady_state_error_bar"]) < 0.2
    assert m["rise_time_s"] < 1.0


def test_case2_nominal_rg_staircases_and_is_rougher_than_the_smooth_rg() -> None:
    nominal, smooth = metrics("violent", "nominal"), metrics("violent", "smooth")
    assert nominal["reference_intermediate_steps"] >= 3
    assert nominal["reference_intermediate_steps"] > smooth["reference_intermediate_steps"]
    # it keeps the constraints far better than the baseline, but not perfectly
    lowpass = metrics("violent", "lowpass")
    assert nominal["violations"]["du_alpha"]["count"] < lowpass["violations"]["du_alpha"]["count"]
    assert nominal["violations"]["du_alpha"]["max_ratio"] < 1.1


def test_case2_smooth_follows_its_reference_best() -> None:
    iae_ref = {
        mode: metrics("violent", mode)["iae_reference_bar_s"]
        for mode in ("smooth", "nominal", "lowpass")
    }
    assert iae_ref["smooth"] == min(iae_ref.values())


@pytest.mark.parametrize("case", ["mild", "violent"])
def test_no_governor_shows_what_the_constraints_are_for(case: str) -> None:
    m = metrics(case, "none")
    assert m["violations"]["du_alpha"]["count"] > 100
    assert m["violations"]["du_alpha"]["max_ratio"] > 10


def test_smooth_governor_keeps_the_constraints_on_a_mismatched_noisy_plant() -> None:
    plant = PlantParameters.default().replace(
        bulk_modulus=0.8e9, pump_flow_gain=6.0e-3, leakage_coefficient=1e-12, pressure_noise_std=2e4
    )
    m = compute_metrics(simulate(load_profile("violent"), plant_params=plant, mode="smooth"))
    assert violation_count(m) == 0
    assert abs(m["steady_state_error_bar"]) < 0.3


def test_smooth_governor_on_a_cycle_of_steps_and_ramps_up_and_down() -> None:
    m = compute_metrics(simulate(load_profile("press_cycle"), mode="smooth"))
    assert violation_count(m) == 0
    assert len(m["steps"]) >= 3


def test_lockstep_simulation_is_deterministic() -> None:
    a = simulate(load_profile("violent"), mode="nominal")
    b = simulate(load_profile("violent"), mode="nominal")
    assert (a.pressure == b.pressure).all() and (a.reference == b.reference).all()


def test_declared_uncertainty_buys_robustness_to_a_stronger_pump() -> None:
    # the plant's pump is 15 % stronger than the controller's model: with the nominal model the
    # prediction is too optimistic; with that deviation declared the smooth RG keeps every
    # constraint (the pump's limits are checked divided by 1 / (1 - 0.15))
    plant = PlantParameters.default().replace(pump_flow_gain=6.56e-3 * 1.15)
    exact = compute_metrics(simulate(load_profile("violent"), plant_params=plant, mode="smooth"))
    assert exact["violations"]["du_alpha"]["count"] > 0
    governor = PAPER_GOVERNOR.replace(uncertainty_pump_gain=0.15)
    robust = compute_metrics(
        simulate(
            load_profile("violent"), plant_params=plant, governor_params=governor, mode="smooth"
        )
    )
    assert violation_count(robust) == 0
    assert robust["rise_time_s"] < 1.5 * exact["rise_time_s"]
