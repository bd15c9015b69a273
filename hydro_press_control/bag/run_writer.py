"""Writing a :class:`~hydro_press_control.series.RunSeries` as the nodes' rosbag2 recording.

The offline simulator writes the same topics, message types, stamps and QoS as a recording of
the nodes in lockstep mode (``bag_recorder`` in the root namespace), so that one analysis
(:func:`hydro_press_control.bag.run_reader.read_run`) serves both.  Step ``k`` is stamped
``t[0] + k * Ts`` (header stamps and bag times alike) and ``/clock`` carries the same time.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hydro_press_control import topics
from hydro_press_control.bag import cdr
from hydro_press_control.bag.errors import BagError
from hydro_press_control.bag.typestore import LATCHED_QOS, string_cdr
from hydro_press_control.bag.writer import BagWriter
from hydro_press_control.ros_yaml import dump_parameters
from hydro_press_control.series import RunSeries

#: The topics written at every step (after ``/clock``), in the signal table's order: those with
#: a signal of which ``RunSeries`` holds one value per step (``topics.series_signals``).  The
#: reader aligns each topic by its stamps, so the order among the topics of one step is free.
STEP_ORDER = tuple(dict.fromkeys(spec.name for spec, _ in topics.series_signals()))


def absolute(name: str) -> str:
    """The topic name as recorded from the root namespace (``pressure`` -> ``/pressure``)."""
    return name if name.startswith("/") else f"/{name}"


def parameter_topic(node: str) -> str:
    """The recorded name of a node's ``~/effective_parameters`` topic."""
    return topics.effective_parameters_topic(node)


def parameters_yaml_of(series: RunSeries) -> dict[str, str]:
    """ROS-format YAML per node from ``series.metadata["parameters"]`` (node -> dict).

    The offline simulator stores its parameter sets there; a node publishes the same text on
    ``~/effective_parameters``.
    """
    sets = series.metadata.get("parameters") or {}
    result: dict[str, str] = {}
    for node, values in sets.items():
        if isinstance(values, Mapping):
            result[str(node)] = dump_parameters(str(node), values)
    return result


def _governor_mode(series: RunSeries) -> str:
    mode = series.metadata.get("governor_mode")
    if mode:
        return str(mode)
    governor = (series.metadata.get("parameters") or {}).get("reference_governor") or {}
    return str(governor.get("mode") or series.label or "")


def _check_lengths(series: RunSeries) -> int:
    n = len(series.t)
    for name in ("setpoint", "reference", "pressure", "u_alpha", "u_v"):
        if len(getattr(series, name)) != n:
            raise BagError(f"series.{name} has {len(getattr(series, name))} samples, t has {n}")
    if n == 0:
        raise BagError("series has no samples; nothing to write")
    return n


def _stack(series: RunSeries, signals: tuple[topics.Signal, ...], n: int) -> list[list[float]]:
    """Rows (one per step) of ``signals`` of ``series``; NaN for a signal it lacks."""
    columns = [getattr(series, s.name) for s in signals]
    filled = [np.full(n, np.nan) if c is None else np.asarray(c, dtype=np.float64) for c in columns]
    return np.column_stack(filled).tolist()  # Python floats pack fastest


@dataclass(frozen=True)
class _StepTopic:
    """One per-step topic of the series: recorded name and a message per step."""

    topic: str
    msgtype: str
    message: Callable[[int, int], bytes]  # (step, stamp [ns]) -> CDR


def _step_topic(series: RunSeries, spec: topics.TopicSpec, n: int, mode: str) -> _StepTopic | None:
    """The messages of one topic of the contract; None if the series lacks its first signal.

    Signals the series lacks are NaN; a JointState whose velocity signals are all missing
    gets an empty velocity array.
    """
    if getattr(series, spec.signals[0].name) is None:
        return None
    topic = absolute(spec.name)
    if spec.msgtype == topics.FLUID_PRESSURE:
        values = np.asarray(getattr(series, spec.signals[0].name), dtype=np.float64).tolist()
        return _StepTopic(
            topic, spec.msgtype, lambda k, stamp: cdr.encode_fluid_pressure(stamp, values[k])
        )
    velocity_signals = spec.array_signals("velocity")
    if all(getattr(series, s.name) is None for s in velocity_signals):
        velocity_signals = ()
    position = _stack(series, spec.array_signals("position"), n)
    velocity = _stack(series, velocity_signals, n) if velocity_signals else [[]] * n
    layout = cdr.joint_layout(
        spec.joint_names, len(velocity_signals), mode if spec.frame_id else ""
    )
    return _StepTopic(
        topic, spec.msgtype, lambda k, stamp: layout.encode(stamp, position[k], velocity[k])
    )


def _step_topics(series: RunSeries, n: int) -> list[_StepTopic]:
    """The per-step topics the series has, in :data:`STEP_ORDER`."""
    mode = _governor_mode(series)
    found = (_step_topic(series, topics.TOPIC_SPECS[name], n, mode) for name in STEP_ORDER)
    return [entry for entry in found if entry is not None]


def _plant_status(series: RunSeries, n: int, stamp: int) -> bytes:
    """The one ``plant_status`` message at the end: late commands, steps, missed, overruns.

    Missed commands and overruns are not known (NaN).
    """
    assert series.late_commands is not None
    return cdr.joint_layout(topics.PLANT_STATUS_NAMES).encode(
        stamp, (float(series.late_commands), float(n), float("nan"), float("nan"))
    )


def write_run_bag(
    series: RunSeries,
    path: str | os.PathLike[str],
    storage: str = "mcap",
    parameters_yaml: dict[str, str] | None = None,
) -> Path:
    """Write ``series`` as a recording of the nodes' topics.

    Topics (absolute names): ``/clock``, ``/<node>/effective_parameters``, then every topic of
    :data:`STEP_ORDER` whose first signal the series has (``/pressure``, ``/pressure_setpoint``,
    ``/pressure_reference``, ``/actuator_state``, ``/actuator_command``, ``/flow_command``,
    ``/governor_status`` with ``header.frame_id`` = governor mode), and ``/plant_status`` (one
    message at the end if ``late_commands`` is known).

    Parameters
    ----------
    series : RunSeries
        The run.
    path : path-like
        Bag directory to create (must not exist).
    storage : {"mcap", "sqlite3"}
        Storage plugin.
    parameters_yaml : dict of str to str, optional
        Node name -> ROS-format parameter YAML, recorded on ``/<node>/effective_parameters``
        (transient local) at the first step.  Default: from ``series.metadata["parameters"]``.

    Returns
    -------
    Path
        The bag directory.

    Raises
    ------
    BagExistsError
        If ``path`` exists.
    BagError
        If the series is inconsistent or the bag cannot be written.
    """
    n = _check_lengths(series)
    if parameters_yaml is None:
        parameters_yaml = parameters_yaml_of(series)
    t0_ns = round(float(series.t[0]) * 1e9)
    stamps = [t0_ns + topics.step_stamp_ns(k, series.ts) for k in range(n)]
    step_topics = _step_topics(series, n)
    path = Path(path)
    with BagWriter(path, storage) as bag:
        bag.set_custom_data("hydro_press_control.source", str(series.metadata.get("source", "")))
        _add_topics(bag, parameters_yaml, step_topics, series.late_commands is not None)
        for node, text in parameters_yaml.items():
            bag.write(parameter_topic(node), string_cdr(text), stamps[0])
        _write_steps(bag, step_topics, stamps)
        if series.late_commands is not None:
            bag.write(
                absolute(topics.PLANT_STATUS), _plant_status(series, n, stamps[-1]), stamps[-1]
            )
    return path


def _add_topics(
    bag: BagWriter,
    parameters_yaml: Mapping[str, str],
    step_topics: list[_StepTopic],
    plant_status: bool,
) -> None:
    """Register the topics: ``/clock``, the parameters (latched), the per-step topics."""
    bag.add_topic(topics.CLOCK_TOPIC, topics.CLOCK)
    for node in parameters_yaml:
        bag.add_topic(parameter_topic(node), topics.STRING, (LATCHED_QOS,))
    for entry in step_topics:
        bag.add_topic(entry.topic, entry.msgtype)
    if plant_status:
        bag.add_topic(absolute(topics.PLANT_STATUS), topics.JOINT_STATE)


def _write_steps(bag: BagWriter, step_topics: list[_StepTopic], stamps: list[int]) -> None:
    """One lockstep step after the other: ``/clock``, then the step's topics."""
    write = bag.write
    clock = cdr.encode_clock
    entries = [(entry.topic, entry.message) for entry in step_topics]
    for k, stamp in enumerate(stamps):
        write(topics.CLOCK_TOPIC, clock(stamp), stamp)
        for topic, message in entries:
            write(topic, message(k, stamp), stamp)
