"""Messages that wait for their transforms: the role of tf2_ros' ``MessageFilter``, on a
:class:`PoseHistory`.

A message (a point cloud, a map, voxels) often arrives before the transforms of its own stamp: the
nodes run concurrently and the transforms come on other topics. :class:`MessageFilter` holds such a
message until the transforms it needs at its stamp have arrived, then hands it on, in stamp order.

Lifecycle of a message given to :meth:`MessageFilter.add`:

- **ready** (every needed transform has a sample at or after the stamp, so the lookup interpolates):
  released at once, unless older messages are waiting (then it queues behind them, to keep stamp order);
- **ahead** of the transforms (by at most ``max_lead_s`` of message time, default ``wait_s``; with
  ``wait_for_unknown``, also when a frame is not known yet): it waits, at most ``wait_s`` of wall time,
  in a queue of at most ``max_pending`` messages; it is released as soon as its transforms arrive
  (checked on every added transform);
- **timed out** (waited ``wait_s``), **pushed out** of a full queue (the oldest goes), or **not worth
  waiting for** (a frame the history does not know, or a stamp further ahead than ``max_lead_s``): it
  is released if every lookup succeeds within the history's tolerance (the nearest sample), else
  dropped; so is a message whose stamp the history no longer covers (older than its window).

A producer that sends its transform once per message (the occupancy node's grid pose, once per
iteration) leaves its consumers' newest sample a whole period behind the next message: such a consumer
sets ``max_lead_s=None`` (any lead waits, for at most ``wait_s``).

Each drop is counted in ``health`` (if given) as ``<name>_dropped.<reason>``, reason ``no_transform``
(not worth waiting for), ``timeout`` or ``overflow``, and reported to ``on_drop``; ``<name>_waited``
counts the messages released after waiting and ``<name>_pending`` shows the queue length. A released
message is guaranteed to be one whose lookups succeed right now.

Timers: the filter never cancels or resets a timer (rclpy's "timer is canceled" race, ros2/rclpy#1485):
:meth:`MessageFilter.attach_timer` creates one persistent steady-clock timer that checks the deadlines.
"""

from __future__ import annotations

import bisect
import itertools
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np

from gaze_nav.transform_history import TransformHistory, TransformLookupError

M = TypeVar("M")

#: Drop reasons (the ``<name>_dropped.<reason>`` counters).
DROP_REASONS = ("no_transform", "timeout", "overflow")


class PoseHistory(TransformHistory):
    """A :class:`TransformHistory` that tells how far a stamp lies ahead of the transforms received so far
    (:meth:`lag_ns`) and calls its listeners after every added transform (:meth:`add_listener`)."""

    def __init__(self, window_s: float = 10.0, tolerance_s: float = 0.05) -> None:
        super().__init__(window_s=window_s, tolerance_s=tolerance_s)
        self._listeners: list[Callable[[], None]] = []
        self._parent: dict[str, str] = {}
        self._static: set[str] = set()

    def add_listener(self, callback: Callable[[], None]) -> None:
        """Call ``callback()`` after every added transform."""
        self._listeners.append(callback)

    def add(self, parent: str, child: str, stamp_ns: int, transform: np.ndarray,
            static: bool = False) -> None:
        """:meth:`TransformHistory.add`, then the listeners."""
        super().add(parent, child, stamp_ns, transform, static=static)
        self._parent[child] = parent
        if static:
            self._static.add(child)
        else:
            self._static.discard(child)
        for callback in self._listeners:
            callback()

    def clear(self) -> None:
        """Forget every transform (the listeners stay)."""
        super().clear()
        self._parent.clear()
        self._static.clear()

    def lag_ns(self, stamp_ns: int, *frames: str) -> int | None:
        """``stamp_ns`` minus the newest sample of the least recent (non-static) edge between each of
        ``frames`` and the root of its tree [ns]: > 0 when a transform at the stamp has yet to arrive for
        one of them. None when a frame is unknown or an edge has no sample."""
        known = self.frames()
        newest: list[int] = []
        for frame in frames:
            if frame not in known:
                return None
            for _ in range(64):  # the tree has no loops (TransformHistory.add); bounded anyway
                parent = self._parent.get(frame)
                if parent is None:
                    break
                if frame not in self._static:
                    latest = self.latest_stamp_ns(parent, frame)
                    if latest is None:
                        return None
                    newest.append(latest)
                frame = parent
        return stamp_ns - min(newest) if newest else -(2 ** 62)


@dataclass(order=True)
class _Waiting(Generic[M]):
    stamp_ns: int
    sequence: int
    message: M = field(compare=False)
    frames: tuple[tuple[str, str], ...] = field(compare=False)
    deadline_s: float = field(compare=False)
    outcome: str = field(default="", compare=False)


class MessageFilter(Generic[M]):
    """A bounded queue of messages waiting for the transforms they need at their stamp (module docstring).

    Args:
        history: where the transforms arrive (the filter listens to its additions).
        transforms: ``transforms(message)`` → the ``(target, source)`` frame pairs the consumer will look up
            at the message's stamp (e.g. ``[("odom", "gaze_grid")]``).
        stamp_ns: ``stamp_ns(message)`` → its stamp [ns].
        on_release: ``on_release(message, waited)``, called once per released message, in stamp order
            (``waited``: it was queued first).
        on_drop: ``on_drop(message, reason, text)`` for each dropped message (reason in ``DROP_REASONS``).
        wait_s: longest wait [s], wall time; 0: never wait.
        max_lead_s: how far ahead of its transforms [s] (message time) a message may be to wait; None: no
            limit; default: ``wait_s``.
        wait_for_unknown: a message needing a frame the history does not know yet waits for it too.
        max_pending: at most this many waiting messages; one more pushes the oldest out.
        health: counters ``<name>_pending``, ``<name>_waited``, ``<name>_dropped.<reason>`` (optional).
        name: the counters' prefix.
        clock: monotonic wall clock [s] (tests pass a fake one).

    Use from one node: ``add()`` in the message's subscription callback, and :meth:`attach_timer` once for
    the deadlines; the listener of the history calls :meth:`poll` on every transform. The callbacks should
    share a mutually exclusive callback group (a lock guards the queue anyway). For a planner's grids
    waiting for ``odom -> gaze_grid``::

        self.grids = MessageFilter(history, lambda g: [(odom, g.header.frame_id)],
                                   lambda g: stamp_to_ns(g.header.stamp), self._plan_on,
                                   on_drop=self._grid_dropped, wait_s=1.0, max_pending=2,
                                   health=self.health, name="grids")
        self.grids.attach_timer(self, callback_group=group)
    """

    def __init__(self, history: PoseHistory, transforms: Callable[[M], Sequence[tuple[str, str]]],
                 stamp_ns: Callable[[M], int], on_release: Callable[[M, bool], Any],
                 on_drop: Callable[[M, str, str], Any] | None = None, wait_s: float = 0.2,
                 max_pending: int = 5, health: Any | None = None, name: str = "messages",
                 clock: Callable[[], float] = time.monotonic, max_lead_s: float | None | str = "wait_s",
                 wait_for_unknown: bool = False) -> None:
        if not wait_s >= 0.0 or max_pending < 1:
            raise ValueError(f"wait_s must be >= 0 and max_pending >= 1, got {wait_s}, {max_pending}")
        self.history = history
        self.wait_s = float(wait_s)
        self.max_lead_ns = (None if max_lead_s is None
                            else round((self.wait_s if max_lead_s == "wait_s" else float(max_lead_s)) * 1e9))
        self.wait_for_unknown = bool(wait_for_unknown)
        self.max_pending = int(max_pending)
        self.name = name
        self._transforms, self._stamp_ns = transforms, stamp_ns
        self._on_release, self._on_drop = on_release, on_drop
        self._health = health
        self._clock = clock
        self._queue: list[_Waiting[M]] = []
        self._sequence = itertools.count()
        self._lock = threading.RLock()
        self.released = 0
        self.waited = 0
        self.dropped: dict[str, int] = dict.fromkeys(DROP_REASONS, 0)
        history.add_listener(self._on_transform)
        if health is not None:
            health.count(f"{name}_waited", 0)
            health.set(f"{name}_pending", 0)

    # -- use ----------------------------------------------------------------------------------------
    @property
    def pending(self) -> list[M]:
        """The waiting messages, oldest stamp first."""
        with self._lock:
            return [entry.message for entry in self._queue]

    def attach_timer(self, node: Any, period_s: float | None = None, callback_group: Any = None) -> Any:
        """Create the persistent steady-clock timer that enforces the deadlines (never cancelled); its
        period defaults to a quarter of ``wait_s``, between 10 and 50 ms. None when ``wait_s`` is 0."""
        if self.wait_s <= 0.0:
            return None
        from rclpy.clock import Clock, ClockType

        period = period_s if period_s is not None else min(0.05, max(self.wait_s / 4.0, 0.01))
        return node.create_timer(period, self.poll, callback_group=callback_group,
                                 clock=Clock(clock_type=ClockType.STEADY_TIME))

    def add(self, message: M) -> str:
        """Release ``message`` now, queue it or drop it; returns ``"released"``, ``"waiting"`` or
        ``"dropped"`` (what became of it during this call)."""
        with self._lock:
            stamp = int(self._stamp_ns(message))
            frames = tuple((str(target), str(source)) for target, source in self._transforms(message))
            entry = _Waiting(stamp, next(self._sequence), message, frames, self._clock() + self.wait_s)
            behind = bool(self._queue) and stamp > self._queue[0].stamp_ns
            lag = self._lag_ns(entry)
            if not behind and lag is not None and lag <= 0:
                self._resolve(entry, "no_transform", "", waited=False)  # ready, unless no longer covered
            elif behind or self._worth_waiting(lag):
                bisect.insort(self._queue, entry)
                if len(self._queue) > self.max_pending:
                    self._resolve(self._queue.pop(0), "overflow", "the queue of messages waiting for "
                                                                  "transforms is full")
                self.poll()
            else:
                self._resolve(entry, "no_transform", "", waited=False)
            self._report()
            return entry.outcome or "waiting"

    def poll(self) -> None:
        """Release the waiting messages whose transforms arrived, in stamp order; resolve the timed-out
        ones (and, to keep stamp order, the older ones before them) with what the history has."""
        with self._lock:
            queue = self._queue
            while queue:
                lag = self._lag_ns(queue[0])
                if lag is not None and lag <= 0:
                    self._resolve(queue.pop(0), "no_transform", "its stamp is no longer in the history")
                    continue
                now = self._clock()
                expired = [i for i, entry in enumerate(queue) if entry.deadline_s <= now]
                if not expired:
                    break
                resolved, queue[:] = queue[:expired[-1] + 1], queue[expired[-1] + 1:]
                for entry in resolved:
                    self._resolve(entry, "timeout", f"waited {self.wait_s:.2f} s for its transforms")
            self._report()

    def clear(self) -> None:
        """Forget the waiting messages (not counted as drops)."""
        with self._lock:
            self._queue.clear()
            self._report()

    # -- internals ----------------------------------------------------------------------------------
    def _on_transform(self) -> None:
        if self._queue:
            self.poll()

    def _worth_waiting(self, lag: int | None) -> bool:
        if self.wait_s <= 0.0:
            return False
        if lag is None:
            return self.wait_for_unknown
        return lag > 0 and (self.max_lead_ns is None or lag <= self.max_lead_ns)

    def _lag_ns(self, entry: _Waiting[M]) -> int | None:
        frames = {frame for pair in entry.frames for frame in pair}
        return self.history.lag_ns(entry.stamp_ns, *sorted(frames))

    def _resolvable(self, entry: _Waiting[M]) -> str:
        """'' when every lookup of ``entry`` succeeds now, else why not."""
        for target, source in entry.frames:
            try:
                self.history.lookup(target, source, entry.stamp_ns)
            except TransformLookupError as error:
                return f"{target} -> {source}: {error}"
        return ""

    def _release(self, entry: _Waiting[M], waited: bool) -> None:
        entry.outcome = "released"
        self.released += 1
        if waited:
            self.waited += 1
            if self._health is not None:
                self._health.count(f"{self.name}_waited")
        self._on_release(entry.message, waited)

    def _resolve(self, entry: _Waiting[M], reason: str, why: str, waited: bool = True) -> bool:
        """Release ``entry`` if its lookups succeed within the tolerance, else drop it; True if released."""
        problem = self._resolvable(entry)
        if not problem:
            self._release(entry, waited)
            return True
        entry.outcome = "dropped"
        self.dropped[reason] += 1
        text = f"no transform for the message at {entry.stamp_ns * 1e-9:.3f} s"
        text += f" ({why}): {problem}" if why else f": {problem}"
        if self._health is not None:
            self._health.count(f"{self.name}_dropped.{reason}")
        if self._on_drop is not None:
            self._on_drop(entry.message, reason, text)
        return False

    def _report(self) -> None:
        if self._health is not None:
            self._health.set(f"{self.name}_pending", len(self._queue))


__all__ = ["DROP_REASONS", "MessageFilter", "PoseHistory"]
