"""``pressure_profile``: publishes a setpoint profile on ``pressure_setpoint``.

The profiles are the core's (:mod:`hydro_press_control.profiles`): the paper's two cases
``mild`` (10 -> 30 bar) and ``violent`` (10 -> 70 bar), the other files of
``config/profiles/``, or any YAML file of steps and ramps (``case: file``, ``profile_file``).

The profile runs on the node's clock: simulated time with ``use_sim_time`` (lockstep: the
plant's ``/clock``), system time otherwise; t = 0 of the profile is the clock's time when
``wait_for_subscribers`` subscribers (the governor, a recorder) and, with
``wait_for_pressure``, a publisher of ``pressure`` (the plant) appeared.  The profile is
sampled every ``sample_period`` (the control period Ts), and each change is published
``preview`` seconds ahead, stamped with the time from which it applies: the governor applies it
exactly at that step, whatever the message latency, which keeps lockstep runs deterministic.
Setpoints are FluidPressure, gauge [Pa].

Parameters: ``case``, ``profile_file`` (``config/profile.yaml``, section ``pressure_profile``),
``sample_period``, ``wait_for_subscribers``, ``wait_for_pressure``, ``preview``.  Changing
``case`` or ``profile_file`` at run time starts the new profile at the current time.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType, JumpThreshold, TimeJump
from rclpy.duration import Duration
from sensor_msgs.msg import FluidPressure

from hydro_press_control import topics
from hydro_press_control.diagnostics import Level, Status
from hydro_press_control.node_parameters import ProfileNodeParameters
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.configured_node import ConfiguredNode, period_ns
from hydro_press_control.nodes.diagnostics import NodeDiagnostics
from hydro_press_control.nodes.qos import SETPOINT_PUB_QOS
from hydro_press_control.nodes.ros_parameters import (
    NodeConfig,
)
from hydro_press_control.nodes.spinning import run_node
from hydro_press_control.parameters import ParameterError, ProfileParameters
from hydro_press_control.profiles import SetpointProfile, load_profile

NODE_NAME = ProfileParameters.NODE_NAME
#: The node's validated parameters: the profile set and the node set.
ProfileConfig = NodeConfig[ProfileParameters, ProfileNodeParameters]


def profile_of(params: ProfileParameters) -> SetpointProfile:
    """The profile that ``case`` (and ``profile_file``) name (raises :class:`ParameterError`)."""
    if params.case == "file":
        if not params.profile_file:
            raise ParameterError(
                f"{NODE_NAME}.profile_file must name a profile YAML file when case is 'file'"
            )
        return load_profile(params.profile_file)
    return load_profile(params.case)


class PressureProfileNode(ConfiguredNode[ProfileParameters, ProfileNodeParameters]):
    """The setpoint profile publisher (see the module docstring).

    ``parameter_files`` and the keyword arguments: see
    :class:`~hydro_press_control.nodes.configured_node.ConfiguredNode`.

    Raises
    ------
    NodeStartupError
        If a parameter or the profile is invalid.
    """

    def __init__(self, *, parameter_files: Sequence[Path] = (), **kwargs: Any) -> None:
        self._candidate: SetpointProfile | None = None  # loaded by _check, taken by _apply
        super().__init__(
            ProfileParameters,
            ProfileNodeParameters,
            parameter_files=parameter_files,
            validate=self._check,
            **kwargs,
        )
        config = self.parameters.config
        node = config.node
        #: The profile in force.
        self.profile: SetpointProfile = self._checked_profile()
        self._ts_ns = period_ns(node.sample_period)
        self._origin_ns: int | None = None  # clock time of the profile's t = 0
        self._next = 0  # index of the next sample to consider
        self._last: float | None = None  # last value published
        self._finished = False
        self._publisher = self.create_publisher(
            FluidPressure, topics.PRESSURE_SETPOINT, SETPOINT_PUB_QOS
        )
        self._start_timer = self.create_timer(
            0.05, self._on_start_check, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.create_timer(max(node.preview / 2.0, node.sample_period), self._on_timer)
        self._published = 0
        self._backward_jumps = 0
        # the plant restarted (its /clock went back): start the profile again
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(
                min_forward=None, min_backward=Duration(nanoseconds=-1), on_clock_change=False
            ),
            post_callback=self._on_time_jump,
        )
        self.diagnostics = NodeDiagnostics(self, node.diagnostic_period)
        self.diagnostics.add("profile", self._diagnose_profile)
        profile = self.profile
        self.get_logger().info(
            f"profile '{profile.name}': {profile.description or '-'} "
            f"({profile.duration:g} s), waiting for a subscriber"
        )

    def _check(self, config: ProfileConfig) -> None:
        """A candidate set is valid only if its profile loads (raises :class:`ParameterError`)."""
        self._candidate = profile_of(config.core)

    def _checked_profile(self) -> SetpointProfile:
        """The profile of the set just accepted (loaded by :meth:`_check`)."""
        if self._candidate is None:
            raise RuntimeError("no profile was checked")
        return self._candidate

    # ---------------------------------------------------------------- per-step work (no ROS)

    def due_samples(self, now_ns: int) -> list[tuple[int, float]]:
        """The changes to publish at clock time ``now_ns``: ``(stamp [ns], setpoint [Pa])``.

        Covers the samples up to ``now_ns + preview`` not covered before; a sample is a
        change when its value differs from the previous sample's.
        """
        node = self.parameters.config.node
        profile = self.profile
        if self._origin_ns is None or self._finished:
            return []
        horizon = now_ns + period_ns(node.preview) - self._origin_ns
        last = horizon // self._ts_ns
        if last < self._next:
            return []
        ks = np.arange(self._next, last + 1)
        values = profile.values(ks * node.sample_period)
        previous = np.concatenate(([np.nan if self._last is None else self._last], values[:-1]))
        changed = np.flatnonzero(values != previous)
        self._next = int(last) + 1
        if self._next * node.sample_period > profile.duration:
            self._finished = True
        out = [
            (
                self._origin_ns + topics.step_stamp_ns(int(ks[i]), node.sample_period),
                float(values[i]),
            )
            for i in changed
        ]
        if out:
            self._last = out[-1][1]
        return out

    # ---------------------------------------------------------------- ROS wiring

    def _start(self) -> None:
        self._origin_ns = self.get_clock().now().nanoseconds
        self._next, self._last, self._finished = 0, None, False
        self._publish_due()

    def _on_start_check(self) -> None:
        node = self.parameters.config.node
        if self._publisher.get_subscription_count() >= node.wait_for_subscribers and (
            not node.wait_for_pressure or self.count_publishers(topics.PRESSURE) > 0
        ):
            self._start_timer.cancel()
            self.get_logger().info(
                f"starting '{self.profile.name}' at clock time "
                f"{self.get_clock().now().nanoseconds * 1e-9:.3f} s"
            )
            self._start()

    def _on_timer(self) -> None:
        self._publish_due()

    def _publish_due(self) -> None:
        was_finished = self._finished
        now_ns = self.get_clock().now().nanoseconds
        for stamp, value in self.due_samples(now_ns):
            self._publisher.publish(messages.encode_pressure(stamp, value))
            self._published += 1
        if self._finished and not was_finished:
            self.get_logger().info(
                f"profile '{self.profile.name}' complete: holding {(self._last or 0.0) / 1e5:g} bar"
            )

    def _on_time_jump(self, jump: TimeJump) -> None:
        """The clock went back (a restarted plant): the profile starts again from its t = 0."""
        self._backward_jumps += 1
        if self._origin_ns is None:
            return
        self.get_logger().warning(
            f"the clock went back by {-jump.delta.nanoseconds * 1e-9:.3f} s to "
            f"{self.get_clock().now().nanoseconds * 1e-9:.3f} s (the plant restarted?): the "
            f"profile '{self.profile.name}' starts again"
        )
        self._start()

    def _diagnose_profile(self, status: Status) -> None:
        status.add("profile", self.profile.name)
        status.add("use_sim_time", self.get_parameter("use_sim_time").value)
        status.add("clock_time", self.get_clock().now().nanoseconds * 1e-9)
        status.add("started", self._origin_ns is not None)
        status.add("finished", self._finished)
        status.add("samples_published", self._published)
        status.add("setpoint", "" if self._last is None else self._last)
        status.add("clock_backward_jumps", self._backward_jumps)
        if self._backward_jumps:
            status.summary(
                Level.WARN,
                f"the clock went back {self._backward_jumps} time(s) (a "
                "restarted plant, or another press's clock?): profile restarted",
            )
        elif self._origin_ns is None:
            status.summary(Level.OK, "waiting for subscribers and the plant")
        else:
            status.summary(Level.OK, "complete" if self._finished else "running")

    def _apply_parameters(self, config: ProfileConfig, changed: frozenset[str]) -> None:
        self.profile = self._checked_profile()
        if self._origin_ns is not None and changed & {"case", "profile_file"}:
            self.get_logger().info(f"switching to profile '{self.profile.name}' now")
            self._start()


def main(args: list[str] | None = None) -> None:
    """Run the ``pressure_profile`` node."""
    run_node(PressureProfileNode, NODE_NAME, args)


if __name__ == "__main__":
    main()
