"""``hydro-press-demo``: the paper's case study through the real ROS 2 nodes, one OS process each.

For each run in turn (default: the package's default design with its smooth governor, then the
paper's design, ``config/paper.yaml``, with its smooth, nominal and low-pass governors) the demo
starts
``bag_recorder``, ``pressure_controller``, ``reference_governor``, ``pressure_profile`` and
``press_plant`` as separate processes, with the same executables, parameter files and
parameters as ``launch/press.launch.py`` (both follow :mod:`hydro_press_control.nodes.launch_plan`),
runs the profile (default: case 2, 10 -> 70 bar), records the run, stops the nodes, and finally
prints the analysis of the recordings as a comparison table and writes the paper's figures.

The children are isolated: DDS discovery stays on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and they share a ROS domain id the demo claims for
itself (a lock file per id, the scheme of the test suite), so neither other ROS systems nor a
parallel test run see them.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import IO, Any

from hydro_press_control import ros_domain
from hydro_press_control.cli.common import error, quiet_broken_pipe
from hydro_press_control.cli.table import Column, num, table_lines
from hydro_press_control.nodes.launch_plan import LOCKSTEP, NodeLaunch, press_nodes
from hydro_press_control.parameters import (
    GOVERNOR_MODES,
    PACKAGE_NAME,
    TIMING_MODES,
    ControllerParameters,
    ParameterError,
    config_dir,
)
from hydro_press_control.profiles import load_profile
from hydro_press_control.ros_domain import DomainClaimError, claim_domain

PROGRAM = "hydro-press-demo"
#: Python modules of the executables, for a source tree that is not installed.
MODULES = {
    name: f"hydro_press_control.nodes.{name}"
    for name in (
        "press_plant",
        "pressure_controller",
        "reference_governor",
        "pressure_profile",
        "bag_recorder",
    )
}


class DemoError(RuntimeError):
    """The demo cannot go on: a node failed, the run stalled, no domain was free."""


def say(text: str = "") -> None:
    """Tell the user what happens (flushed, so it interleaves well with the children)."""
    print(text, flush=True)


# ------------------------------------------------------------------ isolation


def isolated_environment(domain_id: int) -> dict[str, str]:
    """The children's environment: this one, with local discovery and the claimed domain."""
    env = ros_domain.isolated_environment(domain_id)
    env["PYTHONUNBUFFERED"] = "1"
    source_root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (source_root, env.get("PYTHONPATH")) if p)
    return env


def demo_domain(requested: str | None) -> tuple[int, IO[str] | None]:
    """The demo's ROS domain: ``ROS_DOMAIN_ID`` when set, else a free one it claims.

    A set ``ROS_DOMAIN_ID`` is used as it is (its lock is taken when free, so that test runs
    keep off it); the nodes then meet anything else on that domain, as the user asked.

    Raises
    ------
    DomainClaimError
        If ``ROS_DOMAIN_ID`` is not an integer in 0..232, or no domain is free.
    """
    if requested is None or not requested.strip():
        return claim_domain()
    try:
        domain_id = int(requested)
    except ValueError:
        domain_id = -1
    if not 0 <= domain_id <= 232:
        raise DomainClaimError(f"ROS_DOMAIN_ID={requested!r} is not a domain id (0..232)")
    return domain_id, ros_domain.try_lock(domain_id)


# ------------------------------------------------------------------ processes


def executable_command(name: str) -> list[str]:
    """How to run executable ``name``: the colcon install, the environment's script, or -m.

    Tried in order: ``<prefix>/lib/hydro_press_control/<name>`` from the ament index (colcon),
    ``<name>`` next to this Python (pip), ``<name>`` on ``PATH``, else ``python -m`` its module
    (a source tree that is not installed).
    """
    try:
        from ament_index_python.packages import get_package_prefix

        candidate = Path(get_package_prefix(PACKAGE_NAME)) / "lib" / PACKAGE_NAME / name
        if candidate.is_file():
            return [str(candidate)]
    except (ImportError, LookupError, ValueError, OSError):  # no ament index, not installed
        pass
    beside = Path(sys.executable).parent / name
    if beside.is_file():
        return [str(beside)]
    found = shutil.which(name)
    if found:
        return [found]
    return [sys.executable, "-m", MODULES[name]]


class NodeProcesses:
    """The nodes of one run as child processes, each logging to ``<log_dir>/<name>.log``.

    Parameters
    ----------
    env : dict
        The children's environment (see :func:`isolated_environment`).
    log_dir : Path
        Where each child's output goes.
    """

    def __init__(self, env: dict[str, str], log_dir: Path) -> None:
        self.env = env
        self.log_dir = log_dir
        self.children: dict[str, subprocess.Popen[bytes]] = {}
        self._logs: list[IO[bytes]] = []

    def start(self, node: NodeLaunch, extra: Sequence[str] = ()) -> subprocess.Popen[bytes]:
        """Start ``node`` (``executable --ros-args --params-file ... -p ...``).

        ``extra``: further arguments (the user's ``--ros-args ...``), after the node's own.
        """
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log = open(self.log_dir / f"{node.executable}.log", "wb")
        self._logs.append(log)
        command = executable_command(node.executable) + node.ros_arguments() + list(extra)
        child = subprocess.Popen(command, env=self.env, stdout=log, stderr=subprocess.STDOUT)
        self.children[node.executable] = child
        return child

    def check_alive(self) -> None:
        """Raise :class:`DemoError` naming a child that exited, with the end of its log."""
        for name, child in self.children.items():
            code = child.poll()
            if code is not None:
                raise DemoError(f"{name} exited with status {code}:\n{self.log_tail(name)}")

    def log_tail(self, name: str, lines: int = 15) -> str:
        """The last lines of a child's log."""
        path = self.log_dir / f"{name}.log"
        text = path.read_text(errors="replace") if path.exists() else ""
        return "\n".join("    " + line for line in text.splitlines()[-lines:])

    def stop(self, order: Sequence[str] | None = None, timeout_s: float = 10.0) -> dict[str, int]:
        """Stop the children (SIGINT, like Ctrl-C; then SIGTERM, SIGKILL); their exit codes.

        ``order``: names to stop first, one after the other (default: reverse start order).
        """
        names = list(order or ()) + [n for n in reversed(self.children) if n not in (order or ())]
        codes: dict[str, int] = {}
        for name in names:
            child = self.children.get(name)
            if child is None:
                continue
            if child.poll() is None:
                child.send_signal(signal.SIGINT)
                for sig in (signal.SIGTERM, signal.SIGKILL):
                    try:
                        child.wait(timeout=timeout_s)
                        break
                    except subprocess.TimeoutExpired:
                        child.send_signal(sig)
            codes[name] = child.wait()
        for log in self._logs:
            log.close()
        self._logs.clear()
        return codes


# ------------------------------------------------------------------ watching a run


class RunMonitor:
    """A small rclpy node of the demo: sees the graph and the commands of the running loop."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.node import Node
        from sensor_msgs.msg import JointState

        from hydro_press_control import topics
        from hydro_press_control.nodes import messages
        from hydro_press_control.nodes.qos import STATE_QOS
        from hydro_press_control.nodes.spinning import make_executor

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node("hydro_press_demo", context=self.context, enable_rosout=False)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self.last_command_ns: int | None = None
        self.first_command_s: float | None = None
        self.commands = 0

        def on_command(data: bytes) -> None:
            self.last_command_ns = messages.decode_command(data)[0]
            if self.first_command_s is None:
                self.first_command_s = time.monotonic()
            self.commands += 1

        self.node.create_subscription(
            JointState, topics.ACTUATOR_COMMAND, on_command, STATE_QOS, raw=True
        )

    def spin(self, seconds: float) -> None:
        """Process messages for ``seconds``."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(deadline - time.monotonic(), 0)))

    def subscribers(self, topic: str) -> int:
        """Subscriptions to ``topic`` in the graph."""
        return self.node.count_subscribers(topic)

    def publishers(self, topic: str) -> int:
        """Publishers of ``topic`` in the graph."""
        return self.node.count_publishers(topic)

    def reset(self) -> None:
        """Forget the previous run."""
        self.last_command_ns = None
        self.first_command_s = None
        self.commands = 0

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.node.destroy_node()
        self.executor.shutdown()
        self.context.try_shutdown()


def wait_for(
    condition: Any, monitor: RunMonitor, processes: NodeProcesses, timeout_s: float, what: str
) -> None:
    """Spin the monitor until ``condition()``; :class:`DemoError` on timeout or a dead child."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        processes.check_alive()
        if time.monotonic() > deadline:
            raise DemoError(f"timed out after {timeout_s:g} s waiting for {what}")
        monitor.spin(0.1)


#: The designs a run can use: the package's default (config/*.yaml) or the paper's.
DESIGNS = ("default", "paper")


def design_nodes(nodes: list[NodeLaunch], design: str) -> list[NodeLaunch]:
    """``nodes`` with the controller and the governor on ``design``'s parameter file."""
    if design == "default":
        return nodes
    paper = config_dir() / "paper.yaml"
    out = []
    for node in nodes:
        if node.executable == "pressure_controller":
            node = replace(node, params_file=paper)
        elif node.executable == "reference_governor":
            node = replace(
                node,
                params_file=paper,
                parameters={**node.parameters, "controller_parameters_file": str(paper)},
            )
        out.append(node)
    return out


def run_once(
    design: str,
    mode: str,
    args: argparse.Namespace,
    monitor: RunMonitor,
    env: dict[str, str],
    out: Path,
    duration: float,
) -> Path:
    """Run the nodes once with ``design`` and governor ``mode``; returns the bag."""
    bag = out / "bags" / f"{args.case}_{design}_{mode}"
    nodes = design_nodes(
        press_nodes(
            case=args.case,
            governor_mode=mode,
            timing=args.timing,
            stop_time=duration,
            recorder_output=bag,
        ),
        design,
    )
    processes = NodeProcesses(env, out / "logs" / f"{args.case}_{design}_{mode}")
    monitor.reset()
    lockstep = args.timing == LOCKSTEP
    try:
        *first, plant = nodes
        say(f"  starting {', '.join(n.executable for n in first)} ...")
        for node in first:
            processes.start(node, args.ros_args)
        wait_for(
            lambda: (
                monitor.subscribers("/pressure") >= 3
                and monitor.publishers("/pressure_setpoint") >= 1
                and monitor.subscribers("/actuator_command") >= 2
            ),
            monitor,
            processes,
            args.timeout,
            "the nodes to come up",
        )
        say(
            f"  starting press_plant ({args.timing}): the loop runs "
            + ("as fast as the machine allows" if lockstep else "on the wall clock")
        )
        started = time.monotonic()
        processes.start(plant, args.ros_args)
        stop_ns = round(duration * 1e9)
        if lockstep:
            next_report = time.monotonic() + 1.0
            reported = -1
            while monitor.last_command_ns is None or monitor.last_command_ns < stop_ns:
                processes.check_alive()
                if time.monotonic() - started > args.timeout:
                    raise DemoError(f"the {mode} run did not finish within {args.timeout:g} s")
                monitor.spin(0.1)
                if time.monotonic() >= next_report:
                    next_report += 1.0
                    if monitor.last_command_ns is None:
                        say(
                            "    waiting for the first command (the nodes load their "
                            "compiled kernels) ..."
                        )
                    elif monitor.last_command_ns != reported:
                        reported = monitor.last_command_ns
                        say(f"    t = {reported * 1e-9:5.2f} s of {duration:g} s")
        else:
            wait_for(
                lambda: monitor.commands > 0, monitor, processes, args.timeout, "the first command"
            )
            monitor.spin(duration + 0.2)
            processes.check_alive()
        finished = time.monotonic()
        wall = finished - started
        if lockstep and monitor.last_command_ns is not None:
            ts = ControllerParameters.default().Ts
            steps = round(monitor.last_command_ns * 1e-9 / ts) + 1  # stamps are k Ts
        else:
            steps = monitor.commands
        loop_s = finished - (monitor.first_command_s or started)
        say(
            f"  done: {duration:g} s simulated in {wall:.2f} s of wall time, start-up included; "
            f"{steps} steps, {steps / max(loop_s, 1e-9):.0f} steps/s once running"
        )
    finally:
        codes = processes.stop(
            order=[
                "press_plant",
                "pressure_profile",
                "reference_governor",
                "pressure_controller",
                "bag_recorder",
            ]
        )
    failed = {name: code for name, code in codes.items() if code != 0}
    if failed:
        say(f"  note: exit status {failed} (see {processes.log_dir})")
    if not bag.exists():
        raise DemoError(
            f"the recorder wrote no bag at {bag}:\n{processes.log_tail('bag_recorder')}"
        )
    return bag


# ------------------------------------------------------------------ analysis


def _count(key: str, ratio: bool = False) -> Callable[[Mapping[str, Any]], str]:
    def cell(r: Mapping[str, Any]) -> str:
        entry = r["violations"][key]
        if not ratio:
            return f"{entry['count']}"
        return f"{entry['count']} ({num(entry['max_ratio'], '.2f')}x)"

    return cell


#: The columns of :func:`comparison_table`, over a run's metrics with its ``label``.
DEMO_COLUMNS: tuple[Column[Mapping[str, Any]], ...] = (
    Column("run", 15, lambda r: r["label"], "<"),
    Column("rise [s]", 8, lambda r: num(r["rise_time_s"], ".3f")),
    Column("overshoot", 9, lambda r: num(r["overshoot_pct"], ".1f") + " %"),
    Column("IAE", 8, lambda r: num(r["iae_bar_s"], ".3f")),
    Column("u_alpha", 8, _count("u_alpha")),
    Column("du_alpha", 15, _count("du_alpha", ratio=True)),
    Column("u_v", 8, _count("u_v")),
    Column("du_v", 15, _count("du_v", ratio=True)),
    Column("plateaus", 8, lambda r: r["reference_intermediate_steps"]),
)


def comparison_table(results: list[dict[str, Any]]) -> str:
    """One line per run: tracking metrics and constraint violations."""
    lines = table_lines(DEMO_COLUMNS, results)
    lines.append("")
    lines.append(
        "run: design/governor (default: config/*.yaml, paper: config/paper.yaml); "
        "rise: 10-90 % of the largest step; IAE: integral of |pressure - setpoint| "
        "[bar s]; constraint columns: violating steps (worst value / limit); "
        "plateaus: intermediate steps of the revised reference"
    )
    return "\n".join(lines)


def analyse(bags: list[Path], figures: Path, labels: Sequence[str] | None = None) -> None:
    """Print the metrics of each bag, the comparison table, and write the figures."""
    from hydro_press_control.bag.errors import BagError
    from hydro_press_control.cli.analyze import analyze_bag, format_table
    from hydro_press_control.metrics import MetricsError
    from hydro_press_control.plots import write_figures

    runs, results, failed = [], [], []
    for i, bag in enumerate(bags):
        try:
            series, result = analyze_bag(str(bag), None, None)
        except (BagError, MetricsError) as err:
            print(f"{PROGRAM}: {bag}: cannot be analysed: {err}", file=sys.stderr)
            failed.append(bag)
            continue
        if labels is not None:
            series.label = result["label"] = labels[i]
        runs.append(series)
        results.append(result)
        say(format_table(result))
        say()
    if not runs:
        raise DemoError("no recording could be analysed (see above)")
    say(comparison_table(results))
    say()
    for path in write_figures(runs, figures):
        say(f"  wrote {path}")
    if failed:
        raise DemoError(f"{len(failed)} of {len(bags)} recording(s) could not be analysed")


# ------------------------------------------------------------------ command line


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    parser = argparse.ArgumentParser(
        prog=PROGRAM,
        description="Run the paper's case study through the ROS 2 nodes (one OS process each), "
        "once per governor mode; record, analyse and plot the runs.",
    )
    parser.add_argument(
        "--case",
        default="violent",
        help="setpoint profile: mild, violent, another built-in, or a YAML file "
        "(default: violent, the paper's case 2)",
    )
    parser.add_argument(
        "--modes",
        default="smooth",
        help="comma-separated governor modes of the package's default design, "
        "run in this order (default: smooth; '' for none)",
    )
    parser.add_argument(
        "--paper-modes",
        default="smooth,nominal,lowpass",
        help="then these governor modes of the paper's design "
        "(config/paper.yaml; default: smooth,nominal,lowpass; '' for none)",
    )
    parser.add_argument(
        "--timing",
        choices=TIMING_MODES.names,
        default=LOCKSTEP,
        help="lockstep (deterministic, as fast as possible) or realtime "
        "(wall clock); default: lockstep",
    )
    parser.add_argument(
        "--output",
        type=Path,
        default=None,
        help="folder for bags, logs and figures (default: "
        "out/demo_<date>-<time> in the working directory)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=180.0,
        help="give up on a run after this many seconds (default: 180)",
    )
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: unwinds like Ctrl-C, so every run's ``finally`` stops its nodes."""


def _terminated(signum: int, frame: Any) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second one must not cut the clean-up
    raise Terminated()


@quiet_broken_pipe
def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; return the exit status (143 after SIGTERM, 130 after Ctrl-C).

    Arguments from ``--ros-args`` on go to every node, after the demo's own.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index("--ros-args") :] if "--ros-args" in argv else []
    args = build_parser().parse_args(argv[: len(argv) - len(ros_args)])
    args.ros_args = ros_args
    runs = [
        (design, m.strip())
        for design, text in (("default", args.modes), ("paper", args.paper_modes))
        for m in text.split(",")
        if m.strip()
    ]
    modes = [mode for _, mode in runs]
    unknown = [m for m in modes if m not in GOVERNOR_MODES]
    if not modes or unknown:
        return error(
            PROGRAM,
            f"--modes: unknown mode(s) {', '.join(unknown) or '(none)'}; "
            f"choose from {', '.join(GOVERNOR_MODES)}",
        )
    try:
        profile = load_profile(args.case)
    except ParameterError as err:
        return error(PROGRAM, f"--case: {err}")
    out = (args.output or Path("out") / time.strftime("demo_%Y%m%d-%H%M%S")).resolve()
    if (out / "bags").exists() and any((out / "bags").iterdir()):
        return error(PROGRAM, f"{out / 'bags'} already holds recordings; choose another --output")
    out.mkdir(parents=True, exist_ok=True)

    try:
        domain_id, lock = demo_domain(os.environ.get("ROS_DOMAIN_ID"))
    except DomainClaimError as err:
        print(f"{PROGRAM}: error: {err}", file=sys.stderr)
        return 2 if "ROS_DOMAIN_ID" in str(err) else 1
    env = isolated_environment(domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # for the demo's own monitor
    say(
        f"{PROGRAM}: profile '{profile.name}' ({profile.description}), {profile.duration:g} s, "
        f"runs {', '.join(f'{d}/{m}' for d, m in runs)}, {args.timing} timing"
    )
    say(
        f"Each run starts the ROS 2 nodes as separate processes, as launch/press.launch.py "
        f"does, on ROS domain {domain_id} with discovery limited to this machine:"
    )
    say(
        "  bag_recorder (records every topic), pressure_controller (DOB controller), "
        "reference_governor, pressure_profile (the setpoint), then press_plant (the simulated "
        "press"
        + (
            ", which sets the pace: one step per command"
            if args.timing == LOCKSTEP
            else ", stepping on the wall clock"
        )
        + ")."
    )
    say(f"Outputs go to {out}")
    monitor = RunMonitor(domain_id)
    bags = []
    # SIGTERM (kill, a service manager) stops the nodes as Ctrl-C does: without this handler
    # Python would exit at once and leave the node processes running
    previous = signal.signal(signal.SIGTERM, _terminated)
    try:
        for i, (design, mode) in enumerate(runs, 1):
            say()
            say(f"[{i}/{len(runs)}] {design} design, governor mode '{mode}'")
            bags.append(run_once(design, mode, args, monitor, env, out, profile.duration))
        say()
        say("Analysis of the recordings (hydro-press-analyze reads the same bags):")
        say()
        analyse(bags, out / "figures", [f"{d}/{m}" for d, m in runs])
    except DemoError as err:
        print(f"{PROGRAM}: error: {err}", file=sys.stderr)
        return 1
    except Terminated:
        print(f"{PROGRAM}: terminated (SIGTERM); the nodes are stopped", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"{PROGRAM}: interrupted", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        monitor.close()
        if lock is not None:
            lock.close()
    say()
    say(f"Bags in {out / 'bags'}, logs in {out / 'logs'}, figures in {out / 'figures'}.")
    say(f"Again by hand: hydro-press-analyze {' '.join(str(b) for b in bags)} --plot DIR")
    return 0


if __name__ == "__main__":
    sys.exit(main())
