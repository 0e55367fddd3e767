"""The planner's probabilistic costmap: top-view occupancy probabilities dilated by the footprint.

Paper, "Trajectory planning": the grid is kept probabilistic (cells are never classified into free
and occupied); "the grid can be dilated by taking for each grid cell the maximum of occupancy
probability in the robot's area around that cell", so that the robot is a point (one cell).

- Input values follow ``nav_msgs/OccupancyGrid``: 0..100 = probability in percent, -1 = never
  observed. Never-observed cells count as the prior ``unknown_p`` (paper: 0.5).
- Footprint: a square of side ``footprint_m`` centred on the cell's centre; the cells it overlaps are
  the offsets ``-r..r`` in x and y with ``r = ceil(footprint_m / (2 resolution_m) + 1/2) - 1`` (for
  0.60 m on 0.15 m cells: r = 2, a 5 x 5 window, since the outer cells are half covered).
- Outside the grid nothing is known, so cells there count as ``unknown_p`` too.

Pure numpy/scipy, arrays indexed ``[iy, ix]`` (x along the width), no ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

__all__ = ["Costmap", "build_costmap", "dilate", "footprint_radius_cells", "values_to_probability"]

#: Prior occupancy probability of a never-observed cell (paper: p(O) = 0.5).
UNKNOWN_P = 0.5


def values_to_probability(values: np.ndarray, unknown_p: float = UNKNOWN_P) -> np.ndarray:
    """OccupancyGrid values (int, 0..100 percent, -1 unknown) → probabilities in [0, 1] (float64).

    Raises:
        ValueError: if a value lies outside -1..100 (naming the first offending value).
    """
    values = np.asarray(values)
    bad = (values < -1) | (values > 100)
    if np.any(bad):
        first = int(values[bad].flat[0])
        raise ValueError(f"occupancy values must be -1 (unknown) or 0..100, got {first}")
    p = values.astype(np.float64) / 100.0
    p[values < 0] = unknown_p
    return p


def footprint_radius_cells(footprint_m: float, resolution_m: float) -> int:
    """Half-width ``r`` [cells] of the window of cells a ``footprint_m`` square centred on a cell overlaps.

    A cell at offset ``o`` spans ``[(o - 1/2) res, (o + 1/2) res]``; it overlaps the open square
    ``(-f/2, f/2)`` iff ``(o - 1/2) res < f/2``.
    """
    if not (math.isfinite(footprint_m) and footprint_m > 0.0):
        raise ValueError(f"footprint_m must be finite and > 0, got {footprint_m}")
    if not (math.isfinite(resolution_m) and resolution_m > 0.0):
        raise ValueError(f"resolution_m must be finite and > 0, got {resolution_m}")
    return max(0, int(math.ceil(footprint_m / (2.0 * resolution_m) + 0.5 - 1e-9)) - 1)


def dilate(probability: np.ndarray, radius_cells: int, outside_p: float = UNKNOWN_P) -> np.ndarray:
    """Max of ``probability`` over the ``(2r+1)^2`` window around each cell (outside = ``outside_p``)."""
    if radius_cells <= 0:
        return np.array(probability, dtype=np.float64, copy=True)
    size = 2 * radius_cells + 1
    return ndimage.maximum_filter(
        np.asarray(probability, dtype=np.float64), size=size, mode="constant", cval=outside_p
    )


@dataclass(frozen=True)
class Costmap:
    """A dilated probability map ready for planning.

    Attributes:
        probability: (height, width) float64, dilated occupancy probability per cell, indexed
            ``[iy, ix]``; cell ``(ix, iy)`` covers ``[ix, ix+1) x [iy, iy+1)`` cells (times
            ``resolution_m``) of the grid's corner frame (origin at cell (0, 0)'s corner).
        resolution_m: cell side [m].
        footprint_radius_cells: the dilation half-width used.
    """

    probability: np.ndarray
    resolution_m: float
    footprint_radius_cells: int

    @property
    def width(self) -> int:
        """Number of cells along x."""
        return int(self.probability.shape[1])

    @property
    def height(self) -> int:
        """Number of cells along y."""
        return int(self.probability.shape[0])


def build_costmap(
    values: np.ndarray, resolution_m: float, footprint_m: float, unknown_p: float = UNKNOWN_P
) -> Costmap:
    """OccupancyGrid values (height, width) → :class:`Costmap` (unknown → prior, then dilation).

    Raises:
        ValueError: for a non-2-D or empty array, values outside -1..100, or a bad size/resolution.
    """
    values = np.asarray(values)
    if values.ndim != 2 or values.size == 0:
        raise ValueError(f"occupancy values must be a non-empty 2-D array, got shape {values.shape}")
    radius = footprint_radius_cells(footprint_m, resolution_m)
    p = values_to_probability(values, unknown_p)
    dilated = dilate(p, radius, outside_p=unknown_p)
    dilated.setflags(write=False)
    return Costmap(probability=dilated, resolution_m=float(resolution_m), footprint_radius_cells=radius)
