"""The egocentric occupancy grid core: the paper's eq. 1, 2, 4, 5 and its five steps, without ROS.

Scene of the issue: robot at the odom origin, head yaw 0, left camera at 1.25 m looking along +x, a dense
vertical wall at x = 2 m spanning y in [-1, 1], z in [0.06, 1.54].
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_nav.core.occupancy import (
    EgocentricOccupancyGrid,
    GridPose,
    IterationClock,
    OccupancyConfig,
    binary_entropy_bits,
    grid_pose_from_head,
    logodds,
    probability_of,
)
from gaze_nav.core.raycast import traverse_flat
from gaze_nav.geometry import OPTICAL_FROM_BODY, invert, make_transform, rot_y, rot_z, transform_points

RES = 0.15
CAMERA_HEIGHT_M = 1.25


def camera_pose(x: float = 0.0, y: float = 0.0, yaw: float = 0.0, pitch: float = 0.0) -> np.ndarray:
    """T_odom_camera of an optical camera at (x, y, 1.25 m) with heading ``yaw`` and downward ``pitch``."""
    return make_transform(rot_z(yaw) @ rot_y(pitch) @ OPTICAL_FROM_BODY, (x, y, CAMERA_HEIGHT_M))


def wall_points_odom(x_m: float = 2.0, step_m: float = 0.01) -> np.ndarray:
    """A dense vertical wall at ``x_m``: y in [-1, 1], z in [0.06, 1.54] (odom)."""
    ys, zs = np.meshgrid(np.arange(-1.0, 1.0 + 1e-9, step_m), np.arange(0.06, 1.54 + 1e-9, step_m))
    return np.stack([np.full(ys.size, x_m), ys.ravel(), zs.ravel()], axis=1)


def to_sensor(t_odom_sensor: np.ndarray, points_odom: np.ndarray) -> np.ndarray:
    """Odom points in the sensor frame, float32 as from a PointCloud2."""
    return transform_points(invert(t_odom_sensor), points_odom).astype(np.float32)


def column(views, x_m: float, y_m: float = 0.0) -> tuple[int, int]:
    """(iy, ix) of the egocentric column containing gaze_grid point (x, y)."""
    nx = views.top_probability.shape[1]
    ny = views.top_probability.shape[0]
    return int(round(y_m / RES + (ny - 1) / 2)), int(round(x_m / RES + (nx - 1) / 2))


def percent(p: float) -> int:
    return int(np.rint(100.0 * p))


@pytest.fixture
def wall_grid() -> tuple[EgocentricOccupancyGrid, np.ndarray, np.ndarray]:
    pose = camera_pose()
    return EgocentricOccupancyGrid(), pose, to_sensor(pose, wall_points_odom())


# ---------------------------------------------------------------- equations


def test_logodds_and_entropy_follow_eq_1_and_4():
    assert logodds(0.5) == 0.0
    assert logodds(0.7) == pytest.approx(math.log(0.7 / 0.3))
    assert probability_of(logodds(0.4)) == pytest.approx(0.4)
    assert probability_of(10.0) == pytest.approx(0.9999546, abs=1e-7)  # paper: L = 10 -> 0.9995 (rounded)
    assert binary_entropy_bits(0.5) == pytest.approx(1.0)
    assert binary_entropy_bits(0.7) == pytest.approx(-(0.7 * math.log2(0.7) + 0.3 * math.log2(0.3)))
    np.testing.assert_allclose(binary_entropy_bits(np.array([0.0, 1.0])), [0.0, 0.0])


def test_grid_pose_is_head_projected_on_floor_with_optical_yaw():
    pose = grid_pose_from_head(camera_pose(1.0, -2.0, yaw=math.radians(90.0), pitch=0.4))
    assert (pose.x_m, pose.y_m) == pytest.approx((1.0, -2.0))
    assert pose.yaw_rad == pytest.approx(math.radians(90.0))
    np.testing.assert_allclose(pose.matrix()[:3, 3], [1.0, -2.0, 0.0])


def test_default_geometry_is_the_papers():
    cfg = OccupancyConfig()
    assert cfg.size_cells == (61, 61, 5)
    assert (cfg.resolution_xy_m, cfg.resolution_z_m) == (0.15, 0.30)
    assert (cfg.p_occupied, cfg.p_free, cfg.p_prior, cfg.logodds_limit) == (0.7, 0.4, 0.5, 10.0)
    assert cfg.storage_cells >= math.ceil(61 * math.sqrt(2)) and cfg.storage_cells % 2 == 1
    centres = EgocentricOccupancyGrid(cfg).cell_centres()
    assert centres.shape == (61, 61, 5, 3)
    np.testing.assert_allclose(centres[30, 30, 0], [0.0, 0.0, cfg.z_min_m + 0.15])
    np.testing.assert_allclose(centres[0, 0, 4], [-30 * RES, -30 * RES, cfg.z_min_m + 4.5 * 0.30])
    np.testing.assert_allclose(centres[0, 1, 0, 0] - centres[0, 0, 0, 0], RES)  # x along ix


@pytest.mark.parametrize("bad", [
    {"size_cells": (61, 61)}, {"p_occupied": 0.4}, {"p_free": 0.6}, {"resolution_xy_m": 0.0},
    {"max_range_m": math.nan},
])
def test_config_rejects_impossible_values(bad):
    with pytest.raises(ValueError):
        OccupancyConfig(**bad)


# ---------------------------------------------------------------- the wall scene


def test_one_scan_of_a_wall(wall_grid):
    grid, pose, points = wall_grid
    result = grid.integrate(points, pose)
    views = grid.views()
    assert result.points_used == len(points)
    wall, front, behind = column(views, 2.0), column(views, 1.7), column(views, 3.0)
    assert percent(views.top_probability[wall]) == 70
    np.testing.assert_allclose(views.probability[wall], 0.7)  # all 5 layers hit by the wall
    assert percent(views.top_probability[front]) == 40
    np.testing.assert_allclose(views.probability[front], 0.4)  # every layer crossed by a ray
    assert not views.column_observed[behind]
    assert views.column_observed[wall] and views.column_observed[front]
    # eq. 4 / 5: a column of 5 free cells, and an unobserved column at 5 x 1 bit.
    assert views.column_entropy_bits[front] == pytest.approx(5 * binary_entropy_bits(0.4))
    assert views.column_entropy_bits[behind] == pytest.approx(5.0)


def test_two_scans_follow_eq_2(wall_grid):
    grid, pose, points = wall_grid
    grid.integrate(points, pose)
    grid.integrate(points, pose)
    views = grid.views()
    wall, front = column(views, 2.0), column(views, 1.7)
    np.testing.assert_allclose(views.logodds[wall], 2 * logodds(0.7))
    np.testing.assert_allclose(views.logodds[front], 2 * logodds(0.4))
    assert percent(views.top_probability[wall]) in (84, 85)
    assert percent(views.top_probability[front]) == 31


def test_fifty_scans_sit_at_the_clamp(wall_grid):
    grid, pose, points = wall_grid
    for _ in range(50):
        grid.integrate(points, pose)
    views = grid.views()
    wall, front = column(views, 2.0), column(views, 1.7)
    np.testing.assert_allclose(views.logodds[wall], 10.0)
    np.testing.assert_allclose(views.logodds[front], -10.0)
    assert percent(views.top_probability[wall]) >= 99
    assert views.logodds.max() <= 10.0 and views.logodds.min() >= -10.0


def test_floor_only_cloud_creates_no_occupied_cell():
    grid = EgocentricOccupancyGrid()
    pose = camera_pose(pitch=0.5)
    xs, ys = np.meshgrid(np.arange(0.5, 4.0, 0.02), np.arange(-1.5, 1.5, 0.02))
    floor = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    result = grid.integrate(to_sensor(pose, floor), pose)
    views = grid.views()
    assert result.occupied_cells == 0
    assert views.probability.max() == 0.5
    assert result.free_cells > 0
    # The bottom layer above the floor is cleared where the floor was seen.
    assert views.probability[column(views, 2.0)][0] == pytest.approx(0.4)


def test_points_above_the_grid_only_clear():
    grid = EgocentricOccupancyGrid()
    pose = camera_pose()
    top = grid.config.z_max_m
    ceiling = np.array([[2.0, 0.0, top + 0.2], [2.0, 0.3, top + 0.5]])
    result = grid.integrate(to_sensor(pose, ceiling), pose)
    assert result.occupied_cells == 0 and result.free_cells > 0
    assert grid.views().probability.max() == 0.5


def test_occupied_wins_over_free_within_one_scan_and_each_cell_updates_once():
    grid = EgocentricOccupancyGrid()
    pose = camera_pose()
    # Many points in the cell at (1.5, 0, 1.1) and one behind it whose ray crosses that same cell.
    near = np.tile([1.5, 0.0, 1.25], (100, 1)) + np.linspace(-0.02, 0.02, 100)[:, None]
    far = np.array([[3.0, 0.0, 1.25]])
    grid.integrate(to_sensor(pose, np.vstack([near, far])), pose)
    views = grid.views()
    iy, ix = column(views, 1.5)
    iz = int((1.25 - grid.config.z_min_m) // grid.config.resolution_z_m)
    assert views.probability[iy, ix, iz] == pytest.approx(0.7)  # not free, not 100 updates
    assert views.probability[column(views, 3.0)][iz] == pytest.approx(0.7)
    assert views.probability[column(views, 2.2)][iz] == pytest.approx(0.4)  # between them: free


def test_rays_beyond_max_range_are_cut_and_only_clear():
    config = OccupancyConfig(max_range_m=2.0)
    grid = EgocentricOccupancyGrid(config)
    pose = camera_pose()
    grid.integrate(to_sensor(pose, np.array([[3.5, 0.0, 1.25]])), pose)
    views = grid.views()
    iz = 4
    assert views.probability.max() == 0.5  # nothing occupied
    assert views.probability[column(views, 1.8)][iz] == pytest.approx(0.4)  # cleared up to 2 m
    assert not views.observed[column(views, 2.4)][iz]  # nothing beyond the cut
    assert not views.observed[column(views, 3.5)][iz]


def test_nan_and_inf_points_are_ignored(wall_grid):
    grid, pose, points = wall_grid
    reference = EgocentricOccupancyGrid()
    reference.integrate(points, pose)
    dirty = np.vstack([points, [[np.nan, 0.0, 1.0], [np.inf, 1.0, 1.0], [0.0, -np.inf, np.nan]]])
    result = grid.integrate(dirty.astype(np.float32), pose)
    assert result.points_in == len(points) + 3 and result.points_used == len(points)
    np.testing.assert_array_equal(grid.views().logodds, reference.views().logodds)


def test_blocks_of_the_per_point_pass_do_not_change_the_result(monkeypatch):
    """The per-point pass works in blocks (with NaN rows and cut rays in any block): same map as one block."""
    import gaze_nav.core.occupancy as occupancy

    pose = camera_pose(yaw=0.2, pitch=0.3)
    xs, ys = np.meshgrid(np.arange(0.5, 6.0, 0.05), np.arange(-2.0, 2.0, 0.05))
    floor = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)  # near and beyond max range
    points = to_sensor(pose, np.vstack([floor, wall_points_odom(2.5, 0.02)]))
    points[::97] = np.nan
    whole = EgocentricOccupancyGrid()
    expected = whole.integrate(points, pose)
    monkeypatch.setattr(occupancy, "POINT_BLOCK", 1000)
    blocks = EgocentricOccupancyGrid()
    result = blocks.integrate(points, pose)
    assert result == expected and expected.points_cut > 0 and expected.occupied_cells > 0
    assert expected.points_used == len(points) - len(points[::97])
    np.testing.assert_array_equal(blocks.storage_logodds, whole.storage_logodds)
    np.testing.assert_array_equal(blocks.views().observed, whole.views().observed)


def test_malformed_input_raises_and_changes_nothing(wall_grid):
    grid, pose, points = wall_grid
    grid.integrate(points, pose)
    before = grid.views()
    with pytest.raises(ValueError):
        grid.integrate(points[:, :2], pose)
    bad_pose = pose.copy()
    bad_pose[0, 0] = 5.0
    with pytest.raises(ValueError):
        grid.integrate(points, bad_pose)
    with pytest.raises(ValueError):
        grid.integrate(points, camera_pose(x=np.nan))
    after = grid.views()
    np.testing.assert_array_equal(after.logodds, before.logodds)
    assert after.pose == before.pose


def test_empty_cloud_changes_nothing():
    grid = EgocentricOccupancyGrid()
    result = grid.integrate(np.empty((0, 3), np.float32), camera_pose())
    assert (result.occupied_cells, result.free_cells) == (0, 0)
    assert not grid.views().observed.any()


# ---------------------------------------------------------------- egocentric frame and memory


def test_grid_is_egocentric_with_the_head_yaw():
    grid = EgocentricOccupancyGrid()
    pose = camera_pose(yaw=math.radians(90.0))  # looking along odom +y
    obstacle = np.array([[0.0, 2.0, 1.0]])
    grid.integrate(to_sensor(pose, obstacle), pose)
    views = grid.views()
    assert views.pose.yaw_rad == pytest.approx(math.pi / 2)
    # odom (0, 2) is straight ahead: gaze_grid (2, 0).
    assert views.probability[column(views, 2.0)].max() == pytest.approx(0.7)
    assert views.top_probability.max() == pytest.approx(0.7)
    assert np.count_nonzero(views.top_probability > 0.5) == 1


def test_motion_does_not_erode_the_memory():
    """The issue's retention property: pan 50 steps across +-60 deg, walk 1 m and back, no new scans."""
    grid = EgocentricOccupancyGrid()
    start = camera_pose()
    for yaw_deg in (-30.0, 0.0, 30.0):  # a richer static map: three views of two walls
        pose = camera_pose(yaw=math.radians(yaw_deg))
        scene = np.vstack([wall_points_odom(2.0, 0.03), wall_points_odom(3.2, 0.03) + [0.0, 1.5, 0.0]])
        for _ in range(3):
            grid.integrate(to_sensor(pose, scene), pose)
    grid.move_to(grid_pose_from_head(start))
    before = grid.views()
    stored_values = set(np.unique(before.logodds))
    assert (before.probability > 0.5).any() and (before.probability < 0.5).any()

    yaws = np.radians(np.concatenate([np.linspace(0, 60, 13), np.linspace(60, -60, 25), np.linspace(-60, 0, 12)]))
    assert len(yaws) == 50
    for yaw in yaws:
        grid.move_to(grid_pose_from_head(camera_pose(yaw=yaw)))
        # No blending at any pose: every view value is a stored value.
        assert set(np.unique(grid.views().logodds)) <= stored_values | {0.0}
    grid.move_to(grid_pose_from_head(camera_pose(yaw=math.radians(30.0))))
    turned = grid.views()
    # Each egocentric cell shows the stored cell nearest its centre: at yaw 0 from the origin the
    # egocentric lattice is the odom lattice, so that is ``before`` at the rotated centre's cell.
    centres = grid.cell_centres()[:, :, 0, :2]
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    odom_x = c * centres[..., 0] - s * centres[..., 1]
    odom_y = s * centres[..., 0] + c * centres[..., 1]
    ix = np.rint(odom_x / RES).astype(int) + 30
    iy = np.rint(odom_y / RES).astype(int) + 30
    seen = (ix >= 0) & (ix < 61) & (iy >= 0) & (iy < 61)
    np.testing.assert_array_equal(turned.logodds[seen], before.logodds[iy[seen], ix[seen]])
    assert (turned.probability[seen] > 0.99).sum() > 50  # the walls are there, at full strength
    for step in np.linspace(0.0, 1.0, 11):
        grid.move_to(grid_pose_from_head(camera_pose(x=step)))
    ahead = grid.views()  # 1 m ahead: egocentric cell ix shows the stored cell ix + 7 (1 m / 0.15 m)
    np.testing.assert_array_equal(ahead.logodds[:, :-7], before.logodds[:, 7:])
    for step in np.linspace(1.0, 0.0, 11):
        grid.move_to(grid_pose_from_head(camera_pose(x=step)))
    after = grid.views()
    np.testing.assert_array_equal(after.logodds, before.logodds)  # bit-for-bit: no drift toward 0.5
    np.testing.assert_array_equal(after.observed, before.observed)
    np.testing.assert_array_equal(after.column_observed, before.column_observed)


def test_walking_shifts_the_grid_by_whole_cells(wall_grid):
    grid, pose, points = wall_grid
    grid.integrate(points, pose)
    before = grid.views()
    grid.move_to(GridPose(0.6, 0.0, 0.0))  # 4 cells ahead: the wall is now 1.4 m ahead
    ahead = grid.views()
    np.testing.assert_array_equal(ahead.logodds[:, 4:, :][:, :-4], before.logodds[:, 8:, :])
    np.testing.assert_array_equal(ahead.logodds[:, :-4], before.logodds[:, 4:])
    assert percent(ahead.top_probability[column(ahead, 1.4)]) == 70


def test_updates_stay_inside_the_egocentric_footprint():
    grid = EgocentricOccupancyGrid()
    pose = camera_pose()
    # A wall 4.4 m ahead: near the grid's edge (4.575 m), inside the storage; cut at max range anyway.
    far = wall_points_odom(4.4) + [0.0, 0.0, 0.0]
    grid.integrate(to_sensor(pose, far), pose)
    grid.move_to(GridPose(0.0, 0.0, math.radians(45.0)))  # corners of the storage come into view
    storage = grid.storage_logodds
    assert storage.shape[0] == grid.config.storage_cells
    nx = grid.config.size_cells[0]
    side = grid.config.storage_cells
    margin = (side - nx) // 2
    assert not storage[:, : margin].any() and not storage[:, side - margin:].any()


def test_sensor_model_can_change_live_but_not_the_geometry(wall_grid):
    grid, pose, points = wall_grid
    grid.integrate(points, pose)
    grid.set_sensor_model(OccupancyConfig(p_occupied=0.9, logodds_limit=0.5))
    assert grid.views().logodds.max() == pytest.approx(0.5)  # re-clamped
    with pytest.raises(ValueError):
        grid.set_sensor_model(OccupancyConfig(resolution_xy_m=0.1))


# ---------------------------------------------------------------- ray casting


def _segments_touch_cell(start: np.ndarray, ends: np.ndarray, cell: tuple[int, int, int]) -> bool:
    """True when one of the segments ``start -> ends[:, i]`` meets the unit cube of ``cell`` (Liang-Barsky
    clipping of each segment to the cube)."""
    low = np.asarray(cell, dtype=float)
    t_enter, t_exit = np.zeros(ends.shape[1]), np.ones(ends.shape[1])
    for axis in range(3):
        d = ends[axis] - start[axis]
        with np.errstate(divide="ignore", invalid="ignore"):
            t_low, t_high = (low[axis] - start[axis]) / d, (low[axis] + 1.0 - start[axis]) / d
        near, far = np.where(d > 0.0, t_low, t_high), np.where(d > 0.0, t_high, t_low)
        inside = low[axis] <= start[axis] < low[axis] + 1.0
        near[d == 0.0], far[d == 0.0] = (-np.inf, np.inf) if inside else (np.inf, -np.inf)
        np.maximum(t_enter, near, out=t_enter)
        np.minimum(t_exit, far, out=t_exit)
    return bool(np.any(t_enter <= t_exit + 1e-9))


def test_dda_matches_dense_sampling():
    rng = np.random.default_rng(3)
    start = np.array([10.3, 9.7, 2.4])
    ends = start[:, None] + rng.uniform(-8.0, 8.0, size=(3, 200))
    flat = traverse_flat(start, ends, np.array([-20, -20, -20]), np.array([1, 60, 3600]))
    dda = {(int(f % 60) - 20, int(f // 60 % 60) - 20, int(f // 3600) - 20) for f in flat}
    t = np.linspace(0.0, 1.0, 5001)
    points = start[:, None, None] + (ends - start[:, None])[:, :, None] * t  # (3, rays, samples)
    sampled = {tuple(c) for c in np.unique(np.floor(points).astype(np.int64).reshape(3, -1), axis=1).T}
    assert sampled <= dda  # no cell missed
    # and nothing extra: every DDA cell is touched by a segment (checked by clipping to that cell).
    for cell in sorted(dda)[::7]:
        assert _segments_touch_cell(start, ends, cell), cell


def test_point_threshold_turns_sparse_hits_into_ray_ends() -> None:
    # Two cells 2 m ahead at 0.5 m height: one hit by 2 points, one by 3. With min_points_occupied = 3
    # the first is only the end of rays (measured free, p = 0.4), the second occupied (0.7). With the
    # paper's rule (1) both are occupied.
    t_odom_camera = make_transform(OPTICAL_FROM_BODY, (0.0, 0.0, 1.25))
    sparse = np.array([[2.0, 0.30, 0.5]] * 2)
    dense = np.array([[2.0, -0.30, 0.5]] * 3)
    points = transform_points(invert(t_odom_camera), np.vstack([sparse, dense]))
    ix, iz = math.floor((2.0 + 30.5 * 0.15) / 0.15), math.floor((0.5 - 0.05) / 0.30)
    iy_sparse, iy_dense = (math.floor((y + 30.5 * 0.15) / 0.15) for y in (0.30, -0.30))
    for threshold, expected_sparse in ((1, 0.7), (3, 0.4)):
        grid = EgocentricOccupancyGrid(OccupancyConfig(min_points_occupied=threshold))
        grid.integrate(points, t_odom_camera)
        probability = grid.views().probability
        assert probability[iy_sparse, ix, iz] == pytest.approx(expected_sparse)
        assert probability[iy_dense, ix, iz] == pytest.approx(0.7)
    with pytest.raises(ValueError, match="min_points_occupied"):
        OccupancyConfig(min_points_occupied=0)


def test_a_point_too_low_for_its_range_uncertainty_only_ends_its_ray() -> None:
    # Camera at 1.25 m, range noise 0.01 r^2 [m], 2 sigma. A point 3 m ahead at z = 0.10 m (0.05 m above
    # the grid bottom) has range r = sqrt(9 + 1.15^2) = 3.213 m and falls dh = 1.15 m below the camera:
    # sigma_z = 0.01 * r * dh = 0.0369 m, 2 sigma = 0.0739 m > 0.05 m: its cell is only a ray end (free,
    # 0.4). At z = 0.14 m (0.09 m up, 2 sigma = 0.0706 m) it is occupied (0.7); without the noise model
    # (the paper) both are.
    t_odom_camera = make_transform(OPTICAL_FROM_BODY, (0.0, 0.0, 1.25))
    low, high = np.array([[3.0, 0.30, 0.10]]), np.array([[3.0, -0.30, 0.14]])
    r_low, dh_low = math.hypot(3.0, 1.15), 1.15
    r_high, dh_high = math.hypot(3.0, 1.11), 1.11
    assert 2 * 0.01 * r_low * dh_low > 0.05 and 2 * 0.01 * r_high * dh_high < 0.09  # the cases above
    points = transform_points(invert(t_odom_camera), np.vstack([low, high]))
    ix, iz = math.floor((3.0 + 30.5 * 0.15) / 0.15), 0
    iy_low, iy_high = (math.floor((y + 30.5 * 0.15) / 0.15) for y in (0.30, -0.30))
    for sigma, expected_low in ((0.0, 0.7), (0.01, 0.4)):
        grid = EgocentricOccupancyGrid(OccupancyConfig(range_sigma_per_m2=sigma, height_sigmas=2.0))
        result = grid.integrate(points, t_odom_camera)
        probability = grid.views().probability
        assert probability[iy_low, ix, iz] == pytest.approx(expected_low)
        assert probability[iy_high, ix, iz] == pytest.approx(0.7)
        assert result.points_cut == 0  # only points beyond max range count as cut
    with pytest.raises(ValueError, match="range_sigma_per_m2"):
        OccupancyConfig(range_sigma_per_m2=-0.1)
    with pytest.raises(ValueError, match="height_sigmas"):
        OccupancyConfig(height_sigmas=math.nan)


def test_floor_rays_end_at_the_floor_not_at_the_centre_of_the_cell_below_the_grid() -> None:
    # A floor point 2.1 m ahead (a cell centre in x) of a camera 1.25 m up: its ray enters the first layer
    # (top 0.35 m) only beyond x = 2.1 (1 - 0.35 / 1.25) = 1.51 m. Cast to the centre of the point's cell
    # below the grid (0.15 m under the floor) it would already cross the first layer at x = 1.40 m.
    t_odom_camera = make_transform(OPTICAL_FROM_BODY, (0.0, 0.0, 1.25))
    grid = EgocentricOccupancyGrid(OccupancyConfig())
    grid.integrate(transform_points(invert(t_odom_camera), np.array([[2.1, 0.0, 0.0]] * 5)), t_odom_camera)
    origin_x, origin_y = grid.storage_origin_cell
    column = grid.storage_logodds[round(0.0 / 0.15) - origin_y]
    assert column[round(1.35 / 0.15) - origin_x, 0] == 0.0  # [1.275, 1.425] m: not crossed, the prior
    assert column[round(1.35 / 0.15) - origin_x, 1] < 0.0  # the ray passes there at 0.45 m
    assert column[round(1.65 / 0.15) - origin_x, 0] < 0.0  # and reaches the first layer here


# ---------------------------------------------------------------- the iteration clock


def _closing(clock: IterationClock, stamps: list[int]) -> list[int]:
    return [i for i, stamp in enumerate(stamps) if clock.tick(stamp)]


def test_thirty_frames_of_a_rounded_30_hz_period_close_a_one_second_iteration():
    frame_ns = round(1e9 / 30)  # 33333333 ns: 30 frames are 10 ns short of 1 s
    stamps = [7_000_000_000 + k * frame_ns for k in range(91)]
    clock = IterationClock(1_000_000_000)
    assert _closing(clock, stamps) == [0, 30, 60, 90]  # the first at once, then every 30th frame
    assert clock.iterations == 4 and clock.boundary_ns == 7_000_000_000 + 4_000_000_000


def test_clouds_spanning_k_periods_make_k_maps_after_the_first():
    clock = IterationClock(1_000_000_000)
    stamps = [k * 200_000_000 for k in range(1, 27)]  # 5 Hz for 5 s after the first
    assert _closing(clock, stamps) == [0, 5, 10, 15, 20, 25]


def test_gaps_skip_boundaries_on_the_same_lattice_and_a_jump_back_restarts():
    clock = IterationClock(1_000_000_000)
    s = 1_000_000_000
    assert clock.tick(10 * s) and clock.boundary_ns == 11 * s
    assert not clock.tick(10 * s + s // 2)
    assert not clock.tick(10 * s + s // 4)  # a little older than the newest: nothing
    assert clock.tick(13 * s + s // 2) and clock.boundary_ns == 14 * s  # the gap: 11, 12, 13 passed
    assert not clock.tick(14 * s - 2_000_000)  # 2 ms short of the boundary: more than the tolerance
    assert clock.tick(14 * s - 999_999) and clock.boundary_ns == 15 * s  # within 1 ms: reaches it
    assert clock.tick(2 * s) and clock.restarts == 1 and clock.boundary_ns == 3 * s  # a looping bag
    assert clock.iterations == 4


def test_a_zero_period_closes_every_scan():
    clock = IterationClock(0)
    assert _closing(clock, [5, 5, 7, 3, 9]) == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError):
        IterationClock(-1)


def test_huge_points_are_dropped_like_inf_without_a_numpy_warning(wall_grid):
    import warnings

    from gaze_nav.core.body import KOBIAN_BODY_BOXES, BodyModel

    grid, pose, points = wall_grid
    reference = EgocentricOccupancyGrid()
    reference.integrate(points, pose)
    huge = np.vstack([points, [[3e38, 0.0, 1.0], [1e30, -1e30, 1e30]]]).astype(np.float32)  # finite, squares overflow
    body = BodyModel.from_flat(KOBIAN_BODY_BOXES)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an overflow RuntimeWarning would fail here
        kept, removed = body.remove_from(huge, pose, 0.05)
        result = grid.integrate(kept, pose)
    assert removed == 0 and len(kept) == len(huge)
    assert result.points_in == len(points) + 2 and result.points_used == len(points)
    np.testing.assert_array_equal(grid.views().logodds, reference.views().logodds)
