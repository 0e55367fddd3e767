"""Where to gaze by expected information gain along the robot's swept path (strategy ``info_gain``).

Beyond the paper's active gaze (one point: the first window maximum of the column entropy on the path's
centre line, :mod:`gaze_nav.core.gaze`), this strategy scores whole *views*: for candidate neck poses it
predicts what the camera would observe from the current map, and keeps the view that is expected to
remove the most entropy from the cells the robot's body will sweep, soonest. Pure numpy + numba, no ROS;
everything in the egocentric grid frame (``gaze_grid``, z up, the floor at z = 0), entropies in bits.

**Candidates.** A pan x tilt lattice (``pan_steps`` x ``tilt_steps`` angles spaced evenly between the
neck's joint limits, ends included: the limits :func:`gaze_nav.core.kobian.clamp_angles` clamps to), the
paper's window maxima (:func:`gaze_nav.core.gaze.window_maxima`, the points ``active`` chooses among,
turned into neck angles by :func:`~gaze_nav.core.kobian.gaze_angles` and clamped) and the current neck
pose. No candidate lies outside the limits.

**Predicted view.** The camera pose of a candidate is the head model's
(:func:`gaze_nav.core.kobian.camera_poses`, left camera, where the stereo cloud is expressed) on the
robot's current base pose. Its frustum (``hfov_rad`` x ``vfov_rad``, the camera's field of view) is
sampled by a fixed table of ray directions in the camera frame, ``ray_spacing_rad`` apart (default 2 deg:
at the 3.5 m mapping range, 12 cm between rays, less than a 15 cm cell). Each ray is traversed exactly
(3D DDA, Amanatides & Woo) through the grid up to ``max_range_m`` (the occupancy grid's: rays longer than
that only clear up to it) or until it leaves the grid (the bottom of the grid is just above the floor,
which ends every downward ray). A cell's expected visibility on a ray is the probability that every cell
before it is free, ``prod (1 - p)`` (the cell holding the camera does not occlude); over the rays of a
view the largest. A ray stops once its visibility falls below ``1e-12``. A never-observed cell (``p``
exactly the prior 0.5) blocks with ``unknown_occupancy``: by default (None) the occupied fraction of the
map's observed cells (:func:`unknown_occupancy_of`, a few percent in a room), not the prior's 0.5. With
the prior every unknown cell halves a ray, so the low cells 1 m ahead, seen only through the unknown air
in front of the robot, were worth little against far cells behind known-free air: walking in 24
generated rooms the prior gave 11 collisions and 10 goals reached, the estimate 7 and 13 (``active``: 6
and 15).

**Expected entropy reduction of a cell** (:func:`cell_gain_bits`), under the map's own inverse sensor
model: a visible cell that is occupied (probability ``p``) is measured occupied, ``L + n logit(P_occ)``;
a free one is crossed, ``L + n logit(P_free)``, both clamped to ``[-L_max, L_max]``, with ``n =
scans_per_view`` scans of the same view (the view is held at least one iteration: 5 stereo pairs at the
experiment's 5 Hz). The gain is ``h(p) - [p h(L_occ) + (1 - p) h(L_free)]``, floored at 0 (with this
heuristic sensor model a nearly certain cell can gain a hair of entropy from the unlikely outcome; a view
never makes the map less certain in expectation). A cell at the clamp (``|L| >= L_max - 0.01``) is
certain: it gains exactly 0 and occludes exactly (``1 - p`` taken as 0 for an occupied one, 1 for a free
one), so a cell behind a certain obstacle contributes exactly nothing.

**Swept footprint along the timed path** (:func:`swept_footprint`): the columns whose centre lies within
``footprint_m / 2`` of the path (the planner's footprint: a 0.60 m robot sweeps a 0.60 m band), each with
the time the robot first reaches it (the path sampled every quarter cell, times interpolated). Columns
under the robot's footprint now and columns reached before ``elapsed_s`` (the path's age) count nothing:
the robot is on them or past them. All the layers of a column count (the body is as tall as the grid).

**Score** of a candidate: ``sum_cells w(t) V(cell) g(cell) - travel_cost_bits_per_rad * (|d pan| + |d
tilt|)`` with ``w(t) = exp(-(t - elapsed_s) / horizon_s)`` (nearer in time first), ``V`` the view's
expected visibility and ``g`` the cell's gain; ``d pan``, ``d tilt`` the neck travel from the current
pose [rad]. The best score wins (ties: the current pose, then the window maxima, then the lattice order).
When even the best expected gain is below ``min_gain_bits`` (nothing left to learn on the path) the gaze
goes to the goal, as the paper's active gaze does once the path is certain.

**Gaze point** (what ``/gaze/target`` carries; the bridge turns it back into neck angles and re-tracks it
as the base walks): a window maximum reachable without clamping is published as that point (its angles
are then exactly the scored ones); any other view as the point on its optical axis at the mapping range
``max_range_m`` (below the floor for a view looking down). The far point keeps the view while the robot
walks: a tracked point ``d`` away turns the head by ``v / d`` rad/s. (The floor point under the axis, the
first choice, was 1-2 m away: tracking it during a 4 s gaze period swung the neck to its limits, looking
at the floor beside the robot, and a box ahead stayed unobserved until the robot walked into it.)

Speed: one compiled kernel (``cache=True``, ``nogil=True``, single-threaded) traces every ray of every
candidate; the rest is numpy over the footprint cells. :func:`warm_up` compiles it (about 2 s) or loads
numba's cache (about 0.5 s) at start-up. 114 candidates x 775 rays on mapped 61 x 61 x 5 grids (lockstep
runs in generated rooms and the paper's room): 26 ms median, 38 ms p99 per decision on one core.

Known limits (measured in walking lockstep runs, generated rooms): the score counts every layer of the
swept cells alike, so a view of many far cells can outscore a steep view of the low cells 1 m ahead,
where stools and boxes below the first view stand (``active`` looks there first: the first window); and
wide views make off-path space known free, which the planner's cost (``exp(gain p)``: known free is
cheaper than unknown) then prefers, so routes get longer than ``active``'s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from gaze_nav.core.gaze import EntropyGrid, GazeCandidate, TimedPath
from gaze_nav.core.kobian import HeadGeometry, camera_poses, clamp_angles, gaze_angles
from gaze_nav.geometry import OPTICAL_FROM_BODY

#: Candidate kinds, in tie-break order.
KIND_CURRENT, KIND_WINDOW, KIND_LATTICE = 0, 1, 2
KIND_NAMES = ("current", "window", "lattice")

#: Occupancy probability of a never-observed cell (the map's prior).
UNKNOWN_P = 0.5
#: Log-odds this close to the clamp are certain [natural log-odds].
CERTAIN_TOLERANCE = 0.01
#: A ray stops once its visibility is below this.
MIN_VISIBILITY = 1e-12
#: Nearest gaze point along an optical axis [m].
MIN_AXIS_DISTANCE_M = 0.5

#: The mock camera's field of view (:class:`gaze_nav.sim.render.StereoRig`: 320 x 240 px, 60 deg across).
DEFAULT_HFOV_RAD = math.radians(60.0)
DEFAULT_VFOV_RAD = 2.0 * math.atan(math.tan(DEFAULT_HFOV_RAD / 2.0) * 240.0 / 320.0)


@dataclass(frozen=True)
class InfoGainConfig:
    """Settings of the information-gain gaze. Angles [rad], lengths [m], times [s], entropies [bit].

    Attributes:
        hfov_rad, vfov_rad: the camera's horizontal and vertical field of view.
        ray_spacing_rad: angle between neighbouring rays of the frustum table.
        max_range_m: mapping range (the occupancy grid's ``max_range_m``).
        p_occupied, p_free, logodds_limit: the map's inverse sensor model and clamp.
        scans_per_view: scans a held view integrates.
        footprint_m: the robot's footprint width (the planner's ``footprint_m``).
        horizon_s: e-folding time of the arrival-time weight.
        travel_cost_bits_per_rad: cost of neck travel (pan plus tilt).
        min_gain_bits: below this best expected gain the gaze goes to the goal.
        pan_steps, tilt_steps: lattice size (>= 1; 1 = the middle of the range).
        unknown_occupancy: the probability that a never-observed cell (p exactly the prior 0.5) blocks a
            ray; None: estimated from the map (:func:`unknown_occupancy_of`).
    """

    hfov_rad: float = DEFAULT_HFOV_RAD
    vfov_rad: float = DEFAULT_VFOV_RAD
    ray_spacing_rad: float = math.radians(2.0)
    max_range_m: float = 3.5
    p_occupied: float = 0.7
    p_free: float = 0.4
    logodds_limit: float = 10.0
    scans_per_view: int = 5
    footprint_m: float = 0.60
    horizon_s: float = 10.0
    travel_cost_bits_per_rad: float = 0.5
    min_gain_bits: float = 0.1
    pan_steps: int = 13
    tilt_steps: int = 8
    unknown_occupancy: float | None = None

    def __post_init__(self) -> None:
        for name in ("hfov_rad", "vfov_rad"):
            value = float(getattr(self, name))
            if not 0.0 < value < math.pi:
                raise ValueError(f"{name} must be in (0, pi), got {value}")
        for name in ("ray_spacing_rad", "max_range_m", "logodds_limit", "footprint_m", "horizon_s"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not 0.5 < self.p_occupied < 1.0:
            raise ValueError(f"p_occupied must be in (0.5, 1), got {self.p_occupied}")
        if not 0.0 < self.p_free < 0.5:
            raise ValueError(f"p_free must be in (0, 0.5), got {self.p_free}")
        for name in ("travel_cost_bits_per_rad", "min_gain_bits"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if self.unknown_occupancy is not None and not 0.0 <= self.unknown_occupancy <= 1.0:
            raise ValueError(f"unknown_occupancy must be in [0, 1] or None, got {self.unknown_occupancy}")
        for name in ("scans_per_view", "pan_steps", "tilt_steps"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")


# ------------------------------------------------------------------------------------------ cells
def _entropy_bits_of_logodds(L: np.ndarray) -> np.ndarray:
    p = 1.0 / (1.0 + np.exp(-L))
    q = 1.0 - p
    with np.errstate(divide="ignore", invalid="ignore"):
        return -(np.where(p > 0.0, p * np.log2(p), 0.0) + np.where(q > 0.0, q * np.log2(q), 0.0))


def _logodds_and_certain(probability: np.ndarray, limit: float) -> tuple[np.ndarray, np.ndarray]:
    p = np.clip(np.asarray(probability, dtype=float), 1e-15, 1.0 - 1e-15)
    L = np.log(p / (1.0 - p))
    return L, np.abs(L) >= limit - CERTAIN_TOLERANCE


def cell_gain_bits(probability: np.ndarray, config: InfoGainConfig) -> np.ndarray:
    """Expected entropy reduction [bit] of cells of occupancy ``probability`` seen by one held view
    (module docstring): ``>= 0``, exactly 0 for cells at the clamp."""
    L, certain = _logodds_and_certain(probability, config.logodds_limit)
    p = 1.0 / (1.0 + np.exp(-L))
    n, limit = float(config.scans_per_view), float(config.logodds_limit)
    l_occ = math.log(config.p_occupied / (1.0 - config.p_occupied))
    l_free = math.log(config.p_free / (1.0 - config.p_free))
    after = (p * _entropy_bits_of_logodds(np.clip(L + n * l_occ, -limit, limit))
             + (1.0 - p) * _entropy_bits_of_logodds(np.clip(L + n * l_free, -limit, limit)))
    gain = np.maximum(_entropy_bits_of_logodds(L) - after, 0.0)
    return np.where(certain, 0.0, gain)


def unknown_occupancy_of(probability: np.ndarray) -> float:
    """The occupied fraction of the observed cells (``p != 0.5``; occupied: ``p > 0.5``), the estimate of
    how likely a never-observed cell is occupied; 0.5 (the prior) when no cell was observed."""
    p = np.asarray(probability, dtype=float)
    observed = p != UNKNOWN_P
    count = int(np.count_nonzero(observed))
    return float(np.count_nonzero(p[observed] > UNKNOWN_P)) / count if count else UNKNOWN_P


def free_factor(probability: np.ndarray, config: InfoGainConfig) -> np.ndarray:
    """``1 - p`` per cell, the factor a cell multiplies a ray's visibility by: 0 for a certain occupied
    cell, 1 for a certain free one (at the clamp); a never-observed cell (``p`` exactly 0.5) blocks with
    ``config.unknown_occupancy`` (None: :func:`unknown_occupancy_of` the given cells)."""
    p = np.clip(np.asarray(probability, dtype=float), 0.0, 1.0)
    L, certain = _logodds_and_certain(p, config.logodds_limit)
    unknown = config.unknown_occupancy
    if unknown is None:
        unknown = unknown_occupancy_of(p)
    q = np.where(p == UNKNOWN_P, 1.0 - unknown, 1.0 - p)
    return np.where(certain, (L < 0.0).astype(float), q)


# ------------------------------------------------------------------------------------------ rays
def frustum_directions(config: InfoGainConfig) -> np.ndarray:
    """The ray table: (R, 3) unit directions in the camera's optical frame (z forward, x right, y down),
    an even lattice of angles across the field of view, edges included."""
    nu = max(2, math.ceil(config.hfov_rad / config.ray_spacing_rad) + 1)
    nv = max(2, math.ceil(config.vfov_rad / config.ray_spacing_rad) + 1)
    u = np.tan(np.linspace(-config.hfov_rad / 2.0, config.hfov_rad / 2.0, nu))
    v = np.tan(np.linspace(-config.vfov_rad / 2.0, config.vfov_rad / 2.0, nv))
    uu, vv = np.meshgrid(u, v, indexing="xy")
    d = np.column_stack([uu.ravel(), vv.ravel(), np.ones(uu.size)])
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@numba.njit(cache=True, nogil=True)
def _trace_views(origins, rotations, directions, q, target, dims, low, size, max_range, out):  # pragma: no cover
    """For each view c (origin (3,), rotation (3, 3) camera -> grid) and each ray of ``directions``
    (R, 3): exact DDA through the grid box (``low`` corner, ``dims`` (nx, ny, nz) cells of ``size``),
    cells flat-indexed ``(iy nx + ix) nz + iz``; ``out[c, target[cell]] = max`` visibility."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    high0 = low[0] + nx * size[0]
    high1 = low[1] + ny * size[1]
    high2 = low[2] + nz * size[2]
    highs = (high0, high1, high2)
    cell = np.empty(3, np.int64)
    step = np.empty(3, np.int64)
    t_max = np.empty(3)
    t_delta = np.empty(3)
    for c in range(origins.shape[0]):
        ox, oy, oz = origins[c, 0], origins[c, 1], origins[c, 2]
        rot = rotations[c]
        for r in range(directions.shape[0]):
            a, b, e = directions[r, 0], directions[r, 1], directions[r, 2]
            d0 = rot[0, 0] * a + rot[0, 1] * b + rot[0, 2] * e
            d1 = rot[1, 0] * a + rot[1, 1] * b + rot[1, 2] * e
            d2 = rot[2, 0] * a + rot[2, 1] * b + rot[2, 2] * e
            o = (ox, oy, oz)
            d = (d0, d1, d2)
            t0, t1 = 0.0, max_range
            for axis in range(3):
                if d[axis] != 0.0:
                    ta = (low[axis] - o[axis]) / d[axis]
                    tb = (highs[axis] - o[axis]) / d[axis]
                    if ta > tb:
                        ta, tb = tb, ta
                    t0 = max(t0, ta)
                    t1 = min(t1, tb)
                elif not (low[axis] <= o[axis] < highs[axis]):
                    t1 = -1.0
            if t0 >= t1:
                continue
            tm = t0 + 1e-9
            for axis in range(3):
                i = int(math.floor((o[axis] + tm * d[axis] - low[axis]) / size[axis]))
                i = min(max(i, 0), dims[axis] - 1)
                cell[axis] = i
                if d[axis] > 0.0:
                    step[axis] = 1
                    t_max[axis] = (low[axis] + (i + 1) * size[axis] - o[axis]) / d[axis]
                    t_delta[axis] = size[axis] / d[axis]
                elif d[axis] < 0.0:
                    step[axis] = -1
                    t_max[axis] = (low[axis] + i * size[axis] - o[axis]) / d[axis]
                    t_delta[axis] = -size[axis] / d[axis]
                else:
                    step[axis] = 0
                    t_max[axis] = math.inf
                    t_delta[axis] = math.inf
            visibility = 1.0
            first = t0 <= 0.0  # the ray starts in the camera's own cell: it does not occlude
            while True:
                flat = (cell[1] * nx + cell[0]) * nz + cell[2]
                k = target[flat]
                if k >= 0 and visibility > out[c, k]:
                    out[c, k] = visibility
                if first:
                    first = False
                else:
                    visibility *= q[flat]
                    if visibility < MIN_VISIBILITY:
                        break
                axis = 0
                if t_max[1] < t_max[axis]:
                    axis = 1
                if t_max[2] < t_max[axis]:
                    axis = 2
                if t_max[axis] >= t1:
                    break
                cell[axis] += step[axis]
                if cell[axis] < 0 or cell[axis] >= dims[axis]:
                    break
                t_max[axis] += t_delta[axis]


def _grid_box(grid: EntropyGrid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``dims`` (nx, ny, nz), ``low`` corner [m] and cell ``size`` [m] of the grid's box."""
    ny, nx, nz = grid.shape
    z = grid.z_centres_m
    dz = float(z[1] - z[0]) if nz > 1 else grid.resolution_m
    res = grid.resolution_m
    low = np.array([grid.x0_m - res / 2.0, grid.y0_m - res / 2.0, float(z[0]) - dz / 2.0])
    return np.array([nx, ny, nz], dtype=np.int64), low, np.array([res, res, dz])


def view_visibility(grid: EntropyGrid, camera_poses_grid: np.ndarray, cells: np.ndarray,
                    config: InfoGainConfig, directions: np.ndarray | None = None) -> np.ndarray:
    """Expected visibility (C, K) of ``cells`` (K flat indices ``(iy nx + ix) nz + iz``) from each of the
    camera poses (C, 4, 4) (optical frame in the grid frame), the max over the frustum's rays.

    Needs ``grid.probability`` (ValueError without it)."""
    if grid.probability is None:
        raise ValueError("the information gain needs the cells' occupancy probability")
    poses = np.asarray(camera_poses_grid, dtype=float).reshape(-1, 4, 4)
    cells = np.asarray(cells, dtype=np.int64).ravel()
    size = grid.probability.size
    if cells.size and (cells.min() < 0 or cells.max() >= size):
        raise ValueError("cell index outside the grid")
    target = np.full(size, -1, dtype=np.int64)
    target[cells] = np.arange(cells.size)
    q = np.ascontiguousarray(free_factor(grid.probability, config).ravel())
    dims, low, box = _grid_box(grid)
    out = np.zeros((poses.shape[0], cells.size))
    if directions is None:
        directions = frustum_directions(config)
    _trace_views(np.ascontiguousarray(poses[:, :3, 3]), np.ascontiguousarray(poses[:, :3, :3]),
                 np.ascontiguousarray(directions), q, target, dims, low, box, float(config.max_range_m), out)
    return out


# ------------------------------------------------------------------------------------------ path
@dataclass(frozen=True, eq=False)
class SweptFootprint:
    """Columns of the swept footprint: ``ix``, ``iy`` (M,) and the arrival time ``arrival_s`` (M,) [s]
    from the plan time (the first time the footprint covers the column's centre)."""

    ix: np.ndarray
    iy: np.ndarray
    arrival_s: np.ndarray


def _path_samples(path: TimedPath, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Points (S, 2) and times (S,) along the path, no more than ``spacing_m`` apart."""
    if len(path) == 1:
        return path.xy_m.copy(), path.t_s.copy()
    points, times = [path.xy_m[:1]], [path.t_s[:1]]
    for i in range(len(path) - 1):
        a, b = path.xy_m[i], path.xy_m[i + 1]
        n = max(1, math.ceil(float(np.hypot(*(b - a))) / spacing_m))
        s = np.arange(1, n + 1) / n
        points.append(a + s[:, None] * (b - a))
        times.append(path.t_s[i] + s * (path.t_s[i + 1] - path.t_s[i]))
    return np.concatenate(points), np.concatenate(times)


def swept_footprint(grid: EntropyGrid, path: TimedPath, footprint_m: float) -> SweptFootprint:
    """The grid columns within ``footprint_m / 2`` of the path (centre distance), with their arrival
    times (module docstring). Columns outside the grid are left out; an empty path sweeps nothing."""
    if len(path) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return SweptFootprint(empty, empty, np.zeros(0))
    ny, nx, _ = grid.shape
    res = grid.resolution_m
    radius = footprint_m / 2.0
    points, times = _path_samples(path, res / 4.0)
    reach = math.ceil(radius / res) + 1
    offsets = np.arange(-reach, reach + 1)
    ox, oy = np.meshgrid(offsets, offsets, indexing="xy")
    uv = grid.lattice_coords(points)
    base_x, base_y = np.rint(uv[:, 0]).astype(np.int64), np.rint(uv[:, 1]).astype(np.int64)
    ix = base_x[:, None] + ox.ravel()[None, :]
    iy = base_y[:, None] + oy.ravel()[None, :]
    cx, cy = grid.x0_m + ix * res, grid.y0_m + iy * res
    near = np.hypot(cx - points[:, :1], cy - points[:, 1:2]) <= radius + 1e-9
    near &= (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    flat = (iy * nx + ix)[near]
    t = np.broadcast_to(times[:, None], ix.shape)[near]
    arrival = np.full(nx * ny, np.inf)
    np.minimum.at(arrival, flat, t)
    columns = np.flatnonzero(np.isfinite(arrival))
    return SweptFootprint(columns % nx, columns // nx, arrival[columns])


def swept_path_entropy_bits(grid: EntropyGrid, path: TimedPath, footprint_m: float) -> float:
    """Mean cell entropy over the path's swept footprint [bit]: the mean over the swept columns
    (:func:`swept_footprint`) of the mean over z of h; NaN when the footprint misses the grid. The
    swept-footprint counterpart of :func:`gaze_nav.core.gaze.path_entropy_bits` (centre line)."""
    swept = swept_footprint(grid, path, footprint_m)
    if swept.ix.size == 0:
        return math.nan
    return float(grid.column_bits[swept.iy, swept.ix].mean() / grid.shape[2])


# ------------------------------------------------------------------------------------------ head
def neck_angles_of_camera(T_base_left_optical: np.ndarray) -> tuple[float, float]:
    """Neck ``(yaw, pitch)`` [rad] of a left optical frame pose in the base frame (the head model's
    rotation ``Rz(yaw) Ry(pitch) OPTICAL_FROM_BODY``)."""
    R = np.asarray(T_base_left_optical, dtype=float)[:3, :3] @ OPTICAL_FROM_BODY.T
    return float(math.atan2(R[1, 0], R[0, 0])), float(math.atan2(-R[2, 0], R[2, 2]))


@dataclass(frozen=True, eq=False)
class InfoGainDecision:
    """The scored candidates and the chosen view.

    Per candidate (C,): ``pan_rad``, ``tilt_rad`` (within the limits), ``kind`` (``KIND_*``), ``window``
    (the window index of a window maximum, else -1), ``gain_bits`` (expected weighted entropy
    reduction), ``cost_bits`` (neck travel cost), ``score_bits`` (gain - cost) and ``point_m`` (C, 3):
    the gaze point of each candidate in the grid frame. ``chosen`` is the winning index, None when the
    gaze goes to the goal (``source == "goal"``; ``point_m_chosen`` is then None). ``footprint_cells``:
    swept cells that counted.
    """

    pan_rad: np.ndarray
    tilt_rad: np.ndarray
    kind: np.ndarray
    window: np.ndarray
    gain_bits: np.ndarray
    cost_bits: np.ndarray
    score_bits: np.ndarray
    point_m: np.ndarray
    chosen: int | None
    source: str
    footprint_cells: int

    @property
    def point_m_chosen(self) -> tuple[float, float, float] | None:
        """The chosen candidate's gaze point (grid frame) [m], None for the goal."""
        if self.chosen is None:
            return None
        x, y, z = self.point_m[self.chosen]
        return float(x), float(y), float(z)


def _axis_point(pose: np.ndarray, max_range_m: float) -> np.ndarray:
    """The point on the optical axis of ``pose`` (grid frame) ``max_range_m`` from the camera (at least
    MIN_AXIS_DISTANCE_M)."""
    return pose[:3, 3] + max(max_range_m, MIN_AXIS_DISTANCE_M) * pose[:3, 2]


class InfoGainSelector:
    """Scores views with one :class:`InfoGainConfig` and head model (its joint limits bound the
    candidates); the frustum's ray table is built once per configuration."""

    def __init__(self, config: InfoGainConfig, head: HeadGeometry | None = None) -> None:
        self.head = head or HeadGeometry()
        self._directions = None
        self.config = config

    @property
    def config(self) -> InfoGainConfig:
        """The settings; setting them rebuilds the ray table."""
        return self._config

    @config.setter
    def config(self, value: InfoGainConfig) -> None:
        self._config = value
        self._directions = frustum_directions(value)

    def lattice(self) -> tuple[np.ndarray, np.ndarray]:
        """The pan and tilt lattice (flattened, pan-major) [rad] between the head's joint limits."""
        c, head = self.config, self.head

        def axis(limits: tuple[float, float], n: int) -> np.ndarray:
            return np.array([0.5 * (limits[0] + limits[1])]) if n == 1 else np.linspace(*limits, n)

        pan, tilt = np.meshgrid(axis(head.yaw_limits_rad, c.pan_steps), axis(head.pitch_limits_rad, c.tilt_steps),
                                indexing="ij")
        return pan.ravel(), tilt.ravel()

    def decide(self, grid: EntropyGrid, path: TimedPath, grid_from_base: np.ndarray,
               neck_now_rad: Sequence[float], windows: Sequence[GazeCandidate] = (),
               elapsed_s: float = 0.0) -> InfoGainDecision:
        """Score every candidate view on ``grid`` for the robot at ``grid_from_base`` (4, 4) with the neck
        at ``neck_now_rad`` (yaw, pitch) [rad] walking ``path`` (grid frame, times from the plan, which is
        ``elapsed_s`` old); ``windows`` are the window maxima (grid frame). ValueError without the cells'
        probabilities."""
        c, head = self.config, self.head
        if grid.probability is None:
            raise ValueError("the information gain needs the cells' occupancy probability")
        base = np.asarray(grid_from_base, dtype=float)
        now_yaw, now_pitch, _ = clamp_angles(head, float(neck_now_rad[0]), float(neck_now_rad[1]))
        pans, tilts, kinds, window_ids, points, exact = [now_yaw], [now_pitch], [KIND_CURRENT], [-1], [None], [False]
        base_from_grid = np.linalg.inv(base)
        for w in windows:
            point_base = base_from_grid[:3, :3] @ np.asarray(w.point_m, dtype=float) + base_from_grid[:3, 3]
            try:
                yaw, pitch = gaze_angles(head, point_base)
            except ValueError:
                continue  # too close to the neck, or behind the camera: no view of it
            yaw_c, pitch_c, clamped = clamp_angles(head, yaw, pitch)
            pans.append(yaw_c), tilts.append(pitch_c), kinds.append(KIND_WINDOW), window_ids.append(w.window)
            points.append(np.asarray(w.point_m, dtype=float)), exact.append(not clamped)
        lattice_pan, lattice_tilt = self.lattice()
        for yaw, pitch in zip(lattice_pan, lattice_tilt):
            pans.append(float(yaw)), tilts.append(float(pitch)), kinds.append(KIND_LATTICE), window_ids.append(-1)
            points.append(None), exact.append(False)
        poses = np.array([base @ camera_poses(head, yaw, pitch)[0] for yaw, pitch in zip(pans, tilts)])
        for i, pose in enumerate(poses):
            if not exact[i]:
                points[i] = _axis_point(pose, c.max_range_m)

        gains, cells = self._weighted_cell_gains(grid, path, base[:2, 3], elapsed_s)
        if cells.size:
            visibility = view_visibility(grid, poses, cells, c, self._directions)
            gain = visibility @ gains
        else:
            gain = np.zeros(len(pans))
        pan_a, tilt_a = np.asarray(pans), np.asarray(tilts)
        cost = c.travel_cost_bits_per_rad * (np.abs(pan_a - now_yaw) + np.abs(tilt_a - now_pitch))
        score = gain - cost
        best = int(np.argmax(score))
        chosen: int | None = best
        source = "info_gain"
        if not gain.max(initial=0.0) >= c.min_gain_bits:
            chosen, source = None, "goal"
        return InfoGainDecision(pan_a, tilt_a, np.asarray(kinds, dtype=np.int64),
                                np.asarray(window_ids, dtype=np.int64), gain, cost, score, np.array(points),
                                chosen, source, int(cells.size))

    def _weighted_cell_gains(self, grid: EntropyGrid, path: TimedPath, robot_xy: np.ndarray,
                             elapsed_s: float) -> tuple[np.ndarray, np.ndarray]:
        """``w(t) g`` and flat indices of the swept cells that count (module docstring)."""
        c = self.config
        swept = swept_footprint(grid, path, c.footprint_m)
        cx, cy = grid.x0_m + swept.ix * grid.resolution_m, grid.y0_m + swept.iy * grid.resolution_m
        under_robot = np.hypot(cx - robot_xy[0], cy - robot_xy[1]) <= c.footprint_m / 2.0 + 1e-9
        keep = ~under_robot & (swept.arrival_s >= elapsed_s)
        ix, iy, t = swept.ix[keep], swept.iy[keep], swept.arrival_s[keep]
        ny, nx, nz = grid.shape
        flat = ((iy * nx + ix)[:, None] * nz + np.arange(nz)[None, :]).ravel()
        weight = np.repeat(np.exp(-(t - elapsed_s) / c.horizon_s), nz)
        gains = weight * cell_gain_bits(grid.probability.ravel()[flat], c)
        useful = gains > 0.0
        return gains[useful], flat[useful]


def warm_up() -> None:
    """Compile (or load from numba's cache) the ray kernel on a 2 x 2 x 2 grid: call once at start-up."""
    q = np.ones(8)
    target = np.zeros(8, dtype=np.int64) - 1
    target[0] = 0
    out = np.zeros((1, 1))
    _trace_views(np.array([[0.1, 0.1, 0.1]]), np.eye(3)[None], np.array([[0.0, 0.0, 1.0]]), q, target,
                 np.array([2, 2, 2], dtype=np.int64), np.zeros(3), np.ones(3), 3.5, out)


__all__ = [
    "DEFAULT_HFOV_RAD",
    "DEFAULT_VFOV_RAD",
    "KIND_CURRENT",
    "KIND_LATTICE",
    "KIND_NAMES",
    "KIND_WINDOW",
    "InfoGainConfig",
    "InfoGainDecision",
    "InfoGainSelector",
    "SweptFootprint",
    "cell_gain_bits",
    "free_factor",
    "unknown_occupancy_of",
    "frustum_directions",
    "neck_angles_of_camera",
    "swept_footprint",
    "swept_path_entropy_bits",
    "view_visibility",
    "warm_up",
]
