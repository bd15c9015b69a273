"""hydro-press-identify: the excitation profile, the fit's accuracy and intervals, the outputs.

The recordings are the offline closed loop on a press unknown to the package (a mismatched
press_plant), through the identification profile; accuracy and coverage over 20 drawn presses
are benchmarks/bench_identification.py's.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from hydro_press_control.bag import write_run_bag
from hydro_press_control.bag.errors import BagError
from hydro_press_control.bag.run_reader import read_run
from hydro_press_control.cli import identify as cli
from hydro_press_control.cli.common import load_parameter_sets
from hydro_press_control.identification import (
    EXCITATION_DURATION,
    IDENTIFIED_PARAMETERS,
    NEEDED_TOPICS,
    IdentificationError,
    IdentificationOptions,
    compliance,
    identification_profile,
    identify,
)
from hydro_press_control.metrics import compute_metrics
from hydro_press_control.parameters import ParameterError, PlantParameters
from hydro_press_control.profiles import Segment, SetpointProfile, load_profile
from hydro_press_control.simulation import simulate
from hydro_press_control.study.spec import load_spec

BASE = PlantParameters.default()
#: A press the package does not know: every identified parameter off its default.
TRUTH = BASE.replace(
    pump_flow_gain=BASE.pump_flow_gain * 1.17,
    valve_flow_gain=BASE.valve_flow_gain * 0.86,
    bulk_modulus=BASE.bulk_modulus * 0.78,
    dead_volume=BASE.dead_volume * 1.22,
    contact_stiffness=BASE.contact_stiffness * 0.75,
    contact_damping=6.0e4,
    leakage_coefficient=1.8e-11,
    pump_natural_frequency=21.0,
    pump_damping=0.85,
    valve_natural_frequency=240.0,
    valve_damping=0.75,
    valve_position_gain=1.1e-4,
)


def _press(noise: float, seed: int = 5) -> PlantParameters:
    return TRUTH.replace(pressure_noise_std=noise, noise_seed=seed)


@pytest.fixture(scope="module")
def quiet_run():
    """The identification profile on the unknown press with a 0.05 bar sensor."""
    return simulate(load_profile("identification"), _press(5e3))


def _check_accuracy(
    result, truth: PlantParameters, tolerance: float, identifiable: tuple[str, ...]
) -> None:
    """Every identifiable estimate within ``tolerance``; those named must be identifiable."""
    found = result.estimates
    assert list(found) == list(IDENTIFIED_PARAMETERS)
    for name in identifiable:
        assert found[name].identifiable, name
    for name, e in found.items():
        true = getattr(truth, name)
        assert e.ci95[0] <= e.estimate <= e.ci95[1], name
        if not e.identifiable:
            continue
        if name == "leakage_coefficient":
            assert abs(e.estimate - true) <= tolerance * 2.8e-11, name
        else:
            assert abs(e.estimate / true - 1.0) <= tolerance, (name, e.estimate, true)


def test_profile_is_the_generator_at_the_default_band_and_scales_into_any_band() -> None:
    built_in = load_profile("identification")
    assert built_in == identification_profile()
    assert built_in.duration == EXCITATION_DURATION <= 30.0
    t = np.arange(0.0, built_in.duration, 1e-3)
    values = built_in.values(t)
    assert values.min() == pytest.approx(20e5) and values.max() == pytest.approx(150e5)
    other = identification_profile(50e5, 90e5)
    assert other.values(t).min() == pytest.approx(50e5)
    assert other.values(t).max() == pytest.approx(90e5)
    # both directions, large and small steps, ramps
    steps = np.diff([s.to for s in built_in.segments if s.ramp == 0.0])
    assert (steps > 0.7 * 130e5).any() and (steps < -0.7 * 130e5).any()
    assert (np.abs(steps) <= 0.06 * 130e5).any()
    assert sum(s.ramp > 0 for s in built_in.segments) >= 3


@pytest.mark.parametrize(
    ("low", "high", "words"),
    [(90e5, 50e5, "at least"), (10e5, 10.5e5, "at least"), (10e5, 250e5, "setpoint range")],
)
def test_a_bad_band_is_refused_with_its_reason(low, high, words) -> None:
    with pytest.raises(ParameterError, match=words):
        identification_profile(low, high)


def test_the_profile_keeps_every_limit_on_the_unknown_press(quiet_run) -> None:
    violations = compute_metrics(quiet_run)["violations"]
    assert all(v["count"] == 0 for v in violations.values()), violations
    assert np.ptp(quiet_run.swashplate_angle) > 0.05  # the pump at many angles
    assert quiet_run.valve_position.min() < -0.9e-3 and quiet_run.valve_position.max() > 0.9e-3


def test_identifies_the_unknown_press_within_5_percent_at_0_05_bar(quiet_run) -> None:
    result = identify([quiet_run], BASE)
    _check_accuracy(
        result, TRUTH, 0.05, ("pump_flow_gain", "valve_flow_gain", "leakage_coefficient")
    )
    inside = [e.ci95[0] <= getattr(TRUTH, n) <= e.ci95[1] for n, e in result.estimates.items()]
    assert sum(inside) >= len(inside) - 1  # 95 % intervals: one miss allowed
    ratio = result.combinations["bulk_modulus/dead_volume"]
    true_ratio = TRUTH.bulk_modulus / TRUTH.dead_volume
    assert ratio.ci95[0] <= true_ratio <= ratio.ci95[1]
    # validation on the part not fitted: the sensor's noise, where the base model is far off
    assert result.validation is not None and result.base_validation is not None
    assert result.validation.rms < 1.5 * 5e3
    assert result.base_validation.rms > 20 * result.validation.rms
    assert result.noise == pytest.approx(5e3, rel=0.05)
    assert result.wall_s < 60.0


def test_identifies_within_10_percent_at_0_2_bar() -> None:
    run = simulate(load_profile("identification"), _press(2e4, seed=11))
    result = identify([run], BASE)
    _check_accuracy(result, TRUTH, 0.10, ("contact_stiffness", "valve_position_gain"))
    # the pressure gains are identified whatever the scale's uncertainty
    gain = result.combinations["pump_flow_gain/compliance"]
    assert gain.identifiable
    assert gain.estimate == pytest.approx(TRUTH.pump_flow_gain / compliance(TRUTH), rel=0.01)
    assert result.validation is not None and result.validation.rms < 1.5 * 2e4


@pytest.fixture(scope="module")
def short_run():
    """The first 8 s of the excitation (fast steps and holds), 25 % of it for validation."""
    full = identification_profile()
    profile = SetpointProfile(
        "short", full.initial, 8.0, tuple(s for s in full.segments if s.at < 8.0)
    )
    return simulate(profile, _press(5e3))


def test_cli_writes_every_output_and_they_load(short_run, tmp_path: Path, capsys) -> None:
    run = short_run
    bag = write_run_bag(run, tmp_path / "bag")
    out = tmp_path / "out"
    status = cli.main([str(bag), "--out", str(out), "--json"])
    assert status == 0
    payload = json.loads(capsys.readouterr().out)
    for name in (*cli.OUTPUT_FILES, *cli.FIGURES):
        assert (out / name).is_file(), name
    identified = json.loads((out / "identified.json").read_text())
    assert identified == payload
    assert set(identified["parameters"]) == set(IDENTIFIED_PARAMETERS)
    for entry in identified["parameters"].values():
        assert set(entry) >= {"estimate", "ci95", "identifiable"}
        assert entry["ci95"][0] <= entry["estimate"] <= entry["ci95"][1]
    assert identified["validation"]["pressure_rms_pa"] > 0
    # nominal.yaml: the controller's nominal model and the governor's load stiffness
    plant, controller, governor = load_parameter_sets(str(out / "nominal.yaml"))
    assert plant == PlantParameters.default()
    est = identified["parameters"]
    assert controller.pump_flow_gain == pytest.approx(est["pump_flow_gain"]["estimate"])
    assert controller.valve_flow_gain == pytest.approx(
        est["valve_flow_gain"]["estimate"] * est["valve_position_gain"]["estimate"]
    )
    assert governor.load_stiffness == pytest.approx(est["contact_stiffness"]["estimate"])
    # plant.yaml: the identified press for simulation, with the noise found
    identified_press, _, _ = load_parameter_sets(str(out / "plant.yaml"))
    assert identified_press.contact_stiffness == pytest.approx(TRUTH.contact_stiffness, rel=0.01)
    assert identified_press.pressure_noise_std == pytest.approx(5e3, rel=0.1)
    # study.yaml: the identified uncertainty, uniform over each interval, on nominal.yaml
    spec = load_spec(out / "study.yaml")
    assert spec.controller == controller
    drawn = {u.name: u for u in spec.uncertainty}
    assert drawn["pump_flow_gain"].kind == "uniform"
    assert drawn["pump_flow_gain"].args == tuple(est["pump_flow_gain"]["ci95"])
    assert "fit.png" in (out / "report.md").read_text()


def test_a_foreign_driver_bag_without_velocities_or_parameters(short_run, tmp_path: Path) -> None:
    run = short_run
    foreign = dataclasses.replace(
        run,
        piston_velocity=None,
        swashplate_rate=None,
        valve_velocity=None,
        metadata={},
        t=run.t + 1234.5,
    )
    series = read_run(write_run_bag(foreign, tmp_path / "foreign"))
    assert series.metadata["parameters"] == {} and series.piston_velocity is None
    result = identify([series], BASE)
    assert result.estimates["contact_stiffness"].estimate == pytest.approx(
        TRUTH.contact_stiffness, rel=0.02
    )
    assert result.estimates["pump_flow_gain"].estimate == pytest.approx(
        TRUTH.pump_flow_gain, rel=0.1
    )


def write_driver_bag(series, path: Path) -> Path:
    """``series`` as a foreign press driver's recording made with rosbags alone.

    Only the driver's topics (docs/driver_contract.md): ``/pressure``, ``/actuator_state``
    (joints in another order than the package's, positions only) and ``/actuator_command``;
    no setpoint, reference, clock or parameters; sqlite3 storage; wall-clock stamps with up
    to 0.1 ms of jitter, as a realtime driver stamps its samples.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    pressure_t = store.types["sensor_msgs/msg/FluidPressure"]
    joints_t = store.types["sensor_msgs/msg/JointState"]
    header_t = store.types["std_msgs/msg/Header"]
    time_t = store.types["builtin_interfaces/msg/Time"]
    jitter = np.random.default_rng(3).uniform(-1e5, 1e5, series.t.size).astype(np.int64)
    stamps = 1_767_000_000_000_000_000 + np.rint(series.t * 1e9).astype(np.int64) + jitter

    def header(ns: int):
        return header_t(stamp=time_t(sec=int(ns // 10**9), nanosec=int(ns % 10**9)), frame_id="")

    def joints(ns: int, names: list[str], position: list[float]):
        empty = np.zeros(0, dtype=np.float64)
        return joints_t(
            header=header(ns),
            name=names,
            position=np.asarray(position, dtype=np.float64),
            velocity=empty,
            effort=empty,
        )

    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as bag:
        conn_p = bag.add_connection("/pressure", pressure_t.__msgtype__, typestore=store)
        conn_s = bag.add_connection("/actuator_state", joints_t.__msgtype__, typestore=store)
        conn_c = bag.add_connection("/actuator_command", joints_t.__msgtype__, typestore=store)
        for k, ns in enumerate(stamps.tolist()):
            p = pressure_t(
                header=header(ns), fluid_pressure=float(series.pressure[k]), variance=0.0
            )
            bag.write(conn_p, ns, store.serialize_cdr(p, pressure_t.__msgtype__))
            state = joints(
                ns,
                ["valve", "piston", "swashplate"],
                [
                    float(series.valve_position[k]),
                    float(series.piston_position[k]),
                    float(series.swashplate_angle[k]),
                ],
            )
            bag.write(conn_s, ns + 20_000, store.serialize_cdr(state, joints_t.__msgtype__))
            command = joints(
                ns, ["swashplate", "valve"], [float(series.u_alpha[k]), float(series.u_v[k])]
            )
            bag.write(conn_c, ns + 300_000, store.serialize_cdr(command, joints_t.__msgtype__))
    return path


def test_a_bag_of_the_driver_topics_alone_identifies(short_run, tmp_path: Path, capsys) -> None:
    bag = write_driver_bag(short_run, tmp_path / "driver")
    # the analysis needs the setpoint and reference: it names them
    with pytest.raises(BagError, match="pressure_setpoint"):
        read_run(bag)
    out = tmp_path / "out"
    assert cli.main([str(bag), "--out", str(out), "--json"]) == 0, capsys.readouterr().err
    identified = json.loads(capsys.readouterr().out)["parameters"]
    for name, rel in (("contact_stiffness", 0.02), ("pump_flow_gain", 0.05)):
        assert identified[name]["estimate"] == pytest.approx(getattr(TRUTH, name), rel=rel)
    series = read_run(bag, require=NEEDED_TOPICS)
    assert series.metadata["absent_topics"] == ["/pressure_setpoint", "/pressure_reference"]
    assert np.isnan(series.setpoint).all() and np.isnan(series.reference).all()
    assert any("not recorded" in w for w in series.metadata["warnings"])
    np.testing.assert_array_equal(series.pressure, short_run.pressure)
    np.testing.assert_array_equal(series.valve_position, short_run.valve_position)
    np.testing.assert_array_equal(series.u_v, short_run.u_v)


def test_a_driver_bag_without_commands_is_exit_2_naming_them(short_run, tmp_path: Path, capsys):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    pressure_t = store.types["sensor_msgs/msg/FluidPressure"]
    bag = tmp_path / "pressure_only"
    with Writer(bag, version=9) as writer:
        conn = writer.add_connection("/pressure", pressure_t.__msgtype__, typestore=store)
        for k in range(200):
            msg = pressure_t(
                header=store.types["std_msgs/msg/Header"](
                    stamp=store.types["builtin_interfaces/msg/Time"](sec=0, nanosec=k * 10**6),
                    frame_id="",
                ),
                fluid_pressure=1e6,
                variance=0.0,
            )
            writer.write(conn, k * 10**6, store.serialize_cdr(msg, pressure_t.__msgtype__))
    assert cli.main([str(bag), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "/actuator_state" in err and "/actuator_command" in err
    assert "pressure_setpoint" not in err


def test_read_run_refuses_an_unknown_required_topic(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown topic"):
        read_run(tmp_path / "none", require=("pressure", "nonsense"))
    with pytest.raises(ValueError, match="must be required"):
        read_run(tmp_path / "none", require=("actuator_command",))


def test_missing_actuator_state_is_exit_2_naming_it(short_run, tmp_path: Path, capsys) -> None:
    run = short_run
    no_state = dataclasses.replace(run, piston_position=None, swashplate_angle=None)
    bag = write_run_bag(no_state, tmp_path / "no_state")
    assert cli.main([str(bag), "--out", str(tmp_path / "out")]) == 2
    assert "actuator_state" in capsys.readouterr().err


def test_no_excitation_is_exit_2(tmp_path: Path, capsys) -> None:
    flat = SetpointProfile("flat", 1e6, 2.5)
    bag = write_run_bag(simulate(flat, _press(5e3)), tmp_path / "flat")
    assert cli.main([str(bag), "--out", str(tmp_path / "out")]) == 2
    assert "no excitation" in capsys.readouterr().err


def test_saturated_throughout_is_refused(short_run) -> None:
    run = short_run
    stuck = dataclasses.replace(run, valve_position=np.full(run.t.size, 1.0e-3))
    with pytest.raises(IdentificationError, match="valve spool is saturated throughout"):
        identify([stuck], BASE)


def test_make_profile_writes_a_profile_the_sim_runs(tmp_path: Path) -> None:
    path = tmp_path / "band.yaml"
    assert cli.main(["--make-profile", "--band", "40", "120", "--out", str(path)]) == 0
    profile = load_profile(str(path))
    assert profile == dataclasses.replace(identification_profile(40e5, 120e5), name=profile.name)
    assert isinstance(profile.segments[0], Segment)


@pytest.mark.parametrize(
    ("option", "value"), [("validation_fraction", 0.9), ("window", 0.0), ("substeps", 0)]
)
def test_bad_options_are_refused_naming_them(option, value) -> None:
    with pytest.raises(ParameterError, match=option):
        IdentificationOptions(**{option: value})


def test_analyze_model_names_the_parameters_out_of_line(short_run, tmp_path: Path, capsys) -> None:
    from hydro_press_control.cli import analyze

    bag = write_run_bag(short_run, tmp_path / "bag")
    nominal = tmp_path / "package.yaml"
    nominal.write_text("pressure_controller:\n  ros__parameters:\n    pump_flow_gain: 6.56e-3\n")
    assert analyze.main([str(bag), "--model", str(nominal), "--json"]) == 0
    check = json.loads(capsys.readouterr().out)["model_check"]
    assert check["model"].startswith(str(nominal))
    # the package's model is far from this press; the identified one is at the sensor's noise
    assert check["pressure_rms_pa"] > 10 * check["identified_pressure_rms_pa"]
    assert check["identified_pressure_rms_pa"] < 1.5 * 5e3
    rows = {row["parameter"]: row for row in check["out_of_line"]}
    assert rows["contact_stiffness"]["outside_ci95"]
    assert rows["contact_stiffness"]["deviation"] == pytest.approx(1 / 0.75 - 1, rel=0.02)
    first = check["out_of_line"][0]
    assert first["outside_ci95"] and abs(first["deviation"]) > 0.1


def test_analyze_model_on_a_driver_bag_checks_the_model_without_metrics(
    short_run, tmp_path: Path, capsys
) -> None:
    from hydro_press_control.cli import analyze

    bag = write_driver_bag(short_run, tmp_path / "driver")
    nominal = tmp_path / "package.yaml"
    nominal.write_text("pressure_controller:\n  ros__parameters:\n    pump_flow_gain: 6.56e-3\n")
    assert analyze.main([str(bag)]) == 1  # the metrics need the setpoint
    assert "/pressure_setpoint" in capsys.readouterr().err
    assert analyze.main([str(bag), "--model", str(nominal), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["absent_topics"] == ["/pressure_setpoint", "/pressure_reference"]
    assert "rise_time_s" not in result
    check = result["model_check"]
    assert check["pressure_rms_pa"] > 10 * check["identified_pressure_rms_pa"]
    assert analyze.main([str(bag), "--model", str(nominal)]) == 0
    text = capsys.readouterr().out
    assert "no metrics" in text and "most out of line" in text
