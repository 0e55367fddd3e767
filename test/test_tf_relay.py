"""tf_relay: the per-node transform topics onto /tf, tested with a stand-in TFMessage (no tf2_msgs wheel)."""

from __future__ import annotations

import math

import pytest
from geometry_msgs.msg import TransformStamped

from gaze_nav.nodes import tf_relay
from gaze_nav.ros.qos import LATCHED_QOS, TRANSFORM_QOS


class StandInTFMessage:
    """Has what tf2_msgs/TFMessage has: ``transforms`` (a list of TransformStamped)."""

    def __init__(self) -> None:
        self.transforms: list = []


class RecordingPublisher:
    def __init__(self, topic: str, qos) -> None:
        self.topic, self.qos, self.published = topic, qos, []

    def publish(self, msg) -> None:
        self.published.append(msg)


def _transform(parent: str, child: str, x: float = 1.0, w: float = 1.0, sec: int = 5) -> TransformStamped:
    msg = TransformStamped()
    msg.header.frame_id, msg.child_frame_id = parent, child
    msg.header.stamp.sec = sec
    msg.transform.translation.x = x
    msg.transform.rotation.w = w
    return msg


def test_conversion_keeps_every_transform_unchanged():
    transforms = [_transform("odom", "base_footprint"), _transform("odom", "gaze_grid", x=2.5)]
    message = tf_relay.to_tf_message(transforms, StandInTFMessage)
    assert isinstance(message, StandInTFMessage)
    assert message.transforms == transforms


def test_transforms_tf2_would_refuse_are_named():
    assert tf_relay.check_transform(_transform("odom", "base_footprint")) == ("", "")
    assert tf_relay.check_transform(_transform("", "base_footprint"))[0] == "empty_frame_id"
    assert tf_relay.check_transform(_transform("odom", "/odom")) == ("own_parent", "frame '/odom' is its own parent")
    assert tf_relay.check_transform(_transform("odom", "a", x=math.nan))[0] == "non_finite"
    assert tf_relay.check_transform(_transform("odom", "a", w=0.0)) == ("zero_quaternion", "zero quaternion odom -> a")


def test_without_tf2_msgs_the_executable_says_why(capsys):
    pytest.importorskip("rclpy")
    try:
        import tf2_msgs  # noqa: F401
    except ImportError:
        assert tf_relay.main([]) == 1
        assert "tf2_msgs is not installed" in capsys.readouterr().err
    else:
        pytest.skip("tf2_msgs is installed here")


def test_relay_node_republishes_both_topics(ros, monkeypatch):
    publishers: list[RecordingPublisher] = []
    real_create_publisher = tf_relay.TfRelay.create_publisher

    def create_publisher(self, msg_type, topic, qos, **kwargs):
        if msg_type is StandInTFMessage:
            publishers.append(RecordingPublisher(topic, qos))
            return publishers[-1]
        return real_create_publisher(self, msg_type, topic, qos, **kwargs)

    monkeypatch.setattr(tf_relay.TfRelay, "create_publisher", create_publisher)
    grid_pub = ros.publisher("/occupancy_node/transforms", TransformStamped, LATCHED_QOS)
    grid = _transform("odom", "gaze_grid", x=0.25, sec=7)
    grid_pub.publish(grid)  # before the relay exists: the latched one still arrives
    relay = ros.node(tf_relay.TfRelay, tf_message_cls=StandInTFMessage)
    (tf,) = publishers
    assert tf.topic == "/tf" and tf.qos == TRANSFORM_QOS
    bridge_pub = ros.publisher("/kobian_bridge/transforms", TransformStamped, TRANSFORM_QOS)
    assert ros.spin_until(lambda: len(tf.published) == 1, timeout_s=10.0)
    ros.spin_for(0.3)
    base = _transform("odom", "base_footprint", x=1.5, sec=8)
    camera = _transform("base_footprint", "camera_left_optical_frame", x=0.1, sec=8)
    bad = _transform("odom", "base_footprint", w=0.0)
    for msg in (base, bad, camera):
        bridge_pub.publish(msg)
    assert ros.spin_until(lambda: len(tf.published) == 3, timeout_s=10.0)
    ros.spin_for(0.2)
    assert [m.transforms for m in tf.published] == [[grid], [base], [camera]]  # the bad one is not relayed
    assert relay.health._counters.get("rejected.zero_quaternion") == 1
    assert relay.health._counters.get("relayed") == 3
