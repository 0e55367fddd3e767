"""Exact-stamp pairing of a stereo set: the project's stand-in for message_filters (pure Python).

Left image, right image, left camera info and right camera info arrive on four topics; a set is
complete when all four with the same stamp are present. Incomplete stamps are kept in a bounded queue;
when it overflows the oldest incomplete stamp is evicted and its messages are counted as dropped.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class StereoSet:
    """One complete stereo set, all four messages with stamp ``stamp_ns``."""

    stamp_ns: int
    left_image: Any
    right_image: Any
    left_info: Any
    right_info: Any


class StereoPairer:
    """Pairs the four stereo streams by exact stamp.

    Args:
        queue_size: how many incomplete stamps to keep waiting before the oldest is dropped.
    """

    SLOTS = ("left_image", "right_image", "left_info", "right_info")

    def __init__(self, queue_size: int = 10) -> None:
        if queue_size < 1:
            raise ValueError("queue_size must be >= 1")
        self.queue_size = queue_size
        self._pending: OrderedDict[int, dict[str, Any]] = OrderedDict()
        self.dropped = 0  # messages dropped unpaired
        self.dropped_sets = 0  # stamps that never completed
        self.paired = 0

    def __len__(self) -> int:
        return len(self._pending)

    def add(self, slot: str, stamp_ns: int, msg: Any) -> StereoSet | None:
        """Add one message; returns the completed set for its stamp, or None."""
        if slot not in self.SLOTS:
            raise ValueError(f"unknown slot {slot!r}; expected one of {self.SLOTS}")
        entry = self._pending.get(stamp_ns)
        if entry is None:
            entry = self._pending[stamp_ns] = {}
        if slot in entry:
            self.dropped += 1  # a duplicate replaces the earlier message of that slot
        entry[slot] = msg
        if len(entry) == len(self.SLOTS):
            del self._pending[stamp_ns]
            # Anything older than a completed stamp can no longer complete in order: drop it.
            for old in [s for s in self._pending if s < stamp_ns]:
                self.dropped += len(self._pending.pop(old))
                self.dropped_sets += 1
            self.paired += 1
            return StereoSet(stamp_ns, entry["left_image"], entry["right_image"], entry["left_info"],
                             entry["right_info"])
        while len(self._pending) > self.queue_size:
            _, evicted = self._pending.popitem(last=False)
            self.dropped += len(evicted)
            self.dropped_sets += 1
        return None

    def reset(self) -> None:
        """Forget all incomplete stamps (for a clock jump backwards)."""
        self.dropped += sum(len(entry) for entry in self._pending.values())
        self.dropped_sets += len(self._pending)
        self._pending.clear()
