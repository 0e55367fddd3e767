"""The gaze_nav graph for a full ROS 2 install: ``ros2 launch gaze_nav gaze_nav.launch.py``.

Arguments (``ros2 launch gaze_nav gaze_nav.launch.py --show-args``): ``strategy:=active|target|random``
(gaze_node), ``walk:=true|false`` and ``scenario:=FILE`` (kobian_bridge; the scenario's goal is
published on ``/goal_pose``, latched, by ``gaze-nav-bringup --goal-only`` with the same file; default the
installed ``config/scenarios/paper.yaml``), ``params_file:=FILE`` (default the installed
``config/gaze_nav.yaml``), ``tf:=auto|true|false`` (``tf_relay``: the transform topics on ``/tf``) and
``rviz:=true`` (RViz2 with ``config/gaze_nav.rviz``). An empty ``strategy``/``walk`` keeps the params
file's value.

The arguments reach the nodes they name through a generated params file keyed by the node's name,
given after ``params_file`` (see :mod:`gaze_nav.launch_args`: a ``/**`` override loses to the file's
per-node block). ``gaze-nav-bringup`` runs the same graph without ``launch``.
"""

from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction, SetEnvironmentVariable
from launch.substitutions import EnvironmentVariable, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription


def _graph(context, *_args, **_kwargs):
    """The nodes, with every launch argument resolved (plain Python: :func:`gaze_nav.launch_args.launch_plan`)."""
    from gaze_nav.launch_args import launch_plan

    plan = launch_plan(dict(context.launch_configurations))
    actions = [Node(package="gaze_nav", executable=node.executable, name=node.name,
                    parameters=list(node.params_files), output="screen", emulate_tty=True)
               for node in plan.nodes]
    actions.append(ExecuteProcess(cmd=list(plan.goal_command), name="goal_publisher", output="screen"))
    if plan.rviz:
        rviz_config = PathJoinSubstitution([FindPackageShare("gaze_nav"), "config", "gaze_nav.rviz"])
        actions.append(Node(package="rviz2", executable="rviz2", name="rviz2", output="screen",
                            arguments=["-d", rviz_config]))
    return actions


def generate_launch_description() -> LaunchDescription:
    """Declare the arguments, then build the nodes once they are resolved."""
    from gaze_nav.launch_args import ARGUMENTS

    share = FindPackageShare("gaze_nav")
    defaults = {
        "scenario": PathJoinSubstitution([share, "config", "scenarios", "paper.yaml"]),
        "params_file": PathJoinSubstitution([share, "config", "gaze_nav.yaml"]),
    }
    actions = []
    for name, (default, choices, description) in ARGUMENTS.items():
        kwargs = {"choices": list(choices)} if choices else {}
        actions.append(DeclareLaunchArgument(name, default_value=defaults.get(name, default),
                                             description=description, **kwargs))
    # DDS stays on this machine unless the caller chose otherwise.
    actions.append(SetEnvironmentVariable(
        "ROS_AUTOMATIC_DISCOVERY_RANGE", EnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE",
                                                             default_value="LOCALHOST")))
    actions.append(OpaqueFunction(function=_graph))
    return LaunchDescription(actions)
