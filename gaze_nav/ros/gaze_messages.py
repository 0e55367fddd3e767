"""Messages of the gaze loop: timed paths in (``nav_msgs/Path``), gaze candidates out (``MarkerArray``).

:func:`timed_path_from_msg` reads the planner's timed path (``t_i = pose stamp - header stamp``) with
the checks the gaze core needs; :func:`candidate_markers` draws a :class:`~gaze_nav.core.gaze.GazeDecision`
for RViz (the window maxima, the chosen one large and green, the others orange above the threshold and
grey below, plus the target in cyan).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import Point
from nav_msgs.msg import Path
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from gaze_nav.conversions.time import stamp_to_ns
from gaze_nav.core.gaze import GazeDecision, TimedPath
from gaze_nav.geometry import transform_points


@dataclass(frozen=True, eq=False)
class StampedPath:
    """An accepted path: its frame, plan stamp [ns], points (N, 3) [m] in that frame, times [s] from the
    plan stamp."""

    frame_id: str
    plan_stamp_ns: int
    points_m: np.ndarray
    t_s: np.ndarray


def timed_path_from_msg(msg: Path) -> StampedPath:
    """The timed path of a ``nav_msgs/Path``; ``ValueError`` naming the problem (no frame, a pose in another
    frame, non-finite points, stamps that do not strictly increase)."""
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
    return StampedPath(msg.header.frame_id, plan_ns, points_m, t_s)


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


__all__ = ["StampedPath", "candidate_markers", "sphere_marker", "timed_path_from_msg"]
