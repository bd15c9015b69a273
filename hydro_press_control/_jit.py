"""Optional numba compilation of the numerical core.

Every numerical kernel of the core is written once, in plain Python over floats and numpy
arrays, and decorated with :func:`njit`.  With numba installed the kernels are compiled (and
cached on disk); setting ``HYDRO_PRESS_NO_JIT=1`` runs exactly the same code uncompiled, which is
how the benchmarks measure the speed-up and how a machine without numba still runs the package.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from types import ModuleType
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

JIT_DISABLED = os.environ.get("HYDRO_PRESS_NO_JIT", "") not in ("", "0")

_numba: ModuleType | None
try:  # pragma: no cover - depends on the environment
    if JIT_DISABLED:
        raise ImportError("disabled by HYDRO_PRESS_NO_JIT")
    import numba

    _numba = numba
except ImportError:  # pragma: no cover - depends on the environment
    _numba = None

#: True when the kernels are compiled by numba.
JIT_ENABLED = _numba is not None


def njit(func: F) -> F:
    """Compile ``func`` in nopython mode with an on-disk cache, or return it unchanged.

    The original Python function stays reachable as ``func.py_func`` in both cases.
    """
    if _numba is None:
        func.py_func = func  # type: ignore[attr-defined]
        return func
    compiled: F = _numba.njit(cache=True, fastmath=False, error_model="numpy")(func)
    return compiled
