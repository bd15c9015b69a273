"""The run table on disk: Parquet parts written as batches finish, merged into ``runs.parquet``.

A study writes each finished batch of rows at once to ``<out>/parts/part-<first>-<last>.parquet``
(through a temporary file and a rename, so a part is whole or absent), which is what an
interrupted study keeps and ``--resume`` reads back.  :func:`merge_parts` makes the final table,
one row per run in run order; columns that are null in one part and typed in another are unified
by pyarrow's type promotion.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

PARTS_DIR = "parts"


def part_path(out_dir: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """Where the part of ``rows`` goes (named by its first and last run)."""
    runs = [r["run"] for r in rows]
    return out_dir / PARTS_DIR / f"part-{min(runs):07d}-{max(runs):07d}.parquet"


def write_part(out_dir: Path, rows: Sequence[dict[str, Any]]) -> Path:
    """Write one finished batch atomically; returns its path."""
    path = part_path(out_dir, rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(pa.Table.from_pylist(list(rows)), tmp)
    os.replace(tmp, path)
    return path


def part_files(out_dir: Path) -> list[Path]:
    """The whole parts of a study directory (temporary files of an interrupted write ignored)."""
    return sorted((out_dir / PARTS_DIR).glob("part-*.parquet"))


def read_parts(out_dir: Path) -> pa.Table | None:
    """All parts as one table in run order (None when there are none)."""
    files = part_files(out_dir)
    if not files:
        return None
    tables = [pq.read_table(f) for f in files]
    table = pa.concat_tables(tables, promote_options="permissive")
    return table.take(pc.sort_indices(table, sort_keys=[("run", "ascending")]))


def finished_runs(out_dir: Path) -> set[int]:
    """Indices of the runs already in the parts."""
    runs: set[int] = set()
    for f in part_files(out_dir):
        runs.update(pq.read_table(f, columns=["run"]).column("run").to_pylist())
    return runs


def merge_parts(out_dir: Path, write_csv: bool = True) -> pa.Table:
    """Write ``runs.parquet`` (and ``runs.csv``) from the parts; returns the table."""
    table = read_parts(out_dir)
    if table is None:
        raise FileNotFoundError(f"{out_dir / PARTS_DIR}: no finished runs")
    pq.write_table(table, out_dir / "runs.parquet")
    if write_csv:
        pacsv.write_csv(table, out_dir / "runs.csv")
    return table


def read_runs(path: str | os.PathLike[str]) -> pa.Table:
    """Read a ``runs.parquet``."""
    return pq.read_table(path)


def columns(table: pa.Table) -> dict[str, list[Any]]:
    """The table as column name -> list of Python values."""
    return table.to_pydict()
