"""``sensor_msgs/CameraInfo`` <-> :class:`gaze_nav.camera_model.CameraModel`."""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header

from gaze_nav.camera_model import CameraModel, stereo_baseline_m

__all__ = ["camera_info_to_model", "model_to_camera_info", "stereo_baseline_m"]


def camera_info_to_model(msg: CameraInfo) -> CameraModel:
    """The camera model of a CameraInfo. Raises ``ValueError`` for wrong array sizes or non-finite values."""
    for name, size in (("k", 9), ("r", 9), ("p", 12)):
        values = np.asarray(getattr(msg, name), dtype=float)
        if values.size != size:
            raise ValueError(f"CameraInfo.{name} has {values.size} values, expected {size}")
        if not np.all(np.isfinite(values)):
            raise ValueError(f"CameraInfo.{name} has non-finite values")
    if msg.width == 0 or msg.height == 0:
        raise ValueError(f"CameraInfo has zero image size {msg.width}x{msg.height}")
    d = np.asarray(msg.d, dtype=float)
    if not np.all(np.isfinite(d)):
        raise ValueError("CameraInfo.d has non-finite values")
    return CameraModel(
        width=int(msg.width), height=int(msg.height), K=np.asarray(msg.k), D=d, R=np.asarray(msg.r),
        P=np.asarray(msg.p), frame_id=msg.header.frame_id, distortion_model=msg.distortion_model or "plumb_bob",
    )


def model_to_camera_info(model: CameraModel, header: Header) -> CameraInfo:
    """A CameraInfo of a camera model (``header.frame_id`` is taken from ``header``)."""
    msg = CameraInfo()
    msg.header = header
    msg.width, msg.height = int(model.width), int(model.height)
    msg.distortion_model = model.distortion_model
    msg.d = [float(v) for v in model.D]
    msg.k = [float(v) for v in model.K.reshape(-1)]
    msg.r = [float(v) for v in model.R.reshape(-1)]
    msg.p = [float(v) for v in model.P.reshape(-1)]
    return msg
