"""Fills a :class:`~gaze_nav.transform_history.TransformHistory` from ``.../transforms`` topics."""

from __future__ import annotations

from collections.abc import Sequence

from geometry_msgs.msg import TransformStamped
from rclpy.node import Node

from gaze_nav.conversions.time import stamp_to_ns
from gaze_nav.conversions.transforms import transform_to_matrix
from gaze_nav.ros.diagnostics import Health
from gaze_nav.ros.qos import TRANSFORM_QOS
from gaze_nav.transform_history import TransformHistory


class TransformListener:
    """Subscribes ``geometry_msgs/TransformStamped`` topics into a transform history.

    A transform with empty or equal frame names, a non-finite value or a zero quaternion is rejected
    and counted in ``health`` (if given); the history is unchanged by it.
    """

    def __init__(
        self,
        node: Node,
        history: TransformHistory,
        topics: Sequence[str],
        health: Health | None = None,
        qos=TRANSFORM_QOS,
        callback_group=None,
    ) -> None:
        self.history = history
        self._health = health
        self._node = node
        self.received = 0
        self._subscriptions = [
            node.create_subscription(TransformStamped, topic, self._on_transform, qos,
                                     callback_group=callback_group)
            for topic in topics
        ]

    def _on_transform(self, msg: TransformStamped) -> None:
        try:
            matrix = transform_to_matrix(msg)
            self.history.add(msg.header.frame_id, msg.child_frame_id, stamp_to_ns(msg.header.stamp), matrix)
        except ValueError as error:
            if self._health is not None:
                self._health.reject("transform", f"{msg.header.frame_id!r} -> {msg.child_frame_id!r}: {error}")
            else:
                self._node.get_logger().warning(f"rejected transform: {error}", throttle_duration_sec=2.0)
            return
        self.received += 1
