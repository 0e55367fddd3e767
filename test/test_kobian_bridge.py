"""Node tests of kobian_bridge: the mock driver in an in-process executor, and the topics driver.

Most tests run the bridge in lockstep over a mock driver with a small (64 × 48 px, cheap to render)
rig in an empty room or the paper's room, and step it explicitly; the camera rate is low, so only
a few frames are rendered. Everything is checked on the published messages: the stereo set and the
transforms share the sim stamp (transforms published first), a gaze target projected through the
published transforms and CameraInfo lands on the image centre, the neck never exceeds its limits or
speed, the base follows a published path, and bad targets and paths change nothing.
"""

from __future__ import annotations

import math
import time
from pathlib import Path as FilePath

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PointStamped, PoseStamped, TransformStamped
from nav_msgs.msg import Odometry, Path
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory

from gaze_nav.conversions.camera_info import camera_info_to_model
from gaze_nav.conversions.image import image_to_array
from gaze_nav.conversions.time import ns_to_stamp, stamp_to_ns
from gaze_nav.conversions.transforms import transform_to_matrix
from gaze_nav.core.kobian import HeadGeometry, clamp_angles, gaze_angles
from gaze_nav.core.neck_trajectory import GRID_S
from gaze_nav.drivers.mock import MockDriver
from gaze_nav.geometry import (
    invert,
    make_transform,
    matrix_to_quat,
    planar_transform,
    rot_y,
    rot_z,
    transform_points,
)
from gaze_nav.nodes.kobian_bridge import PARAMETERS, KobianBridge
from gaze_nav.ros.qos import LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS, TRANSFORM_QOS
from gaze_nav.sim.render import StereoRig, render_view
from gaze_nav.sim.scenario import default_scenario_path, load_scenario, parse_scenario
from gaze_nav.sim.world import EPOCH_NS, Simulator

ROOT = FilePath(__file__).resolve().parents[1]
GEOMETRY = HeadGeometry()
LEFT, RIGHT = "camera_left_optical_frame", "camera_right_optical_frame"
STEREO = {
    "/stereo/left/image_rect": Image,
    "/stereo/right/image_rect": Image,
    "/stereo/left/camera_info": CameraInfo,
    "/stereo/right/camera_info": CameraInfo,
}
EMPTY_ROOM = {"name": "empty", "room": {"size_m": [8.0, 8.0], "wall_height_m": 2.5},
              "robot": {"x": 0.0, "y": 0.0, "yaw_deg": 0.0}, "goal": {"x": 2.0, "y": 0.0}, "obstacles": []}
SPEED_RAD_S = GEOMETRY.max_speed_rad_s
ACCEL_RAD_S2 = GEOMETRY.max_accel_rad_s2


def trapezoid(distance: float, t: float) -> float:
    """Position [rad] at ``t`` [s] of the planner's rest-to-rest move over ``distance`` [rad] at the
    default neck's limits: the time-optimal ramp / coast / brake, each piece rounded up to whole
    milliseconds (``GRID_S``), the coasting speed solved for the distance."""
    d, v, a, g = abs(distance), SPEED_RAD_S, ACCEL_RAD_S2, GRID_S
    peak = min(v, math.sqrt(a * d))
    ramp = math.ceil(peak / a / g - 1e-9) * g
    coast = math.ceil((d - peak * peak / a) / peak / g - 1e-9) * g if peak == v else 0.0
    top = d / (ramp + coast)
    total = 2.0 * ramp + coast
    if t >= total:
        return distance
    if t <= ramp:
        x = 0.5 * top / ramp * t * t
    elif t <= ramp + coast:
        x = 0.5 * top * ramp + top * (t - ramp)
    else:
        x = d - 0.5 * top / ramp * (total - t) ** 2
    return math.copysign(x, distance)


def small_mock(scenario=None) -> MockDriver:
    """A mock driver with a 64 × 48 rig (same 60° field of view and baseline as the real one)."""
    scenario = scenario or parse_scenario(EMPTY_ROOM)
    rig = StereoRig(width=64, height=48, baseline_m=GEOMETRY.baseline_m)
    return MockDriver(Simulator(scenario, GEOMETRY, rig))


def make_bridge(ros, driver=None, **overrides) -> KobianBridge:
    """A lockstep bridge at 2 Hz (a frame every 0.5 s of sim time) over ``driver``."""
    params = {"lockstep": True, "camera_rate_hz": 2.0, **overrides}
    return ros.node(KobianBridge, parameter_overrides=params, driver=driver)


def wait_matched(ros, *publishers) -> None:
    assert ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in publishers))


def point_msg(x, y, z, frame="odom", stamp_ns=0) -> PointStamped:
    msg = PointStamped(header=Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame))
    msg.point.x, msg.point.y, msg.point.z = float(x), float(y), float(z)
    return msg


def transforms_at(transforms: list[TransformStamped], stamp_ns: int) -> dict[tuple[str, str], np.ndarray]:
    """The (parent, child) → matrix of the transforms published with ``stamp_ns``."""
    return {
        (t.header.frame_id, t.child_frame_id): transform_to_matrix(t)
        for t in transforms
        if stamp_to_ns(t.header.stamp) == stamp_ns
    }


# ------------------------------------------------------------------------------------ stereo + transforms
def test_stereo_set_clock_and_transforms_share_the_sim_stamp(ros):
    node = make_bridge(ros, small_mock())
    received = {topic: ros.collect(topic, msg_type, SENSOR_QOS) for topic, msg_type in STEREO.items()}
    transforms = ros.collect("/kobian_bridge/transforms", TransformStamped, TRANSFORM_QOS)
    clock = ros.collect("/clock", Clock)
    # the order the node publishes in: transforms of a stamp must come before its images
    order: list[tuple[str, int]] = []
    for name, pub in [("transform", node._transform_pub)] + [(p.topic_name, p) for p in node._image_pubs]:
        original = pub.publish
        pub.publish = lambda msg, _name=name, _orig=original: (
            order.append((_name, stamp_to_ns(msg.header.stamp))), _orig(msg))
    wait_matched(ros, node._transform_pub, node._clock_pub, *node._image_pubs)

    stamps = [node.step(0.25) for _ in range(4)]  # frames at the 1st and 3rd step (2 Hz)
    assert stamps == [node.driver.time_ns() - 750_000_000 + i * 250_000_000 for i in range(4)]
    frame_stamps = [stamps[0], stamps[2]]
    assert ros.spin_until(
        lambda: all(len(msgs) == 2 for msgs in received.values()) and len(clock) == 4 and len(transforms) == 6
    )
    for topic, msgs in received.items():
        assert [stamp_to_ns(m.header.stamp) for m in msgs] == frame_stamps, topic
        assert all(m.header.frame_id == (LEFT if "left" in topic else RIGHT) for m in msgs), topic
    assert [stamp_to_ns(c.clock) for c in clock] == stamps

    left = camera_info_to_model(received["/stereo/left/camera_info"][0])
    right = camera_info_to_model(received["/stereo/right/camera_info"][0])
    np.testing.assert_array_equal(left.K, right.K)
    assert (left.width, left.height) == (64, 48) and left.P[0, 3] == 0.0
    assert -right.P[0, 3] / right.P[0, 0] == pytest.approx(GEOMETRY.baseline_m)
    image = image_to_array(received["/stereo/left/image_rect"][0])
    assert image.shape == (48, 64) and image.dtype == np.uint8 and image.std() > 0

    # every frame stamp has the three transforms, published before its images
    for stamp in frame_stamps:
        edges = transforms_at(transforms, stamp)
        assert set(edges) == {("odom", "base_footprint"), ("base_footprint", LEFT), ("base_footprint", RIGHT)}
        first_image = order.index(next(o for o in order if o[0] != "transform" and o[1] == stamp))
        assert order.count(("transform", stamp)) == 3
        assert all(order.index(o) < first_image for o in order if o == ("transform", stamp))
    # the published camera poses are those of the neck geometry (a 6.5 cm baseline along optical x)
    edges = transforms_at(transforms, frame_stamps[0])
    right_in_left = invert(edges[("base_footprint", LEFT)]) @ edges[("base_footprint", RIGHT)]
    np.testing.assert_allclose(right_in_left[:3, 3], [GEOMETRY.baseline_m, 0.0, 0.0], atol=1e-9)
    assert edges[("base_footprint", LEFT)][2, 3] == pytest.approx(1.25)


# ------------------------------------------------------------------------------------ gaze
def test_gaze_target_converges_onto_the_image_centre(ros):
    """Paper room; a target 2 m ahead, 1 m left, 0.4 m high ends within 1 px of the left image centre."""
    node = make_bridge(ros, small_mock(load_scenario(default_scenario_path())))
    target = np.array([2.0, 1.0, 0.4])
    infos = ros.collect("/stereo/left/camera_info", CameraInfo, SENSOR_QOS)
    images = ros.collect("/stereo/left/image_rect", Image, SENSOR_QOS)
    transforms = ros.collect("/kobian_bridge/transforms", TransformStamped, TRANSFORM_QOS)
    joints = ros.collect("/joint_states", JointState)
    commands = ros.collect("/kobian_bridge/neck_command", JointTrajectory)
    gaze = ros.publisher("/gaze/target", PointStamped, RELIABLE_QOS)
    wait_matched(ros, gaze, node._transform_pub, node._joint_pub, node._command_pub, node._image_pubs[2])

    gaze.publish(point_msg(*target))
    assert ros.spin_until(lambda: len(commands) == 1)
    yaw, pitch = gaze_angles(GEOMETRY, target)  # the base is at the odom origin
    # a multi-point trajectory from the neck at rest to the target, at rest
    assert list(commands[0].points[0].positions) == [0.0, 0.0]
    assert list(commands[0].points[-1].positions) == pytest.approx([yaw, pitch])
    assert list(commands[0].points[-1].velocities) == [0.0, 0.0]
    assert list(commands[0].joint_names) == ["neck_yaw", "neck_pitch"]

    stamps = [node.step(0.5) for _ in range(2)]  # 0.5 s at 90 deg/s covers the ~37 deg of yaw
    assert ros.spin_until(lambda: len(infos) == len(images) == len(joints) == 2 and len(transforms) == 6)
    assert joints[-1].position.tolist() == pytest.approx([yaw, pitch], abs=1e-9)
    edges = transforms_at(transforms, stamps[-1])
    t_odom_left = edges[("odom", "base_footprint")] @ edges[("base_footprint", LEFT)]
    camera = camera_info_to_model(infos[-1])
    (u, v), = camera.project(transform_points(invert(t_odom_left), target[None]))
    assert abs(u - camera.cx) < 1.0 and abs(v - camera.cy) < 1.0
    assert node.health.snapshot()["gaze_targets"] == 1

    # the published pose + CameraInfo describe what was drawn: a noise-free render from them matches
    # the published image up to the image noise, and the same render one pixel off does not
    scene = node.driver.simulator.scene
    drawn = image_to_array(images[-1]).astype(float)
    expected, _ = render_view(scene, t_odom_left, camera)
    shifted, _ = render_view(scene, t_odom_left @ make_transform(rot_y(1.0 / camera.fx)), camera)
    error = np.abs(drawn - expected).mean()
    assert error < 3.0 < np.abs(drawn - shifted).mean()


def test_neck_respects_limits_and_speed_and_clamps_unreachable_targets(ros):
    node = make_bridge(ros, small_mock(), camera_rate_hz=0.5)
    joints = ros.collect("/joint_states", JointState)
    commands = ros.collect("/kobian_bridge/neck_command", JointTrajectory)
    gaze = ros.publisher("/gaze/target", PointStamped, RELIABLE_QOS)
    wait_matched(ros, gaze, node._joint_pub, node._command_pub)

    gaze.publish(point_msg(0.4, 2.0, 0.2))  # far left and low: yaw ~78 deg, pitch ~ 36 deg
    assert ros.spin_until(lambda: len(commands) == 1)
    raw_yaw, raw_pitch = gaze_angles(GEOMETRY, np.array([0.4, 2.0, 0.2]))
    assert raw_yaw > GEOMETRY.yaw_limits_rad[1]
    yaw, pitch, clamped = clamp_angles(GEOMETRY, raw_yaw, raw_pitch)
    assert clamped and yaw == GEOMETRY.yaw_limits_rad[1]
    assert list(commands[0].points[-1].positions) == pytest.approx([yaw, pitch])
    duration = commands[0].points[-1].time_from_start
    # trapezoidal: the yaw move (the longer one) accelerates for SPEED / ACCEL, coasts, brakes as long
    # (the coasting rounded up to whole milliseconds)
    coast = math.ceil((yaw / SPEED_RAD_S - SPEED_RAD_S / ACCEL_RAD_S2) / GRID_S) * GRID_S
    assert duration.sec + 1e-9 * duration.nanosec == pytest.approx(2 * SPEED_RAD_S / ACCEL_RAD_S2 + coast,
                                                                   abs=1e-9)
    assert node.health.snapshot()["gaze_clamped"] == 1

    dt_s = 0.1
    for _ in range(10):
        node.step(dt_s)
    assert ros.spin_until(lambda: len(joints) == 10)
    positions = np.array([[0.0, 0.0]] + [j.position.tolist() for j in joints])
    steps = np.abs(np.diff(positions, axis=0))
    assert np.all(steps <= SPEED_RAD_S * dt_s + 1e-9)
    assert np.all(positions[:, 0] <= GEOMETRY.yaw_limits_rad[1] + 1e-12)
    low, high = GEOMETRY.pitch_limits_rad
    assert np.all((positions[:, 1] >= low) & (positions[:, 1] <= high))
    assert positions[-1] == pytest.approx([yaw, pitch], abs=1e-9)
    assert list(joints[0].name) == ["neck_yaw", "neck_pitch"]
    # mid-turn (0.5 s to 0.6 s): yaw cruising at the speed limit, pitch braking onto its target
    assert joints[5].velocity.tolist() == pytest.approx(
        [(trapezoid(yaw, 0.6) - trapezoid(yaw, 0.5)) / dt_s, (trapezoid(pitch, 0.6) - trapezoid(pitch, 0.5)) / dt_s],
        abs=1e-6)
    assert joints[5].velocity[0] == pytest.approx(SPEED_RAD_S, rel=1e-3)
    for k in range(10):
        assert joints[k].position.tolist() == pytest.approx(
            [trapezoid(yaw, (k + 1) * dt_s), trapezoid(pitch, (k + 1) * dt_s)], abs=1e-8)

    gaze.publish(point_msg(0.6, 0.0, 0.0))  # the floor just ahead: pitch ~ 68 deg > 50 deg
    assert ros.spin_until(lambda: len(commands) == 2)
    assert commands[1].points[-1].positions[1] == pytest.approx(GEOMETRY.pitch_limits_rad[1])
    assert node.health.snapshot()["gaze_clamped"] == 2


def test_gaze_targets_in_base_and_camera_frames(ros):
    start = {**EMPTY_ROOM, "robot": {"x": 1.0, "y": -0.5, "yaw_deg": 30.0}}
    node = make_bridge(ros, small_mock(parse_scenario(start)))
    transforms = ros.collect("/kobian_bridge/transforms", TransformStamped, TRANSFORM_QOS)
    gaze = ros.publisher("/gaze/target", PointStamped, RELIABLE_QOS)
    wait_matched(ros, gaze, node._transform_pub)
    stamp = node.step(0.5)
    assert ros.spin_until(lambda: len(transforms) == 3)
    edges = transforms_at(transforms, stamp)
    t_odom_base = edges[("odom", "base_footprint")]
    np.testing.assert_allclose(t_odom_base, planar_transform(1.0, -0.5, math.radians(30.0)), atol=1e-9)

    def expected(point_odom):
        point_base = transform_points(invert(t_odom_base), np.asarray(point_odom)[None])[0]
        return clamp_angles(GEOMETRY, *gaze_angles(GEOMETRY, point_base))[:2]

    # base_footprint, stamp 0 = now
    gaze.publish(point_msg(2.0, 0.5, 0.3, frame="base_footprint"))
    assert ros.spin_until(lambda: node.health.snapshot().get("gaze_targets") == 1)
    p_odom = transform_points(t_odom_base, np.array([[2.0, 0.5, 0.3]]))[0]
    assert node.neck_command == pytest.approx(expected(p_odom))
    # right camera frame at the published stamp
    p_cam = np.array([0.3, -0.2, 2.5])
    gaze.publish(point_msg(*p_cam, frame=RIGHT, stamp_ns=stamp))
    assert ros.spin_until(lambda: node.health.snapshot().get("gaze_targets") == 2)
    p_odom = transform_points(t_odom_base @ edges[("base_footprint", RIGHT)], p_cam[None])[0]
    assert node.neck_command == pytest.approx(expected(p_odom))


def test_bad_gaze_targets_are_rejected_and_change_nothing(ros):
    node = make_bridge(ros, small_mock())
    commands = ros.collect("/kobian_bridge/neck_command", JointTrajectory)
    gaze = ros.publisher("/gaze/target", PointStamped, RELIABLE_QOS)
    wait_matched(ros, gaze, node._command_pub)
    gaze.publish(point_msg(2.0, 0.5, 0.5))
    assert ros.spin_until(lambda: len(commands) == 1)
    command = node.neck_command
    stamp = node.step(0.5)

    bad = [
        point_msg(float("nan"), 0.0, 0.5),
        point_msg(1.0, float("inf"), 0.5),
        point_msg(2.0, 0.0, 0.5, frame="map"),
        point_msg(2.0, 0.0, 0.5, frame=""),
        point_msg(0.0, 0.0, 2.0, frame=LEFT, stamp_ns=stamp + 5_000_000_000),  # far beyond the history
        point_msg(0.0, 0.0, 1.15),  # on the neck's yaw axis: no neck angle looks at it
    ]
    for msg in bad:
        gaze.publish(msg)
    assert ros.spin_until(lambda: node.health.snapshot().get("rejected") == len(bad))
    snapshot = node.health.snapshot()
    assert snapshot["rejected.gaze_not_finite"] == 2
    assert snapshot["rejected.gaze_frame"] == 3
    assert snapshot["rejected.gaze_unreachable"] == 1
    node.step(0.5)
    ros.spin_for(0.1)
    assert node.neck_command == command and len(commands) == 1


# ------------------------------------------------------------------------------------ walking
def path_msg(plan_ns: int, times_s, poses, frame="odom") -> Path:
    msg = Path(header=Header(stamp=ns_to_stamp(plan_ns), frame_id=frame))
    for t, (x, y, yaw) in zip(times_s, poses):
        pose = PoseStamped(header=Header(stamp=ns_to_stamp(plan_ns + int(round(t * 1e9))), frame_id=frame))
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        o = pose.pose.orientation
        o.x, o.y, o.z, o.w = matrix_to_quat(rot_z(yaw))
        msg.poses.append(pose)
    return msg


def test_walk_follows_the_published_path_and_keeps_tracking_the_target(ros):
    node = make_bridge(ros, small_mock(), walk=True, camera_rate_hz=0.5)
    odom = ros.collect("/odom", Odometry)
    joints = ros.collect("/joint_states", JointState)
    paths = ros.publisher("/planner/path", Path, LATCHED_QOS)
    gaze = ros.publisher("/gaze/target", PointStamped, RELIABLE_QOS)
    wait_matched(ros, paths, gaze, node._odom_pub)
    target = np.array([3.0, 1.0, 0.3])
    gaze.publish(point_msg(*target))

    # rejected paths first: wrong frame, untimed (pose stamps before the plan time)
    plan_ns = node.driver.time_ns()
    paths.publish(path_msg(plan_ns, [0.0, 1.0], [(0, 0, 0), (0.15, 0, 0)], frame="map"))
    assert ros.spin_until(lambda: node.health.snapshot().get("rejected") == 1)  # depth 1: one at a time
    untimed = path_msg(plan_ns, [0.0, 1.0], [(0, 0, 0), (0.15, 0, 0)])
    for pose in untimed.poses:
        pose.header.stamp = ns_to_stamp(0)
    paths.publish(untimed)
    assert ros.spin_until(lambda: node.health.snapshot().get("rejected") == 2)
    snapshot = node.health.snapshot()
    assert snapshot["rejected.path_frame"] == 1 and snapshot["rejected.path_untimed"] == 1

    # 1 cell (0.15 m) per second along x, then a quarter turn left while moving 0.15 m in y
    times = [0.0, 1.0, 2.0, 3.0, 4.0]
    poses = [(0.0, 0.0, 0.0), (0.15, 0.0, 0.0), (0.30, 0.0, 0.0), (0.45, 0.0, 0.0), (0.45, 0.15, math.pi / 2)]
    paths.publish(path_msg(plan_ns, times, poses))
    assert ros.spin_until(lambda: node.health.snapshot().get("paths") == 1 and node.neck_command is not None)
    for _ in range(10):
        node.step(0.5)
    assert ros.spin_until(lambda: len(odom) == 10 and len(joints) == 10)
    by_time = {round((stamp_to_ns(o.header.stamp) - plan_ns) * 1e-9, 3): o for o in odom}
    for t, (x, y, _) in zip(times[1:4], poses[1:4]):
        position = by_time[t].pose.pose.position
        assert (position.x, position.y) == pytest.approx((x, y), abs=1e-6), t
    assert by_time[1.5].twist.twist.linear.x == pytest.approx(0.15, abs=1e-6)
    final = odom[-1].pose.pose
    assert (final.position.x, final.position.y) == pytest.approx((0.45, 0.15), abs=1e-6)
    assert odom[-1].child_frame_id == "base_footprint" and odom[-1].header.frame_id == "odom"
    # the neck re-tracked the target from the new base pose
    t_odom_base = planar_transform(0.45, 0.15, math.pi / 2)
    point_base = transform_points(invert(t_odom_base), target[None])[0]
    expected = clamp_angles(GEOMETRY, *gaze_angles(GEOMETRY, point_base))[:2]
    assert joints[-1].position.tolist() == pytest.approx(expected, abs=1e-6)
    assert node.driver.diagnostics()["collided"] is False


# ------------------------------------------------------------------------------------ live mode
def _stamps(msgs) -> list[int]:
    return [stamp_to_ns(m.header.stamp) for m in msgs]


def collect_arrivals(ros, topic: str) -> list[tuple[int, int]]:
    """``(stamp [ns], system time of arrival [ns])`` of each image received on ``topic``."""
    received: list[tuple[int, int]] = []
    ros.helper_node().create_subscription(
        Image, topic, lambda m: received.append((stamp_to_ns(m.header.stamp), time.time_ns())), SENSOR_QOS)
    return received


def test_live_mode_stamps_follow_the_system_clock_and_publish_clock(ros):
    before_ns = time.time_ns()
    node = make_bridge(ros, small_mock(), lockstep=False, camera_rate_hz=5.0)
    after_ns = time.time_ns()
    # the simulator's clock starts at the system time, not at its fixed epoch
    assert before_ns <= node.driver.time_ns() <= after_ns
    images = collect_arrivals(ros, "/stereo/left/image_rect")
    infos = ros.collect("/stereo/right/camera_info", CameraInfo, SENSOR_QOS)
    clock = ros.collect("/clock", Clock)
    wait_matched(ros, node._image_pubs[0], node._image_pubs[3], node._clock_pub)
    assert ros.spin_until(lambda: len(images) >= 6 and len(infos) >= 6, timeout_s=10.0)
    stamps = [stamp for stamp, _ in images]
    assert np.all(np.diff(stamps) > 0)
    # each image is stamped with the system time of its tick: before it arrived, and not long before
    for stamp, arrival in images:
        assert 0 <= arrival - stamp < 500_000_000
    # 5 Hz on the wall clock: the stamps span one period per frame, plus the periods dropped (a late tick)
    spanned = round((stamps[-1] - stamps[0]) / 200_000_000)
    assert abs(spanned - (len(stamps) - 1) - node.health.snapshot().get("frames_skipped", 0)) <= 1
    assert set(stamps[:5]) <= set(_stamps(infos))  # a stereo set shares its stamp
    # /clock carries the same simulated (= system) times, one per tick
    assert ros.spin_until(lambda: set(stamps) <= {stamp_to_ns(c.clock) for c in clock})
    with pytest.raises(ValueError, match="dt_s"):
        node.step(-1.0)


class SlowMock(MockDriver):
    """A mock whose rendering takes ``render_s`` of wall time (longer than a frame period)."""

    render_s = 0.25

    def render(self):
        time.sleep(self.render_s)
        return super().render()


def test_live_mode_drops_frames_it_cannot_render_in_time_instead_of_slowing_time(ros):
    scenario = parse_scenario(EMPTY_ROOM)
    driver = SlowMock(Simulator(scenario, GEOMETRY, StereoRig(width=64, height=48, baseline_m=GEOMETRY.baseline_m)))
    node = make_bridge(ros, driver, lockstep=False, camera_rate_hz=10.0)
    images = collect_arrivals(ros, "/stereo/left/image_rect")
    wait_matched(ros, node._image_pubs[0])
    assert ros.spin_until(lambda: len(images) >= 6, timeout_s=15.0)
    stamps = [stamp for stamp, _ in images]
    # simulated time kept up with the wall clock although each frame took 2.5 periods to render: the
    # delay from stamp to arrival (the render) does not grow from frame to frame
    lags = np.array([arrival - stamp for stamp, arrival in images]) * 1e-9
    assert np.all(lags >= SlowMock.render_s) and lags.max() - lags.min() < 0.15, lags
    gaps = np.diff(stamps) * 1e-9
    assert np.all(gaps >= 0.25 - 0.01), gaps  # one frame per render, each stamped at its own tick
    snapshot = node.health.snapshot()
    # the periods without a frame were dropped and counted: about 2 of every 3 periods
    periods = round((stamps[-1] - stamps[0]) * 1e-9 * 10.0)
    assert snapshot["frames_skipped"] >= periods - (len(stamps) - 1) - 1
    assert snapshot["frames_skipped"] >= len(stamps) - 1
    assert snapshot["frames"] >= len(stamps)


class RecordingLogger:
    """Stands in for a node's logger: records (level, message) of every line instead of writing it
    (rclpy keys throttling on the calling line, so one forwarding function cannot serve them all)."""

    def __init__(self, logger) -> None:
        self._logger = logger
        self.records: list[tuple[str, str]] = []

    def __getattr__(self, name):
        if name not in ("debug", "info", "warning", "warn", "error", "fatal"):
            return getattr(self._logger, name)

        def record(message, *args, **kwargs):
            self.records.append((name, str(message)))
            return True

        return record


class RecordingBridge(KobianBridge):
    """The bridge with every log line it writes recorded (constructor, callbacks, Health)."""

    def get_logger(self):
        if "_recording_logger" not in self.__dict__:
            self.__dict__["_recording_logger"] = RecordingLogger(super().get_logger())
        return self.__dict__["_recording_logger"]


def test_a_normal_start_logs_no_warning_and_counts_a_clamped_first_target(ros):
    """The first gaze target of a run is often beyond the neck's reach (the goal fallback at a bearing,
    or a window maximum on the floor just ahead): normal operation, counted, not a warning."""
    driver = small_mock(load_scenario(default_scenario_path()))
    node = ros.node(RecordingBridge, parameter_overrides={"camera_rate_hz": 10.0, "walk": True}, driver=driver)
    images = ros.collect("/stereo/left/image_rect", Image, SENSOR_QOS)
    commands = ros.collect("/kobian_bridge/neck_command", JointTrajectory)
    gaze = ros.publisher("/gaze/target", PointStamped, RELIABLE_QOS)
    wait_matched(ros, gaze, node._command_pub, node._image_pubs[0])
    assert ros.spin_until(lambda: len(images) >= 2, timeout_s=10.0)
    gaze.publish(point_msg(0.6, 0.3, 0.0))  # the floor just ahead: pitch beyond the 50 deg limit
    assert ros.spin_until(lambda: len(commands) == 1)
    gaze.publish(point_msg(0.5, 3.0, 0.5))  # far to the left: yaw beyond the 60 deg limit
    assert ros.spin_until(lambda: len(commands) == 2)
    count = len(images)
    assert ros.spin_until(lambda: len(images) >= count + 3, timeout_s=10.0)  # tracking the clamped target
    node.health.publish()
    levels = [level for level, _ in node.get_logger().records]
    assert not [r for r in node.get_logger().records if r[0] in ("warning", "warn", "error", "fatal")]
    assert "info" in levels
    assert any("beyond the neck's reach" in message for _, message in node.get_logger().records)
    snapshot = node.health.snapshot()
    assert snapshot["gaze_clamped"] == 2 and snapshot["gaze_targets"] == 2
    assert node.health.level() == "OK"
    assert commands[1].points[-1].positions[0] == pytest.approx(GEOMETRY.yaw_limits_rad[1])


def test_lockstep_time_starts_at_the_simulators_epoch(ros):
    node = make_bridge(ros, small_mock())
    assert node.driver.time_ns() == EPOCH_NS and not node.live
    assert node.step(0.5) == EPOCH_NS + 500_000_000


# ------------------------------------------------------------------------------------ parameters
def test_parameters_are_described_and_match_the_config_file():
    config = yaml.safe_load((ROOT / "config" / "gaze_nav.yaml").read_text())
    values = {**config["/**"]["ros__parameters"], **config["kobian_bridge"]["ros__parameters"]}
    names = {spec.name for spec in PARAMETERS}
    assert set(config["kobian_bridge"]["ros__parameters"]) <= names
    for spec in PARAMETERS:
        assert spec.description, spec.name
        assert values[spec.name] == pytest.approx(spec.default) if isinstance(spec.default, float) else (
            values[spec.name] == spec.default), spec.name


@pytest.mark.parametrize(
    ("overrides", "reason"),
    [
        ({"neck_yaw_limits_deg": [30.0, -30.0]}, "lower < upper"),
        ({"neck_pitch_limits_deg": [-20.0, 95.0]}, "above the maximum"),
        ({"joint_names": ["neck_yaw"]}, "two distinct"),
        ({"driver": "bogus"}, "not one of mock, topics"),
        ({"camera_rate_hz": 0.0}, "out of range"),
        ({"robot_odom_topic": "/odom"}, "own output topics"),
        ({"driver": "topics", "lockstep": True}, "only a simulated driver"),
        ({"scenario": "/nonexistent/room.yaml"}, "no such file"),
    ],
)
def test_invalid_parameters_are_rejected_with_a_reason(ros, overrides, reason):
    with pytest.raises((ValueError, InvalidParameterValueException), match=reason):
        ros.node(KobianBridge, parameter_overrides=overrides)


def test_runtime_changes_of_structural_parameters_are_refused(ros):
    node = make_bridge(ros, small_mock())
    descriptor = node.describe_parameter("camera_rate_hz")
    assert descriptor.read_only and descriptor.floating_point_range[0].from_value == 0.1
    (result,) = node.set_parameters([Parameter("camera_rate_hz", value=10.0)])
    assert not result.successful and node.config.camera_rate_hz == 2.0


# ------------------------------------------------------------------------------------ topics driver
def test_bridge_over_the_topics_driver_with_a_fake_robot(ros):
    node = ros.node(KobianBridge, parameter_overrides={
        "driver": "topics", "camera_rate_hz": 20.0, "robot_joint_states_topic": "/robot/joints",
        "robot_odom_topic": "/robot/odom", "neck_command_topic": "/robot/neck"})
    robot_joints = ros.publisher("/robot/joints", JointState)
    robot_odom = ros.publisher("/robot/odom", Odometry)
    robot_neck = ros.collect("/robot/neck", JointTrajectory, RELIABLE_QOS)
    joints = ros.collect("/joint_states", JointState)
    transforms = ros.collect("/kobian_bridge/transforms", TransformStamped, TRANSFORM_QOS)
    gaze = ros.publisher("/gaze/target", PointStamped, RELIABLE_QOS)
    wait_matched(ros, robot_joints, robot_odom, gaze, node._joint_pub, node._transform_pub)
    # no images of its own: the robot's stereo set is relayed to the same topics (see the next test)
    assert [p.topic_name for p in node._image_pubs] == list(STEREO) and node.driver.camera_models() is None
    with pytest.raises(RuntimeError, match="not simulated"):
        node.step(0.1)

    stamp_ns = 42_000_000_000
    header = Header(stamp=ns_to_stamp(stamp_ns))
    robot_joints.publish(JointState(header=header, name=["neck_pitch", "neck_yaw"], position=[0.1, 0.2]))
    odom = Odometry(header=Header(stamp=ns_to_stamp(stamp_ns), frame_id="odom"))
    odom.pose.pose.position.x = 2.0
    odom.pose.pose.orientation.w = 1.0
    robot_odom.publish(odom)
    assert ros.spin_until(lambda: any(stamp_to_ns(j.header.stamp) == stamp_ns for j in joints)
                          and len(transforms) >= 3)
    latest = next(j for j in joints if stamp_to_ns(j.header.stamp) == stamp_ns)
    assert list(latest.name) == ["neck_yaw", "neck_pitch"]
    assert latest.position.tolist() == pytest.approx([0.2, 0.1])
    edges = transforms_at(transforms, stamp_ns)
    np.testing.assert_allclose(edges[("odom", "base_footprint")], planar_transform(2.0, 0.0, 0.0), atol=1e-12)

    gaze.publish(point_msg(4.0, 0.0, 1.25))
    assert ros.spin_until(lambda: len(robot_neck) == 1)
    expected = gaze_angles(GEOMETRY, np.array([2.0, 0.0, 1.25]))
    assert list(robot_neck[0].points[0].positions) == pytest.approx([0.2, 0.1])  # from the reported angles
    assert list(robot_neck[0].points[-1].positions) == pytest.approx(expected)
    assert list(robot_neck[0].joint_names) == ["neck_yaw", "neck_pitch"]


def test_bridge_relays_the_robots_stereo_set_after_its_interpolated_transforms(ros):
    node = ros.node(KobianBridge, parameter_overrides={
        "driver": "topics", "camera_rate_hz": 20.0, "robot_joint_states_topic": "/robot/joints",
        "robot_odom_topic": "/robot/odom", "neck_command_topic": "/robot/neck", "robot_stereo_prefix": "/robot/stereo"})
    robot_joints = ros.publisher("/robot/joints", JointState)
    robot_odom = ros.publisher("/robot/odom", Odometry)
    robot_stereo = [ros.publisher(f"/robot/stereo/{topic}", msg_type, SENSOR_QOS) for topic, msg_type in (
        ("left/image_rect", Image), ("right/image_rect", Image), ("left/camera_info", CameraInfo),
        ("right/camera_info", CameraInfo))]
    received = {topic: ros.collect(topic, msg_type, SENSOR_QOS) for topic, msg_type in STEREO.items()}
    transforms = ros.collect("/kobian_bridge/transforms", TransformStamped, TRANSFORM_QOS)
    order: list[tuple[str, int]] = []
    for name, pub in [("transform", node._transform_pub)] + [(p.topic_name, p) for p in node._image_pubs]:
        original = pub.publish
        pub.publish = lambda msg, _name=name, _orig=original: (
            order.append((_name, stamp_to_ns(msg.header.stamp))), _orig(msg))
    wait_matched(ros, robot_joints, robot_odom, *robot_stereo, *node._image_pubs, node._transform_pub)

    def state(stamp_ns, yaw, pitch, x):
        robot_joints.publish(JointState(header=Header(stamp=ns_to_stamp(stamp_ns)), name=["neck_yaw", "neck_pitch"],
                                        position=[yaw, pitch]))
        odom = Odometry(header=Header(stamp=ns_to_stamp(stamp_ns), frame_id="odom"))
        odom.pose.pose.position.x = x
        odom.pose.pose.orientation.w = 1.0
        robot_odom.publish(odom)

    def stereo(stamp_ns):
        header = Header(stamp=ns_to_stamp(stamp_ns), frame_id=LEFT)
        image = Image(header=header, height=2, width=2, encoding="mono8", step=2, data=bytes([1, 2, 3, 4]))
        for pub, msg in zip(robot_stereo, (image, image, CameraInfo(header=header), CameraInfo(header=header))):
            pub.publish(msg)

    t = 50_000_000_000
    state(t - 10_000_000, 0.2, 0.1, 1.0)
    assert ros.spin_until(lambda: node.driver.ready())
    stereo(t)  # before the joint states around its stamp
    ros.spin_for(0.2)
    assert all(len(msgs) == 0 for msgs in received.values())
    state(t + 10_000_000, 0.3, 0.1, 1.1)
    assert ros.spin_until(lambda: all(len(msgs) == 1 for msgs in received.values()))
    assert [stamp_to_ns(m.header.stamp) for m in received["/stereo/left/image_rect"]] == [t]
    assert ros.spin_until(lambda: len(transforms_at(transforms, t)) == 3)
    assert bytes(received["/stereo/left/image_rect"][0].data) == bytes([1, 2, 3, 4])  # unchanged
    edges = transforms_at(transforms, t)
    np.testing.assert_allclose(edges[("odom", "base_footprint")], planar_transform(1.05, 0.0, 0.0), atol=1e-12)
    from gaze_nav.core.kobian import camera_poses

    np.testing.assert_allclose(edges[("base_footprint", LEFT)], camera_poses(GEOMETRY, 0.25, 0.1)[0], atol=1e-12)
    first_image = next(i for i, o in enumerate(order) if o[0] != "transform" and o[1] == t)
    assert [o for o in order[:first_image] if o[1] == t] == [("transform", t)] * 3
    assert node.health.snapshot()["frames_relayed"] == 1

    # joint states 60 ms from the image: refused (counted, warned), not relayed
    state(t + 100_000_000, 0.3, 0.1, 1.1)
    stereo(t + 160_000_000)
    state(t + 220_000_000, 0.3, 0.1, 1.1)
    assert ros.spin_until(lambda: node.health.snapshot().get("rejected.image_joint_gap") == 1)
    ros.spin_for(0.2)
    assert all(len(msgs) == 1 for msgs in received.values())
    node.health.publish()
    assert node.health.snapshot()["image_joint_gap_ms"] == 60.0
