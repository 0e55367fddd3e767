"""occupancy_node: ``/stereo/points`` → the paper's egocentric probabilistic 3D occupancy grid.

Subscribes ``/stereo/points`` (sensor-data QoS; x, y, z in the cloud's ``header.frame_id``, the ray
origin) and the robot's transforms on ``/kobian_bridge/transforms``, kept in a
:class:`~gaze_nav.transform_history.TransformHistory`. For each cloud it looks up, at the cloud's stamp,
the sensor pose ``odom → header.frame_id`` and the head pose ``odom → head_frame`` (which gives the
gaze_grid frame), and integrates the cloud into :class:`gaze_nav.core.occupancy.EgocentricOccupancyGrid`
(the paper's five steps, eq. 1, 2; how the memory is kept under motion is in that module's docstring).

After each integrated cloud it publishes, stamped with the cloud's stamp (reliable, transient local,
depth 1):

- ``/occupancy/grid`` (``nav_msgs/OccupancyGrid`` in ``gaze_grid``): ``round(100 max_z P)``; -1 where no
  cell of the column has ever been observed. Cell (ix, iy) centred at ``((ix - (N_x-1)/2) res,
  (iy - (N_y-1)/2) res)``, so the origin is at ``(-N_x/2 res, -N_y/2 res)``.
- ``/occupancy/entropy`` (``nav_msgs/OccupancyGrid``): ``round(100 H / N_z)``, ``H = sum_z h`` in bits
  (eq. 4, 5), so 100 = a column of maximal uncertainty (never observed).
- ``/occupancy/voxels`` (``sensor_msgs/PointCloud2`` in ``gaze_grid``): one point per cell at its centre,
  float32 fields x, y, z, probability, entropy (bits), point index ``(iy N_x + ix) N_z + iz``.
- ``/occupancy_node/transforms`` (``geometry_msgs/TransformStamped``): odom → gaze_grid.

A cloud that cannot be read, has no frame, or whose poses cannot be looked up within
``transform_tolerance_s`` is dropped: the map is untouched, a throttled warning names the problem and
``/diagnostics`` counts it (``clouds_dropped``, ``rejected.<reason>``). The sensor model
(``p_occupied``, ``p_free``, ``logodds_limit``, ``max_range_m``) can change at run time (from the next
cloud on, the map kept); the grid geometry and frames are read-only.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from gaze_nav.conversions.occupancy_grid import GridInfo, array_to_grid, probability_to_percent
from gaze_nav.conversions.pointcloud import make_cloud, read_xyz
from gaze_nav.conversions.time import stamp_to_ns
from gaze_nav.conversions.transforms import matrix_to_transform
from gaze_nav.core.occupancy import (
    EgocentricOccupancyGrid,
    GridViews,
    OccupancyConfig,
    ScanResult,
    grid_pose_from_head,
)
from gaze_nav.geometry import make_transform
from gaze_nav.ros.diagnostics import Health
from gaze_nav.ros.params import ParamSpec, check_frame_name, declare_parameters
from gaze_nav.ros.qos import LATCHED_QOS, SENSOR_QOS
from gaze_nav.ros.runner import run_node
from gaze_nav.ros.transform_listener import TransformListener
from gaze_nav.transform_history import TransformHistory, TransformLookupError

NODE_NAME = "occupancy_node"
#: The topics the robot's transforms arrive on.
TRANSFORM_TOPICS = ("/kobian_bridge/transforms",)
#: Parameters that are fields of :class:`OccupancyConfig` (the others are frames and the tolerance).
CONFIG_PARAMETERS = ("size_cells", "resolution_xy_m", "resolution_z_m", "z_min_m", "p_occupied", "p_free",
                     "logodds_limit", "max_range_m")


def _check_size(value: Any) -> str | None:
    if len(value) != 3:
        return f"size_cells must be [N_x, N_y, N_z], got {value}"
    return None


PARAMETERS = (
    ParamSpec("size_cells", [61, 61, 5], "Grid size [N_x, N_y, N_z] in cells (paper: 61 x 61 x 5).",
              minimum=1, maximum=1001, read_only=True, validate=_check_size),
    ParamSpec("resolution_xy_m", 0.15, "Cell size in x and y [m] (paper: 0.15).", minimum=0.01, maximum=5.0,
              read_only=True),
    ParamSpec("resolution_z_m", 0.30, "Cell height [m] (paper: 0.30).", minimum=0.01, maximum=5.0,
              read_only=True),
    ParamSpec("z_min_m", 0.05, "Grid bottom above the floor [m]: floor points below it only clear.",
              minimum=-2.0, maximum=2.0, read_only=True),
    ParamSpec("p_occupied", 0.7, "Inverse sensor model p(O|z) of the cell a point falls in (paper: 0.7).",
              minimum=0.501, maximum=0.999),
    ParamSpec("p_free", 0.4, "Inverse sensor model p(O|z) of the cells a ray crosses (paper: 0.4).",
              minimum=0.001, maximum=0.499),
    ParamSpec("logodds_limit", 10.0, "Log-odds clamp L_max: L stays in [-L_max, L_max] (paper: 10).",
              minimum=0.1, maximum=100.0),
    ParamSpec("max_range_m", 4.5, "Rays longer than this are cut here and only clear [m].", minimum=0.1,
              maximum=100.0),
    ParamSpec("transform_tolerance_s", 0.05, "How far [s] outside the transform history a cloud's stamp "
              "may lie and still take the nearest pose; further, the cloud is dropped.", minimum=0.0,
              maximum=10.0, read_only=True),
    ParamSpec("odom_frame", "odom", "World frame (REP-105).", read_only=True, validate=check_frame_name),
    ParamSpec("head_frame", "camera_left_optical_frame", "Head (optical) frame: the gaze_grid is its "
              "origin projected on the floor with the yaw of its viewing axis.", read_only=True,
              validate=check_frame_name),
    ParamSpec("grid_frame", "gaze_grid", "Name of the egocentric grid frame.", read_only=True,
              validate=check_frame_name),
)


def config_from_params(values: Any) -> OccupancyConfig:
    """The core configuration of a parameter mapping (raises ValueError for an impossible one)."""
    changes = {name: values[name] for name in CONFIG_PARAMETERS}
    changes["size_cells"] = tuple(int(n) for n in changes["size_cells"])
    return OccupancyConfig(**changes)


def _check_all(values: dict[str, Any]) -> str | None:
    frames = [values[name] for name in ("odom_frame", "head_frame", "grid_frame")]
    if len(set(frames)) != len(frames):
        return f"odom_frame, head_frame and grid_frame must be three different frames, got {frames}"
    try:
        config_from_params(values)
    except (ValueError, TypeError) as error:
        return str(error)
    return None


class CloudRejectedError(Exception):
    """A cloud that is not integrated; ``reason`` is its diagnostics key."""

    def __init__(self, message: str, reason: str) -> None:
        super().__init__(message)
        self.reason = reason


class OccupancyNode(Node):
    """Point clouds in, the egocentric occupancy grid, its entropy and voxels out (module docstring).

    Args:
        node_name: the node name.
        diagnostics_period_s: ``/diagnostics`` report period [s].
        **kwargs: forwarded to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(self, node_name: str = NODE_NAME, diagnostics_period_s: float = 1.0, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params = declare_parameters(self, PARAMETERS, check_all=_check_all)
        self.grid = EgocentricOccupancyGrid(config_from_params(self.params))
        self._pending_config: OccupancyConfig | None = None
        self.params.on_change(self._on_params_changed)
        self.health = Health(self, "occupancy", period_s=diagnostics_period_s)
        for key in ("clouds_integrated", "clouds_dropped"):
            self.health.count(key, 0)
        self.history = TransformHistory(tolerance_s=self.params["transform_tolerance_s"])
        group = MutuallyExclusiveCallbackGroup()  # transforms and clouds in order, never concurrently
        self.listener = TransformListener(self, self.history, TRANSFORM_TOPICS, health=self.health,
                                          callback_group=group)

        self.grid_pub = self.create_publisher(OccupancyGrid, "/occupancy/grid", LATCHED_QOS)
        self.entropy_pub = self.create_publisher(OccupancyGrid, "/occupancy/entropy", LATCHED_QOS)
        self.voxels_pub = self.create_publisher(PointCloud2, "/occupancy/voxels", LATCHED_QOS)
        self.transform_pub = self.create_publisher(TransformStamped, "/occupancy_node/transforms", LATCHED_QOS)
        self.create_subscription(PointCloud2, "/stereo/points", self.on_cloud, SENSOR_QOS, callback_group=group)

        cfg = self.grid.config
        nx, ny, nz = cfg.size_cells
        res = cfg.resolution_xy_m
        self._grid_info = GridInfo(res, nx, ny, make_transform(None, (-nx / 2.0 * res, -ny / 2.0 * res, 0.0)),
                                   self.params["grid_frame"])
        centres = self.grid.cell_centres().reshape(-1, 3).astype(np.float32)
        self._voxel_xyz = {"x": centres[:, 0].copy(), "y": centres[:, 1].copy(), "z": centres[:, 2].copy()}
        self.get_logger().info(
            f"occupancy_node: {nx} x {ny} x {nz} cells of {res} x {res} x {cfg.resolution_z_m} m, "
            f"grid from {cfg.z_min_m} m, head frame {self.params['head_frame']}")

    def _on_params_changed(self, changed: dict[str, Any]) -> None:
        """Accepted sensor-model changes: applied from the next cloud on, the map kept."""
        self._pending_config = config_from_params(self.params)  # the store already holds the change
        self.get_logger().info(f"occupancy parameters changed: {changed}")

    # ------------------------------------------------------------------ input
    def on_cloud(self, msg: PointCloud2) -> ScanResult | None:
        """Integrate one cloud and publish the views; returns what was integrated (None if dropped)."""
        start = time.perf_counter()
        pending, self._pending_config = self._pending_config, None
        if pending is not None:
            self.grid.set_sensor_model(pending)
        try:
            points, t_odom_sensor, t_odom_head = self._prepare(msg)
            integrate_start = time.perf_counter()
            try:
                result = self.grid.integrate(points, t_odom_sensor, grid_pose_from_head(t_odom_head))
            except ValueError as error:
                raise CloudRejectedError(f"cloud not integrated: {error}", "bad_input") from error
        except CloudRejectedError as rejected:
            self.health.count("clouds_dropped")
            self.health.reject(rejected.reason, str(rejected))
            return None
        self.health.timing("integrate", time.perf_counter() - integrate_start)
        self.publish_views(msg.header.stamp)
        self.health.count("clouds_integrated")
        self.health.set("points_last", result.points_used)
        self.health.set("rays_last", result.rays)
        self.health.set("occupied_cells_last", result.occupied_cells)
        self.health.set("free_cells_last", result.free_cells)
        self.health.timing("update", time.perf_counter() - start)
        return result

    def _prepare(self, msg: PointCloud2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points (N, 3) in the sensor frame and the sensor and head poses in odom at the cloud's stamp."""
        frame = msg.header.frame_id
        if not frame:
            raise CloudRejectedError("cloud has an empty header.frame_id", "frame_id")
        try:
            points = read_xyz(msg, skip_nans=False)  # the core ignores NaN/inf rows
        except ValueError as error:
            raise CloudRejectedError(f"malformed cloud: {error}", "malformed_cloud") from error
        stamp_ns = stamp_to_ns(msg.header.stamp)
        odom = self.params["odom_frame"]
        try:
            t_odom_sensor = self.history.lookup(odom, frame, stamp_ns)
            t_odom_head = self.history.lookup(odom, self.params["head_frame"], stamp_ns)
        except TransformLookupError as error:
            raise CloudRejectedError(f"no pose for the cloud at {stamp_ns * 1e-9:.3f} s: {error}", "no_pose") from error
        return points, t_odom_sensor, t_odom_head

    # ------------------------------------------------------------------ output
    def publish_views(self, stamp: Any) -> GridViews:
        """Publish odom → gaze_grid, then the grid, entropy and voxels, all stamped ``stamp``.

        The transform goes first (as the bridge's transforms precede its images), so that a consumer
        of the grid or voxels normally has the grid's pose when the map arrives.
        """
        views = self.grid.views()
        nz = self.grid.config.size_cells[2]
        header = Header(stamp=stamp, frame_id=self.params["grid_frame"])
        self.transform_pub.publish(matrix_to_transform(views.pose.matrix(), self.params["odom_frame"],
                                                       self.params["grid_frame"], stamp))
        top = probability_to_percent(views.top_probability, views.column_observed)
        self.grid_pub.publish(array_to_grid(top, self._grid_info, header))
        entropy = probability_to_percent(views.column_entropy_bits / nz)
        self.entropy_pub.publish(array_to_grid(entropy, self._grid_info, header))
        self.voxels_pub.publish(make_cloud(header, {
            **self._voxel_xyz,
            "probability": views.probability.reshape(-1).astype(np.float32),
            "entropy": views.entropy_bits.reshape(-1).astype(np.float32),
        }))
        return views


def main(args: list[str] | None = None) -> int:
    """``ros2 run gaze_nav occupancy_node``."""
    return run_node(OccupancyNode, args)


__all__ = ["PARAMETERS", "OccupancyNode", "config_from_params", "main"]
