"""``hydro-press-driver-check``: the checks without ROS, then live drivers, good and broken.

The live runs use a sample period of 10 ms (100 Hz) for drivers written in Python that share
the machine with the suite: the contract's rates and timeouts are relative to the declared Ts,
and a Python timer keeps 100 Hz on a loaded machine where it cannot keep 1 kHz.  Each run takes
about 3 s; its phases have deadlines, the verdicts do not depend on how fast the machine is.
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from driver_doubles import ContractDriver
from rclpy.node import Node
from sensor_msgs.msg import JointState

from hydro_press_control import conformance, topics
from hydro_press_control.cli import driver_check
from hydro_press_control.cli.driver_check import Options, check_driver
from hydro_press_control.conformance import MUST, CheckResult, StepResponse
from hydro_press_control.nodes.in_process import overrides
from hydro_press_control.nodes.press_plant import PressPlantNode
from hydro_press_control.nodes.spinning import make_executor

TS = 0.01
NS = "/press_under_test"
MS = 1_000_000


def options(**kw) -> Options:
    return Options(namespace=NS, duration=0.5, ts=TS, **kw)


def failed_musts(results: list[CheckResult]) -> set[str]:
    return {r.name for r in results if r.level == MUST and r.passed is False}


# ------------------------------------------------------------------------------ ROS-free


def test_rate_and_jitter_judge_the_median_interval() -> None:
    on_time = [k * MS for k in range(100)]
    rate, jitter = conformance.check_rate(on_time, 1e-3)
    assert rate.passed and jitter.passed and "1 ms" in rate.detail
    rate, _ = conformance.check_rate([k * 2 * MS for k in range(100)], 1e-3)
    assert rate.passed is False and "median sample interval 2 ms" in rate.detail
    late = [k * MS + (3 * MS if k % 20 == 0 else 0) for k in range(100)]
    rate, jitter = conformance.check_rate(late, 1e-3)
    assert rate.passed and jitter.passed is False  # a few 3 ms late samples: SHOULD only
    rate, jitter = conformance.check_rate([0, MS], 1e-3)
    assert rate.passed is False and jitter.passed is None


def test_pairing_names_the_offset() -> None:
    pressure = [k * MS for k in range(100)]
    assert conformance.check_pairing(pressure, pressure, 1e-3).passed
    own = conformance.check_pairing(pressure, [s + 20_000 for s in pressure], 1e-3)
    assert own.passed is False and "+0.02 ms" in own.detail
    apart = conformance.check_pairing(pressure, [s + 600_000 for s in pressure], 1e-3)
    assert apart.passed is False and "-0.4 ms" in apart.detail  # the nearest: the previous one
    assert conformance.check_pairing([], [], 1e-3).passed is False


def test_messages_the_tool_lost_do_not_count_against_the_driver() -> None:
    pressure = [k * MS for k in range(100)]
    received = [s for k, s in enumerate(pressure) if k % 10 < 7]  # 30 % lost at the tool
    result = conformance.check_pairing(pressure, received, 1e-3)
    assert result.passed, result.detail
    assert "70 of the 70" in result.detail


def test_monotonic_and_clock() -> None:
    assert conformance.check_monotonic("pressure", [1, 2, 3]).passed
    back = conformance.check_monotonic("pressure", [1, 3, 2, 4])
    assert back.passed is False and "1 of 3" in back.detail
    stamps = [k * MS for k in range(100)]
    clock, latency = conformance.check_clock(stamps, [s + 200_000 for s in stamps], 1e-3)
    assert clock.passed and latency.passed
    behind, _ = conformance.check_clock(stamps, [s + 600 * MS for s in stamps], 1e-3)
    assert behind.passed is False and "median age at arrival 600 ms" in behind.detail
    ahead, _ = conformance.check_clock(stamps, [s - 5 * MS for s in stamps], 1e-3)
    assert ahead.passed is False and "lead over arrival 5 ms" in ahead.detail


def test_steps_judge_signs_and_units() -> None:
    good = StepResponse(0.005, 0.0, 0.004, 1e6, 1.1e6, 0.0, 2e-5)
    assert all(r.passed for r in conformance.check_swashplate_step(good, 0.5e5))
    wrong = StepResponse(0.005, 0.0, -0.004, 1e6, 1.1e6, 0.0, 2e-5)
    assert failed_musts(conformance.check_swashplate_step(wrong, 0.5e5)) == {"swashplate sign"}
    degrees = StepResponse(0.005, 0.0, 0.23, 1e6, 1.1e6, 0.0, 2e-5)  # the angle in degrees
    units = {r.name: r.passed for r in conformance.check_swashplate_step(degrees, 0.5e5)}
    assert units["swashplate sign"] and units["swashplate units"] is False
    volts = StepResponse(0.5, 0.0, 0.5, 1e6, 1.1e6, 0.0, 0.0)  # spool reported in V, not m
    assert "spool sign and units" in failed_musts(conformance.check_valve_step(volts, 1e-4, 0.5e5))
    assert not failed_musts(
        conformance.check_valve_step(StepResponse(0.5, 0, 5e-5, 1e6, 1.1e6, 0, 0), 1e-4, 0.5e5)
    )


def test_command_timeout_and_newest_only() -> None:
    times = [k * 0.01 for k in range(30)]
    safe = [-5e-5 if t < 0.12 else 0.0 for t in times]
    assert conformance.check_command_timeout(-5e-5, times, safe, 0.1, 0.1).passed
    held = conformance.check_command_timeout(-5e-5, times, [-5e-5] * 30, 0.1, 0.1)
    assert held.passed is False and "at most 200 ms allowed" in held.detail
    assert conformance.check_newest_only(0.005, [0.0, 1e-4, 0.0]).passed
    assert conformance.check_newest_only(0.005, [0.0, 3e-3]).passed is False


def test_exit_status_and_table() -> None:
    ok = CheckResult("rate", MUST, True, "1 ms")
    warn = CheckResult("jitter", conformance.SHOULD, False, "big")
    bad = CheckResult("paired stamps", MUST, False, "0 of 9")
    assert conformance.exit_status([ok, warn]) == 0
    assert conformance.exit_status([ok, bad]) == 1
    text = conformance.table([ok, warn, bad])
    assert "| jitter | SHOULD | warn | big |" in text
    assert "| paired stamps | MUST | FAIL | 0 of 9 |" in text


def test_usage_errors_exit_2(capsys) -> None:
    assert driver_check.main(["--alpha-step", "1"]) == 2
    assert "--alpha-step 1 rad must be in (0, u_alpha_max = 0.1]" in capsys.readouterr().err
    assert driver_check.main(["--rise", "20"]) == 2
    assert "--rise 20 bar must be below --max-rise 10" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        driver_check.main(["--no-such-option"])
    assert exit_info.value.code == 2


# ------------------------------------------------------------------------------ live drivers


def test_a_driver_to_the_contract_passes(ros_context) -> None:
    driver = ContractDriver(ros_context, namespace=NS, rate_hz=1 / TS)
    try:
        results = check_driver(ros_context, options(), [driver])
    finally:
        driver.destroy_node()
    assert failed_musts(results) == set(), conformance.table(results)
    assert conformance.exit_status(results) == 0
    # every check ran, in order, at its level, and judged something
    expected = [(n, level) for n, level in conformance.CHECKS.items() if n != "samples"]
    assert [(r.name, r.level) for r in results] == expected
    assert all(r.passed is not None for r in results)


@pytest.mark.parametrize(
    ("fault", "named"),
    [
        ({"paired": False}, "paired stamps"),
        ({"rate_hz": 0.5 / TS}, "rate"),
        ({"command_timeout_s": None}, "command timeout"),
        ({"swashplate_sign": -1.0}, "swashplate sign"),
        ({"newest_only": False}, "newest command only"),
    ],
    ids=["unpaired", "half-rate", "no-timeout", "wrong-sign", "older-commands"],
)
def test_a_broken_driver_fails_the_named_must(ros_context, fault, named: str) -> None:
    driver = ContractDriver(ros_context, namespace=NS, **{"rate_hz": 1 / TS, **fault})
    try:
        results = check_driver(ros_context, options(), [driver])
        pressure = driver.pressure
    finally:
        driver.destroy_node()
    assert named in failed_musts(results), conformance.table(results)
    assert {(r.name, r.level) for r in results} <= set(conformance.CHECKS.items())
    assert conformance.exit_status(results) == 1
    assert 0.5e6 < pressure < 2.2e6  # the excitation stayed small (the press started at 10 bar)


def test_a_controller_on_the_topic_is_a_usage_error(ros_context) -> None:
    driver = ContractDriver(ros_context, namespace=NS, rate_hz=1 / TS)
    controller = Node("pressure_controller", namespace=NS, context=ros_context)
    controller.create_publisher(JointState, topics.ACTUATOR_COMMAND, 10)
    try:
        with pytest.raises(ValueError, match=r"1 other publisher.*stop the controller"):
            check_driver(ros_context, options(wait=5.0), [driver, controller])
    finally:
        driver.destroy_node()
        controller.destroy_node()


def test_no_driver_is_a_must_failure(ros_context) -> None:
    results = check_driver(ros_context, options(wait=0.3))
    assert [r.name for r in results] == ["samples"] and results[0].passed is False


def _press_plant(ros_context) -> PressPlantNode:
    return PressPlantNode(
        context=ros_context,
        cli_args=["--ros-args", "-r", f"__ns:={NS}"],
        parameter_overrides=overrides(
            {"timing_mode": "realtime", "step_period": TS, "diagnostic_period": 0.2}
        ),
    )


def test_press_plant_passes_every_check_but_the_clock(ros_context) -> None:
    """The reference driver, realtime at the declared Ts of 10 ms.

    Its stamps are epoch + k Ts (k the steps taken): on a loaded machine the executor skips
    ticks and the stamps fall behind the system clock, which the clock check reports.
    """
    plant = _press_plant(ros_context)
    try:
        results = check_driver(ros_context, options(), [plant])
    finally:
        plant.destroy_node()
    assert failed_musts(results) <= {"system clock"}, conformance.table(results)
    reports = next(r for r in results if r.name == "reports")
    assert reports.passed


@pytest.mark.parametrize(
    ("fault", "status", "says"),
    [({}, 0, "every MUST passed"), ({"swashplate_sign": -1.0}, 1, "MUST failed: swashplate sign")],
    ids=["good", "wrong-sign"],
)
def test_the_command_line_against_a_driver_in_another_process(
    ros_context, fault, status: int, says: str
) -> None:
    """``hydro-press-driver-check`` as a process: the table on stdout, the exit status."""
    driver = ContractDriver(ros_context, namespace=NS, **{"rate_hz": 1 / TS, **fault})
    executor = make_executor(ros_context)
    executor.add_node(driver)
    command = [sys.executable, "-m", "hydro_press_control.cli.driver_check"]
    args = ["--namespace", NS, "--ts", str(TS), "--duration", "0.5", "--wait", "30"]
    process = subprocess.Popen(
        command + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + 120.0
        while process.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        out, err = process.communicate(timeout=10.0)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
        executor.remove_node(driver)
        driver.destroy_node()
        executor.shutdown()
    assert process.returncode == status, out + err
    assert out.startswith("| requirement | level | result | measured |")
    assert says in err
