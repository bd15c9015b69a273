"""Speed of this tree against another revision, measured in one run on the same machine.

    python benchmarks/compare_revisions.py --base c531f49            # core and nodes, 3 rounds
    python benchmarks/compare_revisions.py --base main --rounds 5 --only core

The base revision is exported (``git archive``) into a temporary folder; each round runs the
base's and this tree's own benchmark scripts (``bench_core.py --no-compare``, ``bench_nodes.py
--only lockstep-1p`` and ``--only lockstep-3p``) one after the other, in alternating order
(ABBA), with ``PYTHONPATH`` pointing at the tree measured (its nodes too), so load that comes
and goes touches both alike.  Each metric prints the median over the rounds of each side and the
ratio head / base (above 1 is better for rates, below 1 for times).  Prints numbers; asserts
nothing.

Metrics: the default smooth governor's step (median and p99, Tp = 0.05 s), the offline case 2
with the default smooth governor (factor faster than real time), lockstep steps per second in
one process (EventsExecutor, /clock every 10 ms) and in three processes (EventsExecutor, best of
three runs).
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tarfile
import tempfile
from dataclasses import dataclass
from pathlib import Path

HEAD = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Metric:
    """A number printed by a benchmark script, found by ``pattern`` (group 1)."""

    name: str
    unit: str
    bench: str
    pattern: str
    higher_is_better: bool


BENCHES = {
    "core": ["benchmarks/bench_core.py", "--no-compare", "--repeat", "3"],
    "lockstep-1p": ["benchmarks/bench_nodes.py", "--only", "lockstep-1p"],
    "lockstep-3p": ["benchmarks/bench_nodes.py", "--only", "lockstep-3p"],
}
METRICS = (
    Metric(
        "governor step median (default, Tp 0.05 s)",
        "ms",
        "core",
        r"default, Tp = 0\.05 s: .*?median ([\d.]+) ms",
        False,
    ),
    Metric(
        "governor step p99 (default, Tp 0.05 s)",
        "ms",
        "core",
        r"default, Tp = 0\.05 s: .*?p99 ([\d.]+) ms",
        False,
    ),
    Metric(
        "offline case 2, default smooth",
        "x real time",
        "core",
        r"default smooth\s+wall [\d.]+ s =\s*([\d.]+)x real time",
        True,
    ),
    Metric(
        "offline case 2, paper smooth",
        "x real time",
        "core",
        r"paper\s+smooth\s+wall [\d.]+ s =\s*([\d.]+)x real time",
        True,
    ),
    Metric(
        "lockstep, 1 process (EventsExecutor)",
        "steps/s",
        "lockstep-1p",
        r"EventsExecutor, /clock every 10 ms:.*\(best (\d+)\)",
        True,
    ),
    Metric(
        "lockstep, 3 processes (EventsExecutor)",
        "steps/s",
        "lockstep-3p",
        r"EventsExecutor:.*\(best (\d+)\)",
        True,
    ),
)


def export(revision: str, into: Path) -> Path:
    """The tree of ``revision`` (of this repository) written under ``into``."""
    archive = into / "base.tar"
    subprocess.run(
        ["git", "-C", str(HEAD), "archive", "--format=tar", "-o", str(archive), revision],
        check=True,
    )
    tree = into / "base"
    with tarfile.open(archive) as tar:
        tar.extractall(tree, filter="data")
    return tree


def run_bench(tree: Path, bench: str) -> str:
    """The standard output of ``bench`` run from ``tree`` (its own package on the path)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(tree), env.get("PYTHONPATH")) if p)
    done = subprocess.run(
        [sys.executable, *BENCHES[bench]],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        tail = "\n".join(f"    {line}" for line in done.stderr.splitlines()[-15:])
        print(
            f"  warning: {bench} in {tree} ended with status {done.returncode}:\n{tail}",
            file=sys.stderr,
        )
    return done.stdout


def measure(output: str, metric: Metric) -> float | None:
    """The metric's value in a benchmark's output, None if it is not there."""
    found = re.search(metric.pattern, output)
    return float(found.group(1)) if found else None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="revision to compare against (git rev)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--only", choices=sorted(BENCHES), action="append")
    args = parser.parse_args(argv)
    benches = args.only or list(BENCHES)
    with tempfile.TemporaryDirectory(prefix="hydro_press_compare_") as scratch:
        trees = {"base": export(args.base, Path(scratch)), "head": HEAD}
        values: dict[tuple[str, str], list[float]] = {}
        for round_index in range(args.rounds):
            order = ["base", "head"] if round_index % 2 == 0 else ["head", "base"]
            for bench in benches:
                for side in order:
                    output = run_bench(trees[side], bench)
                    for metric in METRICS:
                        if metric.bench != bench:
                            continue
                        value = measure(output, metric)
                        if value is not None:
                            values.setdefault((metric.name, side), []).append(value)
            print(f"round {round_index + 1} of {args.rounds} done", file=sys.stderr, flush=True)
    print(f"base {args.base} against this tree; {args.rounds} round(s); medians over rounds")
    print(f"{'metric':<44} {'unit':<12} {'base':>10} {'head':>10} {'head/base':>10}")
    for metric in METRICS:
        if metric.bench not in benches:
            continue
        base = values.get((metric.name, "base"))
        head = values.get((metric.name, "head"))
        if not base or not head:
            print(f"{metric.name:<44} {metric.unit:<12} {'n/a':>10} {'n/a':>10}")
            continue
        b, h = statistics.median(base), statistics.median(head)
        ratio = h / b if b else float("nan")
        better = (
            "same"
            if abs(ratio - 1.0) < 0.02
            else "better"
            if (ratio > 1) == metric.higher_is_better
            else "worse"
        )
        print(
            f"{metric.name:<44} {metric.unit:<12} {b:>10.4g} {h:>10.4g} {ratio:>9.3f}x  "
            f"({better}; base {' '.join(f'{v:g}' for v in base)}; "
            f"head {' '.join(f'{v:g}' for v in head)})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
