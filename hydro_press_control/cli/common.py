"""What the command-line programs share: output directories checked up front, quiet pipes."""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

F = TypeVar("F", bound=Callable[..., int])
#: Exit status after the reader of the output went away (128 + SIGPIPE, as a shell reports).
BROKEN_PIPE_STATUS = 141


def output_dir_problem(path: str | os.PathLike[str], option: str) -> str | None:
    """Why ``path`` cannot take output files (None if it can): checked before any work.

    The directory is created if it does not exist (with its parents).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        return f"{option} {path}: exists and is not a directory"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        return f"{option} {path}: cannot create the directory: {err.strerror or err}"
    if not os.access(path, os.W_OK | os.X_OK):
        return f"{option} {path}: the directory is not writable"
    return None


def quiet_broken_pipe(main: F) -> F:
    """Make ``main`` end quietly when its output pipe closes (``... | head``).

    The rest of the output goes to ``/dev/null`` (so that Python's final flush does not fail
    again) and the status is :data:`BROKEN_PIPE_STATUS`.
    """

    @functools.wraps(main)
    def wrapper(*args: object, **kwargs: object) -> int:
        try:
            status = main(*args, **kwargs)
            sys.stdout.flush()
            return status
        except BrokenPipeError:
            devnull = os.open(os.devnull, os.O_WRONLY)
            try:
                os.dup2(devnull, sys.stdout.fileno())
            except (OSError, ValueError):
                pass
            finally:
                os.close(devnull)
            return BROKEN_PIPE_STATUS

    return wrapper  # type: ignore[return-value]
