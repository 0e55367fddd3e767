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

A cloud often arrives before the transforms of its own stamp (the bridge, the stereo node and this node
run concurrently): a cloud stamped after the newest sample of one of its poses' transforms (by at most
``transform_wait_s``) waits, in a queue of at most ``max_pending_clouds`` clouds, until those transforms
arrive (re-checked on every new transform and on a short wall-clock timer), and is then integrated, in
stamp order, with its interpolated pose. When the wait times out or the queue overflows, the cloud takes
the nearest pose within ``transform_tolerance_s`` if there is one, else it is dropped (``no_pose``).

A cloud that cannot be read, has no frame, or whose poses cannot be looked up within
``transform_tolerance_s`` is dropped: the map is untouched, a throttled warning names the problem and
``/diagnostics`` counts it (``clouds_dropped``, ``rejected.<reason>``; ``clouds_waited`` counts the clouds
integrated after waiting, ``clouds_pending`` the queue). The sensor model (``p_occupied``, ``p_free``,
``logodds_limit``, ``max_range_m``) can change at run time (from the next integrated cloud on, the map
kept); the grid geometry, frames and waiting are read-only.
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile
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
                     "logodds_limit", "max_range_m", "min_points_occupied")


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
    ParamSpec("max_range_m", 3.5, "Rays longer than this are cut here and only clear [m]. Block matching "
              "reads far points too close (the floor at 4.3-4.6 m comes out at 4.0-4.2 m, inside the grid's "
              "first layer): beyond 3.5 m they would be phantom obstacles.", minimum=0.1, maximum=100.0),
    ParamSpec("min_points_occupied", 3, "A cell is measured occupied only when at least this many of a "
              "scan's points fall in it, else it only ends their rays (measured free). 1 = the paper's max "
              "rule; stereo needs a few: block matching puts some far floor points 5-15 cm up.",
              minimum=1, maximum=1000),
    ParamSpec("transform_tolerance_s", 0.05, "How far [s] outside the transform history a cloud's stamp "
              "may lie and still take the nearest pose; further, the cloud is dropped.", minimum=0.0,
              maximum=10.0, read_only=True),
    ParamSpec("transform_wait_s", 0.2, "A cloud stamped up to this much [s] after the newest transform "
              "sample of its pose waits up to this long (wall clock) for that transform; 0 = never wait.",
              minimum=0.0, maximum=5.0, read_only=True),
    ParamSpec("max_pending_clouds", 5, "At most this many clouds wait for their transforms; one more "
              "pushes the oldest out.", minimum=1, maximum=100, read_only=True),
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


#: ``/stereo/points``: best effort like the sensor streams, but deep enough that a short scheduling
#: hiccup (a long integration, a burst of transforms) does not lose clouds.
CLOUD_QOS = QoSProfile(history=SENSOR_QOS.history, depth=10, reliability=SENSOR_QOS.reliability,
                       durability=SENSOR_QOS.durability)


class PoseHistory(TransformHistory):
    """A :class:`TransformHistory` that tells how far a stamp lies ahead of the transforms received so far
    (:meth:`lag_ns`) and calls ``on_add`` after every added transform."""

    def __init__(self, window_s: float = 10.0, tolerance_s: float = 0.05) -> None:
        super().__init__(window_s=window_s, tolerance_s=tolerance_s)
        self.on_add: Callable[[], None] | None = None
        self._parent: dict[str, str] = {}
        self._static: set[str] = set()

    def add(self, parent: str, child: str, stamp_ns: int, transform: np.ndarray,
            static: bool = False) -> None:
        """:meth:`TransformHistory.add`, then ``on_add()``."""
        super().add(parent, child, stamp_ns, transform, static=static)
        self._parent[child] = parent
        if static:
            self._static.add(child)
        else:
            self._static.discard(child)
        if self.on_add is not None:
            self.on_add()

    def clear(self) -> None:
        """Forget everything."""
        super().clear()
        self._parent.clear()
        self._static.clear()

    def lag_ns(self, stamp_ns: int, *frames: str) -> int | None:
        """``stamp_ns`` minus the newest sample of the least recent (non-static) edge between each of
        ``frames`` and the root of its tree: > 0 when a transform at the stamp has yet to arrive for one of
        them. None when a frame is unknown or an edge has no sample."""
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
class _Cloud:
    """A read cloud: its points (N, 3) in ``frame`` at ``stamp_ns``; ``deadline_s`` (monotonic) if waiting."""

    stamp_ns: int
    frame: str = field(compare=False)
    points: np.ndarray = field(compare=False, repr=False)
    stamp: Any = field(compare=False, repr=False)
    deadline_s: float = field(default=0.0, compare=False)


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
        for key in ("clouds_integrated", "clouds_dropped", "clouds_waited"):
            self.health.count(key, 0)
        self.health.set("clouds_pending", 0)
        self.history = PoseHistory(tolerance_s=self.params["transform_tolerance_s"])
        self.history.on_add = self._on_transform_added
        self._pending: list[_Cloud] = []  # clouds waiting for their transforms, in stamp order
        group = MutuallyExclusiveCallbackGroup()  # transforms, clouds and the wait timer never concurrently
        self.listener = TransformListener(self, self.history, TRANSFORM_TOPICS, health=self.health,
                                          callback_group=group)
        wait_s = float(self.params["transform_wait_s"])
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # a wall-clock wait, whatever the ROS time
        self._wait_timer = self.create_timer(min(0.05, max(wait_s, 0.01) / 4.0), self._on_wait_timer,
                                             callback_group=group, clock=steady, autostart=False)

        self.grid_pub = self.create_publisher(OccupancyGrid, "/occupancy/grid", LATCHED_QOS)
        self.entropy_pub = self.create_publisher(OccupancyGrid, "/occupancy/entropy", LATCHED_QOS)
        self.voxels_pub = self.create_publisher(PointCloud2, "/occupancy/voxels", LATCHED_QOS)
        self.transform_pub = self.create_publisher(TransformStamped, "/occupancy_node/transforms",
                                                   LATCHED_QOS)
        self.create_subscription(PointCloud2, "/stereo/points", self.on_cloud, CLOUD_QOS,
                                 callback_group=group)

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
        """Integrate one cloud and publish the views, or queue it until its transforms arrive (module
        docstring). Returns what was integrated now (None if dropped or waiting)."""
        try:
            cloud = self._read(msg)
        except CloudRejectedError as rejected:
            self._drop(rejected)
            return None
        behind = bool(self._pending) and cloud.stamp_ns > self._pending[0].stamp_ns
        if not behind and not self._should_wait(cloud):
            return self._resolve(cloud)
        cloud.deadline_s = time.monotonic() + float(self.params["transform_wait_s"])
        bisect.insort(self._pending, cloud)
        if len(self._pending) > int(self.params["max_pending_clouds"]):
            self._resolve(self._pending.pop(0), why="the queue of clouds waiting for transforms is full")
        self._drain()
        return None

    def _read(self, msg: PointCloud2) -> _Cloud:
        """The cloud's points (N, 3) in its frame and its stamp; raises CloudRejectedError."""
        frame = msg.header.frame_id
        if not frame:
            raise CloudRejectedError("cloud has an empty header.frame_id", "frame_id")
        try:
            points = read_xyz(msg, skip_nans=False)  # the core ignores NaN/inf rows
        except ValueError as error:
            raise CloudRejectedError(f"malformed cloud: {error}", "malformed_cloud") from error
        return _Cloud(stamp_to_ns(msg.header.stamp), frame, points, msg.header.stamp)

    def _lag_ns(self, cloud: _Cloud) -> int | None:
        """How far the cloud's stamp lies after the newest transform sample its poses need (None: unknown)."""
        return self.history.lag_ns(cloud.stamp_ns, self.params["odom_frame"], cloud.frame,
                                   self.params["head_frame"])

    def _should_wait(self, cloud: _Cloud) -> bool:
        """Its transforms have yet to arrive, and the stamp is near enough ahead of them to wait for them."""
        lag = self._lag_ns(cloud)
        return lag is not None and 0 < lag <= float(self.params["transform_wait_s"]) * 1e9

    def _on_transform_added(self) -> None:
        if self._pending:
            self._drain()

    def _on_wait_timer(self) -> None:
        self._drain()

    def _drain(self) -> None:
        """Integrate the waiting clouds whose transforms arrived, in stamp order; resolve the timed-out ones
        (and, to keep stamp order, the older ones before them) with what the history has."""
        pending = self._pending
        while pending:
            lag = self._lag_ns(pending[0])
            if lag is not None and lag <= 0:
                self._resolve(pending.pop(0), waited=True)
                continue
            now = time.monotonic()
            expired = [i for i, cloud in enumerate(pending) if cloud.deadline_s <= now]
            if not expired:
                break
            for cloud in pending[:expired[-1] + 1]:
                self._resolve(cloud, why=f"waited {float(self.params['transform_wait_s']):.2f} s for its "
                                         "transforms")
            del pending[:expired[-1] + 1]
        self.health.set("clouds_pending", len(pending))
        if pending and self._wait_timer.is_canceled():
            self._wait_timer.reset()
        elif not pending and not self._wait_timer.is_canceled():
            self._wait_timer.cancel()

    def _resolve(self, cloud: _Cloud, waited: bool = False, why: str = "") -> ScanResult | None:
        """Integrate ``cloud`` with its poses from the history, or drop it; returns what was integrated."""
        try:
            t_odom_sensor, t_odom_head = self._poses(cloud, why)
            return self._integrate(cloud, t_odom_sensor, t_odom_head, waited)
        except CloudRejectedError as rejected:
            self._drop(rejected)
            return None

    def _drop(self, rejected: CloudRejectedError) -> None:
        self.health.count("clouds_dropped")
        self.health.reject(rejected.reason, str(rejected))

    def _poses(self, cloud: _Cloud, why: str = "") -> tuple[np.ndarray, np.ndarray]:
        """The sensor and head poses in odom at the cloud's stamp; raises CloudRejectedError (no_pose)."""
        odom = self.params["odom_frame"]
        try:
            t_odom_sensor = self.history.lookup(odom, cloud.frame, cloud.stamp_ns)
            t_odom_head = self.history.lookup(odom, self.params["head_frame"], cloud.stamp_ns)
        except TransformLookupError as error:
            after = f" ({why})" if why else ""
            message = f"no pose for the cloud at {cloud.stamp_ns * 1e-9:.3f} s{after}: {error}"
            raise CloudRejectedError(message, "no_pose") from error
        return t_odom_sensor, t_odom_head

    def _integrate(self, cloud: _Cloud, t_odom_sensor: np.ndarray, t_odom_head: np.ndarray,
                   waited: bool) -> ScanResult:
        """Integrate the cloud (sensor-model changes first) and publish the views."""
        start = time.perf_counter()
        pending_config, self._pending_config = self._pending_config, None
        if pending_config is not None:
            self.grid.set_sensor_model(pending_config)
        try:
            result = self.grid.integrate(cloud.points, t_odom_sensor, grid_pose_from_head(t_odom_head))
        except ValueError as error:
            raise CloudRejectedError(f"cloud not integrated: {error}", "bad_input") from error
        self.health.timing("integrate", time.perf_counter() - start)
        self.publish_views(cloud.stamp)
        self.health.count("clouds_integrated")
        if waited:
            self.health.count("clouds_waited")
        self.health.set("points_last", result.points_used)
        self.health.set("rays_last", result.rays)
        self.health.set("occupied_cells_last", result.occupied_cells)
        self.health.set("free_cells_last", result.free_cells)
        self.health.timing("update", time.perf_counter() - start)
        return result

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


__all__ = ["CLOUD_QOS", "PARAMETERS", "OccupancyNode", "PoseHistory", "config_from_params", "main"]
