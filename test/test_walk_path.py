"""Paths for a walking controller: re-anchoring and material-change tests (core), the mock's base following
a path geometrically (never racing an old path's schedule, never cutting its corners), and the bridge
handing the driver only materially new paths, re-anchored at the robot and re-timed from now.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from std_msgs.msg import Header

from gaze_nav.conversions.time import ns_to_stamp
from gaze_nav.core.kobian import HeadGeometry
from gaze_nav.core.walk_path import deviation, project, reanchor
from gaze_nav.drivers.mock import MockDriver
from gaze_nav.geometry import matrix_to_quat, rot_z
from gaze_nav.nodes.kobian_bridge import KobianBridge
from gaze_nav.sim.render import StereoRig
from gaze_nav.sim.scenario import parse_scenario
from gaze_nav.sim.world import Simulator

GEOMETRY = HeadGeometry()
EMPTY_ROOM = {"name": "empty", "room": {"size_m": [8.0, 8.0], "wall_height_m": 2.5},
              "robot": {"x": 0.0, "y": 0.0, "yaw_deg": 0.0}, "goal": {"x": 2.0, "y": 0.0}, "obstacles": []}


def corner(start=(0.0, 0.0), legs=(1.2, 0.9), speed=0.15, step=0.15):
    """Along +x for legs[0], a quarter turn left on the spot (3 x 30 deg, 1 s each), along +y for legs[1]:
    (times [s], poses (N, 3)) at ``speed`` [m/s], a pose every ``step`` [m]."""
    x0, y0 = start
    poses = [(x0 + d, y0, 0.0) for d in np.arange(0.0, legs[0] + 1e-9, step)]
    times = [d / speed for d in np.arange(0.0, legs[0] + 1e-9, step)]
    for k in (1, 2, 3):
        poses.append((x0 + legs[0], y0, k * math.pi / 6))
        times.append(times[-1] + 1.0)
    for d in np.arange(step, legs[1] + 1e-9, step):
        poses.append((x0 + legs[0], y0 + d, math.pi / 2))
        times.append(times[-1] + step / speed)
    return np.array(times), np.array(poses)


def distance_to_polyline(point, poses) -> float:
    a, b = poses[:-1, :2], poses[1:, :2]
    ab = b - a
    f = np.clip(np.sum((point - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-18), 0.0, 1.0)
    return float(np.min(np.linalg.norm(point - (a + f[:, None] * ab), axis=1)))


# ------------------------------------------------------------------------------------ core
def test_reanchor_starts_at_the_robot_and_keeps_the_paths_own_timing():
    times = np.array([0.0, 1.0, 2.0, 3.0])
    poses = np.array([[0.0, 0.0, 0.0], [0.15, 0.0, 0.0], [0.30, 0.0, 0.0], [0.45, 0.0, 0.0]])
    # the robot is 1.4 s along it (0.21 m) and 2 cm to the left; the plan is 2.5 s old
    t, p = reanchor(times, poses, 2.5, np.array([0.21, 0.02, 0.05]))
    np.testing.assert_allclose(t, [0.0, 0.6, 1.6])  # from the projection (1.4 s) on, not from 2.5 s
    np.testing.assert_allclose(p, [[0.21, 0.02, 0.05], [0.30, 0.0, 0.0], [0.45, 0.0, 0.0]])
    # on a pose: that pose is not repeated
    t, p = reanchor(times, poses, 0.0, np.array([0.15, 0.0, 0.0]))
    np.testing.assert_allclose(t, [0.0, 1.0, 2.0])
    # a turn in place is told apart by heading
    turn = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.0, 0.0, 1.0]])
    u, d = project(turn, np.array([0.0, 0.0, 0.75]))
    assert u == pytest.approx(1.5) and d == pytest.approx(0.0)


def test_deviation_is_the_lateral_and_heading_difference_over_the_horizon():
    times, poses = corner()
    shifted = poses + np.array([0.0, 0.03, 0.0])
    lateral, heading = deviation((times, poses), (times, shifted), 3.0)
    assert lateral == pytest.approx(0.03, abs=1e-9) and heading == pytest.approx(0.0)
    # a different turn beyond the horizon does not count; within it, it does
    other = poses.copy()
    other[9:, 1] = -other[9:, 1] + 2 * poses[8, 1]
    other[9:, 2] = -other[9:, 2]
    assert deviation((times, poses), (times, other), 3.0) == (pytest.approx(0.0, abs=1e-12), 0.0)
    lateral, heading = deviation((times, poses), (times, other), 14.0)  # 0.45 m along +y and -y
    assert lateral == pytest.approx(0.45, abs=1e-9) and heading == pytest.approx(math.pi, abs=1e-9)


# ------------------------------------------------------------------------------------ the mock's base
@pytest.mark.parametrize("age_s", [0.0, 2.0, 6.0])
def test_an_old_path_is_walked_at_its_own_speed_along_its_corner(age_s):
    sim = Simulator(parse_scenario(EMPTY_ROOM))
    times, poses = corner()
    sim.follow_path(times, poses, sim.time_ns - int(age_s * 1e9))  # stamped age_s in the past
    previous = np.array(sim.base_pose[:2])
    worst, fastest = 0.0, 0.0
    for _ in range(int((times[-1] + 2.0) / 0.05)):
        sim.step(0.05)
        now = np.array(sim.base_pose[:2])
        worst = max(worst, distance_to_polyline(now, poses))
        fastest = max(fastest, float(np.linalg.norm(now - previous)) / 0.05)
        previous = now
    assert worst < 1e-9  # on the polyline: the corner is walked, not cut
    assert fastest <= 0.15 + 1e-9  # the path's speed, not a rush to catch up with its schedule
    assert sim.base_pose == pytest.approx((1.2, 0.9, math.pi / 2), abs=1e-9) and not sim.walking


def test_a_path_handed_off_the_robot_is_joined_slowly_without_cutting_the_corner():
    start = {**EMPTY_ROOM, "robot": {"x": 0.3, "y": -0.08, "yaw_deg": 0.0}}
    sim = Simulator(parse_scenario(start))
    times, poses = corner()
    sim.follow_path(times, poses, sim.time_ns - 2_000_000_000)  # 2 s old: the robot stands 0.3 m along
    previous = np.array(sim.base_pose[:2])
    distances, speeds = [], []
    for _ in range(int((times[-1] + 2.0) / 0.05)):
        sim.step(0.05)
        now = np.array(sim.base_pose[:2])
        distances.append(distance_to_polyline(now, poses))
        speeds.append(float(np.linalg.norm(now - previous)) / 0.05)
        previous = now
    assert max(distances) <= 0.08 + 1e-9 and distances[19] == pytest.approx(0.08 - 0.05 * 1.0)  # 5 cm/s
    assert max(distances[60:]) < 1e-9  # on the path before the corner
    assert max(speeds) <= 0.15 + 0.05 + 1e-9
    assert sim.base_pose == pytest.approx((1.2, 0.9, math.pi / 2), abs=1e-9)


# ------------------------------------------------------------------------------------ the bridge
def path_msg(plan_ns: int, times_s, poses) -> Path:
    msg = Path(header=Header(stamp=ns_to_stamp(plan_ns), frame_id="odom"))
    for t, (x, y, yaw) in zip(times_s, poses, strict=True):
        pose = PoseStamped(header=Header(stamp=ns_to_stamp(plan_ns + int(round(t * 1e9))), frame_id="odom"))
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        o = pose.pose.orientation
        o.x, o.y, o.z, o.w = matrix_to_quat(rot_z(yaw))
        msg.poses.append(pose)
    return msg


def bridge(ros, scenario=EMPTY_ROOM):
    rig = StereoRig(width=32, height=24, baseline_m=GEOMETRY.baseline_m)
    driver = MockDriver(Simulator(parse_scenario(scenario), GEOMETRY, rig))
    node = ros.node(KobianBridge, parameter_overrides={"lockstep": True, "camera_rate_hz": 0.5, "walk": True},
                    driver=driver)
    handed = []
    original = driver.follow_path
    driver.follow_path = lambda t, p, s: (handed.append((np.array(t), np.array(p), s)), original(t, p, s))
    return node, driver.simulator, handed


def test_the_bridge_hands_an_old_path_re_anchored_and_re_timed_and_the_base_keeps_to_it(ros):
    node, sim, handed = bridge(ros)
    times, poses = corner()
    for _ in range(60):
        node.step(0.05)
    node._on_path(path_msg(sim.time_ns - 2_000_000_000, times, poses))  # planned 2 s ago at the start
    ((t, p, start_ns),) = handed
    assert start_ns == sim.time_ns  # re-timed from now
    np.testing.assert_allclose(p[0], sim.base_pose)  # starting at the robot
    np.testing.assert_allclose(t, times)  # the robot stood at the start: the plan's own timing
    worst = 0.0
    for _ in range(int((times[-1] + 2.0) / 0.05)):
        node.step(0.05)
        worst = max(worst, distance_to_polyline(np.array(sim.base_pose[:2]), poses))
    assert worst < 1e-9 and sim.base_pose == pytest.approx((1.2, 0.9, math.pi / 2), abs=1e-9)
    assert node.health.snapshot()["paths_handed"] == 1


def test_a_materially_unchanged_replan_changes_nothing_and_an_empty_path_stops(ros):
    node, sim, handed = bridge(ros)
    times, poses = corner()
    plan_ns = sim.time_ns
    node._on_path(path_msg(plan_ns, times, poses))
    for _ in range(60):  # 3 s: 0.45 m along
        node.step(0.05)
    # a replan on the grid of 1 s ago, from the robot's pose then, on a lattice 4 cm to the side
    grid_ns = sim.time_ns - 1_000_000_000
    replan = poses[2:] + np.array([0.0, 0.04, 0.0])
    replan[0] = (0.30, 0.0, 0.0)
    node._on_path(path_msg(grid_ns, times[2:] - times[2], replan))
    assert len(handed) == 1  # what the driver follows did not change
    snapshot = node.health.snapshot()
    assert snapshot["paths_unchanged"] == 1 and snapshot["paths"] == 2
    # 4 cm (and the 4 cm side step's 0.07 s at the start: 3 s along, the stretches end 1 cm apart)
    assert snapshot["path_deviation_m"] == pytest.approx(0.0412, abs=1e-4)
    # a plan 30 cm to the side is new: handed from the robot's pose, now
    moved = poses[2:] + np.array([0.0, 0.3, 0.0])
    moved[0] = (0.30, 0.0, 0.0)
    node._on_path(path_msg(grid_ns, times[2:] - times[2], moved))
    assert len(handed) == 2
    t, p, start_ns = handed[-1]
    assert start_ns == sim.time_ns and t[0] == 0.0
    np.testing.assert_allclose(p[0], sim.base_pose, atol=1e-12)
    for _ in range(20):
        node.step(0.05)
    # an empty path means stop: the robot stands where it is
    node._on_path(path_msg(sim.time_ns, [], []))
    stopped = sim.base_pose
    for _ in range(20):
        node.step(0.05)
    assert sim.base_pose == stopped and not sim.walking
    assert len(handed) == 3 and handed[-1][0].size == 0 and node.health.snapshot()["paths_stop"] == 1
