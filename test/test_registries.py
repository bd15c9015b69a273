"""Named choices: one table each, each name implemented, unknown names refused, docs generated."""

from __future__ import annotations

from pathlib import Path

import pytest

from hydro_press_control import controller, governor, registries
from hydro_press_control.errors import ParameterError
from hydro_press_control.node_parameters import ControllerNodeParameters, PlantNodeParameters
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    config_dir,
)
from hydro_press_control.registries import Registry

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- named choices: begin -->\n", "<!-- named choices: end -->"

#: Each registry with the table of the code that implements its names.
IMPLEMENTATIONS: list[tuple[Registry, tuple[str, ...]]] = [
    (registries.GOVERNOR_MODES, tuple(governor.MODE_FILTERS)),
    (registries.CONTROL_LAWS, controller.IMPLEMENTED_CONTROL_LAWS),
    (registries.ALLOCATORS, controller.IMPLEMENTED_ALLOCATORS),
    (registries.OBSERVER_FLOWS, controller.IMPLEMENTED_OBSERVER_FLOWS),
    (registries.PREDICTION_DISTURBANCES, governor.IMPLEMENTED_DISTURBANCES),
]


@pytest.mark.parametrize("registry, implemented", IMPLEMENTATIONS, ids=lambda r: str(r))
def test_every_name_has_an_implementation_and_every_implementation_a_name(
    registry: Registry, implemented: tuple[str, ...]
) -> None:
    assert sorted(registry.names) == sorted(implemented), registry.parameter
    registry.require_implemented(implemented, "its module")  # and does not raise


def test_a_mode_added_to_the_table_alone_is_refused_not_run_as_another(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    grown = Registry(
        registries.GOVERNOR_MODES.parameter,
        [(c.name, c.summary) for c in registries.GOVERNOR_MODES.choices] + [("fast", "new")],
    )
    monkeypatch.setattr(governor, "GOVERNOR_MODES", grown)
    with pytest.raises(ParameterError, match="no implementation of fast"):
        grown.require_implemented(governor.MODE_FILTERS, "governor.MODE_FILTERS")
    gov = governor.make_governor(GovernorParameters.default(), ControllerParameters.default())
    with pytest.raises(ParameterError, match="no implementation of fast"):
        gov.mode = "fast"
    assert gov.mode == "smooth"  # unchanged


def test_a_law_added_to_the_table_alone_is_refused_by_the_kernels_builder(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(controller, "IMPLEMENTED_CONTROL_LAWS", ("dob",))
    params = ControllerParameters.default().replace(control_law="pid_ff")
    with pytest.raises(ParameterError, match="no implementation of pid_ff"):
        controller.controller_constants(params)


@pytest.mark.parametrize(
    "make, parameter, registry",
    [
        (lambda: GovernorParameters.default().replace(mode="x"), "mode", "GOVERNOR_MODES"),
        (
            lambda: ControllerParameters.default().replace(allocator="x"),
            "allocator",
            "ALLOCATORS",
        ),
        (
            lambda: ControllerParameters.default().replace(control_law="x"),
            "control_law",
            "CONTROL_LAWS",
        ),
        (
            lambda: ControllerNodeParameters.default().replace(timing_mode="x"),
            "timing_mode",
            "TIMING_MODES",
        ),
        (
            lambda: PlantNodeParameters.default().replace(timing_mode="x"),
            "timing_mode",
            "TIMING_MODES",
        ),
    ],
)
def test_an_unknown_name_is_refused_at_parameter_time_with_the_known_ones(
    make, parameter: str, registry: str
) -> None:
    with pytest.raises(ParameterError) as err:
        make()
    text = str(err.value)
    assert f"{parameter} = 'x'" in text
    for name in getattr(registries, registry):
        assert repr(name) in text


def test_a_registry_names_its_choices_once_in_order() -> None:
    with pytest.raises(ValueError, match="listed twice"):
        Registry("p", [("a", ""), ("a", "")])
    modes = registries.GOVERNOR_MODES
    assert [modes.code(name) for name in modes] == list(range(len(modes)))
    with pytest.raises(ParameterError, match=r"mode = 'x' must be one of smooth, nominal"):
        modes.code("x")


def test_the_docs_table_is_the_one_generated_from_the_registries() -> None:
    text = (ROOT / "docs" / "nodes.md").read_text()
    table = text[text.index(BEGIN) + len(BEGIN) : text.index(END)]
    assert table == registries.choices_markdown(), "run: python -m hydro_press_control.registries"


def test_the_readme_and_the_governor_file_name_every_mode() -> None:
    lines = (ROOT / "README.md").read_text().splitlines()
    readme = next(line for line in lines if "reference_governor`" in line)
    lines = (config_dir() / "governor.yaml").read_text().splitlines()
    comment = next(line for line in lines if "mode:" in line)
    for mode in registries.GOVERNOR_MODES:
        assert f"`{mode}`" in readme
        assert mode in comment.split("#", 1)[1]
