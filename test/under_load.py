"""Run a command (default: ``make test``) several times while CPU-burning processes run.

Usage::

    python test/under_load.py [--burners 2] [--runs 3] [-- COMMAND ...]
    make test-loaded                      # the same: 2 burners, 3 runs of `make test`

Each burner is a Python process spinning in a loop, one per core of a 2-core machine by
default, so that the tests and the nodes they start compete for the CPU as on a busy machine.
Nothing is installed and nothing but the Python standard library is needed.  The burners are
started before the first run and stopped (SIGTERM, then SIGKILL) when the last ends, also on
Ctrl-C.  Prints one line per run and a summary; exits 0 only if every run passed.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

_BURN = "while True:\n    pass\n"


def start_burners(count: int) -> list[subprocess.Popen[bytes]]:
    """``count`` CPU-burning child processes."""
    return [subprocess.Popen([sys.executable, "-c", _BURN]) for _ in range(count)]


def stop_burners(burners: list[subprocess.Popen[bytes]]) -> None:
    """Stop the burners (SIGTERM, then SIGKILL after 5 s)."""
    for burner in burners:
        if burner.poll() is None:
            burner.terminate()
    for burner in burners:
        try:
            burner.wait(timeout=5)
        except subprocess.TimeoutExpired:
            burner.kill()
            burner.wait()


def main(argv: list[str] | None = None) -> int:
    """Run the command ``--runs`` times under ``--burners`` burners; 0 if every run passed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--burners", type=int, default=2, help="CPU burners (default 2)")
    parser.add_argument("--runs", type=int, default=3, help="runs of the command (default 3)")
    parser.add_argument("command", nargs="*", help="command to run (default: make test)")
    args = parser.parse_args(argv)
    if args.burners < 0 or args.runs < 1:
        parser.error("--burners must be >= 0 and --runs >= 1")
    command = args.command or ["make", "test"]
    burners = start_burners(args.burners)
    results: list[tuple[int, float]] = []
    try:
        for run in range(1, args.runs + 1):
            load = os.getloadavg()[0]
            print(
                f"=== run {run}/{args.runs} with {args.burners} CPU burner(s), load average "
                f"{load:.1f}: {' '.join(command)}",
                flush=True,
            )
            start = time.monotonic()
            status = subprocess.call(command)
            results.append((status, time.monotonic() - start))
            print(
                f"=== run {run}/{args.runs}: {'passed' if status == 0 else 'FAILED'} "
                f"(status {status}) in {results[-1][1]:.0f} s",
                flush=True,
            )
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        stop_burners(burners)
    passed = sum(1 for status, _ in results if status == 0)
    print(f"=== {passed}/{len(results)} runs passed with {args.burners} CPU burner(s)")
    return 0 if passed == len(results) else 1


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(143))
    sys.exit(main())
