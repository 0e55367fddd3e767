"""Node tests of stereo_node: real Image/CameraInfo messages in, PointCloud2/DisparityImage out.

Runs the node in the in-process executor of the ``ros`` fixture (own Context and domain), publishes
the synthetic plane pair of ``test_stereo_core`` and asserts on what the node publishes.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.parameter import Parameter
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField
from std_msgs.msg import Header
from stereo_msgs.msg import DisparityImage
from test_stereo_core import BASELINE_M, Plane, render_pair

from gaze_nav.conversions.camera_info import model_to_camera_info
from gaze_nav.conversions.image import array_to_image
from gaze_nav.conversions.pointcloud import read_xyz
from gaze_nav.conversions.time import ns_to_stamp
from gaze_nav.core.stereo import StereoConfig
from gaze_nav.nodes.stereo_node import PARAMETERS, StereoNode
from gaze_nav.ros.qos import SENSOR_QOS

LEFT_FRAME = "camera_left_optical_frame"
RIGHT_FRAME = "camera_right_optical_frame"
FIRST_STAMP_NS = 1_000_000_000
PERIOD_NS = 33_333_333
LEFT, RIGHT, LEFT_MODEL, RIGHT_MODEL = render_pair([Plane(2.0)])


def stereo_messages(stamp_ns: int, **changes: Any) -> dict[str, Any]:
    """The four messages of the 2 m plane pair at ``stamp_ns``; ``changes`` break one of them."""
    stamp = ns_to_stamp(stamp_ns)
    left = array_to_image(LEFT, "mono8", Header(stamp=stamp, frame_id=LEFT_FRAME))
    right_header = Header(stamp=stamp, frame_id=RIGHT_FRAME)
    right = array_to_image(changes.get("right_array", RIGHT), "mono8", right_header)
    left_info = model_to_camera_info(LEFT_MODEL, Header(stamp=stamp, frame_id=LEFT_FRAME))
    right_info = model_to_camera_info(RIGHT_MODEL, Header(stamp=stamp, frame_id=RIGHT_FRAME))
    if "encoding" in changes:
        left.encoding = right.encoding = changes["encoding"]
    if "info_size" in changes:
        left_info.width, left_info.height = changes["info_size"]
        right_info.width, right_info.height = changes["info_size"]
    for index, value in changes.get("right_p", {}).items():
        p = list(right_info.p)
        p[index] = value
        right_info.p = p
    messages = {"left_image": left, "right_image": right, "left_info": left_info, "right_info": right_info}
    for slot in changes.get("omit", ()):
        del messages[slot]
    return messages


class Harness:
    """The node under test, publishers of its four inputs and collectors of its outputs."""

    def __init__(self, ros: Any, **overrides: Any) -> None:
        self.ros = ros
        self.node: StereoNode = ros.node(StereoNode, parameter_overrides=overrides or None,
                                         diagnostics_period_s=0.2)
        image_topic = "image_raw" if overrides.get("rectify") else "image_rect"
        self.publishers = {
            "left_image": ros.publisher(f"/stereo/left/{image_topic}", Image, SENSOR_QOS),
            "right_image": ros.publisher(f"/stereo/right/{image_topic}", Image, SENSOR_QOS),
            "left_info": ros.publisher("/stereo/left/camera_info", CameraInfo, SENSOR_QOS),
            "right_info": ros.publisher("/stereo/right/camera_info", CameraInfo, SENSOR_QOS),
        }
        self.clouds: list[PointCloud2] = ros.collect("/stereo/points", PointCloud2, SENSOR_QOS)
        self.disparities: list[DisparityImage] = ros.collect("/stereo/disparity", DisparityImage, SENSOR_QOS)
        self.diagnostics: list[DiagnosticArray] = ros.collect("/diagnostics", DiagnosticArray, 10)
        connected = ros.spin_until(
            lambda: all(p.get_subscription_count() >= 1 for p in self.publishers.values())
            and self.node.points_pub.get_subscription_count() >= 1
            and self.node.disparity_pub.get_subscription_count() >= 1)
        assert connected, "discovery did not connect the test publishers and the node"

    def publish(self, messages: dict[str, Any]) -> None:
        for slot in ("left_info", "right_info", "left_image", "right_image"):
            if slot in messages:
                self.publishers[slot].publish(messages[slot])

    def counter(self, key: str) -> int:
        return int(self.node.health.snapshot().get(key, 0))

    def good_pair(self, stamp_ns: int) -> PointCloud2:
        """Publish a good pair and return its cloud."""
        before = len(self.clouds)
        self.publish(stereo_messages(stamp_ns))
        assert self.ros.spin_until(lambda: len(self.clouds) > before), "no cloud for a good pair"
        return self.clouds[-1]


def test_a_plane_pair_yields_one_cloud_with_frame_stamp_fields_and_depth(ros: Any) -> None:
    harness = Harness(ros)
    cloud = harness.good_pair(FIRST_STAMP_NS)
    ros.spin_for(0.2)
    assert len(harness.clouds) == 1
    assert cloud.header.frame_id == LEFT_FRAME
    assert (cloud.header.stamp.sec, cloud.header.stamp.nanosec) == (1, 0)
    assert [(f.name, f.datatype, f.count) for f in cloud.fields] == [
        ("x", PointField.FLOAT32, 1), ("y", PointField.FLOAT32, 1), ("z", PointField.FLOAT32, 1)]
    assert cloud.height == 1 and cloud.is_dense  # unorganized, only valid points
    xyz = read_xyz(cloud, skip_nans=False)
    assert len(xyz) > 40000 and np.isfinite(xyz).all()
    assert abs(np.median(xyz[:, 2]) - 2.0) < 0.03 * 2.0
    # The disparity image carries the geometry and the search range.
    assert ros.spin_until(lambda: len(harness.disparities) == 1)
    disparity = harness.disparities[0]
    assert disparity.header.frame_id == LEFT_FRAME and disparity.header.stamp == cloud.header.stamp
    assert disparity.f == pytest.approx(LEFT_MODEL.fx) and disparity.t == pytest.approx(BASELINE_M)
    assert (disparity.min_disparity, disparity.max_disparity) == (0.0, 63.0)
    assert disparity.valid_window.width > 0 and disparity.image.encoding == "32FC1"
    values = np.frombuffer(bytes(disparity.image.data), dtype="<f4")
    assert np.median(values[values >= 0]) == pytest.approx(LEFT_MODEL.fx * BASELINE_M / 2.0, rel=0.03)
    assert harness.counter("pairs_processed") == 1
    # /diagnostics reports the counters and the timing.
    assert ros.spin_until(lambda: any(
        "pair_ms_median" in {kv.key for s in array.status for kv in s.values}
        for array in harness.diagnostics))


BAD_INPUTS = {
    "size_mismatch": ({"right_array": RIGHT[:, :-16]}, "size_mismatch"),
    "camera_info_size": ({"info_size": (640, 480)}, "camera_info_size"),
    "encoding": ({"encoding": "yuv422"}, "encoding"),
    "zero_focal_length": ({"right_p": {0: 0.0}}, "focal_length"),
    "zero_baseline": ({"right_p": {3: 0.0}}, "baseline"),
    "incomplete_pair": ({"omit": ("right_image",)}, "incomplete_pair"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_yields_no_cloud_a_diagnostic_and_the_next_pair_works(ros: Any, case: str) -> None:
    changes, reason = BAD_INPUTS[case]
    harness = Harness(ros)
    harness.publish(stereo_messages(FIRST_STAMP_NS, **changes))
    if case == "incomplete_pair":
        # The set never completes: it is dropped once a newer set completes (the good pair below).
        ros.spin_for(0.2)
        assert harness.counter("rejected") == 0
    else:
        rejected = ros.spin_until(lambda: harness.counter(f"rejected.{reason}") == 1)
        assert rejected, harness.node.health.snapshot()
        ros.spin_for(0.1)
        assert harness.clouds == []
    cloud = harness.good_pair(FIRST_STAMP_NS + PERIOD_NS)
    assert (cloud.header.stamp.sec, cloud.header.stamp.nanosec) == (1, PERIOD_NS)
    assert abs(np.median(read_xyz(cloud)[:, 2]) - 2.0) < 0.06
    assert len(harness.clouds) == 1  # the bad set produced nothing
    assert harness.counter(f"rejected.{reason}") == 1
    assert harness.counter("pairs_dropped") == 1 and harness.counter("pairs_processed") == 1

    def warned() -> bool:
        return any(status.level == DiagnosticStatus.WARN and reason in status.message
                   and status.name == "stereo_node: stereo"
                   for array in harness.diagnostics for status in array.status)
    assert ros.spin_until(warned), "no WARN diagnostic naming the rejection"


def test_parameter_changes_apply_on_the_next_pair_and_invalid_values_are_rejected(ros: Any) -> None:
    harness = Harness(ros)
    node = harness.node
    harness.good_pair(FIRST_STAMP_NS)
    assert ros.spin_until(lambda: len(harness.disparities) == 1)

    # block_size and num_disparities carry an IntegerRange step (2 from 5: odd; 16 from 16), which rclpy
    # checks first and names in its reason.
    for name, value, words in (
        ("block_size", 16, "step: 2"),
        ("num_disparities", 40, "step: 16"),
        ("num_disparities", 0, "num_disparities"),
        ("max_depth_m", 0.2, "greater than min_depth_m"),
        ("algorithm", "census", "census"),
        ("rectify", True, "read-only"),
    ):
        [result] = node.set_parameters([Parameter(name, value=value)])
        assert not result.successful, (name, value)
        assert words in result.reason, result.reason
    assert node.params["block_size"] == 15 and node.params["num_disparities"] == 64
    assert node.processor.config == StereoConfig()

    results = node.set_parameters([Parameter("num_disparities", value=32),
                                   Parameter("algorithm", value="sgbm"),
                                   Parameter("max_depth_m", value=1.5)])
    assert all(r.successful for r in results)
    assert node.processor.config.num_disparities == 64  # not yet: takes effect on the next pair
    cloud = harness.good_pair(FIRST_STAMP_NS + PERIOD_NS)
    assert node.processor.config.algorithm == "sgbm" and node.processor.config.num_disparities == 32
    assert cloud.width == 0  # the plane at 2 m is beyond the new 1.5 m depth limit
    assert ros.spin_until(lambda: len(harness.disparities) == 2)
    assert harness.disparities[-1].max_disparity == 31.0


def test_rectify_takes_image_raw_and_rectifies_with_the_camera_info(ros: Any) -> None:
    """With ``rectify: true`` the node subscribes image_raw; identity R and zero D leave the plane at 2 m."""
    harness = Harness(ros, rectify=True)
    cloud = harness.good_pair(FIRST_STAMP_NS)
    assert cloud.header.frame_id == LEFT_FRAME
    assert abs(np.median(read_xyz(cloud)[:, 2]) - 2.0) < 0.03 * 2.0
    assert "left" in harness.node.processor._rect_cache  # the rectification maps were built


def test_parameters_match_the_config_and_the_yaml_defaults() -> None:
    config_fields = {f.name: f.default for f in fields(StereoConfig)}
    specs = {spec.name: spec.default for spec in PARAMETERS}
    assert specs == config_fields
    yaml_path = Path(__file__).resolve().parents[1] / "config" / "gaze_nav.yaml"
    block = yaml.safe_load(yaml_path.read_text())["stereo_node"]["ros__parameters"]
    assert block == specs
