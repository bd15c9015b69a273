"""The records the control core exchanges with whatever drives it: sensors in, commands out.

Neither the simulated press (:mod:`plant`), the bags (:mod:`bag`) nor the nodes own these: a
hardware driver, the offline simulator and the ROS nodes all speak them, and the controller
and governor import only this module for them (never the simulator).  Every record is a
``NamedTuple`` of floats (and flags), so the numba kernels take them as they are.

Units: pressures in Pa (gauge), piston in m and m/s, swashplate in rad and rad/s, spool in m and
m/s, valve command in V, flows in m^3/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from operator import itemgetter
from typing import Any, NamedTuple, TypeVar

R = TypeVar("R", bound=tuple[Any, ...])


class Measurement(NamedTuple):
    """What the press's sensors report at one step (the ``pressure`` and ``actuator_state`` topics).

    Pressure in Pa (gauge); piston in m, m/s; swashplate in rad, rad/s; spool in m, m/s.
    """

    pressure: float
    piston_position: float
    piston_velocity: float
    swashplate_angle: float
    swashplate_rate: float
    valve_position: float
    valve_velocity: float

    def is_finite(self) -> bool:
        """True when every value is finite."""
        return math.isfinite(sum(self))

    @classmethod
    def zero(cls) -> Measurement:
        """Every signal 0 (the typing sample of the compiled entry points)."""
        return cls._make([0.0] * len(cls._fields))


class ControllerState(NamedTuple):
    """The controller's state between two steps (the ``controller_state`` signals, in order).

    Attributes
    ----------
    observer_pressure : float
        The observer's pressure estimate x_hat of (12) [Pa].
    disturbance : float
        The observer's disturbance estimate d_hat of (12) [m^3/s].
    allocator_z1, allocator_z2 : float
        The allocator filter's state z1, z2 of (17), transposed direct form II [m^3/s].
    u_alpha_prev, u_v_prev : float
        The commands sent last [rad], [V].
    reference_prev : float
        x_d^rev(k-1) [Pa].

    Notes
    -----
    With ``control_law: pid_ff`` (the PID baseline, ``controller.pid_ff_law``) the fields
    keep their names and units but three DOB meanings do not apply: ``observer_pressure`` is
    the derivative filter's low-passed pressure x_f [Pa], ``disturbance`` is minus the integral
    action's flow, -Q_I [m^3/s] (the flow the integral ascribes to a disturbance, with d_hat's
    sign, so ``prediction_disturbance: observer`` reads a like quantity), and
    ``allocator_z1``, ``allocator_z2`` are 0.  The commands sent and x_d^rev(k-1) are as above.
    """

    observer_pressure: float = 0.0
    disturbance: float = 0.0
    allocator_z1: float = 0.0
    allocator_z2: float = 0.0
    u_alpha_prev: float = 0.0
    u_v_prev: float = 0.0
    reference_prev: float = 0.0


class ControllerOutput(NamedTuple):
    """One step's commands and flows: u_alpha [rad], u_v [V], Q_in,d, Q_p,d, Q_v,d [m^3/s]."""

    u_alpha: float
    u_v: float
    q_in: float
    q_pump: float
    q_valve: float


class GovernorOutput(NamedTuple):
    """One governor step.

    Attributes
    ----------
    reference : float
        Revised reference x_d^rev(k) [Pa] for the controller.
    alpha : float
        alpha_k of (23) (1 for the modes without a prediction).
    filtered_setpoint : float
        x_df [Pa]: the RG's input (the filtered or rate-limited setpoint).
    violation_foreseen : bool
        The prediction at alpha_k = 1 violated a constraint.
    hold_infeasible : bool
        Not even holding the previous reference was feasible.
    iterations : int
        Predictions run.
    compute_time : float
        Wall time of the step [s].
    setpoint_rejected : bool
        The setpoint was not finite and the last valid one was used.
    setpoint_clamped : bool
        The setpoint was outside [setpoint_min, setpoint_max] and was clamped.
    stalled : bool
        For more than ``stall_time`` the reference has not closed ``STALL_PROGRESS`` (10 %) of
        its distance to the accepted setpoint, which is more than ``STALL_TOLERANCE`` away
        (see :mod:`hydro_press_control.governor`).
    accepted_setpoint : float
        x_d [Pa] as the governor followed it this step: the setpoint in force, clamped to
        [setpoint_min, setpoint_max] (the last valid one after a rejected setpoint).
    """

    reference: float
    alpha: float
    filtered_setpoint: float
    violation_foreseen: bool
    hold_infeasible: bool
    iterations: int
    compute_time: float
    setpoint_rejected: bool = False
    setpoint_clamped: bool = False
    stalled: bool = False
    accepted_setpoint: float = math.nan


#: What the constraints (24)-(25) bound, each between the fields ``<name>_min`` and
#: ``<name>_max`` of :class:`ConstraintLimits` (the keys of the metrics' ``violations``).
CONSTRAINED = ("u_alpha", "du_alpha", "u_v", "du_v")


@dataclass(frozen=True)
class ConstraintLimits:
    """The actuator constraints (24)-(25).

    Magnitudes of the commands: u_alpha [rad], u_v [V]; rates [rad/s], [V/s].  A rate
    constraint on a step is ``du_min * Ts <= u(k) - u(k-1) <= du_max * Ts``.
    """

    u_alpha_min: float
    u_alpha_max: float
    du_alpha_min: float
    du_alpha_max: float
    u_v_min: float
    u_v_max: float
    du_v_min: float
    du_v_max: float


def record_builder(
    record: type[R], names: Sequence[str], source: str
) -> Callable[[Sequence[Any]], R]:
    """A function building ``record`` from values that come in the order of ``names``.

    Each field of ``record`` takes the value of the name that is the field's name (the signal
    table's names are the records' field names), whatever the order of either; a field no
    name gives takes its default.  The mapping is fixed here, once, so building a record costs
    one ``itemgetter`` call.

    Parameters
    ----------
    record : NamedTuple class
        The record to build.
    names : sequence of str
        The names of the values, in the order they will come.
    source : str
        Where the values come from (for the error message).

    Raises
    ------
    TypeError
        If a name is no field of ``record``, or a field without a default has no name: the
        message names both, so a signal added to the table without its record field (or the
        other way round) is refused when the module loads, not at the first message.
    """
    fields: tuple[str, ...] = record._fields  # type: ignore[attr-defined]
    defaults: dict[str, Any] = record._field_defaults  # type: ignore[attr-defined]
    unknown = [name for name in names if name not in fields]
    missing = [f for f in fields if f not in names and f not in defaults]
    if unknown or missing or len(set(names)) != len(names):
        raise TypeError(
            f"{record.__name__} from {source}: "
            + "; ".join(
                part
                for part in (
                    f"{', '.join(unknown)} no field of {record.__name__}" if unknown else "",
                    f"no value for {', '.join(missing)}" if missing else "",
                    "a name repeats" if len(set(names)) != len(names) else "",
                )
                if part
            )
            + f" (fields: {', '.join(fields)}; values: {', '.join(names)})"
        )
    index = {name: i for i, name in enumerate(names)}
    absent = [f for f in fields if f not in index]
    extra = tuple(defaults[f] for f in absent)
    order = [index[f] if f in index else len(names) + absent.index(f) for f in fields]
    new = tuple.__new__
    if order == list(range(len(fields))) and not extra:
        return lambda values: new(record, tuple(values))
    pick = itemgetter(*order)
    if len(order) == 1:
        return lambda values: new(record, (pick((*values, *extra)),))
    return lambda values: new(record, pick((*values, *extra)))
