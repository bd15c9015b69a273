"""Throughput of hydro-press-study: 1 and 2 workers, engine overhead, 1000 runs of case 2.

Prints numbers (and the load average around each measurement: the machine may be shared);
asserts nothing.  Run:

    python benchmarks/bench_study.py                 # 200 runs per variant, then 1000 runs
    python benchmarks/bench_study.py --runs 100 --no-thousand

What it measures, on the paper's case 2 (10 -> 70 bar, 3 s) with the smooth governor and the
pump gain drawn +-20 %:

1. A plain loop over the samples in this process: ``simulate`` and ``compute_metrics`` per run
   (the work of one run, no engine), runs per second.
2. The engine (``hydro_press_control.study.engine.compute``) on a local cluster of 1 and of 2
   worker processes: runs per second of the compute phase (first batch sent to last part
   written; the cluster's start-up and the workers' warm-up are printed apart), and the speed-up
   from 1 to 2 workers (near 2 on an idle 2-core machine), and the same from CPU time per run
   (what the speed-up would be with a free core per worker, when the machine is shared).
3. The per-run overhead of the engine: its 1-worker time per run against the plain loop's, in
   wall time and in CPU time (the workers' processes plus this one, which hosts the scheduler:
   on a loaded machine the wall time mostly measures the other programs).
4. A control without Dask: the same runs as plain loops in two processes, which says what
   speed-up the machine offers two processes at the moment.
5. 1000 runs of case 2 through ``hydro-press-study`` as a user runs it (default workers, every
   output written): wall time from start to summary.json.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

SPEC = {
    "name": "bench",
    "seed": 7,
    "profiles": ["violent"],
    "governors": ["smooth"],
    "uncertainty": {"press_plant.pump_flow_gain": {"relative": 0.2}},
}


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load {one:.2f} {five:.2f} {fifteen:.2f}"


def write_spec(directory: Path, samples: int) -> Path:
    path = directory / f"bench_{samples}.yaml"
    path.write_text(yaml.safe_dump({**SPEC, "samples": samples}), encoding="utf-8")
    return path


def plain_loop(spec_path: Path) -> tuple[float, float]:
    """(wall, CPU) seconds per run of a plain loop over simulate + compute_metrics."""
    from hydro_press_control.metrics import compute_metrics
    from hydro_press_control.simulation import simulate
    from hydro_press_control.study.run import parameter_sets, warm_up
    from hydro_press_control.study.sampling import plan_runs
    from hydro_press_control.study.spec import load_spec

    spec = load_spec(spec_path)
    tasks = plan_runs(spec)
    sets = [parameter_sets(spec, t.parameters) for t in tasks]
    warm_up()
    t0, c0 = time.perf_counter(), time.process_time()
    for task, (plant, controller, governor) in zip(tasks, sets, strict=True):
        series = simulate(spec.profiles[0], plant, controller, governor, mode=task.governor)
        compute_metrics(series, wall_s=series.metadata["wall_s"])
    return (time.perf_counter() - t0) / len(tasks), (time.process_time() - c0) / len(tasks)


def _plain_share(spec_path: str, start: int, step: int) -> int:
    """Run every ``step``-th sample from ``start`` in a plain loop (in a pool process)."""
    from hydro_press_control.study.run import run_task
    from hydro_press_control.study.sampling import plan_runs
    from hydro_press_control.study.spec import load_spec

    spec = load_spec(spec_path)
    tasks = plan_runs(spec)[start::step]
    for task in tasks:
        run_task(spec, task)
    return len(tasks)


def _warm(_: int) -> None:
    from hydro_press_control.study.run import warm_up

    warm_up()


def plain_processes(spec_path: Path, processes: int) -> float:
    """Wall seconds per run of plain loops in ``processes`` processes without Dask (a control:
    what the machine gives two processes at the moment)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(processes, mp_context=context) as pool:
        list(pool.map(_warm, range(processes)))
        t0 = time.perf_counter()
        done = sum(
            pool.map(
                _plain_share,
                [str(spec_path)] * processes,
                range(processes),
                [processes] * processes,
            )
        )
        return (time.perf_counter() - t0) / done


def engine_run(spec_path: Path, workers: int, out: Path) -> tuple[float, float, float]:
    """(wall s/run of the compute phase, CPU s/run of workers + client, start-up s)."""
    from hydro_press_control.study import engine
    from hydro_press_control.study.spec import load_spec

    shutil.rmtree(out, ignore_errors=True)
    stats = engine.compute(load_spec(spec_path), out, workers=workers)
    cpu = (stats.worker_cpu_s + stats.client_cpu_s) / stats.runs_done
    return stats.compute_s / stats.runs_done, cpu, stats.startup_s


def base_wall(*values: float) -> float:
    return min(values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200, help="runs per variant (default 200)")
    parser.add_argument("--no-thousand", action="store_true", help="skip the 1000-run study")
    args = parser.parse_args()
    print(f"cores {os.cpu_count()}, {load()}")
    with tempfile.TemporaryDirectory(prefix="bench_study_") as tmp:
        d = Path(tmp)
        spec = write_spec(d, args.runs)
        print(f"{args.runs} runs of case 2 (violent, smooth, pump gain +-20 %) per variant")
        print(f"  [{load()}]")
        plain, plain_cpu = plain_loop(spec)
        print(
            f"plain loop       {1 / plain:7.2f} runs/s   ({plain * 1e3:.1f} ms/run wall, "
            f"{plain_cpu * 1e3:.1f} ms CPU)  [{load()}]"
        )
        one, one_cpu, start1 = engine_run(spec, 1, d / "w1")
        print(
            f"engine 1 worker  {1 / one:7.2f} runs/s   ({one * 1e3:.1f} ms/run wall, "
            f"{one_cpu * 1e3:.1f} ms CPU; start-up {start1:.1f} s)  [{load()}]"
        )
        two, two_cpu, start2 = engine_run(spec, 2, d / "w2")
        print(
            f"engine 2 workers {1 / two:7.2f} runs/s   ({two * 1e3:.1f} ms/run wall, "
            f"{two_cpu * 1e3:.1f} ms CPU; start-up {start2:.1f} s)  [{load()}]"
        )
        plain2, plain2_cpu = plain_loop(spec)
        print(
            f"plain loop again {1 / plain2:7.2f} runs/s   ({plain2 * 1e3:.1f} ms/run wall, "
            f"{plain2_cpu * 1e3:.1f} ms CPU)  [{load()}]"
        )
        pair = plain_processes(spec, 2)
        print(
            f"plain loops in 2 processes, no Dask: {1 / pair:7.2f} runs/s: the machine's "
            f"own speed-up now {base_wall(plain, plain2) / pair:.2f}x  [{load()}]"
        )
        print(f"speed-up 1 -> 2 workers (wall): {one / two:.2f}x (target >= 1.7x)")
        # On a shared machine the wall-clock speed-up measures the other programs as much as the
        # engine; the CPU time per run says what 2 workers cost against 1 when both have cores.
        print(
            f"  CPU per run 1 -> 2 workers: {one_cpu * 1e3:.1f} -> {two_cpu * 1e3:.1f} ms: "
            f"with a free core per worker the speed-up would be {2 * one_cpu / two_cpu:.2f}x "
            "(an estimate from CPU time, not a wall-clock measurement)"
        )
        base, base_cpu = min(plain, plain2), min(plain_cpu, plain2_cpu)
        print(
            f"engine overhead per run, 1 worker against the faster plain loop: wall "
            f"{100 * (one / base - 1):+.1f} %, CPU (workers + client) "
            f"{100 * (one_cpu / base_cpu - 1):+.1f} % (target <= 10 %)"
        )
        if not args.no_thousand:
            spec1000 = write_spec(d, 1000)
            cli = Path(sys.executable).with_name("hydro-press-study")
            command = [str(cli), str(spec1000), "--out", str(d / "k"), "--no-progress"]
            print(f"1000 runs of case 2: {' '.join(command[:2])} ...  [{load()}]")
            t0 = time.perf_counter()
            done = subprocess.run(command, capture_output=True, text=True, check=False)
            wall = time.perf_counter() - t0
            print(done.stdout.strip())
            if done.returncode:
                print(done.stderr[-2000:])
            print(f"1000 runs, every output: {wall:.1f} s wall (target < 180 s)  [{load()}]")


if __name__ == "__main__":
    main()
