"""The walks of experiment runs drawn over their room's ground truth: where each robot went, where it
looked, where it walked into something.

``python -m gaze_nav.tools.walk_figure --scenario ROOM.yaml --run runs/active_0.json [--run ...] --out F.png``
draws the room (walls, obstacle footprints; obstacles below the robot's height filled, taller ones only
outlined), the start and the goal, and for every run (the per-iteration records ``gaze-nav-experiment``
writes under ``runs/``) the robot's base position at each iteration, its gaze targets, and the iteration
where the ground truth first saw its footprint overlap an obstacle (a red cross). Used for the failure
cases in the README.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["main", "plot_walks"]


def plot_walks(scenario: Any, runs: Sequence[tuple[str, Sequence[dict[str, Any]]]], out: Path,
               title: str | None = None) -> Path:
    """Draw ``runs`` (label, iteration records) over ``scenario`` into ``out`` (PNG); returns ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon, Rectangle

    from gaze_nav.sim.scene import ROBOT_FOOTPRINT_M, ROBOT_HEIGHT_M

    fig, ax = plt.subplots(figsize=(7.0, 6.4))
    (cx, cy), (sx, sy) = scenario.room_center_m, scenario.room_size_m
    ax.add_patch(Rectangle((cx - sx / 2, cy - sy / 2), sx, sy, fill=False, lw=2.0, color="0.2"))
    for obstacle in scenario.obstacles:
        low = obstacle.bottom_m < ROBOT_HEIGHT_M
        style = dict(facecolor="0.55" if low else "none", edgecolor="0.3", lw=1.0, alpha=0.8)
        if obstacle.type == "cylinder":
            ax.add_patch(Circle(tuple(obstacle.center_m[:2]), obstacle.radius_m, **style))
        else:
            ax.add_patch(Polygon(obstacle.footprint_corners(), closed=True, **style))
        ax.text(obstacle.center_m[0], obstacle.center_m[1], obstacle.type, fontsize=6, ha="center", va="center")
    x0, y0, _ = scenario.robot_start
    ax.plot([x0], [y0], marker="s", color="k", ms=8, label="start")
    ax.plot([scenario.goal[0]], [scenario.goal[1]], marker="*", color="gold", mec="k", ms=16, label="goal")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (label, records) in enumerate(runs):
        colour = colours[k % len(colours)]
        poses = np.array([r["base_pose"] for r in records if r.get("base_pose") is not None], dtype=float)
        if len(poses):
            reached = any(r.get("reached_goal") for r in records)
            ax.plot(poses[:, 0], poses[:, 1], "-o", color=colour, ms=2.5, lw=1.2,
                    label=f"{label} ({'reached' if reached else 'not reached'}, {len(records)} iterations)")
            last = poses[-1]
            half = ROBOT_FOOTPRINT_M / 2.0
            corners = np.array([[half, half], [-half, half], [-half, -half], [half, -half]])
            c, s = math.cos(last[2]), math.sin(last[2])
            ax.add_patch(Polygon(corners @ np.array([[c, -s], [s, c]]).T + last[:2], closed=True, fill=False,
                                 ls="--", lw=0.8, edgecolor=colour))
        gazes = np.array([r["gaze_target"][:2] for r in records if r.get("gaze_target")], dtype=float)
        if len(gazes):
            ax.plot(gazes[:, 0], gazes[:, 1], "x", color=colour, ms=4, alpha=0.7)
        hit = next((r for r in records if r.get("collided")), None)
        if hit is not None and hit.get("base_pose") is not None:
            ax.plot([hit["base_pose"][0]], [hit["base_pose"][1]], marker="X", color="red", mec="k", ms=12)
            ax.annotate(f"collision, iteration {hit['index']}", hit["base_pose"][:2], fontsize=7,
                        xytext=(5, -12), textcoords="offset points", color="red")
    ax.set_aspect("equal")
    ax.set_xlim(cx - sx / 2 - 0.2, cx + sx / 2 + 0.2)
    ax.set_ylim(cy - sy / 2 - 0.2, cy + sy / 2 + 0.2)
    ax.set_xlabel("x [m] (odom)")
    ax.set_ylabel("y [m] (odom)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(title or f"{scenario.name}: base position per iteration (x: gaze targets)", fontsize=9)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gaze_nav.tools.walk_figure``."""
    from gaze_nav.sim.scenario import load_scenario

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, required=True, help="the room's scenario YAML")
    parser.add_argument("--run", type=Path, action="append", required=True,
                        help="a run's iteration records (runs/<strategy>_<seed>.json); repeatable")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    parser.add_argument("--title", default=None)
    args = parser.parse_args(argv)
    runs = [(path.stem, json.loads(path.read_text())) for path in args.run]
    print(plot_walks(load_scenario(args.scenario), runs, args.out, args.title))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
