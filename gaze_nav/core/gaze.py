"""Where to gaze: entropy maxima along the timed path (paper: "Map uncertainty along trajectory",
"Where to gaze", eq. 5, eq. 6, Fig. 3, 4, 5) and the paper's two baselines.

Everything here works in the egocentric grid frame (``gaze_grid``, z up): the caller transforms the
path, the goal and the head into that frame and the chosen point back out. Entropies are in bits.

Pipeline of the ``active`` strategy:

1. ``EntropyGrid``: the per-cell binary entropy ``h(x, y, z)`` (eq. 4) on the grid's lattice, rebuilt
   from cell-centre coordinates (``entropy_grid_from_cells``), never from the point order alone.
2. ``entropy_profile``: ``H(c(t))`` (eq. 5, ``H = sum_z h``) along the path parameterised in time.
   The polyline is cut at every cell boundary it crosses and sampled at the middle of each piece,
   so every column the path crosses is sampled exactly (no step size can skip a corner).
3. ``window_maxima``: windows ``[window_start_s + w d, window_start_s + (w + 1) d)`` and per window
   ``t*(w) = argmax H(c(t))`` (eq. 6); the first ``window_start_s`` (paper: 3 s) is skipped, it is
   too close to the robot to be seen. Ties go to the earliest sample.
4. ``select_candidate``: the first window maximum with ``H > uncertainty_threshold_bits``
   (TH_uncertain) "giving priority to closer points"; when none qualifies, the target (goal).
5. ``gaze_height``: the Fig. 5 rule. **Region separation rule:** a layer belongs to a
   high-uncertainty region when ``h(z) >= region_level * max_z h`` (default 0.5: half the column's
   maximum); regions are maximal runs of consecutive such layers. The gaze height is the
   h-weighted centre of mass of the region with the largest total ``sum h`` (ties: the lowest
   region, because low obstacles are the ones a humanoid's head misses, paper Fig. 8). A relative
   level makes the rule scale free: a constant column is one region whose centre is the column's
   middle (``argmax`` would land on a limit), and two maxima separated by a dip below half the
   maximum are two regions, so the gaze goes into one of them (the plain centre of mass lands in
   the certain dip between them).

Beyond the paper: ``info_gain`` scores whole views by expected entropy reduction along the swept
footprint (:mod:`gaze_nav.core.info_gain`, which needs the robot's and the neck's pose and is called by
the node); here it is a known strategy whose selector yields the window maxima (its candidates too) and
the goal fallback.

Baselines: ``target`` (always the goal, at ``target_height_m``) and ``random`` (pan and tilt drawn
uniformly within the neck's joint limits from a seeded generator, turned into a point
``random_distance_m`` from the head along that view direction).

Metric: ``path_entropy_bits`` = mean over the path's columns of the mean over z of h (Fig. 9).

Defaults (the paper gives neither number):

* ``window_s = 3.0`` s. The path runs at 1 cell/s (0.15 m/s), so a window is 3 cells = 0.45 m of
  path, shorter than the robot's 0.60 m footprint: every footprint-long stretch the robot's body will
  occupy holds at least one candidate, so no stretch of the path is left unrepresented, while the
  candidates stay farther apart than one cell (a single gaze with the ~60 deg x 45 deg view covers
  more than a metre of path at 2 m, so finer windows only add near-duplicate candidates). It also
  equals the paper's 3 s window start, so the windows are a regular 3 s grid from the robot.
* ``uncertainty_threshold_bits = 2.0``: 40 % of a column's maximum ``n_z = 5`` bits, i.e. a mean
  of 0.4 bit per cell. That is what is left in a column with two never-seen layers (1 bit each) and
  three well observed ones, or in a column observed only a handful of times (a free cell reaches
  0.40 bit after 6 observations with P_free = 0.4, an occupied one 0.38 bit after 3 with
  P_occupied = 0.7). Below it the column is considered known and the gaze moves on. For scale, the
  paper's Fig. 9 reports a path mean of 0.35 bit/cell with random gaze and 0.15 with active gaze at
  t = 7: a column is gazed at while it is less known than the random baseline's average path cell,
  and once every window is below 0.4 bit/cell the gaze goes to the target.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from gaze_nav.core.kobian import NECK_PITCH_LIMITS_RAD, NECK_YAW_LIMITS_RAD

#: Strategies: the paper's active gaze, its two baselines and the information-gain gaze.
STRATEGIES = ("active", "target", "random", "info_gain")

#: Entropy of a cell never observed (prior P = 0.5) [bit]: used for cells missing from the cloud.
UNKNOWN_CELL_BITS = 1.0

_LATTICE_TOLERANCE = 0.05  # fraction of the spacing a coordinate may be off its lattice point
_MERGE_TOLERANCE_M = 1e-4  # coordinates closer than this are the same lattice value
_MAX_FILL_FACTOR = 8  # a cloud may describe at most this many times more cells than it has points


@dataclass(frozen=True, eq=False)
class EntropyGrid:
    """Per-cell entropy on a regular lattice in the grid frame.

    ``h_bits[iy, ix, iz]`` is the binary entropy of the cell [bit, 0..1]; the centre of cell
    ``(ix, iy)`` is ``(x0_m + ix * resolution_m, y0_m + iy * resolution_m)`` and layer ``iz`` is
    centred at height ``z_centres_m[iz]`` [m]. ``missing_cells`` counts cells absent from the cloud
    the grid was built from (filled with ``UNKNOWN_CELL_BITS``). ``probability`` (same shape, optional)
    is the cells' occupancy probability (missing cells: the prior 0.5), used by the recovery gaze.
    """

    h_bits: np.ndarray
    x0_m: float
    y0_m: float
    resolution_m: float
    z_centres_m: np.ndarray
    missing_cells: int = 0
    probability: np.ndarray | None = None
    column_bits: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.h_bits.ndim != 3 or min(self.h_bits.shape) < 1:
            raise ValueError(f"h_bits must be a non-empty (ny, nx, nz) array, got shape {self.h_bits.shape}")
        if self.z_centres_m.shape != (self.h_bits.shape[2],):
            raise ValueError("z_centres_m must have one height per layer")
        if not self.resolution_m > 0.0:
            raise ValueError(f"resolution_m must be positive, got {self.resolution_m}")
        if self.probability is not None and self.probability.shape != self.h_bits.shape:
            raise ValueError("probability must have the shape of h_bits")
        object.__setattr__(self, "column_bits", self.h_bits.sum(axis=2))  # eq. 5: H(x, y)

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(ny, nx, nz)``."""
        ny, nx, nz = self.h_bits.shape
        return ny, nx, nz

    def lattice_coords(self, xy_m: np.ndarray) -> np.ndarray:
        """Continuous column coordinates (N, 2) ``(u, v)``: cell ``(ix, iy)`` spans
        ``[ix - 0.5, ix + 0.5) x [iy - 0.5, iy + 0.5)``."""
        xy_m = np.asarray(xy_m, dtype=float).reshape(-1, 2)
        return np.column_stack(
            ((xy_m[:, 0] - self.x0_m) / self.resolution_m, (xy_m[:, 1] - self.y0_m) / self.resolution_m)
        )

    def column_index(self, xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Column indices ``(ix, iy, inside)`` of points (N, 2) [m]; outside points get index -1."""
        uv = self.lattice_coords(xy_m)
        ix = np.floor(uv[:, 0] + 0.5).astype(np.int64)
        iy = np.floor(uv[:, 1] + 0.5).astype(np.int64)
        ny, nx, _ = self.shape
        inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        return np.where(inside, ix, -1), np.where(inside, iy, -1), inside

    def column_centre_m(self, ix: int, iy: int) -> tuple[float, float]:
        """Centre ``(x, y)`` [m] of column ``(ix, iy)``."""
        return self.x0_m + ix * self.resolution_m, self.y0_m + iy * self.resolution_m


def _lattice_indices(values: np.ndarray, spacing_m: float | None, axis: str) -> np.ndarray:
    """Indices of coordinates on a lattice ``min + k * spacing``; ValueError when off the lattice."""
    origin = float(values.min())
    if spacing_m is None:
        if float(values.max()) - origin > _MERGE_TOLERANCE_M:
            raise ValueError(f"cannot infer the cell spacing along {axis}")
        return np.zeros(values.shape, dtype=np.int64)
    scaled = (values - origin) / spacing_m
    index = np.rint(scaled).astype(np.int64)
    off = np.abs(scaled - index).max()
    if off > _LATTICE_TOLERANCE:
        raise ValueError(f"{axis} coordinates are not on a regular lattice (off by {off:.2f} cells)")
    return index


def _min_spacing(values: np.ndarray) -> float | None:
    """Smallest gap [m] between distinct coordinate values, None if all are equal."""
    gaps = np.diff(np.sort(values))  # repeated values give gaps of 0, dropped below (a sort beats np.unique)
    gaps = gaps[gaps > _MERGE_TOLERANCE_M]
    return float(gaps.min()) if gaps.size else None


def entropy_grid_from_cells(
    x_m: np.ndarray, y_m: np.ndarray, z_m: np.ndarray, h_bits: np.ndarray,
    probability: np.ndarray | None = None,
) -> EntropyGrid:
    """Rebuild the entropy grid from cell centres (1-D arrays, one entry per cell) [m, bit].

    ``probability`` (optional, one per cell, in [0, 1]) is kept as :attr:`EntropyGrid.probability`.

    The lattice comes from the coordinates themselves: the xy spacing is the smallest gap between
    distinct x or y values (the cells are square), the z spacing the smallest gap between distinct z
    values, the origin the smallest coordinate. Cells absent from the input are filled with
    ``UNKNOWN_CELL_BITS``. Raises ValueError for empty or mismatched arrays, non-finite values,
    entropies outside [0, 1] bit, coordinates off a regular lattice, duplicate cells, or a cloud so
    sparse it would describe far more cells than it has points.
    """
    arrays = [np.asarray(a, dtype=float).ravel() for a in (x_m, y_m, z_m, h_bits)]
    names = ["x", "y", "z", "entropy"]
    if probability is not None:
        arrays.append(np.asarray(probability, dtype=float).ravel())
        names.append("probability")
    x, y, z, h = arrays[:4]
    if x.size == 0:
        raise ValueError("no cells")
    if any(a.size != x.size for a in arrays):
        raise ValueError(f"{', '.join(names)} must have the same length")
    for name, a in zip(names, arrays):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"non-finite {name} value")
    if h.min() < -1e-6 or h.max() > 1.0 + 1e-3:
        raise ValueError(f"cell entropy outside [0, 1] bit: [{h.min():.3f}, {h.max():.3f}]")
    if probability is not None and (arrays[4].min() < -1e-6 or arrays[4].max() > 1.0 + 1e-6):
        raise ValueError(f"cell probability outside [0, 1]: [{arrays[4].min():.3f}, {arrays[4].max():.3f}]")
    h = np.clip(h, 0.0, 1.0)
    spacings = [s for s in (_min_spacing(x), _min_spacing(y)) if s is not None]
    spacing_xy = min(spacings) if spacings else None
    if spacing_xy is None:
        raise ValueError("cannot infer the xy cell spacing from a single column")
    ix = _lattice_indices(x, spacing_xy, "x")
    iy = _lattice_indices(y, spacing_xy, "y")
    spacing_z = _min_spacing(z)
    iz = _lattice_indices(z, spacing_z, "z")
    nx, ny, nz = int(ix.max()) + 1, int(iy.max()) + 1, int(iz.max()) + 1
    if nx * ny * nz > _MAX_FILL_FACTOR * x.size:
        raise ValueError(f"cells span a {nx}x{ny}x{nz} lattice, far more than the {x.size} cells given")
    flat = (iy * nx + ix) * nz + iz
    if np.bincount(flat, minlength=nx * ny * nz).max() > 1:  # O(cells); the fill factor bounds the lattice
        raise ValueError("duplicate cells")
    grid = np.full(nx * ny * nz, UNKNOWN_CELL_BITS)
    grid[flat] = h
    p_grid = None
    if probability is not None:
        p_grid = np.full(nx * ny * nz, 0.5)
        p_grid[flat] = np.clip(arrays[4], 0.0, 1.0)
        p_grid = p_grid.reshape(ny, nx, nz)
    z0 = float(z.min())
    z_centres = z0 + np.arange(nz) * (spacing_z if spacing_z is not None else 0.0)
    return EntropyGrid(
        h_bits=grid.reshape(ny, nx, nz),
        x0_m=float(x.min()),
        y0_m=float(y.min()),
        resolution_m=spacing_xy,
        z_centres_m=z_centres,
        missing_cells=nx * ny * nz - x.size,
        probability=p_grid,
    )


@dataclass(frozen=True, eq=False)
class TimedPath:
    """A 2D path in the grid frame: ``xy_m`` (N, 2) [m], ``t_s`` (N,) [s] from the plan time.

    Raises ValueError for non-finite values or times that are not strictly increasing. An empty path
    (N = 0) is allowed: there is then nothing to search along.
    """

    xy_m: np.ndarray
    t_s: np.ndarray

    def __post_init__(self) -> None:
        xy = np.asarray(self.xy_m, dtype=float).reshape(-1, 2)
        t = np.asarray(self.t_s, dtype=float).ravel()
        if xy.shape[0] != t.size:
            raise ValueError(f"{xy.shape[0]} path points but {t.size} times")
        if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(t))):
            raise ValueError("non-finite path point or time")
        if t.size > 1 and not np.all(np.diff(t) > 0.0):
            raise ValueError("path stamps are not strictly increasing")
        object.__setattr__(self, "xy_m", xy)
        object.__setattr__(self, "t_s", t)

    def __len__(self) -> int:
        return int(self.t_s.size)


@dataclass(frozen=True, eq=False)
class EntropyProfile:
    """``H(c(t))`` sampled along a path: one sample per piece of the path inside one column.

    ``t_s`` (M,) [s], ``xy_m`` (M, 2) [m], ``ix``/``iy`` (M,) column indices (-1 outside),
    ``inside`` (M,) bool, ``column_bits`` (M,) H [bit] (NaN outside the grid).
    """

    t_s: np.ndarray
    xy_m: np.ndarray
    ix: np.ndarray
    iy: np.ndarray
    inside: np.ndarray
    column_bits: np.ndarray


def _path_pieces(uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pieces of the polyline ``uv`` (N >= 2, 2) [column units] inside one column each: per piece its
    segment index and the fraction along that segment of its middle, in path order.

    A segment is cut at the fractions ``s`` in [0, 1] at which it crosses a column boundary (with 0 and 1);
    pieces between equal fractions (a boundary crossed at a vertex) or shorter than 1e-12 are dropped."""
    n = len(uv) - 1
    segments, fractions = [np.arange(n), np.arange(n)], [np.zeros(n), np.ones(n)]
    for axis in range(2):
        a, b = uv[:-1, axis] + 0.5, uv[1:, axis] + 0.5  # boundaries at integer values between a and b
        first = np.floor(np.minimum(a, b)) + 1.0
        count = np.where(b == a, 0, np.maximum(0.0, np.ceil(np.maximum(a, b)) - first)).astype(np.int64)
        segment = np.repeat(np.arange(n), count)
        k = first[segment] + (np.arange(segment.size) - np.repeat(np.cumsum(count) - count, count))
        segments.append(segment)
        fractions.append((k - a[segment]) / (b[segment] - a[segment]))
    segment, s = np.concatenate(segments), np.clip(np.concatenate(fractions), 0.0, 1.0)
    order = np.lexsort((s, segment))
    segment, s = segment[order], s[order]
    distinct = np.ones(s.size, dtype=bool)
    distinct[1:] = (segment[1:] != segment[:-1]) | (s[1:] != s[:-1])
    segment, s = segment[distinct], s[distinct]
    same = segment[1:] == segment[:-1]
    low, high = s[:-1][same], s[1:][same]
    keep = high - low > 1e-12
    return segment[:-1][same][keep], (0.5 * (low + high))[keep]


def entropy_profile(grid: EntropyGrid, path: TimedPath) -> EntropyProfile:
    """Sample ``H(c(t))`` along ``path`` (grid frame): the path is cut at every column boundary and
    each piece sampled at its middle (position and time linearly interpolated), so every column the
    path crosses gets a sample and no two columns share one. A one-pose path is one sample."""
    if len(path) == 0:
        empty = np.zeros(0)
        return EntropyProfile(empty, np.zeros((0, 2)), empty.astype(np.int64), empty.astype(np.int64),
                              empty.astype(bool), empty)
    if len(path) == 1:
        xy, t = path.xy_m.copy(), path.t_s.copy()
    else:
        segment, mid = _path_pieces(grid.lattice_coords(path.xy_m))
        xy = path.xy_m[segment] + mid[:, None] * (path.xy_m[segment + 1] - path.xy_m[segment])
        t = path.t_s[segment] + mid * (path.t_s[segment + 1] - path.t_s[segment])
    ix, iy, inside = grid.column_index(xy)
    bits = np.full(t.size, np.nan)
    bits[inside] = grid.column_bits[iy[inside], ix[inside]]
    return EntropyProfile(t, xy, ix, iy, inside, bits)


def gaze_height(
    h_bits: np.ndarray, z_centres_m: np.ndarray, region_level: float = 0.5, fallback_z_m: float = 0.5
) -> float:
    """Gaze height [m] in one column (paper Fig. 5): the h-weighted centre of mass of the connected
    high-uncertainty region with the largest total entropy.

    A layer is "high" when ``h >= region_level * max(h)``; regions are maximal runs of high layers;
    ties in total go to the lowest region. A column without any uncertainty returns ``fallback_z_m``.
    """
    h = np.clip(np.asarray(h_bits, dtype=float).ravel(), 0.0, None)
    z = np.asarray(z_centres_m, dtype=float).ravel()
    if h.size == 0 or h.size != z.size:
        raise ValueError("one entropy per layer height is needed")
    peak = float(h.max())
    if not peak > 0.0:
        return float(fallback_z_m)
    high = h >= region_level * peak - 1e-12
    edges = np.diff(np.concatenate(([0], high.astype(np.int8), [0])))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    totals = [h[a:b].sum() for a, b in zip(starts, stops)]
    best = int(np.argmax(totals))
    a, b = starts[best], stops[best]
    return float((h[a:b] * z[a:b]).sum() / h[a:b].sum())


@dataclass(frozen=True)
class GazeCandidate:
    """The maximum of ``H(c(t))`` in one window (eq. 6).

    ``window`` index w, ``t_s`` = t*(w) [s], ``column`` ``(ix, iy)``, ``column_bits`` H [bit],
    ``point_m`` = (column centre x, y, Fig. 5 gaze height) [m] in the grid frame.
    """

    window: int
    t_s: float
    column: tuple[int, int]
    column_bits: float
    point_m: tuple[float, float, float]


def window_maxima(
    grid: EntropyGrid,
    profile: EntropyProfile,
    window_start_s: float,
    window_s: float,
    region_level: float = 0.5,
    fallback_z_m: float = 0.5,
) -> list[GazeCandidate]:
    """Eq. 6: per window ``[window_start_s + w d, window_start_s + (w + 1) d)`` (d = ``window_s``),
    the sample with the largest H among those inside the grid (the earliest on ties). Samples before
    ``window_start_s`` are ignored; windows without a sample inside the grid give no candidate."""
    if not window_s > 0.0:
        raise ValueError(f"window_s must be positive, got {window_s}")
    valid = profile.inside & (profile.t_s >= window_start_s)
    if not np.any(valid):
        return []
    index = np.flatnonzero(valid)
    windows = np.floor((profile.t_s[index] - window_start_s) / window_s).astype(np.int64)
    candidates = []
    for w in np.unique(windows):
        members = index[windows == w]
        k = int(members[np.argmax(profile.column_bits[members])])
        ix, iy = int(profile.ix[k]), int(profile.iy[k])
        cx, cy = grid.column_centre_m(ix, iy)
        cz = gaze_height(grid.h_bits[iy, ix], grid.z_centres_m, region_level, fallback_z_m)
        candidates.append(
            GazeCandidate(int(w), float(profile.t_s[k]), (ix, iy), float(profile.column_bits[k]),
                          (cx, cy, cz))
        )
    return candidates


def select_candidate(candidates: Sequence[GazeCandidate], threshold_bits: float) -> int | None:
    """Index of the first candidate (earliest window) with ``H > threshold_bits``, None if none.

    "First" is by window, i.e. by time along the path, not by order in the sequence."""
    qualifying = [i for i, c in enumerate(candidates) if c.column_bits > threshold_bits]
    return min(qualifying, key=lambda i: candidates[i].window) if qualifying else None


def path_entropy_bits(grid: EntropyGrid, path: TimedPath) -> float:
    """Mean cell entropy along the path [bit] (paper Fig. 9): the mean over the distinct columns the
    path crosses (inside the grid) of the mean over z of h. NaN when no column is crossed."""
    profile = entropy_profile(grid, path)
    if not np.any(profile.inside):
        return math.nan
    _, nx, nz = grid.shape
    flat = np.unique(profile.iy[profile.inside] * nx + profile.ix[profile.inside])
    return float(grid.column_bits.ravel()[flat].mean() / nz)


@dataclass(frozen=True)
class RandomGaze:
    """A random-baseline draw: neck ``pan_rad`` (left positive), ``tilt_rad`` (down positive) and
    the resulting point [m] in the frame the head position was given in."""

    pan_rad: float
    tilt_rad: float
    point_m: tuple[float, float, float]


def random_gaze(
    rng: np.random.Generator,
    yaw_limits_rad: tuple[float, float],
    pitch_limits_rad: tuple[float, float],
    head_position_m: Sequence[float],
    base_yaw_rad: float,
    distance_m: float,
) -> RandomGaze:
    """Random gaze baseline: pan ~ U(yaw limits), tilt ~ U(pitch limits) (tilt positive = looking
    down), relative to the base heading ``base_yaw_rad`` [rad]; the point lies ``distance_m`` from
    the head along that direction, in the (z-up) frame of ``head_position_m``."""
    pan = float(rng.uniform(*yaw_limits_rad))
    tilt = float(rng.uniform(*pitch_limits_rad))
    heading = base_yaw_rad + pan
    direction = np.array(
        [math.cos(tilt) * math.cos(heading), math.cos(tilt) * math.sin(heading), -math.sin(tilt)]
    )
    point = np.asarray(head_position_m, dtype=float) + distance_m * direction
    return RandomGaze(pan, tilt, (float(point[0]), float(point[1]), float(point[2])))


@dataclass(frozen=True)
class GazeConfig:
    """Gaze settings. Angles in radians, heights and distances in metres, entropies in bits."""

    strategy: str = "active"
    window_start_s: float = 3.0
    window_s: float = 3.0
    uncertainty_threshold_bits: float = 2.0
    region_level: float = 0.5
    target_height_m: float = 0.5
    neck_yaw_limits_rad: tuple[float, float] = NECK_YAW_LIMITS_RAD
    neck_pitch_limits_rad: tuple[float, float] = NECK_PITCH_LIMITS_RAD
    random_distance_m: float = 2.0

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {STRATEGIES}, got {self.strategy!r}")
        if not self.window_s > 0.0:
            raise ValueError("window_s must be positive")
        if not 0.0 < self.region_level <= 1.0:
            raise ValueError("region_level must be in (0, 1]")
        if not self.random_distance_m > 0.0:
            raise ValueError("random_distance_m must be positive")
        for name in ("neck_yaw_limits_rad", "neck_pitch_limits_rad"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ValueError(f"{name} must be (lower, upper) with lower <= upper")


@dataclass(frozen=True)
class GazeDecision:
    """The chosen gaze point [m] in the grid frame and why.

    ``source``: ``"candidate"`` (a window maximum, ``chosen`` its index in ``candidates``),
    ``"goal"``, ``"path_end"`` (no goal known) or ``"random"``; ``random`` holds the pan/tilt draw.
    """

    point_m: tuple[float, float, float]
    source: str
    candidates: tuple[GazeCandidate, ...] = ()
    chosen: int | None = None
    random: RandomGaze | None = None


class GazeSelector:
    """Takes gaze decisions with one ``GazeConfig``; owns the seeded generator of ``random``."""

    def __init__(self, config: GazeConfig, seed: int = 0) -> None:
        self.config = config
        self._rng = np.random.default_rng(seed)

    def candidates(self, grid: EntropyGrid, path: TimedPath | None) -> list[GazeCandidate]:
        """Window maxima of ``H(c(t))`` along ``path`` (empty without a path)."""
        if path is None or len(path) == 0:
            return []
        c = self.config
        return window_maxima(grid, entropy_profile(grid, path), c.window_start_s, c.window_s,
                             c.region_level, c.target_height_m)

    def decide(
        self,
        grid: EntropyGrid,
        path: TimedPath | None,
        goal_xy_m: Sequence[float] | None,
        head_position_m: Sequence[float] | None = None,
        base_yaw_rad: float | None = None,
    ) -> GazeDecision | None:
        """One gaze decision, everything in the grid frame.

        ``goal_xy_m`` is the goal (target) position, None if unknown; ``head_position_m`` and
        ``base_yaw_rad`` are needed by ``random`` only (ValueError without them). Without a goal the
        target fallback is the path's end; None means there is nothing to gaze at (hold).
        """
        c = self.config
        candidates = tuple(self.candidates(grid, path))
        if c.strategy == "random":
            if head_position_m is None or base_yaw_rad is None:
                raise ValueError("the random strategy needs the head position and the base yaw")
            draw = random_gaze(self._rng, c.neck_yaw_limits_rad, c.neck_pitch_limits_rad,
                               head_position_m, base_yaw_rad, c.random_distance_m)
            return GazeDecision(draw.point_m, "random", candidates, None, draw)
        if c.strategy == "active":
            chosen = select_candidate(candidates, c.uncertainty_threshold_bits)
            if chosen is not None:
                return GazeDecision(candidates[chosen].point_m, "candidate", candidates, chosen)
        if goal_xy_m is not None:
            goal = (float(goal_xy_m[0]), float(goal_xy_m[1]), c.target_height_m)
            return GazeDecision(goal, "goal", candidates)
        if path is not None and len(path) > 0:
            end = path.xy_m[-1]
            return GazeDecision((float(end[0]), float(end[1]), c.target_height_m), "path_end", candidates)
        return None
