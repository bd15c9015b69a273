"""The package's build files: setup.py, setup.cfg, package.xml and the ament resource marker."""

from __future__ import annotations

import configparser
import importlib
import runpy
import xml.etree.ElementTree as ET
from functools import cache
from pathlib import Path
from typing import Any

import pytest
import setuptools
import yaml

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "hydro_press_control"
SHARE = f"share/{PACKAGE}"

NODE_EXECUTABLES = (
    "press_plant",
    "pressure_controller",
    "reference_governor",
    "pressure_profile",
    "bag_recorder",
)
CLI_PROGRAMS = (
    "hydro-press-sim",
    "hydro-press-demo",
    "hydro-press-analyze",
    "hydro-press-bound",
    "hydro-press-study",
    "hydro-press-foxglove",
    "hydro-press-live-view",
    "hydro-press-driver-check",
    "hydro-press-identify",
    "hydro-press-tune",
)
NODE_CONFIG_FILES = ("plant.yaml", "controller.yaml", "governor.yaml")
EXEC_DEPENDS = (
    "rclpy",
    "std_msgs",
    "sensor_msgs",
    "rosgraph_msgs",
    "std_srvs",
    "rcl_interfaces",
    "python3-numpy",
    "python3-yaml",
    "python3-numba",
    "python3-matplotlib",
    "python3-scipy",
    "python3-rosbags-pip",
)
ROS_WHEEL_PREFIX = "ros-"


@cache
def setup_kwargs() -> dict[str, Any]:
    """The keyword arguments that setup.py passes to ``setuptools.setup`` (nothing is built)."""
    captured: dict[str, Any] = {}
    original = setuptools.setup
    mp = pytest.MonkeyPatch()
    try:
        mp.chdir(REPO)
        mp.setattr(setuptools, "setup", lambda **kwargs: captured.update(kwargs))
        runpy.run_path(str(REPO / "setup.py"), run_name="__main__")
    finally:
        mp.undo()
    assert setuptools.setup is original
    return captured


def console_scripts() -> dict[str, str]:
    """Console script name -> ``module:function`` from setup.py."""
    scripts = {}
    for line in setup_kwargs()["entry_points"]["console_scripts"]:
        name, _, target = line.partition("=")
        scripts[name.strip()] = target.strip()
    return scripts


def data_files() -> dict[str, list[str]]:
    """Install directory -> source files, from setup.py's data_files."""
    merged: dict[str, list[str]] = {}
    for directory, files in setup_kwargs()["data_files"]:
        merged.setdefault(directory, []).extend(files)
    return merged


@cache
def package_xml() -> ET.Element:
    return ET.parse(REPO / "package.xml").getroot()


def test_console_scripts_are_the_documented_set() -> None:
    assert set(console_scripts()) == set(NODE_EXECUTABLES) | set(CLI_PROGRAMS)


@pytest.mark.parametrize("script", NODE_EXECUTABLES + CLI_PROGRAMS)
def test_console_script_resolves_to_callable_main(script: str) -> None:
    target = console_scripts()[script]
    module_name, _, attribute = target.partition(":")
    assert attribute == "main", f"{script} -> {target}: the entry function must be main"
    assert module_name.startswith(f"{PACKAGE}."), target
    module = importlib.import_module(module_name)
    assert callable(getattr(module, attribute, None)), f"{module_name} has no callable main()"


def test_packages_found_include_subpackages() -> None:
    packages = set(setup_kwargs()["packages"])
    assert {PACKAGE, f"{PACKAGE}.nodes", f"{PACKAGE}.bag", f"{PACKAGE}.cli"} <= packages
    assert all(p == PACKAGE or p.startswith(f"{PACKAGE}.") for p in packages), packages


def test_package_xml_is_format_3_ament_python() -> None:
    root = package_xml()
    assert root.tag == "package"
    assert root.get("format") == "3"
    assert root.findtext("name") == PACKAGE
    assert [e.text for e in root.findall("buildtool_depend")] == ["ament_python"]
    assert root.findtext("export/build_type") == "ament_python"
    assert root.findtext("license")
    assert root.find("maintainer") is not None and root.find("maintainer").get("email")


def test_package_xml_declares_required_dependencies() -> None:
    root = package_xml()
    exec_deps = {e.text for e in root.findall("exec_depend")} | {
        e.text for e in root.findall("depend")
    }
    missing = [d for d in EXEC_DEPENDS if d not in exec_deps]
    assert not missing, f"package.xml lacks exec dependencies {missing}"
    assert "python3-pytest" in {e.text for e in root.findall("test_depend")}


def test_rosbags_rosdep_key_is_defined() -> None:
    rules = yaml.safe_load((REPO / "rosdep.yaml").read_text(encoding="utf-8"))
    assert rules["python3-rosbags-pip"]["ubuntu"]["pip"]["packages"] == ["rosbags"]


def test_versions_agree() -> None:
    import hydro_press_control

    xml_version = package_xml().findtext("version")
    assert xml_version == setup_kwargs()["version"] == hydro_press_control.__version__


def test_ament_index_marker_is_installed() -> None:
    marker = f"resource/{PACKAGE}"
    assert (REPO / marker).is_file()
    assert data_files()["share/ament_index/resource_index/packages"] == [marker]
    assert "package.xml" in data_files()[SHARE]


@pytest.mark.parametrize("name", NODE_CONFIG_FILES)
def test_node_config_file_is_installed(name: str) -> None:
    path = REPO / "config" / name
    assert path.is_file(), f"config/{name} is missing"
    assert f"config/{name}" in data_files()[f"{SHARE}/config"]
    document = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert isinstance(document, dict) and document, f"config/{name} has no node section"
    for node, section in document.items():
        assert "ros__parameters" in section, f"config/{name}: {node} has no ros__parameters"


@pytest.mark.parametrize(
    ("pattern", "directory"),
    [
        ("config/*.yaml", f"{SHARE}/config"),
        ("config/profiles/*.yaml", f"{SHARE}/config/profiles"),
        ("launch/*.launch.py", f"{SHARE}/launch"),
    ],
)
def test_every_data_file_on_disk_is_installed(pattern: str, directory: str) -> None:
    on_disk = sorted(str(p.relative_to(REPO)) for p in REPO.glob(pattern))
    assert sorted(data_files().get(directory, [])) == on_disk


def test_listed_data_files_exist() -> None:
    for directory, files in data_files().items():
        for name in files:
            assert (REPO / name).is_file(), f"{name} (installed to {directory}) does not exist"


def test_requirements_keep_ros_wheels_optional() -> None:
    requires = setup_kwargs()["install_requires"]
    assert {"numpy", "pyyaml", "numba", "rosbags", "matplotlib", "scipy"} <= set(requires)
    assert not [r for r in requires if r.startswith(ROS_WHEEL_PREFIX)], requires
    extras = setup_kwargs()["extras_require"]
    assert "ros-jazzy-rclpy[fastrtps]" in extras["ros"]
    assert {"ros-jazzy-std-msgs", "ros-jazzy-sensor-msgs", "ros-jazzy-rosgraph-msgs"} <= set(
        extras["ros"]
    )
    assert "pytest" in extras["test"]
    assert [r for r in extras["test"] if r.startswith("ruff")], extras["test"]
    assert [r for r in extras["test"] if r.startswith("mypy")], extras["test"]


def test_the_package_ships_its_types() -> None:
    """PEP 561: ``py.typed`` is in the package and installed with it."""
    assert (REPO / PACKAGE / "py.typed").is_file()
    assert "py.typed" in setup_kwargs()["package_data"][PACKAGE]


def test_setup_cfg_installs_executables_where_ros2_run_looks() -> None:
    config = configparser.ConfigParser(interpolation=None)
    config.read(REPO / "setup.cfg", encoding="utf-8")
    assert config["develop"]["script_dir"] == f"$base/lib/{PACKAGE}"
    assert config["install"]["install_scripts"] == f"$base/lib/{PACKAGE}"


# ------------------------------------------------------------------ the launch plan's arguments


def test_launch_plan_namespace_use_sim_time_and_params_file(tmp_path) -> None:
    from hydro_press_control.nodes.launch_plan import press_nodes

    extra = tmp_path / "paper.yaml"
    extra.write_text(
        "/**/pressure_controller:\n  ros__parameters:\n    k1: 150.0\n"
        "reference_governor:\n  ros__parameters:\n    setpoint_max: 1.5e+7\n"
    )
    plan = {
        n.executable: n
        for n in press_nodes(namespace="press1/", use_sim_time="true", params_file=extra)
    }
    controller = plan["pressure_controller"]
    assert controller.fully_qualified_name == "/press1/pressure_controller"
    assert controller.params_files[-1] == extra
    args = controller.ros_arguments()
    assert args[:3] == ["--ros-args", "-r", "__ns:=/press1"]
    assert args.count("--params-file") == 3  # the package's controller.yaml, nodes.yaml, extra
    assert [path.name for path in controller.params_files] == [
        "controller.yaml",
        "nodes.yaml",
        "paper.yaml",
    ]
    # reference_governor: is /reference_governor for rcl, not /press1/reference_governor
    assert extra not in plan["reference_governor"].params_files
    assert plan["pressure_profile"].parameters["use_sim_time"] is True
    assert "use_sim_time" not in plan["press_plant"].parameters


def test_launch_plan_refuses_a_params_file_for_no_node(tmp_path) -> None:
    from hydro_press_control.nodes.launch_plan import press_nodes
    from hydro_press_control.parameters import ParameterError

    other = tmp_path / "other.yaml"
    other.write_text("camera_driver:\n  ros__parameters:\n    fps: 30\n")
    with pytest.raises(ParameterError, match="has no section for any node of the run"):
        press_nodes(params_file=other)
    with pytest.raises(ParameterError, match="not a valid name token"):
        press_nodes(namespace="press-1")
    with pytest.raises(ParameterError, match="use_sim_time"):
        press_nodes(use_sim_time="yes")
