"""``hydro-press-bound``: the fastest admissible transition for the actuator limits.

Examples
--------
::

    hydro-press-bound --case violent --json
    hydro-press-bound --profile my_profile.yaml --params my_press.yaml --plot bound.png
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from hydro_press_control.bound import BoundError, compute_bound
from hydro_press_control.cli.sim import load_parameter_sets
from hydro_press_control.metrics import MetricsError
from hydro_press_control.parameters import ParameterError
from hydro_press_control.profiles import ProfileError, builtin_profiles, load_profile


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    parser = argparse.ArgumentParser(
        prog="hydro-press-bound",
        description="The fastest admissible pressure transition for the pump and valve limits "
        "(24)-(25): a linear program (HiGHS) on the linearised nominal model, "
        "replayed on the full plant (docs/bound.md).",
    )
    source = parser.add_mutually_exclusive_group()
    source.add_argument(
        "--case",
        default="violent",
        help="built-in setpoint profile (mild, violent, ...; default: violent)",
    )
    source.add_argument("--profile", metavar="FILE", help="a setpoint profile YAML file")
    parser.add_argument(
        "--params",
        metavar="FILE",
        help="ROS parameters file overriding the defaults (sections press_plant, "
        "pressure_controller, reference_governor), as hydro-press-sim",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print the replay's metrics and the bound per transition as JSON",
    )
    parser.add_argument(
        "--plot", metavar="FILE.png", help="write pressure and both commands to a figure"
    )
    return parser


def format_report(name: str, result: dict[str, Any]) -> str:
    """Plain-text table: one row per transition, then the violations and the summary."""

    def num(value: Any, fmt: str) -> str:
        if value is None:  # as wide as a number would be
            width = fmt.split(".")[0]
            return "-".rjust(int(width) if width.isdigit() else 1)
        return format(value, fmt)

    header = (
        f"{'t s':>7} {'from':>6} {'to':>6} {'rise s':>7} {'settle s':>8} {'OS %':>5} "
        f"{'nom rise':>8} {'LPs':>4} {'solve s':>7}"
    )
    lines = [f"bound for {name}", header, "-" * len(header)]
    for tr in result["transitions"]:
        lines.append(
            f"{num(tr['t_s'], '7.3f')} {num(tr['from_bar'], '6.1f')} {num(tr['to_bar'], '6.1f')} "
            f"{num(tr['rise_time_s'], '7.4f')} {num(tr['settling_time_s'], '8.4f')} "
            f"{num(tr['overshoot_pct'], '5.2f')} {num(tr['nominal_rise_time_s'], '8.4f')} "
            f"{tr['lp_solves']:>4} {num(tr['solve_s'], '7.2f')}"
        )
    v = result["violations"]
    lines.append(
        "violations (replay): "
        + ", ".join(f"{k} {v[k]['count']}/{num(v[k]['max_ratio'], '.3f')}" for k in v)
    )
    s = result["summary"]
    lines.append(
        f"{s['transitions']} transition(s), max rise {num(s['max_rise_time_s'], '.4f')} "
        f"s, {s['unsettled']} unsettled, {s['lp_solves']} LPs, "
        f"{result['wall_s']:.2f} s wall"
    )
    lines.append(
        "rise 10-90 % and settling (2 % band) of the replay on the plant, from the "
        "setpoint change; nom rise: on the nominal model"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the command; returns the exit code."""
    profile = load_profile(args.profile) if args.profile else load_profile(args.case)
    plant, controller, governor = load_parameter_sets(args.params)
    bound = compute_bound(profile, plant, controller, governor)
    result = bound.to_dict()
    if args.plot:
        from hydro_press_control.plots import bound_figure, save_figure

        save_figure(
            bound_figure(
                bound.replay,
                bound.nominal_pressure,
                title=f"bound: {profile.name}: {profile.description}",
            ),
            args.plot,
        )
        print(f"wrote {args.plot}", file=sys.stderr)
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(format_report(profile.name, result))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hydro-press-bound``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return run(args)
    except (ParameterError, ProfileError, MetricsError, BoundError) as err:
        print(f"hydro-press-bound: error: {err}", file=sys.stderr)
        if "unknown profile" in str(err):
            print(f"built-in profiles: {', '.join(builtin_profiles())}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
