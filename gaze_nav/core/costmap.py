"""The planner's probabilistic costmap: top-view occupancy probabilities dilated by the footprint.

Paper, "Trajectory planning": the grid is kept probabilistic (cells are never classified into free
and occupied); "the grid can be dilated by taking for each grid cell the maximum of occupancy
probability in the robot's area around that cell", so that the robot is a point (one cell).

- Input values follow ``nav_msgs/OccupancyGrid``: 0..100 = probability in percent, -1 = never
  observed. Never-observed cells count as the prior ``unknown_p`` (paper: 0.5).
- Outside the grid nothing is known, so cells there count as ``unknown_p`` too.

Footprint models (``footprint_model``)
    ``oriented`` (planner_node's default): the square footprint at the heading of each step, as Smac's
    oriented footprint check does, on the cells. Among the planner's evenly spaced headings a quarter turn
    maps the square onto itself, so 24 headings give 6 orientations (:func:`heading_period`); per
    orientation the dilated value of a cell is the highest probability among the cells whose centre lies in
    the square of half-side ``footprint_m / 2 + footprint_margin_m`` turned to it about the cell's centre
    (:func:`dilate_oriented`, ``cv2.dilate``: the same values as ``ndimage.maximum_filter``, six times
    faster), kept in :attr:`Costmap.headings`. The planner checks a step on the orientations it passes
    through and a turn on the spot on every heading it sweeps, and near obstacles the square at the exact
    pose against the raw lethal cells (:attr:`Costmap.raw`; :mod:`gaze_nav.core.planner`);
    :attr:`Costmap.probability` is the lower envelope, the least over the orientations (what the
    cell-graph bounds, the reachability check and ``/planner/costmap`` use: a cell no heading can take is
    blocked in it). With 0.60 m and a margin of half a cell (0.075 m) the square has 25 cells at every
    orientation: along the axes the 5 x 5 window, so the robot's side may pass 0.375 m from a cell centre
    where the disc below keeps 0.43 m all round (on the generated rooms' perfect maps the planner's path
    is 1.15 x the ground-truth route instead of 1.21). Turning the head changes nothing: the orientations
    are the planner's headings on the odom-aligned lattice (:func:`align_to_odom`).
    ``disc``: probabilistic dilation by distance. The dilated value of a cell is the highest
    probability among the cells whose centre lies within the footprint's inscribed radius
    ``footprint_m / 2`` of its centre (a disc max filter: ``ndimage.maximum_filter`` with a disc
    footprint), so a cell is blocked (``p >= p_walkable``) when a likely-occupied cell lies within the
    inscribed radius. A disc is rotation-invariant: on a grid aligned with odom (:func:`align_to_odom`)
    the blocked world cells do not depend on where the head looks. For 0.60 m on 0.15 m cells the disc
    has radius 2 cells (13 cells), so a 1.1 m gap between two obstacles keeps 3 walkable cells (the
    square window keeps 2, fewer at a head yaw of 45 deg, where its corners reach 0.53 m).
    ``footprint_margin_m`` widens the disc, a margin for where in its cell an obstacle lies and for the square
    footprint's corners (0.13 m gives radius 0.43 m, the square's circumscribed radius, so a turn in place
    is safe anywhere: 25 cells); the 1.1 m gap keeps its 3 walkable cells. Measured in lockstep
    walks (active gaze, 2 seeds x 30 iterations): with the bare inscribed radius the robot's square
    footprint touched an obstacle in 2 of 2 corridor and 2 of 2 clutter runs, with a margin of half a cell
    (0.075 m, 21 cells) in none (as with the square window on the odom-aligned grid).
    ``square``: the paper's window, a square of side ``footprint_m`` centred on the cell's centre; the
    cells it overlaps are the offsets ``-r..r`` in x and y with ``r = ceil(footprint_m / (2
    resolution_m) + 1/2) - 1`` (0.60 m on 0.15 m: r = 2, a 5 x 5 window).

Inflation cost (Nav2 ``inflation_layer`` style, both models)
    Beyond the blocked band, a cost per metre decays with the distance ``d`` [m] from the cell's centre
    to the nearest *lethal* cell centre (raw ``p >= p_walkable``, before dilation):
    ``extra(d) = inflation_cost_scale * exp(-(d - r_inscribed) / inflation_decay_m)`` for
    ``r_inscribed < d <= inflation_radius_m``, 0 beyond (``scipy.ndimage.distance_transform_edt``).
    The planner adds it to the paper's ``exp(cost_gain p)``, so paths keep off walls where there is
    room and still pass gaps where there is not; it never blocks (``P_walkable`` keeps its meaning).
    ``inflation_cost_scale = 0`` gives the paper's cost.

Seen before walked on (``known``: :class:`KnownSpace`)
    The paper's planner walks through never-observed space (the prior 0.5 is walkable), and near the robot
    that is where low obstacles hide: a level head 1.25 m up sees the floor only from about 2.9 m, so the
    lower layers of the columns in front (a stool, a chair's seat and legs) stay at the prior until the
    gaze goes down. In lockstep walks of generated rooms (active gaze) the walk collisions examined (a
    chair, a stool) happened on paths planned through the obstacle's cells while their top view was still
    0.4-0.5: the active gaze had looked at the other side, the replanned path flipped into them. With
    ``known``, :attr:`Costmap.unseen` marks the cells whose footprint reach (the dilation's disc or
    window) holds a cell near the robot whose raw probability is ``>= known.free_p`` (not seen free), the
    robot's own reach and the start's surroundings (``start_radius_m``) exempt (:func:`unseen_cells`); the
    planner does not start walking a path through them (:mod:`gaze_nav.core.planner`, "Seen before walked
    on"). The probabilities themselves are not changed.

World alignment
    The egocentric grid turns with the head. :func:`align_to_odom` puts its cells back on a lattice
    aligned with odom whose cell centres are the integer multiples of the resolution (the occupancy
    store's own lattice, :mod:`gaze_nav.core.occupancy`): each egocentric cell goes to the lattice cell
    nearest its centre, which is exactly the store cell it was sampled from, so the values are the
    store's, bit for bit. The few lattice cells inside the grid that no egocentric cell sampled (at a
    yaw of 45 deg about 17 % of them) take the value of the egocentric cell that covers their centre;
    the message has no value for them, so at such yaws the blocked world cells can differ from those at
    0 deg by a few percent (7.7 % of the blocked cells at 45 deg in the test's scene, up to 9.8 % of an
    oriented square's; at multiples of 90 deg they are the same). The lattice cells of the bounding box
    outside the turned grid are
    outside the map (:attr:`Costmap.inside`: never walkable, as beyond the egocentric grid's border).
    Exact world-fixed values everywhere would need the store's own top view (the occupancy node
    publishing an odom-aligned grid); this alignment keeps ``/occupancy/grid`` the only map topic.

Pure numpy/scipy, arrays indexed ``[iy, ix]`` (x along the width), no ROS.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

__all__ = [
    "FOOTPRINT_MODELS",
    "Costmap",
    "InflationConfig",
    "KnownSpace",
    "align_to_odom",
    "build_costmap",
    "dilate",
    "dilate_disc",
    "dilate_oriented",
    "disc_offsets",
    "footprint_radius_cells",
    "footprint_reach_m",
    "heading_period",
    "inflation_cost",
    "require_known",
    "square_offsets",
    "unseen_cells",
    "values_to_probability",
]

#: Prior occupancy probability of a never-observed cell (paper: p(O) = 0.5).
UNKNOWN_P = 0.5
#: The selectable footprint models (see the module docstring).
FOOTPRINT_MODELS = ("oriented", "disc", "square")


def values_to_probability(values: np.ndarray, unknown_p: float = UNKNOWN_P) -> np.ndarray:
    """OccupancyGrid values (int, 0..100 percent, -1 unknown) → probabilities in [0, 1] (float64).

    Raises:
        ValueError: if a value lies outside -1..100 (naming the first offending value).
    """
    values = np.asarray(values)
    bad = (values < -1) | (values > 100)
    if np.any(bad):
        first = int(values[bad].flat[0])
        raise ValueError(f"occupancy values must be -1 (unknown) or 0..100, got {first}")
    p = values.astype(np.float64) / 100.0
    p[values < 0] = unknown_p
    return p


def _check_sizes(footprint_m: float, resolution_m: float) -> None:
    if not (math.isfinite(footprint_m) and footprint_m > 0.0):
        raise ValueError(f"footprint_m must be finite and > 0, got {footprint_m}")
    if not (math.isfinite(resolution_m) and resolution_m > 0.0):
        raise ValueError(f"resolution_m must be finite and > 0, got {resolution_m}")


def footprint_radius_cells(footprint_m: float, resolution_m: float) -> int:
    """Half-width ``r`` [cells] of the window of cells a ``footprint_m`` square centred on a cell overlaps.

    A cell at offset ``o`` spans ``[(o - 1/2) res, (o + 1/2) res]``; it overlaps the open square
    ``(-f/2, f/2)`` iff ``(o - 1/2) res < f/2``.
    """
    _check_sizes(footprint_m, resolution_m)
    return max(0, int(math.ceil(footprint_m / (2.0 * resolution_m) + 0.5 - 1e-9)) - 1)


def disc_offsets(radius_m: float, resolution_m: float) -> np.ndarray:
    """(2R+1, 2R+1) bool disc: the offsets whose centre lies within ``radius_m`` of the centre cell's."""
    reach = int(math.floor(radius_m / resolution_m + 1e-9))
    o = np.arange(-reach, reach + 1, dtype=np.float64)
    return np.hypot(o[None, :], o[:, None]) * resolution_m <= radius_m + 1e-9


def square_offsets(half_side_m: float, yaw_rad: float, resolution_m: float) -> np.ndarray:
    """(2R+1, 2R+1) bool: the offsets whose centre lies in the square of half-side ``half_side_m`` turned by
    ``yaw_rad`` about the centre cell's centre (its sides along the heading and across it)."""
    reach = int(math.floor(half_side_m * math.sqrt(2.0) / resolution_m + 1e-9))
    o = np.arange(-reach, reach + 1, dtype=np.float64) * resolution_m
    ox, oy = o[None, :], o[:, None]
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    along, across = ox * c + oy * s, -ox * s + oy * c
    return (np.abs(along) <= half_side_m + 1e-9) & (np.abs(across) <= half_side_m + 1e-9)


def footprint_reach_m(footprint_model: str, footprint_m: float, footprint_margin_m: float) -> float:
    """How far from a cell's centre [m] the dilation of ``footprint_model`` reaches: the disc's radius, the
    square window's half diagonal, or the oriented square's (any heading)."""
    if footprint_model == "disc":
        return footprint_m / 2.0 + footprint_margin_m
    if footprint_model == "oriented":
        return (footprint_m / 2.0 + footprint_margin_m) * math.sqrt(2.0)
    return footprint_m / math.sqrt(2.0)


def heading_period(num_headings: int) -> int:
    """Distinct orientations of a square among ``num_headings`` evenly spaced headings (a quarter turn maps a
    square onto itself: ``num_headings / 4`` when 4 divides it)."""
    return num_headings // 4 if num_headings % 4 == 0 else num_headings


def dilate_oriented(probability: np.ndarray, half_side_m: float, resolution_m: float, num_headings: int,
                    outside_p: float = UNKNOWN_P) -> np.ndarray:
    """(P, height, width): per heading ``h < P`` (:func:`heading_period`, yaw ``2 pi h / num_headings``) the max
    of ``probability`` over the cells whose centre lies in the square turned to that heading."""
    p = np.ascontiguousarray(probability, dtype=np.float64)
    out = np.empty((heading_period(num_headings), *p.shape))
    for h, kernel in enumerate(_square_kernels(float(half_side_m), float(resolution_m), int(num_headings))):
        # cv2's grey dilation: the same values as ndimage.maximum_filter (the kernel is point-symmetric), 6x faster
        cv2.dilate(p, kernel, dst=out[h], borderType=cv2.BORDER_CONSTANT, borderValue=float(outside_p))
    return out


@functools.lru_cache(maxsize=8)
def _square_kernels(half_side_m: float, resolution_m: float, num_headings: int) -> tuple[np.ndarray, ...]:
    """The uint8 kernels of :func:`dilate_oriented`, one per heading class (cached per size)."""
    return tuple(square_offsets(half_side_m, 2.0 * math.pi * h / num_headings, resolution_m).astype(np.uint8)
                 for h in range(heading_period(num_headings)))


def dilate(probability: np.ndarray, radius_cells: int, outside_p: float = UNKNOWN_P) -> np.ndarray:
    """Max of ``probability`` over the ``(2r+1)^2`` window around each cell (outside = ``outside_p``)."""
    if radius_cells <= 0:
        return np.array(probability, dtype=np.float64, copy=True)
    size = 2 * radius_cells + 1
    return ndimage.maximum_filter(
        np.asarray(probability, dtype=np.float64), size=size, mode="constant", cval=outside_p
    )


def dilate_disc(probability: np.ndarray, radius_m: float, resolution_m: float,
                outside_p: float = UNKNOWN_P) -> np.ndarray:
    """Max of ``probability`` over the cells whose centre lies within ``radius_m`` (outside = ``outside_p``)."""
    disc = disc_offsets(radius_m, resolution_m)
    if disc.shape[0] <= 1:
        return np.array(probability, dtype=np.float64, copy=True)
    return ndimage.maximum_filter(
        np.asarray(probability, dtype=np.float64), footprint=disc, mode="constant", cval=outside_p
    )


@dataclass(frozen=True)
class InflationConfig:
    """The decaying cost beyond the blocked band (module docstring, "Inflation cost").

    Attributes:
        p_lethal: raw probability from which a cell is an obstacle the cost keeps off (the planner's
            ``p_walkable``).
        cost_scale: extra cost per metre right at the inscribed radius [cost units per m]; 0: none.
        radius_m: no extra cost beyond this distance from a lethal cell centre [m].
        decay_m: e-folding distance of the extra cost [m].
    """

    p_lethal: float = 0.65
    cost_scale: float = 0.0
    radius_m: float = 0.6
    decay_m: float = 0.1

    def __post_init__(self) -> None:
        checks = (
            ("p_lethal", 0.0 < self.p_lethal <= 1.0),
            ("cost_scale", math.isfinite(self.cost_scale) and self.cost_scale >= 0.0),
            ("radius_m", math.isfinite(self.radius_m) and self.radius_m >= 0.0),
            ("decay_m", math.isfinite(self.decay_m) and self.decay_m > 0.0),
        )
        for name, ok in checks:
            if not ok:
                raise ValueError(f"InflationConfig.{name} out of range: {getattr(self, name)!r}")


@dataclass(frozen=True)
class KnownSpace:
    """Near the robot, walk only on space seen free (:attr:`Costmap.unseen`).

    Attributes:
        robot_xy_m: the robot's position (x, y) [m] in the grid's corner frame.
        radius_m: cells whose centre lies within this distance of the robot must be known free [m]; 0: off.
        free_p: a cell is known free when its raw probability is below this (0.5: every layer of its
            column observed, more often free than occupied; never observed = the prior 0.5 is not).
        lethal_p: the raw probability :func:`require_known` raises an unseen cell to (at least).
        start_xy_m: where the robot started walking to its goal (x, y) [m], corner frame; None: nowhere.
        start_radius_m: cells within this distance of ``start_xy_m`` are exempt (the start's surroundings,
            which the head cannot see from there, are taken as free) [m].
    """

    robot_xy_m: tuple[float, float]
    radius_m: float
    free_p: float = 0.5
    lethal_p: float = 0.65
    start_xy_m: tuple[float, float] | None = None
    start_radius_m: float = 0.0

    def __post_init__(self) -> None:
        checks = (
            ("robot_xy_m", len(self.robot_xy_m) == 2 and all(math.isfinite(float(v)) for v in self.robot_xy_m)),
            ("radius_m", math.isfinite(self.radius_m) and self.radius_m >= 0.0),
            ("free_p", 0.0 < self.free_p <= 1.0),
            ("lethal_p", 0.0 < self.lethal_p <= 1.0),
            ("start_xy_m", self.start_xy_m is None or (
                len(self.start_xy_m) == 2 and all(math.isfinite(float(v)) for v in self.start_xy_m))),
            ("start_radius_m", math.isfinite(self.start_radius_m) and self.start_radius_m >= 0.0),
        )
        for name, ok in checks:
            if not ok:
                raise ValueError(f"KnownSpace.{name} out of range: {getattr(self, name)!r}")


def unseen_cells(probability: np.ndarray, resolution_m: float, known: KnownSpace, clear_radius_m: float
                 ) -> np.ndarray:
    """(height, width) bool: the raw cells near the robot that are not known free and not exempt.

    A cell is unseen when its centre lies within ``known.radius_m`` of ``known.robot_xy_m`` and its
    probability is ``>= known.free_p``, unless it is exempt: within ``clear_radius_m`` of the centre of
    the robot's cell (the robot's own reach: it stands there) or within ``known.start_radius_m`` of
    ``known.start_xy_m``. Distances between cell centres (and the two points) [m].
    """
    p = np.asarray(probability, dtype=np.float64)
    if known.radius_m <= 0.0:
        return np.zeros(p.shape, dtype=bool)
    height, width = p.shape
    centres_x = (np.arange(width) + 0.5) * resolution_m
    centres_y = (np.arange(height) + 0.5) * resolution_m

    def distance_to(x: float, y: float) -> np.ndarray:
        return np.hypot(centres_x[None, :] - x, centres_y[:, None] - y)

    rx, ry = float(known.robot_xy_m[0]), float(known.robot_xy_m[1])
    cell_x = (math.floor(rx / resolution_m) + 0.5) * resolution_m
    cell_y = (math.floor(ry / resolution_m) + 0.5) * resolution_m
    near = (distance_to(rx, ry) <= known.radius_m + 1e-9) & (distance_to(cell_x, cell_y) > clear_radius_m + 1e-9)
    if known.start_xy_m is not None and known.start_radius_m > 0.0:
        near &= distance_to(float(known.start_xy_m[0]), float(known.start_xy_m[1])) > known.start_radius_m + 1e-9
    return near & (p >= known.free_p)


def require_known(probability: np.ndarray, resolution_m: float, known: KnownSpace, clear_radius_m: float
                  ) -> np.ndarray:
    """Raw probabilities with the :func:`unseen_cells` raised to ``known.lethal_p`` (never lowered); a new
    float64 array, the input unchanged."""
    p = np.array(probability, dtype=np.float64, copy=True)
    raise_ = unseen_cells(p, resolution_m, known, clear_radius_m)
    p[raise_] = np.maximum(p[raise_], known.lethal_p)
    return p


def inflation_cost(probability: np.ndarray, resolution_m: float, inscribed_m: float,
                   config: InflationConfig) -> np.ndarray:
    """(height, width) extra cost per metre [cost units / m] of each cell (0 where none; formula above).

    Distances are between cell centres, to the nearest cell with raw ``p >= config.p_lethal``; cells
    within ``inscribed_m`` get ``cost_scale`` (they are blocked by the dilation anyway).
    """
    lethal = np.asarray(probability) >= config.p_lethal
    if config.cost_scale == 0.0 or not np.any(lethal):
        return np.zeros(lethal.shape, dtype=np.float64)
    distance = ndimage.distance_transform_edt(~lethal) * resolution_m
    extra = config.cost_scale * np.exp(-np.maximum(distance - inscribed_m, 0.0) / config.decay_m)
    extra[distance > config.radius_m + 1e-9] = 0.0
    return extra


@dataclass(frozen=True)
class Costmap:
    """A dilated probability map ready for planning.

    Attributes:
        probability: (height, width) float64, dilated occupancy probability per cell, indexed
            ``[iy, ix]``; cell ``(ix, iy)`` covers ``[ix, ix+1) x [iy, iy+1)`` cells (times
            ``resolution_m``) of the grid's corner frame (origin at cell (0, 0)'s corner).
        resolution_m: cell side [m].
        footprint_radius_cells: the dilation's reach [cells] (half-width of the square window, the disc's
            radius or the oriented square's half diagonal, rounded down).
        extra_cost_per_m: (height, width) float64 inflation cost added to ``exp(cost_gain p)`` per metre
            (:func:`inflation_cost`), or None (none).
        footprint_model: ``"disc"``, ``"oriented"`` or ``"square"``.
        inside: (height, width) bool, the cells that belong to the map (:func:`align_to_odom`: the
            turned grid's cells inside its bounding box), or None (all); the others count as outside the
            grid: never walkable.
        unseen: (height, width) bool, the cells whose footprint reach holds an :func:`unseen_cells` cell
            (a robot there could touch space not seen free), or None (no known-space rule); the planner
            does not start walking through them (:attr:`gaze_nav.core.planner.PlannerConfig.known_radius_m`).
        headings: ``oriented``: (P, height, width) float64, per orientation ``h`` (heading ``k`` with ``k mod
            P = h`` of ``num_headings``) the dilated probability of the square at that heading
            (:func:`dilate_oriented`); ``probability`` is their minimum. None for the other models.
        num_headings: the planner headings ``headings`` was built for (0 without it).
        unseen_headings: ``oriented`` with ``known``: (P, height, width) bool, :attr:`unseen` per orientation (the
            square at that heading could touch space not seen free); ``unseen`` is their union. Else None.
        raw: (height, width) float64, the probabilities before dilation (unknown as the prior), or None; the
            planner checks the oriented square at each step's exact pose against its lethal cells.
        footprint_m: the square footprint's side [m] (0: not given).
    """

    probability: np.ndarray
    resolution_m: float
    footprint_radius_cells: int
    extra_cost_per_m: np.ndarray | None = None
    footprint_model: str = "square"
    inside: np.ndarray | None = None
    unseen: np.ndarray | None = None
    headings: np.ndarray | None = None
    num_headings: int = 0
    unseen_headings: np.ndarray | None = None
    raw: np.ndarray | None = None
    footprint_m: float = 0.0

    def orientations(self, yaws_rad: np.ndarray) -> np.ndarray:
        """(N,) int: the :attr:`headings` index of each yaw [rad] (its nearest planner heading's orientation).

        Raises:
            ValueError: without :attr:`headings` (not the oriented model).
        """
        if self.headings is None:
            raise ValueError(f"the {self.footprint_model!r} footprint model has no orientations")
        step = 2.0 * math.pi / self.num_headings
        return np.rint(np.asarray(yaws_rad, dtype=np.float64) / step).astype(np.int64) % self.headings.shape[0]

    def walkable(self, p_walkable: float) -> np.ndarray:
        """(height, width) bool: ``probability < p_walkable`` and inside the map."""
        walk = self.probability < p_walkable
        return walk if self.inside is None else walk & self.inside

    def in_grid(self, ix: int, iy: int) -> bool:
        """Whether cell (ix, iy) (inside the array) belongs to the map."""
        return self.inside is None or bool(self.inside[iy, ix])

    @property
    def width(self) -> int:
        """Number of cells along x."""
        return int(self.probability.shape[1])

    @property
    def height(self) -> int:
        """Number of cells along y."""
        return int(self.probability.shape[0])

    def cost_per_m(self, cost_gain: float) -> np.ndarray:
        """(height, width) cost per metre of each cell: ``exp(cost_gain p) + extra_cost_per_m`` (>= 1)."""
        cost = np.exp(cost_gain * self.probability)
        if self.extra_cost_per_m is not None:
            cost = cost + self.extra_cost_per_m
        return cost


def build_costmap(
    values: np.ndarray, resolution_m: float, footprint_m: float, unknown_p: float = UNKNOWN_P,
    footprint_model: str = "disc", inflation: InflationConfig | None = None, footprint_margin_m: float = 0.0,
    inside: np.ndarray | None = None, known: KnownSpace | None = None, num_headings: int = 24,
) -> Costmap:
    """OccupancyGrid values (height, width) → :class:`Costmap` (unknown → prior, dilation, inflation).

    ``footprint_model``: ``"disc"`` (by distance, within the inscribed radius ``footprint_m / 2``; the
    default), ``"oriented"`` (the square at each of ``num_headings`` headings; planner_node's) or
    ``"square"`` (the paper's window). ``inflation``: the decaying extra cost (None: none).
    ``footprint_margin_m`` [m]: the disc's radius, or the oriented square's half-side, is ``footprint_m / 2 +
    footprint_margin_m`` (a margin for where in its cell an obstacle lies; 0: the inscribed radius).
    ``inside``: the cells that belong to the map (:attr:`Costmap.inside`). ``known``: near the robot, the
    cells whose footprint reach holds a cell not seen free (:func:`unseen_cells`; the robot's own reach
    exempt) are marked :attr:`Costmap.unseen`; None: none (the paper's). The reach is
    :func:`footprint_reach_m` (the disc's radius, the window's or the oriented square's half diagonal).

    Raises:
        ValueError: for a non-2-D or empty array, values outside -1..100, a bad size/resolution or an
            unknown footprint model.
    """
    values = np.asarray(values)
    if values.ndim != 2 or values.size == 0:
        raise ValueError(f"occupancy values must be a non-empty 2-D array, got shape {values.shape}")
    if footprint_model not in FOOTPRINT_MODELS:
        raise ValueError(f"footprint_model must be one of {FOOTPRINT_MODELS}, got {footprint_model!r}")
    _check_sizes(footprint_m, resolution_m)
    p = values_to_probability(values, unknown_p)
    p.setflags(write=False)
    if not (math.isfinite(footprint_margin_m) and footprint_margin_m >= 0.0):
        raise ValueError(f"footprint_margin_m must be finite and >= 0, got {footprint_margin_m}")
    inscribed = footprint_m / 2.0
    headings = None
    if footprint_model == "square":
        radius = footprint_radius_cells(footprint_m, resolution_m)
        dilated = dilate(p, radius, outside_p=unknown_p)
    elif footprint_model == "oriented":
        headings = dilate_oriented(p, inscribed + footprint_margin_m, resolution_m, num_headings, outside_p=unknown_p)
        headings.setflags(write=False)
        dilated = headings.min(axis=0)
        radius = int(math.floor((inscribed + footprint_margin_m) * math.sqrt(2.0) / resolution_m + 1e-9))
    else:
        radius = int(math.floor((inscribed + footprint_margin_m) / resolution_m + 1e-9))
        dilated = dilate_disc(p, inscribed + footprint_margin_m, resolution_m, outside_p=unknown_p)
    dilated.setflags(write=False)
    extra = None
    if inflation is not None and inflation.cost_scale > 0.0:
        lethal_m = inscribed if footprint_model != "disc" else inscribed + footprint_margin_m
        extra = inflation_cost(p, resolution_m, lethal_m, inflation)
        extra.setflags(write=False)
    if inside is not None:
        inside = np.asarray(inside, dtype=bool)
        if inside.shape != values.shape:
            raise ValueError(f"inside must have the values' shape {values.shape}, got {inside.shape}")
        inside = None if inside.all() else inside
    unseen = unseen_headings = None
    if known is not None:  # the robot's own reach: the dilation's (disc radius, or the square's half diagonal)
        reach_m = footprint_reach_m(footprint_model, footprint_m, footprint_margin_m)
        raw = unseen_cells(p, resolution_m, known, reach_m).astype(np.float64)
        if footprint_model == "oriented":  # per orientation, the square at that heading
            unseen_headings = dilate_oriented(raw, inscribed + footprint_margin_m, resolution_m, num_headings,
                                              outside_p=0.0) > 0.5
            unseen_headings.setflags(write=False)
            unseen = unseen_headings.any(axis=0)
        else:
            unseen = (dilate(raw, radius, outside_p=0.0) if footprint_model == "square"
                      else dilate_disc(raw, reach_m, resolution_m, outside_p=0.0)) > 0.5
        unseen.setflags(write=False)
    return Costmap(probability=dilated, resolution_m=float(resolution_m), footprint_radius_cells=radius,
                   extra_cost_per_m=extra, footprint_model=footprint_model, inside=inside, unseen=unseen,
                   headings=headings, num_headings=num_headings if headings is not None else 0,
                   unseen_headings=unseen_headings, raw=p, footprint_m=float(footprint_m))


@functools.lru_cache(maxsize=8)
def _cell_centres(height: int, width: int, resolution_m: float) -> np.ndarray:
    """(height, width, 2) read-only: the cell centres (x, y) [m] of a grid's corner frame (cached per size)."""
    ix, iy = np.meshgrid(np.arange(width), np.arange(height))
    centres = np.stack([(ix + 0.5) * resolution_m, (iy + 0.5) * resolution_m], axis=-1)
    centres.setflags(write=False)
    return centres


def align_to_odom(values: np.ndarray, resolution_m: float, odom_from_corner: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grid's values on the odom-aligned lattice (cell centres at integer multiples of the resolution).

    Args:
        values: (height, width) OccupancyGrid values of a grid whose corner frame is ``odom_from_corner``
            (4 x 4, z-rotation and translation) in odom.
        resolution_m: cell side [m] (the same on the lattice).

    Returns:
        ``(aligned, odom_from_aligned_corner, inside)``: the (H', W') int16 values on the lattice's bounding box
        of the grid (each egocentric cell at the lattice cell nearest its centre, max where two land on
        one; lattice cells no egocentric cell landed on: the egocentric cell covering their centre, or
        -1 outside the grid), the 4 x 4 pose of its corner in odom (identity rotation), and (H', W') bool
        the lattice cells that belong to the grid (an egocentric cell landed there or covers their
        centre). A grid whose axes are already those of odom is returned as it is (values and pose
        unchanged, all inside).
    """
    values = np.asarray(values)
    height, width = values.shape
    res = float(resolution_m)
    rot = np.asarray(odom_from_corner, dtype=np.float64)[:2, :2]
    trans = np.asarray(odom_from_corner, dtype=np.float64)[:2, 3]
    if np.allclose(rot, np.eye(2), rtol=0.0, atol=1e-12):  # already aligned with odom
        return values, np.asarray(odom_from_corner, dtype=np.float64), np.ones(values.shape, dtype=bool)
    odom = _cell_centres(height, width, res) @ rot.T + trans
    scaled = odom / res
    lattice = np.rint(scaled)
    on_lattice = bool(np.all(np.abs(scaled - lattice) <= 1e-6 + 1e-5 * np.abs(lattice)))  # np.allclose(atol=1e-6)
    g = lattice.astype(np.int64)
    gx0, gy0 = int(g[..., 0].min()), int(g[..., 1].min())
    out_w, out_h = int(g[..., 0].max()) - gx0 + 1, int(g[..., 1].max()) - gy0 + 1
    pose = np.eye(4)
    pose[:2, 3] = ((gx0 - 0.5) * res, (gy0 - 0.5) * res)
    flat = (g[..., 1] - gy0) * out_w + (g[..., 0] - gx0)
    aligned = np.full(out_h * out_w, -2, dtype=np.int16)
    np.maximum.at(aligned, flat.ravel(), values.astype(np.int16).ravel())
    aligned = aligned.reshape(out_h, out_w)
    if on_lattice and np.all(aligned > -2):
        return aligned, pose, np.ones(aligned.shape, dtype=bool)
    hy, hx = np.nonzero(aligned == -2)
    centres = np.stack([(hx + gx0) * res, (hy + gy0) * res], axis=-1)
    back = (centres - trans) @ rot / res  # into the corner frame [cells]
    cx, cy = np.floor(back[:, 0]).astype(np.int64), np.floor(back[:, 1]).astype(np.int64)
    inside = (cx >= 0) & (cx < width) & (cy >= 0) & (cy < height)
    fill = np.full(len(hx), -1, dtype=np.int16)
    fill[inside] = values[cy[inside], cx[inside]]
    aligned[hy, hx] = fill
    belongs = np.ones(aligned.shape, dtype=bool)
    belongs[hy[~inside], hx[~inside]] = False
    return aligned, pose, belongs
