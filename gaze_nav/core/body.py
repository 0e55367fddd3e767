"""The robot's own body as boxes in ``base_footprint``, and the self-filter that removes it from clouds.

Pure numpy. A :class:`BodyModel` is a list of boxes (one or more per link: torso, legs, feet, arms),
each ``(cx, cy, cz, sx, sy, sz, yaw_deg)``: centre [m] and size [m] in ``base_footprint``, yaw about
the base's z axis [deg] — the flat form of the ``body_boxes`` parameter (7 numbers per box). The
occupancy node drops every cloud point inside a box grown by ``margin_m`` on every side before
integration (:meth:`BodyModel.inside`), so the robot's legs, feet and arms, seen with the neck pitched
down, never become obstacles under its own footprint; the mock renders the same boxes riding on the
base, so there is something to remove. The head is not modelled (the cameras are on it and do not see it).

Default (:data:`KOBIAN_BODY_BOXES`, KOBIAN is 1.4 m tall with a ~0.6 m square footprint; the neck
centre is 1.15 m high): a torso 0.25 × 0.36 × 0.5 m up to 1.1 m, two legs 0.12 × 0.12 × 0.55 m 0.1 m
either side, two feet 0.24 × 0.11 × 0.06 m reaching 0.17 m ahead, and two arms 0.09 × 0.09 × 0.6 m at
the shoulders' width (±0.24 m), all inside the footprint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["BODY_BOX_WIDTH", "KOBIAN_BODY_BOXES", "BodyModel"]

#: Numbers per box in the flat form: cx, cy, cz, sx, sy, sz [m], yaw [deg].
BODY_BOX_WIDTH = 7

#: The default body (see the module docstring), flat.
KOBIAN_BODY_BOXES: tuple[float, ...] = (
    0.0, 0.0, 0.85, 0.25, 0.36, 0.50, 0.0,  # torso
    0.0, 0.10, 0.325, 0.12, 0.12, 0.55, 0.0,  # left leg
    0.0, -0.10, 0.325, 0.12, 0.12, 0.55, 0.0,  # right leg
    0.05, 0.10, 0.03, 0.24, 0.11, 0.06, 0.0,  # left foot
    0.05, -0.10, 0.03, 0.24, 0.11, 0.06, 0.0,  # right foot
    0.0, 0.24, 0.75, 0.09, 0.09, 0.60, 0.0,  # left arm
    0.0, -0.24, 0.75, 0.09, 0.09, 0.60, 0.0,  # right arm
)


@dataclass(frozen=True)
class BodyModel:
    """Boxes ``(K, 7)`` (module docstring) in ``base_footprint``."""

    boxes: np.ndarray

    def __post_init__(self) -> None:
        boxes = np.asarray(self.boxes, dtype=float).reshape(-1, BODY_BOX_WIDTH)
        if not np.all(np.isfinite(boxes)) or np.any(boxes[:, 3:6] <= 0.0):
            raise ValueError("body boxes: finite numbers, positive sizes")
        object.__setattr__(self, "boxes", boxes)

    @classmethod
    def from_flat(cls, values: Sequence[float]) -> BodyModel:
        """From the flat ``body_boxes`` form; ``ValueError`` unless a multiple of 7 finite numbers."""
        values = [float(v) for v in values]
        if len(values) % BODY_BOX_WIDTH:
            raise ValueError(f"body_boxes: {len(values)} numbers, expected 7 per box (cx cy cz sx sy sz yaw_deg)")
        return cls(np.array(values).reshape(-1, BODY_BOX_WIDTH))

    def reach_m(self, margin_m: float = 0.0) -> float:
        """The largest horizontal distance [m] from the base's origin of a point inside a grown box."""
        half_x, half_y = self.boxes[:, 3] / 2 + margin_m, self.boxes[:, 4] / 2 + margin_m
        return float(np.max(np.hypot(self.boxes[:, 0], self.boxes[:, 1]) + np.hypot(half_x, half_y)))

    def inside(self, points_base: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        """(N,) True for points (N, 3) in ``base_footprint`` inside a box grown by ``margin_m`` [m].

        Only the points within :meth:`reach_m` of the base (horizontally) are tested box by box: a cloud's
        points are mostly metres away, so the per-box work is on a few of them.
        """
        points = np.asarray(points_base).reshape(-1, 3)
        mask = np.zeros(len(points), dtype=bool)
        reach = self.reach_m(margin_m)
        with np.errstate(over="ignore", invalid="ignore"):  # huge or NaN points: inf / NaN, not near, no warning
            near = np.flatnonzero(points[:, 0] * points[:, 0] + points[:, 1] * points[:, 1] <= reach * reach)
        if near.size:
            mask[near] = self._inside_boxes(points[near].astype(float), margin_m)
        return mask

    def _inside_boxes(self, points: np.ndarray, margin_m: float) -> np.ndarray:
        """:meth:`inside` for every point, box by box."""
        mask = np.zeros(len(points), dtype=bool)
        for cx, cy, cz, sx, sy, sz, yaw_deg in self.boxes:
            c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
            dx, dy, dz = points[:, 0] - cx, points[:, 1] - cy, points[:, 2] - cz
            local_x, local_y = c * dx + s * dy, -s * dx + c * dy
            mask |= ((np.abs(local_x) <= sx / 2 + margin_m) & (np.abs(local_y) <= sy / 2 + margin_m)
                     & (np.abs(dz) <= sz / 2 + margin_m))
        return mask

    def world_boxes(self, t_odom_base: np.ndarray) -> list[tuple[tuple[float, float, float], tuple[float, float, float],
                                                                   float]]:
        """The boxes placed by the base pose (4×4, planar): ``[(centre (3,), size (3,), yaw [rad]), ...]`` in odom."""
        yaw0 = math.atan2(t_odom_base[1, 0], t_odom_base[0, 0])
        out = []
        for cx, cy, cz, sx, sy, sz, yaw_deg in self.boxes:
            centre = t_odom_base @ np.array([cx, cy, cz, 1.0])
            out.append(((float(centre[0]), float(centre[1]), float(centre[2])), (float(sx), float(sy), float(sz)),
                        yaw0 + math.radians(yaw_deg)))
        return out

    def remove_from(self, points_sensor: np.ndarray, t_base_sensor: np.ndarray,
                    margin_m: float) -> tuple[np.ndarray, int]:
        """The points (N, 3) of a cloud in its sensor frame without those inside the body (grown by
        ``margin_m`` [m]); ``t_base_sensor`` (4×4): the sensor in ``base_footprint``. Non-finite rows are
        kept (the integration ignores them). Returns ``(kept points, removed count)``."""
        points = np.asarray(points_sensor).reshape(-1, 3)
        if not np.issubdtype(points.dtype, np.floating):
            points = points.astype(float)
        rotation = t_base_sensor[:3, :3].astype(points.dtype)
        with np.errstate(over="ignore", invalid="ignore"):  # non-finite rows stay non-finite, no warning
            in_base = points @ rotation.T + t_base_sensor[:3, 3].astype(points.dtype)
        inside = self.inside(in_base, margin_m)
        removed = int(inside.sum())
        return (points[~inside] if removed else points), removed

