"""The robot's own body: the box model and the self-filter (core), the mock rendering the body when the
head looks down, and the occupancy map staying free under the robot's footprint while it walks looking
down at 50° (clouds from the mock's exact depth, integrated with and without the self-filter)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from gaze_nav.core.body import KOBIAN_BODY_BOXES, BodyModel
from gaze_nav.core.occupancy import EgocentricOccupancyGrid, grid_pose_from_head
from gaze_nav.geometry import invert, transform_points
from gaze_nav.ros.self_filter import SelfFilter
from gaze_nav.sim.render import StereoRig, pixel_rays
from gaze_nav.sim.scenario import default_scenario_path, load_scenario, parse_scenario
from gaze_nav.sim.world import Simulator
from gaze_nav.transform_history import TransformHistory

EMPTY_ROOM = {"name": "empty", "room": {"size_m": [8.0, 8.0], "wall_height_m": 2.5},
              "robot": {"x": 0.0, "y": 0.0, "yaw_deg": 0.0}, "goal": {"x": 2.0, "y": 0.0}, "obstacles": []}
BODY = BodyModel.from_flat(KOBIAN_BODY_BOXES)


@dataclass(frozen=True)
class Cloud:
    stamp_ns: int
    points: np.ndarray


def test_the_body_boxes_contain_what_they_should_with_the_margin():
    body = BodyModel.from_flat([1.0, 0.0, 0.5, 0.2, 0.4, 1.0, 90.0])  # turned a quarter: 0.4 along x
    points = np.array([[1.19, 0.0, 0.5], [1.21, 0.0, 0.5], [1.0, 0.11, 0.5], [1.0, 0.0, 1.02], [1.0, 0.0, -0.01]])
    np.testing.assert_array_equal(body.inside(points), [True, False, False, False, False])
    np.testing.assert_array_equal(body.inside(points, margin_m=0.03), [True, True, True, True, True])
    with pytest.raises(ValueError, match="7 per box"):
        BodyModel.from_flat([0.0] * 6)
    with pytest.raises(ValueError, match="positive sizes"):
        BodyModel.from_flat([0.0, 0.0, 0.0, 0.1, 0.0, 0.1, 0.0])
    # in a sensor frame 1 m above the base, looking down (z forward = base -z)
    t_base_sensor = np.array([[0.0, -1.0, 0.0, 1.0], [-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 1.2], [0, 0, 0, 1.0]])
    sensor_points = transform_points(invert(t_base_sensor), points)
    kept, removed = body.remove_from(sensor_points, t_base_sensor, 0.0)
    assert removed == 1 and kept.shape == (4, 3)
    np.testing.assert_allclose(transform_points(t_base_sensor, kept), points[1:], atol=1e-12)


def body_pixels(sim: Simulator) -> int:
    left, _ = sim.camera_poses_odom()
    camera = sim.rig.left
    hits = sim.render_scene().cast(left[:3, 3], (left[:3, :3] @ pixel_rays(camera).T).T, 1.0 / camera.fx)
    return int(np.sum(hits.obstacle == len(sim.scenario.obstacles)))


def test_the_mock_renders_the_body_when_looking_down():
    sim = Simulator(parse_scenario(EMPTY_ROOM), body=BODY)
    assert body_pixels(sim) == 0  # level: the body is below the view
    sim.set_neck_target(math.radians(20.0), math.radians(50.0))  # down and to the left: the left arm
    sim.step(1.0)
    seen = body_pixels(sim)
    assert seen > 1000
    without = Simulator(parse_scenario(EMPTY_ROOM))  # the default: no body
    without.set_neck_target(math.radians(20.0), math.radians(50.0))
    without.step(1.0)
    assert body_pixels(without) == 0
    left_with, _ = sim.render()
    left_without, _ = without.render()
    assert np.sum(left_with != left_without) >= seen * 0.9  # the image shows it (noise drawn alike)
    # a wide-angle camera looking straight down sees the torso and the feet too
    wide = Simulator(parse_scenario(EMPTY_ROOM), rig=StereoRig(hfov_rad=math.radians(110.0)), body=BODY)
    wide.set_neck_target(0.0, math.radians(50.0))
    wide.step(1.0)
    assert body_pixels(wide) > 5000


def footprint_cells_occupied(grid: EgocentricOccupancyGrid, poses: list[np.ndarray]) -> int:
    """Grid cells (any height) under the robot's 0.6 m footprint at any of ``poses`` with P > 0.5."""
    views = grid.views()
    centres = grid.cell_centres().reshape(-1, 3)
    odom = transform_points(views.pose.matrix(), centres)
    occupied = views.probability.reshape(-1) > 0.5
    under = np.zeros(len(odom), dtype=bool)
    for pose in poses:
        local = transform_points(invert(pose), odom)
        under |= (np.abs(local[:, 0]) <= 0.3) & (np.abs(local[:, 1]) <= 0.3)
    return int(np.sum(occupied & under))


@pytest.mark.parametrize("self_filter", [True, False])
def test_walking_while_looking_down_leaves_the_footprint_free(self_filter):
    """2.5 s along x at 0.15 m/s in the paper's room with a wide-angle head camera (110°: the mock's 60°
    camera sees only the torso's top edge, closer than stereo's 0.3 m minimum depth), the neck at 50° down
    sweeping ±25° of yaw, a cloud every 0.1 s from the exact depth (every 4th pixel, 0.3 m to 6 m, as
    stereo_node keeps them): with the self-filter nothing under the robot's footprint becomes occupied;
    without it the legs and feet do."""
    rig = StereoRig(hfov_rad=math.radians(110.0))
    sim = Simulator(load_scenario(default_scenario_path()), rig=rig, body=BODY)
    sim.set_neck_target(math.radians(-25.0), math.radians(50.0))
    sim.step(1.0)
    x0, y0, yaw0 = sim.base_pose
    ahead = np.array([[x0, y0, yaw0], [x0 + 0.45 * math.cos(yaw0), y0 + 0.45 * math.sin(yaw0), yaw0]])
    sim.follow_path(np.array([0.0, 3.0]), ahead, sim.time_ns)
    grid = EgocentricOccupancyGrid()
    history = TransformHistory()
    filt = SelfFilter(BODY if self_filter else None, 0.05, "odom", "base_footprint")
    rays = pixel_rays(rig.left)[::4]
    poses, removed = [], 0
    for k in range(25):
        sim.set_neck_target(math.radians(25.0 if (k // 8) % 2 else -25.0), math.radians(50.0))
        sim.step(0.1)
        poses.append(sim.T_odom_base)
        history.add("odom", "base_footprint", sim.time_ns, sim.T_odom_base)
        left, _ = sim.camera_poses_odom()
        hits = sim.render_scene().cast(left[:3, 3], (left[:3, :3] @ rays.T).T, 1.0 / rig.left.fx)
        points = rays * hits.depth_t[:, None]  # in the camera frame (the ray parameter of each direction)
        points = points[(points[:, 2] >= 0.3) & (points[:, 2] <= 6.0)]
        kept = filt.apply(Cloud(sim.time_ns, points), left, history).points
        removed += len(points) - len(kept)
        grid.integrate(kept, left, grid_pose_from_head(left))
    occupied = footprint_cells_occupied(grid, poses)
    if self_filter:
        assert occupied == 0 and removed > 1000
    else:
        assert occupied >= 4 and removed == 0  # what the filter is for
    assert not sim.collided and sim.walking


def test_occupancy_node_drops_the_robots_own_points_before_integration(ros):
    from geometry_msgs.msg import TransformStamped
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import Header

    from gaze_nav.conversions.pointcloud import make_cloud
    from gaze_nav.conversions.time import ns_to_stamp
    from gaze_nav.conversions.transforms import matrix_to_transform
    from gaze_nav.core.kobian import HeadGeometry, camera_poses
    from gaze_nav.geometry import planar_transform
    from gaze_nav.nodes.occupancy_node import OccupancyNode
    from gaze_nav.ros.qos import CLOUD_QOS, TRANSFORM_QOS

    node = ros.node(OccupancyNode)
    transforms = ros.publisher("/kobian_bridge/transforms", TransformStamped, TRANSFORM_QOS)
    clouds = ros.publisher("/stereo/points", PointCloud2, CLOUD_QOS)
    assert ros.spin_until(lambda: transforms.get_subscription_count() > 0 and clouds.get_subscription_count() > 0)
    stamp = 5_000_000_000
    base = planar_transform(1.0, 2.0, 0.3)
    left, _ = camera_poses(HeadGeometry(), 0.0, math.radians(50.0))
    for parent, child, matrix in (("odom", "base_footprint", base),
                                  ("base_footprint", "camera_left_optical_frame", left)):
        transforms.publish(matrix_to_transform(matrix, parent, child, ns_to_stamp(stamp)))
    assert ros.spin_until(lambda: node.history.can_transform("odom", "camera_left_optical_frame", stamp))
    # 30 points on the left foot, 20 on the floor 1 m ahead (base frame)
    foot = np.column_stack([np.linspace(0.0, 0.15, 30), np.full(30, 0.1), np.full(30, 0.05)])
    floor = np.column_stack([np.full(20, 1.0), np.linspace(-0.2, 0.2, 20), np.zeros(20)])
    points = transform_points(invert(left), np.vstack([foot, floor])).astype(np.float32)
    clouds.publish(make_cloud(Header(stamp=ns_to_stamp(stamp), frame_id="camera_left_optical_frame"),
                              {"x": points[:, 0], "y": points[:, 1], "z": points[:, 2]}))
    assert ros.spin_until(lambda: node.health.snapshot().get("clouds_integrated") == 1), {
        k: v for k, v in node.health.snapshot().items() if "reject" in k or "drop" in k}
    snapshot = node.health.snapshot()
    assert snapshot["self_points_removed"] == 30 and snapshot["self_filtered_clouds"] == 1


def test_the_mock_driver_renders_the_body_when_asked():
    from gaze_nav.core.kobian import HeadGeometry
    from gaze_nav.drivers.base import DriverSettings, make_driver

    assert make_driver("mock", None, DriverSettings(geometry=HeadGeometry())).simulator.body is None
    driver = make_driver("mock", None, DriverSettings(geometry=HeadGeometry(), render_body=True,
                                                       body_boxes=(0.0, 0.0, 0.5, 0.2, 0.2, 0.2, 0.0)))
    np.testing.assert_array_equal(driver.simulator.body.boxes, [[0.0, 0.0, 0.5, 0.2, 0.2, 0.2, 0.0]])
