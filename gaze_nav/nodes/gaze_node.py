"""gaze_node: where to look, every few map updates (paper: "Where to gaze", Fig. 4, 5, 9).

Subscribes:

- ``/occupancy/voxels`` (PointCloud2, latched): per-cell x, y, z, entropy in the grid frame. Each
  accepted message is one *map update*; the grid is rebuilt from the cells' coordinates
  (:func:`gaze_nav.core.gaze.entropy_grid_from_cells`), not from the point order.
- ``/planner/path`` (nav_msgs/Path, latched): the timed path, ``t_i = pose stamp - header stamp``.
- ``/goal_pose`` (PoseStamped): the target; kept in ``odom_frame``.
- ``/occupancy_node/transforms`` and ``/kobian_bridge/transforms``: the frame tree (odom → gaze_grid
  at each map update; odom → base_footprint → camera for the ``random`` baseline).

``/occupancy/entropy`` is not needed: the voxels carry the per-cell entropy at full precision.

One map update is *evaluated* once the path planned on it (``path.header.stamp >=`` the update's
stamp) is there, so the decision uses the plan of the same iteration (paper: map update → plan →
gaze); if the next map update comes first, the waiting one is evaluated with the latest path then.
With ``wait_for_plan: false`` each update is evaluated at once with the latest path. Evaluating:

- ``/gaze/path_entropy`` (std_msgs/Float32): mean cell entropy along the path [bit] (Fig. 9), every
  map update that has a path crossing the grid.
- On map updates ``first_gaze_update``, then every ``gaze_period`` (3, 7, 11, ... by default): a gaze
  decision (:class:`gaze_nav.core.gaze.GazeSelector`, strategy ``active``/``target``/``random``),
  published as ``/gaze/target`` (PointStamped in ``odom_frame``, stamped with the map update's stamp)
  and ``/gaze/candidates`` (MarkerArray in ``odom_frame``: the window maxima, the chosen one large and
  green, the others orange above the threshold and grey below, plus the target in cyan).

Bad input is rejected with a throttled warning and a ``rejected.<reason>`` count on ``/diagnostics``
and changes nothing: malformed voxels, a path with non-finite points or stamps that do not strictly
increase, a non-finite goal or one in a frame that cannot be related to odom. A decision that cannot
be made (no goal and an empty path, frames of voxels and path that cannot be related, no head pose
for ``random``) holds the previous gaze (counted as ``held.<reason>``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, PointStamped, PoseStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import ColorRGBA, Float32, Header
from visualization_msgs.msg import Marker, MarkerArray

from gaze_nav.conversions.pointcloud import read_fields
from gaze_nav.conversions.time import ns_to_stamp, stamp_to_ns
from gaze_nav.conversions.transforms import pose_to_matrix
from gaze_nav.core.gaze import (
    STRATEGIES,
    EntropyGrid,
    GazeConfig,
    GazeDecision,
    GazeSelector,
    TimedPath,
    entropy_grid_from_cells,
    path_entropy_bits,
)
from gaze_nav.geometry import invert, transform_points, yaw_of
from gaze_nav.ros.diagnostics import Health
from gaze_nav.ros.params import ParamSpec, check_frame_name, check_limit_pair, declare_parameters
from gaze_nav.ros.qos import LATCHED_QOS, LATCHED_QUEUE_QOS, RELIABLE_QOS
from gaze_nav.ros.runner import run_node
from gaze_nav.ros.transform_listener import TransformListener
from gaze_nav.transform_history import ExtrapolationError, TransformHistory, TransformLookupError

NODE_NAME = "gaze_node"
TRANSFORM_TOPICS = ("/occupancy_node/transforms", "/kobian_bridge/transforms")


FRAME_PARAMETERS = ("odom_frame", "base_frame", "head_frame")

PARAMETERS = (
    ParamSpec("strategy", "active", "Gaze strategy: the paper's active gaze or one of its two baselines.",
              choices=STRATEGIES),
    ParamSpec("window_start_s", 3.0, "Start of the first search window along the timed path [s] "
              "(paper Fig. 4: 3 s, closer is too near the robot to be seen).", minimum=0.0, maximum=600.0),
    ParamSpec("window_s", 3.0, "Window duration d of eq. 6 [s].", minimum=0.1, maximum=600.0),
    ParamSpec("uncertainty_threshold", 2.0, "TH_uncertain on the column entropy H = sum_z h [bit]; the "
              "first window maximum above it is gazed at, else the goal.", minimum=0.0, maximum=1000.0),
    ParamSpec("region_level", 0.5, "Fig. 5 height rule: a layer is in a high-uncertainty region when "
              "h >= region_level * max h of the column.", minimum=0.01, maximum=1.0),
    ParamSpec("gaze_period", 4, "A gaze decision every this many map updates (paper: 4).", minimum=1,
              maximum=1000),
    ParamSpec("first_gaze_update", 3, "Map update (1-based) of the first gaze decision (paper: 3).",
              minimum=1, maximum=1000),
    ParamSpec("random_seed", 0, "Seed of the random-gaze baseline. Read-only.", minimum=0,
              maximum=2**31 - 1, read_only=True),
    ParamSpec("target_height_m", 0.5, "Height of the gaze point over the goal [m] (target strategy and "
              "the active fallback).", minimum=0.0, maximum=3.0),
    ParamSpec("random_distance_m", 2.0, "Distance from the head of the random-gaze point along the drawn "
              "view direction [m].", minimum=0.1, maximum=50.0),
    ParamSpec("wait_for_plan", True, "Evaluate a map update once the path planned on it arrives (else at "
              "once with the latest path)."),
    ParamSpec("neck_yaw_limits_deg", [-60.0, 60.0], "Neck yaw (pan) joint limits [deg], left positive "
              "(shared with the bridge).", minimum=-180.0, maximum=180.0, validate=check_limit_pair),
    ParamSpec("neck_pitch_limits_deg", [-20.0, 50.0], "Neck pitch (tilt) joint limits [deg], positive = "
              "looking down (shared with the bridge).", minimum=-90.0, maximum=90.0, validate=check_limit_pair),
    ParamSpec("odom_frame", "odom", "World frame of the gaze target and the goal.",
              validate=check_frame_name),
    ParamSpec("base_frame", "base_footprint", "Robot base frame (its yaw orients the random pan).",
              validate=check_frame_name),
    ParamSpec("head_frame", "camera_left_optical_frame", "Head (camera) frame: origin of random gaze.",
              validate=check_frame_name),
)


def config_from_params(values: Any) -> GazeConfig:
    """The core's :class:`GazeConfig` from the node's parameter values (degrees → radians)."""
    return GazeConfig(
        strategy=values["strategy"],
        window_start_s=float(values["window_start_s"]),
        window_s=float(values["window_s"]),
        uncertainty_threshold_bits=float(values["uncertainty_threshold"]),
        region_level=float(values["region_level"]),
        target_height_m=float(values["target_height_m"]),
        neck_yaw_limits_rad=tuple(math.radians(v) for v in values["neck_yaw_limits_deg"]),
        neck_pitch_limits_rad=tuple(math.radians(v) for v in values["neck_pitch_limits_deg"]),
        random_distance_m=float(values["random_distance_m"]),
    )


def _check_all(values: dict[str, Any]) -> str | None:
    frames = [values[name] for name in FRAME_PARAMETERS]
    if len(set(frames)) != len(frames):
        return f"{', '.join(FRAME_PARAMETERS)} must be three different frames, got {frames}"
    try:
        config_from_params(values)
    except (ValueError, TypeError) as error:
        return str(error)
    return None


@dataclass(frozen=True, eq=False)
class _StoredPath:
    """An accepted path: its frame, plan stamp [ns], points (N, 3) [m] in that frame, times [s]."""

    frame_id: str
    plan_stamp_ns: int
    points_m: np.ndarray
    t_s: np.ndarray


@dataclass(frozen=True, eq=False)
class _MapUpdate:
    """One accepted voxels message: its 1-based index, stamp [ns], frame and grid."""

    index: int
    stamp_ns: int
    frame_id: str
    grid: EntropyGrid


class GazeNode(Node):
    """Map updates and paths in, gaze targets out (see the module docstring).

    Args:
        node_name: the node name.
        diagnostics_period_s: ``/diagnostics`` report period [s].
        **kwargs: forwarded to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(self, node_name: str = NODE_NAME, diagnostics_period_s: float = 1.0, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params = declare_parameters(self, PARAMETERS, check_all=_check_all)
        self.selector = GazeSelector(config_from_params(self.params), seed=int(self.params["random_seed"]))
        self.params.on_change(self._on_params_changed)
        self.health = Health(self, "gaze", period_s=diagnostics_period_s)
        for key in ("map_updates", "evaluations", "decisions", "path_entropy_published"):
            self.health.count(key, 0)
        self.history = TransformHistory()
        self.transforms = TransformListener(self, self.history, TRANSFORM_TOPICS, health=self.health)

        self.map_updates = 0
        self._pending: _MapUpdate | None = None
        self._path: _StoredPath | None = None
        self._goal_odom_m: np.ndarray | None = None
        self.last_decision: GazeDecision | None = None

        self.target_pub = self.create_publisher(PointStamped, "/gaze/target", RELIABLE_QOS)
        self.candidates_pub = self.create_publisher(MarkerArray, "/gaze/candidates", RELIABLE_QOS)
        self.entropy_pub = self.create_publisher(Float32, "/gaze/path_entropy", RELIABLE_QOS)
        # Every map update counts for the decision schedule: queue a few while a decision is computed.
        self.create_subscription(PointCloud2, "/occupancy/voxels", self._on_voxels, LATCHED_QUEUE_QOS)
        self.create_subscription(Path, "/planner/path", self._on_path, LATCHED_QOS)
        self.create_subscription(PoseStamped, "/goal_pose", self._on_goal, LATCHED_QOS)
        self.get_logger().info(
            f"gaze_node: strategy {self.params['strategy']}, first gaze at update "
            f"{self.params['first_gaze_update']}, then every {self.params['gaze_period']}")

    # -- parameters ---------------------------------------------------------------------------
    def _on_params_changed(self, _changed: dict[str, Any]) -> None:
        self.selector.config = config_from_params(self.params)

    def is_decision_update(self, index: int) -> bool:
        """True for map updates ``first_gaze_update + k * gaze_period`` (k >= 0)."""
        first, period = int(self.params["first_gaze_update"]), int(self.params["gaze_period"])
        return index >= first and (index - first) % period == 0

    # -- inputs -------------------------------------------------------------------------------
    def _on_voxels(self, msg: PointCloud2) -> None:
        if not msg.header.frame_id:
            self.health.reject("voxels", "empty header.frame_id")
            return
        try:
            fields = read_fields(msg, ("x", "y", "z", "entropy"))
            grid = entropy_grid_from_cells(fields["x"], fields["y"], fields["z"], fields["entropy"])
        except ValueError as error:
            self.health.reject("voxels", str(error))
            return
        if self._pending is not None:  # its plan never came: evaluate it with the latest path
            self.health.count("evaluated_without_new_plan")
            self._evaluate(self._pending, final=True)
        self.map_updates += 1
        self.health.count("map_updates")
        self.health.set("missing_cells", grid.missing_cells)
        update = _MapUpdate(self.map_updates, stamp_to_ns(msg.header.stamp), msg.header.frame_id, grid)
        self._pending = update
        if not self.params["wait_for_plan"] or (
            self._path is not None and self._path.plan_stamp_ns >= update.stamp_ns
        ):
            self._evaluate(update, final=False)

    def _on_path(self, msg: Path) -> None:
        try:
            path = self._path_from_msg(msg)
        except ValueError as error:
            self.health.reject("path", str(error))
            return
        self._path = path
        self.health.count("paths")
        pending = self._pending
        if pending is not None and path.plan_stamp_ns >= pending.stamp_ns:
            self._evaluate(pending, final=False)

    @staticmethod
    def _path_from_msg(msg: Path) -> _StoredPath:
        """Validated path (ValueError naming the problem)."""
        plan_ns = stamp_to_ns(msg.header.stamp)
        if msg.poses and not msg.header.frame_id:
            raise ValueError("empty header.frame_id")
        points, times = [], []
        for i, pose in enumerate(msg.poses):
            frame = pose.header.frame_id
            if frame and frame != msg.header.frame_id:
                raise ValueError(f"pose {i} in frame {frame!r}, the path in {msg.header.frame_id!r}")
            p = pose.pose.position
            points.append((p.x, p.y, p.z))
            times.append((stamp_to_ns(pose.header.stamp) - plan_ns) * 1e-9)
        points_m = np.asarray(points, dtype=float).reshape(-1, 3)
        t_s = np.asarray(times, dtype=float)
        TimedPath(points_m[:, :2], t_s)  # validates: finite, strictly increasing stamps
        return _StoredPath(msg.header.frame_id, plan_ns, points_m, t_s)

    def _on_goal(self, msg: PoseStamped) -> None:
        try:
            goal = pose_to_matrix(msg.pose)
            odom = self.params["odom_frame"]
            if msg.header.frame_id and msg.header.frame_id != odom:
                goal = self.history.lookup(odom, msg.header.frame_id, stamp_to_ns(msg.header.stamp)) @ goal
        except (ValueError, TransformLookupError) as error:
            self.health.reject("goal", str(error))
            return
        self._goal_odom_m = goal[:3, 3].copy()
        self.health.count("goals")

    # -- evaluation ---------------------------------------------------------------------------
    def _evaluate(self, update: _MapUpdate, final: bool) -> None:
        """Path entropy for ``update`` and, on the schedule, a gaze decision.

        When the odom → grid transform at the update's stamp has not arrived yet (an extrapolation)
        the update stays pending and is retried when the next path arrives, unless ``final``; a frame
        that cannot be related at all drops the update with a warning (and holds the gaze).
        """
        started = time.perf_counter()
        odom = self.params["odom_frame"]
        try:
            grid_from_odom = self.history.lookup(update.frame_id, odom, update.stamp_ns)
        except TransformLookupError as error:
            if final or not isinstance(error, ExtrapolationError):
                self._pending = None
                self.health.reject("transform", f"{odom} -> {update.frame_id}: {error}")
                if self.is_decision_update(update.index):
                    self.health.count("held.frames")
            else:
                self._pending = update
                self.health.count("waiting_for_transform")
            return
        self._pending = None
        self.health.count("evaluations")
        path, related = None, True
        if self._path is not None and self._path.points_m.shape[0] == 0:
            path = TimedPath(np.zeros((0, 2)), np.zeros(0))
        elif self._path is not None:
            try:
                grid_from_path = self.history.lookup(update.frame_id, self._path.frame_id, update.stamp_ns)
                xy = transform_points(grid_from_path, self._path.points_m)[:, :2]
                path = TimedPath(xy, self._path.t_s)
            except TransformLookupError as error:
                related = False
                self.health.reject("transform", f"path {self._path.frame_id} -> {update.frame_id}: {error}")
        if path is not None and len(path) > 0:
            value = path_entropy_bits(update.grid, path)
            if math.isfinite(value):
                self.entropy_pub.publish(Float32(data=value))
                self.health.count("path_entropy_published")
                self.health.set("path_entropy_bits", value)
        if self.is_decision_update(update.index):
            if not related:
                self.health.count("held.frames")
            else:
                self._decide(update, path, grid_from_odom)
        self.health.timing("evaluate", time.perf_counter() - started)

    def _decide(self, update: _MapUpdate, path: TimedPath | None, grid_from_odom: np.ndarray) -> None:
        goal_xy = None
        if self._goal_odom_m is not None:
            goal_xy = transform_points(grid_from_odom, self._goal_odom_m[None, :])[0, :2]
        head, base_yaw = None, None
        if self.selector.config.strategy == "random":
            try:
                head = self.history.lookup(update.frame_id, self.params["head_frame"], update.stamp_ns)[:3, 3]
                base = self.history.lookup(update.frame_id, self.params["base_frame"], update.stamp_ns)
            except TransformLookupError as error:
                self.health.count("held.no_head_pose")
                self.health.reject("transform", f"head pose for random gaze: {error}")
                return
            base_yaw = yaw_of(base[:3, :3])
        decision = self.selector.decide(update.grid, path, goal_xy, head, base_yaw)
        if decision is None:
            self.health.count("held.no_target")
            return
        odom_from_grid = invert(grid_from_odom)
        header = Header(stamp=ns_to_stamp(update.stamp_ns), frame_id=self.params["odom_frame"])
        x, y, z = transform_points(odom_from_grid, np.asarray([decision.point_m]))[0]
        self.target_pub.publish(PointStamped(header=header, point=Point(x=float(x), y=float(y), z=float(z))))
        self.candidates_pub.publish(self._markers(header, decision, odom_from_grid))
        self.last_decision = decision
        self.health.count("decisions")
        self.health.count(f"targets.{decision.source}")
        self.health.set("last_target_source", decision.source)

    def _markers(self, header: Header, decision: GazeDecision, odom_from_grid: np.ndarray) -> MarkerArray:
        """Window maxima (chosen large and green; orange above the threshold, grey below) and the target."""
        threshold = self.selector.config.uncertainty_threshold_bits
        markers = [Marker(header=header, action=Marker.DELETEALL)]
        points = [c.point_m for c in decision.candidates] + [decision.point_m]
        odom_points = transform_points(odom_from_grid, np.asarray(points, dtype=float))
        for i, candidate in enumerate(decision.candidates):
            chosen = i == decision.chosen
            if chosen:
                color = ColorRGBA(r=0.1, g=0.9, b=0.1, a=1.0)
            elif candidate.column_bits > threshold:
                color = ColorRGBA(r=1.0, g=0.55, b=0.0, a=0.9)
            else:
                color = ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.7)
            markers.append(self._sphere(header, "gaze_candidates", i, odom_points[i], 0.3 if chosen else 0.15,
                                        color, f"w{candidate.window} H={candidate.column_bits:.2f} bit"))
        markers.append(self._sphere(header, "gaze_target", 0, odom_points[-1], 0.2,
                                    ColorRGBA(r=0.0, g=1.0, b=1.0, a=1.0), decision.source))
        return MarkerArray(markers=markers)

    @staticmethod
    def _sphere(header: Header, ns: str, marker_id: int, position: np.ndarray, size_m: float,
                color: ColorRGBA, text: str) -> Marker:
        marker = Marker(header=header, ns=ns, id=marker_id, type=Marker.SPHERE, action=Marker.ADD,
                        color=color, text=text)
        marker.pose.position = Point(x=float(position[0]), y=float(position[1]), z=float(position[2]))
        marker.pose.orientation.w = 1.0
        marker.scale.x = marker.scale.y = marker.scale.z = size_m
        return marker


def main(args: list[str] | None = None) -> int:
    """``ros2 run gaze_nav gaze_node``."""
    return run_node(GazeNode, args)


__all__ = ["PARAMETERS", "GazeNode", "config_from_params", "main"]
