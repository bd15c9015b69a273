"""write_run_bag -> read_run: the offline simulator's bags analyse like the nodes' recordings."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import add_loop_topics
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader

from hydro_press_control import topics
from hydro_press_control.bag import BagError, BagWriter, read_run, write_run_bag
from hydro_press_control.bag.cdr import encode_clock, encode_fluid_pressure, encode_joint_state
from hydro_press_control.bag.provenance import LimitsChoice
from hydro_press_control.bag.run_writer import parameters_yaml_of
from hydro_press_control.bag.typestore import LATCHED_QOS, string_cdr
from hydro_press_control.metrics import compare_series, compute_metrics
from hydro_press_control.parameters import ControllerParameters
from hydro_press_control.records import ConstraintLimits
from hydro_press_control.series import OPTIONAL_VALUE_SIGNALS, RunSeries

TS = 1e-3
BAR = 1e5
TAU = 0.1
LIMITS = ControllerParameters.default().limits
OPTIONAL = OPTIONAL_VALUE_SIGNALS


def closed_form_run(n: int = 2001, with_optional: bool = True) -> RunSeries:
    """A 10 -> 70 bar step at 0.5 s answered by a first-order P1 (tau = 0.1 s)."""
    t = np.arange(n) * TS
    k = np.arange(n)
    setpoint = np.where(k >= 500, 70 * BAR, 10 * BAR)
    pressure = 10 * BAR + 60 * BAR * (1 - np.exp(-np.clip(t - 0.5, 0, None) / TAU))
    u_alpha = 0.05 * np.sin(2 * np.pi * t)
    u_v = 2.0 * np.cos(2 * np.pi * 3 * t)
    extra: dict = {}
    if with_optional:
        rng = np.random.default_rng(7)
        extra = {name: rng.normal(size=n) for name in OPTIONAL}
        extra["violation_foreseen"] = rng.random(n) > 0.5
        extra["hold_infeasible"] = rng.random(n) > 0.9
        extra["iterations"] = rng.integers(1, 12, size=n)
        extra["late_commands"] = 3
    return RunSeries(
        ts=TS,
        t=t,
        setpoint=setpoint.astype(float),
        reference=pressure.copy(),
        pressure=pressure,
        u_alpha=u_alpha,
        u_v=u_v,
        limits=LIMITS,
        label="smooth",
        metadata={"governor_mode": "smooth", "source": "test"},
        **extra,
    )


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_round_trip_is_exact(tmp_path: Path, storage: str) -> None:
    run = closed_form_run()
    write_run_bag(run, tmp_path / "bag", storage=storage)
    back = read_run(tmp_path / "bag")
    assert back.ts == pytest.approx(TS, rel=1e-12)
    assert np.array_equal(back.t, run.t)
    for name in ("setpoint", "reference", "pressure", "u_alpha", "u_v", *OPTIONAL):
        assert np.array_equal(getattr(back, name), getattr(run, name)), name
    for name in ("violation_foreseen", "hold_infeasible", "iterations"):
        assert np.array_equal(getattr(back, name), getattr(run, name)), name
    assert back.late_commands == 3
    assert back.label == "smooth" and back.metadata["governor_mode"] == "smooth"
    assert back.metadata["storage"] == storage
    held = back.metadata["held_samples"]
    assert held.pop("/plant_status") == len(run.t) - 1  # one status message, at the end
    assert set(held.values()) == {0}
    assert back.metadata["warnings"] == []


def test_mcap_and_sqlite3_give_the_same_metrics(tmp_path: Path) -> None:
    run = closed_form_run()
    metrics = []
    for storage in ("mcap", "sqlite3"):
        write_run_bag(run, tmp_path / storage, storage=storage)
        metrics.append(compute_metrics(read_run(tmp_path / storage)))
    assert metrics[0] == metrics[1] == compute_metrics(run)
    assert metrics[0]["rise_time_s"] == pytest.approx(TAU * math.log(9), abs=TS**2 / TAU)
    assert metrics[0]["overshoot_pct"] == 0.0


def test_bag_metadata_is_what_ros2_bag_expects(tmp_path: Path) -> None:
    run = closed_form_run(n=50)
    write_run_bag(run, tmp_path / "bag", parameters_yaml=parameters_yaml_of_default())
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    meta = info["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["bag.mcap"]
    by_name = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert by_name["/pressure"]["message_count"] == 50
    assert by_name["/clock"]["topic_metadata"]["type"] == topics.CLOCK
    assert by_name["/pressure_controller/effective_parameters"]["message_count"] == 1
    for entry in by_name.values():
        topic = entry["topic_metadata"]
        assert topic["serialization_format"] == "cdr"
        assert topic["type_description_hash"].startswith("RIHS01_")
        assert topic["offered_qos_profiles"][0]["reliability"] == "reliable"
    params = by_name["/pressure_controller/effective_parameters"]["topic_metadata"]
    assert params["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert (
        by_name["/pressure"]["topic_metadata"]["offered_qos_profiles"][0]["durability"]
        == "volatile"
    )
    # MCAP schemas: every topic decodes from the bag's own definitions.
    with Reader(tmp_path / "bag" / "bag.mcap") as reader:
        for connection in reader.connections:
            assert connection.msgdef.data, connection.topic
            assert connection.ext.offered_qos_profiles[0].reliability == QosReliability.RELIABLE
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    assert qos["/press_plant/effective_parameters"].durability == QosDurability.TRANSIENT_LOCAL


def parameters_yaml_of_default() -> dict[str, str]:
    from hydro_press_control.parameters import PlantParameters

    return {
        "pressure_controller": ControllerParameters.default().to_ros_yaml(),
        "press_plant": PlantParameters.default().to_ros_yaml(),
    }


def test_limits_from_recorded_parameters_else_defaults(tmp_path: Path) -> None:
    run = closed_form_run(n=100)
    changed = ControllerParameters.default().replace(du_alpha_max=0.5, u_v_min=-8.0)
    write_run_bag(
        run, tmp_path / "with", parameters_yaml={"pressure_controller": changed.to_ros_yaml()}
    )
    recorded = read_run(tmp_path / "with")
    assert recorded.limits == changed.limits
    assert recorded.metadata["limits_source"].startswith("bag parameters")
    assert "pressure_controller" in recorded.metadata["parameters"]

    write_run_bag(run, tmp_path / "without", parameters_yaml={})
    default = read_run(tmp_path / "without")
    assert default.limits == ControllerParameters.default().limits
    assert default.metadata["limits_source"] == "package defaults"

    given = ConstraintLimits(-1, 1, -1, 1, -1, 1, -1, 1)
    assert read_run(tmp_path / "with", limits=given).limits == given
    choice = read_run(tmp_path / "with", limits=LimitsChoice(given, "file x.yaml"))
    assert choice.metadata["limits_source"] == "file x.yaml"


def test_invalid_recorded_parameters_are_named(tmp_path: Path) -> None:
    run = closed_form_run(n=20)
    text = "pressure_controller:\n  ros__parameters:\n    u_alpha_max: -3.0\n"
    write_run_bag(run, tmp_path / "bag", parameters_yaml={"pressure_controller": text})
    with pytest.raises(BagError, match="u_alpha_max"):
        read_run(tmp_path / "bag")


def test_simulator_parameters_are_recorded_by_default() -> None:
    run = closed_form_run(n=10)
    run.metadata["parameters"] = {"reference_governor": {"mode": "nominal"}}
    texts = parameters_yaml_of(run)
    assert yaml.safe_load(texts["reference_governor"]) == {
        "reference_governor": {"ros__parameters": {"mode": "nominal"}}
    }


T0 = 1_000_000_000  # the run's clock starts at 1 s


def _hand_written_bag(path: Path, prefix: str = "", pressure_stamps=None, setpoint=None):
    """A bag written message by message, as a recorder in namespace ``prefix`` would."""
    n = 10
    stamps = pressure_stamps
    if stamps is None:
        stamps = [T0 + k * 1_000_000 for k in range(n)]
    with BagWriter(path) as bag:
        add_loop_topics(bag, prefix)
        bag_time = 10**18  # reception times on another clock than the stamps
        for k, stamp in enumerate(stamps):
            bag_time += 1_000_000
            bag.write(f"{prefix}/pressure", encode_fluid_pressure(stamp, 1e6 + k), bag_time)
            bag.write(
                f"{prefix}/pressure_reference", encode_fluid_pressure(stamp, 2e6 + k), bag_time
            )
            # Command names in the other order than the contract's: read by name.
            bag.write(
                f"{prefix}/actuator_command",
                encode_joint_state(stamp, ("valve", "swashplate"), [k * 0.1, k * 0.01]),
                bag_time,
            )
        for stamp, value, bag_time_offset in setpoint or []:
            bag.write(
                f"{prefix}/pressure_setpoint",
                encode_fluid_pressure(stamp, value),
                10**18 + bag_time_offset,
            )
    return path


def test_alignment_holds_values_and_uses_bag_time_for_unset_stamps(tmp_path: Path) -> None:
    setpoint = [
        (T0 - 5_000_000, 3e6, 0),  # published before the first step: value of step 0
        (T0 + 4_000_000, 4e6, 4_500_000),  # stamped at step 4
        (0, 5e6, 8_200_000),  # unstamped, received after step 7's pressure (bag time 8e6)
    ]
    run = read_run(_hand_written_bag(tmp_path / "bag", setpoint=setpoint))
    assert list(run.setpoint) == [3e6] * 4 + [4e6] * 3 + [5e6] * 3
    assert list(run.pressure) == [1e6 + k for k in range(10)]
    assert np.allclose(run.u_alpha, 0.01 * np.arange(10))
    assert np.allclose(run.u_v, 0.1 * np.arange(10))
    assert run.metadata["held_samples"]["/pressure_setpoint"] == 7
    assert run.metadata["aligned_by_bag_time"] == {"/pressure_setpoint": 1}
    assert run.u_v.dtype == np.float64


def test_missing_pressure_steps_are_held(tmp_path: Path) -> None:
    stamps = [T0 + k * 1_000_000 for k in (0, 1, 2, 5, 6)]
    path = _hand_written_bag(tmp_path / "bag", pressure_stamps=stamps, setpoint=[(0, 3e6, 0)])
    run = read_run(path)
    assert len(run.t) == 7  # steps 0..6
    assert list(run.pressure) == [1e6, 1e6 + 1, 1e6 + 2, 1e6 + 2, 1e6 + 2, 1e6 + 3, 1e6 + 4]
    assert run.metadata["held_samples"]["/pressure"] == 2


def test_namespaced_recording_is_found_and_ambiguity_refused(tmp_path: Path) -> None:
    path = _hand_written_bag(tmp_path / "ns", prefix="/press1", setpoint=[(0, 3e6, 0)])
    run = read_run(path)
    assert run.metadata["namespace"] == "/press1"
    assert run.metadata["topics"]["pressure"] == "/press1/pressure"
    with pytest.raises(BagError, match=r"no messages on /other/pressure|lacks /other/pressure"):
        read_run(path, namespace="other")

    two = tmp_path / "two"
    with BagWriter(two) as bag:
        for prefix in ("/a", "/b"):
            bag.add_topic(f"{prefix}/pressure", topics.FLUID_PRESSURE)
            bag.write(f"{prefix}/pressure", encode_fluid_pressure(0, 1e6), 1)
    with pytest.raises(BagError, match=r"several namespaces \(/a, /b\)"):
        read_run(two)


def test_clock_and_string_helpers_decode_with_rosbags(tmp_path: Path) -> None:
    from hydro_press_control.bag.typestore import deserialize

    assert deserialize(encode_clock(1_500_000_001), topics.CLOCK).clock.nanosec == 500_000_001
    assert deserialize(string_cdr("a: 1"), topics.STRING).data == "a: 1"
    assert LATCHED_QOS.depth == 1


def test_compare_series_of_a_bag_and_its_source(tmp_path: Path) -> None:
    run = closed_form_run()
    write_run_bag(run, tmp_path / "bag")
    back = read_run(tmp_path / "bag")
    differences = compare_series(run, back)
    assert set(differences) >= {"pressure", "u_alpha", "q_in", "alpha"}
    assert max(d.max_abs for d in differences.values()) == 0.0


@pytest.mark.parametrize("mode", ["nominal", "smooth"])
def test_simulator_run_through_a_bag_keeps_every_metric(tmp_path: Path, mode: str) -> None:
    from hydro_press_control.profiles import Segment, SetpointProfile
    from hydro_press_control.simulation import simulate

    profile = SetpointProfile("short", 1.0e6, 1.2, (Segment(0.2, 7.0e6),))
    run = simulate(profile, mode=mode)
    write_run_bag(run, tmp_path / "bag")
    back = read_run(tmp_path / "bag")
    assert back.label == mode
    assert back.metadata["limits_source"].startswith("bag parameters")
    assert back.limits == run.limits
    expected = compute_metrics(run)
    assert compute_metrics(back) == expected
    assert expected["steps"][0]["size_bar"] == pytest.approx(60.0)
