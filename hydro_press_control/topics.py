"""The topic contract between the nodes: names, message types and the signals each carries.

This module imports no rclpy: the recorder, the analysis and the offline simulator's bag
writer use it on machines without ROS as well.  Names are relative so that namespaces and
remaps work.  Units are SI (REP 103); the valve command is in volts as in the paper's (22).
Pressures are gauge pressures (relative to atmosphere, tank at 0 Pa), in pascal.

:data:`CONTRACT_TOPICS` is the one table of the contract: every topic with its message type
and, for the ``FluidPressure`` and ``JointState`` topics, its ordered :class:`Signal` list.
A signal has one name everywhere: the field of the core's records (``Measurement``,
``ControllerOutput``, ``GovernorOutput``), the field of ``RunSeries`` and, on the status topics,
the JointState joint name.  On ``actuator_state`` and ``actuator_command`` the joint is the
actuator (``piston``, ``swashplate``, ``valve``), as JointState means it, and a signal names
which of its arrays (position, velocity) it is.  The codecs (``nodes/messages.py``), the bag
columns (``bag/run_writer.py``, ``bag/run_reader.py``), the simulator's series and the topic
tables of the README and ``docs/nodes.md`` (``test/test_signal_table.py``) all follow it.

Messages of lockstep step ``k`` carry the stamp ``k * Ts`` (see ``step_stamp_ns``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

FLUID_PRESSURE = "sensor_msgs/msg/FluidPressure"
JOINT_STATE = "sensor_msgs/msg/JointState"
STRING = "std_msgs/msg/String"
CLOCK = "rosgraph_msgs/msg/Clock"

PRESSURE_SETPOINT = "pressure_setpoint"
PRESSURE_REFERENCE = "pressure_reference"
PRESSURE = "pressure"
ACTUATOR_STATE = "actuator_state"
ACTUATOR_COMMAND = "actuator_command"
FLOW_COMMAND = "flow_command"
CONTROLLER_STATE = "controller_state"
GOVERNOR_STATUS = "governor_status"
PLANT_STATUS = "plant_status"
#: Every node of the package remaps it to the relative ``clock``
#: (``nodes.configured_node.CLOCK_REMAP``): ``/clock`` in the root namespace, ``/press1/clock``
#: under ``/press1``.
CLOCK_TOPIC = "/clock"
#: ``recorder_progress`` (JointState, published by ``bag_recorder``, not recorded): header
#: stamp = the newest lockstep step written whole (if stamp_valid = 1), frame_id = the
#: recorder's node name.  The plant does not run more than ``recorder_lead`` steps ahead of it.
RECORDER_PROGRESS = "recorder_progress"
#: Every node publishes its effective parameters as ROS-format YAML on ``~/effective_parameters``
#: (std_msgs/String, transient local, depth 1) so that a recording keeps them.
EFFECTIVE_PARAMETERS = "~/effective_parameters"
#: What a node's ``~/effective_parameters`` topic name ends with once resolved.
EFFECTIVE_PARAMETERS_SUFFIX = EFFECTIVE_PARAMETERS.removeprefix("~")


def effective_parameters_topic(node: str, namespace: str = "/") -> str:
    """The resolved name of ``node``'s ``~/effective_parameters`` in ``namespace``."""
    prefix = namespace.rstrip("/")
    return f"{prefix}/{node}{EFFECTIVE_PARAMETERS_SUFFIX}"


SignalKind = Literal["value", "flag", "count"]
JointArray = Literal["position", "velocity"]
SeriesForm = Literal["steps", "last", "none"]


@dataclass(frozen=True)
class Signal:
    """One value a topic carries per message.

    Attributes
    ----------
    name : str
        The signal's one name: its field in the core's records and in ``RunSeries`` (if
        ``series`` says so), and the joint name on topics without an explicit ``joint``.
    unit : str
        SI unit (``-`` for dimensionless values, flags and counts).
    description : str
        What it is, with the paper's symbol.
    joint : str
        JointState joint carrying it; default: ``name``.  Empty for FluidPressure topics.
    array : {"position", "velocity"}
        JointState array carrying it.
    kind : {"value", "flag", "count"}
        A float, a 0/1 flag (``bool`` in ``RunSeries``) or a count (``int64``).
    series : {"steps", "last", "none"}
        ``RunSeries`` has a field ``name`` for it holding one value per step (``steps``) or the
        last value of the run (``last``), or has none (``none``).
    """

    name: str
    unit: str
    description: str
    joint: str = ""
    array: JointArray = "position"
    kind: SignalKind = "value"
    series: SeriesForm = "steps"


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the contract.

    Attributes
    ----------
    name : str
        Relative topic name.
    msgtype : str
        ROS message type.
    description : str
        One line for the docs.
    signals : tuple of Signal
        Its values in message order (FluidPressure: one; JointState: position, then velocity).
    frame_id : str
        What ``header.frame_id`` carries ("" if nothing).
    optional : tuple of str
        Signals a reader accepts to be missing (recordings made before they existed).
    required : bool
        The analysis of a recording needs it (``bag.run_reader``).
    per_step : bool
        Published at every control step (else on change, or rarely): a recording's steps
        without a message are worth a warning.
    """

    name: str
    msgtype: str
    description: str
    signals: tuple[Signal, ...] = ()
    frame_id: str = ""
    optional: tuple[str, ...] = ()
    required: bool = False
    per_step: bool = True

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The JointState names, in order (each joint once)."""
        return tuple(dict.fromkeys(s.joint or s.name for s in self.signals))

    def array_signals(self, array: JointArray) -> tuple[Signal, ...]:
        """The signals of one JointState array, in joint order."""
        return tuple(s for s in self.signals if s.array == array)

    @property
    def signal_names(self) -> tuple[str, ...]:
        """The signal names in message order."""
        return tuple(s.name for s in self.signals)


def _pressure(name: str, signal: str, description: str, per_step: bool = True) -> TopicSpec:
    return TopicSpec(
        name,
        FLUID_PRESSURE,
        f"{description} [Pa]",
        (Signal(signal, "Pa", description),),
        required=True,
        per_step=per_step,
    )


def _flag(name: str, description: str) -> Signal:
    return Signal(name, "-", description, kind="flag")


CONTRACT_TOPICS: tuple[TopicSpec, ...] = (
    _pressure(PRESSURE, "pressure", "measured cap-side pressure P1"),
    _pressure(
        PRESSURE_SETPOINT, "setpoint", "operator's desired load pressure x_d", per_step=False
    ),
    _pressure(PRESSURE_REFERENCE, "reference", "revised reference x_d^rev"),
    TopicSpec(
        ACTUATOR_STATE,
        JOINT_STATE,
        "piston, swashplate, valve position and velocity",
        (
            Signal("piston_position", "m", "piston position x_p", "piston"),
            Signal("swashplate_angle", "rad", "swashplate angle alpha", "swashplate"),
            Signal("valve_position", "m", "spool position x_v", "valve"),
            Signal("piston_velocity", "m/s", "piston velocity", "piston", "velocity"),
            Signal("swashplate_rate", "rad/s", "swashplate rate", "swashplate", "velocity"),
            Signal("valve_velocity", "m/s", "spool velocity", "valve", "velocity"),
        ),
    ),
    TopicSpec(
        ACTUATOR_COMMAND,
        JOINT_STATE,
        "u_alpha [rad], u_v [V]",
        (
            Signal("u_alpha", "rad", "swashplate command u_alpha", "swashplate"),
            Signal("u_v", "V", "valve command u_v (22)", "valve"),
        ),
        required=True,
    ),
    TopicSpec(
        FLOW_COMMAND,
        JOINT_STATE,
        "Q_in,d and its split Q_p,d, Q_v,d [m^3/s]",
        (
            Signal("q_in", "m^3/s", "desired inflow Q_in,d (16)"),
            Signal("q_pump", "m^3/s", "pump share Q_p,d (17)"),
            Signal("q_valve", "m^3/s", "valve share Q_v,d (17)"),
        ),
    ),
    TopicSpec(
        CONTROLLER_STATE,
        JOINT_STATE,
        "controller state for the stamped step",
        (
            Signal("observer_pressure", "Pa", "observer pressure x_hat", series="none"),
            Signal("disturbance", "m^3/s", "disturbance estimate d_hat", series="none"),
            Signal("allocator_z1", "m^3/s", "allocator filter state 1", series="none"),
            Signal("allocator_z2", "m^3/s", "allocator filter state 2", series="none"),
            Signal("u_alpha_prev", "rad", "u_alpha(k-1)", series="none"),
            Signal("u_v_prev", "V", "u_v(k-1)", series="none"),
            Signal("reference_prev", "Pa", "x_d^rev(k-1)", series="none"),
        ),
    ),
    TopicSpec(
        GOVERNOR_STATUS,
        JOINT_STATE,
        "alpha, x_df, violation flags, iterations, time, stalled",
        (
            Signal("alpha", "-", "alpha_k of (23)"),
            Signal("filtered_setpoint", "Pa", "x_df, the filtered or rate-limited setpoint"),
            _flag("violation_foreseen", "the prediction at alpha_k = 1 violated a constraint"),
            _flag("hold_infeasible", "not even holding the reference was feasible"),
            Signal("iterations", "-", "predictions run", kind="count"),
            Signal("compute_time", "s", "wall time of the governor step"),
            _flag("stalled", "the reference has not moved towards the setpoint for stall_time"),
            Signal(
                "accepted_setpoint",
                "Pa",
                "x_d the governor follows: the setpoint in force (topic or parameter), clamped",
            ),
        ),
        frame_id="governor mode",
        optional=("stalled", "accepted_setpoint"),
    ),
    TopicSpec(
        PLANT_STATUS,
        JOINT_STATE,
        "late and missed commands, overruns (realtime mode)",
        (
            Signal("late_commands", "-", "commands that came late", kind="count", series="last"),
            Signal("steps", "-", "steps run", kind="count", series="none"),
            Signal("missed_commands", "-", "steps without a command", kind="count", series="none"),
            Signal(
                "overruns",
                "-",
                "periods integrated without a sample (the plant fell behind the wall clock)",
                kind="count",
                series="none",
            ),
        ),
        optional=("overruns",),
        per_step=False,
    ),
    TopicSpec(CLOCK_TOPIC, CLOCK, "simulation time (lockstep mode)"),
)

#: Topics of the contract outside :data:`CONTRACT_TOPICS` (not recorded by default).
RECORDER_PROGRESS_SPEC = TopicSpec(
    RECORDER_PROGRESS,
    JOINT_STATE,
    "the recorder's progress",
    (
        Signal("messages_written", "-", "messages written", kind="count", series="none"),
        Signal("messages_lost", "-", "messages lost", kind="count", series="none"),
        Signal("stamp_valid", "-", "the header stamp is valid", kind="flag", series="none"),
    ),
    frame_id="recorder node name",
)

#: The contract's topics by name.
TOPIC_SPECS: dict[str, TopicSpec] = {
    spec.name: spec for spec in (*CONTRACT_TOPICS, RECORDER_PROGRESS_SPEC)
}
#: Topics that carry signals (FluidPressure and JointState).
SIGNAL_TOPICS: tuple[TopicSpec, ...] = tuple(s for s in CONTRACT_TOPICS if s.signals)

#: ``actuator_state`` (JointState): position [m, rad, m] and velocity [m/s, rad/s, m/s].
ACTUATOR_STATE_NAMES = TOPIC_SPECS[ACTUATOR_STATE].joint_names
#: ``actuator_command`` (JointState): position = (u_alpha [rad], u_v [V]).
ACTUATOR_COMMAND_NAMES = TOPIC_SPECS[ACTUATOR_COMMAND].joint_names
#: ``flow_command`` (JointState): position = (Q_in,d, Q_p,d, Q_v,d) [m^3/s] of (16)-(17).
FLOW_COMMAND_NAMES = TOPIC_SPECS[FLOW_COMMAND].joint_names
#: ``governor_status`` (JointState, header.frame_id = governor mode).
GOVERNOR_STATUS_NAMES = TOPIC_SPECS[GOVERNOR_STATUS].joint_names
#: Joint names a reader accepts to be missing (recordings made before they existed).
GOVERNOR_STATUS_OPTIONAL_NAMES = TOPIC_SPECS[GOVERNOR_STATUS].optional
#: ``plant_status`` (JointState, realtime mode): position = (late commands, steps, missed commands).
PLANT_STATUS_NAMES = TOPIC_SPECS[PLANT_STATUS].joint_names
#: ``controller_state`` (JointState): the controller's state for the stamped step k (computed at
#: the end of step k-1).  The governor predicts from it.
CONTROLLER_STATE_NAMES = TOPIC_SPECS[CONTROLLER_STATE].joint_names
RECORDER_PROGRESS_NAMES = RECORDER_PROGRESS_SPEC.joint_names


def _check_layouts() -> None:
    """Each JointState array has one signal per joint, in joint order (the codecs rely on it).

    A ``FluidPressure`` topic carries exactly one signal (the message has one value): a second
    signal there is refused here, when the module loads, rather than dropped by the bag writer
    or mangled by the reader; a second value of a pressure topic belongs on a JointState topic.
    """
    for spec in TOPIC_SPECS.values():
        if spec.msgtype == FLUID_PRESSURE and len(spec.signals) != 1:
            raise ValueError(
                f"topic {spec.name}: a {FLUID_PRESSURE} carries one signal, not "
                f"{len(spec.signals)} ({', '.join(spec.signal_names)}); put the others on a "
                f"{JOINT_STATE} topic"
            )
        if spec.msgtype != JOINT_STATE:
            continue
        for array in ("position", "velocity"):
            joints = tuple(s.joint or s.name for s in spec.array_signals(array))
            if joints not in ((), spec.joint_names) or (array == "position" and not joints):
                raise ValueError(
                    f"topic {spec.name}: {array} signals {joints} are not one per joint"
                )
        names = spec.signal_names
        if len(set(names)) != len(names) or not set(spec.optional) <= set(names):
            raise ValueError(f"topic {spec.name}: signal names {names} repeat or miss an optional")


_check_layouts()


def step_stamp_ns(step: int, ts: float) -> int:
    """Stamp of lockstep step ``step`` in integer nanoseconds (``round(step * ts * 1e9)``)."""
    return round(step * ts * 1e9)


def series_signals() -> tuple[tuple[TopicSpec, Signal], ...]:
    """Every ``(topic, signal)`` of which ``RunSeries`` holds one value per step, in order."""
    return tuple((spec, s) for spec in SIGNAL_TOPICS for s in spec.signals if s.series == "steps")


def signal_table_markdown() -> str:
    """The signal table of ``docs/nodes.md`` (``test/test_signal_table.py`` keeps them equal)."""
    lines = [
        "| topic | joint / array | signal (`RunSeries` field) | unit | meaning |",
        "|---|---|---|---|---|",
    ]
    for spec in SIGNAL_TOPICS:
        for s in spec.signals:
            where = (
                "`fluid_pressure`"
                if spec.msgtype == FLUID_PRESSURE
                else (f"`{s.joint or s.name}` {s.array}")
            )
            name = {"steps": f"`{s.name}`", "last": f"`{s.name}` (last value)"}.get(
                s.series, f"`{s.name}` (not in `RunSeries`)"
            )
            lines.append(f"| `{spec.name}` | {where} | {name} | {s.unit} | {s.description} |")
    return "\n".join(lines) + "\n"
