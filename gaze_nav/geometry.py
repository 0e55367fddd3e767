"""Rigid-body geometry on numpy arrays: rotations, quaternions, 4x4 homogeneous transforms.

Conventions: quaternions are ``(qx, qy, qz, qw)`` as in ``geometry_msgs``; angles in radians; a
transform ``T_a_b`` (4x4) maps points expressed in frame ``b`` to frame ``a`` (the pose of ``b`` in ``a``).
"""

from __future__ import annotations

import math

import numpy as np

#: Orientation of a camera's optical frame (z forward, x right, y down) expressed in its "body" frame
#: (x forward, y left, z up), REP-103: its columns are the optical axes in body coordinates, so
#: ``p_body = OPTICAL_FROM_BODY @ p_optical``.
OPTICAL_FROM_BODY = np.array(
    [
        [0.0, 0.0, 1.0],
        [-1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
    ]
)


def rot_x(angle: float) -> np.ndarray:
    """Rotation matrix about x by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    """Rotation matrix about y by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    """Rotation matrix about z by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_transform(rotation: np.ndarray | None = None, translation=(0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 homogeneous transform from a (3,3) rotation and a (3,) translation [m]."""
    transform = np.eye(4)
    if rotation is not None:
        transform[:3, :3] = rotation
    transform[:3, 3] = np.asarray(translation, dtype=float)
    return transform


def planar_transform(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    """Transform of a pose ``(x, y, z)`` [m] with heading ``yaw`` [rad] about z."""
    return make_transform(rot_z(yaw), (x, y, z))


def invert(transform: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    rotation = transform[:3, :3]
    inverse = np.eye(4)
    inverse[:3, :3] = rotation.T
    inverse[:3, 3] = -rotation.T @ transform[:3, 3]
    return inverse


def transform_points(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to points (N,3); returns (N,3) in the same dtype family (float)."""
    points = np.asarray(points)
    return points @ transform[:3, :3].T.astype(points.dtype, copy=False) + transform[:3, 3].astype(
        points.dtype, copy=False
    )


def yaw_of(rotation: np.ndarray) -> float:
    """Heading [rad] of a rotation's x axis projected on the xy plane."""
    return math.atan2(rotation[1, 0], rotation[0, 0])


def optical_yaw_of(rotation: np.ndarray) -> float:
    """Heading [rad] of an optical frame's viewing (z) axis projected on the xy plane."""
    return math.atan2(rotation[1, 2], rotation[0, 2])


def quat_to_matrix(qx: float, qy: float, qz: float, qw: float) -> np.ndarray:
    """Rotation matrix of a quaternion (normalised first). Raises ``ValueError`` for a zero or non-finite one."""
    q = np.array([qx, qy, qz, qw], dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):  # a huge or NaN component: rejected below, no warning
        norm = float(np.linalg.norm(q))
    if not math.isfinite(norm) or norm < 1e-12:
        raise ValueError(f"invalid quaternion {tuple(q)}: zero or non-finite norm")
    x, y, z, w = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion ``(qx, qy, qz, qw)`` of a rotation matrix, with ``qw >= 0``."""
    m = rotation
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        w, x, y, z = 0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x, y, z = (m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x, y, z = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x, y, z = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s
    q = np.array([x, y, z, w])
    q /= np.linalg.norm(q)
    if q[3] < 0.0:
        q = -q
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def matrices_to_quats(rotations: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions ``(qx, qy, qz, qw)`` of (N, 3, 3) rotation matrices: :func:`matrix_to_quat` of each,
    bit for bit (the same branch and the same operations in the same order per matrix, vectorized)."""
    m = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    trace = m00 + m11 + m22
    first = trace > 0.0
    second = ~first & (m00 > m11) & (m00 > m22)
    third = ~first & ~second & (m11 > m22)
    fourth = ~(first | second | third)
    q = np.empty((len(m), 4))  # x, y, z, w
    r = m[first]
    s = 2.0 * np.sqrt(trace[first] + 1.0)
    q[first] = np.stack([(r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s,
                         (r[:, 1, 0] - r[:, 0, 1]) / s, 0.25 * s], axis=1)
    r = m[second]
    s = 2.0 * np.sqrt(1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2])
    q[second] = np.stack([0.25 * s, (r[:, 0, 1] + r[:, 1, 0]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s,
                          (r[:, 2, 1] - r[:, 1, 2]) / s], axis=1)
    r = m[third]
    s = 2.0 * np.sqrt(1.0 + r[:, 1, 1] - r[:, 0, 0] - r[:, 2, 2])
    q[third] = np.stack([(r[:, 0, 1] + r[:, 1, 0]) / s, 0.25 * s, (r[:, 1, 2] + r[:, 2, 1]) / s,
                         (r[:, 0, 2] - r[:, 2, 0]) / s], axis=1)
    r = m[fourth]
    s = 2.0 * np.sqrt(1.0 + r[:, 2, 2] - r[:, 0, 0] - r[:, 1, 1])
    q[fourth] = np.stack([(r[:, 0, 2] + r[:, 2, 0]) / s, (r[:, 1, 2] + r[:, 2, 1]) / s, 0.25 * s,
                          (r[:, 1, 0] - r[:, 0, 1]) / s], axis=1)
    norms = np.sqrt(np.array([row.dot(row) for row in q]))  # ndarray.dot per row, as np.linalg.norm does
    q /= norms[:, None]
    q[q[:, 3] < 0.0] *= -1.0
    return q


def slerp(q0, q1, alpha: float) -> np.ndarray:
    """Spherical linear interpolation between unit quaternions ``(x, y, z, w)``, ``alpha`` in [0, 1]."""
    a = np.asarray(q0, dtype=float)
    b = np.asarray(q1, dtype=float)
    dot = float(np.dot(a, b))
    if dot < 0.0:
        b, dot = -b, -dot
    if dot > 0.9995:
        q = a + alpha * (b - a)
        return q / np.linalg.norm(q)
    theta = math.acos(min(1.0, dot))
    sin_theta = math.sin(theta)
    return (math.sin((1.0 - alpha) * theta) * a + math.sin(alpha * theta) * b) / sin_theta


def interpolate_transform(t0: np.ndarray, t1: np.ndarray, alpha: float) -> np.ndarray:
    """Interpolate two rigid transforms: linear in translation, slerp in rotation."""
    q = slerp(matrix_to_quat(t0[:3, :3]), matrix_to_quat(t1[:3, :3]), alpha)
    translation = (1.0 - alpha) * t0[:3, 3] + alpha * t1[:3, 3]
    return make_transform(quat_to_matrix(*q), translation)


_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def is_rigid(transform: np.ndarray, tolerance: float = 1e-6) -> bool:
    """True when ``transform`` is a finite 4x4 rigid transform: ``R^T R = I`` within ``tolerance``
    (plus numpy's default relative 1e-5), last row 0 0 0 1, ``det R > 0``.

    Written without ``np.allclose`` (a few microseconds instead of tens): it runs on every scan.
    """
    transform = np.asarray(transform, dtype=float)
    if transform.shape != (4, 4) or not np.isfinite(transform).all():
        return False
    rotation = transform[:3, :3]
    identity = np.eye(3)
    gram_ok = np.abs(rotation.T @ rotation - identity) <= tolerance + 1e-5 * identity
    last_ok = np.abs(transform[3] - _LAST_ROW) <= 1e-8 + 1e-5 * _LAST_ROW
    return bool(gram_ok.all() and last_ok.all() and np.linalg.det(rotation) > 0.0)
