"""Every axis of the default design against the baseline and the paper, side by side, in one run.

Prints one table (one row per axis, with its target, one column per design, PASS/FAIL) or, with
``--json``, every number behind it.  Asserts nothing.  Run:

    python benchmarks/control_axes.py                       # default, pid_ff, paper
    python benchmarks/control_axes.py --design mine=my.yaml # and a params file of one's own
    python benchmarks/control_axes.py --holdout 7           # other profiles and presses (seed 7)
    python benchmarks/control_axes.py --only default --processes 1 --json runs.json

A design is a ROS parameters file over the package defaults (sections ``pressure_controller``
and ``reference_governor``, as ``hydro-press-sim --params``); ``default`` is the package's own,
``paper`` is config/paper.yaml, ``pid_ff`` the saturated PID baseline (config/pid_ff.yaml).  The
press is always the package's (config/plant.yaml) or a deviation from it: a design file's
``press_plant`` section is refused.

The axes (each measured on the offline closed loop, :func:`~hydro_press_control.simulation.
simulate`, with the metrics of ``hydro-press-sim --json``):

- rise 10-90 % of case 2 (10 -> 70 bar) and case 1 (10 -> 30 bar) over the physical bound's
  (``hydro-press-bound``, on the nominal press with the package's limits);
- the box: the 64 corners of pump and valve gain +-20 %, bulk modulus, dead volume and load
  (contact) stiffness +-30 %, leakage 0 or 2.8e-11 m^3/(s Pa), on case 2, a staircase, a ramp
  profile and a reversal profile: the largest overshoot of any step and the largest error at a
  setpoint plateau's end (``plateau_end_error_max_bar``);
- outside the box: valve gain -40 %, bulk modulus -50 % (each alone), the same profiles;
- violations of (24)-(25) and stalls over all of the runs above and the nominal ones;
- sensors: 0.2 bar rms pressure noise (valve total variation over a 1 s hold [V/s], and the
  mean error of the *true* pressure over that hold), 5 ms measurement + 2 ms command delay,
  20 ms measurement delay (peak-to-peak of the pressure from 1 s after the step), a 14-bit ADC
  over 0-250 bar (peak-to-peak of the reading in the hold, in ADC steps);
- the valve's throttling loss over case 2 (``valve_power_loss``), the commands the guard had to
  change on the nominal press, the offline speed of case 2 and the governor's step p99.

``--holdout SEED`` replaces the staircase, ramp and reversal profiles by random ones drawn with
the seed, the noise by another seed, and adds 16 random presses inside the box to the corners:
the check on profiles and presses no design was tuned on.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import multiprocessing
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from hydro_press_control.cli.common import load_parameter_sets
from hydro_press_control.controller import PressureController
from hydro_press_control.governor import make_governor
from hydro_press_control.metrics import compute_metrics
from hydro_press_control.model import P1
from hydro_press_control.parameters import (
    ControllerParameters,
    GovernorParameters,
    ParameterError,
    PlantParameters,
    config_dir,
)
from hydro_press_control.plant import PressPlant
from hydro_press_control.profiles import Segment, SetpointProfile, load_profile
from hydro_press_control.ros_yaml import check_structure, sections_for
from hydro_press_control.simulation import simulate

BAR = 1e5
#: The box's deviations: plant parameter -> relative deviation (leakage: absolute values).
BOX = {
    "pump_flow_gain": 0.2,
    "valve_flow_gain": 0.2,
    "bulk_modulus": 0.3,
    "dead_volume": 0.3,
    "contact_stiffness": 0.3,
}
BOX_LEAKAGES = (0.0, 2.8e-11)
#: Presses outside the box: parameter -> relative deviation.
OUTSIDE = {"valve -40 %": {"valve_flow_gain": -0.4}, "bulk modulus -50 %": {"bulk_modulus": -0.5}}
NOISE_STD = 2.0e4  # Pa, 0.2 bar rms
ADC_RESOLUTION = 250e5 / 2**14  # Pa, 14 bit over 0-250 bar
HOLD_LEVEL = 4.0e6  # Pa, the sensor runs' hold
#: The sensor runs: 10 bar -> HOLD_LEVEL at SENSOR_STEP_AT, held to SENSOR_DURATION; a hold's
#: statistics are taken from 1 s after a profile's last change to its end.
SENSOR_STEP_AT, SENSOR_DURATION = 0.2, 2.2


def staircase() -> SetpointProfile:
    """10 -> 25 -> 45 -> 65 -> 40 -> 15 bar, 0.4 s per step."""
    levels = (25, 45, 65, 40, 15)
    segments = tuple(Segment(0.4 * (i + 1), v * BAR) for i, v in enumerate(levels))
    return SetpointProfile("stair", 1e6, 2.4, segments, "10-25-45-65-40-15 bar, 0.4 s per step")


def ramps() -> SetpointProfile:
    """Ramps of several rates up and down, each followed by a 0.4 s hold."""
    segments = (
        Segment(0.2, 6.0e6, 0.15),  # 333 bar/s
        Segment(0.75, 2.0e6, 0.2),  # -200 bar/s
        Segment(1.35, 5.0e6, 0.5),  # 60 bar/s
        Segment(2.25, 8.0e6, 0.05),  # 600 bar/s: faster than the valve alone
    )
    return SetpointProfile("ramp", 1e6, 2.7, segments, "ramps 10-60-20-50-80 bar")


def reversals() -> SetpointProfile:
    """Large steps that reverse direction every 0.4 s."""
    segments = (
        Segment(0.2, 6.0e6),
        Segment(0.6, 2.0e6),
        Segment(1.0, 7.0e6),
        Segment(1.4, 3.0e6),
        Segment(1.8, 5.0e6),
    )
    return SetpointProfile("reversal", 1e6, 2.2, segments, "10-60-20-70-30-50 bar, 0.4 s each")


def random_profiles(seed: int) -> list[SetpointProfile]:
    """A random staircase, ramp and reversal profile (the hold-out check)."""
    rng = np.random.default_rng(seed)

    def levels(n: int, lo: float, hi: float, least: float) -> list[float]:
        out, last = [], 10.0
        while len(out) < n:
            value = float(rng.uniform(lo, hi))
            if abs(value - last) >= least:
                out.append(round(value, 1))
                last = value
        return out

    t, stair = 0.3, []
    for value in levels(6, 10.0, 120.0, 8.0):
        stair.append(Segment(round(t, 3), value * BAR))
        t += float(rng.uniform(0.4, 0.5))
    t, ramp = 0.2, []
    for value in levels(4, 10.0, 100.0, 15.0):
        length = round(float(rng.uniform(0.04, 0.5)), 3)
        ramp.append(Segment(round(t, 3), value * BAR, length))
        t += length + float(rng.uniform(0.4, 0.5))
    t, rev = 0.2, []
    for value in levels(5, 10.0, 100.0, 25.0):
        rev.append(Segment(round(t, 3), value * BAR))
        t += float(rng.uniform(0.4, 0.5))
    return [
        SetpointProfile(f"stair-{seed}", 1e6, stair[-1].at + 0.5, tuple(stair)),
        SetpointProfile(f"ramp-{seed}", 1e6, t_end(ramp) + 0.45, tuple(ramp)),
        SetpointProfile(f"reversal-{seed}", 1e6, rev[-1].at + 0.4, tuple(rev)),
    ]


def t_end(segments: Sequence[Segment]) -> float:
    """When the last segment ends [s]."""
    return segments[-1].at + segments[-1].ramp


def sensor_profile() -> SetpointProfile:
    """A step to HOLD_LEVEL and a long hold (the sensor runs)."""
    return SetpointProfile("hold", 1e6, SENSOR_DURATION, (Segment(SENSOR_STEP_AT, HOLD_LEVEL),))


def corners() -> list[dict[str, float]]:
    """The 64 corners of the box as relative deviations (leakage as its absolute value)."""
    out = []
    names = list(BOX)
    for signs in itertools.product((-1.0, 1.0), repeat=len(names)):
        for leak in BOX_LEAKAGES:
            corner = {name: sign * BOX[name] for name, sign in zip(names, signs, strict=True)}
            out.append({**corner, "leakage_coefficient": leak})
    return out


def random_presses(seed: int, n: int) -> list[dict[str, float]]:
    """``n`` presses drawn uniformly inside the box."""
    rng = np.random.default_rng(seed + 1000)
    return [
        {
            **{name: float(rng.uniform(-dev, dev)) for name, dev in BOX.items()},
            "leakage_coefficient": float(rng.uniform(0.0, BOX_LEAKAGES[1])),
        }
        for _ in range(n)
    ]


def press(base: PlantParameters, deviation: Mapping[str, float], **sensors: Any) -> PlantParameters:
    """``base`` with the relative ``deviation`` (leakage absolute) and sensor settings."""
    changes: dict[str, Any] = dict(sensors)
    for name, value in deviation.items():
        if name == "leakage_coefficient":
            changes[name] = value
        else:
            changes[name] = getattr(base, name) * (1.0 + value)
    return base.replace(**changes)


def press_label(deviation: Mapping[str, float]) -> str:
    """A short name of a press deviation, e.g. ``pump+20 valve-20 ... leak2.8e-11``."""
    short = {
        "pump_flow_gain": "pump",
        "valve_flow_gain": "valve",
        "bulk_modulus": "beta",
        "dead_volume": "V0",
        "contact_stiffness": "k",
    }
    parts = [f"{short[k]}{v * 100:+.0f}" for k, v in deviation.items() if k in short]
    leak = deviation.get("leakage_coefficient", 0.0)
    return " ".join(parts + ([f"leak{leak:.2g}"] if leak else [])) or "nominal"


# -- designs -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Design:
    """A design: its name and its parameters file (None: the package's defaults)."""

    name: str
    path: str | None

    def available(self) -> str | None:
        """Why the design cannot run here (None if it can)."""
        if self.path is not None and not Path(self.path).is_file():
            return f"{self.path} does not exist"
        try:
            design_sets(self)
        except (ParameterError, OSError) as err:
            return str(err)
        return None


@cache
def design_sets(design: Design) -> tuple[ControllerParameters, GovernorParameters]:
    """The controller and governor sets of ``design`` (its file over the defaults)."""
    if design.path is not None:
        sections = check_structure(design.path)
        if any(s.base_name == "press_plant" for s in sections_for(sections, "/press_plant")):
            raise ParameterError(
                f"{design.path}: a design may not change the press (press_plant section)"
            )
    _plant, controller, governor = load_parameter_sets(design.path)
    return controller, governor


def builtin_designs() -> list[Design]:
    """default, pid_ff, paper."""
    return [
        Design("default", None),
        Design("pid_ff", str(config_dir() / "pid_ff.yaml")),
        Design("paper", str(config_dir() / "paper.yaml")),
    ]


# -- one run -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    """One closed-loop run: a design on a press with a profile, and what to keep of it."""

    design: Design
    group: str  # nominal, box, outside, noise, delay, delay20, adc
    press: tuple[tuple[str, float], ...]
    profile: SetpointProfile
    sensors: tuple[tuple[str, Any], ...] = ()
    bound: tuple[tuple[float, float], ...] | None = None  # (t_s, rise) of the bound's steps
    truth: bool = False  # also record the true pressure (own loop, checked against simulate)


def true_pressure(
    profile: SetpointProfile,
    plant_params: PlantParameters,
    controller_params: ControllerParameters,
    governor_params: GovernorParameters,
) -> tuple[np.ndarray, np.ndarray]:
    """``(measured, true)`` pressure [Pa] per step of the closed loop of :func:`simulate`.

    The same blocks in the same order as ``simulate`` (measurement, governor, controller, plant
    step); the caller checks that the measured pressure is exactly ``simulate``'s.
    """
    ts = controller_params.Ts
    n = round(profile.duration / ts) + 1
    setpoint = profile.values(np.arange(n) * ts).tolist()
    plant = PressPlant(plant_params)
    controller = PressureController(controller_params)
    governor = make_governor(governor_params, controller_params)
    first = plant.measurement()
    controller.reset(first)
    governor.reset(first.pressure)
    measured, true = np.empty(n), np.empty(n)
    for k in range(n):
        m = plant.measurement()
        true[k] = plant.state[P1]
        measured[k] = m.pressure
        g = governor.step(setpoint[k], m, controller.state)
        out = controller.step(m, g.reference)
        plant.step(out.u_alpha, out.u_v)
    return measured, true


def run_job(job: Job) -> dict[str, Any]:
    """Run ``job``; a small summary of the run (JSON-ready)."""
    controller, governor = design_sets(job.design)
    plant = press(PlantParameters.default(), dict(job.press), **dict(job.sensors))
    series = simulate(job.profile, plant, controller, governor)
    bound = None
    if job.bound is not None:
        bound = {"steps": [{"t_s": t, "rise_time_s": r} for t, r in job.bound]}
    m = compute_metrics(series, wall_s=series.metadata["wall_s"], bound=bound)
    steps = m["accepted_setpoint"]["steps"]
    out: dict[str, Any] = {
        "design": job.design.name,
        "group": job.group,
        "press": press_label(dict(job.press)),
        "profile": job.profile.name,
        "overshoot_max_pct": max((s["overshoot_pct"] or 0.0 for s in steps), default=0.0),
        "plateau_end_error_max_bar": m["plateau_end_error_max_bar"],
        "violations": sum(v["count"] for v in m["violations"].values()),
        "stalls": m["stall_count"] or 0,
        "guarded": sum(series.metadata["commands_guarded"].values()),
        "rise_time_s": m["accepted_setpoint"]["rise_time_s"],
        "bound_ratio": m["bound_ratio"],
        "valve_loss_kj": (m["valve_power_loss"] or {}).get("energy_kj"),
        "wall_s": m["wall_s"],
        "sim_s": m["sim_s"],
        "governor_p99_ms": (m["governor_step_ms"] or {}).get("p99"),
    }
    t = np.asarray(series.t)
    # the hold: from 1 s after the profile's last change to the end of the run
    last = job.profile.segments[-1]
    hold = t >= last.at + last.ramp + 1.0
    if job.group in ("noise", "adc", "delay20"):
        u_v = np.asarray(series.u_v)[hold]
        out["valve_tv_v_per_s"] = float(np.sum(np.abs(np.diff(u_v))) / (t[hold][-1] - t[hold][0]))
        reading = np.asarray(series.pressure)[hold]
        out["reading_p2p_bar"] = float(np.ptp(reading) / BAR)
        resolution = dict(job.sensors).get("pressure_resolution", 0.0)
        if resolution:
            out["reading_p2p_steps"] = float(np.ptp(reading) / resolution)
    if job.truth:
        measured, true = true_pressure(job.profile, plant, controller, governor)
        if not np.array_equal(measured, np.asarray(series.pressure)):
            raise RuntimeError("the true-pressure loop differs from simulate(): fix the harness")
        setpoint = np.asarray(series.setpoint)[hold]
        out["bias_bar"] = float(np.mean(true[hold] - setpoint) / BAR)
        out["true_p2p_bar"] = float(np.ptp(true[hold]) / BAR)
    return out


# -- the jobs of one evaluation ----------------------------------------------------------------


def bound_steps(profile: SetpointProfile) -> tuple[tuple[float, float], ...]:
    """The bound's ``(t_s, rise_time_s)`` per step of ``profile`` on the nominal press."""
    from hydro_press_control.bound import compute_bound

    result = compute_bound(profile).to_dict()
    return tuple((s["t_s"], s["rise_time_s"]) for s in result["steps"] if s.get("t_s") is not None)


def jobs_for(
    design: Design,
    holdout: int | None,
    bounds: Mapping[str, tuple[tuple[float, float], ...]],
) -> list[Job]:
    """Every run of one design."""
    case1, case2 = load_profile("mild"), load_profile("violent")
    shaped = [staircase(), ramps(), reversals()] if holdout is None else random_profiles(holdout)
    profiles = [case2, *shaped]
    presses = corners()
    if holdout is not None:
        presses += random_presses(holdout, 16)
    seed = 0 if holdout is None else holdout + 1
    jobs = [
        Job(design, "nominal", (), case1, bound=bounds["mild"]),
        Job(design, "nominal", (), case2, bound=bounds["violent"]),
        *(Job(design, "nominal", (), p) for p in shaped),
    ]
    for deviation in presses:
        key = tuple(deviation.items())
        jobs += [Job(design, "box", key, p) for p in profiles]
    for deviation in OUTSIDE.values():
        jobs += [Job(design, "outside", tuple(deviation.items()), p) for p in profiles]
    hold = sensor_profile()
    noise = (("pressure_noise_std", NOISE_STD), ("noise_seed", seed))
    jobs.append(Job(design, "noise", (), hold, noise, truth=True))
    delays = (("measurement_delay", 5e-3), ("command_delay", 2e-3))
    jobs += [Job(design, "delay", (), p, delays) for p in profiles]
    jobs.append(Job(design, "delay20", (), hold, (("measurement_delay", 20e-3),)))
    jobs.append(Job(design, "delay20", (), case2, (("measurement_delay", 20e-3),)))
    jobs.append(Job(design, "adc", (), hold, (("pressure_resolution", ADC_RESOLUTION),)))
    return jobs


def sensors_supported() -> bool:
    """Whether the plant simulates measurement delay, command delay and an ADC."""
    specs = PlantParameters.specs()
    return all(n in specs for n in ("measurement_delay", "command_delay", "pressure_resolution"))


# -- the axes ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Axis:
    """One row of the table: what, the target, and how a design's runs give its value."""

    key: str
    label: str
    target: str
    limit: float
    value: Callable[[list[dict[str, Any]]], float | None]
    fmt: str = ".3g"
    at_least: bool = False  # the value must be >= limit (else <=)

    def verdict(self, value: float | None) -> str:
        """PASS, FAIL or n/a."""
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return "n/a"
        ok = value >= self.limit if self.at_least else value <= self.limit
        return "PASS" if ok else "FAIL"


def _select(runs: list[dict[str, Any]], group: str | Iterable[str], **match: str) -> list[dict]:
    groups = {group} if isinstance(group, str) else set(group)
    return [r for r in runs if r["group"] in groups and all(r[k] == v for k, v in match.items())]


def _worst(key: str, group: str | Iterable[str], **match: str) -> Callable[[list], float | None]:
    def value(runs: list[dict[str, Any]]) -> float | None:
        chosen = [r[key] for r in _select(runs, group, **match) if r.get(key) is not None]
        return max((abs(v) for v in chosen), default=None)

    return value


def _total(key: str, groups: Iterable[str]) -> Callable[[list], float | None]:
    groups = tuple(groups)

    def value(runs: list[dict[str, Any]]) -> float | None:
        chosen = _select(runs, groups)
        return float(sum(r[key] for r in chosen)) if chosen else None

    return value


def _nominal(key: str, profile: str) -> Callable[[list], float | None]:
    def value(runs: list[dict[str, Any]]) -> float | None:
        chosen = _select(runs, "nominal", profile=profile)
        return chosen[0][key] if chosen else None

    return value


def axes(profile_names: Sequence[str]) -> list[Axis]:
    """The rows, for the box's profile names (case 2 first)."""
    rows = [
        Axis(
            "rise_case2", "rise case 2 / bound", "<= 1.10", 1.10, _nominal("bound_ratio", "violent")
        ),
        Axis("rise_case1", "rise case 1 / bound", "<= 1.5", 1.5, _nominal("bound_ratio", "mild")),
    ]
    for name in profile_names:
        rows.append(
            Axis(
                f"box_overshoot_{name}",
                f"box: overshoot {name} %",
                "<= 3",
                3.0,
                _worst("overshoot_max_pct", "box", profile=name),
                ".2f",
            )
        )
    for name in profile_names:
        rows.append(
            Axis(
                f"box_plateau_error_{name}",
                f"box: plateau-end error {name} bar",
                "<= 0.05",
                0.05,
                _worst("plateau_end_error_max_bar", "box", profile=name),
                ".3f",
            )
        )
    everywhere = ("nominal", "box", "outside", "delay")
    rows += [
        Axis(
            "outside_overshoot",
            "outside box: overshoot %",
            "<= 6",
            6.0,
            _worst("overshoot_max_pct", "outside"),
            ".2f",
        ),
        Axis(
            "violations", "violations (all runs)", "0", 0.0, _total("violations", everywhere), ".0f"
        ),
        Axis(
            "stalls", "stalls (all runs)", "0", 0.0, _total("stalls", (*everywhere, "noise")), ".0f"
        ),
        Axis(
            "noise_valve_tv",
            "0.2 bar noise: valve TV V/s",
            "<= 20",
            20.0,
            _worst("valve_tv_v_per_s", "noise"),
            ".1f",
        ),
        Axis(
            "noise_bias",
            "0.2 bar noise: |bias| bar",
            "<= 0.005",
            0.005,
            _worst("bias_bar", "noise"),
            ".4f",
        ),
        Axis(
            "delay_overshoot",
            "5+2 ms delay: overshoot %",
            "<= 3",
            3.0,
            _worst("overshoot_max_pct", "delay"),
            ".2f",
        ),
        Axis(
            "delay_violations",
            "5+2 ms delay: violations",
            "0",
            0.0,
            _total("violations", ["delay"]),
            ".0f",
        ),
        Axis(
            "delay20_p2p",
            "20 ms delay: p2p after 1 s bar",
            "< 0.5",
            0.5,
            _worst("reading_p2p_bar", "delay20"),
            ".3f",
        ),
        Axis(
            "adc_p2p",
            "14-bit ADC: reading p2p steps",
            "<= 1",
            1.0,
            _worst("reading_p2p_steps", "adc"),
            ".0f",
        ),
        Axis(
            "valve_loss",
            "throttling loss case 2 kJ",
            "<= 2",
            2.0,
            _nominal("valve_loss_kj", "violent"),
            ".2f",
        ),
        Axis(
            "guarded", "commands guarded (nominal)", "0", 0.0, _total("guarded", ["nominal"]), ".0f"
        ),
    ]
    return rows


# -- speed (after the pool, alone) ----------------------------------------------------------------


def speed(design: Design, repeat: int) -> dict[str, float | None]:
    """Case 2 offline: best real-time factor of ``repeat`` runs, and that run's governor p99."""
    controller, governor = design_sets(design)
    profile = load_profile("violent")
    best: dict[str, float | None] = {"realtime_factor": None, "governor_p99_ms": None}
    for _ in range(repeat):
        series = simulate(profile, None, controller, governor)
        factor = profile.duration / series.metadata["wall_s"]
        if best["realtime_factor"] is None or factor > best["realtime_factor"]:
            m = compute_metrics(series)
            best = {
                "realtime_factor": factor,
                "governor_p99_ms": (m["governor_step_ms"] or {}).get("p99"),
            }
    return best


SPEED_AXES = (
    Axis("speed", "offline case 2 x real time", ">= 40", 40.0, lambda r: None, ".0f", True),
    Axis("governor_p99", "governor step p99 ms", "<= 0.05", 0.05, lambda r: None, ".3f"),
)


# -- main --------------------------------------------------------------------------------------


def evaluate(
    designs: Sequence[Design], holdout: int | None, processes: int, repeat: int
) -> dict[str, Any]:
    """Run every job of every design; the axes' values per design and the runs behind them."""
    start = time.perf_counter()
    bounds = {name: bound_steps(load_profile(name)) for name in ("mild", "violent")}
    sensors = sensors_supported()
    jobs = []
    for design in designs:
        jobs += [
            j
            for j in jobs_for(design, holdout, bounds)
            if sensors or j.group not in ("delay", "delay20", "adc")
        ]
    # the longest first: the pool's two workers end together
    jobs.sort(key=lambda j: -j.profile.duration)
    if processes > 1:
        with multiprocessing.get_context("spawn").Pool(processes) as pool:
            runs = list(pool.imap_unordered(run_job, jobs, chunksize=4))
    else:
        runs = [run_job(j) for j in jobs]
    profile_names = [
        p.name for p in {j.profile.name: j.profile for j in jobs if j.group == "box"}.values()
    ]
    rows = axes(profile_names)
    values: dict[str, dict[str, Any]] = {}
    for design in designs:
        mine = [r for r in runs if r["design"] == design.name]
        values[design.name] = {a.key: a.value(mine) for a in rows}
        values[design.name].update(
            {a.key: v for a, v in zip(SPEED_AXES, speed(design, repeat).values(), strict=True)}
        )
    rows += SPEED_AXES
    worst = {}
    for design in designs:
        box = _select([r for r in runs if r["design"] == design.name], "box")
        if box:
            top = max(box, key=lambda r: r["overshoot_max_pct"])
            worst[design.name] = {k: top[k] for k in ("press", "profile", "overshoot_max_pct")}
    return {
        "holdout_seed": holdout,
        "sensors": sensors,
        "axes": [
            {"key": a.key, "label": a.label, "target": a.target, "at_least": a.at_least}
            for a in rows
        ],
        "values": values,
        "verdicts": {
            d.name: {a.key: a.verdict(values[d.name][a.key]) for a in rows} for d in designs
        },
        "worst_box_run": worst,
        "runs": runs,
        "wall_s": time.perf_counter() - start,
        "_rows": rows,
    }


def format_table(result: Mapping[str, Any], designs: Sequence[Design]) -> str:
    """The table: one row per axis, one column per design."""
    rows: list[Axis] = result["_rows"]
    width = max(len(a.label) for a in rows)
    head = f"{'axis':<{width}}  {'target':>8}" + "".join(f"  {d.name:>15}" for d in designs)
    lines = [head, "-" * len(head)]
    for a in rows:
        cells = []
        for d in designs:
            value = result["values"][d.name][a.key]
            verdict = result["verdicts"][d.name][a.key]
            text = "n/a" if value is None else f"{value:{a.fmt}}"
            cells.append(f"  {text + ' ' + (verdict if verdict != 'n/a' else ''):>15}")
        lines.append(f"{a.label:<{width}}  {a.target:>8}" + "".join(cells))
    passed = {
        d.name: sum(v == "PASS" for v in result["verdicts"][d.name].values()) for d in designs
    }
    lines.append("passed: " + ", ".join(f"{n} {k}/{len(rows)}" for n, k in passed.items()))
    for name, w in result["worst_box_run"].items():
        lines.append(
            f"{name}: worst box run {w['overshoot_max_pct']:.2f} % on {w['profile']}, {w['press']}"
        )
    if not result["sensors"]:
        lines.append("n/a: this plant has no measurement_delay, command_delay, pressure_resolution")
    seed = result["holdout_seed"]
    which = "tuning profiles" if seed is None else f"hold-out seed {seed}"
    lines.append(f"{which}; {len(result['runs'])} runs in {result['wall_s']:.0f} s")
    return "\n".join(lines)


def parse_design(text: str) -> Design:
    """``NAME=FILE`` as a :class:`Design`."""
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise argparse.ArgumentTypeError(f"--design {text!r}: use NAME=FILE")
    return Design(name, path)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--design", action="append", type=parse_design, default=[], metavar="NAME=FILE"
    )
    parser.add_argument("--only", help="comma-separated design names to run (default: all)")
    parser.add_argument("--holdout", type=int, metavar="SEED", help="random profiles and presses")
    parser.add_argument("--processes", type=int, default=2, help="worker processes (at most 2)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of the speed measurement")
    parser.add_argument(
        "--json", metavar="FILE", help="also write every number as JSON to FILE ('-': stdout only)"
    )
    args = parser.parse_args(argv)
    designs = builtin_designs() + list(args.design)
    if args.only:
        wanted = [n.strip() for n in args.only.split(",")]
        unknown = set(wanted) - {d.name for d in designs}
        if unknown:
            parser.error(f"--only: unknown design(s) {', '.join(sorted(unknown))}")
        designs = [d for d in designs if d.name in wanted]
    usable = []
    for design in designs:
        problem = design.available()
        if problem is None:
            usable.append(design)
        else:
            print(f"{design.name}: not run: {problem}", file=sys.stderr)
    if not usable:
        parser.error("no design can run")
    result = evaluate(usable, args.holdout, max(1, min(args.processes, 2)), args.repeat)
    payload = {k: v for k, v in result.items() if not k.startswith("_")}
    if args.json == "-":
        json.dump(payload, sys.stdout, indent=1)
        sys.stdout.write("\n")
        return 0
    if args.json:
        Path(args.json).write_text(json.dumps(payload, indent=1) + "\n")
    print(format_table(result, usable))
    return 0


if __name__ == "__main__":
    sys.exit(main())
