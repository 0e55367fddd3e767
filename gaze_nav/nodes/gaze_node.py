"""gaze_node: where to look, every few iterations (paper: "Where to gaze", Fig. 4, 5, 9).

Subscribes:

- ``/occupancy/voxels`` (PointCloud2, latched): per-cell x, y, z, entropy (and probability, if there) in the
  grid frame, one per *iteration* (the occupancy node's clock): each accepted message is one iteration,
  numbered 1, 2, ... in arrival order; the grid is rebuilt from the cells' coordinates (``entropy_grid_from_cells``).
- ``/planner/path`` (nav_msgs/Path, latched, taken raw: :func:`~gaze_nav.conversions.path.deserialize_path`): the
  timed path, ``t_i = pose stamp - header stamp``; and ``/planner/held_path``: the path the gate holds.
- ``/goal_pose`` (PoseStamped, from latched or volatile publishers:
  :class:`~gaze_nav.ros.goal_subscription.GoalSubscription`): the target; kept in ``odom_frame``.
- ``/occupancy_node/transforms`` and ``/kobian_bridge/transforms``: the frame tree (odom → gaze_grid
  at each iteration; odom → base_footprint → camera for ``random`` and the recovery).

An iteration's voxels wait (:class:`~gaze_nav.ros.message_filter.MessageFilter`, up to ``transform_wait_s``)
for odom → grid at their stamp (else dropped: ``rejected.map_transform``), then are *evaluated* once the path
planned on them (``path.header.stamp >=`` their stamp) is there (paper: map → plan → gaze); if the next
iteration comes first, with the latest path then (``wait_for_plan: false``: at once). Evaluating:

- ``/gaze/path_entropy`` (std_msgs/Float32): mean cell entropy along the path [bit] (Fig. 9), every
  iteration that has a path crossing the grid, after the gaze decision (it is not on the decision's path);
  the swept-footprint mean goes to ``/diagnostics``.
- On iterations ``first_gaze_update``, then every ``gaze_period`` (3, 7, 11, ... by default): a gaze
  decision (:class:`gaze_nav.core.gaze.GazeSelector`, strategy ``active``/``target``/``random``; or
  ``info_gain``, :mod:`gaze_nav.nodes.gaze_support`), published as ``/gaze/target`` (PointStamped in
  ``odom_frame``, stamped with the iteration's map stamp) and ``/gaze/candidates`` (MarkerArray in
  ``odom_frame``: :func:`~gaze_nav.nodes.gaze_support.decision_markers`); its time on ``/diagnostics``.

No path (:mod:`gaze_nav.core.recovery`): each iteration with an empty path is a try (WARN), any strategy (they
differ in where they look while walking): gaze at the best blocking cell within the neck's reach (source
``recovery``) or, if none, publish ``/gaze/turn_request`` (PoseStamped in ``odom_frame``, map stamp: the
robot's x, y and the yaw to turn to).
``recovery_max_tries`` tries, then ``goal unreachable`` (ERROR), but while the planner holds a path (its gate)
a new episode of looks; a path that moves the robot or a new goal ends it; a turn in place does not (one that
faces a held path gets recovery looks along it).

Bad input (malformed voxels, a path with non-finite points or stamps that do not strictly increase, a
non-finite goal or one in a frame not related to odom) is rejected (throttled warning, ``rejected.<reason>``
on ``/diagnostics``) and changes nothing. A decision that cannot be made (no goal and an empty path, no
transform, no head pose for ``random``/``info_gain``) holds the previous gaze (``held.<reason>``).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float32, Header
from visualization_msgs.msg import MarkerArray

from gaze_nav.conversions.path import deserialize_path
from gaze_nav.conversions.time import ns_to_stamp, stamp_to_ns
from gaze_nav.conversions.transforms import pose_to_matrix
from gaze_nav.core.gaze import GazeDecision, GazeSelector, TimedPath, path_entropy_bits
from gaze_nav.core.info_gain import InfoGainSelector, swept_path_entropy_bits, warm_up
from gaze_nav.core.recovery import Recovery
from gaze_nav.geometry import invert, transform_points
from gaze_nav.nodes import gaze_support as support
from gaze_nav.nodes.gaze_support import Iteration as _Iteration
from gaze_nav.ros import gaze_messages as messages
from gaze_nav.ros import gaze_parameters as parameters
from gaze_nav.ros.diagnostics import Health
from gaze_nav.ros.gaze_parameters import PARAMETERS, check_all, config_from_params
from gaze_nav.ros.goal_subscription import GoalSubscription
from gaze_nav.ros.message_filter import MessageFilter, PoseHistory
from gaze_nav.ros.params import declare_parameters
from gaze_nav.ros.qos import LATCHED_QOS, LATCHED_QUEUE_QOS, RELIABLE_QOS
from gaze_nav.ros.runner import run_node
from gaze_nav.ros.transform_listener import TransformListener
from gaze_nav.transform_history import TransformLookupError

NODE_NAME = "gaze_node"
TRANSFORM_TOPICS = ("/occupancy_node/transforms", "/kobian_bridge/transforms")
#: Iterations waiting for their grid transform at most (one more pushes the oldest out).
MAX_PENDING_ITERATIONS = 4


class GazeNode(Node):
    """Iterations (voxels) and paths in, gaze targets out (see the module docstring). ``diagnostics_period_s``:
    ``/diagnostics`` report period [s]; ``**kwargs`` go to ``rclpy.node.Node`` (``parameter_overrides``, ...)."""

    def __init__(self, node_name: str = NODE_NAME, diagnostics_period_s: float = 1.0, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params = declare_parameters(self, PARAMETERS, check_all=check_all)
        self.selector = GazeSelector(config_from_params(self.params), seed=int(self.params["random_seed"]))
        self.recovery = Recovery(parameters.recovery_config_from_params(self.params))
        self.info_gain = InfoGainSelector(*parameters.info_gain_from_params(self.params))
        warm_up()  # the ray kernel's JIT (or numba's cache load) happens here, not in the first decision
        self.params.on_change(self._on_params_changed)
        self.health = Health(self, "gaze", period_s=diagnostics_period_s)
        for key in ("iterations", "evaluations", "decisions", "path_entropy_published"):
            self.health.count(key, 0)
        self.history = PoseHistory()
        self.transforms = TransformListener(self, self.history, TRANSFORM_TOPICS, health=self.health)
        self.maps: MessageFilter[_Iteration] = MessageFilter(
            self.history, lambda it: [(self.params["odom_frame"], it.frame_id)], lambda it: it.stamp_ns,
            self._on_transform_ready, on_drop=self._on_no_transform,
            wait_s=float(self.params["transform_wait_s"]), max_pending=MAX_PENDING_ITERATIONS,
            health=self.health, name="iterations", max_lead_s=None, wait_for_unknown=True)
        self.maps.attach_timer(self)
        self.iterations = 0
        self._ready: _Iteration | None = None  # its transform is there; waits for the path planned on it
        self._path: messages.StampedPath | None = None
        self._held = self._path  # the path the planner's known-space gate holds
        self._goal_odom_m: np.ndarray | None = None
        self.last_decision: GazeDecision | None = None
        self.last_decision_time_s: float | None = None  # wall time of the latest gaze decision [s]
        self.last_swept_entropy_bits = math.nan  # swept-footprint path entropy of the latest evaluation [bit]
        self.target_pub = self.create_publisher(PointStamped, "/gaze/target", RELIABLE_QOS)
        self.candidates_pub = self.create_publisher(MarkerArray, "/gaze/candidates", RELIABLE_QOS)
        self.entropy_pub = self.create_publisher(Float32, "/gaze/path_entropy", RELIABLE_QOS)
        self.turn_pub = self.create_publisher(PoseStamped, "/gaze/turn_request", RELIABLE_QOS)
        self.create_subscription(PointCloud2, "/occupancy/voxels", self._on_voxels, LATCHED_QUEUE_QOS)  # queued
        for topic, held in (("/planner/held_path", True), ("/planner/path", False)):  # held first: it is sent first
            self.create_subscription(Path, topic, lambda data, h=held: self._on_path(data, h), LATCHED_QOS, raw=True)
        self.goal = GoalSubscription(self, self._on_goal)
        self.get_logger().info(f"gaze_node: strategy {self.params['strategy']}, first gaze at iteration "
                               f"{self.params['first_gaze_update']}, then every {self.params['gaze_period']}")

    def _on_params_changed(self, _changed: dict[str, Any]) -> None:
        self.selector.config = config_from_params(self.params)
        self.recovery.config = parameters.recovery_config_from_params(self.params)
        self.info_gain.config, self.info_gain.head = parameters.info_gain_from_params(self.params)

    def is_decision_iteration(self, index: int) -> bool:
        """True for iterations ``first_gaze_update + k * gaze_period`` (k >= 0)."""
        first = int(self.params["first_gaze_update"])
        return index >= first and (index - first) % int(self.params["gaze_period"]) == 0

    # -- inputs -------------------------------------------------------------------------------
    def _on_voxels(self, msg: PointCloud2) -> None:
        try:
            grid = messages.entropy_grid_from_msg(msg)
        except ValueError as error:
            self.health.reject("voxels", str(error))
            return
        self.iterations += 1
        self.health.count("iterations")
        self.health.set("missing_cells", grid.missing_cells)
        iteration = _Iteration(self.iterations, stamp_to_ns(msg.header.stamp), msg.header.frame_id, grid)
        if self.maps.add(iteration) == "waiting":
            self.health.count("waiting_for_transform")

    def _on_transform_ready(self, iteration: _Iteration, _waited: bool) -> None:
        """Its odom → grid transform is there: evaluate it now or once the path planned on it arrives."""
        if self._ready is not None:  # its plan never came: evaluate it with the latest path
            self.health.count("evaluated_without_new_plan")
            self._evaluate(self._ready)
        self._ready = iteration
        path = self._path
        if not self.params["wait_for_plan"] or (path is not None and path.plan_stamp_ns >= iteration.stamp_ns):
            self._evaluate(iteration)

    def _on_no_transform(self, iteration: _Iteration, _reason: str, text: str) -> None:
        self.health.reject("map_transform", f"voxels of iteration {iteration.index}: {text}")
        self.health.count("held.frames", int(self.is_decision_iteration(iteration.index)))

    def _on_path(self, data: bytes, held: bool = False) -> None:
        try:
            path = messages.timed_path_from_arrays(deserialize_path(data))
        except ValueError as error:
            self.health.reject("held_path" if held else "path", str(error))
            return
        setattr(self, "_held" if held else "_path", path)
        self.health.count("held_paths" if held else "paths")
        if not held and self._ready is not None and path.plan_stamp_ns >= self._ready.stamp_ns:
            self._evaluate(self._ready)

    def _on_goal(self, msg: PoseStamped) -> None:
        try:
            goal, odom, frame = pose_to_matrix(msg.pose), self.params["odom_frame"], msg.header.frame_id
            if frame and frame != odom:
                goal = self.history.lookup(odom, frame, stamp_to_ns(msg.header.stamp)) @ goal
        except (ValueError, TransformLookupError) as error:
            self.health.reject("goal", str(error))
            return
        self._goal_odom_m = goal[:3, 3].copy()
        self.health.count("goals")
        self.recovery.reset()  # a new goal ends a recovery episode
        self.health.ok()

    # -- evaluation ---------------------------------------------------------------------------
    def _evaluate(self, iteration: _Iteration) -> None:
        """Path entropy for ``iteration`` and, on the schedule, a gaze decision."""
        started = time.perf_counter()
        self._ready = None
        try:
            grid_from_odom = self.history.lookup(iteration.frame_id, self.params["odom_frame"], iteration.stamp_ns)
        except TransformLookupError as error:  # released by the filter, so only if the history was reset
            self._on_no_transform(iteration, "", str(error))
            return
        self.health.count("evaluations")
        path, related = None, True
        self.last_swept_entropy_bits, self.last_decision_time_s = math.nan, None
        if self._path is not None and self._path.points_m.shape[0] == 0:
            path = TimedPath(np.zeros((0, 2)), np.zeros(0))
        elif self._path is not None:
            try:
                grid_from_path = self.history.lookup(iteration.frame_id, self._path.frame_id, iteration.stamp_ns)
                path = TimedPath(transform_points(grid_from_path, self._path.points_m)[:, :2], self._path.t_s)
            except TransformLookupError as error:
                related = False
                self.health.reject("transform", f"path {self._path.frame_id} -> {iteration.frame_id}: {error}")
        if not (related and self._recover(iteration, grid_from_odom)) and self.is_decision_iteration(iteration.index):
            if not related:
                self.health.count("held.frames")
            else:
                self._decide(iteration, path, grid_from_odom)
        if path is not None and len(path) > 0:  # the paper's Fig. 9 value and a diagnostic: after the target
            value = path_entropy_bits(iteration.grid, path)
            if math.isfinite(value):
                self.entropy_pub.publish(Float32(data=value))
                self.health.count("path_entropy_published")
                self.health.set("path_entropy_bits", value)
            footprint = self.info_gain.config.footprint_m
            self.last_swept_entropy_bits = swept_path_entropy_bits(iteration.grid, path, footprint)
            self.health.set("swept_path_entropy_bits", self.last_swept_entropy_bits)
        self.health.timing("evaluate", time.perf_counter() - started)

    def _recover(self, iteration: _Iteration, grid_from_odom: np.ndarray) -> bool:
        """The recovery on ``iteration`` (module docstring); True when it took this iteration's gaze."""
        if self._goal_odom_m is None:  # no goal: nothing to recover towards
            return False
        held = support.held_xy(self._held, self._path, grid_from_odom, self.params["odom_frame"])
        if held is not None and self.recovery.exhausted:  # a held path is no unreachable goal: look again
            self.recovery.reset()
        state = self.recovery.observe(None if self._path is None else self._path.points_m[:, :2], held is not None)
        if state in ("recovered", "unreachable", "try"):  # /diagnostics OK, ERROR or WARN
            level, text = self.recovery.status()
            self.health.set("recovery_state", text)
            getattr(self.health, level)(text)
        if state not in ("try", "turning"):
            return False
        try:
            grid_from_base = self.history.lookup(iteration.frame_id, self.params["base_frame"], iteration.stamp_ns)
        except TransformLookupError as error:
            self.health.reject("transform", f"base pose for the recovery gaze: {error}")
            return False
        odom_from_grid = invert(grid_from_odom)
        action = self.recovery.decide(iteration.grid, grid_from_base, self._goal_odom_m[:2], odom_from_grid, held)
        header = Header(stamp=ns_to_stamp(iteration.stamp_ns), frame_id=self.params["odom_frame"])
        markers, target, turn = messages.recovery_messages(header, action, odom_from_grid, grid_from_base)
        self.candidates_pub.publish(markers)
        self.health.count(f"recovery.{action.kind}")  # recovery decisions (look, goal, turn) by kind
        self.health.set("recovery_reason", action.reason)
        if target is not None:
            self._publish(target, GazeDecision(action.point_m, "recovery"))
        elif state == "try":  # while the base turns in place the head holds
            self.turn_pub.publish(turn)
            self.health.count("turn_requests")
        return True

    def _decide(self, iteration: _Iteration, path: TimedPath | None, grid_from_odom: np.ndarray) -> None:
        started = time.perf_counter()
        goal = self._goal_odom_m
        goal_xy = None if goal is None else transform_points(grid_from_odom, goal[None, :])[0, :2]
        strategy, head, base = self.selector.config.strategy, None, None
        if strategy in ("random", "info_gain"):
            try:
                head = self.history.lookup(iteration.frame_id, self.params["head_frame"], iteration.stamp_ns)
                base = self.history.lookup(iteration.frame_id, self.params["base_frame"], iteration.stamp_ns)
            except TransformLookupError as error:
                self.health.count("held.no_head_pose")
                self.health.reject("transform", f"head pose for {strategy} gaze: {error}")
                return
        age = 0.0 if self._path is None else max(0.0, (iteration.stamp_ns - self._path.plan_stamp_ns) * 1e-9)
        decision, scored, why = support.decide(self.selector, self.info_gain, iteration.grid, path, goal_xy, base,
                                               head, age)
        self.health.count(f"decide.{why}")  # decisions tried, by strategy (info_gain: and outcome)
        if decision is None:
            self.health.count("held.no_target")
            return
        odom_from_grid = invert(grid_from_odom)
        header = Header(stamp=ns_to_stamp(iteration.stamp_ns), frame_id=self.params["odom_frame"])
        self._publish(messages.target_msg(header, odom_from_grid, decision.point_m), decision)  # the neck first
        self.candidates_pub.publish(support.decision_markers(header, decision, scored, odom_from_grid,
                                                             self.selector.config.uncertainty_threshold_bits))
        self.last_decision_time_s = time.perf_counter() - started
        self.health.timing("decide", self.last_decision_time_s)

    def _publish(self, target: PointStamped, decision: GazeDecision) -> None:
        self.target_pub.publish(target)
        self.last_decision = decision
        self.health.count("decisions")
        self.health.count(f"targets.{decision.source}")
        self.health.set("last_target_source", decision.source)


def main(args: list[str] | None = None) -> int:
    """``ros2 run gaze_nav gaze_node``."""
    return run_node(GazeNode, args)


__all__ = ["PARAMETERS", "GazeNode", "config_from_params", "main"]
