"""KOBIAN-like head kinematics: neck yaw/pitch → stereo camera poses, and the inverse (gaze IK).

Pure numpy. The model (REP-103 frames, base = ``base_footprint``, x forward, y left, z up):

* a pan/tilt neck whose yaw axis (about base z) and pitch axis (about the yawed y axis) intersect at
  ``(neck_x_m, 0, neck_height_m)`` above the base origin; positive pitch looks *down* (a positive
  rotation about y turns the x axis towards -z);
* a rigid head carrying two parallel, rectified cameras ``camera_forward_m`` in front of and
  ``camera_up_m`` above the neck centre, ``baseline_m`` apart, the left one at ``+baseline_m / 2`` along
  the head's y axis. Both look along the head's x axis, so the right camera sits at ``+baseline_m`` along
  the left optical frame's x axis (the rectified pair of ``CameraModel.ideal(..., right=True)``).

    T_base_left_optical = T(neck) · Rz(yaw) · Ry(pitch) · T(forward, +B/2, up) · OPTICAL_FROM_BODY

Default numbers (KOBIAN is 1.4 m tall; the paper gives no head dimensions, so these are
human-proportioned): neck centre 1.15 m above the floor, cameras 8 cm ahead of and 10 cm above it, so
the cameras are 1.25 m high when level; human-like baseline 6.5 cm; yaw ±60°, pitch -20°..+50° (the
project's ``neck_yaw_limits_deg`` / ``neck_pitch_limits_deg``); 90 °/s per joint (``neck_max_speed_dps``),
about the speed of a relaxed human head turn, so a full re-gaze takes well under the paper's
4-iteration gaze period; 360 °/s² per joint (``neck_max_accel_dps2``): full speed within a quarter
second (11.25° of travel), a 60° turn in 0.92 s instead of 0.67 s. That is gentle for a small
harmonic-drive neck (a ~2 kg head, inertia about 0.02 kg m² about either axis, needs ~0.13 N m for it)
and keeps the images of a turn's start and end from being smeared by a jerk; human head saccades
reach several thousand °/s², so the limit is the robot's, not the task's. The neck follows
trajectories planned within both limits (:mod:`gaze_nav.core.neck_trajectory`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaze_nav.geometry import OPTICAL_FROM_BODY, make_transform, rot_y, rot_z

#: KOBIAN's neck joint limits [rad]: yaw (positive = left) and pitch (positive = looking down).
NECK_YAW_LIMITS_RAD = (math.radians(-60.0), math.radians(60.0))
NECK_PITCH_LIMITS_RAD = (math.radians(-20.0), math.radians(50.0))


@dataclass(frozen=True)
class HeadGeometry:
    """Neck and stereo-head geometry of the (simulated) KOBIAN. Lengths [m], angles [rad]."""

    neck_x_m: float = 0.0
    neck_height_m: float = 1.15
    camera_forward_m: float = 0.08
    camera_up_m: float = 0.10
    baseline_m: float = 0.065
    yaw_limits_rad: tuple[float, float] = NECK_YAW_LIMITS_RAD
    pitch_limits_rad: tuple[float, float] = NECK_PITCH_LIMITS_RAD
    max_speed_rad_s: float = math.radians(90.0)
    max_accel_rad_s2: float = math.radians(360.0)

    def __post_init__(self) -> None:
        for name in ("yaw_limits_rad", "pitch_limits_rad"):
            low, high = (float(v) for v in getattr(self, name))
            if not (math.isfinite(low) and math.isfinite(high) and low <= high):
                raise ValueError(f"HeadGeometry.{name}: expected finite (low, high) with low <= high")
            object.__setattr__(self, name, (low, high))
        if not self.baseline_m > 0.0:
            raise ValueError("HeadGeometry.baseline_m: must be > 0")
        if not self.max_speed_rad_s > 0.0:
            raise ValueError("HeadGeometry.max_speed_rad_s: must be > 0")
        if not self.max_accel_rad_s2 > 0.0:
            raise ValueError("HeadGeometry.max_accel_rad_s2: must be > 0")

    @property
    def camera_height_m(self) -> float:
        """Height of the cameras above the floor with the neck level [m]."""
        return self.neck_height_m + self.camera_up_m


def camera_poses(geom: HeadGeometry, yaw: float, pitch: float) -> tuple[np.ndarray, np.ndarray]:
    """Poses of the left and right optical frames in ``base_footprint`` for neck angles [rad].

    Returns ``(T_base_left_optical, T_base_right_optical)``, each (4,4).
    """
    t_base_head = make_transform(rot_z(yaw) @ rot_y(pitch), (geom.neck_x_m, 0.0, geom.neck_height_m))
    poses = []
    for side in (1.0, -1.0):
        t_head_cam = make_transform(
            OPTICAL_FROM_BODY, (geom.camera_forward_m, side * geom.baseline_m / 2.0, geom.camera_up_m)
        )
        poses.append(t_base_head @ t_head_cam)
    return poses[0], poses[1]


def gaze_angles(geom: HeadGeometry, point_base: np.ndarray) -> tuple[float, float]:
    """Neck ``(yaw, pitch)`` [rad] that put ``point_base`` (3,) [m] on the left camera's optical axis.

    Exact closed form for the offset cameras (not limited; see :func:`clamp_angles`): yaw first
    brings the point into the head's plane ``y = +B/2``, then pitch into ``z = camera_up_m``.
    Raises ``ValueError`` for a non-finite point or one the left camera cannot look at (too close to
    the neck axes, or not in front of the camera).
    """
    p = np.asarray(point_base, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"gaze point must be 3 finite numbers, got {point_base!r}")
    qx, qy, qz = p[0] - geom.neck_x_m, p[1], p[2] - geom.neck_height_m
    half_b = geom.baseline_m / 2.0
    r = math.hypot(qx, qy)
    if r <= half_b:
        raise ValueError(f"gaze point {tuple(p)} is within {half_b:.3f} m of the neck yaw axis")
    # -sin(yaw) qx + cos(yaw) qy = B/2  (the point in the yawed head frame has y = B/2)
    yaw = math.atan2(qy, qx) - math.asin(half_b / r)
    x1 = math.sqrt(r * r - half_b * half_b)  # forward coordinate after yaw
    rho = math.hypot(x1, qz)
    if rho <= abs(geom.camera_up_m):
        raise ValueError(f"gaze point {tuple(p)} is too close to the neck pitch axis")
    # sin(pitch) x1 + cos(pitch) qz = camera_up  (the point in the head frame has z = camera_up)
    pitch = math.asin(geom.camera_up_m / rho) - math.atan2(qz, x1)
    forward = math.sqrt(rho * rho - geom.camera_up_m**2)
    if forward <= geom.camera_forward_m:
        raise ValueError(f"gaze point {tuple(p)} is not in front of the left camera")
    yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    pitch = math.atan2(math.sin(pitch), math.cos(pitch))
    return yaw, pitch


def clamp_angles(geom: HeadGeometry, yaw: float, pitch: float) -> tuple[float, float, bool]:
    """Clamp neck angles [rad] to the joint limits; returns ``(yaw, pitch, was_clamped)``.

    Raises ``ValueError`` for non-finite angles.
    """
    if not (math.isfinite(yaw) and math.isfinite(pitch)):
        raise ValueError(f"neck angles must be finite, got yaw={yaw!r}, pitch={pitch!r}")
    yaw_c = min(max(float(yaw), geom.yaw_limits_rad[0]), geom.yaw_limits_rad[1])
    pitch_c = min(max(float(pitch), geom.pitch_limits_rad[0]), geom.pitch_limits_rad[1])
    return yaw_c, pitch_c, (yaw_c != yaw or pitch_c != pitch)


def step_towards(
    current: np.ndarray, target: np.ndarray, max_speed_rad_s: float | np.ndarray, dt_s: float
) -> np.ndarray:
    """Move joint positions ``current`` (2,) towards ``target`` (2,) [rad] for ``dt_s`` [s].

    Each joint moves at most ``max_speed_rad_s * dt_s`` (scalar or per joint) and stops on its target.
    """
    if dt_s < 0.0:
        raise ValueError(f"dt_s must be >= 0, got {dt_s}")
    current = np.asarray(current, dtype=float)
    limit = np.asarray(max_speed_rad_s, dtype=float) * float(dt_s)
    return current + np.clip(np.asarray(target, dtype=float) - current, -limit, limit)
