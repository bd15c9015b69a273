"""The last line before the actuators: every command finite and inside the limits (24)-(25).

Whatever the control law computes from whatever arrived, the command that is sent satisfies

- finiteness: a non-finite command is replaced by the safe state (valve centred u_v = 0,
  swashplate at zero flow u_alpha = 0), approached as fast as the rate limits allow;
- the magnitude limits (24): ``u_min <= u <= u_max``;
- the rate limits (25), relative to the command actually sent last: ``du_min dt <= u - u_prev
  <= du_max dt`` over the time ``dt`` since it (one control period Ts in a running loop); with
  ``limit_rate=False`` (the paper's baselines, ``config/paper.yaml``) this one is not enforced,
  so that rate-violating demands reach the plant as in the paper's case studies.

The magnitude limits take precedence: if the limits shrink at run time below the last command,
the next command jumps inside them.  The safe state 0 always lies inside the magnitude limits
(the parameter ranges force ``u_min <= 0 <= u_max``) and holding a command always satisfies the
rate limits (``du_min <= 0 <= du_max``), so the guard never has to choose between two limits.

Pure functions over floats, no ROS: the controller core applies it in every step, so the
offline simulator and the nodes send the same commands.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from hydro_press_control.records import ConstraintLimits

#: Flags of :class:`GuardedCommand`: what the guard changed.
NON_FINITE = 1
MAGNITUDE = 2
RATE = 4


def command_is_finite(u_alpha: float, u_v: float) -> bool:
    """Whether an actuator command u_alpha [rad], u_v [V] may reach the actuators at all.

    The one statement of the rule: the controller's guard replaces a non-finite command by the
    safe state, the node publishes none, and the plant holds its last valid command instead.
    """
    return math.isfinite(u_alpha) and math.isfinite(u_v)


class GuardedCommand(NamedTuple):
    """The command to send: u_alpha [rad], u_v [V], and ``flags`` (NON_FINITE|MAGNITUDE|RATE)."""

    u_alpha: float
    u_v: float
    flags: int


def _limit_one(
    value: float,
    previous: float,
    lo: float,
    hi: float,
    rate_lo: float,
    rate_hi: float,
    dt: float,
    limit_rate: bool,
) -> tuple[float, int]:
    flags = 0
    if not math.isfinite(value):
        value, flags = 0.0, NON_FINITE
    if not math.isfinite(previous):  # never the case for a command this guard sent
        previous = 0.0
    if limit_rate:
        low, high = previous + rate_lo * dt, previous + rate_hi * dt
        if value < low:
            value, flags = low, flags | RATE
        elif value > high:
            value, flags = high, flags | RATE
    if value < lo:
        value, flags = lo, flags | MAGNITUDE
    elif value > hi:
        value, flags = hi, flags | MAGNITUDE
    return value, flags


def guard_command(
    u_alpha: float,
    u_v: float,
    u_alpha_prev: float,
    u_v_prev: float,
    dt: float,
    limits: ConstraintLimits,
    limit_rate: bool = True,
) -> GuardedCommand:
    """The command to send instead of ``(u_alpha, u_v)``.

    Parameters
    ----------
    u_alpha, u_v : float
        The demanded swashplate angle [rad] and valve voltage [V] (any float).
    u_alpha_prev, u_v_prev : float
        The command sent last.
    dt : float
        Time since the command sent last [s] (> 0; Ts in a running loop).
    limits : ConstraintLimits
        The limits (24)-(25) (the controller's parameter set).
    limit_rate : bool
        Enforce the rate limits too (default); the magnitude limits and finiteness always are.

    Returns
    -------
    GuardedCommand
        Finite, inside the magnitude limits and, with ``limit_rate``, inside
        ``[u_prev + du_min dt, u_prev + du_max dt]``.
    """
    dt = dt if math.isfinite(dt) and dt > 0.0 else 0.0
    a, fa = _limit_one(
        u_alpha,
        u_alpha_prev,
        limits.u_alpha_min,
        limits.u_alpha_max,
        limits.du_alpha_min,
        limits.du_alpha_max,
        dt,
        limit_rate,
    )
    v, fv = _limit_one(
        u_v,
        u_v_prev,
        limits.u_v_min,
        limits.u_v_max,
        limits.du_v_min,
        limits.du_v_max,
        dt,
        limit_rate,
    )
    return GuardedCommand(a, v, fa | fv)


@dataclass
class GuardCounts:
    """How many commands the guard changed, by reason (a command may count under several)."""

    non_finite: int = 0
    magnitude: int = 0
    rate: int = 0

    def add(self, flags: int) -> None:
        """Count one guarded command's ``flags``."""
        if flags & NON_FINITE:
            self.non_finite += 1
        if flags & MAGNITUDE:
            self.magnitude += 1
        if flags & RATE:
            self.rate += 1

    @property
    def total(self) -> int:
        """Sum over the reasons."""
        return self.non_finite + self.magnitude + self.rate
