"""``hydro-press-identify``: the press model, with its uncertainty, from recordings.

Usage::

    hydro-press-identify BAG [BAG ...] --out DIR [--params FILE] [--json]
    hydro-press-identify --make-profile --band LOW HIGH --out FILE.yaml

Each BAG is a recording with the contract's ``pressure``, ``actuator_state`` and
``actuator_command`` topics (this package's recorder, ``ros2 bag record`` or
``hydro-press-sim --bag``; any press driver), ideally of the identification profile
(``config/profiles/identification.yaml``).  The method is in docs/identification.md.

DIR receives ``identified.json`` (per press_plant parameter: ``estimate``, ``ci95``,
``identifiable``), ``nominal.yaml`` (the pressure_controller and reference_governor sections
with the identified nominal model: ``hydro-press-sim --params``, the nodes' ``--params-file``),
``plant.yaml`` (a press_plant section: the identified press for simulation), ``study.yaml``
(a study of the identified uncertainty for ``hydro-press-study``) and ``report.md`` with its
figures.

``--params FILE``: its press_plant section is the base model (the fit's start and the values
not identified: mass, areas, rod pressure, supply, limits); its pressure_controller and
reference_governor sections the design that nominal.yaml keeps (default: the package's).

Exit status: 0 on success, 2 for bad arguments or a recording that identifies nothing (the
message names the reason: missing topics, no excitation, saturated throughout).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hydro_press_control.bag.errors import BagError
from hydro_press_control.cli.common import (
    error,
    load_parameter_sets,
    output_dir_problem,
    print_json,
    quiet_broken_pipe,
)
from hydro_press_control.identification import (
    NEEDED_TOPICS,
    IdentificationError,
    IdentificationOptions,
    IdentificationResult,
    identification_profile,
    identify,
    nominal_sections,
    plant_section,
    study_spec,
)
from hydro_press_control.parameters import ParameterError
from hydro_press_control.profiles import ProfileError
from hydro_press_control.ros_yaml import dump_parameter_file

PROGRAM = "hydro-press-identify"

#: The files ``--out DIR`` receives (figures besides).
OUTPUT_FILES = ("identified.json", "nominal.yaml", "plant.yaml", "study.yaml", "report.md")


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    defaults = IdentificationOptions()
    parser = argparse.ArgumentParser(
        prog=PROGRAM,
        description="Identify the press model (pump and valve flow gains, capacitance, "
        "leakage, load stiffness, actuator dynamics) with 95 %% intervals from rosbag2 "
        "recordings of the contract's topics; or write the identification profile for a band.",
    )
    parser.add_argument("bags", nargs="*", metavar="BAG", help="bag directory or storage file")
    parser.add_argument(
        "--out", metavar="DIR", help="output directory (with --make-profile: the profile file)"
    )
    parser.add_argument(
        "--params",
        metavar="FILE",
        help="ROS parameters file: press_plant = the base model, pressure_controller and "
        "reference_governor = the design nominal.yaml keeps (default: the package's)",
    )
    parser.add_argument(
        "--namespace", metavar="NS", help="namespace of the topics (default: found in the bag)"
    )
    parser.add_argument(
        "--validation-fraction",
        type=float,
        default=defaults.validation_fraction,
        metavar="F",
        help="share of each recording, at its end, kept out of the fit to validate "
        f"(default: {defaults.validation_fraction:g})",
    )
    parser.add_argument(
        "--window",
        type=float,
        default=defaults.window,
        metavar="S",
        help=f"length of the pressure fit's windows [s] (default: {defaults.window:g})",
    )
    parser.add_argument(
        "--validation-window",
        type=float,
        default=defaults.validation_window,
        metavar="S",
        help="length of the validation's open-loop windows [s] "
        f"(default: {defaults.validation_window:g})",
    )
    parser.add_argument(
        "--substeps",
        type=int,
        metavar="N",
        help="RK4 substeps per period of the simulated response (default: the base plant's)",
    )
    parser.add_argument("--json", action="store_true", help="print identified.json on stdout")
    parser.add_argument(
        "--make-profile",
        action="store_true",
        help="write the identification profile for --band to --out FILE.yaml instead",
    )
    parser.add_argument(
        "--band",
        nargs=2,
        type=float,
        metavar=("LOW", "HIGH"),
        help="with --make-profile: the pressure band [bar] every setpoint stays in",
    )
    return parser


def _progress(text: str) -> None:
    print(f"{PROGRAM}: {text}", file=sys.stderr, flush=True)


def make_profile(args: argparse.Namespace) -> int:
    """``--make-profile``: write the excitation for ``--band`` [bar] to ``--out``."""
    if args.band is None or args.out is None:
        return error(PROGRAM, "--make-profile needs --band LOW HIGH [bar] and --out FILE.yaml")
    _, _, governor = load_parameter_sets(args.params)
    low, high = (1e5 * v for v in args.band)
    profile = identification_profile(low, high, governor)
    path = Path(args.out)
    if path.suffix not in (".yaml", ".yml"):
        return error(PROGRAM, f"--out {path}: a profile file ends in .yaml")
    header = (
        f"# The identification excitation (hydro-press-identify --make-profile --band "
        f"{args.band[0]:g} {args.band[1]:g}); see docs/identification.md.\n"
    )
    path.write_text(header + _dump_yaml(profile.to_dict()), encoding="utf-8")
    print(f"wrote {path}", file=sys.stderr)
    return 0


def run(args: argparse.Namespace) -> int:
    """Identify from ``args.bags``; write DIR; return the exit code."""
    if args.make_profile:
        return make_profile(args)
    if not args.bags:
        return error(PROGRAM, "give one or more BAGs (or --make-profile)")
    if args.out is None:
        return error(PROGRAM, "--out DIR is required")
    problem = output_dir_problem(args.out, "--out")
    if problem:
        return error(PROGRAM, problem)
    base, controller, governor = load_parameter_sets(args.params)
    options = IdentificationOptions(
        window=args.window,
        validation_fraction=args.validation_fraction,
        validation_window=args.validation_window,
        substeps=args.substeps,
    )
    from hydro_press_control.bag.run_reader import read_run

    runs = []
    for bag in args.bags:
        _progress(f"reading {bag}")
        runs.append(read_run(bag, namespace=args.namespace, require=NEEDED_TOPICS))
    result = identify(runs, base, options, progress=_progress)
    out = Path(args.out)
    write_outputs(result, out, controller, governor)
    for name in OUTPUT_FILES:
        print(f"wrote {out / name}", file=sys.stderr)
    if args.json:
        print_json(result.to_dict())
    else:
        print(summary(result))
    return 0


def write_outputs(
    result: IdentificationResult,
    out: Path,
    controller: Any = None,
    governor: Any = None,
) -> None:
    """Write every file of ``--out`` into ``out``."""
    (out / "identified.json").write_text(
        json.dumps(result.to_dict(), indent=2) + "\n", encoding="utf-8"
    )
    head = "# Identified by hydro-press-identify from " + ", ".join(result.sources) + "\n"
    (out / "nominal.yaml").write_text(
        head
        + "# The nominal model of the controller and the governor (--params / --params-file).\n"
        + dump_parameter_file(nominal_sections(result, controller, governor)),
        encoding="utf-8",
    )
    (out / "plant.yaml").write_text(
        head
        + "# The identified press, for simulation (hydro-press-sim --params).\n"
        + dump_parameter_file(plant_section(result)),
        encoding="utf-8",
    )
    (out / "study.yaml").write_text(
        head
        + "# The identified uncertainty: hydro-press-study study.yaml --out DIR.\n"
        + _dump_yaml(study_spec(result)),
        encoding="utf-8",
    )
    write_report(result, out)


def _dump_yaml(data: Any) -> str:
    import yaml

    return str(yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100))


#: The figures of report.md.
FIGURES = ("fit.png", "validation.png", "intervals.png")


def write_figures(result: IdentificationResult, out: Path) -> list[Path]:
    """fit.png (pressure measured vs simulated, residuals), validation.png, intervals.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    written = []

    def pressure_figure(
        path: Path, traces: Any, label: str, error: str, title: str, base: Any = None
    ) -> None:
        """Measured vs simulated pressure, and their difference, into ``path``."""
        fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
        axes[0].plot(traces["t"], traces["measured"] / 1e5, lw=0.6, label="measured")
        axes[0].plot(traces["t"], traces["simulated"] / 1e5, lw=0.6, label=label)
        if base is not None:
            axes[0].plot(base["t"], base["simulated"] / 1e5, lw=0.6, ls="--", label="base model")
        axes[0].set_ylabel("P1 [bar]")
        axes[0].legend(loc="upper right", fontsize=8)
        axes[1].plot(traces["t"], (traces["simulated"] - traces["measured"]) / 1e5, lw=0.5)
        axes[1].set_ylabel(f"{error} [bar]")
        axes[1].set_xlabel("t [s]")
        fig.suptitle(title)
        fig.tight_layout()
        written.append(path)
        fig.savefig(path, dpi=90)
        plt.close(fig)

    pressure_figure(
        out / "fit.png",
        result.stages["pressure"].traces,
        "simulated (fit windows)",
        "residual",
        "pressure fit: measured vs simulated from the measured actuators",
    )
    if result.validation is not None and result.base_validation is not None:
        pressure_figure(
            out / "validation.png",
            result.validation.traces,
            "identified model",
            "error",
            "validation: the model from the recorded commands alone (part not fitted)",
            base=result.base_validation.traces,
        )

    names = [n for n, e in result.estimates.items() if e.estimate and e.base]
    fig, ax = plt.subplots(figsize=(8, 0.35 * len(names) + 1.2))
    for i, name in enumerate(names):
        e = result.estimates[name]
        lo, hi = (100.0 * (v / e.base - 1.0) for v in e.ci95)
        mid = 100.0 * (e.estimate / e.base - 1.0)
        color = "C0" if e.identifiable else "C3"
        ax.plot([lo, hi], [i, i], color=color, lw=3)
        ax.plot([mid], [i], "k|", ms=10)
    ax.axvline(0.0, color="grey", lw=0.8)
    ax.set_yticks(np.arange(len(names)), names, fontsize=8)
    ax.set_xlabel("estimate and 95 % interval, % from the base model (red: not identifiable)")
    fig.tight_layout()
    written.append(out / "intervals.png")
    fig.savefig(written[-1], dpi=90)
    plt.close(fig)
    return written


def write_report(result: IdentificationResult, out: Path) -> Path:
    """report.md (and its figures) in ``out``."""
    figures = write_figures(result, out)
    lines = [
        "# Identified press model",
        "",
        f"From {', '.join(result.sources)}; {result.wall_s:.1f} s to identify.  Method and "
        "assumptions: docs/identification.md.",
        "",
        "| parameter | estimate | 95 % interval | +- % | identifiable | base | interval |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, e in {**result.estimates, **result.combinations}.items():
        rel = 50.0 * (e.ci95[1] - e.ci95[0]) / abs(e.estimate) if e.estimate else math.inf
        lines.append(
            f"| {name} | {_value(e.estimate)} | [{_value(e.ci95[0])}, {_value(e.ci95[1])}] | "
            f"{rel:.2f} | {'yes' if e.identifiable else 'no'} | {_value(e.base)} | "
            f"{e.interval} |"
        )
    lines += ["", "## Validation", ""]
    if result.validation is not None and result.base_validation is not None:
        v, b = result.validation, result.base_validation
        lines += [
            f"The model run from the recorded commands alone, {v.windows} windows of "
            f"{v.window:g} s started from the measured state, over the part of the recording "
            "not used for fitting:",
            "",
            "| model | pressure rms [bar] | max error [bar] |",
            "|---|---|---|",
            f"| identified | {v.rms / 1e5:.4f} | {v.max / 1e5:.4f} |",
            f"| base | {b.rms / 1e5:.4f} | {b.max / 1e5:.4f} |",
            "",
            f"Pressure sensor noise (the fit's residual rms): {result.noise / 1e5:.4f} bar.",
        ]
    else:
        lines.append("No validation (validation fraction 0).")
    lines += ["", "## What the data do not identify", ""]
    lines += [f"- {s}" for s in result.statements] or ["- everything fitted is identifiable"]
    lines += ["", "## Fits", "", "| stage | residual rms | residuals | condition | evaluations |"]
    lines.append("|---|---|---|---|---|")
    for stage in result.stages.values():
        lines.append(
            f"| {stage.name} | {stage.residual_rms:.4g} | {stage.residuals} | "
            f"{stage.condition:.3g} | {stage.nfev} |"
        )
    lines += [""] + [f"![{p.stem}]({p.name})" for p in figures] + [""]
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def _value(value: float) -> str:
    return f"{value:.5g}" if math.isfinite(value) else "-"


def summary(result: IdentificationResult) -> str:
    """The table printed on stdout."""
    lines = [
        f"{'parameter':<26}{'estimate':>12}{'95 % low':>12}{'95 % high':>12}{'+-%':>7}  "
        "identifiable",
    ]
    for name, e in {**result.estimates, **result.combinations}.items():
        rel = 50.0 * (e.ci95[1] - e.ci95[0]) / abs(e.estimate) if e.estimate else math.inf
        lines.append(
            f"{name:<26}{_value(e.estimate):>12}{_value(e.ci95[0]):>12}{_value(e.ci95[1]):>12}"
            f"{rel:>7.2f}  {'yes' if e.identifiable else 'no'}"
        )
    if result.validation is not None and result.base_validation is not None:
        v, b = result.validation, result.base_validation
        lines.append(
            f"validation ({v.windows} windows of {v.window:g} s, commands only): pressure rms "
            f"{v.rms / 1e5:.4f} bar, max {v.max / 1e5:.4f} bar (base model: rms "
            f"{b.rms / 1e5:.4f} bar, max {b.max / 1e5:.4f} bar)"
        )
    lines.append(f"pressure noise {result.noise / 1e5:.4f} bar; {result.wall_s:.1f} s to identify")
    lines += [f"note: {s}" for s in result.statements]
    return "\n".join(lines)


@quiet_broken_pipe
def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hydro-press-identify``."""
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except (IdentificationError, ParameterError, ProfileError, BagError) as err:
        return error(PROGRAM, err)
    except OSError as err:
        return error(
            PROGRAM, f"cannot write {err.filename or 'an output file'}: {err.strerror or err}"
        )


if __name__ == "__main__":
    sys.exit(main())
