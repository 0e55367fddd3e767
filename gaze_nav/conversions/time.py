"""``builtin_interfaces/Time`` <-> integer nanoseconds."""

from __future__ import annotations

from builtin_interfaces.msg import Time


def stamp_to_ns(stamp: Time) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """``builtin_interfaces/Time`` of a non-negative nanosecond count."""
    ns = int(ns)
    if ns < 0:
        raise ValueError(f"negative time {ns} ns cannot be a ROS stamp")
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
