"""The driver Protocol, the registry, the mock driver (over the simulator) and the topics driver.

The topics driver is tested against a fake robot in-process: a helper node publishes the robot's
``JointState`` and ``Odometry`` and listens to the neck ``JointTrajectory`` and the walk ``Path``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory

from gaze_nav.conversions.time import stamp_to_ns
from gaze_nav.core.kobian import HeadGeometry, camera_poses
from gaze_nav.drivers.base import (
    DRIVERS,
    DriverSettings,
    KobianDriver,
    TopicsDriverTopics,
    make_driver,
)
from gaze_nav.drivers.mock import MockDriver
from gaze_nav.drivers.topics import TopicsDriver, neck_trajectory
from gaze_nav.geometry import matrix_to_quat, planar_transform, quat_to_matrix, rot_z, yaw_of
from gaze_nav.ros.qos import LATCHED_QOS, SENSOR_QOS
from gaze_nav.sim.render import StereoRig
from gaze_nav.sim.scenario import ScenarioError, parse_scenario
from gaze_nav.sim.world import Simulator

GEOMETRY = HeadGeometry()
EMPTY_ROOM = {"name": "empty", "room": {"size_m": [6.0, 6.0], "wall_height_m": 2.5},
              "robot": {"x": 0.0, "y": 0.0, "yaw_deg": 0.0}, "goal": {"x": 2.0, "y": 0.0}, "obstacles": []}
TOPICS = TopicsDriverTopics(neck_command_topic="/fake_robot/neck", joint_states_topic="/fake_robot/joints",
                            odom_topic="/fake_robot/odom", walk_path_topic="/fake_robot/walk",
                            stereo_prefix="/fake_robot/stereo")


def small_mock() -> MockDriver:
    """A mock driver in an empty room with a tiny (cheap to render) rig."""
    rig = StereoRig(width=32, height=24, baseline_m=GEOMETRY.baseline_m)
    return MockDriver(Simulator(parse_scenario(EMPTY_ROOM), GEOMETRY, rig))


# ------------------------------------------------------------------------------------ registry
def test_registry_names_the_two_drivers_and_rejects_unknown_ones():
    assert set(DRIVERS) == {"mock", "topics"}
    with pytest.raises(ValueError, match=r"unknown driver 'bogus'.*\['mock', 'topics'\]"):
        make_driver("bogus", None, DriverSettings(geometry=GEOMETRY))


def test_mock_factory_loads_the_scenario_and_names_the_bad_field(tmp_path):
    good = tmp_path / "room.yaml"
    good.write_text(
        "name: tiny\nroom: {size_m: [4.0, 4.0], wall_height_m: 2.0}\nrobot: {x: 0.5, y: -0.2, yaw_deg: 90}\n"
        "goal: {x: 1.0, y: 1.0}\nobstacles: []\n"
    )
    settings = DriverSettings(geometry=GEOMETRY, scenario_path=str(good), camera_frames=("cam_l", "cam_r"))
    driver = make_driver("mock", None, settings)
    assert isinstance(driver, MockDriver) and isinstance(driver, KobianDriver)
    assert driver.simulator.scenario.name == "tiny"
    np.testing.assert_allclose(driver.T_odom_base(), planar_transform(0.5, -0.2, math.pi / 2), atol=1e-12)
    left, right = driver.camera_models()
    assert (left.frame_id, right.frame_id) == ("cam_l", "cam_r")
    assert -right.P[0, 3] / right.P[0, 0] == pytest.approx(GEOMETRY.baseline_m)

    bad = tmp_path / "bad.yaml"
    box = "obstacles:\n  - {type: box, center: [1, 1, 0.2], size: [0.5, 0.5]}"
    bad.write_text(good.read_text().replace("obstacles: []", box))
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]\.size"):
        make_driver("mock", None, DriverSettings(geometry=GEOMETRY, scenario_path=str(bad)))


def test_mock_factory_default_is_the_paper_room():
    driver = make_driver("mock", None, DriverSettings(geometry=GEOMETRY))
    assert driver.simulator.scenario.name == "paper"
    assert driver.simulator.scenario.goal == pytest.approx((3.0, 2.0))


# ------------------------------------------------------------------------------------ mock driver
def test_mock_clock_restarts_at_a_given_time():
    driver = small_mock()
    driver.set_time_ns(1_765_000_000_000_000_000)  # a live bridge: the system time at start
    driver.step(0.1)
    assert driver.time_ns() == 1_765_000_000_100_000_000
    with pytest.raises(ValueError):
        driver.set_time_ns(0)


def test_mock_moves_the_neck_at_the_speed_limit_and_walks_the_path():
    driver = small_mock()
    start_ns = driver.time_ns()
    assert start_ns > 0 and driver.ready() and driver.simulated
    driver.set_neck_target(math.radians(45.0), math.radians(-10.0))
    # 360 deg/s^2: yaw reaches the 90 deg/s limit after 0.25 s and 11.25 deg; the 10 deg of pitch ramp
    # up for sqrt(10 / 360) = 0.1667 s, rounded up to 0.167 s (whole milliseconds), and brake as long:
    # at 0.25 s, 0.084 s of braking at 10 deg / 0.167^2 are left
    driver.step(0.25)
    yaw, pitch = driver.neck_angles()
    assert yaw == pytest.approx(math.radians(11.25), abs=1e-9)
    assert pitch == pytest.approx(-math.radians(10.0) * (1.0 - 0.5 * (0.084 / 0.167) ** 2), abs=1e-9)
    assert driver.time_ns() == start_ns + 250_000_000
    left, right = driver.camera_poses_base()
    expected_left, expected_right = camera_poses(GEOMETRY, yaw, pitch)
    np.testing.assert_allclose(left, expected_left)
    np.testing.assert_allclose(right, expected_right)

    times = np.array([0.0, 2.0, 4.0])
    poses = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.6, 0.0, 0.0]])
    driver.follow_path(times, poses, driver.time_ns())
    for _ in range(4):
        driver.step(0.5)
    assert driver.T_odom_base()[0, 3] == pytest.approx(0.3, abs=1e-6)
    driver.step(3.0)
    assert driver.T_odom_base()[:2, 3] == pytest.approx([0.6, 0.0], abs=1e-6)
    assert driver.diagnostics() == {"collided": False, "reached_goal": False, "walking": False}

    left_img, right_img = driver.render()
    assert left_img.shape == right_img.shape == (24, 32) and left_img.dtype == np.uint8


# ------------------------------------------------------------------------------------ topics driver
def test_neck_trajectory_is_timed_by_the_speed_limit():
    msg = neck_trajectory(["a", "b"], (0.0, 0.1), (0.5, -0.1), max_speed_rad_s=1.0, stamp_ns=3_000_000_001)
    assert msg.joint_names == ["a", "b"] and stamp_to_ns(msg.header.stamp) == 3_000_000_001
    (point,) = msg.points
    assert list(point.positions) == [0.5, -0.1]
    assert point.time_from_start.sec == 0 and point.time_from_start.nanosec == 500_000_000


class FakeRobot:
    """The robot side of the topics driver: publishes its state, records what it is sent."""

    def __init__(self, ros):
        self.ros = ros
        self.joints = ros.publisher(TOPICS.joint_states_topic, JointState)
        self.odom = ros.publisher(TOPICS.odom_topic, Odometry)
        self.neck = ros.collect(TOPICS.neck_command_topic, JointTrajectory)
        self.walk = ros.collect(TOPICS.walk_path_topic, Path, qos=LATCHED_QOS)
        self.stereo = [ros.publisher(f"{TOPICS.stereo_prefix}/{side}/{kind}", msg_type, SENSOR_QOS)
                       for side, kind, msg_type in (("left", "image_rect", Image), ("right", "image_rect", Image),
                                                    ("left", "camera_info", CameraInfo),
                                                    ("right", "camera_info", CameraInfo))]

    def send_stereo(self, stamp_ns):
        """A (tiny) stereo set stamped ``stamp_ns``: two images and two camera infos."""
        header = Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9))
        for pub, msg in zip(self.stereo, (Image(header=header, height=2, width=2, encoding="mono8", step=2,
                                                data=bytes(4)),
                                          Image(header=header, height=2, width=2, encoding="mono8", step=2,
                                                data=bytes(4)),
                                          CameraInfo(header=header), CameraInfo(header=header))):
            pub.publish(msg)

    def send_joints(self, names, positions, stamp_ns):
        msg = JointState(name=list(names), position=[float(p) for p in positions])
        msg.header.stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
        self.joints.publish(msg)

    def send_odom(self, x, y, yaw, stamp_ns, z=0.0):
        msg = Odometry()
        msg.header.stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
        msg.header.frame_id, msg.child_frame_id = "odom", "base_link"
        msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z = x, y, z
        q = matrix_to_quat(rot_z(yaw))
        o = msg.pose.pose.orientation
        o.x, o.y, o.z, o.w = q
        self.odom.publish(msg)


@pytest.fixture
def robot_and_driver(ros):
    robot = FakeRobot(ros)
    rejected: list[tuple[str, str]] = []
    driver_node = ros.node(Node, name="driver_host")
    settings = DriverSettings(geometry=GEOMETRY, joint_names=("neck_yaw", "neck_pitch"), topics=TOPICS)
    driver = make_driver("topics", driver_node, settings, lambda key, msg: rejected.append((key, msg)))
    assert isinstance(driver, TopicsDriver) and isinstance(driver, KobianDriver)
    assert ros.spin_until(lambda: robot.joints.get_subscription_count() > 0
                          and robot.odom.get_subscription_count() > 0
                          and all(pub.get_subscription_count() > 0 for pub in robot.stereo)
                          and driver._neck_pub.get_subscription_count() > 0)
    return robot, driver, rejected


def test_topics_driver_reads_the_robot_state(ros, robot_and_driver):
    robot, driver, rejected = robot_and_driver
    assert not driver.ready() and not driver.simulated and driver.render() is None
    robot.send_joints(["arm", "neck_pitch", "neck_yaw"], [1.0, 0.2, -0.3], 5_000_000_000)
    robot.send_odom(1.5, -0.5, 0.7, 5_100_000_000, z=0.02)
    assert ros.spin_until(driver.ready)
    assert driver.neck_angles() == pytest.approx((-0.3, 0.2))
    np.testing.assert_allclose(driver.T_odom_base(), planar_transform(1.5, -0.5, 0.7), atol=1e-12)
    assert driver.time_ns() == 5_100_000_000
    left, right = driver.camera_poses_base()
    expected_left, expected_right = camera_poses(GEOMETRY, -0.3, 0.2)
    np.testing.assert_allclose(left, expected_left)
    np.testing.assert_allclose(right, expected_right)
    assert rejected == []

    # bad robot messages are rejected and change nothing
    robot.send_joints(["neck_yaw"], [0.5], 6_000_000_000)
    robot.send_joints(["neck_yaw", "neck_pitch"], [float("nan"), 0.0], 6_000_000_000)
    robot.send_odom(float("nan"), 0.0, 0.0, 6_000_000_000)
    assert ros.spin_until(lambda: len(rejected) == 3)
    assert sorted(key for key, _ in rejected) == ["joint_state_missing_joint", "joint_state_nan",
                                                  "odometry_invalid"]
    assert driver.neck_angles() == pytest.approx((-0.3, 0.2))
    np.testing.assert_allclose(driver.T_odom_base(), planar_transform(1.5, -0.5, 0.7), atol=1e-12)
    assert driver.time_ns() == 5_100_000_000


def test_topics_driver_sends_neck_trajectories_and_walk_paths(ros, robot_and_driver):
    robot, driver, _ = robot_and_driver
    robot.send_joints(["neck_yaw", "neck_pitch"], [0.0, 0.0], 5_000_000_000)
    robot.send_odom(0.0, 0.0, 0.0, 5_000_000_000)
    assert ros.spin_until(driver.ready)
    driver.set_neck_target(math.radians(45.0), math.radians(10.0))
    assert ros.spin_until(lambda: len(robot.neck) == 1)
    (command,) = robot.neck
    assert list(command.joint_names) == ["neck_yaw", "neck_pitch"]
    assert list(command.points[0].positions) == pytest.approx([math.radians(45.0), math.radians(10.0)])
    duration = command.points[0].time_from_start
    assert duration.sec + duration.nanosec * 1e-9 == pytest.approx(0.5, abs=1e-8)  # 45 deg at 90 deg/s

    times = np.array([0.0, 1.0, 2.5])
    poses = np.array([[0.0, 0.0, 0.0], [0.15, 0.0, 0.1], [0.3, 0.05, -0.2]])
    driver.follow_path(times, poses, 7_000_000_000)
    assert ros.spin_until(lambda: len(robot.walk) == 1)
    (path,) = robot.walk
    assert path.header.frame_id == "odom" and stamp_to_ns(path.header.stamp) == 7_000_000_000
    assert [stamp_to_ns(p.header.stamp) for p in path.poses] == [7_000_000_000, 8_000_000_000, 9_500_000_000]
    for pose, (x, y, yaw) in zip(path.poses, poses):
        o = pose.pose.orientation
        assert (pose.pose.position.x, pose.pose.position.y) == pytest.approx((x, y))
        assert yaw_of(quat_to_matrix(o.x, o.y, o.z, o.w)) == pytest.approx(yaw)


def test_topics_driver_interpolates_delayed_joint_states_to_the_image_stamp(ros, robot_and_driver):
    robot, driver, rejected = robot_and_driver
    sets = []
    driver.set_stereo_handler(lambda stamp, base, cameras, stereo: sets.append((stamp, base, cameras, stereo)))
    t = 10_000_000_000
    robot.send_joints(["neck_yaw", "neck_pitch"], [0.10, 0.20], t - 10_000_000)
    robot.send_odom(1.0, 0.0, 0.0, t - 20_000_000)
    robot.send_stereo(t)  # the images come before the state at their stamp (delayed joint states)
    assert ros.spin_until(lambda: driver.diagnostics()["stereo_sets_waiting"] == 1)
    assert sets == []
    robot.send_joints(["neck_yaw", "neck_pitch"], [0.12, 0.18], t + 10_000_000)
    robot.send_odom(1.04, 0.02, 0.1, t + 20_000_000)
    assert ros.spin_until(lambda: len(sets) == 1)
    stamp, base, (left, right), stereo = sets[0]
    assert stamp == t and stereo.stamp_ns == t and stereo.left_image.width == 2
    np.testing.assert_allclose(base, planar_transform(1.02, 0.01, 0.05), atol=1e-12)
    expected_left, expected_right = camera_poses(GEOMETRY, 0.11, 0.19)  # interpolated, not the newest
    np.testing.assert_allclose(left, expected_left, atol=1e-12)
    np.testing.assert_allclose(right, expected_right, atol=1e-12)
    diagnostics = driver.diagnostics()
    assert diagnostics["image_joint_gap_ms"] == 10.0 and diagnostics["image_odom_gap_ms"] == 20.0
    assert rejected == []

    # joint states 40 ms either side of the image (> the 25 ms tolerance): refused, not handed over
    t2 = t + 1_000_000_000
    robot.send_joints(["neck_yaw", "neck_pitch"], [0.12, 0.18], t2 - 40_000_000)
    robot.send_odom(1.04, 0.02, 0.1, t2 - 5_000_000)
    robot.send_stereo(t2)
    robot.send_joints(["neck_yaw", "neck_pitch"], [0.14, 0.18], t2 + 40_000_000)
    robot.send_odom(1.06, 0.02, 0.1, t2 + 5_000_000)
    assert ros.spin_until(lambda: len(rejected) == 1)
    assert rejected[0][0] == "image_joint_gap" and "40.0 ms away" in rejected[0][1]
    assert "image not used" in rejected[0][1] and len(sets) == 1
    assert driver.diagnostics()["image_joint_gap_ms"] == 40.0

    # joint states stop: the sets wait, then the oldest beyond MAX_PENDING_SETS is refused
    from gaze_nav.drivers.topics import MAX_PENDING_SETS

    for k in range(1, MAX_PENDING_SETS + 3):
        robot.send_stereo(t2 + k * 33_000_000)
        expected = min(k, MAX_PENDING_SETS)
        assert ros.spin_until(lambda: driver.diagnostics()["stereo_sets_waiting"] == expected  # noqa: B023
                              and len(rejected) == 1 + max(0, k - MAX_PENDING_SETS))  # noqa: B023
    assert [key for key, _ in rejected[1:]] == ["image_state_missing"] * 2 and len(sets) == 1
