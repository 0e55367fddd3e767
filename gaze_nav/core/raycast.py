"""Vectorised ray casting on a unit-cell lattice (numpy only).

All coordinates here are *lattice* coordinates: a point ``q`` lies in the cell ``floor(q)``, cells are
unit cubes, and a box of ``dims`` cells spans ``[0, dims[a])`` on each axis ``a``. Callers scale metric
coordinates per axis (``(x - origin) / resolution``), which keeps anisotropic cells exact. Arrays of
points are *coordinate-major*, shaped (3, M) (one contiguous row per axis), which keeps numpy fast.

:func:`traverse_flat` is an exact 3D DDA (Amanatides & Woo) done for many rays at once: instead of
stepping ray by ray, it enumerates every lattice plane each segment crosses; the cell entered at a
crossing is known on the crossing axis and found by ``floor`` on the two others. The start cell plus the
cells entered at all crossings are exactly the cells the segment passes through; they are returned as
flat indices into the caller's array.
"""

from __future__ import annotations

import numpy as np


def traverse_flat(
    start: np.ndarray, ends: np.ndarray, low: np.ndarray, strides: np.ndarray
) -> np.ndarray:
    """All cells crossed by the segments ``start -> ends[:, i]`` (start and end cells included), as flat
    indices ``sum_a (cell_a - low[a]) * strides[a]``.

    The caller's array must hold every crossed cell (e.g. the bounding box of ``start`` and ``ends``,
    whose low corner is ``low``). Per axis the rays are split by direction (no per-crossing sign), and
    the flat index is accumulated in float64 (exact for integers below 2^53). Exact up to floating point
    rounding at plane crossings.

    Args:
        start: (3,) common start of the segments, lattice coordinates.
        ends: (3, M) segment ends, lattice coordinates.
        low: (3,) int cell that has flat index 0.
        strides: (3,) int flat index strides of the x, y, z cell index.

    Returns:
        (K,) int64 flat indices, possibly repeated.
    """
    start = np.asarray(start, dtype=np.float64).reshape(3)
    ends = np.asarray(ends, dtype=np.float64).reshape(3, -1)
    low = np.asarray(low, dtype=np.int64).reshape(3)
    strides = np.asarray(strides, dtype=np.int64).reshape(3)
    start_cell = np.floor(start).astype(np.int64)
    pieces = [np.array([int(((start_cell - low) * strides).sum())], dtype=np.int64)]
    if ends.shape[1] == 0:
        return pieces[0]
    delta = ends - start[:, None]
    steps = np.floor(ends).astype(np.int64) - start_cell[:, None]  # signed planes crossed per axis
    with np.errstate(divide="ignore"):
        inverse = 1.0 / delta  # never infinite where a plane is crossed
    for axis in range(3):
        forward, backward = np.flatnonzero(steps[axis] > 0), np.flatnonzero(steps[axis] < 0)
        rays = np.concatenate([forward, backward])
        if len(rays) == 0:
            continue
        counts = np.abs(steps[axis, rays])
        total = int(counts.sum())
        forward_total = int(counts[: len(forward)].sum())
        # One entry per crossing m = 1..counts[ray]; step = m * sign is the entered cell's index relative
        # to the start cell, and the crossed plane is the entered cell's near face (step + (sign < 0)).
        first = np.cumsum(counts) - counts
        step = np.arange(1, total + 1) - np.repeat(first, counts)
        step[forward_total:] *= -1
        others = [other for other in range(3) if other != axis]
        flat = (step * int(strides[axis])).astype(np.float64)
        # the start cell's index on this axis; the others' low corners (their cells are added below)
        offset = (start_cell[axis] - low[axis]) * strides[axis] - sum(low[o] * strides[o] for o in others)
        flat += float(offset)
        step[forward_total:] += 1
        t = (step + (start_cell[axis] - start[axis])) * np.repeat(inverse[axis, rays], counts)
        for other in others:
            coordinate = t * np.repeat(delta[other, rays], counts)
            coordinate += start[other]
            np.floor(coordinate, out=coordinate)
            coordinate *= float(strides[other])
            flat += coordinate
        pieces.append(flat.astype(np.int64))
    return np.concatenate(pieces)
