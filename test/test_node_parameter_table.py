"""Node parameters: declared once, values in config/nodes.yaml, the docs table from the specs."""

from __future__ import annotations

from pathlib import Path

import pytest

from hydro_press_control.node_parameters import (
    NODE_SETS,
    PlantNodeParameters,
    ProfileNodeParameters,
    markdown_table,
)
from hydro_press_control.parameters import (
    ControllerParameters,
    ParameterError,
    config_dir,
    load_parameter_file,
)

DOCS = Path(__file__).resolve().parents[1] / "docs" / "nodes.md"
BEGIN, END = "<!-- node parameters: begin -->\n", "<!-- node parameters: end -->"


@pytest.mark.parametrize("cls", NODE_SETS, ids=lambda cls: cls.NODE_NAME)
def test_config_nodes_yaml_gives_every_node_parameter_exactly_once(cls) -> None:
    values = load_parameter_file(config_dir() / cls.CONFIG_FILE, cls.NODE_NAME)
    assert set(values) == set(cls.specs())
    cls.default()  # and validates
    assert not set(cls.specs()) & set(cls.CORE.specs())  # one name, one set


def test_the_docs_table_is_the_one_generated_from_the_specs() -> None:
    text = DOCS.read_text()
    assert BEGIN in text and END in text
    table = text[text.index(BEGIN) + len(BEGIN) : text.index(END)]
    assert table == markdown_table(), "run: python -m hydro_press_control.node_parameters"
    for cls in NODE_SETS:
        for name in cls.specs():
            assert f"`{name}`" in table


def test_read_only_flags_and_the_profile_sampling_at_the_controllers_ts() -> None:
    plant = PlantNodeParameters.specs()
    assert plant["timing_mode"].read_only and not plant["stop_time"].read_only
    assert ControllerParameters.specs()["Ts"].read_only
    profile = ProfileNodeParameters.default()
    assert profile.sample_period == ControllerParameters.default().Ts


def test_a_warn_threshold_above_its_error_threshold_is_refused() -> None:
    with pytest.raises(ParameterError, match=r"late_warn_fraction = 0\.5 must not exceed"):
        PlantNodeParameters.default().replace(late_warn_fraction=0.5, late_error_fraction=0.25)
