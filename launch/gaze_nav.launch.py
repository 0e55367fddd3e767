"""The gaze_nav graph for a full ROS 2 install: ``ros2 launch gaze_nav gaze_nav.launch.py``.

Arguments: ``strategy:=active|target|random`` (gaze_node), ``scenario:=FILE`` (kobian_bridge's room and
the goal; default the installed ``config/scenarios/paper.yaml``), ``walk:=true|false`` (kobian_bridge),
``params_file:=FILE`` (default the installed ``config/gaze_nav.yaml``) and ``rviz:=true`` (RViz2 with
``config/gaze_nav.rviz``). The goal of the scenario is published on ``/goal_pose`` (latched) by
``gaze-nav-bringup --goal-only``; ``gaze-nav-bringup`` itself runs the same graph without ``launch``.
"""

from launch.actions import DeclareLaunchArgument, ExecuteProcess, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import EnvironmentVariable, LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

#: The five node executables (executable name = node name = YAML key), in start order.
NODES = ("kobian_bridge", "stereo_node", "occupancy_node", "planner_node", "gaze_node")


def generate_launch_description() -> LaunchDescription:
    """Declare the arguments, then one ``Node`` per executable with the params file and overrides."""
    share = FindPackageShare("gaze_nav")
    params_file = LaunchConfiguration("params_file")
    scenario = LaunchConfiguration("scenario")
    overrides = {
        "kobian_bridge": {
            "scenario": ParameterValue(scenario, value_type=str),
            "walk": ParameterValue(LaunchConfiguration("walk"), value_type=bool),
        },
        "gaze_node": {"strategy": ParameterValue(LaunchConfiguration("strategy"), value_type=str)},
    }
    actions = [
        DeclareLaunchArgument("strategy", default_value="active", choices=["active", "target", "random"],
                              description="gaze strategy: the paper's active gaze or a baseline"),
        DeclareLaunchArgument("scenario",
                              default_value=PathJoinSubstitution([share, "config", "scenarios", "paper.yaml"]),
                              description="scenario file (room, robot start, goal, obstacles)"),
        DeclareLaunchArgument("walk", default_value="false", choices=["true", "false"],
                              description="the simulated robot walks along the planned path"),
        DeclareLaunchArgument("params_file",
                              default_value=PathJoinSubstitution([share, "config", "gaze_nav.yaml"]),
                              description="parameters file of all nodes"),
        DeclareLaunchArgument("rviz", default_value="false", choices=["true", "false"],
                              description="start RViz2 with config/gaze_nav.rviz"),
        # DDS stays on this machine unless the caller chose otherwise.
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE",
                               EnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", default_value="LOCALHOST")),
    ]
    for name in NODES:
        parameters = [params_file]
        if name in overrides:
            parameters.append(overrides[name])
        actions.append(Node(package="gaze_nav", executable=name, name=name, parameters=parameters,
                            output="screen", emulate_tty=True))
    actions.append(ExecuteProcess(
        cmd=["gaze-nav-bringup", "--goal-only", "--config", params_file, "--scenario", scenario],
        name="goal_publisher", output="screen"))
    actions.append(Node(package="rviz2", executable="rviz2", name="rviz2", output="screen",
                        arguments=["-d", PathJoinSubstitution([share, "config", "gaze_nav.rviz"])],
                        condition=IfCondition(LaunchConfiguration("rviz"))))
    return LaunchDescription(actions)
