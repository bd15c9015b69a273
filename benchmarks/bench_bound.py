"""Speed of the physical bound (``hydro-press-bound``): wall and CPU time per case, LPs solved.

Run: ``.venv/bin/python benchmarks/bench_bound.py [CASE ...]`` (default: mild violent).  Prints,
per case, the wall and process (CPU) time of :func:`compute_bound`, the LPs and their share, and
the rise time found, so that a change of the search or the solver shows in one run.
"""

from __future__ import annotations

import sys
import time

import scipy.optimize

import hydro_press_control.bound as bound
from hydro_press_control.profiles import load_profile


def main(cases: list[str]) -> None:
    """Time :func:`bound.compute_bound` on each case."""
    lp_cpu = [0.0]
    original = scipy.optimize.linprog

    def timed(*args, **kwargs):
        start = time.process_time()
        try:
            return original(*args, **kwargs)
        finally:
            lp_cpu[0] += time.process_time() - start

    bound.linprog = timed
    bound.compute_bound(load_profile("mild"))  # compile the kernels, load scipy
    print(f"{'case':<12} {'wall s':>7} {'cpu s':>7} {'LPs':>4} {'LP cpu s':>8} {'rise s':>7}")
    for case in cases:
        lp_cpu[0] = 0.0
        wall, cpu = time.perf_counter(), time.process_time()
        result = bound.compute_bound(load_profile(case)).to_dict()
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        print(
            f"{case:<12} {wall:7.2f} {cpu:7.2f} {result['summary']['lp_solves']:>4} "
            f"{lp_cpu[0]:8.2f} {result['rise_time_s']:7.4f}"
        )


if __name__ == "__main__":
    main(sys.argv[1:] or ["mild", "violent"])
