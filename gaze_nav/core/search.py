"""The planner's compiled search kernel: hybrid A* over the motion lattice, and its heuristics, once.

:mod:`gaze_nav.core.planner` prepares per map the cell graph and two admissible heuristic tables, with
the compiled kernels here (:func:`swept_least_kernel`, :func:`cell_weights_kernel`,
:func:`reachable_kernel`, :func:`radial_cost_bins`, :func:`cell_bound_kernel`); this module runs the A*
loop on them in compiled code (numba, ``nopython``, ``cache=True``, ``nogil=True``), so one expansion
costs a few hundred nanoseconds instead of tens of microseconds of interpreter time, and a search
running in a worker thread does not hold the GIL. :func:`warm_up` compiles every kernel (or loads it
from numba's cache) at start-up.

The search state lives in numpy arrays owned by the caller (:class:`SearchState`), so the kernel runs
in *chunks*: :func:`astar_run` expands states until a given expansion count, returns, and is called
again to continue where it stopped. Between chunks the caller polls its cancel callable and its CPU
time budget (a compiled function cannot read a thread's CPU clock or call Python). A chunk also
returns when the open list's arrays are full; the caller doubles them and goes on.

Semantics are those documented in :mod:`gaze_nav.core.planner` (bins of half a cell and one heading,
the exact position kept per bin, a step checked and costed on exactly the cells it crosses from that
position (:func:`segment_cost`, on its footprint class's map) plus its ``turn_cost``, f = g + h with
``h = max(radial bound, cell bound) + turn bound``). The open list is a 4-ary heap ordered by
``(f, h, bin)`` lexicographically, a total order, so the expansion order is a pure function of the inputs
(not of the heap's shape): the same inputs always give the same path. A successor is rejected on its end
cell and its bin before its step is traversed (each test only skips it, so their order changes nothing).

Heuristic functions (:func:`radial_bound`, :func:`turn_bound`) are compiled too and are the single
implementation: the kernel calls them, and so do :class:`gaze_nav.core.planner.RadialHeuristic` and
:func:`gaze_nav.core.planner.turn_lower_bound` from Python.

:class:`LatestOnlyWorker` runs searches off the caller's thread, latest only (a newer request cancels
the running one).

Units: cells of the grid's corner frame (x along the width), radians, cost in metre-weighted units.
Pure numpy + numba, no ROS.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

__all__ = [
    "BUDGET",
    "EXHAUSTED",
    "HEAP_FULL",
    "REACHED",
    "LatestOnlyWorker",
    "RUNNING",
    "SearchState",
    "astar_init",
    "astar_run",
    "cell_bound_kernel",
    "cell_distance_ranges",
    "cell_weights_kernel",
    "swept_least_kernel",
    "radial_bound_cells",
    "radial_cost_bins",
    "reachable_kernel",
    "radial_bound",
    "remainder_2pi",
    "segment_cost",
    "square_hits",
    "turn_bound",
    "warm_up",
]

#: Return codes of :func:`astar_run`.
RUNNING = 0  # the chunk's expansion count was reached: call again to continue
REACHED = 1  # a state within the target's tolerance was expanded (``ints[I_LAST]``)
EXHAUSTED = 2  # the open list is empty
BUDGET = 3  # max_expansions reached
HEAP_FULL = 4  # the open list's arrays are full: grow them (:meth:`SearchState.grow`) and call again

# Slots of SearchState.ints / floats.
I_HEAP, I_COUNT, I_EXPANDED, I_CLOSEST, I_LAST = 0, 1, 2, 3, 4
F_CLOSEST = 0

_TWO_PI = 2.0 * math.pi


@numba.njit(cache=True, nogil=True)
def remainder_2pi(x: float) -> float:
    """IEEE remainder of ``x`` by 2 pi, in [-pi, pi] (exactly ``math.remainder(x, 2 * math.pi)``)."""
    y = _TWO_PI
    absx = abs(x)
    if absx <= 0.5 * y:  # already in range (at exactly half of y the half-way rule keeps it too)
        return x
    m = np.fmod(absx, y)
    c = y - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:  # half-way: round to the even multiple
        r = m - 2.0 * np.fmod(0.5 * (absx - m), y)
    return math.copysign(1.0, x) * r


@numba.njit(cache=True, nogil=True, inline="always")
def _wrap_2pi(x: float) -> float:
    """:func:`remainder_2pi`, with a fast exact path for ``|x| <= 4 pi`` (one subtraction of 2 pi, exact there
    by Sterbenz's lemma; ties and larger angles go to :func:`remainder_2pi`)."""
    y = _TWO_PI
    absx = abs(x)
    if absx <= 0.5 * y:
        return x
    r = x + y if x < 0.0 else x - y
    if absx <= 2.0 * y and abs(r) < 0.5 * y:
        return r
    return remainder_2pi(x)


@numba.njit(cache=True, nogil=True)
def radial_bound(base: np.ndarray, slope: np.ndarray, bin_cells: float, tol_cells: float, step_cells: float,
                 step_cost: float, distance_cells: float) -> float:
    """The radial lower bound ``h(D)`` at ``distance_cells`` from the target (see ``RadialHeuristic``).

    ``base[i] + slope[i] * (D / bin_cells - i)`` with ``i = floor(D / bin_cells)`` clamped to the last
    bin, plus ``step_cost * (ceil(s) - s)`` with ``s = (D - tol_cells) / step_cells`` when ``s > 0``.
    """
    q = distance_cells / bin_cells
    i = min(int(q), base.shape[0] - 1)
    h = base[i] + slope[i] * (q - i)
    s = (distance_cells - tol_cells) / step_cells - 1e-6
    if s > 0.0:
        h += step_cost * (math.ceil(s) - s)
    return h


@numba.njit(cache=True, nogil=True)
def turn_bound(heading_rad: float, dx: float, dy: float, tol: float, turn_cost_per_rad: float) -> float:
    """Least turning cost from ``heading_rad`` towards a disc at (dx, dy), radius ``tol`` [cells].

    The steps' directions must span the cone under which the disc is seen (half-angle
    ``asin(tol / d)``), so the robot turns at least from its heading to the nearest edge of that cone.
    """
    return _turn_bound(heading_rad, dx, dy, math.hypot(dx, dy), tol, turn_cost_per_rad)


@numba.njit(cache=True, nogil=True, inline="always")
def _turn_bound(heading_rad: float, dx: float, dy: float, d: float, tol: float, turn_cost_per_rad: float) -> float:
    """:func:`turn_bound` with the distance ``d = hypot(dx, dy)`` already known."""
    if turn_cost_per_rad == 0.0 or d <= tol:
        return 0.0
    off = abs(_wrap_2pi(math.atan2(dy, dx) - heading_rad)) - math.asin(tol / d)
    return turn_cost_per_rad * off if off > 0.0 else 0.0


@numba.njit(cache=True, nogil=True)
def segment_cost(walk: np.ndarray, cost: np.ndarray, width: int, height: int, x: float, y: float, x2: float,
                 y2: float, length_m: float) -> float:
    """Cost of the straight step (x, y) -> (x2, y2) [cells]: ``sum_i l_i cost[i]`` over the cells it
    crosses (``l_i`` its length in cell i [m], ``sum l_i = length_m``); ``inf`` if it crosses a cell that
    is not ``walk`` or leaves the grid.

    Exact grid traversal (Amanatides-Woo) from the step's actual start; a cell only touched at an edge or
    a corner (zero length inside) is not crossed. ``walk``/``cost``: (cells,) flat ``iy * width + ix``.
    """
    ix = int(math.floor(x))
    iy = int(math.floor(y))
    dx = x2 - x
    dy = y2 - y
    if dx > 0.0:
        sx, tmx, tdx = 1, (ix + 1.0 - x) / dx, 1.0 / dx
    elif dx < 0.0:
        sx, tmx, tdx = -1, (x - ix) / -dx, -1.0 / dx
    else:
        sx, tmx, tdx = 0, np.inf, np.inf
    if dy > 0.0:
        sy, tmy, tdy = 1, (iy + 1.0 - y) / dy, 1.0 / dy
    elif dy < 0.0:
        sy, tmy, tdy = -1, (y - iy) / -dy, -1.0 / dy
    else:
        sy, tmy, tdy = 0, np.inf, np.inf
    t = 0.0
    total = 0.0
    while True:
        t_next = min(tmx, tmy, 1.0)
        if t_next > t + 1e-12:
            if ix < 0 or ix >= width or iy < 0 or iy >= height:
                return np.inf
            cell = iy * width + ix
            if not walk[cell]:
                return np.inf
            total += (t_next - t) * length_m * cost[cell]
        if t_next >= 1.0:
            return total
        t = t_next
        if tmx <= tmy:
            if tmy == tmx:  # through a corner: the two side cells are only touched
                iy += sy
                tmy += tdy
            ix += sx
            tmx += tdx
        else:
            iy += sy
            tmy += tdy


@numba.njit(cache=True, nogil=True)
def square_hits(lethal: np.ndarray, width: int, height: int, x: float, y: float, heading_rad: float,
                half_side: float) -> bool:
    """Whether the square of half-side ``half_side`` [cells] centred at the exact position (x, y) [cells] and
    turned to ``heading_rad`` overlaps a ``lethal`` cell (flat (cells,) bool), each taken as its whole unit
    square (separating axes: the cell's two and the square's two). Cells outside the grid are not lethal."""
    c = math.cos(heading_rad)
    s = math.sin(heading_rad)
    extent = half_side * (abs(c) + abs(s))  # the square's half-extent along x and along y
    cell_extent = 0.5 * (abs(c) + abs(s))  # a cell's half-extent along the square's axes
    reach = extent + 0.5
    ix0 = max(0, int(math.floor(x - reach)))
    ix1 = min(width - 1, int(math.floor(x + reach)))
    iy0 = max(0, int(math.floor(y - reach)))
    iy1 = min(height - 1, int(math.floor(y + reach)))
    for iy in range(iy0, iy1 + 1):
        dy = iy + 0.5 - y
        if abs(dy) >= reach:
            continue
        row = iy * width
        for ix in range(ix0, ix1 + 1):
            if not lethal[row + ix]:
                continue
            dx = ix + 0.5 - x
            if abs(dx) >= reach:
                continue
            if abs(dx * c + dy * s) < half_side + cell_extent and abs(dy * c - dx * s) < half_side + cell_extent:
                return True
    return False


@dataclass(eq=False)
class SearchState:
    """The arrays of one search (caller-owned, so the kernel can stop and resume).

    Reused from one search to the next (:meth:`reset`): allocating the per-bin arrays afresh costs more
    than a whole search (the operating system's first-touch page faults on ~10 MB).

    Bins are ``(sub_iy * sub_width + sub_ix) * num_headings + k`` with ``sub = 2`` sub-cells per cell.

    Attributes:
        bin_state: (bins,) uint8, 0 unseen, 1 open, 2 closed.
        bins: (bins, 4) float64 per bin its best state: cost so far g, exact position x, y [cells] and
            the parent bin (-1: the start; integers are exact in float64). One row per bin, so a lookup
            touches one cache line.
        cell_expanded: (cells,) uint8, 1 for the cells of expanded states (and the start cell).
        heap: (capacity, 3) float64 the open list, a 4-ary heap of rows ``(f, h, bin)``.
        ints: (5,) int64 heap size, expansion count, expanded states (incl. the start), closest bin, last bin.
        floats: (1,) float64 distance of the closest expanded state to the goal [cells].
    """

    bin_state: np.ndarray
    bins: np.ndarray
    cell_expanded: np.ndarray
    heap: np.ndarray
    ints: np.ndarray
    floats: np.ndarray

    @classmethod
    def create(cls, num_cells: int, num_bins: int, start_cell: int, closest_d: float,
               capacity: int = 1 << 14) -> SearchState:
        """Empty state for a grid of ``num_cells`` cells and ``num_bins`` bins; the start cell counts as
        expanded (as the closed list's cells include it)."""
        cell_expanded = np.zeros(num_cells, dtype=np.uint8)
        cell_expanded[start_cell] = 1
        return cls(
            bin_state=np.zeros(num_bins, dtype=np.uint8),
            bins=np.empty((num_bins, 4)),
            cell_expanded=cell_expanded,
            heap=np.empty((capacity, 3)),
            ints=np.array([0, 0, 1, -1, -1], dtype=np.int64), floats=np.array([closest_d]),
        )

    def reset(self, start_cell: int, closest_d: float) -> None:
        """Empty the state for a new search on a grid of the same size (see :meth:`create`)."""
        self.bin_state.fill(0)
        self.cell_expanded.fill(0)
        self.cell_expanded[start_cell] = 1
        self.ints[:] = (0, 0, 1, -1, -1)
        self.floats[0] = closest_d

    def grow(self) -> None:
        """Double the open list's capacity (entries kept)."""
        size = int(self.ints[I_HEAP])
        heap = np.empty((2 * len(self.heap), 3))
        heap[:size] = self.heap[:size]
        self.heap = heap


@numba.njit(cache=True, nogil=True, inline="always")
def _less(heap: np.ndarray, i: int, f: float, h: float, b: float) -> bool:
    """Lexicographic ``heap[i] < (f, h, b)``."""
    if heap[i, 0] != f:
        return heap[i, 0] < f
    if heap[i, 1] != h:
        return heap[i, 1] < h
    return heap[i, 2] < b


@numba.njit(cache=True, nogil=True)
def _push(heap: np.ndarray, size: int, f: float, h: float, b: float) -> int:
    """Push ``(f, h, b)`` on the 4-ary heap (capacity checked by the caller); returns the new size."""
    i = size
    while i > 0:
        parent = (i - 1) >> 2
        if _less(heap, parent, f, h, b):
            break
        heap[i, 0], heap[i, 1], heap[i, 2] = heap[parent, 0], heap[parent, 1], heap[parent, 2]
        i = parent
    heap[i, 0], heap[i, 1], heap[i, 2] = f, h, b
    return size + 1


@numba.njit(cache=True, nogil=True)
def _pop(heap: np.ndarray, size: int) -> int:
    """Remove the smallest entry of the 4-ary heap (read row 0 before calling); returns the new size."""
    size -= 1
    f, h, b = heap[size, 0], heap[size, 1], heap[size, 2]
    i = 0
    while True:
        first = 4 * i + 1
        if first >= size:
            break
        best = first
        for child in range(first + 1, min(first + 4, size)):
            if _less(heap, child, heap[best, 0], heap[best, 1], heap[best, 2]):
                best = child
        if not _less(heap, best, f, h, b):
            break
        heap[i, 0], heap[i, 1], heap[i, 2] = heap[best, 0], heap[best, 1], heap[best, 2]
        i = best
    if size > 0:
        heap[i, 0], heap[i, 1], heap[i, 2] = f, h, b
    return size


@numba.njit(cache=True, nogil=True)
def _heuristic(hcell: float, h_base: np.ndarray, h_slope: np.ndarray, h_params: np.ndarray,
               heading: float, x: float, y: float, tx: float, ty: float) -> float:
    """``max(radial bound, cell bound) + turn bound`` of a state at (x, y) with ``heading``.

    ``h_params`` = (bin_cells, tol_cells, step_cells, step_cost, turn_cost_per_rad).
    """
    dx, dy = tx - x, ty - y
    d = math.hypot(dx, dy)
    h = radial_bound(h_base, h_slope, h_params[0], h_params[1], h_params[2], h_params[3], d)
    if hcell > h:
        h = hcell
    return h + _turn_bound(heading, dx, dy, d, h_params[1], h_params[4])


@numba.njit(cache=True, nogil=True)
def astar_init(first_k: np.ndarray, first_c: np.ndarray, first_x: np.ndarray, first_y: np.ndarray,
               walk: np.ndarray, hcell: np.ndarray, h_base: np.ndarray, h_slope: np.ndarray,
               h_params: np.ndarray, headings: np.ndarray, width: int, height: int, sub: int, tx: float,
               ty: float, bin_state: np.ndarray, bins: np.ndarray, heap: np.ndarray, ints: np.ndarray) -> None:
    """Open the start's successors: first motion along ``first_k[j]`` to ``(first_x[j], first_y[j])``
    [cells] at cost ``first_c[j]`` (inf: not allowed); parent -1 (the start). Capacity >= len(first_k)."""
    n = headings.shape[0]
    sub_width = width * sub
    size = ints[I_HEAP]
    for j in range(first_k.shape[0]):
        c = first_c[j]
        x2, y2 = first_x[j], first_y[j]
        ix2, iy2 = math.floor(x2), math.floor(y2)
        if c == np.inf or not (0 <= ix2 < width and 0 <= iy2 < height):
            continue
        cell2 = iy2 * width + ix2
        if not walk[cell2] or hcell[cell2] == np.inf:
            continue
        k = first_k[j]
        b2 = (int(y2 * sub) * sub_width + int(x2 * sub)) * n + k
        if bin_state[b2] == 0 or c < bins[b2, 0]:
            bin_state[b2] = 1
            bins[b2, 0], bins[b2, 1], bins[b2, 2], bins[b2, 3] = c, x2, y2, -1.0
            h2 = _heuristic(hcell[cell2], h_base, h_slope, h_params, headings[k], x2, y2, tx, ty)
            size = _push(heap, size, c + h2, h2, b2)
    ints[I_HEAP] = size


@numba.njit(cache=True, nogil=True)
def astar_run(cost_cls: np.ndarray, step_m: float, walk: np.ndarray, walk_cls: np.ndarray, motion_cls: np.ndarray,
              lethal: np.ndarray, near: np.ndarray, half_side: float, hcell: np.ndarray, h_base: np.ndarray,
              h_slope: np.ndarray, h_params: np.ndarray, headings: np.ndarray, step_dx: np.ndarray,
              step_dy: np.ndarray, turn_dk: np.ndarray, turn_cost: np.ndarray, width: int, height: int, sub: int,
              tx: float, ty: float, ttol: float, gx: float, gy: float, partial: bool, max_expansions: int, stop_at: int,
              bin_state: np.ndarray, bins: np.ndarray, cell_expanded: np.ndarray, heap: np.ndarray,
              ints: np.ndarray, floats: np.ndarray) -> int:
    """Expand states until one reaches the target disc (tx, ty, ttol), the open list empties, the count
    reaches ``max_expansions`` (BUDGET) or ``stop_at`` (RUNNING), or the open list is full (HEAP_FULL).

    A step is costed and checked on exactly the cells it crosses from the state's position
    (:func:`segment_cost`), on its footprint class's map: ``motion_cls[k, j]`` (headings, motions) is the class
    of motion ``j`` from heading ``k``, ``walk_cls`` / ``cost_cls`` (classes, cells) each class's walkable
    cells and cost per metre (one class unless the footprint is oriented). ``step_m``: the step length [m];
    ``walk``: (cells,) bool, the cells some class can walk (a successor ending elsewhere is rejected before
    its step is traversed); ``hcell``: (cells,) the cell bound; ``turn_dk`` / ``turn_cost``: heading change
    and turning cost per motion. ``half_side`` > 0: a successor whose end cell is ``near`` (cells,) is also
    rejected when the square at its exact end pose overlaps a ``lethal`` (cells,) cell (:func:`square_hits`).
    ``partial``: track the expanded state closest to the goal (gx, gy). Returns the code.
    """
    n = headings.shape[0]
    sub_width = width * sub
    n_turns = turn_dk.shape[0]
    capacity = heap.shape[0]
    size = ints[I_HEAP]
    count = ints[I_COUNT]
    expanded = ints[I_EXPANDED]
    closest_b = ints[I_CLOSEST]
    closest_d = floats[F_CLOSEST]
    code = EXHAUSTED
    while size > 0:
        if count >= stop_at:
            code = RUNNING
            break
        if size + n_turns > capacity:
            code = HEAP_FULL
            break
        b = int(heap[0, 2])
        size = _pop(heap, size)
        if bin_state[b] == 2:
            continue
        bin_state[b] = 2
        g, x, y = bins[b, 0], bins[b, 1], bins[b, 2]
        cell = int(y) * width + int(x)
        cell_expanded[cell] = 1
        expanded += 1
        # hypot(a, b) >= max(|a|, |b|): the cheap test only skips a hypot whose comparison would fail.
        if max(abs(x - tx), abs(y - ty)) <= ttol and math.hypot(x - tx, y - ty) <= ttol:
            ints[I_LAST] = b
            code = REACHED
            break
        if partial and max(abs(x - gx), abs(y - gy)) < closest_d:
            d_goal = math.hypot(x - gx, y - gy)
            if d_goal < closest_d:
                closest_d = d_goal
                closest_b = b
        count += 1
        if count >= max_expansions:
            code = BUDGET
            break
        k = b % n
        for j in range(n_turns):
            k2 = k + turn_dk[j]  # (k + turn_dk[j]) mod n without an integer division
            while k2 >= n:
                k2 -= n
            while k2 < 0:
                k2 += n
            x2 = x + step_dx[k2]
            y2 = y + step_dy[k2]
            # The cheap rejections first (end cell, closed bin), the step's traversal last; all of them only
            # skip the successor, so their order does not change the search.
            ix2 = int(math.floor(x2))
            iy2 = int(math.floor(y2))
            if ix2 < 0 or ix2 >= width or iy2 < 0 or iy2 >= height:
                continue  # leaves the grid (or ends exactly on its far edge)
            cell2 = iy2 * width + ix2
            if not walk[cell2]:  # ends in (or exactly on the edge of) a blocked cell
                continue
            hc = hcell[cell2]
            if hc == np.inf:
                continue
            b2 = (int(y2 * sub) * sub_width + int(x2 * sub)) * n + k2
            state = bin_state[b2]
            if state == 2:
                continue
            mc = motion_cls[k, j]
            c = segment_cost(walk_cls[mc], cost_cls[mc], width, height, x, y, x2, y2, step_m)
            if c == np.inf:
                continue
            if near[cell2] and square_hits(lethal, width, height, x2, y2, headings[k2], half_side):
                continue  # the square at its exact end pose overlaps a lethal cell
            c += turn_cost[j]
            g2 = g + c
            if state == 0 or g2 < bins[b2, 0]:
                bin_state[b2] = 1
                bins[b2, 0], bins[b2, 1], bins[b2, 2], bins[b2, 3] = g2, x2, y2, b
                h2 = _heuristic(hc, h_base, h_slope, h_params, headings[k2], x2, y2, tx, ty)
                size = _push(heap, size, g2 + h2, h2, b2)
    ints[I_HEAP] = size
    ints[I_COUNT] = count
    ints[I_EXPANDED] = expanded
    ints[I_CLOSEST] = closest_b
    floats[F_CLOSEST] = closest_d
    return code


@numba.njit(cache=True, nogil=True)
def swept_least_kernel(cheap_pad: np.ndarray, width: int, height: int, pad: int, sets_xy: np.ndarray,
                       sets_start: np.ndarray) -> np.ndarray:
    """(sets, cells) per set of swept-cell offsets, the least cost per metre over each cell's offsets.

    ``cheap_pad``: (height + 2 pad, width + 2 pad) cost per metre, ``inf`` where not walkable and in the
    ``pad`` border (outside the grid); set ``s`` is ``sets_xy[sets_start[s]:sets_start[s + 1]]`` (offsets
    ``(ox, oy)`` of at most ``pad`` cells). Entry ``[s, iy * width + ix]`` = ``min cheap`` over the cells
    ``(ix + ox, iy + oy)`` of set ``s``. The motions' steps share few distinct sets (8 for one-cell steps
    on 24 headings), so the per-heading table (:meth:`gaze_nav.core.planner.Planner.motion_table`) is a
    gather of these rows.
    """
    n_sets = sets_start.shape[0] - 1
    least = np.full((n_sets, width * height), np.inf)
    for s in range(n_sets):
        row = least[s]
        for t in range(sets_start[s], sets_start[s + 1]):
            ox = sets_xy[t, 0] + pad
            oy = sets_xy[t, 1] + pad
            for iy in range(height):
                src = cheap_pad[iy + oy]
                base = iy * width
                for ix in range(width):
                    v = src[ix + ox]
                    if v < row[base + ix]:
                        row[base + ix] = v
    return least


@numba.njit(cache=True, nogil=True)
def cell_weights_kernel(least: np.ndarray, walk: np.ndarray, width: int, height: int, step_m: float,
                        end_xy: np.ndarray, group_start: np.ndarray, group_sets: np.ndarray) -> np.ndarray:
    """(cells, offsets) the cell graph as a dense table: ``[A, j]`` the weight of the edge ``A -> A + end_xy[j]``.

    ``step_m`` times the least ``least[s, A]`` (:func:`swept_least_kernel`) over the swept sets
    ``group_sets[group_start[j]:group_start[j + 1]]`` of the headings whose step can end at offset ``j``
    (= the least motion-table entry of those headings); ``inf`` (no edge) where ``A`` is not ``walk``, the end
    cell is outside the grid, or a diagonal offset's two side cells are both blocked (a straight step cannot
    pass between two blocked cells that touch at a corner).
    """
    n_off = end_xy.shape[0]
    weights = np.full((width * height, n_off), np.inf)
    for a in range(width * height):
        if not walk[a]:
            continue
        ay = a // width
        ax = a - ay * width
        for j in range(n_off):
            ox = end_xy[j, 0]
            oy = end_xy[j, 1]
            bx = ax + ox
            by = ay + oy
            if bx < 0 or bx >= width or by < 0 or by >= height:
                continue
            if (ox == 1 or ox == -1) and (oy == 1 or oy == -1):
                if not walk[ay * width + bx] and not walk[by * width + ax]:
                    continue
            w = np.inf
            for t in range(group_start[j], group_start[j + 1]):
                v = least[group_sets[t], a]
                if v < w:
                    w = v
            weights[a, j] = w * step_m
    return weights


@numba.njit(cache=True, nogil=True)
def reachable_kernel(weights: np.ndarray, end_xy: np.ndarray, width: int, start_cell: int) -> np.ndarray:
    """(cells,) bool: the cells the cell graph (:func:`cell_weights_kernel`) reaches from ``start_cell``
    (breadth first along the finite edges; the start included)."""
    size = weights.shape[0]
    seen = np.zeros(size, dtype=np.bool_)
    queue = np.empty(size, dtype=np.int64)
    seen[start_cell] = True
    queue[0] = start_cell
    head, tail = 0, 1
    while head < tail:
        a = queue[head]
        head += 1
        for j in range(end_xy.shape[0]):
            if weights[a, j] < np.inf:
                b = a + end_xy[j, 1] * width + end_xy[j, 0]
                if not seen[b]:
                    seen[b] = True
                    queue[tail] = b
                    tail += 1
    return seen


@numba.njit(cache=True, nogil=True)
def cell_bound_kernel(weights: np.ndarray, end_xy: np.ndarray, width: int, height: int, tx: float, ty: float,
                      tol: float, init: np.ndarray) -> np.ndarray:
    """(cells,) the cell lower bound towards the target disc (tx, ty, tol) [cells]: Dijkstra backwards over the
    cell graph (:func:`cell_weights_kernel`), each cell's value raised to ``init`` on the way.

    Sources (value 0): the cells whose square comes within ``tol`` (+1e-9) of the target. Every other cell
    ``A`` gets the least fixpoint of ``h(A) = max(init[A], min_j weights[A, j] + h(A + end_xy[j]))``; ``inf``
    where the graph has no way to a source. With ``init`` all 0 this is the plain shortest path (what
    ``scipy.sparse.csgraph.dijkstra`` gives on :meth:`gaze_nav.core.planner.Planner.cell_graph`). Each
    candidate ``max(init[A], w + h(B))`` is at least ``h(B)``, so settling cells in increasing order (label
    setting) is exact, whatever the order of ties. If ``init`` is a lower bound of the cost-to-go from every
    state in its cell, so is the result. The open cells are an indexed binary heap (decrease-key).
    """
    size = width * height
    n_off = end_xy.shape[0]
    h = np.full(size, np.inf)
    pos = np.full(size, -1, dtype=np.int64)  # -1: not reached, -2: settled, else the cell's heap index
    keys = np.empty(size)
    items = np.empty(size, dtype=np.int64)
    delta = np.empty(n_off, dtype=np.int64)
    for j in range(n_off):
        delta[j] = end_xy[j, 1] * width + end_xy[j, 0]
    n = 0
    reach = tol + 1e-9
    for b in range(size):
        by = b // width
        bx = b - by * width
        near_x = max(max(bx - tx, tx - (bx + 1.0)), 0.0)
        near_y = max(max(by - ty, ty - (by + 1.0)), 0.0)
        if near_x <= reach and near_y <= reach and math.hypot(near_x, near_y) <= reach:
            h[b] = 0.0
            keys[n] = 0.0
            items[n] = b
            pos[b] = n
            n += 1
    while n > 0:
        d = keys[0]
        b = items[0]
        pos[b] = -2
        n -= 1
        if n > 0:  # the last entry sifts down from the root
            key = keys[n]
            item = items[n]
            i = 0
            while True:
                child = 2 * i + 1
                if child >= n:
                    break
                if child + 1 < n and keys[child + 1] < keys[child]:
                    child += 1
                if keys[child] >= key:
                    break
                keys[i] = keys[child]
                items[i] = items[child]
                pos[items[i]] = i
                i = child
            keys[i] = key
            items[i] = item
            pos[item] = i
        by = b // width
        bx = b - by * width
        for j in range(n_off):
            ax = bx - end_xy[j, 0]
            ay = by - end_xy[j, 1]
            if ax < 0 or ax >= width or ay < 0 or ay >= height:
                continue
            a = b - delta[j]
            p = pos[a]
            if p == -2:
                continue
            w = weights[a, j]
            if w == np.inf:
                continue
            c = d + w
            if init[a] > c:
                c = init[a]
            if c < h[a]:
                h[a] = c
                if p == -1:
                    p = n
                    n += 1
                i = p  # sift up (a new entry, or a decreased key)
                while i > 0:
                    parent = (i - 1) >> 1
                    if keys[parent] <= c:
                        break
                    keys[i] = keys[parent]
                    items[i] = items[parent]
                    pos[items[i]] = i
                    i = parent
                keys[i] = c
                items[i] = a
                pos[a] = i
    return h


@numba.njit(cache=True, nogil=True)
def cell_distance_ranges(allowed: np.ndarray, width: int, tx: float, ty: float) -> tuple[np.ndarray, np.ndarray]:
    """Per cell: the least and the greatest distance [cells] from (tx, ty) to a point of its square (0, 0
    where not ``allowed``); ``allowed``: (cells,) bool, flat ``iy * width + ix``."""
    size = allowed.shape[0]
    d_lo = np.zeros(size)
    d_hi = np.zeros(size)
    for a in range(size):
        if not allowed[a]:
            continue
        iy = a // width
        ix = a - iy * width
        ddx = max(max(ix - tx, tx - (ix + 1.0)), 0.0)
        ddy = max(max(iy - ty, ty - (iy + 1.0)), 0.0)
        d_lo[a] = math.hypot(ddx, ddy)
        far_x = max(abs(ix - tx), abs(ix + 1.0 - tx))
        far_y = max(abs(iy - ty), abs(iy + 1.0 - ty))
        d_hi[a] = math.hypot(far_x, far_y)
    return d_lo, d_hi


@numba.njit(cache=True, nogil=True)
def radial_cost_bins(allowed: np.ndarray, cost: np.ndarray, width: int, tx: float, ty: float,
                     bin_cells: float) -> np.ndarray:
    """``c_min`` of :func:`gaze_nav.core.planner.radial_heuristic`: per radial bin of ``bin_cells`` around
    (tx, ty), the least ``cost`` of the ``allowed`` cells whose square reaches into it (``inf``: none);
    ``floor(max d_hi / bin_cells) + 4`` bins (4 without allowed cells). Flat (cells,) inputs."""
    d_lo, d_hi = cell_distance_ranges(allowed, width, tx, ty)
    top = -1
    for a in range(allowed.shape[0]):
        if allowed[a]:
            b_hi = int(math.floor(d_hi[a] / bin_cells))
            if b_hi > top:
                top = b_hi
    c_min = np.full(top + 4 if top >= 0 else 4, np.inf)
    for a in range(allowed.shape[0]):
        if not allowed[a]:
            continue
        c = cost[a]
        for b in range(int(math.floor(d_lo[a] / bin_cells)), int(math.floor(d_hi[a] / bin_cells)) + 1):
            if c < c_min[b]:
                c_min[b] = c
    return c_min


@numba.njit(cache=True, nogil=True)
def radial_bound_cells(allowed: np.ndarray, width: int, tx: float, ty: float, base: np.ndarray, slope: np.ndarray,
                       bin_cells: float, tol_cells: float, step_cells: float, step_cost: float) -> np.ndarray:
    """(cells,) :func:`radial_bound` at each ``allowed`` cell's least distance from (tx, ty) (0 elsewhere): a
    lower bound for every state in the cell, the radial bound growing with the distance."""
    d_lo, _ = cell_distance_ranges(allowed, width, tx, ty)
    out = np.zeros(allowed.shape[0])
    for a in range(allowed.shape[0]):
        if allowed[a]:
            out[a] = radial_bound(base, slope, bin_cells, tol_cells, step_cells, step_cost, d_lo[a])
    return out


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel, on a 3 x 3 grid: call once at start-up."""
    remainder_2pi(1.0)
    base, slope = np.zeros(4), np.ones(4)
    radial_bound(base, slope, 0.5, 0.0, 1.0, 0.1, 1.0)
    turn_bound(0.0, 1.0, 1.0, 0.5, 0.05)
    n = 4
    headings = np.arange(n) * (_TWO_PI / n)
    walk = np.ones(9, dtype=np.bool_)
    hcell = np.zeros(9)
    h_params = np.array([0.5, 0.0, 1.0, 0.15, 0.05])
    one = np.array([0, 1], dtype=np.int64)
    end_xy = np.array([[1, 0]], dtype=np.int64)
    least = swept_least_kernel(np.ones((5, 5)), 3, 3, 1, np.array([[0, 0], [1, 0]], dtype=np.int64),
                               np.array([0, 2], dtype=np.int64))
    weights = cell_weights_kernel(least, walk, 3, 3, 0.15, end_xy, one, np.array([0], dtype=np.int64))
    reachable_kernel(weights, end_xy, 3, 0)
    cell_bound_kernel(weights, end_xy, 3, 3, 2.5, 0.5, 0.5, np.zeros(9))
    radial_cost_bins(walk, np.ones(9), 3, 2.5, 0.5, 0.5)
    radial_bound_cells(walk, 3, 2.5, 0.5, base, slope, 0.5, 0.5, 1.0, 0.15)
    state = SearchState.create(9, 9 * 4 * n, 4, 1.0)
    astar_init(np.array([0], dtype=np.int64), np.array([0.15]), np.array([2.5]), np.array([1.5]), walk, hcell,
               base, slope, h_params, headings, 3, 3, 2, 2.5, 2.5, state.bin_state, state.bins, state.heap,
               state.ints)
    segment_cost(walk, np.ones(9), 3, 3, 0.5, 0.5, 1.5, 1.5, 0.15)
    square_hits(walk, 3, 3, 1.5, 1.5, 0.3, 1.0)
    astar_run(np.ones((1, 9)), 0.15, walk, walk.reshape(1, 9), np.zeros((n, 3), dtype=np.int64), ~walk, ~walk, 1.0,
              hcell, base, slope,
              h_params, headings, np.cos(headings), np.sin(headings),
              np.array([-1, 0, 1], dtype=np.int64), np.zeros(3), 3, 3, 2, 2.5, 2.5, 0.5, 2.5, 2.5, True, 100,
              100, state.bin_state, state.bins, state.cell_expanded, state.heap, state.ints, state.floats)


class LatestOnlyWorker:
    """Runs searches one at a time in a daemon thread, latest only (pure threading, no ROS).

    :meth:`submit` queues a task and cancels the one running or waiting (its cancel callable starts
    returning True; the compiled kernel releases the GIL, so the submitting thread keeps running while a
    search runs). A finished task's result is kept for :meth:`take` only if no newer task was submitted
    meanwhile; ``notify`` (thread-safe, e.g. one that creates an executor task) is called from the worker
    thread whenever a task finishes. A task that raises gives its exception as its result.

    Args:
        notify: called (in the worker thread) after each finished task.
        name: the thread's name.
    """

    def __init__(self, notify: Callable[[], None], name: str = "search") -> None:
        self._notify = notify
        self._lock = threading.Condition()
        self._seq = 0
        self._pending: tuple[int, Callable[[Callable[[], bool]], Any], threading.Event] | None = None
        self._running: threading.Event | None = None
        self._done: list[tuple[int, Any, threading.Event]] = []
        self._stopping = False
        self.superseded = 0  # tasks cancelled or dropped because a newer one was submitted
        self._thread = threading.Thread(target=self._work, name=name, daemon=True)
        self._thread.start()

    @property
    def idle(self) -> bool:
        """True when no task is waiting, running or finished but not yet taken."""
        with self._lock:
            return self._pending is None and self._running is None and not self._done

    @property
    def running(self) -> bool:
        """True while a task runs."""
        with self._lock:
            return self._running is not None

    def submit(self, task: Callable[[Callable[[], bool]], Any]) -> None:
        """Queue ``task(cancelled) -> result``; cancels the task running or waiting."""
        with self._lock:
            self._seq += 1
            for event in (self._pending[2] if self._pending else None, self._running):
                if event is not None:
                    event.set()
            if self._pending is not None:
                self.superseded += 1
            self._pending = (self._seq, task, threading.Event())
            self._lock.notify_all()

    def take(self) -> list[Any]:
        """Results of the finished tasks that no newer submission superseded (at most one), oldest first."""
        with self._lock:
            done, self._done = self._done, []
            latest = self._seq
        kept = [result for seq, result, cancel in done if seq == latest and not cancel.is_set()]
        with self._lock:
            self.superseded += len(done) - len(kept)
        return kept

    def stop(self, timeout_s: float = 5.0) -> None:
        """Cancel everything and end the thread (waits up to ``timeout_s``)."""
        with self._lock:
            self._stopping = True
            for event in (self._pending[2] if self._pending else None, self._running):
                if event is not None:
                    event.set()
            self._lock.notify_all()
        self._thread.join(timeout=timeout_s)

    def _work(self) -> None:
        while True:
            with self._lock:
                while self._pending is None and not self._stopping:
                    self._lock.wait()
                if self._stopping:
                    return
                (seq, task, cancel), self._pending = self._pending, None
                self._running = cancel
            try:
                result = task(cancel.is_set)
            except Exception as error:  # handed to the caller (take); the thread goes on
                result = error
            with self._lock:
                self._running = None
                self._done.append((seq, result, cancel))
            self._notify()
