"""Speed of the control core: governor step, whole case study, compiled against uncompiled.

Prints numbers; asserts nothing.  Run:

    python benchmarks/bench_core.py            # compiled (numba) vs the same code uncompiled
    python benchmarks/bench_core.py --no-compare

What it measures:

1. The smooth governor's step with the full nonlinear prediction (Ts = 1 ms), over every step
   of case 2 (10 -> 70 bar) from the setpoint step on: median, p99, max, mean, and the number of
   predictions per step, for the default design (Tp = 0.05 s) against the budget (median
   <= 0.05 ms, p99 <= 0.25 ms), the default with Table 2's Tp = 0.3 s, and the paper's design
   (config/paper.yaml, Tp = 0.3 s).
2. The whole case 2 through the offline closed loop with each governor, default and paper's
   design: wall time and the factor faster than real time (best of ``--repeat`` runs; budget
   >= 20x for the default smooth governor).
3. The same governor steps run uncompiled (``HYDRO_PRESS_NO_JIT=1`` in a child process: the very
   same source, numba switched off), and the speed-up.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

SIGNALS = (
    "setpoint",
    "pressure",
    "piston_position",
    "piston_velocity",
    "swashplate_angle",
    "swashplate_rate",
    "valve_position",
    "valve_velocity",
)


def design_parameters(design: str, horizon: float | None = None) -> tuple:
    """``(controller, governor)`` parameters of ``design`` (default or paper), optional Tp."""
    from hydro_press_control.cli.sim import load_parameter_sets
    from hydro_press_control.parameters import config_dir

    path = None if design == "default" else str(config_dir() / "paper.yaml")
    _, controller, governor = load_parameter_sets(path)
    if horizon is not None:
        governor = governor.replace(prediction_horizon=horizon)
    return controller, governor


def record_case(path: str, design: str = "default") -> None:
    """Simulate case 2 with the smooth governor and save the plant signals to ``path`` (npz)."""
    from hydro_press_control.profiles import load_profile
    from hydro_press_control.simulation import simulate

    controller, governor = design_parameters(design)
    run = simulate(load_profile("violent"), None, controller, governor, mode="smooth")
    np.savez(path, **{name: getattr(run, name) for name in SIGNALS})


def governor_steps(
    path: str, n_steps: int, start: int = 500, design: str = "default", horizon: float | None = None
) -> dict[str, float]:
    """Time the smooth governor over a recorded run, from step ``start`` (the setpoint step) on.

    The governor and the controller are replayed on the recorded plant signals, so they pass
    through the very states of the closed-loop run (the run is deterministic).
    """
    from hydro_press_control.controller import PressureController
    from hydro_press_control.governor import make_governor, warm_up
    from hydro_press_control.records import Measurement

    data = np.load(path)
    rows = np.column_stack([data[name] for name in SIGNALS[1:]]).tolist()
    setpoint = data["setpoint"].tolist()
    controller, governor_params = design_parameters(design, horizon)
    ctrl = PressureController(controller)
    governor = make_governor(governor_params, controller, mode="smooth")
    warm_up()
    ctrl.reset(Measurement(*rows[0]))
    governor.reset(rows[0][0])
    times, runs = [], []
    for k in range(min(n_steps + start, len(rows))):
        m = Measurement(*rows[k])
        t0 = time.perf_counter()
        g = governor.step(setpoint[k], m, ctrl.state)
        dt = time.perf_counter() - t0
        ctrl.step(m, g.reference)
        if k >= start:
            times.append(dt)
            runs.append(g.iterations)
    arr = np.array(times) * 1e3
    return {
        "steps": len(arr),
        "median_ms": float(np.median(arr)),
        "p99_ms": float(np.percentile(arr, 99)),
        "max_ms": float(arr.max()),
        "mean_ms": float(arr.mean()),
        "predictions_per_step": float(np.mean(runs)),
    }


def whole_case(repeat: int, design: str = "default") -> dict[str, dict[str, float]]:
    """Case 2 through the offline closed loop with each governor, best of ``repeat``."""
    from hydro_press_control.metrics import compute_metrics
    from hydro_press_control.profiles import load_profile
    from hydro_press_control.simulation import simulate

    profile = load_profile("violent")
    controller, governor = design_parameters(design)
    out = {}
    for mode in ("smooth", "nominal", "lowpass", "none"):
        walls = []
        for _ in range(repeat):
            run = simulate(profile, None, controller, governor, mode=mode)
            walls.append(run.metadata["wall_s"])
        gov = compute_metrics(run)["governor_step_ms"]
        best = min(walls)
        out[mode] = {
            "wall_s": best,
            "realtime_factor": profile.duration / best,
            "governor_median_ms": gov["median"],
            "governor_p99_ms": gov["p99"],
            "governor_max_ms": gov["max"],
        }
    return out


def main() -> None:
    """Run the benchmark and print its numbers."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=1500, help="governor steps to time")
    parser.add_argument(
        "--uncompiled-steps", type=int, default=60, help="governor steps to time uncompiled (slow)"
    )
    parser.add_argument("--repeat", type=int, default=3, help="runs of each whole case")
    parser.add_argument("--no-compare", action="store_true", help="skip the uncompiled run")
    parser.add_argument("--child", metavar="NPZ", help=argparse.SUPPRESS)
    args = parser.parse_args()

    if args.child:  # the uncompiled child: print its numbers as JSON
        print(json.dumps(governor_steps(args.child, args.uncompiled_steps)))
        return

    from hydro_press_control._jit import JIT_ENABLED

    print(f"numba compilation: {'on' if JIT_ENABLED else 'OFF'}; cores: {os.cpu_count()}")
    print(
        "\n1. smooth governor step, full nonlinear prediction (Ts = 1 ms), case 2 from the "
        "step on (budget: median <= 0.05 ms, p99 <= 0.25 ms)"
    )
    workdir = tempfile.mkdtemp(prefix="bench_core_")
    recording = os.path.join(workdir, "case2.npz")
    record_case(recording)
    paper_recording = os.path.join(workdir, "case2_paper.npz")
    record_case(paper_recording, "paper")
    compiled = None
    for label, path, design, horizon in (
        ("default, Tp = 0.05 s", recording, "default", None),
        ("default, Tp = 0.3 s ", recording, "default", 0.3),
        ("paper,   Tp = 0.3 s ", paper_recording, "paper", None),
    ):
        r = governor_steps(path, args.steps, design=design, horizon=horizon)
        compiled = compiled or r
        budget = (
            "  [within budget]"
            if r["median_ms"] <= 0.05 and r["p99_ms"] <= 0.25
            else "  [OVER budget]"
        )
        print(
            f"   {label}: {r['steps']} steps: median {r['median_ms']:.4f} ms, p99 "
            f"{r['p99_ms']:.4f} ms, max {r['max_ms']:.3f} ms, mean {r['mean_ms']:.4f} ms, "
            f"{r['predictions_per_step']:.2f} predictions per step"
            + (budget if design == "default" and horizon is None else "")
        )
    print(
        "\n2. whole case 2 (3 s simulated) through the offline closed loop, best of "
        f"{args.repeat} (budget: >= 20x real time)"
    )
    for design in ("default", "paper"):
        for mode, r in whole_case(args.repeat, design).items():
            print(
                f"   {design:<7} {mode:<8} wall {r['wall_s']:.3f} s = "
                f"{r['realtime_factor']:5.1f}x real time; governor median "
                f"{r['governor_median_ms']:.4f} ms, p99 {r['governor_p99_ms']:.4f} ms, max "
                f"{r['governor_max_ms']:.3f} ms"
            )
    if args.no_compare:
        return
    print(
        f"\n3. the same governor code uncompiled (HYDRO_PRESS_NO_JIT=1), "
        f"{args.uncompiled_steps} steps"
    )
    env = dict(os.environ, HYDRO_PRESS_NO_JIT="1")
    child = subprocess.run(
        [
            sys.executable,
            __file__,
            "--child",
            recording,
            "--uncompiled-steps",
            str(args.uncompiled_steps),
        ],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    plain = json.loads(child.stdout.strip().splitlines()[-1])
    print(
        f"   uncompiled: median {plain['median_ms']:.3f} ms, mean {plain['mean_ms']:.3f} ms "
        f"over {plain['steps']} steps"
    )
    print(
        f"   speed-up of the compiled step: {plain['median_ms'] / compiled['median_ms']:.0f}x "
        "(median)"
    )


if __name__ == "__main__":
    main()
