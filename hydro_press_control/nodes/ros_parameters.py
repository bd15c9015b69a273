"""ROS parameters from the core's :class:`~hydro_press_control.parameters.ParamSpec` tables.

Each node declares its parameter set through :class:`DeclaredParameters`, which

- declares every spec with a :class:`ParameterDescriptor` (description with the unit, the
  allowed range as ``additional_constraints`` and as a FloatingPointRange / IntegerRange, so
  ``ros2 param describe`` shows it and rclpy itself refuses out-of-range numbers);
- checks the parameter files given with ``--params-file`` at start-up, matched to the node as
  rcl matches them (``ros_yaml``: full names, ``/**``, ``/**/name``): a section naming
  the node must have no unknown key (a typo would otherwise silently run on the default), and
  may give any subset of the parameters, the others keeping their defaults, as rcl does; a
  file with no section for the node, keys of a wildcard section the node lacks and ``-p``
  overrides of undeclared names are logged as warnings naming them;
  a file rcl cannot read (malformed YAML, a list, not UTF-8, too deep) stops the node with the
  file's name;
- takes an integer for a float parameter as that float, at start-up as on ``ros2 param set``;
- validates the whole set (the core's ``from_dict``: ranges, choices and cross checks) at
  start-up and on every ``ros2 param set``: a refused value returns
  ``SetParametersResult(successful=False, reason=...)`` naming the key and the node keeps its
  previous value;
- publishes the effective parameters as a ROS parameters file (YAML text) on
  ``~/effective_parameters`` (std_msgs/String, reliable, transient local, depth 1), again after
  every change, so that a recording keeps the values each run used.

Start-up failures raise :class:`NodeStartupError`; the nodes' ``main`` prints it and exits 2.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from hydro_press_control import topics
from hydro_press_control.nodes.qos import LATCHED_QOS as LATCHED_QOS
from hydro_press_control.parameters import ParameterError, ParameterSet, ParamSpec
from hydro_press_control.ros_yaml import (
    check_structure,
    describe_mismatch,
    dump_parameters,
    sections_for,
)

C = TypeVar("C", bound=ParameterSet)
N = TypeVar("N", bound=ParameterSet)

#: Parameters that rclpy declares itself, or that ROS tools put into parameter files.
_ROS_PARAMETERS = ("use_sim_time", "start_type_description_service")
_ROS_PARAMETER_PREFIXES = ("qos_overrides.",)
_FLOAT_MAX = sys.float_info.max
_INT_MIN, _INT_MAX = -(2**63), 2**63 - 1
_TYPES = {
    float: ParameterType.PARAMETER_DOUBLE,
    int: ParameterType.PARAMETER_INTEGER,
    bool: ParameterType.PARAMETER_BOOL,
    str: ParameterType.PARAMETER_STRING,
    tuple: ParameterType.PARAMETER_STRING_ARRAY,
}


class NodeStartupError(RuntimeError):
    """A node cannot start with its parameters; the message names the node, file and key."""

    def __init__(self, message: str, *, parameter: str | None = None) -> None:
        super().__init__(message)
        #: The parameter that rclpy refused to declare (type or range), if that was the error.
        self.parameter = parameter


def descriptor_for(spec: ParamSpec, read_only: bool | None = None) -> ParameterDescriptor:
    """The ROS parameter descriptor of ``spec``: description with unit, range, type, read-only.

    ``read_only`` None: the spec's own flag.
    """
    unit = "" if spec.unit in ("", "-") else f" [{spec.unit}]"
    desc = ParameterDescriptor(
        name=spec.name,
        type=_TYPES[spec.kind],
        description=f"{spec.description}{unit}",
        additional_constraints=spec.describe_range(),
        read_only=spec.read_only if read_only is None else read_only,
    )
    has_range = spec.minimum is not None or spec.maximum is not None
    if spec.kind is float and has_range:
        desc.floating_point_range = [
            FloatingPointRange(
                from_value=-_FLOAT_MAX if spec.minimum is None else float(spec.minimum),
                to_value=_FLOAT_MAX if spec.maximum is None else float(spec.maximum),
                step=0.0,
            )
        ]
    elif spec.kind is int and has_range:
        desc.integer_range = [
            IntegerRange(
                from_value=_INT_MIN if spec.minimum is None else int(spec.minimum),
                to_value=_INT_MAX if spec.maximum is None else int(spec.maximum),
                step=1,
            )
        ]
    return desc


def parameter_files_in(args: Sequence[str] | None) -> list[Path]:
    """The ``--params-file`` paths in a command line, inside its ``--ros-args`` scopes.

    Parameters
    ----------
    args : sequence of str or None
        The command line (``sys.argv`` when None), or a node's ``cli_args`` (which need
        ``--ros-args`` too, whatever rclpy's docstring says).
    """
    args = list(sys.argv if args is None else args)
    files: list[Path] = []
    in_ros = False
    i = 0
    while i < len(args):
        arg = args[i]
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg == "--params-file" and i + 1 < len(args):
            files.append(Path(args[i + 1]))
            i += 1
        i += 1
    return files


def check_yaml_syntax(files: Iterable[Path]) -> None:
    """Raise :class:`NodeStartupError` if a parameter file is one rcl cannot (or would mis-) read.

    Run before ``rclpy.init``: rcl's own parser reports such files with a traceback, or not at
    all.  Unreadable files, text that is not UTF-8, malformed YAML, a YAML list, nesting deeper
    than ``ros_yaml.MAX_DEPTH``, a section without ``ros__parameters`` and values
    without a ROS parameter type are named with the file.
    """
    for path in files:
        try:
            check_structure(path)
        except ParameterError as err:
            raise NodeStartupError(str(err)) from err


def _is_ros_parameter(name: str) -> bool:
    return name in _ROS_PARAMETERS or name.startswith(_ROS_PARAMETER_PREFIXES)


def check_parameter_files(
    files: Iterable[Path],
    node_name: str,
    known: Collection[str],
) -> tuple[list[str], set[str]]:
    """Check the node's sections of its parameter files, matched as rcl matches them.

    A section *names* the node when it matches the node's full name and ends in the node's
    name (``/press1/pressure_controller``, ``/**/pressure_controller``, or
    ``pressure_controller`` for a node in the root namespace); such a section must not have an
    unknown key (a typo would otherwise silently run on the default).  As with rcl, a file
    may give any subset of the parameters: the others keep the package defaults, and later
    files or wildcard sections (``/**``, launch's ``parameters=[file, {...}]``) override
    earlier ones.

    Parameters
    ----------
    files : iterable of Path
        The node's ``--params-file`` files.
    node_name : str
        The node's fully qualified name (``/press_plant`` or ``/ns/press_plant``).
    known : collection of str
        Every parameter the node declares.

    Returns
    -------
    warnings : list of str
        Warnings for the node's log: a file with no section for the node (naming what it has,
        and how to key it when a section has the node's name in another namespace), and keys
        of wildcard sections that the node does not have (ignored by rcl).
    given : set of str
        Every key the files' sections for the node give.

    Raises
    ------
    NodeStartupError
        Naming the file, the section and the unknown keys.
    """
    base = node_name.rsplit("/", 1)[-1]
    given: set[str] = set()
    warnings: list[str] = []
    for path in files:
        try:
            sections = check_structure(path)
        except ParameterError as err:
            raise NodeStartupError(f"{node_name}: {err}") from err
        matched = sections_for(sections, node_name)
        if not matched:
            warnings.append(
                f"parameter file {describe_mismatch(path, sections, node_name)}: "
                "it gives this node nothing"
            )
            continue
        for section in matched:
            given.update(section.parameters)
            unknown = sorted(
                k for k in section.parameters if k not in known and not _is_ros_parameter(k)
            )
            if section.base_name != base:  # /**, /*, /press1/*: shared by many nodes
                if unknown:
                    warnings.append(
                        f"{path}: section '{section.key}': {', '.join(unknown)} not parameter(s) "
                        f"of {node_name}: ignored"
                    )
                continue
            if unknown:
                raise NodeStartupError(
                    f"{node_name}: {path}: section '{section.key}': unknown parameter(s) "
                    f"{', '.join(unknown)} (known: {', '.join(known)})"
                )
    return warnings, given


def undeclared_overrides(
    overrides: Iterable[str], node_name: str, known: Collection[str], from_files: Collection[str]
) -> str | None:
    """A warning naming the ``-p`` overrides that are no parameter of the node, or None.

    rcl hands a node every ``-p name:=value`` of its command line; one the node does not
    declare (``-p kl:=400.0`` for ``k1``) would be ignored without a word.  Keys that came
    from a parameter file are left to :func:`check_parameter_files`.
    """
    unknown = sorted(
        name
        for name in overrides
        if name not in known and name not in from_files and not _is_ros_parameter(name)
    )
    if not unknown:
        return None
    return (
        f"{node_name}: ignored -p override(s) of undeclared parameter(s) {', '.join(unknown)} "
        f"(known: {', '.join(known)})"
    )


def effective_parameters_yaml(node: Node) -> str:
    """The node's current parameters as a ROS 2 parameters file (``/node: ros__parameters:``)."""
    names = node.list_parameters([], 0).names
    parameters = [node.get_parameter_or(name) for name in sorted(names)]
    # a parameter declared by type without a value (an empty string array) has none to write
    values = {p.name: p.value for p in parameters if p.type_ != Parameter.Type.NOT_SET}
    return dump_parameters(node.get_fully_qualified_name(), values)


@dataclass(frozen=True)
class NodeConfig(Generic[C, N]):
    """A node's validated parameters: its core set and its node set."""

    core: C
    node: N


class DeclaredParameters(Generic[C, N]):
    """A node's declared, validated parameter set, kept current on ``ros2 param set``.

    The node declares two sets, each a :class:`~hydro_press_control.parameters.ParameterSet`
    whose specs carry unit, range and read-only flag and whose defaults live under ``config/``:
    the core set (``PlantParameters``, ...) and the node set
    (:mod:`hydro_press_control.node_parameters`).  :attr:`config` is their
    :class:`NodeConfig`.

    Parameters
    ----------
    node : Node
        The node to declare on.
    core : type of ParameterSet
        The core set (defaults from ``config/``; a parameter file may give any part of it).
    own : type of ParameterSet
        The node set (defaults from ``config/nodes.yaml``).
    apply : callable, optional
        ``apply(config, changed_names)``: called after a change was accepted and stored.
    validate : callable, optional
        ``validate(config)``: further checks of a candidate configuration (raises
        :class:`ParameterError` to refuse it), e.g. the profile that ``case`` names loads.
    parameter_files : sequence of Path
        The node's ``--params-file`` files, checked by :func:`check_parameter_files`.
    defaults : mapping, optional
        Defaults of this node that replace the ones from ``config/`` (a value made at
        start-up, e.g. the recorder's bag name from its pattern).

    Raises
    ------
    NodeStartupError
        If a file, a declared value or the whole set is invalid.
    """

    def __init__(
        self,
        node: Node,
        core: type[C],
        own: type[N],
        apply: Callable[[NodeConfig[C, N], frozenset[str]], None] | None = None,
        *,
        validate: Callable[[NodeConfig[C, N]], None] | None = None,
        parameter_files: Sequence[Path] = (),
        defaults: Mapping[str, Any] | None = None,
    ) -> None:
        self._node = node
        self._core, self._own = core, own
        self._core_names = tuple(core.specs())
        self._own_names = tuple(own.specs())
        self._specs = {**core.specs(), **own.specs()}
        if len(self._specs) != len(self._core_names) + len(self._own_names):
            raise ValueError(f"{core.__name__} and {own.__name__} declare the same name")
        initial = {**core.default().to_dict(), **own.default().to_dict(), **(defaults or {})}
        self._validate_config = validate
        self._apply = apply
        self._pending: tuple[NodeConfig[C, N], dict[str, Any]] | None = None
        fq_name = node.get_fully_qualified_name()
        warnings, from_files = check_parameter_files(parameter_files, fq_name, known=self._specs)
        overrides = getattr(node, "_parameter_overrides", None)
        typo = undeclared_overrides(
            overrides if isinstance(overrides, dict) else (), fq_name, self._specs, from_files
        )
        for warning in [*warnings, *([typo] if typo else [])]:
            node.get_logger().warning(warning)
        self._integers_as_floats(node)
        for name, spec in self._specs.items():
            default = initial[name]
            if spec.kind is tuple:  # rclpy types a list by its items: an empty one by type
                default = list(default) if default else Parameter.Type.STRING_ARRAY
            try:
                node.declare_parameter(name, default, descriptor_for(spec))
            except InvalidParameterTypeException as err:
                raise NodeStartupError(
                    f"{fq_name}: parameter '{name}' must be of type {spec.kind.__name__} "
                    f"({spec.description}, {spec.describe_range()}); {err}",
                    parameter=name,
                ) from err
            except InvalidParameterValueException as err:
                raise NodeStartupError(
                    f"{fq_name}: parameter '{name}' is invalid: {err} ({spec.description}, "
                    f"allowed {spec.describe_range()})",
                    parameter=name,
                ) from err
        self.values: dict[str, Any] = {
            name: node.get_parameter_or(name).value for name in self._specs
        }
        try:
            self.config: NodeConfig[C, N] = self._build(self.values)
        except ParameterError as err:
            raise NodeStartupError(f"{fq_name}: {err}") from err
        self._publisher = node.create_publisher(String, topics.EFFECTIVE_PARAMETERS, LATCHED_QOS)
        node.add_pre_set_parameters_callback(self._coerce)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._store)
        self.publish()

    def _build(self, values: Mapping[str, Any]) -> NodeConfig[C, N]:
        """Both sets from a complete value dict (raises :class:`ParameterError`)."""
        config = NodeConfig(
            self._core.from_dict({name: values[name] for name in self._core_names}),
            self._own.from_dict({name: values[name] for name in self._own_names}),
        )
        if self._validate_config is not None:
            self._validate_config(config)
        return config

    def _integers_as_floats(self, node: Node) -> None:
        """An integer given for a float parameter (file, ``-p``) is taken as that float.

        The same as at run time (:meth:`_coerce`): rcl reads ``k1: 150`` as an integer, which
        ``declare_parameter`` would refuse for a float default.
        """
        overrides = getattr(node, "_parameter_overrides", None)
        if not isinstance(overrides, dict):
            return
        for name, spec in self._specs.items():
            given = overrides.get(name)
            if spec.kind is float and given is not None and given.type_ == Parameter.Type.INTEGER:
                overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(given.value))

    def publish(self) -> None:
        """Publish the effective parameters on ``~/effective_parameters`` if they changed.

        A set of parameters that leaves the text as it was (``use_sim_time``, a value set to
        what it already is) publishes nothing: a recording then holds one message per set
        that was in force, and a reader never sees a skipped publication for a repeat.
        """
        text = effective_parameters_yaml(self._node)
        if text == getattr(self, "_published", None):
            return
        self._published = text
        self._publisher.publish(String(data=text))

    def _coerce(self, parameters: list[Parameter]) -> list[Parameter]:
        """``ros2 param set node k1 200`` sends an integer: make it the declared float."""
        out = []
        for p in parameters:
            spec = self._specs.get(p.name)
            if spec is not None and spec.kind is float and p.type_ == Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            out.append(p)
        return out

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters if p.name in self._specs}
        if not changes:
            return SetParametersResult(successful=True)
        candidate = {**self.values, **changes}
        try:
            for name, value in changes.items():
                candidate[name] = self._specs[name].check(value, self._node.get_name())
            config = self._build(candidate)
        except ParameterError as err:
            self._node.get_logger().warning(f"refused: {err}")
            return SetParametersResult(successful=False, reason=str(err))
        self._pending = (config, candidate)
        return SetParametersResult(successful=True)

    def _store(self, parameters: list[Parameter]) -> None:
        changed = frozenset(p.name for p in parameters if p.name in self._specs)
        if changed and self._pending is not None:
            self.config, self.values = self._pending
            self._pending = None
            if self._apply is not None:
                self._apply(self.config, changed)
            self._node.get_logger().info(
                "parameters changed: "
                + ", ".join(f"{name} = {self.values[name]!r}" for name in sorted(changed))
            )
            self.publish()
