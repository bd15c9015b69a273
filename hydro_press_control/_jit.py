"""Optional numba compilation of the numerical core.

Every numerical kernel of the core is written once, in plain Python over floats and numpy
arrays, and decorated with :func:`njit`.  With numba installed the kernels are compiled (and
cached on disk); setting ``HYDRO_PRESS_NO_JIT=1`` runs exactly the same code uncompiled, which is
how the benchmarks measure the speed-up and how a machine without numba still runs the package.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])
G = TypeVar("G", bound=Callable[..., Any])
R = TypeVar("R")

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


def source_stamp(package: Path | None = None) -> str:
    """A hash of every module's source in the package (16 hex digits).

    numba invalidates a cached kernel when *its own* file changes, not when a kernel it inlines
    from another file does (the governor's prediction inlines the controller's law): a changed
    ``controller.py`` would leave the governor's cached prediction on the old law.  Keying the
    cache directory by the whole package's source makes any change compile afresh.
    """
    root = package or Path(__file__).resolve().parent
    digest = hashlib.blake2b(digest_size=8)
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def cache_dir(stamp: str) -> Path:
    """Where the compiled kernels of the package with source ``stamp`` are cached.

    ``$NUMBA_CACHE_DIR/<stamp>`` if the variable is set, else
    ``$XDG_CACHE_HOME/hydro_press_control/numba/<stamp>`` (``~/.cache`` without it).
    """
    base = (
        os.environ.get("NUMBA_CACHE_DIR")
        or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        / "hydro_press_control"
        / "numba"
    )
    return Path(base) / stamp


if _numba is not None:  # before any kernel is decorated: numba reads it when caching is set up
    _numba.config.CACHE_DIR = str(cache_dir(source_stamp()))


def njit(func: F, cache: bool = True, forceinline: bool = False) -> F:
    """Compile ``func`` in nopython mode with an on-disk cache, or return it unchanged.

    ``cache=False`` compiles without the cache (for a kernel numba cannot cache, such as a
    closure; the cached kernels calling it are still cached).  ``forceinline`` has LLVM inline
    every call of ``func`` (for a kernel called in an inner loop with a long argument list: a
    record's fields are passed one by one).  The original Python function stays reachable as
    ``func.py_func`` in both cases.
    """
    if _numba is None:
        func.py_func = func  # type: ignore[attr-defined]
        return func
    compile_with = _numba.njit(
        cache=cache, fastmath=False, error_model="numpy", forceinline=forceinline
    )
    return compile_with(func)


def overload(func: Callable[..., Any]) -> Callable[[G], G]:
    """Register the decorated typing function as numba's implementation of ``func``.

    The decorated function receives numba *types* and returns the implementation to compile
    (see ``numba.extending.overload``); plain Python keeps calling ``func`` itself.  Without
    numba this registers nothing.
    """

    def register(typing_function: G) -> G:
        if _numba is not None:
            from numba.extending import overload as numba_overload

            numba_overload(func)(typing_function)
        return typing_function

    return register


def entry_point(func: Callable[..., R], *example_args: Any) -> Callable[..., R]:
    """The compiled code of the kernel ``func`` for the types of ``example_args``.

    Calling a numba dispatcher types every argument anew on each call, which for a
    ``NamedTuple`` record costs about a microsecond per record; the returned entry point skips
    that and only converts the arguments to the types of ``example_args`` (the records'
    builders fix every field's type): a number of another type is converted like ``float()``
    does, anything else raises ``TypeError``.  Without numba ``func`` itself is returned.
    """
    if _numba is None:
        return func
    signature = tuple(_numba.typeof(arg) for arg in example_args)
    func.compile(signature)  # type: ignore[attr-defined]  # a numba dispatcher
    return func.overloads[signature].entry_point  # type: ignore[attr-defined]  # a dispatcher
