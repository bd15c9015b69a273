"""bag_recorder's parameters: declared from RecorderNodeParameters, values from config/."""

from __future__ import annotations

import re
from pathlib import Path

from rclpy.context import Context
from rclpy.parameter import Parameter

from hydro_press_control.node_parameters import RecorderNodeParameters
from hydro_press_control.nodes.bag_recorder import BagRecorder
from hydro_press_control.nodes.ros_parameters import effective_parameters_yaml
from hydro_press_control.ros_yaml import parse_node_parameters


def test_the_recorder_declares_its_set_read_only_with_the_files_defaults(
    ros_context: Context, tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)  # the default bag goes into the working directory
    node = BagRecorder(context=ros_context)
    try:
        specs = RecorderNodeParameters.specs()
        declared = set(node.list_parameters([], 0).names)
        assert set(specs) <= declared
        described = node.describe_parameters(list(specs))
        assert all(d.read_only for d in described)
        defaults = RecorderNodeParameters.default()
        config = node.parameters.config.node
        for name in specs:
            if name != "output":
                assert getattr(config, name) == getattr(defaults, name), name
        # the file's pattern, expanded at start-up; ros2 param get shows the name made
        assert re.fullmatch(r"hydro_press_\d{4}_\d\d_\d\d-\d\d_\d\d_\d\d", config.output)
        assert node.get_parameter("output").value == config.output
        assert node.bag_path == Path(config.output)
        # an empty topics stays a string array without a value, as before: not in the text
        assert node.get_parameter_or("topics").type_ == Parameter.Type.NOT_SET
        name, published = parse_node_parameters(effective_parameters_yaml(node))
        assert name == "bag_recorder" and "topics" not in published
        assert published["qos_depth"] == defaults.qos_depth
        refused = node.set_parameters([Parameter("stop_after_s", value=5.0)])[0]
        assert not refused.successful and "read-only" in refused.reason
    finally:
        node.destroy_node()


def test_given_topics_and_an_integer_for_a_float_are_taken(
    ros_context: Context, tmp_path: Path
) -> None:
    node = BagRecorder(
        context=ros_context,
        parameter_overrides=[
            Parameter("output", value=str(tmp_path / "bag")),
            Parameter("topics", value=["pressure", "custom/topic"]),
            Parameter("stop_after_s", value=30),
        ],
    )
    try:
        assert node.parameters.config.node.topics == ("pressure", "custom/topic")
        assert node.get_parameter("topics").value == ["pressure", "custom/topic"]
        assert set(node._subscriptions_by_topic) == {"/pressure"}
        assert set(node._pending) == {"/custom/topic"}  # type from the graph, later
        assert node.get_parameter("stop_after_s").value == 30.0
    finally:
        node.destroy_node()


def test_a_pattern_given_for_output_is_named_by_the_start_time(
    ros_context: Context, tmp_path: Path
) -> None:
    """config/nodes.yaml passed as a parameter file gives its pattern: not a literal name."""
    pattern = str(tmp_path / RecorderNodeParameters.default().output)
    node = BagRecorder(
        context=ros_context, parameter_overrides=[Parameter("output", value=pattern)]
    )
    try:
        assert "%" not in str(node.bag_path)
        assert re.fullmatch(r"hydro_press_\d{4}_\d\d_\d\d-\d\d_\d\d_\d\d", node.bag_path.name)
        assert node.bag_path.parent == tmp_path
    finally:
        node.destroy_node()
