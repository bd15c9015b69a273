"""``--help`` of the node executables: usage and parameters, printed before rclpy starts.

A node executable takes ROS arguments only (``--ros-args -p name:=value --params-file FILE
-r from:=to``).  ``-h`` or ``--help`` outside a ``--ros-args`` scope prints what the node is,
how to start it and its parameters with unit, default and range, and exits with status 0: no
context, no node, no file is created (a recorder asked for help writes no bag).
"""

from __future__ import annotations

import sys
import textwrap
from collections.abc import Sequence
from typing import Any

from hydro_press_control.node_parameters import NODE_SETS, NodeParameterSet
from hydro_press_control.parameters import ParameterError, ParameterSet, ParamSpec

__all__ = ["exit_if_help", "help_requested", "summary_of", "usage_text"]

HELP_FLAGS = frozenset({"-h", "--help"})


def user_arguments(args: Sequence[str]) -> list[str]:
    """The arguments of ``args`` (``argv`` without the program) outside ``--ros-args`` scopes.

    rcl's scoping: ``--ros-args`` opens a scope that runs to a lone ``--`` or the end.
    """
    user: list[str] = []
    in_ros = False
    for arg in args:
        if arg == "--ros-args":
            in_ros = True
        elif in_ros and arg == "--":
            in_ros = False
        elif not in_ros:
            user.append(arg)
    return user


def help_requested(args: Sequence[str]) -> bool:
    """Whether ``args`` (without the program name) ask for ``-h`` / ``--help``."""
    return any(arg in HELP_FLAGS for arg in user_arguments(args))


def _node_set(name: str) -> type[NodeParameterSet] | None:
    return next((cls for cls in NODE_SETS if cls.NODE_NAME == name), None)


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, tuple):
        return "[" + ", ".join(value) + "]"
    return repr(value) if isinstance(value, str) else str(value)


def _parameter_lines(parameter_set: type[ParameterSet]) -> list[str]:
    try:
        defaults = parameter_set.default().to_dict()
    except ParameterError:  # a broken config/ must not hide the help
        defaults = {}
    lines = []
    spec: ParamSpec
    for name, spec in parameter_set.specs().items():
        unit = "" if spec.unit in ("", "-") else f" [{spec.unit}]"
        default = f" = {_value(defaults[name])}" if name in defaults else ""
        notes = []
        if spec.kind in (int, float) or spec.choices:
            notes.append(spec.describe_range())
        if spec.read_only:
            notes.append("read-only")
        text = spec.description + (f" ({'; '.join(notes)})" if notes else "")
        lines.append(f"  {name}{unit}{default}")
        lines.extend(textwrap.wrap(text, 96, initial_indent="      ", subsequent_indent="      "))
    return lines


def summary_of(name: str, doc: str | None) -> str:
    """The first paragraph of a node module's docstring ``doc``, as plain text."""
    first = (doc or "").strip().split("\n\n")[0]
    first = first.removeprefix(f"``{name}``:").strip()
    text = " ".join(first.replace("``", "").split())
    return text[:1].upper() + text[1:]


def usage_text(name: str, summary: str) -> str:
    """The help of the node executable ``name``: usage, ``summary`` and its parameters."""
    lines = [
        f"usage: {name} [-h] [--ros-args [-p NAME:=VALUE]... [--params-file FILE]..."
        " [-r FROM:=TO]...]",
        "",
        *textwrap.wrap(" ".join(summary.split()), 100),
        "",
        "  ros2 run hydro_press_control " + name + " --ros-args --params-file FILE",
        "  ros2 param describe /" + name + " NAME   (on a running node)",
        "",
        "A parameter file's section for this node (/**/" + name + ") may give any subset of",
        "the parameters below; the others keep their defaults.",
    ]
    node_set = _node_set(name)
    if node_set is not None:
        for title, parameter_set in (("node parameters", node_set), ("model", node_set.CORE)):
            if parameter_set.specs():
                heading = f"{title} ({parameter_set.__name__}):"
                lines += ["", heading, *_parameter_lines(parameter_set)]
    return "\n".join(lines) + "\n"


def exit_if_help(name: str, doc: str | None, args: Sequence[str] | None) -> None:
    """Print :func:`usage_text` and exit 0 if ``args`` ask for help.

    ``doc`` is the node module's docstring (its first paragraph is the summary); ``args`` a
    command line as ``rclpy.init`` takes it, the program first (default ``sys.argv``).
    """
    if help_requested(list(sys.argv if args is None else args)[1:]):
        sys.stdout.write(usage_text(name, summary_of(name, doc)))
        sys.exit(0)
