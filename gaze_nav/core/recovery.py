"""Recovery from "no path": what to look at, or where to turn, while the planner finds no path.

An empty path (the planner found none and could not keep the previous one) stops the robot. Without
recovery the active gaze falls back to the goal, whose bearing may clamp the neck at a limit: the head,
the map and the plan stay as they are, and the same "no path" repeats. The recovery gaze instead looks at
what blocks the way, so the next maps see it and the next plan can go through or around it.

Everything is in the egocentric grid frame (``gaze_grid``, z up) like :mod:`gaze_nav.core.gaze`, except
the memory of looked-at points, which is kept in ``odom`` by :class:`Recovery` (the grid moves between
iterations). Entropies in bits, lengths in metres, angles in radians.

**Blocking cells** (:func:`blocking_cells`): the grid columns

* *between the robot and the goal*: the projection ``s`` of the column centre on the robot → goal
  direction is in ``(0, |goal - robot| + resolution / 2]``;
* within ``radius_m`` of the robot (how far ahead to look; stereo depth beyond ~3.5 m is not mapped);
* *uncertain* (column entropy ``H = sum_z h > uncertainty_threshold_bits``, the active gaze's
  TH_uncertain) or *occupied* (top view ``max_z P >= occupied_p``, by default the planner's
  ``p_walkable``: what the planner treats as not walkable),
* or *unseen near the robot*: within ``known_radius_m`` of it and beyond ``known_reach_m``, top view
  ``max_z P >= known_free_p`` — the space the planner does not walk on before it has been seen free
  (planner_node ``known_radius_m``, :attr:`gaze_nav.core.costmap.Costmap.unseen`: the path's first 0.3 m
  with the footprint's 0.43 m reach touch cells up to 0.73 m away; ``known_radius_m`` = 1 m covers them,
  ``known_reach_m`` = 0.43 m and ``known_free_p`` = 0.5 are the planner's).

**Held path**: when the planner found a path but its known-space gate holds it (planner_node
``/planner/held_path``), only the unseen near cells that path's footprint can touch count (within
``known_reach_m`` plus half a cell diagonal of it, wherever they lie), in the order the path reaches them
(the arc length of their nearest point on it, in whole cells; then their distance from it): the recovery
looks where the robot is about to step, not along the straight line to the goal. Such a cell beyond the
neck's yaw range is passed over, not turned to: the planner turns the robot to face a held path that
leaves sideways (:meth:`gaze_nav.core.planner.Planner.plan`), and turning to each cell in turn would spin
the robot round the ring of never-seen floor beside it.

Unseen near cells come first (what stops the robot right now; without probabilities there are none), then
the others; within each group they are ranked nearest to the straight robot → goal corridor first (the
lateral distance from the line in whole cells), then most uncertain first (larger H), then nearest to
the robot (H and distance compared to 1e-6), then by index (row ``iy``, then ``ix``): a total order, so a
decision is reproducible. The gaze point of a column is its centre at the Fig. 5 height
(:func:`gaze_nav.core.gaze.gaze_height`).

**Reach**: a point is within the neck's reach when :func:`gaze_nav.core.kobian.gaze_angles` from the
robot's current base pose gives angles within the joint limits (no clamping), i.e. the head can put it on
the left camera's optical axis without the base moving.

**Decision** (:func:`recovery_action`). A gaze point is *fresh* when it is farther than ``spacing_m``
(horizontally) from every point looked at in the previous tries of this episode, or differs in height
from each nearby one by more than ``spacing_m / 2`` (so the gaze sweeps the blocking region instead of
repeating, and a column whose lower layers the last look showed free but whose upper ones it did not gets
a second look at its new Fig. 5 height).

With a held path, the look comes first: the cells of its unseen near columns that are not seen free
(:func:`unseen_voxels`: probability at or above ``known_free_p``, at their layer centres) that are fresh
and within the neck's reach (or in view with the pitch at its limit, below) are the candidate gaze
points; the one whose view holds the most of those cells (:func:`views_cover`: the left camera's
``hfov_rad`` x ``vfov_rad`` frustum up to ``max_range_m``, the neck angles clamped, occlusion not
modelled) is looked at, the first in the ranking on a tie. A column near the robot spans more height than
one view does (its floor 60 deg below the cameras, its top layer above them), so the gaze point's height
matters as much as its column. Otherwise the best-ranked cell with a fresh gaze point that the robot can
do something about decides:

1. ``look`` at it when it is within the neck's reach;
2. ``turn`` the base in place to face it (``yaw_rad`` = its bearing from the robot) when its bearing lies
   outside the neck's yaw range: the best-ranked cells are the ones that matter, so a cell behind the
   robot on the line to the goal is turned to rather than trading it for a far-off cell within reach;
3. a cell out of reach only by pitch (at the robot's feet; turning cannot help) is passed over, except
   an unseen near cell that needs at most ``pitch_margin_rad`` more pitch than the neck has: it is in the
   lower part of the view with the pitch at its limit (the simulated cameras' vertical half field of view
   is 23.5 deg), so it is looked at and the bridge clamps the pitch.

Without such a cell: ``goal`` (look at the goal at ``target_height_m``; the bridge clamps the pitch if
needed) when the goal's bearing is within the neck's yaw range, else ``turn`` towards the goal's bearing.

**Episode** (:class:`Recovery`): consecutive iterations whose path is empty. Each is one *try*
(:meth:`Recovery.record_empty`); tries ``1 .. max_tries`` get a recovery decision, the next empty one
finds the tries exhausted: the goal is reported unreachable (until the episode ends). A path that moves
the robot ends the episode (:meth:`Recovery.reset`, also on a new goal); a turn in place (a path whose
poses all stay at its first position, :func:`is_turn_in_place`) neither ends it nor counts as a try
(:meth:`Recovery.observe` does this bookkeeping per iteration). A turn in place that faces a path the
planner holds gets recovery looks too, outside an episode: the head looks along the held path while the
base turns, so the stretch the gate needs is seen by the time the robot faces it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from gaze_nav.core.gaze import EntropyGrid, gaze_height
from gaze_nav.core.info_gain import DEFAULT_HFOV_RAD, DEFAULT_VFOV_RAD
from gaze_nav.core.kobian import HeadGeometry, camera_poses, clamp_angles, gaze_angles

#: Decisions of :func:`recovery_action`.
RECOVERY_KINDS = ("look", "turn", "goal")

#: A path whose poses all lie within this distance [m] of its first one is a turn in place.
TURN_IN_PLACE_TOLERANCE_M = 1e-3

_REACH_TOLERANCE_RAD = 1e-9


@dataclass(frozen=True)
class RecoveryConfig:
    """Recovery settings (see the module docstring). ``head``: the neck model and its joint limits."""

    max_tries: int = 6
    radius_m: float = 3.0
    spacing_m: float = 0.6
    occupied_p: float = 0.65
    uncertainty_threshold_bits: float = 2.0
    region_level: float = 0.5
    target_height_m: float = 0.5
    head: HeadGeometry = field(default_factory=HeadGeometry)
    known_radius_m: float = 1.0
    known_reach_m: float = 0.43
    known_free_p: float = 0.5
    pitch_margin_rad: float = math.radians(20.0)
    hfov_rad: float = DEFAULT_HFOV_RAD
    vfov_rad: float = DEFAULT_VFOV_RAD
    max_range_m: float = 3.5

    def __post_init__(self) -> None:
        if self.max_tries < 0:
            raise ValueError("max_tries must be >= 0")
        if not (self.radius_m > 0.0 and self.spacing_m >= 0.0):
            raise ValueError("radius_m must be positive and spacing_m non-negative")
        if not 0.0 < self.occupied_p <= 1.0:
            raise ValueError("occupied_p must be in (0, 1]")
        if not (self.known_radius_m >= 0.0 and self.known_reach_m >= 0.0 and 0.0 < self.known_free_p <= 1.0
                and 0.0 <= self.pitch_margin_rad < math.pi / 2.0):
            raise ValueError("known_radius_m, known_reach_m must be >= 0, known_free_p in (0, 1], "
                             "pitch_margin_rad in [0, pi/2)")
        if not (0.0 < self.hfov_rad < math.pi and 0.0 < self.vfov_rad < math.pi and self.max_range_m > 0.0):
            raise ValueError("hfov_rad, vfov_rad must be in (0, pi), max_range_m positive")


@dataclass(frozen=True)
class BlockingCell:
    """A blocking column: ``column`` ``(ix, iy)``, gaze ``point_m`` (x, y, Fig. 5 height) [m] in the grid
    frame, ``column_bits`` H [bit], ``occupied`` (top view at or above ``occupied_p``), ``lateral_m`` its
    distance from the robot → goal line [m], ``reachable`` by the neck, ``looked`` at in a previous try,
    ``unseen_near`` (not seen free near the robot: what the planner does not walk on)."""

    column: tuple[int, int]
    point_m: tuple[float, float, float]
    column_bits: float
    occupied: bool
    lateral_m: float
    reachable: bool = False
    looked: bool = False
    unseen_near: bool = False


@dataclass(frozen=True)
class RecoveryAction:
    """One recovery decision: ``kind`` (``look``, ``turn``, ``goal``), the gaze ``point_m`` [m] (look,
    goal) or the base ``yaw_rad`` to turn to [rad] (turn), both in the grid frame; ``cells`` ranked,
    ``chosen`` the index of the looked-at or faced cell (None for the goal); ``reason`` in words."""

    kind: str
    point_m: tuple[float, float, float] | None
    yaw_rad: float | None
    cells: tuple[BlockingCell, ...]
    chosen: int | None
    reason: str


def _head_angles(head: HeadGeometry, point_base_m: Sequence[float]) -> tuple[float, float] | None:
    """:func:`gaze_angles` of ``point_base_m`` (3,) [m, base frame], or None for a point the head cannot look at."""
    try:
        return gaze_angles(head, np.asarray(point_base_m, dtype=float))
    except ValueError:
        return None


def _pitch_within_yaw(head: HeadGeometry, angles: tuple[float, float] | None) -> float | None:
    """The pitch [rad] of neck ``angles`` when their yaw is within the limits (to :data:`_REACH_TOLERANCE_RAD`),
    else None (also for None)."""
    ylo, yhi = head.yaw_limits_rad
    if angles is None or not ylo - _REACH_TOLERANCE_RAD <= angles[0] <= yhi + _REACH_TOLERANCE_RAD:
        return None
    return angles[1]


def _angles_within_yaw(head: HeadGeometry, point_base_m: Sequence[float]) -> float | None:
    """The pitch [rad] to look at ``point_base_m`` (3,) [m, base frame] when its yaw is within the limits
    (to :data:`_REACH_TOLERANCE_RAD`), else None (also for a point the head cannot look at)."""
    return _pitch_within_yaw(head, _head_angles(head, point_base_m))


def _pitch_in_reach(head: HeadGeometry, pitch: float | None) -> bool:
    """True for a pitch [rad] (None: the yaw is out of reach) within the joint limits."""
    plo, phi = head.pitch_limits_rad
    return pitch is not None and plo - _REACH_TOLERANCE_RAD <= pitch <= phi + _REACH_TOLERANCE_RAD


def _pitch_in_clamped_view(head: HeadGeometry, pitch: float | None, pitch_margin_rad: float) -> bool:
    """True for a pitch [rad] (None: the yaw is out of reach) above the upper limit by at most
    ``pitch_margin_rad``."""
    phi = head.pitch_limits_rad[1]
    return pitch is not None and phi < pitch <= phi + pitch_margin_rad + _REACH_TOLERANCE_RAD


def within_reach(head: HeadGeometry, point_base_m: Sequence[float]) -> bool:
    """True when the neck can look at ``point_base_m`` (3,) [m, base frame] within its joint limits."""
    return _pitch_in_reach(head, _angles_within_yaw(head, point_base_m))


def within_clamped_view(head: HeadGeometry, point_base_m: Sequence[float], pitch_margin_rad: float) -> bool:
    """True when ``point_base_m`` (3,) [m, base frame] needs a yaw within the limits and a pitch above the
    upper limit by at most ``pitch_margin_rad``: with the pitch clamped it is still in the view."""
    return _pitch_in_clamped_view(head, _angles_within_yaw(head, point_base_m), pitch_margin_rad)


def _polyline_position(px: np.ndarray, py: np.ndarray, path_xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per point (``px``, ``py`` [m], any shape) its distance [m] from the polyline ``path_xy_m`` (N, 2) [m] and
    the arc length [m] of its nearest point on it (N = 1: the distance from that point, arc length 0)."""
    xy = np.asarray(path_xy_m, dtype=float).reshape(-1, 2)
    if len(xy) == 1:
        return np.hypot(px - xy[0, 0], py - xy[0, 1]), np.zeros_like(px)
    a, d = xy[:-1], np.diff(xy, axis=0)
    lengths = np.hypot(d[:, 0], d[:, 1])
    starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    qx, qy = px[..., None] - a[:, 0], py[..., None] - a[:, 1]  # (..., segments)
    t = np.clip((qx * d[:, 0] + qy * d[:, 1]) / np.maximum(lengths ** 2, 1e-18), 0.0, 1.0)
    dist = np.hypot(qx - t * d[:, 0], qy - t * d[:, 1])
    nearest = np.argmin(dist, axis=-1)[..., None]
    arc = np.take_along_axis(starts + t * lengths, nearest, axis=-1)[..., 0]
    return np.take_along_axis(dist, nearest, axis=-1)[..., 0], arc


def blocking_cells(
    grid: EntropyGrid, robot_xy_m: Sequence[float], goal_xy_m: Sequence[float], config: RecoveryConfig,
    path_xy_m: np.ndarray | None = None,
) -> list[BlockingCell]:
    """The blocking columns between the robot and the goal (grid frame), ranked (module docstring).

    ``path_xy_m`` (N, 2) [m]: the path the planner's known-space gate holds (module docstring, "Held
    path"), or None. ``reachable`` and ``looked`` are left False (:func:`recovery_action` sets them). Empty
    when the goal is at the robot's position."""
    robot = np.asarray(robot_xy_m, dtype=float)[:2]
    to_goal = np.asarray(goal_xy_m, dtype=float)[:2] - robot
    length = float(np.hypot(*to_goal))
    if length < 1e-9:
        return []
    u = to_goal / length
    ny, nx, _ = grid.shape
    iy, ix = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    dx = grid.x0_m + ix * grid.resolution_m - robot[0]
    dy = grid.y0_m + iy * grid.resolution_m - robot[1]
    along = dx * u[0] + dy * u[1]
    lateral = np.abs(dx * u[1] - dy * u[0])
    distance = np.hypot(dx, dy)
    top = None if grid.probability is None else grid.probability.max(axis=2)
    occupied = np.zeros((ny, nx), dtype=bool) if top is None else top >= config.occupied_p
    unseen_near = (np.zeros((ny, nx), dtype=bool) if top is None else
                   (top >= config.known_free_p) & (distance <= config.known_radius_m + 1e-9)
                   & (distance > config.known_reach_m + 1e-9))
    uncertain = grid.column_bits > config.uncertainty_threshold_bits
    between = (along > 0.0) & (along <= length + grid.resolution_m / 2.0) & (distance <= config.radius_m)
    first = np.zeros((ny, nx))  # unseen near cells: in the order the held path reaches them
    if path_xy_m is not None and len(path_xy_m):
        to_path, arc = _polyline_position(dx + robot[0], dy + robot[1], path_xy_m)
        # only what the held path's footprint can touch (a disc's reach from a pose, plus half a cell diagonal)
        unseen_near &= to_path <= config.known_reach_m + grid.resolution_m / math.sqrt(2.0) + 1e-9
        lateral, first = np.where(unseen_near, to_path, lateral), np.where(unseen_near, arc, 0.0)
        mask = (between & (uncertain | occupied)) | unseen_near
    else:
        mask = between & (uncertain | occupied | unseen_near)
    rows, cols = np.nonzero(mask)
    bins = np.floor(lateral[rows, cols] / grid.resolution_m + 0.5)
    # keys rounded so that float noise in the cell centres cannot decide between mirror-image cells
    order = np.lexsort((cols, rows, np.round(distance[rows, cols], 6), -np.round(grid.column_bits[rows, cols], 6),
                        bins, np.floor(first[rows, cols] / grid.resolution_m + 1e-9), ~unseen_near[rows, cols]))
    rows, cols = rows[order], cols[order]
    if rows.size == 0:
        return []
    # the Fig. 5 height once per distinct column (never-seen columns are all alike)
    unique, inverse = np.unique(grid.h_bits[rows, cols].reshape(rows.size, -1), axis=0, return_inverse=True)
    heights = [gaze_height(u, grid.z_centres_m, config.region_level, config.target_height_m) for u in unique]
    cells = []
    for r, c, k in zip(rows.tolist(), cols.tolist(), np.asarray(inverse).ravel().tolist()):
        cx, cy = grid.column_centre_m(c, r)
        cells.append(BlockingCell((c, r), (cx, cy, heights[k]), float(grid.column_bits[r, c]),
                                  bool(occupied[r, c]), float(lateral[r, c]), unseen_near=bool(unseen_near[r, c])))
    return cells


def unseen_voxels(grid: EntropyGrid, cells: Sequence[BlockingCell], known_free_p: float
                  ) -> tuple[np.ndarray, list[int]]:
    """Centres (M, 3) [m, grid frame] of the cells not seen free (probability >= ``known_free_p``) in the
    ``unseen_near`` columns of ``cells``, column by column in the order of ``cells``, then bottom up (what the
    planner's known-space gate still needs seen), and per cell the index of its column in ``cells``."""
    points: list[tuple[float, float, float]] = []
    owners: list[int] = []
    for i, cell in enumerate(cells if grid.probability is not None else ()):
        if cell.unseen_near:
            ix, iy = cell.column
            cx, cy = grid.column_centre_m(ix, iy)
            heights = grid.z_centres_m[grid.probability[iy, ix] >= known_free_p]
            points += [(cx, cy, float(z)) for z in heights]
            owners += [i] * len(heights)
    return np.asarray(points, dtype=float).reshape(-1, 3), owners


def views_cover(config: RecoveryConfig, grid_from_base: np.ndarray, angles: Sequence[tuple[float, float] | None],
                voxels_m: np.ndarray) -> np.ndarray:
    """How many of ``voxels_m`` (M, 3) [m, grid frame] the left camera's frustum (``hfov_rad`` x ``vfov_rad``,
    up to ``max_range_m``) holds with the robot at ``grid_from_base`` and each of the neck ``angles``
    ``(yaw, pitch)`` [rad] (:func:`~gaze_nav.core.kobian.gaze_angles` of a gaze point; clamped to the joint
    limits here; None: a point the head cannot look at, 0); occlusion is not modelled. (K,) int."""
    counts = np.zeros(len(angles), dtype=int)
    tan_h, tan_v = math.tan(config.hfov_rad / 2.0), math.tan(config.vfov_rad / 2.0)
    voxels = np.asarray(voxels_m, dtype=float).reshape(-1, 3)
    for k, pair in enumerate(angles):
        if pair is None:
            continue
        yaw, pitch, _ = clamp_angles(config.head, *pair)
        camera = grid_from_base @ camera_poses(config.head, yaw, pitch)[0]
        local = (voxels - camera[:3, 3]) @ camera[:3, :3]
        depth = local[:, 2]
        inside = ((depth > 1e-6) & (np.abs(local[:, 0]) <= tan_h * depth) & (np.abs(local[:, 1]) <= tan_v * depth)
                  & (np.linalg.norm(local, axis=1) <= config.max_range_m))
        counts[k] = int(np.count_nonzero(inside))
    return counts


def _bearing(grid_from_base: np.ndarray, xy: Sequence[float]) -> float:
    return math.atan2(xy[1] - grid_from_base[1, 3], xy[0] - grid_from_base[0, 3])


def _within_yaw(head: HeadGeometry, grid_from_base: np.ndarray, xy: Sequence[float]) -> bool:
    """True when the bearing of ``xy`` from the base, relative to its heading, is within the yaw limits."""
    relative = _bearing(grid_from_base, xy) - math.atan2(grid_from_base[1, 0], grid_from_base[0, 0])
    relative = math.atan2(math.sin(relative), math.cos(relative))
    return head.yaw_limits_rad[0] <= relative <= head.yaw_limits_rad[1]


def recovery_action(
    grid: EntropyGrid,
    grid_from_base: np.ndarray,
    goal_xy_m: Sequence[float],
    looked_xy_m: np.ndarray,
    config: RecoveryConfig,
    path_xy_m: np.ndarray | None = None,
) -> RecoveryAction:
    """The recovery decision for one try (module docstring), everything in the grid frame.

    ``grid_from_base`` (4, 4): the robot's base pose; ``looked_xy_m`` (K, 2) or (K, 3): the points looked at
    in the previous tries of the episode [m] (with their heights: see "fresh"); ``path_xy_m`` (N, 2): the held
    path [m] or None."""
    base_from_grid = np.linalg.inv(grid_from_base)
    robot_xy = grid_from_base[:2, 3]
    held = path_xy_m is not None and len(path_xy_m) > 0  # the planner turns to face a held path itself
    looked_xy = np.asarray(looked_xy_m, dtype=float)
    looked_xy = looked_xy.reshape(-1, looked_xy.shape[-1] if looked_xy.ndim == 2 else 2)

    def reach(point: Sequence[float]) -> bool:
        return within_reach(config.head, (base_from_grid @ np.array([*point[:3], 1.0]))[:3])

    def was_looked_at(point: Sequence[float]) -> bool:
        near = np.hypot(*(looked_xy[:, :2] - point[:2]).T) <= config.spacing_m
        if looked_xy.shape[1] > 2:  # heights known: a look at another height of the column is fresh
            near &= np.abs(looked_xy[:, 2] - point[2]) <= config.spacing_m / 2.0
        return bool(np.any(near))

    cells = []
    for cell in blocking_cells(grid, robot_xy, goal_xy_m, config, path_xy_m):
        looked = bool(looked_xy.size) and was_looked_at(cell.point_m)
        cells.append(BlockingCell(cell.column, cell.point_m, cell.column_bits, cell.occupied, cell.lateral_m,
                                  reach(cell.point_m), looked, cell.unseen_near))
    cells_t = tuple(cells)
    if held:  # the look that holds the most of what the gate still needs, among the fresh ones in view
        voxels, owners = unseen_voxels(grid, cells, config.known_free_p)
        fresh = []  # (cell index, gaze point, neck angles): in reach, or in view with the pitch clamped
        for i, point in zip(owners, voxels):
            if looked_xy.size and was_looked_at(point):
                continue
            angles = _head_angles(config.head, (base_from_grid @ np.array([*point, 1.0]))[:3])
            pitch = _pitch_within_yaw(config.head, angles)
            if _pitch_in_reach(config.head, pitch) or _pitch_in_clamped_view(config.head, pitch,
                                                                             config.pitch_margin_rad):
                fresh.append((i, point, angles))
        if fresh:
            counts = views_cover(config, grid_from_base, [angles for _, _, angles in fresh], voxels)
            best = int(np.argmax(counts))  # the first of the most: the held path's order breaks ties
            if counts[best] > 0:
                i, point, _ = fresh[best]
                return RecoveryAction("look", tuple(float(v) for v in point), None, cells_t, i,
                                      f"{counts[best]} of {len(voxels)} cells the gate needs seen in view")
    for i, cell in enumerate(cells):
        if cell.looked:
            continue
        if cell.reachable:
            return RecoveryAction("look", cell.point_m, None, cells_t, i,
                                  f"blocking cell {cell.column} within the neck's reach")
        if cell.unseen_near and within_clamped_view(
                config.head, (base_from_grid @ np.array([*cell.point_m[:3], 1.0]))[:3], config.pitch_margin_rad):
            return RecoveryAction("look", cell.point_m, None, cells_t, i,
                                  f"unseen cell {cell.column} near the robot, in view with the pitch at its limit")
        if not _within_yaw(config.head, grid_from_base, cell.point_m) and not (cell.unseen_near and held):
            return RecoveryAction("turn", None, _bearing(grid_from_base, cell.point_m), cells_t, i,
                                  f"blocking cell {cell.column} out of the neck's yaw range")
    goal = (float(goal_xy_m[0]), float(goal_xy_m[1]), config.target_height_m)
    if _within_yaw(config.head, grid_from_base, goal):
        return RecoveryAction("goal", goal, None, cells_t, None, "no blocking cell left to look at")
    return RecoveryAction("turn", None, _bearing(grid_from_base, goal), cells_t, None,
                          "no blocking cell left to look at, the goal out of the neck's reach")


def is_turn_in_place(xy_m: np.ndarray) -> bool:
    """True for a path of at least two poses that all stay at its first position (a turn on the spot)."""
    xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
    return xy.shape[0] >= 2 and bool(np.all(np.hypot(*(xy - xy[0]).T) <= TURN_IN_PLACE_TOLERANCE_M))


class Recovery:
    """One recovery episode's state: the tries made and the points looked at (x, y, z in ``odom``) [m]."""

    def __init__(self, config: RecoveryConfig) -> None:
        self.config = config
        self.tries = 0
        self.looked_odom_m: list[tuple[float, float, float]] = []

    @property
    def exhausted(self) -> bool:
        """True once ``max_tries`` tries did not bring a path back: the goal is unreachable."""
        return self.tries > self.config.max_tries

    def reset(self) -> None:
        """End the episode (a path moves the robot again, or a new goal)."""
        self.tries = 0
        self.looked_odom_m = []

    def record_empty(self) -> bool:
        """Count one more iteration without a path; True while it is a try (not yet exhausted)."""
        self.tries += 1
        return not self.exhausted

    def observe(self, path_xy_m: np.ndarray | None, held: bool = False) -> str:
        """Update the episode with an iteration's path (N, 2) [m] (None: no path received yet) and name the
        iteration: ``"idle"`` (no path yet, or a path while not recovering), ``"recovered"`` (a path that
        moves the robot ended the episode), ``"turning"`` (a turn in place during an episode, or one that
        faces a path the planner holds (``held``): nothing changes, the head looks along the held path while
        the base turns), ``"try"`` (an empty path, a try left) or ``"unreachable"`` (an empty path, the tries
        exhausted)."""
        if path_xy_m is None:
            return "idle"
        path = np.asarray(path_xy_m, dtype=float).reshape(-1, 2)
        if path.shape[0] == 0:
            return "try" if self.record_empty() else "unreachable"
        if is_turn_in_place(path) and (self.tries or held):
            return "turning"
        recovered = self.tries > 0
        self.reset()
        return "recovered" if recovered else "idle"

    def status(self) -> tuple[str, str]:
        """``(level, text)`` of the episode: ``("ok", "ok")`` outside one, ``("warn", "no path: recovery try
        k of n")`` during one, ``("error", "goal unreachable: ...")`` once the tries are exhausted."""
        if self.exhausted:
            return "error", (f"goal unreachable: no path for {self.tries} iterations, "
                             f"{self.config.max_tries} recovery tries made")
        if self.tries:
            return "warn", f"no path: recovery try {self.tries} of {self.config.max_tries}"
        return "ok", "ok"

    def decide(self, grid: EntropyGrid, grid_from_base: np.ndarray, goal_odom_xy_m: Sequence[float],
               odom_from_grid: np.ndarray, path_xy_m: np.ndarray | None = None) -> RecoveryAction:
        """:func:`recovery_action` for this try (the goal given in odom [m]; the held path, if any, in the grid
        frame [m]); a looked-at point is remembered (in odom)."""
        grid_from_odom = np.linalg.inv(odom_from_grid)
        looked = np.asarray([(grid_from_odom @ np.array([*point, 1.0]))[:3] for point in self.looked_odom_m])
        goal = (grid_from_odom @ np.array([goal_odom_xy_m[0], goal_odom_xy_m[1], 0.0, 1.0]))[:2]
        action = recovery_action(grid, grid_from_base, goal, looked.reshape(-1, 3), self.config, path_xy_m)
        if action.kind == "look" and action.point_m is not None:
            x, y, z = (odom_from_grid @ np.array([*action.point_m, 1.0]))[:3]
            self.looked_odom_m.append((float(x), float(y), float(z)))
        return action

    def snapshot(self) -> tuple[int, tuple[tuple[float, float, float], ...]]:
        """The state as a comparable value: ``(tries, looked-at points)``."""
        return self.tries, tuple(self.looked_odom_m)


__all__ = [
    "RECOVERY_KINDS",
    "TURN_IN_PLACE_TOLERANCE_M",
    "BlockingCell",
    "Recovery",
    "RecoveryAction",
    "RecoveryConfig",
    "blocking_cells",
    "is_turn_in_place",
    "recovery_action",
    "within_clamped_view",
    "within_reach",
]
