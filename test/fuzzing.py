"""Seeded generators of malformed (and a few valid-looking) messages for every subscribed type.

Each generator takes a ``numpy.random.Generator`` and a valid template message and returns a mutated
copy; the mutations are the ones a robot meets: wrong sizes, truncated data, wrong steps, missing
fields, unsupported encodings, NaN/inf, empty arrays, zero or negative resolutions, huge dimensions,
stamps in the past and the future, unknown frames, non-increasing path stamps.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, PoseStamped, TransformStamped
from nav_msgs.msg import OccupancyGrid, Path
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField

BAD_FLOATS = (math.nan, math.inf, -math.inf, 1e308, -1e308)
#: The same for float32 buffers (1e308 does not fit: the largest float32 instead).
BAD_FLOAT32 = np.array([np.nan, np.inf, -np.inf, np.finfo(np.float32).max, -np.finfo(np.float32).max],
                       dtype=np.float32)
#: The frames of the topic contract (valid names, possibly without a transform at a given stamp).
CONTRACT_FRAMES = ("odom", "base_footprint", "camera_left_optical_frame", "camera_right_optical_frame",
                   "gaze_grid")
BAD_FRAMES = ("", "no_such_frame", "odom ", "/odom/../x", "\u00e9t\u00e9")


def _stamp(rng: np.random.Generator, valid: Time) -> Time:
    choice = rng.integers(4)
    if choice == 0:
        return Time(sec=0, nanosec=0)
    if choice == 1:
        return Time(sec=max(0, valid.sec - int(rng.integers(1, 10_000))), nanosec=valid.nanosec)
    if choice == 2:
        return Time(sec=valid.sec + int(rng.integers(1, 10_000)), nanosec=valid.nanosec)
    return Time(sec=2**31 - 1, nanosec=999_999_999)


def _common(rng: np.random.Generator, msg):
    """Header mutations shared by every stamped message (applied with some probability)."""
    if rng.random() < 0.3:
        msg.header.stamp = _stamp(rng, msg.header.stamp)
    if rng.random() < 0.3:
        msg.header.frame_id = str(rng.choice(BAD_FRAMES))
    return msg


def fuzz_image(rng: np.random.Generator, template: Image) -> Image:
    msg = copy.deepcopy(template)
    kind = rng.integers(8)
    if kind == 0:
        msg.data = bytes(msg.data)[: int(rng.integers(0, max(1, len(msg.data))))]
    elif kind == 1:
        msg.step = int(rng.integers(0, msg.step + 1)) if rng.random() < 0.5 else msg.step * 3
    elif kind == 2:
        msg.encoding = str(rng.choice(["bayer_rggb8", "yuv422", "", "16UC3", "mono9"]))
    elif kind == 3:
        msg.width, msg.height = int(rng.integers(0, 5000)), int(rng.integers(0, 5000))
    elif kind == 4:
        msg.width, msg.height, msg.step, msg.data = 0, 0, 0, b""
    elif kind == 5:  # a different, self-consistent size: mismatches the other camera and the CameraInfo
        w, h = int(rng.integers(1, 64)), int(rng.integers(1, 64))
        msg.width, msg.height, msg.step = w, h, w
        msg.data = rng.integers(0, 256, w * h, dtype=np.uint8).tobytes()
    elif kind == 6:
        msg.encoding, msg.step = "32FC1", msg.width * 4
        values = rng.choice(BAD_FLOAT32, msg.width * msg.height)
        msg.data = values.astype("<f4").tobytes()
    return _common(rng, msg)


def fuzz_camera_info(rng: np.random.Generator, template: CameraInfo) -> CameraInfo:
    msg = copy.deepcopy(template)
    kind = rng.integers(8)
    if kind == 0:
        p = list(msg.p)
        p[0] = 0.0
        msg.p = p
    elif kind == 1:
        p = list(msg.p)
        p[int(rng.integers(12))] = float(rng.choice(BAD_FLOATS))
        msg.p = p
    elif kind == 2:
        k = list(msg.k)
        k[int(rng.integers(9))] = float(rng.choice(BAD_FLOATS))
        msg.k = k
    elif kind == 3:
        msg.width, msg.height = int(rng.integers(0, 100_000)), int(rng.integers(0, 100_000))
    elif kind == 4:
        msg.d = [float(rng.choice(BAD_FLOATS))] * int(rng.integers(0, 14))
    elif kind == 5:
        p = list(msg.p)
        p[3] = float(rng.choice([0.0, 1e-30, math.nan]))
        msg.p = p
    elif kind == 6:  # R not a rotation: scaled, a mirror, or a non-finite entry
        r = list(msg.r)
        r[int(rng.integers(9))] = float(rng.choice([*BAD_FLOATS, -1.0, 2.0, 0.0]))
        msg.r = r
    elif kind == 7:  # principal point or focal length far off (finite, but absurd)
        p = list(msg.p)
        p[int(rng.choice([0, 2, 5, 6]))] = float(rng.choice([-1.0, 1e7, -1e7, 1e30, -1e30]))
        msg.p = p
    return _common(rng, msg)


def _float32_offsets(msg: PointCloud2) -> list[int]:
    """Byte offsets (within a point) of the cloud's float32 fields."""
    return [f.offset for f in msg.fields
            if f.datatype == PointField.FLOAT32 and f.offset + 4 <= msg.point_step]


def fuzz_cloud(rng: np.random.Generator, template: PointCloud2) -> PointCloud2:
    msg = copy.deepcopy(template)
    count = msg.width * msg.height
    kind = rng.integers(12)
    if kind == 0:
        msg.data = bytes(msg.data)[: int(rng.integers(0, max(1, len(msg.data))))]
    elif kind == 1:
        msg.point_step = int(rng.integers(0, 64))
    elif kind == 2:
        msg.row_step = int(rng.integers(0, max(1, msg.row_step * 2)))
    elif kind == 3:
        drop = str(rng.choice([f.name for f in msg.fields])) if msg.fields else "x"
        msg.fields = [f for f in msg.fields if f.name != drop]
    elif kind == 4:
        msg.fields = [PointField(name=f.name, offset=f.offset, datatype=int(rng.integers(0, 20)),
                                 count=f.count) for f in msg.fields]
    elif kind == 5:  # every value non-finite or huge
        values = rng.choice(BAD_FLOAT32, count * (msg.point_step // 4))
        msg.data = values.astype("<f4").tobytes()[: count * msg.point_step]
    elif kind == 6:
        msg.width, msg.height, msg.row_step, msg.data = 0, 1, 0, b""
    elif kind == 7:
        msg.width, msg.height = int(rng.integers(1, 2**20)), int(rng.integers(1, 2**10))
    elif kind == 8:
        msg.is_bigendian = not msg.is_bigendian
    elif kind in (9, 10) and count and _float32_offsets(msg):
        # A few float32 values of some points replaced: NaN/inf (9) or out-of-range numbers (10).
        data = bytearray(msg.data)
        offsets = _float32_offsets(msg)
        for _ in range(int(rng.integers(1, 8))):
            point = int(rng.integers(count))
            start = (point // msg.width) * msg.row_step + (point % msg.width) * msg.point_step
            start += int(rng.choice(offsets))
            value = rng.choice(BAD_FLOAT32) if kind == 9 else np.float32(rng.uniform(-1e3, 1e3))
            data[start:start + 4] = np.float32(value).astype("<f4").tobytes()
        msg.data = bytes(data)
    elif kind == 11 and count > 1:  # one point's bytes copied onto another: a duplicate
        data = bytearray(msg.data)
        src, dst = (int(v) for v in rng.choice(count, 2, replace=False))

        def start(i: int) -> int:
            return (i // msg.width) * msg.row_step + (i % msg.width) * msg.point_step
        data[start(dst):start(dst) + msg.point_step] = data[start(src):start(src) + msg.point_step]
        msg.data = bytes(data)
    return _common(rng, msg)


def fuzz_transform(rng: np.random.Generator, template: TransformStamped) -> TransformStamped:
    msg = copy.deepcopy(template)
    kind = rng.integers(5)
    if kind == 0:
        msg.transform.translation.x = float(rng.choice(BAD_FLOATS))
    elif kind == 1:
        msg.transform.rotation.x = msg.transform.rotation.y = 0.0
        msg.transform.rotation.z = msg.transform.rotation.w = 0.0
    elif kind == 2:
        msg.transform.rotation.w = float(rng.choice(BAD_FLOATS))
    elif kind == 3:
        msg.child_frame_id = str(rng.choice(BAD_FRAMES + (msg.header.frame_id,)))
    elif kind == 4:
        msg.header.frame_id = str(rng.choice(BAD_FRAMES))
    return _common(rng, msg)


def fuzz_grid(rng: np.random.Generator, template: OccupancyGrid) -> OccupancyGrid:
    msg = copy.deepcopy(template)
    kind = rng.integers(7)
    if kind == 0:
        msg.info.resolution = float(rng.choice([0.0, -0.15, math.nan, math.inf]))
    elif kind == 1:
        msg.data = list(msg.data)[: int(rng.integers(0, len(msg.data)))]
    elif kind == 2:
        msg.info.width, msg.info.height = int(rng.integers(0, 2**16)), int(rng.integers(0, 2**16))
    elif kind == 3:
        msg.data = [int(v) for v in rng.integers(-128, 128, len(msg.data))]
    elif kind == 4:
        msg.info.origin.position.x = float(rng.choice(BAD_FLOATS))
    elif kind == 5:
        msg.info.origin.orientation.w = 0.0
        msg.info.origin.orientation.z = 0.0
    elif kind == 6:
        msg.info.width, msg.info.height, msg.data = 0, 0, []
    return _common(rng, msg)


def fuzz_pose(rng: np.random.Generator, template: PoseStamped) -> PoseStamped:
    msg = copy.deepcopy(template)
    kind = rng.integers(4)
    if kind == 0:
        setattr(msg.pose.position, str(rng.choice(["x", "y", "z"])), float(rng.choice(BAD_FLOATS)))
    elif kind == 1:
        msg.pose.orientation.w = float(rng.choice(BAD_FLOATS))
    elif kind == 2:
        msg.header.frame_id = str(rng.choice(BAD_FRAMES))
    elif kind == 3:
        msg.pose.orientation.x = msg.pose.orientation.y = msg.pose.orientation.z = 0.0
        msg.pose.orientation.w = 0.0
    return _common(rng, msg)


def fuzz_point(rng: np.random.Generator, template: PointStamped) -> PointStamped:
    msg = copy.deepcopy(template)
    kind = rng.integers(5)
    if kind == 0:
        setattr(msg.point, str(rng.choice(["x", "y", "z"])), float(rng.choice(BAD_FLOATS)))
    elif kind == 1:
        msg.header.frame_id = str(rng.choice(BAD_FRAMES))
    elif kind == 2:  # a known frame, at a stamp that may lie outside the transform history
        msg.header.frame_id = str(rng.choice(CONTRACT_FRAMES))
        msg.header.stamp = _stamp(rng, msg.header.stamp)
    elif kind == 3:  # finite but absurd: huge, tiny, or the origin
        value = float(rng.choice([1e308, -1e308, 1e30, 1e-300, 0.0]))
        msg.point.x = msg.point.y = msg.point.z = value
    elif kind == 4:  # near the robot: possibly on a joint axis, unreachable
        msg.point.x, msg.point.y = (float(v) for v in rng.uniform(-0.05, 0.05, 2))
        msg.point.z = float(rng.uniform(0.0, 2.0))
    return _common(rng, msg)


def fuzz_path(rng: np.random.Generator, template: Path) -> Path:
    msg = copy.deepcopy(template)
    kind = rng.integers(6)
    poses = list(msg.poses)
    if kind == 0 and len(poses) > 2:  # non-increasing stamps
        i = int(rng.integers(1, len(poses)))
        poses[i].header.stamp = copy.deepcopy(poses[i - 1].header.stamp)
        if rng.random() < 0.5:
            poses[i].header.stamp = Time(sec=max(0, poses[i - 1].header.stamp.sec - 1))
    elif kind == 1 and poses:
        poses[int(rng.integers(len(poses)))].pose.position.x = float(rng.choice(BAD_FLOATS))
    elif kind == 2:
        msg.header.frame_id = str(rng.choice(BAD_FRAMES))
    elif kind == 3 and poses:
        poses[int(rng.integers(len(poses)))].header.frame_id = str(rng.choice(BAD_FRAMES[1:]))
    elif kind == 4 and poses:
        poses[int(rng.integers(len(poses)))].pose.orientation.w = float(rng.choice(BAD_FLOATS))
    elif kind == 5 and len(poses) > 1:  # the pose stamps in reverse order
        stamps = [copy.deepcopy(p.header.stamp) for p in poses]
        for pose, stamp in zip(poses, reversed(stamps)):
            pose.header.stamp = stamp
    msg.poses = poses
    return msg


FUZZERS: dict[type, Callable] = {
    Image: fuzz_image,
    CameraInfo: fuzz_camera_info,
    PointCloud2: fuzz_cloud,
    TransformStamped: fuzz_transform,
    OccupancyGrid: fuzz_grid,
    PoseStamped: fuzz_pose,
    PointStamped: fuzz_point,
    Path: fuzz_path,
}
