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


@pytest.mark.parametrize(
    "fact", [f for f in doc_tables.FACTS if not f.slow], ids=lambda f: f.text[:30]
)
def test_a_number_in_the_prose_is_what_the_tools_print(runs: Runs, fact) -> None:
    assert doc_tables.fact_holds(fact, runs), f"{fact.path} should say: {fact.expected(runs)}"


def test_a_sentence_with_a_stale_number_is_caught(runs: Runs, tmp_path: Path) -> None:
    (tmp_path / "docs").mkdir()
    text = (ROOT / "docs" / "case_studies.md").read_text()
    assert "(10 plateaus,\n" not in text  # the check reads across line breaks
    (tmp_path / "docs" / "case_studies.md").write_text(text.replace("(10 plateaus", "(9 plateaus"))
    (fact,) = [f for f in doc_tables.FACTS if f.text.startswith("({plateaus}")]
    assert not doc_tables.fact_holds(fact, runs, tmp_path)
    assert doc_tables.fact_holds(fact, runs, ROOT)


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


def test_a_study_table_counts_the_worst_step_of_each_run_with_its_interval(tmp_path: Path) -> None:
    import csv
    import json

    fields = ["governor", "profile", "status", "steps", "plateau_end_error_max_bar"]
    fields += ["valve_power_loss.energy_kj", "press_plant.command_delay", "stall_count"]
    fields += [f"violations.{c}.count" for c in ("u_alpha", "du_alpha", "u_v", "du_v")]
    with (tmp_path / "runs.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fields)
        w.writeheader()
        for overshoots, delay in (([1.0, 5.0], 0.0), ([2.0, None], 0.002), ([0.0], 0.0)):
            steps = json.dumps([{"overshoot_pct": o} for o in overshoots])
            counts = [0, 0, 0, 4 if delay else 0]  # the delayed run violates du_v
            row = ["smooth", "stairs", "ok", steps, 0.1, 1.5, delay, 0, *counts]
            w.writerow(dict(zip(fields, row, strict=True)))
        row = ["smooth", "stairs", "failed", "[]", "", "", 0.0, "", "", "", "", ""]
        w.writerow(dict(zip(fields, row, strict=True)))
    table = doc_tables.study_table(tmp_path).splitlines()
    # of the 3 completed runs 1 violates, none stalls, 1 has a step above 3 % (Wilson 95 %
    # intervals [6.1, 79.2] and [0, 56.1] %); worst steps 5, 2, 0 %
    assert table[2] == (
        "| smooth | stairs | 3 | 33.3 [6.1, 79.2] | 0.0 [0.0, 56.1] | 33.3 [6.1, 79.2] "
        "| 2.0 / 4.7 / 5.0 | 0.100 / 0.100 / 0.100 | 1.50 / 1.50 / 1.50 |"
    )
    by = doc_tables.study_table(tmp_path, ["press_plant.command_delay"]).splitlines()
    assert by[0].startswith("| governor | profile | command_delay | runs |")
    assert [row.split(" | ")[2:4] for row in by[2:]] == [["0.0", "2"], ["0.002", "1"]]
    only = doc_tables.study_table(tmp_path, where={"press_plant.command_delay": 0.002})
    assert only.splitlines()[2].split(" | ")[2:4] == ["1", "100.0 [20.7, 100.0]"]
