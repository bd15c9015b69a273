"""Compute once per stamp, replay on repeat: what keeps a lockstep run deterministic.

The plant re-publishes a step whose command has not come (start-up, restarts); a node that
already answered that step must send the same answer again, never compute it a second time (the
core's state has moved on).  Pure Python, no ROS.
"""

from __future__ import annotations

from typing import Generic, TypeVar

T = TypeVar("T")


class StepGate(Generic[T]):
    """The last step answered and what was sent for it.

    Attributes
    ----------
    done : int
        Stamp [ns] of the last step answered (-1: none yet).
    outputs : T or None
        What was sent for it.
    """

    def __init__(self) -> None:
        self.done = -1
        self.outputs: T | None = None

    def answered(self, stamp_ns: int) -> bool:
        """Whether step ``stamp_ns`` (or a later one) was answered already."""
        return stamp_ns <= self.done

    def replay(self, stamp_ns: int, repeated: bool) -> T | None:
        """The outputs to send again for a repeated step ``stamp_ns``, else None."""
        if repeated and stamp_ns == self.done:
            return self.outputs
        return None

    def record(self, stamp_ns: int, outputs: T) -> None:
        """Step ``stamp_ns`` was answered with ``outputs``."""
        self.done = stamp_ns
        self.outputs = outputs

    def reset(self) -> None:
        """Forget every step (the plant restarted)."""
        self.done = -1
        self.outputs = None


#: Verdicts of :func:`lockstep_reference`.
USE, SKIPPED, WAIT = "use", "skipped", "wait"


def lockstep_reference(stamp_ns: int, reference_ns: int | None, done_ns: int) -> str:
    """Lockstep: whether the reference in hand (stamped ``reference_ns``) serves step ``stamp_ns``.

    ``use``: it is the step's own.  ``skipped``: it belongs to a step after the last one
    commanded (``done_ns``) and before this one: the plant stepped without this node's command
    (a foreign ``actuator_command``), and computing this step with it keeps the loop going.
    ``wait``: none for this step yet (the governor's comes later).
    """
    if reference_ns == stamp_ns:
        return USE
    if reference_ns is not None and done_ns < reference_ns < stamp_ns:
        return SKIPPED
    return WAIT
