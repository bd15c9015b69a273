"""The nodes in lockstep in one process: the paper's two cases through real ROS topics.

Plant, controller, governor and profile publisher run as four rclpy nodes on one executor; a
probe node records what they publish.  The run must reproduce the offline simulator step for
step (the same core code, the same step sequence) and show the paper's qualitative results.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import Probe, assert_equals_offline

from hydro_press_control import topics
from hydro_press_control.cli.sim import load_parameter_sets
from hydro_press_control.nodes.in_process import start_system
from hydro_press_control.parameters import ControllerParameters, config_dir
from hydro_press_control.profiles import load_profile
from hydro_press_control.simulation import simulate

_, PAPER_CONTROLLER, PAPER_GOVERNOR = load_parameter_sets(str(config_dir() / "paper.yaml"))
_, PID_CONTROLLER, PID_GOVERNOR = load_parameter_sets(str(config_dir() / "pid_ff.yaml"))


def run_case(ros_context, case: str, mode: str, design: str = "default", **plant):
    probe = Probe(ros_context)
    duration = load_profile(case).duration
    overrides = {}
    if design == "paper":  # the nodes on config/paper.yaml's values
        governor = PAPER_GOVERNOR.to_dict()
        del governor["mode"]
        overrides = {"controller": PAPER_CONTROLLER.to_dict(), "governor": governor}
    if design == "pid_ff":  # the PID baseline in the controller and the governor's prediction
        overrides = {"controller": PID_CONTROLLER.to_dict()}
    system = start_system(
        ros_context,
        governor_mode=mode,
        case=case,
        stop_time=duration,
        plant=plant,
        extra=[probe],
        **overrides,
    )
    try:
        assert system.run_until_stopped(timeout_s=120.0), "the lockstep run did not finish"
        last = topics.step_stamp_ns(round(duration / 1e-3), 1e-3)
        system.spin_until(lambda: last in probe.command, 120.0)
        return probe, probe.series(system.plant.plant.period, duration)
    finally:
        system.destroy()


def violations(u_alpha: np.ndarray, u_v: np.ndarray) -> dict[str, int]:
    """Steps violating each of the four constraints (24)-(25)."""
    lim = ControllerParameters.default().limits
    ts = ControllerParameters.default().Ts
    slack = 1e-9
    du_a, du_v = np.diff(u_alpha), np.diff(u_v)
    return {
        "u_alpha": int(
            np.sum((u_alpha > lim.u_alpha_max + slack) | (u_alpha < lim.u_alpha_min - slack))
        ),
        "u_v": int(np.sum((u_v > lim.u_v_max + slack) | (u_v < lim.u_v_min - slack))),
        "du_alpha": int(
            np.sum((du_a > lim.du_alpha_max * ts + slack) | (du_a < lim.du_alpha_min * ts - slack))
        ),
        "du_v": int(
            np.sum((du_v > lim.du_v_max * ts + slack) | (du_v < lim.du_v_min * ts - slack))
        ),
    }


@pytest.mark.parametrize(
    ("case", "mode", "design"),
    [
        ("mild", "smooth", "paper"),
        ("mild", "lowpass", "default"),
        ("violent", "smooth", "paper"),
        ("violent", "lowpass", "paper"),
        ("violent", "smooth", "default"),
        ("violent", "nominal", "default"),
        ("press_cycle", "smooth", "default"),
        ("mild", "smooth", "pid_ff"),
    ],
)
def test_lockstep_run_reproduces_the_offline_simulator(ros_context, case, mode, design) -> None:
    _probe, got = run_case(ros_context, case, mode, design)
    if design == "paper":
        offline = simulate(load_profile(case), None, PAPER_CONTROLLER, PAPER_GOVERNOR, mode=mode)
    elif design == "pid_ff":
        offline = simulate(load_profile(case), None, PID_CONTROLLER, PID_GOVERNOR, mode=mode)
    else:
        offline = simulate(load_profile(case), mode=mode)
    assert offline.t.size == got["pressure"].size
    assert_equals_offline(got, offline, f"{case}/{mode}")
    np.testing.assert_allclose(got["alpha"], offline.alpha, rtol=0, atol=0)

    final_setpoint = offline.setpoint[-1]
    count = violations(got["u_alpha"], got["u_v"])
    if design in ("default", "pid_ff"):
        # the default design and the PID baseline keep every constraint, and track
        assert count == {"u_alpha": 0, "u_v": 0, "du_alpha": 0, "du_v": 0}, count
        assert abs(got["pressure"][-1] - final_setpoint) < 0.05e5
    if case == "mild" or (case == "violent" and mode == "smooth"):
        # case 1: every controller meets every constraint; case 2: the smooth RG does
        assert count == {"u_alpha": 0, "u_v": 0, "du_alpha": 0, "du_v": 0}, count
        assert abs(got["pressure"][-1] - final_setpoint) < 0.5e5  # tracks to within 0.5 bar
    if case == "violent" and mode == "lowpass" and design == "paper":
        # the paper's 0.17 s low-pass baseline demands commands beyond the pump's rate limit;
        # config/paper.yaml's command guard keeps the magnitudes only, so they are sent (the
        # paper), in the nodes as offline
        assert count["du_alpha"] > 100, count
        assert offline.metadata["commands_guarded"]["rate"] == 0
    if case == "violent" and mode == "smooth":
        assert np.all(np.diff(got["reference"]) >= -1.0)  # smooth: no intermediate steps back
        assert got["reference"].max() <= final_setpoint * 1.001


def test_repeated_steps_change_nothing(ros_context) -> None:
    """The plant re-publishing steps (every 1 ms of wall time without a command) is harmless."""
    probe, got = run_case(ros_context, "violent", "smooth", republish_period=1e-3)
    offline = simulate(load_profile("violent"), mode="smooth")
    np.testing.assert_allclose(got["pressure"], offline.pressure, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got["u_alpha"], offline.u_alpha, rtol=1e-12, atol=1e-12)
    # the loop waited at least at the start (discovery), so some steps went out more than once
    assert max(probe.pressure_count.values()) >= 2
