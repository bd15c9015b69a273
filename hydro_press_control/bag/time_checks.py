"""Checks of a recording's time: header stamps that run backwards or leave the run.

In one run of the nodes every topic's header stamps grow with bag (reception) time, and every
per-step message is stamped within the steps of the ``pressure`` topic.  Two things break that:
a plant (or hardware driver) restarted during the recording (its stamps start again from 0),
and two presses whose topics or ``/clock`` got mixed (the recorder's bag time follows the
other press's clock, so the messages of one press come out of order).  Either way the aligned
series mixes two runs, so :func:`time_warnings` says so in sentences for
``metadata["warnings"]`` (``hydro-press-analyze`` prints them).  No ROS, no bag I/O.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

#: Steps a per-step message may lie outside the pressure steps (``controller_state`` is
#: stamped for the next step, a command may follow the last pressure).
_MARGIN_STEPS = 1.5


def backward_jumps(stamps: Sequence[int]) -> tuple[int, int]:
    """``(count, largest [ns])`` of the decreases of the non-zero ``stamps`` in their order.

    Zero stamps are unset ones (``ros2 topic pub``), not time.
    """
    s = np.asarray(stamps, dtype=np.int64)
    s = s[s != 0]
    if s.size < 2:
        return 0, 0
    steps = np.diff(s)
    back = steps < 0
    return int(back.sum()), int(-steps[back].min()) if back.any() else 0


def outside_run(stamps: Sequence[int], t0_ns: int, ts_ns: float, n: int) -> int:
    """How many non-zero ``stamps`` lie more than 1.5 steps outside the steps ``0 .. n-1``."""
    s = np.asarray(stamps, dtype=np.int64)
    s = s[s != 0]
    low = t0_ns - _MARGIN_STEPS * ts_ns
    high = t0_ns + (n - 1 + _MARGIN_STEPS) * ts_ns
    return int(np.count_nonzero((s < low) | (s > high)))


def time_warnings(
    stamps_by_topic: Mapping[str, Sequence[int]],
    t0_ns: int,
    ts_ns: float,
    n: int,
    *,
    unbounded: Iterable[str] = (),
) -> tuple[list[str], dict[str, int]]:
    """Sentences about stamps that run backwards or leave the run, and the counts per topic.

    Parameters
    ----------
    stamps_by_topic : mapping of topic name to stamps
        Header stamps [ns] of each topic in bag-time order.
    t0_ns, ts_ns, n : int, float, int
        The step grid (first stamp, period, number of steps).
    unbounded : iterable of str
        Topics whose stamps may lie outside the steps (setpoints, published ahead and before
        the first step).

    Returns
    -------
    tuple of (list of str, dict of str to int)
        The warnings, and ``{topic: backward jumps}`` for the topics that have any.
    """
    unbounded = set(unbounded)
    warnings: list[str] = []
    jumps: dict[str, int] = {}
    for topic, stamps in stamps_by_topic.items():
        count, largest = backward_jumps(stamps)
        if count:
            jumps[topic] = count
            warnings.append(
                f"{topic}: header stamps run backwards {count} time(s) in bag-time order (by up "
                f"to {largest * 1e-9:.6g} s): a plant restarted during the recording, or two "
                "presses' topics or clocks mixed; the series mixes two runs"
            )
        if topic in unbounded:
            continue
        outside = outside_run(stamps, t0_ns, ts_ns, n)
        if outside:
            warnings.append(
                f"{topic}: {outside} message(s) stamped outside the run's steps "
                f"({t0_ns * 1e-9:.6g} .. {(t0_ns + (n - 1) * ts_ns) * 1e-9:.6g} s): from "
                "another run or another press?"
            )
    return warnings, jumps
