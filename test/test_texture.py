"""The mock's ``realistic`` texture (issue: a real stereo head's view of a room): the scenario option,
the rendered appearance, the camera imperfections, what block matching makes of it, and the experiment's
``--texture`` option. Pure numpy/OpenCV, no ROS."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gaze_nav.core.stereo import StereoConfig, StereoProcessor
from gaze_nav.geometry import transform_points
from gaze_nav.sim.scenario import ScenarioError, load_scenario, parse_scenario, save_scenario, scenario_to_dict
from gaze_nav.sim.scene import APPEARANCES, Scene
from gaze_nav.sim.world import Simulator

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "config" / "scenarios" / "paper.yaml"


def _paper(texture: str):
    return replace(load_scenario(PAPER), texture=texture)


def test_texture_is_a_scenario_option_saved_and_loaded_and_checked(tmp_path):
    paper = load_scenario(PAPER)
    assert paper.texture == "ideal"  # the default: the shipped rooms render as before
    assert "texture" not in scenario_to_dict(paper)
    realistic = replace(paper, texture="realistic")
    path = save_scenario(realistic, tmp_path / "room.yaml")
    assert load_scenario(path) == realistic
    document = scenario_to_dict(paper)
    with pytest.raises(ScenarioError, match="texture"):
        parse_scenario({**document, "texture": "glossy"})
    with pytest.raises(ScenarioError, match="texture"):
        replace(paper, texture="")


def test_realistic_walls_are_nearly_plain_and_furniture_keeps_its_contrast():
    """Grey values of the true surface points (no noise): the wall's spread is the documented contrast's."""
    spreads = {}
    for texture in ("ideal", "realistic"):
        scene = Scene(_paper(texture))
        # rays to a 1 m x 0.6 m patch of the +x wall above the furniture, and to a patch of floor
        u, v = np.meshgrid(np.linspace(-2.0, -1.0, 60), np.linspace(1.6, 2.2, 60))
        wall_x = scene.scenario.room_center_m[0] + scene.scenario.room_size_m[0] / 2.0
        origin = np.array([wall_x - 0.3, -1.5, 1.9])
        targets = np.stack([np.full(u.size, wall_x), u.ravel(), v.ravel()], axis=1)
        hits = scene.cast(origin, targets - origin)
        assert np.all(hits.obstacle == -1) and np.all(hits.surface < 4)  # all on a wall
        down = np.stack([u.ravel() + 1.5, v.ravel() - 1.9, -np.ones(u.size)], axis=1)
        floor = scene.cast(np.array([-1.0, -1.0, 1.3]), down)
        assert np.all(floor.surface == 4)
        spreads[texture] = (float(np.std(hits.texture)), float(np.std(floor.texture)))
    ideal, realistic = spreads["ideal"], spreads["realistic"]
    look = APPEARANCES["realistic"]
    # the texture's detail scales with the contrast: the same noise, so the spread scales exactly
    # (up to the [0, 1] clip, which the realistic albedos stay clear of)
    assert realistic[0] == pytest.approx(ideal[0] * look.wall_contrast / APPEARANCES["ideal"].wall_contrast, rel=0.05)
    assert realistic[1] == pytest.approx(ideal[1] * look.floor_contrast / APPEARANCES["ideal"].floor_contrast, rel=0.1)
    assert realistic[0] < 3 / 255 < realistic[1] < ideal[1]  # walls: below 3 grey levels of spread


def test_the_right_camera_has_a_gain_an_offset_and_a_rectification_error():
    look = APPEARANCES["realistic"]
    rotation = look.right_rotation()
    ax, az = np.radians(look.right_rotation_deg[0]), np.radians(look.right_rotation_deg[2])
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    np.testing.assert_allclose(rotation, rx @ rz, atol=1e-15)
    np.testing.assert_array_equal(APPEARANCES["ideal"].right_rotation(), np.eye(3))

    ideal, realistic = Simulator(_paper("ideal")), Simulator(_paper("realistic"))
    left_i, right_i = ideal.render()
    left_r, right_r = realistic.render()
    # ideal: both eyes equally bright; realistic: the right one is gain * left + offset (same scene)
    assert abs(float(right_i.mean()) - float(left_i.mean())) < 2.0
    expected = look.right_gain * float(left_r.mean()) + look.right_offset
    assert float(right_r.mean()) == pytest.approx(expected, abs=3.0)
    # the rectification error: a vertical misalignment of fx * tan(0.08 deg) ~ 0.39 px between the eyes
    fx = realistic.rig.left.fx
    assert fx * math.tan(ax) == pytest.approx(0.39, abs=0.01)


def test_block_matching_on_realistic_rooms_finds_the_furniture_and_little_of_the_walls():
    """What the pipeline gets on the realistic texture (measured on the paper's start view, head
    pitched down 30 deg): fewer valid pixels, few of them on the plain walls, and the points it keeps on
    the furniture (about 3.7 m away) within 3 % of their range at the median (ideal texture: within 1 %;
    the rectification error and the gain difference cost about a tenth of a pixel of disparity)."""
    results = {}
    for texture in ("ideal", "realistic"):
        sim = Simulator(_paper(texture))
        sim.set_neck_target(0.0, math.radians(30.0))
        for _ in range(40):
            sim.step(0.05)
        left, right = sim.render()
        out = StereoProcessor(StereoConfig()).process(left, right, sim.rig.left, sim.rig.right, "mono8")
        t_left, _ = sim.camera_poses_odom()
        points = transform_points(t_left, out.points_m.astype(float))
        origin = t_left[:3, 3]
        ranges = np.linalg.norm(points - origin, axis=1)
        hits = sim.scene.cast(origin, (points - origin) / ranges[:, None])
        error = np.abs(ranges - hits.depth_t)
        on_wall = hits.surface < 4
        furniture = hits.obstacle >= 0
        results[texture] = (out.valid.mean(), on_wall.sum(), np.median(error[furniture] / hits.depth_t[furniture]))
    (valid_i, wall_i, furniture_i), (valid_r, wall_r, furniture_r) = results["ideal"], results["realistic"]
    assert valid_r < valid_i
    assert wall_r < 0.5 * wall_i  # the plain walls mostly give no match (they stay unknown, not free)
    assert furniture_i < 0.01 and furniture_r < 0.03  # median range error / range on the furniture


def test_the_experiment_renders_a_scenario_with_the_texture_asked_for(tmp_path):
    from gaze_nav.sim.scenario import with_texture
    from gaze_nav.tools.experiment import build_parser, prepare_rooms

    copy = with_texture(PAPER, "realistic", tmp_path)
    assert load_scenario(copy) == _paper("realistic")
    [(seed, path, _route)] = prepare_rooms(3, 1, tmp_path, texture="realistic")
    assert seed == 3 and load_scenario(path).texture == "realistic"
    assert build_parser().parse_args(["--texture", "realistic"]).texture == "realistic"
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--texture", "glossy"])


def test_the_walk_figure_draws_runs_over_the_room(tmp_path):
    from gaze_nav.tools.walk_figure import main

    records = [{"index": i + 1, "base_pose": [0.15 * i, 0.05 * i, 0.3], "gaze_target": [1.0, 0.5, 0.0],
                "collided": i >= 6, "reached_goal": False} for i in range(10)]
    run = tmp_path / "runs" / "active_0.json"
    run.parent.mkdir()
    run.write_text(json.dumps(records))
    out = tmp_path / "walk.png"
    assert main(["--scenario", str(PAPER), "--run", str(run), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
