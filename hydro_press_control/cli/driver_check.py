"""``hydro-press-driver-check``: a live press driver against ``docs/driver_contract.md``.

Run it in the driver's namespace, with the driver up and *no controller* (the tool commands
the actuators itself)::

    hydro-press-driver-check --namespace /press1

It stands where the controller stands: it answers each sample with a command stamped with the
sample's stamp, and runs, with deadlines on the steady clock,

1. *listen* (``--duration``): the safe command (0, 0) to every sample; rate and jitter, paired
   stamps, monotonic stamps, system clock and latency;
2. *swashplate step*: u_alpha ramped at the rate limit to ``--alpha-step`` [rad] until the
   pressure rose by ``--rise`` [bar]: the swashplate's sign and units, the pressure's sign,
   the piston's sign;
3. *valve step*: u_v = ``--valve-step`` [V] until the pressure rose again: the spool's sign and
   units (metres, ``valve_position_gain`` m/V), the valve's pressure sign;
4. *newest command*: the safe command to every 4th sample, to the others one stamped 50 ms
   (or 10 Ts) older asking for u_alpha = ``--alpha-step``: the swashplate must not follow
   the older ones;
5. *command timeout*: u_v = -``--valve-step`` (venting: the pressure falls slowly), then no
   command at all: the spool must be back at centre within ``--command-timeout`` + 100 ms
   (the spool's own response, the transport and a loaded machine's scheduling);
6. the safe command again until the end.

The excitation stays inside the controller's limits (24)-(25) (``config/controller.yaml``); the
pressure may rise by at most ``--max-rise`` bar over its start (then the safe command at once,
and the step's checks fail).  A table of MUST / SHOULD results goes to stdout; the exit status
is 1 if a MUST failed, 2 for a usage error (a bad option, another publisher on
``actuator_command``), else 0.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from hydro_press_control import conformance, topics
from hydro_press_control import qos as topics_qos
from hydro_press_control.cli.common import USAGE_ERROR, error
from hydro_press_control.conformance import CheckResult, StepResponse
from hydro_press_control.parameters import ControllerParameters

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.executors import Executor
    from rclpy.node import Node

PROGRAM = "hydro-press-driver-check"
#: The allowance [s] for the spool's own response after the driver's command timeout.
SPOOL_SETTLE_S = 0.1
#: History depth of the tool's sample subscriptions (10 s at 1 kHz, as the recorder's).
SAMPLE_DEPTH = 10000
#: How much older [s] the stamps of the older commands are than the newest one.
OLDER_BY_S = 0.05
#: Share of a step at which an actuator has visibly followed it.
RESPONSE = conformance.RESPONSE_SHARE

#: A phase's command for a sample: ``policy(sample)`` -> (u_alpha, u_v), or None (send nothing).
Policy = Callable[["Sample"], "tuple[float, float] | None"]


@dataclass(frozen=True)
class Sample:
    """One pressure message with the latest actuator state (paired by arrival, not stamp)."""

    stamp: int  #: the pressure's stamp [ns]
    arrival: int  #: system time at arrival [ns]
    monotonic: float  #: steady time at arrival [s]
    pressure: float  #: [Pa]
    piston: float  #: piston position [m]
    swashplate: float  #: swashplate angle [rad]
    spool: float  #: spool position [m]


@dataclass
class Options:
    """What the checks run with (see :func:`build_parser`)."""

    namespace: str = ""
    duration: float = 1.0
    wait: float = 10.0
    ts: float = 1e-3
    command_timeout: float = 0.1
    alpha_step: float = 0.005
    valve_step: float = 0.5
    rise: float = 1.0  # bar
    max_rise: float = 10.0  # bar
    limits: ControllerParameters = field(default_factory=ControllerParameters.default)


class _Ramp:
    """A command approached at the controller's rate limits from the last one sent."""

    def __init__(self, limits: ControllerParameters) -> None:
        self.limits = limits
        self.u = (0.0, 0.0)
        self._at: float | None = None

    def toward(self, now_s: float, u_alpha: float, u_v: float) -> tuple[float, float]:
        dt = 0.0 if self._at is None else max(now_s - self._at, 0.0)
        self._at = now_s
        p = self.limits
        a = _clamp(u_alpha - self.u[0], p.du_alpha_min * dt, p.du_alpha_max * dt) + self.u[0]
        v = _clamp(u_v - self.u[1], p.du_v_min * dt, p.du_v_max * dt) + self.u[1]
        self.u = (_clamp(a, p.u_alpha_min, p.u_alpha_max), _clamp(v, p.u_v_min, p.u_v_max))
        return self.u

    def reset(self, now_s: float | None = None) -> None:
        self.u, self._at = (0.0, 0.0), now_s


def _clamp(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


class DriverProbe:
    """The tool's node and its recording (created on an initialised rclpy ``context``).

    Parameters
    ----------
    context : Context
        The rclpy context.
    options : Options
        What to run.
    """

    def __init__(self, context: Context, options: Options) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from sensor_msgs.msg import FluidPressure, JointState

        from hydro_press_control.nodes.qos import DIAGNOSTICS_QOS, STATE_PUB_QOS, profile

        self.options = options
        self.node = Node("driver_check", namespace=options.namespace or "/", context=context)
        # reliable as the controller's, and deep: every sample even when the tool lags
        deep = profile(topics_qos.QosSpec(depth=SAMPLE_DEPTH))
        self.samples: list[Sample] = []
        self.pressure_stamps: list[int] = []
        self.joint_stamps: list[int] = []
        self.plant_status = 0
        self.diagnostics = 0
        self._joints: tuple[float, float, float] | None = None
        self.policy: Policy = lambda _s: (0.0, 0.0)
        self.sent = 0
        self.last_command = (0.0, 0.0)
        self.node.create_subscription(
            FluidPressure, topics.PRESSURE, self._on_pressure, deep, raw=True
        )
        self.node.create_subscription(
            JointState, topics.ACTUATOR_STATE, self._on_joints, deep, raw=True
        )
        self.node.create_subscription(
            JointState, topics.PLANT_STATUS, self._on_status, deep, raw=True
        )
        self.node.create_subscription(
            DiagnosticArray, "/diagnostics", self._on_diagnostics, DIAGNOSTICS_QOS
        )
        self.command_pub = self.node.create_publisher(
            JointState, topics.ACTUATOR_COMMAND, STATE_PUB_QOS
        )

    # ------------------------------------------------------------------ callbacks

    def _on_joints(self, data: bytes) -> None:
        from hydro_press_control.nodes import messages

        try:
            stamp, position, _velocity = messages.decode_actuator_state(data)
        except messages.MessageError:
            return
        self.joint_stamps.append(stamp)
        self._joints = (position[0], position[1], position[2])

    def _on_pressure(self, data: bytes) -> None:
        from hydro_press_control.nodes import messages

        arrival, now = time.time_ns(), time.monotonic()
        try:
            stamp, pressure = messages.decode_pressure(data)
        except messages.MessageError:
            return
        self.pressure_stamps.append(stamp)
        if self._joints is None:
            return
        sample = Sample(stamp, arrival, now, pressure, *self._joints)
        self.samples.append(sample)
        command = self.policy(sample)
        if command is not None:
            self.send(stamp, *command)

    def _on_status(self, _data: bytes) -> None:
        self.plant_status += 1

    def _on_diagnostics(self, msg: Any) -> None:
        own = self.node.get_fully_qualified_name().lstrip("/")
        if any(not s.name.startswith(own) for s in msg.status):
            self.diagnostics += 1

    def send(self, stamp: int, u_alpha: float, u_v: float) -> None:
        """Publish a command stamped ``stamp``."""
        from hydro_press_control.nodes import messages

        self.command_pub.publish(messages.encode_command(stamp, u_alpha, u_v))
        self.sent += 1
        self.last_command = (u_alpha, u_v)

    def destroy(self) -> None:
        """Destroy the node."""
        self.node.destroy_node()


class Checker:
    """Runs the phases of the module docstring with an executor and judges the recording."""

    def __init__(self, probe: DriverProbe, executor: Executor) -> None:
        self.probe = probe
        self.executor = executor
        self.o = probe.options
        self.results: list[CheckResult] = []

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Spin until ``done()`` or ``timeout_s`` [s] of steady time passed."""
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)
        return done()

    def _latest(self) -> Sample | None:
        return self.probe.samples[-1] if self.probe.samples else None

    def _since(self, index: int) -> list[Sample]:
        return self.probe.samples[index:]

    # ------------------------------------------------------------------ phases

    def discover(self) -> bool:
        """Wait for the driver's samples (``--wait``)."""
        return self.spin_until(lambda: len(self.probe.samples) >= 3, self.o.wait)

    def listen(self) -> None:
        """Phase 1: the safe command to every sample, then rate, pairing, clock."""
        probe = self.probe
        probe.policy = lambda _s: (0.0, 0.0)
        start = len(probe.samples)
        p0, j0 = len(probe.pressure_stamps), len(probe.joint_stamps)
        self.spin_until(lambda: False, self.o.duration)
        samples = self._since(start)
        pressure = probe.pressure_stamps[p0:]
        joints = probe.joint_stamps[j0:]
        self.results += conformance.check_rate(pressure, self.o.ts)
        self.results.append(conformance.check_pairing(pressure, joints, self.o.ts))
        self.results.append(conformance.check_monotonic("pressure", pressure))
        self.results.append(conformance.check_monotonic("actuator_state", joints))
        self.results += conformance.check_clock(
            [s.stamp for s in samples], [s.arrival for s in samples], self.o.ts
        )

    def _step(
        self, target: tuple[float, float], position: Callable[[Sample], float], hold_s: float
    ) -> StepResponse | None:
        """Ramp to ``target`` and hold until the pressure rose by ``--rise`` (or ``hold_s``)."""
        probe = self.probe
        before = self._latest()
        if before is None:
            return None
        ceiling = self._start_pressure + self.o.max_rise * 1e5
        ramp = _Ramp(self.o.limits)
        ramp.reset(time.monotonic())
        over = [False]

        def policy(sample: Sample) -> tuple[float, float]:
            if sample.pressure > ceiling:
                over[0] = True
            if over[0]:
                return (0.0, 0.0)
            return ramp.toward(sample.monotonic, *target)

        probe.policy = policy
        self.spin_until(
            lambda: over[0] or probe.samples[-1].pressure - before.pressure >= self.o.rise * 1e5,
            hold_s,
        )
        after = self._latest()
        assert after is not None
        command = target[0] if target[0] else target[1]
        self._safe(0.05)
        return StepResponse(
            command,
            position(before),
            position(after),
            before.pressure,
            after.pressure,
            before.piston,
            after.piston,
        )

    def _safe(self, duration_s: float) -> None:
        """The safe command to every sample for ``duration_s``, approached at the rate limits."""
        ramp = _Ramp(self.o.limits)
        ramp.reset(time.monotonic())
        ramp.u = self.probe.last_command
        self.probe.policy = lambda s: ramp.toward(s.monotonic, 0.0, 0.0)
        self.spin_until(lambda: False, duration_s)

    def excite(self) -> None:
        """Phases 2 and 3: a small swashplate step, then a small valve step."""
        latest = self._latest()
        self._start_pressure = latest.pressure if latest else 0.0
        min_rise = 0.5 * self.o.rise * 1e5
        swash = self._step((self.o.alpha_step, 0.0), lambda s: s.swashplate, 1.0)
        self.results += conformance.check_swashplate_step(swash, min_rise)
        self._safe(0.3)  # the swashplate back at zero before the valve moves
        valve = self._step((0.0, self.o.valve_step), lambda s: s.spool, 0.5)
        self.results += conformance.check_valve_step(
            valve, self.o.limits.valve_position_gain, min_rise
        )
        self._safe(0.1)

    def newest_only(self) -> None:
        """Phase 4: the safe command to every 4th sample, to the others an older step command.

        One command per sample, so that a driver's keep-last-1 subscription sees each (two
        at once would leave it only the second); the older ones are stamped before the last
        safe one (by 50 ms, or 10 Ts if longer).
        """
        probe = self.probe
        older = round(max(OLDER_BY_S, 10 * self.o.ts) * 1e9)
        step = self.o.alpha_step
        turn = [0]

        ceiling = self._start_pressure + self.o.max_rise * 1e5
        followed = [False]  # the swashplate followed the older commands: enough seen

        def policy(sample: Sample) -> tuple[float, float] | None:
            turn[0] += 1
            followed[0] = followed[0] or sample.swashplate >= RESPONSE * step
            if turn[0] % 4 == 1 or followed[0] or sample.pressure > ceiling:
                return (0.0, 0.0)
            probe.send(sample.stamp - older, step, 0.0)
            return None

        probe.policy = policy
        start = len(probe.samples)
        self.spin_until(lambda: followed[0], 0.5)
        self.results.append(
            conformance.check_newest_only(step, [s.swashplate for s in self._since(start)])
        )
        self._safe(0.1)

    def command_timeout(self) -> None:
        """Phase 5: the spool held open to tank, then no command: the safe state must come."""
        probe = self.probe
        ramp = _Ramp(self.o.limits)
        ramp.reset(time.monotonic())
        target = -self.o.valve_step
        held_gain = self.o.limits.valve_position_gain * target
        probe.policy = lambda s: ramp.toward(s.monotonic, 0.0, target)
        self.spin_until(
            lambda: bool(probe.samples) and probe.samples[-1].spool <= 0.8 * held_gain, 0.5
        )
        latest = self._latest()
        held = latest.spool if latest else 0.0
        probe.policy = lambda _s: None
        stopped = time.monotonic()
        start = len(probe.samples)
        floor = (latest.pressure if latest else 0.0) - self.o.max_rise * 1e5
        limit = self.o.command_timeout + SPOOL_SETTLE_S

        def done() -> bool:
            last = self._latest()
            return last is not None and (
                last.pressure < floor or time.monotonic() - stopped > limit + 0.1
            )

        self.spin_until(done, limit + 0.1)
        samples = self._since(start)
        self.results.append(
            conformance.check_command_timeout(
                held,
                [s.monotonic - stopped for s in samples],
                [s.spool for s in samples],
                self.o.command_timeout,
                SPOOL_SETTLE_S,
            )
        )
        self._safe(0.1)

    def run(self) -> list[CheckResult]:
        """Every phase; the results in the contract's order."""
        if not self.discover():
            return [
                CheckResult(
                    "samples",
                    conformance.MUST,
                    False,
                    f"no pressure with actuator_state within {self.o.wait:g} s in "
                    f"{self.probe.node.get_namespace()}",
                )
            ]
        self.listen()
        self.excite()
        self.newest_only()
        self.command_timeout()
        self.results.append(
            conformance.check_reports(self.probe.plant_status, self.probe.diagnostics)
        )
        return self.results


def check_driver(
    context: Context, options: Options, extra_nodes: Sequence[Node] = ()
) -> list[CheckResult]:
    """Run the checks against the driver in ``options.namespace`` (``extra_nodes``: spun too).

    Raises
    ------
    ValueError
        If another node publishes on ``actuator_command`` (stop the controller first).
    """
    from hydro_press_control.nodes.spinning import make_executor

    probe = DriverProbe(context, options)
    executor = make_executor(context)
    nodes = [probe.node, *extra_nodes]
    for node in nodes:
        executor.add_node(node)
    try:
        checker = Checker(probe, executor)
        checker.spin_until(lambda: False, 0.2)  # discovery of the other publishers
        others = probe.node.count_publishers(probe.command_pub.topic_name) - 1
        if others > 0:
            raise ValueError(
                f"{others} other publisher(s) on {probe.command_pub.topic_name}: stop the "
                "controller (the check commands the actuators itself)"
            )
        return checker.run()
    finally:
        for node in nodes:
            executor.remove_node(node)
        probe.destroy()
        executor.shutdown()


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    d = Options()
    p = argparse.ArgumentParser(
        prog=PROGRAM,
        description="Check a live press driver against docs/driver_contract.md (no controller "
        "may run: the check commands small, limit-respecting steps itself).",
    )
    p.add_argument("--namespace", default="", help="the driver's namespace (e.g. /press1)")
    p.add_argument("--duration", type=float, default=d.duration, help="listening time [s]")
    p.add_argument("--wait", type=float, default=d.wait, help="wait for the driver [s]")
    p.add_argument(
        "--ts",
        type=float,
        default=None,
        help="the sample period the driver declares [s] (default: the controller's Ts of "
        "config/controller.yaml)",
    )
    p.add_argument(
        "--command-timeout",
        type=float,
        default=d.command_timeout,
        help="the largest command timeout the contract allows [s]",
    )
    p.add_argument("--alpha-step", type=float, default=d.alpha_step, help="u_alpha step [rad]")
    p.add_argument("--valve-step", type=float, default=d.valve_step, help="u_v step [V]")
    p.add_argument("--rise", type=float, default=d.rise, help="pressure rise per step [bar]")
    p.add_argument("--max-rise", type=float, default=d.max_rise, help="largest pressure rise [bar]")
    return p


def options_from(args: argparse.Namespace) -> Options:
    """Validated :class:`Options`; raises ValueError naming a bad option."""
    limits = ControllerParameters.default()
    ts = limits.Ts if args.ts is None else args.ts
    if not (math.isfinite(ts) and 1e-5 <= ts <= 1.0):
        raise ValueError(f"--ts {ts:g} s must be in [1e-05, 1]")
    for name in ("duration", "wait", "command_timeout", "rise", "max_rise"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"--{name.replace('_', '-')} {value:g} must be positive")
    if not 0.0 < args.alpha_step <= limits.u_alpha_max:
        raise ValueError(
            f"--alpha-step {args.alpha_step:g} rad must be in (0, u_alpha_max = "
            f"{limits.u_alpha_max:g}]"
        )
    if not 0.0 < args.valve_step <= min(limits.u_v_max, -limits.u_v_min):
        raise ValueError(f"--valve-step {args.valve_step:g} V must be in (0, {limits.u_v_max:g}]")
    if args.rise >= args.max_rise:
        raise ValueError(f"--rise {args.rise:g} bar must be below --max-rise {args.max_rise:g}")
    return Options(
        namespace=args.namespace,
        duration=args.duration,
        wait=args.wait,
        ts=ts,
        command_timeout=args.command_timeout,
        alpha_step=args.alpha_step,
        valve_step=args.valve_step,
        rise=args.rise,
        max_rise=args.max_rise,
        limits=limits,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    args = build_parser().parse_args(argv)
    try:
        options = options_from(args)
    except ValueError as err:
        return error(PROGRAM, err)
    import rclpy
    from rclpy.context import Context
    from rclpy.exceptions import InvalidNamespaceException
    from rclpy.executors import ExternalShutdownException

    from hydro_press_control.nodes.spinning import default_discovery_range

    default_discovery_range()
    context = Context()
    rclpy.init(context=context)
    try:
        results = check_driver(context, options)
    except (ValueError, InvalidNamespaceException) as err:
        return error(PROGRAM, err)
    except (KeyboardInterrupt, ExternalShutdownException):
        # stopped mid-run: the driver's own command timeout brings the safe state (CMD-6)
        print(f"{PROGRAM}: interrupted", file=sys.stderr)
        return 130
    finally:
        context.try_shutdown()
    print(conformance.table(results), end="")
    status = conformance.exit_status(results)
    failed = [r.name for r in results if r.level == conformance.MUST and r.passed is False]
    print(
        f"{PROGRAM}: " + (f"MUST failed: {', '.join(failed)}" if failed else "every MUST passed"),
        file=sys.stderr,
    )
    return status


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["USAGE_ERROR", "Checker", "DriverProbe", "Options", "check_driver", "main"]
