"""The footprint-true, world-fixed costmap: disc dilation on the odom-aligned lattice, moved goals, one motion
model for the pre-check and the search (perfect maps on the occupancy store's lattice, sampled into the
egocentric grid at a head yaw the way the occupancy core does)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_nav.core.costmap import (
    Costmap,
    InflationConfig,
    KnownSpace,
    align_to_odom,
    build_costmap,
    disc_offsets,
    inflation_cost,
)
from gaze_nav.core.motions import generate_motions
from gaze_nav.core.planner import Planner, PlannerConfig, PlanStatus

RES = 0.15
N = 61  # the egocentric grid's side [cells]
HEAD = (0.02, 0.01)  # the head's position in odom [m], off the lattice


def make_planner(**overrides) -> Planner:
    return Planner(PlannerConfig(motions=generate_motions(30.0, 15.0, RES), **overrides))


def boxes(*rects: tuple[float, float, float, float]):
    """A perfect map on the odom lattice (cell g centred at g RES): 100 in cells overlapping a rectangle
    ``(x0, x1, y0, y1)`` [m], 0 (seen free) elsewhere."""

    def world(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
        x, y = gx * RES, gy * RES
        values = np.zeros(np.broadcast(gx, gy).shape, dtype=np.int8)
        for x0, x1, y0, y1 in rects:
            values[(x + RES / 2 > x0) & (x - RES / 2 < x1) & (y + RES / 2 > y0) & (y - RES / 2 < y1)] = 100
        return values

    return world


def ego_view(world, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """The egocentric grid at head yaw ``yaw``: each cell takes the lattice cell nearest its centre
    (:mod:`gaze_nav.core.occupancy`); returns the values and the grid's corner pose in odom."""
    c, s = math.cos(yaw), math.sin(yaw)
    ix, iy = np.meshgrid(np.arange(N), np.arange(N))
    ex, ey = (ix - (N - 1) / 2) * RES, (iy - (N - 1) / 2) * RES
    ox, oy = HEAD[0] + c * ex - s * ey, HEAD[1] + s * ex + c * ey
    values = world(np.rint(ox / RES).astype(np.int64), np.rint(oy / RES).astype(np.int64))
    pose = np.eye(4)
    pose[:2, :2] = [[c, -s], [s, c]]
    pose[:2, 3] = HEAD
    corner = np.eye(4)
    corner[:2, 3] = (-(N / 2) * RES, -(N / 2) * RES)
    return values, pose @ corner


def world_costmap(world, yaw: float, **kwargs) -> tuple[Costmap, np.ndarray]:
    """The planner node's pipeline: egocentric view → odom-aligned lattice → costmap (disc by default)."""
    values, odom_from_corner = ego_view(world, yaw)
    aligned, odom_from_aligned, inside = align_to_odom(values, RES, odom_from_corner)
    return build_costmap(aligned, RES, 0.60, inside=inside, **kwargs), odom_from_aligned


def to_corner(odom_from_corner: np.ndarray, xy: tuple[float, float]) -> tuple[float, float]:
    local = np.linalg.inv(odom_from_corner) @ [xy[0], xy[1], 0.0, 1.0]
    return float(local[0]), float(local[1])


def blocked_world_cells(costmap: Costmap, odom_from_corner: np.ndarray, radius_m: float) -> set[tuple[int, int]]:
    """Lattice indices of the blocked cells within ``radius_m`` of the head."""
    gx0 = round(odom_from_corner[0, 3] / RES + 0.5)
    gy0 = round(odom_from_corner[1, 3] / RES + 0.5)
    iy, ix = np.nonzero(costmap.probability >= 0.65)
    gx, gy = ix + gx0, iy + gy0
    keep = np.hypot(gx * RES - HEAD[0], gy * RES - HEAD[1]) < radius_m
    return set(zip(gx[keep].tolist(), gy[keep].tolist(), strict=True))


# ---------------------------------------------------------------------------------------------- dilation
def test_disc_dilation_blocks_within_the_inscribed_radius_only():
    values = np.zeros((15, 15), dtype=np.int8)
    values[7, 7] = 100
    disc = build_costmap(values, RES, 0.60)  # disc is the default
    iy, ix = np.nonzero(disc.probability == 1.0)
    np.testing.assert_array_equal(np.hypot(ix - 7, iy - 7) <= 2.0, True)
    assert len(ix) == 13 and disc.footprint_radius_cells == 2 and disc.footprint_model == "disc"
    assert disc_offsets(0.30, RES).sum() == 13
    # The paper's square window stays selectable: 5 x 5.
    square = build_costmap(values, RES, 0.60, footprint_model="square")
    assert np.count_nonzero(square.probability == 1.0) == 25
    # Probabilities are kept: the dilated value is the highest probability within the radius.
    values[7, 7] = 70
    values[7, 8] = 40
    p = build_costmap(values, RES, 0.60).probability
    assert p[7, 9] == pytest.approx(0.70) and p[7, 10] == pytest.approx(0.40) and p[7, 11] == 0.0
    with pytest.raises(ValueError, match="footprint_model"):
        build_costmap(values, RES, 0.60, footprint_model="circle")


def test_inflation_cost_decays_beyond_the_inscribed_radius():
    p = np.zeros((1, 12))
    p[0, 0] = 1.0
    config = InflationConfig(p_lethal=0.65, cost_scale=2.0, radius_m=0.6, decay_m=0.1)
    extra = inflation_cost(p, RES, 0.30, config)
    distance = np.arange(12) * RES
    expected = np.where(distance <= 0.6 + 1e-9, 2.0 * np.exp(-np.maximum(distance - 0.3, 0.0) / 0.1), 0.0)
    np.testing.assert_allclose(extra[0], expected)
    cm = build_costmap((p * 100).astype(np.int8), RES, 0.60, inflation=config)
    np.testing.assert_allclose(cm.cost_per_m(5.0), np.exp(5.0 * cm.probability) + extra)
    assert build_costmap((p * 100).astype(np.int8), RES, 0.60).extra_cost_per_m is None


# ---------------------------------------------------------------------------------------------- world-fixed
def test_align_to_odom_recovers_the_lattice_values_exactly_where_sampled():
    world = boxes((0.5, 1.0, -0.3, 0.4), (-2.0, -1.5, 1.0, 2.0))
    for deg in (0.0, 90.0, 180.0):
        values, odom_from_corner = ego_view(world, math.radians(deg))
        aligned, pose, inside = align_to_odom(values, RES, odom_from_corner)
        assert aligned.shape == (N, N) and inside.all()
        np.testing.assert_allclose(pose[:2, :2], np.eye(2))
        gx = np.arange(N) + round(pose[0, 3] / RES + 0.5)
        gy = np.arange(N) + round(pose[1, 3] / RES + 0.5)
        np.testing.assert_array_equal(aligned, world(gx[None, :], gy[:, None]))
    # At 45 deg every lattice cell an egocentric cell sampled keeps its value; the rest of the grid's cells
    # (about 17 %) take the egocentric cell covering their centre; outside the grid: -1.
    values, odom_from_corner = ego_view(world, math.radians(45.0))
    aligned, pose, inside = align_to_odom(values, RES, odom_from_corner)
    gx0, gy0 = round(pose[0, 3] / RES + 0.5), round(pose[1, 3] / RES + 0.5)
    truth = world(np.arange(aligned.shape[1])[None, :] + gx0, np.arange(aligned.shape[0])[:, None] + gy0)
    np.testing.assert_array_equal(inside, aligned >= 0)  # the perfect map has no -1: -1 = outside the grid
    assert 0.80 < np.mean(aligned[inside] == truth[inside]) < 1.0
    assert np.count_nonzero(inside) == pytest.approx(N * N, rel=0.01)
    # Outside the turned grid: not walkable (outside the map), as beyond the egocentric grid's border.
    cm = build_costmap(aligned, RES, 0.60, inside=inside)
    assert not np.any(cm.walkable(0.65)[~inside])
    # A grid whose axes are odom's is used as it is.
    same, same_pose, all_inside = align_to_odom(values, RES, np.eye(4))
    assert same is values and np.array_equal(same_pose, np.eye(4)) and all_inside.all()


@pytest.mark.parametrize("yaw_deg", [0.0, 45.0])
def test_a_1_1_m_gap_is_passable_for_the_0_6_m_footprint(yaw_deg):
    # Two obstacles 1.1 m apart on a perfect map; the goal straight through the gap, 2.2 m ahead.
    world = boxes((-1.5, -0.55, 0.9, 1.2), (0.55, 1.5, 0.9, 1.2))
    costmap, odom_from_corner = world_costmap(world, math.radians(yaw_deg))
    start = (*to_corner(odom_from_corner, (0.0, 0.0)), math.pi / 2 - 0.0)
    goal = to_corner(odom_from_corner, (0.0, 2.2))
    result = make_planner().plan(costmap, start, goal)
    assert result.status is PlanStatus.REACHED
    assert result.length_m <= 2.2 - 0.3 + RES + 1e-9  # straight through, no detour round the obstacles
    odom = result.poses[:, :2] + odom_from_corner[:2, 3]
    in_band = (odom[:, 1] > 0.9 - 0.3) & (odom[:, 1] < 1.2 + 0.3)
    assert np.any(in_band) and np.all(np.abs(odom[in_band, 0]) < 0.55 - 0.25)


def test_the_paper_square_on_the_egocentric_grid_turns_with_the_head():
    # What the issue describes: the square window along the head-yawed grid's axes blocks farther at 45 deg.
    world = boxes((-1.5, -0.55, 0.9, 1.2), (0.55, 1.5, 0.9, 1.2))
    counts = {}
    for deg in (0.0, 45.0):
        values, _ = ego_view(world, math.radians(deg))
        counts[deg] = int(np.count_nonzero(build_costmap(values, RES, 0.60, footprint_model="square").probability
                                           >= 0.65))
    assert counts[45.0] > 1.1 * counts[0.0]


def test_blocked_world_cells_do_not_depend_on_the_head_yaw():
    world = boxes((-1.5, -0.55, 0.9, 1.2), (0.55, 1.5, 0.9, 1.2), (1.0, 1.6, -1.7, -0.9), (-2.3, -1.9, -0.4, 0.5))
    reference = blocked_world_cells(*world_costmap(world, 0.0), radius_m=3.5)
    truth = build_costmap(world(np.arange(-30, 31)[None, :], np.arange(-30, 31)[:, None]), RES, 0.60)
    assert reference == blocked_world_cells(truth, np.array([[1, 0, 0, -30.5 * RES], [0, 1, 0, -30.5 * RES],
                                                             [0, 0, 1, 0], [0, 0, 0, 1.0]]), radius_m=3.5)
    for deg in (90.0, 180.0, 270.0, -90.0):  # the lattice maps onto itself: exactly the same cells
        assert blocked_world_cells(*world_costmap(world, math.radians(deg)), radius_m=3.5) == reference
    for deg in (10.0, 30.0, 45.0, 60.0):
        # Between those, the only differences come from the lattice cells no egocentric cell sampled (the
        # message has no value for them): a few percent of the blocked cells, against ~25 % more blocked
        # cells for the square window on the egocentric grid at 45 deg.
        cells = blocked_world_cells(*world_costmap(world, math.radians(deg)), radius_m=3.5)
        assert len(cells ^ reference) <= 0.08 * len(reference)


# ---------------------------------------------------------------------------------------------- goals
def test_a_goal_0_4_m_from_a_wall_gets_a_path():
    # A wall at y = 2.0 m; stereo puts a few points 2-3 cm in front of it (the cells they fall in).
    wall = boxes((-3.0, 3.0, 2.0, 2.3), (-0.3, 0.3, 1.97, 2.0))
    planner = make_planner()
    for deg in (0.0, 45.0):
        costmap, odom_from_corner = world_costmap(wall, math.radians(deg))
        start = (*to_corner(odom_from_corner, (0.0, 0.0)), math.pi / 2)
        goal = to_corner(odom_from_corner, (0.0, 1.6))
        result = planner.plan(costmap, start, goal)
        assert result.status.ok and len(result.poses) > 1
        end = result.poses[-1, :2]
        assert math.hypot(end[0] - goal[0], end[1] - goal[1]) <= 0.3 + 1e-9
    # On the paper's square window without the alignment, at 45 deg, the goal cell's surroundings are blocked;
    # the goal still gets a path: it moves to the nearest reachable walkable cell.
    values, odom_from_corner = ego_view(wall, math.radians(45.0))
    square = build_costmap(values, RES, 0.60, footprint_model="square")
    start = (*to_corner(odom_from_corner, (0.0, 0.0)), math.pi / 2 - math.radians(45.0))
    result = planner.plan(square, start, to_corner(odom_from_corner, (0.0, 1.75)))
    assert result.status.ok and len(result.poses) > 1 and result.goal_adjusted


# ---------------------------------------------------------------------------------------------- one motion model
def test_the_pre_check_and_the_search_agree_on_a_one_cell_gap():
    planner = make_planner()
    p = np.full((31, 31), 0.1)
    p[15, :] = 1.0
    p[15, 12] = 0.1  # a one-cell gap in a one-cell wall (an already-dilated map)
    costmap = Costmap(probability=p, resolution_m=RES, footprint_radius_cells=0)
    start, goal = (12.5 * RES, 5.5 * RES, math.pi / 2), (12.5 * RES, 25.5 * RES)
    result = planner.plan(costmap, start, goal)
    assert result.status is PlanStatus.REACHED and not result.goal_adjusted
    cells = np.floor(result.poses[:, :2] / RES).astype(int)
    assert np.any((cells[:, 0] == 12) & (cells[:, 1] == 15))  # through the gap
    # The pre-check (the cell graph) has the gap's edges, as the search has its steps.
    tables = planner._tables(costmap)
    gap, below, above = 15 * 31 + 12, 14 * 31 + 12, 16 * 31 + 12
    assert np.isfinite(tables.forward[below, gap]) and tables.forward[below, gap] > 0
    assert tables.forward[gap, above] > 0
    # A gap whose cells touch at a corner only: neither passes it.
    p2 = np.full((31, 31), 0.1)
    p2[15, :] = 1.0
    p2[16, :] = 1.0
    p2[15, 12] = 0.1
    p2[16, 13] = 0.1
    corner = Costmap(probability=p2, resolution_m=RES, footprint_radius_cells=0)
    tables = planner._tables(corner)
    assert tables.forward[15 * 31 + 12, 16 * 31 + 13] == 0
    blocked = planner.plan(corner, start, goal)
    assert blocked.status is PlanStatus.APPROACHED and np.all(blocked.poses[:, 1] < 15 * RES)


# ------------------------------------------------------------------------------------------ known space
def test_unseen_space_near_the_robot_is_not_walkable_but_its_own_reach_and_the_start_are():
    from gaze_nav.core.costmap import require_known

    # 21 x 21 cells, the robot at the centre of cell (10, 10); seen free (0.2) except never-seen (0.5) cells
    p = np.full((21, 21), 0.2)
    p[10, 14] = 0.5  # 0.60 m ahead: raised
    p[9, 13] = 0.5  # 0.47 m: raised (beyond the reach), but within the start's 0.58 m
    p[10, 12] = 0.5  # 0.30 m: within the robot's own reach (0.43 m), exempt
    p[10, 18] = 0.5  # 1.20 m: beyond known_radius_m, not raised
    p[13, 10] = 0.45  # 0.45 m, seen free more often than not: known free
    p[7, 10] = 0.9  # occupied: stays what it is
    robot = (10.5 * RES, 10.5 * RES)
    known = KnownSpace(robot, 1.0, free_p=0.5, lethal_p=0.65)
    out = require_known(p, RES, known, 0.43)
    assert out[10, 14] == 0.65 and out[10, 12] == 0.5 and out[10, 18] == 0.5 and out[13, 10] == 0.45
    assert out[7, 10] == 0.9 and p[10, 14] == 0.5  # never lowered; the input unchanged
    assert out[9, 13] == 0.65 and np.count_nonzero(out != p) == 2
    # the exempt reach is around the robot's cell centre, wherever in the cell the robot stands
    shifted = require_known(p, RES, KnownSpace((10.9 * RES, 10.1 * RES), 1.0), 0.43)
    assert shifted[10, 12] == 0.5 and shifted[10, 14] == 0.65
    # around where the walk started (0.58 m: one step + the reach), never-seen space is taken as free
    start = require_known(p, RES, KnownSpace(robot, 1.0, start_xy_m=robot, start_radius_m=0.58), 0.43)
    assert start[9, 13] == 0.5 and start[10, 14] == 0.65
    assert np.array_equal(require_known(p, RES, KnownSpace(robot, 0.0), 0.43), p)  # radius 0: off
    for bad in ({"radius_m": -1.0}, {"free_p": 0.0}, {"lethal_p": 1.5}, {"start_radius_m": math.nan}):
        with pytest.raises(ValueError):
            KnownSpace(robot, **{"radius_m": 1.0, **bad})


def test_a_never_seen_chair_in_front_of_the_robot_is_not_walked_into():
    # a corridor seen free (0) along x, |y| <= 0.6 m, never-seen (-1) space around it and a never-seen patch in
    # it 0.45-0.75 m ahead of the robot at cell (20, 20), where a chair could stand; the goal 2.7 m ahead
    values = np.full((41, 41), -1, dtype=np.int16)
    values[16:25, :] = 0
    values[17:24, 23:25] = -1
    robot, goal = (20.5 * RES, 20.5 * RES, 0.0), (38.5 * RES, 20.5 * RES)
    known = KnownSpace((robot[0], robot[1]), 1.0, free_p=0.5, lethal_p=0.65)
    costmap = build_costmap(values, RES, 0.60, footprint_margin_m=0.13, known=known)
    # unseen: the cells whose 0.43 m disc holds a never-seen cell beyond the robot's own reach
    assert not costmap.unseen[20, 20] and costmap.unseen[20, 21] and costmap.unseen[20, 23]
    assert np.array_equal(costmap.probability, build_costmap(values, RES, 0.60, footprint_margin_m=0.13).probability)
    # the paper's planner (known_radius_m = 0) walks straight into the patch
    blind = make_planner(max_planning_time_s=10.0, known_radius_m=0.0).plan(costmap, robot, goal)
    assert blind.status is PlanStatus.REACHED
    assert any(23 <= ix <= 24 and 17 <= iy <= 23 for ix, iy in np.floor(blind.poses[:, :2] / RES).astype(int))
    # with known_radius_m its first steps would touch unseen space: it stops to look
    planner = make_planner(max_planning_time_s=10.0, known_radius_m=0.3)
    stop = planner.plan(costmap, robot, goal)
    assert stop.status is PlanStatus.NO_PATH and len(stop.poses) == 0
    assert "pose 1 (0.15 m from the robot, within known_radius_m = 0.3 m)" in stop.reason  # no frame's coordinates
    assert "stopping to look" in stop.reason
    # the path it holds is the paper's (the gaze recovery looks along it)
    assert np.array_equal(stop.held_poses, blind.poses) and np.array_equal(stop.held_times_s, blind.times_s)
    assert blind.held_poses is None
    # facing away from the goal, the path found starts with a turn in place: that turn is walked (it moves no
    # footprint cell), 180 deg at turn_rate_dps = 30 deg/s in 15 deg steps, then the robot stops to look
    back = (robot[0], robot[1], math.pi)
    walled = values.copy()  # the corridor between walls, too narrow for a U-turn of the motions
    walled[:17, :], walled[24:, :], walled[17:24, 23:25] = 100, 100, -1
    narrow = build_costmap(walled, RES, 0.60, footprint_margin_m=0.13, known=known)
    blind_back = make_planner(max_planning_time_s=10.0, known_radius_m=0.0).plan(narrow, back, goal)
    assert "turns in place at the start" in blind_back.reason and blind_back.times_s[1] > 5.0
    turn = planner.plan(narrow, back, goal)
    assert turn.status is PlanStatus.APPROACHED and "turning in place to face the path first" in turn.reason
    assert np.allclose(turn.poses[:, :2], back[:2]) and len(turn.poses) == 13
    assert turn.poses[0, 2] == math.pi and math.isclose(math.remainder(turn.poses[-1, 2], 2 * math.pi), 0.0,
                                                          abs_tol=1e-9)
    assert np.allclose(np.diff(turn.times_s), 0.5) and np.array_equal(turn.held_poses, blind_back.poses)
    # once seen (here: free), the same path
    values[17:24, 23:25] = 0
    seen = planner.plan(build_costmap(values, RES, 0.60, footprint_margin_m=0.13, known=known), robot, goal)
    assert seen.status is PlanStatus.REACHED and np.allclose(seen.poses[:, 1], robot[1])
    # a kept previous path is held to the same rule
    from gaze_nav.core.planner import walkable_remainder

    assert walkable_remainder(blind.poses[:, :2], robot[:2], costmap, 0.65, 0.3) is None
    assert walkable_remainder(blind.poses[:, :2], robot[:2], costmap, 0.65) == 0


# ---------------------------------------------------------------------------------------------- oriented square
def test_the_oriented_dilation_is_the_max_over_the_square_turned_to_each_heading():
    from scipy import ndimage

    from gaze_nav.core.costmap import dilate_oriented, heading_period, square_offsets

    assert (heading_period(24), heading_period(8), heading_period(10)) == (6, 2, 10)
    # Half-side 0.30 m on 0.15 m cells: the cells whose centre lies in the square at 0, 15, ..., 75 deg.
    assert [int(square_offsets(0.30, math.radians(15.0 * h), RES).sum()) for h in range(6)] == [25, 17, 17, 13, 17, 17]
    assert [int(square_offsets(0.375, math.radians(15.0 * h), RES).sum()) for h in range(6)] == [25] * 6
    o = np.arange(-2, 3)
    diamond = np.abs(o[None, :]) + np.abs(o[:, None]) <= 2  # at 45 deg: the offsets |dx| + |dy| <= 2 cells
    np.testing.assert_array_equal(square_offsets(0.30, math.radians(45.0), RES), diamond)
    rng = np.random.default_rng(3)
    p = rng.random((23, 29))
    out = dilate_oriented(p, 0.375, RES, 24, outside_p=0.5)
    assert out.shape == (6, 23, 29)
    for h in range(6):
        footprint = square_offsets(0.375, 2.0 * math.pi * h / 24, RES)
        np.testing.assert_array_equal(out[h], ndimage.maximum_filter(p, footprint=footprint, mode="constant", cval=0.5))
    cm = build_costmap((p * 100).astype(np.int16), RES, 0.60, footprint_model="oriented", footprint_margin_m=0.075)
    np.testing.assert_array_equal(cm.probability, cm.headings.min(axis=0))
    assert cm.num_headings == 24
    assert cm.orientations(np.radians([0.0, 14.0, 90.0, -15.0, 181.0])).tolist() == [0, 1, 0, 5, 0]


@pytest.mark.parametrize("yaw_deg", [0.0, 45.0])
def test_the_oriented_square_passes_the_1_1_m_gap_straight_through(yaw_deg):
    world = boxes((-1.5, -0.55, 0.9, 1.2), (0.55, 1.5, 0.9, 1.2))
    costmap, odom_from_corner = world_costmap(world, math.radians(yaw_deg), footprint_model="oriented",
                                              footprint_margin_m=0.075)
    start = (*to_corner(odom_from_corner, (0.0, 0.0)), math.pi / 2)
    result = make_planner().plan(costmap, start, to_corner(odom_from_corner, (0.0, 2.2)))
    assert result.status is PlanStatus.REACHED
    assert result.length_m <= 2.2 - 0.3 + RES + 1e-9


def test_the_oriented_blocked_world_cells_do_not_depend_on_the_head_yaw():
    world = boxes((-1.5, -0.55, 0.9, 1.2), (0.55, 1.5, 0.9, 1.2), (1.0, 1.6, -1.7, -0.9), (-2.3, -1.9, -0.4, 0.5))
    kwargs = dict(footprint_model="oriented", footprint_margin_m=0.075)

    def blocked_per_heading(yaw_deg: float) -> list[set[tuple[int, int]]]:
        costmap, odom_from_corner = world_costmap(world, math.radians(yaw_deg), **kwargs)
        return [blocked_world_cells(Costmap(probability=costmap.headings[h], resolution_m=RES,
                                            footprint_radius_cells=0), odom_from_corner, radius_m=3.5)
                for h in range(6)]

    reference = blocked_per_heading(0.0)
    assert reference[0] != reference[3]  # the square at 0 and at 45 deg blocks different cells
    for deg in (90.0, 180.0, -90.0):
        assert blocked_per_heading(deg) == reference
    for deg in (30.0, 45.0):  # the lattice cells no egocentric cell sampled: up to 9.8 % of an orientation's cells
        for cells, ref in zip(blocked_per_heading(deg), reference, strict=True):
            assert len(cells ^ ref) <= 0.10 * len(ref)


def test_the_oriented_square_walks_a_diagonal_corridor_the_circumscribed_disc_closes():
    # A corridor along the diagonal, two cells wide: obstacles where iy - ix >= 4 or <= -5. From the cells on its
    # two middle diagonals the nearest obstacle cell centres are 2.83 cells (0.42 m) away across it: the square
    # at 45 deg fits (its sides 0.375 m from its centre), the 0.43 m disc does not.
    iy, ix = np.mgrid[0:40, 0:40]
    values = np.where((iy - ix >= 4) | (iy - ix <= -5), 100, 0).astype(np.int16)
    start, goal = (5.5 * RES, 5.5 * RES, math.pi / 4), (33.5 * RES, 33.5 * RES)
    oriented = build_costmap(values, RES, 0.60, footprint_model="oriented", footprint_margin_m=0.075)
    result = make_planner().plan(oriented, start, goal)
    assert result.status is PlanStatus.REACHED, result.reason
    np.testing.assert_allclose(result.poses[:, 2], math.pi / 4)  # straight along it
    disc = build_costmap(values, RES, 0.60, footprint_model="disc", footprint_margin_m=0.13)
    assert not make_planner().plan(disc, start, goal).status.ok


def test_the_square_turns_on_the_spot_only_where_its_corners_clear():
    # An obstacle cell 3 cells to the robot's left, its near side 0.375 m away: the square at 0 or 15 deg clears
    # it (its corners reach 0.37 m sideways at 15 deg), at 30 deg a corner reaches 0.41 m, at 45 deg 0.42 m.
    values = np.zeros((31, 31), dtype=np.int16)
    values[18, 15] = 100
    costmap = build_costmap(values, RES, 0.60, footprint_model="oriented", footprint_margin_m=0.075)
    planner = make_planner()
    here = (15.5 * RES, 15.5 * RES)
    assert planner.turn_safe(costmap, here, 0.0, math.radians(15.0))
    assert not planner.turn_safe(costmap, here, 0.0, math.radians(45.0))
    # The headings swept, the bracketing ones included: -10 -> 10 deg sweeps -15 .. 15 (clear), 20 -> -20 deg
    # -30 .. 30 (not at +-30).
    assert planner.turn_safe(costmap, here, math.radians(-10.0), math.radians(10.0))
    assert not planner.turn_safe(costmap, here, math.radians(20.0), math.radians(-20.0))
    assert planner.turn_safe(costmap, (15.5 * RES, 12.5 * RES), 0.0, math.pi)  # ... here 6 cells away: all round
    assert not planner.turn_safe(costmap, (-1.0, 0.0), 0.0, 0.1)  # outside the grid
    disc = build_costmap(values, RES, 0.60, footprint_model="disc", footprint_margin_m=0.13)
    # The 0.43 m disc is the square's circumscribed radius: a turn is safe wherever the robot may stand.
    assert planner.turn_safe(disc, here, 0.0, math.pi)
    assert not planner.turn_safe(disc, (15.5 * RES, 16.5 * RES), 0.0, 0.0)


def test_a_robot_boxed_in_where_it_cannot_turn_steps_aside_keeping_its_heading():
    # Facing +x with a wall one step ahead and an obstacle 0.45 m to the left: no motion leaves (the wall),
    # no turn on the spot is safe (the obstacle), the goal is behind. One step to the right, keeping the
    # heading, the robot can turn all round; the path steps there, then turns and goes.
    values = np.zeros((41, 41), dtype=np.int16)
    values[:, 19:] = 100  # the wall: cells from x = 19 on
    values[23, 15] = 100  # 3 cells to the left of the robot's cell (15, 20)
    costmap = build_costmap(values, RES, 0.60, footprint_model="oriented", footprint_margin_m=0.075)
    planner = make_planner()
    start = (15.5 * RES, 20.5 * RES, 0.0)
    assert not planner.turn_safe(costmap, start[:2], 0.0, math.pi)
    result = planner.plan(costmap, start, (3.5 * RES, 20.5 * RES))
    assert result.status is PlanStatus.REACHED, result.reason
    assert "aside" in result.reason
    step = result.poses[1] - result.poses[0]
    assert step[2] == 0.0 and step[0] == pytest.approx(0.0, abs=1e-9) and -2 * RES - 1e-9 <= step[1] < 0.0
    assert planner.turn_safe(costmap, result.poses[1, :2], 0.0, math.pi)
    assert result.times_s[1] == pytest.approx(abs(step[1]) / planner.config.velocity_mps)
    # The disc model needs no step aside: a turn on the spot is safe wherever the robot may stand.
    disc = build_costmap(values, RES, 0.60, footprint_model="disc", footprint_margin_m=0.13)
    assert "aside" not in planner.plan(disc, (15.5 * RES, 18.5 * RES, 0.0), (3.5 * RES, 18.5 * RES)).reason


def test_a_kept_path_and_the_known_space_gate_check_the_square_at_each_pose_heading():
    from gaze_nav.core.planner import unseen_ahead, walkable_remainder

    # An obstacle cell 3 cells (0.45 m) beside a straight row of poses: the square along the row clears it, the
    # square turned 45 deg does not.
    values = np.zeros((31, 31), dtype=np.int16)
    values[18, 18] = 100
    costmap = build_costmap(values, RES, 0.60, footprint_model="oriented", footprint_margin_m=0.075)
    xy = np.array([[(10.5 + k) * RES, 15.5 * RES] for k in range(12)])
    along, turned = np.zeros(len(xy)), np.full(len(xy), math.pi / 4)
    assert walkable_remainder(xy, tuple(xy[0]), costmap, 0.65, yaws_rad=along) == 0
    assert walkable_remainder(xy, tuple(xy[0]), costmap, 0.65, yaws_rad=turned) is None
    assert walkable_remainder(xy, tuple(xy[0]), costmap, 0.65) == 0  # no headings: the lower envelope
    # The same cell never seen, the robot at the row's start: the gate's unseen space, per heading too.
    values[18, 18] = -1
    robot = tuple(xy[5])
    known = KnownSpace(robot, radius_m=1.0)
    gated = build_costmap(values, RES, 0.60, footprint_model="oriented", footprint_margin_m=0.075, known=known)
    ahead = xy[5:9]  # poses 0, 0.15, 0.30, 0.45 m ahead; the cell is 0.54-0.67 m from the robot's cell centre
    assert unseen_ahead(ahead, robot, gated, 0.5, np.zeros(4)) is None
    # At 45 deg the square first reaches it from the pose beside it (offset (0, 3) cells), at 30 deg from the
    # pose before (offset (1, 3)); without headings, any heading's square counts.
    assert unseen_ahead(ahead, robot, gated, 0.5, np.full(4, math.pi / 4)) == 3
    assert unseen_ahead(ahead, robot, gated, 0.5, np.full(4, math.pi / 6)) == 2
    assert unseen_ahead(ahead, robot, gated, 0.5) == 2


def test_the_exact_square_check_takes_the_robot_at_its_exact_pose_and_every_cell_whole():
    from gaze_nav.core.search import square_hits

    lethal = np.zeros(9 * 9, dtype=bool)
    lethal[4 * 9 + 7] = True  # cell (7, 4): x in [7, 8), y in [4, 5)
    # Half-side 2 cells, heading 0, centre at y = 4.5: the square reaches x = cx + 2; the cell starts at x = 7.
    assert not square_hits(lethal, 9, 9, 4.5, 4.5, 0.0, 2.0)
    assert not square_hits(lethal, 9, 9, 5.0, 4.5, 0.0, 2.0)  # touching its edge only
    assert square_hits(lethal, 9, 9, 5.01, 4.5, 0.0, 2.0)
    # Turned 45 deg the corner reaches 2.83 cells: from x = 4.5 it overlaps the cell.
    assert square_hits(lethal, 9, 9, 4.5, 4.5, math.pi / 4, 2.0)
    # Beside it: 2.5 cells to the cell's near side across the heading clear at 0 deg, not at 30 deg.
    assert not square_hits(lethal, 9, 9, 7.5, 1.5, 0.0, 2.0)
    assert square_hits(lethal, 9, 9, 7.5, 1.5, math.radians(30.0), 2.0)


def test_no_pose_of_a_planned_path_puts_the_exact_square_on_a_lethal_cell():
    from gaze_nav.core.search import square_hits

    rng = np.random.default_rng(7)
    planner = make_planner()
    for _ in range(6):
        values = np.where(rng.random((40, 40)) < 0.04, 100, 0).astype(np.int16)
        values[3:8, 3:8] = 0
        values[32:37, 32:37] = 0
        costmap = build_costmap(values, RES, 0.60, footprint_model="oriented", footprint_margin_m=0.075)
        result = planner.plan(costmap, (5.5 * RES, 5.5 * RES, 0.7), (34.5 * RES, 34.5 * RES))
        lethal = (values >= 65).ravel()
        for x, y, yaw in result.poses[1:]:
            assert not square_hits(lethal, 40, 40, x / RES, y / RES, yaw, 0.30 / RES)
