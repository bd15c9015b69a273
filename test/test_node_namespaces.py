"""Several presses in one domain: namespaced stacks keep their own topics and their own clock."""

from __future__ import annotations

from helpers import Probe, add_loop_topics, assert_equals_offline
from rosgraph_msgs.msg import Clock

from hydro_press_control import topics
from hydro_press_control.nodes.configured_node import CLOCK_REMAP, stack_clock
from hydro_press_control.nodes.in_process import start_system
from hydro_press_control.profiles import load_profile
from hydro_press_control.simulation import simulate

TS = 1e-3


def test_stack_clock_adds_the_remap_unless_the_user_remapped_clock() -> None:
    assert stack_clock({})["cli_args"] == ["--ros-args", "-r", CLOCK_REMAP]
    given = {"cli_args": ["--ros-args", "-r", "/clock:=/sim/clock"]}
    assert stack_clock(given) == given
    node_rule = {"cli_args": ["--ros-args", "-r", "pressure_profile:/clock:=/other"]}
    assert stack_clock(node_rule) == node_rule


def test_two_namespaced_stacks_in_one_domain_each_equal_the_offline_simulator(ros_context):
    """press1 (mild, smooth) and press2 (violent, lowpass) run at once on one executor."""
    cases = {"/press1": ("mild", "smooth"), "/press2": ("violent", "lowpass")}
    probes, systems = {}, {}
    executor = None
    try:
        for ns, (case, mode) in cases.items():
            probes[ns] = Probe(ros_context, namespace=ns)
            systems[ns] = start_system(
                ros_context,
                governor_mode=mode,
                case=case,
                namespace=ns,
                stop_time=load_profile(case).duration,
                executor=executor,
                extra=[probes[ns]],
            )
            executor = systems[ns].executor
        first = systems["/press1"]
        assert first.spin_until(lambda: all(s.plant.stopped for s in systems.values()), 240.0), (
            "the two lockstep runs did not finish"
        )
        for ns, (case, _mode) in cases.items():
            last = topics.step_stamp_ns(round(load_profile(case).duration / TS), TS)
            assert first.spin_until(lambda p=probes[ns], s=last: s in p.command, 10.0)
        for ns, (case, mode) in cases.items():
            duration = load_profile(case).duration
            got = probes[ns].series(TS, duration)
            offline = simulate(load_profile(case), mode=mode)
            assert_equals_offline(got, offline, f"{ns} ({case}/{mode})")
        # each press has its own clock topic; nobody publishes the root /clock
        names = dict(first.plant.get_topic_names_and_types())
        assert "/press1/clock" in names and "/press2/clock" in names
        assert first.plant.count_publishers("/clock") == 0
    finally:
        for system in systems.values():
            system.destroy()


def test_clock_topic_resolves_in_the_namespace(ros_context) -> None:
    system = start_system(ros_context, case="mild", namespace="/press7", stop_time=0.01)
    try:
        assert system.run_until_stopped(60.0)
        publishers = system.plant.get_publishers_info_by_topic("/press7/clock")
        assert [p.node_name for p in publishers] == ["press_plant"]
        assert system.profile.get_subscriptions_info_by_topic("/press7/clock")
        assert Clock  # the message type of the topic
    finally:
        system.destroy()


def test_time_checks_name_backward_stamps_and_stamps_outside_the_run() -> None:
    from hydro_press_control.bag.time_checks import backward_jumps, outside_run, time_warnings

    ts = 1_000_000
    run = [k * ts for k in range(10)]
    restarted = run + [k * ts for k in range(5)]  # the plant restarted at t = 0
    assert backward_jumps(run) == (0, 0)
    assert backward_jumps(restarted) == (1, 8 * ts)  # 9 ms -> 1 ms (0 is an unset stamp)
    assert backward_jumps([0, 5 * ts, 0, 6 * ts]) == (0, 0)  # zero stamps are unset ones
    assert outside_run([*run, 50 * ts], 0, ts, 10) == 1
    assert outside_run([*run, 10 * ts], 0, ts, 10) == 0  # the controller state of the next step
    warnings, jumps = time_warnings(
        {
            "/press1/pressure": restarted,
            "/press1/pressure_setpoint": [0, 99 * ts],
            "/press1/actuator_command": [*run, 40 * ts],
        },
        0,
        ts,
        10,
        unbounded=["/press1/pressure_setpoint"],
    )
    assert jumps == {"/press1/pressure": 1}
    assert any("run backwards 1 time(s)" in w and "restarted" in w for w in warnings)
    assert any(
        w.startswith("/press1/actuator_command: 1 message(s) stamped outside") for w in warnings
    )
    assert not any("pressure_setpoint" in w for w in warnings)


def test_analysis_warns_about_a_plant_restarted_while_recording(tmp_path) -> None:
    """A bag holding two runs (the plant restarted at 0.3 s): the analysis says so."""
    from hydro_press_control.bag.run_reader import read_run
    from hydro_press_control.bag.writer import BagWriter
    from hydro_press_control.nodes import messages

    bag = BagWriter(tmp_path / "bag", "mcap")
    add_loop_topics(bag)
    bag_time = 1
    for run_steps in (300, 200):  # the second run starts again at t = 0
        for k in range(run_steps):
            stamp = topics.step_stamp_ns(k, TS)
            bag.write("/pressure", messages.encode_pressure(stamp, 1e6 + k, 0.0), bag_time)
            bag.write("/pressure_setpoint", messages.encode_pressure(stamp, 3e6), bag_time)
            bag.write("/pressure_reference", messages.encode_pressure(stamp, 2e6), bag_time)
            bag.write("/actuator_command", messages.encode_command(stamp, 0.0, 0.0), bag_time)
            bag_time += 1000
    bag.close()
    run = read_run(tmp_path / "bag")
    assert run.metadata["backward_stamps"] == {
        "/pressure": 1,
        "/pressure_setpoint": 1,
        "/pressure_reference": 1,
        "/actuator_command": 1,
    }
    assert any(
        w.startswith("/pressure: header stamps run backwards 1 time(s)")
        for w in run.metadata["warnings"]
    )
