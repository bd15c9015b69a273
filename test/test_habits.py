"""Code habits checked over the package: no silent ``except Exception``."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "hydro_press_control"
BROAD = {"Exception", "BaseException"}
#: Calls that say what was caught (a log line, a warning, a recorded error).
REPORTS = {"warning", "warn", "error", "exception", "fatal", "malformed", "_fail"}
#: Broad handlers still silent, by file: the recorder's progress publish and its publisher
#: lookup (``nodes/bag_recorder.py``), to go with the recorder's handshake rework.  The count is
#: exact: a new silent handler fails, and so does fixing one without updating this table.
KNOWN_SILENT = {"nodes/bag_recorder.py": 2}


def _is_broad(handler: ast.ExceptHandler) -> bool:
    kinds = handler.type
    if kinds is None:
        return True
    names = kinds.elts if isinstance(kinds, ast.Tuple) else [kinds]
    return any(isinstance(n, ast.Name) and n.id in BROAD for n in names)


def _is_silent(handler: ast.ExceptHandler) -> bool:
    """Neither re-raises, nor uses the error, nor reports anything."""
    for node in ast.walk(ast.Module(body=handler.body, type_ignores=[])):
        if isinstance(node, ast.Raise):
            return False
        if isinstance(node, ast.Name) and handler.name and node.id == handler.name:
            return False
        if isinstance(node, ast.Call):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if name in REPORTS:
                return False
    return True


def silent_handlers() -> dict[str, list[int]]:
    """``file -> lines`` of the package's silent broad exception handlers."""
    found: dict[str, list[int]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ExceptHandler) and _is_broad(node) and _is_silent(node):
                found.setdefault(str(path.relative_to(PACKAGE)), []).append(node.lineno)
    return found


def test_no_broad_exception_handler_is_silent() -> None:
    found = silent_handlers()
    assert {name: len(lines) for name, lines in found.items()} == KNOWN_SILENT, found


def test_the_check_sees_a_silent_handler() -> None:
    code = "try:\n    f()\nexcept Exception:\n    pass\n"
    handler = next(n for n in ast.walk(ast.parse(code)) if isinstance(n, ast.ExceptHandler))
    assert _is_broad(handler) and _is_silent(handler)
    code = "try:\n    f()\nexcept Exception as err:\n    log.warning(str(err))\n"
    handler = next(n for n in ast.walk(ast.parse(code)) if isinstance(n, ast.ExceptHandler))
    assert not _is_silent(handler)
