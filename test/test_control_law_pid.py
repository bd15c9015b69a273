"""The control law registry and the saturated PID baseline ``pid_ff``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_press_control.cli.sim import load_parameter_sets
from hydro_press_control.controller import (
    CONTROL_LAW_DOB,
    CONTROL_LAW_PID_FF,
    PressureController,
    controller_constants,
)
from hydro_press_control.metrics import compute_metrics
from hydro_press_control.parameters import (
    CONTROL_LAWS,
    ControllerParameters,
    GovernorParameters,
    ParameterError,
    PlantParameters,
    config_dir,
)
from hydro_press_control.plant import PressPlant
from hydro_press_control.profiles import Segment, SetpointProfile, load_profile
from hydro_press_control.records import ConstraintLimits
from hydro_press_control.simulation import simulate

#: The physical bound's rise of case 2 (10 -> 70 bar) on the package's press [s]
#: (hydro-press-bound --case violent, docs/bound.md).
CASE2_BOUND_RISE = 0.0824
#: The steps' relative tolerance on a limit (rounding of u_prev + du Ts).
TOL = 1e-9


def pid_sets() -> tuple[PlantParameters, ControllerParameters, GovernorParameters]:
    return load_parameter_sets(str(config_dir() / "pid_ff.yaml"))


def within_limits(
    u_alpha: np.ndarray, u_v: np.ndarray, limits: ConstraintLimits, ts: float
) -> None:
    for u, name in ((u_alpha, "u_alpha"), (u_v, "u_v")):
        lo, hi = getattr(limits, f"{name}_min"), getattr(limits, f"{name}_max")
        dlo, dhi = getattr(limits, f"du_{name[2:]}_min"), getattr(limits, f"du_{name[2:]}_max")
        assert np.all(np.isfinite(u)), name
        assert u.min() >= lo - TOL and u.max() <= hi + TOL, name
        du = np.diff(u)
        assert du.min() >= dlo * ts * (1 + 1e-6) - TOL, f"d{name}"
        assert du.max() <= dhi * ts * (1 + 1e-6) + TOL, f"d{name}"


def test_the_registry_names_each_law_once_and_the_default_is_dob() -> None:
    assert CONTROL_LAWS.names == ("dob", "pid_ff")
    assert (CONTROL_LAWS.code("dob"), CONTROL_LAWS.code("pid_ff")) == (
        CONTROL_LAW_DOB,
        CONTROL_LAW_PID_FF,
    )
    assert CONTROL_LAW_DOB != CONTROL_LAW_PID_FF
    assert ControllerParameters.default().control_law == "dob"
    paper = ControllerParameters.from_file(config_dir() / "paper.yaml")
    assert paper.control_law == "dob"
    assert controller_constants(paper).control_law == CONTROL_LAW_DOB


def test_an_unknown_law_is_refused_with_the_known_ones() -> None:
    with pytest.raises(ParameterError) as err:
        ControllerParameters.default().replace(control_law="pid")
    text = str(err.value)
    assert "control_law" in text and "'pid'" in text
    for name in CONTROL_LAWS:
        assert repr(name) in text


def test_dob_ignores_the_pid_parameters() -> None:
    # the DOB law is the same whatever the pid_* values: the branch only takes pid_ff
    profile = load_profile("mild")
    base = ControllerParameters.default()
    other = base.replace(pid_gain=10.0, pid_integral_time=5.0, pid_derivative_time=0.0)
    a, b = simulate(profile, controller_params=base), simulate(profile, controller_params=other)
    assert np.array_equal(a.pressure, b.pressure)
    assert np.array_equal(a.u_v, b.u_v)


def test_pid_ff_case2_rises_near_the_bound_without_overshoot_or_violations() -> None:
    plant, controller, governor = pid_sets()
    assert controller.control_law == "pid_ff" and governor.mode == "none"
    series = simulate(load_profile("violent"), plant, controller, governor)
    m = compute_metrics(series)
    assert m["rise_time_s"] <= 1.10 * CASE2_BOUND_RISE
    assert m["overshoot_pct"] <= 3.0
    assert m["steady_state_error_bar"] <= 0.01
    assert all(v["count"] == 0 for v in m["violations"].values())
    assert series.metadata["commands_guarded"] == {"non_finite": 0, "magnitude": 0, "rate": 0}
    within_limits(series.u_alpha, series.u_v, controller.limits, controller.Ts)


def test_pid_ff_on_a_mismatched_press_keeps_its_overshoot_small() -> None:
    # the box's corner where the integral has longest to grow (soft press, strong pump, weak
    # valve) and the stiff corner where a higher gain would cycle
    plant, controller, governor = pid_sets()
    profile = SetpointProfile(
        "stair",
        1e6,
        2.4,
        tuple(Segment(0.4 * (i + 1), v * 1e5) for i, v in enumerate([25, 45, 65, 40, 15])),
    )
    for pump, valve, beta, volume, stiffness, leak in (
        (1.2, 0.8, 0.7, 1.3, 0.7, 0.0),
        (0.8, 1.2, 1.3, 0.7, 0.7, 2.8e-11),
    ):
        press = plant.replace(
            pump_flow_gain=plant.pump_flow_gain * pump,
            valve_flow_gain=plant.valve_flow_gain * valve,
            bulk_modulus=plant.bulk_modulus * beta,
            dead_volume=plant.dead_volume * volume,
            contact_stiffness=plant.contact_stiffness * stiffness,
            leakage_coefficient=leak,
        )
        m = compute_metrics(simulate(profile, press, controller, governor))
        assert max(step["overshoot_pct"] for step in m["steps"]) <= 3.0
        assert all(v["count"] == 0 for v in m["violations"].values())


def test_pid_ff_with_the_smooth_governor_keeps_the_valve_unsaturated() -> None:
    # the governor's prediction calls the same kernel, so it follows the PID: the reference it
    # lets through never asks the valve for more than its limits
    plant, controller, governor = pid_sets()
    series = simulate(load_profile("violent"), plant, controller, governor, mode="smooth")
    m = compute_metrics(series)
    assert m["violations"]["u_v"]["max_ratio"] < 1.0
    assert m["overshoot_pct"] <= 3.0
    assert m["steady_state_error_bar"] <= 0.01
    assert not np.any(series.hold_infeasible)


def test_a_long_saturation_does_not_wind_the_integral_up() -> None:
    # a valve with a tenth of its range: 10 -> 60 bar holds it at its limit for most of a
    # second, with the error above 5 bar; an integral that kept integrating would hold about
    # 20 bar s and overshoot by tens of bar
    plant, controller, governor = pid_sets()
    small_valve = controller.replace(u_v_max=1.0, u_v_min=-1.0)
    profile = SetpointProfile("windup", 1e6, 1.5, (Segment(0.1, 6e6),))
    series = simulate(profile, plant, small_valve, governor)
    saturated = np.abs(series.u_v) >= 1.0 - 1e-9
    assert saturated.sum() * controller.Ts > 0.5
    assert series.pressure.max() <= 6e6 + 0.01 * 5e6
    assert abs(series.pressure[-1] - 6e6) < 0.05e5


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_never_moves_the_command_outside_the_limits(bad: float) -> None:
    plant_params, controller_params, _ = pid_sets()
    plant = PressPlant(plant_params)
    ctrl = PressureController(controller_params)
    twin = PressureController(controller_params)  # the same controller, never sees the bad input
    ctrl.reset(plant.measurement())
    twin.reset(plant.measurement())
    limits, ts = controller_params.limits, controller_params.Ts
    commands = []
    for k in range(400):
        m = plant.measurement()
        setpoint = 5e6
        if 100 <= k < 110:  # a bad reference: the last valid one is used, nothing changes
            out = ctrl.step(m, bad)
            ref = twin.step(m, setpoint)
            assert (out.u_alpha, out.u_v) == (ref.u_alpha, ref.u_v)
            assert ctrl.state == twin.state
        elif 200 <= k < 205:  # a bad measurement: the safe state, within the limits
            out = ctrl.step(m._replace(pressure=bad), setpoint)
            twin.step(m._replace(pressure=bad), setpoint)
            assert ctrl.refusal is not None
        else:
            out = ctrl.step(m, setpoint)
            twin.step(m, setpoint)
        assert all(math.isfinite(v) for v in ctrl.state)
        commands.append((out.u_alpha, out.u_v))
        plant.step(out.u_alpha, out.u_v)
    u = np.array(commands)
    within_limits(u[:, 0], u[:, 1], limits, ts)
    # the law's own commands were inside the limits; only the safe state was approached
    # through the guard's rate limits (the five refused measurements)
    assert ctrl.guard_counts.non_finite == 0 and ctrl.guard_counts.rate <= 5
    assert abs(plant.measurement().pressure - 5e6) < 0.5e5


def test_a_study_takes_the_law_from_its_params_file(tmp_path) -> None:
    from hydro_press_control.study.spec import load_spec

    spec_file = tmp_path / "study.yaml"
    spec_file.write_text(
        "samples: 1\nseed: 1\nprofiles: [mild]\ngovernors: [none]\n"
        f"params: {config_dir() / 'pid_ff.yaml'}\nuncertainty: {{}}\n"
    )
    spec = load_spec(spec_file)
    assert spec.controller.control_law == "pid_ff"


def test_one_flag_of_hydro_press_sim_runs_the_baseline(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from hydro_press_control.cli import sim

    assert sim.main(["--case", "violent", "--control-law", "pid_ff", "--json"]) == 0
    flag = json.loads(capsys.readouterr().out)
    assert (
        sim.main(["--case", "violent", "--params", str(config_dir() / "pid_ff.yaml"), "--json"])
        == 0
    )
    params = json.loads(capsys.readouterr().out)
    # governor none: the reference is the setpoint
    assert flag["iae_reference_bar_s"] == flag["iae_bar_s"]
    assert flag == {
        **params,
        "wall_s": flag["wall_s"],
        "governor_step_ms": flag["governor_step_ms"],
    }
    assert flag["rise_time_s"] == params["rise_time_s"] <= 1.10 * CASE2_BOUND_RISE
    assert sim.main(["--case", "mild", "--control-law", "pid"]) == 2
    err = capsys.readouterr().err
    assert "--control-law" in err and "'dob'" in err and "'pid_ff'" in err
