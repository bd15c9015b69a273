"""The floors of docs/architecture.md: no module imports from a floor above its own."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "hydro_press_control"

#: The floors, lowest first; a module is on the floor of its first matching name (core: the rest).
FLOORS: list[tuple[str, tuple[str, ...]]] = [
    ("core", ()),
    ("protocol", ("loop", "bag")),
    ("ROS glue", ("nodes",)),
    ("tools", ("study", "plots", "identification", "doc_tables")),
    ("programs", ("cli",)),
]


def floor_of(module: str) -> int:
    """The floor index of ``hydro_press_control.<module...>``."""
    top = module.split(".")[1] if "." in module else ""
    for index, (_name, members) in enumerate(FLOORS):
        if top in members:
            return index
    return 0


def _imports(path: Path) -> set[str]:
    """Every ``hydro_press_control`` module ``path`` imports, at any depth of the code."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
    return {name for name in found if name.startswith("hydro_press_control.")}


def _modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        out.append((".".join(parts).removesuffix(".__init__"), path))
    return out


@pytest.mark.parametrize("module, path", _modules(), ids=lambda x: str(x).split("/")[-1])
def test_no_import_runs_up_a_floor(module: str, path: Path) -> None:
    mine = floor_of(module)
    upward = sorted(name for name in _imports(path) if floor_of(name) > mine)
    assert not upward, f"{module} ({FLOORS[mine][0]}) imports from above: {', '.join(upward)}"


def test_the_floors_are_those_of_the_architecture_page() -> None:
    assert floor_of("hydro_press_control.study.spec") < floor_of("hydro_press_control.cli.common")
    assert floor_of("hydro_press_control.sensor_faults") == 0
    assert floor_of("hydro_press_control.nodes.messages") > floor_of("hydro_press_control.bag.cdr")
