"""A short history of stamped state samples (joint angles, planar odometry), interpolated to a stamp.

Pure numpy. :meth:`StampedSamples.at` answers a stamp between two samples by linear interpolation
(angles marked ``angular`` along the shorter way round) and says how far the answer reaches: the
*gap*, the larger distance from the stamp to the two bracketing samples (0 on a sample). A stamp newer
than the newest sample is not answered (the samples that bracket it may still come); one older than the
oldest kept sample neither.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

import numpy as np

__all__ = ["StampedSamples", "insert_stamped"]


def insert_stamped(stamps: list[int], items: list, stamp_ns: int, item: object, window_ns: int) -> None:
    """Insert ``item`` at ``stamp_ns`` into the stamp-sorted parallel lists ``stamps`` / ``items`` (a repeated
    stamp replaces its item), then drop the items older than ``window_ns`` before the newest stamp."""
    i = bisect.bisect_left(stamps, stamp_ns)
    if i < len(stamps) and stamps[i] == stamp_ns:
        items[i] = item
    else:
        stamps.insert(i, stamp_ns)
        items.insert(i, item)
    drop = bisect.bisect_left(stamps, stamps[-1] - window_ns)
    if drop:
        del stamps[:drop]
        del items[:drop]


class StampedSamples:
    """Samples ``(stamp [ns], values (width,))`` kept for ``window_s`` back from the newest.

    Args:
        width: number of values per sample.
        window_s: how long [s] samples are kept, measured back from the newest.
        angular: indices of values that are angles [rad] (interpolated the shorter way round).
    """

    def __init__(self, width: int, window_s: float = 2.0, angular: Sequence[int] = ()) -> None:
        if width < 1 or not window_s > 0.0:
            raise ValueError("width must be >= 1 and window_s > 0")
        self.width = int(width)
        self.window_ns = int(window_s * 1e9)
        self.angular = tuple(int(i) for i in angular)
        self._stamps: list[int] = []
        self._values: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self._stamps)

    @property
    def newest_ns(self) -> int | None:
        """Stamp of the newest sample [ns], or None."""
        return self._stamps[-1] if self._stamps else None

    def add(self, stamp_ns: int, values: Sequence[float]) -> None:
        """Insert a sample (in stamp order; a repeated stamp replaces the sample); drops old ones."""
        insert_stamped(self._stamps, self._values, int(stamp_ns),
                       np.asarray(values, dtype=float).reshape(self.width), self.window_ns)

    def at(self, stamp_ns: int) -> tuple[np.ndarray, int] | None:
        """``(values, gap [ns])`` interpolated at ``stamp_ns``, or None outside the kept samples."""
        stamp_ns = int(stamp_ns)
        if not self._stamps or stamp_ns < self._stamps[0] or stamp_ns > self._stamps[-1]:
            return None
        i = bisect.bisect_left(self._stamps, stamp_ns)
        if self._stamps[i] == stamp_ns:
            return self._values[i].copy(), 0
        t0, t1 = self._stamps[i - 1], self._stamps[i]
        v0, v1 = self._values[i - 1], self._values[i]
        delta = v1 - v0
        for k in self.angular:
            delta[k] = math.atan2(math.sin(delta[k]), math.cos(delta[k]))
        values = v0 + delta * ((stamp_ns - t0) / (t1 - t0))
        for k in self.angular:
            values[k] = math.atan2(math.sin(values[k]), math.cos(values[k]))
        return values, max(stamp_ns - t0, t1 - stamp_ns)
