"""Node tests of occupancy_node: real TransformStamped and PointCloud2 in, grids, voxels and transforms out.

The issue's scene: robot at the odom origin, head yaw 0, left camera 1.25 m high looking along +x, one
cloud of a dense wall at x = 2 m (y in [-1, 1], z in [0.06, 1.54]) in the camera's optical frame.

The map's integration and the transform wait are tested with ``iteration_period_s: 0`` (every integrated
cloud publishes the views); the iteration clock itself with the default period (1 s of camera time).
"""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from test_occupancy_core import camera_pose, to_sensor, wall_points_odom

from gaze_nav.conversions.occupancy_grid import grid_to_array
from gaze_nav.conversions.pointcloud import make_xyz_cloud, read_fields
from gaze_nav.conversions.time import ns_to_stamp
from gaze_nav.conversions.transforms import matrix_to_transform, transform_to_matrix
from gaze_nav.core.occupancy import OccupancyConfig
from gaze_nav.geometry import invert, make_transform
from gaze_nav.nodes.occupancy_node import CONFIG_PARAMETERS, PARAMETERS, OccupancyNode
from gaze_nav.ros.qos import CLOUD_QOS, LATCHED_QOS, LATCHED_QUEUE_QOS, TRANSFORM_QOS

CAMERA = "camera_left_optical_frame"
STAMP_NS = 2_000_000_000
PERIOD_NS = 100_000_000
RES = 0.15


def column(x_m: float, y_m: float = 0.0) -> tuple[int, int]:
    """(iy, ix) of the 61 x 61 grid's column containing gaze_grid point (x, y)."""
    return int(round(y_m / RES + 30)), int(round(x_m / RES + 30))


class Harness:
    """The node, publishers of its inputs and collectors of its outputs."""

    def __init__(self, ros: Any, **overrides: Any) -> None:
        self.ros = ros
        overrides = {"iteration_period_s": 0.0, **overrides}
        self.node: OccupancyNode = ros.node(OccupancyNode, parameter_overrides=overrides,
                                            diagnostics_period_s=0.2)
        self.transforms = ros.publisher("/kobian_bridge/transforms", TransformStamped, TRANSFORM_QOS)
        self.clouds = ros.publisher("/stereo/points", PointCloud2, CLOUD_QOS)
        self.grids: list[OccupancyGrid] = ros.collect("/occupancy/grid", OccupancyGrid, LATCHED_QOS)
        self.entropies: list[OccupancyGrid] = ros.collect("/occupancy/entropy", OccupancyGrid, LATCHED_QOS)
        self.voxels: list[PointCloud2] = ros.collect("/occupancy/voxels", PointCloud2, LATCHED_QOS)
        self.grid_frames: list[TransformStamped] = ros.collect("/occupancy_node/transforms",
                                                               TransformStamped, LATCHED_QOS)
        assert ros.spin_until(lambda: self.transforms.get_subscription_count() >= 1
                              and self.clouds.get_subscription_count() >= 1
                              and self.node.grid_pub.get_subscription_count() >= 1
                              and self.node.transform_pub.get_subscription_count() >= 1)

    def send_pose(self, stamp_ns: int, t_odom_camera: np.ndarray) -> None:
        """odom → base_footprint (identity) and base_footprint → the camera at ``stamp_ns``; waits for both."""
        before = self.node.listener.received
        stamp = ns_to_stamp(stamp_ns)
        self.transforms.publish(matrix_to_transform(np.eye(4), "odom", "base_footprint", stamp))
        self.transforms.publish(matrix_to_transform(t_odom_camera, "base_footprint", CAMERA, stamp))
        assert self.ros.spin_until(lambda: self.node.listener.received >= before + 2)

    def send_cloud(self, stamp_ns: int, cloud: PointCloud2) -> None:
        """Publish ``cloud`` and wait until the node has handled it (integrated or dropped)."""
        def handled() -> int:
            snapshot = self.node.health.snapshot()
            return snapshot["clouds_integrated"] + snapshot["clouds_dropped"]

        before = handled()
        cloud.header.stamp = ns_to_stamp(stamp_ns)
        self.clouds.publish(cloud)
        assert self.ros.spin_until(lambda: handled() > before)

    def scan(self, stamp_ns: int, points_odom: np.ndarray, t_odom_camera: np.ndarray) -> OccupancyGrid:
        """Pose + cloud at ``stamp_ns``; returns the grid published for it."""
        count = len(self.grids)
        self.send_pose(stamp_ns, t_odom_camera)
        cloud = make_xyz_cloud(Header(frame_id=CAMERA), to_sensor(t_odom_camera, points_odom))
        self.send_cloud(stamp_ns, cloud)
        assert self.ros.spin_until(lambda: len(self.grids) > count and len(self.voxels) > count
                                   and len(self.grid_frames) > count and len(self.entropies) > count)
        return self.grids[-1]


@pytest.fixture
def harness(ros: Any) -> Harness:
    return Harness(ros)


def test_one_and_two_scans_of_the_wall(harness: Harness) -> None:
    pose = camera_pose()
    grid_msg = harness.scan(STAMP_NS, wall_points_odom(), pose)
    values, info = grid_to_array(grid_msg)
    assert grid_msg.header.frame_id == "gaze_grid"
    assert grid_msg.header.stamp == ns_to_stamp(STAMP_NS)
    assert (info.width, info.height, info.resolution_m) == (61, 61, pytest.approx(RES))
    np.testing.assert_allclose(info.origin[:3, 3], [-30.5 * RES, -30.5 * RES, 0.0])
    assert values[column(2.0)] == 70
    assert values[column(1.7)] == 40
    assert values[column(3.0)] == -1
    entropy, _ = grid_to_array(harness.entropies[-1])
    assert entropy[column(3.0)] == 100  # never observed: 5 bits of 5
    h_free = -(0.4 * math.log2(0.4) + 0.6 * math.log2(0.6))
    assert entropy[column(1.7)] == round(100 * h_free)  # 5 free cells: H / n_z = h(0.4)

    grid_msg = harness.scan(STAMP_NS + PERIOD_NS, wall_points_odom(), pose)
    values, _ = grid_to_array(grid_msg)
    assert values[column(2.0)] in (84, 85)
    assert values[column(1.7)] == 31
    snapshot = harness.node.health.snapshot()
    assert snapshot["clouds_integrated"] == 2 and snapshot["clouds_dropped"] == 0
    assert snapshot["points_last"] == len(wall_points_odom())
    assert "cloud_ms_median" in snapshot and snapshot["iterations"] == 2


def test_voxels_and_the_grid_frame(harness: Harness) -> None:
    pose = camera_pose(x=0.3, y=-0.2, yaw=math.radians(30.0))
    harness.scan(STAMP_NS, wall_points_odom(), pose)
    voxels = harness.voxels[-1]
    assert voxels.header.frame_id == "gaze_grid" and voxels.header.stamp == ns_to_stamp(STAMP_NS)
    assert (voxels.height, voxels.width) == (1, 61 * 61 * 5)
    assert [f.name for f in voxels.fields] == ["x", "y", "z", "probability", "entropy"]
    columns = read_fields(voxels, ["x", "y", "z", "probability", "entropy"])
    index = (30 * 61 + 31) * 5 + 2  # iy = 30, ix = 31, iz = 2
    assert (columns["x"][index], columns["y"][index]) == (pytest.approx(RES), pytest.approx(0.0))
    assert columns["z"][index] == pytest.approx(0.05 + 2.5 * 0.30)
    views = harness.node.grid.views()
    np.testing.assert_allclose(columns["probability"], views.probability.reshape(-1), rtol=1e-6)
    np.testing.assert_allclose(columns["entropy"], views.entropy_bits.reshape(-1), rtol=1e-5, atol=1e-6)
    assert columns["probability"].max() == pytest.approx(0.7)
    frame = harness.grid_frames[-1]
    assert (frame.header.frame_id, frame.child_frame_id) == ("odom", "gaze_grid")
    assert frame.header.stamp == ns_to_stamp(STAMP_NS)
    expected = make_transform(np.array([[math.cos(math.radians(30)), -math.sin(math.radians(30)), 0.0],
                                        [math.sin(math.radians(30)), math.cos(math.radians(30)), 0.0],
                                        [0.0, 0.0, 1.0]]), (0.3, -0.2, 0.0))
    np.testing.assert_allclose(transform_to_matrix(frame), expected, atol=1e-9)


def test_bad_clouds_change_nothing_and_are_reported(harness: Harness) -> None:
    pose = camera_pose()
    harness.scan(STAMP_NS, wall_points_odom(), pose)
    before = harness.node.grid.views().logodds.copy()
    published = len(harness.grids)
    good = make_xyz_cloud(Header(frame_id=CAMERA), to_sensor(pose, wall_points_odom()))

    truncated = make_xyz_cloud(Header(frame_id=CAMERA), to_sensor(pose, wall_points_odom()))
    truncated.data = bytes(truncated.data)[:-5]
    harness.send_cloud(STAMP_NS, truncated)
    no_frame = make_xyz_cloud(Header(frame_id=""), to_sensor(pose, wall_points_odom()))
    harness.send_cloud(STAMP_NS, no_frame)
    harness.send_cloud(STAMP_NS + 5_000_000_000, good)  # 5 s after the last pose: none
    unknown = make_xyz_cloud(Header(frame_id="camera_unknown_frame"), to_sensor(pose, wall_points_odom()))
    harness.send_cloud(STAMP_NS, unknown)

    snapshot = harness.node.health.snapshot()
    assert snapshot["clouds_dropped"] == 4 and snapshot["clouds_integrated"] == 1
    assert snapshot["rejected.malformed_cloud"] == 1
    assert snapshot["rejected.frame_id"] == 1
    assert snapshot["rejected.no_pose"] == 2
    harness.ros.spin_for(0.2)
    assert len(harness.grids) == published  # nothing published for them
    np.testing.assert_array_equal(harness.node.grid.views().logodds, before)
    # Still working afterwards.
    values, _ = grid_to_array(harness.scan(STAMP_NS + PERIOD_NS, wall_points_odom(), pose))
    assert values[column(2.0)] in (84, 85)


def test_pose_is_interpolated_at_the_cloud_stamp(harness: Harness) -> None:
    """The camera turns from yaw -20 deg to +20 deg between two poses; the cloud lies between them."""
    harness.send_pose(STAMP_NS, camera_pose(yaw=math.radians(-20.0)))
    harness.send_pose(STAMP_NS + 2 * PERIOD_NS, camera_pose(yaw=math.radians(20.0)))
    mid = camera_pose()  # what the camera saw at the middle stamp
    cloud = make_xyz_cloud(Header(frame_id=CAMERA), to_sensor(mid, wall_points_odom()))
    harness.send_cloud(STAMP_NS + PERIOD_NS, cloud)
    assert harness.ros.spin_until(lambda: len(harness.grids) >= 1 and len(harness.grid_frames) >= 1)
    values, _ = grid_to_array(harness.grids[-1])
    assert harness.grid_frames[-1].transform.rotation.z == pytest.approx(0.0, abs=1e-9)  # yaw 0
    assert values[column(2.0)] == 70 and values[column(1.7)] == 40


def _publish_cloud(harness: Harness, stamp_ns: int, t_odom_camera: np.ndarray) -> None:
    """Publish the wall cloud seen from ``t_odom_camera`` at ``stamp_ns`` without waiting for its outcome."""
    cloud = make_xyz_cloud(Header(frame_id=CAMERA), to_sensor(t_odom_camera, wall_points_odom()))
    cloud.header.stamp = ns_to_stamp(stamp_ns)
    harness.clouds.publish(cloud)


def test_a_cloud_ahead_of_its_transforms_waits_for_them_and_is_integrated_in_stamp_order(ros: Any) -> None:
    """In the live loop clouds often arrive before the transforms of their stamp: they wait for them."""
    harness = Harness(ros, transform_wait_s=2.0)  # generous: the test machine may be busy
    node = harness.node
    grids = ros.collect("/occupancy/grid", OccupancyGrid, LATCHED_QUEUE_QOS)  # every grid, not the last
    grid_frames = ros.collect("/occupancy_node/transforms", TransformStamped, LATCHED_QUEUE_QOS)
    harness.send_pose(STAMP_NS, camera_pose(yaw=math.radians(-20.0)))  # the head is still turning
    first, second = STAMP_NS + 50_000_000, STAMP_NS + 100_000_000  # 50 and 100 ms ahead: > the tolerance
    _publish_cloud(harness, first, camera_pose())
    _publish_cloud(harness, second, camera_pose())
    assert harness.ros.spin_until(lambda: node.health.snapshot()["clouds_pending"] == 2)
    snapshot = node.health.snapshot()
    assert snapshot["clouds_integrated"] == 0 and snapshot["clouds_dropped"] == 0
    assert grids == [] and not node.grid.views().observed.any()  # nothing integrated yet

    harness.send_pose(second, camera_pose())  # the transforms of both stamps (the first interpolated)
    assert harness.ros.spin_until(lambda: len(grids) == 2 and len(grid_frames) == 2), node.health.snapshot()
    snapshot = node.health.snapshot()
    assert snapshot["clouds_integrated"] == 2 and snapshot["clouds_waited"] == 2
    assert snapshot["clouds_dropped"] == 0 and snapshot["clouds_pending"] == 0
    assert [g.header.stamp for g in grids] == [ns_to_stamp(first), ns_to_stamp(second)]
    # The first cloud took the pose interpolated at its stamp (yaw -10 deg), the second the exact one.
    yaws = [2.0 * math.atan2(f.transform.rotation.z, f.transform.rotation.w) for f in grid_frames]
    assert yaws == [pytest.approx(math.radians(-10.0), abs=1e-6), pytest.approx(0.0, abs=1e-9)]
    values, _ = grid_to_array(grids[-1])
    assert values[column(2.0)] == 84 or values[column(2.0)] == 85  # the wall seen twice


def test_a_cloud_whose_transforms_never_arrive_is_dropped_after_the_wait_and_changes_nothing(
        harness: Harness) -> None:
    node = harness.node
    pose = camera_pose()
    harness.scan(STAMP_NS, wall_points_odom(), pose)
    before = node.grid.views().logodds.copy()
    published = len(harness.grids)
    _publish_cloud(harness, STAMP_NS + 100_000_000, pose)  # its transforms never come
    assert harness.ros.spin_until(lambda: node.health.snapshot()["clouds_pending"] == 1, timeout_s=0.5)
    assert harness.ros.spin_until(lambda: node.health.snapshot()["clouds_dropped"] == 1, timeout_s=2.0)
    snapshot = node.health.snapshot()
    assert snapshot["rejected.no_pose"] == 1 and snapshot["clouds_pending"] == 0
    assert snapshot["clouds_integrated"] == 1 and snapshot["clouds_waited"] == 0
    harness.ros.spin_for(0.1)
    assert len(harness.grids) == published
    np.testing.assert_array_equal(node.grid.views().logodds, before)


def test_the_wait_queue_is_bounded(ros: Any) -> None:
    harness = Harness(ros, max_pending_clouds=2, transform_wait_s=2.0)
    node = harness.node
    grids = ros.collect("/occupancy/grid", OccupancyGrid, LATCHED_QUEUE_QOS)

    def handled() -> int:
        snapshot = node.health.snapshot()
        return snapshot["clouds_pending"] + snapshot["clouds_dropped"]
    harness.send_pose(STAMP_NS, camera_pose())
    for k in range(1, 4):  # three clouds ahead of the transforms, 20 ms apart; room for two
        _publish_cloud(harness, STAMP_NS + 100_000_000 + k * 20_000_000, camera_pose())
        assert harness.ros.spin_until(lambda k=k: handled() == k)
    snapshot = node.health.snapshot()
    assert snapshot["clouds_pending"] == 2 and snapshot["clouds_dropped"] == 1  # the oldest pushed out
    assert snapshot["rejected.no_pose"] == 1 and snapshot["clouds_integrated"] == 0
    harness.send_pose(STAMP_NS + 200_000_000, camera_pose())
    assert harness.ros.spin_until(lambda: node.health.snapshot()["clouds_integrated"] == 2)
    assert harness.ros.spin_until(lambda: len(grids) == 2)
    assert [g.header.stamp for g in grids] == [ns_to_stamp(STAMP_NS + 140_000_000),
                                               ns_to_stamp(STAMP_NS + 160_000_000)]


def test_sensor_model_changes_at_run_time_and_geometry_is_read_only(harness: Harness) -> None:
    from rclpy.parameter import Parameter

    node = harness.node
    assert node.set_parameters([Parameter("p_occupied", value=0.9)])[0].successful
    assert not node.set_parameters([Parameter("p_free", value=0.6)])[0].successful
    assert not node.set_parameters([Parameter("size_cells", value=[31, 31, 5])])[0].successful
    grid_msg = harness.scan(STAMP_NS, wall_points_odom(), camera_pose())
    values, _ = grid_to_array(grid_msg)
    assert values[column(2.0)] == 90 and values[column(1.7)] == 40


def test_parameters_match_the_config_and_the_yaml_defaults() -> None:
    specs = {spec.name: spec.default for spec in PARAMETERS}
    core = {f.name: f.default for f in fields(OccupancyConfig)}
    for name in CONFIG_PARAMETERS:
        expected = list(core[name]) if name == "size_cells" else core[name]
        if name == "min_points_occupied":
            # The core keeps the paper's max rule (1 point); the node's stereo default asks for 3.
            assert (core[name], specs[name]) == (1, 3)
            continue
        if name == "range_sigma_per_m2":
            # The core keeps the paper's exact points; the node's default is the stereo head's noise.
            assert (core[name], specs[name]) == (0.0, 0.008)
            continue
        assert specs[name] == expected, name
    root = yaml.safe_load((Path(__file__).resolve().parents[1] / "config" / "gaze_nav.yaml").read_text())
    block = root["occupancy_node"]["ros__parameters"]
    shared = root["/**"]["ros__parameters"]
    for name, default in specs.items():
        assert (block[name] if name in block else shared[name]) == default, name
    assert set(block) <= set(specs)


def test_grid_geometry_of_the_message_matches_the_contract(harness: Harness) -> None:
    harness.scan(STAMP_NS, wall_points_odom(), camera_pose())
    _, info = grid_to_array(harness.grids[-1])
    xs, ys = info.cell_centres()
    centres = harness.node.grid.cell_centres()
    np.testing.assert_allclose(xs, centres[:, :, 0, 0], atol=1e-5)  # resolution is float32
    np.testing.assert_allclose(ys, centres[:, :, 0, 1], atol=1e-5)
    assert invert(info.origin)[0, 3] == pytest.approx(30.5 * RES)


# ------------------------------------------------------------------ the iteration clock
def test_the_views_are_published_once_per_iteration_of_camera_time(ros: Any) -> None:
    """30 Hz camera stamps (a ns-rounded period), 0.2 s iterations: 6 frames each, the first at once."""
    harness = Harness(ros, iteration_period_s=0.2)
    node = harness.node
    grids = ros.collect("/occupancy/grid", OccupancyGrid, LATCHED_QUEUE_QOS)
    grid_frames = ros.collect("/occupancy_node/transforms", TransformStamped, LATCHED_QUEUE_QOS)
    frame_ns = round(1e9 / 30)
    pose = camera_pose()
    stamps = [STAMP_NS + k * frame_ns for k in range(14)]
    for stamp in stamps:
        harness.send_pose(stamp, pose)
        harness.send_cloud(stamp, make_xyz_cloud(Header(frame_id=CAMERA), to_sensor(pose, wall_points_odom())))
    assert ros.spin_until(lambda: len(grids) == 3 and len(grid_frames) == 3)
    ros.spin_for(0.1)
    closing = [stamps[0], stamps[6], stamps[12]]  # 6 x 33333333 ns = 0.2 s - 2 ns closes the iteration
    assert [g.header.stamp for g in grids] == [ns_to_stamp(s) for s in closing]
    assert [f.header.stamp for f in grid_frames] == [ns_to_stamp(s) for s in closing]
    snapshot = node.health.snapshot()
    assert (snapshot["clouds_integrated"], snapshot["iterations"], snapshot["clouds_dropped"]) == (14, 3, 0)
    assert node.clock.boundary_ns == stamps[0] + 3 * 200_000_000
    # the map published holds every cloud integrated so far: the wall seen 13 times
    values, _ = grid_to_array(grids[-1])
    assert values[column(2.0)] == 100


def test_a_gap_skips_boundaries_and_a_jump_back_restarts_the_clock(ros: Any) -> None:
    harness = Harness(ros, iteration_period_s=1.0)
    node = harness.node
    grids = ros.collect("/occupancy/grid", OccupancyGrid, LATCHED_QUEUE_QOS)
    pose = camera_pose()

    def scan(stamp_ns: int) -> None:
        harness.send_pose(stamp_ns, pose)
        harness.send_cloud(stamp_ns, make_xyz_cloud(Header(frame_id=CAMERA), to_sensor(pose, wall_points_odom())))

    second = 1_000_000_000
    for stamp in (STAMP_NS, STAMP_NS + second // 2, STAMP_NS + 3 * second + second // 2,  # a 3 s gap
                  STAMP_NS + 4 * second - 2_000_000, STAMP_NS + 4 * second,  # 2 ms short: beyond the 1 ms
                  STAMP_NS + 30 * second, STAMP_NS + 5 * second):  # then 25 s back: a restart
        scan(stamp)
    assert ros.spin_until(lambda: len(grids) == 5)
    ros.spin_for(0.1)
    assert [g.header.stamp for g in grids] == [ns_to_stamp(STAMP_NS + int(k * second)) for k in (0, 3.5, 4, 30, 5)]
    assert node.clock.restarts == 1 and node.clock.boundary_ns == STAMP_NS + 6 * second
    assert node.health.snapshot()["iterations"] == 5
