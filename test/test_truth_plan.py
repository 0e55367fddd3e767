"""The planner on a room's ground truth (gaze_nav.tools.truth_plan): the perfect map and the plan on it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_nav.ros.params import node_values
from gaze_nav.sim.rooms import ground_truth_route
from gaze_nav.sim.scenario import parse_scenario
from gaze_nav.tools.lockstep import default_config_path
from gaze_nav.tools.truth_plan import plan_on_truth, truth_values

RES = 0.15


def room(goal=(1.2, 0.0), obstacles=()):
    return parse_scenario({"name": "t", "room": {"size_m": [6.0, 6.0]}, "robot": {"x": 0.0, "y": 0.0},
                           "goal": {"x": goal[0], "y": goal[1]}, "obstacles": list(obstacles)})


def test_the_perfect_map_holds_the_walls_and_the_obstacles_on_the_odom_lattice():
    # a 0.6 m box centred at (1.5, 0): cells centred at multiples of 0.15 m within half a cell of it
    values, odom_from_corner = truth_values(
        room(obstacles=[{"type": "box", "center": [1.5, 0.0, 0.25], "size": [0.6, 0.6, 0.5]}]), RES)
    corner = odom_from_corner[:2, 3]
    centre = (corner + RES / 2) / RES
    np.testing.assert_allclose(centre, np.round(centre), atol=1e-9)  # cell centres on the lattice
    ix, iy = np.meshgrid(np.arange(values.shape[1]), np.arange(values.shape[0]))
    x, y = corner[0] + (ix + 0.5) * RES, corner[1] + (iy + 0.5) * RES
    in_box = (np.abs(x - 1.5) <= 0.3 + RES / 2 + 1e-9) & (np.abs(y) <= 0.3 + RES / 2 + 1e-9)
    in_room = (np.abs(x) < 3.0 - RES / 2 - 1e-9) & (np.abs(y) < 3.0 - RES / 2 - 1e-9)
    np.testing.assert_array_equal(values == 100, in_box | ~in_room)
    assert set(np.unique(values)) == {0, 100}


def test_in_an_open_room_the_planner_walks_straight_to_within_the_goal_tolerance():
    # the goal 1.2 m ahead: 6 steps of 0.15 m (0.3 m short of it) at 1 step/s: 0.9 m, 6 s, as the route
    values = node_values("planner_node", default_config_path())
    plan = plan_on_truth(room(), values)
    assert plan.status == "reached"
    assert plan.length_m == pytest.approx(0.9, abs=1e-9) and plan.time_s == pytest.approx(6.0, abs=1e-9)
    assert plan.as_dict() == {"status": "reached", "length_m": 0.9, "time_s": 6.0}


def test_an_obstacle_on_the_line_costs_the_planner_a_detour_no_shorter_than_the_route():
    scenario = room(goal=(2.4, 0.0), obstacles=[{"type": "box", "center": [1.2, 0.0, 0.25], "size": [0.6, 1.2, 0.5]}])
    route = ground_truth_route(scenario)
    plan = plan_on_truth(scenario, node_values("planner_node", default_config_path()))
    assert plan.status == "reached" and math.isfinite(plan.time_s)
    assert plan.length_m > 2.1 + 0.3  # not through the box
    assert plan.length_m >= route.length_m - 1e-9 and plan.time_s >= route.time_s - 1e-9


def test_a_goal_walled_off_has_no_truth_plan():
    wall = {"type": "box", "center": [1.5, 0.0, 0.5], "size": [0.3, 6.0, 1.0]}
    plan = plan_on_truth(room(goal=(2.5, 0.0), obstacles=[wall]), node_values("planner_node", default_config_path()))
    assert plan.status != "reached" and math.isnan(plan.time_s)
    assert plan.as_dict()["time_s"] is None


def test_the_run_overrides_reach_the_truth_plan():
    values = node_values("planner_node", default_config_path(), {"planner_node": {"velocity_mps": 0.3}})
    assert values["velocity_mps"] == 0.3 and values["footprint_m"] == 0.6  # the shared /** value
    assert plan_on_truth(room(), values).time_s == pytest.approx(3.0, abs=1e-9)
