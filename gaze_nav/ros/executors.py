"""Which rclpy executor spins gaze_nav's nodes: rclpy's events executor where it exists.

rclpy's ``SingleThreadedExecutor`` rebuilds its wait set in Python on every wake-up: every subscription,
timer, service and QoS event handler of the node is visited, about 0.6 ms for one of gaze_nav's nodes.
A node that takes the robot's transforms (three per camera frame, 90 a second at 30 Hz) spends more of
its interpreter in that loop than in its own callbacks. ``rclpy.experimental.EventsExecutor`` (in rclpy
since 7.1.4, Jazzy) dispatches ready entities from C++ instead; its callbacks run one at a time in the
thread that spins it, as with the single-threaded executor.

It has no guard conditions: a node's worker thread hands results back with
``node.executor.create_task(callback)`` (thread-safe in both executors), as ``planner_node`` does.

``GAZE_NAV_EXECUTOR`` chooses: ``events`` (the default where rclpy has it) or ``wait_set`` (rclpy's
``SingleThreadedExecutor``; the default of older rclpy).
"""

from __future__ import annotations

import os
from typing import Any

__all__ = ["EXECUTOR_ENV", "EXECUTOR_KINDS", "executor_kind", "make_executor"]

#: Environment variable naming the executor kind.
EXECUTOR_ENV = "GAZE_NAV_EXECUTOR"

#: The kinds ``GAZE_NAV_EXECUTOR`` accepts.
EXECUTOR_KINDS = ("events", "wait_set")


def _events_executor_cls() -> Any:
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:  # rclpy before 7.1.4
        return None
    return EventsExecutor


def executor_kind(environ: Any = None) -> str:
    """The executor kind this process uses: ``GAZE_NAV_EXECUTOR`` if set, else ``events`` where rclpy has
    it, else ``wait_set``. Raises ``ValueError`` for an unknown kind or ``events`` without it."""
    environ = os.environ if environ is None else environ
    requested = environ.get(EXECUTOR_ENV, "").strip()
    available = _events_executor_cls() is not None
    if not requested:
        return "events" if available else "wait_set"
    if requested not in EXECUTOR_KINDS:
        raise ValueError(f"{EXECUTOR_ENV}={requested!r}: expected one of {', '.join(EXECUTOR_KINDS)}")
    if requested == "events" and not available:
        raise ValueError(f"{EXECUTOR_ENV}=events: this rclpy has no rclpy.experimental.EventsExecutor")
    return requested


def make_executor(context: Any = None, kind: str | None = None) -> Any:
    """A new executor of ``kind`` (default :func:`executor_kind`) for ``context`` (default: rclpy's)."""
    from rclpy.executors import SingleThreadedExecutor

    kind = executor_kind() if kind is None else kind
    if kind == "events":
        cls = _events_executor_cls()
        if cls is None:
            raise ValueError("this rclpy has no rclpy.experimental.EventsExecutor")
        return cls(context=context)
    if kind == "wait_set":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"unknown executor kind {kind!r}: expected one of {', '.join(EXECUTOR_KINDS)}")
