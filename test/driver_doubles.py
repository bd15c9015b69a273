"""Press drivers written to docs/driver_contract.md, each with a fault that can be switched on.

Not a test module: the driver tests import it.  A :class:`ContractDriver` integrates the
package's :class:`~hydro_press_control.plant.PressPlant` (its independent model of the press)
every tick of its own steady-clock timer, stamps each sample with its system time (on the grid
of its period, so a loaded machine's late ticks do not move the median interval), publishes
``pressure`` and ``actuator_state`` with the same stamp and applies the newest
``actuator_command``, with a command timeout to the safe state; the keyword arguments break one
rule each (unpaired stamps, another rate, no command timeout, a wrong sign, older commands
applied, a sensor blackout).
"""

from __future__ import annotations

import math
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from hydro_press_control import topics
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.qos import STATE_PUB_QOS, STATE_QOS
from hydro_press_control.parameters import PlantParameters
from hydro_press_control.plant import PressPlant


class ContractDriver(Node):
    """A press driver (see the module docstring).

    Parameters
    ----------
    context : Context
        The rclpy context.
    namespace : str
        The press's namespace.
    rate_hz : float
        Sample rate (the contract: 1 / Ts = 1000 Hz).
    paired : bool
        False: ``actuator_state`` carries a stamp of its own, 20 us after the pressure's.
    command_timeout_s : float or None
        Safe command (0, 0) when no command came for this long; None: hold the last command
        forever.
    swashplate_sign : float
        -1: the swashplate angle is published with the wrong sign.
    newest_only : bool
        False: every command is applied, an older one too.
    initial_pressure : float
        The press's pressure at start [Pa].
    """

    def __init__(
        self,
        context,
        *,
        namespace: str = "",
        rate_hz: float = 1000.0,
        paired: bool = True,
        command_timeout_s: float | None = 0.1,
        swashplate_sign: float = 1.0,
        newest_only: bool = True,
        initial_pressure: float = 1e6,
    ) -> None:
        super().__init__("contract_driver", namespace=namespace, context=context)
        params = PlantParameters.default().replace(
            step_period=1.0 / rate_hz, initial_pressure=initial_pressure
        )
        self.plant = PressPlant(params)
        self.paired = paired
        self.command_timeout_s = command_timeout_s
        self.swashplate_sign = swashplate_sign
        self.newest_only = newest_only
        self.command = (0.0, 0.0)
        self.applied_stamp = -1
        self.commanded_at: float | None = None
        self.commands = 0
        self.timed_out = False
        self.blackout_ticks = 0  # ticks left without publishing
        self.blackout_at: float | None = None  # pressure [Pa] that starts a blackout when rising
        self.blackout_length = 0
        self.blackouts = 0
        self.peak_pressure = -math.inf  # the press's true pressure, from the first blackout on
        self.ticks = 0
        self.last_stamp = 0
        self.period_ns = round(1e9 / rate_hz)
        self.epoch_ns = time.time_ns()
        self.index = -1
        self.pressure_pub = self.create_publisher(FluidPressure, topics.PRESSURE, STATE_PUB_QOS)
        self.state_pub = self.create_publisher(JointState, topics.ACTUATOR_STATE, STATE_PUB_QOS)
        self.create_subscription(
            JointState, topics.ACTUATOR_COMMAND, self._on_command, STATE_QOS, raw=True
        )
        self.status_pub = self.create_publisher(JointState, topics.PLANT_STATUS, STATE_PUB_QOS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / rate_hz, self._on_tick, clock=steady)
        self.create_timer(0.5, self._on_status, clock=steady)

    @property
    def pressure(self) -> float:
        """The press's true pressure [Pa]."""
        return float(self.plant.state[2])

    def blackout_when_rising_past(self, pressure: float, ticks: int) -> None:
        """Stop publishing for ``ticks`` samples once the pressure first rises past ``pressure``."""
        self.blackout_at, self.blackout_length = pressure, ticks

    def _on_command(self, data: bytes) -> None:
        stamp, u_alpha, u_v = messages.decode_command(data)
        if self.newest_only and stamp <= self.applied_stamp:
            return
        if not (math.isfinite(u_alpha) and math.isfinite(u_v)):
            return
        self.applied_stamp = max(self.applied_stamp, stamp)
        self.command = (u_alpha, u_v)
        self.commanded_at = time.monotonic()
        self.commands += 1
        self.timed_out = False

    def _on_status(self) -> None:
        self.status_pub.publish(messages.encode_plant_status(self.last_stamp, 0, self.ticks, 0))

    def _on_tick(self) -> None:
        now = time.monotonic()
        if (
            self.command_timeout_s is not None
            and self.commanded_at is not None
            and now - self.commanded_at > self.command_timeout_s
        ):
            self.command, self.timed_out = (0.0, 0.0), True
        before = self.pressure
        self.plant.step(*self.command)
        self.ticks += 1
        if self.blackouts or self.blackout_ticks:
            self.peak_pressure = max(self.peak_pressure, self.pressure)
        if (
            self.blackout_at is not None
            and not self.blackouts
            and before < self.blackout_at <= self.pressure
        ):
            self.blackout_ticks, self.blackouts = self.blackout_length, 1
            self.peak_pressure = self.pressure
        if self.blackout_ticks:
            self.blackout_ticks -= 1
            return
        # the sample's system time on the grid of the period: a late tick is stamped late,
        # never ahead of the clock; a second tick in one period is no new sample
        index = (time.time_ns() - self.epoch_ns) // self.period_ns
        if index <= self.index:
            return
        self.index = index
        stamp = self.last_stamp = self.epoch_ns + index * self.period_ns
        m = self.plant.measurement()
        m = m._replace(swashplate_angle=self.swashplate_sign * m.swashplate_angle)
        self.pressure_pub.publish(messages.encode_pressure(stamp, m.pressure, 0.0))
        self.state_pub.publish(
            messages.encode_actuator_state(stamp if self.paired else stamp + 20_000, m)
        )
