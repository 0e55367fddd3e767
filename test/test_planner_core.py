"""Core tests of the planner (no ROS): motions, costmap dilation, A* on the probabilistic map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_nav.core.costmap import (
    Costmap,
    build_costmap,
    dilate,
    footprint_radius_cells,
    values_to_probability,
)
from gaze_nav.core.motions import generate_motions
from gaze_nav.core.planner import (
    Planner,
    PlannerConfig,
    PlanStatus,
    _end_cells,
    _segment_cells,
    _swept_cells,
    radial_heuristic,
    turn_lower_bound,
)

RES = 0.15  # paper cell size [m]


def make_planner(**overrides) -> Planner:
    """Planner with the YAML defaults (30 deg max turn in 15 deg steps, one-cell steps)."""
    motions = generate_motions(
        overrides.pop("max_turn_deg", 30.0),
        overrides.pop("turn_step_deg", 15.0),
        overrides.pop("step_m", RES),
    )
    return Planner(PlannerConfig(motions=motions, **overrides))


def costmap_of(probability: np.ndarray) -> Costmap:
    """An already-dilated costmap from a probability array (no further dilation)."""
    return Costmap(
        probability=np.asarray(probability, dtype=np.float64), resolution_m=RES, footprint_radius_cells=0
    )


def cell_centre(ix: float, iy: float) -> tuple[float, float]:
    """Centre of cell (ix, iy) [m] in the corner frame."""
    return ((ix + 0.5) * RES, (iy + 0.5) * RES)


def wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap to (-pi, pi]."""
    return np.arctan2(np.sin(angle), np.cos(angle))


# ---------------------------------------------------------------------------------------------- motions
def test_generate_motions_turns_and_headings():
    ms = generate_motions(max_turn_deg=30.0, turn_step_deg=15.0, step_m=0.15)
    assert [m.turn_steps for m in ms.motions] == [-2, -1, 0, 1, 2]
    assert [round(math.degrees(m.turn_rad), 9) for m in ms.motions] == [-30.0, -15.0, 0.0, 15.0, 30.0]
    assert all(m.length_m == 0.15 for m in ms.motions)
    assert ms.num_headings == 24
    assert ms.heading_step_rad == pytest.approx(math.radians(15.0))
    assert ms.max_turn_rad == pytest.approx(math.radians(30.0))
    dx, dy = ms.displacement_m(2)  # 30 deg
    assert (dx, dy) == pytest.approx((0.15 * math.cos(math.pi / 6), 0.075))
    assert ms.heading_rad(25) == pytest.approx(math.radians(15.0))


def test_generate_motions_rounds_max_turn_down_and_allows_straight_only():
    assert [m.turn_steps for m in generate_motions(40.0, 15.0, 0.2).motions] == [-2, -1, 0, 1, 2]
    straight = generate_motions(0.0, 45.0, 0.3)
    assert [m.turn_steps for m in straight.motions] == [0] and straight.num_headings == 8


@pytest.mark.parametrize(
    ("args", "word"),
    [
        ((30.0, 7.0, 0.15), "divide 360"),
        ((30.0, 0.0, 0.15), "turn_step_deg"),
        ((30.0, 15.0, 0.0), "step_m"),
        ((180.0, 15.0, 0.15), "max_turn_deg"),
        ((math.nan, 15.0, 0.15), "finite"),
    ],
)
def test_generate_motions_rejects_bad_values(args, word):
    with pytest.raises(ValueError, match=word):
        generate_motions(*args)


def test_headings_within_turn_of_an_off_grid_yaw():
    ms = generate_motions(30.0, 15.0, 0.15)
    # yaw 7 deg: discrete headings within 30 deg are -15, 0, 15, 30 deg (k = 23, 0, 1, 2).
    assert sorted(ms.headings_within_turn(math.radians(7.0))) == [0, 1, 2, 23]
    assert sorted(ms.headings_within_turn(0.0)) == [0, 1, 2, 22, 23]


# ---------------------------------------------------------------------------------------------- costmap
def test_values_to_probability_unknown_is_prior_and_bad_values_rejected():
    p = values_to_probability(np.array([[-1, 0, 70, 100]], dtype=np.int8))
    assert p.tolist() == [[0.5, 0.0, 0.7, 1.0]]
    with pytest.raises(ValueError, match="-5"):
        values_to_probability(np.array([[0, -5]]))


def test_footprint_radius_cells():
    assert footprint_radius_cells(0.60, 0.15) == 2  # outer cells half covered: 5 x 5
    assert footprint_radius_cells(0.45, 0.15) == 1  # exactly 3 cells
    assert footprint_radius_cells(0.10, 0.15) == 0
    with pytest.raises(ValueError):
        footprint_radius_cells(-1.0, 0.15)


@pytest.mark.parametrize(("footprint_m", "side_cells"), [(0.60, 5), (0.45, 3), (0.75, 5), (0.90, 7)])
def test_dilation_of_a_single_occupied_cell_covers_exactly_the_footprint(footprint_m, side_cells):
    values = np.zeros((15, 15), dtype=np.int8)
    values[7, 7] = 100
    cm = build_costmap(values, RES, footprint_m, footprint_model="square")
    half = side_cells // 2
    expected = np.zeros((15, 15), dtype=bool)
    expected[7 - half : 7 + half + 1, 7 - half : 7 + half + 1] = True
    np.testing.assert_array_equal(cm.probability == 1.0, expected)
    assert cm.footprint_radius_cells == half
    # The footprint square of side footprint_m centred on (7, 7) overlaps exactly these cells.
    assert side_cells * RES >= footprint_m - 1e-9 and (side_cells - 2) * RES < footprint_m


def test_dilation_takes_the_max_and_unknown_counts_as_prior():
    values = np.full((11, 11), 10, dtype=np.int8)
    values[2, 2] = -1  # never observed: 0.5 spreads over its footprint
    values[8, 8] = 40
    cm = build_costmap(values, RES, 0.45, footprint_model="square")
    assert cm.probability[3, 3] == 0.5 and cm.probability[4, 4] == pytest.approx(0.1)
    assert cm.probability[7, 7] == pytest.approx(0.4) and cm.probability[6, 6] == pytest.approx(0.1)
    # The grid's border cells see the unknown outside (prior 0.5) within their footprint.
    assert cm.probability[0, 5] == 0.5 and cm.probability[5, 10] == 0.5
    # Outside the grid counts as unknown too.
    expected = np.full((3, 3), 0.5)
    expected[1, 1] = 0.0
    np.testing.assert_array_equal(dilate(np.zeros((3, 3)), 1, outside_p=0.5), expected)


# ---------------------------------------------------------------------------------------------- geometry
def test_step_geometry_swept_and_crossed_cells():
    # One cell straight along x from anywhere in cell (0, 0): cells (0, 0) and (1, 0) only.
    assert sorted(_swept_cells(1.0, 0.0)) == [(0, 0), (1, 0)]
    # 45 degrees: the 2 x 2 block.
    d = math.sqrt(0.5)
    assert sorted(_swept_cells(d, d)) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    # From the centre at 15 deg the step crosses (0, 0) then (1, 0), lengths summing to the step.
    cells = _segment_cells(0.5, 0.5, 0.5 + math.cos(math.radians(15)), 0.5 + math.sin(math.radians(15)))
    assert [c[:2] for c in cells] == [(0, 0), (1, 0)]
    assert sum(c[2] for c in cells) == pytest.approx(1.0)
    assert cells[0][2] == pytest.approx(0.5 / math.cos(math.radians(15)))
    # Where a one-cell step can end: straight on; at 45 deg the three cells ahead.
    assert _end_cells(1.0, 0.0) == ((1, 0),)
    assert sorted(_end_cells(d, d)) == [(0, 1), (1, 0), (1, 1)]


def test_motion_cost_is_length_times_exp_gain_p():
    p = np.full((5, 8), 0.2)
    planner = make_planner(cost_gain=5.0)
    centre = cell_centre(2, 2)
    # From the centre of cell (2, 2) straight along x (k = 0): the step costs step_m * exp(5 * 0.2).
    assert planner.step_cost(costmap_of(p), *centre, 0) == pytest.approx(RES * math.exp(1.0))
    assert planner.motion_table(costmap_of(p))[2 * 8 + 2, 0] == pytest.approx(RES * math.exp(1.0))
    # Half in a cell of 0.2, half in a cell of 0.6 (walkable: 0.6 < 0.65).
    p[2, 3] = 0.6
    assert planner.step_cost(costmap_of(p), *centre, 0) == pytest.approx(0.5 * RES * (math.exp(1.0) + math.exp(3.0)))
    # From the cell's left edge the step stays in cell (2, 2): the cells crossed from the exact position count.
    assert planner.step_cost(costmap_of(p), 2.0 * RES + 1e-9, centre[1], 0) == pytest.approx(RES * math.exp(1.0))
    # The table is the least cost from anywhere in the cell: step_m times the cheapest swept cell.
    assert planner.motion_table(costmap_of(p))[2 * 8 + 2, 0] == pytest.approx(RES * math.exp(1.0))
    # A step that crosses a blocked cell, or leaves the grid, is not allowed.
    p[2, 3] = 0.65
    assert planner.step_cost(costmap_of(p), *centre, 0) == math.inf
    assert planner.step_cost(costmap_of(p), *cell_centre(7, 2), 0) == math.inf
    # The table, a lower bound over the cell's positions, keeps the step.
    assert planner.motion_table(costmap_of(p))[2 * 8 + 2, 0] == pytest.approx(RES * math.exp(1.0))
    assert planner.motion_table(costmap_of(p))[2 * 8 + 3, 0] == math.inf  # from a blocked cell: none


def test_radial_heuristic_is_the_scaled_euclidean_distance_on_a_uniform_map():
    p = np.full((20, 20), 0.5)
    h = radial_heuristic(p, np.ones((20, 20), bool), (10.0, 10.0, 2.0), 5.0, RES, 0.25)
    c = math.exp(2.5)
    for d_cells in (0.5, 2.0, 3.3, 7.9, 12.0):
        assert h(d_cells) == pytest.approx(c * max(0.0, d_cells - 2.0) * RES)
    # A cheaper ring (p = 0.1 at 5..7 cells from the target) lowers h beyond it, not before it.
    p2 = p.copy()
    yy, xx = np.mgrid[0:20, 0:20] + 0.5
    ring = (np.hypot(xx - 10.0, yy - 10.0) > 5.0) & (np.hypot(xx - 10.0, yy - 10.0) < 7.0)
    p2[ring] = 0.1
    h2 = radial_heuristic(p2, np.ones((20, 20), bool), (10.0, 10.0, 2.0), 5.0, RES, 0.25)
    assert h2(3.0) == pytest.approx(h(3.0))
    assert h2(9.0) < h(9.0)


# ---------------------------------------------------------------------------------------------- search
def test_empty_map_path_is_near_straight_and_within_ten_percent():
    planner = make_planner()
    p = np.full((61, 61), 0.05)
    start = (*cell_centre(30, 30), 0.0)
    goal = (start[0] + 3.0, start[1] + 2.0)  # paper: 3 m ahead, 2 m to the left
    result = planner.plan(costmap_of(p), start, goal)
    assert result.status is PlanStatus.REACHED and not result.goal_adjusted
    straight = math.hypot(3.0, 2.0)
    assert abs(result.length_m - straight) <= 0.1 * straight
    last = result.poses[-1, :2]
    assert math.hypot(*(last - goal)) <= 0.3 + 1e-9
    # Near-straight: no pose further than 0.3 m from the start-goal line.
    direction = np.array([3.0, 2.0]) / straight
    rel = result.poses[:, :2] - np.array(start[:2])
    lateral = np.abs(rel[:, 0] * direction[1] - rel[:, 1] * direction[0])
    assert lateral.max() < 0.3


def test_all_unknown_map_is_walkable_and_cost_is_exact_for_a_straight_path():
    planner = make_planner()
    p = np.full((21, 41), 0.5)  # never observed: the prior 0.5 < p_walkable 0.65
    start = (*cell_centre(5, 10), 0.0)
    goal = cell_centre(25, 10)
    result = planner.plan(costmap_of(p), start, goal)
    assert result.status is PlanStatus.REACHED
    steps = len(result.poses) - 1
    assert steps == 18  # 20 cells, stop within 2 cells (0.3 m) of the goal
    np.testing.assert_allclose(result.poses[:, 1], start[1])
    np.testing.assert_allclose(result.poses[:, 2], 0.0)
    assert result.cost == pytest.approx(steps * RES * math.exp(5.0 * 0.5))


def test_a_once_seen_obstacle_blocks():
    planner = make_planner()
    p = np.full((21, 41), 0.5)
    p[:, 20] = 0.7  # paper P_occupied after one observation
    result = planner.plan(costmap_of(p), (*cell_centre(5, 10), 0.0), cell_centre(30, 10))
    # No path crosses the wall; the robot approaches the goal up to it (the closest reachable cell is 1.65 m
    # from the goal, beyond goal_search_radius_m = 1 m).
    assert result.status is PlanStatus.APPROACHED and result.goal_adjusted
    assert "cannot be reached" in result.reason
    assert np.all(result.poses[:, 0] < 20 * RES)
    assert result.target_m == pytest.approx(cell_centre(19, 10))
    assert math.hypot(*(result.poses[-1, :2] - np.array(cell_centre(30, 10)))) <= 11 * RES + RES + 1e-9


def test_wall_with_one_gap_path_goes_through_the_gap():
    planner = make_planner()
    p = np.full((41, 41), 0.1)
    p[:, 20] = 1.0
    p[28:31, 20] = 0.1  # a 3-cell gap, off the straight line
    result = planner.plan(costmap_of(p), (*cell_centre(5, 20), 0.0), cell_centre(35, 20))
    assert result.status is PlanStatus.REACHED
    xs, ys = result.poses[:, 0] / RES, result.poses[:, 1] / RES
    crossing = np.nonzero((xs[:-1] < 20) & (xs[1:] >= 20))[0]
    assert crossing.size == 1
    i = crossing[0]
    assert 28 <= ys[i] < 31 and 28 <= ys[i + 1] < 31


def test_two_similar_routes_take_the_lower_probability_one():
    planner = make_planner()
    p = np.full((41, 41), 0.05)
    p[15:26, 15:26] = 1.0  # a block on the straight line
    p[21:, 8:33] = np.maximum(p[21:, 8:33], 0.3)  # the route above it is more uncertain
    result = planner.plan(costmap_of(p), (*cell_centre(5, 20), 0.0), cell_centre(35, 20))
    assert result.status is PlanStatus.REACHED
    ys = result.poses[:, 1] / RES
    assert ys.min() < 15 and ys.max() < 21  # went below the block, through p = 0.05
    # Mirror: now the lower route is the uncertain one.
    q = np.flipud(p)
    mirrored = planner.plan(costmap_of(q), (*cell_centre(5, 20), 0.0), cell_centre(35, 20))
    assert (mirrored.poses[:, 1] / RES).min() >= 20


def test_no_expanded_node_on_a_blocked_cell_and_turns_within_limits():
    rng = np.random.default_rng(3)
    planner = make_planner()
    found = 0
    for trial in range(6):
        raw = rng.choice([0.05, 0.3, 0.5, 0.7, 1.0], size=(41, 41), p=[0.55, 0.2, 0.2, 0.03, 0.02])
        cm = build_costmap((raw * 100).astype(np.int8), RES, 0.3)
        p = cm.probability.copy()
        p[18:23, 3:8] = 0.05  # a free start area
        cm = costmap_of(p)
        start_yaw = 0.3 * trial - 0.7
        goal = cell_centre(35, 10 + 4 * trial)
        p[10 + 4 * trial, 35] = min(p[10 + 4 * trial, 35], 0.3)  # a walkable goal cell
        result = planner.plan(cm, (*cell_centre(5, 20), start_yaw), goal)
        assert result.expansions > 0, result.reason
        ix, iy = result.closed_cells[:, 0], result.closed_cells[:, 1]
        assert np.all(p[iy, ix] < planner.config.p_walkable)
        if result.status.ok:
            found += 1
            cells = np.floor(result.poses[:, :2] / RES).astype(int)
            assert np.all(p[cells[:, 1], cells[:, 0]] < planner.config.p_walkable)
            turns = np.abs(wrap(np.diff(result.poses[:, 2])))
            assert turns.max() <= math.radians(30.0) + 1e-9
            steps = np.hypot(*np.diff(result.poses[:, :2], axis=0).T)
            np.testing.assert_allclose(steps, RES)
    assert found >= 4


def test_times_increase_by_step_over_velocity():
    planner = make_planner(step_m=0.3, velocity_mps=0.15)
    p = np.full((41, 41), 0.2)
    result = planner.plan(costmap_of(p), (*cell_centre(5, 5), 1.0), cell_centre(30, 30))
    assert result.status is PlanStatus.REACHED
    assert result.times_s[0] == 0.0
    np.testing.assert_allclose(np.diff(result.times_s), 0.3 / 0.15)
    np.testing.assert_allclose(np.hypot(*np.diff(result.poses[:, :2], axis=0).T), 0.3)


def test_heuristic_never_overestimates_along_the_found_path():
    planner = make_planner()
    p = np.full((41, 41), 0.5)
    p[10:30, 10:30] = 0.1
    p[18:24, 22:26] = 1.0
    cm = costmap_of(p)
    start, goal = (*cell_centre(5, 20), 0.0), cell_centre(36, 22)
    result = planner.plan(cm, start, goal)
    assert result.status is PlanStatus.REACHED
    table = planner.motion_table(cm)
    geometry = planner.heading_geometry(RES)
    # Cost of each step (from its exact start, along its heading); the table never exceeds it.
    costs = []
    for a, b in zip(result.poses[:-1], result.poses[1:], strict=True):
        k = round(b[2] / planner.config.motions.heading_step_rad) % 24
        assert (b[0] - a[0]) / RES == pytest.approx(geometry[k].dx_cells)
        cell = int(a[1] / RES) * 41 + int(a[0] / RES)
        turn = abs(wrap(b[2] - a[2]))
        step = planner.step_cost(cm, a[0], a[1], k)
        assert table[cell, k] <= step + 1e-12
        costs.append((step, planner.config.turn_cost_per_rad * turn))
    assert sum(c + t for c, t in costs) == pytest.approx(result.cost)
    steps_to_go = np.concatenate([np.cumsum([c for c, _ in costs][::-1])[::-1], [0.0]])
    turns_to_go = np.concatenate([np.cumsum([t for _, t in costs][::-1])[::-1], [0.0]])
    target = (goal[0] / RES, goal[1] / RES, 2.0)
    radial = radial_heuristic(p, p < 0.65, target, 5.0, RES, step_cells=1.0)
    lower = planner.cell_lower_bound(cm, table, target)
    for pose, steps, turns in zip(result.poses, steps_to_go, turns_to_go, strict=True):
        d = math.hypot(pose[0] - goal[0], pose[1] - goal[1]) / RES
        assert radial(d) <= steps + 1e-9
        assert lower[int(pose[1] / RES) * 41 + int(pose[0] / RES)] <= steps + 1e-9
        bound = turn_lower_bound(pose[2], (goal[0] - pose[0]) / RES, (goal[1] - pose[1]) / RES, 2.0, 0.05)
        assert bound <= turns + 1e-9
    # Behind the block the obstacle-aware bound knows the way round it.
    behind = 20 * 41 + 20
    open_p = p.copy()
    open_p[18:24, 22:26] = 0.1
    open_cm = costmap_of(open_p)
    assert lower[behind] > planner.cell_lower_bound(open_cm, planner.motion_table(open_cm), target)[behind] + 0.1


# ---------------------------------------------------------------------------------------------- bad goals
def test_goal_outside_the_grid_is_approached_through_the_closest_reachable_cell():
    planner = make_planner()
    p = np.full((31, 31), 0.1)
    p[:, 30] = 1.0  # the border column facing the goal is blocked: closest reachable is column 29
    result = planner.plan(costmap_of(p), (*cell_centre(15, 15), 0.0), cell_centre(40, 15))
    assert result.status is PlanStatus.APPROACHED and result.goal_adjusted
    assert "outside the grid" in result.reason and "1.65 m" in result.reason  # no corner-frame positions
    assert result.target_m == pytest.approx(cell_centre(29, 15))
    assert math.hypot(*(result.poses[-1, :2] - np.array(cell_centre(29, 15)))) <= 0.3 + 1e-9


def test_goal_outside_aims_at_the_closest_cell_the_motions_can_reach():
    planner = make_planner()
    p = np.full((31, 31), 1.0)
    p[:, :25] = 0.1
    p[16:, 24] = 1.0
    p[16:, 25:] = 0.1  # a pocket next to the goal, touching the robot's region only at a corner
    result = planner.plan(costmap_of(p), (*cell_centre(10, 10), 0.0), cell_centre(40, 20))
    assert result.status is PlanStatus.APPROACHED
    assert result.target_m == pytest.approx(cell_centre(24, 15))  # not the pocket's (30, 20): no motion gets in
    assert math.hypot(*(result.poses[-1, :2] - np.array(cell_centre(24, 15)))) <= 0.3 + 1e-9


def test_goal_in_an_obstacle_ends_within_tolerance_or_fails():
    planner = make_planner()
    p = np.full((31, 31), 0.1)
    p[14:17, 24:27] = 0.9  # 3 x 3 block; its centre cell is 1 cell (0.15 m) from walkable ones
    goal = cell_centre(25, 15)
    result = planner.plan(costmap_of(p), (*cell_centre(5, 15), 0.0), goal)
    assert result.status is PlanStatus.REACHED and result.goal_adjusted
    assert "obstacle" in result.reason
    last = result.poses[-1]
    assert math.hypot(last[0] - goal[0], last[1] - goal[1]) <= 0.3 + 1e-9
    assert p[int(last[1] / RES), int(last[0] / RES)] < 0.65
    p[10:21, 20:31] = 0.9  # now nothing walkable within 0.3 m: the goal moves to the nearest reachable cell
    moved = planner.plan(costmap_of(p), (*cell_centre(5, 15), 0.0), goal)
    assert moved.status is PlanStatus.REACHED and moved.goal_adjusted
    assert "goal moved 0.90 m" in moved.reason
    assert moved.moved_goal_m == pytest.approx(tuple(moved.poses[-1, :2]))  # where the path ends
    assert moved.target_m == pytest.approx(cell_centre(19, 15))  # the nearest reachable cell it aimed at
    end = moved.poses[-1]
    assert math.hypot(end[0] - goal[0], end[1] - goal[1]) <= 0.90 + RES + 1e-9
    # Beyond goal_search_radius_m the path still approaches it.
    near = make_planner(goal_search_radius_m=0.5).plan(costmap_of(p), (*cell_centre(5, 15), 0.0), goal)
    assert near.status is PlanStatus.APPROACHED and "goal_search_radius_m = 0.5 m" in near.reason
    assert math.hypot(near.poses[-1, 0] - goal[0], near.poses[-1, 1] - goal[1]) <= 0.90 + RES + 1e-9


def test_enclosed_goal_has_no_path():
    planner = make_planner()
    p = np.full((31, 31), 0.1)
    p[10:21, 10:21] = 1.0
    p[13:18, 13:18] = 0.1  # walkable pocket with no way in
    result = planner.plan(costmap_of(p), (*cell_centre(3, 3), 0.0), cell_centre(15, 15))
    # The pocket is not reachable: the goal moves to the nearest reachable cell, 0.90 m away ((15, 9) and (9, 15)
    # tie, also in their distance to the robot: the first in row-major order).
    assert result.status is PlanStatus.REACHED and "goal moved 0.90 m" in result.reason
    assert result.target_m == pytest.approx(cell_centre(15, 9))
    assert np.all(np.hypot(result.poses[:, 0] - 15.5 * RES, result.poses[:, 1] - 15.5 * RES) > 5 * RES)
    # Farther than goal_search_radius_m, standing where no reachable pose is closer: no path.
    stay = make_planner(goal_search_radius_m=0.5).plan(costmap_of(p), (*cell_centre(9, 15), 0.0),
                                                       cell_centre(15, 15))
    assert stay.status is PlanStatus.NO_PATH and not stay.status.ok
    assert "no reachable pose is closer" in stay.reason
    assert stay.poses.shape == (0, 3) and stay.times_s.shape == (0,)


def test_regions_touching_at_a_corner_only_are_not_connected_by_motions():
    planner = make_planner()
    p = np.full((21, 21), 1.0)
    p[2:11, 2:11] = 0.1
    p[11:19, 11:19] = 0.1  # touches the first square at the corner (10, 10) / (11, 11) only
    result = planner.plan(costmap_of(p), (*cell_centre(4, 4), 0.0), cell_centre(16, 16))
    # Neither the pre-check (cell graph) nor the search passes the corner: approached up to the corner.
    assert result.status is PlanStatus.APPROACHED and "cannot be reached" in result.reason
    assert np.all(result.poses[:, :2] < 11 * RES)


def test_start_blocked_or_outside_and_nan_goal():
    planner = make_planner()
    p = np.full((11, 11), 0.1)
    p[5, 5] = 0.8
    cm = costmap_of(p)
    assert "blocked" in planner.plan(cm, (*cell_centre(5, 5), 0.0), cell_centre(9, 9)).reason
    assert "outside" in planner.plan(cm, (-1.0, 0.5, 0.0), cell_centre(9, 9)).reason
    nan_goal = planner.plan(cm, (*cell_centre(1, 1), 0.0), (math.nan, 0.5))
    assert nan_goal.status is PlanStatus.INVALID and "not finite" in nan_goal.reason


def test_turn_lower_bound():
    # Facing away from a disc 10 cells ahead (radius 2): at least pi - asin(0.2) to turn.
    assert turn_lower_bound(math.pi, 10.0, 0.0, 2.0, 1.0) == pytest.approx(math.pi - math.asin(0.2))
    assert turn_lower_bound(0.1, 10.0, 0.0, 2.0, 1.0) == 0.0  # already inside the cone
    assert turn_lower_bound(math.pi, 1.0, 0.0, 2.0, 1.0) == 0.0  # already within the tolerance


def test_budget_and_cancel():
    p = np.full((61, 61), 0.1)
    start, goal = (*cell_centre(5, 5), 0.0), cell_centre(55, 55)
    budget = make_planner(max_expansions=10).plan(costmap_of(p), start, goal)
    assert budget.status is PlanStatus.BUDGET_EXCEEDED and budget.expansions <= 11
    calls = []

    def cancel() -> bool:
        calls.append(1)
        return True

    cancelled = make_planner().plan(costmap_of(p), start, goal, cancel=cancel)
    assert cancelled.status is PlanStatus.CANCELLED and calls and len(cancelled.poses) == 0


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="velocity_mps"):
        PlannerConfig(motions=generate_motions(30, 15, 0.15), velocity_mps=0.0)


def test_a_start_blocked_by_a_late_obstacle_steps_out_to_the_nearest_walkable_cell():
    # An obstacle seen late, 2 cells beside the robot: the dilation blocks the robot's own cell. The
    # robot is there all the same; the path steps out to the nearest walkable cell and goes on.
    radius = footprint_radius_cells(0.60, RES)

    def dilated(raw: np.ndarray) -> Costmap:
        return Costmap(probability=dilate(raw, radius), resolution_m=RES, footprint_radius_cells=radius)

    raw = np.full((41, 41), 0.05)
    raw[20, 22] = 0.9
    costmap = dilated(raw)
    start = (*cell_centre(20, 20), 0.0)
    assert costmap.probability[20, 20] >= 0.65
    result = make_planner().plan(costmap, start, cell_centre(20, 35))
    assert result.status.ok, result.reason
    assert "stepped out" in result.reason
    np.testing.assert_allclose(result.poses[0], start)
    ex, ey = (math.floor(v / RES) for v in result.poses[1, :2])
    assert costmap.probability[ey, ex] < 0.65
    assert math.hypot(*(result.poses[1, :2] - result.poses[0, :2])) <= (costmap.footprint_radius_cells + 1) * RES
    assert np.all(np.diff(result.times_s) > 0)
    # Surrounded beyond one step: no escape, the blocked start is reported.
    raw[12:29, 12:29] = 0.9
    raw[20, 20] = 0.05
    blocked = make_planner().plan(dilated(raw), start, cell_centre(20, 35))
    assert not blocked.status.ok and "start cell" in blocked.reason


def test_a_dead_end_ahead_is_left_by_turning_in_place():
    # A corridor 3 cells wide, the robot facing its closed end: a U-turn in 3 cells needs sharper turns
    # than 30 degrees per step, so only a turn on the spot (which a humanoid can do) gets it out.
    p = np.full((41, 41), 0.95)
    p[19:22, 5:30] = 0.05
    start = (*cell_centre(25, 20), 0.0)  # facing +x, the end wall 4 cells ahead
    goal = cell_centre(8, 20)
    planner = make_planner()
    result = planner.plan(costmap_of(p), start, goal)
    assert result.status.ok, result.reason
    assert "turns in place" in result.reason
    headings = np.unwrap(result.poses[1:, 2])
    assert np.all(np.abs(np.diff(headings)) <= math.radians(30.0) + 1e-9)  # after the first step: the motions
    assert abs(wrap(np.array([result.poses[1, 2] - start[2]]))[0]) > math.radians(90.0)


# ---------------------------------------------------------------------------------------------- timing of turns
def test_a_turn_in_place_takes_its_time_in_the_timed_path():
    # The dead end of test_a_dead_end_ahead_is_left_by_turning_in_place: the first motion turns on the spot
    # (more than max_turn_deg), which takes |turn| / turn_rate_dps before its step; later steps turn while
    # they walk (no extra time).
    p = np.full((41, 41), 0.95)
    p[19:22, 5:30] = 0.05
    start = (*cell_centre(25, 20), 0.0)
    planner = make_planner(turn_rate_dps=30.0, velocity_mps=0.15)
    result = planner.plan(costmap_of(p), start, cell_centre(8, 20))
    assert result.status.ok and "turns in place" in result.reason
    turn = abs(wrap(np.array([result.poses[1, 2] - start[2]]))[0])
    step_s = RES / 0.15
    assert result.times_s[0] == 0.0
    assert result.times_s[1] == pytest.approx(turn / math.radians(30.0) + step_s)
    np.testing.assert_allclose(np.diff(result.times_s[1:]), step_s)
    # Twice the turn rate: the turn takes half as long, the rest of the path is the same.
    faster = make_planner(turn_rate_dps=60.0, velocity_mps=0.15).plan(costmap_of(p), start, cell_centre(8, 20))
    np.testing.assert_array_equal(faster.poses, result.poses)
    assert faster.times_s[1] == pytest.approx(turn / math.radians(60.0) + step_s)


def test_the_escape_step_turns_in_place_first():
    radius = footprint_radius_cells(0.60, RES)
    raw = np.full((41, 41), 0.05)
    raw[20, 22] = 0.9
    costmap = Costmap(probability=dilate(raw, radius), resolution_m=RES, footprint_radius_cells=radius)
    start = (*cell_centre(20, 20), 0.0)
    result = make_planner(turn_rate_dps=30.0).plan(costmap, start, cell_centre(20, 35))
    assert "stepped out" in result.reason
    d = result.poses[1, :2] - result.poses[0, :2]
    heading = math.atan2(d[1], d[0])  # the escape step's direction: the robot first turns to it
    expected = abs(heading - start[2]) / math.radians(30.0) + math.hypot(*d) / 0.15
    assert result.times_s[1] == pytest.approx(expected)
    assert np.all(np.diff(result.times_s) > 0)


def test_config_rejects_a_non_positive_turn_rate():
    with pytest.raises(ValueError, match="turn_rate_dps"):
        PlannerConfig(motions=generate_motions(30, 15, 0.15), turn_rate_dps=0.0)
    config = PlannerConfig(motions=generate_motions(30, 15, 0.15), turn_rate_dps=45.0)
    assert config.turn_time_s(math.radians(90.0)) == pytest.approx(2.0)
    assert config.turn_time_s(math.radians(350.0)) == pytest.approx(10.0 / 45.0)  # the short way round


# ---------------------------------------------------------------------------------------------- the kernel
def _random_case(seed: int) -> tuple[Costmap, tuple[float, float, float], tuple[float, float]]:
    rng = np.random.default_rng(seed)
    raw = rng.choice([0, 5, 30, 50, 70, 100], size=(41, 41), p=[0.5, 0.25, 0.15, 0.08, 0.015, 0.005])
    raw[18:23, 3:8] = 0
    raw[8:12, 33:37] = 5
    return build_costmap(raw.astype(np.int8), RES, 0.3), (*cell_centre(5, 20), 0.4), cell_centre(35, 10)


def test_same_inputs_give_the_same_path_whatever_the_chunks_and_the_heap_capacity(monkeypatch):
    import gaze_nav.core.planner as planner_module

    planner = make_planner()
    results = [planner.plan(*_random_case(seed)) for seed in range(4)]
    assert sum(r.status.ok for r in results) >= 3
    again = make_planner()
    # Tiny chunks (the kernel stops and resumes after every expansion) and a tiny open list (grown often).
    monkeypatch.setattr(planner_module, "_FIRST_CHUNK", 1)
    monkeypatch.setattr(planner_module, "_CHUNK", 1)
    for seed, expected in enumerate(results):
        again.plan(*_random_case(seed))  # allocates the reused search state
        again._state_cache.heap = np.empty((4, 3))
        result = again.plan(*_random_case(seed))
        assert result.status is expected.status and result.reason == expected.reason
        np.testing.assert_array_equal(result.poses, expected.poses)
        np.testing.assert_array_equal(result.times_s, expected.times_s)
        np.testing.assert_array_equal(result.closed_cells, expected.closed_cells)
        assert (result.cost, result.expansions) == (expected.cost, expected.expansions)


def test_the_cpu_budget_counts_the_planning_thread_only():
    p = np.full((61, 61), 0.1)
    start, goal = (*cell_centre(5, 5), 0.0), cell_centre(55, 55)
    result = make_planner(max_planning_time_s=1e-9).plan(costmap_of(p), start, goal)
    assert result.status is PlanStatus.BUDGET_EXCEEDED and "CPU time" in result.reason
    assert len(result.poses) == 0


def test_the_heuristics_live_once_and_remainder_is_ieee():
    from gaze_nav.core import search

    for x in (0.0, -0.0, 1.0, math.pi, -math.pi, 2 * math.pi, 3 * math.pi, -5.5, 7.9, 100.25, -3 * math.pi):
        assert search.remainder_2pi(x) == math.remainder(x, 2 * math.pi)
    h = radial_heuristic(np.full((20, 20), 0.3), np.ones((20, 20), bool), (10.0, 10.0, 2.0), 5.0, RES,
                         step_cells=1.0)
    for d in (0.0, 1.9, 2.0, 2.5, 7.25, 13.0, 100.0):  # 100: beyond the last bin (clamped)
        assert h(d) == search.radial_bound(h.base, h.slope, h.bin_cells, h.tol_cells, h.step_cells, h.step_cost, d)
    assert turn_lower_bound(2.0, 3.0, -1.0, 0.5, 0.05) == search.turn_bound(2.0, 3.0, -1.0, 0.5, 0.05)


def test_walkable_remainder_starts_at_the_pose_nearest_the_robot():
    from gaze_nav.core.planner import walkable_remainder

    p = np.full((11, 11), 0.1)
    cm = costmap_of(p.copy())
    path = np.array([cell_centre(i, 5) for i in range(1, 10)])
    assert walkable_remainder(path, cell_centre(4.2, 5.3), cm, 0.65) == 3
    p[5, 2] = 0.9  # behind the robot: does not matter
    assert walkable_remainder(path, cell_centre(4.2, 5.3), costmap_of(p), 0.65) == 3
    p[5, 7] = 0.65  # ahead: the path is no longer walkable
    assert walkable_remainder(path, cell_centre(4.2, 5.3), costmap_of(p), 0.65) is None
    outside = np.vstack([path[:4], [[-1.0, 0.5], [20.0, 0.5]]])  # outside the grid: unknown, walkable
    assert walkable_remainder(outside, cell_centre(1, 5), cm, 0.65) == 0
    assert walkable_remainder(np.zeros((0, 2)), (0.0, 0.0), cm, 0.65) is None
    # the robot at (or past) the last pose: nothing left to walk, not kept
    assert walkable_remainder(path, cell_centre(9.4, 5.0), cm, 0.65) is None
    assert walkable_remainder(path, cell_centre(8.4, 5.0), cm, 0.65) == 7


def test_latest_only_worker_cancels_the_running_task_and_keeps_the_newest_result():
    import threading
    import time

    from gaze_nav.core.search import LatestOnlyWorker

    notified = threading.Semaphore(0)
    worker = LatestOnlyWorker(notified.release)
    started = threading.Event()

    def slow(cancelled):
        started.set()
        while not cancelled():
            time.sleep(0.001)
        return "slow"

    try:
        worker.submit(slow)
        assert started.wait(5.0)
        worker.submit(lambda cancelled: "newest")  # cancels the running one
        assert notified.acquire(timeout=5.0) and notified.acquire(timeout=5.0)
        assert worker.take() == ["newest"]
        assert worker.superseded == 1 and worker.idle and not worker.running
        worker.submit(lambda cancelled: "pending 1")
        worker.submit(lambda cancelled: "pending 2")
        assert notified.acquire(timeout=5.0)
        while not worker.idle and not worker.take():
            notified.acquire(timeout=5.0)
    finally:
        worker.stop()


def test_latest_only_worker_survives_a_task_that_raises():
    import threading

    from gaze_nav.core.search import LatestOnlyWorker

    notified = threading.Semaphore(0)
    worker = LatestOnlyWorker(notified.release)
    try:
        worker.submit(lambda cancelled: 1 / 0)
        assert notified.acquire(timeout=5.0)
        (error,) = worker.take()
        assert isinstance(error, ZeroDivisionError)
        worker.submit(lambda cancelled: "next")
        assert notified.acquire(timeout=5.0) and worker.take() == ["next"]
    finally:
        worker.stop()


def test_turn_in_place_takes_the_shorter_way_in_steps_at_the_turn_rate() -> None:
    from gaze_nav.core.planner import turn_in_place

    yaws, times = turn_in_place(math.radians(170.0), math.radians(-170.0), math.radians(15.0), math.radians(30.0))
    # 20 deg the short way (through 180), in two 10 deg steps (ceil(20 / 15) = 2), 1/3 s each
    np.testing.assert_allclose(np.degrees(yaws), [170.0, 180.0, 190.0])
    np.testing.assert_allclose(times, [0.0, 1.0 / 3.0, 2.0 / 3.0])
    yaws, times = turn_in_place(0.5, 0.5, 0.2, 1.0)
    assert yaws.tolist() == [0.5] and times.tolist() == [0.0]
    with pytest.raises(ValueError):
        turn_in_place(0.0, math.nan, 0.2, 1.0)
    with pytest.raises(ValueError):
        turn_in_place(0.0, 1.0, 0.0, 1.0)
