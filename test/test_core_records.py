"""The kernels' records: built whole from a parameter set, typed as the compiled kernels want."""

from __future__ import annotations

import math
import subprocess
import sys
from typing import Any, NamedTuple

import pytest

from hydro_press_control import topics
from hydro_press_control._jit import JIT_ENABLED, entry_point, njit
from hydro_press_control.controller import controller_constants
from hydro_press_control.governor import PredictionConstants, prediction_constants
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    PlantParameters,
    config_dir,
)
from hydro_press_control.plant import plant_constants
from hydro_press_control.records import (
    ControllerOutput,
    ControllerState,
    Measurement,
    record_builder,
)


def records() -> list[NamedTuple]:
    out: list[NamedTuple] = []
    for path in (None, config_dir() / "paper.yaml"):
        plant, controller, governor = (
            PlantParameters.default(),
            ControllerParameters.default(),
            GovernorParameters.default(),
        )
        if path is not None:  # an override file: the paper's design over the defaults
            controller = ControllerParameters.from_file(path, base=controller)
            governor = GovernorParameters.from_file(path, base=governor)
        out += [
            plant_constants(plant),
            controller_constants(controller),
            prediction_constants(governor, controller),
        ]
    return out


@pytest.mark.parametrize("record", records(), ids=lambda r: type(r).__name__)
def test_every_field_is_a_finite_python_number(record: Any) -> None:
    # the compiled entry points take the field types of the first record they saw: the builders
    # fix them (float, or int for the codes and counts), and nothing is left unset
    for name, value in zip(record._fields, record, strict=True):
        assert type(value) in (float, int), name
        assert math.isfinite(value), name


def test_the_prediction_record_holds_nothing_the_controller_record_holds() -> None:
    controller = ControllerParameters.default()
    shared = set(PredictionConstants._fields) & set(controller_constants(controller)._fields)
    assert shared == set()


def test_the_controller_state_is_the_topic_layout() -> None:
    assert len(ControllerState._fields) == len(topics.CONTROLLER_STATE_NAMES)
    assert ControllerState() == (0.0,) * len(topics.CONTROLLER_STATE_NAMES)


@njit
def _pressure_twice(m: Measurement) -> float:
    return 2.0 * m.pressure


@pytest.mark.skipif(not JIT_ENABLED, reason="numba is off")
def test_an_entry_point_converts_numbers_and_refuses_what_is_none() -> None:
    kernel = entry_point(_pressure_twice, Measurement(*(0.0,) * 7))
    assert kernel(Measurement(3, 0, 0, 0, 0, 0, 0)) == 6.0  # an int is converted
    with pytest.raises(TypeError):
        kernel(Measurement("x", 0, 0, 0, 0, 0, 0))  # type: ignore[arg-type]  # on purpose
    with pytest.raises(TypeError):
        kernel((1.0, 2.0))  # not a 7-field record


def test_the_control_core_imports_neither_the_simulator_nor_the_bags() -> None:
    # a hardware driver uses the controller and the governor without the simulated press
    code = (
        "import sys\n"
        "import hydro_press_control.governor, hydro_press_control.controller\n"
        "import hydro_press_control.parameters, hydro_press_control.records\n"
        "bad = [m for m in ('plant', 'simulation', 'series', 'bag', 'metrics')\n"
        "       if 'hydro_press_control.' + m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300
    )
    assert result.stdout.strip() == ""


def test_records_are_built_by_field_name_whatever_the_order() -> None:
    build = record_builder(ControllerOutput, ("q_valve", "u_v", "u_alpha", "q_pump", "q_in"), "x")
    assert build((5.0, 2.0, 1.0, 4.0, 3.0)) == ControllerOutput(1.0, 2.0, 3.0, 4.0, 5.0)
    # a field no value gives takes its default
    state = record_builder(ControllerState, ("reference_prev", "disturbance"), "x")((7.0, 2.0))
    assert state == ControllerState(disturbance=2.0, reference_prev=7.0)


def test_a_signal_without_its_record_field_is_refused_naming_both() -> None:
    with pytest.raises(TypeError, match=r"Measurement from topic t: pump_pressure no field"):
        record_builder(Measurement, (*Measurement._fields, "pump_pressure"), "topic t")
    with pytest.raises(TypeError, match=r"no value for valve_velocity"):
        record_builder(Measurement, Measurement._fields[:-1], "topic t")
