"""docs/architecture.md names every module of the package, and every module it names exists."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "hydro_press_control"
DOC = ROOT / "docs" / "architecture.md"


def _modules() -> set[str]:
    """Every module of the package, relative to it (``governor.py``, ``loop/step_gate.py``)."""
    return {
        p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob("*.py") if p.name != "__init__.py"
    }


def _ownership_table() -> str:
    text = DOC.read_text()
    start = text.index("## What each module owns")
    return text[start : text.index("\n## ", start + 1)]


def _named(table: str) -> set[str]:
    """Modules the table names: ``x.py`` in a row of its folder, or a folder's ``name`` entry."""
    named: set[str] = set()
    for row in table.splitlines():
        cells = row.split("|")
        if len(cells) < 3:
            continue
        first = cells[1]
        folder = re.fullmatch(r"\s*`(\w+)/`\s*", first)
        prefix = f"{folder.group(1)}/" if folder else ""
        for name in re.findall(r"`([\w/]+)\.py`", row):
            named.add(name + ".py" if "/" in name else prefix + name + ".py")
        if folder:  # a folder's row may name its modules without ``.py``: `step_gate`
            for name in re.findall(r"`(\w+)`", row):
                named.add(prefix + name + ".py")
    return named


def test_every_module_is_in_the_ownership_table() -> None:
    named = _named(_ownership_table())
    missing = sorted(m for m in _modules() if m not in named)
    assert not missing, f"docs/architecture.md does not say what these own: {missing}"


def test_every_module_the_doc_names_exists() -> None:
    table = _ownership_table()
    names = {m for m in re.findall(r"`([\w/]+\.py)`", table) if not m.startswith("test_")}
    modules = _modules()
    unknown = sorted(
        n
        for n in names
        if n not in modules and not any(m.endswith("/" + n) for m in modules) and "/" not in n
    )
    unknown += sorted(n for n in names if "/" in n and n not in modules)
    assert not unknown, f"docs/architecture.md names modules that do not exist: {unknown}"
