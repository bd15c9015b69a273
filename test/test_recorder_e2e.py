"""End to end: a lockstep run through the nodes, recorded by bag_recorder, equals simulate().

The nodes run in this process (one executor); ``bag_recorder`` runs as a separate process,
as a user would run it, and is stopped with Ctrl-C (SIGINT) after the run.  The analysis of the
bag must reproduce the offline simulator number for number.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState

from hydro_press_control import topics
from hydro_press_control.bag import read_run
from hydro_press_control.bag.recorder_process import RecorderProcess
from hydro_press_control.metrics import COMPARED_SIGNALS, compare_series, compute_metrics
from hydro_press_control.nodes import messages
from hydro_press_control.nodes.in_process import start_system
from hydro_press_control.profiles import load_profile
from hydro_press_control.simulation import simulate

DURATION = 3.0  # s: the case profiles
TS = 1e-3  # s: the package's control period
EXACT = COMPARED_SIGNALS  # every float signal but the governor's compute time


def record_lockstep_run(
    ros_context, output: Path, case: str, mode: str, pause_at_step: int | None = None
):
    """Run ``case`` with governor ``mode`` through the nodes while bag_recorder records it.

    With ``pause_at_step`` the recorder is frozen (SIGSTOP, as a descheduled process) once that
    many steps are commanded, until the plant is seen holding for it, and for a second more.
    """
    probe = Node("probe", context=ros_context)
    commanded: list[int] = []
    probe.create_subscription(
        JointState,
        topics.ACTUATOR_COMMAND,
        lambda data: commanded.append(messages.decode_command(data)[0]),
        100,
        raw=True,
    )
    last_step = topics.step_stamp_ns(round(DURATION / TS), TS)
    system = None
    try:
        with RecorderProcess(output) as recorder:
            recorder.wait_until_subscribed(
                probe,
                [
                    f"/{spec.name}"
                    for spec in topics.CONTRACT_TOPICS
                    if not spec.name.startswith("/")
                ]
                + [topics.CLOCK_TOPIC],
            )
            # the plant starts once controller, governor and recorder subscribe to pressure
            system = start_system(
                ros_context,
                governor_mode=mode,
                case=case,
                stop_time=DURATION,
                plant={"wait_for_subscribers": 3},
                extra=[probe],
            )
            if pause_at_step is not None:
                _hold_recorder(system, recorder, commanded, pause_at_step)
            assert system.run_until_stopped(timeout_s=120.0), "the run did not finish"
            # The last step's command follows the plant's last measurement.
            assert system.spin_until(lambda: last_step in commanded, 120.0)
            status = recorder.stop()
        assert status == 0, recorder.log()
    finally:
        if system is not None:
            system.destroy()  # the probe with it
        else:
            probe.destroy_node()
    return read_run(output)


@pytest.mark.parametrize(("case", "mode"), [("violent", "smooth"), ("violent", "nominal")])
def test_recorded_lockstep_run_equals_the_simulator(ros_context, tmp_path, case, mode) -> None:
    recorded = record_lockstep_run(ros_context, tmp_path / "bag", case, mode)
    offline = simulate(load_profile(case), mode=mode)
    assert recorded.label == mode
    assert recorded.metadata["limits_source"].startswith("bag parameters")
    assert recorded.metadata["lost_messages"] == {}
    assert set(
        recorded.metadata["held_samples"][f"/{name}"]
        for name in (
            topics.PRESSURE,
            topics.PRESSURE_REFERENCE,
            topics.ACTUATOR_COMMAND,
            topics.ACTUATOR_STATE,
            topics.GOVERNOR_STATUS,
            topics.FLOW_COMMAND,
        )
    ) == {0}
    assert len(recorded.t) >= len(offline.t)
    differences = compare_series(offline, recorded, EXACT)
    assert set(differences) == set(EXACT)
    for name, difference in differences.items():
        assert difference.max_abs <= 1e-12 * max(difference.scale, 1.0), (name, difference)
    n = len(offline.t)
    expected = compute_metrics(offline)
    got = compute_metrics(_first(recorded, n))
    for key in ("governor_step_ms", "steps"):
        expected.pop(key), got.pop(key)
    assert got == expected


def _hold_recorder(system, recorder, commanded: list[int], pause_at_step: int) -> None:
    """Freeze the recorder; the plant must stay within ``recorder_lead`` steps of it."""
    assert system.spin_until(lambda: len(commanded) >= pause_at_step, 120.0)
    recorder.pause()
    try:
        # The frozen recorder has written at most what had been published by now.
        published = system.plant.plant.step_index
        bound = published + system.plant.parameters.config.node.recorder_lead + 1
        assert system.spin_until(lambda: system.plant.waiting_for_recorder, 120.0)
        assert system.plant.plant.step_index <= bound
        system.spin_until(lambda: False, 1.0)  # the loop keeps running, the plant keeps waiting
        assert system.plant.plant.step_index <= bound
        assert system.plant.waiting_for_recorder
    finally:
        recorder.resume()


def test_a_frozen_recorder_holds_the_lockstep_plant_and_loses_nothing(
    ros_context, tmp_path
) -> None:
    recorded = record_lockstep_run(
        ros_context, tmp_path / "bag", "violent", "smooth", pause_at_step=500
    )
    offline = simulate(load_profile("violent"), mode="smooth")
    assert recorded.metadata["lost_messages"] == {}
    missing = recorded.metadata["missing_samples"]
    assert missing and set(missing.values()) == {0}, missing
    differences = compare_series(offline, recorded, EXACT)
    for name, difference in differences.items():
        assert difference.max_abs <= 1e-12 * max(difference.scale, 1.0), (name, difference)


def _first(series, n: int):
    """The first ``n`` steps of a series (the recording may hold a few steps more)."""
    from dataclasses import replace

    fields = {}
    for name, value in vars(series).items():
        if isinstance(value, np.ndarray) and len(value) == len(series.t):
            fields[name] = value[:n]
    return replace(series, **fields)
