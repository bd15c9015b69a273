"""``hydro-press-tune``: the controller and governor design for an uncertain press.

Examples
--------
::

    hydro-press-tune identified/study.yaml --out tuned.yaml
    hydro-press-tune my_study.yaml --out tuned.yaml --trials 40 --workers 2
    hydro-press-tune my_study.yaml --out tuned.yaml --search pressure_controller.c1=10:100:log
    hydro-press-sim --case staircase --params tuned.yaml          # the tuned design

The search and its definitions: :mod:`hydro_press_control.study.tune`; the walk-through:
docs/commissioning.md.  Needs the ``study`` extra (Dask, Optuna).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hydro_press_control.cli.common import error, print_json
from hydro_press_control.cli.study import EXIT_INTERRUPTED, add_max_runs_option, max_runs_of
from hydro_press_control.cli.table import Column, num, table_lines
from hydro_press_control.parameters import ParameterError

PROGRAM = "hydro-press-tune"
INSTALL_HINT = "pip install hydro_press_control[study]"

#: Exit status when no design meets the constraints (nothing written).
EXIT_INFEASIBLE = 1


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    parser = argparse.ArgumentParser(
        prog=PROGRAM,
        description="Search the controller and governor parameters that minimise the rise "
        "time with no violation, overshoot <= 3 %% and no stall over a study's uncertainty "
        "(every corner of its box and presses drawn inside), on a Dask cluster with Optuna; "
        "write the tuned parameter file and print a before/after table.",
    )
    parser.add_argument("spec", metavar="SPEC.yaml", help="the study file (its 'tune' mapping too)")
    parser.add_argument(
        "--out", metavar="FILE", required=True, help="the tuned parameter file (ROS format)"
    )
    parser.add_argument("--trials", type=int, default=None, metavar="N", help="designs tried")
    parser.add_argument("--seed", type=int, default=None, help="seed of the search")
    parser.add_argument(
        "--samples", type=int, default=None, metavar="N", help="presses drawn inside the box"
    )
    parser.add_argument(
        "--no-corners", action="store_true", help="do not evaluate the box's corners"
    )
    parser.add_argument(
        "--objective", choices=("mean", "worst"), default=None, help="rise time over the presses"
    )
    parser.add_argument(
        "--overshoot-max", type=float, default=None, metavar="PCT", help="default 3 %%"
    )
    parser.add_argument(
        "--profile",
        action="append",
        default=[],
        metavar="NAME_OR_FILE",
        help="tune on this setpoint profile instead of the study's (a built-in name or a "
        "file; repeatable)",
    )
    parser.add_argument(
        "--search",
        action="append",
        default=[],
        metavar="KEY=LOW:HIGH[:log]",
        help="search KEY in [LOW, HIGH] (or fix it: KEY=VALUE); repeatable; KEY is "
        "pressure_controller.<name>, reference_governor.<name>, observer_bandwidth or "
        "governor_margin",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="worker processes of the local cluster (default: one per core)",
    )
    parser.add_argument(
        "--scheduler", metavar="ADDRESS", default=None, help="an existing Dask scheduler"
    )
    add_max_runs_option(parser)
    parser.add_argument("--json", action="store_true", help="print the search's summary as JSON")
    parser.add_argument("--quiet", action="store_true", help="no line per trial on stderr")
    return parser


def _row_cells(name: str, summary: Mapping[str, Any]) -> dict[str, Any]:
    return {"design": name, **summary}


#: The columns of the before/after table.
TABLE_COLUMNS: tuple[Column[Mapping[str, Any]], ...] = (
    Column("design", 7, lambda r: r["design"], "<"),
    Column("runs", 5, lambda r: r["runs"]),
    Column("failed", 6, lambda r: r["failed"]),
    Column("violating", 9, lambda r: r["violating_runs"]),
    Column("stalled", 7, lambda r: r["stalled_runs"]),
    Column("unreached", 9, lambda r: r["unreached_steps"]),
    Column("max OS %", 8, lambda r: num(r["max_overshoot_pct"], "8.2f")),
    Column("mean rise s", 11, lambda r: num(r["mean_rise_s"], "11.4f")),
    Column("worst rise s", 12, lambda r: num(r["worst_rise_s"], "12.4f")),
    Column("meets", 5, lambda r: "yes" if r["feasible"] else "no"),
)


def format_table(summary: Mapping[str, Any]) -> str:
    """The before/after table and the changed parameters."""
    rows = [_row_cells("before", summary["before"])]
    if summary["after"] is not None:
        rows.append(_row_cells("after", summary["after"]))
    lines = table_lines(TABLE_COLUMNS, rows)
    lines.append(
        f"over {summary['runs_per_design']} runs per design; rise 10-90 % per step, "
        f"meets: 0 violations, overshoot <= {summary['overshoot_max_pct']:g} %, no stall, "
        "every step reached"
    )
    if summary["after"] is not None:
        lines.append("")
        lines.append(f"{'parameter':<42} {'before':>12} {'after':>12}")
        before, after = summary["before"]["values"], summary["after"]["values"]
        for key, value in after.items():
            lines.append(f"{key:<42} {_value(before.get(key)):>12} {_value(value):>12}")
    return "\n".join(lines)


def _value(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def with_profiles(spec: Any, names: Sequence[str]) -> Any:
    """``spec`` with the profiles ``names`` (``--profile``: relative to the working directory)."""
    import dataclasses

    from hydro_press_control.study.spec import load_profiles

    profiles, sources = load_profiles(list(names), "--profile", Path.cwd())
    return dataclasses.replace(spec, profiles=profiles, profile_sources=sources)


def run(args: argparse.Namespace) -> int:
    """Run the command; returns the exit code."""
    from hydro_press_control.study.spec import load_spec

    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers {args.workers}: need at least 1")
    if args.workers is not None and args.scheduler is not None:
        raise ParameterError("--workers sizes the local cluster; give it or --scheduler")
    out = Path(args.out)
    if out.is_dir():
        raise ParameterError(f"--out {out}: is a directory; give a file name")
    if not out.parent.exists():
        raise ParameterError(f"--out {out}: the directory {out.parent} does not exist")
    max_runs = max_runs_of(args)
    spec = load_spec(args.spec, max_runs=max_runs)
    if args.profile:
        spec = with_profiles(spec, args.profile)
    try:
        from hydro_press_control.study import engine
        from hydro_press_control.study import tune as search
    except ImportError as err:
        return error(PROGRAM, f"{err} (install with: {INSTALL_HINT})")
    try:
        import optuna  # noqa: F401
    except ImportError as err:
        return error(PROGRAM, f"{err} (install with: {INSTALL_HINT})")
    overrides = {
        "trials": args.trials,
        "seed": args.seed,
        "samples": args.samples,
        "corners": False if args.no_corners else None,
        "objective": args.objective,
        "overshoot_max_pct": args.overshoot_max,
        "space": search.space_from_options(args.search),
    }
    settings = search.parse_settings(spec.raw.get("tune"), spec, overrides)
    per_design = search.check_tuning_size(spec, settings, max_runs)
    if not args.quiet:
        print(
            f"{PROGRAM}: {per_design} runs per design, {settings.trials} trials, "
            f"{len(settings.searched)} dimensions, seed {settings.seed}",
            file=sys.stderr,
        )
    try:
        with engine.Evaluator(spec, workers=args.workers, scheduler=args.scheduler) as ev:
            result = search.tune(
                spec,
                settings,
                ev.run,
                progress=None if args.quiet else search.print_progress(settings.objective),
            )
            workers = ev.workers
            worker_cpu_s = ev.worker_cpu_s()
            startup_s = ev.startup_s
    except engine.StudyError as err:
        return error(PROGRAM, err)
    except KeyboardInterrupt:
        print(f"\n{PROGRAM}: interrupted; nothing written", file=sys.stderr)
        return EXIT_INTERRUPTED
    summary = result.to_dict()
    summary["workers"] = workers
    summary["worker_cpu_s"] = worker_cpu_s
    summary["startup_s"] = startup_s
    if result.best is not None:
        out.write_text(search.parameter_file_text(result, spec), encoding="utf-8")
    if args.json:
        print_json(summary)
    else:
        print(format_table(summary))
        runs = sum(t["runs"] for t in summary["history"]) + summary["before"]["runs"]
        print(
            f"{len(result.trials)} trials ({summary['feasible_trials']} feasible), {runs} runs "
            f"in {result.wall_s:.1f} s on {workers} worker(s) (their CPU {worker_cpu_s:.1f} s; "
            f"cluster start {startup_s:.1f} s)"
        )
    if result.best is None:
        print(
            f"{PROGRAM}: no design met the constraints over the uncertainty; nothing written "
            "(more trials, a wider space, or a smaller uncertainty)",
            file=sys.stderr,
        )
        return EXIT_INFEASIBLE
    if not args.json:
        print(f"wrote {out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hydro-press-tune``."""
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except ParameterError as err:
        return error(PROGRAM, err)


if __name__ == "__main__":
    sys.exit(main())
