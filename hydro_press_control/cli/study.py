"""``hydro-press-study``: Monte Carlo runs and sweeps of the offline closed loop, on Dask.

Examples
--------
::

    hydro-press-study config/studies/quick.yaml --out study_out
    hydro-press-study my_study.yaml --out study_out --scheduler tcp://10.0.0.5:8786
    hydro-press-study my_study.yaml --out study_out --resume      # after Ctrl-C

The study file's shape: :mod:`hydro_press_control.study.spec`; the outputs:
docs/robustness_study.md.  Needs the ``study`` extra (``pip install hydro_press_control[study]``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hydro_press_control.cli.common import error, print_json
from hydro_press_control.parameters import ParameterError

#: Exit code after Ctrl-C (128 + SIGINT), as a shell reports it.
EXIT_INTERRUPTED = 130

INSTALL_HINT = "pip install hydro_press_control[study]"
PROGRAM = "hydro-press-study"


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    parser = argparse.ArgumentParser(
        prog=PROGRAM,
        description="Run a robustness study: many offline closed-loop runs over drawn presses, "
        "governors and profiles, on a Dask cluster; write the run table, "
        "summary.json, report.md, figures and the worst runs' parameter files.",
    )
    parser.add_argument("spec", metavar="SPEC.yaml", help="the study file")
    parser.add_argument(
        "--out", metavar="DIR", default=None, help="output directory (default: study_<spec name>)"
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="worker processes of the local cluster (default: one per core)",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="use the Dask cluster of this scheduler (tcp://HOST:PORT) instead "
        "of a local one; its workers need hydro_press_control installed",
    )
    parser.add_argument("--json", action="store_true", help="print summary.json to stdout")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the study in --out, skipping its finished runs",
    )
    add_max_runs_option(parser)
    parser.add_argument("--no-figures", action="store_true", help="write no figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def add_max_runs_option(parser: argparse.ArgumentParser) -> None:
    """``--max-runs N``: the most runs a study may have (its size is checked before it runs)."""
    from hydro_press_control.study.spec import DEFAULT_MAX_RUNS

    parser.add_argument(
        "--max-runs",
        type=int,
        default=DEFAULT_MAX_RUNS,
        metavar="N",
        help="refuse a study of more runs than N before anything runs "
        f"(default {DEFAULT_MAX_RUNS:,}; raise it on purpose for a larger study)",
    )


def max_runs_of(args: argparse.Namespace) -> int:
    """The ``--max-runs`` value, checked."""
    if args.max_runs < 1:
        raise ParameterError(f"--max-runs {args.max_runs}: need at least 1")
    return int(args.max_runs)


def _print_summary(summary: dict[str, Any], out: Path) -> None:
    print(f"{summary['runs']} runs, {summary['failed']} failed; results in {out}")
    for g in summary["groups"]:
        any_v = g["p_violation"]["any"]
        stall = g["p_stall"]
        text = "n/a" if stall["estimate"] is None else f"{stall['estimate']:.3f}"
        if any_v["estimate"] is None:
            viol = "-"
        else:
            low, high = any_v["ci95"]
            viol = f"{any_v['estimate']:.3f} [{low:.3f}, {high:.3f}]"
        print(
            f"  {g['governor']:<8} {g['profile']:<16} runs {g['runs']:>6}  failed "
            f"{g['failed']:>4}  P(violation) {viol}  P(stall) {text}"
        )
    print(f"report: {out / 'report.md'}")


def run(args: argparse.Namespace) -> int:
    """Run the command; returns the exit code."""
    from hydro_press_control.study.spec import load_spec

    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers {args.workers}: need at least 1")
    if args.workers is not None and args.scheduler is not None:
        raise ParameterError(
            "--workers sizes the local cluster; with --scheduler the cluster "
            "has its own workers: give one of them"
        )
    spec = load_spec(args.spec, max_runs=max_runs_of(args))
    try:
        from hydro_press_control.study import engine
        from hydro_press_control.study.outputs import write_outputs
    except ImportError as err:
        return error(PROGRAM, f"{err} (install with: {INSTALL_HINT})")
    out = Path(args.out) if args.out else Path(f"study_{spec.name}")
    try:
        stats = engine.compute(
            spec,
            out,
            workers=args.workers,
            scheduler=args.scheduler,
            resume=args.resume,
            progress=not args.no_progress and sys.stderr.isatty(),
        )
    except engine.StudyInterrupted as stop:
        print(
            f"\nhydro-press-study: {stop}; continue with: hydro-press-study {args.spec} "
            f"--out {out} --resume",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    except engine.StudyError as err:
        return error(PROGRAM, err)
    summary = write_outputs(spec, out, stats.to_dict(), figures=not args.no_figures)
    if args.json:
        print_json(summary)
    else:
        _print_summary(summary, out)
        if stats.runs_per_s:
            print(
                f"{stats.runs_done} runs in {stats.compute_s:.1f} s on {stats.workers} "
                f"worker(s): {stats.runs_per_s:.2f} runs/s (start-up {stats.startup_s:.1f} s)"
            )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hydro-press-study``."""
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except ParameterError as err:
        return error(PROGRAM, err)
    except KeyboardInterrupt:  # while writing the outputs: the runs are in the parts
        print(
            "\nhydro-press-study: interrupted; the finished runs are kept: rerun with "
            "--resume to write the outputs",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
