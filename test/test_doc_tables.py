"""The docs' case-study and bound tables are what the tools print (hydro_press_control.doc_tables).

The simulator tables are regenerated and compared whole (a run takes ~0.1-0.5 s); of the bound
tables, whose linear programs take seconds per case, the rows of case 2 on the default design
are recomputed (``python -m hydro_press_control.doc_tables --check`` checks them all).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hydro_press_control import doc_tables
from hydro_press_control.doc_tables import TABLES_BY_NAME, Runs

ROOT = doc_tables.repository_root()
FAST = [t for t in doc_tables.TABLES if not t.slow]


@pytest.fixture(scope="module")
def runs() -> Runs:
    return Runs()  # shared: each run once


@pytest.mark.parametrize("table", FAST, ids=lambda t: t.name)
def test_a_simulator_table_in_the_docs_is_the_generated_one(runs: Runs, table) -> None:
    text = (ROOT / table.path).read_text()
    assert doc_tables.current(text, table.name) == table.build(runs), (
        f"{table.path}: table {table.name} differs from the tools' output: run "
        f"python -m hydro_press_control.doc_tables --only {table.name}"
    )


def test_the_bound_tables_rows_of_case_2_are_what_the_bound_gives(runs: Runs) -> None:
    text = (ROOT / "docs" / "bound.md").read_text()
    cases = doc_tables.current(text, "bound_cases")
    (row,) = doc_tables.bound_case_rows("violent", runs.bound("violent", "default"))
    assert "| " + " | ".join(row) + " |" in cases.splitlines()
    ratios = doc_tables.current(text, "bound_ratios")
    row = doc_tables.bound_ratio_row(runs, "default", "violent", None)
    assert "| " + " | ".join(row) + " |" in ratios.splitlines()
    assert len(ratios.splitlines()) == 2 + len(doc_tables.BOUND_RATIO_RUNS)


def test_check_mode_names_a_stale_table_and_the_rewrite_fixes_it(
    runs: Runs, tmp_path: Path, capsys
) -> None:
    table = TABLES_BY_NAME["readme_case2"]
    (tmp_path / "README.md").write_text(
        (ROOT / "README.md").read_text().replace("| nominal RG | 0.", "| nominal RG | 9.")
    )
    args = ["--only", table.name, "--root", str(tmp_path)]
    assert doc_tables.main(["--check", *args], runs) == 1
    assert "differs: README.md: readme_case2" in capsys.readouterr().err
    assert doc_tables.main(args, runs) == 0
    assert doc_tables.main(["--check", *args], runs) == 0
    assert (tmp_path / "README.md").read_text() == (ROOT / "README.md").read_text()


def test_a_doc_without_its_markers_is_named(tmp_path: Path) -> None:
    shutil.copy(ROOT / "README.md", tmp_path / "README.md")
    text = (tmp_path / "README.md").read_text()
    with pytest.raises(ValueError, match="table nowhere: markers"):
        doc_tables.current(text, "nowhere")


def test_cells_round_as_the_docs_show_them() -> None:
    assert doc_tables.ratio(0.6912) == "0.69" and doc_tables.ratio(95.22) == "95.2"
    assert doc_tables.ratio(143.4) == "143" and doc_tables.fixed(None, 3, "never") == "never"
    violations = {"violations": {"du_v": {"count": 4, "max_ratio": 5.4034}}}
    assert doc_tables.violation(violations, "du_v") == "4 / 5.40"
