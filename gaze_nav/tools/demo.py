"""The demo (``scripts/demo`` → ``python -m gaze_nav.tools.demo``): the simulated KOBIAN walks to the
paper's target, gazing where its map is uncertain; then the paper's figures from the recording.

1. runs ``gaze-nav-bringup`` (:mod:`gaze_nav.tools.bringup`: the five nodes as separate processes) on
   the scenario (default: the installed ``paper.yaml``) with ``--walk`` and ``--record OUT/bag``, under a
   :class:`~gaze_nav.tools.supervisor.Supervisor` (its own process group; SIGINT, bounded wait,
   escalation: nothing is left behind), for at most ``--duration`` seconds, or until the robot has
   reached the goal (``/odom`` within 0.3 m of it) and stood there ``--settle`` seconds;
2. watches the run from this process: ``/odom`` (distance to the goal, the walked trajectory),
   ``/diagnostics`` (the mock driver's ground truth ``collided`` / ``reached_goal``) and
   ``/gaze/path_entropy``;
3. writes the figures (:func:`gaze_nav.tools.figures.render_figures`) to ``OUT/figures``;
4. prints a short summary: goal reached or not, any collision (the simulator's ground truth, and the
   walked ``/odom`` trajectory's footprint against the scenario's obstacles), the mean path entropy of
   the first iterations, where the files are; also written as ``OUT/demo_summary.json``.

Exit status 0 when the bringup stopped cleanly and the figures were written.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["DemoMonitor", "build_parser", "main"]

#: How many of the first path-entropy values the summary averages.
FIRST_ITERATIONS = 8
#: Goal tolerance of "reached" [m] (the simulator's and the planner's).
GOAL_TOLERANCE_M = 0.3


class DemoMonitor:
    """Listens to the running graph from this process (own context): odometry, ground truth, entropy."""

    def __init__(self, goal_xy_m: tuple[float, float]) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from std_msgs.msg import Float32

        from gaze_nav.ros.qos import RELIABLE_QOS

        self.goal = goal_xy_m
        self.trajectory: list[tuple[float, float, float]] = []
        self.entropies: list[float] = []
        self.ground_truth: dict[str, str] = {}
        self.reached_since: float | None = None
        self._lock = threading.Lock()
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node("gaze_nav_demo_monitor", context=self.context)
        self.node.create_subscription(Odometry, "/odom", self._on_odom, 10)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        self.node.create_subscription(Float32, "/gaze/path_entropy", lambda m: self.entropies.append(m.data),
                                      RELIABLE_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_odom(self, msg: Any) -> None:
        from gaze_nav.geometry import quat_to_matrix, yaw_of

        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        pose = (float(p.x), float(p.y), yaw_of(quat_to_matrix(q.x, q.y, q.z, q.w)))
        with self._lock:
            if not self.trajectory or pose != self.trajectory[-1]:
                self.trajectory.append(pose)
            if self.distance_to_goal() <= GOAL_TOLERANCE_M:
                self.reached_since = self.reached_since or time.monotonic()
            else:
                self.reached_since = None

    def _on_diagnostics(self, msg: Any) -> None:
        from gaze_nav.ros.diagnostics import diagnostic_values

        for values in diagnostic_values(msg).values():
            if "collided" in values:
                with self._lock:
                    self.ground_truth.update({k: values[k] for k in ("collided", "reached_goal") if k in values})

    def distance_to_goal(self) -> float:
        """Distance [m] of the newest /odom pose to the goal (inf before the first)."""
        if not self.trajectory:
            return math.inf
        x, y, _ = self.trajectory[-1]
        return math.hypot(x - self.goal[0], y - self.goal[1])

    def spin_once(self, timeout_s: float) -> None:
        """Process callbacks for up to ``timeout_s``."""
        self.executor.spin_once(timeout_sec=timeout_s)

    def close(self) -> None:
        """Destroy the node, the executor and the context."""
        import rclpy

        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
        self.context.destroy()


def trajectory_collides(scene: Any, trajectory: Sequence[tuple[float, float, float]]) -> bool:
    """True when the walked trajectory's swept footprint overlaps an obstacle (see ``path_collides``)."""
    import numpy as np

    from gaze_nav.tools.experiment import path_collides

    return path_collides(scene, np.asarray(trajectory, dtype=float).reshape(-1, 3))


def build_parser() -> argparse.ArgumentParser:
    """The demo's command line."""
    parser = argparse.ArgumentParser(
        prog="gaze-nav-demo",
        description="The simulated KOBIAN walks to the paper's target with active gaze; records a bag, "
                    "writes the paper's figures and prints a summary.")
    parser.add_argument("--out", type=Path, default=Path("demo_output"),
                        help="output directory (default: ./demo_output; its bag/ and figures/ are replaced)")
    parser.add_argument("--scenario", type=Path, default=None, help="scenario file (default: paper.yaml)")
    parser.add_argument("--strategy", choices=("active", "target", "random"), default="active")
    parser.add_argument("--duration", type=float, default=150.0, metavar="S",
                        help="stop the run after S seconds at the latest (default 150)")
    parser.add_argument("--settle", type=float, default=3.0, metavar="S",
                        help="once at the goal, keep running this long before stopping (default 3)")
    return parser


def _bringup_argv(args: argparse.Namespace, scenario: Path, bag: Path, logs: Path) -> list[str]:
    return [sys.executable, "-m", "gaze_nav.tools.bringup", "--scenario", str(scenario), "--walk",
            "--strategy", args.strategy, "--duration", f"{args.duration:g}", "--record", str(bag),
            "--log-dir", str(logs), "--status-period", "10"]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; returns 0 when the bringup stopped cleanly and the figures were written."""
    args = build_parser().parse_args(argv)
    if not args.duration > 0:
        print("gaze-nav-demo: --duration must be positive", file=sys.stderr)
        return 2
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from gaze_nav.sim.scenario import default_scenario_path, load_scenario
    from gaze_nav.sim.scene import Scene
    from gaze_nav.tools.supervisor import Supervisor

    started = time.monotonic()
    scenario_path = Path(args.scenario or default_scenario_path()).resolve()
    scenario = load_scenario(scenario_path)
    out = args.out.resolve()
    bag, figures_dir, logs = out / "bag", out / "figures", out / "logs"
    for old in (bag, figures_dir):
        if old.exists():
            shutil.rmtree(old)
    out.mkdir(parents=True, exist_ok=True)
    print(f"gaze_nav demo: scenario {scenario.name} ({scenario_path}), goal {scenario.goal}, strategy "
          f"{args.strategy}, at most {args.duration:g} s, output {out}", flush=True)

    monitor = DemoMonitor(scenario.goal)
    stop_reason = "the bringup ended (its --duration)"
    bringup_status: int | None = None
    log = open(out / "bringup.log", "w", encoding="utf-8")
    supervisor = Supervisor(sigint_timeout_s=30.0)
    try:
        with supervisor.forward_signals():
            process = supervisor.start("gaze-nav-bringup", _bringup_argv(args, scenario_path, bag, logs),
                                       stdout=log, stderr=log)
            next_status = time.monotonic() + 10.0
            while process.poll() is None:
                monitor.spin_once(0.1)
                now = time.monotonic()
                if supervisor.stop_requested.is_set():
                    stop_reason = f"{supervisor.received_signal or 'a signal'} received"
                    break
                if monitor.reached_since is not None and now - monitor.reached_since >= args.settle:
                    stop_reason = f"goal reached ({monitor.distance_to_goal():.2f} m from it)"
                    break
                if now >= next_status:
                    entropy = f"{monitor.entropies[-1]:.3f}" if monitor.entropies else "-"
                    print(f"[{now - started:6.1f} s] {monitor.distance_to_goal():.2f} m to the goal, "
                          f"{len(monitor.entropies)} path entropies (last {entropy})", flush=True)
                    next_status = now + 10.0
            print(f"stopping: {stop_reason}", flush=True)
            results = supervisor.stop()
            bringup_status = results[0].returncode if results else None
    finally:
        supervisor.stop()
        monitor.close()
        log.close()
    clean = supervisor.all_clean()
    run_s = time.monotonic() - started

    figures: dict[str, Any] | None = None
    figures_error = None
    try:
        from gaze_nav.tools.figures import render_figures

        figures = render_figures(bag, figures_dir)
    except Exception as error:  # report it; the summary still says what happened
        figures_error = f"{type(error).__name__}: {error}"

    scene = Scene.from_scenario(scenario)
    walked_into = trajectory_collides(scene, monitor.trajectory) if monitor.trajectory else False
    first = monitor.entropies[:FIRST_ITERATIONS]
    summary = {
        "scenario": scenario.name,
        "strategy": args.strategy,
        "stop_reason": stop_reason,
        "goal_reached": monitor.distance_to_goal() <= GOAL_TOLERANCE_M,
        "final_distance_to_goal_m": round(monitor.distance_to_goal(), 3),
        "collision_ground_truth": monitor.ground_truth.get("collided"),
        "collision_odom_footprint": walked_into,
        "path_entropy_first_iterations_mean": round(sum(first) / len(first), 4) if first else None,
        "path_entropy_values": len(monitor.entropies),
        "path_entropy_last": round(monitor.entropies[-1], 4) if monitor.entropies else None,
        "bringup_exit_status": bringup_status,
        "all_processes_clean": clean,
        "run_wall_time_s": round(run_s, 1),
        "total_wall_time_s": round(time.monotonic() - started, 1),
        "bag": str(bag),
        "figures": figures["files"] if figures else None,
        "figures_error": figures_error,
        "logs": str(logs),
    }
    with open(out / "demo_summary.json", "w", encoding="utf-8") as stream:
        json.dump(summary, stream, indent=1)
    _print_summary(summary)
    return 0 if clean and figures is not None else 1


def _print_summary(summary: dict[str, Any]) -> None:
    collided = summary["collision_ground_truth"]
    lines = [
        "",
        "=== gaze_nav demo summary ===",
        f"goal reached:       {'yes' if summary['goal_reached'] else 'no'} "
        f"({summary['final_distance_to_goal_m']} m from the goal; {summary['stop_reason']})",
        f"collision:          simulator ground truth {collided if collided is not None else 'unknown'}, "
        f"walked footprint vs obstacles {'yes' if summary['collision_odom_footprint'] else 'no'}",
        f"path entropy:       mean {summary['path_entropy_first_iterations_mean']} bit over the first "
        f"{min(FIRST_ITERATIONS, summary['path_entropy_values'])} iterations, last "
        f"{summary['path_entropy_last']} ({summary['path_entropy_values']} values)",
        f"processes:          {'all exited cleanly' if summary['all_processes_clean'] else 'NOT all clean'}",
        f"bag:                {summary['bag']}",
        "figures:            " + (", ".join(summary["figures"].values()) if summary["figures"]
                                  else str(summary["figures_error"])),
        f"node logs:          {summary['logs']}",
        f"wall time:          {summary['total_wall_time_s']} s (run {summary['run_wall_time_s']} s)",
    ]
    print("\n".join(lines), flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
