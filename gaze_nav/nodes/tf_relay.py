"""tf_relay node: the per-node transform topics republished on ``/tf`` for tf2, RViz and the ROS tools.

Each gaze_nav node publishes the transforms it owns as ``geometry_msgs/TransformStamped`` on its own
topic (``/kobian_bridge/transforms``: odom → base_footprint → camera optical frames, per camera frame;
``/occupancy_node/transforms``: odom → gaze_grid at each map update, latched), because ``tf2_msgs`` has
no PyPI wheel. On a ROS install, where it exists, this node subscribes both topics and republishes
every transform unchanged, one ``tf2_msgs/TFMessage`` per transform, on ``/tf`` (reliable, volatile,
depth 100: tf2_ros's listener QoS), so ``tf2_echo``, ``view_frames``, RViz's TF and every display that
needs odom → gaze_grid work. No transform of the graph is constant (the neck moves the cameras, the
grid moves with the robot), so nothing goes on ``/tf_static``.

Parameters: none. Inputs that cannot be relayed (an empty frame id, a non-finite or zero rotation) are
rejected: logged (throttled) and counted in ``/diagnostics``.

Without ``tf2_msgs`` the executable exits with status 1 and says why; ``gaze-nav-bringup`` and the
launch file start it only where ``tf2_msgs`` can be imported (see :mod:`gaze_nav.launch_args`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import TransformStamped
from rclpy.node import Node

from gaze_nav.ros.diagnostics import Health
from gaze_nav.ros.qos import LATCHED_QUEUE_QOS, TRANSFORM_QOS
from gaze_nav.ros.runner import run_node

#: Node name (= executable name).
NODE_NAME = "tf_relay"

#: No parameters (the README's parameter table lists none for this node).
PARAMETERS: tuple = ()

#: Relayed topic → subscription QoS (compatible with its publisher: LATCHED_QOS / TRANSFORM_QOS).
SOURCES = {
    "/kobian_bridge/transforms": TRANSFORM_QOS,
    "/occupancy_node/transforms": LATCHED_QUEUE_QOS,  # transient local: the latest one, even if early
}

#: The topic tf2 listens on.
TF_TOPIC = "/tf"


def check_transform(msg: Any) -> tuple[str, str]:
    """``(reason_key, message)`` why ``msg`` (a TransformStamped) cannot go on /tf, ``("", "")`` when
    it can.

    tf2 rejects empty frame ids, a child equal to its parent and non-finite values; a zero quaternion
    is not a rotation.
    """
    parent, child = msg.header.frame_id, msg.child_frame_id
    if not parent or not child:
        return "empty_frame_id", f"empty frame id (parent {parent!r}, child {child!r})"
    if parent.lstrip("/") == child.lstrip("/"):
        return "own_parent", f"frame {child!r} is its own parent"
    t, q = msg.transform.translation, msg.transform.rotation
    values = (t.x, t.y, t.z, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in values):
        return "non_finite", f"non-finite transform {parent} -> {child}"
    if q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w < 1e-12:
        return "zero_quaternion", f"zero quaternion {parent} -> {child}"
    return "", ""


def to_tf_message(transforms: Sequence[Any], tf_message_cls: type) -> Any:
    """A ``tf2_msgs/TFMessage`` (of class ``tf_message_cls``) carrying ``transforms`` unchanged."""
    message = tf_message_cls()
    message.transforms = list(transforms)
    return message


def tf_message_class() -> type:
    """``tf2_msgs.msg.TFMessage``; ``ImportError`` with the reason when tf2_msgs is missing."""
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        from gaze_nav.launch_args import TF_UNAVAILABLE

        raise ImportError(f"tf_relay: {TF_UNAVAILABLE}") from None
    return TFMessage


class TfRelay(Node):
    """Relays :data:`SOURCES` onto ``/tf``.

    Args:
        tf_message_cls: the TFMessage class (default ``tf2_msgs.msg.TFMessage``; tests pass a stand-in).
        **kwargs: passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(self, tf_message_cls: type | None = None, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._tf_message_cls = tf_message_cls or tf_message_class()
        self.health = Health(self, "relay")
        self.tf_publisher = self.create_publisher(self._tf_message_cls, TF_TOPIC, TRANSFORM_QOS)
        self._subscriptions = [
            self.create_subscription(TransformStamped, topic, lambda msg, t=topic: self.relay(t, msg), qos)
            for topic, qos in SOURCES.items()
        ]
        self.get_logger().info(f"relaying {', '.join(SOURCES)} onto {TF_TOPIC}")

    def relay(self, topic: str, msg: TransformStamped) -> None:
        """Republish ``msg`` (received on ``topic``) on /tf, or reject it."""
        key, reason = check_transform(msg)
        if key:
            self.health.reject(key, f"{topic}: {reason}")
            return
        self.tf_publisher.publish(to_tf_message([msg], self._tf_message_cls))
        self.health.count("relayed")


def main(args: list[str] | None = None) -> int:
    """``ros2 run gaze_nav tf_relay``; exits 1 with the reason when tf2_msgs is missing."""
    import sys

    try:
        tf_message_class()
    except ImportError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return run_node(TfRelay, args)


__all__ = ["NODE_NAME", "PARAMETERS", "SOURCES", "TF_TOPIC", "TfRelay", "check_transform", "main",
           "to_tf_message", "tf_message_class"]
