"""planner_node's parameters (declarations with description and range, the core config) and messages.

Parameter names follow :class:`gaze_nav.core.planner.PlannerConfig`, :func:`gaze_nav.core.motions.generate_motions`
and :func:`gaze_nav.core.costmap.build_costmap`; defaults are also in ``config/gaze_nav.yaml``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import GridCells
from std_msgs.msg import Header

from gaze_nav.conversions.occupancy_grid import MAX_COORDINATE_M, GridInfo, grid_to_array
from gaze_nav.conversions.path import PathArrays
from gaze_nav.conversions.time import ns_to_stamp, stamp_to_ns
from gaze_nav.core.costmap import Costmap, InflationConfig, KnownSpace, align_to_odom, build_costmap, footprint_reach_m
from gaze_nav.core.motions import generate_motions
from gaze_nav.core.planner import Planner, PlannerConfig, PlanResult, walkable_remainder
from gaze_nav.geometry import invert, matrices_to_quats, quat_to_matrix, rot_z, yaw_of
from gaze_nav.ros.params import ParamSpec, check_frame_name
from gaze_nav.ros.shared_parameters import FOOTPRINT_PARAMETER
from gaze_nav.transform_history import ExtrapolationError, TransformLookupError

__all__ = ["PARAMETERS", "check_all", "explored_msg", "inflation_from", "planned_path", "planner_config_from"]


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
    FOOTPRINT_PARAMETER,
    ParamSpec("footprint_model", "oriented", "How the map is dilated: 'oriented' = per step the max over the cells "
              "in the footprint_m square at the step's heading (turns on the spot checked at every heading they "
              "sweep), 'disc' = max over the cells within footprint_m / 2 + footprint_margin_m (rotation-invariant), "
              "'square' = the paper's footprint_m square window along the grid's axes.",
              choices=("oriented", "disc", "square")),
    ParamSpec("footprint_margin_m", 0.075, "Added to the oriented square's half-side, or the disc's radius [m]: a "
              "margin for where in its cell an obstacle lies (0.075 = half a cell). For the disc, 0.13 makes it the "
              "square footprint's circumscribed radius (0.43 m for 0.6 m), so the robot's corners clear at any "
              "heading; 0: the inscribed radius.", minimum=0.0, maximum=1.0),
    ParamSpec("costmap_in_odom", True, "Build the costmap on a grid aligned with odom (the occupancy store's "
              "lattice), so that the head's yaw does not change which world cells are blocked; false: on the "
              "egocentric grid as received (the paper's)."),
    ParamSpec("inflation_cost_scale", 1.0, "Extra cost per metre right beyond the inscribed radius, decaying "
              "with the distance to the nearest lethal cell (Nav2 inflation style) [cost units / m]; 0 = the "
              "paper's cost exp(g p) only.", minimum=0.0, maximum=100.0),
    ParamSpec("inflation_radius_m", 0.6, "No inflation cost beyond this distance from a lethal cell [m].",
              minimum=0.0, maximum=5.0),
    ParamSpec("inflation_decay_m", 0.1, "E-folding distance of the inflation cost [m].", minimum=0.001,
              maximum=5.0),
    ParamSpec("known_radius_m", 0.3, "Walk only on space seen free: the path's poses within this distance [m] of "
              "the robot must keep their footprint (at each pose's heading) off cells whose top-view probability is >= "
              "known_free_p (beyond the robot's own reach and the start's surroundings), else the path is held "
              "(/planner/held_path; a held path leaving sideways turns the robot in place first), the robot stops "
              "and the gaze recovery looks; 0: off (never-observed space is walkable, the paper's; the standing "
              "experiment's).", minimum=0.0, maximum=5.0),
    ParamSpec("known_start_radius_m", 0.58, "Around where the walk to the goal started, space not seen free within "
              "this distance [m] is taken as free (the head cannot see the floor near its feet, nor low obstacles "
              "below its level view; 0.58 = one step_m plus the footprint's circumscribed radius, the start taken as "
              "clear that far).",
              minimum=0.0, maximum=5.0),
    ParamSpec("known_free_p", 0.5, "Top-view probability below which a cell counts as seen free (known_radius_m; "
              "0.5 = the prior of never-observed space is not).", minimum=0.01, maximum=1.0),
    ParamSpec("goal_search_radius_m", 1.0, "A goal in or near an obstacle, or not reachable, is moved to the "
              "nearest reachable walkable cell within this distance [m]; farther, the path only approaches it.",
              minimum=0.0, maximum=10.0),
    ParamSpec("p_walkable", 0.65, "Cells with dilated occupancy probability >= this are never crossed (paper "
              "P_walkable). Above 0.5, so that never-observed space (the prior 0.5) stays walkable: at or below "
              "it the robot could only plan through cells it has already seen free.", minimum=0.51, maximum=1.0),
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
             "turn_cost_per_rad", "turn_rate_dps", "goal_search_radius_m", "known_radius_m")
    return PlannerConfig(motions=motions, max_expansions=int(values["max_expansions"]),
                         **{name: float(values[name]) for name in names})


def inflation_from(values: Any) -> InflationConfig:
    """The costmap's :class:`InflationConfig` of a parameter mapping."""
    return InflationConfig(p_lethal=float(values["p_walkable"]), cost_scale=float(values["inflation_cost_scale"]),
                           radius_m=float(values["inflation_radius_m"]), decay_m=float(values["inflation_decay_m"]))


def check_all(values: dict[str, Any]) -> str | None:
    """Reason the combination of parameter values is not a valid planner configuration, or None."""
    try:
        planner_config_from(values)
        inflation_from(values)
    except (ValueError, TypeError) as error:
        return str(error)
    return None


@dataclass(eq=False)
class PlanJob:
    """One planning request, self-contained (the worker touches nothing else of the node)."""

    planner: Planner
    costmap: Costmap
    info: GridInfo
    stamp_ns: int
    odom_from_corner: np.ndarray
    start: tuple[float, float, float]  # robot pose in the corner frame [m, m, rad]
    goal: tuple[float, float]  # [m] in the corner frame
    goal_seq: int  # which goal (a kept path must lead to the current one)
    submitted_s: float  # perf_counter

    def __call__(self, cancelled: Any) -> tuple[PlanJob, PlanResult]:
        """Run in the worker thread: the search (budget: expansions and this thread's CPU time)."""
        return self, self.planner.plan(self.costmap, self.start, self.goal, cancel=cancelled)


def grid_arrays(msg: Any) -> tuple[tuple[np.ndarray, GridInfo] | None, str]:
    """``(grid_to_array(msg), "")`` for a usable ``OccupancyGrid``, else ``(None, why not)`` (a malformed grid,
    an empty frame id, values outside -1..100)."""
    try:
        arrays = grid_to_array(msg)
    except ValueError as error:
        return None, str(error)
    if not msg.header.frame_id:
        return None, "grid has an empty header.frame_id"
    bad = (arrays[0] < -1) | (arrays[0] > 100)
    if np.any(bad):
        return None, f"{int(np.count_nonzero(bad))} grid values outside -1..100 (e.g. {arrays[0][bad][0]})"
    return arrays, ""


def goal_problem(msg: PoseStamped) -> tuple[str, str] | None:
    """Why a goal message cannot be used: ``(diagnostics key, text)``, or None for a usable one."""
    p, q = msg.pose.position, msg.pose.orientation
    if not all(math.isfinite(v) for v in (p.x, p.y, p.z, q.x, q.y, q.z, q.w)):
        return "goal_not_finite", f"goal ({p.x}, {p.y}, {p.z}) has a NaN or inf value"
    if max(abs(p.x), abs(p.y), abs(p.z)) > MAX_COORDINATE_M:
        return "goal_too_far", f"goal ({p.x:g}, {p.y:g}, {p.z:g}) lies beyond {MAX_COORDINATE_M:g} m"
    if not msg.header.frame_id:
        return "goal_frame", "goal has an empty header.frame_id"
    return None


def moved_goal_text(result: PlanResult, job: PlanJob, goal_msg: PoseStamped | None, odom: str,
                    history: Any) -> str | None:
    """Where the planner moved the goal, in the goal's own frame (at the grid's stamp; ``history`` a
    :class:`~gaze_nav.transform_history.TransformHistory`), or None when it did not move it."""
    if result.moved_goal_m is None or goal_msg is None:
        return None
    point = job.odom_from_corner @ [result.moved_goal_m[0], result.moved_goal_m[1], 0.0, 1.0]
    frame = goal_msg.header.frame_id
    if frame != odom:
        try:
            point = invert(history.lookup(odom, frame, job.stamp_ns)) @ point
        except TransformLookupError:
            frame = odom
    return f"({point[0]:.2f}, {point[1]:.2f}) m in {frame}"


def result_text(result: PlanResult, job: PlanJob, goal_msg: PoseStamped | None, odom: str,
                history: Any) -> tuple[str, str | None]:
    """``(reason, moved)``: the result's reason with the goal (and where it moved to, if it did) for
    ``/diagnostics``, and :func:`moved_goal_text`."""
    goal = goal_text(goal_msg)
    reason = f"{result.reason} [{goal}]" if result.reason else goal
    moved = moved_goal_text(result, job, goal_msg, odom, history)
    return (f"{reason}; goal moved to {moved}" if moved else reason), moved


def walk_start(start: tuple[int, np.ndarray | None], goal_seq: int, odom_from_base: np.ndarray | None
               ) -> tuple[int, np.ndarray | None]:
    """``(goal_seq, xy)``: where the robot stood [m, odom] at the first plan for goal ``goal_seq`` (the
    start the known-space rule exempts, :func:`plan_costmap`); ``start`` kept while it is that goal's."""
    if goal_seq == 0 or start[0] == goal_seq or odom_from_base is None:
        return start
    return goal_seq, np.array(odom_from_base, dtype=np.float64)[:2, 3].copy()


def goal_text(msg: PoseStamped | None) -> str:
    """The goal as the user gave it (their frame and coordinates), for messages."""
    if msg is None:
        return "no goal"
    p = msg.pose.position
    return f"goal ({p.x:.2f}, {p.y:.2f}) m in {msg.header.frame_id}"


def planned_path(result: PlanResult, odom_from_corner: np.ndarray, stamp_ns: int, odom: str) -> PathArrays:
    """The timed path in ``odom``: ``header.stamp`` = ``stamp_ns``, pose ``i`` stamped ``stamp_ns + t_i``."""
    return timed_path(result.poses, result.times_s, odom_from_corner, stamp_ns, odom)


def held_path(result: PlanResult, job: PlanJob, odom: str) -> PathArrays:
    """``/planner/held_path``: the path the known-space gate holds (:attr:`PlanResult.held_poses`) of ``job``'s
    plan, timed like :func:`planned_path`; no poses when nothing is held."""
    held = result.held_poses is not None and result.held_times_s is not None
    return timed_path(result.held_poses if held else np.zeros((0, 3)),
                      result.held_times_s if held else np.zeros(0), job.odom_from_corner, job.stamp_ns, odom)


def plan_costmap(values: np.ndarray, info: GridInfo, odom_from_corner: np.ndarray, params: Any,
                 odom_from_base: np.ndarray | None = None, start_xy_odom: np.ndarray | None = None
                 ) -> tuple[Costmap, GridInfo, np.ndarray]:
    """The costmap planner_node plans on: with ``costmap_in_odom`` the grid's cells on the odom-aligned lattice
    (:func:`~gaze_nav.core.costmap.align_to_odom`), dilated and inflated as the parameters say, and, with the
    robot's pose ``odom_from_base`` (4 x 4, in odom), the unseen space within ``known_radius_m`` of it blocked
    (:class:`~gaze_nav.core.costmap.KnownSpace`; exempt within ``known_start_radius_m`` of ``start_xy_odom``
    [m], where the walk to the goal started); returns it,
    its geometry (frame ``odom_frame`` when aligned) and its corner frame in odom."""
    inside = None
    if params["costmap_in_odom"]:  # world-fixed blocking: the costmap on the odom-aligned lattice
        values, odom_from_corner, inside = align_to_odom(values, info.resolution_m, odom_from_corner)
        info = GridInfo(info.resolution_m, values.shape[1], values.shape[0], odom_from_corner, params["odom_frame"])
    known = None
    if odom_from_base is not None and float(params["known_radius_m"]) > 0.0:
        local = invert(odom_from_corner) @ np.asarray(odom_from_base)[:, 3]
        start = None
        if start_xy_odom is not None:
            start_local = invert(odom_from_corner) @ [float(start_xy_odom[0]), float(start_xy_odom[1]), 0.0, 1.0]
            start = (float(start_local[0]), float(start_local[1]))
        start_radius = float(params["known_start_radius_m"])
        # the unseen cells that the discs of the poses within known_radius_m can touch
        near_m = float(params["known_radius_m"]) + footprint_reach_m(
            str(params["footprint_model"]), float(params["footprint_m"]), float(params["footprint_margin_m"]))
        known = KnownSpace((float(local[0]), float(local[1])), near_m + float(info.resolution_m),
                           float(params["known_free_p"]), float(params["p_walkable"]), start, start_radius)
    costmap = build_costmap(values, info.resolution_m, float(params["footprint_m"]),
                            footprint_model=str(params["footprint_model"]), inflation=inflation_from(params),
                            footprint_margin_m=float(params["footprint_margin_m"]), inside=inside, known=known,
                            num_headings=int(round(360.0 / float(params["turn_step_deg"]))))
    return costmap, info, odom_from_corner


def robot_pose(history: Any, odom: str, base: str, stamp_ns: int, health: Any) -> np.ndarray:
    """odom → base at ``stamp_ns`` from ``history``; the newest sample if the stamp is after it (the pose
    unchanged since: counted as ``robot_pose_latest_used``). Raises TransformLookupError otherwise."""
    try:
        return history.lookup(odom, base, stamp_ns)
    except ExtrapolationError:
        latest = history.latest_stamp_ns(odom, base)
        if latest is None or latest > stamp_ns:
            raise
        health.count("robot_pose_latest_used")
        return history.lookup(odom, base, latest)


def pose_or_error(lookup: Any, stamp_ns: int) -> tuple[np.ndarray | None, str]:
    """``(lookup(stamp_ns), "")``, or ``(None, the error's text)`` when it raises a TransformLookupError."""
    try:
        return lookup(stamp_ns), ""
    except TransformLookupError as error:
        return None, str(error)


def turn_path(odom_from_base: np.ndarray, orientation: Any, config: PlannerConfig, stamp_ns: int,
              odom: str) -> PathArrays:
    """A turn in place from the base's yaw to ``orientation``'s (a quaternion) as a timed path in ``odom``:
    headings ``config``'s heading step apart at its ``turn_rate_dps`` (:func:`~gaze_nav.core.planner.turn_in_place`)."""
    q = orientation
    poses, times = config.turn_poses(float(odom_from_base[0, 3]), float(odom_from_base[1, 3]),
                                     yaw_of(odom_from_base[:3, :3]), yaw_of(quat_to_matrix(q.x, q.y, q.z, q.w)))
    return timed_path(poses, times, np.eye(4), stamp_ns, odom)


def kept_remainder(previous: PathArrays, job: PlanJob) -> int | None:
    """The index from which ``previous`` (a path in odom to ``job``'s goal) may be kept on ``job``'s map
    (:func:`~gaze_nav.core.planner.walkable_remainder`, each pose checked at its heading), or None."""
    local = (previous.positions[:, :2] - job.odom_from_corner[:2, 3]) @ job.odom_from_corner[:2, :2]
    yaws = previous.yaws() - yaw_of(job.odom_from_corner[:3, :3])
    config = job.planner.config
    return walkable_remainder(local, job.start[:2], job.costmap, config.p_walkable, config.known_radius_m, yaws)


def turn_safe(job: PlanJob, odom_from_base: np.ndarray, orientation: Any) -> bool:
    """Whether the robot at ``odom_from_base`` (4 x 4, odom) can turn on the spot to ``orientation`` (a quaternion
    in odom) on ``job``'s costmap (:meth:`~gaze_nav.core.planner.Planner.turn_safe`)."""
    q = orientation
    corner_yaw = yaw_of(job.odom_from_corner[:3, :3])
    local = invert(job.odom_from_corner) @ odom_from_base[:, 3]
    return job.planner.turn_safe(job.costmap, local[:2], yaw_of(odom_from_base[:3, :3]) - corner_yaw,
                                 yaw_of(quat_to_matrix(q.x, q.y, q.z, q.w)) - corner_yaw)


class TurnInPlace:
    """The turn in place answered to a ``/gaze/turn_request``, continued while the plans stay empty.

    An empty path stops the robot, and so would cut a turn that takes several iterations (180 deg at 30 deg/s
    is 6 s): while the search still finds no path for the same goal, each new map gets the rest of the turn,
    from the robot's heading at the map's stamp, until it faces the requested yaw; a path (planned or kept)
    or another goal ends it."""

    def __init__(self) -> None:
        self.target: tuple[Any, int] | None = None  # (orientation quaternion, goal seq)

    def start(self, orientation: Any, goal_seq: int) -> None:
        """A turn to ``orientation`` (a quaternion in odom) for goal ``goal_seq`` was answered."""
        self.target = (orientation, goal_seq)

    def clear(self) -> None:
        """No turn in progress."""
        self.target = None

    def answer(self, job: PlanJob, odom_from_base: np.ndarray, orientation: Any, goal_seq: int, odom: str
               ) -> PathArrays | None:
        """A turn request for ``job``'s map (the robot at ``odom_from_base``): the turn-in-place path to
        ``orientation``, started, or None where its sweep could touch an obstacle (:func:`turn_safe`)."""
        if not turn_safe(job, odom_from_base, orientation):
            return None
        self.start(orientation, goal_seq)
        return turn_path(odom_from_base, orientation, job.planner.config, job.stamp_ns, odom)

    def path(self, job: PlanJob, odom: str) -> PathArrays | None:
        """The rest of the turn for ``job``'s map (a turn-in-place path in ``odom``), or None (no turn for
        its goal, or the robot faces the yaw already: then the turn ends)."""
        if self.target is None or self.target[1] != job.goal_seq:
            return None
        x, y, yaw = job.start
        local = np.eye(4)
        local[:3, :3] = rot_z(float(yaw))
        local[:2, 3] = (x, y)
        base = job.odom_from_corner @ local
        path = turn_path(base, self.target[0], job.planner.config, job.stamp_ns, odom)
        if len(path) < 2 or not turn_safe(job, base, self.target[0]):  # done, or the new map blocks the rest
            self.clear()
            return None
        return path


def turn_request_problem(msg: PoseStamped, odom: str, stop_stamp_ns: int | None) -> tuple[str, str] | None:
    """Why a ``/gaze/turn_request`` is not answered: ``(diagnostics key, text)``, or None.

    A request is answered once, for the map whose path was empty (its stamp), in ``odom``."""
    if msg.header.frame_id != odom:
        return "turn_frame", f"turn request in {msg.header.frame_id!r}, expected {odom!r}"
    p, q = msg.pose.position, msg.pose.orientation
    if not all(math.isfinite(v) for v in (p.x, p.y, q.x, q.y, q.z, q.w)) or q.x * q.x + q.y * q.y + q.z * q.z + \
            q.w * q.w < 1e-12:
        return "turn_invalid", "turn request with a NaN/inf value or a zero quaternion"
    if stop_stamp_ns is None or stamp_to_ns(msg.header.stamp) != stop_stamp_ns:
        return "turn_stale", "turn request for a map whose path was not empty (or answered already)"
    return None


def timed_path(poses: np.ndarray, times_s: np.ndarray, odom_from_frame: np.ndarray, stamp_ns: int,
               odom: str) -> PathArrays:
    """``poses`` (N, 3) x, y, yaw in a frame at ``odom_from_frame``, reached at ``times_s`` (N,) after
    ``stamp_ns``, as a path in ``odom`` (``header.stamp`` = ``stamp_ns``; published serialized,
    :meth:`~gaze_nav.conversions.path.PathArrays.serialize`: 0.2–0.3 ms for 40 poses where building and
    serializing the Path message took 1.0 ms, the same message bit for bit)."""
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    times_s = np.asarray(times_s, dtype=np.float64).reshape(-1)
    if len(times_s) != len(poses):
        raise ValueError(f"{len(poses)} poses but {len(times_s)} times")
    local = np.tile(np.eye(4), (len(poses), 1, 1))
    for matrix, yaw in zip(local, poses[:, 2].tolist()):
        matrix[:3, :3] = rot_z(yaw)
    local[:, 0, 3], local[:, 1, 3] = poses[:, 0], poses[:, 1]
    in_odom = odom_from_frame @ local  # the poses in odom, all at once
    stamps = [stamp_ns + round(t_s * 1e9) for t_s in times_s.tolist()]
    return PathArrays.in_frame(odom, stamp_ns, np.array(stamps, dtype=np.int64), in_odom[:, :3, 3],
                               matrices_to_quats(in_odom[:, :3, :3]))


def explored_msg(result: PlanResult, info: GridInfo, stamp_ns: int) -> GridCells:
    """The closed list's cell centres in the grid's frame."""
    msg = GridCells(header=Header(stamp=ns_to_stamp(stamp_ns), frame_id=info.frame_id))
    msg.cell_width = msg.cell_height = float(info.resolution_m)
    if len(result.closed_cells):
        local = (result.closed_cells.astype(np.float64) + 0.5) * info.resolution_m
        xy = local @ info.origin[:2, :2].T + info.origin[:2, 3]
        msg.cells = [Point(x=float(x), y=float(y), z=0.0) for x, y in xy]
    return msg
