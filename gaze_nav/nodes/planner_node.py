"""planner_node: A* over the robot's motions on the probabilistic map → a timed path (paper Fig. 2).

Subscribes ``/occupancy/grid`` (``nav_msgs/OccupancyGrid`` in ``gaze_grid``, latched), ``/goal_pose``
(``geometry_msgs/PoseStamped``, any frame the transforms resolve, latched) and the transform topics
``/occupancy_node/transforms`` (odom → gaze_grid at each map's stamp) and ``/kobian_bridge/transforms``
(odom → base_footprint). On every new grid (or at ``replan_rate_hz`` when > 0) and on a new goal it plans
from the robot's pose at the grid's stamp with :class:`gaze_nav.core.planner.Planner` on the
footprint-dilated map. Publishes ``/planner/path`` (``nav_msgs/Path`` in ``odom``, latched), once per
grid planned on: ``header.stamp`` = the grid's stamp, pose ``i`` stamped ``header.stamp + t_i``, pose 0
at the robot; ``/planner/explored`` (``nav_msgs/GridCells``, the A* closed list's cells, paper Fig. 2
cyan) and ``/planner/costmap`` (the dilated map in percent, latched).

The search never blocks the executor: it runs in a worker thread (the compiled kernel releases the
GIL), latest-only: a newer grid or goal cancels the running search, whose grid then gets no path (the
newer one does). Results are handed back to the executor thread (a guard condition), which publishes.
The budget is ``max_expansions`` and ``max_planning_time_s`` of the worker's CPU time, never a wait.

When a search fails (no path, budget) and the previous path to the same goal is still walkable on the
new map (no pose after the one nearest the robot in a cell with ``p >= p_walkable``), that remainder is
published again: ``header.stamp`` = the new grid's stamp, pose stamps kept (absolute), pose 0 the one
nearest the robot; ``/diagnostics`` counts ``kept_previous_path``. Otherwise an empty Path (stop).
``path_source`` says which (planned / kept_previous / stop), ``last_status`` the search's outcome.

A goal with a NaN/inf or in an unknown frame, and a malformed grid, are rejected (counted, throttled
warning); the previous goal and grid stay in use. A grid whose odom → gaze_grid transform has not
arrived waits up to ``transform_wait_s`` for it (a 20 Hz retry). The robot pose is looked up at the
grid's stamp, or the newest one if that is older (counted as ``robot_pose_latest_used``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import GridCells, OccupancyGrid, Path
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_msgs.msg import Header

from gaze_nav.conversions.occupancy_grid import (
    MAX_COORDINATE_M,
    GridInfo,
    array_to_grid,
    grid_to_array,
    probability_to_percent,
)
from gaze_nav.conversions.time import ns_to_stamp, stamp_to_ns
from gaze_nav.conversions.transforms import matrix_to_pose
from gaze_nav.core.costmap import Costmap, build_costmap
from gaze_nav.core.motions import generate_motions
from gaze_nav.core.planner import Planner, PlannerConfig, PlanResult, walkable_remainder
from gaze_nav.core.search import LatestOnlyWorker, warm_up
from gaze_nav.geometry import invert, rot_z, yaw_of
from gaze_nav.ros.diagnostics import Health
from gaze_nav.ros.params import ParamSpec, check_frame_name, declare_parameters
from gaze_nav.ros.qos import LATCHED_QOS, RELIABLE_QOS
from gaze_nav.ros.runner import run_node
from gaze_nav.ros.transform_listener import TransformListener
from gaze_nav.transform_history import ExtrapolationError, TransformHistory, TransformLookupError, UnknownFrameError

NODE_NAME = "planner_node"
TRANSFORM_TOPICS = ("/occupancy_node/transforms", "/kobian_bridge/transforms")


def _check_turn_step(value: float) -> str | None:
    """turn_step_deg must divide 360 (it is also the heading resolution)."""
    ratio = 360.0 / value
    return f"turn_step_deg: {value} does not divide 360" if abs(ratio - round(ratio)) > 1e-6 else None


#: The node's parameters; names = :class:`PlannerConfig` / :func:`generate_motions` / costmap arguments.
PARAMETERS = (
    ParamSpec("odom_frame", "odom", "World frame of the path and the goal (REP-105).", validate=check_frame_name),
    ParamSpec("base_frame", "base_footprint", "Robot base frame: the path starts at its pose.",
              validate=check_frame_name),
    ParamSpec("grid_frame", "gaze_grid", "Egocentric grid frame expected on /occupancy/grid.",
              validate=check_frame_name),
    ParamSpec("footprint_m", 0.60, "Side of the robot's square footprint [m]; the map is dilated by the max over "
              "it (paper: about 60 x 60 cm).", minimum=0.01, maximum=5.0),
    ParamSpec("p_walkable", 0.65, "Cells with dilated occupancy probability >= this are never crossed (paper "
              "P_walkable). Keep it above 0.5 so that unknown space stays walkable.", minimum=0.01, maximum=1.0),
    ParamSpec("cost_gain", 5.0, "Gain g of the motion cost sum_cells length * exp(g p) [1].", minimum=0.0,
              maximum=50.0),
    ParamSpec("max_turn_deg", 30.0, "Maximum turn per motion [deg] (robot limit).", minimum=0.0, maximum=179.0),
    ParamSpec("turn_step_deg", 15.0, "Turn increment and heading resolution [deg]; must divide 360.", minimum=1.0,
              maximum=180.0, validate=_check_turn_step),
    ParamSpec("step_m", 0.15, "Step length of every motion [m] (one cell by default).", minimum=0.01, maximum=2.0),
    ParamSpec("velocity_mps", 0.15, "Constant trajectory speed [m/s] (paper: 1 cell/s).", minimum=0.001,
              maximum=5.0),
    ParamSpec("turn_rate_dps", 30.0, "Turn rate on the spot [deg/s]: a turn in place takes |angle| / rate in the "
              "timed path (30: one max_turn_deg per 1 s step).", minimum=1.0, maximum=720.0),
    ParamSpec("goal_tolerance_m", 0.3, "The path's last pose lies within this distance of the goal [m].",
              minimum=0.0, maximum=5.0),
    ParamSpec("max_planning_time_s", 2.0, "CPU-time budget of one plan [s] (the search thread's CPU time, never "
              "time spent waiting).", minimum=0.001, maximum=10.0),
    ParamSpec("max_expansions", 200000, "Expansion budget of one search.", minimum=1, maximum=100000000),
    ParamSpec("turn_cost_per_rad", 0.05, "Cost of turning in place per radian (metres of free walking); small: "
              "it prefers straight paths among equally long ones.", minimum=0.0, maximum=10.0),
    ParamSpec("replan_rate_hz", 0.0, "Replan rate on the latest grid [Hz]; 0 = on every new grid.", minimum=0.0,
              maximum=100.0, read_only=True),
    ParamSpec("transform_wait_s", 1.0, "How long a grid waits for its odom -> grid transform [s].", minimum=0.0,
              maximum=10.0),
)


def planner_config_from(values: Any) -> PlannerConfig:
    """The :class:`PlannerConfig` of a parameter mapping (raises ValueError for an invalid one)."""
    motions = generate_motions(float(values["max_turn_deg"]), float(values["turn_step_deg"]), float(values["step_m"]))
    names = ("p_walkable", "cost_gain", "goal_tolerance_m", "velocity_mps", "max_planning_time_s",
             "turn_cost_per_rad", "turn_rate_dps")
    return PlannerConfig(motions=motions, max_expansions=int(values["max_expansions"]),
                         **{name: float(values[name]) for name in names})


def _check_all(values: dict[str, Any]) -> str | None:
    """Reason the combination of parameter values is not a valid planner configuration, or None."""
    try:
        planner_config_from(values)
    except (ValueError, TypeError) as error:
        return str(error)
    return None


@dataclass(eq=False)
class _Job:
    """One planning request, self-contained (the worker touches nothing else of the node)."""

    seq: int
    planner: Planner
    costmap: Costmap
    info: GridInfo
    stamp_ns: int
    odom_from_corner: np.ndarray
    start: tuple[float, float, float]
    goal: tuple[float, float]
    goal_seq: int
    submitted_s: float

    def __call__(self, cancelled: Any) -> tuple[_Job, PlanResult]:
        """Run in the worker thread: the search (budget: expansions and this thread's CPU time)."""
        return self, self.planner.plan(self.costmap, self.start, self.goal, cancel=cancelled)


class PlannerNode(Node):
    """Grid + goal + robot pose in, timed ``/planner/path`` out (see the module docstring)."""

    def __init__(self, node_name: str = NODE_NAME, diagnostics_period_s: float = 1.0, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params = declare_parameters(self, PARAMETERS, check_all=_check_all)
        self.planner = Planner(planner_config_from(self.params))
        self.params.on_change(self._on_params_changed)
        self.health = Health(self, "planner", period_s=diagnostics_period_s)
        for key in ("grids", "plans", "plans_failed", "plans_adjusted", "plans_cancelled", "kept_previous_path",
                    "robot_pose_latest_used"):
            self.health.count(key, 0)
        self.history = TransformHistory()
        self._grid: OccupancyGrid | None = None  # latest accepted grid
        self._grid_arrays: tuple[np.ndarray, GridInfo] | None = None  # its values and geometry
        self._grid_received_s = 0.0  # wall time it arrived (for transform_wait_s)
        self._grid_planned = True  # whether the latest grid was planned on (or given up)
        self._goal_msg: PoseStamped | None = None  # goal as received, resolved into odom at plan time
        self._goal_odom: np.ndarray | None = None  # (3,) goal position in odom
        self._goal_seq = 0  # counts accepted goals (a kept path must lead to the current goal)
        self._seq = 0  # counts submitted plans
        self.last_result: PlanResult | None = None
        self._previous: tuple[Path, np.ndarray, int] | None = None  # last planned path, its (N, 2) xy, goal seq

        group = MutuallyExclusiveCallbackGroup()  # transforms, grids, goals, results: short callbacks in turn
        self.listener = TransformListener(self, self.history, TRANSFORM_TOPICS, health=self.health,
                                          callback_group=group)
        self.path_pub = self.create_publisher(Path, "/planner/path", LATCHED_QOS)
        self.explored_pub = self.create_publisher(GridCells, "/planner/explored", RELIABLE_QOS)
        self.costmap_pub = self.create_publisher(OccupancyGrid, "/planner/costmap", LATCHED_QOS)
        self.create_subscription(OccupancyGrid, "/occupancy/grid", self.on_grid, LATCHED_QOS, callback_group=group)
        self.create_subscription(PoseStamped, "/goal_pose", self.on_goal, LATCHED_QOS, callback_group=group)
        self._result_guard = self.create_guard_condition(self._on_results, callback_group=group)
        rate = float(self.params["replan_rate_hz"])
        if rate > 0.0:
            self.create_timer(1.0 / rate, lambda: self._grid is not None and self.plan_latest(), callback_group=group)
        self.create_timer(0.05, self._retry_pending, callback_group=group)  # grids waiting for their transform
        started = time.perf_counter()
        warm_up()  # the kernel's JIT (or numba's cache load) happens here, not in the first plan
        self.health.timing("kernel_warm_up", time.perf_counter() - started)
        self.worker = LatestOnlyWorker(self._result_guard.trigger, name="planner_search")
        self.get_logger().info(
            f"planner_node: footprint {self.params['footprint_m']} m, p_walkable {self.params['p_walkable']}, "
            f"cost exp({self.params['cost_gain']} p), turns <= {self.params['max_turn_deg']} deg in "
            f"{self.params['turn_step_deg']} deg steps of {self.params['step_m']} m "
            f"(kernel ready in {time.perf_counter() - started:.2f} s)")

    def _on_params_changed(self, changed: dict[str, Any]) -> None:
        """Accepted changes: a new planner for the next plan (a running search finishes with the old one)."""
        self.planner = Planner(planner_config_from(self.params))
        self.get_logger().info(f"planner parameters changed: {changed}")

    def destroy_node(self) -> None:
        """Cancel a running search, stop the worker, then destroy."""
        self.worker.stop()
        super().destroy_node()

    # ------------------------------------------------------------------ inputs
    def on_grid(self, msg: OccupancyGrid) -> None:
        """A new map: check it, then plan on it (unless replanning runs on a timer)."""
        try:
            arrays = grid_to_array(msg)
        except ValueError as error:
            self.health.reject("malformed_grid", str(error))
            return
        if not msg.header.frame_id:
            self.health.reject("malformed_grid", "grid has an empty header.frame_id")
            return
        bad = (arrays[0] < -1) | (arrays[0] > 100)
        if np.any(bad):
            self.health.reject("malformed_grid", f"{int(np.count_nonzero(bad))} grid values outside -1..100 "
                               f"(e.g. {arrays[0][bad][0]})")
            return
        if msg.header.frame_id != self.params["grid_frame"]:
            self.health.count("grid_frame_unexpected")
        self.health.count("grids")
        self._grid, self._grid_arrays = msg, arrays
        self._grid_received_s = time.monotonic()
        self._grid_planned = False
        if float(self.params["replan_rate_hz"]) == 0.0:
            self.plan_latest()

    def on_goal(self, msg: PoseStamped) -> None:
        """A new goal: reject NaN / unknown frames, else keep it and plan on the latest grid."""
        p, q = msg.pose.position, msg.pose.orientation
        if not all(math.isfinite(v) for v in (p.x, p.y, p.z, q.x, q.y, q.z, q.w)):
            self.health.reject("goal_not_finite", f"goal ({p.x}, {p.y}, {p.z}) has a NaN or inf value")
            return
        if max(abs(p.x), abs(p.y), abs(p.z)) > MAX_COORDINATE_M:
            self.health.reject("goal_too_far", f"goal ({p.x:g}, {p.y:g}, {p.z:g}) lies beyond {MAX_COORDINATE_M:g} m")
            return
        if not msg.header.frame_id:
            self.health.reject("goal_frame", "goal has an empty header.frame_id")
            return
        goal_odom = None  # None: resolved at plan time (no transforms yet, or not yet at its stamp)
        if msg.header.frame_id == self.params["odom_frame"] or self.history.frames():
            try:
                goal_odom = self._resolve_goal(msg)
            except UnknownFrameError as error:
                self.health.reject("goal_frame", f"goal in {msg.header.frame_id!r}: {error}")
                return
            except ExtrapolationError:
                goal_odom = None
        self._goal_msg, self._goal_odom = msg, goal_odom
        self._goal_seq += 1
        self.health.count("goals")
        self.health.set("goal_frame", msg.header.frame_id)
        if self._grid is not None:
            self.plan_latest()

    def _resolve_goal(self, msg: PoseStamped) -> np.ndarray:
        """Goal position (3,) in odom at the goal's stamp (stamp 0: the latest grid's or robot pose's)."""
        odom = self.params["odom_frame"]
        point = np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z, 1.0])
        if msg.header.frame_id == odom:
            return point[:3]
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if stamp_ns == 0:
            stamp_ns = (stamp_to_ns(self._grid.header.stamp) if self._grid is not None
                        else self.history.latest_stamp_ns(odom, self.params["base_frame"]) or 0)
        return (self.history.lookup(odom, msg.header.frame_id, stamp_ns) @ point)[:3]

    def _retry_pending(self) -> None:
        if self._grid is not None and not self._grid_planned:
            self.plan_latest()

    def _grid_transform(self, info: GridInfo, stamp_ns: int) -> np.ndarray | None:
        """odom → grid at the grid's stamp; None while it may still arrive (``transform_wait_s``, retried)."""
        odom = self.params["odom_frame"]
        if info.frame_id == odom:
            return np.eye(4)
        try:
            return self.history.lookup(odom, info.frame_id, stamp_ns)
        except TransformLookupError as error:
            if time.monotonic() - self._grid_received_s < float(self.params["transform_wait_s"]):
                return None
            self._grid_planned = True
            self.health.reject("grid_transform", f"no {odom} -> {info.frame_id} at the grid stamp: {error}")
            return None

    # ------------------------------------------------------------------ planning
    def plan_latest(self) -> bool:
        """Submit a plan on the latest grid from the robot's pose at its stamp; True if submitted."""
        grid, arrays = self._grid, self._grid_arrays
        if grid is None or arrays is None:
            return False
        stamp_ns = stamp_to_ns(grid.header.stamp)
        values, info = arrays
        odom_from_grid = self._grid_transform(info, stamp_ns)
        if odom_from_grid is None:
            return False
        self._grid_planned = True
        costmap = build_costmap(values, info.resolution_m, float(self.params["footprint_m"]))
        self.costmap_pub.publish(array_to_grid(probability_to_percent(costmap.probability), info, grid.header))
        if self._goal_msg is None:
            self.health.count("grids_without_goal")
            return False
        if self._goal_odom is None:
            try:
                self._goal_odom = self._resolve_goal(self._goal_msg)
            except TransformLookupError as error:
                frame = self._goal_msg.header.frame_id
                self._goal_msg = None  # cannot be resolved now that the transforms are there: dropped
                self.health.reject("goal_frame", f"goal in {frame!r} cannot be resolved: {error}")
                return False
        try:
            odom_from_base = self._robot_pose(stamp_ns)
        except TransformLookupError as error:
            self.health.reject("robot_pose", f"no robot pose at the grid stamp: {error}")
            return False
        odom_from_corner = odom_from_grid @ info.origin
        corner_from_odom = invert(odom_from_corner)
        base = corner_from_odom @ odom_from_base
        goal = corner_from_odom @ np.append(self._goal_odom, 1.0)
        self._seq += 1
        self.worker.submit(_Job(self._seq, self.planner, costmap, info, stamp_ns, odom_from_corner,
                                (float(base[0, 3]), float(base[1, 3]), yaw_of(base[:3, :3])),
                                (float(goal[0]), float(goal[1])), self._goal_seq, time.perf_counter()))
        return True

    def _on_results(self) -> None:
        """Executor thread: publish the finished search that no newer request superseded."""
        for job, result in self.worker.take():
            self.last_result = result
            self._publish(job, result)
            self.health.timing("plan", time.perf_counter() - job.submitted_s)
            self.health.timing("search", result.planning_time_s)
        self.health.set("plans_cancelled", self.worker.superseded)

    def _robot_pose(self, stamp_ns: int) -> np.ndarray:
        """odom → base at ``stamp_ns``; the newest sample if the stamp is after it (pose unchanged)."""
        odom, base = self.params["odom_frame"], self.params["base_frame"]
        try:
            return self.history.lookup(odom, base, stamp_ns)
        except ExtrapolationError:
            latest = self.history.latest_stamp_ns(odom, base)
            if latest is None or latest > stamp_ns:
                raise
            self.health.count("robot_pose_latest_used")
            return self.history.lookup(odom, base, latest)

    # ------------------------------------------------------------------ outputs
    def _publish(self, job: _Job, result: PlanResult) -> None:
        """Path (odom: new, kept remainder or empty), explored cells (grid frame) and the diagnostics."""
        odom = self.params["odom_frame"]
        path = Path(header=Header(stamp=ns_to_stamp(job.stamp_ns), frame_id=odom))
        for (x, y, yaw), t_s in zip(result.poses, result.times_s, strict=True):
            local = np.eye(4)
            local[:3, :3] = rot_z(float(yaw))
            local[:2, 3] = (x, y)
            stamped = PoseStamped(header=Header(stamp=ns_to_stamp(job.stamp_ns + round(t_s * 1e9)), frame_id=odom))
            stamped.pose = matrix_to_pose(job.odom_from_corner @ local)
            path.poses.append(stamped)
        source = "planned" if result.status.ok else "stop"
        if result.status.ok:
            xy = np.array([[p.pose.position.x, p.pose.position.y] for p in path.poses]).reshape(-1, 2)
            self._previous = (path, xy, job.goal_seq)
        else:
            kept = self._kept_previous(job)
            if kept is not None:
                path.poses, source = kept, "kept_previous"
                self.health.count("kept_previous_path")
        self.path_pub.publish(path)
        self.explored_pub.publish(self._explored_msg(result, job.info, job.stamp_ns))
        for key, value in (("last_status", result.status.value), ("last_reason", result.reason),
                           ("goal_adjusted", result.goal_adjusted), ("expansions", result.expansions),
                           ("path_poses", len(path.poses)), ("path_source", source)):
            self.health.set(key, value)
        if result.status.ok:
            self.health.count("plans")
            if result.goal_adjusted:
                self.health.count("plans_adjusted")
            self.health.set("path_length_m", result.length_m)
            self.health.set("path_cost", result.cost)
            self.health.ok(f"{result.status.value}: {result.reason}")
            return
        self.health.count("plans_failed")
        message = f"no path ({result.status.value}): {result.reason}"
        if source == "kept_previous":
            self.health.warn(f"{message}; keeping the previous path ({len(path.poses)} poses)")
        else:
            self.health.error(message)
        self.get_logger().warning(message, throttle_duration_sec=2.0)

    def _kept_previous(self, job: _Job) -> list[PoseStamped] | None:
        """The previous path's poses from the one nearest the robot, if all walkable on the new map."""
        if self._previous is None or self._previous[2] != job.goal_seq:
            return None
        path, xy, _ = self._previous
        corner_from_odom = invert(job.odom_from_corner)
        first = walkable_remainder(xy @ corner_from_odom[:2, :2].T + corner_from_odom[:2, 3], job.start[:2],
                                   job.costmap, job.planner.config.p_walkable)
        return None if first is None else list(path.poses[first:])

    def _explored_msg(self, result: PlanResult, info: GridInfo, stamp_ns: int) -> GridCells:
        """The closed list's cell centres in the grid's frame."""
        msg = GridCells(header=Header(stamp=ns_to_stamp(stamp_ns), frame_id=info.frame_id))
        msg.cell_width = msg.cell_height = float(info.resolution_m)
        if len(result.closed_cells):
            local = (result.closed_cells.astype(np.float64) + 0.5) * info.resolution_m
            xy = local @ info.origin[:2, :2].T + info.origin[:2, 3]
            msg.cells = [Point(x=float(x), y=float(y), z=0.0) for x, y in xy]
        return msg


def main(args: list[str] | None = None) -> int:
    """``ros2 run gaze_nav planner_node``."""
    return run_node(PlannerNode, args)


__all__ = ["PARAMETERS", "PlannerNode", "main", "planner_config_from"]
