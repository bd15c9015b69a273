"""Reading a recording of the nodes (or of the offline simulator) back into a RunSeries.

:func:`read_run` finds the contract's topics in a bag, decodes them and aligns every topic to
the control steps by header stamp:

* The step grid is the ``pressure`` topic's: ``t0`` = its first stamp, ``Ts`` = the median
  interval of its stamps, step ``k`` at ``t0 + k Ts``; ``RunSeries.t`` counts from 0.
* A message stamped ``s`` belongs to step ``round((s - t0) / Ts)``.  Messages stamped before
  ``t0`` give the value at step 0 (a setpoint published once before the plant's first step);
  messages after the last step are dropped; of two messages for one step the later stamp wins.
* A message whose header stamp is unset (0, e.g. from ``ros2 topic pub``) while the run's
  stamps do not start at 0 is placed by bag (reception) time instead: at the last ``pressure``
  message received before it.  A setpoint stamped 0 is placed so in any run (in lockstep a
  user's setpoint stamped 0 arrives at some later step; the profile's first one, received before
  the first steps, still lands on step 0).
* Steps without a message of a topic hold the previous finite value (zero-order hold, as the
  nodes do); steps before the first message take the first finite value.  Non-finite values
  (NaN, inf) are held likewise, except those of ``actuator_command``: a non-finite command is a
  fault of the controller and stays in ``u_alpha`` / ``u_v``, where the metrics count it as a
  violation of the magnitude limit.
* ``metadata["held_samples"]``: held steps per topic (the most of any of its signals);
  ``metadata["non_finite_samples"]``: ``{"<topic>/<field>": count}`` of the steps whose message
  had a non-finite value, for every signal that has finite values too (an all-NaN signal is one
  its publisher does not provide).  Both go into ``metadata["warnings"]`` as sentences: the
  non-finite samples of every signal, and the steps without a message of the topics published
  at every step (not the setpoint, published on change, nor the plant status).
* Header stamps that run backwards in bag-time order (a plant restarted while recording, or
  two presses mixed) or per-step messages stamped outside the run's steps are warned about
  (``bag/time_checks.py``); ``metadata["backward_stamps"]``: ``{topic: count}``.

Required topics: ``pressure``, ``pressure_setpoint``, ``pressure_reference``,
``actuator_command``; the others are optional and give ``None`` fields when absent.  A caller
that needs fewer (the identification reads a press driver's recording: ``pressure``,
``actuator_state`` and ``actuator_command`` only) names them with ``require``: a required
topic it does not need and the bag lacks gives NaN at every step (``setpoint``,
``reference``), listed in ``metadata["absent_topics"]`` and warned about.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hydro_press_control import topics
from hydro_press_control.bag.cdr import (
    CdrError,
    decode_fixed_fluid_pressure,
    decode_fluid_pressure,
    decode_joint_state,
)
from hydro_press_control.bag.errors import (
    BagError,
    MissingTopicError,
    TopicTypeError,
)
from hydro_press_control.bag.progress import (
    GAPS_KEY,
    LOST_KEY,
    MISSED_AT_START_KEY,
    parse_gaps_report,
    parse_loss_report,
)
from hydro_press_control.bag.provenance import (
    LimitsChoice,
    controller_parameters_from,
    default_limits,
    governor_mode_from,
    node_of_parameter_topic,
    parse_parameters_yaml,
)
from hydro_press_control.bag.reader import BagReader, RawMessage, TopicInfo
from hydro_press_control.bag.time_checks import time_warnings
from hydro_press_control.bag.typestore import stamp_to_ns
from hydro_press_control.parameters import ControllerParameters, GovernorParameters
from hydro_press_control.records import ConstraintLimits
from hydro_press_control.series import RunSeries, typed_signal

#: The contract's topics that hold ``RunSeries`` signals: the ones a recording is read for.
READ_TOPICS: tuple[topics.TopicSpec, ...] = tuple(
    spec for spec in topics.SIGNAL_TOPICS if any(s.series != "none" for s in spec.signals)
)
_SPECS = {spec.name: spec for spec in READ_TOPICS}
#: Topics without which no metrics can be computed.
REQUIRED_TOPICS = tuple(spec.name for spec in READ_TOPICS if spec.required)
#: Optional topics read when present.
OPTIONAL_TOPICS = tuple(spec.name for spec in READ_TOPICS if not spec.required)
_TYPES = {spec.name: spec.msgtype for spec in topics.CONTRACT_TOPICS}
#: Signal names of each value column of a topic (``topic/signal`` names a signal in warnings).
SIGNALS = {spec.name: spec.signal_names for spec in READ_TOPICS}
#: Topics published at every control step: steps without a message are worth a warning (the
#: setpoint is published on change, the plant status rarely).
PER_STEP_TOPICS = tuple(spec.name for spec in READ_TOPICS if spec.per_step)
#: Topics whose non-finite values are kept (a fault of the controller the metrics must see).
_KEEP_NON_FINITE = (topics.ACTUATOR_COMMAND,)
#: Topics whose zero stamps are unset in any run (``ros2 topic pub`` into a lockstep run).
_ZERO_STAMP_UNSET = (topics.PRESSURE_SETPOINT,)


def _join(namespace: str, name: str) -> str:
    return f"{namespace}/{name}" if namespace != "/" else f"/{name}"


def _normalise_namespace(namespace: str) -> str:
    stripped = namespace.strip("/")
    return f"/{stripped}" if stripped else "/"


def find_namespace(bag_topics: Mapping[str, TopicInfo], path: Path) -> str | None:
    """The namespace of the recorded ``pressure`` topic (None if there is none).

    Raises
    ------
    BagError
        If the bag holds ``pressure`` topics of several namespaces.
    """
    suffix = f"/{topics.PRESSURE}"
    found = sorted(
        name[: -len(suffix)] or "/"
        for name, info in bag_topics.items()
        if (name == suffix or name.endswith(suffix)) and info.msgtype == topics.FLUID_PRESSURE
    )
    if len(found) > 1:
        raise BagError(
            f"bag {path} holds {topics.PRESSURE} topics of several namespaces "
            f"({', '.join(found)}); choose one with the namespace option"
        )
    return found[0] if found else None


@dataclass
class _Samples:
    """Decoded samples of one topic: header stamps, bag times, value rows."""

    stamps: list[int] = field(default_factory=list)
    bag_times: list[int] = field(default_factory=list)
    rows: list[Any] = field(default_factory=list)
    frame_ids: set[str] = field(default_factory=set)
    #: Each sample's frame_id, in arrival order (the governor's mode per step).
    frames: list[str] = field(default_factory=list)


class _JointLayout:
    """Maps the names of a JointState to the contract's order, caching per names tuple."""

    def __init__(self, topic: str, spec: topics.TopicSpec, path: Path) -> None:
        self.topic = topic
        self.expected = spec.joint_names
        self.optional = tuple(s.joint or s.name for s in spec.signals if s.name in spec.optional)
        self.with_velocity = bool(spec.array_signals("velocity"))
        self.path = path
        self._cache: dict[tuple[str, ...], tuple[int, ...]] = {}

    def indices(self, names: Iterable[str]) -> tuple[int, ...]:
        key = tuple(names)
        index = self._cache.get(key)
        if index is None:
            missing = [n for n in self.expected if n not in key and n not in self.optional]
            if missing:
                raise TopicTypeError(
                    f"bag {self.path}: {self.topic} messages lack the joint name(s) "
                    f"{', '.join(missing)} (they have: {', '.join(key) or 'none'})"
                )
            # an optional name that is missing reads as NaN (a signal not provided)
            index = tuple(key.index(n) if n in key else -1 for n in self.expected)
            self._cache[key] = index
        return index


def _fluid_pressure(reader: BagReader, message: RawMessage) -> tuple[int, str, float]:
    """(stamp [ns], frame_id, pressure [Pa]); the generic decoder explains malformed data."""
    fast = decode_fixed_fluid_pressure(message.data)
    if fast is not None:
        return fast[0], "", fast[1]
    try:
        return decode_fluid_pressure(message.data)
    except CdrError:
        msg = reader.decode(message)  # raises CorruptBagError naming topic and time
        return stamp_to_ns(msg.header.stamp), msg.header.frame_id, float(msg.fluid_pressure)


def _joint_state(
    reader: BagReader, message: RawMessage
) -> tuple[int, str, tuple[str, ...], tuple[float, ...], tuple[float, ...]]:
    """(stamp [ns], frame_id, names, position, velocity) of a JointState message."""
    try:
        return decode_joint_state(message.data)
    except CdrError:
        msg = reader.decode(message)
        return (
            stamp_to_ns(msg.header.stamp),
            msg.header.frame_id,
            tuple(msg.name),
            tuple(float(v) for v in msg.position),
            tuple(float(v) for v in msg.velocity),
        )


def _select(values: tuple[float, ...], index: tuple[int, ...]) -> list[float]:
    """The contract's entries of a JointState array, NaN if the array is short or empty."""
    if len(values) <= max(index):
        return [math.nan] * len(index)
    return [values[i] if i >= 0 else math.nan for i in index]


@dataclass(frozen=True)
class _Grid:
    """One topic on the step grid."""

    values: np.ndarray | None  # (n, width), None if no finite value at all
    held: int  # most steps held in one column (no message, or a held non-finite value)
    missing: int  # most steps without a message in one column (before the first included)
    by_bag_time: int  # messages placed by bag time
    non_finite: np.ndarray  # per column: steps whose (last) message had a non-finite value
    finite_any: np.ndarray  # per column: whether any step has a finite value
    received: np.ndarray  # per step: whether a message of the topic is placed on it


def _on_grid(
    samples: _Samples,
    t0_ns: int,
    ts_ns: float,
    n: int,
    grid_bag_times: np.ndarray,
    width: int,
    keep_non_finite: bool = False,
    unset_zero_stamps: bool = False,
) -> _Grid:
    """Place samples on the step grid.

    With ``unset_zero_stamps`` a zero stamp counts as unset even in a run whose clock starts at
    zero (the setpoint: ``ros2 topic pub`` into a lockstep run stamps 0 at any step).

    Steps without a message hold the previous finite value.  A step whose message carries a
    non-finite value holds likewise, unless ``keep_non_finite`` (the commands): then the
    non-finite value stays, so that the analysis sees it.
    """
    if not samples.rows:
        empty = np.zeros(width, dtype=np.int64)
        return _Grid(None, n, n, 0, empty, np.zeros(width, dtype=bool), np.zeros(n, dtype=bool))
    stamps = np.asarray(samples.stamps, dtype=np.int64)
    rows = np.asarray(samples.rows, dtype=np.float64).reshape(len(samples.rows), width)
    index = np.rint((stamps - t0_ns) / ts_ns).astype(np.int64)
    # A zero stamp is "unset" unless the run's own clock starts at zero (lockstep step 0).
    unset = (stamps == 0) & ((t0_ns != 0) | unset_zero_stamps)
    by_bag_time = int(np.count_nonzero(unset))
    if by_bag_time:
        bag_times = np.asarray(samples.bag_times, dtype=np.int64)[unset]
        placed = np.searchsorted(grid_bag_times, bag_times, side="right") - 1
        if t0_ns == 0:
            # a run whose clock starts at 0: a message of step 0 may be received a step late
            # (topics are not ordered among each other), so only a later one is a user's
            placed = np.where(placed < 2, 0, placed)
        index[unset] = placed
    # Step order (arrival order within a step), then samples before the grid give step 0.
    order = np.argsort(index, kind="stable")
    index = np.clip(index[order], 0, None)
    rows = rows[order]
    keep = index < n
    index, rows = index[keep], rows[keep]
    grid = np.full((n, width), np.nan)
    grid[index] = rows  # later samples of the same step overwrite earlier ones
    received = np.zeros(n, dtype=bool)
    received[index] = True
    bad = received[:, None] & ~np.isfinite(grid)
    non_finite = np.count_nonzero(bad, axis=0).astype(np.int64)
    missing = int(n - np.count_nonzero(received))
    finite_any = np.isfinite(grid).any(axis=0)
    held = _hold(grid, bad, keep_non_finite)
    values = grid if finite_any.any() else None
    return _Grid(
        values,
        held if values is not None else n,
        missing,
        by_bag_time,
        non_finite,
        finite_any,
        received,
    )


def _hold(grid: np.ndarray, bad: np.ndarray, keep_non_finite: bool) -> int:
    """Fill each column's steps without a finite value with the previous finite one, in place.

    Steps before the first finite value take that value; with ``keep_non_finite`` the steps
    whose message was non-finite (``bad``) keep it.  Returns the most steps held in a column.
    """
    n = grid.shape[0]
    held = 0
    for col in range(grid.shape[1]):
        column = grid[:, col]
        observed = np.isfinite(column)
        if not observed.any():
            continue
        if keep_non_finite:
            observed = observed | bad[:, col]
        held = max(held, int(n - np.count_nonzero(observed)))
        source = np.isfinite(column)
        last = np.where(source, np.arange(n), -1)
        np.maximum.accumulate(last, out=last)
        first = int(np.argmax(source))
        last[last < 0] = first
        filled = column[last]
        if keep_non_finite:
            filled[bad[:, col]] = column[bad[:, col]]
        grid[:, col] = filled
    return held


def _column_or_none(grid: np.ndarray | None, col: int) -> np.ndarray | None:
    if grid is None:
        return None
    values = grid[:, col]
    return values.copy() if np.isfinite(values).all() else None


def needed_topics(require: Iterable[str] | None) -> tuple[str, ...]:
    """The topics a read needs: ``require`` (checked), or :data:`REQUIRED_TOPICS` if None.

    Raises
    ------
    ValueError
        If a name is not a topic of the contract with signals, or ``pressure`` (the step grid)
        is not among them.
    """
    if require is None:
        return REQUIRED_TOPICS
    names = tuple(dict.fromkeys(require))
    unknown = [n for n in names if n not in _SPECS]
    if unknown:
        raise ValueError(
            f"require: unknown topic(s) {', '.join(unknown)} (the contract's: {', '.join(_SPECS)})"
        )
    if topics.PRESSURE not in names:
        raise ValueError(f"require: {topics.PRESSURE} defines the steps and must be required")
    return names


def read_run(
    path: str | os.PathLike[str],
    *,
    limits: LimitsChoice | ConstraintLimits | None = None,
    namespace: str | None = None,
    label: str | None = None,
    require: Iterable[str] | None = None,
) -> RunSeries:
    """Read a recording of one run into a :class:`RunSeries` (see the module docstring).

    Parameters
    ----------
    path : path-like
        Bag directory or storage file.
    limits : LimitsChoice or ConstraintLimits, optional
        Constraint limits for the series.  Default: from the recorded ``pressure_controller``
        parameters, else the package defaults; ``metadata["limits_source"]`` says which.
    namespace : str, optional
        Namespace of the nodes; default: the one of the only recorded ``pressure`` topic.
    label : str, optional
        Label of the run; default: the governor mode, else the bag's name.
    require : iterable of str, optional
        The contract topics (relative names) the bag must hold; default
        :data:`REQUIRED_TOPICS` (what the metrics need).  Signals of the other
        :data:`REQUIRED_TOPICS` the bag lacks are NaN at every step.

    Returns
    -------
    RunSeries
        The run on its step grid; ``metadata`` holds the bag path and storage, ``t0_stamp_ns``,
        the topics used, the recorded parameters (node -> YAML text; ``parameter_values``:
        node -> parsed values, for the metrics), ``governor_mode`` (the mode of the most
        steps), ``governor_modes`` (each segment of one mode: :func:`mode_segments`),
        ``limits_source``, ``held_samples``, ``aligned_by_bag_time``, ``non_finite_samples``,
        ``missing_samples`` (steps without a message, per per-step topic), ``lost_messages``
        (the recorder's count of messages lost, per topic; None for a bag of another
        recorder), ``recorder_gaps`` (the recorder's gaps in per-step topics,
        ``{topic, after_ns, before_ns, periods}``; None for a bag of another recorder),
        ``missed_at_start`` (per topic, messages published before the recorder's first; None
        likewise), ``received_steps`` (per per-step topic, a boolean per step: whether a message
        is on it), ``absent_topics`` (required topics not needed by ``require`` and not
        recorded) and ``warnings``.

    Raises
    ------
    BagNotFoundError, CorruptBagError
        If the bag is absent or unreadable.
    MissingTopicError
        If a required topic is absent or has no messages (the message names them all).
    TopicTypeError
        If a topic has the wrong type or JointState names.
    """
    path = Path(path)
    needed = needed_topics(require)
    raw = _read_messages(path, namespace, needed)
    names, samples = raw.names, raw.samples
    warnings = list(raw.warnings)
    _check_samples(path, raw, needed)
    recorded = _recorded_parameters(raw.parameters, path)
    controller = recorded.get(ControllerParameters.NODE_NAME)
    ts_param = controller.Ts if controller is not None else None
    t0_ns, ts_ns, n = _grid(samples[topics.PRESSURE], ts_param, path, warnings)
    time_notes, backward = time_warnings(
        {names[name]: entry.stamps for name, entry in samples.items()},
        t0_ns,
        ts_ns,
        n,
        unbounded=tuple(names[spec.name] for spec in READ_TOPICS if not spec.per_step),
    )
    warnings += time_notes
    placed = _place_all(samples, t0_ns, ts_ns, n)
    warnings += _grid_warnings(placed, names, n)
    warnings += _lost_warnings(raw.lost)
    warnings += _non_finite_warnings(_non_finite_counts(placed, names), names)
    grids = {name: grid.values for name, grid in placed.items()}
    _check_finite(path, raw, grids, needed)
    absent = [name for name in REQUIRED_TOPICS if grids.get(name) is None]
    if absent:
        lacking = [s.name for name in absent for s in _SPECS[name].signals if s.series == "steps"]
        warnings.append(
            f"{', '.join(names[n] for n in absent)} not recorded (a press driver's recording?): "
            f"{', '.join(lacking)} are NaN; the identification needs none of them, the metrics "
            "do"
        )

    status = samples.get(topics.GOVERNOR_STATUS)
    segments = mode_segments(status.stamps, status.frames, t0_ns) if status is not None else []
    if len(segments) > 1:
        warnings.append(
            "the governor switched modes during the run: "
            + ", ".join(f"{s['mode']} {s['from_s']:.3f}-{s['to_s']:.3f} s" for s in segments)
            + "; the label is the mode of the most steps"
        )
    mode = _governor_mode(segments, recorded)
    choice = _limits_choice(limits, controller)
    ts = ts_ns * 1e-9
    return RunSeries.from_signals(
        ts,
        np.arange(n) * ts,
        choice.limits,
        _series_signals(grids, n),
        label=label or mode or path.name,
        late_commands=_last_count(grids, topics.PLANT_STATUS, "late_commands"),
        metadata={
            **_metadata(raw, placed, t0_ns, mode, choice.source, backward, warnings),
            "governor_modes": segments,
            "absent_topics": [names[n] for n in absent],
        },
    )


def _metadata(
    raw: _Recording,
    placed: Mapping[str, _Grid],
    t0_ns: int,
    mode: str | None,
    limits_source: str,
    backward: dict[str, int],
    warnings: list[str],
) -> dict[str, Any]:
    """``RunSeries.metadata`` of a recording (see :func:`read_run`)."""
    names = raw.names
    return {
        "source": str(raw.path),
        "storage": raw.storage,
        "namespace": raw.namespace,
        "topics": {name: names[name] for name in raw.samples},
        "t0_stamp_ns": t0_ns,
        "governor_mode": mode,
        "parameters": raw.parameters,
        "parameter_values": _parameter_values(raw.parameters, raw.path),
        "limits_source": limits_source,
        "held_samples": {names[name]: grid.held for name, grid in placed.items()},
        "missing_samples": {
            names[name]: grid.missing for name, grid in placed.items() if name in PER_STEP_TOPICS
        },
        "lost_messages": raw.lost,
        "recorder_gaps": raw.gaps,
        "missed_at_start": raw.missed_at_start,
        "received_steps": {
            names[name]: grid.received for name, grid in placed.items() if name in PER_STEP_TOPICS
        },
        "aligned_by_bag_time": {
            names[name]: grid.by_bag_time for name, grid in placed.items() if grid.by_bag_time
        },
        "non_finite_samples": _non_finite_counts(placed, names),
        "backward_stamps": backward,
        "warnings": warnings,
    }


@dataclass
class _Recording:
    """What :func:`_read_messages` took from a bag: decoded samples per topic and more."""

    path: Path
    namespace: str
    names: dict[str, str]  # contract topic -> recorded topic
    bag_topics: Mapping[str, TopicInfo]
    samples: dict[str, _Samples]
    parameters: dict[str, str]  # node -> YAML text
    warnings: list[str]
    storage: str
    lost: dict[str, int] | None
    gaps: list[dict[str, Any]] | None  # the recorder's gaps (None: not recorded)
    missed_at_start: dict[str, int] | None  # the recorder's count (None: not recorded)


def _read_messages(path: Path, namespace: str | None, needed: Sequence[str]) -> _Recording:
    """Decode the contract's topics and the nodes' parameters of one namespace of a bag.

    ``needed``: the topics the bag must hold (:func:`needed_topics`).
    """
    with BagReader(path) as reader:
        bag_topics = reader.topics
        ns = (
            _normalise_namespace(namespace)
            if namespace is not None
            else find_namespace(bag_topics, path) or "/"
        )
        names = {name: _join(ns, name) for name in REQUIRED_TOPICS + OPTIONAL_TOPICS}
        _check_topics(path, bag_topics, names, needed)
        parameter_topics = {
            topic: node
            for topic, info in bag_topics.items()
            if info.msgtype == topics.STRING
            and (node := node_of_parameter_topic(topic)) is not None
            and topic == topics.effective_parameters_topic(node, ns)
        }
        wanted = {names[n]: n for n in names if names[n] in bag_topics}
        samples = {name: _Samples() for name in wanted.values()}
        parameters: dict[str, str] = {}
        layouts = {
            name: _JointLayout(topic, _SPECS[name], path)
            for topic, name in wanted.items()
            if _SPECS[name].msgtype == topics.JOINT_STATE
        }
        for message in reader.messages(list(wanted) + list(parameter_topics)):
            if message.topic in parameter_topics:
                parameters[parameter_topics[message.topic]] = reader.decode(message).data
                continue
            name = wanted[message.topic]
            layout = layouts.get(name)
            if layout is not None:
                stamp, frame_id, joint_names, position, velocity = _joint_state(reader, message)
                index = layout.indices(joint_names)
                row: Any = _select(position, index)
                if layout.with_velocity:
                    row += _select(velocity, index)
            else:
                stamp, frame_id, row = _fluid_pressure(reader, message)
            entry = samples[name]
            entry.stamps.append(stamp)
            entry.bag_times.append(message.timestamp_ns)
            entry.rows.append(row)
            entry.frames.append(frame_id)
            if frame_id:
                entry.frame_ids.add(frame_id)
        return _Recording(
            path,
            ns,
            names,
            bag_topics,
            samples,
            parameters,
            list(reader.warnings),
            reader.storage_identifier,
            parse_loss_report(reader.custom_data.get(LOST_KEY)),
            parse_gaps_report(reader.custom_data.get(GAPS_KEY)),
            parse_loss_report(reader.custom_data.get(MISSED_AT_START_KEY)),
        )


def _check_samples(path: Path, raw: _Recording, needed: Sequence[str]) -> None:
    """Every needed topic has messages (:class:`MissingTopicError` names those without)."""
    missing = [n for n in needed if not raw.samples.get(n) or not raw.samples[n].rows]
    if missing:
        raise MissingTopicError(
            f"bag {path}: no messages on {', '.join(raw.names[n] for n in missing)}",
            tuple(missing),
            tuple(sorted(raw.bag_topics)),
        )


def _place_all(samples: dict[str, _Samples], t0_ns: int, ts_ns: float, n: int) -> dict[str, _Grid]:
    """Every topic on the step grid of the ``pressure`` topic."""
    grid_bag_times = _grid_bag_times(samples[topics.PRESSURE], t0_ns, ts_ns, n)
    return {
        name: _on_grid(
            entry,
            t0_ns,
            ts_ns,
            n,
            grid_bag_times,
            len(SIGNALS[name]),
            keep_non_finite=name in _KEEP_NON_FINITE,
            unset_zero_stamps=name in _ZERO_STAMP_UNSET,
        )
        for name, entry in samples.items()
    }


def _grid_warnings(placed: Mapping[str, _Grid], names: Mapping[str, str], n: int) -> list[str]:
    """Steps without a message of the topics published at every step."""
    return [
        f"{names[name]}: {grid.missing} of {n} steps have no message (missing "
        "samples); they hold the previous value"
        for name, grid in placed.items()
        if name in PER_STEP_TOPICS and grid.values is not None and grid.missing
    ]


def _lost_warnings(lost: Mapping[str, int] | None) -> list[str]:
    return [
        f"{topic}: the recorder lost {count} message(s) (publication sequence numbers skipped)"
        for topic, count in (lost or {}).items()
    ]


def _non_finite_counts(placed: Mapping[str, _Grid], names: Mapping[str, str]) -> dict[str, int]:
    """``{"<topic>/<signal>": steps}`` whose message had a non-finite value."""
    result: dict[str, int] = {}
    for name, grid in placed.items():
        for col, signal in enumerate(SIGNALS[name]):
            # An all-NaN column is a signal the publisher does not provide (not a fault).
            if grid.non_finite[col] and grid.finite_any[col]:
                result[f"{names[name]}/{signal}"] = int(grid.non_finite[col])
    return result


def _non_finite_warnings(non_finite: Mapping[str, int], names: Mapping[str, str]) -> list[str]:
    kept = {names[name] for name in _KEEP_NON_FINITE if name in names}
    warnings = []
    for key, count in non_finite.items():
        if key.rsplit("/", 1)[0] in kept:
            warnings.append(
                f"{key}: {count} non-finite command sample(s), kept as such and counted as "
                "violations of the magnitude limit"
            )
        else:
            warnings.append(
                f"{key}: {count} non-finite sample(s); they hold the previous finite value"
            )
    return warnings


def _check_finite(
    path: Path, raw: _Recording, grids: Mapping[str, np.ndarray | None], needed: Sequence[str]
) -> None:
    """Every needed topic has a finite value within the run's steps."""
    for name in needed:
        if grids[name] is None:
            raise MissingTopicError(
                f"bag {path}: {raw.names[name]} has no finite value within the run's steps",
                (name,),
                tuple(sorted(raw.bag_topics)),
            )


def _series_signals(grids: Mapping[str, np.ndarray | None], n: int) -> dict[str, np.ndarray | None]:
    """The ``RunSeries`` signals of the grids by name (``n`` steps).

    A required topic's column is taken as it is (non-finite commands stay; NaN at every step
    for a required topic not recorded, see ``require`` of :func:`read_run`); an optional
    signal is None unless finite at every step.
    """
    result: dict[str, np.ndarray | None] = {}
    for spec in READ_TOPICS:
        grid = grids.get(spec.name)
        for col, signal in enumerate(spec.signals):
            if signal.series != "steps":
                continue
            if spec.required:
                column = grid[:, col] if grid is not None else np.full(n, np.nan)
                result[signal.name] = typed_signal(column, signal.kind)
                continue
            values = _column_or_none(grid, col)
            result[signal.name] = typed_signal(values, signal.kind) if values is not None else None
    return result


def _last_count(grids: Mapping[str, np.ndarray | None], topic: str, signal: str) -> int | None:
    """The last value of a count signal kept as such (``RunSeries.late_commands``)."""
    grid = grids.get(topic)
    col = SIGNALS[topic].index(signal)
    if grid is None or not np.isfinite(grid[-1, col]):
        return None
    return int(grid[-1, col])


def _check_topics(
    path: Path, bag_topics: Mapping[str, TopicInfo], names: dict[str, str], needed: Sequence[str]
) -> None:
    for name, topic in names.items():
        info = bag_topics.get(topic)
        if info is not None and info.msgtype != _TYPES[name]:
            raise TopicTypeError(
                f"bag {path}: {topic} has type {info.msgtype}, the contract's is {_TYPES[name]}"
            )
    missing = [n for n in needed if bag_topics.get(names[n]) is None]
    empty = [n for n in needed if n not in missing and bag_topics[names[n]].count == 0]
    if not missing and not empty:
        return
    parts = []
    if missing:
        parts.append(f"lacks {', '.join(names[n] for n in missing)}")
    if empty:
        parts.append(f"has no messages on {', '.join(names[n] for n in empty)}")
    present = sorted(bag_topics)
    hint = " (is it a recording of hydro_press_control?)" if missing else ""
    raise MissingTopicError(
        f"bag {path} {' and '.join(parts)}: reading it needs "
        f"{', '.join(names[n] for n in needed)}; the bag has "
        f"{', '.join(present) or 'no topics'}{hint}",
        tuple(missing + empty),
        tuple(present),
    )


def _recorded_parameters(parameters: dict[str, str], path: Path) -> dict[str, Any]:
    """Validated parameter sets of the controller and governor found in the bag."""
    result: dict[str, Any] = {}
    for node, text in parameters.items():
        where = f"bag {path}: {topics.effective_parameters_topic(node)}"
        _, values = parse_parameters_yaml(text, where)
        if node == ControllerParameters.NODE_NAME:
            result[node] = controller_parameters_from(values, where)
        elif node == GovernorParameters.NODE_NAME:
            result[node] = values
    return result


def _parameter_values(parameters: dict[str, str], path: Path) -> dict[str, dict[str, Any]]:
    """Node -> recorded parameter values (flat); a node whose YAML does not parse is left out."""
    result: dict[str, dict[str, Any]] = {}
    for node, text in parameters.items():
        try:
            where = f"bag {path}: {topics.effective_parameters_topic(node)}"
            _, values = parse_parameters_yaml(text, where)
        except BagError:
            continue
        result[node] = values
    return result


def _grid(
    pressure: _Samples, ts_param: float | None, path: Path, warnings: list[str]
) -> tuple[int, float, int]:
    stamps = np.unique(np.asarray(pressure.stamps, dtype=np.int64))
    if len(stamps) >= 2:
        intervals = np.diff(stamps)
        ts_ns = float(np.median(intervals))
        # the whole span over its number of periods (each interval's, rounded): the median of
        # jittered intervals (a realtime driver's stamps) is off by a fraction of a
        # microsecond, which adds up to whole periods over a long run
        periods = int(np.rint(intervals / ts_ns).sum())
        if periods > 0:
            ts_ns = float(stamps[-1] - stamps[0]) / periods
    elif ts_param is not None:
        ts_ns = ts_param * 1e9
    else:
        raise BagError(
            f"bag {path}: one {topics.PRESSURE} stamp only and no recorded Ts: no control period"
        )
    if ts_param is not None and abs(ts_ns - ts_param * 1e9) > 1e-3 * ts_param * 1e9:
        warnings.append(
            f"pressure stamps are {ts_ns * 1e-6:.6g} ms apart but the recorded controller Ts is "
            f"{ts_param * 1e3:.6g} ms; the stamps define the steps"
        )
    t0_ns = int(stamps[0])
    n = round((int(stamps[-1]) - t0_ns) / ts_ns) + 1
    off_grid = np.abs((stamps - t0_ns) / ts_ns - np.rint((stamps - t0_ns) / ts_ns)) > 0.25
    if off_grid.any():
        warnings.append(
            f"{int(off_grid.sum())} of {len(stamps)} pressure stamps are more than Ts/4 off the "
            "step grid (a realtime run with jitter?); they are rounded to the nearest step"
        )
    return t0_ns, ts_ns, n


def _grid_bag_times(pressure: _Samples, t0_ns: int, ts_ns: float, n: int) -> np.ndarray:
    """Bag (reception) time of each step's pressure message, non-decreasing."""
    stamps = np.asarray(pressure.stamps, dtype=np.int64)
    bag_times = np.asarray(pressure.bag_times, dtype=np.int64)
    index = np.clip(np.rint((stamps - t0_ns) / ts_ns).astype(np.int64), 0, n - 1)
    grid = np.full(n, np.iinfo(np.int64).max, dtype=np.int64)
    np.minimum.at(grid, index, bag_times)
    # Steps without a pressure message take the next step's time (backwards minimum).
    return np.minimum.accumulate(grid[::-1])[::-1]


def mode_segments(stamps: Sequence[int], frames: Sequence[str], t0_ns: int) -> list[dict[str, Any]]:
    """The governor's modes over time: maximal runs of one ``frame_id`` in stamp order.

    Returns
    -------
    list of dict
        ``{"mode", "from_s", "to_s", "steps"}`` per segment (times of its first and last
        sample relative to ``t0_ns`` [s]), in time order; samples without a frame_id are left
        out.
    """
    order = sorted((s, f) for s, f in zip(stamps, frames, strict=True) if f)
    segments: list[dict[str, Any]] = []
    for stamp, frame in order:
        t = (stamp - t0_ns) * 1e-9
        if segments and segments[-1]["mode"] == frame:
            segments[-1]["to_s"] = t
            segments[-1]["steps"] += 1
        else:
            segments.append({"mode": frame, "from_s": t, "to_s": t, "steps": 1})
    return segments


def main_mode(segments: Sequence[Mapping[str, Any]]) -> str | None:
    """The mode of the most samples (the first seen of equals); None without segments."""
    steps: dict[str, int] = {}
    for segment in segments:
        steps[segment["mode"]] = steps.get(segment["mode"], 0) + int(segment["steps"])
    return max(steps, key=lambda mode: steps[mode]) if steps else None


def _governor_mode(
    segments: Sequence[Mapping[str, Any]], recorded: Mapping[str, Any]
) -> str | None:
    mode = main_mode(segments)
    if mode is not None:
        return mode
    values = recorded.get(GovernorParameters.NODE_NAME)
    return governor_mode_from(values) if values is not None else None


def _limits_choice(
    limits: LimitsChoice | ConstraintLimits | None, controller: ControllerParameters | None
) -> LimitsChoice:
    if isinstance(limits, LimitsChoice):
        return limits
    if isinstance(limits, ConstraintLimits):
        return LimitsChoice(limits, "given by the caller")
    if controller is not None:
        return LimitsChoice(
            controller.limits,
            f"bag parameters ({topics.effective_parameters_topic(ControllerParameters.NODE_NAME)})",
            controller.Ts,
        )
    return default_limits()
