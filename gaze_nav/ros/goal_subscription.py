"""``/goal_pose`` from publishers of any durability, and a latched goal for a node started late.

A goal comes from the bringup (latched: reliable, transient local, so that a node started later still
gets it), from ``ros2 topic pub --once /goal_pose ...`` or from RViz's "2D Goal Pose" (both reliable and
volatile). One subscription cannot take both: a transient-local subscription does not match a volatile
publisher, and a volatile one gets no latched history. So :class:`GoalSubscription` makes two, one
transient local and one volatile (both reliable), and passes each goal on once: a latched publisher
reaches both, and the second copy of the same message (byte-identical, serialized) arriving within
``duplicate_window_s`` of the first on the other subscription is dropped.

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
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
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
        self.subscriptions = tuple(
            node.create_subscription(PoseStamped, topic, lambda msg, i=index: self._on_message(i, msg), qos,
                                     callback_group=callback_group)
            for index, qos in enumerate((LATCHED_QOS, VOLATILE_GOAL_QOS)))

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
