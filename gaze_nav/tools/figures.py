"""gaze-nav-figures: the paper's figures (Fig. 3, 4, 5, 7 and a Fig. 9-like curve) from a recorded run.

Usage::

    gaze-nav-figures BAG --out DIR [--iteration N] [--frames 5] [--config config/gaze_nav.yaml]

From a rosbag2 bag of the graph (see ``gaze_nav.tools.recording``) it writes, as PNG:

- ``fig3_top_view.png``: left, the top view ``/occupancy/grid`` (black P = 0, white P = 1, grey never
  observed) with the planned trajectory (``/planner/path``, blue), the target (``/goal_pose``, big
  green square), the sensor (left camera, ``/kobian_bridge/transforms``, small green square with its
  view direction) and the uncertainty maxima along the path (``/gaze/candidates`` of that iteration when
  recorded, else recomputed; squares, the chosen one filled); right, ``/occupancy/entropy``
  ``H(X, Y)`` (white = max. uncertainty).
- ``fig4_path_entropy_profile.png``: ``H(c(t))`` along the timed path with the search windows of
  eq. 6 (boxes) and their maxima (red dots), recomputed with :mod:`gaze_nav.core.gaze` from
  ``/occupancy/voxels``.
- ``fig5_column_entropy.png``: ``h(z)`` of the chosen column with its argmax (triangle), plain centre
  of mass (star) and the chosen gaze height (square, :func:`gaze_nav.core.gaze.gaze_height`).
- ``fig7_frames.png``: for several evenly spaced iterations, the left camera image, the occupancy
  map with trajectory and gaze target (``/gaze/target``, cyan) and the uncertainty map.
- ``fig9_path_entropy.png``: ``/gaze/path_entropy`` over the iterations (recorded and recomputed).
- ``fig_neck_motion.png``: the neck's yaw and pitch angle and velocity over the run: as commanded (the
  ``/kobian_bridge/neck_command`` trajectories, each followed from its stamp until the next one starts,
  interpolated as a joint trajectory controller does) and as reported (``/joint_states``), with the
  speed limit; :func:`render_neck_figure` draws it from any bag with those topics (no map needed).

and ``figures.json`` with the numbers behind them. Everything is drawn in the egocentric grid frame
(``gaze_grid``) of the iteration shown; poses in other frames are transformed with the recorded
transforms (``/occupancy_node/transforms``, ``/kobian_bridge/transforms``) at the iteration's stamp.

The iteration of Fig. 3, 4 and 5 is, unless ``--iteration N`` (1-based) is given, the iteration of the first
recorded gaze decision (``/gaze/target`` stamped with it) that has window maxima to show, else of the first
decision, or ``first_gaze_update`` without one.
The gaze parameters are gaze_node's: its declared defaults, then ``--config`` (the ``/**`` and
``gaze_node`` blocks of a parameters YAML), then the command-line flags.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from matplotlib import colormaps
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from gaze_nav.conversions.image import image_to_array
from gaze_nav.conversions.occupancy_grid import GridInfo, grid_to_array, percent_to_probability
from gaze_nav.conversions.pointcloud import read_fields
from gaze_nav.conversions.time import stamp_to_ns
from gaze_nav.conversions.transforms import pose_to_matrix, transform_to_matrix
from gaze_nav.core.gaze import (
    EntropyGrid,
    EntropyProfile,
    GazeCandidate,
    GazeConfig,
    TimedPath,
    entropy_grid_from_cells,
    entropy_profile,
    gaze_height,
    path_entropy_bits,
    select_candidate,
    window_maxima,
)
from gaze_nav.core.neck_trajectory import hermite
from gaze_nav.ros.gaze_parameters import PARAMETERS as GAZE_PARAMETERS
from gaze_nav.ros.gaze_parameters import config_from_params
from gaze_nav.tools.bag_reader import BagMessage, BagReader
from gaze_nav.transform_history import TransformHistory, TransformLookupError

GRID_TOPIC = "/occupancy/grid"
ENTROPY_TOPIC = "/occupancy/entropy"
VOXELS_TOPIC = "/occupancy/voxels"
PATH_TOPIC = "/planner/path"
GOAL_TOPIC = "/goal_pose"
TARGET_TOPIC = "/gaze/target"
CANDIDATES_TOPIC = "/gaze/candidates"
PATH_ENTROPY_TOPIC = "/gaze/path_entropy"
IMAGE_TOPIC = "/stereo/left/image_rect"
JOINT_TOPIC = "/joint_states"
NECK_COMMAND_TOPIC = "/kobian_bridge/neck_command"
TRANSFORM_TOPICS = ("/occupancy_node/transforms", "/kobian_bridge/transforms")

#: Markers of ``/gaze/candidates`` that are window maxima (gaze_node's namespace).
CANDIDATE_MARKER_NS = "gaze_candidates"

#: How far [s] a camera image's stamp may be from an iteration's stamp and still illustrate it.
IMAGE_MAX_OFFSET_S = 0.5

#: Transform history kept for a whole recording (the nodes keep 10 s; a bag is read at once).
_HISTORY_WINDOW_S = 1.0e7

FILES = {
    "fig3": "fig3_top_view.png",
    "fig4": "fig4_path_entropy_profile.png",
    "fig5": "fig5_column_entropy.png",
    "fig7": "fig7_frames.png",
    "fig9": "fig9_path_entropy.png",
    "neck": "fig_neck_motion.png",
}


# -- the recorded run ------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class MapIteration:
    """One iteration of the run: 1-based ``index`` in stamp order (gaze_node's numbering when it
    received every iteration the recorder did), ``stamp_ns`` (the integrated cloud's stamp),
    ``log_time_ns`` (when it was recorded) and its messages."""

    index: int
    stamp_ns: int
    log_time_ns: int
    grid: Any | None
    entropy: Any | None
    voxels: Any | None


@dataclass(frozen=True, eq=False)
class Run:
    """The parts of a recorded run the figures use (messages time-ordered by log time).

    ``path_entropy``: ``(iteration index, value [bit])`` of each ``/gaze/path_entropy`` message. It has no
    stamp; gaze_node evaluates an iteration once the path planned on it arrives, so it belongs to the
    iteration the last path recorded before it was planned on (else to the last iteration recorded before it).
    """

    iterations: list[MapIteration]
    paths: list[BagMessage]
    goals: list[BagMessage]
    targets: list[BagMessage]
    candidates: dict[int, Any]
    path_entropy: list[tuple[int, float]]
    history: TransformHistory
    rejected_transforms: int


def _by_stamp(messages: Sequence[BagMessage]) -> dict[int, BagMessage]:
    """Header stamp [ns] → the first message with it (latched topics may be recorded twice)."""
    result: dict[int, BagMessage] = {}
    for message in messages:
        result.setdefault(stamp_to_ns(message.msg.header.stamp), message)
    return result


def load_run(reader: BagReader) -> Run:
    """Everything but the camera images, from an open bag.

    Iterations are the distinct stamps of ``/occupancy/voxels`` and ``/occupancy/grid`` in stamp
    order. Raises ``ValueError`` when the bag has no iteration.
    """
    topics = [GRID_TOPIC, ENTROPY_TOPIC, VOXELS_TOPIC, PATH_TOPIC, GOAL_TOPIC, TARGET_TOPIC,
              CANDIDATES_TOPIC, PATH_ENTROPY_TOPIC, *TRANSFORM_TOPICS]
    data = reader.read(topics)
    grids, entropies, voxels = (_by_stamp(data[t]) for t in (GRID_TOPIC, ENTROPY_TOPIC, VOXELS_TOPIC))
    stamps = sorted(set(grids) | set(voxels))
    if not stamps:
        raise ValueError(f"{reader.path}: no iteration ({GRID_TOPIC} or {VOXELS_TOPIC}) in the bag")
    iterations = []
    for index, stamp in enumerate(stamps, start=1):
        first = min(m.log_time_ns for m in (grids.get(stamp), voxels.get(stamp)) if m is not None)
        iterations.append(MapIteration(index, stamp, first, *(
            m.msg if m is not None else None
            for m in (grids.get(stamp), entropies.get(stamp), voxels.get(stamp)))))
    history = TransformHistory(window_s=_HISTORY_WINDOW_S)
    rejected = 0
    for message in sorted((m for t in TRANSFORM_TOPICS for m in data[t]),
                          key=lambda m: stamp_to_ns(m.msg.header.stamp)):
        transform = message.msg
        try:
            history.add(transform.header.frame_id, transform.child_frame_id,
                        stamp_to_ns(transform.header.stamp), transform_to_matrix(transform))
        except ValueError:
            rejected += 1
    candidates: dict[int, Any] = {}  # a MarkerArray has no header: its markers carry the iteration's stamp
    for message in data[CANDIDATES_TOPIC]:
        if message.msg.markers:
            candidates.setdefault(stamp_to_ns(message.msg.markers[0].header.stamp), message.msg)
    return Run(
        iterations=iterations,
        paths=data[PATH_TOPIC],
        goals=data[GOAL_TOPIC],
        targets=data[TARGET_TOPIC],
        candidates=candidates,
        path_entropy=[(_iteration_of_evaluation(iterations, data[PATH_TOPIC], m.log_time_ns), float(m.msg.data))
                      for m in data[PATH_ENTROPY_TOPIC]],
        history=history,
        rejected_transforms=rejected,
    )


def _iteration_of_evaluation(iterations: Sequence[MapIteration], paths: Sequence[BagMessage], log_time_ns: int) -> int:
    """The iteration a gaze_node output recorded at ``log_time_ns`` was computed on: the one the last
    path recorded before it was planned on, else the last iteration recorded before it (1 before all)."""
    index_of = {u.stamp_ns: u.index for u in iterations}
    planned = [m for m in paths if m.log_time_ns <= log_time_ns]
    if planned and stamp_to_ns(planned[-1].msg.header.stamp) in index_of:
        return index_of[stamp_to_ns(planned[-1].msg.header.stamp)]
    before = [u.index for u in iterations if u.log_time_ns <= log_time_ns]
    return max(before) if before else 1


def _first_shown_decision(run: Run, decided: list[int], config: Any, odom_frame: str, head_frame: str
                          ) -> tuple[int | None, Any, Any]:
    """The first gaze decision whose iteration has window maxima to show (a path and its profile), with its
    frame and analysis; ``(None, None, None)`` when no decision has any (e.g. each fell back to the goal)."""
    for index in decided:
        frame = build_frame(run, run.iterations[index - 1], odom_frame, head_frame)
        analysis = analyse(frame, config)
        if analysis.maxima:
            return index, frame, analysis
    return None, None, None


def decision_iterations(run: Run) -> list[int]:
    """Indices of the iterations a ``/gaze/target`` was decided on (stamped with the iteration)."""
    target_stamps = {stamp_to_ns(m.msg.header.stamp) for m in run.targets}
    return [u.index for u in run.iterations if u.stamp_ns in target_stamps]


# -- one iteration in its grid frame --------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Frame:
    """One iteration, everything in its grid frame ``frame_id`` [m].

    ``occupancy`` / ``entropy``: ``(values, GridInfo)`` of the top-view grids (probability with NaN
    for never observed; entropy as the fraction of the column maximum = mean bit per cell), or None.
    ``path``: the timed path planned on this iteration (or the latest before it); ``goal_xy``,
    ``sensor_xy``, ``sensor_dir`` (unit view direction of the camera's optical axis on the floor),
    ``target_xyz`` (the gaze target in force at this iteration): None when unknown.
    ``recorded_maxima``: the window maxima of ``/gaze/candidates`` at this iteration (N, 3), if recorded.
    ``problems``: why a recorded part was left out (a malformed message is not fatal).
    """

    iteration: MapIteration
    frame_id: str
    occupancy: tuple[np.ndarray, GridInfo] | None
    entropy: tuple[np.ndarray, GridInfo] | None
    grid: EntropyGrid | None
    path: TimedPath | None
    goal_xy: np.ndarray | None
    sensor_xy: np.ndarray | None
    sensor_dir: np.ndarray | None
    target_xyz: np.ndarray | None
    recorded_maxima: np.ndarray | None
    problems: tuple[str, ...] = ()


def _latest_before(messages: Sequence[BagMessage], log_time_ns: int) -> BagMessage | None:
    """The last message recorded at or before ``log_time_ns``, else the first one (latched data)."""
    before = [m for m in messages if m.log_time_ns <= log_time_ns]
    if before:
        return before[-1]
    return messages[0] if messages else None


def _path_for(run: Run, iteration: MapIteration) -> BagMessage | None:
    """The path planned on ``iteration`` (header stamp = iteration stamp; the last such), else the latest
    one planned on an earlier iteration."""
    same = [m for m in run.paths if stamp_to_ns(m.msg.header.stamp) == iteration.stamp_ns]
    if same:
        return same[-1]
    earlier = [m for m in run.paths if stamp_to_ns(m.msg.header.stamp) < iteration.stamp_ns]
    return max(earlier, key=lambda m: (stamp_to_ns(m.msg.header.stamp), m.log_time_ns)) if earlier else None


def _lookup(run: Run, target: str, source: str, stamp_ns: int) -> np.ndarray | None:
    try:
        return run.history.lookup(target, source, stamp_ns)
    except TransformLookupError:
        return None


def _to_frame(transform: np.ndarray | None, points: np.ndarray) -> np.ndarray | None:
    if transform is None:
        return None
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    return points @ transform[:3, :3].T + transform[:3, 3]


def _top_view(msg: Any | None, as_probability: bool) -> tuple[np.ndarray, GridInfo] | None:
    """A top-view grid as floats in [0, 1] (percent / 100; NaN for -1 = never observed)."""
    if msg is None:
        return None
    values, info = grid_to_array(msg)
    return (percent_to_probability(values) if as_probability else
            np.where(values >= 0, values / 100.0, np.nan)), info


def build_frame(run: Run, iteration: MapIteration, odom_frame: str = "odom",
                head_frame: str = "camera_left_optical_frame") -> Frame:
    """The :class:`Frame` of ``iteration`` (see there); transforms missing from the bag give None parts."""
    stamp = iteration.stamp_ns
    first = next(m for m in (iteration.grid, iteration.voxels, iteration.entropy) if m is not None)
    frame_id = first.header.frame_id
    problems = []
    grid = None
    if iteration.voxels is not None:
        try:
            fields = read_fields(iteration.voxels, ("x", "y", "z", "entropy"))
            grid = entropy_grid_from_cells(fields["x"], fields["y"], fields["z"], fields["entropy"])
        except ValueError as error:
            problems.append(f"iteration {iteration.index}: {VOXELS_TOPIC} left out: {error}")

    path = None
    path_msg = _path_for(run, iteration)
    if path_msg is not None:
        msg = path_msg.msg
        plan_ns = stamp_to_ns(msg.header.stamp)
        points = np.array([(p.pose.position.x, p.pose.position.y, p.pose.position.z) for p in msg.poses],
                          dtype=float).reshape(-1, 3)
        xyz = _to_frame(_lookup(run, frame_id, msg.header.frame_id, stamp), points) if len(points) else points
        if xyz is not None:
            times = np.array([(stamp_to_ns(p.header.stamp) - plan_ns) * 1e-9 for p in msg.poses])
            try:
                path = TimedPath(xyz[:, :2], times)
            except ValueError as error:
                problems.append(f"iteration {iteration.index}: {PATH_TOPIC} left out: {error}")

    goal_xy = None
    goal_msg = _latest_before(run.goals, iteration.log_time_ns)
    if goal_msg is not None:
        goal = pose_to_matrix(goal_msg.msg.pose)[:3, 3]
        goal_frame = goal_msg.msg.header.frame_id or odom_frame
        xyz = _to_frame(_lookup(run, frame_id, goal_frame, stamp), goal)
        goal_xy = None if xyz is None else xyz[0, :2]

    sensor_xy = sensor_dir = None
    camera = _lookup(run, frame_id, head_frame, stamp)
    if camera is not None:
        sensor_xy = camera[:2, 3].copy()
        axis = camera[:2, 2]  # the optical z axis, projected on the floor
        norm = float(np.hypot(*axis))
        sensor_dir = axis / norm if norm > 1e-6 else None

    target_xyz = None
    targets = [m for m in run.targets if stamp_to_ns(m.msg.header.stamp) <= stamp]
    if targets:
        target = max(targets, key=lambda m: stamp_to_ns(m.msg.header.stamp)).msg
        p = target.point
        xyz = _to_frame(_lookup(run, frame_id, target.header.frame_id or odom_frame, stamp), [p.x, p.y, p.z])
        target_xyz = None if xyz is None else xyz[0]

    recorded = None
    markers = run.candidates.get(stamp)
    if markers is not None:
        points_by_frame: dict[str, list[tuple[float, float, float]]] = {}
        for marker in markers.markers:
            if marker.ns == CANDIDATE_MARKER_NS and marker.action == marker.ADD:
                p = marker.pose.position
                points_by_frame.setdefault(marker.header.frame_id or odom_frame, []).append((p.x, p.y, p.z))
        parts = [_to_frame(_lookup(run, frame_id, f, stamp), pts) for f, pts in points_by_frame.items()]
        if parts and all(p is not None for p in parts):
            recorded = np.concatenate(parts)

    layers = []
    top_views = ((GRID_TOPIC, iteration.grid, True), (ENTROPY_TOPIC, iteration.entropy, False))
    for topic, msg, as_probability in top_views:
        try:
            layers.append(_top_view(msg, as_probability))
        except ValueError as error:
            layers.append(None)
            problems.append(f"iteration {iteration.index}: {topic} left out: {error}")
    return Frame(iteration, frame_id, layers[0], layers[1], grid, path, goal_xy, sensor_xy, sensor_dir,
                 target_xyz, recorded, tuple(problems))


# -- the numbers of Fig. 4 and 5 --------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class GazeAnalysis:
    """Fig. 4 and 5 of one frame: the profile ``H(c(t))``, the window maxima, the chosen one, and the
    column of Fig. 5 (the chosen maximum; without one, the largest) with its three heights [m]."""

    profile: EntropyProfile | None
    maxima: list[GazeCandidate]
    chosen: int | None
    column: tuple[int, int] | None
    column_h_bits: np.ndarray | None
    argmax_z_m: float | None
    centre_of_mass_z_m: float | None
    gaze_height_m: float | None


def analyse(frame: Frame, config: GazeConfig) -> GazeAnalysis:
    """Recompute the gaze core's view of ``frame`` (eq. 6 maxima, selection, Fig. 5 heights)."""
    if frame.grid is None or frame.path is None or len(frame.path) == 0:
        return GazeAnalysis(None, [], None, None, None, None, None, None)
    grid = frame.grid
    profile = entropy_profile(grid, frame.path)
    maxima = window_maxima(grid, profile, config.window_start_s, config.window_s, config.region_level,
                           config.target_height_m)
    chosen = select_candidate(maxima, config.uncertainty_threshold_bits)
    if not maxima:
        return GazeAnalysis(profile, maxima, chosen, None, None, None, None, None)
    shown = chosen if chosen is not None else int(np.argmax([c.column_bits for c in maxima]))
    ix, iy = maxima[shown].column
    h = grid.h_bits[iy, ix].copy()
    z = grid.z_centres_m
    total = float(h.sum())
    com = float((h * z).sum() / total) if total > 0.0 else None
    height = gaze_height(h, z, config.region_level, config.target_height_m)
    return GazeAnalysis(profile, maxima, chosen, (ix, iy), h, float(z[int(np.argmax(h))]), com, height)


# -- drawing -----------------------------------------------------------------------------------------
def _cell_corners(info: GridInfo) -> tuple[np.ndarray, np.ndarray]:
    """Cell corner coordinates (height+1, width+1) [m] of a top-view grid in its frame."""
    ix, iy = np.meshgrid(np.arange(info.width + 1), np.arange(info.height + 1))
    local = np.stack([ix * info.resolution_m, iy * info.resolution_m], axis=-1)
    xy = local @ info.origin[:2, :2].T + info.origin[:2, 3]
    return xy[..., 0], xy[..., 1]


def _draw_map(fig: Figure, ax: Any, layer: tuple[np.ndarray, GridInfo] | None, label: str,
              colorbar: bool = True) -> None:
    """A top-view map (gray: black 0, white 1; NaN grey) with equal axes in the grid frame."""
    if layer is None:
        ax.text(0.5, 0.5, "not recorded", ha="center", va="center", transform=ax.transAxes)
        return
    values, info = layer
    x, y = _cell_corners(info)
    cmap = _gray_with_unknown()
    mesh = ax.pcolormesh(x, y, np.ma.masked_invalid(values), cmap=cmap, vmin=0.0, vmax=1.0, shading="flat")
    ax.set_aspect("equal")
    ax.set_xlim(float(x.min()), float(x.max()))
    ax.set_ylim(float(y.min()), float(y.max()))
    if colorbar:
        fig.colorbar(mesh, ax=ax, fraction=0.046, pad=0.03, label=label)


def _gray_with_unknown() -> Any:
    return colormaps["gray"].with_extremes(bad="0.55")


def _draw_path(ax: Any, frame: Frame, **style: Any) -> None:
    if frame.path is not None and len(frame.path) > 0:
        xy = frame.path.xy_m
        ax.plot(xy[:, 0], xy[:, 1], color=style.pop("color", "tab:blue"), lw=style.pop("lw", 2.0),
                label=style.pop("label", "trajectory"), **style)


def _label_axes(ax: Any, frame_id: str) -> None:
    ax.set_xlabel(f"x [m] ({frame_id})")
    ax.set_ylabel(f"y [m] ({frame_id})")


def _stamp_s(iteration: MapIteration) -> float:
    return iteration.stamp_ns * 1e-9


def draw_fig3(frame: Frame, analysis: GazeAnalysis, path: Path) -> dict[str, Any]:
    """Fig. 3: top view with trajectory, target, sensor and uncertainty maxima; entropy map beside it."""
    fig = Figure(figsize=(12.5, 5.6), layout="constrained")
    left, right = fig.subplots(1, 2)
    _draw_map(fig, left, frame.occupancy, "occupancy P (max over z); grey: never observed")
    _draw_path(left, frame)
    if frame.recorded_maxima is not None:
        maxima_xy, source = frame.recorded_maxima[:, :2], "recorded /gaze/candidates"
    else:
        maxima_xy = np.array([c.point_m[:2] for c in analysis.maxima]).reshape(-1, 2)
        source = "recomputed"
    if len(maxima_xy):
        left.scatter(maxima_xy[:, 0], maxima_xy[:, 1], marker="s", s=70, facecolors="none", zorder=4,
                     edgecolors="tab:orange", linewidths=2.0, label=f"uncertainty maxima ({source})")
    if analysis.chosen is not None:
        cx, cy, _ = analysis.maxima[analysis.chosen].point_m
        left.scatter([cx], [cy], marker="s", s=70, color="tab:orange", edgecolors="k", zorder=5,
                     label="chosen maximum")
    if frame.goal_xy is not None:
        left.scatter(*frame.goal_xy, marker="s", s=220, color="limegreen", edgecolors="k", zorder=5,
                     label="target")
    if frame.sensor_xy is not None:
        left.scatter(*frame.sensor_xy, marker="s", s=60, color="limegreen", edgecolors="k", zorder=6,
                     label="sensor")
        if frame.sensor_dir is not None:
            left.annotate("", xy=frame.sensor_xy + 0.6 * frame.sensor_dir, xytext=frame.sensor_xy,
                          arrowprops={"arrowstyle": "->", "color": "limegreen", "lw": 2.0}, zorder=6)
    _label_axes(left, frame.frame_id)
    left.set_title("Fig. 3 (left): top view of the occupancy grid")
    left.legend(loc="lower left", fontsize=8, framealpha=0.85)
    _draw_map(fig, right, frame.entropy, "H(X, Y) / n_z [bit per cell]")
    _draw_path(right, frame, color="tab:blue", lw=1.0, alpha=0.6)
    _label_axes(right, frame.frame_id)
    right.set_title("Fig. 3 (right): map uncertainty H(X, Y) (white = max.)")
    fig.suptitle(f"Iteration {frame.iteration.index} (stamp {_stamp_s(frame.iteration):.2f} s)")
    fig.savefig(path, dpi=110)
    return {
        "maxima_source": source,
        "maxima_xy_m": maxima_xy.tolist(),
        "goal_xy_m": None if frame.goal_xy is None else frame.goal_xy.tolist(),
        "sensor_xy_m": None if frame.sensor_xy is None else frame.sensor_xy.tolist(),
    }


def _no_data(ax: Any, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes)


def draw_fig4(frame: Frame, analysis: GazeAnalysis, config: GazeConfig, path: Path) -> None:
    """Fig. 4: H(c(t)) along the path, the windows of eq. 6 as boxes and their maxima as red dots."""
    fig = Figure(figsize=(11.0, 4.6), layout="constrained")
    ax = fig.subplots()
    profile = analysis.profile
    if profile is None or profile.t_s.size == 0:
        _no_data(ax, "no path or no voxels recorded for this iteration")
    else:
        t_end = float(profile.t_s.max())
        ax.axvspan(0.0, min(config.window_start_s, t_end), color="0.85", zorder=0)
        start, width = config.window_start_s, config.window_s
        count = max(0, math.ceil((t_end - start) / width)) if t_end > start else 0
        for w in range(count):
            ax.axvspan(start + w * width, start + (w + 1) * width, alpha=0.12, edgecolor="tab:blue", lw=1.0,
                       facecolor="tab:blue" if w % 2 else "tab:cyan", zorder=0)
            ax.text(start + (w + 0.5) * width, 0.02, f"window {w}", ha="center", va="bottom", fontsize=8,
                    color="tab:blue", transform=ax.get_xaxis_transform())
        # one sample per piece of path inside one column: H(c(t)) is constant between cell boundaries
        ax.plot(profile.t_s, profile.column_bits, "-", drawstyle="steps-mid", color="0.2", lw=1.2,
                label="H(c(t))")
        ax.plot(profile.t_s, profile.column_bits, ".", color="0.2", ms=4)
        if analysis.maxima:
            ax.plot([c.t_s for c in analysis.maxima], [c.column_bits for c in analysis.maxima], "o",
                    color="red", ms=8, label="window maxima t*(w)", zorder=4)
        if analysis.chosen is not None:
            c = analysis.maxima[analysis.chosen]
            ax.plot([c.t_s], [c.column_bits], "o", ms=15, mfc="none", mec="red", mew=2.0,
                    label="chosen (first above TH)", zorder=5)
        ax.axhline(config.uncertainty_threshold_bits, color="tab:orange", ls="--", lw=1.2,
                   label=f"TH_uncertain = {config.uncertainty_threshold_bits:g} bit")
        handles, _ = ax.get_legend_handles_labels()
        handles.append(Patch(facecolor="0.85", label=f"first {config.window_start_s:g} s (not searched)"))
        handles.append(Patch(facecolor="tab:cyan", alpha=0.3, edgecolor="tab:blue",
                             label=f"windows d = {config.window_s:g} s"))
        ax.legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        ax.set_xlim(0.0, t_end * 1.02 + 1e-9)
        n_z = frame.grid.shape[2] if frame.grid is not None else None
        if n_z:
            ax.set_ylim(0.0, n_z * 1.05)
    ax.set_xlabel("t along the planned path [s]")
    ax.set_ylabel("H(c(t)) = sum_z h [bit]")
    ax.set_title(f"Fig. 4: uncertainty along the trajectory (iteration {frame.iteration.index})")
    fig.savefig(path, dpi=110)


def draw_fig5(frame: Frame, analysis: GazeAnalysis, config: GazeConfig, path: Path) -> None:
    """Fig. 5: h(z) of the chosen column; argmax (triangle), centre of mass (star), our choice (square)."""
    fig = Figure(figsize=(6.0, 5.0), layout="constrained")
    ax = fig.subplots()
    h = analysis.column_h_bits
    if h is None or frame.grid is None:
        _no_data(ax, "no window maximum on this iteration")
    else:
        z = frame.grid.z_centres_m
        ax.plot(h, z, "-o", color="0.2", label="h(z)")
        level = config.region_level * float(h.max())
        ax.axvline(level, color="0.5", ls=":", label=f"region level {config.region_level:g} max h")

        def h_at(height: float) -> float:
            return float(np.interp(height, z, h))

        ax.plot([float(h.max())], [analysis.argmax_z_m], "^", ms=13, color="tab:red",
                label=f"argmax h: z = {analysis.argmax_z_m:.2f} m")
        if analysis.centre_of_mass_z_m is not None:
            ax.plot([h_at(analysis.centre_of_mass_z_m)], [analysis.centre_of_mass_z_m], "*", ms=16, zorder=4,
                    color="tab:purple", label=f"centre of mass: z = {analysis.centre_of_mass_z_m:.2f} m")
        ax.plot([h_at(analysis.gaze_height_m)], [analysis.gaze_height_m], "s", ms=14, mfc="none", mew=2.5,
                mec="tab:green", label=f"chosen gaze height: z = {analysis.gaze_height_m:.2f} m", zorder=3)
        ax.set_xlim(0.0, 1.05)
        step = float(z[1] - z[0]) if z.size > 1 else 0.3
        ax.set_ylim(float(z.min()) - step / 2, float(z.max()) + step / 2)
        ax.legend(fontsize=8, loc="best")
        ix, iy = analysis.column
        which = "chosen" if analysis.chosen is not None else "largest (none above TH)"
        ax.set_title(f"Fig. 5: h(z) of the {which} column ({ix}, {iy}), iteration {frame.iteration.index}",
                     fontsize=10)
    ax.set_xlabel("h(z) [bit]")
    ax.set_ylabel("z [m]")
    if h is None:
        ax.set_title("Fig. 5: h(z) of the chosen column")
    fig.savefig(path, dpi=110)


def _image_rgb(msg: Any) -> np.ndarray:
    array = image_to_array(msg)
    return array[..., ::-1] if msg.encoding == "bgr8" else array


def draw_fig7(frames: Sequence[Frame], images: Sequence[Any | None], path: Path) -> None:
    """Fig. 7: per frame (columns) the left image, the occupancy map with trajectory and gaze target,
    and the uncertainty map."""
    count = len(frames)
    fig = Figure(figsize=(3.2 * count + 1.4, 9.4), layout="constrained")
    axes = np.asarray(fig.subplots(3, count, squeeze=False))
    for column, (frame, image) in enumerate(zip(frames, images)):
        top, middle, bottom = axes[:, column]
        if image is None:
            _no_data(top, "no image")
            top.set_axis_off()
        else:
            array = _image_rgb(image)
            top.imshow(array, cmap="gray" if array.ndim == 2 else None, vmin=0,
                       vmax=255 if array.dtype == np.uint8 else None)
            top.set_xticks([])
            top.set_yticks([])
        top.set_title(f"iteration {frame.iteration.index}\nt = {_stamp_s(frame.iteration):.2f} s", fontsize=9)
        last = column == count - 1
        _draw_map(fig, middle, frame.occupancy, "occupancy P", colorbar=last)
        _draw_path(middle, frame, lw=1.5)
        if frame.target_xyz is not None:
            middle.scatter(*frame.target_xyz[:2], s=60, color="cyan", edgecolors="k", zorder=5,
                           label="gaze target")
        if frame.sensor_xy is not None:
            middle.scatter(*frame.sensor_xy, marker="s", s=30, color="limegreen", edgecolors="k", zorder=5,
                           label="sensor")
        _draw_map(fig, bottom, frame.entropy, "H(X, Y) / n_z [bit/cell]", colorbar=last)
        for ax in (middle, bottom):
            ax.tick_params(labelsize=7)
            ax.set_xlabel("x [m]", fontsize=8)
        if column == 0:
            top.set_ylabel("left camera image")
            middle.set_ylabel("occupancy, trajectory (blue),\ngaze target (cyan)   y [m]", fontsize=9)
            bottom.set_ylabel("uncertainty H(X, Y)\n(white = max.)   y [m]", fontsize=9)
    fig.suptitle("Fig. 7: camera image, map occupancy with trajectory and gaze target, map uncertainty")
    fig.savefig(path, dpi=90)


def draw_fig9(run: Run, recomputed: Sequence[tuple[int, float]], config_values: dict[str, Any],
              path: Path) -> None:
    """Fig. 9-like: mean cell entropy along the planned path over the iterations, with the gaze
    decisions (the recorded ones, else gaze_node's schedule)."""
    fig = Figure(figsize=(8.0, 4.4), layout="constrained")
    ax = fig.subplots()
    peak = 0.0
    for series, style, label in ((run.path_entropy, {"marker": "o", "ls": "-", "color": "tab:blue"},
                                  "/gaze/path_entropy (recorded)"),
                                 (recomputed, {"marker": "x", "ls": "--", "color": "tab:red", "ms": 8},
                                  "recomputed from voxels and path")):
        if series:
            iterations, values = zip(*series)
            ax.plot(iterations, values, label=label, **style)
            peak = max(peak, *values)
    if not run.path_entropy and not recomputed:
        _no_data(ax, "no path entropy recorded")
    decided = decision_iterations(run)
    if decided:
        label = "gaze decision (recorded /gaze/target)"
    else:
        first, period = int(config_values["first_gaze_update"]), int(config_values["gaze_period"])
        decided, label = list(range(first, len(run.iterations) + 1, period)), "gaze decision (schedule)"
    for k, t in enumerate(decided):
        ax.axvline(t, color="0.6", ls=":", label=label if k == 0 else None)
    ax.set_xlabel("iteration t")
    ax.set_ylabel("mean cell entropy along the path [bit]")
    ax.set_xlim(0.5, len(run.iterations) + 0.5)
    ax.set_ylim(0.0, max(1.0, 1.05 * peak))
    ax.legend(fontsize=8)
    ax.set_title("Fig. 9 (this run): average entropy of the cells along the planned path")
    fig.savefig(path, dpi=110)


# -- neck motion -----------------------------------------------------------------------------------------
def neck_motion(commands: Sequence[Any], joint_states: Sequence[Any], step_s: float = 0.005) -> dict[str, Any]:
    """The commanded neck motion (``JointTrajectory`` messages, each followed from its ``header.stamp``
    until the next one's, cubic Hermite between its points) sampled every ``step_s`` [s] and at every
    point, and the reported one (``JointState``: the command's joint names, else the first two).

    Returns arrays (``command_t_s`` (M,), ``command_deg``, ``command_dps`` (M, 2), ``joint_t_s`` (K,),
    ``joint_deg``, ``joint_dps`` (K, 2); times from the first stamp) and numbers: ``commands``,
    ``max_command_dps``, ``max_command_dps2`` (largest |acceleration|), ``max_velocity_jump_dps`` (between
    a trajectory's start and its predecessor at that time), ``max_joint_dps`` (reported).
    """
    names = list(commands[0].joint_names) if commands else ["neck_yaw", "neck_pitch"]
    trajectories = []
    for msg in commands:
        times = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in msg.points])
        positions = np.array([list(p.positions)[:2] for p in msg.points], dtype=float).reshape(-1, 2)
        velocities = np.array([list(p.velocities)[:2] or [0.0, 0.0] for p in msg.points], dtype=float).reshape(-1, 2)
        if times.size and np.all(np.diff(times) > 0):
            trajectories.append((stamp_to_ns(msg.header.stamp), times, positions, velocities))
    stamps = [t[0] for t in trajectories] + [stamp_to_ns(m.header.stamp) for m in joint_states]
    origin = min(stamps) if stamps else 0

    def state(trajectory: Any, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        _, times, positions, velocities = trajectory
        if t_s >= times[-1] or times.size == 1:
            return positions[-1], np.zeros(2), np.zeros(2)
        k = max(int(np.searchsorted(times, t_s, side="right")) - 1, 0)
        return hermite(times[k], positions[k], velocities[k], times[k + 1], positions[k + 1], velocities[k + 1],
                       max(t_s, 0.0))

    t_out, p_out, v_out, a_max, jump = [], [], [], 0.0, 0.0
    for i, trajectory in enumerate(trajectories):
        start = trajectory[0]
        end = trajectories[i + 1][0] if i + 1 < len(trajectories) else start + int(round(trajectory[1][-1] * 1e9))
        if i > 0:
            previous = trajectories[i - 1]
            _, v_before, _ = state(previous, (start - previous[0]) * 1e-9)
            jump = max(jump, float(np.max(np.abs(trajectory[3][0] - v_before))))
        local = np.unique(np.concatenate([np.arange(0.0, (end - start) * 1e-9, step_s),
                                          trajectory[1][trajectory[1] < (end - start) * 1e-9]]))
        for t_s in local:
            position, velocity, acceleration = state(trajectory, float(t_s))
            t_out.append((start - origin) * 1e-9 + float(t_s))
            p_out.append(position)
            v_out.append(velocity)
            a_max = max(a_max, float(np.max(np.abs(acceleration))))
    joint_t, joint_p, joint_v = [], [], []
    for msg in joint_states:
        index = [list(msg.name).index(n) for n in names if n in msg.name]
        if len(index) != 2 or len(msg.position) <= max(index):
            continue
        joint_t.append((stamp_to_ns(msg.header.stamp) - origin) * 1e-9)
        joint_p.append([msg.position[k] for k in index])
        joint_v.append([msg.velocity[k] for k in index] if len(msg.velocity) > max(index) else [math.nan] * 2)
    deg = math.degrees(1.0)
    command_dps = np.array(v_out).reshape(-1, 2) * deg
    joint_dps = np.array(joint_v, dtype=float).reshape(-1, 2) * deg
    return {
        "command_t_s": np.array(t_out), "command_deg": np.array(p_out).reshape(-1, 2) * deg,
        "command_dps": command_dps, "joint_t_s": np.array(joint_t),
        "joint_deg": np.array(joint_p, dtype=float).reshape(-1, 2) * deg, "joint_dps": joint_dps,
        "commands": len(trajectories),
        "max_command_dps": float(np.abs(command_dps).max()) if command_dps.size else None,
        "max_command_dps2": a_max * deg if trajectories else None,
        "max_velocity_jump_dps": jump * deg if len(trajectories) > 1 else None,
        "max_joint_dps": float(np.nanmax(np.abs(joint_dps))) if joint_dps.size else None,
        "joint_names": names,
    }


def draw_neck(motion: dict[str, Any], path: Path, max_speed_dps: float | None = None) -> None:
    """Neck angle (top) and velocity (bottom) over the run, commanded and reported."""
    fig = Figure(figsize=(9.0, 5.6), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    colours = ("tab:blue", "tab:orange")
    for j, name in enumerate(motion["joint_names"]):
        if motion["command_t_s"].size:
            top.plot(motion["command_t_s"], motion["command_deg"][:, j], color=colours[j], lw=1.2,
                     label=f"{name} commanded")
            bottom.plot(motion["command_t_s"], motion["command_dps"][:, j], color=colours[j], lw=1.2,
                        label=f"{name} commanded")
        if motion["joint_t_s"].size:
            top.plot(motion["joint_t_s"], motion["joint_deg"][:, j], ".", color=colours[j], ms=2.5,
                     label=f"{name} /joint_states")
            bottom.plot(motion["joint_t_s"], motion["joint_dps"][:, j], ".", color=colours[j], ms=2.5,
                        label=f"{name} /joint_states")
    if not motion["command_t_s"].size and not motion["joint_t_s"].size:
        _no_data(top, f"no {NECK_COMMAND_TOPIC} or {JOINT_TOPIC} recorded")
    if max_speed_dps:
        for sign in (1.0, -1.0):
            bottom.axhline(sign * max_speed_dps, color="0.5", ls="--", lw=0.8,
                           label="speed limit" if sign > 0 else None)
    top.set_ylabel("angle [deg]")
    bottom.set_ylabel("velocity [deg/s]")
    bottom.set_xlabel("time [s]")
    for axes, columns in ((top, 2), (bottom, 3)):
        if axes.get_legend_handles_labels()[0]:  # nothing recorded: no legend (and no matplotlib warning)
            axes.legend(fontsize=7, ncol=columns)
    numbers = ", ".join(f"{label} {motion[key]:.1f}" for key, label in (
        ("max_command_dps", "max |v| [deg/s]"), ("max_command_dps2", "max |a| [deg/s^2]"),
        ("max_velocity_jump_dps", "max jump [deg/s]")) if motion[key] is not None)
    top.set_title(f"Neck motion: {motion['commands']} trajectories" + (f"; {numbers}" if numbers else ""))
    fig.savefig(path, dpi=110)


def render_neck_figure(bag: str | Path, path: str | Path, max_speed_dps: float | None = 90.0) -> dict[str, Any]:
    """Draw ``fig_neck_motion.png`` (to ``path``) from ``bag``; returns its numbers (see :func:`neck_motion`)."""
    with BagReader(bag) as reader:
        recorded = reader.read([NECK_COMMAND_TOPIC, JOINT_TOPIC])
    motion = neck_motion([m.msg for m in recorded[NECK_COMMAND_TOPIC]], [m.msg for m in recorded[JOINT_TOPIC]])
    draw_neck(motion, Path(path), max_speed_dps)
    return {key: value for key, value in motion.items() if not isinstance(value, np.ndarray)}


# -- the whole thing ------------------------------------------------------------------------------------
def gaze_parameters(config_file: str | Path | None = None, overrides: dict[str, Any] | None = None
                    ) -> dict[str, Any]:
    """gaze_node's parameter values: declared defaults, then ``config_file``'s ``/**`` and
    ``gaze_node`` blocks, then ``overrides`` (None values ignored). Unknown keys are ignored."""
    values = {spec.name: spec.default for spec in GAZE_PARAMETERS}
    if config_file is not None:
        with open(config_file, encoding="utf-8") as stream:
            document = yaml.safe_load(stream) or {}
        for block in ("/**", "gaze_node"):
            params = (document.get(block) or {}).get("ros__parameters") or {}
            values.update({k: v for k, v in params.items() if k in values})
    values.update({k: v for k, v in (overrides or {}).items() if v is not None})
    return values


def _evenly_spaced(count: int, total: int) -> list[int]:
    """``count`` evenly spaced 1-based indices out of ``total`` (first and last included)."""
    if total <= 0:
        return []
    return sorted({int(round(v)) for v in np.linspace(1, total, min(count, total))})


def _candidate_dict(c: GazeCandidate) -> dict[str, Any]:
    return {"window": c.window, "t_s": c.t_s, "column": list(c.column), "column_bits": c.column_bits,
            "point_m": list(c.point_m)}


def render_figures(bag: str | Path, out_dir: str | Path, iteration: int | None = None, frames: int = 5,
                   parameters: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write the figures of the run in ``bag`` to ``out_dir`` and return the numbers behind them.

    ``iteration``: 1-based iteration of Fig. 3, 4, 5 (default: the first gaze decision's);
    ``frames``: how many iterations Fig. 7 shows; ``parameters``: gaze_node parameter values
    (default :func:`gaze_parameters`). Raises ``ValueError`` for a bag without iterations or an
    iteration out of range. The result (also written as ``figures.json``) holds ``iteration``,
    ``stamp_ns``, ``files``, and per figure: ``fig3`` (maxima drawn, goal, sensor), ``fig4``
    (``maxima`` with window, t_s, column, column_bits, point_m; ``chosen``), ``fig5`` (column, h,
    z, argmax / centre of mass / gaze height [m]), ``fig7`` (iterations, image stamps), ``fig9``
    (recorded and recomputed path entropy as ``[iteration, bit]`` pairs), and ``problems`` (recorded
    messages left out as malformed).
    """
    values = parameters if parameters is not None else gaze_parameters()
    config = config_from_params(values)
    odom_frame, head_frame = str(values["odom_frame"]), str(values["head_frame"])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frame = analysis = None
    with BagReader(bag) as reader:
        run = load_run(reader)
        decided = decision_iterations(run)
        if iteration is None:
            iteration, frame, analysis = _first_shown_decision(run, decided, config, odom_frame, head_frame)
            if iteration is None:
                iteration = decided[0] if decided else min(int(values["first_gaze_update"]), len(run.iterations))
        if not 1 <= iteration <= len(run.iterations):
            raise ValueError(f"--iteration {iteration} is out of range: the run has {len(run.iterations)} iterations")
        if frame is None or frame.iteration.index != iteration:
            frame = build_frame(run, run.iterations[iteration - 1], odom_frame, head_frame)
            analysis = analyse(frame, config)
        files = {name: out / filename for name, filename in FILES.items()}
        fig3 = draw_fig3(frame, analysis, files["fig3"])
        draw_fig4(frame, analysis, config, files["fig4"])
        draw_fig5(frame, analysis, config, files["fig5"])

        shown = [build_frame(run, run.iterations[i - 1], odom_frame, head_frame)
                 for i in _evenly_spaced(frames, len(run.iterations))]
        images = reader.nearest_by_header_stamp(IMAGE_TOPIC, [f.iteration.stamp_ns for f in shown],
                                                max_offset_ns=int(IMAGE_MAX_OFFSET_S * 1e9))
        draw_fig7(shown, [None if m is None else m.msg for m in images], files["fig7"])

    recomputed, problems = [], []
    for u in run.iterations:
        f = frame if u.index == iteration else build_frame(run, u, odom_frame, head_frame)
        problems.extend(f.problems)
        if f.grid is not None and f.path is not None and len(f.path) > 0:
            value = path_entropy_bits(f.grid, f.path)
            if math.isfinite(value):
                recomputed.append((u.index, value))
    draw_fig9(run, recomputed, values, files["fig9"])
    neck = render_neck_figure(bag, files["neck"])

    result = {
        "bag": str(bag),
        "iteration": iteration,
        "stamp_ns": frame.iteration.stamp_ns,
        "iterations": len(run.iterations),
        "decision_iterations": decided,
        "parameters": {k: values[k] for k in ("window_start_s", "window_s", "uncertainty_threshold",
                                              "region_level", "first_gaze_update", "gaze_period")},
        "files": {name: str(p) for name, p in files.items()},
        "fig3": fig3,
        "fig4": {"maxima": [_candidate_dict(c) for c in analysis.maxima], "chosen": analysis.chosen},
        "fig5": {
            "column": None if analysis.column is None else list(analysis.column),
            "h_bits": None if analysis.column_h_bits is None else analysis.column_h_bits.tolist(),
            "z_m": None if frame.grid is None else frame.grid.z_centres_m.tolist(),
            "argmax_z_m": analysis.argmax_z_m,
            "centre_of_mass_z_m": analysis.centre_of_mass_z_m,
            "gaze_height_m": analysis.gaze_height_m,
        },
        "fig7": {
            "iterations": [f.iteration.index for f in shown],
            "image_stamps_ns": [None if m is None else stamp_to_ns(m.msg.header.stamp) for m in images],
        },
        "fig9": {"recorded": [list(item) for item in run.path_entropy],
                 "recomputed": [list(item) for item in recomputed]},
        "neck": neck,
        "problems": problems + ([f"{run.rejected_transforms} malformed transforms left out"]
                                if run.rejected_transforms else []),
    }
    with open(out / "figures.json", "w", encoding="utf-8") as stream:
        json.dump(result, stream, indent=2)
    return result


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``gaze-nav-figures``."""
    parser = argparse.ArgumentParser(
        prog="gaze-nav-figures",
        description="The paper's figures (Fig. 3, 4, 5, 7, 9) as PNG from a recorded gaze_nav run.")
    parser.add_argument("bag", help="rosbag2 bag directory (MCAP or SQLite3)")
    parser.add_argument("--out", required=True, help="output directory (created if missing)")
    parser.add_argument("--iteration", "--update", type=int, default=None, dest="iteration",
                        help="1-based iteration of Fig. 3/4/5 (default: the first gaze decision's; --update: the "
                             "former name)")
    parser.add_argument("--frames", type=int, default=5, help="iterations shown in Fig. 7 (default 5)")
    parser.add_argument("--config", default=None,
                        help="parameters YAML (its /** and gaze_node blocks; default: gaze_node's defaults)")
    group = parser.add_argument_group("gaze_node parameters (override the config)")
    group.add_argument("--window-start-s", type=float, dest="window_start_s")
    group.add_argument("--window-s", type=float, dest="window_s")
    group.add_argument("--uncertainty-threshold", type=float, dest="uncertainty_threshold",
                       help="TH_uncertain [bit]")
    group.add_argument("--region-level", type=float, dest="region_level")
    group.add_argument("--first-gaze-update", type=int, dest="first_gaze_update",
                       help="iteration of the first gaze decision")
    group.add_argument("--gaze-period", type=int, dest="gaze_period")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``gaze-nav-figures BAG --out DIR``: 0 on success, 1 when the bag cannot be drawn, 2 on bad usage."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.frames < 1:
        parser.error("--frames must be at least 1")
    overrides = {k: getattr(args, k) for k in ("window_start_s", "window_s", "uncertainty_threshold",
                                               "region_level", "first_gaze_update", "gaze_period")}
    try:
        values = gaze_parameters(args.config, overrides)
        config_from_params(values)
    except (OSError, yaml.YAMLError, ValueError, TypeError) as error:
        parser.error(f"bad gaze parameters: {error}")
    try:
        result = render_figures(args.bag, args.out, args.iteration, args.frames, values)
    except ValueError as error:
        print(f"gaze-nav-figures: {error}", file=sys.stderr)
        return 1
    print(f"gaze-nav-figures: {result['iterations']} iterations; Fig. 3/4/5 at iteration {result['iteration']}; "
          f"Fig. 7 at iterations {result['fig7']['iterations']}")
    for name, file in result["files"].items():
        print(f"  {name}: {file}")
    print(f"  numbers: {Path(args.out) / 'figures.json'}")
    for problem in result["problems"]:
        print(f"gaze-nav-figures: warning: {problem}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
