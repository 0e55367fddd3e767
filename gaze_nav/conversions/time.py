"""``builtin_interfaces/Time`` <-> integer nanoseconds."""

from __future__ import annotations

from builtin_interfaces.msg import Time


def stamp_to_ns(stamp: Time) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_sec_nanosec(ns: int) -> tuple[int, int]:
    """``(sec, nanosec)`` of a non-negative nanosecond count (a ROS stamp's fields)."""
    ns = int(ns)
    if ns < 0:
        raise ValueError(f"negative time {ns} ns cannot be a ROS stamp")
    return ns // 1_000_000_000, ns % 1_000_000_000


def ns_to_stamp(ns: int) -> Time:
    """``builtin_interfaces/Time`` of a non-negative nanosecond count."""
    sec, nanosec = ns_to_sec_nanosec(ns)
    return Time(sec=sec, nanosec=nanosec)
