"""The planner's per-map tables and lower bounds (compiled kernels) against plain references, exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import sparse
from scipy.sparse import csgraph

from gaze_nav.core import search
from gaze_nav.core.costmap import Costmap
from gaze_nav.core.motions import generate_motions
from gaze_nav.core.planner import Planner, PlannerConfig, radial_heuristic

RES = 0.15


def make_planner() -> Planner:
    """The YAML motions: 30 deg max turn in 15 deg steps, one-cell steps."""
    return Planner(PlannerConfig(motions=generate_motions(30.0, 15.0, RES)))


def random_costmap(seed: int, shape: tuple[int, int] = (13, 17), with_inside: bool = False) -> Costmap:
    """A map of free, unknown and blocked cells (some inflation cost), optionally with cells outside it."""
    rng = np.random.default_rng(seed)
    p = rng.choice([0.05, 0.2, 0.5, 0.9], size=shape, p=[0.4, 0.2, 0.3, 0.1])
    extra = np.where(rng.random(shape) < 0.3, rng.random(shape), 0.0)
    inside = rng.random(shape) > 0.1 if with_inside else None
    return Costmap(probability=p, resolution_m=RES, footprint_radius_cells=0, extra_cost_per_m=extra, inside=inside)


def reference_motion_table(planner: Planner, costmap: Costmap) -> np.ndarray:
    """The per-heading table the obvious way: per cell and heading, the least cost per metre over the walkable
    swept cells inside the grid, times step_m; inf from a blocked cell."""
    cfg = planner.config
    walk = costmap.walkable(cfg.p_walkable)
    cost = costmap.cost_per_m(cfg.cost_gain)
    geometry = planner.heading_geometry(costmap.resolution_m)
    table = np.full((costmap.width * costmap.height, len(geometry)), np.inf)
    for iy in range(costmap.height):
        for ix in range(costmap.width):
            if not walk[iy, ix]:
                continue
            for k, geo in enumerate(geometry):
                values = [cost[iy + oy, ix + ox] for ox, oy in geo.swept
                          if 0 <= ix + ox < costmap.width and 0 <= iy + oy < costmap.height and walk[iy + oy, ix + ox]]
                table[iy * costmap.width + ix, k] = min(values, default=np.inf) * cfg.motions.step_m
    return table


def reference_graph(planner: Planner, costmap: Costmap, table: np.ndarray) -> np.ndarray:
    """(cells, cells) dense forward cell graph [A, B] (inf: no edge), by its definition (Planner.cell_graph)."""
    walk = costmap.walkable(planner.config.p_walkable)
    size = costmap.width * costmap.height
    dense = np.full((size, size), np.inf)
    for k, geo in enumerate(planner.heading_geometry(costmap.resolution_m)):
        for ox, oy in geo.end:
            for iy in range(costmap.height):
                for ix in range(costmap.width):
                    bx, by = ix + ox, iy + oy
                    if not (0 <= bx < costmap.width and 0 <= by < costmap.height):
                        continue
                    if abs(ox) == 1 and abs(oy) == 1 and not walk[iy, bx] and not walk[by, ix]:
                        continue
                    a, b = iy * costmap.width + ix, by * costmap.width + bx
                    dense[a, b] = min(dense[a, b], table[a, k])
    return dense


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_motion_table_and_cell_graph_match_their_definitions(seed):
    planner = make_planner()
    costmap = random_costmap(seed, with_inside=seed == 2)
    table = planner.motion_table(costmap)
    np.testing.assert_array_equal(table, reference_motion_table(planner, costmap))
    dense = reference_graph(planner, costmap, table)
    forward = planner.cell_graph(costmap, table).T.toarray()
    finite = np.isfinite(dense)
    np.testing.assert_array_equal(forward != 0, finite)  # the same edges (no weight is 0: cost >= 1)
    np.testing.assert_array_equal(forward[finite], dense[finite])
    # The planner's own tables (swept-set minima) give the same graph.
    tables = planner._tables(costmap)
    np.testing.assert_array_equal(tables.forward.toarray(), forward)
    # Reachability: the cells a breadth-first search of the forward graph reaches.
    start = int(np.flatnonzero(costmap.walkable(0.65).ravel())[0])
    order = csgraph.breadth_first_order(sparse.csr_matrix(forward), start, directed=True, return_predecessors=False)
    expected = np.zeros(costmap.width * costmap.height, dtype=bool)
    expected[order] = True
    got = search.reachable_kernel(tables.weights, tables.end_xy, costmap.width, start)
    np.testing.assert_array_equal(got, expected)


def test_the_steps_share_eight_swept_sets():
    lattice = make_planner()._lattice(RES)
    assert len(lattice.sets_start) - 1 == 8  # 4 axis steps (2 cells each), 4 quadrants (the 2 x 2 block)
    assert sorted(np.diff(lattice.sets_start).tolist()) == [2, 2, 2, 2, 4, 4, 4, 4]
    assert lattice.heading_set.tolist()[:7] == [0, 1, 1, 1, 1, 1, 2]  # 0 deg; 15..75 deg; 90 deg


@pytest.mark.parametrize("seed", [0, 1])
def test_plain_cell_bound_is_scipy_dijkstra(seed):
    planner = make_planner()
    costmap = random_costmap(seed)
    table = planner.motion_table(costmap)
    target = (9.3, 6.6, 2.0)
    got = planner.cell_lower_bound(costmap, table, target)
    xs, ys = np.arange(costmap.width), np.arange(costmap.height)
    near_x = np.maximum(np.maximum(xs - target[0], target[0] - (xs + 1.0)), 0)
    near_y = np.maximum(np.maximum(ys - target[1], target[1] - (ys + 1.0)), 0)
    sources = np.flatnonzero(np.hypot(near_x[None, :], near_y[:, None]) <= target[2] + 1e-9)
    expected = csgraph.dijkstra(planner.cell_graph(costmap, table), directed=True, indices=sources, min_only=True)
    np.testing.assert_array_equal(got, expected)


def test_cell_bound_kernel_raises_each_cell_to_init_and_propagates_it():
    # A chain of 4 cells (x = 0..3, one row), each edge x -> x + 1 weighs 1; the target touches cell 3 only.
    weights = np.full((4, 1), np.inf)
    weights[:3, 0] = 1.0
    end_xy = np.array([[1, 0]], dtype=np.int64)
    plain = search.cell_bound_kernel(weights, end_xy, 4, 1, 3.5, 0.5, 0.25, np.zeros(4))
    np.testing.assert_array_equal(plain, [3.0, 2.0, 1.0, 0.0])
    raised = search.cell_bound_kernel(weights, end_xy, 4, 1, 3.5, 0.5, 0.25, np.array([0.0, 5.0, 0.0, 7.0]))
    np.testing.assert_array_equal(raised, [6.0, 5.0, 1.0, 0.0])  # sources stay 0; cell 1's 5 reaches cell 0
    cut = weights.copy()
    cut[1, 0] = np.inf  # no edge 1 -> 2: cells 0 and 1 cannot reach the target
    np.testing.assert_array_equal(search.cell_bound_kernel(cut, end_xy, 4, 1, 3.5, 0.5, 0.25, np.zeros(4)),
                                  [np.inf, np.inf, 1.0, 0.0])


def test_raised_bound_is_tighter_and_never_exceeds_the_cost_of_the_paths_found():
    planner = make_planner()
    cfg = planner.config
    tight = 0
    for seed in range(6):
        costmap = random_costmap(seed, shape=(16, 16))
        walk = costmap.walkable(cfg.p_walkable)
        goal_cell = np.argwhere(walk)[-1]
        goal = ((goal_cell[1] + 0.5) * RES, (goal_cell[0] + 0.5) * RES)
        table = planner.motion_table(costmap)
        tables = planner._tables(costmap)
        for iy, ix in np.argwhere(walk)[::7]:
            start = ((ix + 0.3) * RES, (iy + 0.6) * RES, 0.4)
            request = planner._prepare(costmap, start, goal, 0.0)
            if not hasattr(request, "connected"):
                continue
            radial = radial_heuristic(costmap.probability, request.connected, request.target, cfg.cost_gain, RES,
                                      step_cells=1.0, cost_per_m=costmap.cost_per_m(cfg.cost_gain))
            raised = planner.cell_lower_bound(costmap, table, request.target, radial, request.connected)
            plain = planner.cell_lower_bound(costmap, table, request.target)
            assert np.all(raised >= plain)
            tight += int(np.sum(raised > plain))
            result = planner.plan(costmap, start, goal)
            if result.status.value != "reached" or result.goal_adjusted:
                continue
            poses = result.poses
            steps = [search.segment_cost(tables.walk, tables.cost, costmap.width, costmap.height, a[0] / RES,
                                         a[1] / RES, b[0] / RES, b[1] / RES, RES)
                     for a, b in zip(poses[:-1], poses[1:], strict=True)]
            to_go = np.concatenate([np.cumsum(steps[::-1])[::-1], [0.0]])
            cells = (poses[:, 1] / RES).astype(int) * costmap.width + (poses[:, 0] / RES).astype(int)
            assert np.all(raised[cells] <= to_go + 1e-9)
    assert tight > 0  # the raise does tighten somewhere on these maps


@pytest.mark.parametrize("seed", [0, 3])
def test_radial_heuristic_matches_its_definition(seed):
    costmap = random_costmap(seed, shape=(14, 11))
    rng = np.random.default_rng(seed)
    allowed = costmap.walkable(0.65) & (rng.random((14, 11)) > 0.2)
    target = (4.3, 8.7, 2.0)
    cost = costmap.cost_per_m(5.0)
    radial = radial_heuristic(costmap.probability, allowed, target, 5.0, RES, step_cells=1.0, cost_per_m=cost)
    # Per radial bin of 0.5 cell: the least cost of the allowed cells whose square reaches into it.
    c_min = np.full(len(radial.base), np.inf)
    for iy, ix in np.argwhere(allowed):
        near = math.hypot(max(ix - target[0], target[0] - ix - 1.0, 0.0),
                          max(iy - target[1], target[1] - iy - 1.0, 0.0))
        far = math.hypot(max(abs(ix - target[0]), abs(ix + 1.0 - target[0])),
                         max(abs(iy - target[1]), abs(iy + 1.0 - target[1])))
        for b in range(math.floor(near / 0.5), math.floor(far / 0.5) + 1):
            c_min[b] = min(c_min[b], cost[iy, ix])
    slope = np.minimum(c_min, 1e30) * (0.5 * RES)
    slope[:4] = 0.0  # the bins inside the tolerance (2 cells)
    np.testing.assert_array_equal(radial.slope, slope)
    np.testing.assert_array_equal(radial.base, np.concatenate([[0.0], np.cumsum(slope)[:-1]]))
    assert radial.step_cost == float(cost[allowed].min()) * RES
    assert len(radial.base) == max(math.floor(math.hypot(max(abs(ix - target[0]), abs(ix + 1.0 - target[0])),
                                                         max(abs(iy - target[1]), abs(iy + 1.0 - target[1]))) / 0.5)
                                    for iy, ix in np.argwhere(allowed)) + 4
    # Per cell, the bound at its nearest point: what the cell bound is raised to.
    cells = search.radial_bound_cells(allowed.ravel(), 11, target[0], target[1], radial.base, radial.slope,
                                      radial.bin_cells, radial.tol_cells, radial.step_cells, radial.step_cost)
    iy, ix = 3, 9
    assert allowed[iy, ix]
    near = math.hypot(max(ix - target[0], target[0] - ix - 1.0, 0.0), max(iy - target[1], target[1] - iy - 1.0, 0.0))
    assert cells[iy * 11 + ix] == radial(near)
    assert np.all(cells[~allowed.ravel()] == 0.0)


def test_angle_wrap_is_the_ieee_remainder():
    rng = np.random.default_rng(4)
    two_pi = 2.0 * math.pi
    xs = np.concatenate([rng.uniform(-30.0, 30.0, 4000), rng.uniform(-4 * math.pi, 4 * math.pi, 4000),
                         np.array([k * 0.5 * two_pi for k in range(-6, 7)])])
    xs = np.concatenate([xs, np.nextafter(xs, np.inf), np.nextafter(xs, -np.inf)])
    for x in xs.tolist():
        assert search._wrap_2pi(x) == math.remainder(x, two_pi), x


def test_open_list_pops_in_lexicographic_order():
    rng = np.random.default_rng(5)
    entries = np.stack([rng.integers(0, 5, 500).astype(float), rng.integers(0, 3, 500).astype(float),
                        rng.permutation(500).astype(float)], axis=1)
    heap = np.empty((500, 3))
    size = 0
    for f, h, b in entries.tolist():
        size = search._push(heap, size, f, h, b)
    popped = []
    while size:
        popped.append(tuple(heap[0]))
        size = search._pop(heap, size)
    assert popped == sorted(map(tuple, entries.tolist()))
