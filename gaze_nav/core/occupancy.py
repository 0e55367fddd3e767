"""The paper's egocentric probabilistic 3D occupancy grid ("Map Generation", eq. 1, 2, 4, 5).

Pure numpy, no ROS. One :class:`EgocentricOccupancyGrid` holds the map; the node feeds it point clouds
with their sensor pose and publishes its :class:`GridViews`.

The grid (paper defaults): ``N_x x N_y x N_z = 61 x 61 x 5`` cells of ``0.15 x 0.15 x 0.30`` m in the
*gaze_grid* frame: origin = the head frame projected on the floor, z up, yaw = yaw of the head's
optical (viewing, z) axis projected on the floor. Cell ``(ix, iy)`` has its centre at
``x = (ix - (N_x - 1) / 2) res``, ``y = (iy - (N_y - 1) / 2) res``; layer ``iz`` spans
``[z_min + iz res_z, z_min + (iz + 1) res_z]`` above the floor, so floor points are not obstacles.

Per scan, the paper's five steps:

1. points from the sensor frame to the grid (here: to the storage lattice below, via odom);
2. every cell on the ray from the sensor to a point gets ``p(O | z) = P_free`` (0.4), the cell the point
   falls in ``P_occupied`` (0.7) -- the inverse sensor model of the paper's [8];
3. per cell the **max** over the scan's points: occupied wins, and each cell is updated once per scan;
4. the previous grid follows the sensor motion;
5. eq. 2 in log-odds (eq. 1), ``L_t = L_{t-1} + logit(p(O | z_t)) - logit(p(O))`` with the prior
   ``p(O) = 0.5`` (so the last term vanishes), clamped to ``[-L_max, L_max]`` (paper: 10).

Rays longer than ``max_range_m`` are cut there and only clear; points below ``z_min`` (the floor) or
above the grid only clear the cells their ray crosses inside the grid; NaN/inf points are ignored.

**How the memory is kept under motion (step 4).** Resampling the stored grid into the new egocentric
frame at every head motion blurs it (each interpolation pulls probabilities toward their neighbours and
0.5): a back-and-forth pan erodes the map. Instead the log-odds live in a *storage* grid that is
world-anchored: odom-aligned axes, cells fixed on the odom lattice (cell centres at integer multiples of
``res`` in x and y; same z layers as the grid), ``S x S x N_z`` with ``S`` odd and large enough to hold the
egocentric grid at any yaw (``S = 2 ceil(hypot(N_x, N_y) / 2 + 2) + 1``, 93 for 61 x 61). When the head
moves, the storage is only recentred by whole-cell shifts (a copy, cells shifted in start at the prior,
never observed): its values are never interpolated, so any motion and its reverse leave every cell that
stayed in the grid bit-for-bit unchanged. Points are integrated into the storage through odom
coordinates, and only cells inside the current egocentric grid's footprint are updated (the paper's map
is the egocentric grid). The egocentric ``N_x x N_y x N_z`` arrays published as the map (top view,
entropy, voxels) are *views*: each egocentric cell takes the value of the storage cell nearest to its
centre, recomputed at each update (cheap: one gather). A per-cell *observed* flag (any update ever)
gives the OccupancyGrid's -1.

Ray casting (after OctoMap's discretized insertion): endpoints are discretized first, in one pass over the
points (float32 for a float32 cloud, in blocks that stay in cache; each point's flat cell key computed once
and flagged in a dense boolean mask over a local lattice around the sensor -- no sorting, no np.unique);
the occupied set is the cells of in-grid, in-range endpoints; one ray per *unique* end cell (to its centre)
is traversed with an exact vectorised 3D DDA (:mod:`gaze_nav.core.raycast`) into another such mask; the
free set is the traversed cells minus the occupied set; only the flagged cells are then decoded and
updated (eq. 2 and the clamp on those cells only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaze_nav.core.raycast import traverse_flat
from gaze_nav.geometry import is_rigid, optical_yaw_of, planar_transform

#: Config fields that fix the storage layout; they cannot change on a live grid.
STRUCTURAL_FIELDS = ("size_cells", "resolution_xy_m", "resolution_z_m", "z_min_m", "p_prior")


def logodds(probability: np.ndarray | float) -> np.ndarray | float:
    """Eq. 1: ``L = log(p / (1 - p))`` (natural log)."""
    p = np.asarray(probability, dtype=float)
    return np.log(p / (1.0 - p)) if p.ndim else float(np.log(p / (1.0 - p)))


def probability_of(logodds_value: np.ndarray | float) -> np.ndarray:
    """Inverse of eq. 1: ``p = 1 / (1 + exp(-L))``."""
    return 1.0 / (1.0 + np.exp(-np.asarray(logodds_value, dtype=float)))


def binary_entropy_bits(probability: np.ndarray | float) -> np.ndarray:
    """Eq. 4: ``h = -P log2 P - Q log2 Q`` with ``Q = 1 - P`` [bits]; ``0 log 0 = 0``."""
    p = np.asarray(probability, dtype=float)
    q = 1.0 - p
    with np.errstate(divide="ignore", invalid="ignore"):
        h = -(np.where(p > 0.0, p * np.log2(p), 0.0) + np.where(q > 0.0, q * np.log2(q), 0.0))
    return h


@dataclass(frozen=True)
class OccupancyConfig:
    """Grid geometry and the inverse sensor model (paper defaults).

    Attributes:
        size_cells: ``(N_x, N_y, N_z)`` cells of the egocentric grid.
        resolution_xy_m: cell size in x and y [m].
        resolution_z_m: cell height [m].
        z_min_m: height of the grid bottom above the floor [m].
        p_occupied: ``p(O | z)`` of the cell a point falls in (> 0.5).
        p_free: ``p(O | z)`` of the cells between the sensor and a point (< 0.5).
        p_prior: prior ``p(O)`` of eq. 2 (paper: 0.5) and value of never-observed cells.
        logodds_limit: log-odds clamp ``L_max`` (paper: 10).
        max_range_m: rays longer than this are cut here and only clear [m].
        min_points_occupied: a cell is measured occupied only when at least this many of the scan's points
            fall in it; a cell with fewer only ends their rays (it is measured free). 1 is the paper's rule
            (the max over the points: one point makes it occupied). Stereo needs more: block matching puts
            a few percent of far floor points 5-15 cm up (sub-pixel bias), inside the first layer, and
            with one point enough the max rule turns every far floor cell into an obstacle.
        range_sigma_per_m2: the sensor's range noise: a point at range ``r`` [m] has a range standard
            deviation ``range_sigma_per_m2 * r^2`` [m] (stereo: the disparity noise over focal length x
            baseline, ``sigma_d / (f B)``). 0: points are exact (the paper).
        height_sigmas: a point only marks its cell occupied when its height above the grid bottom is at
            least this many standard deviations of its height (``range_sigma_per_m2 * r * dh``, ``dh`` its
            depth below the sensor: the range error along a ray that falls by ``dh`` over ``r``); a lower
            point only ends its ray (its cell is measured free), as the floor it most likely is. Far floor
            points that stereo places a few centimetres up thus clear the floor instead of blocking it,
            while a point well above the floor for its range still counts.
    """

    size_cells: tuple[int, int, int] = (61, 61, 5)
    resolution_xy_m: float = 0.15
    resolution_z_m: float = 0.30
    z_min_m: float = 0.05
    p_occupied: float = 0.7
    p_free: float = 0.4
    p_prior: float = 0.5
    logodds_limit: float = 10.0
    max_range_m: float = 3.5
    min_points_occupied: int = 1
    range_sigma_per_m2: float = 0.0
    height_sigmas: float = 2.0

    def __post_init__(self) -> None:
        size = tuple(int(n) for n in self.size_cells)
        if len(size) != 3 or min(size) < 1:
            raise ValueError(f"size_cells must be 3 positive cell counts, got {self.size_cells!r}")
        object.__setattr__(self, "size_cells", size)
        for name in ("resolution_xy_m", "resolution_z_m", "logodds_limit", "max_range_m"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not math.isfinite(self.z_min_m):
            raise ValueError(f"z_min_m must be finite, got {self.z_min_m}")
        if not 0.0 < self.p_prior < 1.0:
            raise ValueError(f"p_prior must be in (0, 1), got {self.p_prior}")
        if not self.p_prior < self.p_occupied < 1.0:
            raise ValueError(f"p_occupied must be in (p_prior, 1), got {self.p_occupied}")
        if not 0.0 < self.p_free < self.p_prior:
            raise ValueError(f"p_free must be in (0, p_prior), got {self.p_free}")
        for name in ("range_sigma_per_m2", "height_sigmas"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if int(self.min_points_occupied) < 1:
            raise ValueError(f"min_points_occupied must be >= 1, got {self.min_points_occupied}")

    @property
    def storage_cells(self) -> int:
        """Side ``S`` (odd) of the world-anchored storage: holds the grid at any yaw and offset."""
        nx, ny, _ = self.size_cells
        return 2 * math.ceil(math.hypot(nx, ny) / 2.0 + 2.0) + 1

    @property
    def z_max_m(self) -> float:
        """Height of the grid top above the floor [m]."""
        return self.z_min_m + self.size_cells[2] * self.resolution_z_m


@dataclass(frozen=True)
class GridPose:
    """Pose of the gaze_grid frame in odom: origin ``(x_m, y_m, 0)`` on the floor, heading ``yaw_rad``."""

    x_m: float
    y_m: float
    yaw_rad: float

    def matrix(self) -> np.ndarray:
        """``T_odom_gaze_grid`` (4x4)."""
        return planar_transform(self.x_m, self.y_m, self.yaw_rad)


def grid_pose_from_head(t_odom_head: np.ndarray) -> GridPose:
    """The gaze_grid pose of a head (optical) frame pose ``T_odom_head`` (4x4): the head origin projected
    on the floor, yaw of its optical z axis projected on the floor (``atan2(R[1,2], R[0,2])``)."""
    t_odom_head = np.asarray(t_odom_head, dtype=float)
    return GridPose(float(t_odom_head[0, 3]), float(t_odom_head[1, 3]), optical_yaw_of(t_odom_head[:3, :3]))


@dataclass(frozen=True)
class ScanResult:
    """What one :meth:`EgocentricOccupancyGrid.integrate` did.

    Attributes:
        points_in: points given.
        points_used: finite points (the others are ignored).
        points_cut: finite points beyond ``max_range_m`` (clear only).
        rays: rays cast (unique end cells).
        occupied_cells: cells updated with ``P_occupied``.
        free_cells: cells updated with ``P_free``.
    """

    points_in: int
    points_used: int
    points_cut: int
    rays: int
    occupied_cells: int
    free_cells: int


@dataclass(frozen=True, eq=False)
class GridViews:
    """The egocentric grid, arrays indexed ``[iy, ix, iz]`` (3D) or ``[iy, ix]`` (columns).

    Attributes:
        pose: the gaze_grid pose the views are expressed in.
        logodds: (N_y, N_x, N_z) log-odds ``L`` (eq. 1).
        probability: (N_y, N_x, N_z) occupancy probability ``P``.
        entropy_bits: (N_y, N_x, N_z) cell entropy ``h`` (eq. 4) [bits].
        observed: (N_y, N_x, N_z) True where the cell was ever updated.
        top_probability: (N_y, N_x) top view, ``max_z P``.
        column_entropy_bits: (N_y, N_x) ``H(x, y) = sum_z h`` (eq. 5) [bits], at most ``N_z``.
        column_observed: (N_y, N_x) True where any cell of the column was ever updated.
    """

    pose: GridPose
    logodds: np.ndarray
    probability: np.ndarray
    entropy_bits: np.ndarray
    observed: np.ndarray
    top_probability: np.ndarray
    column_entropy_bits: np.ndarray
    column_observed: np.ndarray


@dataclass(frozen=True, eq=False)
class TopView:
    """What the top-view occupancy grid needs of :class:`GridViews`, alone (the planner's map: made and sent
    before the rest of the views). Same arrays as the :class:`GridViews` of the same state.

    Attributes:
        pose: the gaze_grid pose the view is expressed in.
        top_probability: (N_y, N_x) top view, ``max_z P``.
        column_observed: (N_y, N_x) True where any cell of the column was ever updated.
    """

    pose: GridPose
    top_probability: np.ndarray
    column_observed: np.ndarray


class EgocentricOccupancyGrid:
    """The egocentric 3D log-odds grid, stored world-anchored (see the module docstring).

    Starts at the gaze_grid pose ``(0, 0, yaw 0)``, all cells at the prior and never observed.
    """

    def __init__(self, config: OccupancyConfig | None = None) -> None:
        self._config = config or OccupancyConfig()
        cfg = self._config
        nx, ny, nz = cfg.size_cells
        side = cfg.storage_cells
        self._side = side
        self._dims = np.array([side, side, nz], dtype=np.int64)  # lattice order (x, y, z)
        self._lattice_scale = np.array([1.0 / cfg.resolution_xy_m, 1.0 / cfg.resolution_xy_m,
                                        1.0 / cfg.resolution_z_m])
        self._prior_logodds = float(logodds(cfg.p_prior))
        # Storage indexed [jy, jx, iz]; flat index (jy * S + jx) * N_z + iz.
        self._logodds = np.full((side, side, nz), self._prior_logodds)
        self._observed = np.zeros((side, side, nz), dtype=bool)
        # Odom lattice index of the storage cell [0, 0] (x, y); storage centre at the head's cell.
        self._origin_cell = np.array([-(side // 2), -(side // 2)], dtype=np.int64)
        # Egocentric cell centres in gaze_grid [m], each (N_y, N_x).
        ix, iy = np.meshgrid(np.arange(nx), np.arange(ny))
        self._ego_x = (ix - (nx - 1) / 2.0) * cfg.resolution_xy_m
        self._ego_y = (iy - (ny - 1) / 2.0) * cfg.resolution_xy_m
        self._pose = GridPose(0.0, 0.0, 0.0)
        self._scratch = _Scratch()
        self._update_sampling()

    # ------------------------------------------------------------------ state
    @property
    def config(self) -> OccupancyConfig:
        """The current configuration."""
        return self._config

    @property
    def pose(self) -> GridPose:
        """The current gaze_grid pose in odom."""
        return self._pose

    @property
    def storage_logodds(self) -> np.ndarray:
        """Read-only view of the world-anchored storage log-odds, (S, S, N_z) indexed [jy, jx, iz]."""
        view = self._logodds.view()
        view.flags.writeable = False
        return view

    @property
    def storage_origin_cell(self) -> tuple[int, int]:
        """Odom lattice index ``(gx, gy)`` of storage cell [0, 0]; lattice cell g is centred at g res."""
        return int(self._origin_cell[0]), int(self._origin_cell[1])

    def set_sensor_model(self, config: OccupancyConfig) -> None:
        """Replace the inverse sensor model / clamp / range, keeping the map.

        Raises ``ValueError`` if a structural field (:data:`STRUCTURAL_FIELDS`) differs.
        """
        for name in STRUCTURAL_FIELDS:
            if getattr(config, name) != getattr(self._config, name):
                raise ValueError(f"{name} cannot change on a live grid")
        self._config = config
        limit = config.logodds_limit
        np.clip(self._logodds, -limit, limit, out=self._logodds)

    def reset(self) -> None:
        """Forget the map (all cells back to the prior, never observed); keep the pose."""
        self._logodds.fill(self._prior_logodds)
        self._observed.fill(False)

    # ------------------------------------------------------------------ step 4
    def move_to(self, pose: GridPose) -> None:
        """Step 4: follow the head to ``pose``. The storage shifts by whole cells only (no resampling)."""
        values = (pose.x_m, pose.y_m, pose.yaw_rad)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"grid pose must be finite, got {pose}")
        pose = GridPose(float(pose.x_m), float(pose.y_m), float(pose.yaw_rad))
        if pose == self._pose:  # a head at rest: nothing to shift or resample
            return
        res = self._config.resolution_xy_m
        centre = np.rint(np.array([pose.x_m, pose.y_m]) / res).astype(np.int64)
        origin = centre - self._side // 2
        shift = origin - self._origin_cell
        if shift.any():
            self._logodds = _shifted(self._logodds, int(shift[0]), int(shift[1]), self._prior_logodds)
            self._observed = _shifted(self._observed, int(shift[0]), int(shift[1]), False)
            self._origin_cell = origin
        self._pose = pose
        self._update_sampling()

    def _update_sampling(self) -> None:
        """Nearest storage cell of each egocentric cell, and what :meth:`_in_footprint` needs."""
        res = self._config.resolution_xy_m
        side = self._side
        c, s = math.cos(self._pose.yaw_rad), math.sin(self._pose.yaw_rad)
        odom_x = self._pose.x_m + c * self._ego_x - s * self._ego_y
        odom_y = self._pose.y_m + s * self._ego_x + c * self._ego_y
        jx = np.rint(odom_x / res).astype(np.int64) - self._origin_cell[0]
        jy = np.rint(odom_y / res).astype(np.int64) - self._origin_cell[1]
        corners = np.array([jx[0, 0], jx[0, -1], jx[-1, 0], jx[-1, -1], jy[0, 0], jy[0, -1], jy[-1, 0],
                            jy[-1, -1]])  # rint of an affine map: the extremes are at the corners
        if corners.min() < 0 or corners.max() >= side:  # pragma: no cover
            raise AssertionError("storage too small for the egocentric grid")
        self._sample_xy = jy * side + jx  # (N_y, N_x) flat storage column index
        sampled = np.zeros(side * side, dtype=bool)
        sampled[self._sample_xy.reshape(-1)] = True
        self._sampled_columns = sampled
        # Offsets [m] of the storage column centres from the grid origin, along odom x (by jx) and y (by jy).
        self._column_dx = (np.arange(side) + self._origin_cell[0]) * res - self._pose.x_m
        self._column_dy = (np.arange(side) + self._origin_cell[1]) * res - self._pose.y_m

    def _in_footprint(self, jx: np.ndarray, jy: np.ndarray) -> np.ndarray:
        """Whether storage columns ``(jx, jy)`` (int arrays, inside the storage) belong to the map: their
        centre lies in the egocentric grid (borders included), or an egocentric cell samples them."""
        nx, ny, _ = self._config.size_cells
        res = self._config.resolution_xy_m
        c, s = math.cos(self._pose.yaw_rad), math.sin(self._pose.yaw_rad)
        dx, dy = self._column_dx[jx], self._column_dy[jy]
        local_x = c * dx + s * dy
        local_y = -s * dx + c * dy
        eps = 1e-9
        inside = (np.abs(local_x) <= nx * res / 2.0 + eps) & (np.abs(local_y) <= ny * res / 2.0 + eps)
        inside |= self._sampled_columns[jy * self._side + jx]
        return inside

    # ------------------------------------------------------------------ steps 1-3, 5
    def integrate(
        self, points_sensor: np.ndarray, t_odom_sensor: np.ndarray, head_pose: GridPose | None = None
    ) -> ScanResult:
        """Integrate one scan (the paper's five steps).

        Args:
            points_sensor: (N, 3) points [m] in the sensor frame (the ray origin); NaN/inf rows ignored.
            t_odom_sensor: (4, 4) pose of the sensor in odom at the scan's time.
            head_pose: the gaze_grid pose at the scan's time; default: from the sensor pose
                (:func:`grid_pose_from_head`).

        Raises:
            ValueError: malformed points or a non-rigid pose; the map is then unchanged.
        """
        points = np.asarray(points_sensor)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError(f"points must be (N, 3), got shape {points.shape}")
        if not np.issubdtype(points.dtype, np.floating):
            points = points.astype(np.float64)
        t_odom_sensor = np.asarray(t_odom_sensor, dtype=float)
        if not is_rigid(t_odom_sensor, tolerance=1e-4):
            raise ValueError("sensor pose is not a finite rigid 4x4 transform")
        pose = head_pose if head_pose is not None else grid_pose_from_head(t_odom_sensor)
        self.move_to(pose)  # step 4 (validates the pose before anything changes)
        occupied, free, stats = self._measure(points, t_odom_sensor)  # steps 1-3
        self._apply(occupied, free)  # step 5
        return stats

    def _measure(self, points: np.ndarray, t_odom_sensor: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                                 ScanResult]:
        """Steps 1-3: flat storage indices of the cells to update as occupied and as free (max rule applied).

        The per-point pass (:meth:`_flag_end_cells`) only flags each endpoint's cell in dense boolean masks
        over a local lattice around the sensor that holds every endpoint and every ray; everything after it
        works on unique cells: one ray per unique end cell, and only the few flagged cells are decoded and
        updated.
        """
        cfg = self._config
        n_in = len(points)
        dtype = points.dtype if points.dtype in (np.float32, np.float64) else np.float64
        # Step 1: sensor frame -> storage lattice coordinates (x, y, z), one affine map: the storage cell
        # (jx, jy, iz) is the unit cube at (jx, jy, iz).
        offset = np.array([-self._origin_cell[0] + 0.5, -self._origin_cell[1] + 0.5,
                           -cfg.z_min_m / cfg.resolution_z_m])
        affine = (self._lattice_scale[:, None] * t_odom_sensor[:3, :3]).astype(dtype)
        sensor = self._lattice_scale * t_odom_sensor[:3, 3] + offset
        # The local lattice: every endpoint lies within max range of the sensor, every ray in the box of
        # its two ends; one cell of margin for rounding. Cell ``low + (x, y, z)`` has key
        # ``(y w_x + x) w_z + z``.
        reach = np.ceil(cfg.max_range_m * self._lattice_scale).astype(np.int64) + 2
        width = 2 * reach + 1
        low = np.floor(sensor).astype(np.int64) - reach
        n_keys = int(np.prod(width))
        # marks[key]: a cell of an in-range endpoint; marks[n_keys + key]: of an endpoint cut at max range.
        marks = np.zeros(2 * n_keys, dtype=bool)
        n_used, n_cut, keys, heights = self._flag_end_cells(points, dtype, affine, sensor, low, width, marks)
        if n_used == 0:
            return _NO_CELLS, _NO_CELLS, ScanResult(n_in, 0, 0, 0, 0, 0)
        # Per marked key (compacted to the few thousand marked ones): the number of its points and the mean
        # of their heights.
        marked = np.flatnonzero(marks)
        slot = np.empty(2 * n_keys, dtype=np.intp)
        slot[marked] = np.arange(len(marked))
        point_slot = slot[keys]
        count = np.bincount(point_slot, minlength=len(marked))
        mean_height = np.bincount(point_slot, weights=heights, minlength=len(marked)) / count
        # Occupied set (step 2, P_occupied): cells of at least ``min_points_occupied`` in-range endpoints
        # (1: the paper's max rule); cut points, and cells with fewer points, only end rays.
        n_in_range = int(np.searchsorted(marked, n_keys))
        hit_keys = marked[:n_in_range][count[:n_in_range] >= cfg.min_points_occupied]
        # One ray end per local cell: the in-range points' when there are any, else the cut points'.
        cut_only = marked[n_in_range:] - n_keys
        in_range_keys = marked[:n_in_range]
        cut_only_mask = ~marks[:n_keys][cut_only]
        end_keys = np.concatenate([in_range_keys, cut_only[cut_only_mask]])
        end_heights = np.concatenate([mean_height[:n_in_range], mean_height[n_in_range:][cut_only_mask]])
        # Step 2 (free): one ray per unique end cell, with an exact DDA into the local lattice, to the
        # cell's centre in x and y but to the mean height of its points. A cell is 0.30 m tall: a ray to its
        # centre height would be up to 0.15 m off at the end, and the floor points' cells (below the grid)
        # would pull every floor ray 0.15 m down, through first-layer cells no ray of the scan crossed.
        # Step 3, the max rule: occupied wins over free, each cell updated once.
        end_centres = np.stack(_decode(end_keys, low, width)).astype(np.float64) + 0.5
        end_centres[2] = end_heights
        strides = np.array([width[2], width[0] * width[2], 1])
        free_mask = np.zeros(n_keys, dtype=bool)
        free_mask[traverse_flat(sensor, end_centres, low, strides)] = True
        free_mask[hit_keys] = False
        # Only the egocentric grid is the map: floor points and points above the grid fall outside the
        # storage (their rays only clear), so do cells beyond the grid's footprint.
        occupied, free = self._map_cells(hit_keys, np.flatnonzero(free_mask), low, width)
        stats = ScanResult(n_in, n_used, n_cut, len(end_keys), len(occupied), len(free))
        return occupied, free, stats

    def _flag_end_cells(self, points: np.ndarray, dtype: np.dtype, affine: np.ndarray, sensor: np.ndarray,
                        low: np.ndarray, width: np.ndarray, marks: np.ndarray
                        ) -> tuple[int, int, np.ndarray, np.ndarray]:
        """The per-point pass: sets ``marks[key]`` for the cell of every finite in-range point and
        ``marks[n_keys + key]`` for that of every point beyond max range, cut there (in the sensor frame,
        the ray origin), and of every point too low for its height uncertainty (``height_sigmas``).
        Returns (finite points, cut points, every such point's key, its lattice height).

        Works block by block (:data:`POINT_BLOCK` points) on coordinate-major (3, n) arrays (one contiguous
        row per axis is several times faster in numpy than (n, 3) rows) in reused scratch arrays, in the
        points' float type; the flat key is computed once per point, as one matrix-vector product in
        floating point (the cells are integers, so it is exact while the sums stay below 2^24 in float32),
        and NaN/inf points are dropped.
        """
        max_range = self._config.max_range_m
        limit_sq = max_range ** 2
        n_keys = len(marks) // 2
        stride_y, stride_x = int(width[0] * width[2]), int(width[2])
        key_origin = int(low[1]) * stride_y + int(low[0]) * stride_x + int(low[2])  # key of lattice cell 0
        largest = max(max(abs(int(low[a])), abs(int(low[a] + width[a]))) for a in range(3))
        largest *= stride_y + stride_x + 1  # bounds every partial sum of a key
        key_dtype = dtype if largest + abs(key_origin) + 2 * n_keys < 2 ** 24 else np.float64
        key_weights = np.array([stride_x, stride_y, 1, n_keys], dtype=key_dtype)
        sensor_d = sensor.astype(dtype)[:, None]
        cfg = self._config
        res_z = cfg.resolution_z_m
        sensor_z = float(sensor[2])  # lattice height of the sensor
        # sigma_z [m] = height_sigmas * range_sigma_per_m2 * r [m] * dh [m]; dh = (sensor_z - z) * res_z
        sigma_coeff = cfg.height_sigmas * cfg.range_sigma_per_m2 * res_z
        scratch = self._scratch
        n_used = n_cut = 0
        all_keys: list[np.ndarray] = []
        all_heights: list[np.ndarray] = []
        for first in range(0, len(points), POINT_BLOCK):
            block = points[first:first + POINT_BLOCK]
            n = len(block)
            xyz = scratch.array("xyz", (3, n), dtype)
            np.copyto(xyz, block.T)
            range_sq = scratch.array("range_sq", (n,), dtype)  # (x^2 + y^2) + z^2
            square = scratch.array("square", (n,), dtype)
            with np.errstate(over="ignore", invalid="ignore"):  # huge points overflow to inf: dropped below
                np.multiply(xyz[0], xyz[0], out=range_sq)
                range_sq += np.multiply(xyz[1], xyz[1], out=square)
                range_sq += np.multiply(xyz[2], xyz[2], out=square)
            finite = np.isfinite(range_sq, out=scratch.array("mask", (n,), bool))  # NaN/inf -> NaN/inf
            if not finite.all():
                xyz, range_sq = xyz[:, finite], range_sq[finite]
                n = len(range_sq)
                if n == 0:
                    continue
            n_used += n
            cut = np.greater(range_sq, limit_sq, out=scratch.array("mask", (n,), bool))
            cut_index = np.flatnonzero(cut)
            if len(cut_index):
                n_cut += len(cut_index)
                factor = scratch.array("factor", (n,), dtype)
                factor.fill(1.0)  # x 1.0 is exact
                factor[cut_index] = max_range / np.sqrt(range_sq[cut_index])
                xyz *= factor
            lattice = scratch.array("lattice", (4, n), dtype)  # x, y, z and the cut flag
            cells = lattice[:3]
            np.matmul(affine, xyz, out=cells)
            cells += sensor_d
            z_lattice = cells[2].astype(np.float64)  # the exact height, for the ray ends
            np.floor(cells, out=cells)
            if sigma_coeff > 0.0:  # points too low for their range's height uncertainty only end rays
                # above < k sigma_z  <=>  above^2 < (coeff dh)^2 r^2 for above >= 0 (no square root)
                above = z_lattice * res_z  # [m] above the grid bottom
                margin = np.maximum(sensor_z - z_lattice, 0.0)
                margin *= sigma_coeff
                margin *= margin
                margin *= range_sq
                cut |= (above >= 0.0) & (above * above < margin)
                cut_index = np.flatnonzero(cut)
            rows, weights = (lattice, key_weights) if len(cut_index) else (cells, key_weights[:3])
            if key_dtype != dtype:
                rows = rows.astype(key_dtype)
            if len(cut_index):
                np.copyto(rows[3], cut)  # cut points: keys in the second half of ``marks``
            key_f = np.matmul(weights, rows, out=scratch.array("key_f", (n,), key_dtype))
            key_f -= key_origin
            key = scratch.array("key", (n,), np.intp)
            np.copyto(key, key_f, casting="unsafe")
            marks[key] = True
            all_keys.append(key.copy())
            all_heights.append(z_lattice)
        if not all_keys:
            return n_used, n_cut, np.empty(0, np.intp), np.empty(0)
        return n_used, n_cut, np.concatenate(all_keys), np.concatenate(all_heights)

    def _map_cells(self, occupied_keys: np.ndarray, free_keys: np.ndarray, low: np.ndarray, width: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Flat storage indices ``(jy S + jx) N_z + iz`` of the local-lattice cells ``occupied_keys`` and
        ``free_keys`` that lie in the storage and in the grid's footprint (the map)."""
        side, nz = self._side, self._config.size_cells[2]
        keys = np.concatenate([occupied_keys, free_keys])
        jx, jy, iz = _decode(keys, low, width)
        keep = (jx.view(np.uint64) < side) & (jy.view(np.uint64) < side) & (iz.view(np.uint64) < nz)
        keep[keep] = self._in_footprint(jx[keep], jy[keep])
        index = (jy * side + jx) * nz + iz
        n_occupied = len(occupied_keys)
        return index[:n_occupied][keep[:n_occupied]], index[n_occupied:][keep[n_occupied:]]

    def _apply(self, occupied: np.ndarray, free: np.ndarray) -> None:
        """Step 5: eq. 2 on the given cells (flat storage indices, disjoint, each once), clamped."""
        cfg = self._config
        flat = self._logodds.reshape(-1)
        observed = self._observed.reshape(-1)
        limit = cfg.logodds_limit
        for cells, p in ((occupied, cfg.p_occupied), (free, cfg.p_free)):
            if len(cells):
                flat[cells] = np.clip(flat[cells] + (logodds(p) - self._prior_logodds), -limit, limit)
                observed[cells] = True

    # ------------------------------------------------------------------ views
    def views(self) -> GridViews:
        """The egocentric grid at the current pose (nearest storage cell per egocentric cell)."""
        logodds_ego, observed = self._sampled()
        probability = probability_of(logodds_ego)
        entropy = binary_entropy_bits(probability)
        return GridViews(
            pose=self._pose,
            logodds=logodds_ego,
            probability=probability,
            entropy_bits=entropy,
            observed=observed,
            top_probability=probability.max(axis=2),
            column_entropy_bits=entropy.sum(axis=2),
            column_observed=observed.any(axis=2),
        )

    def top_view(self) -> TopView:
        """The top view and its observed columns alone, as :meth:`views` computes them (cheaper: no
        entropy)."""
        logodds_ego, observed = self._sampled()
        return TopView(self._pose, probability_of(logodds_ego).max(axis=2), observed.any(axis=2))

    def _sampled(self) -> tuple[np.ndarray, np.ndarray]:
        """The egocentric (N_y, N_x, N_z) log-odds and observed flags: the nearest storage cell of each."""
        nx, ny, nz = self._config.size_cells
        columns = self._sample_xy.reshape(-1)
        logodds_ego = self._logodds.reshape(-1, nz)[columns].reshape(ny, nx, nz)
        observed = self._observed.reshape(-1, nz)[columns].reshape(ny, nx, nz)
        return logodds_ego, observed

    def cell_centres(self) -> np.ndarray:
        """(N_y, N_x, N_z, 3) cell centres [m] in gaze_grid (C-order = the voxel cloud's point order)."""
        cfg = self._config
        nx, ny, nz = cfg.size_cells
        z = cfg.z_min_m + (np.arange(nz) + 0.5) * cfg.resolution_z_m
        centres = np.empty((ny, nx, nz, 3))
        centres[..., 0] = self._ego_x[:, :, None]
        centres[..., 1] = self._ego_y[:, :, None]
        centres[..., 2] = z[None, None, :]
        return centres


#: How far [ns] before an iteration boundary a stamp still reaches it: covers the nanosecond rounding of
#: camera periods (30 frames of round(1e9 / 30) ns end 10 ns before 1 s) and a little stamp jitter, far
#: below half a frame period of any camera up to several hundred Hz.
ITERATION_TOLERANCE_NS = 1_000_000


@dataclass
class IterationClock:
    """The map's iteration clock: which integrated scans close an iteration (the paper's cycle: map, plan,
    gaze), measured in message time (the scans' stamps), so that a live run, a bag replay
    and a lockstep experiment count iterations alike.

    Rule, for the stamp ``s`` of each *integrated* scan, with period ``P = period_ns`` and tolerance
    ``tol = ITERATION_TOLERANCE_NS``:

    1. the first scan (``boundary_ns`` None) closes iteration 1 at once; the next boundary is ``s + P``;
    2. a stamp that jumps back (``s < newest_ns - P``: a looping bag, a clock reset) restarts the clock:
       it closes an iteration at once and the next boundary is ``s + P``;
    3. a stamp that reaches the next boundary (``s >= boundary_ns - tol``) closes an iteration; the next
       boundary is the first ``boundary_ns + k P`` (k >= 1) with ``s < boundary_ns + k P - tol`` (after a
       gap longer than a period the boundaries passed are skipped, they stay on the same lattice);
    4. any other stamp (inside the iteration, or a little older than the newest) closes nothing.

    ``P = 0`` closes an iteration on every scan. Pure Python, no ROS.

    Attributes:
        period_ns: iteration period [ns] (>= 0).
        boundary_ns: the next boundary [ns] (None before the first scan).
        newest_ns: newest stamp seen [ns] (None before the first scan).
        iterations: iterations closed so far.
        restarts: clock restarts (rule 2).
    """

    period_ns: int
    boundary_ns: int | None = None
    newest_ns: int | None = None
    iterations: int = 0
    restarts: int = 0

    def __post_init__(self) -> None:
        if self.period_ns < 0:
            raise ValueError(f"period_ns must be >= 0, got {self.period_ns}")

    def tick(self, stamp_ns: int) -> bool:
        """Account for one integrated scan at ``stamp_ns`` [ns]; True when it closes an iteration."""
        period, tolerance = self.period_ns, ITERATION_TOLERANCE_NS
        restart = self.newest_ns is not None and stamp_ns < self.newest_ns - period
        if self.boundary_ns is None or restart or period == 0:
            self.restarts += int(restart)
            self.boundary_ns = stamp_ns + period
            closes = True
        elif stamp_ns >= self.boundary_ns - tolerance:
            self.boundary_ns += ((stamp_ns - self.boundary_ns + tolerance) // period + 1) * period
            closes = True
        else:
            closes = False
        self.newest_ns = stamp_ns if self.newest_ns is None or restart else max(self.newest_ns, stamp_ns)
        self.iterations += int(closes)
        return closes


#: Points per block of the per-point pass: a block's arrays stay in cache, and its matrix product stays
#: below the size at which OpenBLAS splits it over threads (slow on a busy machine).
POINT_BLOCK = 131072


class _Scratch:
    """Named scratch arrays reused from scan to scan (no allocation, no page faults in the hot loop)."""

    def __init__(self) -> None:
        self._buffers: dict[str, np.ndarray] = {}

    def array(self, name: str, shape: tuple[int, ...], dtype: np.dtype | type) -> np.ndarray:
        """A C-contiguous array of ``shape`` and ``dtype`` (contents undefined), reusing ``name``'s buffer."""
        size = math.prod(shape)
        buffer = self._buffers.get(name)
        if buffer is None or buffer.dtype != dtype or buffer.size < size:
            buffer = self._buffers[name] = np.empty(max(size, 1), dtype=dtype)
        return buffer[:size].reshape(shape)


#: An empty set of flat storage indices.
_NO_CELLS = np.zeros(0, dtype=np.int64)
_NO_CELLS.flags.writeable = False


def _decode(keys: np.ndarray, low: np.ndarray, width: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lattice cells ``(x, y, z)`` (int64 arrays) of local-lattice keys ``(y w_x + x) w_z + z`` of the
    box with low corner ``low`` and size ``width`` (x, y, z)."""
    keys = np.asarray(keys, dtype=np.int64)
    rest, z = np.divmod(keys, int(width[2]))
    y, x = np.divmod(rest, int(width[0]))
    return x + int(low[0]), y + int(low[1]), z + int(low[2])


def _shifted(array: np.ndarray, shift_x: int, shift_y: int, fill) -> np.ndarray:
    """``out[jy, jx] = array[jy + shift_y, jx + shift_x]``; cells shifted in take ``fill``."""
    side_y, side_x = array.shape[:2]
    out = np.full_like(array, fill)
    if abs(shift_x) >= side_x or abs(shift_y) >= side_y:
        return out
    src_y = slice(max(shift_y, 0), side_y + min(shift_y, 0))
    dst_y = slice(max(-shift_y, 0), side_y + min(-shift_y, 0))
    src_x = slice(max(shift_x, 0), side_x + min(shift_x, 0))
    dst_x = slice(max(-shift_x, 0), side_x + min(-shift_x, 0))
    out[dst_y, dst_x] = array[src_y, src_x]
    return out
