"""Planning cases on mapped grids: what the planner sees after 1 ... 300 camera frames in each room.

The planner's speed matters on *mapped* rooms (walls and obstacles make the search go round them), not
on the never-observed grid. :func:`mapped_plan_cases` builds such cases without ROS: for each shipped
scenario (``config/scenarios/{paper,corridor,clutter}.yaml``) it takes the bench's recorded head sweep
from the robot's start pose (:func:`gaze_nav.tools.bench_inputs.record`, rendered once and cached),
turns every pair into a cloud with the stereo core, integrates the clouds in order (cycling through
the recording) into the occupancy core, and snapshots the top view after each requested number of
frames. The goal is the scenario's goal (paper: 3 m ahead, 2 m left; in the corridor it lies beyond
the grid, so the planner approaches it).

Each :class:`PlanCase` is what ``planner_node`` gets: the ``nav_msgs/OccupancyGrid`` values (int8
percent, -1 never observed, indexed ``[iy, ix]``), the resolution, and the robot's start pose and the
goal in the grid's corner frame (origin at the corner of cell (0, 0)).

Parameters (stereo, occupancy) come from ``config/gaze_nav.yaml`` unless given. Pure numpy + the
simulator and cores; no ROS.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gaze_nav.tools.bench_inputs import RecordingSpec, cache_dir, record

__all__ = ["DEFAULT_FRAMES", "DEFAULT_SCENARIOS", "PlanCase", "mapped_plan_cases", "replan_times_ms", "scenario_file"]

#: Snapshots: the number of integrated frames (1 frame = 1/30 s of camera time).
DEFAULT_FRAMES = (1, 10, 30, 60, 90, 120, 200, 300)
#: The shipped scenarios (``config/scenarios/<name>.yaml``).
DEFAULT_SCENARIOS = ("paper", "corridor", "clutter")


@dataclass(frozen=True, eq=False)
class PlanCase:
    """One planning request on a mapped grid.

    Attributes:
        name: ``"<scenario>@<frames>"``.
        scenario: scenario name.
        frames: frames integrated into the map.
        values: (ny, nx) int8 OccupancyGrid values (0..100 percent, -1 never observed), ``[iy, ix]``.
        resolution_m: cell side [m].
        start: robot pose ``(x_m, y_m, yaw_rad)`` in the grid's corner frame.
        goal: goal ``(x_m, y_m)`` in the grid's corner frame (may lie outside the grid).
        t_odom_corner: (4, 4) the corner frame in odom (to express a path in odom).
    """

    name: str
    scenario: str
    frames: int
    values: np.ndarray
    resolution_m: float
    start: tuple[float, float, float]
    goal: tuple[float, float]
    t_odom_corner: np.ndarray


def scenario_file(name: str) -> Path:
    """The shipped scenario file ``config/scenarios/<name>.yaml`` (next to the paper scenario)."""
    from gaze_nav.sim.scenario import default_scenario_path

    return default_scenario_path().parent / f"{name}.yaml"


def _default_params() -> dict[str, dict[str, Any]]:
    """Node parameters of ``config/gaze_nav.yaml`` (``/**`` merged under each node's block)."""
    from gaze_nav.tools.bench import _default_params_file, _load_params

    params = _load_params(_default_params_file())
    shared = params.get("/**", {})
    return {node: {**shared, **block} for node, block in params.items()}


def mapped_plan_cases(
    frames: Sequence[int] = DEFAULT_FRAMES,
    scenarios: Sequence[str] = DEFAULT_SCENARIOS,
    params: Mapping[str, Mapping[str, Any]] | None = None,
    spec: RecordingSpec | None = None,
    cache: Path | None = None,
) -> list[PlanCase]:
    """Planning cases: for each scenario, the map after each number of ``frames`` of the head sweep.

    Args:
        frames: snapshot points, numbers of frames integrated (>= 1; frames cycle through the recording).
        scenarios: scenario names (``config/scenarios/<name>.yaml``).
        params: ``{node name: parameters}`` for ``stereo_node`` and ``occupancy_node`` (default: the
            package's ``config/gaze_nav.yaml``).
        spec: the recording (its ``scenario_path`` is replaced per scenario; default
            :class:`RecordingSpec()`, the bench's 320 x 240 sweep of 90 frames).
        cache: recording cache directory (default: the bench cache); one sub-directory per scenario.

    Returns:
        ``len(scenarios) * len(frames)`` cases, scenario-major, frames in increasing order.

    Raises:
        ValueError: for a frame count < 1 or an unknown scenario.
    """
    from gaze_nav.conversions.occupancy_grid import probability_to_percent
    from gaze_nav.core.occupancy import EgocentricOccupancyGrid, OccupancyConfig
    from gaze_nav.core.stereo import StereoConfig, StereoProcessor
    from gaze_nav.geometry import invert
    from gaze_nav.tools.bench import _config_from

    snapshots = sorted({int(n) for n in frames})
    if not snapshots or snapshots[0] < 1:
        raise ValueError(f"frames must be >= 1, got {tuple(frames)}")
    params = _default_params() if params is None else {k: dict(v) for k, v in params.items()}
    stereo_cfg = _config_from(StereoConfig, dict(params.get("stereo_node", {})))
    occ_cfg = _config_from(OccupancyConfig, dict(params.get("occupancy_node", {})))
    base_spec = spec or RecordingSpec()
    root = cache or cache_dir()
    cases: list[PlanCase] = []
    for name in scenarios:
        path = scenario_file(name)
        if not path.is_file():
            raise ValueError(f"unknown scenario {name!r}: {path} does not exist")
        scenario_spec = RecordingSpec(**{**base_spec.__dict__, "scenario_path": str(path)})
        # One directory per scenario: the recorder keeps one recording per image size and directory.
        recording = record(scenario_spec, root / "plan_cases" / name)
        processor = StereoProcessor(stereo_cfg)
        clouds = [
            processor.process(recording.left[i], recording.right[i], recording.left_model,
                              recording.right_model).points_m
            for i in range(len(recording))
        ]
        grid = EgocentricOccupancyGrid(occ_cfg)
        done = 0
        for target in snapshots:
            while done < target:
                grid.integrate(clouds[done % len(clouds)], recording.t_odom_left(done))
                done += 1
            views = grid.views()
            res = occ_cfg.resolution_xy_m
            nx, ny, _ = occ_cfg.size_cells
            corner = np.array([nx * res / 2.0, ny * res / 2.0])
            t_odom_corner = views.pose.matrix() @ _translation(-corner[0], -corner[1])
            t_corner_odom = invert(t_odom_corner)
            base = t_corner_odom @ recording.t_odom_base
            goal = t_corner_odom @ np.array([*recording.goal_xy_m, 0.0, 1.0])
            values = probability_to_percent(views.top_probability, views.column_observed)
            values.setflags(write=False)
            cases.append(PlanCase(
                name=f"{name}@{target}",
                scenario=name,
                frames=target,
                values=values,
                resolution_m=float(res),
                start=(float(base[0, 3]), float(base[1, 3]), math.atan2(base[1, 0], base[0, 0])),
                goal=(float(goal[0]), float(goal[1])),
                t_odom_corner=t_odom_corner,
            ))
    return cases


def _translation(x_m: float, y_m: float) -> np.ndarray:
    """(4, 4) a translation by (x, y, 0)."""
    matrix = np.eye(4)
    matrix[:2, 3] = (x_m, y_m)
    return matrix


def replan_times_ms(cases: Sequence[PlanCase], params: Mapping[str, Any] | None = None,
                    repeats: int = 5) -> list[tuple[PlanCase, Any, float]]:
    """Time one whole replan per case: ``build_costmap`` (its defaults: the bare disc, no inflation, the grid
    as it is) + ``Planner.plan``. The bench's ``plan_vs_frame`` measures it with ``planner_node``'s costmap
    settings and its odom alignment (``gaze-nav-bench --figures plan_vs_frame``).

    Args:
        cases: the cases.
        params: ``planner_node`` parameters (default: ``config/gaze_nav.yaml``'s).
        repeats: plans per case; the median is reported (after one untimed warm-up plan per case).

    Returns:
        ``(case, result, median time [ms])`` per case.
    """
    import time

    from gaze_nav.core.costmap import build_costmap
    from gaze_nav.core.motions import generate_motions
    from gaze_nav.core.planner import Planner, PlannerConfig
    from gaze_nav.tools.bench import _config_from

    p = dict(_default_params().get("planner_node", {}) if params is None else params)
    motions = generate_motions(p.get("max_turn_deg", 30.0), p.get("turn_step_deg", 15.0), p.get("step_m", 0.15))
    planner = Planner(_config_from(PlannerConfig, p, motions=motions))
    footprint_m = float(p.get("footprint_m", 0.60))
    out = []
    for case in cases:
        result = planner.plan(build_costmap(case.values, case.resolution_m, footprint_m), case.start, case.goal)
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            result = planner.plan(build_costmap(case.values, case.resolution_m, footprint_m), case.start, case.goal)
            times.append(1e3 * (time.perf_counter() - start))
        out.append((case, result, float(np.median(times))))
    return out


def main() -> int:
    """``python -m gaze_nav.tools.plan_cases``: the mapped cases and the planner's replan time on each."""
    rows = replan_times_ms(mapped_plan_cases())
    for case, result, ms in rows:
        print(f"{case.name:14s} {ms:7.2f} ms  {result.status.value:10s} {result.expansions:6d} expansions  "
              f"{len(result.poses):3d} poses  known {np.mean(case.values >= 0):.0%}")
    times = np.array([ms for _, _, ms in rows])
    print(f"{len(rows)} cases: median {np.median(times):.2f} ms, p90 {np.percentile(times, 90):.2f} ms, "
          f"p99 {np.percentile(times, 99):.2f} ms, max {times.max():.2f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
