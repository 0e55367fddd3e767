"""planner_node: A* over the robot's motions on the probabilistic map → a timed path (paper Fig. 2).

In: ``/occupancy/grid``, ``/goal_pose`` (any durability), ``/gaze/turn_request``, the transform topics. Out:
``/planner/path`` (odom, latched), ``/planner/explored`` (closed list, Fig. 2 cyan), ``/planner/costmap``. Per grid
planned on (each new grid, or at ``replan_rate_hz``; and on a new goal), from the robot's pose at its stamp: one Path,
``header.stamp`` = the grid's, pose ``i`` at ``header.stamp + t_i``. The search runs in a latest-only worker thread
(the compiled kernel releases the GIL): a newer grid or goal cancels it; results come back as an executor task
(:mod:`gaze_nav.ros.executors`). Budget: ``max_expansions`` and ``max_planning_time_s`` of the worker's CPU time. A
failed search keeps the previous path to the same goal while its remainder is walkable (pose stamps kept), else
publishes an empty Path; ``/diagnostics`` ``path_source`` says which (planned / kept_previous / stop / turn_in_place).
A ``/gaze/turn_request`` (the gaze recovery: what blocks the way is beyond the neck) for the map whose path was empty
is answered once with a turn-in-place path (``turn_rate_dps``, ``turn_step_deg`` steps) if the footprint's sweep clears
that map (else rejected: ``turn_blocked``), continued on the next maps while they get no path and the rest of the
turn stays clear (:class:`~gaze_nav.nodes.planner_support.TurnInPlace`). Malformed input: rejected (counted,
throttled warning). A grid waits up to ``transform_wait_s`` for its transform; the robot pose falls back to the newest.

Costmap (:func:`~gaze_nav.nodes.planner_support.plan_costmap`): with ``costmap_in_odom`` on the odom-aligned lattice
(the plan, costmap and explored cells in ``odom_frame``), so blocked world cells do not turn with the head; a goal in
or near an obstacle moves to the nearest reachable walkable cell within ``goal_search_radius_m`` (``goal_moved_to``),
else it is approached; the path's first ``known_radius_m`` must be on space seen free, else the path is held
(``/planner/held_path``; empty otherwise) and the robot stops to look.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import GridCells, OccupancyGrid, Path
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_msgs.msg import Header

from gaze_nav.conversions.occupancy_grid import GridInfo, array_to_grid
from gaze_nav.conversions.occupancy_grid import probability_to_percent as percent
from gaze_nav.conversions.path import PathArrays
from gaze_nav.conversions.time import stamp_to_ns
from gaze_nav.core.planner import Planner, PlanResult
from gaze_nav.core.search import LatestOnlyWorker, warm_up
from gaze_nav.geometry import invert, yaw_of
from gaze_nav.nodes import planner_support as support
from gaze_nav.nodes.planner_support import PARAMETERS
from gaze_nav.ros.diagnostics import Health
from gaze_nav.ros.goal_subscription import GoalSubscription
from gaze_nav.ros.message_filter import MessageFilter, PoseHistory
from gaze_nav.ros.params import declare_parameters
from gaze_nav.ros.qos import LATCHED_QOS, RELIABLE_QOS
from gaze_nav.ros.runner import run_node
from gaze_nav.ros.transform_listener import TransformListener
from gaze_nav.transform_history import ExtrapolationError, TransformLookupError, UnknownFrameError

NODE_NAME = "planner_node"
TRANSFORM_TOPICS = ("/occupancy_node/transforms", "/kobian_bridge/transforms")


class PlannerNode(Node):
    """Grid + goal + robot pose in, timed ``/planner/path`` out (see the module docstring)."""

    def __init__(self, node_name: str = NODE_NAME, diagnostics_period_s: float = 1.0, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params = declare_parameters(self, PARAMETERS, check_all=support.check_all)
        self.planner = Planner(support.planner_config_from(self.params))
        self.params.on_change(self._on_params_changed)
        self.health = Health(self, "planner", period_s=diagnostics_period_s)
        for key in ("grids", "plans", "plans_failed", "plans_adjusted", "plans_cancelled", "kept_previous_path"):
            self.health.count(key, 0)
        self.history = PoseHistory()
        self._grid: OccupancyGrid | None = None  # latest grid whose transform is there
        self._grid_arrays: tuple[np.ndarray, GridInfo] | None = None  # its values and geometry
        self._goal_msg: PoseStamped | None = None  # goal as received, resolved into odom at plan time
        self._goal_odom: np.ndarray | None = None  # (3,) goal position in odom
        self._goal_seq = 0  # counts accepted goals (a kept path must lead to the current goal)
        self.last_result: PlanResult | None = None
        self._previous: tuple[PathArrays, int] | None = None  # the last planned path and its goal seq
        self._stop_job: support.PlanJob | None = None  # the map whose path was empty (a turn request may answer it)
        self._start: tuple[int, np.ndarray | None] = (0, None)  # goal seq, where the walk to it started (odom)
        self.turning = support.TurnInPlace()  # a recovery's turn in place in progress

        group = MutuallyExclusiveCallbackGroup()  # transforms, grids, goals, results: short callbacks in turn
        self.listener = TransformListener(self, self.history, TRANSFORM_TOPICS, self.health, callback_group=group)
        self.path_pub = self.create_publisher(Path, "/planner/path", LATCHED_QOS)
        self.held_pub = self.create_publisher(Path, "/planner/held_path", LATCHED_QOS)
        self.explored_pub = self.create_publisher(GridCells, "/planner/explored", RELIABLE_QOS)
        self.costmap_pub = self.create_publisher(OccupancyGrid, "/planner/costmap", LATCHED_QOS)
        odom = self.params["odom_frame"]  # odom -> gaze_grid comes once per map: any lead waits (max_lead_s)
        self.grids: MessageFilter[tuple[OccupancyGrid, tuple[np.ndarray, GridInfo]]] = MessageFilter(
            self.history, lambda g: [(odom, g[0].header.frame_id)] if g[0].header.frame_id != odom else [],
            lambda g: stamp_to_ns(g[0].header.stamp), self._on_grid_ready,
            on_drop=lambda _g, _reason, text: self.health.reject("grid_transform", text),
            wait_s=float(self.params["transform_wait_s"]), max_pending=2, health=self.health, name="grids",
            max_lead_s=None, wait_for_unknown=True)
        self.grids.attach_timer(self, callback_group=group)
        self.create_subscription(OccupancyGrid, "/occupancy/grid", self.on_grid, LATCHED_QOS, callback_group=group)
        self.goal = GoalSubscription(self, self.on_goal, callback_group=group)
        self.create_subscription(PoseStamped, "/gaze/turn_request", self.on_turn_request, 10, callback_group=group)
        if (rate := float(self.params["replan_rate_hz"])) > 0.0:
            self.create_timer(1.0 / rate, lambda: self._grid is not None and self.plan_latest(), callback_group=group)
        started = time.perf_counter()
        warm_up()  # the kernel's JIT (or numba's cache load) happens here, not in the first plan
        self.health.timing("kernel_warm_up", time.perf_counter() - started)
        self.worker = LatestOnlyWorker(self._results_ready, name="planner_search")
        self.get_logger().info(f"planner_node: footprint {self.params['footprint_m']} m, p_walkable "
                               f"{self.params['p_walkable']}, kernel ready in {time.perf_counter() - started:.2f} s")

    def _on_params_changed(self, changed: dict[str, Any]) -> None:
        """Accepted changes: a new planner for the next plan (a running search finishes with the old one)."""
        self.planner = Planner(support.planner_config_from(self.params))
        self.get_logger().info(f"planner parameters changed: {changed}")

    def destroy_node(self) -> None:
        self.worker.stop()  # cancels a running search, ends the thread
        super().destroy_node()

    def on_grid(self, msg: OccupancyGrid) -> None:
        """A new map: check it, then plan on it (unless replanning runs on a timer)."""
        arrays, problem = support.grid_arrays(msg)
        if arrays is None:
            return self.health.reject("malformed_grid", problem)
        if msg.header.frame_id != self.params["grid_frame"]:
            self.health.count("grid_frame_unexpected")
        self.health.count("grids")
        self.grids.add((msg, arrays))

    def _on_grid_ready(self, grid: tuple[OccupancyGrid, tuple[np.ndarray, GridInfo]], _waited: bool) -> None:
        """A grid whose transform is there: the latest map; planned on at once (unless on a timer)."""
        self._grid, self._grid_arrays = grid
        if float(self.params["replan_rate_hz"]) == 0.0:
            self.plan_latest()

    def on_goal(self, msg: PoseStamped) -> None:
        """A new goal: reject NaN / unknown frames, else keep it and plan on the latest grid."""
        if (problem := support.goal_problem(msg)) is not None:
            return self.health.reject(*problem)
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

    def on_turn_request(self, msg: PoseStamped) -> None:
        """The gaze recovery asks for a turn in place (module docstring): a timed path of headings, once."""
        self.health.count("turn_requests")
        job, odom = self._stop_job, self.params["odom_frame"]
        if (problem := support.turn_request_problem(msg, odom, None if job is None else job.stamp_ns)) is not None:
            return self.health.reject(*problem)
        try:
            base = self._robot_pose(job.stamp_ns)
        except TransformLookupError as error:
            return self.health.reject("robot_pose", f"no robot pose for the turn in place: {error}")
        self._stop_job = None  # answered once
        if (turn := self.turning.answer(job, base, msg.pose.orientation, self._goal_seq, odom)) is None:
            return self.health.reject("turn_blocked", "no turn in place here: the footprint's corners could touch "
                                      "an obstacle")
        self.path_pub.publish(turn.serialize())
        self.health.count("turns_in_place")
        self.health.set("path_source", "turn_in_place")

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

    def _grid_transform(self, info: GridInfo, stamp_ns: int) -> np.ndarray | None:
        """odom → grid at the grid's stamp (released by the filter, so normally there); None if not."""
        odom = self.params["odom_frame"]
        if info.frame_id == odom:
            return np.eye(4)
        try:
            return self.history.lookup(odom, info.frame_id, stamp_ns)
        except TransformLookupError as error:  # a clock jump cleared the history since
            self.health.reject("grid_transform", f"no {odom} -> {info.frame_id} at the grid stamp: {error}")
            return None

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
        odom_from_base, pose_error = support.pose_or_error(self._robot_pose, stamp_ns)  # first: known_radius_m
        self._start = support.walk_start(self._start, self._goal_seq, odom_from_base)
        costmap, info, odom_from_corner = support.plan_costmap(values, info, odom_from_grid @ info.origin,
                                                               self.params, odom_from_base, self._start[1])
        request = self._request(odom_from_corner, odom_from_base, pose_error)
        if request is not None:
            self.worker.submit(support.PlanJob(self.planner, costmap, info, stamp_ns, odom_from_corner, *request,
                                               self._goal_seq, time.perf_counter()))
        header = Header(stamp=grid.header.stamp, frame_id=info.frame_id)  # after the submit: not on the path's way
        self.costmap_pub.publish(array_to_grid(percent(costmap.probability), info, header))
        return request is not None

    def _request(self, odom_from_corner: np.ndarray, odom_from_base: np.ndarray | None, pose_error: str
                 ) -> tuple[tuple[float, float, float], tuple[float, float]] | None:
        """The plan's start and goal in the costmap's corner frame; None (counted) without a goal or a pose."""
        if self._goal_msg is None:
            return self.health.count("grids_without_goal")
        if self._goal_odom is None:
            try:
                self._goal_odom = self._resolve_goal(self._goal_msg)
            except TransformLookupError as error:
                frame, self._goal_msg = self._goal_msg.header.frame_id, None  # unresolvable with transforms: dropped
                return self.health.reject("goal_frame", f"goal in {frame!r} cannot be resolved: {error}")
        if odom_from_base is None:
            return self.health.reject("robot_pose", f"no robot pose at the grid stamp: {pose_error}")
        base, goal = invert(odom_from_corner) @ odom_from_base, invert(odom_from_corner) @ [*self._goal_odom, 1.0]
        return (float(base[0, 3]), float(base[1, 3]), yaw_of(base[:3, :3])), (float(goal[0]), float(goal[1]))

    def _results_ready(self) -> None:
        """Worker thread: the executor takes the results in a task (thread-safe; no guard conditions in the
        events executor)."""
        if (executor := self.executor) is not None:
            executor.create_task(self._on_results)

    def _on_results(self) -> None:
        """Executor thread: publish the finished search that no newer request superseded."""
        for item in self.worker.take():
            if isinstance(item, Exception):  # a defect in the planner: reported, the node keeps running
                self.health.error(f"the search raised {item!r}")
                continue
            job, result = item
            self.last_result = result
            self._publish(job, result)
            self.health.timing("plan", time.perf_counter() - job.submitted_s)
            self.health.timing("search", result.planning_time_s)
        self.health.set("plans_cancelled", self.worker.superseded)

    def _robot_pose(self, stamp_ns: int) -> np.ndarray:
        """odom → base at ``stamp_ns`` (:func:`~gaze_nav.nodes.planner_support.robot_pose`)."""
        return support.robot_pose(self.history, self.params["odom_frame"], self.params["base_frame"], stamp_ns,
                                  self.health)

    def _publish(self, job: support.PlanJob, result: PlanResult) -> None:
        """Path (odom: new, kept remainder or empty), explored cells (grid frame) and the diagnostics."""
        path = support.planned_path(result, job.odom_from_corner, job.stamp_ns, self.params["odom_frame"])
        source = "planned" if result.status.ok else "stop"
        if result.status.ok:  # a held path's turn in place is not kept: once turned, the robot stops to look
            self._previous = None if result.held_poses is not None else (path, job.goal_seq)
        elif self._previous is not None and self._previous[1] == job.goal_seq:
            if (first := support.kept_remainder(previous := self._previous[0], job)) is not None:
                path, source = previous.tail(first).with_header(path.frame_id, path.stamp_ns), "kept_previous"
                self.health.count("kept_previous_path")
        if source == "stop" and (turn := self.turning.path(job, self.params["odom_frame"])) is not None:
            path, source = turn, "turn_in_place"  # the turn goes on; the gaze keeps looking meanwhile
        elif source != "stop":
            self.turning.clear()
        self._stop_job = job if source == "stop" else None
        self.held_pub.publish(support.held_path(result, job, self.params["odom_frame"]).serialize())
        self.path_pub.publish(path.serialize())  # the message's bytes (gaze_nav.conversions.path)
        if self.explored_pub.get_subscription_count():  # thousands of cells, in Python: only for a subscriber
            self.explored_pub.publish(support.explored_msg(result, job.info, job.stamp_ns))
        reason, moved = support.result_text(result, job, self._goal_msg, self.params["odom_frame"], self.history)
        self.health.set("goal_moved_to", moved or "")
        for key, value in (("last_status", result.status.value), ("last_reason", reason), ("path_source", source),
                           ("goal_adjusted", result.goal_adjusted and result.status.ok),
                           ("expansions", result.expansions), ("path_poses", len(path))):
            self.health.set(key, value)
        if result.status.ok:
            self.health.count("plans")
            self.health.count("plans_adjusted", int(result.goal_adjusted))
            self.health.set("path_length_m", result.length_m)
            self.health.set("path_cost", result.cost)
            self.health.ok(f"{result.status.value}: {reason}")
            return
        self.health.count("plans_failed")
        message = f"no path ({result.status.value}): {reason}"
        kept = f"; keeping the previous path ({len(path)} poses)" if source == "kept_previous" else ""
        (self.health.warn if kept else self.health.error)(message + kept)  # going on: WARN; stopped: ERROR
        self.get_logger().warning(message, throttle_duration_sec=2.0)


def main(args: list[str] | None = None) -> int:
    """``ros2 run gaze_nav planner_node``."""
    return run_node(PlannerNode, args)


__all__ = ["PARAMETERS", "PlannerNode", "main"]
