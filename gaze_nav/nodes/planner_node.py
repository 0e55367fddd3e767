"""planner_node: A* over the robot's motions on the probabilistic map → a timed path (paper Fig. 2).

Subscribes ``/occupancy/grid`` (``nav_msgs/OccupancyGrid`` in ``gaze_grid``, latched), ``/goal_pose``
(``geometry_msgs/PoseStamped`` in any frame the transforms resolve, latched) and the transform
topics ``/occupancy_node/transforms`` (odom → gaze_grid at each map update's stamp) and
``/kobian_bridge/transforms`` (odom → base_footprint). On every new grid (or at ``replan_rate_hz``
when > 0, and when a new goal arrives) it plans from the robot's pose at the grid's stamp to the goal
with :class:`gaze_nav.core.planner.Planner` on the footprint-dilated map
(:func:`gaze_nav.core.costmap.build_costmap`). Publishes:

- ``/planner/path`` (``nav_msgs/Path`` in ``odom``, reliable + transient local): ``header.stamp`` =
  plan time = the grid's stamp; pose ``i`` stamped ``plan_time + t_i`` with ``t_i = i step_m /
  velocity_mps``; pose 0 is the robot. An empty Path when no path exists.
- ``/planner/explored`` (``nav_msgs/GridCells`` in the grid's frame, reliable): centres of the cells
  of the A* closed list (paper Fig. 2, cyan).
- ``/planner/costmap`` (``nav_msgs/OccupancyGrid``, latched): the dilated map the planner sees, in
  percent (never-observed cells as the prior 50).

Goals that cannot be reached as given: outside the grid → the path approaches through the reachable
cell closest to it (``goal_adjusted`` and the reason in ``/diagnostics``); inside an obstacle → the
path ends on a walkable cell within ``goal_tolerance_m`` or fails; no path → empty Path, a throttled
warning naming the reason, and ``/diagnostics`` at ERROR until the next successful plan. A goal with a
NaN/inf or in an unknown frame, and a malformed grid, are rejected (counted, throttled warning); the
previous goal and grid stay in use.

The robot pose is looked up at the grid's stamp; if the newest odom → base_footprint sample is older
than that (the bridge publishes on change), the newest one is used and counted as
``robot_pose_latest_used``. A grid whose odom → gaze_grid transform has not arrived yet waits up to
``transform_wait_s`` for it.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, Pose, PoseStamped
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
from gaze_nav.core.planner import Planner, PlannerConfig, PlanResult
from gaze_nav.geometry import invert, rot_z, yaw_of
from gaze_nav.ros.diagnostics import Health
from gaze_nav.ros.params import ParamSpec, check_frame_name, declare_parameters
from gaze_nav.ros.qos import LATCHED_QOS, RELIABLE_QOS
from gaze_nav.ros.runner import run_node
from gaze_nav.ros.transform_listener import TransformListener
from gaze_nav.transform_history import (
    ExtrapolationError,
    TransformHistory,
    TransformLookupError,
    UnknownFrameError,
)

NODE_NAME = "planner_node"
TRANSFORM_TOPICS = ("/occupancy_node/transforms", "/kobian_bridge/transforms")


def _check_turn_step(value: float) -> str | None:
    """turn_step_deg must divide 360 (it is also the heading resolution)."""
    ratio = 360.0 / value
    if abs(ratio - round(ratio)) > 1e-6:
        return f"turn_step_deg: {value} does not divide 360"
    return None


#: The node's parameters; names = :class:`PlannerConfig` / :func:`generate_motions` / costmap arguments.
PARAMETERS = (
    ParamSpec("odom_frame", "odom", "World frame of the path and the goal (REP-105).",
              validate=check_frame_name),
    ParamSpec("base_frame", "base_footprint", "Robot base frame: the path starts at its pose.",
              validate=check_frame_name),
    ParamSpec("grid_frame", "gaze_grid", "Egocentric grid frame expected on /occupancy/grid.",
              validate=check_frame_name),
    ParamSpec(
        "footprint_m",
        0.60,
        "Side of the robot's square footprint [m]; the map is dilated by the "
        "max over it (paper: about 60 x 60 cm).",
        minimum=0.01,
        maximum=5.0,
    ),
    ParamSpec(
        "p_walkable",
        0.65,
        "Cells with dilated occupancy probability >= this are never crossed "
        "(paper P_walkable). Keep it above 0.5 so that unknown space stays walkable.",
        minimum=0.01,
        maximum=1.0,
    ),
    ParamSpec(
        "cost_gain",
        5.0,
        "Gain g of the motion cost sum_cells length * exp(g p) [1].",
        minimum=0.0,
        maximum=50.0,
    ),
    ParamSpec(
        "max_turn_deg", 30.0, "Maximum turn per motion [deg] (robot limit).", minimum=0.0, maximum=179.0
    ),
    ParamSpec(
        "turn_step_deg",
        15.0,
        "Turn increment and heading resolution [deg]; must divide 360.",
        minimum=1.0,
        maximum=180.0,
        validate=_check_turn_step,
    ),
    ParamSpec(
        "step_m", 0.15, "Step length of every motion [m] (one cell by default).", minimum=0.01, maximum=2.0
    ),
    ParamSpec(
        "velocity_mps", 0.15, "Constant trajectory speed [m/s] (paper: 1 cell/s).", minimum=0.001, maximum=5.0
    ),
    ParamSpec(
        "goal_tolerance_m",
        0.3,
        "The path's last pose lies within this distance of the goal [m].",
        minimum=0.0,
        maximum=5.0,
    ),
    ParamSpec(
        "max_planning_time_s", 2.0, "Wall-clock budget of one search [s]; a detour through unknown space "
        "can take ~0.5 s.", minimum=0.001, maximum=10.0
    ),
    ParamSpec("max_expansions", 200000, "Expansion budget of one search.", minimum=1, maximum=100000000),
    ParamSpec(
        "turn_cost_per_rad",
        0.05,
        "Cost of turning in place per radian (metres of free walking); small: it prefers straight paths "
        "among equally long ones.",
        minimum=0.0,
        maximum=10.0,
    ),
    ParamSpec(
        "replan_rate_hz",
        0.0,
        "Replan rate on the latest grid [Hz]; 0 = on every new grid.",
        minimum=0.0,
        maximum=100.0,
        read_only=True,
    ),
    ParamSpec(
        "transform_wait_s",
        1.0,
        "How long a grid waits for its odom -> grid transform [s].",
        minimum=0.0,
        maximum=10.0,
    ),
)


def planner_config_from(values: Any) -> PlannerConfig:
    """The :class:`PlannerConfig` of a parameter mapping (raises ValueError for an invalid one)."""
    return PlannerConfig(
        motions=generate_motions(
            float(values["max_turn_deg"]), float(values["turn_step_deg"]), float(values["step_m"])
        ),
        p_walkable=float(values["p_walkable"]),
        cost_gain=float(values["cost_gain"]),
        goal_tolerance_m=float(values["goal_tolerance_m"]),
        velocity_mps=float(values["velocity_mps"]),
        max_planning_time_s=float(values["max_planning_time_s"]),
        max_expansions=int(values["max_expansions"]),
        turn_cost_per_rad=float(values["turn_cost_per_rad"]),
    )


def _check_all(values: dict[str, Any]) -> str | None:
    """Reason the combination of parameter values is not a valid planner configuration, or None."""
    try:
        planner_config_from(values)
    except (ValueError, TypeError) as error:
        return str(error)
    return None


class PlannerNode(Node):
    """Grid + goal + robot pose in, timed ``/planner/path`` out (see the module docstring).

    Args:
        node_name: the node name.
        diagnostics_period_s: ``/diagnostics`` report period [s].
        **kwargs: forwarded to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(self, node_name: str = NODE_NAME, diagnostics_period_s: float = 1.0, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params = declare_parameters(self, PARAMETERS, check_all=_check_all)
        self.planner = Planner(planner_config_from(self.params))
        self.params.on_change(self._on_params_changed)
        self.health = Health(self, "planner", period_s=diagnostics_period_s)
        for key in ("grids", "plans", "plans_failed", "plans_adjusted", "robot_pose_latest_used"):
            self.health.count(key, 0)
        self.history = TransformHistory()
        self._cancel = threading.Event()
        self._grid: OccupancyGrid | None = None  # latest accepted grid
        self._grid_arrays: tuple[np.ndarray, GridInfo] | None = None  # its values and geometry
        self._grid_received_s = 0.0  # wall time it arrived (for transform_wait_s)
        self._grid_planned = True  # whether the latest grid was planned on (or given up)
        self._goal_msg: PoseStamped | None = None  # goal as received, resolved into odom at plan time
        self._goal_odom: np.ndarray | None = None  # (3,) goal position in odom
        self.last_result: PlanResult | None = None

        group = MutuallyExclusiveCallbackGroup()  # transforms, grids, goals and the search in turn
        self.listener = TransformListener(
            self, self.history, TRANSFORM_TOPICS, health=self.health, callback_group=group
        )
        self.path_pub = self.create_publisher(Path, "/planner/path", LATCHED_QOS)
        self.explored_pub = self.create_publisher(GridCells, "/planner/explored", RELIABLE_QOS)
        self.costmap_pub = self.create_publisher(OccupancyGrid, "/planner/costmap", LATCHED_QOS)
        self.create_subscription(
            OccupancyGrid, "/occupancy/grid", self.on_grid, LATCHED_QOS, callback_group=group
        )
        self.create_subscription(PoseStamped, "/goal_pose", self.on_goal, LATCHED_QOS, callback_group=group)
        rate = float(self.params["replan_rate_hz"])
        if rate > 0.0:
            self.create_timer(1.0 / rate, self._on_replan_timer, callback_group=group)
        # Grids waiting for their transform are retried at 20 Hz.
        self.create_timer(0.05, self._retry_pending, callback_group=group)
        self.get_logger().info(
            f"planner_node: footprint {self.params['footprint_m']} m, "
            f"p_walkable {self.params['p_walkable']}, "
            f"cost exp({self.params['cost_gain']} p), turns <= {self.params['max_turn_deg']} deg in "
            f"{self.params['turn_step_deg']} deg steps of {self.params['step_m']} m"
        )

    # ------------------------------------------------------------------ parameters
    def _on_params_changed(self, changed: dict[str, Any]) -> None:
        """Accepted changes: a new planner for the next plan."""
        self.planner = Planner(planner_config_from(self.params))
        self.get_logger().info(f"planner parameters changed: {changed}")

    def destroy_node(self) -> None:
        """Cancel a running search, then destroy."""
        self._cancel.set()
        super().destroy_node()

    # ------------------------------------------------------------------ inputs
    def on_grid(self, msg: OccupancyGrid) -> None:
        """A new map: check it, publish the costmap, plan (unless replanning runs on a timer)."""
        try:
            arrays = grid_to_array(msg)
        except ValueError as error:
            self.health.reject("malformed_grid", str(error))
            return
        if not msg.header.frame_id:
            self.health.reject("malformed_grid", "grid has an empty header.frame_id")
            return
        values = arrays[0]
        bad = (values < -1) | (values > 100)
        if np.any(bad):
            self.health.reject(
                "malformed_grid",
                f"{int(np.count_nonzero(bad))} grid values outside -1..100 (e.g. {values[bad][0]})",
            )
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
            if self._grid is not None:
                stamp_ns = stamp_to_ns(self._grid.header.stamp)
            else:
                stamp_ns = self.history.latest_stamp_ns(odom, self.params["base_frame"]) or 0
        return (self.history.lookup(odom, msg.header.frame_id, stamp_ns) @ point)[:3]

    def _on_replan_timer(self) -> None:
        if self._grid is not None:
            self.plan_latest()

    def _retry_pending(self) -> None:
        if self._grid is not None and not self._grid_planned:
            self.plan_latest()

    # ------------------------------------------------------------------ planning
    def plan_latest(self) -> PlanResult | None:
        """Plan on the latest grid from the robot's pose at its stamp; publish. Returns the result."""
        grid, arrays = self._grid, self._grid_arrays
        if grid is None or arrays is None:
            return None
        start_time = time.perf_counter()
        odom = self.params["odom_frame"]
        stamp_ns = stamp_to_ns(grid.header.stamp)
        values, info = arrays
        costmap = build_costmap(values, info.resolution_m, float(self.params["footprint_m"]))
        try:
            if info.frame_id == odom:
                odom_from_grid = np.eye(4)
            else:
                odom_from_grid = self.history.lookup(odom, info.frame_id, stamp_ns)
        except TransformLookupError as error:
            waited = time.monotonic() - self._grid_received_s
            if waited < float(self.params["transform_wait_s"]):
                return None  # the transform may still arrive: retried by the timer
            self._grid_planned = True
            self.health.reject("grid_transform", f"no {odom} -> {info.frame_id} at the grid stamp: {error}")
            return None
        self._grid_planned = True
        self.costmap_pub.publish(self._costmap_msg(costmap, info, grid.header))
        if self._goal_msg is None:
            self.health.count("grids_without_goal")
            return None
        if self._goal_odom is None:
            try:
                self._goal_odom = self._resolve_goal(self._goal_msg)
            except TransformLookupError as error:
                frame = self._goal_msg.header.frame_id
                self._goal_msg = None  # cannot be resolved now that the transforms are there: dropped
                self.health.reject("goal_frame", f"goal in {frame!r} cannot be resolved: {error}")
                return None
        try:
            odom_from_base = self._robot_pose(stamp_ns)
        except TransformLookupError as error:
            self.health.reject("robot_pose", f"no robot pose at the grid stamp: {error}")
            return None

        odom_from_corner = odom_from_grid @ info.origin
        corner_from_odom = invert(odom_from_corner)
        corner_from_base = corner_from_odom @ odom_from_base
        start = (
            float(corner_from_base[0, 3]),
            float(corner_from_base[1, 3]),
            yaw_of(corner_from_base[:3, :3]),
        )
        goal = corner_from_odom @ np.append(self._goal_odom, 1.0)
        self._cancel.clear()
        result = self.planner.plan(
            costmap, start, (float(goal[0]), float(goal[1])), cancel=self._cancel.is_set
        )
        self.last_result = result
        self._publish(result, odom_from_corner, stamp_ns, info)
        self.health.timing("plan", time.perf_counter() - start_time)
        self.health.timing("search", result.planning_time_s)
        return result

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
    def _publish(
        self, result: PlanResult, odom_from_corner: np.ndarray, stamp_ns: int, info: GridInfo
    ) -> None:
        """Path (odom), explored cells (grid frame) and the diagnostics of one plan."""
        odom = self.params["odom_frame"]
        path = Path(header=Header(stamp=ns_to_stamp(stamp_ns), frame_id=odom))
        for (x, y, yaw), t_s in zip(result.poses, result.times_s, strict=True):
            local = np.eye(4)
            local[:3, :3] = rot_z(float(yaw))
            local[:2, 3] = (x, y)
            pose: Pose = matrix_to_pose(odom_from_corner @ local)
            stamped = PoseStamped(
                header=Header(stamp=ns_to_stamp(stamp_ns + round(t_s * 1e9)), frame_id=odom)
            )
            stamped.pose = pose
            path.poses.append(stamped)
        self.path_pub.publish(path)
        self.explored_pub.publish(self._explored_msg(result, info, stamp_ns))

        self.health.set("last_status", result.status.value)
        self.health.set("last_reason", result.reason)
        self.health.set("goal_adjusted", result.goal_adjusted)
        self.health.set("expansions", result.expansions)
        self.health.set("path_poses", len(result.poses))
        if result.status.ok:
            self.health.count("plans")
            if result.goal_adjusted:
                self.health.count("plans_adjusted")
            self.health.set("path_length_m", result.length_m)
            self.health.set("path_cost", result.cost)
            self.health.ok(f"{result.status.value}: {result.reason}")
        else:
            self.health.count("plans_failed")
            self.health.error(f"no path ({result.status.value}): {result.reason}")
            self.get_logger().warning(
                f"no path ({result.status.value}): {result.reason}", throttle_duration_sec=2.0
            )

    def _explored_msg(self, result: PlanResult, info: GridInfo, stamp_ns: int) -> GridCells:
        """The closed list's cell centres in the grid's frame."""
        msg = GridCells(header=Header(stamp=ns_to_stamp(stamp_ns), frame_id=info.frame_id))
        msg.cell_width = msg.cell_height = float(info.resolution_m)
        if len(result.closed_cells):
            local = (result.closed_cells.astype(np.float64) + 0.5) * info.resolution_m
            xy = local @ info.origin[:2, :2].T + info.origin[:2, 3]
            msg.cells = [Point(x=float(x), y=float(y), z=0.0) for x, y in xy]
        return msg

    @staticmethod
    def _costmap_msg(costmap: Costmap, info: GridInfo, header: Header) -> OccupancyGrid:
        """The dilated map in percent, same geometry and header as the grid."""
        return array_to_grid(probability_to_percent(costmap.probability), info, header)


def main(args: list[str] | None = None) -> int:
    """``ros2 run gaze_nav planner_node``."""
    return run_node(PlannerNode, args)


__all__ = ["PARAMETERS", "PlannerNode", "main", "planner_config_from"]
