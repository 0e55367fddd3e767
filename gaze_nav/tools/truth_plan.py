"""The planner on a room's ground truth: the path planner_node would take if every cell were seen.

A walking run's time to the goal is compared with the ground-truth shortest route
(:func:`gaze_nav.sim.rooms.ground_truth_route`: any-angle, hugging obstacles at the footprint's inscribed
radius). Part of the difference is the planner's own: its lattice (``step_m`` steps, ``max_turn_deg`` per
step, headings every ``turn_step_deg``), its footprint (the square at each step's heading, half-side
``footprint_m / 2 + footprint_margin_m``) and its inflation cost keep it longer than that route even on a
perfect map. This module measures that part, so the rest can be put down to perception: the stops to look,
the detours around space not yet seen.

The perfect map: the room on the odom lattice (cell centres at multiples of the planner's ``step_m``, the
occupancy store's lattice), a cell occupied (100) when the ground truth's clearance
(:func:`gaze_nav.sim.rooms.clearance_m`: obstacles on the floor and the walls) at its centre is at most half
a cell, else seen free (0). planner_node's costmap (its ``footprint_model``, ``footprint_margin_m`` and
inflation) and planner (``known_radius_m`` off: everything is seen) plan from the robot's start to the
goal; the path's duration is its last pose's time (turns in place timed at ``turn_rate_dps``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class TruthPlan:
    """The planner's path on a perfect map: its status, length [m] and duration [s] (NaN unless it reaches the
    goal)."""

    status: str
    length_m: float
    time_s: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (lengths to mm, times to 0.01 s; NaN as None)."""
        def num(value: float, digits: int) -> float | None:
            return round(float(value), digits) if math.isfinite(value) else None

        return {"status": self.status, "length_m": num(self.length_m, 3), "time_s": num(self.time_s, 2)}


def truth_values(scenario: Any, resolution_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The perfect map of ``scenario`` (module docstring): ``(values (height, width) int8, odom_from_corner
    (4, 4))``, one cell beyond the walls on every side."""
    from gaze_nav.sim.rooms import clearance_m

    half = np.asarray(scenario.room_size_m, dtype=float) / 2.0 + resolution_m
    centre = np.asarray(scenario.room_center_m, dtype=float)
    low = np.floor((centre - half) / resolution_m).astype(int)
    high = np.ceil((centre + half) / resolution_m).astype(int)
    gx, gy = np.meshgrid(np.arange(low[0], high[0] + 1), np.arange(low[1], high[1] + 1))
    points = np.stack([gx.ravel(), gy.ravel()], axis=1) * resolution_m
    clearance = clearance_m(scenario, points).reshape(gx.shape)
    values = np.where(clearance <= resolution_m / 2.0, 100, 0).astype(np.int8)
    odom_from_corner = np.eye(4)
    odom_from_corner[:2, 3] = (low - 0.5) * resolution_m
    return values, odom_from_corner


def plan_on_truth(scenario: Any, values: Mapping[str, Any]) -> TruthPlan:
    """planner_node's plan from ``scenario``'s start to its goal on the perfect map, with the planner
    parameter ``values`` (:func:`gaze_nav.ros.params.node_values`; its ``known_radius_m`` is ignored: everything
    is seen)."""
    from gaze_nav.conversions.occupancy_grid import GridInfo
    from gaze_nav.core.planner import Planner, PlanStatus
    from gaze_nav.core.search import warm_up
    from gaze_nav.nodes.planner_support import plan_costmap, planner_config_from

    warm_up()  # the kernel's JIT (or its cache load) outside the plan's CPU budget, as planner_node does
    values = {**values, "known_radius_m": 0.0}
    resolution = float(values["step_m"])
    grid, odom_from_corner = truth_values(scenario, resolution)
    info = GridInfo(resolution, grid.shape[1], grid.shape[0], odom_from_corner, str(values["odom_frame"]))
    costmap, _info, odom_from_corner = plan_costmap(grid, info, odom_from_corner, values)  # planner_node's
    x, y, yaw = (float(v) for v in scenario.robot_start)
    corner = odom_from_corner[:2, 3]
    goal = (float(scenario.goal[0]) - corner[0], float(scenario.goal[1]) - corner[1])
    result = Planner(planner_config_from(values)).plan(costmap, (x - corner[0], y - corner[1], yaw), goal)
    if result.status is not PlanStatus.REACHED or len(result.times_s) == 0:  # approaching the goal is no route
        return TruthPlan(result.status.value, math.nan, math.nan)
    return TruthPlan(result.status.value, float(result.length_m), float(result.times_s[-1]))


__all__ = ["TruthPlan", "plan_on_truth", "truth_values"]
