"""The occupancy map's views as the messages of the topic contract (``/occupancy/grid``,
``/occupancy/entropy``, ``/occupancy/voxels``, ``/occupancy_node/transforms``).

:class:`MapMessages` is built once per grid geometry (the grid's top-view metadata and the voxel
centres are fixed) and turns each :class:`~gaze_nav.core.occupancy.GridViews` into the four messages;
the occupancy node publishes them, and a tool that replays or re-integrates clouds can make the same
messages without the node.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from gaze_nav.conversions.occupancy_grid import GridInfo, array_to_grid, probability_to_percent
from gaze_nav.conversions.pointcloud import make_cloud
from gaze_nav.conversions.transforms import matrix_to_transform
from gaze_nav.core.occupancy import EgocentricOccupancyGrid, GridViews, TopView
from gaze_nav.geometry import make_transform


@dataclass(frozen=True, eq=False)
class MapViewMessages:
    """One iteration's map: odom → grid transform, top-view occupancy, column entropy, voxels."""

    transform: TransformStamped
    grid: OccupancyGrid
    entropy: OccupancyGrid
    voxels: PointCloud2


class MapMessages:
    """Messages of a grid's views (contract in the occupancy node's docstring).

    Args:
        grid: the occupancy grid (its geometry is read once).
        grid_frame: frame of the grid messages and voxels (``gaze_grid``).
        odom_frame: parent frame of the published grid pose.
    """

    def __init__(self, grid: EgocentricOccupancyGrid, grid_frame: str, odom_frame: str) -> None:
        cfg = grid.config
        nx, ny, self._nz = cfg.size_cells
        res = cfg.resolution_xy_m
        self.grid_frame, self.odom_frame = grid_frame, odom_frame
        #: Top-view metadata: cell (0, 0)'s outer corner at (-N_x/2 res, -N_y/2 res).
        self.info = GridInfo(res, nx, ny, make_transform(None, (-nx / 2.0 * res, -ny / 2.0 * res, 0.0)),
                             grid_frame)
        centres = grid.cell_centres().reshape(-1, 3).astype(np.float32)
        self._xyz = {"x": centres[:, 0].copy(), "y": centres[:, 1].copy(), "z": centres[:, 2].copy()}

    def make(self, views: GridViews, stamp: Any) -> MapViewMessages:
        """The four messages of ``views``, all stamped ``stamp`` (a ``builtin_interfaces/Time``)."""
        transform, grid = self.make_map(views, stamp)
        entropy, voxels = self.make_details(views, stamp)
        return MapViewMessages(transform, grid, entropy, voxels)

    def make_map(self, views: GridViews | TopView, stamp: Any) -> tuple[TransformStamped, OccupancyGrid]:
        """What the planner waits for: the odom → grid transform and the top-view occupancy grid (of the
        views, or of the top view alone: :meth:`EgocentricOccupancyGrid.top_view`)."""
        header = Header(stamp=stamp, frame_id=self.grid_frame)
        transform = matrix_to_transform(views.pose.matrix(), self.odom_frame, self.grid_frame, stamp)
        top = probability_to_percent(views.top_probability, views.column_observed)
        return transform, array_to_grid(top, self.info, header)

    def make_details(self, views: GridViews, stamp: Any) -> tuple[OccupancyGrid, PointCloud2]:
        """The column entropy grid and the voxel cloud (probability and entropy per cell)."""
        header = Header(stamp=stamp, frame_id=self.grid_frame)
        entropy = probability_to_percent(views.column_entropy_bits / self._nz)
        voxels = make_cloud(header, {
            **self._xyz,
            "probability": views.probability.reshape(-1).astype(np.float32),
            "entropy": views.entropy_bits.reshape(-1).astype(np.float32),
        })
        return array_to_grid(entropy, self.info, header), voxels


__all__ = ["MapMessages", "MapViewMessages"]
