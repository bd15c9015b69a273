"""Parameter handling of the nodes: descriptors, ``ros2 param set`` checks, start-up checks."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from helpers import Log
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_msgs.msg import String

from hydro_press_control.nodes.pressure_controller import PressureControllerNode
from hydro_press_control.nodes.reference_governor import ReferenceGovernorNode
from hydro_press_control.nodes.ros_parameters import LATCHED_QOS, NodeStartupError
from hydro_press_control.nodes.spinning import make_executor
from hydro_press_control.parameters import ControllerParameters, config_dir

REPO = Path(__file__).resolve().parents[1]


def spin_until(executor, done, timeout_s: float = 10.0) -> None:
    import time

    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
    assert done(), "timed out"


class Services:
    """A client node talking to a node's real parameter services, as ``ros2 param`` does."""

    def __init__(self, context, executor, target: str) -> None:
        self.node = Node("param_client", context=context)
        executor.add_node(self.node)
        self.executor = executor
        self.client = AsyncParameterClient(self.node, target)
        assert self.client.wait_for_services(timeout_sec=120.0)

    def set(self, **values):
        future = self.client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        self.executor.spin_until_future_complete(future, timeout_sec=120.0)
        return future.result().results

    def get(self, name: str):
        future = self.client.get_parameters([name])
        self.executor.spin_until_future_complete(future, timeout_sec=120.0)
        return future.result().values[0]


@pytest.fixture
def controller(ros_context):
    node = PressureControllerNode(context=ros_context)
    executor = make_executor(ros_context)
    executor.add_node(node)
    services = Services(ros_context, executor, node.get_fully_qualified_name())
    yield node, services
    services.node.destroy_node()
    node.destroy_node()


def test_a_node_without_parameter_file_runs_on_the_package_defaults(controller) -> None:
    node, _ = controller
    assert node.parameters.config.core == ControllerParameters.default()
    assert node.get_parameter("k1").value == ControllerParameters.default().k1


def test_descriptors_carry_unit_range_and_type(controller) -> None:
    node, _ = controller
    desc = node.describe_parameter("k1")
    assert "(12)" in desc.description and "[1/s]" in desc.description
    assert desc.type == ParameterType.PARAMETER_DOUBLE
    assert desc.floating_point_range[0].from_value == pytest.approx(1e-3)
    assert desc.floating_point_range[0].to_value == pytest.approx(1e6)
    assert "1/s" in desc.additional_constraints
    assert node.describe_parameter("Ts").read_only
    assert "lockstep" in node.describe_parameter("timing_mode").additional_constraints


def test_out_of_range_set_is_refused_through_the_parameter_service(controller) -> None:
    node, services = controller
    (result,) = services.set(k1=-5.0)
    assert not result.successful
    assert "k1" in result.reason
    k1 = ControllerParameters.default().k1
    assert node.get_parameter("k1").value == k1
    assert node.controller.params.k1 == k1


def test_cross_check_refused_and_value_kept(controller) -> None:
    node, _ = controller
    result = node.set_parameters_atomically(
        [Parameter("u_v_min", value=0.0), Parameter("u_v_max", value=0.0)]
    )
    assert not result.successful
    assert "u_v_min must be below u_v_max" in result.reason
    assert node.get_parameter("u_v_max").value == 10.0


def test_valid_set_reaches_the_core_and_an_integer_is_taken_as_float(controller) -> None:
    node, services = controller
    (result,) = services.set(k1=300)  # `ros2 param set ... k1 300` sends an integer
    assert result.successful, result.reason
    assert services.get("k1").double_value == 300.0
    assert node.controller.params.k1 == 300.0


def test_read_only_parameter_refused(controller) -> None:
    node, services = controller
    (result,) = services.set(Ts=2e-3)
    assert not result.successful
    assert "read-only" in result.reason
    assert node.controller.params.Ts == 1e-3


def test_effective_parameters_are_latched_and_republished(ros_context, controller) -> None:
    _node, services = controller
    texts: list[str] = []
    listener = Node("listener", context=ros_context)
    services.executor.add_node(listener)
    listener.create_subscription(
        String,
        "/pressure_controller/effective_parameters",
        lambda m: texts.append(m.data),
        LATCHED_QOS,
    )
    spin_until(services.executor, lambda: len(texts) >= 1)  # published before we subscribed
    first = yaml.safe_load(texts[-1])["/pressure_controller"]["ros__parameters"]
    assert first["k1"] == ControllerParameters.default().k1
    assert first["timing_mode"] == "lockstep"
    services.set(c1=12.0)
    spin_until(services.executor, lambda: len(texts) >= 2)
    assert yaml.safe_load(texts[-1])["/pressure_controller"]["ros__parameters"]["c1"] == 12.0
    listener.destroy_node()


def test_governor_mode_switch_and_refused_mode(ros_context) -> None:
    node = ReferenceGovernorNode(context=ros_context)
    try:
        result = node.set_parameters([Parameter("mode", value="fast")])[0]
        assert not result.successful
        assert "mode" in result.reason and "smooth" in result.reason
        assert node.governor.mode == "smooth"
        assert node.set_parameters([Parameter("mode", value="nominal")])[0].successful
        assert node.governor.mode == "nominal"
    finally:
        node.destroy_node()


def test_governor_follows_the_controllers_parameter_changes(ros_context) -> None:
    executor = make_executor(ros_context)
    controller = PressureControllerNode(context=ros_context)
    governor = ReferenceGovernorNode(context=ros_context)
    for node in (controller, governor):
        executor.add_node(node)
    try:
        assert controller.set_parameters([Parameter("k1", value=150.0)])[0].successful
        spin_until(executor, lambda: governor.controller_parameters.k1 == 150.0)
        assert governor.governor.controller_params.k1 == 150.0
    finally:
        governor.destroy_node()
        controller.destroy_node()


# ------------------------------------------------------------------ start-up checks


def controller_yaml(tmp_path: Path, **changes) -> Path:
    """config/controller.yaml with some values changed (None: the key removed)."""
    data = yaml.safe_load((config_dir() / "controller.yaml").read_text())
    params = data["/**/pressure_controller"]["ros__parameters"]
    for key, value in changes.items():
        if value is None:
            del params[key]
        else:
            params[key] = value
    path = tmp_path / "controller.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def start_controller(ros_context, path: Path) -> None:
    node = PressureControllerNode(
        context=ros_context, cli_args=["--ros-args", "--params-file", str(path)]
    )
    node.destroy_node()


def test_package_file_starts_the_node(ros_context) -> None:
    start_controller(ros_context, config_dir() / "controller.yaml")


def test_paper_file_starts_controller_and_governor_on_the_papers_design(ros_context) -> None:
    paper = str(config_dir() / "paper.yaml")
    args = ["--ros-args", "--params-file", paper]
    controller = PressureControllerNode(context=ros_context, cli_args=args)
    governor = ReferenceGovernorNode(
        context=ros_context, cli_args=[*args, "-p", f"controller_parameters_file:={paper}"]
    )
    try:
        assert controller.controller.params.allocator == "midrange"
        assert controller.controller.params.observer_flow == "demand"
        assert governor.governor.params.rate_bound == 8e6
        assert governor.governor.params.prediction_horizon == 0.3
        assert governor.governor.controller_params.allocator == "midrange"
    finally:
        controller.destroy_node()
        governor.destroy_node()


def test_a_file_with_one_key_overrides_that_key_and_keeps_the_defaults(
    ros_context, tmp_path
) -> None:
    path = tmp_path / "k1.yaml"
    path.write_text("/**/pressure_controller:\n  ros__parameters:\n    k1: 300.0\n")
    node = PressureControllerNode(
        context=ros_context, cli_args=["--ros-args", "--params-file", str(path)]
    )
    try:
        core = node.parameters.config.core
        assert core.k1 == 300.0
        assert core.replace(k1=ControllerParameters.default().k1) == ControllerParameters.default()
    finally:
        node.destroy_node()


def test_an_override_of_an_undeclared_name_is_warned_by_name(ros_context, capfd) -> None:
    node = PressureControllerNode(
        context=ros_context, cli_args=["--ros-args", "-p", "kl:=400.0", "-p", "k1:=300.0"]
    )
    try:
        assert node.parameters.config.core.k1 == 300.0
        log = Log(capfd)
        assert log.has("undeclared parameter(s) kl "), log.text
        assert "k1," not in log.text.split("undeclared parameter(s)")[1].split("(known")[0]
    finally:
        node.destroy_node()


def test_unknown_key_is_named(ros_context, tmp_path) -> None:
    path = controller_yaml(tmp_path, k_one=3.0)
    with pytest.raises(NodeStartupError, match=r"unknown parameter.*k_one"):
        start_controller(ros_context, path)


def test_out_of_range_value_in_file_is_named(ros_context, tmp_path) -> None:
    path = controller_yaml(tmp_path, k1=-1.0)
    with pytest.raises(NodeStartupError, match="'k1'"):
        start_controller(ros_context, path)


def test_integer_for_a_float_in_file_is_taken_as_float_as_at_run_time(
    ros_context, tmp_path
) -> None:
    path = controller_yaml(tmp_path, c1=10)
    node = PressureControllerNode(
        context=ros_context, cli_args=["--ros-args", "--params-file", str(path)]
    )
    try:
        assert node.get_parameter("c1").type_ == Parameter.Type.DOUBLE
        assert node.parameters.config.core.c1 == 10.0
    finally:
        node.destroy_node()


def test_inconsistent_set_in_file_is_refused(ros_context, tmp_path) -> None:
    path = controller_yaml(tmp_path, u_alpha_min=0.0, u_alpha_max=0.0)
    with pytest.raises(NodeStartupError, match="u_alpha_min must be below u_alpha_max"):
        start_controller(ros_context, path)


def run_controller_executable(path: Path) -> subprocess.CompletedProcess[str]:
    """The ``pressure_controller`` executable started on the parameter file ``path``."""
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "hydro_press_control.nodes.pressure_controller",
            "--ros-args",
            "--params-file",
            str(path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        check=False,
    )


def test_executable_exits_with_a_message_naming_file_and_key(tmp_path) -> None:
    broken = tmp_path / "broken.yaml"
    broken.write_text("pressure_controller:\n  ros__parameters:\n    k1: [200.0\n")
    unknown = controller_yaml(tmp_path, k_two=1.0)
    for path, expected in ((broken, "malformed YAML in"), (unknown, "k_two")):
        run = run_controller_executable(path)
        assert run.returncode == 2, run.stderr
        assert expected in run.stderr and str(path) in run.stderr


# ------------------------------------------------------------------ files matched as rcl does


def _controller_values(**changes) -> dict:
    data = yaml.safe_load((config_dir() / "controller.yaml").read_text())
    values = data["/**/pressure_controller"]["ros__parameters"]
    values.update(changes)
    return values


def _namespaced_controller(ros_context, path: Path, namespace: str = "/press1"):
    return PressureControllerNode(
        context=ros_context,
        namespace=namespace,
        cli_args=["--ros-args", "--params-file", str(path)],
    )


@pytest.mark.parametrize(
    "key",
    [
        "/**/pressure_controller",
        "/press1/pressure_controller",
        "press1/pressure_controller",
        "/*/pressure_controller",
        "/**",
    ],
)
def test_namespaced_node_takes_the_sections_rcl_gives_it(ros_context, tmp_path, key) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump({key: {"ros__parameters": _controller_values(k1=150.0)}}))
    node = _namespaced_controller(ros_context, path)
    try:
        assert node.parameters.config.core.k1 == 150.0
    finally:
        node.destroy_node()


def test_nested_namespace_keys_match(ros_context, tmp_path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(
        yaml.safe_dump(
            {"press1": {"pressure_controller": {"ros__parameters": _controller_values(k1=150.0)}}}
        )
    )
    node = _namespaced_controller(ros_context, path)
    try:
        assert node.parameters.config.core.k1 == 150.0
    finally:
        node.destroy_node()


def test_namespaced_node_with_a_node_name_keyed_file_warns_and_names_the_fix(
    ros_context, tmp_path, capfd
) -> None:
    """rcl reads ``pressure_controller:`` as ``/pressure_controller``: not this node."""
    path = tmp_path / "p.yaml"
    path.write_text(
        yaml.safe_dump({"pressure_controller": {"ros__parameters": _controller_values(k1=150.0)}})
    )
    node = _namespaced_controller(ros_context, path)
    try:
        # what rcl gives it: nothing, so the package default, not the file's 150
        assert node.parameters.config.core.k1 == ControllerParameters.default().k1 != 150.0
    finally:
        node.destroy_node()
    err = capfd.readouterr().err
    assert "has no section for /press1/pressure_controller" in err
    assert "found: pressure_controller (= /pressure_controller)" in err
    assert "'/**/pressure_controller'" in err and "'/press1/pressure_controller'" in err


def test_a_file_for_another_node_is_not_accepted_silently(ros_context, tmp_path, capfd) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("press_plant:\n  ros__parameters:\n    mass: 900.0\n")
    node = PressureControllerNode(
        context=ros_context, cli_args=["--ros-args", "--params-file", str(path)]
    )
    node.destroy_node()
    assert "has no section for /pressure_controller (found: press_plant" in capfd.readouterr().err


def test_an_unknown_key_under_the_wildcard_is_warned_about(ros_context, tmp_path, capfd) -> None:
    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n    k_one: 3.0\n    k1: 150.0\n")
    node = PressureControllerNode(
        context=ros_context, cli_args=["--ros-args", "--params-file", str(path)]
    )
    try:
        assert node.parameters.config.core.k1 == 150.0
    finally:
        node.destroy_node()
    assert (
        "section '/**': k_one not parameter(s) of /pressure_controller: ignored"
        in capfd.readouterr().err
    )


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (b"- k1\n- k2\n", "a parameter file is a mapping"),
        (b"pressure_controller:\n  ros__parameters:\n    k1: \xff\xfe\n", "is not UTF-8"),
        (
            "".join("  " * i + f"n{i}:\n" for i in range(40)).encode()
            + b"  " * 40
            + b"ros__parameters: {}\n",
            "nested deeper than",
        ),
        (b"[" * 5000 + b"]" * 5000, "nested"),
        (b"pressure_controller:\n  ros__parameters:\n    k1: {a: [1, x]}\n", "list of scalars"),
    ],
)
def test_files_rcl_cannot_read_end_in_a_clean_error(tmp_path, content, expected) -> None:
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    run = run_controller_executable(path)
    assert run.returncode == 2, run.stderr
    assert expected in run.stderr and str(path) in run.stderr
    assert "Traceback" not in run.stderr
