"""A* over the robot's motions, directly on the probabilistic map, giving a timed path.

Paper, "Trajectory planning" (and Fig. 2): an A* search over a set of predefined robot motions in
(angle, length) space, exploring only nodes whose occupancy probability is below ``P_walkable``,
with a motion cost that grows exponentially with the occupancy probability of the cells it crosses,
and the Euclidean distance to the goal as heuristic. The map is the footprint-dilated top view
(:mod:`gaze_nav.core.costmap`), so the robot is one cell.

State and motions
    A state is a continuous position (x, y) in the grid's corner frame (origin at the corner of cell
    (0, 0), cell ``(ix, iy)`` covers ``[ix, ix+1) x [iy, iy+1)`` times ``resolution_m``) and a
    discrete heading ``k`` (:mod:`gaze_nav.core.motions`: ``k * turn_step``). A motion turns by at most
    ``max_turn_deg`` and walks ``step_m`` along the new heading. States are merged per bin of half a
    cell and one heading (hybrid A*: the state that reaches a bin with the lowest cost keeps its exact
    position, so consecutive path poses are exactly ``step_m`` apart). The start state keeps the
    robot's exact yaw; its first motion goes to any discrete heading within ``max_turn_deg`` of it.

Walkability (one motion model)
    A motion from a state is allowed only if every cell its step crosses *from the state's exact
    position* has dilated probability ``p < p_walkable`` and lies in the map (an exact grid traversal,
    :func:`gaze_nav.core.search.segment_cost`, the same for the first step, every later one and
    :meth:`Planner.step_cost`); a cell only touched at an edge or a corner is not crossed. So no path
    segment crosses a cell with ``p >= p_walkable``, and a one-cell gap is passable by a straight step
    along it. With the oriented footprint (:attr:`~gaze_nav.core.costmap.Costmap.headings`) "dilated" is
    per motion: the square at every heading the motion passes through (a motion from heading k that turns to
    k' is checked on the maximum over the orientations from k to k': the robot turns as it steps), so the
    robot's side may pass closer to an obstacle than its corners could; the first step from the start at
    its own heading (the robot already stands there). Those maps take each cell's centre for the robot's
    position; near a lethal cell (raw ``p >= p_walkable``) a step is also checked with the 0.6 m square at its
    exact end pose against every lethal cell taken whole (:func:`gaze_nav.core.search.square_hits`, separating
    axes), so where in its cell the robot stands cannot bring a corner onto an obstacle. (Without it, a
    realistic-texture walk grazed the paper room's footstool with a corner, 1 of 5 runs.) The reachability
    pre-check and the cell lower bound use the cell graph (:meth:`Planner.cell_graph`), which has an edge for
    every step the search can take (its weight a
    lower bound of the step's cost), so the three agree on which steps exist. (Before, a step was
    allowed only if every cell it could cross from *anywhere* in its cell was walkable: no step fitted
    through a one-cell gap that the 8-connected pre-check passed.)

Turns on the spot (oriented footprint)
    A square's corners reach farther than its sides, so a turn on the spot is allowed only where the
    robot's cell is walkable for the square at every heading the turn sweeps, and the square at the exact
    position clears the lethal cells at each of them (:meth:`Planner.turn_safe`):
    the turn-in-place fallback's first motion, the known-space gate's turn to face a held path and
    planner_node's answer to a recovery's turn request. A robot boxed in where no motion leaves and no turn
    is safe (an obstacle seen late beside it) steps aside, keeping its heading (a humanoid steps sideways or
    back), to the nearest cell within two steps where it can turn all round, and the path goes on from
    there; a blocked start cell is stepped out of the same way. (Without the step aside, 5 of the 50
    generated rooms, walked with active gaze, ended with the robot boxed in for good.)

Cost (documented formula)
    ``cost(motion) = sum over the cells i crossed by the step of  l_i * (exp(cost_gain * p_i) + e_i)
    + turn_cost_per_rad * |turn|``
    where ``l_i`` [m] is the length of the step inside cell i (from the state's exact position, so
    ``sum l_i = step_m``), ``p_i`` the dilated probability (the motion's, with the oriented footprint)
    and ``e_i`` the costmap's inflation cost
    (:func:`gaze_nav.core.costmap.inflation_cost`, 0 without it). The
    turn's small cost (default 0.05 per radian, about 1 % of a step on free
    space per 15 deg) only breaks ties between paths of equal length in favour of fewer and smaller
    turns instead of an arbitrary zigzag. With the defaults (cost_gain 5, p_walkable 0.65) a
    never-observed cell (0.5) costs e^2.5 ~ 12.2 per metre and is walkable, a free cell (0.05) ~ 1.3,
    and one seen occupied once (0.7) is blocked.

Heuristic (admissible for that cost)
    Since ``exp(cost_gain * p) >= 1``, a motion costs at least its length, so the plain Euclidean
    distance to the goal is admissible; the search uses two tighter lower bounds (neither ever
    overestimates the cost still to pay) and takes the larger:

    - :func:`radial_heuristic`: the Euclidean distance (minus the tolerance) weighted by the cheapest
      cost per metre of the cells at each radius from the goal, plus the whole steps that are needed
      to get within the tolerance. On an all-unknown map it is ``e^2.5 * distance``: the search
      walks straight to the goal.
    - :meth:`Planner.cell_lower_bound`: Dijkstra over the cell graph, whose edge weights are the
      least cost a step from anywhere in the cell can have (``step_m`` times the cheapest walkable
      cell it may cross), so it knows the obstacles (a wall makes the search go round it, not flood
      the space before it). On the way each cell's value is raised to the radial bound at the cell's
      nearest point to the target, and the raised value propagates (``h(A) = max(radial(A), min_B
      w(A, B) + h(B))``): where the way leads through cells the radial bound prices higher than the
      graph (a corridor of unknown cells, a detour whose ring holds a cheap cell elsewhere) the cells
      behind them inherit that. It ignores the turn limit, and narrow staircase passages that the
      cells allow but straight steps do not pass make it optimistic there (more expansions, never a
      wrong path); so does a cell's extent (a state near a cell's far side pays up to one step more
      than the cell's value says), most where steps are dear (unknown space, ~1.8 per step).

    With the oriented footprint both use the lower envelope (:attr:`~gaze_nav.core.costmap.Costmap.probability`,
    the least over the orientations), which no motion's own map undercuts, so they stay admissible.

    Both are implemented once, in :mod:`gaze_nav.core.search` (:func:`~gaze_nav.core.search.radial_bound`,
    :func:`~gaze_nav.core.search.turn_bound`), and used by the search kernel and from Python alike.

Timing
    The trajectory has the constant speed ``velocity_mps`` (paper: 1 cell/s): pose i (after i
    motions) is reached at ``t_i = i * step_m / velocity_mps``. A motion's turn of at most
    ``max_turn_deg`` happens while the robot walks its step (a humanoid turns its stance foot as it
    steps), so it adds no time. A turn *in place* does: the first motion of the turn-in-place fallback
    (any heading change, the robot turns on the spot before it steps) and the heading change of the
    start's escape step each take ``|turn| / turn_rate_dps``, and every later pose is reached that
    much later, so pose stamps stay true.

Seen before walked on (``known_radius_m``)
    With a costmap that marks :attr:`~gaze_nav.core.costmap.Costmap.unseen` cells (the cells whose
    footprint reach holds a cell near the robot that has not been seen free: never observed, or observed
    in only some layers, e.g. the floor below the head's level view, where a stool or a chair's seat
    hides), a path found as usual whose poses within ``known_radius_m`` of the robot cross such a cell is
    not walked: NO_PATH ("stopping to look"), so the robot stands and the gaze recovery looks there; the
    held path is kept in :attr:`PlanResult.held_poses` (planner_node publishes it, so the recovery looks
    where the robot is about to step). A held path that starts with a turn in place keeps that turn
    (APPROACHED, the turn alone): turning on the spot moves no footprint cell and faces the cameras the
    path's way. The search itself still treats unseen space as the paper does (the prior 0.5, walkable), so the path is
    the one it would be; only its first steps wait for the map. (Blocking unseen cells in the search
    instead made the search detour round the ring of unseen space around the robot: in lockstep walks the
    robot circled near the start.)

Goals that cannot be reached as given ("reachable" = the cell graph's cells from the start cell)
    - Outside the grid: the target becomes the reachable walkable cell closest to the goal; status
      ``APPROACHED``.
    - In a blocked cell, or not reachable: with a reachable walkable cell centre within
      ``goal_tolerance_m``, the search stops at the first state within the tolerance of the goal
      (REACHED, ``goal_adjusted``). Else, with the nearest reachable walkable cell within
      ``goal_search_radius_m``, the goal is moved there: the search stops at the first state within
      that cell's distance from the goal plus one cell (or one step), REACHED, ``goal_adjusted`` and
      :attr:`PlanResult.moved_goal_m` (the path's end; the caller reports it in the goal's frame).
      Farther, while that cell is closer to the goal than the robot, the same, as APPROACHED; else
      no path.
    - A search that runs out of states before its target ends at the explored state closest to the
      goal (APPROACHED), if one is closer than the robot; budget exhausted or cancelled: no path.

Speed and budget
    Per map, compiled kernels (:mod:`gaze_nav.core.search`, numba, without the GIL) build the cell
    graph as a dense ``[cell, offset]`` table: the steps of the 24 headings share 8 distinct sets of
    swept cells, so the least cost per metre over each set is taken once per cell and each edge weight
    is the least over its headings' sets (the same values as the per-heading table
    :meth:`Planner.motion_table`). Reachability (breadth first), the radial bins and the cell bound
    (Dijkstra with an indexed heap) run compiled on that table; the last map's tables are reused for
    another request on the same :class:`Costmap`. The A* loop itself runs compiled (each step traversed
    exactly from its state's position) in chunks of a few thousand
    expansions; between chunks the ``cancel`` callable is polled
    and the CPU-time budget ``max_planning_time_s`` is checked against ``time.thread_time`` (the
    planning thread's CPU time, so waiting for the CPU or the GIL never counts). The expansion order
    is a pure function of the inputs (the open list is ordered by ``(f, h, bin)``): the same request
    always gives the same path.

Pure numpy/scipy/cv2/numba/stdlib, no ROS.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np
from scipy import sparse

from gaze_nav.core import search
from gaze_nav.core.costmap import Costmap
from gaze_nav.core.motions import MotionSet

__all__ = [
    "PlanResult",
    "PlanStatus",
    "Planner",
    "PlannerConfig",
    "RadialHeuristic",
    "radial_heuristic",
    "turn_in_place",
    "turn_lower_bound",
    "walkable_remainder",
]

_EPS = 1e-9
#: Sub-cells per cell side of the search's state bins (hybrid A* merges states per sub-cell and heading).
_BIN_SUBDIVISION = 2
#: Radial bin width of the heuristic's lower-bound integral [cells].
_HEURISTIC_BIN_CELLS = 0.5
#: Expansions of the first kernel chunk, then between two checks of the CPU budget and the cancel callable.
_FIRST_CHUNK = 64
_CHUNK = 4096


class PlanStatus(str, enum.Enum):
    """Outcome of one planning request."""

    REACHED = "reached"  # the path ends within goal_tolerance_m of the goal
    APPROACHED = "approached"  # goal outside the grid: the path ends at the reachable cell closest to it
    NO_PATH = "no_path"  # start blocked / outside, goal not connected, or search exhausted
    BUDGET_EXCEEDED = "budget_exceeded"  # max_planning_time_s or max_expansions reached
    CANCELLED = "cancelled"  # the cancel callable returned True
    INVALID = "invalid"  # NaN / inf in the request

    @property
    def ok(self) -> bool:
        """True when a path was found."""
        return self in (PlanStatus.REACHED, PlanStatus.APPROACHED)


@dataclass(frozen=True)
class PlannerConfig:
    """Search settings (one plain struct, as Nav2's smac planner has).

    Attributes:
        motions: the motion primitives (:func:`gaze_nav.core.motions.generate_motions`).
        p_walkable: cells with dilated probability ``>= p_walkable`` are never crossed (paper P_walkable).
        cost_gain: exponent gain of the cost per metre ``exp(cost_gain * p)`` [1].
        goal_tolerance_m: the path ends within this distance of the goal [m].
        velocity_mps: constant trajectory speed [m/s] (paper: 1 cell/s).
        max_planning_time_s: CPU-time budget of one request [s]: ``time.thread_time`` of the thread that
            plans, so time spent waiting for the CPU or the GIL is not counted.
        max_expansions: expansion budget of one search.
        turn_cost_per_rad: cost of turning in place, per radian [cost units = metres at p = 0]; small,
            it only makes the search prefer, among paths of (nearly) equal cost, the one with the
            fewest and smallest turns instead of an arbitrary zigzag.
        turn_rate_dps: how fast the robot turns on the spot [deg/s]: the time a turn in place takes in
            the timed path (the start's turn-in-place fallback and the escape step's heading change).
        goal_search_radius_m: a goal in or near an obstacle (or not reachable) is moved to the nearest
            reachable walkable cell within this distance of it [m] (status REACHED, ``goal_adjusted``);
            farther, the path approaches the reachable cell closest to it (APPROACHED).
        known_radius_m: the path's poses within this distance of the start [m] must lie on cells that are not
            :attr:`~gaze_nav.core.costmap.Costmap.unseen` (module docstring, "Seen before walked on"); 0: off
            (and off for a costmap without an unseen map).
    """

    motions: MotionSet
    p_walkable: float = 0.65
    cost_gain: float = 5.0
    goal_tolerance_m: float = 0.3
    velocity_mps: float = 0.15
    max_planning_time_s: float = 2.0
    max_expansions: int = 200_000
    turn_cost_per_rad: float = 0.05
    turn_rate_dps: float = 30.0
    goal_search_radius_m: float = 1.0
    known_radius_m: float = 0.3

    def __post_init__(self) -> None:
        checks = (
            ("p_walkable", 0.0 < self.p_walkable <= 1.0),
            ("cost_gain", math.isfinite(self.cost_gain) and self.cost_gain >= 0.0),
            ("goal_tolerance_m", math.isfinite(self.goal_tolerance_m) and self.goal_tolerance_m >= 0.0),
            ("velocity_mps", math.isfinite(self.velocity_mps) and self.velocity_mps > 0.0),
            ("max_planning_time_s", self.max_planning_time_s > 0.0),
            ("max_expansions", self.max_expansions > 0),
            ("turn_cost_per_rad", math.isfinite(self.turn_cost_per_rad) and self.turn_cost_per_rad >= 0.0),
            ("turn_rate_dps", math.isfinite(self.turn_rate_dps) and self.turn_rate_dps > 0.0),
            ("goal_search_radius_m", math.isfinite(self.goal_search_radius_m) and self.goal_search_radius_m >= 0.0),
            ("known_radius_m", math.isfinite(self.known_radius_m) and self.known_radius_m >= 0.0),
        )
        for name, ok in checks:
            if not ok:
                raise ValueError(f"PlannerConfig.{name} out of range: {getattr(self, name)!r}")

    @property
    def step_time_s(self) -> float:
        """Time [s] to walk one motion: ``step_m / velocity_mps``."""
        return self.motions.step_m / self.velocity_mps

    def turn_poses(self, x_m: float, y_m: float, yaw_from_rad: float, yaw_to_rad: float
                   ) -> tuple[np.ndarray, np.ndarray]:
        """A turn in place at (``x_m``, ``y_m``) as timed poses ``(poses (N, 3), times_s (N,))``: headings
        ``motions.heading_step_rad`` apart at ``turn_rate_dps`` (:func:`turn_in_place`)."""
        yaws, times = turn_in_place(yaw_from_rad, yaw_to_rad, self.motions.heading_step_rad,
                                    math.radians(self.turn_rate_dps))
        return np.column_stack([np.full_like(yaws, x_m), np.full_like(yaws, y_m), yaws]), times

    def turn_time_s(self, angle_rad: float) -> float:
        """Time [s] to turn on the spot by ``angle_rad`` (wrapped to [-pi, pi]) at ``turn_rate_dps``."""
        return abs(math.remainder(angle_rad, 2.0 * math.pi)) / math.radians(self.turn_rate_dps)


@dataclass(frozen=True)
class PlanResult:
    """A timed path in the grid's corner frame, and what the search did.

    Attributes:
        status: the outcome (``status.ok`` when ``poses`` is a path).
        reason: human-readable explanation (why it failed, or how the goal was adjusted).
        poses: (N, 3) float64 ``x_m, y_m, yaw_rad`` in the corner frame; pose 0 is the start. Empty
            (0, 3) when no path.
        times_s: (N,) time of each pose from the start [s].
        cost: total path cost (sum of the motion costs, formula in the module docstring).
        closed_cells: (M, 2) int ``(ix, iy)`` of the cells of expanded states (paper Fig. 2, cyan).
        expansions: number of expanded states.
        target_m: (x, y) the search aimed at [m, corner frame] (the goal, or the substitute cell).
        goal_adjusted: True when the goal was outside the grid, in a blocked cell or not reachable.
        planning_time_s: wall-clock time of the request [s].
        moved_goal_m: (x, y) [m, corner frame] where the goal was moved: the path's end, within one cell (or
            step) of the distance to the goal of the reachable walkable cell nearest it (``goal_search_radius_m``),
            or None; the caller reports it in the goal's own frame.
        held_poses: (K, 3) the path found but held by the known-space gate (``known_radius_m``; module
            docstring), which the robot would walk once its first stretch is seen free; None otherwise.
        held_times_s: (K,) the held path's pose times [s], or None.
    """

    status: PlanStatus
    reason: str
    poses: np.ndarray
    times_s: np.ndarray
    cost: float
    closed_cells: np.ndarray
    expansions: int
    target_m: tuple[float, float]
    goal_adjusted: bool
    planning_time_s: float
    moved_goal_m: tuple[float, float] | None = None
    held_poses: np.ndarray | None = None
    held_times_s: np.ndarray | None = None

    @property
    def length_m(self) -> float:
        """Sum of the distances between consecutive poses [m]."""
        if len(self.poses) < 2:
            return 0.0
        return float(np.sum(np.hypot(*np.diff(self.poses[:, :2], axis=0).T)))


@dataclass(frozen=True)
class _HeadingGeometry:
    """Precomputed geometry of one step along one discrete heading, in cell units."""

    dx_cells: float
    dy_cells: float
    swept: tuple[tuple[int, int], ...]  # offsets of every cell the step can cross from its start cell
    centre: tuple[tuple[int, int, float], ...]  # (ox, oy, length_cells) of the step from the cell centre
    end: tuple[tuple[int, int], ...]  # offsets (not (0, 0)) of the cells the step can end in


def _segment_cells(x0: float, y0: float, x1: float, y1: float) -> list[tuple[int, int, float]]:
    """Cells crossed by the segment (x0,y0)-(x1,y1) [cell units] with the length inside each."""
    dx, dy = x1 - x0, y1 - y0
    length = math.hypot(dx, dy)
    ts = {0.0, 1.0}
    for start, delta in ((x0, dx), (y0, dy)):
        if abs(delta) > _EPS:
            lo, hi = sorted((start, start + delta))
            for boundary in range(math.floor(lo) + 1, math.ceil(hi)):
                ts.add((boundary - start) / delta)
    ordered = sorted(t for t in ts if 0.0 <= t <= 1.0)
    cells: list[tuple[int, int, float]] = []
    for ta, tb in zip(ordered[:-1], ordered[1:], strict=True):
        if tb - ta <= _EPS:
            continue
        mid = 0.5 * (ta + tb)
        cell = (math.floor(x0 + mid * dx), math.floor(y0 + mid * dy))
        seg = (tb - ta) * length
        if cells and cells[-1][:2] == cell:
            cells[-1] = (cell[0], cell[1], cells[-1][2] + seg)
        else:
            cells.append((cell[0], cell[1], seg))
    return cells


def _swept_cells(dx: float, dy: float) -> tuple[tuple[int, int], ...]:
    """Offsets of the cells overlapping the step (dx, dy) [cells] started anywhere in cell (0, 0).

    The swept region is the Minkowski sum of the open unit square and the segment; a convex polygon
    whose edge normals are x, y and the segment normal, so the separating-axis test on those three
    axes decides the overlap with each candidate cell exactly (touching edges do not count).
    """
    length = math.hypot(dx, dy)
    nx, ny = (-dy / length, dx / length) if length > _EPS else (0.0, 1.0)
    square = ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0))
    n_proj = [nx * cx + ny * cy for cx, cy in square]
    region = (
        (min(0.0, dx), 1.0 + max(0.0, dx)),
        (min(0.0, dy), 1.0 + max(0.0, dy)),
        (min(n_proj), max(n_proj)),
    )
    cells = []
    for ox in range(math.floor(region[0][0]), math.ceil(region[0][1])):
        for oy in range(math.floor(region[1][0]), math.ceil(region[1][1])):
            cell_n = [nx * (ox + cx) + ny * (oy + cy) for cx, cy in square]
            cell = ((ox, ox + 1.0), (oy, oy + 1.0), (min(cell_n), max(cell_n)))
            if all(min(a[1], b[1]) - max(a[0], b[0]) > 1e-7 for a, b in zip(region, cell, strict=True)):
                cells.append((ox, oy))
    return tuple(cells)


def _end_cells(dx: float, dy: float) -> tuple[tuple[int, int], ...]:
    """Offsets, other than (0, 0), of the cells the step (dx, dy) [cells] can end in from cell (0, 0)."""
    cells = []
    for ox in range(math.floor(dx), math.ceil(dx + 1.0)):
        for oy in range(math.floor(dy), math.ceil(dy + 1.0)):
            overlap_x = min(ox + 1.0, dx + 1.0) - max(float(ox), dx)
            overlap_y = min(oy + 1.0, dy + 1.0) - max(float(oy), dy)
            if overlap_x > 1e-7 and overlap_y > 1e-7 and (ox, oy) != (0, 0):
                cells.append((ox, oy))
    return tuple(cells)


class Planner:
    """A* planner over :class:`~gaze_nav.core.motions.MotionSet` motions on a :class:`Costmap`.

    Knows nothing of ROS. Geometry per heading is computed once per resolution and cached; the search
    arrays and the last map's tables are reused, so one Planner plans one request at a time (use one
    Planner per thread).
    """

    def __init__(self, config: PlannerConfig) -> None:
        self.config = config
        self._geometry_cache: dict[float, tuple[_HeadingGeometry, ...]] = {}
        self._steps_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._end_cache: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._lattice_cache: dict[float, _Lattice] = {}
        self._tables_cache: tuple[Costmap, _Tables] | None = None
        self._state_cache: search.SearchState | None = None
        motions = config.motions
        self._headings = np.array([motions.heading_rad(k) for k in range(motions.num_headings)])
        self._turn_dk = np.array([m.turn_steps for m in motions.motions], dtype=np.int64)
        self._turn_cost = np.array([config.turn_cost_per_rad * abs(m.turn_rad) for m in motions.motions])
        self._max_dk = int(np.max(np.abs(self._turn_dk)))

    # ------------------------------------------------------------------ precomputation
    def heading_geometry(self, resolution_m: float) -> tuple[_HeadingGeometry, ...]:
        """Per discrete heading: the step in cells, its swept cells and its centre-cell lengths."""
        cached = self._geometry_cache.get(resolution_m)
        if cached is not None:
            return cached
        motions = self.config.motions
        result = []
        for k in range(motions.num_headings):
            dx_m, dy_m = motions.displacement_m(k)
            dx, dy = dx_m / resolution_m, dy_m / resolution_m
            centre = tuple(_segment_cells(0.5, 0.5, 0.5 + dx, 0.5 + dy))
            result.append(_HeadingGeometry(dx, dy, _swept_cells(dx, dy), centre, _end_cells(dx, dy)))
        geometry = tuple(result)
        self._geometry_cache[resolution_m] = geometry
        return geometry

    def _end_offsets(self, resolution_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Distinct end-cell offsets ``(J, 2)``, and per offset the headings that can end there (flat: group
        ``j`` = ``end_k[end_start[j]:end_start[j + 1]]``); cached per resolution."""
        cached = self._end_cache.get(resolution_m)
        if cached is None:
            by_offset: dict[tuple[int, int], list[int]] = {}
            for k, geo in enumerate(self.heading_geometry(resolution_m)):
                for offset in geo.end:
                    by_offset.setdefault(offset, []).append(k)
            cached = (
                np.array(list(by_offset), dtype=np.int64).reshape(-1, 2),
                np.concatenate([[0], np.cumsum([len(ks) for ks in by_offset.values()])]).astype(np.int64),
                np.array([k for ks in by_offset.values() for k in ks], dtype=np.int64),
            )
            self._end_cache[resolution_m] = cached
        return cached

    def motion_table(self, costmap: Costmap) -> np.ndarray:
        """(height*width, num_headings) least cost [m-equivalent] a step from each cell along each heading
        can have: ``step_m`` times the cheapest cost per metre among the walkable cells it can cross from
        anywhere in the cell (its swept cells); ``inf`` where the cell itself is blocked.

        A lower bound of :meth:`step_cost` from any position in the cell (the edge weights of
        :meth:`cell_graph`); the search itself checks and costs every step exactly.
        """
        cfg = self.config
        walk = costmap.walkable(cfg.p_walkable).ravel()
        return self._motion_table(costmap, walk, costmap.cost_per_m(cfg.cost_gain).ravel())

    def _motion_table(self, costmap: Costmap, walk: np.ndarray, cost: np.ndarray) -> np.ndarray:
        """:meth:`motion_table` from the flat walkable cells and costs per metre."""
        lattice = self._lattice(costmap.resolution_m)
        least = self._swept_least(costmap, walk, cost)
        table = least[lattice.heading_set].T * self.config.motions.step_m
        table[~walk] = np.inf
        return np.ascontiguousarray(table)

    def _swept_least(self, costmap: Costmap, walk: np.ndarray, cost: np.ndarray) -> np.ndarray:
        """(sets, cells) per distinct swept set of the steps, the least cost per metre of each cell's walkable
        swept cells (compiled, :func:`gaze_nav.core.search.swept_least_kernel`)."""
        lattice = self._lattice(costmap.resolution_m)
        pad = lattice.pad
        cheap = np.full((costmap.height + 2 * pad, costmap.width + 2 * pad), np.inf)
        cheap[pad:pad + costmap.height, pad:pad + costmap.width] = np.where(walk, cost, np.inf).reshape(
            costmap.height, costmap.width)
        return search.swept_least_kernel(cheap, costmap.width, costmap.height, pad, lattice.sets_xy,
                                         lattice.sets_start)

    def _weights(self, costmap: Costmap, walk: np.ndarray, least: np.ndarray) -> np.ndarray:
        """The dense cell graph (:meth:`cell_weights`) from :meth:`_swept_least`'s table."""
        lattice = self._lattice(costmap.resolution_m)
        return search.cell_weights_kernel(least, walk, costmap.width, costmap.height,
                                          float(self.config.motions.step_m), lattice.end_xy, lattice.group_start,
                                          lattice.group_sets)

    def _lattice(self, resolution_m: float) -> _Lattice:
        """The steps' swept sets and end offsets as the compiled kernels take them; cached per resolution."""
        cached = self._lattice_cache.get(resolution_m)
        if cached is None:
            geometry = self.heading_geometry(resolution_m)
            sets: dict[tuple[tuple[int, int], ...], int] = {}
            heading_set = [sets.setdefault(tuple(sorted(geo.swept)), len(sets)) for geo in geometry]
            end_xy, end_start, end_k = self._end_offsets(resolution_m)
            groups = [sorted({heading_set[k] for k in end_k[end_start[j]:end_start[j + 1]]})
                      for j in range(len(end_xy))]
            cached = _Lattice(
                sets_xy=np.array([o for offsets in sets for o in offsets], dtype=np.int64).reshape(-1, 2),
                sets_start=np.concatenate([[0], np.cumsum([len(offsets) for offsets in sets])]).astype(np.int64),
                heading_set=np.array(heading_set, dtype=np.int64),
                pad=max([1] + [max(abs(ox), abs(oy)) for offsets in sets for ox, oy in offsets]),
                end_xy=end_xy,
                group_start=np.concatenate([[0], np.cumsum([len(g) for g in groups])]).astype(np.int64),
                group_sets=np.array([s for g in groups for s in g], dtype=np.int64),
            )
            self._lattice_cache[resolution_m] = cached
        return cached

    def step_cost(self, costmap: Costmap, x_m: float, y_m: float, heading: int) -> float:
        """Cost of one step from (x_m, y_m) [corner frame] along discrete ``heading`` (no turn cost).

        ``sum_i l_i (exp(cost_gain p_i) + extra_i)`` over the cells the step crosses from exactly that
        position (``l_i`` [m]; ``p_i`` of the square at ``heading`` with the oriented footprint); ``inf`` if it
        crosses a blocked cell or leaves the grid. The search's own rule (:func:`gaze_nav.core.search.segment_cost`).
        """
        tables = self._tables(costmap)
        res = costmap.resolution_m
        geo = self.heading_geometry(res)[heading]
        x, y = x_m / res, y_m / res
        c = self._heading_class(costmap, heading)
        return float(search.segment_cost(tables.walk_cls[c], tables.cost_cls[c], costmap.width, costmap.height, x, y,
                                         x + geo.dx_cells, y + geo.dy_cells, self.config.motions.step_m))

    def cell_graph(self, costmap: Costmap, table: np.ndarray) -> sparse.csr_matrix:
        """Cells as a graph: an edge ``A -> A + o`` for each cell ``A + o`` a step from ``A`` can end in.

        Its weight is ``min_k {table[A, k] : o in end_k}``, a lower bound of every step from ``A`` that can
        land there (:meth:`motion_table`). A diagonal neighbour ``o = (+-1, +-1)`` whose two side cells are
        both blocked has no edge: a straight step can only reach it through the corner point. So every
        step the search can take is an edge (the graph is the search's reachability pre-check and lower
        bound), and a one-cell gap a straight step passes is passable in both. Returned **reversed**
        (row = end cell, column = start cell); ``.T`` is the forward graph. The planner itself uses the same
        edges as a dense table (:meth:`cell_weights`); this sparse form is for inspection.
        """
        return _reversed_graph(self.cell_weights(costmap, table), self._end_offsets(costmap.resolution_m)[0],
                               costmap.width, costmap.height)

    def cell_weights(self, costmap: Costmap, table: np.ndarray) -> np.ndarray:
        """(cells, J) the :meth:`cell_graph` as a dense table: ``[A, j]`` the weight of the edge from cell ``A``
        to ``A + o_j`` (``o_j`` the j-th distinct end-cell offset of the motions), ``inf``: no edge (compiled,
        :func:`gaze_nav.core.search.cell_weights_kernel`, without the GIL)."""
        walk = np.ascontiguousarray(costmap.walkable(self.config.p_walkable).ravel())
        # One "set" per heading: the table's own columns (step_m already in), grouped by end offset.
        end_xy, end_start, end_k = self._end_offsets(costmap.resolution_m)
        least = np.ascontiguousarray(np.asarray(table, dtype=np.float64).T)
        return search.cell_weights_kernel(least, walk, costmap.width, costmap.height, 1.0, end_xy, end_start, end_k)

    def cell_lower_bound(
        self,
        costmap: Costmap,
        table: np.ndarray,
        target: tuple[float, float, float],
        radial: RadialHeuristic | None = None,
        allowed: np.ndarray | None = None,
    ) -> np.ndarray:
        """(height*width,) least cost from any state in a cell to the target disc; ``inf``: unreachable.

        ``target`` is (x, y, tolerance) [cells, corner frame].

        A step from cell A along heading k costs ``table[A, k]`` and ends in one of the cells
        ``A + end_k``, so the shortest path in :meth:`cell_graph` to a cell that touches the target
        disc (Dijkstra) never exceeds the cost of any sequence of motions: an admissible heuristic that
        knows the obstacles (steps that stay in their cell only add cost). It ignores the turn limit and is
        loose by up to sqrt(2) along diagonals.

        With ``radial`` (the request's :func:`radial_heuristic`, built on the cells ``allowed``, (height,
        width) bool), each cell's value is raised on the way to at least ``radial`` at the cell's nearest
        point to the target (a lower bound for every state in the cell: a state farther away never costs
        less than the radial bound there), and that raised value propagates: ``h(A) = max(radial(A),
        min_B w(A, B) + h(B))`` (:func:`gaze_nav.core.search.cell_bound_kernel`). Where the way round an
        obstacle leads through cells that the radial bound prices higher (a corridor of expensive cells
        whose radius holds a cheap cell elsewhere) this is tighter than either bound alone; it is never
        looser than the plain Dijkstra, and still never exceeds the true cost.
        """
        weights = self.cell_weights(costmap, table)
        return self._cell_bound(costmap, weights, target, radial, allowed)

    def _cell_bound(self, costmap: Costmap, weights: np.ndarray, target: tuple[float, float, float],
                    radial: RadialHeuristic | None, allowed: np.ndarray | None) -> np.ndarray:
        """:meth:`cell_lower_bound` on the dense cell graph ``weights`` (:meth:`cell_weights`)."""
        tx, ty, tol = (float(v) for v in target)
        width = costmap.width
        if radial is None:
            init = np.zeros(width * costmap.height)
        else:
            if allowed is None:
                raise ValueError("cell_lower_bound: a radial bound needs the cells it was built on (allowed)")
            init = search.radial_bound_cells(np.ascontiguousarray(np.asarray(allowed, dtype=bool).ravel()), width,
                                             tx, ty, radial.base, radial.slope, radial.bin_cells, radial.tol_cells,
                                             radial.step_cells, radial.step_cost)
        end_xy = self._end_offsets(costmap.resolution_m)[0]
        return search.cell_bound_kernel(weights, end_xy, width, costmap.height, tx, ty, tol, init)

    # ------------------------------------------------------------------ planning
    def plan(
        self,
        costmap: Costmap,
        start: tuple[float, float, float],
        goal: tuple[float, float],
        cancel: Callable[[], bool] | None = None,
    ) -> PlanResult:
        """Plan from ``start`` = (x_m, y_m, yaw_rad) to ``goal`` = (x_m, y_m), both in the corner frame.

        Args:
            costmap: the dilated map.
            start: robot pose [m, m, rad] in the grid's corner frame.
            goal: goal position [m, m] in the same frame (its heading is not planned).
            cancel: optional callable polled every few thousand expansions (first after 64); True
                aborts (status CANCELLED).

        Returns:
            A :class:`PlanResult`; never raises for a bad request (status INVALID / NO_PATH instead).
            The CPU budget ``max_planning_time_s`` counts this thread's CPU time from the call on.
        """
        result = self._plan(costmap, start, goal, cancel, time.perf_counter(),
                            time.thread_time() + self.config.max_planning_time_s)
        first = unseen_ahead(result.poses[:, :2], start[:2], costmap, self.config.known_radius_m, result.poses[:, 2])
        if not result.status.ok or first is None:
            return result
        away = math.hypot(result.poses[first, 0] - start[0], result.poses[first, 1] - start[1])  # frame-free
        why = (f"the path's pose {first} ({away:.2f} m from the robot, within known_radius_m = "
               f"{self.config.known_radius_m} m) could touch space not seen free yet")
        found = f"found: {result.status.value}{'; ' + result.reason if result.reason else ''}"
        turn = self._turn_first(costmap, result, start)
        if turn is not None:  # turning on the spot moves no footprint cell and faces the cameras the path's way
            return replace(result, status=PlanStatus.APPROACHED, poses=turn[0], times_s=turn[1], moved_goal_m=None,
                           held_poses=result.poses, held_times_s=result.times_s,
                           reason=f"{why}: turning in place to face the path first, then stopping to look ({found})")
        return replace(result, status=PlanStatus.NO_PATH, poses=np.zeros((0, 3)), times_s=np.zeros(0), cost=math.inf,
                       moved_goal_m=None, held_poses=result.poses,
                       held_times_s=result.times_s, reason=f"{why}: stopping to look ({found})")

    def turn_safe(self, costmap: Costmap, xy_m: Sequence[float], yaw_from_rad: float, yaw_to_rad: float) -> bool:
        """Whether the robot can turn on the spot at ``xy_m`` [m, corner frame] from ``yaw_from_rad`` to
        ``yaw_to_rad`` (the shorter way): its cell walkable for the square at every discrete heading the turn
        sweeps, the two bracketing each end included (a disc or square window: the cell walkable). Outside the
        grid: False."""
        res = costmap.resolution_m
        ix, iy = math.floor(float(xy_m[0]) / res), math.floor(float(xy_m[1]) / res)
        if not (0 <= ix < costmap.width and 0 <= iy < costmap.height):
            return False
        tables = self._tables(costmap)
        cell = iy * costmap.width + ix
        if costmap.headings is None:
            return bool(tables.walk[cell])
        period = costmap.headings.shape[0]
        step = 2.0 * math.pi / self.config.motions.num_headings
        k_from = yaw_from_rad / step
        k_to = k_from + math.remainder(yaw_to_rad - yaw_from_rad, 2.0 * math.pi) / step
        low, high = math.floor(min(k_from, k_to) + _EPS), math.ceil(max(k_from, k_to) - _EPS)
        classes = range(period) if high - low + 1 >= period else [k % period for k in range(low, high + 1)]
        spans = self._max_dk + 1
        if not all(tables.walk_cls[h * spans, cell] for h in classes):
            return False
        x, y = float(xy_m[0]) / res, float(xy_m[1]) / res  # the square at the exact position, every heading swept
        yaws = [yaw_from_rad, yaw_to_rad] + [k * step for k in range(low, min(high, low + len(self._headings) - 1) + 1)]
        return not any(self._square_hits(tables, x, y, yaw) for yaw in yaws)

    def _turn_first(self, costmap: Costmap, result: PlanResult, start: tuple[float, float, float]
                    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The turn in place a held path asks for, as ``(poses (N, 3), times_s (N,))`` from ``start``
        (:func:`turn_in_place`), or None: a path that starts with a turn in place (its pose 1 is reached later
        than one step after the start, :meth:`_result`) gets that turn; a path that leaves in a direction more
        than ``max_turn_deg`` from the robot's heading (the bearing of its first pose a step beyond
        ``known_radius_m``, the stretch the gate needs seen) a turn to face that direction."""
        poses, times = result.poses, result.times_s
        if len(poses) < 2:
            return None
        if times[1] > self.config.step_time_s + _EPS:
            heading = float(poses[1, 2])
        else:
            reach = self.config.known_radius_m + self.config.motions.step_m
            far = np.hypot(poses[:, 0] - start[0], poses[:, 1] - start[1]) >= reach - _EPS
            x, y = poses[int(np.argmax(far)) if far.any() else -1, :2]
            heading = math.atan2(y - start[1], x - start[0])
            if abs(math.remainder(heading - start[2], 2.0 * math.pi)) <= self.config.motions.max_turn_rad + _EPS:
                return None
        if not self.turn_safe(costmap, start[:2], start[2], heading):
            return None  # the square's corners could sweep into an obstacle: no turn on the spot here
        turn = self.config.turn_poses(start[0], start[1], start[2], heading)
        return turn if len(turn[0]) >= 2 else None

    def _plan(self, costmap: Costmap, start: tuple[float, float, float], goal: tuple[float, float],
              cancel: Callable[[], bool] | None, t0: float, cpu_deadline: float, step_aside: bool = True) -> PlanResult:
        """:meth:`plan` with its start time ``t0`` [s, perf_counter] and CPU deadline [s, thread_time];
        ``step_aside``: with no path, try one from a turning spot nearby (:meth:`_turning_spot`)."""
        values = [float(v) for v in (*start, *goal)]
        if len(values) != 5 or not all(math.isfinite(v) for v in values):
            return _no_path(
                t0, PlanStatus.INVALID, f"start {tuple(start)} or goal {tuple(goal)} is not finite"
            )
        escape = self._escape(costmap, (values[0], values[1], values[2]))
        if escape is not None:
            return self._plan_from_escape(costmap, (values[0], values[1], values[2]), escape,
                                          (values[3], values[4]), cancel, t0, cpu_deadline)
        request = self._prepare(costmap, (values[0], values[1], values[2]), (values[3], values[4]), t0)
        if isinstance(request, PlanResult):
            return request
        tables = self._tables(costmap)
        request, heuristics = self._heuristics(costmap, tables, request)
        result = self._search(costmap, tables, heuristics, request, cancel, t0, cpu_deadline)
        if result.status is PlanStatus.NO_PATH or (result.status is PlanStatus.APPROACHED and not request.approach):
            # A humanoid turns on the spot: facing a dead end (an obstacle seen late ahead), the path may
            # start with a turn in place. Tried only when the motions alone find nothing, so a path that
            # exists never takes a turn sharper than max_turn_deg.
            turned = self._search(costmap, tables, heuristics, request, cancel, t0, cpu_deadline,
                                  turn_in_place=True)
            if turned.status is PlanStatus.REACHED or (turned.status.ok and not result.status.ok):
                return _standing_still(replace(turned, reason=f"turns in place at the start; {turned.reason}"))
        if result.status is PlanStatus.NO_PATH and step_aside:
            spot = self._turning_spot(costmap, (values[0], values[1], values[2]))
            if spot is not None:  # boxed in at a heading it cannot turn from: a step aside, then turn there
                aside = self._plan_from_escape(costmap, (values[0], values[1], values[2]), spot,
                                               (values[3], values[4]), cancel, t0, cpu_deadline, aside=True)
                if aside.status.ok:
                    return aside
        return _standing_still(result)

    def _turning_spot(self, costmap: Costmap, start: tuple[float, float, float]) -> tuple[float, float] | None:
        """With the oriented footprint, where the robot stands cannot always be turned on (the square's corners
        reach farther than its sides): the centre [m] of the nearest cell within two steps where it can
        (:meth:`turn_safe` all round), reached by one straight step that keeps the heading (a humanoid steps
        sideways or back) and that the square at that heading can take; None: none, or another model (a turn
        in place is safe wherever the robot stands)."""
        if costmap.headings is None:
            return None
        res = costmap.resolution_m
        six, siy = math.floor(start[0] / res), math.floor(start[1] / res)
        if not (0 <= six < costmap.width and 0 <= siy < costmap.height):
            return None
        tables = self._tables(costmap)
        spans = self._max_dk + 1
        n = self.config.motions.num_headings
        spin = np.all(tables.walk_cls[::spans], axis=0).reshape(costmap.height, costmap.width)
        reach = max(1, round(2.0 * self.config.motions.step_m / res))
        x0, y0 = max(0, six - reach), max(0, siy - reach)
        iy, ix = np.nonzero(spin[y0:siy + reach + 1, x0:six + reach + 1])
        centres = np.stack([(ix + x0 + 0.5) * res, (iy + y0 + 0.5) * res], axis=1)
        dist = np.hypot(centres[:, 0] - start[0], centres[:, 1] - start[1])
        walk = tables.walk_cls[self._heading_class(costmap, round(start[2] / (2.0 * math.pi / n)))].copy()
        walk[siy * costmap.width + six] = True  # the robot stands there already
        for j in np.argsort(dist, kind="stable"):
            if dist[j] > reach * res + _EPS or (ix[j] + x0 == six and iy[j] + y0 == siy):
                continue
            x, y = (float(v) for v in centres[j])
            if math.isfinite(search.segment_cost(walk, tables.cost, costmap.width, costmap.height, start[0] / res,
                                                 start[1] / res, x / res, y / res, float(dist[j]))) \
                    and self.turn_safe(costmap, (x, y), start[2], start[2] + math.pi):
                return x, y
        return None

    def _escape(self, costmap: Costmap, start: tuple[float, float, float]) -> tuple[float, float] | None:
        """The centre [m] of the nearest walkable cell when the robot stands in a blocked cell, else None.

        The robot is where it is: a start cell blocked by the dilation (an obstacle seen late within a
        footprint of the robot) is stepped out of along a straight line to the nearest walkable cell within
        one footprint radius + 1 cell, and the path goes on from there. Farther (or no walkable cell): None,
        and :meth:`_prepare` reports the blocked start.
        """
        res = costmap.resolution_m
        six, siy = math.floor(start[0] / res), math.floor(start[1] / res)
        if not (0 <= six < costmap.width and 0 <= siy < costmap.height):
            return None
        walkable = costmap.walkable(self.config.p_walkable)
        if walkable[siy, six] or not costmap.in_grid(six, siy):
            return None
        reach = costmap.footprint_radius_cells + 1
        x0, y0 = max(0, six - reach), max(0, siy - reach)
        window = walkable[y0:siy + reach + 1, x0:six + reach + 1]
        iy, ix = np.nonzero(window)
        if len(ix) == 0:
            return None
        centres_x, centres_y = (ix + x0 + 0.5) * res, (iy + y0 + 0.5) * res
        dist = np.hypot(centres_x - start[0], centres_y - start[1])
        best = int(np.argmin(dist))
        if dist[best] > reach * res:
            return None
        return float(centres_x[best]), float(centres_y[best])

    def _plan_from_escape(self, costmap: Costmap, start: tuple[float, float, float],
                          escape: tuple[float, float], goal: tuple[float, float],
                          cancel: Callable[[], bool] | None, t0: float, cpu_deadline: float,
                          aside: bool = False) -> PlanResult:
        """Plan from the escape cell (or, ``aside``, the turning spot) and prepend the start: one straight step.

        The robot first turns on the spot towards the escape cell (``turn_time_s``), then steps; with the
        oriented footprint it keeps its heading (no turn where the square may not turn) and steps sideways or
        back, as it does to a turning spot.
        """
        keep = costmap.headings is not None
        heading = start[2] if keep else math.atan2(escape[1] - start[1], escape[0] - start[0])
        rest = self._plan(costmap, (escape[0], escape[1], heading), goal, cancel, t0, cpu_deadline,
                          step_aside=not aside)
        res = costmap.resolution_m
        p_start = float(costmap.probability[math.floor(start[1] / res), math.floor(start[0] / res)])
        away = math.hypot(escape[0] - start[0], escape[1] - start[1])
        note = (f"no path from here, nor a turn on the spot: stepped {away:.2f} m aside, keeping the heading, to "
                f"where the robot can turn" if aside else
                f"start cell is blocked (p = {p_start:.2f} >= {self.config.p_walkable}): stepped out to the "
                f"nearest walkable cell, {away:.2f} m away")
        if not rest.status.ok:
            return replace(rest, reason=f"{note}; {rest.reason}", planning_time_s=time.perf_counter() - t0)
        step_m = math.hypot(escape[0] - start[0], escape[1] - start[1])
        return replace(
            rest,
            reason=f"{note}; {rest.reason}",
            poses=np.vstack([np.array([start]), rest.poses]),
            times_s=np.concatenate(
                [[0.0], rest.times_s + self.config.turn_time_s(heading - start[2]) + step_m / self.config.velocity_mps]
            ),
            cost=rest.cost + step_m * math.exp(self.config.cost_gain * p_start),
            planning_time_s=time.perf_counter() - t0,
        )

    def _prepare(
        self, costmap: Costmap, start: tuple[float, float, float], goal: tuple[float, float], t0: float
    ) -> _Request | PlanResult:
        """Check the start, classify the goal (reachable / blocked / unreachable / outside), pick the target.

        "Reachable" is the cell graph's (:meth:`cell_graph`): the cells a sequence of motions may reach
        from the start cell, the same steps the search takes. A goal whose cell is blocked or not
        reachable aims at the reachable walkable cell nearest it: within ``goal_tolerance_m`` the search
        ends within the tolerance of the goal; within ``goal_search_radius_m`` the goal is moved there
        (REACHED, ``goal_adjusted``); farther, the path approaches it (APPROACHED) if that brings the
        robot closer. Messages give distances only (positions are the caller's to give, in its frame).
        """
        cfg = self.config
        res = costmap.resolution_m
        height, width = costmap.height, costmap.width
        p = costmap.probability
        walkable = costmap.walkable(cfg.p_walkable)
        sx, sy = start[0] / res, start[1] / res
        gx, gy = goal[0] / res, goal[1] / res
        tol = cfg.goal_tolerance_m / res
        six, siy = math.floor(sx), math.floor(sy)
        if not (0 <= six < width and 0 <= siy < height) or not costmap.in_grid(six, siy):
            return _no_path(
                t0, PlanStatus.NO_PATH, "the start is outside the grid"
            )
        if not walkable[siy, six]:
            return _no_path(
                t0,
                PlanStatus.NO_PATH,
                f"start cell ({six}, {siy}) is blocked (p = {p[siy, six]:.2f} >= {cfg.p_walkable})",
            )
        tables = self._tables(costmap)
        end_xy = self._end_offsets(res)[0]
        connected = search.reachable_kernel(tables.weights, end_xy, width, siy * width + six)
        connected = connected.reshape(height, width) & walkable
        dist = np.hypot((np.arange(width) + 0.5)[None, :] - gx, (np.arange(height) + 0.5)[:, None] - gy)
        gix, giy = math.floor(gx), math.floor(gy)
        common = dict(start=(sx, sy, start[2]), goal=(gx, gy), connected=connected)
        if not (0 <= gix < width and 0 <= giy < height) or not costmap.in_grid(gix, giy):
            iy, ix = np.unravel_index(int(np.argmin(np.where(connected, dist, np.inf))), dist.shape)
            return _Request(
                target=(ix + 0.5, iy + 0.5, tol),
                partial=True,
                adjusted=True,
                approach=True,
                note=_outside_note(float(dist[iy, ix] * res)),
                **common,
            )
        if connected[giy, gix]:
            return _Request(
                target=(gx, gy, tol), partial=False, adjusted=False, note="goal reached", **common
            )
        why = (f"the goal is in an obstacle (p = {p[giy, gix]:.2f})" if not walkable[giy, gix]
               else "the goal cannot be reached from the start")
        best = float(np.min(np.where(connected, dist, np.inf)))  # [cells] nearest reachable walkable cell centre
        # Of the cells that near (ties), the one nearest the robot; then the first in row-major order.
        from_start = np.hypot((np.arange(width) + 0.5)[None, :] - sx, (np.arange(height) + 0.5)[:, None] - sy)
        ties = connected & (dist <= best + 1e-9)
        iy, ix = np.unravel_index(int(np.argmin(np.where(ties, from_start, np.inf))), dist.shape)
        robot = math.hypot(sx - gx, sy - gy)
        if best <= tol + _EPS:
            return _Request(
                target=(gx, gy, tol), partial=True, adjusted=True,
                note=f"{why}: ending on a reachable walkable cell within goal_tolerance_m = {cfg.goal_tolerance_m} m "
                f"of it (nearest: {best * res:.2f} m)",
                **common,
            )
        # The search ends within one cell (or one step) of that cell centre's distance from the goal.
        reach = best + max(1.0, cfg.motions.step_m / res)
        moved = (ix + 0.5, iy + 0.5)
        if best * res <= cfg.goal_search_radius_m + _EPS:
            return _Request(
                target=(gx, gy, reach), partial=True, adjusted=True,
                note=f"{why}: goal moved {best * res:.2f} m to the nearest reachable walkable cell "
                f"(goal_search_radius_m = {cfg.goal_search_radius_m} m)",
                moved=moved, **common,
            )
        if best < robot - _EPS:
            return _Request(
                target=(gx, gy, reach), partial=True, adjusted=True, approach=True,
                note=f"{why}, and no reachable walkable cell lies within goal_search_radius_m = "
                f"{cfg.goal_search_radius_m} m of it: approaching the reachable cell closest to it, "
                f"{best * res:.2f} m from it",
                moved=moved, **common,
            )
        return _no_path(
            t0, PlanStatus.NO_PATH,
            f"{why}, and no reachable pose is closer to it than the robot ({robot * res:.2f} m)",
            target=goal, adjusted=True,
        )

    def _tables(self, costmap: Costmap) -> _Tables:
        """The per-map tables (motion costs, cell graph, walkable cells); the last map's are reused."""
        cached = self._tables_cache
        if cached is not None and cached[0] is costmap:
            return cached[1]
        walk = np.ascontiguousarray(costmap.walkable(self.config.p_walkable).ravel())
        cost = np.ascontiguousarray(costmap.cost_per_m(self.config.cost_gain).ravel())
        least = self._swept_least(costmap, walk, cost)
        walk_cls, cost_cls = self._classes(costmap, walk, cost)
        lethal, near, half_side = self._exact_square(costmap)
        tables = _Tables(weights=self._weights(costmap, walk, least), end_xy=self._lattice(costmap.resolution_m).end_xy,
                         width=costmap.width, height=costmap.height, walk=walk, cost=cost, walk_cls=walk_cls,
                         cost_cls=cost_cls, lethal=lethal, near=near, half_side=half_side)
        self._tables_cache = (costmap, tables)
        return tables

    @staticmethod
    def _square_hits(tables: _Tables, x: float, y: float, heading_rad: float) -> bool:
        """The exact check of the oriented square at (x, y) [cells], where it is needed."""
        if tables.half_side <= 0.0 or not (0 <= x < tables.width and 0 <= y < tables.height):
            return False
        if not tables.near[math.floor(y) * tables.width + math.floor(x)]:
            return False
        return bool(search.square_hits(tables.lethal, tables.width, tables.height, x, y, heading_rad,
                                       tables.half_side))

    def _exact_square(self, costmap: Costmap) -> tuple[np.ndarray, np.ndarray, float]:
        """The oriented footprint's exact check (:func:`gaze_nav.core.search.square_hits`): the lethal raw cells
        (``p >= p_walkable``), the cells near enough to one for the robot's square to reach it, and the square's
        half-side [cells]; for the other models, nothing (half-side 0)."""
        cells = costmap.width * costmap.height
        if costmap.headings is None or costmap.raw is None or costmap.footprint_m <= 0.0:
            return np.zeros(cells, dtype=bool), np.zeros(cells, dtype=bool), 0.0
        half_side = costmap.footprint_m / 2.0 / costmap.resolution_m
        lethal = costmap.raw >= self.config.p_walkable
        # From the robot's cell centre: its exact position (half a cell diagonal off), the square's corner, a
        # lethal cell's nearest corner (half a cell diagonal more).
        reach = int(math.ceil((half_side + 1.0) * math.sqrt(2.0)))
        o = np.arange(-reach, reach + 1)
        kernel = (np.hypot(o[None, :], o[:, None]) <= reach + 1e-9).astype(np.uint8)
        near = cv2.dilate(lethal.astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
        return np.ascontiguousarray(lethal.ravel()), np.ascontiguousarray(near.ravel()), half_side

    def _classes(self, costmap: Costmap, walk: np.ndarray, cost: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Per footprint class (the headings a step's square takes, from its lower heading on), the walkable
        cells and costs per metre; one class for the disc and the square window."""
        if costmap.headings is None:
            return walk.reshape(1, -1), cost.reshape(1, -1)
        cfg = self.config
        heads = costmap.headings.reshape(costmap.headings.shape[0], -1)
        period = heads.shape[0]
        spans = self._max_dk + 1
        inside = np.ones(heads.shape[1], dtype=bool) if costmap.inside is None else costmap.inside.ravel()
        extra = 0.0 if costmap.extra_cost_per_m is None else costmap.extra_cost_per_m.ravel()
        walk_one = (heads < cfg.p_walkable) & inside
        exp_one = np.exp(cfg.cost_gain * heads)  # exp is monotonic: the max over a span is exp(gain * max p)
        walk_cls = np.empty((period * spans, heads.shape[1]), dtype=bool)
        cost_cls = np.empty((period * spans, heads.shape[1]))
        for lo in range(period):
            walk, cost = walk_one[lo], exp_one[lo]
            for dk in range(spans):
                if dk:
                    walk, cost = walk & walk_one[(lo + dk) % period], np.maximum(cost, exp_one[(lo + dk) % period])
                walk_cls[lo * spans + dk] = walk
                cost_cls[lo * spans + dk] = cost + extra
        return walk_cls, cost_cls

    def _heading_class(self, costmap: Costmap, k: int) -> int:
        """The footprint class of the square held at heading ``k`` (0 unless the footprint is oriented)."""
        return 0 if costmap.headings is None else (k % costmap.headings.shape[0]) * (self._max_dk + 1)

    def _motion_cls(self, costmap: Costmap) -> np.ndarray:
        """(headings, motions) the footprint class of each motion from each heading."""
        n = self.config.motions.num_headings
        if costmap.headings is None:
            return np.zeros((n, len(self._turn_dk)), dtype=np.int64)
        period = costmap.headings.shape[0]
        spans = self._max_dk + 1
        k = np.arange(n)[:, None]
        k2 = k + self._turn_dk[None, :]
        return (np.minimum(k, k2) % period) * spans + np.abs(self._turn_dk)[None, :]

    def _heuristics(self, costmap: Costmap, tables: _Tables, req: _Request) -> tuple[_Request, _Heuristics]:
        """Both lower bounds of the request's target (radial, per cell)."""
        res = costmap.resolution_m
        cfg = self.config
        radial = radial_heuristic(costmap.probability, req.connected, req.target, cfg.cost_gain, res,
                                  step_cells=cfg.motions.step_m / res,
                                  cost_per_m=tables.cost.reshape(costmap.height, costmap.width))
        params = np.array([radial.bin_cells, radial.tol_cells, radial.step_cells, radial.step_cost,
                           cfg.turn_cost_per_rad])
        cell = self._cell_bound(costmap, tables.weights, req.target, radial, req.connected)
        return req, _Heuristics(radial=radial, params=params, cell=np.ascontiguousarray(cell))

    def _search(
        self, costmap: Costmap, tables: _Tables, heur: _Heuristics, req: _Request,
        cancel: Callable[[], bool] | None, t0: float, cpu_deadline: float, turn_in_place: bool = False,
    ) -> PlanResult:
        """The A* loop (:func:`gaze_nav.core.search.astar_run`, in chunks), in cell units.

        Between chunks: ``cancel()`` (status CANCELLED) and the thread's CPU time against
        ``cpu_deadline`` [s of ``time.thread_time``] (BUDGET_EXCEEDED). ``turn_in_place``: the first step
        may take any heading (the robot turns on the spot before it), not only those within
        ``max_turn_deg`` of the start heading.
        """
        cfg = self.config
        motions = cfg.motions
        n = motions.num_headings
        res = costmap.resolution_m
        width, height = costmap.width, costmap.height
        geometry = self.heading_geometry(res)
        sx, sy, syaw = req.start
        tx, ty, ttol = req.target
        ttol += _EPS  # a pose exactly at goal_tolerance_m counts as reached despite rounding
        gx, gy = req.goal
        start_cell = math.floor(sy) * width + math.floor(sx)
        state = self._search_state(width * height, width * height * _BIN_SUBDIVISION**2 * n, start_cell,
                                   math.hypot(sx - gx, sy - gy))

        def finish(status: PlanStatus, reason: str, last: int | None) -> PlanResult:
            return self._result(costmap, req, status, reason, last, state, t0, turn_in_place)

        if math.hypot(sx - tx, sy - ty) <= ttol:
            return finish(PlanStatus.REACHED, "", -1)
        within = motions.headings_within_turn(syaw)
        first_k = np.array([k for k in range(n) if k in within or self.turn_safe(
            costmap, (sx * res, sy * res), syaw, motions.heading_rad(k))] if turn_in_place else within, dtype=np.int64)
        motion_cls = self._motion_cls(costmap)
        first = np.empty((3, len(first_k)))
        for j, k in enumerate(first_k.tolist()):
            # Like every step: costed on exactly the cells it crosses from the robot's position.
            x2, y2 = sx + geometry[k].dx_cells, sy + geometry[k].dy_cells
            c = self._heading_class(costmap, k)
            total = float(search.segment_cost(tables.walk_cls[c], tables.cost_cls[c], width, height, sx, sy, x2, y2,
                                              motions.step_m))
            if self._square_hits(tables, x2, y2, motions.heading_rad(k)):
                total = math.inf
            turn = abs(math.remainder(motions.heading_rad(k) - syaw, 2.0 * math.pi))
            first[:, j] = (total + cfg.turn_cost_per_rad * turn, x2, y2)
        radial = heur.radial
        search.astar_init(first_k, first[0], first[1], first[2], tables.walk, heur.cell, radial.base,
                          radial.slope, heur.params, self._headings, width, height, _BIN_SUBDIVISION, tx, ty,
                          state.bin_state, state.bins, state.heap, state.ints)
        if state.ints[search.I_HEAP] == 0:
            return finish(
                PlanStatus.NO_PATH,
                "no sequence of motions reaches the goal from the start (every way needs a step "
                "that touches a blocked cell or leaves the grid)",
                None,
            )
        stop_at = _FIRST_CHUNK
        while True:
            code = search.astar_run(
                tables.cost_cls, cfg.motions.step_m, tables.walk, tables.walk_cls, motion_cls, tables.lethal,
                tables.near, tables.half_side, heur.cell, radial.base,
                radial.slope, heur.params, self._headings, self._step_dx(res), self._step_dy(res), self._turn_dk,
                self._turn_cost, width, height,
                _BIN_SUBDIVISION, tx, ty, ttol, gx, gy, True, cfg.max_expansions, stop_at,
                state.bin_state, state.bins, state.cell_expanded, state.heap, state.ints, state.floats)
            count = int(state.ints[search.I_COUNT])
            if code == search.HEAP_FULL:
                state.grow()
            elif code == search.RUNNING:
                if cancel is not None and cancel():
                    return finish(PlanStatus.CANCELLED, f"cancelled after {count} expansions", None)
                if time.thread_time() > cpu_deadline:
                    return finish(
                        PlanStatus.BUDGET_EXCEEDED,
                        f"max_planning_time_s = {cfg.max_planning_time_s} s of CPU time over after {count} "
                        "expansions",
                        None,
                    )
                stop_at = count + _CHUNK
            elif code == search.REACHED:
                return finish(PlanStatus.REACHED, "", int(state.ints[search.I_LAST]))
            elif code == search.BUDGET:
                return finish(PlanStatus.BUDGET_EXCEEDED, f"max_expansions = {cfg.max_expansions} reached", None)
            elif int(state.ints[search.I_CLOSEST]) >= 0:
                return finish(
                    PlanStatus.APPROACHED,
                    f"search exhausted after {count} expansions: the motions cannot get within the tolerance; "
                    f"ending at the explored state closest to the goal",
                    int(state.ints[search.I_CLOSEST]),
                )
            else:
                return finish(
                    PlanStatus.NO_PATH, f"search exhausted after {count} expansions: no path to the goal", None
                )

    def _search_state(self, num_cells: int, num_bins: int, start_cell: int, closest_d: float) -> search.SearchState:
        """The (reused) search arrays for this grid size, reset for a new search."""
        state = self._state_cache
        if state is None or len(state.cell_expanded) != num_cells or len(state.bin_state) != num_bins:
            state = search.SearchState.create(num_cells, num_bins, start_cell, closest_d)
            self._state_cache = state
        else:
            state.reset(start_cell, closest_d)
        return state

    def _step_dx(self, resolution_m: float) -> np.ndarray:
        """(headings,) x of one step along each heading [cells]."""
        return self._steps(resolution_m)[0]

    def _step_dy(self, resolution_m: float) -> np.ndarray:
        """(headings,) y of one step along each heading [cells]."""
        return self._steps(resolution_m)[1]

    def _steps(self, resolution_m: float) -> tuple[np.ndarray, np.ndarray]:
        cached = self._steps_cache.get(resolution_m)
        if cached is None:
            geometry = self.heading_geometry(resolution_m)
            cached = (np.array([g.dx_cells for g in geometry]), np.array([g.dy_cells for g in geometry]))
            self._steps_cache[resolution_m] = cached
        return cached

    def _result(
        self,
        costmap: Costmap,
        req: _Request,
        status: PlanStatus,
        reason: str,
        last: int | None,
        state: search.SearchState,
        t0: float,
        turn_in_place: bool,
    ) -> PlanResult:
        """Assemble the :class:`PlanResult` (path by following parents back from ``last``; -1 = start).

        With ``turn_in_place`` the first motion's turn happens on the spot before its step and takes
        ``|turn| / turn_rate_dps``: every pose after the start is reached that much later.
        """
        cfg = self.config
        res = costmap.resolution_m
        width = costmap.width
        n = cfg.motions.num_headings
        cells = np.flatnonzero(state.cell_expanded)
        closed_cells = np.stack([cells % width, cells // width], axis=1)
        aim = req.moved if req.moved is not None else req.target
        target_m = (aim[0] * res, aim[1] * res)
        expansions = int(state.ints[search.I_EXPANDED])
        if last is None:
            return _no_path(
                t0,
                status,
                reason,
                target=target_m,
                adjusted=req.adjusted,
                closed=closed_cells,
                n=expansions,
            )
        chain = []
        b = last
        while b != -1:
            _, x, y, parent = state.bins[b].tolist()
            chain.append((x * res, y * res, cfg.motions.heading_rad(b % n)))
            b = int(parent)
        chain.append((req.start[0] * res, req.start[1] * res, req.start[2]))
        poses = np.array(chain[::-1], dtype=np.float64)
        times = np.arange(len(poses), dtype=np.float64) * cfg.step_time_s
        if turn_in_place and len(poses) > 1:
            times[1:] += cfg.turn_time_s(poses[1, 2] - poses[0, 2])
        if req.approach:
            status = PlanStatus.APPROACHED
        return PlanResult(
            status=status,
            reason=req.note if not reason else f"{req.note}; {reason}",
            poses=poses,
            times_s=times,
            cost=0.0 if last == -1 else float(state.bins[last, 0]),
            closed_cells=closed_cells,
            expansions=expansions,
            target_m=target_m,
            goal_adjusted=req.adjusted,
            planning_time_s=time.perf_counter() - t0,
            moved_goal_m=None if req.moved is None else (float(poses[-1, 0]), float(poses[-1, 1])),
        )


@dataclass(frozen=True, eq=False)
class _Tables:
    """Per-map search tables (built once per costmap)."""

    weights: np.ndarray  # (cells, J) the cell graph, dense (Planner.cell_weights)
    end_xy: np.ndarray  # (J, 2) the cell graph's offsets
    width: int
    height: int
    walk: np.ndarray  # (cells,) bool, p < p_walkable
    cost: np.ndarray  # (cells,) cost per metre, exp(cost_gain p) + inflation
    walk_cls: np.ndarray  # (classes, cells) bool: walkable for a step of that footprint class
    cost_cls: np.ndarray  # (classes, cells) cost per metre for a step of that class
    lethal: np.ndarray  # (cells,) bool, raw p >= p_walkable (the exact square check; oriented footprint)
    near: np.ndarray  # (cells,) bool: the exact check is needed at an end pose in these cells
    half_side: float  # the exact check's square half-side [cells]; 0: none

    @property
    def graph(self) -> sparse.csr_matrix:
        """The reversed cell graph as CSR (:meth:`Planner.cell_graph`; built on demand, for inspection)."""
        return _reversed_graph(self.weights, self.end_xy, self.width, self.height)

    @property
    def forward(self) -> sparse.csr_matrix:
        """The forward cell graph as CSR (row = start cell; built on demand, for inspection)."""
        return self.graph.T.tocsr()


def _reversed_graph(weights: np.ndarray, end_xy: np.ndarray, width: int, height: int) -> sparse.csr_matrix:
    """The dense cell graph ``weights`` (cells, J) as a CSR matrix, row = end cell ``A + end_xy[j]``, column = ``A``."""
    size = width * height
    a, j = np.nonzero(np.isfinite(weights))
    b = a + end_xy[j, 1] * width + end_xy[j, 0]
    return sparse.csr_matrix((weights[a, j], (b, a)), shape=(size, size))


@dataclass(frozen=True, eq=False)
class _Lattice:
    """The steps' geometry per resolution as the compiled kernels take it (flat int64 arrays)."""

    sets_xy: np.ndarray  # (T, 2) the distinct swept sets' offsets, set s = sets_xy[sets_start[s]:sets_start[s+1]]
    sets_start: np.ndarray  # (S + 1,)
    heading_set: np.ndarray  # (headings,) each heading's swept set
    pad: int  # the largest offset of a swept set [cells]
    end_xy: np.ndarray  # (J, 2) the distinct end-cell offsets (Planner._end_offsets)
    group_start: np.ndarray  # (J + 1,) per end offset, its headings' distinct swept sets:
    group_sets: np.ndarray  # group_sets[group_start[j]:group_start[j + 1]]


@dataclass(frozen=True, eq=False)
class _Heuristics:
    """Per-request heuristic tables."""

    radial: RadialHeuristic
    params: np.ndarray  # (bin_cells, tol_cells, step_cells, step_cost, turn_cost_per_rad) for the kernel
    cell: np.ndarray  # (cells,) the cell Dijkstra bound


@dataclass(frozen=True)
class _Request:
    """A checked planning request, in cell units of the corner frame."""

    start: tuple[float, float, float]  # x, y [cells], yaw [rad]
    goal: tuple[float, float]  # the goal as given [cells]
    target: tuple[float, float, float]  # what the search aims at: x, y, tolerance [cells]
    partial: bool  # goal outside the grid: end at the closest explored state if the target is missed
    adjusted: bool
    note: str
    connected: np.ndarray  # (height, width) bool: walkable cells the cell graph reaches from the start cell
    moved: tuple[float, float] | None = None  # the moved goal [cells] (reported as target_m)
    approach: bool = False  # the path only approaches the goal (status APPROACHED)


def turn_in_place(yaw_from_rad: float, yaw_to_rad: float, step_rad: float,
                  turn_rate_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
    """A turn on the spot, the shorter way round, as a timed sequence of headings.

    Returns ``(yaws (N,), times_s (N,))``: ``yaws[0] = yaw_from_rad``, then steps of at most ``step_rad``
    [rad] up to ``yaw_to_rad`` (unwrapped, so consecutive headings never differ by more than a step), each
    reached at ``|yaw - yaw_from| / turn_rate_rad_s`` [s]. A turn of (almost) nothing gives one heading.

    Raises:
        ValueError: for non-finite angles or a step or rate that is not positive.
    """
    if not (math.isfinite(yaw_from_rad) and math.isfinite(yaw_to_rad)):
        raise ValueError(f"turn from {yaw_from_rad} to {yaw_to_rad}: the angles must be finite")
    if not (step_rad > 0.0 and turn_rate_rad_s > 0.0):
        raise ValueError(f"turn step {step_rad} rad and rate {turn_rate_rad_s} rad/s must be positive")
    turn = math.remainder(yaw_to_rad - yaw_from_rad, 2.0 * math.pi)
    steps = max(1, math.ceil(abs(turn) / step_rad - 1e-9))
    yaws = yaw_from_rad + turn * np.arange(steps + 1) / steps
    if abs(turn) < 1e-9:
        yaws = yaws[:1]
    return yaws, np.abs(yaws - yaw_from_rad) / turn_rate_rad_s


def unseen_ahead(path_xy_m: np.ndarray, robot_xy_m: Sequence[float], costmap: Costmap, known_radius_m: float,
                 yaws_rad: np.ndarray | None = None) -> int | None:
    """Index of the first pose within ``known_radius_m`` [m] of the robot whose cell is
    :attr:`~gaze_nav.core.costmap.Costmap.unseen`, or None (none; no unseen map; ``known_radius_m`` 0).
    Poses in the corner frame [m]; poses outside the grid are not checked (they are never that near). With the
    poses' ``yaws_rad`` (N,) and an oriented costmap, a pose is checked for the square at its heading
    (:attr:`~gaze_nav.core.costmap.Costmap.unseen_headings`)."""
    xy = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    if costmap.unseen is None or known_radius_m <= 0.0 or not len(xy):
        return None
    near = np.hypot(xy[:, 0] - robot_xy_m[0], xy[:, 1] - robot_xy_m[1]) <= known_radius_m + _EPS
    cells = np.floor(xy / costmap.resolution_m).astype(np.int64)
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < costmap.width) & (cells[:, 1] >= 0) & (cells[:, 1] < costmap.height)
    hit = np.zeros(len(xy), dtype=bool)
    if costmap.unseen_headings is not None and yaws_rad is not None:
        h = costmap.orientations(np.asarray(yaws_rad, dtype=np.float64).reshape(-1)[inside])
        hit[inside] = costmap.unseen_headings[h, cells[inside, 1], cells[inside, 0]]
    else:
        hit[inside] = costmap.unseen[cells[inside, 1], cells[inside, 0]]
    found = np.nonzero(near & hit)[0]
    return int(found[0]) if len(found) else None


def walkable_remainder(path_xy_m: np.ndarray, robot_xy_m: tuple[float, float], costmap: Costmap,
                       p_walkable: float, known_radius_m: float = 0.0, yaws_rad: np.ndarray | None = None
                       ) -> int | None:
    """Index of the path pose nearest the robot if every pose from it on is walkable and at least one
    more pose follows it (the remainder still moves the robot), else None.

    ``path_xy_m`` (N, 2) and ``robot_xy_m`` are in the costmap's corner frame [m]. A pose is walkable
    when its cell has ``p < p_walkable``; poses outside the grid count as walkable (unknown, the prior);
    the remainder's poses within ``known_radius_m`` of the robot must not be unseen (:func:`unseen_ahead`).
    The test a previous path must pass to be kept while a new search fails (``planner_node``).
    """
    xy = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    if not len(xy):
        return None
    first = int(np.argmin(np.hypot(xy[:, 0] - robot_xy_m[0], xy[:, 1] - robot_xy_m[1])))
    if first == len(xy) - 1:
        return None
    cells = np.floor(xy[first:] / costmap.resolution_m).astype(np.int64)
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < costmap.width) & (cells[:, 1] >= 0) & (cells[:, 1] < costmap.height)
    yaws = None if yaws_rad is None else np.asarray(yaws_rad, dtype=np.float64).reshape(-1)[first:]
    if costmap.headings is not None and yaws is not None:
        p = costmap.headings[costmap.orientations(yaws[inside]), cells[inside, 1], cells[inside, 0]]
    else:
        p = costmap.probability[cells[inside, 1], cells[inside, 0]]
    if np.any(p >= p_walkable):
        return None
    if unseen_ahead(xy[first:], robot_xy_m, costmap, known_radius_m, yaws) is not None:
        return None
    return first


def turn_lower_bound(heading_rad: float, dx: float, dy: float, tol: float, turn_cost_per_rad: float) -> float:
    """Least turning cost still to pay from ``heading_rad`` towards a disc at (dx, dy), radius ``tol``.

    The steps' directions must span the cone under which the disc is seen (half-angle
    ``asin(tol / d)``), or their sum could not point into it, and headings change continuously, so
    the robot turns at least from its heading to the nearest edge of that cone.
    """
    return float(search.turn_bound(float(heading_rad), float(dx), float(dy), float(tol), float(turn_cost_per_rad)))


def _outside_note(distance_m: float) -> str:
    """The diagnostics text of a goal outside the grid."""
    return (f"the goal is outside the grid: approaching through the reachable cell closest to it, "
            f"{distance_m:.2f} m from it")


def _standing_still(result: PlanResult) -> PlanResult:
    """An APPROACHED result whose path does not move the robot (a single pose: no reachable pose nearer
    the goal than one cell or step) is a NO_PATH (closed cells and expansions kept): an empty path stops
    the robot and starts the recovery, where a one-pose path would look like having arrived."""
    if result.status is not PlanStatus.APPROACHED or len(result.poses) > 1:
        return result
    return replace(result, status=PlanStatus.NO_PATH, poses=np.zeros((0, 3)), times_s=np.zeros(0), cost=math.inf,
                   reason=f"{result.reason}; no reachable pose brings the robot closer", moved_goal_m=None)


def _no_path(
    t0: float,
    status: PlanStatus,
    reason: str,
    target: tuple[float, float] = (math.nan, math.nan),
    adjusted: bool = False,
    closed: np.ndarray | None = None,
    n: int = 0,
) -> PlanResult:
    """A :class:`PlanResult` without a path."""
    return PlanResult(
        status=status,
        reason=reason,
        poses=np.zeros((0, 3)),
        times_s=np.zeros(0),
        cost=math.inf,
        closed_cells=np.zeros((0, 2), dtype=np.int64) if closed is None else closed,
        expansions=n,
        target_m=(float(target[0]), float(target[1])),
        goal_adjusted=adjusted,
        planning_time_s=time.perf_counter() - t0,
    )


@dataclass(frozen=True)
class RadialHeuristic:
    """Piecewise-linear admissible cost-to-go ``h(D)`` of the distance ``D`` [cells] to the target.

    ``h(D) = base[i] + slope[i] * (D / bin_cells - i)`` with ``i = floor(D / bin_cells)``, plus the
    whole-step term ``step_cost * (ceil(s) - s)`` with ``s = (D - tol) / step``: at least
    ``ceil(s)`` steps are needed to get within ``tol``, and the length walked beyond ``D - tol``
    costs at least the cheapest cost per metre (``step_cost`` per step).

    Attributes:
        base: (B,) radial integral at the start of each radial bin.
        slope: (B,) increase of the integral across each bin (huge beyond any allowed cell).
        bin_cells: radial bin width [cells].
        tol_cells: the target's tolerance radius [cells].
        step_cells: step length [cells] (inf: no whole-step term).
        step_cost: least cost of one step, ``step_m * exp(cost_gain * p_min)`` (0: no whole-step term).
    """

    base: np.ndarray
    slope: np.ndarray
    bin_cells: float
    tol_cells: float = 0.0
    step_cells: float = math.inf
    step_cost: float = 0.0

    def __call__(self, distance_cells: float) -> float:
        """``h`` at ``distance_cells`` from the target (clamped to the last bin)."""
        return float(search.radial_bound(self.base, self.slope, self.bin_cells, self.tol_cells, self.step_cells,
                                         self.step_cost, float(distance_cells)))


def radial_heuristic(
    probability: np.ndarray,
    allowed: np.ndarray,
    target: tuple[float, float, float],
    cost_gain: float,
    resolution_m: float,
    bin_cells: float = _HEURISTIC_BIN_CELLS,
    step_cells: float | None = None,
    cost_per_m: np.ndarray | None = None,
) -> RadialHeuristic:
    """Admissible cost-to-go as a function of the distance to the target.

    Any path from distance ``D`` of the target to its tolerance disc (radius ``tol``) crosses every
    circle of radius ``r`` in ``[tol, D]``, each time moving at least ``|dr|``, inside an allowed cell.
    With ``c_min(r)`` the least cost per metre ``exp(cost_gain p)`` of the allowed cells that reach
    radius ``r``, ``h(D) = integral_tol^D c_min(r) dr`` never overestimates (every step is costed on
    the cells it actually crosses). ``c_min`` is taken per radial bin (the minimum over the bin, so the piecewise-linear
    integral is a lower bound again). On a uniform map this is exactly ``c * (D - tol)``: the Euclidean
    distance times the cost per metre.

    Args:
        probability: (height, width) dilated probabilities.
        allowed: (height, width) bool, the cells a path may cross (walkable and connected to the start).
        target: (x, y, tolerance) [cells, corner frame].
        cost_gain: exponent gain of the cost.
        resolution_m: cell size [m] (the result is in the cost's metre-weighted units).
        bin_cells: radial bin width [cells].
        step_cells: the motions' step length [cells], for the whole-step term (None: without it).
        cost_per_m: (height, width) cost per metre of each cell (None: ``exp(cost_gain p)``; the planner
            passes :meth:`Costmap.cost_per_m`, which adds the inflation cost).

    Returns:
        The :class:`RadialHeuristic`, with bins up to (a little beyond) the farthest allowed cell.
    """
    tx, ty, tol = (float(v) for v in target)
    allowed = np.ascontiguousarray(np.asarray(allowed, dtype=bool).ravel())
    cost_map = np.exp(cost_gain * np.asarray(probability)) if cost_per_m is None else np.asarray(cost_per_m)
    width = int(np.shape(probability)[1])
    # Per radial bin (spare bins: lookups just past the last cell) the least cost of the allowed cells
    # whose square reaches into it (compiled).
    c_min = search.radial_cost_bins(allowed, np.ascontiguousarray(cost_map, dtype=np.float64).ravel(), width, tx, ty,
                                    float(bin_cells))
    any_allowed = bool(allowed.any())
    # Per bin: the least cost of crossing it radially, counted only from the first bin past tol.
    slope = np.minimum(c_min, 1e30) * (bin_cells * resolution_m)
    slope[: int(math.ceil(tol / bin_cells - 1e-9))] = 0.0
    base = np.concatenate([[0.0], np.cumsum(slope)[:-1]])
    if step_cells is None or not any_allowed:
        return RadialHeuristic(base=base, slope=slope, bin_cells=bin_cells, tol_cells=tol)
    step_cost = float(cost_map.ravel()[allowed].min()) * step_cells * resolution_m
    return RadialHeuristic(base, slope, bin_cells, tol_cells=tol, step_cells=step_cells, step_cost=step_cost)
