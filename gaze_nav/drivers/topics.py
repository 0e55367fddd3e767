"""The real-robot driver of ``kobian_bridge``: KOBIAN over ROS topics.

- Neck: sends ``trajectory_msgs/JointTrajectory`` on ``TopicsDriverTopics.neck_command_topic``: the
  bridge's planned trajectories (:func:`neck_trajectory_msg`: multi-point, positions + velocities,
  within the speed and acceleration limits, stamped with their start), or for
  :meth:`TopicsDriver.set_neck_target` one point at the speed limit (:func:`neck_trajectory`).
- State: reads ``sensor_msgs/JointState`` (the neck joints, picked by name) and ``nav_msgs/Odometry``
  (the base pose in odom, kept planar: x, y, yaw) from the robot.
- Walking: hands the timed path to the robot's walking controller as ``nav_msgs/Path`` in odom (pose i
  stamped with its planned time) on ``TopicsDriverTopics.walk_path_topic``.
- Time is the robot's: the newest stamp of its joint-state/odometry messages. The cameras come from
  the robot's own camera driver, so :meth:`TopicsDriver.render` returns None.
- Camera pose at the image stamp: the driver subscribes the robot's stereo set
  (``{TopicsDriverTopics.stereo_prefix}/{left,right}/{image_rect,camera_info}``), pairs the four by
  exact stamp (:class:`~gaze_nav.stereo_pairer.StereoPairer`) and, once joint states and odometry up
  to the image stamp have arrived (they may come later than the images), interpolates both to the
  stamp (:class:`~gaze_nav.core.stamped_samples.StampedSamples`) and builds the camera poses from the
  interpolated neck angles and base pose. The set then goes to the handler the bridge registered
  (:meth:`TopicsDriver.set_stereo_handler`), which publishes the transforms of that stamp and then
  relays the four messages. The image↔joint (and image↔odometry) stamp gap, the larger distance from
  the image stamp to the two bracketing samples, is reported (``image_joint_gap_ms``,
  ``image_odom_gap_ms``); a set whose gap exceeds ``DriverSettings.stamp_tolerance_s``, or whose
  joint states or odometry never arrive (more than ``MAX_PENDING_SETS`` sets waiting, or a stamp
  older than the kept samples), is refused through ``reject`` (``image_joint_gap``,
  ``image_odom_gap``, ``image_state_missing``): its image is not relayed, so not used.

Robot messages are read best effort (so both reliable and best-effort robot publishers match); bad
ones (NaN, missing neck joints) are rejected through the node's ``reject`` callback, the state kept.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from gaze_nav.conversions.time import ns_to_stamp, stamp_to_ns
from gaze_nav.core.kobian import camera_poses
from gaze_nav.core.neck_trajectory import NeckTrajectory
from gaze_nav.core.stamped_samples import StampedSamples
from gaze_nav.drivers.base import DriverSettings, RejectFn
from gaze_nav.geometry import matrix_to_quat, planar_transform, quat_to_matrix, rot_z, yaw_of
from gaze_nav.ros.qos import LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS
from gaze_nav.stereo_pairer import StereoPairer, StereoSet

__all__ = ["MAX_PENDING_SETS", "StereoHandler", "TopicsDriver", "create", "neck_trajectory", "neck_trajectory_msg"]

#: Complete stereo sets waiting for joint states / odometry up to their stamp at most; the oldest beyond
#: that is refused (``image_state_missing``).
MAX_PENDING_SETS = 10
#: How long [s] joint-state and odometry samples are kept for interpolation.
STATE_WINDOW_S = 2.0

#: ``handler(stamp_ns, T_odom_base, (T_base_left, T_base_right), stereo_set)``: a stereo set with the
#: poses interpolated to its stamp (4×4 each).
StereoHandler = Callable[[int, np.ndarray, tuple[np.ndarray, np.ndarray], StereoSet], None]


def neck_trajectory(
    joint_names: Sequence[str],
    current_rad: Sequence[float],
    target_rad: Sequence[float],
    max_speed_rad_s: float,
    stamp_ns: int = 0,
) -> JointTrajectory:
    """A one-point neck trajectory to ``target_rad``, timed so no joint exceeds ``max_speed_rad_s``.

    ``time_from_start`` = the largest joint distance / the speed limit. ``stamp_ns`` = 0 means
    "start now" (the trajectory-controller convention).
    """
    distance = max(abs(float(t) - float(c)) for t, c in zip(target_rad, current_rad, strict=True))
    duration_ns = int(math.ceil(1e9 * distance / max_speed_rad_s)) if max_speed_rad_s > 0 else 0
    msg = JointTrajectory()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.joint_names = list(joint_names)
    point = JointTrajectoryPoint()
    point.positions = [float(value) for value in target_rad]
    point.velocities = [0.0] * len(point.positions)
    point.time_from_start = Duration(sec=duration_ns // 1_000_000_000, nanosec=duration_ns % 1_000_000_000)
    msg.points = [point]
    return msg


def neck_trajectory_msg(joint_names: Sequence[str], trajectory: NeckTrajectory) -> JointTrajectory:
    """``trajectory`` as a ``trajectory_msgs/JointTrajectory``: ``header.stamp`` = its start, one point
    per knot with ``positions``, ``velocities`` and ``time_from_start`` (a controller's cubic
    interpolation between them is the planned motion, :mod:`gaze_nav.core.neck_trajectory`)."""
    msg = JointTrajectory()
    msg.header.stamp = ns_to_stamp(int(trajectory.start_ns))
    msg.joint_names = list(joint_names)
    for t_s, position, velocity in zip(trajectory.times_s, trajectory.positions, trajectory.velocities, strict=True):
        point = JointTrajectoryPoint()
        point.positions = [float(v) for v in position]
        point.velocities = [float(v) for v in velocity]
        t_ns = int(round(float(t_s) * 1e9))
        point.time_from_start = Duration(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)
        msg.points.append(point)
    return msg


class TopicsDriver:
    """:class:`~gaze_nav.drivers.base.KobianDriver` for a real KOBIAN reached over ROS topics."""

    simulated = False

    def __init__(self, node: Node, settings: DriverSettings, reject: RejectFn | None = None) -> None:
        """Create the publishers and subscriptions on ``node`` (the bridge)."""
        self._node = node
        self._settings = settings
        self._reject = reject or (lambda key, message: node.get_logger().warn(message))
        topics = settings.topics
        self._neck_pub = node.create_publisher(JointTrajectory, topics.neck_command_topic, RELIABLE_QOS)
        self._path_pub = node.create_publisher(Path, topics.walk_path_topic, LATCHED_QOS)
        self._subs = [
            node.create_subscription(JointState, topics.joint_states_topic, self._on_joint_state, SENSOR_QOS),
            node.create_subscription(Odometry, topics.odom_topic, self._on_odometry, SENSOR_QOS),
        ]
        prefix = topics.stereo_prefix.rstrip("/")
        for slot, msg_type, topic in (("left_image", Image, "left/image_rect"),
                                      ("right_image", Image, "right/image_rect"),
                                      ("left_info", CameraInfo, "left/camera_info"),
                                      ("right_info", CameraInfo, "right/camera_info")):
            self._subs.append(node.create_subscription(
                msg_type, f"{prefix}/{topic}", lambda msg, _slot=slot: self._on_stereo(_slot, msg), SENSOR_QOS))
        self._neck: tuple[float, float] | None = None
        self._base: np.ndarray | None = None
        self._stamp_ns = 0
        self._joints = StampedSamples(2, STATE_WINDOW_S, angular=(0, 1))
        self._odom = StampedSamples(3, STATE_WINDOW_S, angular=(2,))
        self._pairer = StereoPairer(queue_size=MAX_PENDING_SETS)
        self._pending: list[StereoSet] = []
        self._handler: StereoHandler | None = None
        self._gaps_ms: dict[str, float] = {}
        self._relayed = 0

    # -- robot → driver ------------------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        names = list(msg.name)
        missing = [name for name in self._settings.joint_names if name not in names]
        if missing:
            self._reject("joint_state_missing_joint", f"robot JointState lacks the neck joints {missing}")
            return
        try:
            angles = tuple(float(msg.position[names.index(name)]) for name in self._settings.joint_names)
        except IndexError:
            self._reject("joint_state_malformed", "robot JointState has fewer positions than names")
            return
        if not all(math.isfinite(a) for a in angles):
            self._reject("joint_state_nan", f"robot JointState neck positions are not finite: {angles}")
            return
        self._neck = (angles[0], angles[1])
        stamp_ns = stamp_to_ns(msg.header.stamp)
        self._stamp_ns = max(self._stamp_ns, stamp_ns)
        if stamp_ns > 0:
            self._joints.add(stamp_ns, angles)
            self._resolve()

    def _on_odometry(self, msg: Odometry) -> None:
        p = msg.pose.pose.position
        q = msg.pose.pose.orientation
        values = (p.x, p.y, q.x, q.y, q.z, q.w)
        if (
            not all(math.isfinite(v) for v in values)
            or (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w) < 1e-12
        ):
            self._reject("odometry_invalid", "robot Odometry pose is not finite or has a zero quaternion")
            return
        yaw = yaw_of(quat_to_matrix(q.x, q.y, q.z, q.w))
        self._base = planar_transform(p.x, p.y, yaw)
        stamp_ns = stamp_to_ns(msg.header.stamp)
        self._stamp_ns = max(self._stamp_ns, stamp_ns)
        if stamp_ns > 0:
            self._odom.add(stamp_ns, (p.x, p.y, yaw))
            self._resolve()

    def _on_stereo(self, slot: str, msg: Any) -> None:
        complete = self._pairer.add(slot, stamp_to_ns(msg.header.stamp), msg)
        if complete is not None:
            self._pending.append(complete)
            self._pending.sort(key=lambda item: item.stamp_ns)
            self._resolve()

    def _resolve(self) -> None:
        """Hand over (or refuse) the waiting stereo sets whose joint states and odometry have arrived."""
        tolerance_ns = int(self._settings.stamp_tolerance_s * 1e9)
        while self._pending:
            stereo = self._pending[0]
            stamp_ns = stereo.stamp_ns
            joints, odom = self._joints.at(stamp_ns), self._odom.at(stamp_ns)
            if joints is None or odom is None:
                waiting = all(
                    samples.newest_ns is None or samples.newest_ns < stamp_ns
                    for samples, value in ((self._joints, joints), (self._odom, odom)) if value is None
                )
                if waiting and len(self._pending) <= MAX_PENDING_SETS:
                    return  # the state up to the image stamp may still come
                self._pending.pop(0)
                self._reject("image_state_missing",
                             f"stereo set at {stamp_ns * 1e-9:.3f} s: no joint states / odometry around its "
                             "stamp: image not used")
                continue
            self._pending.pop(0)
            self._gaps_ms = {"image_joint_gap_ms": joints[1] * 1e-6, "image_odom_gap_ms": odom[1] * 1e-6}
            for key, what, (_, gap_ns) in (("image_joint_gap", "joint states", joints),
                                           ("image_odom_gap", "odometry", odom)):
                if gap_ns > tolerance_ns:
                    self._reject(key, f"stereo set at {stamp_ns * 1e-9:.3f} s: the {what} around it are "
                                      f"{gap_ns * 1e-6:.1f} ms away (> {tolerance_ns * 1e-6:.1f} ms): image not used")
                    break
            else:
                yaw, pitch = joints[0]
                x, y, base_yaw = odom[0]
                left, right = camera_poses(self._settings.geometry, float(yaw), float(pitch))
                self._relayed += 1
                if self._handler is not None:
                    self._handler(stamp_ns, planar_transform(float(x), float(y), float(base_yaw)), (left, right),
                                  stereo)

    def set_stereo_handler(self, handler: StereoHandler | None) -> None:
        """Where stereo sets go once their poses are known (the bridge: transforms, then the images)."""
        self._handler = handler

    # -- KobianDriver --------------------------------------------------------------------------------
    def ready(self) -> bool:
        """True once both a neck JointState and an Odometry have been received."""
        return self._neck is not None and self._base is not None

    def time_ns(self) -> int:
        """The newest robot message stamp [ns] (the node clock before any stamped message)."""
        return self._stamp_ns or self._node.get_clock().now().nanoseconds

    def set_neck_target(self, yaw_rad: float, pitch_rad: float) -> None:
        """Send the neck trajectory to the robot (reached at the neck speed limit)."""
        current = self._neck if self._neck is not None else (yaw_rad, pitch_rad)
        self._neck_pub.publish(
            neck_trajectory(
                self._settings.joint_names,
                current,
                (yaw_rad, pitch_rad),
                self._settings.geometry.max_speed_rad_s,
            )
        )

    def send_neck_trajectory(self, trajectory: NeckTrajectory) -> None:
        """Send ``trajectory`` to the robot's neck controller (stamped with its start)."""
        self._neck_pub.publish(neck_trajectory_msg(self._settings.joint_names, trajectory))

    def neck_angles(self) -> tuple[float, float]:
        """The last neck angles the robot reported [rad] ((0, 0) before the first JointState)."""
        return self._neck if self._neck is not None else (0.0, 0.0)

    def T_odom_base(self) -> np.ndarray:  # noqa: N802 - transform naming convention
        """The last base pose the robot reported (identity before the first Odometry)."""
        return self._base.copy() if self._base is not None else np.eye(4)

    def camera_poses_base(self) -> tuple[np.ndarray, np.ndarray]:
        """The optical frames in ``base_footprint`` from the reported neck angles and the head geometry."""
        yaw, pitch = self.neck_angles()
        return camera_poses(self._settings.geometry, yaw, pitch)

    def follow_path(self, times_s: np.ndarray, poses: np.ndarray, start_time_ns: int) -> None:
        """Publish the timed path to the robot's walking controller (``nav_msgs/Path`` in odom)."""
        msg = Path()
        msg.header.frame_id = "odom"
        msg.header.stamp = ns_to_stamp(int(start_time_ns))
        for t_s, (x, y, yaw) in zip(np.asarray(times_s, float), np.asarray(poses, float), strict=True):
            pose = PoseStamped()
            pose.header.frame_id = "odom"
            pose.header.stamp = ns_to_stamp(int(start_time_ns) + int(round(t_s * 1e9)))
            pose.pose.position.x, pose.pose.position.y = float(x), float(y)
            qx, qy, qz, qw = matrix_to_quat(rot_z(float(yaw)))
            pose.pose.orientation.x, pose.pose.orientation.y = float(qx), float(qy)
            pose.pose.orientation.z, pose.pose.orientation.w = float(qz), float(qw)
            msg.poses.append(pose)
        self._path_pub.publish(msg)

    def step(self, dt_s: float) -> None:
        """No-op: a real robot's time runs by itself."""

    def camera_models(self) -> None:
        """None: the robot's own camera driver publishes images and camera infos."""
        return None

    def render(self) -> None:
        """None: the robot's own camera driver publishes images."""
        return None

    def diagnostics(self) -> dict[str, Any]:
        """Whether the robot's state has been received, and its newest stamp [s]."""
        return {"robot_state_received": self.ready(), "robot_stamp_s": self._stamp_ns * 1e-9,
                "stereo_sets_relayed": self._relayed, "stereo_sets_waiting": len(self._pending),
                **{key: round(value, 3) for key, value in self._gaps_ms.items()}}

    def close(self) -> None:
        """Destroy the driver's publishers and subscriptions."""
        for sub in self._subs:
            self._node.destroy_subscription(sub)
        self._node.destroy_publisher(self._neck_pub)
        self._node.destroy_publisher(self._path_pub)
        self._subs = []


def create(node: Node, settings: DriverSettings, reject: RejectFn | None = None) -> TopicsDriver:
    """Factory registered as ``topics`` in :data:`gaze_nav.drivers.base.DRIVERS`."""
    if node is None:
        raise ValueError("the topics driver needs the bridge node to create its topics")
    return TopicsDriver(node, settings, reject)
