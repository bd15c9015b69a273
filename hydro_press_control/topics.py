"""The topic contract between the nodes: names, message types and field layouts.

This module imports no rclpy: the recorder, the analysis and the offline simulator's bag
writer use it on machines without ROS as well.  Names are relative so that namespaces and
remaps work.  Units are SI (REP 103); the valve command is in volts as in the paper's (22).
Pressures are gauge pressures (relative to atmosphere, tank at 0 Pa), in pascal.

Messages of lockstep step ``k`` carry the stamp ``k * Ts`` (see ``step_stamp_ns``).
"""

from __future__ import annotations

from dataclasses import dataclass

FLUID_PRESSURE = "sensor_msgs/msg/FluidPressure"
JOINT_STATE = "sensor_msgs/msg/JointState"
STRING = "std_msgs/msg/String"
CLOCK = "rosgraph_msgs/msg/Clock"

PRESSURE_SETPOINT = "pressure_setpoint"
PRESSURE_REFERENCE = "pressure_reference"
PRESSURE = "pressure"
ACTUATOR_STATE = "actuator_state"
ACTUATOR_COMMAND = "actuator_command"
FLOW_COMMAND = "flow_command"
CONTROLLER_STATE = "controller_state"
GOVERNOR_STATUS = "governor_status"
PLANT_STATUS = "plant_status"
#: Every node of the package remaps it to the relative ``clock`` (``nodes.lockstep.CLOCK_REMAP``):
#: ``/clock`` in the root namespace, ``/press1/clock`` under ``/press1``.
CLOCK_TOPIC = "/clock"
#: ``recorder_progress`` (JointState, published by ``bag_recorder``, not recorded): header
#: stamp = the newest lockstep step written whole (if stamp_valid = 1), frame_id = the
#: recorder's node name, position = ``RECORDER_PROGRESS_NAMES``.  The plant does not run more
#: than ``recorder_lead`` steps ahead of it.
RECORDER_PROGRESS = "recorder_progress"
RECORDER_PROGRESS_NAMES = ("messages_written", "messages_lost", "stamp_valid")
#: Every node publishes its effective parameters as ROS-format YAML on ``~/effective_parameters``
#: (std_msgs/String, transient local, depth 1) so that a recording keeps them.
EFFECTIVE_PARAMETERS = "~/effective_parameters"
#: What a node's ``~/effective_parameters`` topic name ends with once resolved.
EFFECTIVE_PARAMETERS_SUFFIX = EFFECTIVE_PARAMETERS.removeprefix("~")

#: ``actuator_state`` (JointState): position [m, rad, m] and velocity [m/s, rad/s, m/s].
ACTUATOR_STATE_NAMES = ("piston", "swashplate", "valve")
#: ``actuator_command`` (JointState): position = (u_alpha [rad], u_v [V]).
ACTUATOR_COMMAND_NAMES = ("swashplate", "valve")
#: ``flow_command`` (JointState): position = (Q_in,d, Q_p,d, Q_v,d) [m^3/s] of (16)-(17).
FLOW_COMMAND_NAMES = ("q_in", "q_pump", "q_valve")
#: ``governor_status`` (JointState, header.frame_id = governor mode): position =
#: alpha_k [-], x_df [Pa], violation foreseen (0/1), holding infeasible (0/1),
#: prediction runs used [-], compute time [s], stalled (0/1: the reference has not moved towards
#: the setpoint for longer than the governor's ``stall_time``).
GOVERNOR_STATUS_NAMES = (
    "alpha",
    "filtered_setpoint",
    "violation_foreseen",
    "hold_infeasible",
    "iterations",
    "compute_time",
    "stalled",
)
#: Joint names a reader accepts to be missing (recordings made before they existed).
GOVERNOR_STATUS_OPTIONAL_NAMES = ("stalled",)
#: ``plant_status`` (JointState, realtime mode): position = (late commands, steps, missed commands).
PLANT_STATUS_NAMES = ("late_commands", "steps", "missed_commands")


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the contract."""

    name: str
    msgtype: str
    description: str


CONTRACT_TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec(PRESSURE_SETPOINT, FLUID_PRESSURE, "operator's desired load pressure x_d [Pa]"),
    TopicSpec(PRESSURE_REFERENCE, FLUID_PRESSURE, "revised reference x_d^rev [Pa]"),
    TopicSpec(PRESSURE, FLUID_PRESSURE, "measured cap-side pressure P1 [Pa]"),
    TopicSpec(ACTUATOR_STATE, JOINT_STATE, "piston, swashplate, valve position and velocity"),
    TopicSpec(ACTUATOR_COMMAND, JOINT_STATE, "u_alpha [rad], u_v [V]"),
    TopicSpec(FLOW_COMMAND, JOINT_STATE, "Q_in,d and its split Q_p,d, Q_v,d [m^3/s]"),
    TopicSpec(CONTROLLER_STATE, JOINT_STATE, "controller state for the stamped step"),
    TopicSpec(
        GOVERNOR_STATUS, JOINT_STATE, "alpha_k, x_df, violation flags, iterations, time, stalled"
    ),
    TopicSpec(PLANT_STATUS, JOINT_STATE, "late and missed commands (realtime mode)"),
    TopicSpec(CLOCK_TOPIC, CLOCK, "simulation time (lockstep mode)"),
)


def step_stamp_ns(step: int, ts: float) -> int:
    """Stamp of lockstep step ``step`` in integer nanoseconds (``round(step * ts * 1e9)``)."""
    return round(step * ts * 1e9)


#: ``controller_state`` (JointState): the controller's state for the stamped step k (computed at
#: the end of step k-1), position = observer pressure x_hat [Pa], disturbance estimate d_hat
#: [m^3/s], the two allocator filter states [m^3/s], u_alpha(k-1) [rad], u_v(k-1) [V],
#: x_d^rev(k-1) [Pa].  The governor predicts from it.
CONTROLLER_STATE_NAMES = (
    "observer_pressure",
    "disturbance",
    "allocator_z1",
    "allocator_z2",
    "u_alpha_prev",
    "u_v_prev",
    "reference_prev",
)
