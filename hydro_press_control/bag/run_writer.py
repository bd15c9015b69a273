"""Writing a :class:`~hydro_press_control.series.RunSeries` as the nodes' rosbag2 recording.

The offline simulator writes the same topics, message types, stamps and QoS as a recording of
the nodes in lockstep mode (``bag_recorder`` in the root namespace), so that one analysis
(:func:`hydro_press_control.bag.run_reader.read_run`) serves both.  Step ``k`` is stamped
``t[0] + k * Ts`` (header stamps and bag times alike) and ``/clock`` carries the same time.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hydro_press_control import topics
from hydro_press_control.bag.cdr import encode_fluid_pressure as fluid_pressure_cdr
from hydro_press_control.bag.cdr import encode_joint_state as joint_state_cdr
from hydro_press_control.bag.errors import BagError
from hydro_press_control.bag.typestore import LATCHED_QOS, clock_cdr, string_cdr
from hydro_press_control.bag.writer import BagWriter
from hydro_press_control.ros_yaml import dump_parameters
from hydro_press_control.series import RunSeries


def absolute(name: str) -> str:
    """The topic name as recorded from the root namespace (``pressure`` -> ``/pressure``)."""
    return name if name.startswith("/") else f"/{name}"


def parameter_topic(node: str) -> str:
    """The recorded name of a node's ``~/effective_parameters`` topic."""
    return f"/{node}{topics.EFFECTIVE_PARAMETERS_SUFFIX}"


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


def _column(values: np.ndarray | None, n: int) -> np.ndarray:
    if values is None:
        return np.full(n, np.nan)
    return np.asarray(values, dtype=np.float64)


def _check_lengths(series: RunSeries) -> int:
    n = len(series.t)
    for name in ("setpoint", "reference", "pressure", "u_alpha", "u_v"):
        if len(getattr(series, name)) != n:
            raise BagError(f"series.{name} has {len(getattr(series, name))} samples, t has {n}")
    return n


def write_run_bag(
    series: RunSeries,
    path: str | os.PathLike[str],
    storage: str = "mcap",
    parameters_yaml: dict[str, str] | None = None,
) -> Path:
    """Write ``series`` as a recording of the nodes' topics.

    Topics (absolute names): ``/clock``, ``/pressure``, ``/actuator_state`` (if the series has
    the piston, swashplate and valve positions), ``/pressure_setpoint``, ``/governor_status``
    (if it has ``alpha_k``; ``header.frame_id`` = governor mode), ``/pressure_reference``,
    ``/actuator_command``, ``/flow_command`` (if it has ``q_in``), ``/plant_status`` (one
    message at the end if ``late_commands`` is known) and ``/<node>/effective_parameters``.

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
    if n == 0:
        raise BagError("series has no samples; nothing to write")
    if parameters_yaml is None:
        parameters_yaml = parameters_yaml_of(series)
    t0_ns = round(float(series.t[0]) * 1e9)
    stamps = [t0_ns + topics.step_stamp_ns(k, series.ts) for k in range(n)]
    mode = _governor_mode(series)

    state = (series.piston_position, series.swashplate_angle, series.valve_position)
    velocity = (series.piston_velocity, series.swashplate_rate, series.valve_velocity)
    state_fields = [f for f in state if f is not None]
    velocity_fields = [f for f in velocity if f is not None]
    has_state = len(state_fields) == len(state)
    has_velocity = has_state and len(velocity_fields) == len(velocity)
    state_pos = np.column_stack(state_fields) if has_state else None
    state_vel = np.column_stack(velocity_fields) if has_velocity else None
    command = np.column_stack([series.u_alpha, series.u_v]).astype(np.float64)
    flow = (
        np.column_stack(
            [_column(series.q_in, n), _column(series.q_pump, n), _column(series.q_valve, n)]
        )
        if series.q_in is not None
        else None
    )
    governor = (
        np.column_stack(
            [
                _column(series.alpha_k, n),
                _column(series.filtered_setpoint, n),
                _column(series.violation_foreseen, n),
                _column(series.hold_infeasible, n),
                _column(series.iterations, n),
                _column(series.governor_compute_s, n),
                _column(series.stalled, n),
            ]
        )
        if series.alpha_k is not None
        else None
    )

    path = Path(path)
    with BagWriter(path, storage) as bag:
        bag.set_custom_data("hydro_press_control.source", str(series.metadata.get("source", "")))
        bag.add_topic(topics.CLOCK_TOPIC, topics.CLOCK)
        for node in parameters_yaml:
            bag.add_topic(parameter_topic(node), topics.STRING, (LATCHED_QOS,))
        for name, msgtype, present in (
            (topics.PRESSURE, topics.FLUID_PRESSURE, True),
            (topics.ACTUATOR_STATE, topics.JOINT_STATE, has_state),
            (topics.PRESSURE_SETPOINT, topics.FLUID_PRESSURE, True),
            (topics.GOVERNOR_STATUS, topics.JOINT_STATE, governor is not None),
            (topics.PRESSURE_REFERENCE, topics.FLUID_PRESSURE, True),
            (topics.ACTUATOR_COMMAND, topics.JOINT_STATE, True),
            (topics.FLOW_COMMAND, topics.JOINT_STATE, flow is not None),
            (topics.PLANT_STATUS, topics.JOINT_STATE, series.late_commands is not None),
        ):
            if present:
                bag.add_topic(absolute(name), msgtype)

        for node, text in parameters_yaml.items():
            bag.write(parameter_topic(node), string_cdr(text), stamps[0])
        _write_steps(bag, series, stamps, state_pos, state_vel, command, flow, governor, mode)
        if series.late_commands is not None:
            bag.write(
                absolute(topics.PLANT_STATUS),
                joint_state_cdr(
                    stamps[-1],
                    topics.PLANT_STATUS_NAMES,
                    [float(series.late_commands), float(n), float("nan")],
                ),
                stamps[-1],
            )
    return path


def _write_steps(
    bag: BagWriter,
    series: RunSeries,
    stamps: list[int],
    state_pos: np.ndarray | None,
    state_vel: np.ndarray | None,
    command: np.ndarray,
    flow: np.ndarray | None,
    governor: np.ndarray | None,
    mode: str,
) -> None:
    """One lockstep step after the other, in the order the nodes publish them."""
    pressure = np.asarray(series.pressure, dtype=np.float64)
    setpoint = np.asarray(series.setpoint, dtype=np.float64)
    reference = np.asarray(series.reference, dtype=np.float64)
    t_clock, t_p, t_state = (
        topics.CLOCK_TOPIC,
        absolute(topics.PRESSURE),
        absolute(topics.ACTUATOR_STATE),
    )
    t_sp, t_gov, t_ref = (
        absolute(topics.PRESSURE_SETPOINT),
        absolute(topics.GOVERNOR_STATUS),
        absolute(topics.PRESSURE_REFERENCE),
    )
    t_cmd, t_flow = absolute(topics.ACTUATOR_COMMAND), absolute(topics.FLOW_COMMAND)
    write = bag.write
    empty: Any = ()
    for k, stamp in enumerate(stamps):
        write(t_clock, clock_cdr(stamp), stamp)
        write(t_p, fluid_pressure_cdr(stamp, pressure[k]), stamp)
        if state_pos is not None:
            write(
                t_state,
                joint_state_cdr(
                    stamp,
                    topics.ACTUATOR_STATE_NAMES,
                    state_pos[k],
                    state_vel[k] if state_vel is not None else empty,
                ),
                stamp,
            )
        write(t_sp, fluid_pressure_cdr(stamp, setpoint[k]), stamp)
        if governor is not None:
            write(
                t_gov,
                joint_state_cdr(stamp, topics.GOVERNOR_STATUS_NAMES, governor[k], frame_id=mode),
                stamp,
            )
        write(t_ref, fluid_pressure_cdr(stamp, reference[k]), stamp)
        write(t_cmd, joint_state_cdr(stamp, topics.ACTUATOR_COMMAND_NAMES, command[k]), stamp)
        if flow is not None:
            write(t_flow, joint_state_cdr(stamp, topics.FLOW_COMMAND_NAMES, flow[k]), stamp)
