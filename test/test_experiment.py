"""gaze-nav-experiment: the footprint sweep against ground truth, the summary schema and numbers, the CLI."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gaze_nav.sim.rooms import generate_room, ground_truth_route
from gaze_nav.sim.scenario import load_scenario, parse_scenario
from gaze_nav.sim.scene import Scene
from gaze_nav.tools.experiment import (
    RunResult,
    main,
    parse_overrides,
    path_collides,
    plot_path_entropy,
    plot_rooms,
    room_iterations,
    summarize,
)
from gaze_nav.tools.lockstep import IterationRecord

#: The checkout (the subprocesses of the worker-pool tests import gaze_nav from it).
ROOT = Path(__file__).resolve().parents[1]

#: A 6 m room with one 0.40 m box at (2, 0): a robot (0.60 m square) passing it at y = 0 hits it.
ROOM = parse_scenario({
    "name": "one_box", "room": {"size_m": [6.0, 6.0]}, "robot": {"x": 0.0, "y": 0.0}, "goal": {"x": 2.5, "y": 0.0},
    "obstacles": [{"type": "box", "center": [2.0, 0.0, 0.15], "size": [0.40, 0.40, 0.30]}],
})


def _line(x0: float, y0: float, x1: float, y1: float, n: int = 11) -> np.ndarray:
    yaw = math.atan2(y1 - y0, x1 - x0)
    return np.column_stack([np.linspace(x0, x1, n), np.linspace(y0, y1, n), np.full(n, yaw)])


def test_path_through_the_box_collides_and_a_path_beside_it_does_not() -> None:
    scene = Scene.from_scenario(ROOM)
    assert path_collides(scene, _line(0.0, 0.0, 1.0, 0.0)) is False  # stops 0.70 m before the box's face
    assert path_collides(scene, _line(0.0, 0.0, 2.6, 0.0)) is True
    # the footprint's half side (0.30) + the box's half side (0.20) = 0.50: at y = 0.55 it passes, at 0.45 not
    assert path_collides(scene, _line(0.0, 0.55, 2.6, 0.55)) is False
    assert path_collides(scene, _line(0.0, 0.45, 2.6, 0.45)) is True


def test_the_sweep_between_poses_is_checked_not_only_the_poses() -> None:
    scene = Scene.from_scenario(ROOM)
    # two poses on either side of the box, 1.4 m apart: neither overlaps, the segment between them does
    poses = np.array([[1.2, 0.0, 0.0], [2.6, 0.0, 0.0]])
    assert not scene.footprint_overlaps(*poses[0]) and not scene.footprint_overlaps(*poses[1])
    assert path_collides(scene, poses) is True


def test_no_path_crosses_nothing_and_walls_count() -> None:
    scene = Scene.from_scenario(ROOM)
    assert path_collides(scene, None) is False
    assert path_collides(scene, np.zeros((0, 3))) is False
    assert path_collides(scene, _line(0.0, -2.0, 0.0, -2.8)) is True  # the footprint reaches the wall at y = -3


def _result(strategy: str, seed: int, entropy: list[float], collides: bool = False, reached: bool = True,
            walked_into: bool = False) -> RunResult:
    return RunResult(strategy=strategy, seed=seed, path_entropy=entropy, final_path=None,
                     final_plan_status="reached" if reached else "no_path", final_path_collides=collides,
                     walk_collided=walked_into, reached_goal=reached, no_path_iterations=0, wall_time_s=1.0)


def test_summary_has_the_issue_schema_and_exact_statistics() -> None:
    nan = math.nan
    results = [
        _result("active", 0, [1.0, 0.5, 0.25]),
        _result("active", 1, [1.0, 0.7, nan], collides=True),
        _result("active", 2, [1.0, 0.3, 0.35], walked_into=True),
        _result("random", 0, [nan, nan, 0.9], reached=False),
    ]
    summary = summarize(results, "paper", iterations=3, seeds=3)
    assert (summary["scenario"], summary["iterations"], summary["seeds"]) == ("paper", 3, 3)
    assert list(summary["strategies"]) == ["active", "random"]
    active = summary["strategies"]["active"]
    assert active["path_entropy_median"] == [1.0, 0.5, 0.3]  # NaN ignored: median(0.25, 0.35)
    assert active["path_entropy_mean"] == [1.0, 0.5, 0.3]
    assert active["path_entropy_runs"][1] == [1.0, 0.7, None]  # NaN -> null in JSON
    assert (active["final_path_collides"], active["walk_collisions"], active["reached_goal"]) == (1, 1, 3)
    random = summary["strategies"]["random"]
    assert random["path_entropy_median"] == [None, None, 0.9]
    assert random["reached_goal"] == 0
    json.dumps(summary, allow_nan=False)  # strict JSON


def test_summary_reports_both_entropy_metrics_at_3_7_11_20_and_the_decision_times() -> None:
    nan = math.nan
    centre = [1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.3, 0.3, 0.2] + [0.1] * 9
    runs = [
        RunResult(strategy="info_gain", seed=0, path_entropy=centre, final_path=None, final_plan_status="reached",
                  final_path_collides=False, walk_collided=False, reached_goal=True, no_path_iterations=0,
                  wall_time_s=1.0, swept_entropy=[v + 0.1 for v in centre], decision_times_s=[0.01, 0.03]),
        RunResult(strategy="info_gain", seed=1, path_entropy=centre[:7], final_path=None,
                  final_plan_status="reached", final_path_collides=False, walk_collided=False, reached_goal=True,
                  no_path_iterations=0, wall_time_s=1.0, swept_entropy=[nan] * 6 + [0.9],
                  decision_times_s=[0.05]),
    ]
    summary = summarize(runs, "paper", iterations=20, seeds=2)
    data = summary["strategies"]["info_gain"]
    assert data["swept_entropy_median"][:2] == [1.1, 1.0]  # the second run has no swept value there
    assert data["swept_entropy_runs"][1][6] == 0.9 and data["swept_entropy_runs"][1][7] is None
    assert data["entropy_at"] == {
        "3": {"centre_median": 0.8, "centre_mean": 0.8, "swept_median": 0.9, "swept_mean": 0.9},
        "7": {"centre_median": 0.4, "centre_mean": 0.4, "swept_median": 0.7, "swept_mean": 0.7},
        "11": {"centre_median": 0.2, "centre_mean": 0.2, "swept_median": 0.3, "swept_mean": 0.3},
        "20": {"centre_median": 0.1, "centre_mean": 0.1, "swept_median": 0.2, "swept_mean": 0.2},
    }
    times = data["gaze_decision_time_s"]
    assert (times["p50"], times["max"], times["n"]) == (0.03, 0.05, 3)
    assert times["p99"] == pytest.approx(float(np.percentile([0.01, 0.03, 0.05], 99)), abs=1e-6)
    assert summarize(runs[:0] + [_result("active", 0, [1.0])], "paper", 1, 1)["strategies"]["active"][
        "gaze_decision_time_s"] == {"p50": None, "p99": None, "max": None, "n": 0}
    json.dumps(summary, allow_nan=False)


def test_cli_runs_info_gain(tmp_path) -> None:
    out = tmp_path / "info_gain"
    assert main(["--strategies", "info_gain", "--seeds", "1", "--iterations", "3", "--out", str(out),
                 "--no-progress"]) == 0
    data = json.loads((out / "summary.json").read_text())["strategies"]["info_gain"]
    assert data["gaze_decision_time_s"]["n"] == 1  # one decision: iteration 3
    assert data["entropy_at"]["3"]["swept_mean"] is not None and len(data["swept_entropy_runs"][0]) == 3
    (run,) = json.loads((out / "runs" / "info_gain_0.json").read_text())[2:]
    assert run["gaze_source"] == "info_gain"


def test_figure_is_written(tmp_path) -> None:
    summary = summarize([_result("active", 0, [1.0, 0.6, 0.4]), _result("random", 0, [1.0, 0.9, math.nan])],
                        "paper", iterations=3, seeds=1, extra={"first_gaze_update": 2, "gaze_period": 4})
    plot_path_entropy(summary, tmp_path / "fig9.png")
    assert (tmp_path / "fig9.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_overrides_parse_yaml_values_and_reject_malformed_items() -> None:
    assert parse_overrides(["occupancy_node.max_range_m=3.0", "stereo_node.algorithm=sgbm",
                            "occupancy_node.size_cells=[41, 41, 5]"]) == {
        "occupancy_node": {"max_range_m": 3.0, "size_cells": [41, 41, 5]}, "stereo_node": {"algorithm": "sgbm"}}
    for bad in ("max_range_m=3", "occupancy_node.max_range_m", ".x=1", "node.=1"):
        with pytest.raises(ValueError, match="NODE.PARAM=VALUE"):
            parse_overrides([bad])


def test_overrides_take_an_integer_for_a_float_and_reject_what_the_node_would_refuse() -> None:
    # A float parameter written as an integer is a float (ROS refuses an integer for a double parameter).
    values = parse_overrides(["planner_node.known_radius_m=0", "occupancy_node.size_cells=[41, 41, 5]"])
    assert values == {"planner_node": {"known_radius_m": 0.0}, "occupancy_node": {"size_cells": [41, 41, 5]}}
    assert isinstance(values["planner_node"]["known_radius_m"], float)
    for bad, why in (("planner_nod.known_radius_m=0.0", "no node 'planner_nod'"),
                     ("planner_node.known_radius=0.0", "declares no parameter 'known_radius'"),
                     ("planner_node.known_radius_m=fast", "of type float"),
                     ("gaze_node.gaze_period=4.5", "of type int"),
                     ("planner_node.known_radius_m=-1.0", "below the minimum"),
                     ("gaze_node.strategy=sideways", "is not one of")):
        with pytest.raises(ValueError, match=why):
            parse_overrides([bad])


def test_cli_rejects_a_period_that_is_not_a_whole_number_of_pairs(capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--strategies", "active", "--seeds", "1", "--iterations", "1", "--iteration-period", "0.5",
              "--camera-rate", "5"])
    assert exit_info.value.code == 2
    assert "whole number of stereo pairs" in capsys.readouterr().err


def test_cli_rejects_unknown_strategies(capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--strategies", "active,sideways", "--seeds", "1", "--iterations", "1"])
    assert exit_info.value.code == 2
    assert "sideways" in capsys.readouterr().err


def test_cli_runs_the_pipeline_and_writes_summary_and_figure(tmp_path, capsys) -> None:
    out = tmp_path / "results"
    code = main(["--strategies", "active,random", "--seeds", "2", "--iterations", "4", "--out", str(out),
                 "--no-progress"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["scenario"], summary["iterations"], summary["seeds"]) == ("paper", 4, 2)
    assert (summary["iteration_period_s"], summary["camera_rate_hz"]) == (1.0, 5.0)  # 5 pairs an iteration
    assert (summary["first_gaze_update"], summary["gaze_period"]) == (3, 4)  # the config's, the paper's
    for name in ("active", "random"):
        data = summary["strategies"][name]
        assert len(data["path_entropy_median"]) == 4
        assert len(data["path_entropy_runs"]) == 2 and all(len(run) == 4 for run in data["path_entropy_runs"])
        assert data["walk_collisions"] == 0  # no walking: the robot never moved
        for key in ("final_path_collides", "reached_goal"):
            assert 0 <= data[key] <= 2
        # before the first gaze (iteration 3) both strategies saw the same frames: same numbers
    active, random = summary["strategies"]["active"], summary["strategies"]["random"]
    assert active["path_entropy_runs"][0][:3] == random["path_entropy_runs"][0][:3]
    # nothing on the path is known at the start: the entropy is near its maximum (1 bit per cell)
    assert 0.9 < active["path_entropy_median"][0] <= 1.0
    assert (out / "path_entropy.png").stat().st_size > 0
    assert "active" in capsys.readouterr().out


def _record(index: int, reached: bool, collided: bool = False, status: str = "reached",
            poses: np.ndarray | None = None) -> IterationRecord:
    path = np.zeros((3, 3)) if poses is None else poses
    return IterationRecord(index=index, stamp_ns=1_000_000_000 * (index + 1), pairs=5, path_entropy_bits=0.5,
                           path_poses=None if status == "missing" else path, plan_status=status,
                           plan_reason=f"reason {index}", gaze_target=None, gaze_source=None,
                           base_pose=(0.0, 0.0, 0.0), neck_angles=(0.0, 0.0), collided=collided,
                           reached_goal=reached)


class _Route:
    solvable, time_s, length_m = True, 20.0, 3.0


def test_a_walking_run_reports_its_time_to_the_goal_from_the_first_map() -> None:
    scene = Scene.from_scenario(ROOM)
    records = [_record(1, False), _record(2, False, status="missing"), _record(3, False, collided=True),
               _record(4, False, status="no_path", poses=np.zeros((0, 3))), _record(5, True, collided=True),
               _record(6, True, collided=True)]
    result = RunResult.from_records("active", 4, records, scene, walk=True, footprint_m=0.6, wall_time_s=2.0,
                                    route=_Route())
    assert result.reached_goal and result.walk_collided
    assert result.time_to_goal_s == 4.0  # the map of iteration 5 is 4 s after the first one
    assert result.time_to_goal_ratio == 0.2 and result.gt_time_s == 20.0 and result.gt_length_m == 3.0
    assert (result.first_collision_iteration, result.no_path_iterations, result.iterations_run) == (3, 2, 6)
    assert result.plan_status_counts == {"reached": 4, "missing": 1, "no_path": 1}
    assert result.last_no_path_reason == "reason 4"
    standing = RunResult.from_records("active", 4, records, scene, walk=False, footprint_m=0.6, wall_time_s=2.0)
    assert standing.time_to_goal_s is None and not standing.walk_collided and standing.time_to_goal_ratio is None


def test_room_summary_pads_short_runs_and_reports_reached_collisions_and_time_ratios() -> None:
    def run(seed: int, ratio: float | None, collided: bool = False, solvable: bool = True,
            length: int = 3) -> RunResult:
        return RunResult(strategy="active", seed=seed, path_entropy=[0.5] * length, final_path=None,
                         final_plan_status="reached", final_path_collides=False, walk_collided=collided,
                         reached_goal=ratio is not None, no_path_iterations=seed, wall_time_s=1.0,
                         time_to_goal_s=None if ratio is None else 10.0 * ratio, gt_time_s=10.0, gt_length_m=1.5,
                         solvable=solvable, iterations_run=length)

    results = [run(0, 1.2), run(1, 1.5, length=2), run(2, None, collided=True), run(3, 2.0), run(4, 1.4),
               run(5, None, solvable=False)]
    summary = summarize(results, "rooms", iterations=3, seeds=1, rooms=True)
    data = summary["strategies"]["active"]
    assert data["path_entropy_runs"][1] == [0.5, 0.5, None]  # stopped after the goal: padded
    assert (data["reached_goal"], data["solvable"], data["reached_goal_fraction"]) == (4, 5, 0.8)
    assert data["walk_collisions"] == 1
    assert data["time_to_goal_ratio"] == {"median": 1.45, "p90": 1.85, "n": 4}
    assert data["no_path_iterations"] == [0, 1, 2, 3, 4, 5]
    assert [room["seed"] for room in data["rooms"]] == [0, 1, 2, 3, 4, 5]
    assert data["rooms"][2]["collided"] is True and data["rooms"][2]["reached"] is False
    assert (data["rooms"][0]["time_to_goal_ratio"], data["rooms"][0]["gt_time_s"]) == (1.2, 10.0)
    json.dumps(summary, allow_nan=False)


def test_rooms_figure_is_written(tmp_path) -> None:
    runs = [RunResult(strategy=name, seed=seed, path_entropy=[0.5], final_path=None, final_plan_status="reached",
                      final_path_collides=False, walk_collided=seed == 1, reached_goal=seed != 1,
                      no_path_iterations=0, wall_time_s=1.0, time_to_goal_s=12.0 + seed, gt_time_s=10.0)
            for name in ("active", "target") for seed in range(3)]
    listed = [{"seed": seed, "solvable": True, "time_s": 10.0, "planner_on_truth": {"time_s": 11.0 + seed}}
              for seed in range(3)]
    summary = summarize(runs, "rooms", iterations=1, seeds=1, extra={"rooms": listed, "walk": True}, rooms=True)
    # time to the goal / the planner's time on the perfect map, over the reached rooms 0 and 2: 12/11, 14/13
    # (to 3 decimals: 1.091, 1.077)
    versus = summary["strategies"]["active"]["time_to_goal_vs_truth_plan"]
    assert versus == {"median": 1.084, "p90": pytest.approx(1.0896, abs=1e-9), "n": 2}
    assert [r["time_to_goal_vs_truth_plan"] for r in summary["strategies"]["active"]["rooms"]] == [
        round(12 / 11, 3), None, round(14 / 13, 3)]
    assert summary["planner_on_truth_ratio"] == {"median": 1.2, "p90": 1.28, "n": 3}  # 1.1, 1.2, 1.3
    plot_rooms(summary, tmp_path / "rooms.png")
    assert (tmp_path / "rooms.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_walking_rooms_run_long_enough_for_the_route() -> None:
    class Route:
        solvable, time_s = True, 27.5

    assert room_iterations(Route(), 20, walk=True, iteration_period_s=1.0) == 83  # ceil(3 x 27.5)
    assert room_iterations(Route(), 90, walk=True, iteration_period_s=1.0) == 90
    assert room_iterations(Route(), 20, walk=True, iteration_period_s=2.0) == 42  # ceil(41.25)
    assert room_iterations(Route(), 20, walk=False, iteration_period_s=1.0) == 20


def test_cli_rooms_exclude_scenario_and_seeds(capsys) -> None:
    for extra, message in ((["--scenario", "x.yaml"], "exclude each other"), (["--seeds", "2"], "--seeds")):
        with pytest.raises(SystemExit) as exit_info:
            main(["--rooms", "1", *extra])
        assert exit_info.value.code == 2
        assert message in capsys.readouterr().err


def test_cli_runs_a_generated_room_and_writes_it_with_its_ground_truth_route(tmp_path, capsys) -> None:
    out = tmp_path / "rooms"
    code = main(["--rooms", "1", "--room-seed", "4", "--strategies", "active", "--iterations", "3",
                 "--out", str(out), "--no-progress"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["scenario"], summary["room_seed"], summary["room_count"], summary["iterations"]) == (
        "rooms", 4, 1, 3)
    room = generate_room(4)
    route = ground_truth_route(room)
    assert load_scenario(out / "rooms" / "room_4.yaml") == room
    (listed,) = summary["rooms"]
    assert (listed["seed"], listed["file"], listed["iterations"]) == (4, "rooms/room_4.yaml", 3)  # standing: 3
    assert listed["solvable"] and listed["length_m"] == round(route.length_m, 3)
    assert listed["time_s"] == round(route.time_s, 2) and len(listed["waypoints"]) >= 2
    data = summary["strategies"]["active"]
    for key in ("reached_goal", "reached_goal_fraction", "solvable", "walk_collisions", "time_to_goal_ratio",
                "no_path_iterations", "rooms", "path_entropy_median"):
        assert key in data
    assert data["solvable"] == 1 and data["walk_collisions"] == 0 and len(data["path_entropy_runs"][0]) == 3
    (detail,) = data["rooms"]
    assert (detail["seed"], detail["gt_length_m"], detail["iterations"]) == (4, round(route.length_m, 3), 3)
    truth = listed["planner_on_truth"]  # the planner on the room's perfect map; standing: no time to the goal
    assert truth["status"] == "reached" and truth["time_s"] >= listed["time_s"]
    assert summary["planner_on_truth_ratio"] == {"median": round(truth["time_s"] / listed["time_s"], 6),
                                                 "p90": round(truth["time_s"] / listed["time_s"], 6), "n": 1}
    assert detail["time_to_goal_vs_truth_plan"] is None and data["time_to_goal_vs_truth_plan"]["n"] == 0
    assert sum(detail["plan_status_counts"].values()) == 3
    runs = json.loads((out / "runs" / "active_4.json").read_text())
    assert [r["index"] for r in runs] == [1, 2, 3] and runs[0]["base_pose"] == [0.0, 0.0, 0.0]
    for name in ("path_entropy.png", "rooms.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "room   4: GT" in capsys.readouterr().out


def test_cli_walking_run_stops_after_the_goal_and_times_it(tmp_path) -> None:
    # an empty room, the goal 1.2 m ahead: ground truth 0.9 m (to within 0.3 m of it), 6 s at 0.15 m/s
    scenario = tmp_path / "near.yaml"
    scenario.write_text("name: near\nroom: {size_m: [6.0, 6.0]}\nrobot: {x: 0.0, y: 0.0}\ngoal: {x: 1.2, y: 0.0}\n")
    out = tmp_path / "walk"
    code = main(["--scenario", str(scenario), "--strategies", "target", "--seeds", "1", "--iterations", "16",
                 "--walk", "--after-goal", "1", "--out", str(out), "--no-progress"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    route = summary["ground_truth_route"]
    assert route["solvable"] and route["length_m"] == pytest.approx(0.9, abs=0.06)
    assert summary["route_time_factor"] == 3.0 and summary["iterations"] == math.ceil(3.0 * route["time_s"] - 1e-9)
    assert summary["iterations"] > 16  # 3 x the route's ~6 s
    # the planner on the perfect map: straight, 6 steps of 0.15 m at 1 step/s
    assert summary["planner_on_truth"] == {"status": "reached", "length_m": 0.9, "time_s": 6.0}
    data = summary["strategies"]["target"]
    assert data["reached_goal"] == 1 and data["walk_collisions"] == 0
    runs = json.loads((out / "runs" / "target_0.json").read_text())
    first = next(r for r in runs if r["reached_goal"])
    assert len(runs) == first["index"] + 1 < summary["iterations"]  # stopped one iteration after the goal
    ratio = data["time_to_goal_ratio"]
    assert ratio["n"] == 1 and ratio["median"] == ratio["p90"]
    # the time to the goal is the reaching iteration's map stamp less the first one's (time_s: to 0.01 s)
    assert ratio["median"] == pytest.approx((first["stamp_ns"] - runs[0]["stamp_ns"]) * 1e-9 / route["time_s"],
                                            rel=2e-3)
    assert len(data["path_entropy_runs"][0]) == summary["iterations"] and data["path_entropy_runs"][0][-1] is None


def test_cli_rooms_in_parallel_jobs_give_the_same_runs_as_one_after_the_other(tmp_path) -> None:
    """--jobs 2: two lockstep graphs at once, each in its own process and ROS domain; same numbers."""
    summaries = []
    for jobs in (1, 2):
        out = tmp_path / f"jobs{jobs}"
        assert main(["--rooms", "2", "--room-seed", "1", "--strategies", "active", "--iterations", "3",
                     "--jobs", str(jobs), "--out", str(out), "--no-progress"]) == 0
        summary = json.loads((out / "summary.json").read_text())
        summaries.append(summary["strategies"]["active"]["path_entropy_runs"])
        assert sorted(p.name for p in (out / "runs").iterdir()) == ["active_1.json", "active_2.json"]
    assert summaries[0] == summaries[1]
    with pytest.raises(SystemExit):
        main(["--jobs", "0"])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux only")
def test_the_workers_of_a_killed_experiment_do_not_go_on() -> None:
    """``--jobs``: the experiment's process is SIGKILLed while its workers run; they stop too (killed, the
    workers of a plain process pool would run the rooms still queued to them)."""
    from gaze_nav.tools.supervisor import process_alive

    code = (
        "import os, time\n"
        "from gaze_nav.tools.experiment import _worker_pool\n"
        "pool = _worker_pool(2)\n"
        "futures = [pool.submit(time.sleep, 60.0) for _ in range(2)]\n"
        "while len(pool._processes) < 2: time.sleep(0.05)\n"
        "print(*pool._processes, flush=True)\n"
        "time.sleep(60.0)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, cwd=ROOT,
                              env={**os.environ, "PYTHONPATH": str(ROOT)})
    workers = [int(pid) for pid in parent.stdout.readline().split()]
    assert len(workers) == 2 and all(process_alive(pid) for pid in workers)
    parent.kill()
    parent.wait()
    parent.stdout.close()
    deadline = time.monotonic() + 10.0
    while any(process_alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(process_alive(pid) for pid in workers)


def test_ctrl_c_stops_the_workers_at_once_and_starts_no_queued_run() -> None:
    """``--jobs``: a SIGINT to the experiment's process (not to its workers) ends it within seconds, its
    workers stopped, not after the runs it had started or queued (here four runs of 60 s on two workers)."""
    code = (
        "import os, signal, threading, time\n"
        "from gaze_nav.tools.experiment import _run_tasks\n"
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "threading.Timer(3.0, os.kill, (os.getpid(), signal.SIGINT)).start()\n"
        "try:\n"
        "    _run_tasks([60.0] * 4, 2, None, run=time.sleep)\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', flush=True)\n"
    )
    started = time.monotonic()
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=50, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["interrupted"]
    assert time.monotonic() - started < 40.0  # one of the 60 s runs would have kept it
