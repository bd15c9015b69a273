"""ROS 2 parameter files matched to nodes the way rcl does, and checked before rcl reads them.

A parameter file maps node names to ``ros__parameters``.  rcl (and so rclpy and rclcpp)
gives a node every section whose name matches the node's fully qualified name:

- a name without a leading ``/`` gets one (``pressure_controller`` is ``/pressure_controller``,
  which does **not** match ``/press1/pressure_controller``);
- nested keys join with ``/`` (``press1: pressure_controller: ros__parameters:``);
- ``/*`` stands for exactly one name token, ``/**`` for any number (also none): ``/**``
  matches every node, ``/**/pressure_controller`` that node in any namespace;
- the sections are applied in file order, a later value overriding an earlier one.

:func:`node_sections` lists a file's sections, :func:`matches` is rcl's test, and
:func:`check_structure` refuses, with a message naming the file, what rcl cannot parse or
would misread (a YAML list, text that is not UTF-8, nesting deeper than
:data:`MAX_DEPTH`, a section without ``ros__parameters``, a value that is neither a scalar
nor a list of scalars).  No ROS here.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from hydro_press_control.parameters import ParameterError, flatten_parameters, parse_yaml

#: Deepest nesting accepted (node name tokens plus parameter namespaces).
MAX_DEPTH = 32
_SECTION = "ros__parameters"
_SCALARS = (bool, int, float, str)


@dataclass(frozen=True)
class Section:
    """One node section of a parameter file."""

    key: str  #: the node name as written (nested keys joined with ``/``)
    name: str  #: as rcl reads it: with a leading ``/``
    parameters: dict[str, Any]  #: flattened with dots

    @property
    def wildcard(self) -> bool:
        """True for ``/**``, ``/*`` and names containing them."""
        return "*" in self.name

    @property
    def base_name(self) -> str:
        """The last token (``pressure_controller`` of ``/**/pressure_controller``)."""
        return self.name.rsplit("/", 1)[-1]


def _regex(pattern: str) -> re.Pattern[str]:
    out = ""
    for token in pattern.split("/")[1:]:
        if token == "**":
            out += r"(?:/[^/]+)*"
        elif token == "*":
            out += r"/[^/]+"
        else:
            out += "/" + re.escape(token)
    return re.compile(out)


def matches(section_name: str, fq_name: str) -> bool:
    """Whether rcl gives the node ``fq_name`` the section ``section_name``."""
    name = section_name if section_name.startswith("/") else f"/{section_name}"
    return _regex(name).fullmatch(fq_name) is not None


def read_parameter_file(path: str | os.PathLike[str]) -> Any:
    """Parse a parameter file; :class:`ParameterError` names the file on any failure."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ParameterError(f"cannot read parameter file {path}: {err.strerror}") from err
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ParameterError(
            f"parameter file {path} is not UTF-8 text (byte {err.start}: "
            f"{raw[err.start : err.start + 1]!r})"
        ) from err
    try:
        return parse_yaml(text)
    except yaml.YAMLError as err:
        raise ParameterError(f"malformed YAML in {path}: {err}") from err
    except RecursionError as err:
        raise ParameterError(f"{path}: YAML nested too deeply to read") from err


def _walk(node: Any, key: str, depth: int, path: Path) -> Iterator[tuple[str, Any]]:
    if depth > MAX_DEPTH:
        raise ParameterError(f"{path}: '{key}' is nested deeper than {MAX_DEPTH} levels")
    if not isinstance(node, Mapping):
        raise ParameterError(
            f"{path}: '{key}' must be a mapping of node names to '{_SECTION}:' (found "
            f"{type(node).__name__})"
        )
    if _SECTION in node:
        extra = [str(k) for k in node if k != _SECTION]
        if extra:
            raise ParameterError(f"{path}: '{key}' mixes '{_SECTION}' with {', '.join(extra)}")
        yield key, node[_SECTION]
        return
    if not node:
        raise ParameterError(f"{path}: '{key}' has no '{_SECTION}' mapping")
    for name, child in node.items():
        if not isinstance(name, str):
            raise ParameterError(f"{path}: node name {name!r} under '{key}' is not a string")
        yield from _walk(child, f"{key}/{name}" if key else name, depth + 1, path)


def _check_value(value: Any, name: str, where: str, depth: int, path: Path) -> None:
    if depth > MAX_DEPTH:
        raise ParameterError(f"{path}: {where}: '{name}' is nested deeper than {MAX_DEPTH} levels")
    if isinstance(value, Mapping):
        for key, item in value.items():
            _check_value(item, f"{name}.{key}" if name else str(key), where, depth + 1, path)
    elif isinstance(value, list):
        kinds = {type(v) for v in value}
        if not all(isinstance(v, _SCALARS) for v in value) or len(kinds) > 1:
            raise ParameterError(
                f"{path}: {where}: '{name}' must be a scalar or a list of scalars of one type"
            )
    elif not isinstance(value, _SCALARS):
        raise ParameterError(
            f"{path}: {where}: '{name}' has no ROS parameter type ({type(value).__name__})"
        )


def node_sections(data: Any, path: str | os.PathLike[str]) -> list[Section]:
    """The node sections of a parsed parameter file, in file order (see the module docstring).

    Raises
    ------
    ParameterError
        If the file's structure is not one rcl reads (naming the file and the key).
    """
    path = Path(path)
    if not isinstance(data, Mapping) or not data:
        found = "an empty file" if data is None else f"a {type(data).__name__}"
        raise ParameterError(
            f"{path}: a parameter file is a mapping 'node_name: {_SECTION}: ...' (found {found})"
        )
    sections = []
    for key, params in _walk(data, "", 0, path):
        if not key:
            raise ParameterError(f"{path}: '{_SECTION}' needs a node name above it")
        where = f"'{key}.{_SECTION}'"
        if not isinstance(params, Mapping):
            raise ParameterError(f"{path}: {where} must be a mapping")
        _check_value(params, "", where, 1, path)
        name = key if key.startswith("/") else f"/{key}"
        sections.append(Section(key, name, flatten_parameters(params)))
    return sections


def check_structure(path: str | os.PathLike[str]) -> list[Section]:
    """Read ``path`` and return its sections; :class:`ParameterError` if rcl could not."""
    return node_sections(read_parameter_file(path), path)


def sections_for(sections: list[Section], fq_name: str) -> list[Section]:
    """The sections rcl gives the node ``fq_name``, in file order."""
    return [s for s in sections if matches(s.name, fq_name)]


def describe_mismatch(path: Path, sections: list[Section], fq_name: str) -> str:
    """Why none of ``sections`` is for the node ``fq_name``, naming what the file has."""
    base = fq_name.rsplit("/", 1)[-1]
    found = ", ".join(s.key if s.key == s.name else f"{s.key} (= {s.name})" for s in sections)
    text = f"{path} has no section for {fq_name} (found: {found})"
    if any(s.base_name == base for s in sections):
        text += (
            f"; rcl matches full names: key the section '/**/{base}' (any namespace) or '{fq_name}'"
        )
    return text
