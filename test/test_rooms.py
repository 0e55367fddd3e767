"""Generated rooms: reproducible, solvable on the ground truth, saved as scenario YAML; tables render and
block; the ground-truth shortest route."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_nav.sim.rooms import (
    CIRCUMSCRIBED_RADIUS_M,
    GOAL_WALL_MARGIN_M,
    INSCRIBED_RADIUS_M,
    clearance_m,
    generate_room,
    ground_truth_route,
    room_acceptable,
    stool_visible,
)
from gaze_nav.sim.scenario import (
    TABLE_LEG_SIZE_M,
    TABLE_TOP_THICKNESS_M,
    Scenario,
    ScenarioError,
    load_scenario,
    parse_scenario,
    save_scenario,
)
from gaze_nav.sim.scene import Scene


def _room(obstacles: list[dict], goal: tuple[float, float] = (3.0, 0.0), size: float = 8.0) -> Scenario:
    return parse_scenario({"name": "t", "room": {"size_m": [size, size]}, "robot": {"x": 0.0, "y": 0.0},
                           "goal": {"x": goal[0], "y": goal[1]}, "obstacles": obstacles})


@pytest.fixture(scope="module")
def rooms() -> dict[int, Scenario]:
    return {seed: generate_room(seed) for seed in range(50)}


def test_the_same_seed_gives_the_same_room_and_different_seeds_differ(rooms) -> None:
    assert generate_room(7) == rooms[7]
    assert generate_room(0) == rooms[0]
    assert len({repr(room) for room in rooms.values()}) == 50
    assert rooms[3].name == "room_3"


def test_every_room_of_seeds_0_to_49_keeps_the_rules_and_is_solvable(rooms) -> None:
    for seed, room in rooms.items():
        route = ground_truth_route(room)
        assert route.solvable and route.start_free, seed
        assert room_acceptable(room, route), seed
        assert room.robot_start == (0.0, 0.0, 0.0)
        distance = math.hypot(*room.goal)
        assert 3.0 <= distance <= 4.0, (seed, distance)
        assert room.inside_room(*room.goal, margin_m=GOAL_WALL_MARGIN_M), seed
        assert 4 <= len(room.obstacles) <= 12, seed
        assert room.room_size_m[0] == room.room_size_m[1] and 7.0 <= room.room_size_m[0] <= 9.0
        assert route.nearest_obstacle_to_segment_m < 0.6, seed
        # the route: at least the straight distance less the goal tolerance, ends within it, keeps clear
        assert route.length_m >= distance - 0.3 - 1e-9, seed
        assert route.length_any_heading_m >= route.length_m - 1e-6, seed
        assert math.hypot(*(route.waypoints[-1] - np.asarray(room.goal))) <= 0.3 + 1e-9
        assert np.allclose(route.waypoints[0], (0.0, 0.0))
        assert route.time_s == pytest.approx(route.length_m / 0.15)
        assert not Scene.from_scenario(room).footprint_overlaps(0.0, 0.0, 0.0)


def test_rooms_are_interesting_and_draw_every_type(rooms) -> None:
    routes = [ground_truth_route(room) for room in rooms.values()]
    # every room's straight line passes an obstacle within 0.6 m; most are blocked for the robot
    assert sum(r.straight_line_blocked for r in routes) >= 40
    kinds = {ob.type for room in rooms.values() for ob in room.obstacles}
    assert kinds == {"box", "chair", "cylinder", "table"}
    stools = [(room, i) for room in rooms.values() for i, ob in enumerate(room.obstacles)
              if ob.type == "cylinder" and ob.size_m[2] <= 0.35]
    assert len(stools) >= 20
    for room, index in stools[:10]:  # low stools: the head's initial view does not see them
        assert not stool_visible(room, index)


def test_a_stool_in_front_of_the_robot_is_seen_only_far_enough_away() -> None:
    stool = {"type": "cylinder", "radius": 0.18, "height": 0.3}
    near = _room([{**stool, "center": [1.5, 0.0]}])
    far = _room([{**stool, "center": [3.0, 0.0]}])
    assert not stool_visible(near, 0)  # below the lowest pixel row (the top is seen from ≈ 2.2 m)
    assert stool_visible(far, 0)


def test_save_and_load_round_trip(tmp_path, rooms) -> None:
    for seed in (0, 1, 17, 45):
        path = save_scenario(rooms[seed], tmp_path / f"room_{seed}.yaml", comment=f"room {seed}\nsecond line")
        assert load_scenario(path) == rooms[seed]
        assert path.read_text().startswith(f"# room {seed}\n# second line\n")
    table = _room([{"type": "table", "position": [1.5, 0.5], "size": [1.2, 0.7], "height": 0.72, "yaw_deg": 30,
                    "albedo": 0.4},
                   {"type": "box", "center": [2.0, -1.0, 0.2], "size": [0.4, 0.4, 0.4], "yaw_deg": 12.5},
                   {"type": "chair", "position": [-1.0, 1.0], "yaw_deg": -90},
                   {"type": "cylinder", "center": [0.0, 2.0], "radius": 0.2, "height": 1.0}])
    assert load_scenario(save_scenario(table, tmp_path / "t.yaml")) == table
    # the room centre is written when it is not the origin
    moved = Scenario("m", (7.0, 7.5), 2.4, (0.0, 0.0, math.radians(90.0)), (1.0, 1.0), (), (0.5, -0.25))
    assert load_scenario(save_scenario(moved, tmp_path / "m.yaml")) == moved


def test_a_table_is_a_top_on_four_thin_legs() -> None:
    room = _room([{"type": "table", "position": [2.0, 0.0], "size": [1.2, 0.8], "height": 0.72}])
    table = room.obstacles[0]
    assert table.center_m == (2.0, 0.0, 0.36) and table.size_m == (1.2, 0.8, 0.72)
    parts = table.boxes()
    assert len(parts) == 5
    legs, top = parts[:4], parts[4]
    assert np.allclose(top[0], (2.0, 0.0, 0.72 - TABLE_TOP_THICKNESS_M / 2)) and np.allclose(top[1], (1.2, 0.8, 0.04))
    for centre, size, _ in legs:
        assert np.allclose(size, (TABLE_LEG_SIZE_M, TABLE_LEG_SIZE_M, 0.72 - TABLE_TOP_THICKNESS_M))
        assert abs(abs(centre[0] - 2.0) - (1.2 - TABLE_LEG_SIZE_M) / 2) < 1e-12
        assert abs(abs(centre[1]) - (0.8 - TABLE_LEG_SIZE_M) / 2) < 1e-12
    with pytest.raises(ScenarioError, match=r"obstacles\[0\]"):
        _room([{"type": "table", "position": [2.0, 0.0], "size": [0.08, 0.8], "height": 0.72}])
    with pytest.raises(ScenarioError, match=r"obstacles\[0\].height: missing"):
        _room([{"type": "table", "position": [2.0, 0.0], "size": [1.0, 0.8]}])


def test_a_table_renders_and_its_footprint_blocks_the_robot() -> None:
    room = _room([{"type": "table", "position": [2.0, 0.0], "size": [1.2, 0.8], "height": 0.72}])
    scene = Scene.from_scenario(room)
    # a ray straight down onto the middle of the top hits its upper face at 0.72 m
    hits = scene.cast(np.array([2.0, 0.1, 2.0]), np.array([[0.0, 0.0, -1.0]]))
    assert hits.obstacle[0] == 0 and hits.points[0, 2] == pytest.approx(0.72)
    # a horizontal ray at 0.3 m between the legs passes under the top; one at a leg's height hits the leg
    under = scene.cast(np.array([0.0, 0.0, 0.3]), np.array([[1.0, 0.0, 0.0]]))
    assert under.obstacle[0] == -1 and under.points[0, 0] == pytest.approx(4.0)  # the wall at x = 4
    leg_y = (0.8 - TABLE_LEG_SIZE_M) / 2
    leg = scene.cast(np.array([0.0, leg_y, 0.3]), np.array([[1.0, 0.0, 0.0]]))
    assert leg.obstacle[0] == 0 and leg.points[0, 0] == pytest.approx(2.0 - 0.6)
    # the robot (1.4 m tall) cannot pass under it: the whole top is its footprint
    assert scene.footprint_overlaps(2.0, 0.0, 0.0)
    assert scene.footprint_overlaps(2.0 - 0.6 - 0.29, 0.0, 0.0)
    assert not scene.footprint_overlaps(2.0 - 0.6 - 0.31, 0.0, 0.0)
    # ... and the ground truth routes around it
    route = ground_truth_route(_room([{"type": "table", "position": [1.5, 0.0], "size": [1.2, 0.8],
                                       "height": 0.72}]))
    assert route.solvable and route.straight_line_blocked
    assert route.length_m > 3.0 - 0.3 + 0.05


def test_ground_truth_route_of_an_open_room_is_the_straight_line() -> None:
    route = ground_truth_route(_room([]))
    assert route.solvable and not route.straight_line_blocked
    assert route.nearest_obstacle_to_segment_m == math.inf
    # from the start to the first cell within the 0.3 m tolerance: 2.7 m up to the 5 cm grid
    assert route.length_m == pytest.approx(2.7, abs=0.06)
    assert route.time_s == pytest.approx(route.length_m / 0.15)
    assert len(route.waypoints) <= 3


def test_ground_truth_route_detours_around_a_wall_of_boxes_and_narrow_gaps_follow_the_models() -> None:
    # a wall across the room at x = 1.5 with a gap of width w at y = 2: the route goes through the gap
    def wall(gap: float) -> list[dict]:  # from the wall at y = -4 to 2 - gap/2, and from 2 + gap/2 to y = 4
        return [{"type": "box", "center": [1.5, -1.0 - gap / 4, 0.5], "size": [0.2, 6.0 - gap / 2, 1.0]},
                {"type": "box", "center": [1.5, 3.0 + gap / 4, 0.5], "size": [0.2, 2.0 - gap / 2, 1.0]}]

    # gap 0.7 m at y in [1.65, 2.35]: wider than the inscribed disc (0.6) but not the circumscribed (0.85)
    narrow = ground_truth_route(_room(wall(0.7)))
    assert math.isfinite(narrow.length_m) and not narrow.solvable
    assert narrow.length_m > 2 * math.hypot(1.5, 1.95) - 0.3 - 0.1  # through the gap
    wide = ground_truth_route(_room(wall(1.0)))
    assert wide.solvable and wide.length_any_heading_m >= wide.length_m
    # every waypoint and every segment keeps the inscribed clearance
    for a, b in zip(wide.waypoints[:-1], wide.waypoints[1:], strict=True):
        points = a + np.linspace(0.0, 1.0, 50)[:, None] * (b - a)
        assert np.all(clearance_m(_room(wall(1.0)), points) > INSCRIBED_RADIUS_M)
    assert CIRCUMSCRIBED_RADIUS_M == pytest.approx(0.3 * math.sqrt(2.0))


def test_obstacles_above_the_robot_do_not_count() -> None:
    high = _room([{"type": "box", "center": [1.5, 0.0, 2.0], "size": [1.0, 6.0, 0.2]}])
    assert clearance_m(high, np.array([[1.5, 0.0]]), walls=False)[0] == math.inf
    assert ground_truth_route(high).straight_line_blocked is False


def test_generate_room_rejects_a_negative_seed() -> None:
    with pytest.raises(ValueError, match="seed"):
        generate_room(-1)
