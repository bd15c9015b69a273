"""The compiled kernels' cache follows the whole package's source, not one file's."""

from __future__ import annotations

from pathlib import Path

import pytest

from hydro_press_control import _jit


def test_any_module_change_gives_a_new_cache_directory(tmp_path: Path) -> None:
    package = tmp_path / "pkg"
    (package / "loop").mkdir(parents=True)
    (package / "controller.py").write_text("def law(x):\n    return 2 * x\n")
    (package / "governor.py").write_text("from controller import law\n")
    (package / "loop" / "step.py").write_text("X = 1\n")
    first = _jit.source_stamp(package)
    assert _jit.source_stamp(package) == first  # deterministic
    # the governor's file is unchanged, the law it inlines is not: a new stamp
    (package / "controller.py").write_text("def law(x):\n    return 3 * x\n")
    second = _jit.source_stamp(package)
    assert second != first
    (package / "loop" / "step.py").write_text("X = 2\n")
    assert _jit.source_stamp(package) not in (first, second)


def test_the_cache_directory_is_keyed_by_the_stamp(monkeypatch, tmp_path: Path) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
    assert _jit.cache_dir("0123abcd") == tmp_path / "numba" / "0123abcd"
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _jit.cache_dir("0123abcd") == tmp_path / "xdg" / "hydro_press_control" / "numba" / (
        "0123abcd"
    )


def test_numba_caches_under_this_sources_stamp() -> None:
    numba = pytest.importorskip("numba")
    if not _jit.JIT_ENABLED:
        pytest.skip("kernels not compiled (HYDRO_PRESS_NO_JIT)")
    assert Path(numba.config.CACHE_DIR).name == _jit.source_stamp()
