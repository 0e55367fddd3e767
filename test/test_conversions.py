"""Round trips and malformed inputs of the message <-> numpy conversions."""

import math
import struct

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, Quaternion
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField
from std_msgs.msg import Header

from gaze_nav.camera_model import CameraModel
from gaze_nav.conversions.camera_info import camera_info_to_model, model_to_camera_info, stereo_baseline_m
from gaze_nav.conversions.image import array_to_image, image_to_array
from gaze_nav.conversions.occupancy_grid import (
    GridInfo,
    array_to_grid,
    grid_to_array,
    percent_to_probability,
    probability_to_percent,
)
from gaze_nav.conversions.pointcloud import make_cloud, make_xyz_cloud, read_fields, read_xyz
from gaze_nav.conversions.time import ns_to_stamp, stamp_to_ns
from gaze_nav.conversions.transforms import (
    matrix_to_pose,
    matrix_to_transform,
    pose_to_matrix,
    transform_to_matrix,
)
from gaze_nav.geometry import make_transform, planar_transform, rot_x, rot_z

HEADER = Header(frame_id="camera_left_optical_frame", stamp=Time(sec=12, nanosec=345))


# -- time ---------------------------------------------------------------------------------------
def test_stamp_round_trip():
    assert stamp_to_ns(ns_to_stamp(12_000_000_345)) == 12_000_000_345
    assert ns_to_stamp(1_500_000_000) == Time(sec=1, nanosec=500_000_000)
    with pytest.raises(ValueError, match="negative"):
        ns_to_stamp(-1)


# -- point clouds -------------------------------------------------------------------------------
def test_xyz_cloud_round_trip_is_exact():
    rng = np.random.default_rng(1)
    xyz = rng.normal(size=(100, 3)).astype(np.float32)
    msg = make_xyz_cloud(HEADER, xyz)
    assert (msg.height, msg.width, msg.point_step, msg.row_step) == (1, 100, 12, 1200)
    assert [f.name for f in msg.fields] == ["x", "y", "z"]
    assert msg.is_dense
    np.testing.assert_array_equal(read_xyz(msg), xyz)


def test_cloud_with_mixed_fields_round_trip():
    columns = {
        "x": np.array([1.0, 2.0, 3.0], np.float32),
        "y": np.array([4.0, 5.0, 6.0], np.float32),
        "z": np.array([7.0, 8.0, 9.0], np.float32),
        "intensity": np.array([10, 20, 30], np.uint16),
        "label": np.array([1, 2, 3], np.uint32),
        "weight": np.array([0.5, 0.25, 0.125], np.float64),
    }
    msg = make_cloud(HEADER, columns)
    assert msg.point_step == 4 * 3 + 2 + 4 + 8
    back = read_fields(msg, list(columns))
    for name, values in columns.items():
        np.testing.assert_array_equal(back[name], values)
        assert back[name].dtype == values.dtype


def _padded_cloud(big_endian: bool, height: int = 2, width: int = 3) -> tuple[PointCloud2, np.ndarray]:
    """A hand-packed organized cloud: 16-byte points (x, y, z, 4 pad bytes), 8 bytes of row padding."""
    order = ">" if big_endian else "<"
    points = np.arange(height * width * 3, dtype=np.float32).reshape(height * width, 3)
    points[4, 1] = np.nan
    row_step = width * 16 + 8
    data = bytearray()
    for row in range(height):
        for col in range(width):
            data += struct.pack(order + "fff", *points[row * width + col]) + b"\xaa" * 4
        data += b"\xbb" * 8
    msg = PointCloud2(header=HEADER, height=height, width=width, is_bigendian=big_endian, point_step=16,
                      row_step=row_step, data=bytes(data), is_dense=False)
    msg.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, n in enumerate("xyz")]
    return msg, points


@pytest.mark.parametrize("big_endian", [False, True])
def test_organized_padded_cloud(big_endian):
    msg, points = _padded_cloud(big_endian)
    fields = read_fields(msg, ["x", "y", "z"])
    np.testing.assert_array_equal(fields["x"], points[:, 0])
    np.testing.assert_array_equal(fields["z"], points[:, 2])
    np.testing.assert_array_equal(read_xyz(msg, skip_nans=False), points)
    kept = read_xyz(msg)
    assert len(kept) == 5 and np.isfinite(kept).all()
    np.testing.assert_array_equal(kept, np.delete(points, 4, axis=0))


def test_cloud_data_length_mismatch_raises():
    msg = make_xyz_cloud(HEADER, np.zeros((10, 3), np.float32))
    msg.data = bytes(msg.data)[:-1]
    with pytest.raises(ValueError, match="row_step x height"):
        read_xyz(msg)


def test_cloud_missing_field_raises():
    msg = make_xyz_cloud(HEADER, np.zeros((10, 3), np.float32))
    with pytest.raises(ValueError, match="no field 'intensity'"):
        read_fields(msg, ["intensity"])


def test_cloud_bad_point_step_raises():
    msg = make_xyz_cloud(HEADER, np.zeros((10, 3), np.float32))
    msg.point_step = 8
    with pytest.raises(ValueError, match="overruns point_step"):
        read_xyz(msg)
    msg.point_step = 0
    with pytest.raises(ValueError):
        read_fields(msg, ["x"])


def test_cloud_row_step_too_small_raises():
    msg = make_xyz_cloud(HEADER, np.zeros((10, 3), np.float32))
    msg.row_step = 100
    with pytest.raises(ValueError, match="row_step"):
        read_xyz(msg)


def test_empty_cloud():
    msg = make_xyz_cloud(HEADER, np.zeros((0, 3), np.float32))
    assert read_xyz(msg).shape == (0, 3)


def test_make_cloud_rejects_ragged_columns():
    with pytest.raises(ValueError, match="differ in length"):
        make_cloud(HEADER, {"x": np.zeros(3, np.float32), "y": np.zeros(4, np.float32)})


# -- images ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("encoding", "shape", "dtype"),
    [("mono8", (4, 5), np.uint8), ("mono16", (4, 5), np.uint16), ("bgr8", (4, 5, 3), np.uint8),
     ("rgb8", (4, 5, 3), np.uint8), ("32FC1", (4, 5), np.float32)],
)
def test_image_round_trip(encoding, shape, dtype):
    rng = np.random.default_rng(2)
    array = (rng.random(shape) * 1000).astype(dtype)
    msg = array_to_image(array, encoding, HEADER)
    assert msg.encoding == encoding and msg.header.frame_id == HEADER.frame_id
    np.testing.assert_array_equal(image_to_array(msg), array)


def test_image_with_row_padding_and_big_endian():
    pixels = np.array([[1, 2, 3], [258, 513, 65535]], dtype=np.uint16)
    data = b"".join(struct.pack(">HHH", *row) + b"\x00\x00" for row in pixels)
    msg = Image(height=2, width=3, encoding="mono16", is_bigendian=True, step=8, data=data)
    np.testing.assert_array_equal(image_to_array(msg), pixels)


def test_image_unsupported_encoding_names_it():
    msg = array_to_image(np.zeros((2, 2), np.uint8), "mono8")
    msg.encoding = "bayer_rggb8"
    with pytest.raises(ValueError, match="bayer_rggb8"):
        image_to_array(msg)


def test_image_bad_size_raises():
    msg = array_to_image(np.zeros((2, 2), np.uint8), "mono8")
    msg.data = b"\x00" * 3
    with pytest.raises(ValueError, match="step x height"):
        image_to_array(msg)
    msg = array_to_image(np.zeros((2, 2), np.uint8), "mono8")
    msg.step = 1
    with pytest.raises(ValueError, match="step"):
        image_to_array(msg)


# -- occupancy grids ---------------------------------------------------------------------------
def test_occupancy_grid_round_trip():
    values = np.array([[-1, 0, 100], [50, 70, 40]], dtype=np.int8)
    origin = planar_transform(-1.5, -2.0, 0.0)
    info = GridInfo(0.15, 3, 2, origin, "gaze_grid")
    msg = array_to_grid(values, info, Header(frame_id="gaze_grid"))
    assert (msg.info.width, msg.info.height) == (3, 2)
    assert list(msg.data) == [-1, 0, 100, 50, 70, 40]  # row-major, x along the width
    back, back_info = grid_to_array(msg)
    np.testing.assert_array_equal(back, values)
    assert back_info.resolution_m == pytest.approx(0.15) and back_info.frame_id == "gaze_grid"
    np.testing.assert_allclose(back_info.origin, origin, atol=1e-12)
    xs, ys = back_info.cell_centres()
    assert xs[0, 0] == pytest.approx(-1.5 + 0.075) and ys[1, 2] == pytest.approx(-2.0 + 0.225)


def test_occupancy_grid_malformed():
    msg = array_to_grid(np.zeros((2, 3), np.int8), GridInfo(0.1, 3, 2), Header())
    msg.info.resolution = 0.0
    with pytest.raises(ValueError, match="resolution"):
        grid_to_array(msg)
    msg.info.resolution = 0.1
    msg.info.width = 4
    with pytest.raises(ValueError, match="width x height"):
        grid_to_array(msg)


def test_percent_conversions():
    p = np.array([0.0, 0.004, 0.5, 0.7, 1.0])
    np.testing.assert_array_equal(probability_to_percent(p), [0, 0, 50, 70, 100])
    np.testing.assert_array_equal(probability_to_percent(p, p > 0.1), [-1, -1, 50, 70, 100])
    back = percent_to_probability(np.array([-1, 0, 70, 100], np.int8))
    assert math.isnan(back[0])
    np.testing.assert_allclose(back[1:], [0.0, 0.7, 1.0])


# -- camera info -------------------------------------------------------------------------------
def test_camera_info_round_trip_and_baseline():
    right = CameraModel.ideal(320, 240, math.radians(60.0), "camera_right_optical_frame", 0.065, right=True)
    msg = model_to_camera_info(right, Header(frame_id="camera_right_optical_frame"))
    model = camera_info_to_model(msg)
    assert model == right
    assert stereo_baseline_m(model) == pytest.approx(0.065)
    assert model.fx == pytest.approx(160.0 / math.tan(math.radians(30.0)))


def test_camera_info_malformed():
    msg = CameraInfo(width=320, height=240)
    msg.k = [1.0] * 9
    msg.r = [1.0] * 9
    msg.p = [0.0] * 12
    model = camera_info_to_model(msg)
    with pytest.raises(ValueError, match="focal length"):
        stereo_baseline_m(model)
    msg.k = [float("nan")] * 9
    with pytest.raises(ValueError, match="non-finite"):
        camera_info_to_model(msg)


# -- transforms --------------------------------------------------------------------------------
def test_transform_round_trip():
    matrix = make_transform(rot_z(0.7) @ rot_x(-0.3), (1.0, -2.0, 0.5))
    msg = matrix_to_transform(matrix, "odom", "base_footprint", Time(sec=3))
    assert msg.header.frame_id == "odom" and msg.child_frame_id == "base_footprint"
    np.testing.assert_allclose(transform_to_matrix(msg), matrix, atol=1e-12)
    np.testing.assert_allclose(pose_to_matrix(matrix_to_pose(matrix)), matrix, atol=1e-12)


def test_transform_malformed():
    pose = Pose(orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=0.0))
    with pytest.raises(ValueError, match="quaternion"):
        pose_to_matrix(pose)
    pose = Pose()
    pose.position.x = float("inf")
    with pytest.raises(ValueError, match="non-finite"):
        pose_to_matrix(pose)
