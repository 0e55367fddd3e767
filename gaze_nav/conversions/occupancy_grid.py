"""numpy <-> ``nav_msgs/OccupancyGrid`` (row-major ``values[iy, ix]``, x along the width).

Values are percent occupancy 0..100 and -1 for never observed, as the message defines.
"""

from __future__ import annotations

import array
import math
from dataclasses import dataclass, field

import numpy as np
from nav_msgs.msg import MapMetaData, OccupancyGrid
from std_msgs.msg import Header

from gaze_nav.conversions.transforms import matrix_to_pose, pose_to_matrix


@dataclass(frozen=True, eq=False)
class GridInfo:
    """Geometry of a 2D grid: ``resolution_m`` per cell, ``width`` x ``height`` cells, ``origin`` the
    pose (4x4) of cell (0, 0)'s outer corner in frame ``frame_id``."""

    resolution_m: float
    width: int
    height: int
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))
    frame_id: str = ""

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres (x, y) [m] of every cell in the grid frame, each shaped (height, width)."""
        ix, iy = np.meshgrid(np.arange(self.width), np.arange(self.height))
        local = np.stack([(ix + 0.5) * self.resolution_m, (iy + 0.5) * self.resolution_m], axis=-1)
        xy = local @ self.origin[:2, :2].T + self.origin[:2, 3]
        return xy[..., 0], xy[..., 1]


#: No grid of a robot's surroundings reaches this far [m]; beyond it cell-index arithmetic overflows
#: (an origin at 1e308 m made a consumer's floor(x / resolution) raise), so such grids are rejected.
MAX_COORDINATE_M = 1e9


def grid_to_array(msg: OccupancyGrid) -> tuple[np.ndarray, GridInfo]:
    """``(values int8 (height, width), GridInfo)`` of a grid.

    Raises ``ValueError`` for a non-positive or non-finite resolution, a size that does not match the
    data, a non-finite origin, or a grid reaching beyond ``MAX_COORDINATE_M``.
    """
    info = msg.info
    if not math.isfinite(info.resolution) or info.resolution <= 0.0:
        raise ValueError(f"OccupancyGrid resolution {info.resolution} must be finite and > 0")
    if max(info.width, info.height) * info.resolution > MAX_COORDINATE_M:
        raise ValueError(f"OccupancyGrid of {info.width}x{info.height} cells of {info.resolution} m "
                         f"spans more than {MAX_COORDINATE_M:g} m")
    if info.width == 0 or info.height == 0:
        raise ValueError(f"OccupancyGrid is empty ({info.width}x{info.height})")
    if len(msg.data) != info.width * info.height:
        raise ValueError(
            f"OccupancyGrid data has {len(msg.data)} cells, expected width x height = "
            f"{info.width} x {info.height} = {info.width * info.height}"
        )
    origin = pose_to_matrix(info.origin)
    if not np.all(np.abs(origin[:3, 3]) <= MAX_COORDINATE_M):
        raise ValueError(f"OccupancyGrid origin {tuple(origin[:3, 3])} lies beyond {MAX_COORDINATE_M:g} m")
    data = msg.data
    if isinstance(data, array.array):
        values = np.frombuffer(data, dtype=np.int8).copy()
    else:
        values = np.asarray(data, dtype=np.int8)
    values = values.reshape(info.height, info.width)
    return values, GridInfo(float(info.resolution), int(info.width), int(info.height), origin,
                            msg.header.frame_id)


def array_to_grid(values: np.ndarray, info: GridInfo, header: Header) -> OccupancyGrid:
    """An OccupancyGrid from int8 values (height, width) and the grid geometry."""
    values = np.asarray(values)
    if values.shape != (info.height, info.width):
        raise ValueError(f"values of shape {values.shape} do not match {info.height}x{info.width}")
    msg = OccupancyGrid()
    msg.header = header
    msg.info = MapMetaData(
        map_load_time=header.stamp,
        resolution=float(info.resolution_m),
        width=int(info.width),
        height=int(info.height),
        origin=matrix_to_pose(info.origin),
    )
    msg.data = array.array("b", np.ascontiguousarray(values, dtype=np.int8).tobytes())
    return msg


def probability_to_percent(probability: np.ndarray, observed: np.ndarray | None = None) -> np.ndarray:
    """int8 percent ``round(100 p)``, and -1 where ``observed`` is False."""
    percent = np.rint(np.clip(probability, 0.0, 1.0) * 100.0).astype(np.int8)
    if observed is not None:
        percent[~np.asarray(observed, dtype=bool)] = -1
    return percent


def percent_to_probability(values: np.ndarray) -> np.ndarray:
    """float probabilities from percent values; -1 (and anything outside 0..100) becomes NaN."""
    values = np.asarray(values)
    probability = values.astype(float) / 100.0
    probability[(values < 0) | (values > 100)] = np.nan
    return probability
