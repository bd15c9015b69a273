"""The ROS parameter file module: rcl's matching rules, reading, checking and writing."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from hydro_press_control import ros_yaml
from hydro_press_control.errors import ParameterError
from hydro_press_control.parameters import ControllerParameters

FILE = """\
/**:
  ros__parameters:
    use_sim_time: true
    shared: 1
/**/pressure_controller:
  ros__parameters:
    k1: 100.0
press1:
  pressure_controller:
    ros__parameters:
      k1: 200.0
      observer: {gain: 5e-8}
/press1/*:
  ros__parameters:
    shared: 2
pressure_controller:
  ros__parameters:
    k1: 300.0
"""


@pytest.mark.parametrize(
    ("section", "node", "expected"),
    [
        ("/**", "/pressure_controller", True),
        ("/**", "/a/b/pressure_controller", True),
        ("/**/pressure_controller", "/pressure_controller", True),
        ("/**/pressure_controller", "/press1/pressure_controller", True),
        ("/**/pressure_controller", "/press1/press_plant", False),
        ("pressure_controller", "/pressure_controller", True),
        ("pressure_controller", "/press1/pressure_controller", False),
        ("/press1/*", "/press1/pressure_controller", True),
        ("/press1/*", "/press1/a/pressure_controller", False),
        ("/press1/pressure_controller", "/press2/pressure_controller", False),
        ("/pressure.controller", "/pressureXcontroller", False),  # no regex leaks
    ],
)
def test_matches_as_rcl(section: str, node: str, expected: bool) -> None:
    assert ros_yaml.matches(section, node) is expected


def test_sections_apply_in_file_order_for_each_node(tmp_path: Path) -> None:
    path = tmp_path / "p.yaml"
    path.write_text(FILE)
    sections = ros_yaml.check_structure(path)
    assert [s.key for s in sections] == [
        "/**",
        "/**/pressure_controller",
        "press1/pressure_controller",
        "/press1/*",
        "pressure_controller",
    ]
    assert ros_yaml.load_parameter_file(path, "/press1/pressure_controller") == {
        "use_sim_time": True,
        "shared": 2,
        "k1": 200.0,
        "observer.gain": 5e-8,  # a float as rcl reads it, flattened with a dot
    }
    assert ros_yaml.load_parameter_file(path, "pressure_controller") == {
        "use_sim_time": True,
        "shared": 1,
        "k1": 300.0,
    }
    only = tmp_path / "only.yaml"
    only.write_text("pressure_controller:\n  ros__parameters:\n    k1: 300.0\n")
    with pytest.raises(ParameterError, match="has no section for /press1/pressure_controller"):
        ros_yaml.load_parameter_file(only, "/press1/pressure_controller")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("- a\n- b\n", "a parameter file is a mapping"),
        ("node:\n  k: 1\n", "'node/k' must be a mapping"),
        ("node:\n  ros__parameters:\n    k: [1, a]\n", "scalar or a list of scalars"),
        ("node:\n  ros__parameters: {}\n  x: 1\n", "mixes 'ros__parameters' with x"),
        ("node: {ros__parameters: {k: 1}\n", "malformed YAML"),
    ],
)
def test_what_rcl_cannot_read_is_named(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ParameterError, match=message) as err:
        ros_yaml.check_structure(path)
    assert str(path) in str(err.value)


def test_a_file_that_is_not_utf8_is_named(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"node:\n  ros__parameters:\n    k: \xff\n")
    with pytest.raises(ParameterError, match="is not UTF-8 text"):
        ros_yaml.read_yaml(path)


def test_one_node_text_parses_to_its_name_and_flat_values() -> None:
    name, values = ros_yaml.parse_node_parameters(
        "/press1/pressure_controller:\n  ros__parameters:\n    a: {b: 1e6}\n"
    )
    assert name == "pressure_controller" and values == {"a.b": 1e6}
    with pytest.raises(ParameterError, match="where: expected 'node_name: ros__parameters"):
        ros_yaml.parse_node_parameters("a: 1\nb: 2\n", "where")
    with pytest.raises(ParameterError, match="section 'a' has no 'ros__parameters' mapping"):
        ros_yaml.parse_node_parameters("a: 1\n")


def test_a_written_set_reads_back_the_same(tmp_path: Path) -> None:
    params = ControllerParameters.default()
    text = ros_yaml.dump_parameters(params.NODE_NAME, params.to_dict())
    assert text == params.to_ros_yaml()
    path = tmp_path / "c.yaml"
    path.write_text(text)
    assert ControllerParameters.from_file(path) == params


def test_a_written_file_keeps_its_nodes_in_order(tmp_path: Path) -> None:
    text = ros_yaml.dump_parameter_file({"b": {"x": 1}, "/ns/a": {"y": "s"}})
    path = tmp_path / "two.yaml"
    path.write_text(text)
    assert [s.name for s in ros_yaml.check_structure(path)] == ["/b", "/ns/a"]
    assert ros_yaml.load_parameter_file(path, "/ns/a") == {"y": "s"}


scalars = (
    st.floats(allow_nan=False, allow_infinity=False)
    | st.integers(-(2**63), 2**63 - 1)
    | st.booleans()
    | st.text(max_size=20)
)


@given(st.dictionaries(st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True), scalars))
@example({"a": "0E0", "b": "1e6", "c": "-.5", "d": ".inf"})  # strings rcl would read as floats
def test_dump_then_parse_is_the_identity(values: dict[str, object]) -> None:
    """Any flat set of scalars survives writing and reading, each value with its type.

    The suite draws the same cases in every run (profile ``suite`` of ``test/conftest.py``:
    derandomized), plus its examples; to search for new failing cases run
    ``pytest test/test_ros_yaml.py --hypothesis-profile=explore`` (random, 1000 cases; add
    ``--hypothesis-seed=N`` to replay a run) and add what it finds as an ``@example``.
    """
    name, back = ros_yaml.parse_node_parameters(ros_yaml.dump_parameters("/n", values))
    assert name == "n" and back == values
    assert all(type(back[k]) is type(v) for k, v in values.items())


def test_the_module_imports_no_rclpy() -> None:
    code = (
        "import sys, hydro_press_control.ros_yaml, hydro_press_control.bag.provenance; "
        "assert not [m for m in sys.modules if m.split('.')[0] == 'rclpy'], 'rclpy imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
