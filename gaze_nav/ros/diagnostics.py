"""Per-node health: counters, timings and rejections, published on ``/diagnostics``.

A rejected input (malformed message, NaN, missing transform, impossible goal) goes through
:meth:`Health.reject`: it is logged (throttled per reason) and counted, and the status turns WARN
until the next report, so every bad input is visible in ``ros2 topic echo /diagnostics``.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from gaze_nav.ros.qos import DEFAULT_QOS

_LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN, "ERROR": DiagnosticStatus.ERROR}


def diagnostic_values(msg: DiagnosticArray) -> dict[str, dict[str, str]]:
    """Each status of a ``DiagnosticArray`` as ``{status name: {key: value}}`` (a :class:`Health`'s name is
    ``"<node name>: <stage>"``)."""
    return {status.name: {kv.key: kv.value for kv in status.values} for status in msg.status}


class Health:
    """Counters and timings of one node stage, reported every ``period_s`` on ``/diagnostics``.

    Args:
        node: the owning node (its logger, clock and a ``/diagnostics`` publisher are used).
        name: the stage name; the status is named ``"<node name>: <name>"``.
        period_s: report period [s] (wall time); 0 disables the timer (call :meth:`publish`).
        throttle_s: at most one log line per rejection reason per this many seconds.
    """

    def __init__(self, node: Node, name: str, period_s: float = 1.0, throttle_s: float = 2.0) -> None:
        self._node = node
        self.name = f"{node.get_name()}: {name}"
        self._throttle_s = throttle_s
        self._lock = threading.Lock()
        self._counters: dict[str, int] = {}
        self._values: dict[str, Any] = {}
        self._timings: dict[str, deque[float]] = {}
        self._last_log: dict[str, float] = {}
        self._level = "OK"
        self._message = "ok"
        self._warned = False
        self._last_reason = ""
        self._publisher = node.create_publisher(DiagnosticArray, "/diagnostics", DEFAULT_QOS)
        self._timer = node.create_timer(period_s, self.publish) if period_s > 0 else None

    # -- recording ----------------------------------------------------------------------------
    def count(self, key: str, n: int = 1) -> None:
        """Add ``n`` to counter ``key``."""
        with self._lock:
            self._counters[key] = self._counters.get(key, 0) + n

    def set(self, key: str, value: Any) -> None:
        """Report ``key = value`` (latest value wins)."""
        with self._lock:
            self._values[key] = value

    def timing(self, key: str, seconds: float) -> None:
        """Record one duration; the report shows the last and the median of the last 100 [ms]."""
        with self._lock:
            self._timings.setdefault(key, deque(maxlen=100)).append(seconds * 1000.0)

    def reject(self, reason_key: str, message: str) -> None:
        """Count a rejected input under ``rejected.<reason_key>`` and log it, throttled per reason."""
        now = time.monotonic()
        with self._lock:
            self._counters["rejected"] = self._counters.get("rejected", 0) + 1
            key = f"rejected.{reason_key}"
            self._counters[key] = self._counters.get(key, 0) + 1
            self._warned = True
            self._last_reason = f"{reason_key}: {message}"
            log = now - self._last_log.get(reason_key, -1e9) >= self._throttle_s
            if log:
                self._last_log[reason_key] = now
        if log:
            self._node.get_logger().warning(f"rejected ({reason_key}): {message}")

    def error(self, message: str) -> None:
        """Set the level to ERROR with ``message`` (sticky until :meth:`ok`)."""
        with self._lock:
            self._level, self._message = "ERROR", message

    def warn(self, message: str) -> None:
        """Set the level to WARN with ``message`` (sticky until :meth:`ok`)."""
        with self._lock:
            self._level, self._message = "WARN", message

    def ok(self, message: str = "ok") -> None:
        """Set the level back to OK."""
        with self._lock:
            self._level, self._message = "OK", message

    # -- reporting ----------------------------------------------------------------------------
    def snapshot(self) -> dict[str, Any]:
        """Counters, values and timing summaries as one dict (for tests and the report)."""
        with self._lock:
            data: dict[str, Any] = dict(self._counters)
            data.update(self._values)
            for key, samples in self._timings.items():
                ordered = sorted(samples)
                data[f"{key}_ms_last"] = samples[-1]
                data[f"{key}_ms_median"] = ordered[len(ordered) // 2]
            return data

    def level(self) -> str:
        """The level the next report will carry: OK, WARN or ERROR."""
        with self._lock:
            if self._level == "OK" and self._warned:
                return "WARN"
            return self._level

    def status(self) -> DiagnosticStatus:
        """The DiagnosticStatus of the current state."""
        level = self.level()
        with self._lock:
            message = self._message
            if level == "WARN" and self._level == "OK":
                message = f"rejected input ({self._last_reason})"
        values = [KeyValue(key=str(k), value=_format(v)) for k, v in sorted(self.snapshot().items())]
        return DiagnosticStatus(level=_LEVELS[level], name=self.name, message=message,
                                hardware_id=self._node.get_name(), values=values)

    def publish(self) -> None:
        """Publish the current status on ``/diagnostics`` (and clear the one-report WARN of rejections)."""
        array = DiagnosticArray()
        array.header.stamp = self._node.get_clock().now().to_msg()
        array.status = [self.status()]
        self._publisher.publish(array)
        with self._lock:
            self._warned = False


def _format(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3f}"
    return str(value)
