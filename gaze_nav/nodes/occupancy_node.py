"""occupancy_node: ``/stereo/points`` → the paper's egocentric probabilistic 3D occupancy grid, once per
iteration.

Subscribes ``/stereo/points`` (sensor-data QoS; x, y, z in the cloud's ``header.frame_id``, the ray
origin) and the robot's transforms on ``/kobian_bridge/transforms``. Every cloud is integrated as it
arrives, with its sensor pose ``odom → header.frame_id`` and head pose ``odom → head_frame`` (which gives
the gaze_grid frame) at its stamp, into :class:`gaze_nav.core.occupancy.EgocentricOccupancyGrid` (the
paper's five steps, eq. 1, 2; the memory under motion: that module's docstring).
The robot's own body is removed from every cloud first (``self_filter``: :mod:`gaze_nav.ros.self_filter`).

**The iteration clock.** The map owns the graph's clock of *iterations* (the paper's cycle: map, plan,
gaze), in message time: the integrated clouds' stamps, so live runs, bag replays and lockstep runs count
alike (:class:`gaze_nav.core.occupancy.IterationClock`, period ``iteration_period_s`` = ``P``):

- the first integrated cloud closes iteration 1 at once; the next boundary is its stamp + ``P``;
- the cloud whose stamp reaches the next boundary (within 1 ms, so that 30 frames of a ns-rounded
  30 Hz period close a 1 s iteration on the 30th frame, not the 31st) is integrated and closes the
  iteration; the boundaries stay on one lattice (previous boundary + ``P``), so stamp jitter does not
  accumulate; after a gap longer than ``P`` the next boundary is the first one after the stamp;
- a stamp more than ``P`` before the newest one (a looping bag, a clock reset) restarts the clock;
- ``P = 0``: every integrated cloud closes an iteration.

When an iteration closes, the views are published, all stamped with the closing cloud's stamp (so the
image stamp of the last pair of an iteration is the map's stamp; reliable, transient local, depth 1),
the transform first:

- ``/occupancy_node/transforms`` (``geometry_msgs/TransformStamped``): odom → gaze_grid;
- ``/occupancy/grid`` (``nav_msgs/OccupancyGrid`` in ``gaze_grid``): ``round(100 max_z P)``; -1 where no
  cell of the column has ever been observed. Cell (ix, iy) centred at ``((ix - (N_x-1)/2) res,
  (iy - (N_y-1)/2) res)``, so the origin is at ``(-N_x/2 res, -N_y/2 res)``;
- ``/occupancy/entropy`` (``nav_msgs/OccupancyGrid``): ``round(100 H / N_z)``, ``H = sum_z h`` in bits
  (eq. 4, 5), so 100 = a column of maximal uncertainty (never observed);
- ``/occupancy/voxels`` (``sensor_msgs/PointCloud2`` in ``gaze_grid``): one point per cell at its centre,
  float32 fields x, y, z, probability, entropy (bits), point index ``(iy N_x + ix) N_z + iz``.

A cloud that arrives before the transforms of its own stamp (the nodes run concurrently) waits for them
in a :class:`~gaze_nav.ros.message_filter.MessageFilter` (if stamped at most ``transform_wait_s`` ahead of
them; at most ``transform_wait_s`` of wall time, at most ``max_pending_clouds`` clouds) and is integrated,
in stamp order, when they arrive; after the wait, or pushed out of the full queue, it takes the nearest
pose within ``transform_tolerance_s``, else it is dropped (``no_pose``).

A dropped cloud (unreadable, no frame, no pose) leaves the map and the clock untouched; a throttled
warning names the problem and ``/diagnostics`` counts it (``clouds_dropped``, ``rejected.<reason>``,
the filter's ``clouds_dropped.<why>``, ``clouds_waited``, ``clouds_pending``; ``iterations`` counts the
published maps). The sensor model (``p_occupied``, ``p_free``, ``logodds_limit``, ``max_range_m``) can
change at run time (from the next cloud on, the map kept); the rest is read-only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2

from gaze_nav.conversions.pointcloud import read_xyz
from gaze_nav.conversions.time import stamp_to_ns
from gaze_nav.core.occupancy import (
    EgocentricOccupancyGrid,
    GridViews,
    IterationClock,
    OccupancyConfig,
    grid_pose_from_head,
)
from gaze_nav.ros.diagnostics import Health
from gaze_nav.ros.map_messages import MapMessages
from gaze_nav.ros.message_filter import MessageFilter, PoseHistory
from gaze_nav.ros.occupancy_parameters import CONFIG_PARAMETERS, PARAMETERS, check_all, config_from_params
from gaze_nav.ros.params import declare_parameters
from gaze_nav.ros.qos import CLOUD_QOS, LATCHED_QOS
from gaze_nav.ros.runner import run_node
from gaze_nav.ros.self_filter import SelfFilter
from gaze_nav.ros.transform_listener import TransformListener
from gaze_nav.transform_history import TransformLookupError

NODE_NAME = "occupancy_node"
#: The topics the robot's transforms arrive on.
TRANSFORM_TOPICS = ("/kobian_bridge/transforms",)


@dataclass(frozen=True, eq=False)
class _Cloud:
    """A read cloud: its points (N, 3) in ``frame`` at ``stamp_ns`` (``stamp``: the message's)."""

    stamp_ns: int
    frame: str
    points: np.ndarray
    stamp: Any


class OccupancyNode(Node):
    """Point clouds in; once per iteration the egocentric occupancy grid, its entropy and voxels out
    (module docstring).

    Args:
        node_name: the node name.
        diagnostics_period_s: ``/diagnostics`` report period [s].
        **kwargs: forwarded to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(self, node_name: str = NODE_NAME, diagnostics_period_s: float = 1.0, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params = declare_parameters(self, PARAMETERS, check_all=check_all)
        self.grid = EgocentricOccupancyGrid(config_from_params(self.params))
        self.clock = IterationClock(round(float(self.params["iteration_period_s"]) * 1e9))
        self._pending_config: OccupancyConfig | None = None
        self.params.on_change(self._on_params_changed)
        self.health = Health(self, "occupancy", period_s=diagnostics_period_s)
        for key in ("clouds_integrated", "clouds_dropped", "iterations"):
            self.health.count(key, 0)
        self.history = PoseHistory(tolerance_s=self.params["transform_tolerance_s"])
        self.self_filter = SelfFilter.from_params(self.params, self.health)  # the robot's own body out
        odom, head = self.params["odom_frame"], self.params["head_frame"]
        self.clouds: MessageFilter[_Cloud] = MessageFilter(
            self.history, lambda cloud: ((odom, cloud.frame), (odom, head)), lambda cloud: cloud.stamp_ns,
            self._on_released, on_drop=self._on_no_pose, wait_s=float(self.params["transform_wait_s"]),
            max_pending=int(self.params["max_pending_clouds"]), health=self.health, name="clouds")
        group = MutuallyExclusiveCallbackGroup()  # transforms, clouds and the wait timer never concurrently
        self.listener = TransformListener(self, self.history, TRANSFORM_TOPICS, health=self.health,
                                          callback_group=group)
        self.clouds.attach_timer(self, callback_group=group)

        self.grid_pub = self.create_publisher(OccupancyGrid, "/occupancy/grid", LATCHED_QOS)
        self.entropy_pub = self.create_publisher(OccupancyGrid, "/occupancy/entropy", LATCHED_QOS)
        self.voxels_pub = self.create_publisher(PointCloud2, "/occupancy/voxels", LATCHED_QOS)
        self.transform_pub = self.create_publisher(TransformStamped, "/occupancy_node/transforms",
                                                   LATCHED_QOS)
        self.create_subscription(PointCloud2, "/stereo/points", self.on_cloud, CLOUD_QOS,
                                 callback_group=group)

        self.messages = MapMessages(self.grid, self.params["grid_frame"], self.params["odom_frame"])
        cfg, res = self.grid.config, self.grid.config.resolution_xy_m
        self.get_logger().info(
            f"occupancy_node: {' x '.join(map(str, cfg.size_cells))} cells of {res} x {res} x {cfg.resolution_z_m} m, "
            f"grid from {cfg.z_min_m} m, head frame {self.params['head_frame']}, an iteration every "
            f"{float(self.params['iteration_period_s']):g} s of camera time")

    def _on_params_changed(self, changed: dict[str, Any]) -> None:
        """Accepted sensor-model changes: applied from the next cloud on, the map kept."""
        self._pending_config = config_from_params(self.params)  # the store already holds the change
        self.get_logger().info(f"occupancy parameters changed: {changed}")

    # ------------------------------------------------------------------ input
    def on_cloud(self, msg: PointCloud2) -> None:
        """Read one cloud for the transform filter: integrated now, when its transforms arrive, or dropped."""
        started = time.perf_counter()
        if not msg.header.frame_id:
            self._drop("frame_id", "cloud has an empty header.frame_id")
            return
        try:
            points = read_xyz(msg, skip_nans=False)  # the core ignores NaN/inf rows
        except ValueError as error:
            self._drop("malformed_cloud", f"malformed cloud: {error}")
            return
        self.clouds.add(_Cloud(stamp_to_ns(msg.header.stamp), msg.header.frame_id, points, msg.header.stamp))
        self.health.timing("cloud_callback", time.perf_counter() - started)

    def _on_released(self, cloud: _Cloud, _waited: bool) -> None:
        """A cloud whose poses can be looked up at its stamp (the filter checked): integrate it."""
        odom = self.params["odom_frame"]
        try:
            t_odom_sensor = self.history.lookup(odom, cloud.frame, cloud.stamp_ns)
            t_odom_head = self.history.lookup(odom, self.params["head_frame"], cloud.stamp_ns)
        except TransformLookupError as error:
            self._on_no_pose(cloud, "", str(error))
            return
        self._integrate(self.self_filter.apply(cloud, t_odom_sensor, self.history), t_odom_sensor, t_odom_head)

    def _on_no_pose(self, cloud: _Cloud, _reason: str, text: str) -> None:
        self._drop("no_pose", f"no pose for the cloud at {cloud.stamp_ns * 1e-9:.3f} s: {text}")

    def _drop(self, reason: str, text: str) -> None:
        """A cloud not integrated: counted, logged (throttled); the map and the clock are untouched."""
        self.health.count("clouds_dropped")
        self.health.reject(reason, text)

    def _integrate(self, cloud: _Cloud, t_odom_sensor: np.ndarray, t_odom_head: np.ndarray) -> None:
        """Integrate the cloud (sensor-model changes first); publish the views if it closes an iteration."""
        start = time.perf_counter()
        pending_config, self._pending_config = self._pending_config, None
        if pending_config is not None:
            self.grid.set_sensor_model(pending_config)
        try:
            result = self.grid.integrate(cloud.points, t_odom_sensor, grid_pose_from_head(t_odom_head))
        except ValueError as error:
            self._drop("bad_input", f"cloud not integrated: {error}")
            return
        self.health.timing("integrate", time.perf_counter() - start)
        if self.clock.tick(cloud.stamp_ns):
            published = time.perf_counter()
            self.publish_views(cloud.stamp)
            self.health.count("iterations")
            self.health.set("clock_restarts", self.clock.restarts)
            self.health.timing("publish", time.perf_counter() - published)
        self.health.count("clouds_integrated")
        for key, value in (("points_last", result.points_used), ("rays_last", result.rays),
                           ("occupied_cells_last", result.occupied_cells), ("free_cells_last", result.free_cells)):
            self.health.set(key, value)
        self.health.timing("cloud", time.perf_counter() - start)

    # ------------------------------------------------------------------ output
    def publish_views(self, stamp: Any) -> GridViews:
        """Publish odom → gaze_grid, then the grid, entropy and voxels, all stamped ``stamp``.

        The transform goes first (as the bridge's transforms precede its images), so that a consumer
        of the grid or voxels normally has the grid's pose when the map arrives; the grid is sent
        before the rest of the views (entropy) and the entropy and voxel messages are even computed,
        so the planner starts at once.
        """
        transform, grid = self.messages.make_map(self.grid.top_view(), stamp)
        self.transform_pub.publish(transform)
        self.grid_pub.publish(grid)
        views = self.grid.views()
        entropy, voxels = self.messages.make_details(views, stamp)
        self.entropy_pub.publish(entropy)
        self.voxels_pub.publish(voxels)
        return views


def main(args: list[str] | None = None) -> int:
    """``ros2 run gaze_nav occupancy_node``."""
    return run_node(OccupancyNode, args)


__all__ = ["CLOUD_QOS", "CONFIG_PARAMETERS", "PARAMETERS", "OccupancyNode", "PoseHistory", "config_from_params", "main"]
