"""``hydro-press-bound``: the fastest admissible transition for the actuator limits.

Examples
--------
::

    hydro-press-bound --case violent --json
    hydro-press-bound --profile my_profile.yaml --params my_press.yaml --plot bound.png
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from typing import Any

from hydro_press_control.bound import BoundError, compute_bound
from hydro_press_control.cli.common import (
    add_params_option,
    add_profile_options,
    case_of,
    error,
    print_json,
)
from hydro_press_control.cli.table import Column, num, table_lines
from hydro_press_control.metrics import MetricsError
from hydro_press_control.parameters import ParameterError
from hydro_press_control.profiles import ProfileError

PROGRAM = "hydro-press-bound"


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface."""
    parser = argparse.ArgumentParser(
        prog=PROGRAM,
        description="The fastest admissible pressure transition for the pump and valve limits "
        "(24)-(25): a linear program (HiGHS) on the linearised nominal model, "
        "replayed on the full plant (a local optimum), with a true lower bound of the time "
        "to 90 % on the nominal model (docs/bound.md).",
    )
    add_profile_options(parser, "built-in setpoint profile (mild, violent, ...; default: violent)")
    add_params_option(parser, ", as hydro-press-sim")
    parser.add_argument(
        "--json",
        action="store_true",
        help="print the replay's metrics and the bound per transition as JSON",
    )
    parser.add_argument(
        "--plot", metavar="FILE.png", help="write pressure and both commands to a figure"
    )
    return parser


#: The columns of :func:`format_report`, over the transitions of a bound.
BOUND_COLUMNS: tuple[Column[Mapping[str, Any]], ...] = (
    Column("t s", 7, lambda tr: num(tr["t_s"], "7.3f")),
    Column("from", 6, lambda tr: num(tr["from_bar"], "6.1f")),
    Column("to", 6, lambda tr: num(tr["to_bar"], "6.1f")),
    Column("rise s", 7, lambda tr: num(tr["rise_time_s"], "7.4f")),
    Column("settle s", 8, lambda tr: num(tr["settling_time_s"], "8.4f")),
    Column("OS %", 5, lambda tr: num(tr["overshoot_pct"], "5.2f")),
    Column("nom rise", 8, lambda tr: num(tr["nominal_rise_time_s"], "8.4f")),
    Column("t90 s", 7, lambda tr: num(tr["t90_s"], "7.4f")),
    Column("t90 LB", 7, lambda tr: num(tr["t90_lower_bound_s"], "7.4f")),
    Column("LPs", 4, lambda tr: tr["lp_solves"]),
    Column("solve s", 7, lambda tr: num(tr["solve_s"], "7.2f")),
)


def format_report(name: str, result: dict[str, Any]) -> str:
    """Plain-text table: one row per transition, then the violations and the summary."""
    lines = [f"bound for {name}", *table_lines(BOUND_COLUMNS, result["transitions"])]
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
    lines.append(
        "the plan is a local optimum (sequential LP, each change on its own), not a proven "
        "bound; t90 LB: a true lower bound of the time to 90 % on the nominal model (no "
        "commands inside (24)-(25) get there sooner; docs/bound.md)"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the command; returns the exit code."""
    profile, plant, controller, governor = case_of(args)
    bound = compute_bound(profile, plant, controller, governor)
    result = bound.to_dict()
    if args.plot:
        from hydro_press_control.plots import bound_figure, profile_title, save_figure

        save_figure(
            bound_figure(
                bound.replay,
                bound.nominal_pressure,
                title=f"bound: {profile_title(profile.name, profile.description)}",
            ),
            args.plot,
        )
        print(f"wrote {args.plot}", file=sys.stderr)
    if args.json:
        print_json(result)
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
        return error(PROGRAM, err, profiles_hint=True)


if __name__ == "__main__":
    sys.exit(main())
