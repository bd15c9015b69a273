"""The time series of one closed-loop run, as the simulator makes it and the analysis reads it.

A :class:`RunSeries` is the common currency between the offline simulator, the bag reader, the
metrics and the plots: every array has one sample per control step ``k`` at time ``t[k]``.
Its signal fields are the signals of the topic contract (``topics.CONTRACT_TOPICS``, where
each has its unit and its topic), named as there.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from hydro_press_control.records import ConstraintLimits
from hydro_press_control.topics import SignalKind, series_signals

__all__ = ["ConstraintLimits", "RunSeries"]


@dataclass
class RunSeries:
    """One run sampled at the control period ``ts``.

    Pressures in Pa (gauge), positions in m / rad, commands in rad and V, flows in m^3/s.
    Optional signals are ``None`` when the run did not produce them (a bag without them).
    """

    ts: float
    t: np.ndarray
    setpoint: np.ndarray
    reference: np.ndarray
    pressure: np.ndarray
    u_alpha: np.ndarray
    u_v: np.ndarray
    limits: ConstraintLimits
    label: str = ""
    piston_position: np.ndarray | None = None
    piston_velocity: np.ndarray | None = None
    swashplate_angle: np.ndarray | None = None
    swashplate_rate: np.ndarray | None = None
    valve_position: np.ndarray | None = None
    valve_velocity: np.ndarray | None = None
    q_in: np.ndarray | None = None
    q_pump: np.ndarray | None = None
    q_valve: np.ndarray | None = None
    #: alpha_k of (23) per step (``governor_status/alpha``).
    alpha: np.ndarray | None = None
    filtered_setpoint: np.ndarray | None = None
    violation_foreseen: np.ndarray | None = None
    hold_infeasible: np.ndarray | None = None
    iterations: np.ndarray | None = None
    #: Wall time of the governor step [s] (``governor_status/compute_time``).
    compute_time: np.ndarray | None = None
    #: The governor's stall flag per step (see ``GovernorParameters.stall_time``).
    stalled: np.ndarray | None = None
    #: x_d as the governor followed it [Pa] (``governor_status/accepted_setpoint``).
    accepted_setpoint: np.ndarray | None = None
    late_commands: int | None = None
    #: Free-form provenance: parameter sets, profile, governor mode, source of the limits.
    metadata: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_signals(
        cls,
        ts: float,
        t: np.ndarray,
        limits: ConstraintLimits,
        signals: Mapping[str, np.ndarray | None],
        *,
        label: str = "",
        late_commands: int | None = None,
        metadata: dict[str, Any] | None = None,
    ) -> RunSeries:
        """A series from its signal arrays by name (the contract's signal names).

        Raises
        ------
        ValueError
            If a required signal is missing or a name is not a signal field.
        """
        unknown = sorted(set(signals) - _SIGNAL_FIELDS)
        missing = [name for name in _REQUIRED if signals.get(name) is None]
        if unknown or missing:
            raise ValueError(
                f"RunSeries signals: unknown {unknown or 'none'}, missing {missing or 'none'}"
            )
        required = {name: np.asarray(signals[name]) for name in _REQUIRED}
        series = cls(
            ts,
            t,
            setpoint=required["setpoint"],
            reference=required["reference"],
            pressure=required["pressure"],
            u_alpha=required["u_alpha"],
            u_v=required["u_v"],
            limits=limits,
            label=label,
            late_commands=late_commands,
            metadata=metadata if metadata is not None else {},
        )
        for name, values in signals.items():
            if name not in _REQUIRED:
                setattr(series, name, values)
        return series


#: Signal fields of :class:`RunSeries` that every series has.
_REQUIRED = ("setpoint", "reference", "pressure", "u_alpha", "u_v")
#: The per-step float signals of :class:`RunSeries` (no flags, no counts), in the contract's
#: order (``topics.CONTRACT_TOPICS``).
VALUE_SIGNALS: tuple[str, ...] = tuple(
    signal.name for _topic, signal in series_signals() if signal.kind == "value"
)
#: The float signals a series may lack (those of the contract's optional topics and signals).
OPTIONAL_VALUE_SIGNALS: tuple[str, ...] = tuple(n for n in VALUE_SIGNALS if n not in _REQUIRED)
#: Every per-step signal field of :class:`RunSeries`.
_SIGNAL_FIELDS = frozenset(
    f.name
    for f in fields(RunSeries)
    if f.name not in ("ts", "t", "limits", "label", "metadata", "late_commands")
)


def typed_signal(values: np.ndarray, kind: SignalKind) -> np.ndarray:
    """A signal's column as ``RunSeries`` holds it: flags as bool (> 0.5), counts as int64."""
    if kind == "flag":
        return np.asarray(values) > 0.5
    if kind == "count":
        return np.rint(values).astype(np.int64)
    return np.array(values, dtype=np.float64)
