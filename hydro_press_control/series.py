"""The time series of one closed-loop run, as the simulator makes it and the analysis reads it.

A :class:`RunSeries` is the common currency between the offline simulator, the bag reader, the
metrics and the plots: every array has one sample per control step ``k`` at time ``t[k]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hydro_press_control.records import ConstraintLimits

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
    alpha_k: np.ndarray | None = None
    filtered_setpoint: np.ndarray | None = None
    violation_foreseen: np.ndarray | None = None
    hold_infeasible: np.ndarray | None = None
    iterations: np.ndarray | None = None
    governor_compute_s: np.ndarray | None = None
    #: The governor's stall flag per step (see ``GovernorParameters.stall_time``).
    stalled: np.ndarray | None = None
    late_commands: int | None = None
    #: Free-form provenance: parameter sets, profile, governor mode, source of the limits.
    metadata: dict[str, Any] = field(default_factory=dict)
