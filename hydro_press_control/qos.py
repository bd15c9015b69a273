"""The QoS profiles of the topic contract, each named once (no ROS here).

Every profile is keep-last with a depth, a reliability and a durability; deadline, lifespan and
liveliness stay at the middleware's defaults.  The nodes take their ``rclpy`` profiles from
:mod:`hydro_press_control.nodes.qos` and the bags their offered-QoS metadata from
:mod:`hydro_press_control.bag.typestore`, both built from this table: a new profile is added
here, with the reason for its values, and nowhere else.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

Reliability = Literal["reliable", "best_effort"]
Durability = Literal["volatile", "transient_local"]
#: Policies that ``qos_overriding_options`` can make ``qos_overrides.<topic>...`` parameters.
Policy = Literal["history", "depth", "reliability", "durability"]


class QosSpec(NamedTuple):
    """One keep-last QoS profile: history depth, reliability, durability."""

    depth: int
    reliability: Reliability = "reliable"
    durability: Durability = "volatile"

    @property
    def latched(self) -> bool:
        """True for transient local durability (late joiners get the last samples)."""
        return self.durability == "transient_local"


#: Measurements, commands and states, on the subscriptions of the loop: reliable (in lockstep a
#: lost message would stall the loop until the plant re-publishes), keep last 1 (only the newest
#: value of a signal matters; a deeper queue only delivers stale values later; in lockstep
#: exactly one message per topic is in flight at a time).
STATE = QosSpec(depth=1)
#: Publishers of measurements, commands and states: the same, with a history of 100 samples so
#: that a slower reader (a recorder) can still take every sample after a stall (in lockstep the
#: plant runs at most ``recorder_lead`` < 100 steps ahead of a recorder).
STATE_PUB = QosSpec(depth=100)
#: Setpoints: reliable and deep enough for a profile's preview window (one sample per step of a
#: ramp, published in bursts) to arrive complete.
SETPOINT = QosSpec(depth=1000)
#: The profile's setpoint publisher and the governor's second, *latched* setpoint subscription:
#: the same, transient local, so that a governor started (or restarted) in the middle of a run
#: gets the setpoints already published instead of forgetting them.  Volatile subscribers
#: (``ros2 topic echo``, the recorder, the governor's main subscription) match the publisher
#: too; the governor's main subscription stays volatile so that ``ros2 topic pub`` (volatile)
#: still reaches it, and its duplicate filter drops the second copy of what both deliver.
SETPOINT_PUB = QosSpec(depth=1000, durability="transient_local")
#: ``/clock``: rclpy's and rclcpp's TimeSource subscribe best effort, depth 1; a reliable
#: publisher serves both best-effort and reliable subscribers (a history of 100 lets a slow
#: recorder take every one).
CLOCK = QosSpec(depth=100)
#: ``~/effective_parameters``: the last value is kept for late joiners (a recorder); the same
#: profile is offered in the bags for the parameter topics.
LATCHED = QosSpec(depth=1, durability="transient_local")
#: ``/diagnostics``: diagnostic_updater's publisher QoS (rclcpp's default, keep last 10).
DIAGNOSTICS = QosSpec(depth=10)
#: ``recorder_progress``: keep last 1 (only the newest progress matters).
RECORDER_PROGRESS = QosSpec(depth=1)
#: Offered QoS that a bag records for a data topic whose publishers are not known (the offline
#: simulator's bags, a recorder that saw no publisher): rclcpp's default, keep last 10.
RECORDED_DATA = QosSpec(depth=10)

#: QoS a hardware driver or a tool may need to change, on the topics a driver replaces or
#: feeds (``pressure``, ``actuator_state``, ``actuator_command``): these policies become
#: read-only parameters ``qos_overrides.<topic>.<publisher|subscription>.<policy>`` (rclcpp's
#: convention), e.g. a controller meeting a best-effort transducer driver
#: (``qos_profile_sensor_data``):
#: ``-p qos_overrides./pressure.subscription.reliability:=best_effort``.
DRIVER_OVERRIDABLE: tuple[Policy, ...] = ("history", "depth", "reliability")
#: The setpoint subscription: durability too (transient local to take a latched setpoint, e.g.
#: after a restart; the default volatile stays compatible with ``ros2 topic pub``).
SETPOINT_OVERRIDABLE: tuple[Policy, ...] = ("history", "depth", "reliability", "durability")
