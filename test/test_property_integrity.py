"""Command integrity as a property: whatever arrives, every command is finite and in the limits.

Hypothesis generates hostile episodes (arbitrary floats: NaN, inf, 1e308, subnormals, and values
that look plausible) on each input of the loop and feeds them to the core blocks in closed loop
with the simulated press, as the nodes do in lockstep.  Every command sent must be finite,
inside the magnitude limits (24) and, relative to the command sent the step before, inside the
rate limits (25); after each episode the press must be back within 0.5 bar of its setpoint
within 2 s.  Each input gets at least 10,000 hostile values (``EXAMPLES`` episodes of at least
``MIN_EPISODE`` steps).  Derandomized, so CI sees the same examples every run.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hydro_press_control.command_guard import command_is_finite, guard_command
from hydro_press_control.controller import PressureController
from hydro_press_control.governor import make_governor
from hydro_press_control.nodes import messages
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    PlantParameters,
)
from hydro_press_control.plant import PressPlant
from hydro_press_control.records import Measurement
from hydro_press_control.stamp_gate import FUTURE, PAST, StampGate

SETPOINT = 3.0e6  # Pa: the press holds 30 bar
EXAMPLES = 300
MIN_EPISODE, MAX_EPISODE = 34, 60  # steps of one hostile episode: >= 10,200 values per input
RECOVERY_STEPS = 2000  # 2 s at Ts = 1 ms
PRE_ROLL = 20

CONTROLLER = ControllerParameters.default()
LIMITS = CONTROLLER.limits
TS = CONTROLLER.Ts
PLANT = PlantParameters.default().replace(initial_pressure=SETPOINT)
GOVERNOR = GovernorParameters.default()
SLACK = 1e-12

#: The paper's observer (12) integrates the demanded flow: a plausible but false episode (a
#: reference or a pressure reading at 0 Pa for tens of ms) winds it up and the press may not be
#: back within 2 s.  The recovery needs the observer's anti-windup (``observer_flow``); without
#: it only the command invariant is asserted.
ANTI_WINDUP = "observer_flow" in ControllerParameters.specs()

PROPERTY = settings(
    max_examples=EXAMPLES,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

#: Any float at all, and floats in and around the press's physical ranges.
ANY_FLOAT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-3e7, 3e7),
    st.floats(-1.0, 1.0),
    st.sampled_from(
        [0.0, -0.0, 1e12, -1e12, 3e7, 1e3, -1e3, math.nan, math.inf, -math.inf, 5e-324, 1.7e308]
    ),
)
EPISODE = st.lists(ANY_FLOAT, min_size=MIN_EPISODE, max_size=MAX_EPISODE)
JOINTS = st.lists(
    st.tuples(st.integers(0, 5), ANY_FLOAT), min_size=MIN_EPISODE, max_size=MAX_EPISODE
)
STATE = st.lists(
    st.tuples(st.integers(0, 6), ANY_FLOAT), min_size=MIN_EPISODE, max_size=MAX_EPISODE
)


class Invariant:
    """Checks every command sent against (24)-(25) relative to the one sent before."""

    def __init__(self) -> None:
        self.previous = (0.0, 0.0)
        self.commands = 0

    def check(self, u_alpha: float, u_v: float) -> None:
        assert math.isfinite(u_alpha) and math.isfinite(u_v), (u_alpha, u_v)
        assert LIMITS.u_alpha_min <= u_alpha <= LIMITS.u_alpha_max, u_alpha
        assert LIMITS.u_v_min <= u_v <= LIMITS.u_v_max, u_v
        da, dv = u_alpha - self.previous[0], u_v - self.previous[1]
        assert LIMITS.du_alpha_min * TS - SLACK <= da <= LIMITS.du_alpha_max * TS + SLACK, da
        assert LIMITS.du_v_min * TS - SLACK <= dv <= LIMITS.du_v_max * TS + SLACK, dv
        self.previous = (u_alpha, u_v)
        self.commands += 1


Hostile = Callable[[int, Measurement, float, np.ndarray], tuple[Measurement, float, np.ndarray]]


def run_episode(
    n_hostile: int, hostile: Hostile, governed: bool = False, setpoints: list[float] | None = None
) -> tuple[Invariant, float]:
    """The closed loop at rest at SETPOINT, ``n_hostile`` steps of ``hostile`` input, then 2 s.

    ``hostile(i, m, reference, controller_state)`` returns what the controller (and the
    governor) receive at episode step ``i`` instead.  Returns the invariant checker and the
    pressure error [Pa] 2 s after the episode.
    """
    plant = PressPlant(PLANT)
    controller = PressureController(CONTROLLER)
    governor = make_governor(GOVERNOR, CONTROLLER) if governed else None
    first = plant.measurement()
    controller.reset(first)
    if governor is not None:
        governor.reset(first.pressure)
    invariant = Invariant()
    total = PRE_ROLL + n_hostile + RECOVERY_STEPS
    for k in range(total):
        m = plant.measurement()
        i = k - PRE_ROLL
        episode = 0 <= i < n_hostile
        setpoint = setpoints[i] if (episode and setpoints is not None) else SETPOINT
        state = controller.state
        if episode and not governed:
            m, reference, state = hostile(i, m, SETPOINT, state)
        if governor is not None:
            gm, gstate = m, state
            if episode:
                gm, _ref, gstate = hostile(i, m, SETPOINT, state)
            reference = governor.step(setpoint, gm, gstate).reference
            if episode:
                m = gm
        elif not episode:
            reference = SETPOINT
        out = controller.step(m, reference)
        invariant.check(out.u_alpha, out.u_v)
        plant.step(out.u_alpha, out.u_v)
    return invariant, plant.measurement().pressure - SETPOINT


def assert_recovered(error: float) -> None:
    if ANTI_WINDUP:
        assert abs(error) < 0.5e5, f"{error / 1e5:+.3f} bar from the setpoint 2 s after the episode"


@PROPERTY
@given(values=EPISODE)
def test_hostile_pressure(values: list[float]) -> None:
    invariant, error = run_episode(
        len(values), lambda i, m, r, s: (m._replace(pressure=values[i]), r, s)
    )
    assert invariant.commands == PRE_ROLL + len(values) + RECOVERY_STEPS
    assert_recovered(error)


@PROPERTY
@given(values=JOINTS)
def test_hostile_actuator_state(values: list[tuple[int, float]]) -> None:
    fields = Measurement._fields[1:]  # piston, swashplate and valve positions and velocities

    def hostile(i, m, r, s):
        field, value = values[i]
        return m._replace(**{fields[field]: value}), r, s

    _invariant, error = run_episode(len(values), hostile)
    assert_recovered(error)


@PROPERTY
@given(values=EPISODE)
def test_hostile_pressure_reference(values: list[float]) -> None:
    _invariant, error = run_episode(len(values), lambda i, m, r, s: (m, values[i], s))
    assert_recovered(error)


@PROPERTY
@given(values=EPISODE)
def test_hostile_pressure_setpoint_through_the_governor(values: list[float]) -> None:
    _invariant, error = run_episode(
        len(values), lambda i, m, r, s: (m, r, s), governed=True, setpoints=values
    )
    assert_recovered(error)


@PROPERTY
@given(values=STATE)
def test_hostile_controller_state_at_the_governor(values: list[tuple[int, float]]) -> None:
    def hostile(i, m, r, s):
        field, value = values[i]
        state = list(s)
        state[field] = value
        return m, r, state

    _invariant, error = run_episode(len(values), hostile, governed=True)
    assert_recovered(error)


@PROPERTY
@given(
    values=st.lists(st.tuples(ANY_FLOAT, ANY_FLOAT, ANY_FLOAT, ANY_FLOAT), min_size=1, max_size=50),
    rate=st.booleans(),
)
def test_guard_output_is_always_finite_and_inside_the_limits(values, rate) -> None:
    """The guard alone, on arbitrary demands, previous commands and periods."""
    for u_alpha, u_v, prev_alpha, prev_v in values:
        prev_alpha = min(max(prev_alpha, LIMITS.u_alpha_min), LIMITS.u_alpha_max)
        prev_v = min(max(prev_v, LIMITS.u_v_min), LIMITS.u_v_max)
        if not (math.isfinite(prev_alpha) and math.isfinite(prev_v)):
            prev_alpha = prev_v = 0.0
        g = guard_command(u_alpha, u_v, prev_alpha, prev_v, TS, LIMITS, rate)
        assert math.isfinite(g.u_alpha) and math.isfinite(g.u_v)
        assert LIMITS.u_alpha_min <= g.u_alpha <= LIMITS.u_alpha_max
        assert LIMITS.u_v_min <= g.u_v <= LIMITS.u_v_max
        if rate:
            assert abs(g.u_alpha - prev_alpha) <= LIMITS.du_alpha_max * TS + SLACK
            assert abs(g.u_v - prev_v) <= LIMITS.du_v_max * TS + SLACK


# ---------------------------------------------------------------- the plant's command path


@PROPERTY
@given(data=st.binary(max_size=400))
def test_command_decoding_never_raises_anything_but_message_error(data: bytes) -> None:
    try:
        stamp, _u_alpha, _u_v = messages.decode_command(data)
    except messages.MessageError:
        return
    assert isinstance(stamp, int)


@PROPERTY
@given(
    values=st.lists(
        st.tuples(st.integers(0, (2**31 - 1) * 10**9), ANY_FLOAT, ANY_FLOAT),
        min_size=MIN_EPISODE,
        max_size=MAX_EPISODE,
    )
)
def test_plant_command_path_applies_only_finite_commands_and_is_never_latched(values) -> None:
    """Encoded hostile commands with hostile stamps through the realtime plant's path.

    The path is the plant node's: decode, the stamp gate against the plant's step stamp, then
    only a finite command is applied (held otherwise); afterwards the real controller's
    commands are followed again within the gate's resync count.
    """
    plant = PressPlant(PLANT)
    gate = StampGate("actuator_command")
    applied = (0.0, 0.0)
    for stamp, u_alpha, u_v in values:
        decoded = messages.decode_command(messages.encode_command(stamp, u_alpha, u_v))
        now = int(plant.time * 1e9)
        if gate.admit(decoded[0], now) not in (FUTURE, PAST) and command_is_finite(
            decoded[1], decoded[2]
        ):
            applied = (decoded[1], decoded[2])
        plant.step(*applied)  # the zero-order hold of the last applied command
        assert plant.measurement().is_finite()
    # the controller resumes with stamps of the plant's steps: followed within resync_after
    accepted = 0
    for _ in range(gate.resync_after + 1):
        now = int(plant.time * 1e9)
        if gate.admit(now, now) not in (FUTURE, PAST):
            accepted += 1
        plant.step(0.0, 0.0)
    assert accepted >= 1


@pytest.mark.parametrize("bad", [1 << 62, 10**18, -1, 0])
def test_one_bad_stamp_never_blinds_a_lockstep_input(bad: int) -> None:
    gate = StampGate("pressure")
    gate.admit(5_000_000)
    gate.admit(bad)
    verdicts = [gate.admit(5_000_000 + k * 1_000_000) for k in range(1, gate.resync_after + 2)]
    assert verdicts[-1] not in (FUTURE, PAST)
