"""``gaze-nav-experiment``: the paper's comparison (Fig. 8, 9) as deterministic lockstep runs.

For every strategy (``active``, ``target``, ``random``) and seed ``0 .. N-1`` it runs the whole graph
in this process (:class:`gaze_nav.tools.lockstep.LockstepGraph`, mock driver) for ``K`` iterations and
writes to ``--out DIR``. An *iteration* is the occupancy node's: ``--iteration-period`` seconds of
simulated camera time (default 1 s), whose stereo pairs (``--camera-rate``, default 5 Hz: 5 pairs; the
first iteration has one) are all integrated; its last pair closes it and stamps the map, which is then
planned on and, on the gaze schedule, gazed at.

``summary.json``
    ``{"scenario", "iterations", "seeds", "strategies": {name: {...}}}`` with, per strategy:
    ``path_entropy_median`` (one value per iteration: the median over seeds of ``/gaze/path_entropy``,
    the mean cell entropy along the planned path [bit]; ``null`` where no seed had a path),
    ``path_entropy_runs`` (per seed, per iteration; ``null`` = no path that iteration),
    ``final_path_collides`` (seeds whose final planned path, swept with the robot's 0.60 m square
    footprint, overlaps a ground-truth obstacle or wall: :func:`path_collides`),
    ``walk_collisions`` (with ``--walk``: seeds whose executed footprint overlapped an obstacle, the
    simulator's ground truth; 0 without walking), ``reached_goal`` (with ``--walk``: seeds whose robot
    ended within 0.3 m of the goal; without: seeds whose final plan reaches the goal).
    Also recorded: ``path_entropy_mean`` per iteration, ``final_plan_status`` per seed,
    ``no_path_iterations`` per seed (iterations whose plan was empty or missing), and the run settings
    (``walk``, ``iteration_period_s``, ``camera_rate_hz``, ``first_gaze_update``, ``gaze_period``,
    ``overrides``).
``path_entropy.png``
    the paper's Fig. 9: median path entropy vs iteration per strategy, the seeds' range shaded, the
    gaze-decision iterations marked.

The seed drives the simulator's image noise and the random baseline. The first gaze iteration and the
gaze period are the parameters file's (paper: 3 and 4), in iterations. Same command, same numbers.

Example::

    gaze-nav-experiment --scenario config/scenarios/paper.yaml --strategies active,target,random \\
        --seeds 10 --iterations 20 --out results/
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gaze_nav.tools.lockstep import IterationRecord, LockstepGraph, LockstepSettings, default_config_path

__all__ = [
    "RunResult",
    "build_parser",
    "main",
    "parse_overrides",
    "path_collides",
    "plot_path_entropy",
    "run_experiment",
    "summarize",
]

STRATEGIES = ("active", "target", "random")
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
    """One (strategy, seed) run, reduced to what the summary needs."""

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

    @classmethod
    def from_records(cls, strategy: str, seed: int, records: Sequence[IterationRecord], scene: Any,
                     walk: bool, footprint_m: float, wall_time_s: float) -> RunResult:
        """Reduce a run's records: the final path is the newest one the planner published."""
        planned = [r for r in records if r.path_poses is not None]
        final = planned[-1] if planned else None
        final_path = None if final is None else final.path_poses
        status = "none" if final is None else final.plan_status
        last = records[-1]
        reached = last.reached_goal if walk else (final is not None and status == "reached")
        return cls(
            strategy=strategy, seed=seed, path_entropy=[r.path_entropy_bits for r in records],
            final_path=final_path, final_plan_status=status,
            final_path_collides=path_collides(scene, final_path, footprint_m),
            walk_collided=bool(walk and last.collided), reached_goal=bool(reached),
            no_path_iterations=sum(1 for r in records if r.path_poses is None or len(r.path_poses) == 0),
            wall_time_s=wall_time_s,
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


def summarize(results: Sequence[RunResult], scenario_name: str, iterations: int, seeds: int,
              extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The ``summary.json`` document of a set of runs (the issue's schema, plus the documented extras)."""
    strategies: dict[str, Any] = {}
    for name in dict.fromkeys(r.strategy for r in results):
        runs = [r for r in results if r.strategy == name]
        matrix = np.array([r.path_entropy for r in runs], dtype=float).reshape(len(runs), iterations)
        strategies[name] = {
            "path_entropy_median": _column_stat(matrix, np.median),
            "path_entropy_runs": [[_json_number(v) for v in row] for row in matrix],
            "final_path_collides": sum(r.final_path_collides for r in runs),
            "walk_collisions": sum(r.walk_collided for r in runs),
            "reached_goal": sum(r.reached_goal for r in runs),
            "path_entropy_mean": _column_stat(matrix, np.mean),
            "final_plan_status": [r.final_plan_status for r in runs],
            "no_path_iterations": [r.no_path_iterations for r in runs],
            "wall_time_s": round(sum(r.wall_time_s for r in runs), 2),
        }
    summary: dict[str, Any] = {"scenario": scenario_name, "iterations": iterations, "seeds": seeds,
                               "strategies": strategies}
    summary.update(extra or {})
    return summary


def plot_path_entropy(summary: Mapping[str, Any], path: Path) -> None:
    """Fig. 9: median path entropy vs iteration per strategy, the seeds' min–max range shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=120)
    iterations = int(summary["iterations"])
    x = np.arange(1, iterations + 1)
    colors = {"active": "tab:blue", "target": "tab:green", "random": "tab:red"}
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
    """``NODE.PARAM=VALUE`` items (VALUE in YAML syntax) → ``{node: {param: value}}``.

    Raises ValueError naming the malformed item.
    """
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
        out.setdefault(node, {})[name] = value
    return out


def gaze_schedule(config: Path | None, overrides: Mapping[str, Mapping[str, Any]] | None) -> tuple[int, int]:
    """``(first_gaze_update, gaze_period)`` in iterations: the parameters file's, or the overrides'."""
    with open(config or default_config_path(), encoding="utf-8") as stream:
        values = dict((yaml.safe_load(stream) or {}).get("gaze_node", {}).get("ros__parameters", {}))
    values.update((overrides or {}).get("gaze_node", {}))
    return int(values.get("first_gaze_update", 3)), int(values.get("gaze_period", 4))


def run_experiment(scenario: Path | None, strategies: Sequence[str], seeds: int, iterations: int,
                   walk: bool = False, iteration_period_s: float = 1.0, camera_rate_hz: float = 5.0,
                   config: Path | None = None, overrides: Mapping[str, Mapping[str, Any]] | None = None,
                   progress: Callable[[str, int, IterationRecord], None] | None = None,
                   ) -> tuple[list[RunResult], dict[str, Any]]:
    """Run every (strategy, seed) for ``iterations`` iterations; returns the results and the run settings
    (for the summary).

    One iteration (the paper's: map, plan, gaze decision) spans ``iteration_period_s`` of simulated
    time and integrates ``iteration_period_s * camera_rate_hz`` stereo pairs (the first iteration: one);
    the gaze schedule (``first_gaze_update``, ``gaze_period``) counts these iterations.
    """
    first, period = gaze_schedule(config, overrides)
    node_overrides = {node: dict(values) for node, values in (overrides or {}).items()}
    results: list[RunResult] = []
    info: dict[str, Any] = {"walk": walk, "iteration_period_s": iteration_period_s,
                            "camera_rate_hz": camera_rate_hz, "first_gaze_update": first, "gaze_period": period,
                            "overrides": {n: dict(v) for n, v in (overrides or {}).items()}}
    for strategy in strategies:
        for seed in range(seeds):
            settings = LockstepSettings(scenario=scenario, strategy=strategy, seed=seed, walk=walk,
                                        iteration_period_s=iteration_period_s, camera_rate_hz=camera_rate_hz,
                                        config=config, overrides=node_overrides)
            started = time.perf_counter()

            def on_iteration(record: IterationRecord, s: str = strategy, seed_: int = seed) -> None:
                if progress is not None:
                    progress(s, seed_, record)

            with LockstepGraph(settings) as graph:
                info.setdefault("scenario_name", graph.scenario.name)
                footprint = float(graph.nodes["planner_node"].params["footprint_m"])
                records = graph.run(iterations, on_iteration)
                scene = graph.simulator.scene
            results.append(RunResult.from_records(strategy, seed, records, scene, walk, footprint,
                                                  time.perf_counter() - started))
    return results, info


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``gaze-nav-experiment``."""
    parser = argparse.ArgumentParser(
        prog="gaze-nav-experiment",
        description="Deterministic lockstep runs of the whole pipeline: path entropy per iteration per "
                    "strategy (paper Fig. 9), collisions, goal reached.")
    parser.add_argument("--scenario", type=Path, default=None,
                        help="scenario file (default: the installed config/scenarios/paper.yaml)")
    parser.add_argument("--strategies", default=",".join(STRATEGIES),
                        help="comma-separated gaze strategies (default: active,target,random)")
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 per strategy (default 10)")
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
    if args.seeds < 1 or args.iterations < 1:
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

    total = len(strategies) * args.seeds * args.iterations
    bar = tqdm(total=total, unit="iteration", disable=args.no_progress, file=sys.stderr)

    def progress(strategy: str, seed: int, record: IterationRecord) -> None:
        bar.set_postfix_str(f"{strategy} seed {seed} H={record.path_entropy_bits:.3f}")
        bar.update(1)

    started = time.perf_counter()
    try:
        results, info = run_experiment(args.scenario, strategies, args.seeds, args.iterations, args.walk,
                                       args.iteration_period, args.camera_rate, args.config, overrides,
                                       progress)
    except Exception as error:  # a stage timed out, a node rejected its configuration, ...
        bar.close()
        print(f"gaze-nav-experiment: error: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    bar.close()
    wall = time.perf_counter() - started
    scenario_name = info.pop("scenario_name", "unknown")
    summary = summarize(results, scenario_name, args.iterations, args.seeds,
                        {**info, "wall_time_s": round(wall, 1)})
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "summary.json", "w", encoding="utf-8") as stream:
        json.dump(summary, stream, indent=1)
    plot_path_entropy(summary, args.out / "path_entropy.png")
    print(format_report(summary))
    print(f"wrote {args.out / 'summary.json'} and {args.out / 'path_entropy.png'} in {wall:.0f} s")
    return 0


def format_report(summary: Mapping[str, Any]) -> str:
    """A few lines per strategy: entropy at the first iterations, collisions, goal reached."""
    iterations = int(summary["iterations"])
    lines = [f"scenario {summary['scenario']}, {summary['seeds']} seeds x {iterations} iterations"
             + (", walking" if summary.get("walk") else "")]
    for name, data in summary["strategies"].items():
        def at(iteration: int, data: Mapping[str, Any] = data) -> str:
            values = data["path_entropy_mean"]
            if iteration > len(values) or values[iteration - 1] is None:
                return "-"
            return f"{values[iteration - 1]:.3f}"

        lines.append(
            f"  {name:7s} mean path entropy i1 {at(1)} i3 {at(3)} i7 {at(7)} i{iterations} "
            f"{at(iterations)} | final path collides {data['final_path_collides']}"
            f" | walk collisions {data['walk_collisions']} | reached goal {data['reached_goal']}"
            f" | iterations without a path {sum(data['no_path_iterations'])}")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
