"""Node tests of planner_node: real grids, transforms and goals in, timed paths out (in-process).

Scene: the gaze_grid frame sits at (1.0, 0.5) in odom with yaw 0.4 rad; the robot's base is 5 cm
behind the grid origin, turned 0.1 rad further; the grid is the default 61 x 61 at 0.15 m, never
observed (-1) unless a test adds obstacles. The paper's goal: 3 m ahead and 2 m to the left.
"""

from __future__ import annotations

import math
import time
from dataclasses import fields
from pathlib import Path as FilePath
from typing import Any

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TransformStamped
from nav_msgs.msg import GridCells, OccupancyGrid, Path
from rclpy.parameter import Parameter
from std_msgs.msg import Header

from gaze_nav.conversions.occupancy_grid import GridInfo, array_to_grid, grid_to_array
from gaze_nav.conversions.time import ns_to_stamp, stamp_to_ns
from gaze_nav.conversions.transforms import matrix_to_pose, matrix_to_transform
from gaze_nav.core.costmap import build_costmap
from gaze_nav.core.planner import PlannerConfig
from gaze_nav.geometry import planar_transform
from gaze_nav.nodes.planner_node import PARAMETERS, PlannerNode
from gaze_nav.ros.qos import LATCHED_QOS, RELIABLE_QOS, TRANSFORM_QOS

RES = 0.15
N = 61
STAMP_NS = 5_000_000_000
ODOM_FROM_GRID = planar_transform(1.0, 0.5, 0.4)
ODOM_FROM_BASE = ODOM_FROM_GRID @ planar_transform(-0.05, 0.0, 0.1)


def grid_point(x_m: float, y_m: float) -> np.ndarray:
    """A gaze_grid point (x, y) in odom, (3,)."""
    return (ODOM_FROM_GRID @ np.array([x_m, y_m, 0.0, 1.0]))[:3]


def cell(x_m: float, y_m: float) -> tuple[int, int]:
    """(iy, ix) of the cell containing gaze_grid point (x, y)."""
    return int(math.floor(y_m / RES + N / 2)), int(math.floor(x_m / RES + N / 2))


def make_grid(values: np.ndarray, stamp_ns: int) -> OccupancyGrid:
    """An OccupancyGrid in gaze_grid with the contract's geometry (origin at -N/2 res)."""
    info = GridInfo(RES, N, N, planar_transform(-N / 2 * RES, -N / 2 * RES, 0.0), "gaze_grid")
    return array_to_grid(values, info, Header(stamp=ns_to_stamp(stamp_ns), frame_id="gaze_grid"))


def goal_msg(point: np.ndarray, frame: str = "odom") -> PoseStamped:
    """A goal at ``point`` (3,) in ``frame``."""
    msg = PoseStamped(header=Header(frame_id=frame))
    msg.pose = matrix_to_pose(planar_transform(float(point[0]), float(point[1]), 0.0))
    return msg


def xy(msg: PoseStamped) -> np.ndarray:
    """(x, y) of a pose."""
    return np.array([msg.pose.position.x, msg.pose.position.y])


class Harness:
    """The node, publishers of its inputs and collectors of its outputs."""

    def __init__(self, ros: Any, **overrides: Any) -> None:
        self.ros = ros
        overrides = {"known_radius_m": 0.0, **overrides}  # the paper's planner; the gate is tested on its own
        self.node: PlannerNode = ros.node(PlannerNode, parameter_overrides=overrides, diagnostics_period_s=0.2)
        self.grid_tf = ros.publisher("/occupancy_node/transforms", TransformStamped, TRANSFORM_QOS)
        self.robot_tf = ros.publisher("/kobian_bridge/transforms", TransformStamped, TRANSFORM_QOS)
        self.grids = ros.publisher("/occupancy/grid", OccupancyGrid, LATCHED_QOS)
        self.goals = ros.publisher("/goal_pose", PoseStamped, LATCHED_QOS)
        self.paths: list[Path] = ros.collect("/planner/path", Path, LATCHED_QOS)
        self.held: list[Path] = ros.collect("/planner/held_path", Path, LATCHED_QOS)
        self.explored: list[GridCells] = ros.collect("/planner/explored", GridCells, RELIABLE_QOS)
        self.costmaps: list[OccupancyGrid] = ros.collect("/planner/costmap", OccupancyGrid, LATCHED_QOS)
        self.diagnostics: list[DiagnosticArray] = ros.collect("/diagnostics", DiagnosticArray, 10)
        assert ros.spin_until(
            lambda: (
                all(
                    pub.get_subscription_count() >= 1
                    for pub in (self.grid_tf, self.robot_tf, self.grids, self.goals)
                )
                and all(
                    pub.get_subscription_count() >= 1
                    for pub in (self.node.path_pub, self.node.explored_pub, self.node.costmap_pub)
                )
            )
        )

    def send_transforms(self, stamp_ns: int) -> None:
        """odom → gaze_grid and odom → base_footprint at ``stamp_ns``; waits until both are in."""
        before = self.node.listener.received
        stamp = ns_to_stamp(stamp_ns)
        self.grid_tf.publish(matrix_to_transform(ODOM_FROM_GRID, "odom", "gaze_grid", stamp))
        self.robot_tf.publish(matrix_to_transform(ODOM_FROM_BASE, "odom", "base_footprint", stamp))
        assert self.ros.spin_until(lambda: self.node.listener.received >= before + 2)

    def send_grid(self, values: np.ndarray, stamp_ns: int, expect_path: bool = True) -> Path | None:
        """Transforms + grid at ``stamp_ns``; returns the path planned on it (None if none expected)."""
        self.send_transforms(stamp_ns)
        grids_before = self.node.health.snapshot()["grids"]
        paths_before = len(self.paths)
        self.grids.publish(make_grid(values, stamp_ns))
        assert self.ros.spin_until(lambda: self.node.health.snapshot()["grids"] > grids_before)
        if not expect_path:
            self.ros.spin_for(0.1)
            return None
        assert self.ros.spin_until(lambda: len(self.paths) > paths_before)
        return self.paths[-1]

    def send_goal(self, msg: PoseStamped, expect_path: bool = True) -> Path | None:
        """Publish a goal; returns the new path if one is expected."""
        paths_before = len(self.paths)
        goals_before = self.node.health.snapshot().get("goals", 0)
        rejected_before = self.node.health.snapshot().get("rejected", 0)
        self.goals.publish(msg)
        assert self.ros.spin_until(
            lambda: (
                self.node.health.snapshot().get("goals", 0) > goals_before
                or self.node.health.snapshot().get("rejected", 0) > rejected_before
            )
        )
        if not expect_path:
            self.ros.spin_for(0.1)
            return None
        assert self.ros.spin_until(lambda: len(self.paths) > paths_before)
        return self.paths[-1]

    def planner_status(self, predicate) -> DiagnosticStatus | None:
        """Wait for a /diagnostics status of this node's planner stage satisfying ``predicate``."""

        def find() -> DiagnosticStatus | None:
            for array in reversed(self.diagnostics):
                for status in array.status:
                    if status.name == "planner_node: planner" and predicate(status):
                        return status
            return None

        self.ros.spin_until(lambda: find() is not None, timeout_s=3.0)
        return find()


@pytest.fixture
def harness(ros: Any) -> Harness:
    return Harness(ros)


def test_paper_goal_gives_a_timed_path_in_odom_from_the_robot_to_the_goal(harness: Harness) -> None:
    goal = (ODOM_FROM_BASE @ np.array([3.0, 2.0, 0.0, 1.0]))[:3]  # 3 m ahead, 2 m to the left
    harness.send_goal(goal_msg(goal), expect_path=False)  # no grid yet: nothing planned
    assert not harness.paths
    path = harness.send_grid(-np.ones((N, N), dtype=np.int8), STAMP_NS)
    assert path.header.frame_id == "odom"
    assert stamp_to_ns(path.header.stamp) == STAMP_NS
    assert len(path.poses) > 20
    np.testing.assert_allclose(xy(path.poses[0]), ODOM_FROM_BASE[:2, 3], atol=1e-6)
    assert np.linalg.norm(xy(path.poses[-1]) - goal[:2]) <= 0.3 + 1e-6
    steps = np.linalg.norm(np.diff([xy(p) for p in path.poses], axis=0), axis=1)
    np.testing.assert_allclose(steps, 0.15, atol=1e-6)
    # Pose i is stamped plan_time + i * step_m / velocity_mps = plan_time + i s.
    stamps = [stamp_to_ns(p.header.stamp) for p in path.poses]
    assert stamps == [STAMP_NS + i * 1_000_000_000 for i in range(len(path.poses))]
    assert all(p.header.frame_id == "odom" for p in path.poses)
    length = float(np.sum(steps))
    assert abs(length - math.hypot(3.0, 2.0)) <= 0.1 * math.hypot(3.0, 2.0)

    assert harness.ros.spin_until(lambda: harness.explored and harness.costmaps)
    explored = harness.explored[-1]
    # The costmap is on the odom-aligned lattice (costmap_in_odom): explored cells and costmap in odom.
    assert explored.header.frame_id == "odom" and len(explored.cells) > 0
    assert explored.cell_width == pytest.approx(RES)
    values, info = grid_to_array(harness.costmaps[-1])
    assert info.frame_id == "odom" and np.all(values == 50)  # unknown = prior 0.5, still walkable
    np.testing.assert_allclose(info.origin[:3, :3], np.eye(3), atol=1e-12)
    lattice = info.origin[:2, 3] / RES + 0.5  # cell centres at integer multiples of the resolution
    np.testing.assert_allclose(lattice - np.round(lattice), 0.0, atol=1e-5)  # float32 origin in the message
    assert values.shape[0] > N and values.shape[1] > N  # the turned grid's bounding box
    snapshot = harness.node.health.snapshot()
    assert snapshot["plans"] == 1 and snapshot["last_status"] == "reached"
    assert harness.planner_status(lambda s: s.level == DiagnosticStatus.OK and "reached" in s.message)


def test_the_search_result_comes_back_on_rclpy_s_wait_set_executor_too(ros_wait_set: Any) -> None:
    """The worker hands its result back as an executor task: on the wait-set executor as on the events
    executor the other tests run on (a guard condition would not run on the events executor)."""
    from rclpy.executors import SingleThreadedExecutor

    harness = Harness(ros_wait_set)
    assert type(ros_wait_set.executor) is SingleThreadedExecutor
    harness.send_goal(goal_msg((ODOM_FROM_BASE @ np.array([3.0, 2.0, 0.0, 1.0]))[:3]), expect_path=False)
    path = harness.send_grid(-np.ones((N, N), dtype=np.int8), STAMP_NS)
    assert stamp_to_ns(path.header.stamp) == STAMP_NS and len(path.poses) > 20
    assert harness.node.health.snapshot()["plans"] == 1


def test_the_closed_list_is_built_only_while_someone_subscribes(harness: Harness, monkeypatch: Any) -> None:
    """``/planner/explored`` (thousands of cells made in Python) is built only for a subscriber (RViz, a
    bag): without one the path goes out and no GridCells is made."""
    from gaze_nav.nodes import planner_support

    built: list[int] = []
    original = planner_support.explored_msg
    monkeypatch.setattr(planner_support, "explored_msg", lambda *a: built.append(1) or original(*a))
    harness.send_goal(goal_msg((ODOM_FROM_BASE @ np.array([3.0, 2.0, 0.0, 1.0]))[:3]), expect_path=False)
    harness.send_grid(-np.ones((N, N), dtype=np.int8), STAMP_NS)
    assert built == [1] and harness.ros.spin_until(lambda: len(harness.explored) == 1)
    helper = harness.ros.helper_node()
    for sub in [s for s in helper.subscriptions if s.topic_name == "/planner/explored"]:
        helper.destroy_subscription(sub)
    assert harness.ros.spin_until(lambda: harness.node.explored_pub.get_subscription_count() == 0)
    path = harness.send_grid(-np.ones((N, N), dtype=np.int8), STAMP_NS + 1_000_000_000)
    assert len(path.poses) > 20 and built == [1] and len(harness.explored) == 1


def test_unreachable_goals_behave_as_specified(harness: Harness) -> None:
    unknown = -np.ones((N, N), dtype=np.int8)
    harness.send_grid(unknown, STAMP_NS, expect_path=False)
    # 1. Outside the grid (8 m ahead along the grid's x): approached through the closest reachable cell.
    path = harness.send_goal(goal_msg(grid_point(8.0, 0.0)))
    assert len(path.poses) > 0
    end_in_grid = np.linalg.solve(ODOM_FROM_GRID, np.array([*xy(path.poses[-1]), 0.0, 1.0]))
    assert end_in_grid[0] >= 4.575 - 0.15 - 0.3 - 1e-6  # near the grid's +x border cell
    snapshot = harness.node.health.snapshot()
    assert snapshot["goal_adjusted"] is True and "outside the grid" in snapshot["last_reason"]
    assert snapshot["last_status"] == "approached"
    assert harness.planner_status(lambda s: "outside the grid" in s.message)

    # 2. Inside an obstacle with no walkable cell within goal_tolerance_m: the goal moves to the nearest
    # reachable walkable cell (within goal_search_radius_m), reported in the goal's frame.
    blocked = unknown.copy()
    iy, ix = cell(2.0, 1.0)
    blocked[iy - 3 : iy + 4, ix - 3 : ix + 4] = 100
    harness.send_grid(blocked, STAMP_NS + 1_000_000_000, expect_path=False)
    path = harness.send_goal(goal_msg(grid_point(2.0, 1.0)))
    assert len(path.poses) > 0 and path.header.frame_id == "odom"
    snapshot = harness.node.health.snapshot()
    assert snapshot["last_status"] == "reached" and "goal moved" in snapshot["last_reason"]
    moved = snapshot["goal_moved_to"]
    assert moved.endswith(" m in odom") and moved in snapshot["last_reason"]
    mx, my = (float(v) for v in moved[1 : moved.index(")")].split(","))
    assert 0.3 < math.hypot(mx - grid_point(2.0, 1.0)[0], my - grid_point(2.0, 1.0)[1]) <= 1.0 + RES
    np.testing.assert_allclose(xy(path.poses[-1]), [mx, my], atol=0.005 + 1e-9)  # the path's end, to the cm
    assert harness.planner_status(lambda s: s.level == DiagnosticStatus.OK and "goal moved" in s.message)

    # 3. Inside an obstacle but with walkable cells within tolerance: ends within it of the goal. On the paper's
    # square window on the egocentric grid (both stay selectable).
    results = harness.node.set_parameters([Parameter("footprint_model", value="square"),
                                           Parameter("costmap_in_odom", value=False)])
    assert all(r.successful for r in results)
    edge = unknown.copy()
    edge[iy - 3 : iy + 4, ix + 2 : ix + 9] = 100  # dilated by 2 cells: the goal cell is just inside
    path = harness.send_grid(edge, STAMP_NS + 2_000_000_000)
    assert len(path.poses) > 0
    assert np.linalg.norm(xy(path.poses[-1]) - grid_point(2.0, 1.0)[:2]) <= 0.3 + 1e-6
    assert harness.node.health.snapshot()["goal_adjusted"] is True
    assert grid_to_array(harness.costmaps[-1])[1].frame_id == "gaze_grid"
    harness.node.set_parameters([Parameter("footprint_model", value="disc"), Parameter("costmap_in_odom", value=True)])

    # 4. Enclosed goal, the ring's outside beyond goal_search_radius_m: the path approaches it.
    ring = unknown.copy()
    ring[iy - 8 : iy + 9, ix - 8 : ix + 9] = 100
    ring[iy - 5 : iy + 6, ix - 5 : ix + 6] = 0
    path = harness.send_grid(ring, STAMP_NS + 3_000_000_000)
    assert len(path.poses) > 0
    snapshot = harness.node.health.snapshot()
    assert snapshot["last_status"] == "approached" and snapshot["plans_failed"] == 0
    assert "cannot be reached" in snapshot["last_reason"]
    end = np.linalg.norm(xy(path.poses[-1]) - grid_point(2.0, 1.0)[:2])
    assert 8 * RES <= end <= (8 + 3 + 1) * RES  # outside the ring and its dilation, within a cell of the nearest


def test_bad_inputs_are_rejected_and_change_nothing(harness: Harness) -> None:
    unknown = -np.ones((N, N), dtype=np.int8)
    harness.send_grid(unknown, STAMP_NS, expect_path=False)
    good = grid_point(2.0, -1.0)
    first = harness.send_goal(goal_msg(good))
    assert np.linalg.norm(xy(first.poses[-1]) - good[:2]) <= 0.3 + 1e-6

    nan_goal = goal_msg(np.array([math.nan, 1.0, 0.0]))
    harness.send_goal(nan_goal, expect_path=False)
    unknown_frame = goal_msg(np.array([1.0, 1.0, 0.0]), frame="nowhere")
    harness.send_goal(unknown_frame, expect_path=False)
    malformed = make_grid(unknown, STAMP_NS + 1_000_000_000)
    malformed.data = malformed.data[:-5]
    harness.grids.publish(malformed)
    assert harness.ros.spin_until(
        lambda: harness.node.health.snapshot().get("rejected.malformed_grid", 0) >= 1
    )
    out_of_range = unknown.copy()
    out_of_range[3, 3] = 120
    harness.grids.publish(make_grid(out_of_range, STAMP_NS + 1_000_000_000))
    harness.ros.spin_until(lambda: harness.node.health.snapshot().get("rejected.malformed_grid", 0) >= 2)
    snapshot = harness.node.health.snapshot()
    assert snapshot["rejected.goal_not_finite"] == 1
    assert snapshot["rejected.goal_frame"] == 1
    assert snapshot["rejected.malformed_grid"] == 2
    assert len(harness.paths) == 1  # nothing was planned on the rejected inputs

    # The previous goal is still the goal: the next grid plans to it.
    path = harness.send_grid(unknown, STAMP_NS + 2_000_000_000)
    assert np.linalg.norm(xy(path.poses[-1]) - good[:2]) <= 0.3 + 1e-6
    assert stamp_to_ns(path.header.stamp) == STAMP_NS + 2_000_000_000

    # A grid that arrives before its transform waits for it (transform_wait_s).
    later = STAMP_NS + 3_000_000_000
    paths_before = len(harness.paths)
    harness.grids.publish(make_grid(unknown, later))
    harness.ros.spin_for(0.2)
    assert len(harness.paths) == paths_before
    harness.send_transforms(later)
    assert harness.ros.spin_until(lambda: len(harness.paths) > paths_before)
    assert stamp_to_ns(harness.paths[-1].header.stamp) == later

    # A goal in another resolvable frame (base_footprint) is transformed into odom.
    robot_goal = goal_msg(np.array([2.5, 1.0, 0.0]), frame="base_footprint")
    path = harness.send_goal(robot_goal)
    expected = (ODOM_FROM_BASE @ np.array([2.5, 1.0, 0.0, 1.0]))[:2]
    assert np.linalg.norm(xy(path.poses[-1]) - expected) <= 0.3 + 1e-6


def test_parameters_match_the_yaml_defaults_and_the_core() -> None:
    specs = {spec.name: spec.default for spec in PARAMETERS}
    core = {f.name: f.default for f in fields(PlannerConfig) if f.name != "motions"}
    for name, default in core.items():
        assert specs[name] == default, name
    root = yaml.safe_load((FilePath(__file__).resolve().parents[1] / "config" / "gaze_nav.yaml").read_text())
    block = root["planner_node"]["ros__parameters"]
    shared = root["/**"]["ros__parameters"]
    for name, default in specs.items():
        assert (block[name] if name in block else shared[name]) == default, name
    assert set(block) <= set(specs)


def _maze() -> np.ndarray:
    """Walls everywhere but a hall around the robot and a 1-cell corridor out of it with a sharp corner:
    connected cell by cell, but no sequence of motions (turns <= 30 deg) takes the corner: the goal at the
    corridor's end is unreachable, and the planner approaches the reachable cell closest to it."""
    values = np.full((N, N), 100, dtype=np.int8)
    values[5:56, 5:40] = 0
    values[30, 40:50] = 0
    values[30:50, 50] = 0
    return values


def _slow_harness(ros: Any) -> Harness:
    # No dilation (a 0.1 m footprint without the disc's margin: the corridor stays open), 5 deg headings (72).
    return Harness(ros, footprint_m=0.1, footprint_margin_m=0.0, turn_step_deg=5.0, max_expansions=100_000_000,
                   max_planning_time_s=10.0)


def test_a_newer_grid_cancels_the_running_search_and_transforms_keep_coming_in(ros: Any) -> None:
    harness = _slow_harness(ros)
    node = harness.node
    # The maze's search runs until it is cancelled (the planner's reachability check makes the real one end in
    # about 10 ms, too short to be seen running every time); then the real search, cancelled, gives its result.
    real_plan, calls = node.planner.plan, []

    def plan_until_cancelled(costmap: Any, start: Any, goal: Any, cancel: Any = None) -> Any:
        calls.append(goal)
        deadline = time.monotonic() + 10.0
        while len(calls) == 1 and not cancel() and time.monotonic() < deadline:
            time.sleep(0.001)
        return real_plan(costmap, start, goal, cancel=cancel)

    node.planner.plan = plan_until_cancelled
    goal = grid_point(3.0, 2.7)  # the corridor's end, cell (50, 48)
    harness.send_goal(goal_msg(goal), expect_path=False)
    harness.send_transforms(STAMP_NS)
    harness.grids.publish(make_grid(_maze(), STAMP_NS))
    assert ros.spin_until(lambda: node.worker.running, timeout_s=5.0)
    received = node.listener.received
    later = STAMP_NS + 1_000_000_000
    harness.grid_tf.publish(matrix_to_transform(ODOM_FROM_GRID, "odom", "gaze_grid", ns_to_stamp(later)))
    harness.robot_tf.publish(matrix_to_transform(ODOM_FROM_BASE, "odom", "base_footprint", ns_to_stamp(later)))
    assert ros.spin_until(lambda: node.listener.received >= received + 2, timeout_s=2.0)
    assert node.worker.running, "the transforms arrived while the search ran"
    assert node.history.latest_stamp_ns("odom", "base_footprint") == later
    paths_before = len(harness.paths)
    open_grid = np.zeros((N, N), dtype=np.int8)
    harness.grids.publish(make_grid(open_grid, later))  # cancels the maze's search
    assert ros.spin_until(lambda: len(harness.paths) > paths_before, timeout_s=10.0)
    ros.spin_for(0.3)
    stamps = [stamp_to_ns(p.header.stamp) for p in harness.paths[paths_before:]]
    assert stamps == [later], "one path, planned on the newer grid; none for the cancelled one"
    assert np.linalg.norm(xy(harness.paths[-1].poses[-1]) - goal[:2]) <= 0.3 + 1e-6
    snapshot = node.health.snapshot()
    assert snapshot["plans_cancelled"] == 1 and snapshot["plans"] == 1 and snapshot["plans_failed"] == 0
    assert node.last_result.status.value == "reached" and node.worker.idle


def test_a_failed_search_keeps_the_previous_path_while_it_is_walkable(harness: Harness) -> None:
    from rclpy.parameter import Parameter

    node = harness.node
    goal = (ODOM_FROM_BASE @ np.array([3.0, 2.0, 0.0, 1.0]))[:3]
    harness.send_goal(goal_msg(goal), expect_path=False)
    # seen free everywhere: on never-observed space, with known_radius_m, the path near the robot would not be
    # walked, which the last part checks
    unknown = np.zeros((N, N), dtype=np.int8)
    first = harness.send_grid(unknown, STAMP_NS)
    assert len(first.poses) > 15
    # The robot walked to pose 5; the search now fails (a budget of one expansion).
    assert node.set_parameters([Parameter("max_expansions", value=1)])[0].successful
    at_pose_5 = first.poses[5].pose
    odom_from_robot = planar_transform(at_pose_5.position.x, at_pose_5.position.y, 0.3)
    later = STAMP_NS + 6_000_000_000
    received = node.listener.received
    harness.grid_tf.publish(matrix_to_transform(ODOM_FROM_GRID, "odom", "gaze_grid", ns_to_stamp(later)))
    harness.robot_tf.publish(matrix_to_transform(odom_from_robot, "odom", "base_footprint", ns_to_stamp(later)))
    assert harness.ros.spin_until(lambda: node.listener.received >= received + 2)
    paths_before = len(harness.paths)
    harness.grids.publish(make_grid(unknown, later))
    assert harness.ros.spin_until(lambda: len(harness.paths) > paths_before)
    kept = harness.paths[-1]
    assert stamp_to_ns(kept.header.stamp) == later and kept.header.frame_id == "odom"
    assert len(kept.poses) == len(first.poses) - 5
    for old, new in zip(first.poses[5:], kept.poses, strict=True):  # the same poses, stamps kept (absolute)
        assert new.header.stamp == old.header.stamp and new.pose == old.pose
    snapshot = node.health.snapshot()
    assert snapshot["kept_previous_path"] == 1 and snapshot["path_source"] == "kept_previous"
    assert snapshot["last_status"] == "budget_exceeded" and snapshot["plans_failed"] == 1
    assert harness.planner_status(lambda s: s.level == DiagnosticStatus.WARN and "keeping the previous" in s.message)

    # An obstacle on the rest of the path: no longer walkable, the robot stops (an empty path).
    blocked = unknown.copy()
    ahead = np.linalg.solve(ODOM_FROM_GRID, np.array([*xy(first.poses[10]), 0.0, 1.0]))
    iy, ix = cell(ahead[0], ahead[1])
    blocked[iy - 1 : iy + 2, ix - 1 : ix + 2] = 100
    latest = later + 1_000_000_000
    received = node.listener.received
    harness.grid_tf.publish(matrix_to_transform(ODOM_FROM_GRID, "odom", "gaze_grid", ns_to_stamp(latest)))
    harness.robot_tf.publish(matrix_to_transform(odom_from_robot, "odom", "base_footprint", ns_to_stamp(latest)))
    assert harness.ros.spin_until(lambda: node.listener.received >= received + 2)
    paths_before = len(harness.paths)
    harness.grids.publish(make_grid(blocked, latest))
    assert harness.ros.spin_until(lambda: len(harness.paths) > paths_before)
    assert stamp_to_ns(harness.paths[-1].header.stamp) == latest and len(harness.paths[-1].poses) == 0
    snapshot = node.health.snapshot()
    assert snapshot["kept_previous_path"] == 1 and snapshot["path_source"] == "stop"

    # A map that never observed anything beyond the start's surroundings: the path's first known_radius_m
    # from the robot (0.75 m from the start) could touch unseen space.
    # A new search (the budget back) finds its path but, with known_radius_m (walking: 0.3 m), does not walk it
    # either: it leaves more than max_turn_deg off the robot's heading, so the robot turns in place to face it
    # (then stops to look).
    assert node.set_parameters([Parameter("max_expansions", value=200000), Parameter("known_radius_m", value=0.3)])[
        0].successful
    last = latest + 1_000_000_000
    received = node.listener.received
    harness.grid_tf.publish(matrix_to_transform(ODOM_FROM_GRID, "odom", "gaze_grid", ns_to_stamp(last)))
    harness.robot_tf.publish(matrix_to_transform(odom_from_robot, "odom", "base_footprint", ns_to_stamp(last)))
    assert harness.ros.spin_until(lambda: node.listener.received >= received + 2)
    paths_before = len(harness.paths)
    harness.grids.publish(make_grid(-np.ones((N, N), dtype=np.int8), last))
    assert harness.ros.spin_until(lambda: len(harness.paths) > paths_before)
    turn = harness.paths[-1]
    assert len(turn.poses) >= 2 and node.health.snapshot()["path_source"] == "planned"
    assert all(np.allclose(xy(p), odom_from_robot[:2, 3], atol=1e-6) for p in turn.poses)  # on the spot
    assert "turning in place to face the path first" in node.health.snapshot()["last_reason"]
    # the path it holds goes out on /planner/held_path, stamped like the (empty) path, from the robot to the goal
    assert harness.ros.spin_until(lambda: harness.held and stamp_to_ns(harness.held[-1].header.stamp) == last)
    held = harness.held[-1]
    assert held.header.frame_id == "odom" and len(held.poses) > 10
    assert np.allclose(xy(held.poses[0]), odom_from_robot[:2, 3], atol=1e-6)
    stamps = [stamp_to_ns(p.header.stamp) for p in held.poses]
    assert stamps == sorted(set(stamps)) and stamps[0] == last
    # every other plan publishes an empty held path: nothing held
    assert all(len(h.poses) == 0 for h in harness.held[:-1]) and len(harness.held) == len(harness.paths)


def test_a_turn_request_for_an_empty_path_is_answered_once_with_a_timed_turn_in_place(harness: Harness) -> None:
    """The gaze recovery's /gaze/turn_request: for the map whose path was empty, a turn-in-place path with that
    map's stamp, the robot's position, headings 15 deg apart reached at turn_rate_dps; stale or repeated
    requests are rejected and publish nothing."""
    from rclpy.parameter import Parameter

    from gaze_nav.geometry import quat_to_matrix, yaw_of

    node = harness.node
    turn_pub = harness.ros.publisher("/gaze/turn_request", PoseStamped, RELIABLE_QOS)
    assert harness.ros.spin_until(lambda: turn_pub.get_subscription_count() >= 1)
    harness.send_goal(goal_msg(grid_point(3.0, 0.0)), expect_path=False)
    assert node.set_parameters([Parameter("max_expansions", value=1)])[0].successful  # every search fails
    empty = harness.send_grid(-np.ones((N, N), dtype=np.int8), STAMP_NS)
    assert len(empty.poses) == 0 and node.health.snapshot()["path_source"] == "stop"

    def request(stamp_ns: int, yaw: float) -> PoseStamped:
        msg = PoseStamped(header=Header(stamp=ns_to_stamp(stamp_ns), frame_id="odom"))
        msg.pose = matrix_to_pose(planar_transform(float(ODOM_FROM_BASE[0, 3]), float(ODOM_FROM_BASE[1, 3]), yaw))
        return msg

    base_yaw = yaw_of(ODOM_FROM_BASE[:3, :3])
    paths_before = len(harness.paths)
    turn_pub.publish(request(STAMP_NS, base_yaw + math.radians(-90.0)))
    assert harness.ros.spin_until(lambda: len(harness.paths) > paths_before)
    turn = harness.paths[-1]
    assert stamp_to_ns(turn.header.stamp) == STAMP_NS and turn.header.frame_id == "odom"
    assert len(turn.poses) == 7  # 90 deg in 15 deg steps, the start heading included
    for i, pose in enumerate(turn.poses):
        q = pose.pose.orientation
        assert math.isclose(math.remainder(yaw_of(quat_to_matrix(q.x, q.y, q.z, q.w)) - base_yaw
                                           + math.radians(15.0 * i), 2 * math.pi), 0.0, abs_tol=1e-9)
        np.testing.assert_allclose(xy(pose), ODOM_FROM_BASE[:2, 3], atol=1e-9)
        # 15 deg at the default 30 deg/s: half a second per heading
        assert stamp_to_ns(pose.header.stamp) - STAMP_NS == round(0.5e9 * i)
    snapshot = node.health.snapshot()
    assert snapshot["turns_in_place"] == 1 and snapshot["path_source"] == "turn_in_place"
    # answered once: the same request again, and one for another map, are rejected
    rejected = snapshot.get("rejected.turn_stale", 0)
    turn_pub.publish(request(STAMP_NS, base_yaw))
    turn_pub.publish(request(STAMP_NS + 1, base_yaw))
    assert harness.ros.spin_until(lambda: node.health.snapshot().get("rejected.turn_stale", 0) == rejected + 2)
    harness.ros.spin_for(0.2)
    assert len(harness.paths) == paths_before + 1 and node.health.snapshot()["turns_in_place"] == 1


def test_a_turn_request_whose_sweep_would_touch_an_obstacle_is_refused(harness: Harness) -> None:
    """The oriented square's corners sweep farther than its sides: with an obstacle cell 0.45 m beside the
    robot, the robot may stand (its side clears it) but not turn 90 deg on the spot; the request is rejected
    (``turn_blocked``) and no turn path is published. A turn of 15 deg, which the square's corners clear, is
    answered."""
    from rclpy.parameter import Parameter

    from gaze_nav.geometry import yaw_of

    node = harness.node
    turn_pub = harness.ros.publisher("/gaze/turn_request", PoseStamped, RELIABLE_QOS)
    assert harness.ros.spin_until(lambda: turn_pub.get_subscription_count() >= 1)
    harness.send_goal(goal_msg(grid_point(3.0, 0.0)), expect_path=False)
    assert node.set_parameters([Parameter("max_expansions", value=1)])[0].successful  # every search fails
    values = np.zeros((N, N), dtype=np.int8)
    robot = np.linalg.inv(ODOM_FROM_GRID) @ ODOM_FROM_BASE
    beside = robot @ np.array([0.0, 0.45, 0.0, 1.0])  # 0.45 m to the robot's left, in gaze_grid
    values[cell(float(beside[0]), float(beside[1]))] = 100
    harness.send_grid(values, STAMP_NS)

    def request(stamp_ns: int, turn_deg: float) -> PoseStamped:
        msg = PoseStamped(header=Header(stamp=ns_to_stamp(stamp_ns), frame_id="odom"))
        msg.pose = matrix_to_pose(planar_transform(float(ODOM_FROM_BASE[0, 3]), float(ODOM_FROM_BASE[1, 3]),
                                                   yaw_of(ODOM_FROM_BASE[:3, :3]) + math.radians(turn_deg)))
        return msg

    paths_before = len(harness.paths)
    turn_pub.publish(request(STAMP_NS, 90.0))
    assert harness.ros.spin_until(lambda: node.health.snapshot().get("rejected.turn_blocked", 0) == 1)
    harness.ros.spin_for(0.2)
    assert len(harness.paths) == paths_before and node.health.snapshot().get("turns_in_place", 0) == 0
    harness.send_grid(values, STAMP_NS + 1_000_000_000)  # the next empty path: a request for it may be answered
    turn_pub.publish(request(STAMP_NS + 1_000_000_000, 15.0))
    assert harness.ros.spin_until(lambda: node.health.snapshot().get("turns_in_place", 0) == 1)


def test_a_turn_in_place_goes_on_while_the_plans_stay_empty() -> None:
    """:class:`TurnInPlace`: the rest of the turn from the robot's heading at each map, until it faces the yaw."""
    from geometry_msgs.msg import Quaternion

    from gaze_nav.core.motions import generate_motions
    from gaze_nav.core.planner import Planner
    from gaze_nav.geometry import yaw_of
    from gaze_nav.nodes.planner_support import PlanJob, TurnInPlace

    planner = Planner(PlannerConfig(motions=generate_motions(30.0, 15.0, RES)))
    corner = planar_transform(-1.0, -2.0, 0.0)  # the map's corner in odom
    free = build_costmap(np.zeros((40, 40), dtype=np.int16), RES, 0.60, footprint_model="oriented")

    def job(yaw: float, goal_seq: int = 1) -> PlanJob:
        return PlanJob(planner, free, None, 5_000_000_000, corner, (1.0, 2.0, yaw), (0.0, 0.0), goal_seq, 0.0)

    turning = TurnInPlace()
    assert turning.path(job(0.0), "odom") is None  # nothing asked
    turning.start(Quaternion(x=0.0, y=0.0, z=1.0, w=0.0), goal_seq=1)  # face 180 deg
    path = turning.path(job(math.radians(90.0)), "odom").to_msg()
    yaws = [math.degrees(yaw_of(planar_matrix(q))) for q in path.poses]
    assert yaws == pytest.approx([90.0 + 15.0 * k for k in range(7)])  # 15 deg steps from the robot's heading
    assert {(round(q.pose.position.x, 9), round(q.pose.position.y, 9)) for q in path.poses} == {(0.0, 0.0)}
    stamps = [stamp_to_ns(q.header.stamp) - 5_000_000_000 for q in path.poses]
    assert stamps == [round(k * 0.5e9) for k in range(7)]  # 30 deg/s
    assert turning.path(job(math.radians(90.0), goal_seq=2), "odom") is None  # another goal: not this turn
    assert turning.path(job(math.pi), "odom") is None and turning.target is None  # facing it: the turn ends


def planar_matrix(pose_stamped: PoseStamped) -> np.ndarray:
    from gaze_nav.conversions.transforms import pose_to_matrix

    return pose_to_matrix(pose_stamped.pose)[:3, :3]


def test_a_timed_path_message_holds_each_pose_mapped_into_odom_exactly() -> None:
    from rclpy.serialization import deserialize_message

    from gaze_nav.conversions.transforms import matrix_to_pose
    from gaze_nav.geometry import rot_z
    from gaze_nav.nodes.planner_support import timed_path

    def timed_path_msg(*args: Any) -> Path:  # what planner_node publishes: the message's bytes
        return deserialize_message(timed_path(*args).serialize(), Path)

    rng = np.random.default_rng(5)
    odom_from_frame = planar_transform(1.3, -0.4, 2.1)
    poses = np.column_stack([rng.normal(0.0, 3.0, 25), rng.normal(0.0, 3.0, 25), rng.uniform(-7.0, 7.0, 25)])
    times = np.cumsum(rng.uniform(0.1, 1.0, 25))
    msg = timed_path_msg(poses, times, odom_from_frame, 5_000_000_123, "odom")
    assert msg.header.frame_id == "odom" and stamp_to_ns(msg.header.stamp) == 5_000_000_123
    for (x, y, yaw), t_s, got in zip(poses, times, msg.poses, strict=True):  # one pose at a time, bit for bit
        local = np.eye(4)
        local[:3, :3] = rot_z(float(yaw))
        local[:2, 3] = (x, y)
        assert got.pose == matrix_to_pose(odom_from_frame @ local) and got.header.frame_id == "odom"
        assert stamp_to_ns(got.header.stamp) == 5_000_000_123 + round(t_s * 1e9)
    assert timed_path_msg(np.zeros((0, 3)), np.zeros(0), odom_from_frame, 7, "odom").poses == []
    with pytest.raises(ValueError):
        timed_path(poses, times[:-1], odom_from_frame, 7, "odom")
