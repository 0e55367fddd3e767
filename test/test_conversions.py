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


# -- path ---------------------------------------------------------------------------------------
def _random_path(rng: np.random.Generator, count: int, frame: str, mixed: bool):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path

    msg = Path(header=Header(frame_id=frame, stamp=Time(sec=int(rng.integers(0, 2**31)),
                                                        nanosec=int(rng.integers(0, 10**9)))))
    for _ in range(count):
        pose = PoseStamped()
        pose.header.frame_id = "f" * int(rng.integers(0, 9)) if mixed else frame
        pose.header.stamp = Time(sec=int(rng.integers(0, 2**31)), nanosec=int(rng.integers(0, 10**9)))
        p, q = rng.normal(0.0, 100.0, 3), rng.normal(0.0, 1.0, 4)
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(v) for v in p)
        o = pose.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in q)
        msg.poses.append(pose)
    return msg


def test_a_path_serialized_by_hand_is_the_message_rclpy_serializes():
    """Every frame length (each shifts the alignment of the doubles after it), mixed pose frames, no poses."""
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message, serialize_message

    from gaze_nav.conversions.path import path_arrays_from_msg

    rng = np.random.default_rng(3)
    for frame_length in range(10):
        for count, mixed in ((0, False), (1, False), (7, False), (30, True)):
            msg = _random_path(rng, count, "o" * frame_length, mixed)
            data = path_arrays_from_msg(msg).serialize()
            assert data[:4] == serialize_message(msg)[:4] == b"\x00\x01\x00\x00"
            assert len(data) == len(serialize_message(msg))
            assert deserialize_message(data, Path) == msg


def test_a_serialized_path_reads_back_exactly():
    from rclpy.serialization import serialize_message

    from gaze_nav.conversions.path import deserialize_path, path_arrays_from_msg

    rng = np.random.default_rng(4)
    for frame_length in range(10):
        msg = _random_path(rng, 12, "o" * frame_length, mixed=frame_length % 2 == 1)
        got, want = deserialize_path(serialize_message(msg)), path_arrays_from_msg(msg)
        assert (got.frame_id, got.stamp_ns, got.pose_frame_ids) == (want.frame_id, want.stamp_ns, want.pose_frame_ids)
        assert np.array_equal(got.pose_stamps_ns, want.pose_stamps_ns)
        assert got.positions.tobytes() == want.positions.tobytes()  # bit for bit
        assert got.orientations.tobytes() == want.orientations.tobytes()
        assert got.to_msg() == msg


def test_a_malformed_serialized_path_raises_value_error():
    from rclpy.serialization import serialize_message

    from gaze_nav.conversions.path import deserialize_path

    data = serialize_message(_random_path(np.random.default_rng(5), 3, "odom", mixed=False))
    deserialize_path(data)
    for end in range(len(data)):  # every truncation
        with pytest.raises(ValueError):
            deserialize_path(data[:end])
    with pytest.raises(ValueError, match="little-endian"):
        deserialize_path(b"\x00\x00\x00\x00" + data[4:])
    with pytest.raises(ValueError, match="poses cannot fit"):
        deserialize_path(data[:24] + struct.pack("<I", 10**6) + data[28:])  # 4 + 20 bytes of header before it
    with pytest.raises(ValueError, match="NUL"):
        deserialize_path(data[:20] + b"X" + data[21:])  # "odom" + NUL at bytes 16..20: its NUL overwritten


def test_a_path_of_arrays_checks_its_lengths_and_stamps():
    from gaze_nav.conversions.path import PathArrays

    path = PathArrays.in_frame("odom", 5, np.array([6, 7]), np.zeros((2, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (2, 1)))
    assert len(path) == 2 and path.pose_frame_ids == ("odom", "odom") and len(path.tail(1)) == 1
    assert path.with_header("map", 9).tail(1).stamp_ns == 9
    with pytest.raises(ValueError, match="2 stamps, 1 positions"):
        PathArrays.in_frame("odom", 5, np.array([6, 7]), np.zeros((1, 3)), np.zeros((2, 4)))
    with pytest.raises(ValueError, match="negative"):
        PathArrays.in_frame("odom", 5, np.array([-1]), np.zeros((1, 3)), np.zeros((1, 4)))


def test_quaternions_of_many_matrices_are_those_of_each_bit_for_bit():
    """Each of the four branches (trace > 0, then the largest diagonal entry), and planar rotations."""
    from gaze_nav.geometry import matrices_to_quats, matrix_to_quat, quat_to_matrix

    rng = np.random.default_rng(6)
    rotations = [quat_to_matrix(*rng.normal(size=4)) for _ in range(2000)]
    rotations += [rot_z(a) for a in rng.uniform(-7.0, 7.0, 2000)] + [rot_z(k * math.pi / 12) for k in range(-24, 25)]
    rotations += [rot_x(math.pi), rot_x(math.pi) @ rot_z(math.pi / 2), rot_z(math.pi)]
    rotations = np.array(rotations)
    got = matrices_to_quats(rotations)
    want = np.array([matrix_to_quat(r) for r in rotations])
    assert got.tobytes() == want.tobytes()
    m = rotations
    trace = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    assert (trace > 0).any() and ((trace <= 0) & (m[:, 0, 0] > m[:, 1, 1]) & (m[:, 0, 0] > m[:, 2, 2])).any()
    assert ((trace <= 0) & (m[:, 1, 1] > m[:, 2, 2]) & ~((m[:, 0, 0] > m[:, 1, 1]) & (m[:, 0, 0] > m[:, 2, 2]))).any()
    assert ((trace <= 0) & (m[:, 2, 2] >= m[:, 1, 1]) & (m[:, 2, 2] >= m[:, 0, 0])).any()


def test_a_quaternion_too_large_or_nan_is_rejected_without_a_numpy_warning() -> None:
    import warnings

    from gaze_nav.geometry import quat_to_matrix

    for q in ((1e200, 0.0, 0.0, 1e200), (math.nan, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.0)):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # an overflow RuntimeWarning would fail here instead of the ValueError
            with pytest.raises(ValueError, match="invalid quaternion"):
                quat_to_matrix(*q)
