"""``hydro-press-sim``: the offline closed loop (no ROS), its metrics, plots and bags.

Examples
--------
::

    hydro-press-sim --case violent --governor smooth --json
    hydro-press-sim --case mild --governor all --plot mild.png
    hydro-press-sim --profile my_profile.yaml --params my_plant.yaml --bag runs/smooth
    hydro-press-sim --case violent --control-law pid_ff     # the saturated PID baseline
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from hydro_press_control.bag.errors import BagError
from hydro_press_control.cli.common import (
    add_params_option,
    add_profile_options,
    case_of,
    error,
    print_json,
    quiet_broken_pipe,
)

# re-exported: the tests and benchmarks load the parameter sets as hydro-press-sim does
from hydro_press_control.cli.common import load_parameter_sets as load_parameter_sets
from hydro_press_control.cli.table import Column, num, table_lines
from hydro_press_control.metrics import MetricsError
from hydro_press_control.parameters import (
    CONTROL_LAWS,
    GOVERNOR_MODES,
    ControllerParameters,
    GovernorParameters,
    ParameterError,
    config_dir,
)
from hydro_press_control.profiles import ProfileError
from hydro_press_control.series import RunSeries
from hydro_press_control.simulation import simulate

PROGRAM = "hydro-press-sim"


class ProgressBar:
    """A one-line progress bar on a terminal, shown only once a run takes more than a moment."""

    def __init__(self, label: str, stream: TextIO = sys.stderr, delay_s: float = 0.5) -> None:
        self.label = label
        self.stream = stream
        self.start = time.perf_counter()
        self.delay_s = delay_s
        self.shown = False

    def __call__(self, done: int, total: int) -> None:
        """Report ``done`` of ``total`` steps."""
        if not self.stream.isatty() or time.perf_counter() - self.start < self.delay_s:
            return
        width = 30
        filled = int(width * done / max(total, 1))
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] "
            f"{100 * done / max(total, 1):3.0f}%"
        )
        self.stream.flush()
        self.shown = True
        if done >= total:
            self.stream.write("\n")


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    parser = argparse.ArgumentParser(
        prog=PROGRAM,
        description="Run a closed-loop case study offline (plant, DOB controller, reference "
        "governor; no ROS) and print its metrics.",
    )
    add_profile_options(
        parser,
        "built-in setpoint profile: mild (10->30 bar), violent (10->70 bar) "
        "or another file in config/profiles (default: violent)",
    )
    parser.add_argument(
        "--governor",
        help=f"{', '.join(GOVERNOR_MODES)}, a comma-separated list, or 'all' (default: the "
        "parameters' reference_governor.mode: smooth, config/pid_ff.yaml's none)",
    )
    add_params_option(parser)
    parser.add_argument(
        "--control-law",
        help=f"pressure_controller.control_law over the parameters: {', '.join(CONTROL_LAWS)}; "
        "a law with a file config/<law>.yaml (pid_ff) also takes its governor mode from there "
        "unless --governor is given",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print the metrics as JSON: one object for one governor, an object "
        "keyed by governor mode for several",
    )
    parser.add_argument("--plot", metavar="FILE.png", help="write an overview figure")
    parser.add_argument(
        "--figures",
        metavar="DIR",
        help="write the paper's figures (tracking, reference, actuators, overview) into DIR",
    )
    parser.add_argument(
        "--bag",
        metavar="DIR",
        help="write each run as a rosbag2 bag (DIR, or DIR/<mode> for several)",
    )
    parser.add_argument(
        "--storage",
        choices=("mcap", "sqlite3"),
        default="mcap",
        help="bag storage format (default: mcap)",
    )
    parser.add_argument(
        "--bound",
        action="store_true",
        help="also compute the physical bound for the profile (as "
        "hydro-press-bound; seconds per step) for bound_ratio",
    )
    return parser


def with_control_law(
    law: str | None, controller: ControllerParameters, governor: GovernorParameters
) -> tuple[ControllerParameters, GovernorParameters]:
    """The sets with ``pressure_controller.control_law = law`` (None: as they are).

    The law's own file ``config/<law>.yaml`` (``pid_ff.yaml``: governor ``none``), if there is
    one, gives the governor's mode the law is run with.
    """
    if law is None:
        return controller, governor
    controller = controller.replace(control_law=law)
    own = config_dir() / f"{law}.yaml"
    if own.is_file():
        mode = GovernorParameters.from_file(own, base=governor).mode
        governor = governor.replace(mode=mode)
    return controller, governor


def _modes(text: str) -> list[str]:
    modes = list(GOVERNOR_MODES) if text == "all" else [m.strip() for m in text.split(",")]
    bad = [m for m in modes if m not in GOVERNOR_MODES]
    if bad or not modes:
        raise ParameterError(
            f"--governor {text!r}: unknown mode(s) {', '.join(bad)}; "
            f"use {', '.join(GOVERNOR_MODES)} or all"
        )
    if len(set(modes)) != len(modes):
        raise ParameterError(f"--governor {text!r} names a mode twice")
    return modes


def _bag_targets(bag: str | None, modes: list[str]) -> dict[str, Path]:
    """Where each run's bag goes; refuses existing ones before anything runs."""
    if bag is None:
        return {}
    targets = (
        {modes[0]: Path(bag)} if len(modes) == 1 else {mode: Path(bag) / mode for mode in modes}
    )
    existing = [str(p) for p in targets.values() if p.exists()]
    if existing:
        raise ParameterError(
            f"--bag: {', '.join(existing)} exists already; choose another "
            "directory (bags are never overwritten)"
        )
    return targets


def _metric(key: str, fmt: str) -> Callable[[Mapping[str, Any]], str]:
    return lambda m: num(m[key], fmt)


def _violation(key: str) -> Callable[[Mapping[str, Any]], str]:
    return lambda m: (
        f"{m['violations'][key]['count']}/{num(m['violations'][key]['max_ratio'], '.2f')}"
    )


def _governor_ms(m: Mapping[str, Any]) -> str:
    g = m.get("governor_step_ms") or {}
    if not g:
        return "-"
    return f"{num(g.get('median'), '.3f')}/{num(g.get('p99'), '.3f')}/{num(g.get('max'), '.2f')}"


#: The columns of :func:`format_table`, over a run's metrics with its ``label``.
SIM_COLUMNS: tuple[Column[Mapping[str, Any]], ...] = (
    Column("governor", 9, lambda m: m["label"], "<"),
    Column("rise s", 7, _metric("rise_time_s", "7.3f")),
    Column("settle s", 8, _metric("settling_time_s", "8.3f")),
    Column("OS %", 6, _metric("overshoot_pct", "6.2f")),
    Column("IAE bar s", 9, _metric("iae_bar_s", "9.3f")),
    Column("IAEref", 7, _metric("iae_reference_bar_s", "7.3f")),
    Column("SSE bar", 8, _metric("steady_state_error_bar", "8.3f")),
    Column("u_a", 9, _violation("u_alpha")),
    Column("du_a", 12, _violation("du_alpha")),
    Column("u_v", 9, _violation("u_v")),
    Column("du_v", 12, _violation("du_v")),
    Column("TV bar", 7, _metric("reference_total_variation_bar", "7.2f")),
    Column("plat", 4, lambda m: m["reference_intermediate_steps"]),
    Column("gov ms med/p99/max", 20, _governor_ms),
    Column("end err", 7, lambda m: num(m.get("plateau_end_error_max_bar"), "7.3f")),
    Column("valve kW", 8, lambda m: num((m.get("valve_power_loss") or {}).get("mean_kw"), "8.3f")),
    Column("bound x", 7, lambda m: num(m.get("bound_ratio"), "7.2f")),
)


def format_table(results: dict[str, dict[str, Any]]) -> str:
    """A plain-text comparison table of metrics keyed by run label."""
    rows = [{**m, "label": label} for label, m in results.items()]
    lines = table_lines(SIM_COLUMNS, rows)
    lines.append(
        "violations: steps over the limit / worst |value|/limit; plat: plateaus of "
        "the revised reference; times from the setpoint step; end err: worst |P1 - x_a| "
        "at a plateau's end [bar]; valve kW: mean throttling loss; bound x: rise over "
        "the bound's (--bound)"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the command; returns the exit code."""
    from hydro_press_control.metrics import compute_metrics

    profile, plant, controller, governor = case_of(args)
    try:
        controller, governor = with_control_law(args.control_law, controller, governor)
    except ParameterError as err:
        raise ParameterError(f"--control-law: {err}") from err
    modes = _modes(args.governor or governor.mode)
    bags = _bag_targets(args.bag, modes)
    bound = None
    if args.bound:
        from hydro_press_control.bound import BoundError, compute_bound

        try:
            bound = compute_bound(profile, plant, controller, governor).to_dict()
        except BoundError as err:
            raise ParameterError(f"--bound: {err}") from err
    runs: dict[str, RunSeries] = {}
    results: dict[str, dict[str, Any]] = {}
    for mode in modes:
        bar = ProgressBar(f"{profile.name} / {mode}")
        series = simulate(profile, plant, controller, governor, mode=mode, progress=bar)
        runs[mode] = series
        results[mode] = compute_metrics(series, wall_s=series.metadata["wall_s"], bound=bound)
        if mode in bags:
            from hydro_press_control.bag.run_writer import write_run_bag

            write_run_bag(series, bags[mode], storage=args.storage)
            print(f"wrote {bags[mode]}", file=sys.stderr)
    if args.plot or args.figures:
        from hydro_press_control.plots import save_overview, write_figures

        if args.plot:
            save_overview(
                list(runs.values()), args.plot, title=f"{profile.name}: {profile.description}"
            )
            print(f"wrote {args.plot}", file=sys.stderr)
        if args.figures:
            for path in write_figures(list(runs.values()), args.figures, prefix=f"{profile.name}_"):
                print(f"wrote {path}", file=sys.stderr)
    if args.json:
        payload = results[modes[0]] if len(modes) == 1 else results
        print_json(payload)
    else:
        print(f"case {profile.name}: {profile.description}")
        print(format_table(results))
        for mode in modes:
            m = results[mode]
            print(
                f"{mode}: {m['sim_s']:.2f} s simulated in {m['wall_s']:.3f} s wall "
                f"({m['sim_s'] / m['wall_s']:.3g}x real time)"
            )
        if bound is not None:
            print(
                f"bound: rise {bound['rise_time_s']:.4f} s (largest step, replay on the "
                f"plant; {bound['wall_s']:.2f} s to compute)"
            )
    return 0


@quiet_broken_pipe
def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hydro-press-sim``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return run(args)
    except (ParameterError, ProfileError, MetricsError, BagError) as err:
        return error(PROGRAM, err, profiles_hint=True)
    except MemoryError:
        return error(
            PROGRAM,
            "out of memory: the profile is too long to simulate offline with a full record; "
            "shorten it",
        )


if __name__ == "__main__":
    sys.exit(main())
