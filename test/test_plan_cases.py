"""gaze_nav.tools.plan_cases: planning cases on grids mapped by the simulator + stereo + occupancy cores."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_nav.core.costmap import build_costmap
from gaze_nav.core.motions import generate_motions
from gaze_nav.core.planner import Planner, PlannerConfig
from gaze_nav.tools.bench_inputs import RecordingSpec
from gaze_nav.tools.plan_cases import PlanCase, mapped_plan_cases


def test_mapped_plan_cases_snapshot_the_map_and_place_start_and_goal(tmp_path) -> None:
    spec = RecordingSpec(n_frames=4, width=160, height=120)  # small and quick; the bench uses 320 x 240
    cases = mapped_plan_cases(frames=(3, 1), scenarios=("paper",), spec=spec, cache=tmp_path)
    assert [c.name for c in cases] == ["paper@1", "paper@3"]
    first, later = cases
    assert isinstance(first, PlanCase) and first.values.dtype == np.int8 and first.values.shape == (61, 61)
    assert first.resolution_m == 0.15 and first.scenario == "paper" and first.frames == 1
    assert set(np.unique(first.values)) <= set(range(-1, 101))
    assert 0 < np.count_nonzero(first.values >= 0) <= np.count_nonzero(later.values >= 0)  # more frames: more seen
    # The robot stands at the odom origin (paper scenario), the goal 3 m ahead and 2 m to the left: in the
    # corner frame they are 3.6 m apart, and the corner frame maps back to odom.
    for case in cases:
        assert math.dist(case.start[:2], case.goal) == pytest.approx(math.hypot(3.0, 2.0), abs=1e-9)
        robot = case.t_odom_corner @ np.array([case.start[0], case.start[1], 0.0, 1.0])
        goal = case.t_odom_corner @ np.array([case.goal[0], case.goal[1], 0.0, 1.0])
        np.testing.assert_allclose(robot[:2], (0.0, 0.0), atol=1e-9)
        np.testing.assert_allclose(goal[:2], (3.0, 2.0), atol=1e-9)
    planner = Planner(PlannerConfig(motions=generate_motions(30.0, 15.0, 0.15)))
    result = planner.plan(build_costmap(later.values, later.resolution_m, 0.60), later.start, later.goal)
    assert result.status.ok, result.reason
    with pytest.raises(ValueError, match="frames"):
        mapped_plan_cases(frames=(0,), scenarios=("paper",), spec=spec, cache=tmp_path)
    with pytest.raises(ValueError, match="unknown scenario"):
        mapped_plan_cases(frames=(1,), scenarios=("nowhere",), spec=spec, cache=tmp_path)
