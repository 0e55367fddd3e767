"""Pinhole camera model of a ``sensor_msgs/CameraInfo``, as plain numpy (no message types).

``conversions.camera_info`` converts to and from the message; the stereo core, the simulator and
the bridge use this class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class CameraModel:
    """A calibrated camera: image size [px], intrinsics ``K``, distortion ``D``, rectification ``R``
    and projection ``P`` (3x4; for the right camera of a rectified pair ``P[0, 3] = -fx * B``)."""

    width: int
    height: int
    K: np.ndarray
    D: np.ndarray
    R: np.ndarray
    P: np.ndarray
    frame_id: str = ""
    distortion_model: str = "plumb_bob"
    _key: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", np.asarray(self.K, dtype=float).reshape(3, 3))
        object.__setattr__(self, "D", np.asarray(self.D, dtype=float).reshape(-1))
        object.__setattr__(self, "R", np.asarray(self.R, dtype=float).reshape(3, 3))
        object.__setattr__(self, "P", np.asarray(self.P, dtype=float).reshape(3, 4))
        key = (
            int(self.width), int(self.height), self.frame_id, self.distortion_model,
            self.K.tobytes(), self.D.tobytes(), self.R.tobytes(), self.P.tobytes(),
        )
        object.__setattr__(self, "_key", key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, CameraModel) and self._key == other._key

    def __hash__(self) -> int:
        return hash(self._key)

    @property
    def fx(self) -> float:
        """Rectified focal length along x [px] (from ``P``)."""
        return float(self.P[0, 0])

    @property
    def fy(self) -> float:
        """Rectified focal length along y [px] (from ``P``)."""
        return float(self.P[1, 1])

    @property
    def cx(self) -> float:
        """Rectified principal point x [px]."""
        return float(self.P[0, 2])

    @property
    def cy(self) -> float:
        """Rectified principal point y [px]."""
        return float(self.P[1, 2])

    @property
    def Tx(self) -> float:  # noqa: N802 - the CameraInfo name
        """``P[0, 3]`` = ``-fx * baseline`` for the right camera of a pair, 0 for the left [px·m]."""
        return float(self.P[0, 3])

    @classmethod
    def ideal(
        cls,
        width: int,
        height: int,
        hfov_rad: float,
        frame_id: str = "",
        baseline_m: float = 0.0,
        right: bool = False,
    ) -> CameraModel:
        """A rectified pinhole camera with square pixels and the principal point at the centre.

        ``hfov_rad`` is the horizontal field of view; for ``right=True`` the projection carries the
        stereo baseline as ``P[0, 3] = -fx * baseline_m``.
        """
        fx = (width / 2.0) / math.tan(hfov_rad / 2.0)
        cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
        k = np.array([[fx, 0.0, cx], [0.0, fx, cy], [0.0, 0.0, 1.0]])
        p = np.zeros((3, 4))
        p[:, :3] = k
        if right:
            p[0, 3] = -fx * baseline_m
        return cls(width, height, k, np.zeros(5), np.eye(3), p, frame_id)

    def project(self, points_optical: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N,2) of points (N,3) in this camera's (rectified) optical frame."""
        pts = np.asarray(points_optical, dtype=float).reshape(-1, 3)
        homogeneous = np.hstack([pts, np.ones((len(pts), 1))]) @ self.P.T
        return homogeneous[:, :2] / homogeneous[:, 2:3]


def stereo_baseline_m(right: CameraModel) -> float:
    """Stereo baseline [m] from the right camera's projection: ``B = -P[0,3] / P[0,0]``."""
    if right.fx == 0.0 or not math.isfinite(right.fx):
        raise ValueError("right camera has zero or non-finite focal length P[0,0]")
    return -right.Tx / right.fx
