"""The whole graph in-process (lockstep) on the paper's scenario: the paper's claims, end to end.

Five nodes (the bridge with the simulated KOBIAN) in one executor, stepped one map update at a time
(:class:`gaze_nav.tools.lockstep.LockstepGraph`). With active gaze the mean entropy along the planned
path falls, the gaze targets lie on the path until the goal is chosen, and the final path does not
cross a ground-truth obstacle; the same seed gives the same numbers.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from gaze_nav.tools.experiment import path_collides
from gaze_nav.tools.lockstep import LockstepGraph, LockstepSettings

UPDATES = 12
#: A gaze target chosen on the path is the centre of a grid cell the path crosses: within a cell.
ON_PATH_M = 0.15


def _settings(**changes) -> LockstepSettings:
    return LockstepSettings(domain_id=int(os.environ["ROS_DOMAIN_ID"]), stage_timeout_s=30.0, **changes)


@pytest.fixture(scope="module")
def active_run():
    """One active-gaze run; the graph is closed before the tests look at it (one graph per domain)."""
    with LockstepGraph(_settings(strategy="active", seed=0)) as graph:
        records = graph.run(UPDATES)
        params = {name: graph.nodes["gaze_node"].params[name] for name in ("first_gaze_update", "gaze_period")}
        scene = graph.simulator.scene
    return records, scene, params


def test_active_gaze_lowers_the_path_entropy(active_run) -> None:
    records, _, params = active_run
    entropy = np.array([r.path_entropy_bits for r in records])
    first_gaze = int(params["first_gaze_update"])
    assert np.all(np.isfinite(entropy)), f"updates without a path entropy: {entropy.round(3).tolist()}"
    # before any gaze the path runs through space never seen (the floor is seen from ~2.9 m on): ~1 bit
    assert entropy[0] > 0.9
    # after the gazes the path is much better known than before the first one
    assert entropy[-1] < entropy[first_gaze - 1] - 0.1, entropy.round(3).tolist()


def test_gaze_targets_lie_on_the_path_until_the_goal_is_chosen(active_run) -> None:
    records, _, _ = active_run
    decided = [r for r in records if r.gaze_target is not None]
    assert decided, "no gaze decision was made"
    on_path = []
    for record in decided:
        if record.gaze_source == "goal":
            break
        assert record.path_poses is not None and len(record.path_poses) > 0
        xy = np.asarray(record.gaze_target[:2])
        distance = float(np.min(np.hypot(*(record.path_poses[:, :2] - xy).T)))
        assert distance <= ON_PATH_M, f"update {record.index}: target {record.gaze_target} is {distance:.2f} m off"
        on_path.append(record.index)
    assert on_path, "the first decision was already the goal: nothing on the path was uncertain"


def test_final_path_reaches_the_goal_without_crossing_an_obstacle(active_run) -> None:
    records, scene, _ = active_run
    final = records[-1]
    assert final.plan_status == "reached", f"final plan: {final.plan_status} ({final.plan_reason})"
    assert final.path_poses is not None and len(final.path_poses) > 1
    assert not path_collides(scene, final.path_poses), "the final path crosses a ground-truth obstacle"
    assert not final.collided  # the robot did not walk: the simulator saw no collision either


def test_same_seed_gives_identical_numbers() -> None:
    runs = []
    for _ in range(2):
        with LockstepGraph(_settings(strategy="random", seed=5)) as graph:
            runs.append(graph.run(8))
    first, second = runs
    series = [[r.path_entropy_bits for r in run] for run in runs]
    assert np.array_equal(series[0], series[1], equal_nan=True), series
    assert all(a.same_numbers(b) for a, b in zip(first, second, strict=True))
    assert any(r.gaze_source == "random" for r in first)  # the seeded random baseline did gaze
    assert not all(math.isnan(v) for v in series[0])
