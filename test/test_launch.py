"""launch_testing: ``gaze_nav.launch.py walk:=true strategy:=random scenario:=corridor.yaml`` on a ROS install.

Run by ``colcon test`` / ``launch_test test/test_launch.py`` where launch_testing is installed; the
plain pytest run (PyPI wheels, no launch) skips it at import. Checks that the launch arguments reach
the nodes they name (``/kobian_bridge`` walk and scenario, ``/gaze_node`` strategy), that the robot
walks (odom moves) in that room towards that room's goal, and that ``/tf`` carries odom → gaze_grid.
"""

from __future__ import annotations

import math
import time
import unittest
from pathlib import Path

import pytest

pytest.importorskip("launch_testing")
pytest.importorskip("launch_ros")

import launch_testing.actions
import launch_testing.asserts
import rclpy
from ament_index_python.packages import get_package_share_directory
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from rcl_interfaces.srv import GetParameters

from launch import LaunchDescription

SHARE = Path(get_package_share_directory("gaze_nav"))
CORRIDOR = SHARE / "config" / "scenarios" / "corridor.yaml"

#: The robot must have walked this far [m] within :data:`WALK_TIMEOUT_S`.
MIN_WALK_M = 0.5
WALK_TIMEOUT_S = 60.0


@pytest.mark.launch_test
def generate_test_description():
    include = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(str(SHARE / "launch" / "gaze_nav.launch.py")),
        launch_arguments={"walk": "true", "strategy": "random", "scenario": str(CORRIDOR)}.items())
    return LaunchDescription([include, launch_testing.actions.ReadyToTest()])


class TestLaunchArguments(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rclpy.init()
        cls.node = rclpy.create_node("gaze_nav_launch_test")

    @classmethod
    def tearDownClass(cls):
        cls.node.destroy_node()
        rclpy.shutdown()

    def _parameters(self, node_name: str, names: list[str]) -> list:
        client = self.node.create_client(GetParameters, f"/{node_name}/get_parameters")
        try:
            self.assertTrue(client.wait_for_service(timeout_sec=30.0), f"/{node_name} has no parameter service")
            future = client.call_async(GetParameters.Request(names=names))
            rclpy.spin_until_future_complete(self.node, future, timeout_sec=10.0)
            self.assertIsNotNone(future.result(), f"/{node_name}: get_parameters timed out")
            return list(future.result().values)
        finally:
            self.node.destroy_client(client)

    def test_arguments_reach_the_nodes(self):
        walk, scenario = self._parameters("kobian_bridge", ["walk", "scenario"])
        self.assertTrue(walk.bool_value)
        self.assertEqual(scenario.string_value, str(CORRIDOR))
        (strategy,) = self._parameters("gaze_node", ["strategy"])
        self.assertEqual(strategy.string_value, "random")

    def test_goal_is_the_corridors(self):
        import yaml
        from geometry_msgs.msg import PoseStamped

        from gaze_nav.ros.qos import LATCHED_QOS

        goals = []
        subscription = self.node.create_subscription(PoseStamped, "/goal_pose", goals.append, LATCHED_QOS)
        try:
            deadline = time.monotonic() + 30.0
            while not goals and time.monotonic() < deadline:
                rclpy.spin_once(self.node, timeout_sec=0.1)
            self.assertTrue(goals, "no /goal_pose")
            expected = yaml.safe_load(CORRIDOR.read_text())["goal"]
            self.assertAlmostEqual(goals[-1].pose.position.x, float(expected["x"]), places=6)
            self.assertAlmostEqual(goals[-1].pose.position.y, float(expected["y"]), places=6)
        finally:
            self.node.destroy_subscription(subscription)

    def test_robot_walks(self):
        from nav_msgs.msg import Odometry

        positions = []
        subscription = self.node.create_subscription(
            Odometry, "/odom", lambda m: positions.append((m.pose.pose.position.x, m.pose.pose.position.y)), 10)
        try:
            deadline = time.monotonic() + WALK_TIMEOUT_S
            walked = 0.0
            while time.monotonic() < deadline:
                rclpy.spin_once(self.node, timeout_sec=0.1)
                if positions:
                    walked = math.dist(positions[0], positions[-1])
                    if walked >= MIN_WALK_M:
                        break
            self.assertGreaterEqual(walked, MIN_WALK_M, f"the robot moved {walked:.2f} m in {WALK_TIMEOUT_S} s")
        finally:
            self.node.destroy_subscription(subscription)

    def test_tf_carries_the_grid_frame(self):
        try:  # tf:=auto relays onto /tf only where tf2_msgs exists (every ROS install)
            from tf2_msgs.msg import TFMessage
        except ImportError:
            self.skipTest("tf2_msgs is not installed: tf:=auto starts no tf_relay")

        from gaze_nav.ros.qos import TRANSFORM_QOS

        children = set()
        subscription = self.node.create_subscription(
            TFMessage, "/tf", lambda m: children.update(t.child_frame_id for t in m.transforms), TRANSFORM_QOS)
        try:
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline and not {"gaze_grid", "base_footprint"} <= children:
                rclpy.spin_once(self.node, timeout_sec=0.1)
            self.assertLessEqual({"gaze_grid", "base_footprint", "camera_left_optical_frame"}, children)
        finally:
            self.node.destroy_subscription(subscription)


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    def test_exit_codes(self, proc_info):
        # SIGINT from launch: every node exits cleanly (rclpy nodes: 0; -2 is SIGINT itself)
        launch_testing.asserts.assertExitCodes(proc_info, allowable_exit_codes=[0, -2, -15])
