"""Plain-text tables of the command-line programs: one number helper, one table formatter."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar

R = TypeVar("R")


def num(value: float | None, fmt: str, unit: str = "") -> str:
    """``value`` formatted with ``fmt`` (and `` unit``); ``-`` for None.

    The ``-`` is as wide as the field width of ``fmt`` (``"7.3f"``: 7), so that a missing value
    keeps its column aligned.
    """
    if value is None:
        width = fmt.split(".")[0]
        return "-".rjust(int(width) if width.isdigit() else 1)
    return f"{format(value, fmt)}{' ' + unit if unit else ''}"


@dataclass(frozen=True)
class Column(Generic[R]):
    """One column: its title, width, alignment (``>``, ``<``) and the cell text of a row."""

    title: str
    width: int
    cell: Callable[[R], object]
    align: str = ">"

    def format(self, text: object) -> str:
        """``text`` padded to the column."""
        return f"{text!s:{self.align}{self.width}}"


def table_lines(columns: Sequence[Column[R]], rows: Iterable[R]) -> list[str]:
    """The lines of a table: the titles, a rule as long, one line per row (cells by spaces)."""
    header = " ".join(c.format(c.title) for c in columns)
    lines = [header, "-" * len(header)]
    lines += [" ".join(c.format(c.cell(row)) for c in columns) for row in rows]
    return lines
