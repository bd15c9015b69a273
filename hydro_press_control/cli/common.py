"""What the command-line programs share.

Error reporting (``program: error: ...``, exit 2), the ``--case``/``--profile`` and ``--params``
options of the offline programs with their loading, output directories checked up front and
quiet pipes.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    PlantParameters,
)
from hydro_press_control.parameters import load_parameter_sets as load_parameter_sets
from hydro_press_control.profiles import SetpointProfile, builtin_profiles, load_profile

F = TypeVar("F", bound=Callable[..., int])
#: Exit status after the reader of the output went away (128 + SIGPIPE, as a shell reports).
BROKEN_PIPE_STATUS = 141
#: Exit status of a mistake in the command line or its input files (as argparse's).
USAGE_ERROR = 2


def error(program: str, message: object, *, profiles_hint: bool = False) -> int:
    """Print ``program: error: message`` on stderr; return :data:`USAGE_ERROR`.

    With ``profiles_hint``, an unknown profile is followed by the list of built-in ones.
    """
    print(f"{program}: error: {message}", file=sys.stderr)
    if profiles_hint and "unknown profile" in str(message):
        print(f"built-in profiles: {', '.join(builtin_profiles())}", file=sys.stderr)
    return USAGE_ERROR


def print_json(payload: object) -> None:
    """Write ``payload`` to stdout as indented JSON with a final newline."""
    json.dump(payload, sys.stdout, indent=2)
    sys.stdout.write("\n")


def add_profile_options(parser: argparse.ArgumentParser, case_help: str) -> None:
    """``--case NAME`` (default ``violent``) or ``--profile FILE``: the setpoint profile."""
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--case", default="violent", help=case_help)
    source.add_argument("--profile", metavar="FILE", help="a setpoint profile YAML file")


def profile_of(args: argparse.Namespace) -> SetpointProfile:
    """The profile that :func:`add_profile_options` chose."""
    return load_profile(args.profile) if args.profile else load_profile(args.case)


def add_params_option(parser: argparse.ArgumentParser, extra_help: str = "") -> None:
    """``--params FILE``: parameter sets over the defaults (see :func:`load_parameter_sets`)."""
    parser.add_argument(
        "--params",
        metavar="FILE",
        help="ROS parameters file overriding the defaults (sections press_plant, "
        f"pressure_controller, reference_governor){extra_help}",
    )


def case_of(
    args: argparse.Namespace,
) -> tuple[SetpointProfile, PlantParameters, ControllerParameters, GovernorParameters]:
    """The run that :func:`add_profile_options` and :func:`add_params_option` chose.

    The profile (``--case`` or ``--profile``), then the plant, controller and governor sets
    (the defaults, overridden by ``--params``).
    """
    return (profile_of(args), *load_parameter_sets(args.params))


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
