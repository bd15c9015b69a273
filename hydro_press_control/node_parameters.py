"""Parameters of the nodes beyond the core sets: timing, watchdogs, start-up, diagnostics.

Declared as the core sets of :mod:`hydro_press_control.parameters` are: one frozen dataclass per
node whose fields carry their :class:`~hydro_press_control.parameters.ParamSpec` (unit, range,
description, read-only), the values in one place, ``config/nodes.yaml`` (section per node, each
value with its reason), loaded by ``XNodeParameters.default()``.  A node declares its core set
and its node set together, with one
:class:`~hydro_press_control.nodes.ros_parameters.DeclaredParameters` call.  The table of
``docs/nodes.md`` is :func:`markdown_table` (``python -m hydro_press_control.node_parameters``
prints it; a test compares the two).

No rclpy: the offline tools and the docs read these too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

from hydro_press_control.parameters import (
    TIMING_MODES,
    ControllerParameters,
    GovernorParameters,
    ParameterError,
    ParameterSet,
    ParamSpec,
    PlantParameters,
    ProfileParameters,
    _p,
)
from hydro_press_control.sensor_faults import SensorFaultSettings

LOCKSTEP, REALTIME = TIMING_MODES
T = TypeVar("T", bound=ParameterSet)
#: The file under ``config/`` that holds the values of every node set.
NODES_CONFIG_FILE = "nodes.yaml"


def _timing_mode() -> Any:
    """The ``timing_mode`` of the controller and the governor (the plant has its own text)."""
    return _p(
        "-",
        "lockstep: compute step k from the inputs stamped t_k; realtime: on each "
        "measurement at once (the controller with the newest reference stamped up to it, the "
        "governor for the next step from the controller state of this one)",
        kind=str,
        choices=TIMING_MODES.names,
        read_only=True,
    )


def parse_cpu_list(text: str) -> frozenset[int]:
    """The CPUs of a Linux CPU list, the format of ``taskset -c`` (``"1"``, ``"0,2-3"``).

    Empty (or blank): no CPU given, ``frozenset()``.

    Raises
    ------
    ValueError
        If an entry is not a CPU number or an ascending range ``a-b`` of them.
    """
    cpus: set[int] = set()
    if not text.strip():
        return frozenset()
    for entry in (e.strip() for e in text.split(",")):
        first, sep, last = entry.partition("-")
        try:
            lo = int(first)
            hi = int(last) if sep else lo
        except ValueError:
            raise ValueError(
                f"{text!r}: {entry!r} is not a CPU number or a range a-b (as taskset -c takes)"
            ) from None
        if lo < 0 or hi < lo:
            raise ValueError(f"{text!r}: {entry!r} is not an ascending range of CPU numbers")
        cpus.update(range(lo, hi + 1))
    return frozenset(cpus)


@dataclass(frozen=True)
class NodeParameterSet(ParameterSet):
    """Base of the node sets: the parameters every node has."""

    CONFIG_FILE: ClassVar[str] = NODES_CONFIG_FILE
    #: The core set the node declares alongside (its values: ``config/<CORE.CONFIG_FILE>``);
    #: the node set's ``NODE_NAME`` (its section in ``config/nodes.yaml``) is the core set's
    #: (a node without a core set, ``bag_recorder``, names its node set).
    CORE: ClassVar[type[ParameterSet]] = ParameterSet

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.NODE_NAME = cls.CORE.NODE_NAME or cls.NODE_NAME

    diagnostic_period: float = _p("s", "period of the node's /diagnostics (0: none)", 0.0, 3600.0)


@dataclass(frozen=True)
class RealtimeNodeParameters(NodeParameterSet):
    """Base of the loop's nodes (plant, controller, governor): real-time scheduling.

    As ros2_control's ``realtime_tools`` offer them (``loop/scheduling.py``); each off by
    default, applied at start-up to the node's whole process, and where the system refuses
    one the node warns and keeps normal scheduling.
    """

    thread_priority: int = _p(
        "-",
        "SCHED_FIFO priority of the node's process, 1-99, above every normal process (0: "
        "normal scheduling); needs root or CAP_SYS_NICE, else a warning and normal priority",
        0,
        99,
        kind=int,
        read_only=True,
    )
    cpu_affinity: str = _p(
        "-",
        "CPUs the node's process runs on, as taskset -c takes them ('1', '0,2-3'; empty: all)",
        kind=str,
        read_only=True,
    )
    lock_memory: bool = _p(
        "-",
        "lock the process's memory (mlockall): no page fault pages it back in during the loop; "
        "needs root or CAP_IPC_LOCK",
        kind=bool,
        read_only=True,
    )

    def check_consistency(self) -> None:
        """The CPU list must be in the ``taskset -c`` format."""
        try:
            parse_cpu_list(self.cpu_affinity)
        except ValueError as err:
            raise ParameterError(f"{self.NODE_NAME}.cpu_affinity: {err}") from err


@dataclass(frozen=True)
class PlantNodeParameters(RealtimeNodeParameters):
    """``press_plant``: lockstep time source or realtime stepping, command timeout, statuses."""

    CORE: ClassVar[type[ParameterSet]] = PlantParameters

    timing_mode: str = _p(
        "-",
        "timing: lockstep (the plant is the time source and waits for each "
        "command) or realtime (wall clock, zero-order hold)",
        kind=str,
        choices=TIMING_MODES.names,
        read_only=True,
    )
    republish_period: float = _p(
        "s",
        "lockstep: publish the current step again when its "
        "command has not come within this wall time",
        1e-3,
        60.0,
        read_only=True,
    )
    wait_for_subscribers: int = _p(
        "-",
        "lockstep: publish the first step once pressure has "
        "this many subscribers (controller, governor, recorder)",
        1,
        1000,
        kind=int,
        read_only=True,
    )
    clock_period: float = _p(
        "s",
        "lockstep: period of /clock in simulated time, rounded to whole steps (0: every step)",
        0.0,
        10.0,
        read_only=True,
    )
    stop_time: float = _p(
        "s", "lockstep: stop advancing after the step at this simulated time (0: never)", 0.0, 1e9
    )
    status_period: float = _p("s", "realtime: period of plant_status", 1e-2, 3600.0, read_only=True)
    wait_for_recorder: bool = _p(
        "-",
        "lockstep: while a bag_recorder publishes "
        "recorder_progress, run at most recorder_lead steps ahead of what it has written (no "
        "sample is lost however slow it is)",
        kind=bool,
    )
    recorder_lead: int = _p(
        "-",
        "lockstep: steps the plant may run ahead of a recorder "
        "(below the publishers' history depth of 100)",
        1,
        90,
        kind=int,
        read_only=True,
    )
    command_timeout: float = _p(
        "s",
        "realtime: apply the safe command (u_alpha = 0, u_v = 0) "
        "when no finite actuator_command arrived within this wall time",
        1e-3,
        10.0,
    )
    late_warn_fraction: float = _p(
        "-",
        "realtime: /diagnostics WARN from this fraction of "
        "late commands per step over one diagnostic period",
        0.0,
        1.0,
    )
    late_error_fraction: float = _p(
        "-",
        "realtime: /diagnostics ERROR from this fraction of late commands per step",
        0.0,
        1.0,
    )
    missed_warn_fraction: float = _p(
        "-",
        "realtime: /diagnostics WARN from this fraction of "
        "steps integrated without their own command",
        0.0,
        1.0,
    )
    missed_error_fraction: float = _p(
        "-",
        "realtime: /diagnostics ERROR from this fraction of missed steps",
        0.0,
        1.0,
    )
    overrun_warn_fraction: float = _p(
        "-",
        "realtime: /diagnostics WARN from this fraction of periods integrated without a "
        "sample (the plant fell behind the wall clock: an overloaded machine)",
        0.0,
        1.0,
    )
    overrun_error_fraction: float = _p(
        "-",
        "realtime: /diagnostics ERROR from this fraction of periods without a sample",
        0.0,
        1.0,
    )

    def check_consistency(self) -> None:
        """A WARN threshold must not exceed its ERROR threshold; the CPU list is valid."""
        super().check_consistency()
        for what in ("late", "missed", "overrun"):
            warn = getattr(self, f"{what}_warn_fraction")
            error = getattr(self, f"{what}_error_fraction")
            if warn > error:
                raise ParameterError(
                    f"{self.NODE_NAME}: {what}_warn_fraction = {warn:g} must not exceed "
                    f"{what}_error_fraction = {error:g}"
                )


@dataclass(frozen=True)
class ControllerNodeParameters(RealtimeNodeParameters):
    """``pressure_controller``: timing, the stale-input watchdog and the watch on the driver."""

    CORE: ClassVar[type[ParameterSet]] = ControllerParameters

    timing_mode: str = _timing_mode()
    input_timeout: float = _p(
        "s",
        "safe state when no measurement or reference arrived within this wall time (0: never)",
        0.0,
        3600.0,
    )
    measurement_timeout_periods: float = _p(
        "-",
        "realtime: safe state when no complete measurement (pressure and actuator_state of "
        "one stamp) arrived within this many control periods Ts of wall time (0: never)",
        0.0,
        1e6,
        read_only=True,
    )
    step_warn_fraction: float = _p(
        "-",
        "realtime: /diagnostics WARN from this fraction of the samples (pressure stamps) over "
        "one diagnostic period that got no command, or got it more than Ts after their stamp",
        0.0,
        1.0,
    )
    step_error_fraction: float = _p(
        "-",
        "realtime: /diagnostics ERROR from this fraction of unanswered or late samples",
        0.0,
        1.0,
    )
    sensor_fault_detection: bool = _p(
        "-",
        "check the pressure sensor against the model and the load (sensor_faults.py): "
        "a frozen sensor latches the safe state with an ERROR, a load mismatch is a WARN",
        kind=bool,
    )
    sensor_fault_window: float = _p(
        "s", "flow-balance window of the frozen-sensor test", 1e-3, 10.0
    )
    sensor_fault_frozen_change: float = _p(
        "Pa",
        "frozen: least pressure change the declared press must make over the window",
        1.0,
        1e8,
    )
    sensor_fault_frozen_ratio: float = _p(
        "-",
        "frozen: the measured change is below this fraction of that least change",
        1e-3,
        0.99,
    )
    sensor_fault_flow_uncertainty: float = _p(
        "-", "relative uncertainty of the pump and valve flow gains", 0.0, 0.99
    )
    sensor_fault_leakage_max: float = _p(
        "m^3/(s Pa)", "largest leakage coefficient of the declared press", 0.0, 1e-8
    )
    sensor_fault_load_stiffness: float = _p(
        "N/m", "nominal load stiffness k of the load relation (0: no load relation)", 0.0, 1e12
    )
    sensor_fault_contact_pressure: float = _p(
        "Pa", "cap pressure at contact (A2 P2 - m g) / A1 of the load relation", -1e8, 1e8
    )
    sensor_fault_load_uncertainty: float = _p(
        "-", "relative uncertainty of the load stiffness", 0.0, 0.99
    )
    sensor_fault_load_margin: float = _p(
        "Pa", "load relation: margin for noise and the unmodelled dynamics", 0.0, 1e8
    )

    def sensor_fault_settings(self) -> SensorFaultSettings:
        """The ``sensor_fault_*`` parameters as the detector takes them."""
        return SensorFaultSettings(
            enabled=self.sensor_fault_detection,
            window=self.sensor_fault_window,
            frozen_change=self.sensor_fault_frozen_change,
            frozen_ratio=self.sensor_fault_frozen_ratio,
            flow_uncertainty=self.sensor_fault_flow_uncertainty,
            leakage_max=self.sensor_fault_leakage_max,
            load_stiffness=self.sensor_fault_load_stiffness,
            contact_pressure=self.sensor_fault_contact_pressure,
            load_uncertainty=self.sensor_fault_load_uncertainty,
            load_margin=self.sensor_fault_load_margin,
        )

    def check_consistency(self) -> None:
        """The WARN threshold must not exceed the ERROR threshold; the CPU list is valid."""
        super().check_consistency()
        if self.step_warn_fraction > self.step_error_fraction:
            raise ParameterError(
                f"{self.NODE_NAME}: step_warn_fraction = {self.step_warn_fraction:g} must not "
                f"exceed step_error_fraction = {self.step_error_fraction:g}"
            )


@dataclass(frozen=True)
class GovernorNodeParameters(RealtimeNodeParameters):
    """``reference_governor``: timing, the prediction model's source, setpoint timing."""

    CORE: ClassVar[type[ParameterSet]] = GovernorParameters

    timing_mode: str = _timing_mode()
    controller_parameters_file: str = _p(
        "-",
        "controller parameters of the prediction "
        "model (section pressure_controller; empty: the package's config/controller.yaml)",
        kind=str,
        read_only=True,
    )
    controller_node: str = _p(
        "-",
        "controller node whose parameters (effective_parameters "
        "and parameter events) the prediction model follows (relative names resolve in this "
        "node's namespace)",
        kind=str,
        read_only=True,
    )
    wait_for_setpoint: bool = _p(
        "-", "lockstep: do not answer the first step before a setpoint arrived", kind=bool
    )
    max_setpoint_lead: float = _p(
        "s",
        "a setpoint stamped further ahead of the current "
        "step takes effect at once (a stamp from another clock)",
        0.0,
        3600.0,
    )
    setpoint: float = _p(
        "Pa",
        "operator's setpoint x_d, acknowledged: a value set (ros2 param set) takes effect at "
        "the next step, until the next one set or received on pressure_setpoint; refused "
        "outside [setpoint_min, setpoint_max]; negative: none set",
        -1.0,
        1e8,
    )


@dataclass(frozen=True)
class ProfileNodeParameters(NodeParameterSet):
    """``pressure_profile``: sampling, preview and start-up of the profile."""

    CORE: ClassVar[type[ParameterSet]] = ProfileParameters

    sample_period: float = _p(
        "s", "sampling period of the profile (the control period Ts)", 1e-5, 1.0, read_only=True
    )
    wait_for_subscribers: int = _p(
        "-",
        "start the profile once pressure_setpoint has this "
        "many subscribers (the governor, plus a recorder)",
        1,
        1000,
        kind=int,
        read_only=True,
    )
    wait_for_pressure: bool = _p(
        "-",
        "start the profile only once pressure has a publisher "
        "(the plant or a hardware driver is up)",
        kind=bool,
        read_only=True,
    )
    preview: float = _p(
        "s",
        "changes are published this long before they apply, stamped with the time they apply",
        0.0,
        10.0,
        read_only=True,
    )


@dataclass(frozen=True)
class NoCoreParameters(ParameterSet):
    """The core set of a node that has none (``bag_recorder``): empty, no file."""

    @classmethod
    def default(cls: type[T]) -> T:
        """The empty set (nothing to read from ``config/``)."""
        return cls()


@dataclass(frozen=True)
class RecorderNodeParameters(NodeParameterSet):
    """``bag_recorder``: the bag, the topics, the subscriptions' depth, stop conditions.

    Every value is read-only: the recorder takes them once, when it creates the bag.  The
    choices of ``storage`` and ``log_time`` are checked by the recorder (``bag.writer.STORAGES``,
    ``nodes.bag_recorder.LOG_TIMES``).
    """

    NODE_NAME: ClassVar[str] = "bag_recorder"
    CORE: ClassVar[type[ParameterSet]] = NoCoreParameters

    diagnostic_period: float = _p(
        "s", "period of the node's /diagnostics (0: none)", 0.0, 3600.0, read_only=True
    )
    output: str = _p(
        "-",
        "bag directory to create (an existing path is refused); its strftime codes "
        "(%Y, %m, %d, %H, %M, %S) are replaced by the start time",
        kind=str,
        read_only=True,
    )
    storage: str = _p("-", "storage plugin of the bag: mcap or sqlite3", kind=str, read_only=True)
    topics: tuple[str, ...] = _p(
        "-",
        "topics to record (relative names resolve in the recorder's namespace); empty: the "
        "contract's topics and the nodes' effective_parameters",
        kind=tuple,
        read_only=True,
    )
    qos_depth: int = _p(
        "-", "history depth of the data subscriptions", 1, 1000000, kind=int, read_only=True
    )
    stop_after_s: float = _p("s", "stop after this wall time (0: never)", 0.0, 1e7, read_only=True)
    max_messages: int = _p(
        "-", "stop after this many messages (0: no limit)", 0, 2**31, kind=int, read_only=True
    )
    log_time: str = _p(
        "-",
        "bag time of a message: header (its header stamp), receive (its reception time) or "
        "auto (header under use_sim_time, else receive)",
        kind=str,
        read_only=True,
    )
    progress_period: float = _p(
        "s",
        "wall time between recorder_progress messages (0: none, and no lockstep plant waits "
        "for this recorder)",
        0.0,
        10.0,
        read_only=True,
    )
    gap_periods: float = _p(
        "-",
        "a per-step topic whose consecutive stamps are more than this many of its periods apart "
        "(the period learned from its stamps) has a gap, logged and stored in the bag",
        1.5,
        1e6,
        read_only=True,
    )


#: Every node set, in the order of the docs table.
NODE_SETS: tuple[type[NodeParameterSet], ...] = (
    PlantNodeParameters,
    ControllerNodeParameters,
    GovernorNodeParameters,
    ProfileNodeParameters,
    RecorderNodeParameters,
)


def _markdown_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value if value else '""'
    if isinstance(value, tuple):
        return "[" + ", ".join(value) + "]"
    return f"{value:g}"


def _row(node: str, spec: ParamSpec, default: Any) -> str:
    unit = "" if spec.unit in ("", "-") else f" [{spec.unit}]"
    allowed = spec.describe_range() if spec.kind in (int, float) or spec.choices else ""
    notes = [allowed] if allowed else []
    if spec.read_only:
        notes.append("read-only")
    meaning = spec.description + (f" ({'; '.join(notes)})" if notes else "")
    return f"| {node} | `{spec.name}`{unit} | {_markdown_value(default)} | {meaning} |"


def markdown_table() -> str:
    """The node parameters as the Markdown table of ``docs/nodes.md`` (defaults from config/)."""
    lines = ["| node | parameter | default | meaning |", "|---|---|---|---|"]
    for cls in NODE_SETS:
        defaults = cls.default().to_dict()
        for i, (name, spec) in enumerate(cls.specs().items()):
            lines.append(_row(cls.NODE_NAME if i == 0 else "", spec, defaults[name]))
    read_only = [
        f"`{name}`"
        for cls in NODE_SETS
        for name, spec in cls.CORE.specs().items()
        if spec.read_only
    ]
    lines.append("")
    lines.append(f"Read-only parameters of the core sets: {', '.join(read_only)}.")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(markdown_table(), end="")
