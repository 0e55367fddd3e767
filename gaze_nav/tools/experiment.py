"""``gaze-nav-experiment``: the paper's comparison (Fig. 8, 9) as deterministic lockstep runs.

For every strategy (``active``, ``target``, ``random``; beyond the paper ``info_gain``) and seed
``0 .. N-1`` it runs the whole graph in this process (:class:`gaze_nav.tools.lockstep.LockstepGraph`, mock
driver) for ``K`` iterations and writes to ``--out DIR``. An *iteration* is the occupancy node's:
``--iteration-period`` seconds of simulated camera time (default 1 s), whose stereo pairs
(``--camera-rate``, default 5 Hz: 5 pairs; the first iteration has one) are all integrated; its last
pair closes it and stamps the map, which is then planned on and, on the gaze schedule, gazed at.

``summary.json``
    ``{"scenario", "iterations", "seeds", "strategies": {name: {...}}}`` with, per strategy:
    ``path_entropy_median`` (one value per iteration: the median over seeds of ``/gaze/path_entropy``,
    the mean cell entropy along the planned path [bit]; ``null`` where no seed had a path),
    ``path_entropy_runs`` (per seed, per iteration; ``null`` = no path that iteration),
    ``final_path_collides`` (seeds whose final planned path, swept with the robot's 0.60 m square
    footprint, overlaps a ground-truth obstacle or wall: :func:`path_collides`),
    ``walk_collisions`` (with ``--walk``: seeds whose executed footprint overlapped an obstacle, the
    simulator's ground truth; 0 without walking), ``reached_goal`` (with ``--walk``: seeds whose robot
    came within 0.3 m of the goal at the end of an iteration; without: seeds whose final plan reaches
    the goal).
    Beside the paper's centre-line metric, the swept-footprint one (the mean cell entropy over the
    columns within ``footprint_m / 2`` of the path, :func:`gaze_nav.core.info_gain.swept_path_entropy_bits`):
    ``swept_entropy_median``, ``swept_entropy_mean`` (per iteration) and ``swept_entropy_runs``;
    ``entropy_at``: at iterations 3, 7, 11 and 20 (those the runs reach), ``{"centre_median",
    "centre_mean", "swept_median", "swept_mean"}``; ``gaze_decision_time_s``: ``{"p50", "p99", "max",
    "n"}`` of the gaze node's decision wall times [s] over every decision of every run (machine-dependent,
    unlike the rest).
    Also recorded: ``path_entropy_mean`` per iteration, ``final_plan_status`` per seed,
    ``no_path_iterations`` per seed (iterations whose plan was empty or missing), and the run settings
    (``walk``, ``iteration_period_s``, ``camera_rate_hz``, ``first_gaze_update``, ``gaze_period``,
    ``overrides``).
    With ``--walk``: ``time_to_goal_ratio`` (``median``, ``p90``, ``n`` over the runs that reached the
    goal: the simulated time from the first iteration's map to the first iteration at whose end the base
    is within 0.3 m of the goal, one-iteration resolution, divided by the ground-truth route's walking
    time) and ``reached_goal_fraction`` (of the runs in solvable rooms). The summary's
    ``ground_truth_route`` is the scenario's shortest route (:func:`gaze_nav.sim.rooms.ground_truth_route`:
    length [m], walking time [s] at the planner's ``velocity_mps``, waypoints), and ``planner_on_truth``
    the planner's own path on the scenario's perfect map (:mod:`gaze_nav.tools.truth_plan`: ``status``,
    ``length_m``, ``time_s``): what its lattice, lethal disc and inflation cost with every cell seen.
``path_entropy.png``
    the paper's Fig. 9: median path entropy vs iteration per strategy, the seeds' range shaded, the
    gaze-decision iterations marked.
``runs/<strategy>_<seed>.json``
    every iteration of every run: base pose, plan status and reason, path length, gaze target and
    source, collided, reached (to tell why a run failed).

The seed drives the simulator's image noise and the random baseline. The first gaze iteration and the
gaze period are the parameters file's (paper: 3 and 4), in iterations. Same command, same numbers.
Standing runs plan the paper's way: the planner's known-space gate (``known_radius_m``, on for a walking
robot) is off, since a robot that does not walk has nothing to hold (``--set planner_node.known_radius_m=``
overrides it).

**Walking runs are long enough for the route**: at least ``ceil(3 x ground-truth walking time /
--iteration-period)`` iterations (``--iterations`` if more; the summary's ``iterations`` is the count
used), and they stop early ``--after-goal K`` (default 3) iterations after the iteration at which the
base first reached the goal (``-1``: never); their entropy series are then shorter and padded with
``null`` in the summary.

**Generated rooms** (``--rooms N --room-seed S``, instead of ``--scenario``): rooms
``S .. S+N-1`` of :func:`gaze_nav.sim.rooms.generate_room`, each saved as ``rooms/room_<seed>.yaml`` in
the output folder and run once per strategy with the room seed as the simulator's noise seed and the
random baseline's seed (``--seeds`` does not apply). A walking room runs
``max(--iterations, ceil(3 x ground-truth walking time / --iteration-period))`` iterations (standing:
``--iterations``). The summary (``"scenario": "rooms"``) then has, per strategy, the counts above over
the rooms, ``solvable`` (rooms solvable on the ground truth: all generated rooms are), and ``rooms``:
per room ``seed``, ``gt_length_m``, ``gt_time_s``, ``iterations``, ``reached``, ``collided``,
``first_collision_iteration``, ``time_to_goal_s``, ``time_to_goal_ratio``, ``no_path_iterations``,
``plan_status_counts``, ``final_plan_status``, ``last_no_path_reason``, ``time_to_goal_vs_truth_plan``
(the time to the goal divided by the planner's path time on the room's perfect map: what perception
costs), with its ``{"median", "p90", "n"}`` per strategy; the top level lists each room's ground-truth
route and ``planner_on_truth`` plan (``rooms``) and ``planner_on_truth_ratio`` (that plan's time divided
by the route's, over the rooms: what the planner costs with every cell seen). ``rooms.png`` shows, per
strategy, goals reached and walk collisions, and the time-to-goal ratio of each room.

Example::

    gaze-nav-experiment --scenario config/scenarios/paper.yaml --strategies active,target,random \\
        --seeds 10 --iterations 20 --out results/
    gaze-nav-experiment --rooms 20 --room-seed 0 --walk --strategies active,target --out rooms/
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gaze_nav.sim.scenario import TEXTURES, with_texture
from gaze_nav.tools.lockstep import IterationRecord, LockstepGraph, LockstepSettings, default_config_path

__all__ = [
    "DEFAULT_STRATEGIES",
    "ENTROPY_AT",
    "STRATEGIES",
    "RunResult",
    "build_parser",
    "main",
    "parse_overrides",
    "path_collides",
    "plot_path_entropy",
    "plot_rooms",
    "prepare_rooms",
    "room_iterations",
    "run_experiment",
    "run_rooms",
    "summarize",
]

STRATEGIES = ("active", "target", "random", "info_gain")
#: ``--strategies`` default: the paper's comparison.
DEFAULT_STRATEGIES = ("active", "target", "random")
#: Iterations at which the summary reports both entropy metrics (``entropy_at``).
ENTROPY_AT = (3, 7, 11, 20)
#: Sampling of the swept footprint along a path (as the simulator's collision check) [m], [rad].
SWEEP_STEP_M = 0.02
SWEEP_STEP_RAD = math.radians(2.0)


def path_collides(scene: Any, poses: np.ndarray | None, footprint_m: float = 0.60) -> bool:
    """True when the path's swept square footprint (side ``footprint_m`` [m]) overlaps a ground-truth
    obstacle or a wall (:meth:`gaze_nav.sim.scene.Scene.footprint_overlaps`).

    ``poses``: (N, 3) x [m], y [m], yaw [rad] in odom; the footprint is checked at every pose and at
    intermediate poses no more than 2 cm / 2° apart. An empty or missing path crosses nothing.
    """
    if poses is None or len(poses) == 0:
        return False
    poses = np.asarray(poses, dtype=float)
    yaw = np.unwrap(poses[:, 2])
    if scene.footprint_overlaps(poses[0, 0], poses[0, 1], yaw[0], size_m=footprint_m):
        return True
    for i in range(1, len(poses)):
        start = np.array([poses[i - 1, 0], poses[i - 1, 1], yaw[i - 1]])
        delta = np.array([poses[i, 0], poses[i, 1], yaw[i]]) - start
        samples = max(1, math.ceil(math.hypot(delta[0], delta[1]) / SWEEP_STEP_M),
                      math.ceil(abs(delta[2]) / SWEEP_STEP_RAD))
        for j in range(1, samples + 1):
            x, y, a = start + delta * (j / samples)
            if scene.footprint_overlaps(x, y, a, size_m=footprint_m):
                return True
    return False


@dataclass(frozen=True, eq=False)
class RunResult:
    """One (strategy, seed) run, reduced to what the summary needs.

    ``time_to_goal_s``: simulated time [s] from the first iteration's map to the first iteration at whose
    end the base was within 0.3 m of the goal (None: never); ``gt_time_s``: the ground-truth route's
    walking time [s] (None: unknown or unsolvable); ``solvable``: the room is solvable on the ground
    truth; ``iterations_run``: iterations actually run (walking runs stop early after the goal);
    ``collided_with``: the obstacles the footprint overlapped between the last iteration before the
    collision and the first one after it (:func:`gaze_nav.sim.rooms.describe_obstacle`).
    """

    strategy: str
    seed: int
    path_entropy: list[float]
    final_path: np.ndarray | None
    final_plan_status: str
    final_path_collides: bool
    walk_collided: bool
    reached_goal: bool
    no_path_iterations: int
    wall_time_s: float
    time_to_goal_s: float | None = None
    gt_time_s: float | None = None
    gt_length_m: float | None = None
    solvable: bool = True
    iterations_run: int = 0
    first_collision_iteration: int | None = None
    plan_status_counts: Mapping[str, int] = field(default_factory=dict)
    last_no_path_reason: str = ""
    collided_with: tuple[Mapping[str, Any], ...] = ()
    swept_entropy: list[float] = field(default_factory=list)
    decision_times_s: list[float] = field(default_factory=list)

    @property
    def time_to_goal_ratio(self) -> float | None:
        """``time_to_goal_s / gt_time_s``, or None when either is missing."""
        if self.time_to_goal_s is None or not self.gt_time_s:
            return None
        return self.time_to_goal_s / self.gt_time_s

    @classmethod
    def from_records(cls, strategy: str, seed: int, records: Sequence[IterationRecord], scene: Any,
                     walk: bool, footprint_m: float, wall_time_s: float, route: Any = None) -> RunResult:
        """Reduce a run's records: the final path is the newest one the planner published. ``route``: the
        scenario's :class:`gaze_nav.sim.rooms.GroundTruthRoute` (None: unknown)."""
        planned = [r for r in records if r.path_poses is not None]
        final = planned[-1] if planned else None
        final_path = None if final is None else final.path_poses
        status = "none" if final is None else final.plan_status
        last = records[-1]
        reached = last.reached_goal if walk else (final is not None and status == "reached")
        if walk:  # the goal counts as reached once the base got there
            reached = any(r.reached_goal for r in records)
        time_to_goal = None
        if walk:
            first = next((r for r in records if r.reached_goal), None)
            if first is not None:
                time_to_goal = (first.stamp_ns - records[0].stamp_ns) * 1e-9
        no_path = [r for r in records if r.path_poses is None or len(r.path_poses) == 0]
        counts: dict[str, int] = {}
        for r in records:
            counts[r.plan_status] = counts.get(r.plan_status, 0) + 1
        collided_at = next((r.index for r in records if r.collided), None) if walk else None
        collided_with: tuple[Mapping[str, Any], ...] = ()
        if collided_at is not None:
            from gaze_nav.sim.rooms import describe_obstacle, overlapping_obstacles

            poses = np.array([r.base_pose for r in records[max(0, collided_at - 2):collided_at]])
            scenario = scene.scenario
            collided_with = tuple(describe_obstacle(scenario, i)
                                  for i in overlapping_obstacles(scenario, poses, footprint_m))
        solvable = True if route is None else bool(route.solvable)
        return cls(
            strategy=strategy, seed=seed, path_entropy=[r.path_entropy_bits for r in records],
            final_path=final_path, final_plan_status=status,
            final_path_collides=path_collides(scene, final_path, footprint_m),
            walk_collided=bool(walk and last.collided), reached_goal=bool(reached),
            no_path_iterations=len(no_path), wall_time_s=wall_time_s, time_to_goal_s=time_to_goal,
            gt_time_s=None if route is None or not route.solvable else float(route.time_s),
            gt_length_m=None if route is None or not route.solvable else float(route.length_m),
            solvable=solvable, iterations_run=len(records), first_collision_iteration=collided_at,
            plan_status_counts=counts, last_no_path_reason=no_path[-1].plan_reason if no_path else "",
            collided_with=collided_with, swept_entropy=[r.swept_entropy_bits for r in records],
            decision_times_s=[r.decision_time_s for r in records if r.decision_time_s is not None],
        )


def _json_number(value: float) -> float | None:
    return None if not math.isfinite(value) else round(float(value), 6)


def _column_stat(runs: np.ndarray, stat: Callable[..., np.ndarray]) -> list[float | None]:
    """Per iteration (column) statistic over seeds, ignoring NaN; None where every seed is NaN."""
    out: list[float | None] = []
    for column in runs.T:
        finite = column[np.isfinite(column)]
        out.append(_json_number(float(stat(finite))) if finite.size else None)
    return out


def _ratio_stats(values: Sequence[float]) -> dict[str, Any]:
    """``{"median", "p90", "n"}`` of time-to-goal ratios (None for no values)."""
    if not values:
        return {"median": None, "p90": None, "n": 0}
    array = np.asarray(values, dtype=float)
    return {"median": _json_number(float(np.median(array))), "p90": _json_number(float(np.percentile(array, 90))),
            "n": int(array.size)}


def _time_stats(values: Sequence[float]) -> dict[str, Any]:
    """``{"p50", "p99", "max", "n"}`` of decision times [s] (None for no values)."""
    if not values:
        return {"p50": None, "p99": None, "max": None, "n": 0}
    array = np.asarray(values, dtype=float)
    return {"p50": _json_number(float(np.percentile(array, 50))), "p99": _json_number(float(np.percentile(array, 99))),
            "max": _json_number(float(array.max())), "n": int(array.size)}


def _series_matrix(series: Sequence[Sequence[float]], iterations: int) -> np.ndarray:
    """Runs x iterations, NaN-padded (runs may be shorter or longer than ``iterations``)."""
    matrix = np.full((len(series), iterations), np.nan)
    for row, values in zip(matrix, series, strict=True):
        values = np.asarray(values, dtype=float)[:iterations]
        row[:values.size] = values
    return matrix


def _room_detail(r: RunResult) -> dict[str, Any]:
    """The per-room record of a run in generated rooms (module docstring)."""
    def num(value: float | None, digits: int = 3) -> float | None:
        return None if value is None else round(float(value), digits)

    return {"seed": r.seed, "gt_length_m": num(r.gt_length_m), "gt_time_s": num(r.gt_time_s, 2),
            "solvable": r.solvable, "iterations": r.iterations_run, "reached": r.reached_goal,
            "collided": r.walk_collided, "first_collision_iteration": r.first_collision_iteration,
            "collided_with": [dict(c) for c in r.collided_with],
            "time_to_goal_s": num(r.time_to_goal_s, 2), "time_to_goal_ratio": num(r.time_to_goal_ratio),
            "no_path_iterations": r.no_path_iterations, "plan_status_counts": dict(r.plan_status_counts),
            "final_plan_status": r.final_plan_status, "last_no_path_reason": r.last_no_path_reason,
            "wall_time_s": round(r.wall_time_s, 1)}


def summarize(results: Sequence[RunResult], scenario_name: str, iterations: int, seeds: int,
              extra: Mapping[str, Any] | None = None, rooms: bool = False) -> dict[str, Any]:
    """The ``summary.json`` document of a set of runs (the issue's schema, plus the documented extras).

    ``iterations``: the length of the entropy series (shorter runs are padded with null). ``rooms``: the
    runs are generated rooms (adds the per-room details).
    """
    strategies: dict[str, Any] = {}
    truth = {room.get("seed"): (room.get("planner_on_truth") or {}).get("time_s")
             for room in (extra or {}).get("rooms", [])}  # the planner's time on each room's perfect map
    for name in dict.fromkeys(r.strategy for r in results):
        runs = [r for r in results if r.strategy == name]
        matrix = _series_matrix([r.path_entropy for r in runs], iterations)
        swept = _series_matrix([r.swept_entropy for r in runs], iterations)
        centre_median, centre_mean = _column_stat(matrix, np.median), _column_stat(matrix, np.mean)
        swept_median, swept_mean = _column_stat(swept, np.median), _column_stat(swept, np.mean)
        solvable = [r for r in runs if r.solvable]
        reached = sum(r.reached_goal for r in solvable)
        ratios = [r.time_to_goal_ratio for r in solvable if r.reached_goal and r.time_to_goal_ratio is not None]
        strategies[name] = {
            "path_entropy_median": centre_median,
            "path_entropy_runs": [[_json_number(v) for v in row] for row in matrix],
            "final_path_collides": sum(r.final_path_collides for r in runs),
            "walk_collisions": sum(r.walk_collided for r in runs),
            "reached_goal": sum(r.reached_goal for r in runs),
            "reached_goal_without_collision": sum(r.reached_goal and not r.walk_collided for r in runs),
            "reached_goal_fraction": _json_number(reached / len(solvable)) if solvable else None,
            "solvable": len(solvable),
            "time_to_goal_ratio": _ratio_stats(ratios),
            "path_entropy_mean": centre_mean,
            "swept_entropy_median": swept_median,
            "swept_entropy_mean": swept_mean,
            "swept_entropy_runs": [[_json_number(v) for v in row] for row in swept],
            "entropy_at": {str(i): {"centre_median": centre_median[i - 1], "centre_mean": centre_mean[i - 1],
                                    "swept_median": swept_median[i - 1], "swept_mean": swept_mean[i - 1]}
                           for i in ENTROPY_AT if i <= iterations},
            "gaze_decision_time_s": _time_stats([t for r in runs for t in r.decision_times_s]),
            "final_plan_status": [r.final_plan_status for r in runs],
            "no_path_iterations": [r.no_path_iterations for r in runs],
            "wall_time_s": round(sum(r.wall_time_s for r in runs), 2),
        }
        if rooms:
            strategies[name]["rooms"] = [_room_detail(r) for r in runs]
            for room in strategies[name]["rooms"]:
                t = truth.get(room["seed"])
                room["time_to_goal_vs_truth_plan"] = (None if not t or room["time_to_goal_s"] is None
                                                      or not room["reached"] else round(room["time_to_goal_s"] / t, 3))
            strategies[name]["time_to_goal_vs_truth_plan"] = _ratio_stats(
                [room["time_to_goal_vs_truth_plan"] for room in strategies[name]["rooms"]
                 if room["solvable"] and room["time_to_goal_vs_truth_plan"] is not None])
    summary: dict[str, Any] = {"scenario": scenario_name, "iterations": iterations, "seeds": seeds,
                               "strategies": strategies}
    summary.update(extra or {})
    if rooms:
        summary["planner_on_truth_ratio"] = _ratio_stats(
            [room["planner_on_truth"]["time_s"] / room["time_s"] for room in summary.get("rooms", [])
             if room.get("solvable") and (room.get("planner_on_truth") or {}).get("time_s") and room.get("time_s")])
    return summary


def plot_path_entropy(summary: Mapping[str, Any], path: Path) -> None:
    """Fig. 9: median path entropy vs iteration per strategy, the seeds' min–max range shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=120)
    iterations = int(summary["iterations"])
    x = np.arange(1, iterations + 1)
    colors = {"active": "tab:blue", "target": "tab:green", "random": "tab:red", "info_gain": "tab:purple"}
    for name, data in summary["strategies"].items():
        runs = np.array([[np.nan if v is None else v for v in row] for row in data["path_entropy_runs"]],
                        dtype=float).reshape(-1, iterations)
        median = np.array([np.nan if v is None else v for v in data["path_entropy_median"]], dtype=float)
        color = colors.get(name)
        ax.plot(x, median, marker="o", markersize=3, color=color, label=f"{name} (median of {len(runs)})")
        with np.errstate(all="ignore"):
            finite = np.isfinite(runs)
            lo = np.where(finite.any(axis=0), np.nanmin(np.where(finite, runs, np.inf), axis=0), np.nan)
            hi = np.where(finite.any(axis=0), np.nanmax(np.where(finite, runs, -np.inf), axis=0), np.nan)
        ax.fill_between(x, lo, hi, color=color, alpha=0.15, linewidth=0)
    first, period = summary.get("first_gaze_update"), summary.get("gaze_period")
    if first and period:
        for k, iteration in enumerate(range(int(first), iterations + 1, int(period))):
            ax.axvline(iteration, color="0.6", linestyle=":", linewidth=1,
                       label="gaze decision" if k == 0 else None)
    ax.set_xlabel("iteration")
    ax.set_ylabel("mean cell entropy along the path [bit]")
    ax.set_title(f"Path entropy, scenario {summary['scenario']}" + (" (walking)" if summary.get("walk") else ""))
    ax.set_xlim(1, iterations)
    ax.set_ylim(0.0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def parse_overrides(items: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``NODE.PARAM=VALUE`` items (VALUE in YAML syntax) → ``{node: {param: value}}``, each value checked
    against the node's declaration (:func:`gaze_nav.ros.params.checked_value`: ``0`` for a float is ``0.0``).

    Raises ValueError naming the malformed item: no such node or parameter, a wrong type, out of range.
    """
    from gaze_nav.executables import NODE_EXECUTABLES
    from gaze_nav.ros.params import checked_value, node_parameters  # rclpy: imported when there are overrides

    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        node, dot, name = key.partition(".")
        if not sep or not dot or not node or not name:
            raise ValueError(f"--set {item!r}: expected NODE.PARAM=VALUE, e.g. occupancy_node.max_range_m=4.0")
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise ValueError(f"--set {item!r}: bad value ({error})") from None
        if node not in NODE_EXECUTABLES:
            raise ValueError(f"--set {item!r}: no node {node!r}; nodes: {', '.join(NODE_EXECUTABLES)}")
        spec = next((spec for spec in node_parameters(node) if spec.name == name), None)
        if spec is None:
            raise ValueError(f"--set {item!r}: {node} declares no parameter {name!r}")
        try:
            out.setdefault(node, {})[name] = checked_value(spec, value)
        except ValueError as error:
            raise ValueError(f"--set {item!r}: {error}") from None
    return out


def gaze_schedule(config: Path | None, overrides: Mapping[str, Mapping[str, Any]] | None) -> tuple[int, int]:
    """``(first_gaze_update, gaze_period)`` in iterations: the parameters file's, or the overrides'."""
    values = _node_values(config, overrides, "gaze_node")
    return int(values["first_gaze_update"]), int(values["gaze_period"])


def _node_values(config: Path | None, overrides: Mapping[str, Mapping[str, Any]] | None, node: str
                 ) -> dict[str, Any]:
    """A node's parameter values in the run (:func:`gaze_nav.ros.params.node_values`)."""
    from gaze_nav.ros.params import node_values

    return node_values(node, config or default_config_path(), overrides)


def _record_json(record: IterationRecord) -> dict[str, Any]:
    """One iteration of ``runs/<strategy>_<seed>.json``."""
    path = record.path_poses
    length = None
    if path is not None and len(path) > 1:
        length = round(float(np.sum(np.hypot(*np.diff(path[:, :2], axis=0).T))), 3)
    return {"index": record.index, "stamp_ns": record.stamp_ns,
            "base_pose": [round(float(v), 4) for v in record.base_pose],
            "plan_status": record.plan_status, "plan_reason": record.plan_reason,
            "path_poses": None if path is None else len(path), "path_length_m": length,
            "path_entropy_bits": _json_number(record.path_entropy_bits),
            "gaze_target": None if record.gaze_target is None else [round(float(v), 3) for v in record.gaze_target],
            "gaze_source": record.gaze_source, "collided": record.collided, "reached_goal": record.reached_goal}


def _run_one(settings: LockstepSettings, iterations: int, after_goal: int,
             on_iteration: Callable[[IterationRecord], None]) -> tuple[list[IterationRecord], Any, float, str]:
    """One lockstep run of up to ``iterations`` iterations; a walking run stops ``after_goal`` iterations
    after the goal was first reached (``after_goal`` < 0: never). Returns the records, the scene, the
    planner's footprint [m] and the scenario's name."""
    with LockstepGraph(settings) as graph:
        footprint = float(graph.nodes["planner_node"].params["footprint_m"])
        reached_at = None
        for _ in range(iterations):
            record = graph.iteration()
            on_iteration(record)
            if settings.walk and after_goal >= 0:
                if reached_at is None and record.reached_goal:
                    reached_at = record.index
                if reached_at is not None and record.index - reached_at >= after_goal:
                    break
        return list(graph.records), graph.simulator.scene, footprint, graph.scenario.name


def _run_and_reduce(settings: LockstepSettings, iterations: int, after_goal: int, route: Any, out: Path | None,
                    progress: Callable[[str, int, IterationRecord], None] | None) -> tuple[RunResult, str]:
    """One run of ``settings`` (``progress(strategy, seed, record)`` after each iteration), its records
    written under ``out``, reduced to a :class:`RunResult`; also returns the scenario's name."""
    strategy, seed = str(settings.strategy), int(settings.seed)
    started = time.perf_counter()

    def on_iteration(record: IterationRecord) -> None:
        if progress is not None:
            progress(strategy, seed, record)

    records, scene, footprint, name = _run_one(settings, iterations, after_goal, on_iteration)
    _write_run(out, strategy, seed, records)
    return RunResult.from_records(strategy, seed, records, scene, settings.walk, footprint,
                                  time.perf_counter() - started, route), name


def _write_run(out: Path | None, strategy: str, seed: int, records: Sequence[IterationRecord]) -> None:
    if out is None:
        return
    folder = out / "runs"
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f"{strategy}_{seed}.json", "w", encoding="utf-8") as stream:
        json.dump([_record_json(r) for r in records], stream, indent=0, allow_nan=False)


def run_experiment(scenario: Path | None, strategies: Sequence[str], seeds: int, iterations: int,
                   walk: bool = False, iteration_period_s: float = 1.0, camera_rate_hz: float = 5.0,
                   config: Path | None = None, overrides: Mapping[str, Mapping[str, Any]] | None = None,
                   progress: Callable[[str, int, IterationRecord], None] | None = None,
                   after_goal: int = 3, out: Path | None = None, jobs: int = 1,
                   ) -> tuple[list[RunResult], dict[str, Any]]:
    """Run every (strategy, seed) (in ``jobs`` worker processes, :func:`_run_tasks`) for ``iterations``
    iterations (walking: at least 3 x the ground-truth route's walking time, :func:`room_iterations`);
    returns the results and the run settings (for the summary; ``iterations`` holds the count used).

    One iteration (the paper's: map, plan, gaze decision) spans ``iteration_period_s`` of simulated
    time and integrates ``iteration_period_s * camera_rate_hz`` stereo pairs (the first iteration: one);
    the gaze schedule (``first_gaze_update``, ``gaze_period``) counts these iterations. Walking runs stop
    ``after_goal`` iterations after reaching the goal (< 0: never). ``out``: folder for the per-run
    iteration records (``runs/``; None: not written).
    """
    from gaze_nav.sim.rooms import ground_truth_route
    from gaze_nav.sim.scenario import default_scenario_path, load_scenario
    from gaze_nav.tools.truth_plan import plan_on_truth

    first, period = gaze_schedule(config, overrides)
    planner = _node_values(config, overrides, "planner_node")
    room = load_scenario(scenario or default_scenario_path())
    route = ground_truth_route(room, velocity_mps=float(planner["velocity_mps"]))
    iterations = room_iterations(route, iterations, walk, iteration_period_s)
    node_overrides = {node: dict(values) for node, values in (overrides or {}).items()}
    results: list[RunResult] = []
    info: dict[str, Any] = {"walk": walk, "iteration_period_s": iteration_period_s, "texture": room.texture,
                            "camera_rate_hz": camera_rate_hz, "first_gaze_update": first, "gaze_period": period,
                            "after_goal": after_goal, "ground_truth_route": route.as_dict(),
                            "planner_on_truth": plan_on_truth(room, planner).as_dict(),
                            "route_time_factor": ROUTE_TIME_FACTOR,
                            "iterations": iterations,
                            "overrides": {n: dict(v) for n, v in (overrides or {}).items()}}
    info["scenario_name"] = room.name
    tasks = [(LockstepSettings(scenario=scenario, strategy=strategy, seed=seed, walk=walk,
                               iteration_period_s=iteration_period_s, camera_rate_hz=camera_rate_hz,
                               config=config, overrides=node_overrides), iterations, after_goal, route, out)
             for strategy in strategies for seed in range(seeds)]
    results.extend(_run_tasks(tasks, jobs, progress))
    return results, info


#: A walking run lasts at least this many times its ground-truth route's walking time: a robot that stops to
#: look, turns in place or detours still arrives within it (then the run stops, ``--after-goal``), and the time
#: ratio's p90 (goal: <= 2) is measured on runs that were allowed to take longer than twice the route's time.
ROUTE_TIME_FACTOR = 3.0


def room_iterations(route: Any, iterations: int, walk: bool, iteration_period_s: float) -> int:
    """Iterations of a generated room's run: ``max(iterations, ceil(ROUTE_TIME_FACTOR x route.time_s /
    period))`` when walking a solvable room, else ``iterations``."""
    if not walk or not route.solvable or not math.isfinite(route.time_s):
        return int(iterations)
    return max(int(iterations), math.ceil(ROUTE_TIME_FACTOR * route.time_s / iteration_period_s - 1e-9))


def prepare_rooms(room_seed: int, rooms: int, out: Path, velocity_mps: float = 0.15,
                  texture: str | None = None) -> list[tuple[int, Path, Any]]:
    """Generate rooms ``room_seed .. room_seed + rooms - 1``, save each as ``out/rooms/room_<seed>.yaml``
    (with the scenario ``texture``, if given); returns ``(seed, path, ground-truth route)`` per room."""
    from gaze_nav.sim.rooms import generate_room, ground_truth_route
    from gaze_nav.sim.scenario import save_scenario

    prepared = []
    for seed in range(room_seed, room_seed + rooms):
        room = generate_room(seed)
        if texture is not None:
            room = dataclasses.replace(room, texture=texture)
        route = ground_truth_route(room, velocity_mps=velocity_mps)
        path = save_scenario(room, out / "rooms" / f"room_{seed}.yaml",
                             comment=f"gaze_nav.sim.rooms.generate_room({seed}); ground-truth route "
                                     f"{route.length_m:.2f} m, {route.time_s:.1f} s at {velocity_mps} m/s")
        prepared.append((seed, path, route))
    return prepared


def run_rooms(prepared: Sequence[tuple[int, Path, Any]], strategies: Sequence[str], iterations: int,
              walk: bool = False, iteration_period_s: float = 1.0, camera_rate_hz: float = 5.0,
              config: Path | None = None, overrides: Mapping[str, Mapping[str, Any]] | None = None,
              progress: Callable[[str, int, IterationRecord], None] | None = None,
              after_goal: int = 3, out: Path | None = None, jobs: int = 1,
              ) -> tuple[list[RunResult], dict[str, Any]]:
    """Run every (strategy, room) of :func:`prepare_rooms`' rooms, the room seed as the noise seed, for
    :func:`room_iterations` iterations; returns the results (strategy-major, rooms in order) and the run
    settings. ``jobs`` > 1: that many worker processes (:func:`_run_tasks`); the runs are the same either
    way (each is deterministic in its own lockstep graph)."""
    from gaze_nav.sim.scenario import load_scenario
    from gaze_nav.tools.truth_plan import plan_on_truth

    first, period = gaze_schedule(config, overrides)
    planner = _node_values(config, overrides, "planner_node")
    node_overrides = {node: dict(values) for node, values in (overrides or {}).items()}
    results: list[RunResult] = []
    info: dict[str, Any] = {
        "walk": walk, "iteration_period_s": iteration_period_s, "camera_rate_hz": camera_rate_hz,
        "first_gaze_update": first, "gaze_period": period, "after_goal": after_goal,
        "min_iterations": iterations, "route_time_factor": ROUTE_TIME_FACTOR,
        "rooms": [{"seed": seed, "file": f"rooms/{path.name}",
                   "iterations": room_iterations(route, iterations, walk, iteration_period_s), **route.as_dict(),
                   "planner_on_truth": plan_on_truth(load_scenario(path), planner).as_dict()}
                  for seed, path, route in prepared],
        "overrides": {n: dict(v) for n, v in (overrides or {}).items()},
    }
    tasks = []
    for strategy in strategies:
        for seed, path, route in prepared:
            settings = LockstepSettings(scenario=path, strategy=strategy, seed=seed, walk=walk,
                                        iteration_period_s=iteration_period_s, camera_rate_hz=camera_rate_hz,
                                        config=config, overrides=node_overrides)
            tasks.append((settings, room_iterations(route, iterations, walk, iteration_period_s), after_goal,
                          route, out))
    results.extend(_run_tasks(tasks, jobs, progress))
    return results, info


def _run_tasks(tasks: Sequence[Any], jobs: int, progress: Callable[[str, int, IterationRecord], None] | None,
               run: Callable[[Any], tuple[RunResult, list[IterationRecord]]] | None = None) -> list[RunResult]:
    """Run ``(settings, iterations, after_goal, route, out)`` tasks, in order or in ``jobs`` worker
    processes (each in its own ROS domain: this process's ``ROS_DOMAIN_ID`` + 1 ... + jobs, modulo 100;
    ``progress`` then gets a run's records when it ends); the results in task order. ``run``: what a worker
    does with a task (default :func:`_run_task`). On Ctrl-C no queued task starts and the workers are
    stopped at once."""
    if jobs <= 1:
        return [_run_and_reduce(*task, progress)[0] for task in tasks]
    results = []
    with _worker_pool(jobs) as pool:
        futures = [pool.submit(run or _run_task, task) for task in tasks]
        try:
            for future in futures:
                result, records = future.result()
                results.append(result)
                for record in records if progress is not None else ():
                    progress(result.strategy, result.seed, record)
        except KeyboardInterrupt:  # Ctrl-C: no queued run starts, the running ones end now (not at their end)
            workers = list((getattr(pool, "_processes", None) or {}).values())  # shutdown forgets them
            pool.shutdown(wait=False, cancel_futures=True)
            for worker in workers:
                worker.terminate()
            raise
    return results


def _worker_pool(jobs: int) -> Any:
    """``jobs`` spawned worker processes (a ``ProcessPoolExecutor``), each in its own ROS domain (this
    process's ``ROS_DOMAIN_ID`` + 1 ... + jobs, modulo 100) and gone with this process if it is killed."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context("spawn")
    domains = context.Queue()
    base = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    for k in range(1, jobs + 1):
        domains.put((base + k) % 100)
    return ProcessPoolExecutor(jobs, mp_context=context, initializer=_take_domain,
                               initargs=(domains, jobs, os.getpid()))


_DOMAIN_STRIDE = 1  # a worker's step to its next domain when another graph occupies its own


def _take_domain(domains: Any, stride: int, parent_pid: int) -> None:
    """A worker process's initializer: its own ROS domain, so that parallel lockstep graphs never mix, and a
    SIGTERM when the experiment's process dies (killed, its workers would go on running their rooms)."""
    from gaze_nav.tools.supervisor import die_with_parent

    global _DOMAIN_STRIDE
    _DOMAIN_STRIDE = stride
    os.environ["ROS_DOMAIN_ID"] = str(domains.get())
    die_with_parent(parent_pid)


def _run_task(task: tuple[Any, ...]) -> tuple[RunResult, list[IterationRecord]]:
    """One run in a worker process; returns its result and records. When another graph (not of this
    experiment) runs in the worker's domain, the worker moves on by the number of workers (so that it never
    lands on a sibling's domain) and tries again, up to 10 domains."""
    from gaze_nav.tools.lockstep import LockstepError

    for _attempt in range(10):
        records: list[IterationRecord] = []
        try:
            result = _run_and_reduce(*task, lambda _strategy, _seed, record, sink=records: sink.append(record))[0]
        except LockstepError as error:
            if "another" not in str(error):
                raise
            os.environ["ROS_DOMAIN_ID"] = str((int(os.environ["ROS_DOMAIN_ID"]) + _DOMAIN_STRIDE) % 100)
            continue
        return result, records
    raise RuntimeError("gaze-nav-experiment --jobs: every domain tried is taken by another graph")


def plot_rooms(summary: Mapping[str, Any], path: Path) -> None:
    """Generated rooms: goals reached and walk collisions per strategy (bars, of the solvable rooms), and
    the time-to-goal ratio of every room that reached the goal (dots, the median as a bar)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(summary["strategies"])
    colors = {"active": "tab:blue", "target": "tab:green", "random": "tab:red", "info_gain": "tab:purple"}
    fig, (left, right) = plt.subplots(1, 2, figsize=(9.0, 3.8), dpi=120)
    x = np.arange(len(names))
    reached = [summary["strategies"][n]["reached_goal"] for n in names]
    collided = [summary["strategies"][n]["walk_collisions"] for n in names]
    solvable = max([summary["strategies"][n]["solvable"] for n in names] + [1])
    left.bar(x - 0.2, reached, 0.4, color=[colors.get(n, "0.5") for n in names], label="reached the goal")
    left.bar(x + 0.2, collided, 0.4, color="0.35", label="walked into an obstacle")
    left.set_xticks(x, names)
    left.set_ylim(0, solvable + 0.5)
    left.yaxis.get_major_locator().set_params(integer=True)
    left.set_ylabel(f"rooms (of {solvable} solvable)")
    left.legend(fontsize=8)
    left.grid(axis="y", alpha=0.3)
    for i, name in enumerate(names):
        ratios = [r["time_to_goal_ratio"] for r in summary["strategies"][name].get("rooms", [])
                  if r.get("time_to_goal_ratio") is not None]
        jitter = np.linspace(-0.15, 0.15, len(ratios)) if len(ratios) > 1 else np.zeros(len(ratios))
        right.scatter(i + jitter, ratios, color=colors.get(name, "0.5"), s=16, zorder=3)
        median = summary["strategies"][name]["time_to_goal_ratio"]["median"]
        if median is not None:
            right.hlines(median, i - 0.3, i + 0.3, color="k", linewidth=2, zorder=4)
    right.axhline(1.0, color="0.6", linestyle=":", linewidth=1)
    right.set_xticks(x, names)
    right.set_xlim(-0.6, len(names) - 0.4)
    right.set_ylabel("time to goal / ground-truth route time")
    right.grid(axis="y", alpha=0.3)
    fig.suptitle(f"{len(summary.get('rooms', []))} generated rooms" + (" (walking)" if summary.get("walk") else ""))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``gaze-nav-experiment``."""
    parser = argparse.ArgumentParser(
        prog="gaze-nav-experiment",
        description="Deterministic lockstep runs of the whole pipeline: path entropy per iteration per "
                    "strategy (paper Fig. 9), collisions, goal reached.")
    parser.add_argument("--scenario", type=Path, default=None,
                        help="scenario file (default: the installed config/scenarios/paper.yaml)")
    parser.add_argument("--strategies", default=",".join(DEFAULT_STRATEGIES),
                        help=f"comma-separated gaze strategies, of {','.join(STRATEGIES)} (default: "
                             f"{','.join(DEFAULT_STRATEGIES)})")
    parser.add_argument("--seeds", type=int, default=None,
                        help="seeds 0..N-1 per strategy (default 10; not with --rooms)")
    parser.add_argument("--iterations", type=int, default=20,
                        help="iterations (map, plan, gaze) per run (default 20)")
    parser.add_argument("--walk", action="store_true", help="the simulated robot walks along the planned path")
    parser.add_argument("--out", type=Path, default=Path("experiment_output"),
                        help="output directory (default: experiment_output)")
    parser.add_argument("--iteration-period", type=float, default=1.0, metavar="S",
                        help="simulated camera time per iteration [s] (the occupancy node's "
                             "iteration_period_s; default 1.0)")
    parser.add_argument("--camera-rate", type=float, default=5.0, metavar="HZ",
                        help="the mock's stereo rate [Hz]; rate x period pairs are integrated per iteration "
                             "(default 5.0: 5 pairs)")
    parser.add_argument("--config", type=Path, default=None,
                        help="parameters file (default: the installed config/gaze_nav.yaml)")
    parser.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE",
                        help="override a node parameter for every run (repeatable; recorded in the summary)")
    parser.add_argument("--rooms", type=int, default=None, metavar="N",
                        help="run N generated rooms instead of --scenario (gaze_nav.sim.rooms; each room's seed is "
                             "also its noise seed)")
    parser.add_argument("--room-seed", type=int, default=0, metavar="S",
                        help="first generated room: rooms S..S+N-1 (default 0)")
    parser.add_argument("--after-goal", type=int, default=3, metavar="K",
                        help="a walking run stops K iterations after first reaching the goal (-1: never; default 3)")
    parser.add_argument("--texture", choices=TEXTURES, default=None,
                        help="render the rooms with this texture (default: each scenario's own; generated "
                             "rooms: ideal); 'realistic' = low-texture walls, grainy floor, camera imperfections")
    parser.add_argument("--jobs", type=int, default=1, metavar="N",
                        help="run N lockstep graphs at once, each in its own process and ROS domain (this "
                             "one's ROS_DOMAIN_ID + 1 ... + N); the same runs as one after the other; default 1")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``gaze-nav-experiment``; returns 0 on success, 2 for a bad command line, 1 if a run failed."""
    parser = build_parser()
    args = parser.parse_args(argv)
    strategies = [s.strip() for s in args.strategies.split(",") if s.strip()]
    unknown = [s for s in strategies if s not in STRATEGIES]
    if not strategies or unknown:
        parser.error(f"--strategies: unknown {unknown}; expected a comma-separated subset of {list(STRATEGIES)}")
    if args.rooms is not None:
        if args.scenario is not None:
            parser.error("--rooms and --scenario exclude each other")
        if args.seeds is not None:
            parser.error("--seeds does not apply to --rooms (each room runs once, its seed as the noise seed)")
        if args.rooms < 1 or args.room_seed < 0:
            parser.error("--rooms must be >= 1 and --room-seed >= 0")
    if args.jobs < 1:
        parser.error("--jobs must be >= 1")
    seeds = 10 if args.seeds is None else args.seeds
    if seeds < 1 or args.iterations < 1:
        parser.error("--seeds and --iterations must be >= 1")
    try:
        LockstepSettings(iteration_period_s=args.iteration_period, camera_rate_hz=args.camera_rate)
    except ValueError as error:
        parser.error(f"--iteration-period / --camera-rate: {error}")
    if args.scenario is not None and not args.scenario.is_file():
        parser.error(f"--scenario {args.scenario}: no such file")
    try:
        overrides = parse_overrides(args.set)
    except ValueError as error:
        parser.error(str(error))

    from tqdm import tqdm

    started = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    prepared: list[tuple[int, Path, Any]] = []
    if args.rooms is not None:
        velocity = float(_node_values(args.config, overrides, "planner_node")["velocity_mps"])
        prepared = prepare_rooms(args.room_seed, args.rooms, args.out, velocity, args.texture)
        total = len(strategies) * sum(room_iterations(route, args.iterations, args.walk, args.iteration_period)
                                      for _seed, _path, route in prepared)
    else:
        if args.texture is not None:
            args.scenario = with_texture(args.scenario, args.texture, args.out / "scenarios")
        total = len(strategies) * seeds * args.iterations  # walking: the route may need more (bar grows)
    bar = tqdm(total=total, unit="iteration", disable=args.no_progress, file=sys.stderr)

    def progress(strategy: str, seed: int, record: IterationRecord) -> None:
        bar.set_postfix_str(f"{strategy} {'room' if prepared else 'seed'} {seed} H={record.path_entropy_bits:.3f}")
        bar.update(1)

    try:
        if prepared:
            results, info = run_rooms(prepared, strategies, args.iterations, args.walk, args.iteration_period,
                                      args.camera_rate, args.config, overrides, progress, args.after_goal, args.out,
                                      args.jobs)
        else:
            results, info = run_experiment(args.scenario, strategies, seeds, args.iterations, args.walk,
                                           args.iteration_period, args.camera_rate, args.config, overrides,
                                           progress, args.after_goal, args.out, args.jobs)
    except Exception as error:  # a stage timed out, a node rejected its configuration, ...
        bar.close()
        print(f"gaze-nav-experiment: error: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        bar.close()
        print("gaze-nav-experiment: interrupted: no summary written", file=sys.stderr)
        return 130
    bar.close()
    wall = time.perf_counter() - started
    if prepared:
        length = max([args.iterations] + [len(r.path_entropy) for r in results])
        summary = summarize(results, "rooms", length, 1,
                            {**info, "room_seed": args.room_seed, "room_count": args.rooms,
                             "texture": args.texture or "ideal", "wall_time_s": round(wall, 1)}, rooms=True)
    else:
        scenario_name = info.pop("scenario_name", "unknown")
        summary = summarize(results, scenario_name, info.pop("iterations"), seeds,
                            {**info, "texture": info.get("texture", "ideal"), "wall_time_s": round(wall, 1)})
    with open(args.out / "summary.json", "w", encoding="utf-8") as stream:
        json.dump(summary, stream, indent=1, allow_nan=False)
    plot_path_entropy(summary, args.out / "path_entropy.png")
    written = [args.out / "summary.json", args.out / "path_entropy.png"]
    if prepared:
        plot_rooms(summary, args.out / "rooms.png")
        written.append(args.out / "rooms.png")
    print(format_report(summary))
    print(f"wrote {', '.join(str(p) for p in written)} in {wall:.0f} s")
    return 0


def format_report(summary: Mapping[str, Any]) -> str:
    """A few lines per strategy: entropy at the first iterations, collisions, goal reached (and, walking,
    the time-to-goal ratio; in generated rooms, one line per room)."""
    iterations = int(summary["iterations"])
    rooms = summary["scenario"] == "rooms"
    if rooms:
        head = f"{len(summary.get('rooms', []))} generated rooms from seed {summary.get('room_seed')}"
    else:
        head = f"scenario {summary['scenario']}, {summary['seeds']} seeds x {iterations} iterations"
    lines = [head + (", walking" if summary.get("walk") else "")]
    truth = summary.get("planner_on_truth_ratio") or {}
    if truth.get("n"):
        lines.append(f"  the planner on the ground truth (every cell seen): its path's time / GT route median "
                     f"{truth['median']:.2f} p90 {truth['p90']:.2f}")
    for name, data in summary["strategies"].items():
        def at(iteration: int, data: Mapping[str, Any] = data) -> str:
            values = data["path_entropy_mean"]
            if iteration > len(values) or values[iteration - 1] is None:
                return "-"
            return f"{values[iteration - 1]:.3f}"

        def swept_at(iteration: int, data: Mapping[str, Any] = data) -> str:
            values = data.get("swept_entropy_mean") or []
            if iteration > len(values) or values[iteration - 1] is None:
                return "-"
            return f"{values[iteration - 1]:.3f}"

        ratio = data.get("time_to_goal_ratio") or {}
        decide = data.get("gaze_decision_time_s") or {}
        decide_text = "" if not decide.get("n") else (f" | decision p50 {1e3 * decide['p50']:.1f} ms p99 "
                                                       f"{1e3 * decide['p99']:.1f} ms")
        timing = ""
        if summary.get("walk") and ratio.get("n"):
            timing = f" | time to goal / GT route median {ratio['median']:.2f} p90 {ratio['p90']:.2f}"
            versus = data.get("time_to_goal_vs_truth_plan") or {}
            if versus.get("n"):
                timing += f" (/ planner on the ground truth median {versus['median']:.2f} p90 {versus['p90']:.2f})"
        lines.append(
            f"  {name:7s} mean path entropy i1 {at(1)} i3 {at(3)} i7 {at(7)} i{iterations} "
            f"{at(iterations)} | swept i3 {swept_at(3)} i7 {swept_at(7)} i{iterations} {swept_at(iterations)}"
            f" | final path collides {data['final_path_collides']}"
            f" | walk collisions {data['walk_collisions']} | reached goal {data['reached_goal']}"
            f" of {data.get('solvable', '?')} solvable{timing}"
            f" | iterations without a path {sum(data['no_path_iterations'])}{decide_text}")
        for room in data.get("rooms", []):
            ratio_text = "-" if room["time_to_goal_ratio"] is None else f"{room['time_to_goal_ratio']:.2f}"
            lines.append(
                f"    room {room['seed']:3d}: GT {room['gt_length_m']} m / {room['gt_time_s']} s, "
                f"{room['iterations']} iterations, reached {room['reached']} (ratio {ratio_text}), "
                f"collided {room['collided']}"
                + (f" at iteration {room['first_collision_iteration']} with "
                   + ",".join(c["type"] for c in room["collided_with"]) if room["collided"] else "")
                + f", no path {room['no_path_iterations']}, status {room['plan_status_counts']}")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
