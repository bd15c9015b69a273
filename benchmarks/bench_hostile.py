"""Hostile input on the closed loop: command extremes and pressure excursions (docs/faults.md).

Prints numbers; asserts nothing (test/test_property_integrity.py asserts the invariant).  Run:

    python benchmarks/bench_hostile.py                # the named scenarios and 300 random episodes
    python benchmarks/bench_hostile.py --episodes 0   # the named scenarios only

The press holds 30 bar (plant, controller and smooth governor on the package defaults, offline,
lockstep: the nodes send the same commands).  Each scenario replaces one input of the loop for
some steps; the table gives the extreme commands sent, how many left the limits (24)-(25), the
largest pressure excursion from the setpoint during the episode and the 2 s after it, and the
error 2 s after the episode.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

import numpy as np

from hydro_press_control.controller import PressureController
from hydro_press_control.governor import make_governor
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    PlantParameters,
)
from hydro_press_control.plant import PressPlant
from hydro_press_control.records import Measurement

SETPOINT = 3.0e6
RECOVERY = 2000
PRE_ROLL = 200

Hostile = Callable[
    [int, Measurement, float, float, np.ndarray], tuple[Measurement, float, float, np.ndarray]
]


def run(n: int, hostile: Hostile) -> dict[str, float]:
    """Closed loop at rest at SETPOINT, ``hostile(i, m, setpoint, reference, state)`` n steps."""
    controller_params = ControllerParameters.default()
    lim = controller_params.limits
    ts = controller_params.Ts
    plant = PressPlant(PlantParameters.default().replace(initial_pressure=SETPOINT))
    controller = PressureController(controller_params)
    governor = make_governor(GovernorParameters.default(), controller_params)
    first = plant.measurement()
    controller.reset(first)
    governor.reset(first.pressure)
    previous = (0.0, 0.0)
    out_of_limits = 0
    extreme = {"u_alpha": 0.0, "u_v": 0.0}
    excursion = 0.0
    for k in range(PRE_ROLL + n + RECOVERY):
        m = plant.measurement()
        i = k - PRE_ROLL
        setpoint, state, reference = SETPOINT, controller.state, math.nan
        if 0 <= i < n:
            m, setpoint, reference, state = hostile(i, m, setpoint, math.nan, state)
        g = governor.step(setpoint, m, state).reference
        out = controller.step(m, g if math.isnan(reference) else reference)
        ua, uv = out.u_alpha, out.u_v
        bad = not (
            math.isfinite(ua)
            and math.isfinite(uv)
            and lim.u_alpha_min <= ua <= lim.u_alpha_max
            and lim.u_v_min <= uv <= lim.u_v_max
            and lim.du_alpha_min * ts - 1e-12 <= ua - previous[0] <= lim.du_alpha_max * ts + 1e-12
            and lim.du_v_min * ts - 1e-12 <= uv - previous[1] <= lim.du_v_max * ts + 1e-12
        )
        out_of_limits += bad
        previous = (ua, uv)
        for name, value in (("u_alpha", ua), ("u_v", uv)):
            if not abs(value) <= abs(extreme[name]):
                extreme[name] = value
        plant.step(ua, uv)
        if i >= 0:
            excursion = max(excursion, abs(plant.measurement().pressure - SETPOINT))
    return {
        "u_alpha": extreme["u_alpha"],
        "u_v": extreme["u_v"],
        "out_of_limits": out_of_limits,
        "excursion_bar": excursion / 1e5,
        "error_2s_bar": (plant.measurement().pressure - SETPOINT) / 1e5,
        "refused": controller.measurement_check.refused,
        "guarded": controller.guard_counts.total,
    }


def scenarios() -> dict[str, tuple[int, Hostile]]:
    """The issue's measured cases and a few more, on each input."""

    def pressure(value):
        return lambda i, m, sp, r, s: (m._replace(pressure=value), sp, r, s)

    def field(name, value):
        return lambda i, m, sp, r, s: (m._replace(**{name: value}), sp, r, s)

    return {
        "pressure 1e12 Pa, 1 s burst": (1000, pressure(1e12)),
        "pressure 3e7 Pa, one sample": (1, pressure(3e7)),
        "pressure NaN, 1 s": (1000, pressure(math.nan)),
        "pressure 150 bar (plausible range, jump), 1 s": (1000, pressure(1.5e7)),
        "piston velocity 1e3 m/s, 1 s": (1000, field("piston_velocity", 1e3)),
        "piston velocity 0.19 m/s (plausible), 0.1 s": (100, field("piston_velocity", 0.19)),
        "swashplate angle 1e58 rad, 1 s": (1000, field("swashplate_angle", 1e58)),
        "pressure_reference 1e12 Pa, 1 s": (1000, lambda i, m, sp, r, s: (m, sp, 1e12, s)),
        "pressure_reference 0 Pa, 60 ms": (60, lambda i, m, sp, r, s: (m, sp, 0.0, s)),
        "pressure_setpoint 5e8 Pa, 1 s": (1000, lambda i, m, sp, r, s: (m, 5e8, r, s)),
        "pressure_setpoint NaN, 1 s": (1000, lambda i, m, sp, r, s: (m, math.nan, r, s)),
        "controller_state d_hat 1e300 (governor), 1 s": (
            1000,
            lambda i, m, sp, r, s: (m, sp, r, np.where(np.arange(len(s)) == 1, 1e300, s)),
        ),
    }


SPECIALS = np.array([0.0, 1e12, -1e12, 3e7, 1e3, -1e3, math.nan, math.inf, -math.inf, 1.7e308])


def random_values(rng: np.random.Generator, n: int) -> np.ndarray:
    """Arbitrary floats: special values, press-range values, any magnitude."""
    kind = rng.integers(0, 3, n)
    return np.where(
        kind == 0,
        rng.choice(SPECIALS, n),
        np.where(
            kind == 1,
            rng.uniform(-3e7, 3e7, n),
            rng.standard_normal(n) * 10.0 ** rng.uniform(-300, 300, n),
        ),
    )


def random_episodes(count: int, seed: int = 0) -> dict[str, dict[str, float]]:
    """``count`` episodes of 34-60 arbitrary values on each input; worst case per input."""
    rng = np.random.default_rng(seed)
    fields = Measurement._fields
    inputs: dict[str, Callable[[np.ndarray, np.ndarray], Hostile]] = {
        "pressure": lambda v, f: lambda i, m, sp, r, s: (m._replace(pressure=v[i]), sp, r, s),
        "actuator_state": lambda v, f: (
            lambda i, m, sp, r, s: (m._replace(**{fields[1 + f[i] % 6]: v[i]}), sp, r, s)
        ),
        "pressure_reference": lambda v, f: lambda i, m, sp, r, s: (m, sp, v[i], s),
        "pressure_setpoint": lambda v, f: lambda i, m, sp, r, s: (m, v[i], r, s),
        "controller_state": lambda v, f: (
            lambda i, m, sp, r, s: (m, sp, r, np.where(np.arange(len(s)) == f[i] % len(s), v[i], s))
        ),
    }
    worst = {}
    for name, make in inputs.items():
        total = {"values": 0, "out_of_limits": 0, "excursion_bar": 0.0, "error_2s_bar": 0.0}
        for _ in range(count):
            n = int(rng.integers(34, 61))
            values, which = random_values(rng, n), rng.integers(0, 7, n)
            r = run(n, make(values, which))
            total["values"] += n
            total["out_of_limits"] += r["out_of_limits"]
            total["excursion_bar"] = max(total["excursion_bar"], r["excursion_bar"])
            total["error_2s_bar"] = max(total["error_2s_bar"], abs(r["error_2s_bar"]))
        worst[name] = total
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=300, help="random episodes per input")
    args = parser.parse_args()
    print(
        f"{'scenario':48s} {'u_alpha':>9s} {'u_v':>8s} {'out':>4s} {'excursion':>10s} "
        f"{'err@2s':>8s} {'refused':>7s} {'guarded':>7s}"
    )
    for name, (n, hostile) in scenarios().items():
        r = run(n, hostile)
        print(
            f"{name:48s} {r['u_alpha']:9.5f} {r['u_v']:8.3f} {r['out_of_limits']:4d} "
            f"{r['excursion_bar']:8.3f} bar {r['error_2s_bar']:+8.4f} {r['refused']:7d} "
            f"{r['guarded']:7d}"
        )
    if args.episodes:
        print(f"\nrandom episodes ({args.episodes} per input, 34-60 steps of arbitrary floats):")
        for name, t in random_episodes(args.episodes).items():
            print(
                f"{name:20s} {t['values']:6d} values, {t['out_of_limits']} out of limits, "
                f"largest excursion {t['excursion_bar']:.3f} bar, worst |error| 2 s after "
                f"{t['error_2s_bar']:.4f} bar"
            )


if __name__ == "__main__":
    main()
