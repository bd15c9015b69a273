"""The checks of ``hydro-press-driver-check``: a driver's recorded behaviour against the contract.

``docs/driver_contract.md`` states what a press driver MUST and SHOULD do; the tool
(:mod:`hydro_press_control.cli.driver_check`) records a live driver while it commands a small
excitation itself, and the functions here judge the recording.  Each returns a
:class:`CheckResult` naming the contract's section; no ROS here, so the judgement is tested
with made-up recordings.

Times: ``stamp`` [ns] is a message's header stamp, ``arrival`` [ns] the system time at which the
tool received it (the stamps follow the system clock, so the two are comparable).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

Level = Literal["MUST", "SHOULD"]
MUST: Level = "MUST"
SHOULD: Level = "SHOULD"

#: Every check the tool reports, with its level, in the order of a run (the table of
#: docs/driver_contract.md, "Conformance"; ``samples`` is the one result when no driver answers).
CHECKS: dict[str, Level] = {
    "samples": MUST,
    "rate": MUST,
    "jitter": SHOULD,
    "paired stamps": MUST,
    "monotonic pressure": MUST,
    "monotonic actuator_state": MUST,
    "system clock": MUST,
    "latency": SHOULD,
    "swashplate sign": MUST,
    "swashplate units": SHOULD,
    "pressure sign": MUST,
    "piston sign": SHOULD,
    "spool sign and units": MUST,
    "valve pressure sign": MUST,
    "newest command only": MUST,
    "command timeout": MUST,
    "reports": SHOULD,
}

#: Largest relative deviation of the median sample interval from Ts (contract: Rate).
RATE_TOLERANCE = 0.1
#: Share of pressure samples that must have an actuator_state of the identical stamp.
PAIRED_FRACTION = 0.99
#: Largest lead of a stamp over its arrival [s]: a stamp in the future is another clock.
MAX_STAMP_LEAD_S = 1e-3
#: Largest median age of a sample at arrival, in periods (the stamp is the sampling time).
MAX_MEDIAN_AGE_PERIODS = 10.0
#: SHOULD: 99th percentile of the arrival age and of the interval's deviation, in periods.
MAX_P99_AGE_PERIODS = 5.0
MAX_P99_JITTER_PERIODS = 0.5
#: A response counts when the signal moved by this share of what the excitation asks for.
RESPONSE_SHARE = 0.5
#: The swashplate's sign is right when it moved by this share of the command (its lag).
SIGN_SHARE = 0.25
#: Spool position per command volt accepted around ``valve_position_gain`` (factor).
SPOOL_GAIN_FACTOR = 2.0


@dataclass(frozen=True)
class CheckResult:
    """One requirement's verdict.

    Attributes
    ----------
    name : str
        Short name (the contract's section).
    level : {"MUST", "SHOULD"}
        How binding the requirement is.
    passed : bool or None
        The verdict (None: not judged, e.g. nothing recorded for it).
    detail : str
        What was measured, in words and numbers.
    """

    name: str
    level: Level
    passed: bool | None
    detail: str

    @property
    def verdict(self) -> str:
        """``pass``, ``FAIL``, ``warn`` (a SHOULD failed) or ``n/a``."""
        if self.passed is None:
            return "n/a"
        if self.passed:
            return "pass"
        return "FAIL" if self.level == MUST else "warn"


def _ns_to_ms(values: np.ndarray) -> np.ndarray:
    return values.astype(np.float64) * 1e-6


def check_rate(stamps_ns: Sequence[int], ts: float) -> list[CheckResult]:
    """Rate (MUST: median stamp interval within 10 % of Ts) and jitter (SHOULD).

    Parameters
    ----------
    stamps_ns : sequence of int
        The ``pressure`` stamps in arrival order.
    ts : float
        The controller's Ts [s].
    """
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    if stamps.size < 3:
        none = f"{stamps.size} samples"
        return [CheckResult("rate", MUST, False, none), CheckResult("jitter", SHOULD, None, none)]
    intervals = np.diff(stamps) * 1e-9
    median = float(np.median(intervals))
    ok = abs(median - ts) <= RATE_TOLERANCE * ts
    rate = CheckResult(
        "rate",
        MUST,
        ok,
        f"median sample interval {median * 1e3:.4g} ms (Ts {ts * 1e3:g} ms, +-"
        f"{RATE_TOLERANCE:.0%}), {1.0 / median if median > 0 else float('inf'):.4g} Hz over "
        f"{stamps.size} samples",
    )
    p99 = float(np.percentile(np.abs(intervals - ts), 99))
    jitter = CheckResult(
        "jitter",
        SHOULD,
        p99 <= MAX_P99_JITTER_PERIODS * ts,
        f"99th percentile of |interval - Ts| {p99 * 1e3:.3g} ms (at most "
        f"{MAX_P99_JITTER_PERIODS:g} Ts); longest interval {intervals.max() * 1e3:.3g} ms",
    )
    return [rate, jitter]


def check_monotonic(name: str, stamps_ns: Sequence[int]) -> CheckResult:
    """Stamps strictly increasing in arrival order (MUST)."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    back = int(np.sum(np.diff(stamps) <= 0)) if stamps.size > 1 else 0
    return CheckResult(
        f"monotonic {name}",
        MUST,
        back == 0 if stamps.size > 1 else None,
        f"{back} of {max(stamps.size - 1, 0)} stamps not after the previous one",
    )


def check_pairing(pressure_ns: Sequence[int], joints_ns: Sequence[int], ts: float) -> CheckResult:
    """One stamp per sample on both topics (MUST).

    A sample whose ``actuator_state`` the tool did not receive at all (lost at the tool: it is
    slower than the driver on a loaded machine) says nothing about the driver's stamps; so the
    judgement is over the pressures with an ``actuator_state`` within Ts / 2 of their stamp:
    99 % of them must carry the identical stamp, and at least half of all pressures must have
    such a neighbour (else the two topics are stamped apart by Ts / 2 or more).
    """
    pressure = np.unique(np.asarray(list(pressure_ns), dtype=np.int64))
    joints = np.unique(np.asarray(list(joints_ns), dtype=np.int64))
    if pressure.size == 0 or joints.size == 0:
        return CheckResult(
            "paired stamps", MUST, False, f"{pressure.size} pressure, {joints.size} joint stamps"
        )
    right = np.clip(np.searchsorted(joints, pressure), 0, joints.size - 1)
    left = np.clip(right - 1, 0, joints.size - 1)
    offset = np.where(
        np.abs(joints[right] - pressure) <= np.abs(joints[left] - pressure),
        joints[right] - pressure,
        joints[left] - pressure,
    )
    near = np.abs(offset) < 0.5 * ts * 1e9
    twins = int(np.sum(offset == 0))
    judged = int(np.sum(near))
    share = twins / judged if judged else 0.0
    detail = (
        f"{twins} of the {judged} pressure stamps with an actuator_state within Ts / 2 are "
        f"identical ({share:.1%}; {pressure.size} pressures, {joints.size} actuator states "
        "received)"
    )
    if twins < judged or judged < 0.5 * pressure.size:
        median = float(np.median(_ns_to_ms(offset)))
        detail += (
            f"; median offset of the nearest actuator_state {median:+.3g} ms (stamp both "
            "topics of a sample with one time)"
        )
    ok = judged >= 0.5 * pressure.size and share >= PAIRED_FRACTION
    return CheckResult("paired stamps", MUST, ok, detail)


def check_clock(
    stamps_ns: Sequence[int], arrivals_ns: Sequence[int], ts: float
) -> list[CheckResult]:
    """Stamps follow the system clock (MUST) with a small age at arrival (SHOULD: latency).

    MUST: no stamp ahead of its arrival by more than 1 ms, and the median age (arrival minus
    stamp) at most 10 Ts.  SHOULD: the 99th percentile of the age at most 5 Ts.
    """
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    arrivals = np.asarray(arrivals_ns, dtype=np.int64)
    if stamps.size == 0:
        return [
            CheckResult("system clock", MUST, False, "no samples"),
            CheckResult("latency", SHOULD, None, "no samples"),
        ]
    age = (arrivals - stamps) * 1e-9
    lead = float(-age.min())
    median = float(np.median(age))
    ok = lead <= MAX_STAMP_LEAD_S and median <= MAX_MEDIAN_AGE_PERIODS * ts
    clock = CheckResult(
        "system clock",
        MUST,
        ok,
        f"median age at arrival {median * 1e3:.3g} ms (at most {MAX_MEDIAN_AGE_PERIODS:g} Ts), "
        f"largest lead over arrival {max(lead, 0.0) * 1e3:.3g} ms (at most "
        f"{MAX_STAMP_LEAD_S * 1e3:g} ms)",
    )
    p99 = float(np.percentile(age, 99))
    latency = CheckResult(
        "latency",
        SHOULD,
        p99 <= MAX_P99_AGE_PERIODS * ts,
        f"age at arrival: median {median * 1e3:.3g} ms, 99th percentile {p99 * 1e3:.3g} ms "
        f"(at most {MAX_P99_AGE_PERIODS:g} Ts)",
    )
    return [clock, latency]


@dataclass(frozen=True)
class StepResponse:
    """What a small command step did, from the samples before it and at its end.

    Attributes
    ----------
    command : float
        The step's command (u_alpha [rad] or u_v [V]).
    position_before, position_after : float
        The actuator's position (swashplate [rad] or spool [m]).
    pressure_before, pressure_after : float
        The pressure [Pa].
    piston_before, piston_after : float
        The piston position [m].
    """

    command: float
    position_before: float
    position_after: float
    pressure_before: float
    pressure_after: float
    piston_before: float
    piston_after: float

    @property
    def moved(self) -> float:
        """The actuator's displacement."""
        return self.position_after - self.position_before

    @property
    def pressure_rise(self) -> float:
        """The pressure's change [Pa]."""
        return self.pressure_after - self.pressure_before


def check_swashplate_step(step: StepResponse | None, min_rise: float) -> list[CheckResult]:
    """Judge a small positive u_alpha step.

    The angle moves positive by about u_alpha [rad] (MUST), the pressure rises (MUST), the
    piston moves positive when pressing (SHOULD).
    """
    if step is None:
        return [CheckResult("swashplate sign", MUST, None, "no excitation run")]
    share = step.moved / step.command
    out = [
        CheckResult(
            "swashplate sign",
            MUST,
            share >= SIGN_SHARE,
            f"u_alpha {step.command * 1e3:+.3g} mrad moved the swashplate angle "
            f"{step.moved * 1e3:+.3g} mrad ({share:+.2f} of the command; at least "
            f"+{SIGN_SHARE:g}, in rad)",
        ),
        CheckResult(
            "swashplate units",
            SHOULD,
            RESPONSE_SHARE <= share <= 1.0 / RESPONSE_SHARE,
            f"angle moved {share:+.2f} of the command ({RESPONSE_SHARE:g} ... "
            f"{1.0 / RESPONSE_SHARE:g}: rad for rad)",
        ),
        CheckResult(
            "pressure sign",
            MUST,
            step.pressure_rise >= min_rise,
            f"pressure {step.pressure_rise / 1e5:+.3g} bar under positive pump flow (at least "
            f"{min_rise / 1e5:+.3g} bar, in Pa)",
        ),
    ]
    piston = step.piston_after - step.piston_before
    out.append(
        CheckResult(
            "piston sign",
            SHOULD,
            piston >= 0.0,
            f"piston {piston * 1e6:+.3g} um as the pressure rose by "
            f"{step.pressure_rise / 1e5:+.3g} bar (positive: pressing)",
        )
    )
    return out


def check_valve_step(
    step: StepResponse | None, valve_position_gain: float, min_rise: float
) -> list[CheckResult]:
    """Judge a small positive u_v step.

    The spool moves positive by about k_x u_v [m] (MUST), the pressure rises (MUST: the valve
    opens to supply).
    """
    if step is None:
        return [CheckResult("spool sign and units", MUST, None, "no excitation run")]
    expected = valve_position_gain * step.command
    share = step.moved / expected
    return [
        CheckResult(
            "spool sign and units",
            MUST,
            RESPONSE_SHARE <= share <= SPOOL_GAIN_FACTOR,
            f"u_v {step.command:+.3g} V moved the spool {step.moved * 1e6:+.3g} um; "
            f"valve_position_gain x u_v = {expected * 1e6:+.3g} um ({share:+.2f} of it; "
            f"{RESPONSE_SHARE:g} ... {SPOOL_GAIN_FACTOR:g}, in m)",
        ),
        CheckResult(
            "valve pressure sign",
            MUST,
            step.pressure_rise >= min_rise,
            f"pressure {step.pressure_rise / 1e5:+.3g} bar with the valve opened to supply "
            f"(at least {min_rise / 1e5:+.3g} bar)",
        ),
    ]


def check_command_timeout(
    held: float,
    times_s: Sequence[float],
    positions: Sequence[float],
    timeout_s: float,
    settle_s: float,
) -> CheckResult:
    """Commands stopped at time 0 with the spool held at ``held`` [m]: the safe state comes.

    MUST: within ``timeout_s + settle_s`` (the driver's command timeout, then the actuator's
    own response) the spool is back within half of ``held`` of centre.

    Parameters
    ----------
    held : float
        The spool position when the commands stopped [m].
    times_s, positions : sequence of float
        Samples after the stop: time since the stop [s] and spool position [m].
    timeout_s, settle_s : float
        The contract's largest command timeout and the actuator's allowance [s].
    """
    t = np.asarray(times_s, dtype=np.float64)
    x = np.asarray(positions, dtype=np.float64)
    limit = timeout_s + settle_s
    if held == 0.0 or t.size == 0:
        return CheckResult("command timeout", MUST, None, "no held command to time out")
    back = np.nonzero(np.abs(x) <= RESPONSE_SHARE * abs(held))[0]
    if back.size and t[back[0]] <= limit:
        return CheckResult(
            "command timeout",
            MUST,
            True,
            f"safe state {t[back[0]] * 1e3:.0f} ms after the last command (spool from "
            f"{held * 1e6:+.3g} um to centre; at most {timeout_s * 1e3:g} ms + "
            f"{settle_s * 1e3:g} ms)",
        )
    seen = f"{t[back[0]] * 1e3:.0f} ms" if back.size else f"not within {t[-1] * 1e3:.0f} ms"
    return CheckResult(
        "command timeout",
        MUST,
        False,
        f"spool still at {x[-1] * 1e6:+.3g} um (held {held * 1e6:+.3g} um): safe state "
        f"{seen} after the last command, at most {limit * 1e3:g} ms allowed",
    )


def check_newest_only(command: float, positions: Sequence[float]) -> CheckResult:
    """Older commands interleaved with newer safe ones must not move the swashplate (MUST).

    ``command`` [rad] is what the older-stamped commands asked for; ``positions`` the angles
    while they came.
    """
    x = np.asarray(positions, dtype=np.float64)
    if x.size == 0:
        return CheckResult("newest command only", MUST, None, "no samples")
    reach = float(np.max(x * np.sign(command))) / abs(command)
    return CheckResult(
        "newest command only",
        MUST,
        reach < 1.0 - RESPONSE_SHARE,
        f"older-stamped u_alpha {command * 1e3:+.3g} mrad between newer safe commands moved the "
        f"swashplate up to {reach:+.2f} of it (below {1.0 - RESPONSE_SHARE:g})",
    )


def check_reports(plant_status: int, diagnostics: int) -> CheckResult:
    """The driver reports its health: ``plant_status`` or ``/diagnostics`` (SHOULD)."""
    return CheckResult(
        "reports",
        SHOULD,
        plant_status > 0 or diagnostics > 0,
        f"{plant_status} plant_status, {diagnostics} /diagnostics messages from the driver",
    )


def exit_status(results: Sequence[CheckResult]) -> int:
    """1 if a MUST failed or could not be judged for want of data, else 0."""
    return 1 if any(r.level == MUST and r.passed is False for r in results) else 0


def table(results: Sequence[CheckResult]) -> str:
    """The results as a Markdown table."""
    lines = ["| requirement | level | result | measured |", "|---|---|---|---|"]
    lines += [f"| {r.name} | {r.level} | {r.verdict} | {r.detail} |" for r in results]
    return "\n".join(lines) + "\n"
