"""``/goal_pose`` from publishers of any durability, and a latched goal for a node started late.

A goal comes from the bringup (latched: reliable, transient local, so that a node started later still
gets it), from ``ros2 topic pub --once /goal_pose ...`` or from RViz's "2D Goal Pose" (both reliable and
volatile). One subscription cannot take both: a transient-local subscription does not match a volatile
publisher, and a volatile one gets no latched history. So :class:`GoalSubscription` makes two, one
transient local and one volatile (both reliable), and passes each goal on once: a latched publisher
reaches both, and the second copy of the same message (byte-identical, serialized) arriving within
``duplicate_window_s`` of the first on the other subscription is dropped. A volatile publisher does not match
the transient-local subscription: rclpy would log "offering incompatible QoS ... No messages will be received"
for it, which is not so here (the volatile subscription takes its goals), so that case is only counted
(``volatile_publishers``); any other incompatibility (a best-effort publisher: neither subscription gets its
goals) is logged as rclpy does.

Use::

    self.goal = GoalSubscription(self, self._on_goal, callback_group=group)

``self._on_goal(msg)`` then sees every goal once, whichever publisher sent it.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from typing import Any

from geometry_msgs.msg import PoseStamped
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSPolicyKind,
    QoSProfile,
    ReliabilityPolicy,
    qos_policy_name_from_kind,
)
from rclpy.serialization import serialize_message

from gaze_nav.ros.qos import LATCHED_QOS

#: The volatile subscription: reliable (RViz and ``ros2 topic pub`` publish reliable), a few deep.
VOLATILE_GOAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE)

#: The two copies of one latched message arrive within milliseconds of each other [s].
DUPLICATE_WINDOW_S = 1.0


class GoalSubscription:
    """Two subscriptions of ``topic`` (transient local and volatile) with one callback, duplicates dropped.

    Args:
        node: the subscribing node.
        callback: ``callback(msg)`` for each goal, once.
        topic: the goal topic.
        callback_group: the subscriptions' callback group.
        duplicate_window_s: how long [s] a message waits for its copy on the other subscription.
        clock: monotonic clock [s] (tests).

    Attributes:
        subscriptions: the (transient local, volatile) subscriptions.
        received: goals passed on.
        duplicates: copies dropped.
        volatile_publishers: volatile publishers the transient-local subscription met (the volatile one takes
            their goals).
    """

    def __init__(self, node: Any, callback: Callable[[PoseStamped], Any], topic: str = "/goal_pose",
                 callback_group: Any = None, duplicate_window_s: float = DUPLICATE_WINDOW_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._callback = callback
        self._window_s = duplicate_window_s
        self._clock = clock
        # per subscription: messages it passed on whose copy on the other one has not come yet
        self._unmatched: tuple[deque[tuple[bytes, float]], deque[tuple[bytes, float]]] = (
            deque(maxlen=32), deque(maxlen=32))
        self.received = 0
        self.duplicates = 0
        self.volatile_publishers = 0
        self._logger, self._topic = node.get_logger(), topic
        latched_events = SubscriptionEventCallbacks(incompatible_qos=self._on_latched_incompatible)
        self.subscriptions = tuple(
            node.create_subscription(PoseStamped, topic, lambda msg, i=index: self._on_message(i, msg), qos,
                                     callback_group=callback_group, event_callbacks=events)
            for index, (qos, events) in enumerate(((LATCHED_QOS, latched_events), (VOLATILE_GOAL_QOS, None))))

    def _on_latched_incompatible(self, event: Any) -> None:
        """A publisher the transient-local subscription cannot match: a volatile one is the volatile
        subscription's (counted); anything else is what rclpy would warn about."""
        if event.last_policy_kind == QoSPolicyKind.DURABILITY:
            self.volatile_publishers += 1
            return
        self._logger.warning(f"New publisher discovered on topic '{self._topic}', offering incompatible QoS. No "
                             f"messages will be received from it. Last incompatible policy: "
                             f"{qos_policy_name_from_kind(event.last_policy_kind)}")

    def _on_message(self, index: int, msg: PoseStamped) -> None:
        key, now = serialize_message(msg), self._clock()
        for queue in self._unmatched:
            while queue and now - queue[0][1] > self._window_s:
                queue.popleft()
        other = self._unmatched[1 - index]
        for i, (seen, _) in enumerate(other):
            if seen == key:
                del other[i]
                self.duplicates += 1
                return
        self._unmatched[index].append((key, now))
        self.received += 1
        self._callback(msg)


__all__ = ["DUPLICATE_WINDOW_S", "GoalSubscription", "VOLATILE_GOAL_QOS"]
