"""Tests of the pure stereo core (no ROS): synthetic scenes with exact geometry.

The scenes are fronto-parallel textured planes seen by an ideal rectified pair (320 × 240, 60° hfov,
6.5 cm baseline, as the paper's KOBIAN cameras). Each camera is ray-cast: a pixel sees the first plane
its ray hits and samples that plane's texture (a smooth random pattern fixed to the plane, bilinear
interpolation), so the right image is the left one shifted by the true sub-pixel disparity
``fx · B / Z`` per pixel, occlusions included.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from gaze_nav.camera_model import CameraModel
from gaze_nav.core.stereo import (
    StereoConfig,
    StereoInputError,
    StereoProcessor,
    check_block_size,
    check_num_disparities,
    reprojection_matrix,
    to_grey,
)

WIDTH, HEIGHT = 320, 240
HFOV_RAD = math.radians(60.0)
BASELINE_M = 0.065
TEXEL_M = 0.008  # texture cell on the planes [m]: about 1.1 px at 1.2 m, 0.6 px at 3 m before smoothing


@dataclass(frozen=True)
class Plane:
    """A fronto-parallel plane at depth ``depth_m`` covering x in [x_min_m, x_max_m] (left optical frame)."""

    depth_m: float
    x_min_m: float = -math.inf
    x_max_m: float = math.inf


def camera_pair() -> tuple[CameraModel, CameraModel]:
    """The ideal rectified pair of the tests."""
    left = CameraModel.ideal(WIDTH, HEIGHT, HFOV_RAD, "camera_left_optical_frame")
    right = CameraModel.ideal(WIDTH, HEIGHT, HFOV_RAD, "camera_right_optical_frame", BASELINE_M, right=True)
    return left, right


def _texture(seed: int) -> np.ndarray:
    """A smooth random texture, 1024 × 1024 texels of TEXEL_M, float32 in [0, 255]."""
    rng = np.random.default_rng(seed)
    noise = rng.uniform(0.0, 255.0, (1024, 1024)).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), 1.5)
    return cv2.normalize(smooth, None, 0.0, 255.0, cv2.NORM_MINMAX)


def render(planes: list[Plane], camera_x_m: float, model: CameraModel, seed: int = 0) -> np.ndarray:
    """Ray-cast ``planes`` from a camera at x = ``camera_x_m`` [m] (left optical frame); mono8 image.

    Each plane carries its own texture (seed + index) fixed to its surface, sampled bilinearly.
    """
    u, v = np.meshgrid(np.arange(model.width, dtype=np.float64), np.arange(model.height, dtype=np.float64))
    ray_x, ray_y = (u - model.cx) / model.fx, (v - model.cy) / model.fy
    best_depth = np.full(u.shape, np.inf)
    image = np.zeros(u.shape, dtype=np.float32)
    for index, plane in enumerate(planes):
        x = camera_x_m + ray_x * plane.depth_m
        hit = (x >= plane.x_min_m) & (x <= plane.x_max_m) & (plane.depth_m < best_depth)
        texture = _texture(seed + index)
        map_x = (x / TEXEL_M + texture.shape[1] / 2).astype(np.float32)
        map_y = (ray_y * plane.depth_m / TEXEL_M + texture.shape[0] / 2).astype(np.float32)
        sample = cv2.remap(texture, map_x, map_y, cv2.INTER_LINEAR)
        image[hit] = sample[hit]
        best_depth[hit] = plane.depth_m
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def render_pair(
    planes: list[Plane], seed: int = 0
) -> tuple[np.ndarray, np.ndarray, CameraModel, CameraModel]:
    """(left, right, left_model, right_model) of ``planes`` seen by :func:`camera_pair`."""
    left_model, right_model = camera_pair()
    return (render(planes, 0.0, left_model, seed), render(planes, BASELINE_M, right_model, seed),
            left_model, right_model)


@pytest.mark.parametrize("algorithm", ["bm", "sgbm"])
def test_fronto_parallel_plane_depth_within_3_percent(algorithm: str) -> None:
    left, right, lm, rm = render_pair([Plane(2.0)])
    result = StereoProcessor(StereoConfig(algorithm=algorithm)).process(left, right, lm, rm)
    assert result.points_m.dtype == np.float32 and result.points_m.shape[1] == 3
    assert result.points_m.shape[0] == int(result.valid.sum())
    # Most of the matchable window is valid on a well-textured plane.
    x, y, w, h = result.valid_window
    assert result.valid[y:y + h, x:x + w].mean() > 0.9
    z = result.points_m[:, 2]
    assert abs(np.median(z) - 2.0) < 0.03 * 2.0
    # The disparity is the exact f·B/Z (9.007 px here).
    expected_d = lm.fx * BASELINE_M / 2.0
    assert abs(np.median(result.disparity_px[result.valid]) - expected_d) < 0.03 * expected_d
    # X and Y follow the pinhole model: X = (u - cx) Z / fx at the valid pixels.
    rows, cols = np.nonzero(result.valid)
    np.testing.assert_allclose(result.points_m[:, 0], (cols - lm.cx) * z / lm.fx, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(result.points_m[:, 1], (rows - lm.cy) * z / lm.fy, rtol=1e-5, atol=1e-6)
    assert result.focal_px == pytest.approx(lm.fx)
    assert result.baseline_m == pytest.approx(BASELINE_M)


@pytest.mark.parametrize("algorithm", ["bm", "sgbm"])
def test_two_plane_step_separates_the_planes(algorithm: str) -> None:
    near_m, far_m = 1.2, 2.5
    left, right, lm, rm = render_pair([Plane(near_m, x_max_m=0.0), Plane(far_m)])
    result = StereoProcessor(StereoConfig(algorithm=algorithm)).process(left, right, lm, rm)
    points = result.points_m
    # The near plane covers the left half of the left image (x < 0), the far plane the rest.
    near = points[points[:, 0] < -0.05]
    far = points[points[:, 0] > 0.05]
    assert len(near) > 5000 and len(far) > 5000
    assert abs(np.median(near[:, 2]) - near_m) < 0.03 * near_m
    assert abs(np.median(far[:, 2]) - far_m) < 0.03 * far_m
    # Separated: nearly every point lies on one of the two planes, not smeared between them.
    on_a_plane = (np.abs(points[:, 2] - near_m) < 0.1 * near_m) | (np.abs(points[:, 2] - far_m) < 0.1 * far_m)
    assert on_a_plane.mean() > 0.95


def test_depth_limits_cut_points() -> None:
    left, right, lm, rm = render_pair([Plane(1.2, x_max_m=0.0), Plane(2.5)])
    result = StereoProcessor(StereoConfig(max_depth_m=2.0)).process(left, right, lm, rm)
    assert result.points_m[:, 2].max() <= 2.0
    assert abs(np.median(result.points_m[:, 2]) - 1.2) < 0.05
    # Invalid pixels carry min_disparity - 1, the DisparityImage convention.
    assert np.all(result.disparity_px[~result.valid] == -1.0)
    result = StereoProcessor(StereoConfig(min_depth_m=2.0)).process(left, right, lm, rm)
    assert result.points_m[:, 2].min() >= 2.0


def test_reprojection_matrix_matches_opencv() -> None:
    """Q built from the P matrices reprojects like cv2.reprojectImageTo3D, and gives Z = f·B/d."""
    lm, rm = camera_pair()
    q = reprojection_matrix(lm, rm)
    disparity = np.full((HEIGHT, WIDTH), 10.0, dtype=np.float32)
    xyz = cv2.reprojectImageTo3D(disparity, q)
    np.testing.assert_allclose(xyz[..., 2], lm.fx * BASELINE_M / 10.0, rtol=1e-5)
    np.testing.assert_allclose(xyz[0, 0, 0], -lm.cx * xyz[0, 0, 2] / lm.fx, rtol=1e-5)


def test_rectification_undoes_known_camera_rotations() -> None:
    """Raw cameras rotated by R_left, R_right are rectified with K, D, R, P and give the true depth.

    The right camera is pitched by 1.5° (rows misaligned by about 7 px), so matching the raw images
    fails; rectifying with the CameraInfo R matrices restores the plane at 2 m.
    """
    left, right, lm, rm = render_pair([Plane(2.0)])
    k = lm.K
    rot_left = cv2.Rodrigues(np.array([0.0, math.radians(2.0), 0.0]))[0]  # rectified <- raw camera
    rot_right = cv2.Rodrigues(np.array([math.radians(1.5), 0.0, 0.0]))[0]

    def raw(image: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        # initUndistortRectifyMap samples raw = K R^T P^-1 rect; warp the rectified image the same way.
        return cv2.warpPerspective(image, k @ rotation.T @ np.linalg.inv(k), (WIDTH, HEIGHT),
                                   flags=cv2.INTER_LINEAR)

    raw_left, raw_right = raw(left, rot_left), raw(right, rot_right)
    raw_lm = CameraModel(WIDTH, HEIGHT, k, np.zeros(5), rot_left, lm.P, lm.frame_id)
    raw_rm = CameraModel(WIDTH, HEIGHT, k, np.zeros(5), rot_right, rm.P, rm.frame_id)
    result = StereoProcessor(StereoConfig(rectify=True)).process(raw_left, raw_right, raw_lm, raw_rm)
    # Points come back in the raw left camera frame (R_left^T p_rect): rotate them back to check.
    rectified = result.points_m.astype(np.float64) @ rot_left.T
    assert result.valid.sum() > 20000
    assert abs(np.median(rectified[:, 2]) - 2.0) < 0.03 * 2.0
    assert np.percentile(np.abs(rectified[:, 2] - 2.0), 90) < 0.1
    # The raw frame sees the plane tilted by 2° about y: (R p)_z = -sin(a) x + cos(a) z = 2, so
    # z_raw = (2 + x_raw sin a) / cos a, slope tan(2°).
    tilt = np.polyfit(result.points_m[:, 0], result.points_m[:, 2], 1)[0]
    assert tilt == pytest.approx(math.tan(math.radians(2.0)), abs=0.005)
    unrectified = StereoProcessor(StereoConfig()).process(raw_left, raw_right, raw_lm, raw_rm)
    good = np.abs(unrectified.points_m[:, 2] - 2.0) < 0.1
    assert good.sum() < 0.5 * result.valid.sum()


def test_rectification_maps_are_cached_until_calibration_changes() -> None:
    left, right, lm, rm = render_pair([Plane(2.0)])
    processor = StereoProcessor(StereoConfig(rectify=True))
    processor.process(left, right, lm, rm)
    maps = processor._rect_cache["left"][1]
    processor.process(left, right, lm, rm)
    assert processor._rect_cache["left"][1] is maps
    changed = CameraModel(WIDTH, HEIGHT, lm.K, np.array([0.01, 0, 0, 0, 0]), lm.R, lm.P, lm.frame_id)
    processor.process(left, right, changed, rm)
    assert processor._rect_cache["left"][1] is not maps


def test_colour_encodings_are_converted_to_grey() -> None:
    left, right, lm, rm = render_pair([Plane(2.0)])
    bgr_left, bgr_right = cv2.cvtColor(left, cv2.COLOR_GRAY2BGR), cv2.cvtColor(right, cv2.COLOR_GRAY2BGR)
    np.testing.assert_array_equal(to_grey(bgr_left, "bgr8"), left)
    np.testing.assert_array_equal(to_grey(bgr_left, "rgb8"), left)
    result = StereoProcessor().process(bgr_left, bgr_right, lm, rm, encoding="bgr8")
    assert abs(np.median(result.points_m[:, 2]) - 2.0) < 0.06


def test_set_config_takes_effect_on_next_pair() -> None:
    left, right, lm, rm = render_pair([Plane(2.0)])
    processor = StereoProcessor()
    first = processor.process(left, right, lm, rm)
    processor.set_config(StereoConfig(num_disparities=32, block_size=9))
    second = processor.process(left, right, lm, rm)
    assert second.max_disparity_px == 31.0 and first.max_disparity_px == 63.0
    assert second.valid_window[0] < first.valid_window[0]  # fewer columns lost on the left


def _bad_model(model: CameraModel, **changes: object) -> CameraModel:
    values = {name: getattr(model, name) for name in ("width", "height", "K", "D", "R", "P", "frame_id")}
    values.update(changes)
    return CameraModel(**values)


def _zero_focal(model: CameraModel) -> CameraModel:
    p = model.P.copy()
    p[0, 0] = 0.0
    return _bad_model(model, P=p)


def _zero_baseline(model: CameraModel) -> CameraModel:
    p = model.P.copy()
    p[0, 3] = 0.0
    return _bad_model(model, P=p)


@pytest.mark.parametrize(
    ("case", "match"),
    [
        ("size_mismatch", "right image is"),
        ("info_size", "CameraInfo says"),
        ("encoding", "unsupported encoding"),
        ("zero_focal", "zero focal length"),
        ("zero_baseline", "baseline must be positive"),
    ],
)
def test_bad_inputs_raise_clear_errors(case: str, match: str) -> None:
    left, right, lm, rm = render_pair([Plane(2.0)])
    encoding = "mono8"
    if case == "size_mismatch":
        right = right[:, :-2]
    elif case == "info_size":
        lm, rm = _bad_model(lm, width=640), _bad_model(rm, width=640)
    elif case == "encoding":
        encoding = "yuv422"
    elif case == "zero_focal":
        rm = _zero_focal(rm)
    elif case == "zero_baseline":
        rm = _zero_baseline(rm)
    with pytest.raises(StereoInputError, match=match):
        StereoProcessor().process(left, right, lm, rm, encoding=encoding)


def test_invalid_configs_are_rejected_with_a_reason() -> None:
    assert check_num_disparities(64) is None and "multiple of 16" in check_num_disparities(50)
    assert check_block_size(15) is None and "odd" in check_block_size(16)
    with pytest.raises(ValueError, match="multiple of 16"):
        StereoConfig(num_disparities=40)
    with pytest.raises(ValueError, match="odd"):
        StereoConfig(block_size=8)
    with pytest.raises(ValueError, match="greater than min_depth_m"):
        StereoConfig(min_depth_m=3.0, max_depth_m=2.0)
    with pytest.raises(ValueError, match="algorithm"):
        StereoConfig(algorithm="census")


def test_discontinuity_filter_removes_points_smeared_between_an_edge_and_the_background() -> None:
    # Block matching gives background pixels next to an occluding edge the foreground's disparity (up to
    # half a block): reprojected, they float between the two planes. The filter drops them.
    near_m, far_m = 1.0, 3.0  # a 10 cm wide post (a chair leg, say) 2 m in front of a wall
    left, right, lm, rm = render_pair([Plane(near_m, x_min_m=-0.05, x_max_m=0.05), Plane(far_m)])

    def between(jump_px: float) -> tuple[int, int]:
        points = StereoProcessor(StereoConfig(max_disparity_jump_px=jump_px)).process(left, right, lm, rm).points_m
        off = (np.abs(points[:, 2] - near_m) > 0.05 * near_m) & (np.abs(points[:, 2] - far_m) > 0.05 * far_m)
        return int(off.sum()), len(points)

    off_unfiltered, n_unfiltered = between(0.0)
    off_filtered, n_filtered = between(1.5)
    assert off_unfiltered > 100
    assert off_filtered < off_unfiltered / 4
    # Only the band along the edge is lost: about a block's width on each side of it.
    assert n_filtered > 0.85 * n_unfiltered
