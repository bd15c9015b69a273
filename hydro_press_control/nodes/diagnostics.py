"""``/diagnostics`` of a node: the ROS glue of :mod:`hydro_press_control.diagnostics`.

Every ``diagnostic_period`` [s] of steady time (default 1 s, 0: off) the node's tasks fill one
``diagnostic_msgs/DiagnosticStatus`` each, published together as a ``DiagnosticArray`` on the
absolute topic ``/diagnostics`` (where ``diagnostic_aggregator`` and ``rqt_robot_monitor``
look, whatever the node's namespace).  Status names are ``"<namespace/node>: <task>"``, the
hardware id is the node's namespace (``/`` for the root), so that several presses in one domain
stay apart.  When a status's level changes, the node logs it once (warning for WARN, error for
ERROR, info when it gets better).  ``docs/nodes.md`` lists every node's tasks and keys.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hydro_press_control.diagnostics import Level, LevelLog, Status, Task, Updater

#: The topic of every node's health (absolute, as diagnostic_updater's).
DIAGNOSTICS_TOPIC = "/diagnostics"
#: diagnostic_updater's publisher QoS: reliable, volatile, keep last 10 (rclcpp's default).
DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
_LEVEL_BYTES = {
    Level.OK: DiagnosticStatus.OK,
    Level.WARN: DiagnosticStatus.WARN,
    Level.ERROR: DiagnosticStatus.ERROR,
    Level.STALE: DiagnosticStatus.STALE,
}


def to_message(status: Status) -> DiagnosticStatus:
    """The ``DiagnosticStatus`` of ``status``."""
    return DiagnosticStatus(
        level=_LEVEL_BYTES[status.level],
        name=status.name,
        message=status.message,
        hardware_id=status.hardware_id,
        values=[KeyValue(key=k, value=v) for k, v in status.values.items()],
    )


class NodeDiagnostics:
    """A node's diagnostic updater on ``/diagnostics``.

    Parameters
    ----------
    node : Node
        The node publishing.
    period_s : float
        Update period [s] of steady time; 0: no timer (:meth:`update` can still be called).

    Attributes
    ----------
    window_s : float
        Length of the current update window [s] (time since the previous update), for tasks
        that report rates.
    """

    def __init__(self, node: Node, period_s: float) -> None:
        self._node = node
        self.updater = Updater(
            prefix=f"{node.get_fully_qualified_name().lstrip('/')}: ",
            hardware_id=node.get_namespace(),
        )
        self._log = LevelLog()
        self._last = time.monotonic()
        self.window_s = period_s
        self._publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        if period_s > 0.0:
            node.create_timer(period_s, self.update, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def add(self, name: str, task: Task) -> None:
        """Add a task (see :class:`~hydro_press_control.diagnostics.Updater`)."""
        self.updater.add(name, task)

    def update(self) -> list[Status]:
        """Run the tasks, publish the array, log level changes; return the statuses."""
        now = time.monotonic()
        self.window_s, self._last = now - self._last, now
        statuses = self.updater.update()
        msg = DiagnosticArray(status=[to_message(s) for s in statuses])
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._publisher.publish(msg)
        logger = self._node.get_logger()
        for level, line in self._log.changes(statuses):
            if level == Level.ERROR:
                logger.error(line)
            elif level == Level.WARN:
                logger.warning(line)
            else:
                logger.info(line)
        return statuses
