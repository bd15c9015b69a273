"""Accuracy, interval coverage and speed of ``hydro-press-identify`` over drawn presses.

Run: ``.venv/bin/python benchmarks/bench_identification.py [--presses N] [--noise BAR ...]
[--seed S] [--recordings R]`` (default: 20 presses at 0.05 and 0.2 bar, one recording each).
Each press is drawn from the box pump and valve flow gain +-20 %, bulk modulus, dead volume
and contact stiffness +-30 %, leakage U[0, 2.8e-11] m^3/(s Pa) around the package's plant; it
runs the identification profile in the offline closed loop (hydro-press-sim --case
identification) with that sensor noise, and the recording is identified from the package's
default model.

Prints per noise level and parameter: how often it was identifiable, the largest and the
rms error of the identifiable estimates, the share within 5 % (0.05 bar) or 10 % (0.2 bar)
and how often the 95 % interval held the truth (coverage, with its Wilson 95 % interval over
the presses); then the baseline (the base
model's error) and the wall and CPU time of each identification (the CPU time is what an idle
core takes: the fit runs in one thread).  ``--json FILE`` writes every row.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np
from scipy.stats import binomtest

from hydro_press_control.identification import (
    IDENTIFIABLE_HALF_WIDTH,
    IDENTIFIED_PARAMETERS,
    identify,
    leakage_scale,
)
from hydro_press_control.metrics import compute_metrics
from hydro_press_control.parameters import PlantParameters
from hydro_press_control.profiles import load_profile
from hydro_press_control.simulation import simulate

#: The box of drawn presses: parameter -> relative half-width (None: the leakage's range).
BOX = {
    "pump_flow_gain": 0.2,
    "valve_flow_gain": 0.2,
    "bulk_modulus": 0.3,
    "dead_volume": 0.3,
    "contact_stiffness": 0.3,
}
LEAKAGE_MAX = 2.8e-11
#: Accuracy targets per noise level [Pa] (relative error of the identifiable estimates).
TARGETS = {5e3: 0.05, 2e4: 0.10}


def draw_press(rng: np.random.Generator, base: PlantParameters, noise: float, seed: int):
    """A press of the box with sensor noise ``noise`` [Pa]."""
    values = {name: getattr(base, name) * (1 + rng.uniform(-r, r)) for name, r in BOX.items()}
    values["leakage_coefficient"] = rng.uniform(0.0, LEAKAGE_MAX)
    return base.replace(**values, pressure_noise_std=noise, noise_seed=seed)


def run(presses: int, noises: list[float], seed: int, recordings: int = 1) -> list[dict]:
    base = PlantParameters.default()
    profile = load_profile("identification")
    rows = []
    for noise in noises:
        rng = np.random.default_rng(seed)
        for i in range(presses):
            truth = draw_press(rng, base, noise, seed * 1000 + round(noise) + i)
            runs = [
                simulate(profile, truth.replace(noise_seed=truth.noise_seed + 100_000 * j))
                for j in range(recordings)
            ]
            violations = sum(
                v["count"]
                for series in runs
                for v in compute_metrics(series)["violations"].values()
            )
            start, cpu = time.perf_counter(), time.process_time()
            result = identify(runs, base)
            wall, cpu = time.perf_counter() - start, time.process_time() - cpu
            row = {
                "noise_pa": noise,
                "press": i,
                "wall_s": wall,
                "cpu_s": cpu,
                "validation_rms_pa": result.validation.rms if result.validation else None,
                "validation_max_pa": result.validation.max if result.validation else None,
                "base_validation_rms_pa": result.base_validation.rms
                if result.base_validation
                else None,
                "constraint_violations": violations,
                "parameters": {},
            }
            for name in IDENTIFIED_PARAMETERS:
                e = result.estimates[name]
                true = float(getattr(truth, name))
                row["parameters"][name] = {
                    "truth": true,
                    "estimate": e.estimate,
                    "ci95": list(e.ci95),
                    "identifiable": e.identifiable,
                    "inside": bool(e.ci95[0] <= true <= e.ci95[1]),
                    "error": (e.estimate / true - 1.0) if true else e.estimate - true,
                    "base_error": (getattr(base, name) / true - 1.0) if true else None,
                }
            ratio = result.combinations["bulk_modulus/dead_volume"]
            true_ratio = truth.bulk_modulus / truth.dead_volume
            row["parameters"]["bulk_modulus/dead_volume"] = {
                "truth": true_ratio,
                "estimate": ratio.estimate,
                "ci95": list(ratio.ci95),
                "identifiable": ratio.identifiable,
                "inside": bool(ratio.ci95[0] <= true_ratio <= ratio.ci95[1]),
                "error": ratio.estimate / true_ratio - 1.0,
                "base_error": base.bulk_modulus / base.dead_volume / true_ratio - 1.0,
            }
            rows.append(row)
            worst = max(
                (
                    abs(p["error"])
                    for n, p in row["parameters"].items()
                    if p["identifiable"] and n != "leakage_coefficient"
                ),
                default=math.nan,
            )
            print(
                f"noise {noise / 1e5:.2f} bar press {i:2d}: {violations} violations, "
                f"{wall:5.1f} s, worst identifiable error {100 * worst:.2f} %, outside "
                f"{[n for n, p in row['parameters'].items() if not p['inside']]}",
                flush=True,
            )
    return rows


def reclassify(rows: list[dict]) -> None:
    """Set ``identifiable`` from the intervals with the current IDENTIFIABLE_HALF_WIDTH."""
    scale = leakage_scale(PlantParameters.default())
    for row in rows:
        for name, p in row["parameters"].items():
            reference = scale if name == "leakage_coefficient" else abs(p["estimate"])
            half = (p["ci95"][1] - p["ci95"][0]) / 2.0
            p["identifiable"] = bool(half <= IDENTIFIABLE_HALF_WIDTH * reference)


def summarise(rows: list[dict]) -> None:
    for noise in sorted({r["noise_pa"] for r in rows}):
        group = [r for r in rows if r["noise_pa"] == noise]
        target = TARGETS.get(noise, 0.10)
        print(f"\nnoise {noise / 1e5:.2f} bar, {len(group)} presses, target {100 * target:g} %")
        print(
            f"{'parameter':<26}{'ident':>6}{'max err %':>10}{'rms err %':>10}"
            f"{'in tgt':>7}{'cover':>7}{'Wilson 95 %':>14}{'base err %':>11}"
        )
        inside_all = []
        for name in group[0]["parameters"]:
            entries = [r["parameters"][name] for r in group]
            ident = [p for p in entries if p["identifiable"]]
            cover = np.mean([p["inside"] for p in entries])
            wilson = binomtest(sum(p["inside"] for p in entries), len(entries)).proportion_ci(
                method="wilson"
            )
            inside_all += [p["inside"] for p in entries]
            if name == "leakage_coefficient":
                errors = np.array([p["estimate"] - p["truth"] for p in ident]) / LEAKAGE_MAX
                base = "-"
            else:
                errors = np.array([p["error"] for p in ident])
                base_errors = [abs(p["base_error"]) for p in entries if p["base_error"] is not None]
                base = f"{100 * max(base_errors):.2f}" if base_errors else "-"
            within = np.mean(np.abs(errors) <= target) if errors.size else math.nan
            print(
                f"{name:<26}{len(ident):>6}"
                f"{100 * np.max(np.abs(errors)) if errors.size else math.nan:>10.2f}"
                f"{100 * np.sqrt(np.mean(errors**2)) if errors.size else math.nan:>10.2f}"
                f"{within:>7.2f}{cover:>7.2f}"
                f"{f'[{wilson.low:.2f}, {wilson.high:.2f}]':>14}{base:>11}"
            )
        walls = [r["wall_s"] for r in group]
        cpus = [r.get("cpu_s", math.nan) for r in group]
        violations = sum(r["constraint_violations"] for r in group)
        print(f"constraint violations in the recordings: {violations}")
        val = [r["validation_rms_pa"] / 1e5 for r in group]
        base_val = [r["base_validation_rms_pa"] / 1e5 for r in group]
        print(
            f"coverage over all parameters {np.mean(inside_all):.3f}; leakage errors in units "
            f"of {LEAKAGE_MAX:g}; per identification: wall median {np.median(walls):.1f} s, "
            f"max {np.max(walls):.1f} s, CPU median {np.median(cpus):.1f} s, max "
            f"{np.max(cpus):.1f} s; validation rms: identified median {np.median(val):.4f} "
            f"bar (max {np.max(val):.4f}), base model median {np.median(base_val):.3f} bar"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presses", type=int, default=20)
    parser.add_argument("--noise", type=float, nargs="+", default=[0.05, 0.2], metavar="BAR")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument(
        "--recordings", type=int, default=1, help="recordings of each press (noise drawn anew)"
    )
    parser.add_argument("--json", metavar="FILE", help="write every row to FILE")
    parser.add_argument(
        "--summary-of",
        metavar="FILE",
        help="summarise the rows of an earlier --json FILE (identifiable as of now)",
    )
    args = parser.parse_args()
    if args.summary_of:
        with open(args.summary_of, encoding="utf-8") as f:
            rows = json.load(f)
        reclassify(rows)
        summarise(rows)
        return
    rows = run(args.presses, [1e5 * n for n in args.noise], args.seed, args.recordings)
    summarise(rows)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
