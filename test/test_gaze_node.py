"""Node tests of gaze_node: real voxels, paths, goals and transforms in, gaze targets out.

The grid is 21 x 9 x 5 cells of 0.15 x 0.15 x 0.30 m (the paper's cell size) in ``gaze_grid``, which
sits at (1.0, 0.5) in ``odom`` turned by 90 deg, so a grid point (gx, gy) is (1.0 - gy, 0.5 + gx) in
odom and any frame mix-up shows. The path runs along the grid's x axis from the centre column (ix 10)
to ix 20 at 1 cell/s, so column ix is reached at t = ix - 10 s.
"""

from __future__ import annotations

import math
from pathlib import Path as FilePath
from typing import Any

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PointStamped, PoseStamped, TransformStamped
from nav_msgs.msg import Path
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float32, Header
from visualization_msgs.msg import Marker, MarkerArray

from gaze_nav.conversions.pointcloud import make_cloud
from gaze_nav.conversions.time import ns_to_stamp, stamp_to_ns
from gaze_nav.conversions.transforms import matrix_to_transform
from gaze_nav.core.gaze import GazeConfig
from gaze_nav.geometry import make_transform, planar_transform, rot_y, transform_points
from gaze_nav.nodes.gaze_node import PARAMETERS, GazeNode, config_from_params
from gaze_nav.ros.qos import LATCHED_QOS, RELIABLE_QOS, TRANSFORM_QOS

NX, NY, NZ, RES, RES_Z, Z_MIN = 21, 9, 5, 0.15, 0.30, 0.05
ODOM_FROM_GRID = planar_transform(1.0, 0.5, math.pi / 2)
BACKGROUND = 0.1
FIG5 = [1.0, 1.0, 0.1, 0.1, 0.9]  # gaze height: centre of layers 0-1 = 0.35 m
START_NS = 10_000_000_000
ITERATION_NS = 500_000_000  # between two iterations' maps


def entropy(high: dict[int, list[float]]) -> np.ndarray:
    """h[iy, ix, iz]: background everywhere, ``high[ix]`` in column (ix, iy = 4)."""
    h = np.full((NY, NX, NZ), BACKGROUND)
    for ix, column in high.items():
        h[4, ix] = column
    return h


def voxels(h: np.ndarray, stamp_ns: int, frame: str = "gaze_grid", p: np.ndarray | None = None) -> PointCloud2:
    """The occupancy node's voxel cloud: cell centres in contract order, index = (iy*nx + ix)*nz + iz;
    occupancy probability ``p`` (same shape as ``h``), 0.5 everywhere by default."""
    iy, ix, iz = np.meshgrid(np.arange(NY), np.arange(NX), np.arange(NZ), indexing="ij")
    columns = {
        "x": ((ix - (NX - 1) / 2) * RES).ravel(),
        "y": ((iy - (NY - 1) / 2) * RES).ravel(),
        "z": (Z_MIN + (iz + 0.5) * RES_Z).ravel(),
        "probability": np.full(h.size, 0.5) if p is None else p.ravel(),  # read by the recovery only
        "entropy": h.ravel(),
    }
    header = Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame)
    return make_cloud(header, {k: v.astype(np.float32) for k, v in columns.items()})


def grid_to_odom(gx: float, gy: float, gz: float) -> np.ndarray:
    return transform_points(ODOM_FROM_GRID, np.array([[gx, gy, gz]]))[0]


def path_msg(plan_ns: int, times_s: list[float] | None = None, frame: str = "odom") -> Path:
    """Along grid x from ix 10 to ix 20, one pose per cell, stamped plan time + t_i."""
    times_s = list(range(11)) if times_s is None else times_s
    msg = Path(header=Header(stamp=ns_to_stamp(plan_ns), frame_id=frame))
    for i, t in enumerate(times_s):
        x, y, _ = grid_to_odom(i * RES, 0.0, 0.0)
        pose = PoseStamped(header=Header(stamp=ns_to_stamp(plan_ns + int(t * 1e9)), frame_id=frame))
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        pose.pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg


class Harness:
    """The node, publishers of its inputs and collectors of its outputs."""

    def __init__(self, ros: Any, **overrides: Any) -> None:
        self.ros = ros
        self.node: GazeNode = ros.node(GazeNode, parameter_overrides=overrides or None,
                                       diagnostics_period_s=0.2)
        self.voxels_pub = ros.publisher("/occupancy/voxels", PointCloud2, LATCHED_QOS)
        self.path_pub = ros.publisher("/planner/path", Path, LATCHED_QOS)
        self.goal_pub = ros.publisher("/goal_pose", PoseStamped, LATCHED_QOS)
        self.grid_tf_pub = ros.publisher("/occupancy_node/transforms", TransformStamped, TRANSFORM_QOS)
        self.bridge_tf_pub = ros.publisher("/kobian_bridge/transforms", TransformStamped, TRANSFORM_QOS)
        self.targets: list[PointStamped] = ros.collect("/gaze/target", PointStamped, RELIABLE_QOS)
        self.candidates: list[MarkerArray] = ros.collect("/gaze/candidates", MarkerArray, RELIABLE_QOS)
        self.entropies: list[Float32] = ros.collect("/gaze/path_entropy", Float32, RELIABLE_QOS)
        pubs = (self.voxels_pub, self.path_pub, self.goal_pub, self.grid_tf_pub, self.bridge_tf_pub)
        outs = (self.node.target_pub, self.node.candidates_pub, self.node.entropy_pub)
        assert ros.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs)
                              and all(p.get_subscription_count() >= 1 for p in outs))

    def counter(self, key: str) -> int:
        return int(self.node.health.snapshot().get(key, 0))

    def transform(self, pub: Any, matrix: np.ndarray, parent: str, child: str, stamp_ns: int) -> None:
        before = self.node.transforms.received
        pub.publish(matrix_to_transform(matrix, parent, child, ns_to_stamp(stamp_ns)))
        assert self.ros.spin_until(lambda: self.node.transforms.received > before)

    def goal(self, x: float, y: float) -> None:
        msg = PoseStamped(header=Header(frame_id="odom"))
        msg.pose.position.x, msg.pose.position.y = x, y
        msg.pose.orientation.w = 1.0
        before = self.counter("goals")
        self.goal_pub.publish(msg)
        assert self.ros.spin_until(lambda: self.counter("goals") > before)

    def publish_iteration(self, h: np.ndarray, stamp_ns: int, frame: str = "gaze_grid",
                          p: np.ndarray | None = None) -> None:
        """The occupancy node's output for one iteration: its transform, then its voxels."""
        self.transform(self.grid_tf_pub, ODOM_FROM_GRID, "odom", "gaze_grid", stamp_ns)
        before = self.node.iterations
        self.voxels_pub.publish(voxels(h, stamp_ns, frame, p))
        assert self.ros.spin_until(lambda: self.node.iterations > before)

    def plan(self, msg: Path, expect: str = "paths") -> None:
        before = self.counter(expect)
        self.path_pub.publish(msg)
        assert self.ros.spin_until(lambda: self.counter(expect) > before)


def test_targets_on_the_schedule_at_the_expected_column_and_height(ros: Any) -> None:
    harness = Harness(ros)
    harness.goal(3.0, 2.0)
    # col 12 (t = 2 s, inside the first 3 s) is the most uncertain and ignored; col 15 (t = 5 s, first
    # window) is above 2 bit and chosen before the later, higher col 18 (t = 8 s)
    first = entropy({12: [1.0] * 5, 15: FIG5, 18: [1.0] * 5})
    later = entropy({12: [1.0] * 5, 18: [1.0] * 5})  # col 15 became known: the gaze moves on
    stamps = [START_NS + k * ITERATION_NS for k in range(1, 9)]
    for k, stamp in enumerate(stamps, start=1):
        harness.publish_iteration(first if k < 7 else later, stamp)
        if k == 3:  # the decision waits for the path planned on this iteration's map
            ros.spin_for(0.1)
            assert harness.targets == []
        harness.plan(path_msg(stamp))
        assert ros.spin_until(lambda k=k: len(harness.entropies) == k)
    ros.spin_until(lambda: len(harness.targets) >= 2 and len(harness.candidates) >= 2, timeout_s=2.0)
    ros.spin_for(0.1)
    assert [stamp_to_ns(t.header.stamp) for t in harness.targets] == [stamps[2], stamps[6]]  # iterations 3, 7
    assert all(t.header.frame_id == "odom" for t in harness.targets)
    p3, p7 = ([t.point.x, t.point.y, t.point.z] for t in harness.targets)
    np.testing.assert_allclose(p3, grid_to_odom(5 * RES, 0.0, 0.35), atol=1e-5)  # col 15, Fig. 5 height
    np.testing.assert_allclose(p7, grid_to_odom(8 * RES, 0.0, 0.8), atol=1e-5)  # col 18, constant: middle
    # Fig. 9 metric by hand: 11 columns crossed, 8 background (0.1), col 12 and 18 (1.0), col 15 (3.1/5)
    assert harness.entropies[0].data == pytest.approx((8 * 0.1 + 1.0 + 0.62 + 1.0) / 11, abs=1e-5)
    assert harness.entropies[6].data == pytest.approx((9 * 0.1 + 2.0) / 11, abs=1e-5)
    # candidates: window maxima in odom, the chosen one distinguished
    markers = [m for m in harness.candidates[0].markers if m.ns == "gaze_candidates"]
    assert harness.candidates[0].markers[0].action == Marker.DELETEALL
    assert len(markers) == 3  # windows [3, 6), [6, 9), [9, 12) s
    chosen = [m for m in markers if m.scale.x > 0.2]
    assert len(chosen) == 1 and chosen[0].pose.position.y == pytest.approx(p3[1], abs=1e-5)
    assert harness.counter("decisions") == 2 and harness.counter("targets.candidate") == 2


def test_target_strategy_empty_path_and_bad_input(ros: Any) -> None:
    harness = Harness(ros, strategy="target", first_gaze_update=1, gaze_period=1, wait_for_plan=False)
    h = entropy({15: FIG5})
    harness.plan(path_msg(START_NS))
    harness.publish_iteration(h, START_NS + ITERATION_NS)  # no goal yet: the path's end
    assert ros.spin_until(lambda: len(harness.targets) == 1)
    np.testing.assert_allclose([harness.targets[0].point.x, harness.targets[0].point.y],
                               grid_to_odom(10 * RES, 0.0, 0.0)[:2], atol=1e-6)
    harness.goal(3.0, 2.0)
    harness.publish_iteration(h, START_NS + 2 * ITERATION_NS)
    assert ros.spin_until(lambda: len(harness.targets) == 2)
    goal_target = harness.targets[1].point
    assert (goal_target.x, goal_target.y, goal_target.z) == pytest.approx((3.0, 2.0, 0.5))

    # bad inputs: rejected, counted, nothing changes
    harness.plan(path_msg(START_NS, times_s=[0, 1, 1, 2, 3, 4, 5, 6, 7, 8, 9]), expect="rejected.path")
    bad = voxels(h, START_NS + 3 * ITERATION_NS)
    bad.data = bytes(bad.data[:-4])
    iterations = harness.node.iterations
    harness.voxels_pub.publish(bad)
    assert ros.spin_until(lambda: harness.counter("rejected.voxels") == 1)
    assert harness.node.iterations == iterations and len(harness.targets) == 2
    # voxels in a frame that cannot be related to odom: hold, warn
    harness.voxels_pub.publish(voxels(h, START_NS + 3 * ITERATION_NS, frame="elsewhere"))
    assert ros.spin_until(lambda: harness.counter("held.frames") == 1)  # after the wait for the frame
    assert harness.counter("rejected.map_transform") == 1 and len(harness.targets) == 2

    # a path in a frame that cannot be related to the grid: hold, warn; a goal there: rejected
    harness.plan(path_msg(START_NS + 4 * ITERATION_NS, frame="map"))
    harness.publish_iteration(h, START_NS + 4 * ITERATION_NS)
    assert ros.spin_until(lambda: harness.counter("held.frames") == 2)
    bad_goal = PoseStamped(header=Header(frame_id="map"))
    bad_goal.pose.orientation.w = 1.0
    harness.goal_pub.publish(bad_goal)
    assert ros.spin_until(lambda: harness.counter("rejected.goal") == 1)
    assert len(harness.targets) == 2

    # parameters: an invalid value is refused, a valid one applies to the next decision
    refused = harness.node.set_parameters([Parameter("neck_yaw_limits_deg", value=[30.0, -30.0])])[0]
    assert not refused.successful and "lower" in refused.reason
    assert harness.node.set_parameters([Parameter("strategy", value="active")])[0].successful
    assert harness.node.selector.config.strategy == "active"
    # an empty path: gaze at the goal
    harness.plan(Path(header=Header(stamp=ns_to_stamp(START_NS + 5 * ITERATION_NS), frame_id="odom")))
    harness.publish_iteration(h, START_NS + 5 * ITERATION_NS)
    assert ros.spin_until(lambda: len(harness.targets) == 3)
    assert (harness.targets[2].point.x, harness.targets[2].point.y) == pytest.approx((3.0, 2.0))
    assert harness.counter("targets.goal") == 2


def test_an_iteration_ahead_of_its_transform_waits_for_it(ros: Any) -> None:
    harness = Harness(ros, first_gaze_update=2, transform_wait_s=10.0)  # generous: a busy test machine
    h = entropy({15: FIG5})
    harness.publish_iteration(h, START_NS)
    harness.plan(path_msg(START_NS))
    late = START_NS + ITERATION_NS  # voxels before the occupancy node's transform at that stamp
    harness.voxels_pub.publish(voxels(h, late))
    assert ros.spin_until(lambda: harness.node.iterations == 2)
    harness.plan(path_msg(late))
    assert harness.counter("waiting_for_transform") == 1 and harness.targets == []
    harness.transform(harness.grid_tf_pub, ODOM_FROM_GRID, "odom", "gaze_grid", late)
    harness.plan(path_msg(late))  # the next trigger evaluates it
    assert ros.spin_until(lambda: len(harness.targets) == 1)
    assert stamp_to_ns(harness.targets[0].header.stamp) == late
    point = harness.targets[0].point
    np.testing.assert_allclose([point.x, point.y, point.z], grid_to_odom(5 * RES, 0.0, 0.35), atol=1e-5)


def test_random_strategy_within_the_neck_limits(ros: Any) -> None:
    harness = Harness(ros, strategy="random", first_gaze_update=1, gaze_period=1, random_seed=5,
                      neck_yaw_limits_deg=[-30.0, 30.0], neck_pitch_limits_deg=[0.0, 40.0])
    base_yaw = 0.4
    odom_from_base = planar_transform(0.3, 0.1, base_yaw)
    base_from_head = make_transform(rot_y(0.2), (0.05, 0.0, 1.25))
    head_odom = (odom_from_base @ base_from_head)[:3, 3]
    h = entropy({})
    for k in range(1, 6):
        stamp = START_NS + k * ITERATION_NS
        harness.transform(harness.bridge_tf_pub, odom_from_base, "odom", "base_footprint", stamp)
        harness.transform(harness.bridge_tf_pub, base_from_head, "base_footprint",
                          "camera_left_optical_frame", stamp)
        harness.publish_iteration(h, stamp)
        harness.plan(path_msg(stamp))
        assert ros.spin_until(lambda k=k: len(harness.targets) == k)
    points = np.array([[t.point.x, t.point.y, t.point.z] for t in harness.targets])
    v = points - head_odom
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 2.0, atol=1e-5)
    pan = np.degrees(np.arctan2(v[:, 1], v[:, 0]) - base_yaw)
    tilt = np.degrees(-np.arcsin(v[:, 2] / 2.0))
    assert np.all((pan >= -30.0 - 1e-6) & (pan <= 30.0 + 1e-6))
    assert np.all((tilt >= -1e-6) & (tilt <= 40.0 + 1e-6))
    assert len({tuple(np.round(p, 6)) for p in points}) == 5


def test_parameters_match_the_yaml_defaults_and_the_core() -> None:
    specs = {spec.name: spec.default for spec in PARAMETERS}
    yaml_path = FilePath(__file__).resolve().parents[1] / "config" / "gaze_nav.yaml"
    config = yaml.safe_load(yaml_path.read_text())
    shared, block = config["/**"]["ros__parameters"], config["gaze_node"]["ros__parameters"]
    for name, default in specs.items():
        assert (block[name] if name in block else shared[name]) == default, name
    assert set(block) <= set(specs)
    assert config_from_params(specs) == GazeConfig()
    assert all(spec.description for spec in PARAMETERS)


def test_decisions_fall_on_iterations_3_7_11_of_the_published_maps(ros: Any) -> None:
    harness = Harness(ros)
    harness.goal(3.0, 2.0)
    h = entropy({15: FIG5})
    stamps = [START_NS + k * ITERATION_NS for k in range(1, 13)]
    for k, stamp in enumerate(stamps, start=1):
        harness.publish_iteration(h, stamp)
        harness.plan(path_msg(stamp))
        assert ros.spin_until(lambda k=k: harness.counter("evaluations") == k)
    ros.spin_for(0.1)
    assert harness.node.iterations == 12 and harness.counter("iterations") == 12
    assert [stamp_to_ns(t.header.stamp) for t in harness.targets] == [stamps[2], stamps[6], stamps[10]]
    assert [k for k in range(1, 13) if harness.node.is_decision_iteration(k)] == [3, 7, 11]


def test_a_goal_from_a_volatile_publisher_arrives_once_and_a_late_node_gets_the_latched_goal(ros: Any) -> None:
    from rclpy.qos import QoSProfile

    latched = ros.publisher("/goal_pose", PoseStamped, LATCHED_QOS)
    bringup_goal = PoseStamped(header=Header(frame_id="odom"))
    bringup_goal.pose.position.x, bringup_goal.pose.position.y = 1.5, -0.5
    bringup_goal.pose.orientation.w = 1.0
    latched.publish(bringup_goal)  # before the node exists: a node started late
    node = ros.node(GazeNode, diagnostics_period_s=0.2)
    assert ros.spin_until(lambda: int(node.health.snapshot().get("goals", 0)) == 1)
    np.testing.assert_allclose(node._goal_odom_m, [1.5, -0.5, 0.0])
    ros.spin_for(0.2)
    assert node.health.snapshot()["goals"] == 1 and node.goal.received == 1  # the latched goal once

    volatile = ros.publisher("/goal_pose", PoseStamped, QoSProfile(depth=1))  # ros2 topic pub, RViz
    assert ros.spin_until(lambda: volatile.get_subscription_count() >= 1)
    rviz_goal = PoseStamped(header=Header(frame_id="odom"))
    rviz_goal.pose.position.x, rviz_goal.pose.position.y = 3.0, 2.0
    rviz_goal.pose.orientation.w = 1.0
    volatile.publish(rviz_goal)
    assert ros.spin_until(lambda: node.health.snapshot()["goals"] == 2)
    np.testing.assert_allclose(node._goal_odom_m, [3.0, 2.0, 0.0])
    # the latched subscription cannot match that publisher: counted, not warned about (its goals came in)
    assert ros.spin_until(lambda: node.goal.volatile_publishers == 1)

    bringup_goal.pose.position.x = 2.5  # a new latched goal reaches both subscriptions: passed on once
    latched.publish(bringup_goal)
    assert ros.spin_until(lambda: node.goal.duplicates == 1)
    ros.spin_for(0.2)
    assert node.health.snapshot()["goals"] == 3 and node.goal.received == 3
    np.testing.assert_allclose(node._goal_odom_m, [2.5, -0.5, 0.0])


# -- recovery from "no path" -----------------------------------------------------------------------
ROBOT_IN_ODOM = ODOM_FROM_GRID  # the robot at the grid centre, facing the grid's +x (odom +y)


def empty_path(plan_ns: int) -> Path:
    return Path(header=Header(stamp=ns_to_stamp(plan_ns), frame_id="odom"))


def turn_path(plan_ns: int) -> Path:
    """A turn in place at the robot's position: three poses, one per second, all at grid (0, 0)."""
    msg = Path(header=Header(stamp=ns_to_stamp(plan_ns), frame_id="odom"))
    x, y, _ = grid_to_odom(0.0, 0.0, 0.0)
    for k in range(3):
        pose = PoseStamped(header=Header(stamp=ns_to_stamp(plan_ns + k * 1_000_000_000), frame_id="odom"))
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        pose.pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg


def gaze_status(reports: list[Any]) -> list[Any]:
    return [s for array in reports for s in array.status if s.name == "gaze_node: gaze"]


def test_no_path_in_front_of_a_wall_sweeps_the_wall_then_reports_the_goal_unreachable(ros: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    harness = Harness(ros, recovery_max_tries=4, recovery_spacing_m=0.5)
    reports: list[DiagnosticArray] = ros.collect("/diagnostics", DiagnosticArray)
    harness.goal(*grid_to_odom(1.5, 0.0, 0.0)[:2])  # straight ahead, behind a wall at grid x = 1.05 m
    h = np.full((NY, NX, NZ), BACKGROUND)
    p = np.full((NY, NX, NZ), 0.2)
    p[:, 17, :3] = 0.9  # column ix 17 (x = 1.05 m), every row: occupied, well observed
    stamps = [START_NS + k * ITERATION_NS for k in range(1, 8)]
    for k, stamp in enumerate(stamps[:5], start=1):
        harness.transform(harness.bridge_tf_pub, ROBOT_IN_ODOM, "odom", "base_footprint", stamp)
        harness.publish_iteration(h, stamp, p=p)
        harness.plan(empty_path(stamp))
        assert ros.spin_until(lambda k=k: harness.counter("evaluations") == k)
    assert ros.spin_until(lambda: len(harness.targets) == 4)
    ros.spin_for(0.1)
    # tries 1-4 on iterations 1-4 (no waiting for the schedule): the wall cell on the line to the goal, the
    # next ones 0.6 m to either side (nothing within 0.5 m of a looked-at point), then the goal in reach
    assert [stamp_to_ns(t.header.stamp) for t in harness.targets] == stamps[:4]
    points = [[t.point.x, t.point.y, t.point.z] for t in harness.targets]
    np.testing.assert_allclose(points[0], grid_to_odom(1.05, 0.0, 0.8), atol=1e-5)
    np.testing.assert_allclose(points[1], grid_to_odom(1.05, -0.6, 0.8), atol=1e-5)
    np.testing.assert_allclose(points[2], grid_to_odom(1.05, 0.6, 0.8), atol=1e-5)
    np.testing.assert_allclose(points[3], grid_to_odom(1.5, 0.0, 0.5), atol=1e-5)  # the goal
    assert harness.counter("recovery.look") == 3 and harness.counter("recovery.goal") == 1
    assert harness.counter("targets.recovery") == 4 and harness.node.last_decision.source == "recovery"
    recovery_markers = [m for m in harness.candidates[0].markers if m.ns == "gaze_recovery"]
    assert len(recovery_markers) == NY and recovery_markers[0].scale.x == pytest.approx(0.3)  # chosen
    assert [m.text for m in harness.candidates[0].markers if m.ns == "gaze_target"] == ["recovery (look)"]
    # the fifth empty path: the tries are exhausted, ERROR on /diagnostics, no recovery gaze
    assert ros.spin_until(lambda: any(s.level == DiagnosticStatus.ERROR and "goal unreachable" in s.message
                                      for s in gaze_status(reports)))
    assert harness.node.health.snapshot()["recovery_state"].startswith("goal unreachable: no path for 5")
    assert len(harness.targets) == 4 and harness.node.recovery.exhausted
    # a path that moves the robot ends the episode: OK again, the paper's schedule (iteration 7 decides)
    for stamp in stamps[5:]:
        harness.transform(harness.bridge_tf_pub, ROBOT_IN_ODOM, "odom", "base_footprint", stamp)
        harness.publish_iteration(h, stamp, p=p)
        harness.plan(path_msg(stamp))
    assert ros.spin_until(lambda: len(harness.targets) == 5)
    assert stamp_to_ns(harness.targets[4].header.stamp) == stamps[6]
    assert harness.node.recovery.tries == 0 and harness.node.health.snapshot()["recovery_state"] == "ok"
    count = len(reports)
    assert ros.spin_until(lambda: len(gaze_status(reports[count:])) > 0)
    assert gaze_status(reports[count:])[-1].level == DiagnosticStatus.OK


def test_no_path_with_the_goal_behind_requests_a_turn_towards_it(ros: Any) -> None:
    from gaze_nav.geometry import quat_to_matrix, yaw_of

    harness = Harness(ros)
    turns: list[PoseStamped] = ros.collect("/gaze/turn_request", PoseStamped, RELIABLE_QOS)
    harness.goal(*grid_to_odom(-1.5, 0.0, 0.0)[:2])
    h = np.full((NY, NX, NZ), BACKGROUND)
    h[:, :10] = 1.0  # never seen behind the robot
    turned = ROBOT_IN_ODOM @ planar_transform(0.0, 0.0, math.pi)  # facing the grid's -x
    stamps = [START_NS + k * ITERATION_NS for k in range(1, 6)]
    steps = [(empty_path, ROBOT_IN_ODOM), (turn_path, ROBOT_IN_ODOM), (empty_path, ROBOT_IN_ODOM),
             (turn_path, turned)]
    for k, (stamp, (path, robot)) in enumerate(zip(stamps, steps), start=1):
        harness.transform(harness.bridge_tf_pub, robot, "odom", "base_footprint", stamp)
        harness.publish_iteration(h, stamp)
        harness.plan(path(stamp))
        assert ros.spin_until(lambda k=k: harness.counter("evaluations") == k)
    assert ros.spin_until(lambda: len(turns) == 2 and len(harness.targets) == 1)
    ros.spin_for(0.1)
    # the empty paths of iterations 1 and 3 ask for a turn; the turns in place (2, 4) are no tries
    assert [stamp_to_ns(t.header.stamp) for t in turns] == [stamps[0], stamps[2]]
    assert harness.node.recovery.tries == 2 and harness.counter("recovery.turn") == 3
    for turn in turns:
        assert turn.header.frame_id == "odom"
        np.testing.assert_allclose([turn.pose.position.x, turn.pose.position.y, turn.pose.position.z],
                                   [1.0, 0.5, 0.0], atol=1e-9)
        q = turn.pose.orientation
        yaw = yaw_of(quat_to_matrix(q.x, q.y, q.z, q.w))
        assert yaw == pytest.approx(-math.pi / 2, abs=1e-6)  # grid -x: odom -y, the goal's bearing
    arrows = [m for m in harness.candidates[0].markers if m.ns == "gaze_turn"]
    assert len(arrows) == 1 and arrows[0].type == Marker.ARROW
    # turned (iteration 4): the nearest cell on the line within the neck's pitch reach, 0.45 m behind
    assert stamp_to_ns(harness.targets[0].header.stamp) == stamps[3]
    point = harness.targets[0].point
    np.testing.assert_allclose([point.x, point.y, point.z], grid_to_odom(-0.45, 0.0, 0.8), atol=1e-5)
    # the target baseline recovers the same way (a stopped robot looks at what stops it, whatever the strategy):
    # here a turn request again (the cell looked at on iteration 4 is no longer fresh)
    assert harness.node.set_parameters([Parameter("strategy", value="target")])[0].successful
    harness.transform(harness.bridge_tf_pub, turned, "odom", "base_footprint", stamps[4])
    harness.publish_iteration(h, stamps[4])
    harness.plan(empty_path(stamps[4]))
    assert ros.spin_until(lambda: harness.counter("evaluations") == 5)
    assert ros.spin_until(lambda: len(turns) == 3)
    assert stamp_to_ns(turns[-1].header.stamp) == stamps[4] and harness.node.recovery.tries == 3
    assert harness.counter("recovery.turn") == 4 and len(harness.targets) == 1
    # a new goal ends the episode
    harness.goal(3.0, 2.0)
    assert harness.node.recovery.tries == 0


def test_a_turn_in_place_facing_a_held_path_looks_along_it_while_the_base_turns(ros: Any) -> None:
    """The planner turns the robot to face a path its gate holds (a turn-in-place /planner/path, the held path
    on /planner/held_path with the same stamp): the recovery looks at what the gate needs seen on the held
    path during the turn, without an episode's try; the same turn without a held path is the paper's
    schedule (no gaze before iteration 3)."""
    harness = Harness(ros)
    held_pub = ros.publisher("/planner/held_path", Path, LATCHED_QOS)
    assert ros.spin_until(lambda: held_pub.get_subscription_count() >= 1)
    harness.goal(*grid_to_odom(1.5, 0.0, 0.0)[:2])
    h, p = np.full((NY, NX, NZ), BACKGROUND), np.full((NY, NX, NZ), 0.2)
    h[4, 14], p[4, 14] = 1.0, 0.5  # the column 0.6 m ahead on the held path never seen
    first, second = START_NS + ITERATION_NS, START_NS + 2 * ITERATION_NS
    harness.transform(harness.bridge_tf_pub, ROBOT_IN_ODOM, "odom", "base_footprint", first)
    harness.publish_iteration(h, first, p=p)
    held_pub.publish(path_msg(first))
    assert ros.spin_until(lambda: harness.counter("held_paths") == 1)
    harness.plan(turn_path(first))
    assert ros.spin_until(lambda: len(harness.targets) == 1)
    target = harness.targets[0]
    assert stamp_to_ns(target.header.stamp) == first and harness.node.last_decision.source == "recovery"
    np.testing.assert_allclose([target.point.x, target.point.y], grid_to_odom(0.6, 0.0, 0.0)[:2], atol=1e-5)
    assert any(abs(target.point.z - z) < 1e-5 for z in Z_MIN + (np.arange(NZ) + 0.5) * RES_Z)  # a layer's centre
    assert harness.counter("recovery.look") == 1 and harness.node.recovery.tries == 0  # no try: a turn
    # the next turn comes with no held path (the one held belongs to the previous plan): no look
    harness.transform(harness.bridge_tf_pub, ROBOT_IN_ODOM, "odom", "base_footprint", second)
    harness.publish_iteration(h, second, p=p)
    harness.plan(turn_path(second))
    assert ros.spin_until(lambda: harness.counter("evaluations") == 2)
    ros.spin_for(0.1)
    assert len(harness.targets) == 1 and harness.counter("recovery.look") == 1


def test_lockstep_walk_recovers_from_no_path_the_gaze_moves_and_the_path_returns() -> None:
    """The graph in lockstep, walking the corridor scenario with active gaze: every iteration without a
    path gets a recovery decision, and a recovery gaze moves the head and brings a path back. (The
    planner's turn-in-place on ``/gaze/turn_request`` is not needed for this: the episodes that recover
    here are those where the blocking cells are within the neck's reach.)"""
    import os

    from gaze_nav.tools.lockstep import LockstepGraph, LockstepSettings

    scenario = FilePath(__file__).resolve().parents[1] / "config" / "scenarios" / "corridor.yaml"
    settings = LockstepSettings(scenario=scenario, strategy="active", seed=0, walk=True,
                                domain_id=int(os.environ["ROS_DOMAIN_ID"]), stage_timeout_s=60.0)
    records, decisions = [], []
    with LockstepGraph(settings) as graph:
        max_tries = int(graph.nodes["gaze_node"].params["recovery_max_tries"])
        for _ in range(50):
            records.append(graph.iteration())
            snap = graph.counters("gaze_node")
            decisions.append(sum(int(snap.get(f"recovery.{kind}", 0)) for kind in ("look", "goal", "turn")))
            if records[-1].reached_goal:
                break
    empty = [r.path_poses is not None and len(r.path_poses) == 0 for r in records]
    if not any(empty):
        pytest.skip("the planner found a path on every iteration: nothing to recover from")
    run = 0
    recovered = []
    for k, record in enumerate(records):
        run = run + 1 if empty[k] else 0
        made = decisions[k] - (decisions[k - 1] if k else 0)
        if empty[k] and run <= max_tries:
            assert made == 1, f"iteration {record.index}: no path and {made} recovery decisions"
        if (empty[k] and record.gaze_source == "recovery" and k + 1 < len(records)
                and not empty[k + 1] and records[k + 1].path_poses is not None):
            moved = np.degrees(np.abs(np.subtract(records[k + 1].neck_angles, record.neck_angles))).max()
            recovered.append((record.index, float(moved)))
    no_path = [r.index for r, e in zip(records, empty) if e]
    assert recovered, f"no recovery gaze was followed by a path (no path on iterations {no_path})"
    assert any(moved > 5.0 for _, moved in recovered), recovered  # the head turned towards the blocking cells


def test_lockstep_walk_looks_at_the_floor_ahead_before_it_steps_on_it() -> None:
    """The planner's known-space gate in the graph (``known_radius_m``, on by default), walking the paper room
    with active gaze: the first plan is held (the head looks level, so the floor the first steps cover was
    never seen), the recovery looks down near the robot, and only then does the robot walk; the paper's
    planner (``known_radius_m`` 0) walks its first plan at once."""
    import os

    from gaze_nav.tools.lockstep import LockstepGraph, LockstepSettings

    scenario = FilePath(__file__).resolve().parents[1] / "config" / "scenarios" / "paper.yaml"

    def run(iterations: int, **planner: Any) -> list[Any]:
        settings = LockstepSettings(scenario=scenario, strategy="active", seed=0, walk=True,
                                    domain_id=int(os.environ["ROS_DOMAIN_ID"]), overrides={"planner_node": planner})
        with LockstepGraph(settings) as graph:
            return graph.run(iterations)

    def moved(record: Any) -> float:
        return float(np.hypot(*record.base_pose[:2]))  # the walk starts at the odom origin

    gated = run(8)
    assert gated[0].path_poses is not None and len(gated[0].path_poses) == 0
    assert "not seen free yet" in gated[0].plan_reason
    looks = [r for r in gated if r.gaze_source == "recovery"]
    assert looks and looks[0].index == 1
    for look in looks:  # at the floor near the robot, not at the goal 3.6 m away
        assert np.hypot(look.gaze_target[0] - look.base_pose[0], look.gaze_target[1] - look.base_pose[1]) < 1.2
    first_step = next(r.index for r in gated if moved(r) > 0.05)
    assert first_step > looks[0].index and all(moved(r) < 1e-6 for r in gated[: looks[0].index])
    assert not any(r.collided for r in gated)
    paper = run(3, known_radius_m=0.0)
    assert len(paper[0].path_poses) > 10 and paper[0].gaze_source is None and moved(paper[2]) > 0.05


def info_gain_map() -> tuple[np.ndarray, np.ndarray]:
    """``(h, p)``: the path's swept band (|y| <= 0.30 m) beyond 0.3 m from the robot never observed
    (p = 0.5), everything else observed free (p = 0.02)."""
    from gaze_nav.core.occupancy import binary_entropy_bits

    p = np.full((NY, NX, NZ), 0.02)
    p[2:7, 13:] = 0.5
    return binary_entropy_bits(p), p


def test_info_gain_strategy_publishes_the_best_scored_view_and_the_scored_candidates(ros: Any) -> None:
    from gaze_nav.core.kobian import HeadGeometry, camera_poses, gaze_angles

    harness = Harness(ros, strategy="info_gain", first_gaze_update=1, gaze_period=1)
    harness.goal(3.0, 2.0)
    odom_from_base = ODOM_FROM_GRID  # the robot at the path's start (grid x = 0), facing along it
    base_from_camera = camera_poses(HeadGeometry(), 0.0, 0.0)[0]  # neck level, straight ahead
    h, p = info_gain_map()
    stamp = START_NS + ITERATION_NS
    harness.transform(harness.bridge_tf_pub, odom_from_base, "odom", "base_footprint", stamp)
    harness.transform(harness.bridge_tf_pub, base_from_camera, "base_footprint", "camera_left_optical_frame", stamp)
    harness.publish_iteration(h, stamp, p=p)
    harness.plan(path_msg(stamp))
    assert ros.spin_until(lambda: len(harness.targets) == 1 and len(harness.candidates) == 1)
    target = harness.targets[0]
    assert (target.header.frame_id, stamp_to_ns(target.header.stamp)) == ("odom", stamp)
    markers = harness.candidates[0].markers
    assert markers[0].action == Marker.DELETEALL
    views = [m for m in markers if m.ns == "gaze_info_gain"]
    assert len(views) == 1 + 3 + 13 * 8  # the current pose, the 3 window maxima, the 13 x 8 lattice
    assert all(m.header.frame_id == "odom" for m in views)
    chosen = [m for m in views if m.scale.x > 0.2]
    assert len(chosen) == 1
    position = chosen[0].pose.position
    np.testing.assert_allclose([target.point.x, target.point.y, target.point.z], [position.x, position.y, position.z],
                               atol=1e-9)
    scores = [float(m.text.rsplit("= ", 1)[1].split(" ")[0]) for m in views]
    assert float(chosen[0].text.rsplit("= ", 1)[1].split(" ")[0]) == max(scores)
    # the view looks down the unknown band ahead: within one lattice step of straight ahead, looking down
    point_base = transform_points(np.linalg.inv(odom_from_base), np.array([[target.point.x, target.point.y,
                                                                           target.point.z]]))[0]
    yaw, pitch = gaze_angles(HeadGeometry(), point_base)
    assert abs(math.degrees(yaw)) <= 10.0 + 1e-6 and 0.0 < math.degrees(pitch) <= 50.0 + 1e-6
    snap = harness.node.health.snapshot()
    assert snap["decide.info_gain.scored"] == 1 and snap["targets.info_gain"] == 1
    assert snap["decide_ms_last"] > 0.0 and harness.node.last_decision_time_s > 0.0
    # the swept-footprint path entropy (the 0.60 m band around the path's 11 columns) on /diagnostics: the
    # core's on the same cells (float32 as sent), above the centre line's (whose columns are all unknown
    # beyond 0.45 m too, but the band's edges up to 0.45 m are known free)
    from gaze_nav.core.gaze import TimedPath, entropy_grid_from_cells
    from gaze_nav.core.info_gain import swept_path_entropy_bits

    iy, ix, iz = np.meshgrid(np.arange(NY), np.arange(NX), np.arange(NZ), indexing="ij")
    cells = [((ix - (NX - 1) / 2) * RES), ((iy - (NY - 1) / 2) * RES), (Z_MIN + (iz + 0.5) * RES_Z), h]
    grid = entropy_grid_from_cells(*(c.astype(np.float32).astype(float).ravel() for c in cells))
    path = TimedPath(np.column_stack([np.arange(11) * RES, np.zeros(11)]), np.arange(11.0))
    assert snap["swept_path_entropy_bits"] == pytest.approx(swept_path_entropy_bits(grid, path, 0.60), rel=1e-6)
    assert ros.spin_until(lambda: len(harness.entropies) == 1)
    assert 0.0 < snap["swept_path_entropy_bits"] < harness.entropies[0].data


def test_info_gain_without_a_head_pose_holds_and_without_probabilities_gazes_at_the_goal(ros: Any) -> None:
    harness = Harness(ros, strategy="info_gain", first_gaze_update=1, gaze_period=1)
    harness.goal(3.0, 2.0)
    h, p = info_gain_map()
    stamp = START_NS + ITERATION_NS
    harness.publish_iteration(h, stamp, p=p)
    harness.plan(path_msg(stamp))
    assert ros.spin_until(lambda: harness.counter("held.no_head_pose") == 1)
    assert harness.targets == [] and harness.counter("rejected.transform") == 1
    # voxels without the probability field: nothing to predict views with, the goal fallback
    stamp += ITERATION_NS
    harness.transform(harness.bridge_tf_pub, ODOM_FROM_GRID, "odom", "base_footprint", stamp)
    harness.transform(harness.bridge_tf_pub, make_transform(None, (0.08, 0.0, 1.25)), "base_footprint",
                      "camera_left_optical_frame", stamp)
    harness.transform(harness.grid_tf_pub, ODOM_FROM_GRID, "odom", "gaze_grid", stamp)
    cloud = voxels(h, stamp)
    iy, ix, iz = np.meshgrid(np.arange(NY), np.arange(NX), np.arange(NZ), indexing="ij")
    columns = {"x": ((ix - (NX - 1) / 2) * RES).ravel(), "y": ((iy - (NY - 1) / 2) * RES).ravel(),
               "z": (Z_MIN + (iz + 0.5) * RES_Z).ravel(), "entropy": h.ravel()}
    cloud = make_cloud(cloud.header, {k: v.astype(np.float32) for k, v in columns.items()})
    harness.voxels_pub.publish(cloud)
    harness.plan(path_msg(stamp))
    assert ros.spin_until(lambda: len(harness.targets) == 1)
    np.testing.assert_allclose([harness.targets[0].point.x, harness.targets[0].point.y, harness.targets[0].point.z],
                               [3.0, 2.0, 0.5], atol=1e-5)
    assert harness.counter("decide.info_gain.no_probability") == 1 and harness.counter("targets.goal") == 1
