"""stereo_node: a stereo image pair → disparity → ``/stereo/points``, the paper's sensor.

Subscribes (sensor-data QoS) ``/stereo/{left,right}/image_rect`` (``image_raw`` with ``rectify: true``)
and ``/stereo/{left,right}/camera_info``, pairs the four by exact stamp
(:class:`gaze_nav.stereo_pairer.StereoPairer`) and runs :class:`gaze_nav.core.stereo.StereoProcessor`
on each complete set. Publishes:

- ``/stereo/points`` (``sensor_msgs/PointCloud2``, sensor-data QoS): fields x, y, z float32 [m] in the
  left camera's optical frame (the left CameraInfo's ``header.frame_id``), stamped with the images'
  stamp. The cloud is **unorganized** (height 1) and holds **only valid points** (no NaN; ``is_dense``
  true), in row-major pixel order of the valid pixels.
- ``/stereo/disparity`` (``stereo_msgs/DisparityImage``): 32FC1 disparity [px], invalid pixels
  ``min_disparity - 1``, with f, T (baseline), the search range and the valid window. Only built
  when someone subscribes, to keep the cloud path cheap.

A bad pair (left/right size mismatch, image size ≠ CameraInfo size, unsupported encoding, zero focal
length or baseline, malformed message) or a set that never completes produces no output, a
throttled warning naming the problem and a ``rejected.<reason>`` count on ``/diagnostics``; the node
keeps running. Parameter changes take effect on the next pair; ``rectify`` is read-only (it chooses the
subscribed topics).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, RegionOfInterest
from std_msgs.msg import Header
from stereo_msgs.msg import DisparityImage

from gaze_nav.camera_model import CameraModel
from gaze_nav.conversions.camera_info import camera_info_to_model
from gaze_nav.conversions.image import ENCODINGS, array_to_image, image_to_array
from gaze_nav.conversions.pointcloud import make_xyz_cloud
from gaze_nav.conversions.time import stamp_to_ns
from gaze_nav.core.stereo import (
    ALGORITHMS,
    DISPARITY_SCALE,
    SUPPORTED_ENCODINGS,
    StereoConfig,
    StereoInputError,
    StereoProcessor,
    StereoResult,
    check_block_size,
    check_num_disparities,
)
from gaze_nav.ros.diagnostics import Health
from gaze_nav.ros.params import ParamSpec, declare_parameters
from gaze_nav.ros.qos import CLOUD_QOS, SENSOR_QOS
from gaze_nav.ros.runner import run_node
from gaze_nav.stereo_pairer import StereoPairer, StereoSet

NODE_NAME = "stereo_node"

#: The node's parameters; names = :class:`StereoConfig` fields, defaults = its defaults.
PARAMETERS = (
    ParamSpec("algorithm", "bm", "Stereo matcher: OpenCV block matching (the paper) or semi-global.",
              choices=ALGORITHMS),
    ParamSpec("num_disparities", 64, "Disparity search range [px]; a positive multiple of 16.",
              minimum=16, maximum=512, step=16, validate=check_num_disparities),
    ParamSpec("block_size", 15, "Matching window side [px]; odd.", minimum=5, maximum=255, step=2,
              validate=check_block_size),
    ParamSpec("min_disparity", 0, "Smallest disparity searched [px].", minimum=-256, maximum=256),
    ParamSpec("uniqueness_ratio", 10, "Margin [%] by which the best match must beat the second best.",
              minimum=0, maximum=100),
    ParamSpec("texture_threshold", 10, "Minimum window texture (bm only); weaker windows are invalid.",
              minimum=0, maximum=100000),
    ParamSpec("speckle_window_size", 100, "Largest speckle region [px] removed as noise; 0 disables.",
              minimum=0, maximum=10000),
    ParamSpec("speckle_range", 4, "Largest disparity variation [px] inside one speckle component.",
              minimum=0, maximum=256),
    ParamSpec("prefilter_cap", 31, "Clip value of the prefiltered image.", minimum=1, maximum=63),
    ParamSpec("min_depth_m", 0.3, "Nearest depth kept [m].", minimum=0.01, maximum=1000.0),
    ParamSpec("max_depth_m", 6.0, "Farthest depth kept [m]; must exceed min_depth_m.", minimum=0.01,
              maximum=1000.0),
    ParamSpec("max_disparity_jump_px", 1.5, "Depth-discontinuity filter: drop pixels whose neighbourhood "
              "(half a block, 3 rows) spans a larger disparity jump [px] (block matching's foreground "
              "fattening at occluding edges); 0 disables.", minimum=0.0, maximum=256.0),
    ParamSpec("rectify", False, "Subscribe image_raw and rectify with the CameraInfo (K, D, R, P) instead "
              "of taking image_rect. Read-only: it selects the topics.", read_only=True),
    ParamSpec("vertical_alignment", True, "Measure the pair's residual vertical misalignment (a slightly wrong "
              "calibration) from the images and resample the right image to remove it before matching."),
    ParamSpec("alignment_period", 15, "Measure the vertical misalignment on the first pair, then on every this "
              "many-th pair half a period later (its last estimate corrects every pair).", minimum=1,
              maximum=100000),
)


#: Plausibility bounds of a calibration: focal lengths up to this [px], the principal point at most this
#: many image sizes from the image centre, R orthonormal within this tolerance. Beyond them the float32
#: reprojection overflows into inf points (found by fuzzing).
MAX_FOCAL_PX = 1e6
MAX_PRINCIPAL_OFFSET = 2.0
ROTATION_TOLERANCE = 1e-3


def check_calibration(model: CameraModel, side: str) -> None:
    """Raise :class:`StereoInputError` for a calibration no camera has (see :data:`MAX_FOCAL_PX`).

    A zero focal length is left to the core (reason ``focal_length`` there too).
    """
    for name, focal in (("P[0,0]", model.fx), ("P[1,1]", model.fy)):
        if focal != 0.0 and not 0.0 < focal <= MAX_FOCAL_PX:
            raise StereoInputError(f"{side} CameraInfo focal length {name}={focal} outside "
                                   f"(0, {MAX_FOCAL_PX:g}]", "focal_length")
    for name, centre, size in (("cx", model.cx, model.width), ("cy", model.cy, model.height)):
        if abs(centre - size / 2.0) > MAX_PRINCIPAL_OFFSET * size:
            raise StereoInputError(f"{side} CameraInfo principal point {name}={centre} is far outside the "
                                   f"{model.width}x{model.height} image", "calibration")
    rotation = np.asarray(model.R, dtype=float).reshape(3, 3)
    with np.errstate(over="ignore", invalid="ignore"):  # huge entries: inf, not a rotation either
        orthonormal = np.allclose(rotation @ rotation.T, np.eye(3), atol=ROTATION_TOLERANCE)
    if not orthonormal or np.linalg.det(rotation) < 0:
        raise StereoInputError(f"{side} CameraInfo R is not a rotation", "calibration")


def _check_all(values: dict[str, Any]) -> str | None:
    """Reason the combination of parameter values is not a valid :class:`StereoConfig`, or None."""
    try:
        StereoConfig.from_mapping(values)
    except (ValueError, TypeError) as error:
        return str(error)
    return None


class StereoNode(Node):
    """Stereo pairs in, ``/stereo/points`` and ``/stereo/disparity`` out (see the module docstring).

    Args:
        node_name: the node name.
        queue_size: incomplete stereo sets kept waiting for their missing messages.
        diagnostics_period_s: ``/diagnostics`` report period [s].
        **kwargs: forwarded to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(self, node_name: str = NODE_NAME, queue_size: int = 10, diagnostics_period_s: float = 1.0,
                 **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params = declare_parameters(self, PARAMETERS, check_all=_check_all)
        self.processor = StereoProcessor(StereoConfig.from_mapping(self.params))
        self._pending_config: StereoConfig | None = None
        self.params.on_change(self._on_params_changed)
        self.pairer = StereoPairer(queue_size=queue_size)
        self._dropped_seen = 0
        self.health = Health(self, "stereo", period_s=diagnostics_period_s)
        for key in ("pairs_processed", "pairs_dropped"):
            self.health.count(key, 0)

        self.points_pub = self.create_publisher(PointCloud2, "/stereo/points", CLOUD_QOS)
        self.disparity_pub = self.create_publisher(DisparityImage, "/stereo/disparity", SENSOR_QOS)
        image_topic = "image_raw" if self.params["rectify"] else "image_rect"
        group = MutuallyExclusiveCallbackGroup()  # matching never runs beside another pair's matching
        for slot, msg_type, topic in (
            ("left_image", Image, f"/stereo/left/{image_topic}"),
            ("right_image", Image, f"/stereo/right/{image_topic}"),
            ("left_info", CameraInfo, "/stereo/left/camera_info"),
            ("right_info", CameraInfo, "/stereo/right/camera_info"),
        ):
            self.create_subscription(msg_type, topic, self._make_callback(slot), SENSOR_QOS,
                                     callback_group=group)
        self.get_logger().info(
            f"stereo_node: {self.params['algorithm']} on /stereo/*/{image_topic}, "
            f"{self.params['num_disparities']} disparities, block {self.params['block_size']}")

    def _make_callback(self, slot: str) -> Callable[[Any], None]:
        """The subscription callback of ``slot``."""
        def callback(msg: Any) -> None:
            self.add(slot, msg)
        return callback

    def _on_params_changed(self, changed: dict[str, Any]) -> None:
        """Accepted parameter changes: build the new config, used from the next pair on."""
        self._pending_config = StereoConfig.from_mapping(self.params)
        self.get_logger().info(f"stereo parameters changed: {changed}")

    def add(self, slot: str, msg: Any) -> None:
        """Feed one message of ``slot`` (see :attr:`StereoPairer.SLOTS`); processes a completed set."""
        stereo_set = self.pairer.add(slot, stamp_to_ns(msg.header.stamp), msg)
        self.health.set("pending_sets", len(self.pairer))  # bounded by queue_size (long-run test)
        dropped = self.pairer.dropped_sets - self._dropped_seen
        if dropped:
            self._dropped_seen = self.pairer.dropped_sets
            self.health.count("pairs_dropped", dropped)
            self.health.reject(
                "incomplete_pair",
                f"{dropped} stereo set(s) dropped unpaired: their set never completed (a left/right "
                "image or camera info with the same stamp did not arrive) or a duplicate stamp replaced them")
        if stereo_set is not None:
            self.process_set(stereo_set)

    def process_set(self, stereo_set: StereoSet) -> PointCloud2 | None:
        """Convert, match, reproject and publish one complete set; returns the cloud (None if rejected)."""
        start = time.perf_counter()
        pending, self._pending_config = self._pending_config, None
        if pending is not None:
            self.processor.set_config(pending)
        try:
            result, header = self._compute(stereo_set)
        except StereoInputError as error:
            self.health.count("pairs_dropped")
            self.health.reject(error.reason, str(error))
            return None
        cloud = make_xyz_cloud(header, result.points_m)
        self.points_pub.publish(cloud)
        if self.disparity_pub.get_subscription_count() > 0:
            self.disparity_pub.publish(self._disparity_msg(header, result))
        self.health.count("pairs_processed")
        self.health.set("points_last", int(result.points_m.shape[0]))
        self.health.set("alignment_deg", " ".join(f"{v:.4f}" for v in np.degrees(result.alignment.omega)))
        self.health.timing("pair", time.perf_counter() - start)
        self.health.timing("match", result.timings.match_s)
        return cloud

    def _compute(self, stereo_set: StereoSet) -> tuple[StereoResult, Header]:
        """Messages → arrays and camera models → the core. Raises StereoInputError for bad input."""
        left_msg, right_msg = stereo_set.left_image, stereo_set.right_image
        if left_msg.encoding != right_msg.encoding:
            raise StereoInputError(
                f"left encoding {left_msg.encoding!r} differs from right {right_msg.encoding!r}", "encoding")
        if left_msg.encoding not in ENCODINGS or left_msg.encoding not in SUPPORTED_ENCODINGS:
            supported = [e for e in SUPPORTED_ENCODINGS if e in ENCODINGS]
            raise StereoInputError(
                f"unsupported image encoding {left_msg.encoding!r}; expected one of {supported}", "encoding")
        try:
            left, right = image_to_array(left_msg), image_to_array(right_msg)
        except ValueError as error:
            raise StereoInputError(f"malformed image: {error}", "malformed_image") from error
        try:
            left_model = camera_info_to_model(stereo_set.left_info)
            right_model = camera_info_to_model(stereo_set.right_info)
        except ValueError as error:
            raise StereoInputError(f"malformed camera info: {error}", "malformed_camera_info") from error
        check_calibration(left_model, "left")
        check_calibration(right_model, "right")
        frame_id = stereo_set.left_info.header.frame_id or left_msg.header.frame_id
        if not frame_id:
            raise StereoInputError("left camera info and image have an empty frame_id", "frame_id")
        result = self.processor.process(left, right, left_model, right_model, encoding=left_msg.encoding)
        if not np.all(np.isfinite(result.points_m)):  # the contract: only valid points
            raise StereoInputError("the calibration reprojects to non-finite points", "calibration")
        return result, Header(stamp=left_msg.header.stamp, frame_id=frame_id)

    @staticmethod
    def _disparity_msg(header: Header, result: StereoResult) -> DisparityImage:
        """The ``stereo_msgs/DisparityImage`` of one result."""
        msg = DisparityImage()
        msg.header = header
        msg.image = array_to_image(result.disparity_px, "32FC1", header)
        msg.f = float(result.focal_px)
        msg.t = float(result.baseline_m)
        x, y, width, height = result.valid_window
        msg.valid_window = RegionOfInterest(x_offset=x, y_offset=y, width=width, height=height)
        msg.min_disparity = float(result.min_disparity_px)
        msg.max_disparity = float(result.max_disparity_px)
        msg.delta_d = 1.0 / DISPARITY_SCALE
        return msg


def main(args: list[str] | None = None) -> int:
    """``ros2 run gaze_nav stereo_node``."""
    return run_node(StereoNode, args)


__all__ = ["PARAMETERS", "StereoNode", "main"]
