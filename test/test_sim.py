"""The simulated KOBIAN, its stereo cameras and the rooms (pure, no ROS)."""

import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from gaze_nav.geometry import invert, transform_points
from gaze_nav.sim.render import StereoRig, pixel_rays, render_view
from gaze_nav.sim.scenario import ScenarioError, default_scenario_path, load_scenario, parse_scenario
from gaze_nav.sim.scene import ROBOT_FOOTPRINT_M, Scene
from gaze_nav.sim.world import EPOCH_NS, Simulator

SCENARIOS = Path(__file__).resolve().parents[1] / "config" / "scenarios"
SHIPPED = sorted(SCENARIOS.glob("*.yaml"))


def _room(obstacles, robot=(0.0, 0.0, 0.0), size=(8.0, 8.0)):
    return parse_scenario(
        {
            "name": "test",
            "room": {"size_m": list(size), "wall_height_m": 2.5},
            "robot": {"x": robot[0], "y": robot[1], "yaw_deg": math.degrees(robot[2])},
            "goal": {"x": 3.0, "y": 0.0},
            "obstacles": obstacles,
        }
    )


def _project(T_odom_optical, camera, point_odom):
    return camera.project(transform_points(invert(T_odom_optical), np.reshape(point_odom, (1, 3))))[0]


# ---------------------------------------------------------------------------------------------- scenarios
def test_shipped_scenarios_load_and_start_and_goal_are_free():
    assert {p.stem for p in SHIPPED} >= {"paper", "corridor", "clutter"}
    for path in SHIPPED:
        scenario = load_scenario(path)
        scene = Scene.from_scenario(scenario)
        assert not scene.footprint_overlaps(*scenario.robot_start), path.name
        assert not scene.footprint_overlaps(*scenario.goal, 0.0), path.name


def test_paper_scenario_is_the_papers_setup():
    scenario = load_scenario(default_scenario_path())
    assert scenario.name == "paper"
    assert scenario.robot_start == (0.0, 0.0, 0.0)
    assert scenario.goal == (3.0, 2.0)  # 3 m ahead, 2 m to the left
    assert scenario.room_size_m == (8.0, 8.0)
    assert sum(o.type == "chair" for o in scenario.obstacles) >= 2


def test_paper_scenario_has_a_low_obstacle_unseen_at_start_on_the_straight_line():
    sim = Simulator(load_scenario(SCENARIOS / "paper.yaml"))
    seen = set()
    for pose, camera in zip(sim.camera_poses_odom(), (sim.rig.left, sim.rig.right)):
        rays = (pose[:3, :3] @ pixel_rays(camera).T).T
        seen |= set(np.unique(sim.scene.cast(pose[:3, 3], rays).obstacle).tolist())
    low = [i for i, o in enumerate(sim.scenario.obstacles) if o.top_m <= 0.35]
    hidden = [i for i in low if i not in seen]
    assert hidden, f"every low obstacle {low} is visible from the start"
    goal = np.array(sim.scenario.goal)
    heading = math.atan2(goal[1], goal[0])
    line = [t * goal for t in np.linspace(0.0, 1.0, 101)]

    def crossed(index):
        scene = Scene(replace(sim.scenario, obstacles=(sim.scenario.obstacles[index],)))
        return any(scene.footprint_overlaps(x, y, heading) for x, y in line)

    assert any(crossed(i) for i in hidden), "no hidden low obstacle on the straight robot->target line"


GOOD = """
name: t
room: {size_m: [6.0, 6.0]}
robot: {x: 0.0, y: 0.0}
goal: {x: 2.0, y: 1.0}
obstacles:
  - {type: cylinder, center: [1.0, 1.0], radius: 0.2, height: 0.4}
  - {type: box, center: [1.5, 0.8, 0.3], size: [0.5, 0.5, 0.6], yaw_deg: 20}
"""


@pytest.mark.parametrize(
    "old, new, field",
    [
        ("size: [0.5, 0.5, 0.6]", "size: [0.5, 0.5]", "obstacles[1].size: expected 3 numbers"),
        ("size: [0.5, 0.5, 0.6]", "size: [0.5, -0.5, 0.6]", "obstacles[1].size[1]: must be > 0"),
        ("type: cylinder", "type: sphere", "obstacles[0].type"),
        ("radius: 0.2", "radius: big", "obstacles[0].radius: expected a finite number"),
        ("height: 0.4", "height: 0.4, colour: red", "obstacles[0].colour: unknown field"),
        ("goal: {x: 2.0, y: 1.0}", "goal: {x: 2.0}", "goal.y: missing"),
        ("goal: {x: 2.0, y: 1.0}", "goal: {x: 9.0, y: 1.0}", "goal: (9.0, 1.0) is outside the room"),
        ("room: {size_m: [6.0, 6.0]}", "room: {size_m: 6.0}", "room.size_m: expected 2 numbers"),
        ("name: t", "name: 7", "name: expected a non-empty string"),
        ("robot: {x: 0.0, y: 0.0}", "robot: [0, 0]", "robot: expected a mapping"),
        ("obstacles:", "obstacles: 3\nextra:", "extra: unknown field"),
        ("radius: 0.2,", "radius: 0.2, ]", "not valid YAML"),
    ],
)
def test_loader_rejects_malformed_file_naming_the_field(tmp_path, old, new, field):
    assert old in GOOD
    path = tmp_path / "bad.yaml"
    path.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert field in str(info.value)
    assert str(path) in str(info.value)


def test_loader_accepts_the_good_file_and_reports_a_missing_one(tmp_path):
    path = tmp_path / "good.yaml"
    path.write_text(GOOD)
    scenario = load_scenario(path)
    assert scenario.obstacles[0].type == "cylinder" and scenario.obstacles[0].radius_m == 0.2
    assert scenario.obstacles[1].yaw_rad == pytest.approx(math.radians(20.0))
    assert scenario.wall_height_m == 2.5  # default
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.yaml")


# ---------------------------------------------------------------------------------------------- scene
def test_raycast_hits_floor_walls_box_and_cylinder_at_exact_ranges():
    scene = Scene(
        _room(
            [
                {"type": "box", "center": [2.0, 0.0, 0.5], "size": [0.4, 0.4, 1.0], "yaw_deg": 45},
                {"type": "cylinder", "center": [0.0, 2.0], "radius": 0.25, "height": 0.8},
            ]
        )
    )
    origins = np.array([[0, 0, 0.5], [0, 0, 0.5], [0, 0, 1.0], [0, 0, 0.4], [0, 1.0, 2.0]])
    directions = np.array([[1.0, 0, 0], [0, 0, -2.0], [-1.0, 0, 0], [0, 1.0, 0], [0, 1.0, -1.0]])
    depth, points, texture = scene.raycast(origins, directions)
    half_diag = 0.2 * math.sqrt(2.0)
    np.testing.assert_allclose(depth[:4], [2.0 - half_diag, 0.25, 4.0, 1.75], atol=1e-9)  # box corner first
    assert depth[4] == pytest.approx(1.2)  # top cap of the cylinder at z = 0.8 (|direction| = sqrt 2)
    np.testing.assert_allclose(points[4], [0.0, 2.2, 0.8], atol=1e-9)
    assert np.all((texture >= 0.0) & (texture <= 1.0))
    hits = scene.cast(origins, directions)
    assert hits.obstacle.tolist() == [0, -1, -1, 1, 1]


def test_texture_is_fixed_to_the_surface_not_to_the_viewer():
    scene = Scene(_room([{"type": "box", "center": [2.0, 0.5, 0.5], "size": [0.6, 0.6, 1.0], "yaw_deg": 30}]))
    rng = np.random.default_rng(0)
    targets = np.column_stack([rng.uniform(1.0, 3.5, 500), rng.uniform(-2.0, 2.0, 500), np.zeros(500)])
    tex = []
    for origin in ([0.0, 0.0, 1.25], [0.3, -0.4, 1.0]):
        _, points, texture = scene.raycast(np.array(origin), targets - origin)
        tex.append((points, texture))
    (p0, t0), (p1, t1) = tex
    same = np.linalg.norm(p0 - p1, axis=1) < 1e-9  # rays that reach the same floor point
    assert same.sum() > 100
    np.testing.assert_allclose(t0[same], t1[same], atol=1e-5)
    assert np.std(t0) > 0.05  # textured, not flat


def test_footprint_overlap_ground_truth():
    scene = Scene(
        _room(
            [
                {"type": "box", "center": [2.0, 0.0, 0.15], "size": [0.4, 0.4, 0.3], "yaw_deg": 45},
                {"type": "cylinder", "center": [0.0, 2.0], "radius": 0.2, "height": 0.3},
                {"type": "box", "center": [-2.0, 0.0, 2.0], "size": [1.0, 1.0, 0.2]},  # above the robot
            ]
        )
    )
    half_diag = 0.2 * math.sqrt(2.0)
    assert scene.footprint_overlaps(2.0 - half_diag - 0.29, 0.0, 0.0)
    assert not scene.footprint_overlaps(2.0 - half_diag - 0.31, 0.0, 0.0)
    assert scene.footprint_overlaps(0.0, 2.0 - 0.49, 0.0)
    assert not scene.footprint_overlaps(0.0, 2.0 - 0.51, 0.0)
    # rotated robot: its corner reaches 0.3 * sqrt(2) towards the cylinder
    assert scene.footprint_overlaps(0.0, 2.0 - 0.2 - 0.3 * math.sqrt(2.0) + 0.01, math.radians(45.0))
    assert not scene.footprint_overlaps(-2.0, 0.0, 0.0)  # the shelf is above the robot
    assert scene.footprint_overlaps(3.75, 0.0, 0.0)  # wall at x = 4


# ---------------------------------------------------------------------------------------------- rendering
def test_world_point_lands_where_the_renderer_drew_it():
    pole = {"type": "box", "center": [2.0, 0.6, 0.75], "size": [0.03, 0.03, 1.5], "albedo": 0.0}
    sim = Simulator(_room([pole], robot=(0.3, -0.2, math.radians(10.0))))
    sim.set_neck_target(0.3, 0.2)
    sim.step(1.0)
    assert sim.neck_angles == pytest.approx((0.3, 0.2))
    rig = StereoRig(noise_std=0.0)
    for pose, camera in zip(sim.camera_poses_odom(), (rig.left, rig.right)):
        image, depth = render_view(sim.scene, pose, camera)
        for z in np.linspace(0.6, 1.2, 7):
            axis_point = np.array([2.0, 0.6, z])  # on the pole's axis
            u, v = _project(pose, rig.left, axis_point)  # K of either camera, point in its own frame
            pole_depth = transform_points(invert(pose), axis_point.reshape(1, 3))[0, 2]
            row = int(round(v))
            cols = np.arange(int(u) - 10, int(u) + 12)
            on_pole = cols[np.abs(depth[row, cols] - pole_depth) < 0.05]
            assert on_pole.size >= 3, "pole not drawn near its projection"
            assert abs(on_pole.mean() - u) <= 1.0
            # the image shows it there too: the pole (albedo 0) is darker than its surroundings
            around = cols[np.abs(cols - u) > 6]
            assert image[row, on_pole].mean() < image[row, around].mean() - 40
    # the right camera model projects left-frame points with P = [K | -fx B] onto the same pixel
    left_pose, right_pose = sim.camera_poses_odom()
    point = np.array([2.0, 0.6, 0.9])
    via_p = rig.right.project(transform_points(invert(left_pose), point.reshape(1, 3)))[0]
    np.testing.assert_allclose(via_p, _project(right_pose, rig.left, point), atol=1e-9)


def test_gaze_point_converges_to_the_left_image_centre():
    box = {"type": "box", "center": [2.5, 1.0, 0.2], "size": [0.4, 0.4, 0.4], "yaw_deg": 10}
    sim = Simulator(_room([box], robot=(0.2, -0.1, math.radians(-15.0))))
    target = np.array([2.5, 1.0, 0.4])  # centre of the box's top face
    assert sim.look_at(target) is False
    for _ in range(60):  # 2 s at 30 Hz: more than enough at 90 deg/s
        sim.step(1.0 / 30.0)
    left_pose, _ = sim.camera_poses_odom()
    u, v = _project(left_pose, sim.rig.left, target)
    assert math.hypot(u - sim.rig.left.cx, v - sim.rig.left.cy) < 1.0
    # and the renderer draws that very surface point in the centre pixel
    _, depth = render_view(sim.scene, left_pose, sim.rig.left)
    expected_z = transform_points(invert(left_pose), target.reshape(1, 3))[0, 2]
    # the principal point (159.5, 119.5) lies between four pixel centres: interpolate them
    cu, cv = int(math.floor(sim.rig.left.cx)), int(math.floor(sim.rig.left.cy))
    assert sim.rig.left.cx - cu == 0.5 and sim.rig.left.cy - cv == 0.5
    assert depth[cv : cv + 2, cu : cu + 2].mean() == pytest.approx(expected_z, abs=0.005)


@pytest.mark.parametrize("distance_m", [1.0, 2.0, 3.5])
def test_rendered_box_comes_back_at_its_depth_through_block_matching(distance_m):
    camera_x = 0.08  # HeadGeometry default: cameras 8 cm ahead of the neck, neck above the base origin
    box = {"type": "box", "center": [camera_x + distance_m + 0.2, 0.0, 1.25], "size": [0.4, 2.0, 1.6]}
    sim = Simulator(_room([box], size=(12.0, 8.0)), seed=1)
    left, right = sim.render()
    assert left.dtype == np.uint8 and left.shape == (240, 320)
    matcher = cv2.StereoBM_create(numDisparities=64, blockSize=15)
    disparity = matcher.compute(left, right).astype(float) / 16.0
    window = disparity[100:140, 140:180]
    valid = window[window > 0.0]
    assert valid.size > 0.9 * window.size
    depth = sim.rig.left.fx * sim.rig.baseline_m / np.median(valid)
    assert depth == pytest.approx(distance_m, rel=0.03)


def test_render_is_deterministic_per_seed_and_noisy():
    scenario = load_scenario(SCENARIOS / "paper.yaml")
    a, b = Simulator(scenario, seed=5).render(), Simulator(scenario, seed=5).render()
    c = Simulator(scenario, seed=6).render()
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])
    assert 0.5 < np.abs(a[0].astype(int) - c[0].astype(int)).mean() < 5.0  # noise only


# today's start views of the shipped rooms (noise-free texture of every pixel): mean and standard
# deviation [grey levels] and mean range [m] of the left and right views; the renderer must keep them
START_VIEWS = {
    "paper": ((152.24497, 50.86551, 3.938213), (152.58642, 50.48117, 3.951605)),
    "corridor": ((153.89176, 48.43622, 4.427985), (153.60626, 48.19130, 4.427825)),
    "clutter": ((149.80174, 49.41480, 3.731786), (149.85433, 49.72976, 3.726349)),
}


@pytest.mark.parametrize("room", sorted(START_VIEWS))
def test_start_views_of_the_shipped_rooms_are_unchanged(room):
    sim = Simulator(load_scenario(SCENARIOS / f"{room}.yaml"))
    for pose, camera, expected in zip(sim.camera_poses_odom(), (sim.rig.left, sim.rig.right), START_VIEWS[room]):
        hits = sim.scene.cast(pose[:3, 3], (pose[:3, :3] @ pixel_rays(camera).T).T, 1.0 / camera.fx)
        grey = 255.0 * hits.texture
        assert grey.mean() == pytest.approx(expected[0], abs=0.01)
        assert grey.std() == pytest.approx(expected[1], abs=0.01)
        assert hits.depth_t.mean() == pytest.approx(expected[2], abs=1e-6)


def _bilinear(lattice, x, y):
    """Value noise of the documented texture: lattice (L, L), row = y, column = x, wrapping around."""
    size = lattice.shape[0]
    x0, y0 = math.floor(x), math.floor(y)
    fx, fy = x - x0, y - y0
    x0, y0 = x0 % size, y0 % size
    x1, y1 = (x0 + 1) % size, (y0 + 1) % size
    top = (1 - fx) * float(lattice[y0, x0]) + fx * float(lattice[y0, x1])
    bottom = (1 - fx) * float(lattice[y1, x0]) + fx * float(lattice[y1, x1])
    return (1 - fy) * top + fy * bottom


def _expected_texture(scene, face, u, v, footprint_m=0.0):
    """The module docstring's texture: albedo + 0.55 * sum of faded octaves of value noise."""
    cells, amplitudes = (0.011, 0.023, 0.047, 0.097), (0.8, 1.0, 1.0, 0.8)
    detail = 0.0
    for k, (cell, amplitude) in enumerate(zip(cells, amplitudes)):
        weight = min(max(cell / footprint_m - 1.0, 0.0), 1.0) if footprint_m > 0 else 1.0
        x, y = (u + scene._offsets[face, 0]) / cell, (v + scene._offsets[face, 1]) / cell
        detail += amplitude * weight * (_bilinear(scene._lattices[k], x, y) - 0.5)
    return min(max(scene._albedo[face] + 0.55 * detail, 0.0), 1.0)


def test_texture_is_the_documented_value_noise_at_the_hit_point():
    box = {"type": "box", "center": [2.0, -1.0, 0.5], "size": [0.6, 0.4, 1.0], "yaw_deg": 30}
    bin_ = {"type": "cylinder", "center": [1.5, 1.5], "radius": 0.25, "height": 0.5}
    scene = Scene(_room([box, bin_]))
    eye = np.array([0.0, 0.0, 1.25])
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    on_box = np.array([2.0 - 0.3 * c, -1.0 - 0.3 * s, 0.7])  # local (-0.3, 0, 0.2): the box's -x face
    # surface ids: room 0-5 (x walls, y walls, floor, ceiling), the box's faces 6-11 (it is obstacle 0;
    # face 6 + 2 * axis + high side), then the cylinder's side 12 and cap 13
    targets = {
        "floor": (np.array([2.0, 0.5, 0.0]), 4, (2.0, 0.5)),
        "wall +x": (np.array([4.0, 0.3, 1.5]), 1, (0.3, 1.5)),
        "ceiling": (np.array([-1.0, 2.0, 2.5]), 5, (-1.0, 2.0)),
        "box -x": (on_box, 6, (0.0, 0.2)),  # in-face (y, z) of the box's own frame
        "cylinder cap": (np.array([1.6, 1.5, 0.5]), 13, (0.1, 0.0)),  # (x, y) from the axis
    }
    points = np.array([t[0] for t in targets.values()])
    hits = scene.cast(eye, points - eye)
    np.testing.assert_allclose(hits.points, points, atol=1e-9)
    np.testing.assert_allclose(hits.depth_t, 1.0, atol=1e-12)  # the directions reach exactly there
    assert hits.surface.tolist() == [t[1] for t in targets.values()]
    assert hits.obstacle.tolist() == [-1, -1, -1, 0, 1]
    for (name, (_, face, (u, v))), texture in zip(targets.items(), hits.texture):
        assert texture == pytest.approx(_expected_texture(scene, face, u, v), abs=1e-12), name
    # with a pixel footprint the fine octaves fade by range: 5 mrad at 1.5-4.4 m (7-22 mm)
    faded = scene.cast(eye, points - eye, pixel_angle_rad=5e-3)
    ranges = np.linalg.norm(points - eye, axis=1)
    for (name, (_, face, (u, v))), texture, rng_m in zip(targets.items(), faded.texture, ranges):
        assert texture == pytest.approx(_expected_texture(scene, face, u, v, rng_m * 5e-3), abs=1e-12), name
    assert np.any(np.abs(faded.texture - hits.texture) > 1e-3)


def test_both_eyes_see_the_same_texture_and_depth_at_the_same_surface_point():
    sim = Simulator(load_scenario(SCENARIOS / "paper.yaml"))
    left_pose, right_pose = sim.camera_poses_odom()
    casts = []
    for pose, camera in ((left_pose, sim.rig.left), (right_pose, sim.rig.right)):
        casts.append(sim.scene.cast(pose[:3, 3], (pose[:3, :3] @ pixel_rays(camera).T).T))
    left, right = casts
    # the right eye's pixel (u - d, v) for the left pixel (u, v) at disparity d = fx B / z sees the
    # same point only where the disparity is a whole pixel; pair pixels by their hit points instead
    rng = np.random.default_rng(4)
    pick = rng.choice(left.points.shape[0], 2000, replace=False)
    targets = left.points[pick]
    again = sim.scene.cast(right_pose[:3, 3], targets - right_pose[:3, 3])
    visible = np.linalg.norm(again.points - targets, axis=1) < 1e-9  # not hidden from the right eye
    assert visible.mean() > 0.95
    np.testing.assert_allclose(again.texture[visible], left.texture[pick][visible], atol=1e-12)
    assert (again.surface[visible] == left.surface[pick][visible]).all()
    assert np.std(right.texture) > 0.1


def test_culling_never_changes_a_hit():
    """Rays in image order (blocks of neighbouring rays culled together), shuffled (wide blocks) and with
    one origin per ray (no block culling) hit the same points with the same texture."""
    sim = Simulator(load_scenario(SCENARIOS / "clutter.yaml"))
    sim.set_neck_target(-0.4, 0.5)
    sim.step(1.0)
    pose, camera = sim.camera_poses_odom()[0], sim.rig.left
    directions = (pose[:3, :3] @ pixel_rays(camera).T).T
    ordered = sim.scene.cast(pose[:3, 3], directions, 1.0 / camera.fx)
    assert len(set(ordered.obstacle.tolist())) >= 4  # several obstacles in view
    order = np.random.default_rng(0).permutation(directions.shape[0])
    shuffled = sim.scene.cast(pose[:3, 3], directions[order], 1.0 / camera.fx)
    per_ray = sim.scene.cast(np.tile(pose[:3, 3], (directions.shape[0], 1)), directions, 1.0 / camera.fx)
    for other, index in ((shuffled, order), (per_ray, slice(None))):
        assert np.array_equal(other.surface, ordered.surface[index])
        assert np.array_equal(other.obstacle, ordered.obstacle[index])
        np.testing.assert_array_equal(other.depth_t, ordered.depth_t[index])
        np.testing.assert_array_equal(other.texture, ordered.texture[index])


def test_image_is_the_texture_plus_the_callers_noise_in_pixel_order():
    sim = Simulator(load_scenario(SCENARIOS / "corridor.yaml"))
    pose, camera = sim.camera_poses_odom()[0], sim.rig.left
    hits = sim.scene.cast(pose[:3, 3], (pose[:3, :3] @ pixel_rays(camera).T).T, 1.0 / camera.fx)
    image, depth = render_view(sim.scene, pose, camera, np.random.default_rng(9), noise_std=2.0)
    normals = np.random.default_rng(9).standard_normal(camera.width * camera.height)
    expected = np.clip(np.rint(255.0 * hits.texture + 2.0 * normals), 0, 255).astype(np.uint8)
    assert image.shape == (camera.height, camera.width) and image.dtype == np.uint8
    assert np.array_equal(image.ravel(), expected)
    np.testing.assert_allclose(depth.ravel(), hits.depth_t * pixel_rays(camera)[:, 2], rtol=1e-12)
    clean, _ = render_view(sim.scene, pose, camera)
    assert np.array_equal(clean.ravel(), np.clip(np.rint(255.0 * hits.texture), 0, 255).astype(np.uint8))
    with pytest.raises(ValueError, match="rng"):
        render_view(sim.scene, pose, camera, None, noise_std=1.0)


def test_the_kernel_is_cached_and_releases_the_gil():
    from gaze_nav.sim.caster import cast_rays

    assert cast_rays.targetoptions["nogil"] is True
    assert cast_rays._cache.__class__.__name__ == "FunctionCache"  # cache=True: compiled once per machine


# ---------------------------------------------------------------------------------------------- neck, base
def test_joint_limits_and_speed_are_never_exceeded():
    sim = Simulator(_room([]))
    geom = sim.geometry
    rng = np.random.default_rng(11)
    previous = np.array(sim.neck_angles)
    start_ns = sim.time_ns
    assert start_ns == EPOCH_NS
    for i in range(400):
        if i % 7 == 0:
            yaw, pitch = rng.uniform(-2.5, 2.5), rng.uniform(-1.5, 1.5)
            clamped = sim.set_neck_target(yaw, pitch)
            inside = geom.yaw_limits_rad[0] <= yaw <= geom.yaw_limits_rad[1] and (
                geom.pitch_limits_rad[0] <= pitch <= geom.pitch_limits_rad[1]
            )
            assert clamped == (not inside)
        dt = float(rng.uniform(0.001, 0.2))
        before = sim.time_ns
        sim.step(dt)
        now = np.array(sim.neck_angles)
        elapsed = (sim.time_ns - before) * 1e-9
        assert np.all(np.abs(now - previous) <= geom.max_speed_rad_s * elapsed + 1e-12)
        assert geom.yaw_limits_rad[0] <= now[0] <= geom.yaw_limits_rad[1]
        assert geom.pitch_limits_rad[0] <= now[1] <= geom.pitch_limits_rad[1]
        previous = now
    with pytest.raises(ValueError):
        sim.set_neck_target(math.nan, 0.0)


def test_clock_can_restart_at_the_wall_time_and_paths_keep_their_absolute_stamps():
    sim = Simulator(_room([]))
    wall_ns = 1_765_000_000_123_456_789
    sim.set_time_ns(wall_ns)
    assert sim.time_ns == wall_ns and sim.base_pose == (0.0, 0.0, 0.0)
    times, poses = _timed_line((0.0, 0.0), (1.5, 0.0))
    sim.follow_path(times, poses, wall_ns + 1_000_000_000)  # starts 1 s from now
    sim.step(1.0)
    assert sim.base_pose[:2] == pytest.approx((0.0, 0.0), abs=1e-12)
    sim.step(2.0)
    assert sim.base_pose[:2] == pytest.approx((0.3, 0.0), abs=1e-9)
    assert sim.time_ns == wall_ns + 3_000_000_000
    for bad in (0, -5):
        with pytest.raises(ValueError, match="time_ns"):
            sim.set_time_ns(bad)
    assert sim.time_ns == wall_ns + 3_000_000_000


def _timed_line(start, end, speed_mps=0.15, step_m=0.15):
    start, end = np.asarray(start, float), np.asarray(end, float)
    length = float(np.linalg.norm(end - start))
    count = int(math.ceil(length / step_m)) + 1
    xy = np.linspace(start, end, count)
    yaw = math.atan2(*(end - start)[::-1])
    poses = np.column_stack([xy, np.full(count, yaw)])
    return np.linspace(0.0, length / speed_mps, count), poses


def test_walking_follows_the_timed_path():
    sim = Simulator(_room([]))
    times, poses = _timed_line((0.0, 0.0), (1.5, 0.0))
    sim.follow_path(times, poses, sim.time_ns)
    for _ in range(50):  # 5 s at 10 Hz: 0.75 m at 0.15 m/s
        sim.step(0.1)
    assert sim.base_pose == pytest.approx((0.75, 0.0, 0.0), abs=1e-9)
    assert sim.walking
    for _ in range(60):
        sim.step(0.1)
    assert sim.base_pose == pytest.approx((1.5, 0.0, 0.0), abs=1e-9)
    assert not sim.walking and not sim.collided
    # the cameras ride on the base
    left, _ = sim.camera_poses_odom()
    np.testing.assert_allclose(left[:3, 3], [1.58, 0.0325, 1.25], atol=1e-9)
    # a new path replaces the old one; it starts later: the robot waits, then turns and walks
    times, poses = _timed_line((1.5, 0.0), (1.5, 1.0))
    sim.follow_path(times, poses, sim.time_ns + 1_000_000_000)
    sim.step(0.5)
    assert sim.base_pose[:2] == pytest.approx((1.5, 0.0), abs=1e-9)
    for _ in range(100):
        sim.step(0.1)
    assert sim.base_pose == pytest.approx((1.5, 1.0, math.pi / 2.0), abs=1e-9)


def test_collided_is_true_for_a_path_through_a_box_and_false_for_one_around_it():
    box = [{"type": "box", "center": [1.5, 0.0, 0.15], "size": [0.3, 0.3, 0.3], "yaw_deg": 30}]
    through = Simulator(_room(box))
    through.follow_path(*_timed_line((0.0, 0.0), (3.0, 0.0)), through.time_ns)
    around = Simulator(_room(box, robot=(0.0, -0.7, 0.0)))
    around.follow_path(*_timed_line((0.0, -0.7), (3.0, -0.7)), around.time_ns)  # 0.7 m > 0.3 + 0.21 + margin
    for _ in range(25):
        through.step(1.0)
        around.step(1.0)
    assert through.collided and through.first_collision_ns is not None
    assert not around.collided and around.first_collision_ns is None
    assert around.base_pose[:2] == pytest.approx((3.0, -0.7))
    # the footprint grazing the box by 2 cm counts
    box_half_extent_y = 0.15 * (math.cos(math.radians(30)) + math.sin(math.radians(30)))
    graze_y = -box_half_extent_y - ROBOT_FOOTPRINT_M / 2 + 0.02
    graze = Simulator(_room(box, robot=(0.0, graze_y, 0.0)))
    graze.follow_path(*_timed_line((0.0, graze_y), (3.0, graze_y)), graze.time_ns)
    graze.step(25.0)  # one big step: sampled along the way
    assert graze.collided


def test_follow_path_rejects_bad_input_and_keeps_the_old_path():
    sim = Simulator(_room([]))
    times, poses = _timed_line((0.0, 0.0), (1.0, 0.0))
    sim.follow_path(times, poses, sim.time_ns)
    with pytest.raises(ValueError):
        sim.follow_path(times[::-1], poses, sim.time_ns)
    with pytest.raises(ValueError):
        sim.follow_path(times, poses[:, :2], sim.time_ns)
    bad = poses.copy()
    bad[1, 0] = math.nan
    with pytest.raises(ValueError):
        sim.follow_path(times, bad, sim.time_ns)
    sim.step(100.0)
    assert sim.base_pose[:2] == pytest.approx((1.0, 0.0))
    assert sim.reached_goal(tolerance_m=2.01) and not sim.reached_goal(tolerance_m=1.9)


def test_unreachable_gaze_is_clamped_and_mismatched_rig_rejected():
    sim = Simulator(_room([]))
    assert sim.look_at(np.array([-1.0, 3.0, 0.0])) is True  # behind on the left: beyond the yaw limit
    assert sim.neck_target[0] == pytest.approx(sim.geometry.yaw_limits_rad[1])
    sim.step(0.1)  # ramping up all the way (full speed after 0.25 s)
    # the 60 deg: a 0.25 s ramp, coasting (60 / 90 - 0.25) s rounded up to 0.417 s, a 0.25 s brake; the
    # coasting speed covers the distance exactly, the ramp's acceleration follows (just below the limit)
    accel = sim.geometry.yaw_limits_rad[1] / (0.25 + 0.417) / 0.25
    assert accel == pytest.approx(sim.geometry.max_accel_rad_s2, rel=1e-3)
    assert sim.neck_angles[0] == pytest.approx(0.5 * accel * 0.1**2, abs=1e-12)
    assert sim.neck_velocities[0] == pytest.approx(accel * 0.1, abs=1e-12)
    with pytest.raises(ValueError):
        sim.look_at(np.array([0.0, 0.0, 1.0]))  # on the neck axis
    assert sim.neck_target[0] == pytest.approx(sim.geometry.yaw_limits_rad[1])  # unchanged
    with pytest.raises(ValueError, match="baseline"):
        Simulator(_room([]), rig=StereoRig(baseline_m=0.1))


def test_room_centre_is_honoured():
    corridor = load_scenario(SCENARIOS / "corridor.yaml")
    assert corridor.room_center_m == (4.0, 0.0)
    scene = Scene(corridor)
    assert not scene.footprint_overlaps(7.0, 0.4, 0.0)  # the goal
    assert scene.footprint_overlaps(-0.8, 0.0, 0.0)  # 1 m behind the start is the end wall
    depth, _, _ = scene.raycast(np.array([0.0, 0.0, 1.25]), np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]))
    np.testing.assert_allclose(depth, [1.2, 1.0])
