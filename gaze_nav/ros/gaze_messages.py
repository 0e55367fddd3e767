"""Messages of the gaze loop: timed paths in (``nav_msgs/Path``), gaze candidates out (``MarkerArray``).

:func:`timed_path_from_arrays` reads the planner's timed path (``t_i = pose stamp - header stamp``) with
the checks the gaze core needs; :func:`candidate_markers` draws a :class:`~gaze_nav.core.gaze.GazeDecision`
for RViz (the window maxima, the chosen one large and green, the others orange above the threshold and
grey below, plus the target in cyan); :func:`info_gain_markers` draws the scored views of the
``info_gain`` strategy (:class:`~gaze_nav.core.info_gain.InfoGainDecision`); :func:`recovery_markers`
draws a recovery decision (:class:`~gaze_nav.core.recovery.RecoveryAction`) the same way and
:func:`turn_request_msg` is the ``/gaze/turn_request`` message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import Point, PointStamped, PoseStamped
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from gaze_nav.conversions.path import PathArrays
from gaze_nav.conversions.pointcloud import read_fields
from gaze_nav.core.gaze import EntropyGrid, GazeDecision, TimedPath, entropy_grid_from_cells
from gaze_nav.core.info_gain import KIND_NAMES, InfoGainDecision
from gaze_nav.core.recovery import RecoveryAction
from gaze_nav.geometry import transform_points, yaw_of

#: At most this many blocking cells (the best-ranked) are drawn by :func:`recovery_markers`.
MAX_RECOVERY_MARKERS = 50


@dataclass(frozen=True, eq=False)
class StampedPath:
    """An accepted path: its frame, plan stamp [ns], points (N, 3) [m] in that frame, times [s] from the
    plan stamp."""

    frame_id: str
    plan_stamp_ns: int
    points_m: np.ndarray
    t_s: np.ndarray


def entropy_grid_from_msg(msg: PointCloud2) -> EntropyGrid:
    """The entropy grid of ``/occupancy/voxels`` (fields x, y, z, entropy and, when present, probability);
    ``ValueError`` naming the problem (no frame, missing fields, a bad layout or lattice)."""
    if not msg.header.frame_id:
        raise ValueError("empty header.frame_id")
    names = ["x", "y", "z", "entropy"] + (["probability"] if any(f.name == "probability" for f in msg.fields)
                                          else [])
    f = read_fields(msg, names)
    return entropy_grid_from_cells(f["x"], f["y"], f["z"], f["entropy"], f.get("probability"))


def target_msg(header: Header, odom_from_grid: np.ndarray, point_m: tuple[float, float, float]) -> PointStamped:
    """``/gaze/target``: ``point_m`` (grid frame) mapped by ``odom_from_grid`` into ``header.frame_id``."""
    x, y, z = transform_points(odom_from_grid, np.asarray([point_m], dtype=float))[0]
    return PointStamped(header=header, point=Point(x=float(x), y=float(y), z=float(z)))


def timed_path_from_arrays(path: PathArrays) -> StampedPath:
    """The timed path of a ``nav_msgs/Path`` (its arrays: :func:`~gaze_nav.conversions.path.deserialize_path` of
    the bytes a raw subscription receives, or :func:`~gaze_nav.conversions.path.path_arrays_from_msg`);
    ``ValueError`` naming the problem (no frame, a pose in another frame, non-finite points, stamps that do not
    strictly increase)."""
    if len(path) and not path.frame_id:
        raise ValueError("empty header.frame_id")
    for i, frame in enumerate(path.pose_frame_ids):
        if frame and frame != path.frame_id:
            raise ValueError(f"pose {i} in frame {frame!r}, the path in {path.frame_id!r}")
    points_m = np.array(path.positions, dtype=float).reshape(-1, 3)
    t_s = (path.pose_stamps_ns - path.stamp_ns) * 1e-9
    TimedPath(points_m[:, :2], t_s)  # validates: finite, strictly increasing stamps
    return StampedPath(path.frame_id, path.stamp_ns, points_m, t_s)


def sphere_marker(header: Header, ns: str, marker_id: int, position: np.ndarray, size_m: float,
                  color: ColorRGBA, text: str) -> Marker:
    """A sphere of diameter ``size_m`` [m] at ``position`` (x, y, z) [m] in ``header.frame_id``."""
    marker = Marker(header=header, ns=ns, id=marker_id, type=Marker.SPHERE, action=Marker.ADD,
                    color=color, text=text)
    marker.pose.position = Point(x=float(position[0]), y=float(position[1]), z=float(position[2]))
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = marker.scale.z = size_m
    return marker


def candidate_markers(header: Header, decision: GazeDecision, odom_from_grid: np.ndarray,
                      threshold_bits: float) -> MarkerArray:
    """``/gaze/candidates``: a DELETEALL, the window maxima (namespace ``gaze_candidates``; chosen: 0.3 m,
    green; above ``threshold_bits`` orange, else grey; 0.15 m) and the target (``gaze_target``, cyan),
    in ``header.frame_id`` (the decision's grid points mapped by ``odom_from_grid``)."""
    markers = [Marker(header=header, action=Marker.DELETEALL)]
    points = [c.point_m for c in decision.candidates] + [decision.point_m]
    odom_points = transform_points(odom_from_grid, np.asarray(points, dtype=float))
    for i, candidate in enumerate(decision.candidates):
        chosen = i == decision.chosen
        if chosen:
            color = ColorRGBA(r=0.1, g=0.9, b=0.1, a=1.0)
        elif candidate.column_bits > threshold_bits:
            color = ColorRGBA(r=1.0, g=0.55, b=0.0, a=0.9)
        else:
            color = ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.7)
        markers.append(sphere_marker(header, "gaze_candidates", i, odom_points[i], 0.3 if chosen else 0.15,
                                     color, f"w{candidate.window} H={candidate.column_bits:.2f} bit"))
    markers.append(sphere_marker(header, "gaze_target", 0, odom_points[-1], 0.2,
                                 ColorRGBA(r=0.0, g=1.0, b=1.0, a=1.0), decision.source))
    return MarkerArray(markers=markers)


def info_gain_markers(header: Header, scored: InfoGainDecision, decision: GazeDecision,
                      odom_from_grid: np.ndarray) -> MarkerArray:
    """``/gaze/candidates`` of an ``info_gain`` decision: a DELETEALL, one sphere per scored view at its gaze
    point (namespace ``gaze_info_gain``; the chosen one 0.3 m green; the others 0.12 m, from grey (score
    <= 0) to orange (the best score); text: kind, pan, tilt [deg], gain, cost, score [bit]), then the
    target (``gaze_target``, cyan, the decision's source), in ``header.frame_id``."""
    markers = [Marker(header=header, action=Marker.DELETEALL)]
    odom_points = transform_points(odom_from_grid, np.vstack([scored.point_m, [decision.point_m]]))
    top = float(scored.score_bits.max(initial=0.0))
    for i in range(scored.score_bits.size):
        level = min(max(float(scored.score_bits[i]) / top, 0.0), 1.0) if top > 0.0 else 0.0
        color = (ColorRGBA(r=0.1, g=0.9, b=0.1, a=1.0) if i == scored.chosen else
                 ColorRGBA(r=0.6 + 0.4 * level, g=0.6 - 0.05 * level, b=0.6 - 0.6 * level, a=0.5 + 0.4 * level))
        text = (f"{KIND_NAMES[int(scored.kind[i])]} pan {math.degrees(scored.pan_rad[i]):.0f} tilt "
                f"{math.degrees(scored.tilt_rad[i]):.0f} deg: gain {scored.gain_bits[i]:.2f} - cost "
                f"{scored.cost_bits[i]:.2f} = {scored.score_bits[i]:.2f} bit")
        markers.append(sphere_marker(header, "gaze_info_gain", i, odom_points[i], 0.3 if i == scored.chosen
                                     else 0.12, color, text))
    markers.append(sphere_marker(header, "gaze_target", 0, odom_points[-1], 0.2,
                                 ColorRGBA(r=0.0, g=1.0, b=1.0, a=1.0), decision.source))
    return MarkerArray(markers=markers)


def recovery_markers(header: Header, action: RecoveryAction, odom_from_grid: np.ndarray,
                     robot_odom_m: np.ndarray, yaw_odom_rad: float | None) -> MarkerArray:
    """``/gaze/candidates`` of a recovery decision: a DELETEALL, the best-ranked blocking cells (namespace
    ``gaze_recovery``; the chosen one 0.3 m green, the others 0.15 m: red out of the neck's reach, grey
    already looked at, else orange), then the target (``gaze_target``, cyan, text ``recovery``) or, for a
    turn, an arrow (``gaze_turn``, magenta, 1 m) from ``robot_odom_m`` (3,) along ``yaw_odom_rad``."""
    markers = [Marker(header=header, action=Marker.DELETEALL)]
    shown = action.cells[:MAX_RECOVERY_MARKERS]
    if shown:
        odom_points = transform_points(odom_from_grid, np.asarray([c.point_m for c in shown], dtype=float))
    for i, cell in enumerate(shown):
        if i == action.chosen:
            color = ColorRGBA(r=0.1, g=0.9, b=0.1, a=1.0)
        elif not cell.reachable:
            color = ColorRGBA(r=0.9, g=0.1, b=0.1, a=0.8)
        elif cell.looked:
            color = ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.7)
        else:
            color = ColorRGBA(r=1.0, g=0.55, b=0.0, a=0.9)
        text = f"H={cell.column_bits:.2f} bit{' occupied' if cell.occupied else ''}"
        markers.append(sphere_marker(header, "gaze_recovery", i, odom_points[i], 0.3 if i == action.chosen
                                     else 0.15, color, text))
    if action.point_m is not None:
        point = transform_points(odom_from_grid, np.asarray([action.point_m], dtype=float))[0]
        markers.append(sphere_marker(header, "gaze_target", 0, point, 0.2, ColorRGBA(r=0.0, g=1.0, b=1.0, a=1.0),
                                     f"recovery ({action.kind})"))
    elif yaw_odom_rad is not None:
        arrow = Marker(header=header, ns="gaze_turn", id=0, type=Marker.ARROW, action=Marker.ADD,
                       color=ColorRGBA(r=1.0, g=0.0, b=1.0, a=1.0), text="turn request")
        start = Point(x=float(robot_odom_m[0]), y=float(robot_odom_m[1]), z=0.1)
        end = Point(x=start.x + math.cos(yaw_odom_rad), y=start.y + math.sin(yaw_odom_rad), z=0.1)
        arrow.points = [start, end]
        arrow.pose.orientation.w = 1.0
        arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.05, 0.1, 0.1
        markers.append(arrow)
    return MarkerArray(markers=markers)


def turn_request_msg(header: Header, robot_odom_m: np.ndarray, yaw_odom_rad: float) -> PoseStamped:
    """``/gaze/turn_request``: the robot's position (x, y; z = 0) and the base yaw [rad] to turn to in
    place, as a PoseStamped in ``header.frame_id`` (odom), stamped with the iteration's map stamp."""
    msg = PoseStamped(header=header)
    msg.pose.position.x, msg.pose.position.y = float(robot_odom_m[0]), float(robot_odom_m[1])
    msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw_odom_rad / 2.0), math.cos(yaw_odom_rad / 2.0)
    return msg


def recovery_messages(header: Header, action: RecoveryAction, odom_from_grid: np.ndarray,
                      grid_from_base: np.ndarray) -> tuple[MarkerArray, PointStamped | None, PoseStamped | None]:
    """The messages of a recovery decision (grid frame) in ``header.frame_id`` (odom): its
    :func:`recovery_markers`, and either the ``/gaze/target`` (look, goal) or the ``/gaze/turn_request``
    (turn; yaw wrapped to (-pi, pi], robot position from ``grid_from_base``)."""
    robot = (odom_from_grid @ grid_from_base)[:3, 3]
    yaw = None
    if action.yaw_rad is not None:
        yaw = action.yaw_rad + yaw_of(odom_from_grid[:3, :3])
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    markers = recovery_markers(header, action, odom_from_grid, robot, yaw)
    if yaw is not None:
        return markers, None, turn_request_msg(header, robot, yaw)
    return markers, target_msg(header, odom_from_grid, action.point_m), None


__all__ = ["MAX_RECOVERY_MARKERS", "StampedPath", "candidate_markers", "entropy_grid_from_msg", "info_gain_markers",
           "recovery_markers",
           "recovery_messages", "sphere_marker", "target_msg", "timed_path_from_arrays", "turn_request_msg"]
