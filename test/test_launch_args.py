"""Launch arguments → node parameters: the mapping, and rclpy nodes started with exactly its files."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from gaze_nav import launch_args
from gaze_nav.launch_args import LaunchArgumentError, launch_plan, node_parameters

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "gaze_nav.yaml"
CORRIDOR = ROOT / "config" / "scenarios" / "corridor.yaml"
PAPER = ROOT / "config" / "scenarios" / "paper.yaml"


def _resolved_parameters(node_name: str, ros_arguments: list[str]) -> dict[str, object]:
    """Start node ``node_name`` (own Context) with ``ros_arguments``; the parameter values it ends up with."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    context = Context()
    rclpy.init(args=ros_arguments, context=context)
    try:
        node = Node(node_name, context=context, automatically_declare_parameters_from_overrides=True)
        try:
            return {name: parameter.value for name, parameter in node._parameters.items()}
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_mapping_of_the_arguments():
    assert node_parameters(strategy="random", walk="true", scenario="/s/corridor.yaml") == {
        "kobian_bridge": {"walk": True, "scenario": "/s/corridor.yaml"}, "gaze_node": {"strategy": "random"}}
    assert node_parameters() == {}  # empty: the params file's values stay
    assert node_parameters(walk="False") == {"kobian_bridge": {"walk": False}}
    with pytest.raises(LaunchArgumentError, match=r"strategy:='sideways': expected one of active, target, random"):
        node_parameters(strategy="sideways")
    with pytest.raises(LaunchArgumentError, match="walk:='maybe': expected true or false"):
        node_parameters(walk="maybe")


def test_plan_gives_each_node_the_shipped_file_then_its_own_overrides(tmp_path):
    plan = launch_plan({"walk": "true", "strategy": "random", "scenario": str(CORRIDOR),
                        "params_file": str(CONFIG), "tf": "false"}, directory=tmp_path)
    by_name = {node.name: node for node in plan.nodes}
    assert list(by_name) == list(launch_args.NODES)
    assert all(node.executable == node.name for node in plan.nodes)
    overrides = plan.overrides_file
    assert by_name["kobian_bridge"].params_files == (str(CONFIG), overrides)
    assert by_name["gaze_node"].params_files == (str(CONFIG), overrides)
    assert by_name["planner_node"].params_files == (str(CONFIG),)
    assert yaml.safe_load(Path(overrides).read_text()) == {
        "kobian_bridge": {"ros__parameters": {"walk": True, "scenario": str(CORRIDOR)}},
        "gaze_node": {"ros__parameters": {"strategy": "random"}},
    }
    # the goal publisher takes the goal of the same room
    assert plan.goal_command == ("gaze-nav-bringup", "--goal-only", "--config", str(CONFIG),
                                 "--scenario", str(CORRIDOR))
    assert by_name["kobian_bridge"].ros_arguments() == ["--ros-args", "--params-file", str(CONFIG),
                                                        "--params-file", overrides]
    assert not plan.tf and not plan.rviz


def test_nodes_started_with_the_plan_get_the_launch_arguments(tmp_path):
    """What rclpy resolves from exactly the plan's files: the arguments win over the file's node blocks."""
    plan = launch_plan({"walk": "true", "strategy": "random", "scenario": str(CORRIDOR),
                        "params_file": str(CONFIG), "tf": "false"}, directory=tmp_path)
    by_name = {node.name: node for node in plan.nodes}
    shipped = yaml.safe_load(CONFIG.read_text())
    assert shipped["kobian_bridge"]["ros__parameters"]["walk"] is False  # the file says otherwise
    assert shipped["gaze_node"]["ros__parameters"]["strategy"] == "active"

    bridge = _resolved_parameters("kobian_bridge", by_name["kobian_bridge"].ros_arguments())
    assert bridge["walk"] is True
    assert bridge["scenario"] == str(CORRIDOR)
    assert bridge["driver"] == shipped["kobian_bridge"]["ros__parameters"]["driver"]  # the rest: the file's
    assert bridge["odom_frame"] == shipped["/**"]["ros__parameters"]["odom_frame"]
    gaze = _resolved_parameters("gaze_node", by_name["gaze_node"].ros_arguments())
    assert gaze["strategy"] == "random"
    assert gaze["window_s"] == shipped["gaze_node"]["ros__parameters"]["window_s"]
    planner = _resolved_parameters("planner_node", by_name["planner_node"].ros_arguments())
    assert "strategy" not in planner and "walk" not in planner


def test_the_wildcard_override_loses_to_the_node_block(tmp_path):
    """Why the overrides are keyed by node name: under ``/**`` (launch_ros' dict parameters, or a plain
    ``-p strategy:=random``) they lose to the shipped file's ``gaze_node`` block."""
    wildcard = tmp_path / "wildcard.yaml"
    wildcard.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"strategy": "random"}}}))
    args = ["--ros-args", "--params-file", str(CONFIG), "--params-file", str(wildcard)]
    assert _resolved_parameters("gaze_node", args)["strategy"] == "active"
    plain = ["--ros-args", "--params-file", str(CONFIG), "-p", "strategy:=random"]
    assert _resolved_parameters("gaze_node", plain)["strategy"] == "active"
    qualified = ["--ros-args", "--params-file", str(CONFIG), "-p", "gaze_node:strategy:=random"]
    assert _resolved_parameters("gaze_node", qualified)["strategy"] == "random"


def test_real_gaze_node_takes_the_strategy(tmp_path):
    """The node class itself (not only rclpy's resolution) ends up with the launch argument."""
    import rclpy
    from rclpy.context import Context

    from gaze_nav.nodes.gaze_node import GazeNode

    plan = launch_plan({"strategy": "random", "params_file": str(CONFIG), "tf": "false"}, directory=tmp_path)
    (gaze,) = [node for node in plan.nodes if node.name == "gaze_node"]
    context = Context()
    rclpy.init(args=gaze.ros_arguments(), context=context)
    try:
        node = GazeNode(context=context)
        try:
            assert node.get_parameter("strategy").value == "random"
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_empty_arguments_write_no_file_and_keep_the_file_values(tmp_path):
    plan = launch_plan({"params_file": str(CONFIG), "scenario": str(PAPER), "tf": "false"}, directory=tmp_path)
    assert plan.overrides == {"kobian_bridge": {"scenario": str(PAPER)}}
    plan = launch_plan({"params_file": str(CONFIG), "tf": "false"}, directory=tmp_path / "none")
    assert plan.overrides_file is None and all(node.params_files == (str(CONFIG),) for node in plan.nodes)
    assert plan.goal_command == ("gaze-nav-bringup", "--goal-only", "--config", str(CONFIG))
    with pytest.raises(LaunchArgumentError, match="params_file is empty"):
        launch_plan({"tf": "false"})
    with pytest.raises(LaunchArgumentError, match=r"rviz:='maybe': expected one of 'true', 'false'"):
        launch_plan({"params_file": str(CONFIG), "rviz": "maybe"})


def test_tf_option(monkeypatch, tmp_path):
    monkeypatch.setattr(launch_args, "tf2_msgs_available", lambda: False)
    assert launch_args.tf_enabled("auto") is False
    assert launch_args.tf_enabled("false") is False
    with pytest.raises(LaunchArgumentError, match="tf:=true: tf2_msgs is not installed"):
        launch_args.tf_enabled("true")
    monkeypatch.setattr(launch_args, "tf2_msgs_available", lambda: True)
    assert launch_args.tf_enabled("auto") is True
    plan = launch_plan({"params_file": str(CONFIG)}, directory=tmp_path)
    assert plan.tf and plan.nodes[-1].name == "tf_relay" and plan.nodes[-1].params_files == (str(CONFIG),)
