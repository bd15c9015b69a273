"""Parameter sets and profiles: loading, validation and error messages."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from hydro_press_control import parameters
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    ParameterError,
    PlantParameters,
    ProfileParameters,
    check_compatible,
    config_dir,
    rk4_amplification,
    rk4_stable,
    rk4_substeps_needed,
)
from hydro_press_control.profiles import (
    ProfileError,
    SetpointProfile,
    builtin_profiles,
    load_profile,
)
from hydro_press_control.ros_yaml import load_parameter_file

SETS = (PlantParameters, ControllerParameters, GovernorParameters, ProfileParameters)


@pytest.mark.parametrize("cls", SETS)
def test_package_yaml_gives_every_parameter_exactly_once(cls) -> None:
    values = load_parameter_file(config_dir() / cls.CONFIG_FILE, cls.NODE_NAME)
    assert set(values) == set(cls.specs())
    cls.default()  # and validates


def test_paper_values_are_in_the_defaults() -> None:
    p = PlantParameters.default()
    c = ControllerParameters.from_file(config_dir() / "paper.yaml")
    g = GovernorParameters.from_file(config_dir() / "paper.yaml")
    assert (c.allocator, c.observer_flow) == ("midrange", "demand")
    assert g.prediction_disturbance == "zero"
    assert (g.feedback_gain, g.rate_bound, g.rate_bound_floor) == (5.882352941, 8e6, 0.0)
    assert (p.mass, p.area_cap, p.supply_pressure, p.bulk_modulus) == (1200.0, 0.038, 2e7, 1e9)
    assert p.valve_flow_gain * p.valve_position_gain == pytest.approx(1.782e-8)
    assert c.valve_flow_gain == 1.782e-8 and c.pump_flow_gain == 6.56e-3
    assert (c.k1, c.k2, c.c1, c.T_da, c.zeta_da, c.Ts) == (200.0, 5.43e-8, 10.0, 0.15, 1.0, 1e-3)
    assert g.prediction_horizon == 0.3
    check_compatible(p, c)


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "params.yaml"
    path.write_text(text)
    return path


def test_unknown_key_is_an_error_naming_it() -> None:
    with pytest.raises(ParameterError, match=r"unknown parameter.*masss"):
        PlantParameters.default().replace(masss=3.0)


def test_out_of_range_value_names_key_and_range() -> None:
    with pytest.raises(ParameterError) as err:
        PlantParameters.default().replace(mass=-3.0)
    assert "press_plant.mass" in str(err.value) and "[1, 1e+06] kg" in str(err.value)


@pytest.mark.parametrize("value", [math.nan, math.inf, "fast", True, None])
def test_non_numbers_and_non_finite_values_are_refused(value) -> None:
    with pytest.raises(ParameterError, match=r"pressure_controller.c1"):
        ControllerParameters.default().replace(c1=value)


def test_string_choice_is_checked() -> None:
    with pytest.raises(ParameterError, match="mode = 'fast' must be one of"):
        GovernorParameters.default().replace(mode="fast")


def test_cross_checks() -> None:
    with pytest.raises(ParameterError, match="area_rod"):
        PlantParameters.default().replace(area_rod=0.05)
    with pytest.raises(ParameterError, match="u_v_min must be below u_v_max"):
        ControllerParameters.default().replace(u_v_min=0.0, u_v_max=0.0)
    with pytest.raises(ParameterError, match="step_period"):
        check_compatible(
            PlantParameters.default().replace(step_period=2e-3), ControllerParameters.default()
        )


@pytest.mark.parametrize(
    "changes,message",
    [
        ({"valve_natural_frequency": 1e5}, r"the spool mode .*use substeps >= 40"),
        ({"contact_damping": 1e9}, r"ram on oil and workpiece"),
        ({"step_period": 1.0}, "use substeps >= 79"),
        # a lightly damped stiff contact: its natural frequency, not zeta omega, limits the step
        (
            {"contact_stiffness": 1e12, "substeps": 1},
            r"ram on oil and workpiece mode \(natural frequency 2\.887e\+04 rad/s\): use substeps "
            ">= 12",
        ),
    ],
)
def test_plant_refuses_an_unstable_integration_step(changes, message) -> None:
    with pytest.raises(ParameterError, match=message):
        PlantParameters.default().replace(**changes)
    # with enough substeps the same plant is accepted
    PlantParameters.default().replace(**{**changes, "substeps": 1000})


def test_rk4_stability_region_is_exact() -> None:
    # the negative real axis up to 2.785, the imaginary axis up to 2 sqrt(2)
    assert abs(rk4_amplification(-2.78)) < 1.0 < abs(rk4_amplification(-2.79))
    assert abs(rk4_amplification(2.8j)) < 1.0 < abs(rk4_amplification(2.9j))
    # an undamped mode of 28868 rad/s at 1 ms needs 12 substeps (margin 1.1 included)
    poles = (28868j, -28868j)
    assert rk4_substeps_needed(poles, 1e-3) == 12
    assert rk4_stable(poles, 1e-3 / 12) and not rk4_stable(poles, 1e-3 / 11)


def test_controller_refuses_a_period_its_discretisation_cannot_take() -> None:
    with pytest.raises(ParameterError, match=r"discrete observer is unstable at Ts = 0.02 s"):
        ControllerParameters.default().replace(Ts=0.02)
    with pytest.raises(ParameterError, match="c1 Ts"):
        ControllerParameters.default().replace(c1=2000.0)
    for ts in (5e-4, 2e-3, 5e-3):  # sensible periods pass
        ControllerParameters.default().replace(Ts=ts)


def test_incomplete_file_names_the_missing_key(tmp_path: Path) -> None:
    values = PlantParameters.default().to_dict()
    del values["bulk_modulus"]
    path = write(tmp_path, yaml.safe_dump({"press_plant": {"ros__parameters": values}}))
    with pytest.raises(ParameterError, match=r"missing parameter press_plant.bulk_modulus"):
        PlantParameters.from_file(path)
    # with a base, a partial file is an override
    assert PlantParameters.from_file(path, base=PlantParameters.default()).bulk_modulus == 1e9


def test_malformed_yaml_names_the_file(tmp_path: Path) -> None:
    path = write(tmp_path, "press_plant:\n  ros__parameters:\n    mass: [1200\n")
    with pytest.raises(ParameterError, match=r"malformed YAML in .*params.yaml"):
        PlantParameters.from_file(path)


@pytest.mark.parametrize(
    "text,value",
    [("1.0e9", 1e9), ("1e9", 1e9), ("1.0e+9", 1e9), ("2.5E8", 2.5e8), ("1000000000", 1e9)],
)
def test_yaml_numbers_read_as_ros_reads_them(tmp_path: Path, text: str, value: float) -> None:
    # YAML 1.1 would read 1.0e9 and 1e9 as strings; rcl's parser reads floats: so do we
    path = write(tmp_path, f"press_plant:\n  ros__parameters:\n    bulk_modulus: {text}\n")
    assert PlantParameters.from_file(path, base=PlantParameters.default()).bulk_modulus == value


def test_a_string_for_a_number_names_the_key(tmp_path: Path) -> None:
    path = write(tmp_path, "press_plant:\n  ros__parameters:\n    bulk_modulus: stiff\n")
    with pytest.raises(ParameterError, match="bulk_modulus = 'stiff' must be a number"):
        PlantParameters.from_file(path, base=PlantParameters.default())


def test_missing_node_section_and_bad_structure(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="has no section for /press_plant"):
        load_parameter_file(write(tmp_path, "other_node:\n  ros__parameters: {}\n"), "press_plant")
    with pytest.raises(ParameterError, match="ros__parameters"):
        load_parameter_file(write(tmp_path, "press_plant:\n  mass: 3\n"), "press_plant")
    with pytest.raises(ParameterError, match="cannot read"):
        load_parameter_file(tmp_path / "nope.yaml", "press_plant")


def test_wildcard_and_slash_sections_merge(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "/**:\n  ros__parameters:\n    mass: 1000.0\n    gravity: 0.0\n"
        "/press_plant:\n  ros__parameters:\n    mass: 900.0\n",
    )
    assert load_parameter_file(path, "press_plant") == {"mass": 900.0, "gravity": 0.0}


def test_config_dir_env_override(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("plant.yaml",):
        (tmp_path / name).write_text((config_dir() / name).read_text())
    monkeypatch.setenv("HYDRO_PRESS_CONFIG_DIR", str(tmp_path))
    parameters.config_dir.cache_clear()
    try:
        assert config_dir() == tmp_path
    finally:
        monkeypatch.delenv("HYDRO_PRESS_CONFIG_DIR")
        parameters.config_dir.cache_clear()


def test_to_ros_yaml_round_trips(tmp_path: Path) -> None:
    c = ControllerParameters.default().replace(c1=12.5)
    path = write(tmp_path, c.to_ros_yaml())
    assert ControllerParameters.from_file(path) == c


def test_profiles_values_steps_and_ramps() -> None:
    p = SetpointProfile.from_dict(
        {
            "initial": 1e6,
            "duration": 4.0,
            "segments": [
                {"at": 0.5, "to": 3e6},
                {"at": 1.0, "to": 5e6, "ramp": 1.0},
                {"at": 3.0, "to": 2e6},
            ],
        }
    )
    t = [0.0, 0.49, 0.5, 0.99, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0]
    expected = [1e6, 1e6, 3e6, 3e6, 3e6, 4e6, 5e6, 5e6, 2e6, 2e6]
    assert list(p.values(t)) == pytest.approx(expected)
    assert SetpointProfile.from_dict(p.to_dict()) == p


def test_builtin_profiles_are_the_papers_cases() -> None:
    assert {"mild", "violent"} <= set(builtin_profiles())
    mild, violent = load_profile("mild"), load_profile("violent")
    assert (mild.initial, mild.segments[-1].to) == (1e6, 3e6)
    assert (violent.initial, violent.segments[-1].to) == (1e6, 7e6)


@pytest.mark.parametrize(
    "data,message",
    [
        ({"initial": 1e6}, "missing key 'duration'"),
        ({"initial": 1e6, "duration": 1, "segments": [{"at": 0.5}]}, r"segments\[0\] needs"),
        ({"initial": 1e6, "duration": 1, "segments": [{"at": 0.5, "to": "x"}]}, "must be a number"),
        ({"initial": 1e6, "duration": 1, "segments": [{"at": 0.5, "to": math.nan}]}, "non-finite"),
        (
            {
                "initial": 1e6,
                "duration": 1,
                "segments": [{"at": 0.5, "to": 2e6, "ramp": 1.0}, {"at": 1.0, "to": 1e6}],
            },
            "starts before",
        ),
        (
            {"initial": 1e6, "duration": 1, "segments": [{"at": 0.5, "to": 2e6, "ramp": -1}]},
            "must not be negative",
        ),
        ({"initial": 1e6, "duration": 1, "speed": 3}, "unknown key"),
        ({"initial": -1.0, "duration": 1}, "initial"),
    ],
)
def test_profile_errors_name_the_field(data, message) -> None:
    with pytest.raises(ProfileError, match=message):
        SetpointProfile.from_dict(data)


def test_unknown_profile_lists_the_builtins() -> None:
    with pytest.raises(ProfileError, match=r"built-in: .*violent"):
        load_profile("tornado")
