"""Head kinematics of the simulated KOBIAN (pure, no ROS): camera poses, exact gaze IK, limits, speed."""

import math

import numpy as np
import pytest

from gaze_nav.camera_model import CameraModel
from gaze_nav.core.kobian import HeadGeometry, camera_poses, clamp_angles, gaze_angles, step_towards
from gaze_nav.geometry import OPTICAL_FROM_BODY, invert, make_transform, rot_y, rot_z, transform_points

GEOM = HeadGeometry()
CAMERA = CameraModel.ideal(320, 240, math.radians(60.0))


def _project_left(geom: HeadGeometry, yaw: float, pitch: float, point_base: np.ndarray) -> np.ndarray:
    left, _ = camera_poses(geom, yaw, pitch)
    return CAMERA.project(transform_points(invert(left), point_base.reshape(1, 3)))[0]


def test_level_head_poses_match_the_geometry():
    left, right = camera_poses(GEOM, 0.0, 0.0)
    np.testing.assert_allclose(left[:3, 3], [0.08, 0.0325, 1.25])
    np.testing.assert_allclose(right[:3, 3], [0.08, -0.0325, 1.25])
    np.testing.assert_allclose(left[:3, :3], OPTICAL_FROM_BODY)  # optical z = base x, optical x = -base y
    np.testing.assert_allclose(GEOM.camera_height_m, 1.25)


@pytest.mark.parametrize("yaw, pitch", [(0.0, 0.0), (0.4, -0.2), (-1.0, 0.8), (0.2, 0.5)])
def test_right_camera_is_one_baseline_along_left_optical_x(yaw, pitch):
    left, right = camera_poses(GEOM, yaw, pitch)
    right_in_left = invert(left) @ right
    expected = make_transform(np.eye(3), (GEOM.baseline_m, 0.0, 0.0))
    np.testing.assert_allclose(right_in_left, expected, atol=1e-12)


def test_pitch_positive_looks_down_and_yaw_positive_looks_left():
    down, _ = camera_poses(GEOM, 0.0, math.radians(30.0))
    left_turn, _ = camera_poses(GEOM, math.radians(30.0), 0.0)
    assert down[2, 2] == pytest.approx(-math.sin(math.radians(30.0)))  # optical z gets a -z component
    assert left_turn[1, 2] == pytest.approx(math.sin(math.radians(30.0)))  # optical z gets a +y component


@pytest.mark.parametrize(
    "yaw, pitch, distance",
    [(0.0, 0.0, 2.0), (0.5, 0.3, 1.0), (-0.9, 0.7, 3.5), (0.3, -0.3, 4.0), (1.2, 0.1, 0.6)],
)
def test_gaze_angles_invert_the_forward_kinematics_exactly(yaw, pitch, distance):
    # a point on the left camera's optical axis for (yaw, pitch), built from the model's definition
    t_base_head = make_transform(rot_z(yaw) @ rot_y(pitch), (GEOM.neck_x_m, 0.0, GEOM.neck_height_m))
    on_axis = np.array([GEOM.camera_forward_m + distance, GEOM.baseline_m / 2.0, GEOM.camera_up_m])
    point = transform_points(t_base_head, on_axis.reshape(1, 3))[0]
    got = gaze_angles(GEOM, point)
    assert got == pytest.approx((yaw, pitch), abs=1e-12)


def test_gaze_angles_centre_random_points_in_the_left_image():
    rng = np.random.default_rng(3)
    for _ in range(200):
        point = np.array([rng.uniform(0.4, 5.0), rng.uniform(-3.0, 3.0), rng.uniform(0.0, 2.0)])
        yaw, pitch = gaze_angles(GEOM, point)
        np.testing.assert_allclose(_project_left(GEOM, yaw, pitch, point), [CAMERA.cx, CAMERA.cy], atol=1e-6)


def test_gaze_point_on_the_level_left_axis_needs_no_motion():
    point = np.array([5.0, GEOM.baseline_m / 2.0, 1.25])
    assert gaze_angles(GEOM, point) == pytest.approx((0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize(
    "point",
    [
        np.array([0.0, 0.0, 0.5]),  # on the neck yaw axis
        np.array([np.nan, 1.0, 0.0]),
        np.array([0.07, 0.0325, 1.25]),  # level with the lens but 1 cm behind it
        np.array([1.0, 2.0]),
    ],
)
def test_gaze_angles_rejects_points_it_cannot_look_at(point):
    with pytest.raises(ValueError):
        gaze_angles(GEOM, point)


def test_clamp_angles():
    assert clamp_angles(GEOM, 0.1, 0.2) == (0.1, 0.2, False)
    assert clamp_angles(GEOM, 2.0, -1.0) == pytest.approx((math.radians(60.0), math.radians(-20.0), True))
    assert clamp_angles(GEOM, -2.0, 1.5) == pytest.approx((math.radians(-60.0), math.radians(50.0), True))
    with pytest.raises(ValueError):
        clamp_angles(GEOM, math.nan, 0.0)


def test_step_towards_limits_each_joint_and_stops_on_target():
    got = step_towards(np.array([0.0, 0.0]), np.array([1.0, -0.05]), 0.5, 0.2)
    np.testing.assert_allclose(got, [0.1, -0.05])  # yaw limited to 0.5 rad/s * 0.2 s; pitch arrives
    got = step_towards(np.array([0.0, 0.0]), np.array([1.0, 1.0]), np.array([1.0, 0.25]), 0.1)
    np.testing.assert_allclose(got, [0.1, 0.025])
    np.testing.assert_allclose(step_towards(np.array([0.3, 0.2]), np.array([0.3, 0.2]), 1.0, 1.0), [0.3, 0.2])
    with pytest.raises(ValueError):
        step_towards(np.zeros(2), np.ones(2), 1.0, -0.1)


def test_head_geometry_validates():
    with pytest.raises(ValueError, match="yaw_limits_rad"):
        HeadGeometry(yaw_limits_rad=(1.0, -1.0))
    with pytest.raises(ValueError, match="baseline_m"):
        HeadGeometry(baseline_m=0.0)
