"""gaze_node's helpers (no node state): the iteration record, the decision of each strategy, its markers.

:func:`decide` dispatches on the strategy. For ``info_gain`` (:func:`decide_info_gain`,
:class:`gaze_nav.core.info_gain.InfoGainSelector`) it scores a pan x tilt lattice, the window maxima and
the current neck pose (read off the ``base_frame`` and ``head_frame`` poses) from the iteration's grid and
the path in the grid frame, and returns the :class:`~gaze_nav.core.gaze.GazeDecision` the node publishes
and the :class:`~gaze_nav.core.info_gain.InfoGainDecision` it draws on ``/gaze/candidates``
(:func:`decision_markers`: visualization_msgs/MarkerArray, which RViz shows; every scored view a sphere at
its gaze point, coloured by score, with its kind, pan, tilt, gain, cost and score in the marker text:
:func:`gaze_nav.ros.gaze_messages.info_gain_markers`; the other strategies' window maxima:
:func:`gaze_nav.ros.gaze_messages.candidate_markers`).

The node also reports per evaluation the swept-footprint path entropy
(:func:`gaze_nav.core.info_gain.swept_path_entropy_bits`, ``footprint_m`` wide; ``/diagnostics``
``swept_path_entropy_bits`` and ``GazeNode.last_swept_entropy_bits``) and per decision its wall time
(``/diagnostics`` timing ``decide``, ``GazeNode.last_decision_time_s`` [s]).

:func:`held_xy` gives the recovery the path the planner's known-space gate holds (``/planner/held_path``), so
it looks where the robot is about to step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from gaze_nav.core.gaze import EntropyGrid, GazeDecision, GazeSelector, TimedPath
from gaze_nav.core.info_gain import InfoGainDecision, InfoGainSelector, neck_angles_of_camera
from gaze_nav.geometry import invert, transform_points, yaw_of
from gaze_nav.ros.gaze_messages import StampedPath, candidate_markers, info_gain_markers


@dataclass(frozen=True, eq=False)
class Iteration:
    """One accepted voxels message: its 1-based iteration number, stamp [ns], frame and grid."""

    index: int
    stamp_ns: int
    frame_id: str
    grid: EntropyGrid


def decide_info_gain(info: InfoGainSelector, gaze: GazeSelector, grid: EntropyGrid, path: TimedPath | None,
                     goal_xy: np.ndarray | None, grid_from_base: np.ndarray, grid_from_camera: np.ndarray,
                     elapsed_s: float) -> tuple[GazeDecision | None, InfoGainDecision | None, str]:
    """One ``info_gain`` decision in the grid frame: ``(decision, scored views, why)``.

    Without a path crossing the grid, or without the cells' probabilities (``why`` = ``no_path``,
    ``no_probability``), no view is scored and the decision is the goal fallback of ``gaze`` (None:
    nothing to gaze at); likewise when the best view's expected gain is below the minimum (``why`` =
    ``known``). ``elapsed_s``: the path's age at the map's stamp [s]. The neck's pose is read off the
    camera pose (``grid_from_camera``, the left optical frame)."""
    if path is None or len(path) == 0:
        return gaze.decide(grid, path, goal_xy), None, "no_path"
    if grid.probability is None:
        return gaze.decide(grid, path, goal_xy), None, "no_probability"
    windows = gaze.candidates(grid, path)
    neck = neck_angles_of_camera(invert(grid_from_base) @ grid_from_camera)
    scored = info.decide(grid, path, grid_from_base, neck, windows, elapsed_s)
    if scored.chosen is None:
        return gaze.decide(grid, path, goal_xy), scored, "known"
    return GazeDecision(scored.point_m_chosen, "info_gain", tuple(windows), None), scored, "scored"


def decide(gaze: GazeSelector, info: InfoGainSelector, grid: EntropyGrid, path: TimedPath | None,
           goal_xy: np.ndarray | None, grid_from_base: np.ndarray | None, grid_from_camera: np.ndarray | None,
           path_age_s: float) -> tuple[GazeDecision | None, InfoGainDecision | None, str]:
    """The decision of ``gaze``'s strategy (grid frame): ``(decision, scored views, what)``; ``what`` is the
    strategy, for ``info_gain`` with the outcome of :func:`decide_info_gain` (``info_gain.scored``, ...),
    whose scored views are returned too (else None). ``random`` and ``info_gain`` need the base and camera
    poses in the grid frame."""
    strategy = gaze.config.strategy
    if strategy == "info_gain":
        decision, scored, why = decide_info_gain(info, gaze, grid, path, goal_xy, grid_from_base, grid_from_camera,
                                                 path_age_s)
        return decision, scored, f"info_gain.{why}"
    if strategy == "random":
        return (gaze.decide(grid, path, goal_xy, grid_from_camera[:3, 3], yaw_of(grid_from_base[:3, :3])), None,
                strategy)
    return gaze.decide(grid, path, goal_xy), None, strategy


def decision_markers(header: Header, decision: GazeDecision, scored: InfoGainDecision | None,
                     odom_from_grid: np.ndarray, threshold_bits: float) -> MarkerArray:
    """``/gaze/candidates`` of a decision: the scored views when there are (``info_gain``), else the
    window maxima."""
    if scored is not None:
        return info_gain_markers(header, scored, decision, odom_from_grid)
    return candidate_markers(header, decision, odom_from_grid, threshold_bits)


def held_xy(held: StampedPath | None, path: StampedPath | None, grid_from_odom: np.ndarray, odom: str
            ) -> np.ndarray | None:
    """The held path's points (N, 2) [m] in the grid frame when it belongs to the current (empty) ``path``: the
    same plan stamp, poses in ``odom``; else None."""
    if held is None or path is None or not len(held.points_m) or held.frame_id != odom or (
            held.plan_stamp_ns != path.plan_stamp_ns):
        return None
    return transform_points(grid_from_odom, held.points_m)[:, :2]


__all__ = ["Iteration", "decide", "decide_info_gain", "decision_markers", "held_xy"]
