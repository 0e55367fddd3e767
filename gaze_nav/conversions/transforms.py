"""``geometry_msgs`` Transform / TransformStamped / Pose <-> 4x4 numpy matrices."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, Quaternion, Transform, TransformStamped, Vector3

from gaze_nav.geometry import make_transform, matrix_to_quat, quat_to_matrix


def transform_to_matrix(msg: Transform | TransformStamped) -> np.ndarray:
    """4x4 matrix of a Transform (or of a TransformStamped's transform).

    Raises ``ValueError`` for non-finite values or a zero quaternion.
    """
    if isinstance(msg, TransformStamped):
        msg = msg.transform
    t, q = msg.translation, msg.rotation
    translation = np.array([t.x, t.y, t.z], dtype=float)
    if not np.all(np.isfinite(translation)):
        raise ValueError(f"non-finite translation {tuple(translation)}")
    return make_transform(quat_to_matrix(q.x, q.y, q.z, q.w), translation)


def matrix_to_transform(matrix: np.ndarray, parent: str, child: str, stamp: Time) -> TransformStamped:
    """A TransformStamped ``parent -> child`` (header.frame_id = parent) from a 4x4 matrix."""
    msg = TransformStamped()
    msg.header.frame_id = parent
    msg.header.stamp = stamp
    msg.child_frame_id = child
    x, y, z = (float(v) for v in matrix[:3, 3])
    qx, qy, qz, qw = matrix_to_quat(matrix[:3, :3])
    msg.transform = Transform(translation=Vector3(x=x, y=y, z=z), rotation=Quaternion(x=qx, y=qy, z=qz, w=qw))
    return msg


def pose_to_matrix(msg: Pose) -> np.ndarray:
    """4x4 matrix of a Pose. Raises ``ValueError`` for non-finite values or a zero quaternion."""
    p, q = msg.position, msg.orientation
    position = np.array([p.x, p.y, p.z], dtype=float)
    if not np.all(np.isfinite(position)):
        raise ValueError(f"non-finite position {tuple(position)}")
    return make_transform(quat_to_matrix(q.x, q.y, q.z, q.w), position)


def matrix_to_pose(matrix: np.ndarray) -> Pose:
    """A Pose of a 4x4 matrix (its fields set one by one: faster than building it from keyword arguments)."""
    pose = Pose()
    position, orientation = pose.position, pose.orientation
    position.x, position.y, position.z = (float(v) for v in matrix[:3, 3])
    orientation.x, orientation.y, orientation.z, orientation.w = matrix_to_quat(matrix[:3, :3])
    return pose
