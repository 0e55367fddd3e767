"""A time-indexed transform history: the project's stand-in for a tf2 buffer (pure numpy).

Each node publishes the transforms it owns as ``geometry_msgs/TransformStamped`` on its own topic;
consumers add them here and look poses up at a message's stamp. Per (parent, child) edge the history
keeps a bounded time window; a lookup interpolates between the two bracketing samples (linear in
translation, slerp in rotation) and chains edges through the frame tree.

A stamp within ``tolerance_s`` outside the stored interval is answered with the nearest sample
(a camera frame stamped a little after the last pose, say); further out is an ``ExtrapolationError``.
A clock jump backwards (a sample older than the newest by more than the window, as when a bag loops)
resets that edge's history instead of failing forever.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from gaze_nav.core.stamped_samples import insert_stamped
from gaze_nav.geometry import interpolate_transform, invert


class TransformLookupError(LookupError):
    """A transform could not be looked up."""


class UnknownFrameError(TransformLookupError):
    """A frame is not in the tree, or two frames are not connected."""


class ExtrapolationError(TransformLookupError):
    """The stamp lies outside an edge's stored interval (beyond the tolerance)."""


@dataclass
class _Edge:
    stamps: list[int] = field(default_factory=list)
    transforms: list[np.ndarray] = field(default_factory=list)
    static: bool = False


class TransformHistory:
    """Bounded per-edge transform histories with interpolated, chained lookups.

    Args:
        window_s: how much history [s] to keep per edge, measured back from its newest sample.
        tolerance_s: how far [s] outside an edge's interval a stamp may lie and still be answered
            with the nearest sample.
    """

    def __init__(self, window_s: float = 10.0, tolerance_s: float = 0.05) -> None:
        if window_s <= 0.0 or tolerance_s < 0.0:
            raise ValueError("window_s must be > 0 and tolerance_s >= 0")
        self.window_ns = int(window_s * 1e9)
        self.tolerance_ns = int(tolerance_s * 1e9)
        self._edges: dict[tuple[str, str], _Edge] = {}
        self._parent_of: dict[str, str] = {}
        self.resets = 0

    # -- filling ------------------------------------------------------------------------------
    def add(self, parent: str, child: str, stamp_ns: int, transform: np.ndarray, static: bool = False) -> None:
        """Add the pose of ``child`` in ``parent`` at ``stamp_ns``.

        Raises ``ValueError`` for empty or equal frame names, a non-finite transform, a child that
        already has another parent (a frame tree has one parent per frame), or an edge that would close
        a loop (``child`` is an ancestor of ``parent``), which would make every lookup through it fail.
        """
        if not parent or not child or parent == child:
            raise ValueError(f"invalid frame pair {parent!r} -> {child!r}")
        transform = np.asarray(transform, dtype=float)
        if transform.shape != (4, 4) or not np.all(np.isfinite(transform)):
            raise ValueError(f"transform {parent} -> {child} is not a finite 4x4 matrix")
        known_parent = self._parent_of.get(child)
        if known_parent is not None and known_parent != parent:
            raise ValueError(f"frame {child!r} already has parent {known_parent!r}, not {parent!r}")
        if known_parent is None:
            try:
                ancestors = self._chain_to_root(parent)
            except UnknownFrameError as error:  # a tree deeper than a lookup follows
                raise ValueError(str(error)) from None
            if child in ancestors:
                raise ValueError(f"{parent!r} -> {child!r} would close a loop in the frame tree: "
                                 f"{child!r} is an ancestor of {parent!r}")
        edge = self._edges.setdefault((parent, child), _Edge())
        self._parent_of[child] = parent
        edge.static = static
        if static:
            edge.stamps, edge.transforms = [stamp_ns], [transform]
            return
        if edge.stamps and stamp_ns < edge.stamps[-1] - self.window_ns:
            edge.stamps.clear()
            edge.transforms.clear()
            self.resets += 1
        insert_stamped(edge.stamps, edge.transforms, stamp_ns, transform, self.window_ns)

    def clear(self) -> None:
        """Forget everything."""
        self._edges.clear()
        self._parent_of.clear()

    # -- queries ------------------------------------------------------------------------------
    def frames(self) -> set[str]:
        """All frame names seen."""
        return set(self._parent_of) | set(self._parent_of.values())

    def latest_stamp_ns(self, parent: str, child: str) -> int | None:
        """Newest stamp of the edge ``parent -> child``, or None if unknown."""
        edge = self._edges.get((parent, child))
        return edge.stamps[-1] if edge and edge.stamps else None

    def can_transform(self, target: str, source: str, stamp_ns: int) -> bool:
        """True when :meth:`lookup` would succeed."""
        try:
            self.lookup(target, source, stamp_ns)
        except TransformLookupError:
            return False
        return True

    def lookup(self, target: str, source: str, stamp_ns: int) -> np.ndarray:
        """Pose of frame ``source`` in frame ``target`` at ``stamp_ns`` (maps source points to target).

        Raises ``UnknownFrameError`` for an unknown or unconnected frame, ``ExtrapolationError``
        for a stamp outside a needed edge's history.
        """
        if target == source:
            if target not in self.frames():
                raise UnknownFrameError(f"unknown frame {target!r}")
            return np.eye(4)
        for frame in (target, source):
            if frame not in self.frames():
                known = ", ".join(sorted(self.frames())) or "none"
                raise UnknownFrameError(f"unknown frame {frame!r} (known frames: {known})")
        source_chain = self._chain_to_root(source)
        target_chain = self._chain_to_root(target)
        target_set = set(target_chain)
        common = next((frame for frame in source_chain if frame in target_set), None)
        if common is None:
            raise UnknownFrameError(f"frames {target!r} and {source!r} are not connected")
        root_from_source = self._compose(source_chain[: source_chain.index(common) + 1], stamp_ns)
        root_from_target = self._compose(target_chain[: target_chain.index(common) + 1], stamp_ns)
        return invert(root_from_target) @ root_from_source

    # -- internals ----------------------------------------------------------------------------
    def _chain_to_root(self, frame: str) -> list[str]:
        chain = [frame]
        while chain[-1] in self._parent_of:
            chain.append(self._parent_of[chain[-1]])
            if len(chain) > 64:
                raise UnknownFrameError(f"frame tree loop at {frame!r}")
        return chain

    def _compose(self, chain: list[str], stamp_ns: int) -> np.ndarray:
        """Pose of ``chain[0]`` in ``chain[-1]`` along the parent links ``chain[i+1] -> chain[i]``."""
        result = np.eye(4)
        for child, parent in zip(chain, chain[1:]):
            result = self._edge_at(parent, child, stamp_ns) @ result
        return result

    def _edge_at(self, parent: str, child: str, stamp_ns: int) -> np.ndarray:
        edge = self._edges[(parent, child)]
        if edge.static:
            return edge.transforms[0]
        stamps = edge.stamps
        if not stamps:
            raise ExtrapolationError(f"no data for {parent} -> {child}")
        if stamp_ns <= stamps[0]:
            if stamps[0] - stamp_ns > self.tolerance_ns:
                raise ExtrapolationError(
                    f"{parent} -> {child}: stamp {stamp_ns * 1e-9:.3f} s is "
                    f"{(stamps[0] - stamp_ns) * 1e-9:.3f} s before the oldest sample"
                )
            return edge.transforms[0]
        if stamp_ns >= stamps[-1]:
            if stamp_ns - stamps[-1] > self.tolerance_ns:
                raise ExtrapolationError(
                    f"{parent} -> {child}: stamp {stamp_ns * 1e-9:.3f} s is "
                    f"{(stamp_ns - stamps[-1]) * 1e-9:.3f} s after the newest sample"
                )
            return edge.transforms[-1]
        index = bisect.bisect_right(stamps, stamp_ns)
        t0, t1 = stamps[index - 1], stamps[index]
        alpha = (stamp_ns - t0) / (t1 - t0)
        return interpolate_transform(edge.transforms[index - 1], edge.transforms[index], alpha)
