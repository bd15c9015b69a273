"""ROS 2 parameter files: read, matched to nodes the way rcl does, checked, and written.

The one place of the ROS parameter YAML format (no ROS here).  A parameter file maps node
names to ``ros__parameters``; rcl (and so rclpy and rclcpp) gives a node every section whose
name matches the node's fully qualified name:

- a name without a leading ``/`` gets one (``pressure_controller`` is ``/pressure_controller``,
  which does **not** match ``/press1/pressure_controller``);
- nested keys join with ``/`` (``press1: pressure_controller: ros__parameters:``);
- ``/*`` stands for exactly one name token, ``/**`` for any number (also none): ``/**``
  matches every node, ``/**/pressure_controller`` that node in any namespace;
- the sections are applied in file order, a later value overriding an earlier one;
- nested parameter mappings are flattened with dots (``a: {b: 1}`` is ``a.b``).

Numbers are read as rcl reads them (``1e6`` is a float, see :class:`_NumbersLoader`), and any
text is bounded in size and depth before it is built (:func:`check_yaml_bounds`).

Reading: :func:`parse_yaml` / :func:`read_yaml` (any YAML text or file, ROS numbers),
:func:`check_structure` (a file's :class:`Section` list, refusing with a message naming the file
what rcl cannot parse or would misread: a YAML list, text that is not UTF-8, nesting deeper than
:data:`MAX_DEPTH`, a section without ``ros__parameters``, a value that is neither a scalar nor a
list of scalars), :func:`sections_for` / :func:`matches` (rcl's matching),
:func:`load_parameter_file` (what a file gives one node), :func:`parse_node_parameters` (the
text of one node's set, as published on ``~/effective_parameters``).  Writing:
:func:`dump_parameters` (one node), :func:`dump_parameter_file` (several).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from hydro_press_control.errors import ParameterError


def flatten_parameters(value: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested ``ros__parameters`` mappings flattened with dots, as ROS names them."""
    out: dict[str, Any] = {}
    for key, item in value.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(item, Mapping):
            out.update(flatten_parameters(item, name))
        else:
            out[name] = item
    return out


class _NumbersLoader(yaml.SafeLoader):
    """YAML 1.1 safe loading, but numbers as ROS reads them: ``1e6``, ``5e-8``, ``1.0e6``.

    PyYAML (YAML 1.1) reads an exponent without a dot or without a sign as a string, where
    rcl's parameter parser (and YAML 1.2) read a float: both readings must agree on one file.
    """


#: Numbers as rcl reads them, which YAML 1.1 would read as strings (``1e6``, ``5e-8``).
_ROS_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
              |[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+
              |[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
              |[-+]?\.(?:inf|Inf|INF)
              |\.(?:nan|NaN|NAN))$""",
    re.VERBOSE,
)
_NumbersLoader.add_implicit_resolver("tag:yaml.org,2002:float", _ROS_FLOAT, list("-+0123456789."))


class _NumbersDumper(yaml.SafeDumper):
    """Safe dumping that quotes every string :class:`_NumbersLoader` would read as a number.

    A string parameter ``'0E0'`` is written ``'0E0'``, not ``0E0`` (a float to rcl).
    """


_NumbersDumper.add_implicit_resolver("tag:yaml.org,2002:float", _ROS_FLOAT, list("-+0123456789."))


#: Bounds of any parameter YAML read (files, recorded or received parameter sets): a parameter
#: set is a few kB, two levels deep; deeper or larger text is refused before it is built.
MAX_YAML_CHARS = 1 << 20
MAX_YAML_DEPTH = 16


class YamlBoundsError(yaml.YAMLError):
    """YAML text larger or more deeply nested than :data:`MAX_YAML_CHARS`, MAX_YAML_DEPTH."""


def check_yaml_bounds(text: str) -> None:
    """Raise :class:`YamlBoundsError` if ``text`` is too large or too deeply nested.

    The depth is counted over PyYAML's event stream (iteratively: a nesting that would exhaust
    the recursion of the composer is found without recursing); aliases are refused too (a
    parameter set needs none, and they can expand a small text into a huge value).
    """
    if len(text) > MAX_YAML_CHARS:
        raise YamlBoundsError(f"YAML text of {len(text)} characters exceeds {MAX_YAML_CHARS}")
    depth = 0
    for event in yaml.parse(text, Loader=_NumbersLoader):
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                raise YamlBoundsError(f"YAML nested deeper than {MAX_YAML_DEPTH} levels")
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1
        elif isinstance(event, yaml.AliasEvent):
            raise YamlBoundsError("YAML aliases are not accepted in parameter files")


def parse_yaml(text: str) -> Any:
    """Parse YAML text with ROS's reading of numbers (see :class:`_NumbersLoader`).

    Raises
    ------
    yaml.YAMLError
        If the text is not YAML, or (:class:`YamlBoundsError`) too large or too deep.
    """
    check_yaml_bounds(text)
    return yaml.load(text, Loader=_NumbersLoader)


#: Deepest nesting accepted (node name tokens plus parameter namespaces).
MAX_DEPTH = 32
SECTION = "ros__parameters"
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


def read_yaml(path: str | os.PathLike[str]) -> Any:
    """Parse a YAML file (ROS numbers); :class:`ParameterError` names the file on any failure."""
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
            f"{path}: '{key}' must be a mapping of node names to '{SECTION}:' (found "
            f"{type(node).__name__})"
        )
    if SECTION in node:
        extra = [str(k) for k in node if k != SECTION]
        if extra:
            raise ParameterError(f"{path}: '{key}' mixes '{SECTION}' with {', '.join(extra)}")
        yield key, node[SECTION]
        return
    if not node:
        raise ParameterError(f"{path}: '{key}' has no '{SECTION}' mapping")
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
            f"{path}: a parameter file is a mapping 'node_name: {SECTION}: ...' (found {found})"
        )
    sections = []
    for key, params in _walk(data, "", 0, path):
        if not key:
            raise ParameterError(f"{path}: '{SECTION}' needs a node name above it")
        where = f"'{key}.{SECTION}'"
        if not isinstance(params, Mapping):
            raise ParameterError(f"{path}: {where} must be a mapping")
        _check_value(params, "", where, 1, path)
        name = key if key.startswith("/") else f"/{key}"
        sections.append(Section(key, name, flatten_parameters(params)))
    return sections


def check_structure(path: str | os.PathLike[str]) -> list[Section]:
    """Read ``path`` and return its sections; :class:`ParameterError` if rcl could not."""
    return node_sections(read_yaml(path), path)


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


def load_parameter_file(path: str | os.PathLike[str], node_name: str) -> dict[str, Any]:
    """Return the ``ros__parameters`` a ROS 2 parameters file gives the node ``node_name``.

    Sections match as rcl matches them (see the module docstring): the node's
    full name (``node_name`` is ``/node_name`` unless it names a namespace), ``/**``,
    ``/**/node_name``, nested namespaces; applied in file order, later values overriding
    earlier ones.  Nested parameter mappings are flattened with dots, as ROS does.

    Raises
    ------
    ParameterError
        If the file is unreadable, not YAML, not a parameters file or has no section for the node.
    """
    fq_name = node_name if node_name.startswith("/") else f"/{node_name}"
    sections = check_structure(path)
    own = sections_for(sections, fq_name)
    if not own:
        raise ParameterError(describe_mismatch(Path(path), sections, fq_name))
    merged: dict[str, Any] = {}
    for section in own:
        merged.update(section.parameters)
    return merged


def parse_node_parameters(text: str, where: str = "parameters") -> tuple[str, dict[str, Any]]:
    """Split ROS-format parameter YAML of one node into (node name, flat parameters).

    The node name is returned without namespace or leading slash (``/ns/pressure_controller``
    gives ``pressure_controller``).  Nested parameter mappings are flattened with dots.

    Raises
    ------
    ParameterError
        If the text is not YAML of the form ``node: ros__parameters: {...}`` with one node.
    """
    try:
        data = parse_yaml(text)
    except yaml.YAMLError as err:
        raise ParameterError(f"{where}: malformed parameter YAML: {err}") from err
    if not isinstance(data, Mapping) or len(data) != 1:
        raise ParameterError(f"{where}: expected 'node_name: {SECTION}: ...' for exactly one node")
    ((key, section),) = data.items()
    if not isinstance(section, Mapping) or not isinstance(section.get(SECTION), Mapping):
        raise ParameterError(f"{where}: section {key!r} has no '{SECTION}' mapping")
    flat = flatten_parameters(section[SECTION])
    return str(key).rstrip("/").rsplit("/", 1)[-1], flat


def dump_parameter_file(sections: Mapping[str, Mapping[str, Any]]) -> str:
    """A parameter file's text: ``node_name: ros__parameters: {...}`` per entry, in order."""
    document = {str(node): {SECTION: dict(values)} for node, values in sections.items()}
    return yaml.dump(document, Dumper=_NumbersDumper, sort_keys=False)


def dump_parameters(node_name: str, values: Mapping[str, Any]) -> str:
    """One node's parameter set as a parameter file's text (``node_name: ros__parameters:``)."""
    return dump_parameter_file({node_name: values})
