"""Core tests of the recovery gaze (no path: look at what blocks the way, or turn), no ROS.

The grid is 41 x 41 columns of 0.15 m centred on the robot (cell (20, 20) at the origin, x0 = y0 = -3 m),
5 layers of 0.30 m; the robot stands at the origin facing +x unless a test moves it. Known free cells
have h = 0.1 bit (H = 0.5 bit per column) and P = 0.2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_nav.core.gaze import EntropyGrid, entropy_grid_from_cells
from gaze_nav.core.kobian import HeadGeometry, gaze_angles
from gaze_nav.core.recovery import (
    Recovery,
    RecoveryConfig,
    blocking_cells,
    is_turn_in_place,
    recovery_action,
    unseen_voxels,
    views_cover,
    within_clamped_view,
    within_reach,
)
from gaze_nav.geometry import planar_transform, transform_points

N, RES = 41, 0.15
Z_CENTRES = np.array([0.2, 0.5, 0.8, 1.1, 1.4])
CONFIG = RecoveryConfig(spacing_m=0.5)


def index(x_m: float) -> int:
    """Column index of a coordinate [m] (the grid is centred on 0)."""
    return int(round(x_m / RES)) + N // 2


def grid(wall_x_m: float | None = None, wall_y_m: tuple[float, float] = (-3.0, 3.0),
         unknown: list[tuple[float, float]] | None = None, unknown_behind: bool = False) -> EntropyGrid:
    """Known free space, an occupied certain wall at ``wall_x_m`` spanning ``wall_y_m`` (layers 0-2 at
    P = 0.9), never-seen columns (h = 1 bit per layer) at ``unknown`` and, with ``unknown_behind``,
    everywhere at x < 0."""
    h = np.full((N, N, 5), 0.1)
    p = np.full((N, N, 5), 0.2)
    if wall_x_m is not None:
        ix = index(wall_x_m)
        rows = slice(index(wall_y_m[0]), index(wall_y_m[1]) + 1)
        p[rows, ix, :3] = 0.9
    for x, y in unknown or []:
        h[index(y), index(x)] = 1.0
        p[index(y), index(x)] = 0.5
    if unknown_behind:
        h[:, : N // 2] = 1.0
        p[:, : N // 2] = 0.5
    return EntropyGrid(h_bits=h, x0_m=-3.0, y0_m=-3.0, resolution_m=RES, z_centres_m=Z_CENTRES, probability=p)


def cell_xy(cell_point: tuple[float, float, float]) -> tuple[float, float]:
    return round(cell_point[0], 9), round(cell_point[1], 9)


def test_a_blocked_corridor_in_front_looks_at_the_wall_cell_on_the_line_to_the_goal() -> None:
    g = grid(wall_x_m=1.5, unknown=[(2.7, 0.0)])
    action = recovery_action(g, np.eye(4), (3.0, 0.0), np.zeros((0, 2)), RecoveryConfig(radius_m=2.0))
    assert action.kind == "look" and action.chosen == 0
    # the wall column on the robot -> goal line, its gaze height the middle of a constant column
    assert action.cells[0].column == (index(1.5), index(0.0))
    assert action.point_m == pytest.approx((1.5, 0.0, 0.8))
    assert action.cells[0].occupied and action.cells[0].reachable and not action.cells[0].looked
    # only wall columns: the unknown one at 2.7 m is beyond radius_m; the wall spans the rows within 2 m
    assert {c.column[0] for c in action.cells} == {index(1.5)}
    assert len(action.cells) == 2 * int(math.sqrt(2.0**2 - 1.5**2) / RES) + 1
    lateral_cells = [round(c.lateral_m / RES) for c in action.cells]  # ranked by the lateral bin first
    assert lateral_cells == [0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8]
    assert action.cells[1].point_m[1] < 0.0 < action.cells[2].point_m[1]  # ties: the lower row first
    # with a longer reach the never-seen column on the line ranks first: same lateral bin, more uncertain
    action = recovery_action(g, np.eye(4), (3.0, 0.0), np.zeros((0, 2)), RecoveryConfig(radius_m=3.0))
    assert action.kind == "look" and action.point_m == pytest.approx((2.7, 0.0, 0.8))
    assert action.cells[0].column_bits == pytest.approx(5.0) and not action.cells[0].occupied


def test_cells_beyond_the_goal_behind_the_robot_or_known_and_free_do_not_block() -> None:
    g = grid(unknown=[(-1.0, 0.0), (2.1, 0.0), (1.05, 0.3), (2.4, 0.0)])
    cells = blocking_cells(g, (0.0, 0.0), (2.1, 0.0), CONFIG)
    # (-1.0, 0) is behind, (2.4, 0) beyond the goal (along > 2.1 + 0.075); free known space never blocks
    assert [cell_xy(c.point_m) for c in cells] == [(2.1, 0.0), (1.05, 0.3)]
    assert blocking_cells(g, (0.0, 0.0), (0.0, 0.0), CONFIG) == []
    # without probabilities only uncertainty blocks: the wall is invisible
    plain = EntropyGrid(h_bits=g.h_bits, x0_m=-3.0, y0_m=-3.0, resolution_m=RES, z_centres_m=Z_CENTRES)
    walled = grid(wall_x_m=1.5)
    assert len(blocking_cells(walled, (0.0, 0.0), (3.0, 0.0), CONFIG)) > 0
    assert blocking_cells(EntropyGrid(h_bits=walled.h_bits, x0_m=-3.0, y0_m=-3.0, resolution_m=RES,
                                      z_centres_m=Z_CENTRES), (0.0, 0.0), (3.0, 0.0), CONFIG) == []
    assert len(blocking_cells(plain, (0.0, 0.0), (2.1, 0.0), CONFIG)) == 2


def test_the_gaze_sweeps_the_wall_skipping_the_cells_already_looked_at() -> None:
    g = grid(wall_x_m=1.5)
    odom_from_grid = planar_transform(1.0, 2.0, math.pi / 2)  # memory in odom: any frame mix-up shows
    recovery = Recovery(CONFIG)
    looked, points = [], []
    goal_odom = transform_points(odom_from_grid, np.array([[3.0, 0.0, 0.0]]))[0, :2]
    for _ in range(5):
        action = recovery.decide(g, np.eye(4), goal_odom, odom_from_grid)
        assert action.kind == "look"
        looked.append(cell_xy(action.point_m))
        points.append(action.point_m)
    # spacing 0.5 m: the next fresh cells are 0.6 m apart along the wall, the nearer side (lower row) first
    assert looked == [(1.5, 0.0), (1.5, -0.6), (1.5, 0.6), (1.5, -1.2), (1.5, 1.2)]
    # remembered in odom with their heights (the wall columns' middle, 0.8 m)
    assert [p[2] for p in points] == pytest.approx([0.8] * 5)
    np.testing.assert_allclose(recovery.looked_odom_m, transform_points(odom_from_grid, np.array(points)), atol=1e-9)
    action = recovery.decide(g, np.eye(4), goal_odom, odom_from_grid)
    assert sum(c.looked for c in action.cells) == 23  # |y| <= 1.65: within 0.5 m of a looked-at point
    assert cell_xy(action.point_m) == (1.5, -1.8)


def test_a_goal_behind_the_robot_asks_for_a_turn_towards_it() -> None:
    g = grid(unknown_behind=True)
    action = recovery_action(g, np.eye(4), (-2.4, 0.0), np.zeros((0, 2)), CONFIG)
    assert action.kind == "turn" and action.point_m is None and action.chosen == 0
    assert not any(c.reachable for c in action.cells) and len(action.cells) > 0
    # first the unseen cells near the robot (0.43 .. 1.0 m: what the planner will not walk on), on the line
    assert action.cells[0].column == (index(-0.45), index(0.0)) and action.cells[0].unseen_near
    assert [c.unseen_near for c in action.cells].index(False) == sum(c.unseen_near for c in action.cells)
    # then the others, on the line the nearest first
    assert action.cells[sum(c.unseen_near for c in action.cells)].column == (index(-0.15), index(0.0))
    assert abs(math.remainder(action.yaw_rad - math.pi, 2 * math.pi)) < 1e-9  # the goal's bearing
    # a robot turned and moved: the bearing is from its position, in the grid frame
    robot = planar_transform(0.45, -0.3, 0.2)
    action = recovery_action(g, robot, (-2.4, -0.3), np.zeros((0, 2)), CONFIG)
    assert action.kind == "turn" and action.cells[0].column == (index(-0.15), index(-0.3))
    assert abs(math.remainder(action.yaw_rad - math.pi, 2 * math.pi)) < 1e-9
    # facing sideways, cells far to the side are within reach, but the best-ranked (on the line to the goal,
    # behind) is not: turn to it
    action = recovery_action(g, planar_transform(0.0, 0.0, math.radians(80.0)), (-2.4, 0.0), np.zeros((0, 2)),
                             CONFIG)
    assert any(c.reachable for c in action.cells)
    assert action.kind == "turn" and action.chosen == 0
    assert abs(math.remainder(action.yaw_rad - math.pi, 2 * math.pi)) < 1e-9
    # after the turn the same cells are within the neck's reach: look at the best-ranked, the nearest unseen
    # one on the line (the nearer ones, within the robot's own reach and only by pitch out of the neck's,
    # rank after the unseen near cells)
    action = recovery_action(g, planar_transform(0.0, 0.0, math.pi), (-2.4, 0.0), np.zeros((0, 2)), CONFIG)
    assert action.kind == "look" and action.cells[action.chosen].reachable
    assert action.cells[action.chosen].column == (index(-0.45), index(0.0)) and action.chosen == 0


def test_nothing_left_to_look_at_gazes_at_the_goal_or_turns_to_it() -> None:
    g = grid()  # all known and free: nothing blocks (the planner failed for another reason)
    action = recovery_action(g, np.eye(4), (2.0, 1.0), np.zeros((0, 2)), CONFIG)
    assert (action.kind, action.point_m, action.cells) == ("goal", (2.0, 1.0, 0.5), ())
    action = recovery_action(g, np.eye(4), (-2.0, 1.0), np.zeros((0, 2)), CONFIG)
    assert action.kind == "turn" and action.yaw_rad == pytest.approx(math.atan2(1.0, -2.0))
    # a blocking cell out of reach only by pitch (at the robot's feet): turning cannot help, the goal
    action = recovery_action(grid(unknown=[(0.3, 0.0)]), np.eye(4), (2.0, 0.0), np.zeros((0, 2)), CONFIG)
    assert action.kind == "goal" and len(action.cells) == 1 and not action.cells[0].reachable
    # every blocking cell looked at: the goal
    g = grid(unknown=[(1.5, 0.0)])
    action = recovery_action(g, np.eye(4), (3.0, 0.0), np.array([[1.5, 0.1]]), CONFIG)
    assert action.kind == "goal" and action.cells[0].looked


def test_an_unseen_cell_near_the_robot_below_the_neck_pitch_is_looked_at_with_the_pitch_clamped() -> None:
    def low_unseen(x_m: float) -> EntropyGrid:
        """Known free space but the column at (x_m, 0) never seen in its two lowest layers."""
        free = grid()
        h, p = free.h_bits.copy(), free.probability.copy()
        h[index(0.0), index(x_m), :2] = 1.0
        p[index(0.0), index(x_m), :2] = 0.5
        return EntropyGrid(h_bits=h, x0_m=-3.0, y0_m=-3.0, resolution_m=RES, z_centres_m=Z_CENTRES, probability=p)

    # the column 0.6 m ahead: Fig. 5 height 0.35 m (the two layers' middle), 58.9 deg of pitch to look at
    g = low_unseen(0.6)
    head = HeadGeometry()
    assert not within_reach(head, (0.6, 0.0, 0.35))
    assert within_clamped_view(head, (0.6, 0.0, 0.35), math.radians(20.0))
    assert not within_clamped_view(head, (0.6, 0.0, 0.35), math.radians(5.0))  # 8.9 deg beyond the limit
    assert not within_clamped_view(head, (2.0, 0.0, 0.5), math.radians(20.0))  # within reach: not "clamped"
    action = recovery_action(g, np.eye(4), (3.0, 0.0), np.zeros((0, 2)), CONFIG)
    assert action.kind == "look" and action.chosen == 0 and action.point_m == pytest.approx((0.6, 0.0, 0.35))
    assert action.cells[0].unseen_near and not action.cells[0].reachable
    assert "pitch at its limit" in action.reason
    # without the margin it is passed over like a cell at the feet: nothing else blocks, the goal
    action = recovery_action(g, np.eye(4), (3.0, 0.0), np.zeros((0, 2)), RecoveryConfig(pitch_margin_rad=0.0))
    assert action.kind == "goal"
    # beyond known_radius_m the same column is only uncertain (2.3 bits): within reach there, looked at
    cells = blocking_cells(low_unseen(1.2), (0.0, 0.0), (3.0, 0.0), CONFIG)
    assert len(cells) == 1 and not cells[0].unseen_near and cells[0].column_bits == pytest.approx(2.3)


def test_reach_follows_the_neck_limits_from_the_base_pose() -> None:
    head = HeadGeometry()
    assert within_reach(head, (2.0, 0.0, 0.5))
    assert within_reach(head, (1.5, 2.4, 0.8)) and not within_reach(head, (1.5, 2.7, 0.8))  # yaw 57 / 60.3 deg
    assert not within_reach(head, (0.3, 0.0, 0.0))  # pitch beyond +50 deg (at the feet)
    assert not within_reach(head, (-2.0, 0.0, 0.5)) and not within_reach(head, (0.0, 0.0, 0.5))
    g = grid(wall_x_m=1.5)
    cells = recovery_action(g, np.eye(4), (3.0, 0.0), np.zeros((0, 2)), RecoveryConfig(radius_m=5.0)).cells
    reach = {cell_xy(c.point_m): c.reachable for c in cells}
    assert reach[(1.5, 2.4)] and reach[(1.5, -2.4)] and not reach[(1.5, 2.7)] and not reach[(1.5, -2.7)]


def test_bounded_tries_then_unreachable_and_a_reset_starts_over() -> None:
    recovery = Recovery(RecoveryConfig(max_tries=3))
    assert [recovery.record_empty() for _ in range(5)] == [True, True, True, False, False]
    assert recovery.exhausted and recovery.tries == 5
    recovery.looked_odom_m.append((1.0, 2.0, 0.5))
    recovery.reset()
    assert recovery.snapshot() == (0, ()) and not recovery.exhausted
    assert Recovery(RecoveryConfig(max_tries=0)).record_empty() is False


def test_turn_in_place_paths() -> None:
    assert is_turn_in_place(np.array([[1.0, 2.0], [1.0, 2.0], [1.0005, 2.0]]))
    assert not is_turn_in_place(np.array([[1.0, 2.0]]))  # one pose: at the goal
    assert not is_turn_in_place(np.array([[1.0, 2.0], [1.15, 2.0]]))
    assert not is_turn_in_place(np.zeros((0, 2)))


def test_config_checks_and_probability_from_cells() -> None:
    for bad in ({"max_tries": -1}, {"radius_m": 0.0}, {"spacing_m": -0.1}, {"occupied_p": 0.0}):
        with pytest.raises(ValueError):
            RecoveryConfig(**bad)
    x = np.array([0.0, 0.15, 0.0])
    y = np.array([0.0, 0.0, 0.15])
    z = np.full(3, 0.2)
    g = entropy_grid_from_cells(x, y, z, np.array([0.1, 0.2, 0.3]), probability=np.array([0.9, 0.1, 0.2]))
    np.testing.assert_allclose(g.probability[..., 0], [[0.9, 0.1], [0.2, 0.5]])  # missing: the prior
    assert entropy_grid_from_cells(x, y, z, np.array([0.1, 0.2, 0.3])).probability is None
    with pytest.raises(ValueError, match="probability"):
        entropy_grid_from_cells(x, y, z, np.zeros(3), probability=np.array([0.9, 1.5, 0.2]))
    with pytest.raises(ValueError, match="same length"):
        entropy_grid_from_cells(x, y, z, np.zeros(3), probability=np.zeros(2))


def test_observe_names_each_iteration_and_status_follows_the_episode() -> None:
    recovery = Recovery(RecoveryConfig(max_tries=2))
    empty, turn, walk = np.zeros((0, 2)), np.array([[1.0, 2.0], [1.0, 2.0]]), np.array([[1.0, 2.0], [1.15, 2.0]])
    assert recovery.observe(None) == "idle" and recovery.observe(walk) == "idle" and recovery.observe(turn) == "idle"
    assert recovery.status() == ("ok", "ok")
    assert recovery.observe(empty) == "try" and recovery.status() == ("warn", "no path: recovery try 1 of 2")
    assert recovery.observe(turn) == "turning" and recovery.tries == 1  # a turn in place is no try
    assert [recovery.observe(empty) for _ in range(2)] == ["try", "unreachable"]
    assert recovery.status() == ("error", "goal unreachable: no path for 3 iterations, 2 recovery tries made")
    assert recovery.observe(turn) == "turning" and recovery.exhausted
    assert recovery.observe(walk) == "recovered" and recovery.snapshot() == (0, ())
    assert recovery.status() == ("ok", "ok")
    # a turn in place that faces a path the planner holds: looks while it turns, no episode, no try
    assert recovery.observe(turn, held=True) == "turning" and recovery.tries == 0
    assert recovery.observe(walk) == "idle"


def test_with_a_held_path_the_unseen_cells_its_footprint_touches_rank_first_in_the_order_it_reaches_them() -> None:
    # never-seen columns 0.6 m ahead, 0.6 m to the left and 0.9 m ahead; the goal 3 m to the left (+y)
    g = grid(unknown=[(0.6, 0.0), (0.0, 0.6), (0.9, 0.0)])
    goal = (0.0, 3.0)
    plain = blocking_cells(g, (0.0, 0.0), goal, CONFIG)
    # without a path: the unseen near cell on the robot -> goal line; the others are not between the two
    assert [cell_xy(c.point_m) for c in plain] == [(0.0, 0.6)] and plain[0].unseen_near
    # the planner holds a path that first goes ahead (+x), then turns left
    held = np.array([[0.0, 0.0], [0.15, 0.0], [0.3, 0.0], [0.45, 0.0], [0.6, 0.15], [0.6, 0.3], [0.6, 3.0]])
    cells = blocking_cells(g, (0.0, 0.0), goal, CONFIG, held)
    # the two cells within its footprint's reach (0.43 m + half a cell diagonal) are unseen near, in path order;
    # the one to the left is 0.6 m from the path: only uncertain (5 bits), after them
    assert [cell_xy(c.point_m) for c in cells] == [(0.6, 0.0), (0.9, 0.0), (0.0, 0.6)]
    assert [c.unseen_near for c in cells] == [True, True, False]
    # distances from the path: to the middle of its diagonal step, and to that step's end (0.6, 0.15)
    assert cells[0].lateral_m == pytest.approx(0.15 / math.sqrt(2.0))
    assert cells[1].lateral_m == pytest.approx(math.hypot(0.3, 0.15))
    # what the gate needs seen: the 5 layers of each of the two columns; the look holding the most of them
    voxels, owners = unseen_voxels(g, cells, CONFIG.known_free_p)
    np.testing.assert_allclose(voxels, [[x, 0.0, z] for x in (0.6, 0.9) for z in Z_CENTRES], atol=1e-9)
    assert owners == [0] * 5 + [1] * 5
    counts = views_cover(CONFIG, np.eye(4), [gaze_angles(CONFIG.head, v) for v in voxels], voxels)
    assert counts.tolist() == [5, 5, 5, 3, 2, 5, 6, 5, 4, 3]
    action = recovery_action(g, np.eye(4), goal, np.zeros((0, 2)), CONFIG, held)
    assert action.kind == "look" and action.point_m == pytest.approx((0.9, 0.0, 0.5))
    assert action.reason == "6 of 10 cells the gate needs seen in view"
    # the same decision through the episode object, the path given in the grid frame
    assert Recovery(CONFIG).decide(g, np.eye(4), goal, np.eye(4), held).point_m == pytest.approx((0.9, 0.0, 0.5))
    # looked at before: the next look is the best fresh one (more than spacing / 2 lower or higher, or away)
    again = recovery_action(g, np.eye(4), goal, np.array([[0.9, 0.0, 0.5]]), CONFIG, held)
    assert again.point_m == pytest.approx((0.6, 0.0, 0.2)) and again.reason.startswith("5 of 10")
    # without it, the unseen cell on the line to the goal, 90 deg to the left, beyond the neck: a turn
    plain_action = Recovery(CONFIG).decide(g, np.eye(4), goal, np.eye(4))
    assert plain_action.kind == "turn" and plain_action.yaw_rad == pytest.approx(math.pi / 2)


def test_views_cover_counts_the_cells_inside_the_left_cameras_frustum() -> None:
    config = RecoveryConfig(max_range_m=3.5)  # 60 x 46.8 deg; the left camera 8 cm ahead of the neck, level
    eye = np.array([0.08, 0.0325, 1.25])
    inside = [eye + [2.0, 0.0, 0.0], eye + [2.0, 2.0 * math.tan(math.radians(25.0)), 0.0],
              eye + [2.0, 0.0, -2.0 * math.tan(math.radians(20.0))]]
    outside = [eye + [2.0, 2.0 * math.tan(math.radians(35.0)), 0.0],  # beyond 30 deg, 23.4 deg, max range; behind
               eye + [2.0, 0.0, 2.0 * math.tan(math.radians(27.0))], eye + [3.6, 0.0, 0.0], eye + [-1.0, 0.0, 0.0]]
    voxels = np.array(inside + outside)
    ahead = gaze_angles(config.head, eye + [2.0, 0.0, 0.0])
    assert ahead == pytest.approx((0.0, 0.0), abs=1e-12)
    assert views_cover(config, np.eye(4), [ahead], voxels).tolist() == [3]
    # the same scene with the robot turned 90 deg left and the points turned with it; no angles: nothing
    turned = planar_transform(0.0, 0.0, math.pi / 2.0)
    assert views_cover(config, turned, [ahead, None], transform_points(turned, voxels)).tolist() == [3, 0]
    # looking straight back is beyond the neck's yaw: clamped to 60 deg, the point ahead is out of view
    back = gaze_angles(config.head, np.array([-2.0, 0.0, 1.25]))
    assert abs(back[0]) > math.radians(60.0) and views_cover(config, np.eye(4), [back], voxels[:1]).tolist() == [0]


def test_a_column_looked_at_is_fresh_again_at_another_height() -> None:
    # the column 1.2 m ahead never seen in its top layer only (the rest known free): Fig. 5 height 1.4 m
    free = grid()
    h, p = free.h_bits.copy(), free.probability.copy()
    h[index(0.0), index(1.2), 4], p[index(0.0), index(1.2), 4] = 1.0, 0.5
    g = EntropyGrid(h_bits=h, x0_m=-3.0, y0_m=-3.0, resolution_m=RES, z_centres_m=Z_CENTRES, probability=p)
    config = RecoveryConfig(spacing_m=0.5, uncertainty_threshold_bits=1.0)
    # looked at before at 0.8 m (it was never seen at all then): 0.6 m lower, more than spacing / 2, so fresh
    action = recovery_action(g, np.eye(4), (3.0, 0.0), np.array([[1.2, 0.0, 0.8]]), config)
    assert action.kind == "look" and action.point_m == pytest.approx((1.2, 0.0, 1.4))
    # looked at before at 1.2 m (0.2 m lower): the same look, passed over; horizontal memory alone: as before
    assert recovery_action(g, np.eye(4), (3.0, 0.0), np.array([[1.2, 0.0, 1.2]]), config).kind == "goal"
    assert recovery_action(g, np.eye(4), (3.0, 0.0), np.array([[1.2, 0.0]]), config).kind == "goal"
