"""A stall is never silent: the governor node flags it in ``governor_status`` and logs it."""

from __future__ import annotations

from helpers import Log
from rclpy.node import Node
from sensor_msgs.msg import JointState

from hydro_press_control import topics
from hydro_press_control.cli.sim import load_parameter_sets
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.in_process import start_system
from hydro_press_control.parameters import config_dir


class StatusProbe(Node):
    """Records the governor's stall flag by stamp."""

    def __init__(self, context) -> None:
        super().__init__("status_probe", context=context)
        self.stalled: dict[int, float] = {}
        self.create_subscription(JointState, topics.GOVERNOR_STATUS, self._on_status, 100, raw=True)

    def _on_status(self, data: bytes) -> None:
        stamp, values, _vel = messages.decode_joints(data, topics.GOVERNOR_STATUS_NAMES)
        self.stalled[stamp] = values[topics.GOVERNOR_STATUS_NAMES.index("stalled")]


def test_governor_node_flags_and_logs_a_stall(ros_context, capfd) -> None:
    # the paper's prediction (d = 0) on a leaking press holds alpha_k = 0 from about t = 1.9 s
    _, controller, governor = load_parameter_sets(str(config_dir() / "paper.yaml"))
    governor_values = governor.to_dict()
    del governor_values["mode"]
    probe = StatusProbe(ros_context)
    system = start_system(
        ros_context,
        governor_mode="smooth",
        case="violent",
        stop_time=3.0,
        plant={"leakage_coefficient": 2.81e-11},
        controller=controller.to_dict(),
        governor=governor_values,
        extra=[probe],
    )
    log = Log(capfd)
    try:
        assert system.run_until_stopped(timeout_s=90.0), "the lockstep run did not finish"
        last = topics.step_stamp_ns(3000, 1e-3)
        assert system.spin_until(lambda: last in probe.stalled, 5.0)
    finally:
        system.destroy()
    flagged = sorted(stamp for stamp, value in probe.stalled.items() if value == 1.0)
    assert flagged and flagged[0] > topics.step_stamp_ns(2000, 1e-3)  # after 1 s without progress
    assert log.has("stalled at t = ")
    assert log.text.count("stalled at t = ") <= 1  # throttled (5 s) over the 1.2 s stalled
