"""The command-line programs' one number helper and one table formatter."""

from __future__ import annotations

from hydro_press_control.cli import bound, demo, sim
from hydro_press_control.cli.table import Column, num, table_lines


def test_num_formats_and_keeps_a_missing_value_as_wide_as_its_field() -> None:
    assert num(1.23456, "7.3f") == "  1.235"
    assert num(None, "7.3f") == "      -"
    assert num(None, ".2f") == "-"
    assert num(2.5, ".1f", "bar") == "2.5 bar"
    assert num(None, ".1f", "bar") == "-"


def test_table_lines_pad_every_cell_under_its_title() -> None:
    columns = (
        Column("name", 6, lambda r: r[0], "<"),
        Column("value", 7, lambda r: num(r[1], ".2f")),
    )
    lines = table_lines(columns, [("a", 1.0), ("bb", None)])
    assert lines == ["name     value", "-" * 14, "a         1.00", "bb           -"]
    assert len({len(line) for line in lines}) == 1


def test_the_programs_tables_have_a_title_for_every_column() -> None:
    for columns in (sim.SIM_COLUMNS, demo.DEMO_COLUMNS, bound.BOUND_COLUMNS):
        assert all(len(c.title) <= c.width for c in columns)
        assert len({c.title for c in columns}) == len(columns)
