"""``kobian_bridge``: the robot side of the loop (neck gaze IK, joint states, odometry, transforms).

The node talks to a driver (:class:`~gaze_nav.drivers.base.KobianDriver`) chosen by the parameter
``driver`` (``mock``: the simulated KOBIAN in a scenario room, rendering the stereo cameras;
``topics``: a real robot over ROS topics), or passed in through the constructor.

Publishes (all stamped with the driver's time: the simulated camera time, or the robot's stamps):

- ``/joint_states`` (``sensor_msgs/JointState``: the neck joints ``joint_names``),
- ``/odom`` (``nav_msgs/Odometry``: odom → base_footprint, twist in the base frame),
- ``/kobian_bridge/transforms`` (``geometry_msgs/TransformStamped``: odom → base_footprint,
  base_footprint → left/right optical frames) whenever the pose changed, and before every image set,
- ``/kobian_bridge/neck_command`` (``trajectory_msgs/JointTrajectory``: what was sent to the neck),
- with the mock: ``/stereo/{left,right}/image_rect`` (mono8) and ``/stereo/{left,right}/camera_info``
  at ``camera_rate_hz``, the four with one stamp, after the transforms of that stamp, and
  ``/clock`` (``rosgraph_msgs/Clock``) with every new simulated time,
- with the topics driver: the same four topics, relayed unchanged from the robot's camera driver
  (``robot_stereo_prefix``) once the joint states and odometry around their stamp have arrived, after
  the transforms at that stamp (neck angles and base pose interpolated to it); a set whose state
  samples are more than ``stamp_tolerance_s`` away is refused (``rejected.image_joint_gap`` /
  ``image_odom_gap`` / ``image_state_missing``, a throttled warning) and not relayed, so not used;
  ``/diagnostics`` reports ``image_joint_gap_ms`` and ``image_odom_gap_ms`` of the last set,
- ``/diagnostics``.

Subscribes ``/gaze/target`` (``geometry_msgs/PointStamped`` in odom, base_footprint or a camera
frame): the neck yaw/pitch that put the point on the left camera's optical axis
(:func:`gaze_nav.core.kobian.gaze_angles`), clamped to the joint limits. The neck is driven by smooth
multi-point trajectories (:mod:`gaze_nav.core.neck_trajectory`: positions, velocities and
``time_from_start``, within the joint limits, ``neck_max_speed_dps`` and ``neck_max_accel_dps2``),
each starting from the previous one's position *and velocity* at its start, so the command stream has
no velocity jumps. The target is kept in odom and re-tracked as the base walks (neck only, as in the
paper): the trajectory moves with the target at its predicted rate (from the base's twist) and then
brakes to rest; a new short trajectory replaces it when the target drifts from that line, not a new
stop-and-go target per state tick (:class:`gaze_nav.core.neck_tracker.NeckTracker`: ``neck_commands``,
``neck_tracking_updates``, ``neck_resync`` in ``/diagnostics``). A
clamped target is normal operation (the goal or a window maximum at a bearing or a depression the neck
cannot reach: the neck looks as close to it as it can): it is counted (``gaze_clamped``) and logged at
info level, throttled.

Walking (``walk: true``): it also subscribes ``/planner/path`` and hands paths to the driver's walking
controller (:meth:`~gaze_nav.drivers.base.KobianDriver.follow_path`):

- only when the new plan differs materially from the path being walked: the two, both re-anchored at
  the robot now, deviate laterally by more than ``path_change_tolerance_m`` within the next
  ``path_compare_horizon_s`` (either stretch from the other's polyline), or their headings at equal
  times by more than ``PATH_HEADING_TOLERANCE_RAD``; otherwise the controller keeps what it has
  (``paths_unchanged``; ``path_deviation_m`` in ``/diagnostics``);
- re-anchored: the handed path starts at the robot's current pose (not at the older grid stamp's pose
  it was planned from) and joins the plan at the pose after the robot's projection on it
  (:func:`gaze_nav.core.walk_path.reanchor`);
- with true timing: re-timed from now (t = 0 = the driver's current time) with the plan's own segment
  durations (``paths_handed``);
- an empty path means **stop**: the controller is handed an empty path and the robot stands where it
  is (``paths_stop``) until a non-empty path comes.

Every accepted path counts as ``paths``; a path in another frame, or whose poses are not stamped in
order after a non-zero plan time, is rejected.

Time base:

- **Live** (the mock, ``lockstep: false``): the mock runs in real time on the system clock. At start
  the simulator's clock is set to the current system time; a wall timer ticks at ``camera_rate_hz``
  and each tick advances the simulation by the wall time elapsed since the previous one, then
  publishes ``/clock``, the state and a stereo set, all stamped with the system time of the tick.
  A tick that comes late (rendering, or the other nodes, took the CPU) is not made up for: the
  frames of the periods it missed are dropped and counted (``frames_skipped``), and simulated time
  still follows the wall clock; a system clock set back holds the simulation until it catches up
  (``clock_behind``). The node's own clock (``/diagnostics`` stamps; ``use_sim_time`` unset) is the
  same system clock, so every stamp of the graph is comparable with ``date``.
- **Lockstep** (``lockstep: true``): nothing is timer driven; the caller (the experiment runner) calls
  :meth:`KobianBridge.step` and simulated time, which starts at
  :data:`gaze_nav.sim.world.EPOCH_NS`, advances only then; ``/clock`` is published at every step and
  a frame is rendered once per ``1 / camera_rate_hz`` of simulated time.
- **Real robot** (``topics``): time is the robot's (its message stamps); the timer publishes the state
  whenever the robot's is newer (late ticks are counted as ``ticks_skipped``).
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped, TransformStamped
from nav_msgs.msg import Odometry, Path
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock as SystemClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory

from gaze_nav.conversions.camera_info import model_to_camera_info
from gaze_nav.conversions.image import array_to_image
from gaze_nav.conversions.time import ns_to_stamp, stamp_to_ns
from gaze_nav.conversions.transforms import matrix_to_pose, matrix_to_transform
from gaze_nav.core.kobian import HeadGeometry, clamp_angles, gaze_angles
from gaze_nav.core.neck_tracker import NeckTracker
from gaze_nav.core.walk_path import deviation, reanchor
from gaze_nav.drivers.base import DRIVERS, DriverSettings, KobianDriver, TopicsDriverTopics, make_driver
from gaze_nav.drivers.topics import neck_trajectory_msg
from gaze_nav.geometry import invert, quat_to_matrix, transform_points, yaw_of
from gaze_nav.ros.diagnostics import Health
from gaze_nav.ros.params import ParamSpec, check_limit_pair, check_name, declare_parameters
from gaze_nav.ros.qos import DEFAULT_QOS, LATCHED_QOS, RELIABLE_QOS, SENSOR_QOS, TRANSFORM_QOS
from gaze_nav.ros.runner import run_node
from gaze_nav.ros.self_filter import BODY_PARAMETERS
from gaze_nav.transform_history import TransformHistory, TransformLookupError

__all__ = ["BridgeConfig", "KobianBridge", "PARAMETERS", "main"]

#: A camera frame counts as due this fraction of a frame period early (steps that do not add up exactly
#: to the period still render on time; the lockstep experiment runner relies on it).
FRAME_EARLY_FRACTION = 0.1
#: A new path also differs materially when its heading over the compared stretch differs by more than
#: this [rad] at equal times (15°: the planner's heading step; a turn in place has no lateral deviation).
PATH_HEADING_TOLERANCE_RAD = math.radians(15.0)
#: At most one info line per this many seconds [s] about gaze targets clamped to the joint limits.
CLAMP_LOG_PERIOD_S = 10.0
#: The bridge's own output topics; the topics driver's robot topics must differ from them.
OUTPUT_TOPICS = ("/joint_states", "/odom", "/kobian_bridge/neck_command", "/kobian_bridge/transforms")

#: A walking path's poses lie within this distance [m] of the odom origin (a room, a building); farther is
#: a corrupt message, refused before any geometry runs on it.
MAX_PATH_COORDINATE_M = 1.0e4


def _joint_names_validator(value: Any) -> str | None:
    """Two distinct, non-empty joint names (yaw, pitch)."""
    names = list(value)
    if len(names) != 2 or not all(isinstance(n, str) and n.strip() for n in names) or names[0] == names[1]:
        return f"joint_names: expected two distinct non-empty names [yaw, pitch], got {names}"
    return None


def _scenario_validator(value: Any) -> str | None:
    """Empty (the installed paper.yaml) or the path of an existing file."""
    if value and not os.path.isfile(value):
        return f"scenario: no such file {value!r}"
    return None


_DEFAULT_GEOMETRY = HeadGeometry()
_DEFAULT_TOPICS = TopicsDriverTopics()

#: The node's parameters (name, default, description, range); the YAML block mirrors the defaults.
PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "driver",
        "mock",
        "Robot driver: mock (simulated KOBIAN, cameras, room) or topics (real robot).",
        choices=tuple(DRIVERS),
        read_only=True,
    ),
    ParamSpec(
        "scenario",
        "",
        "Scenario room file of the mock driver; empty: the installed paper.yaml.",
        read_only=True,
        validate=_scenario_validator,
    ),
    ParamSpec(
        "walk", False, "Subscribe /planner/path and walk along it at the path's timing.", read_only=True
    ),
    ParamSpec(
        "path_change_tolerance_m",
        0.10,
        "Walking: a new /planner/path replaces the one walked only if it deviates laterally from it by "
        "more than this [m] within path_compare_horizon_s (or turns differently); replans on a shifted "
        "lattice (up to half a cell at a turn) do not.",
        minimum=0.0,
        maximum=2.0,
        read_only=True,
    ),
    ParamSpec(
        "path_compare_horizon_s",
        3.0,
        "Walking: how far ahead [s] the walked and the new path are compared (the gaze window d).",
        minimum=0.1,
        maximum=60.0,
        read_only=True,
    ),
    ParamSpec(
        "mock_render_body",
        False,
        "Mock: render the robot's own body (body_boxes) riding on the base, so the cameras see its torso and "
        "arms when looking down. Off by default: with it the live fault walk (test_faults) collided.",
        read_only=True,
    ),
    ParamSpec(
        "camera_rate_hz",
        30.0,
        "Mock: stereo frame rate (and the timer rate that advances simulated "
        "time); topics: state publishing rate [Hz]. Paper cameras: 30 Hz.",
        minimum=0.1,
        maximum=120.0,
        read_only=True,
    ),
    ParamSpec(
        "lockstep",
        False,
        "Time advances only when the experiment runner calls step(dt) (publishes "
        "/clock); no timer-driven stepping. Mock driver only.",
        read_only=True,
    ),
    ParamSpec(
        "noise_seed", 0, "Seed of the mock's image noise.", minimum=0, maximum=2**31 - 1, read_only=True
    ),
    ParamSpec(
        "neck_yaw_limits_deg",
        [round(math.degrees(v), 6) for v in _DEFAULT_GEOMETRY.yaw_limits_rad],
        "Neck yaw joint limits [low, high] [deg] (positive = left).",
        minimum=-180.0,
        maximum=180.0,
        read_only=True,
        validate=check_limit_pair,
    ),
    ParamSpec(
        "neck_pitch_limits_deg",
        [round(math.degrees(v), 6) for v in _DEFAULT_GEOMETRY.pitch_limits_rad],
        "Neck pitch joint limits [low, high] [deg] (positive = looking down).",
        minimum=-90.0,
        maximum=90.0,
        read_only=True,
        validate=check_limit_pair,
    ),
    ParamSpec(
        "neck_max_speed_dps",
        round(math.degrees(_DEFAULT_GEOMETRY.max_speed_rad_s), 6),
        "Maximum speed of each neck joint [deg/s].",
        minimum=1.0,
        maximum=720.0,
        read_only=True,
    ),
    ParamSpec(
        "neck_max_accel_dps2",
        round(math.degrees(_DEFAULT_GEOMETRY.max_accel_rad_s2), 6),
        "Maximum acceleration of each neck joint [deg/s^2]: gaze changes are trapezoidal-velocity "
        "trajectories within it (360: full speed in 0.25 s).",
        minimum=1.0,
        maximum=20000.0,
        read_only=True,
    ),
    ParamSpec(
        "neck_x_m",
        _DEFAULT_GEOMETRY.neck_x_m,
        "Neck axes' intersection ahead of the base origin [m].",
        minimum=-0.5,
        maximum=0.5,
        read_only=True,
    ),
    ParamSpec(
        "neck_height_m",
        _DEFAULT_GEOMETRY.neck_height_m,
        "Neck axes' intersection above the floor [m].",
        minimum=0.2,
        maximum=3.0,
        read_only=True,
    ),
    ParamSpec(
        "camera_forward_m",
        _DEFAULT_GEOMETRY.camera_forward_m,
        "Cameras ahead of the neck centre along the head's x axis [m].",
        minimum=0.0,
        maximum=0.5,
        read_only=True,
    ),
    ParamSpec(
        "camera_up_m",
        _DEFAULT_GEOMETRY.camera_up_m,
        "Cameras above the neck centre [m].",
        minimum=-0.5,
        maximum=0.5,
        read_only=True,
    ),
    ParamSpec(
        "baseline_m",
        _DEFAULT_GEOMETRY.baseline_m,
        "Stereo baseline [m] (human-like: 0.065).",
        minimum=0.01,
        maximum=0.5,
        read_only=True,
    ),
    ParamSpec(
        "joint_names",
        ["neck_yaw", "neck_pitch"],
        "Names of the neck [yaw, pitch] joints.",
        read_only=True,
        validate=_joint_names_validator,
    ),
    ParamSpec(
        "odom_frame",
        "odom",
        "World-fixed odometry frame.",
        read_only=True,
        validate=check_name,
    ),
    ParamSpec(
        "base_frame",
        "base_footprint",
        "Robot base frame on the floor.",
        read_only=True,
        validate=check_name,
    ),
    ParamSpec(
        "head_frame",
        "camera_left_optical_frame",
        "Left camera optical frame (the gaze camera).",
        read_only=True,
        validate=check_name,
    ),
    ParamSpec(
        "right_camera_frame",
        "camera_right_optical_frame",
        "Right camera optical frame.",
        read_only=True,
        validate=check_name,
    ),
    ParamSpec(
        "neck_command_topic",
        _DEFAULT_TOPICS.neck_command_topic,
        "Topics driver: where the neck JointTrajectory goes.",
        read_only=True,
        validate=check_name,
    ),
    ParamSpec(
        "robot_joint_states_topic",
        _DEFAULT_TOPICS.joint_states_topic,
        "Topics driver: the robot's JointState topic.",
        read_only=True,
        validate=check_name,
    ),
    ParamSpec(
        "robot_odom_topic",
        _DEFAULT_TOPICS.odom_topic,
        "Topics driver: the robot's Odometry topic.",
        read_only=True,
        validate=check_name,
    ),
    ParamSpec(
        "robot_stereo_prefix",
        _DEFAULT_TOPICS.stereo_prefix,
        "Topics driver: the robot's rectified stereo set is PREFIX/{left,right}/{image_rect,camera_info}; the "
        "bridge relays each set to /stereo/... after the transforms at its stamp.",
        read_only=True,
        validate=check_name,
    ),
    ParamSpec(
        "stamp_tolerance_s",
        0.025,
        "Topics driver: a stereo set is used only if the joint states and the odometry interpolated to its "
        "stamp lie at most this far [s] from it (the farther bracketing sample); else it is refused.",
        minimum=0.001,
        maximum=1.0,
        read_only=True,
    ),
    ParamSpec(
        "walk_path_topic",
        _DEFAULT_TOPICS.walk_path_topic,
        "Topics driver: where the timed path to walk goes (nav_msgs/Path).",
        read_only=True,
        validate=check_name,
    ),
)

PARAMETERS = PARAMETERS + BODY_PARAMETERS

_ROBOT_TOPIC_PARAMS = (
    "neck_command_topic",
    "robot_joint_states_topic",
    "robot_odom_topic",
    "walk_path_topic",
)


def _check_all(values: dict[str, Any]) -> str | None:
    """Combination rules: robot topics differ from each other and from the bridge's own outputs."""
    topics = [values[name] for name in _ROBOT_TOPIC_PARAMS]
    if len(set(topics)) != len(topics):
        return f"the topics driver's topics must be distinct, got {topics}"
    for name in _ROBOT_TOPIC_PARAMS:
        if values[name] in OUTPUT_TOPICS:
            return f"{name}: {values[name]!r} is one of the bridge's own output topics"
    if values["robot_stereo_prefix"].rstrip("/") == "/stereo":
        return "robot_stereo_prefix: /stereo is where the bridge relays the robot's stereo set"
    if values["lockstep"] and values["driver"] != "mock":
        return "lockstep: only a simulated driver (mock) can be stepped"
    return None


@dataclass(frozen=True)
class BridgeConfig:
    """The node's configuration, built once from its parameters."""

    driver: str
    scenario: str
    walk: bool
    path_change_tolerance_m: float
    path_compare_horizon_s: float
    camera_rate_hz: float
    lockstep: bool
    noise_seed: int
    geometry: HeadGeometry
    joint_names: tuple[str, str]
    odom_frame: str
    base_frame: str
    left_frame: str
    right_frame: str
    topics: TopicsDriverTopics
    stamp_tolerance_s: float = 0.025
    body_boxes: tuple[float, ...] = ()
    render_body: bool = False

    @classmethod
    def from_parameters(cls, values: Any) -> BridgeConfig:
        """Build from the parameter store (degrees → radians)."""
        geometry = HeadGeometry(
            neck_x_m=float(values["neck_x_m"]),
            neck_height_m=float(values["neck_height_m"]),
            camera_forward_m=float(values["camera_forward_m"]),
            camera_up_m=float(values["camera_up_m"]),
            baseline_m=float(values["baseline_m"]),
            yaw_limits_rad=tuple(math.radians(v) for v in values["neck_yaw_limits_deg"]),
            pitch_limits_rad=tuple(math.radians(v) for v in values["neck_pitch_limits_deg"]),
            max_speed_rad_s=math.radians(values["neck_max_speed_dps"]),
            max_accel_rad_s2=math.radians(values["neck_max_accel_dps2"]),
        )
        names = tuple(values["joint_names"])
        return cls(
            driver=values["driver"],
            scenario=values["scenario"],
            walk=bool(values["walk"]),
            path_change_tolerance_m=float(values["path_change_tolerance_m"]),
            path_compare_horizon_s=float(values["path_compare_horizon_s"]),
            camera_rate_hz=float(values["camera_rate_hz"]),
            lockstep=bool(values["lockstep"]),
            noise_seed=int(values["noise_seed"]),
            geometry=geometry,
            joint_names=(names[0], names[1]),
            odom_frame=values["odom_frame"],
            base_frame=values["base_frame"],
            left_frame=values["head_frame"],
            right_frame=values["right_camera_frame"],
            topics=TopicsDriverTopics(
                neck_command_topic=values["neck_command_topic"],
                joint_states_topic=values["robot_joint_states_topic"],
                odom_topic=values["robot_odom_topic"],
                walk_path_topic=values["walk_path_topic"],
                stereo_prefix=values["robot_stereo_prefix"],
            ),
            stamp_tolerance_s=float(values["stamp_tolerance_s"]),
            body_boxes=tuple(float(v) for v in values["body_boxes"]),
            render_body=bool(values["mock_render_body"]),
        )

    @property
    def frame_period_ns(self) -> int:
        """Camera frame period [ns]."""
        return int(round(1e9 / self.camera_rate_hz))

    def driver_settings(self) -> DriverSettings:
        """What the driver factory needs."""
        return DriverSettings(
            geometry=self.geometry,
            joint_names=self.joint_names,
            scenario_path=self.scenario,
            seed=self.noise_seed,
            camera_frames=(self.left_frame, self.right_frame),
            topics=self.topics,
            stamp_tolerance_s=self.stamp_tolerance_s,
            body_boxes=self.body_boxes,
            render_body=self.render_body,
        )


class KobianBridge(Node):
    """The robot bridge node (see the module docstring).

    Args:
        driver: the robot driver; None builds the one named by the ``driver`` parameter.
        **kwargs: forwarded to ``rclpy.node.Node`` (``context=``, ``parameter_overrides=``, ...).
    """

    def __init__(self, driver: KobianDriver | None = None, **kwargs: Any) -> None:
        kwargs.setdefault("node_name", "kobian_bridge")
        super().__init__(**kwargs)
        self.params = declare_parameters(self, PARAMETERS, _check_all)
        self.config = BridgeConfig.from_parameters(self.params)
        self.health = Health(self, "bridge")
        self._lock = threading.RLock()
        self.driver: KobianDriver = (
            driver
            if driver is not None
            else make_driver(self.config.driver, self, self.config.driver_settings(), self.health.reject)
        )
        if self.config.lockstep and not self.driver.simulated:
            raise ValueError("lockstep: the driver is not simulated, it cannot be stepped")
        #: Poses this node published, for resolving gaze targets given in base or camera frames.
        self.history = TransformHistory()
        self._gaze_target_odom: np.ndarray | None = None
        self._command: tuple[float, float] | None = None
        #: Plans the neck trajectories and decides when a new one is due.
        self.tracker = NeckTracker(self.config.geometry)
        #: The path the driver walks: (times [s], poses (N, 3), its t = 0 [ns]); None: standing.
        self._walk_path: tuple[np.ndarray, np.ndarray, int] | None = None
        self._last_published: dict[str, Any] = {}
        self._next_frame_ns: int | None = None
        self._expected_tick_s: float | None = None
        #: Live mode: the mock runs on the system clock (module docstring, "Time base").
        self.live = self.driver.simulated and not self.config.lockstep
        self._wall_clock = SystemClock(clock_type=ClockType.SYSTEM_TIME)
        self._first_tick_ns: int | None = None
        self._last_tick_index = 0
        if self.live:
            set_time_ns = getattr(self.driver, "set_time_ns", None)
            if set_time_ns is None:
                raise ValueError("live mode: the simulated driver cannot start its clock at the wall time "
                                 "(it has no set_time_ns); use lockstep")
            set_time_ns(self._wall_clock.now().nanoseconds)

        self._joint_pub = self.create_publisher(JointState, "/joint_states", DEFAULT_QOS)
        self._odom_pub = self.create_publisher(Odometry, "/odom", DEFAULT_QOS)
        self._transform_pub = self.create_publisher(
            TransformStamped, "/kobian_bridge/transforms", TRANSFORM_QOS
        )
        self._command_pub = self.create_publisher(JointTrajectory, "/kobian_bridge/neck_command", DEFAULT_QOS)
        self._clock_pub = self.create_publisher(Clock, "/clock", DEFAULT_QOS) if self.driver.simulated else None
        self._image_pubs: tuple[Any, ...] = ()
        if self.driver.camera_models() is not None:
            self._image_pubs = (
                self.create_publisher(Image, "/stereo/left/image_rect", SENSOR_QOS),
                self.create_publisher(Image, "/stereo/right/image_rect", SENSOR_QOS),
                self.create_publisher(CameraInfo, "/stereo/left/camera_info", SENSOR_QOS),
                self.create_publisher(CameraInfo, "/stereo/right/camera_info", SENSOR_QOS),
            )
        set_stereo_handler = getattr(self.driver, "set_stereo_handler", None)
        if set_stereo_handler is not None and not self._image_pubs:  # the robot's cameras: relayed
            self._image_pubs = (
                self.create_publisher(Image, "/stereo/left/image_rect", SENSOR_QOS),
                self.create_publisher(Image, "/stereo/right/image_rect", SENSOR_QOS),
                self.create_publisher(CameraInfo, "/stereo/left/camera_info", SENSOR_QOS),
                self.create_publisher(CameraInfo, "/stereo/right/camera_info", SENSOR_QOS),
            )
            set_stereo_handler(self._relay_stereo)
        self.create_subscription(PointStamped, "/gaze/target", self._on_gaze_target, RELIABLE_QOS)
        if self.config.walk:
            self.create_subscription(Path, "/planner/path", self._on_path, LATCHED_QOS)
        self._timer = None
        if not self.config.lockstep:
            self._timer = self.create_timer(
                1.0 / self.config.camera_rate_hz,
                self._on_timer,
                callback_group=MutuallyExclusiveCallbackGroup(),
            )
        mode = "lockstep" if self.config.lockstep else f"{self.config.camera_rate_hz:g} Hz"
        if self.live:
            mode += " on the system clock"
        self.get_logger().info(
            f"driver {self.config.driver!r}{' (given)' if driver is not None else ''}, {mode}, "
            f"walk {'on' if self.config.walk else 'off'}"
        )

    # ------------------------------------------------------------------------------------ time
    def step(self, dt_s: float) -> int:
        """Advance the simulated driver by ``dt_s`` [s] and publish what is due; returns the new stamp [ns].

        Publishes ``/clock``, ``/joint_states``, ``/odom``, the transforms if the pose changed (and
        always before images), and the stereo set when a camera frame is due (one every
        ``1 / camera_rate_hz`` of simulated time, due up to ``FRAME_EARLY_FRACTION`` of a period early;
        the first at the first step).

        Raises:
            RuntimeError: the driver is not simulated.
            ValueError: ``dt_s`` is negative or not finite.
        """
        if not self.driver.simulated:
            raise RuntimeError("step(): the driver is not simulated; a real robot's time runs by itself")
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"step(): dt_s must be finite and >= 0, got {dt_s}")
        with self._lock:
            return self._advance(dt_s, frame=None)

    def _advance(self, dt_s: float, frame: bool | None) -> int:
        """Step the driver by ``dt_s`` [s] and publish; ``frame``: render a stereo set (None: when due)."""
        start = time.perf_counter()
        self.driver.step(dt_s)
        self._track()
        stamp_ns = self.driver.time_ns()
        if self._clock_pub is not None:
            self._clock_pub.publish(Clock(clock=ns_to_stamp(stamp_ns)))
        frame_due = self._frame_due(stamp_ns) if frame is None else (frame and bool(self._image_pubs))
        self._publish_state(stamp_ns, force_transforms=frame_due)
        if frame_due:
            self._publish_images(stamp_ns)
        self.health.count("steps")
        self.health.set("time_s", stamp_ns * 1e-9)
        self._report_driver()
        self.health.timing("step", time.perf_counter() - start)
        return stamp_ns

    def _live_tick(self) -> None:
        """Live mode: advance the mock to the system time of this tick and publish a stereo set there.

        The frames of the timer periods missed since the previous tick are counted as
        ``frames_skipped``; a system clock that went backwards holds the simulation (``clock_behind``).
        """
        now_ns = self._wall_clock.now().nanoseconds
        period_ns = self.config.frame_period_ns
        with self._lock:
            if self._first_tick_ns is None:
                self._first_tick_ns = now_ns
            index = int(round((now_ns - self._first_tick_ns) / period_ns))
            if index > self._last_tick_index + 1:
                self.health.count("frames_skipped", index - self._last_tick_index - 1)
            self._last_tick_index = max(index, self._last_tick_index)
            elapsed_ns = now_ns - self.driver.time_ns()
            if elapsed_ns <= 0:
                self.health.count("clock_behind")
                return
            self._advance(elapsed_ns * 1e-9, frame=True)

    def _frame_due(self, stamp_ns: int) -> bool:
        """True if a camera frame is due at ``stamp_ns``; schedules the next one."""
        if not self._image_pubs:
            return False
        period = self.config.frame_period_ns
        early_ns = int(period * FRAME_EARLY_FRACTION)
        if self._next_frame_ns is not None and stamp_ns < self._next_frame_ns - early_ns:
            return False
        nxt = (self._next_frame_ns if self._next_frame_ns is not None else stamp_ns) + period
        self._next_frame_ns = nxt if nxt > stamp_ns else stamp_ns + period
        return True

    def _on_timer(self) -> None:
        """Live mode: one camera frame at the system time (mock); or publish the robot's newer state."""
        if self.driver.simulated:
            self._live_tick()
            return
        now = time.monotonic()
        period = 1.0 / self.config.camera_rate_hz
        if self._expected_tick_s is not None and now - self._expected_tick_s > period:
            skipped = int((now - self._expected_tick_s) / period)
            self.health.count("ticks_skipped", skipped)
        self._expected_tick_s = now + period
        with self._lock:
            if not self.driver.ready():
                self.health.set("state", "waiting for the robot's joint states and odometry")
                return
            self.health.set("state", "ok")
            self._track()
            stamp_ns = self.driver.time_ns()
            if stamp_ns != self._last_published.get("stamp_ns"):
                # every new robot state: the robot's cameras need the pose at their own stamps
                self._publish_state(stamp_ns, force_transforms=True)
            self._report_driver()

    # ------------------------------------------------------------------------------------ gaze
    def _on_gaze_target(self, msg: PointStamped) -> None:
        """Aim the neck at a new gaze target (kept in odom and re-tracked as the base moves)."""
        point = np.array([msg.point.x, msg.point.y, msg.point.z], dtype=float)
        if not np.all(np.isfinite(point)):
            self.health.reject("gaze_not_finite", f"gaze target {tuple(point)} is not finite")
            return
        with self._lock:
            try:
                point_odom = self._to_odom(msg.header.frame_id, stamp_to_ns(msg.header.stamp), point)
            except TransformLookupError as error:
                self.health.reject("gaze_frame", f"gaze target in frame {msg.header.frame_id!r}: {error}")
                return
            try:
                angles = self._neck_angles_for(point_odom)
            except ValueError as error:
                self.health.reject("gaze_unreachable", str(error))
                return
            self._gaze_target_odom = point_odom
            self.health.count("gaze_targets")
            self._send(*angles, new_target=True)

    def _to_odom(self, frame: str, stamp_ns: int, point: np.ndarray) -> np.ndarray:
        """A point in ``frame`` at ``stamp_ns`` (0: now) expressed in odom.

        Raises TransformLookupError for an unknown frame or a stamp outside the kept history.
        """
        cfg = self.config
        if frame == cfg.odom_frame:
            return point
        if frame not in (cfg.base_frame, cfg.left_frame, cfg.right_frame):
            known = ", ".join((cfg.odom_frame, cfg.base_frame, cfg.left_frame, cfg.right_frame))
            raise TransformLookupError(f"unknown frame (the bridge resolves {known})")
        if stamp_ns == 0:
            t_odom_frame = self._current_pose(frame)
        else:
            t_odom_frame = self.history.lookup(cfg.odom_frame, frame, stamp_ns)
        return transform_points(t_odom_frame, point.reshape(1, 3))[0]

    def _current_pose(self, frame: str) -> np.ndarray:
        """The driver's current pose of ``frame`` (base or a camera) in odom."""
        t_odom_base = self.driver.T_odom_base()
        if frame == self.config.base_frame:
            return t_odom_base
        left, right = self.driver.camera_poses_base()
        return t_odom_base @ (left if frame == self.config.left_frame else right)

    def _neck_angles_for(self, point_odom: np.ndarray) -> tuple[float, float, bool]:
        """``(yaw, pitch, was_clamped)`` [rad] aiming the left camera at ``point_odom`` from the current base.

        Raises ValueError for a point the head cannot look at.
        """
        point_base = transform_points(invert(self.driver.T_odom_base()), point_odom.reshape(1, 3))[0]
        yaw, pitch = gaze_angles(self.config.geometry, point_base)
        return clamp_angles(self.config.geometry, yaw, pitch)

    def _track(self) -> None:
        """Keep aiming at the current gaze target from the current base pose (neck only)."""
        self.tracker.observe_base(self.driver.time_ns(), self.driver.T_odom_base())
        if self._gaze_target_odom is None:
            return
        try:
            angles = self._neck_angles_for(self._gaze_target_odom)
        except ValueError:
            self.health.count("track_unreachable")
            return
        self._send(*angles, new_target=False)

    def _send(self, yaw: float, pitch: float, clamped: bool, new_target: bool) -> None:
        """Send the neck trajectory the tracker plans (a new target, or the moving target drifted from
        the plan: :class:`~gaze_nav.core.neck_tracker.NeckTracker`) and publish it on
        /kobian_bridge/neck_command."""
        if clamped and new_target:
            # normal operation (a goal or a window maximum the neck cannot face): counted, not a warning
            self.health.count("gaze_clamped")
            self.get_logger().info(
                f"gaze target beyond the neck's reach: looking at yaw {math.degrees(yaw):.1f} deg, "
                f"pitch {math.degrees(pitch):.1f} deg (the joint limits)",
                throttle_duration_sec=CLAMP_LOG_PERIOD_S,
            )
        assert self._gaze_target_odom is not None
        resyncs = self.tracker.resyncs
        trajectory = self.tracker.update(self.driver.time_ns(), self.driver.T_odom_base(), self._gaze_target_odom,
                                         (yaw, pitch), self.driver.neck_angles() if self.driver.ready() else None,
                                         new_target)
        self.health.count("neck_resync", self.tracker.resyncs - resyncs)
        if trajectory is None:
            return
        self._send_neck(trajectory, yaw, pitch)
        self._command = (yaw, pitch)
        self._command_pub.publish(neck_trajectory_msg(self.config.joint_names, trajectory))
        self.health.count("neck_commands")
        if not new_target:
            self.health.count("neck_tracking_updates")

    @property
    def neck_command(self) -> tuple[float, float] | None:
        """The last neck command sent (yaw, pitch) [rad], or None."""
        return self._command

    def _send_neck(self, trajectory: Any, yaw: float, pitch: float) -> None:
        """The trajectory to the neck; one the driver refuses (or a driver without trajectories) gets
        the (clamped) target instead, so the neck still moves and the node goes on (counted, logged)."""
        send = getattr(self.driver, "send_neck_trajectory", None)
        if send is not None:
            try:
                send(trajectory)
                return
            except ValueError as error:
                self.health.reject("neck_trajectory", f"neck trajectory refused ({error}): sending the target")
        self.driver.set_neck_target(yaw, pitch)

    # ------------------------------------------------------------------------------------ walking
    def _on_path(self, msg: Path) -> None:
        """Take a timed ``/planner/path`` (odom, pose i stamped plan time + t_i); hand it to the driver,
        re-anchored at the robot and re-timed from now, if it differs materially from the one it walks
        (module docstring, "Walking")."""
        odom = self.config.odom_frame
        if msg.header.frame_id != odom:
            self.health.reject("path_frame", f"path in frame {msg.header.frame_id!r}, expected {odom!r}")
            return
        if any(pose.header.frame_id not in ("", odom) for pose in msg.poses):
            self.health.reject("path_frame", f"path poses must be in {odom!r}")
            return
        start_ns = stamp_to_ns(msg.header.stamp)
        stamps = np.array([stamp_to_ns(pose.header.stamp) for pose in msg.poses], dtype=np.int64)
        if msg.poses and (start_ns == 0 or np.any(stamps == 0) or np.any(np.diff(stamps) < 0)):
            self.health.reject(
                "path_untimed", "path poses must be stamped plan time (header.stamp, non-zero) + their time, "
                "in order"
            )
            return
        try:
            poses = np.array([_planar_pose(pose.pose) for pose in msg.poses], dtype=float).reshape(-1, 3)
            if poses.size and float(np.abs(poses[:, :2]).max()) > MAX_PATH_COORDINATE_M:
                raise ValueError(f"path poses must lie within {MAX_PATH_COORDINATE_M:g} m of the odom origin")
            with self._lock:
                self._walk_along((stamps - start_ns) * 1e-9, poses, start_ns)
        except ValueError as error:
            self.health.reject("path_invalid", str(error))
            return
        self.health.count("paths")

    def _walk_along(self, times_s: np.ndarray, poses: np.ndarray, start_ns: int) -> None:
        """Hand the path (times after ``start_ns``) to the driver unless it is the one walked already."""
        now_ns = self.driver.time_ns()
        base = self.driver.T_odom_base()
        current = np.array([base[0, 3], base[1, 3], yaw_of(base[:3, :3])])
        if times_s.size == 0:
            if self._walk_path is not None:
                self.driver.follow_path(np.zeros(0), np.zeros((0, 3)), now_ns)
                self.health.count("paths_stop")
            self._walk_path = None
            return
        new = reanchor(times_s, poses, (now_ns - start_ns) * 1e-9, current)
        if self._walk_path is not None:
            old_times, old_poses, old_start_ns = self._walk_path
            old = reanchor(old_times, old_poses, (now_ns - old_start_ns) * 1e-9, current)
            lateral, heading = deviation(old, new, self.config.path_compare_horizon_s)
            self.health.set("path_deviation_m", round(lateral, 4))
            if lateral <= self.config.path_change_tolerance_m and heading <= PATH_HEADING_TOLERANCE_RAD:
                self.health.count("paths_unchanged")
                return
        self.driver.follow_path(new[0], new[1], now_ns)
        self._walk_path = (new[0], new[1], now_ns)
        self.health.count("paths_handed")

    # ------------------------------------------------------------------------------------ publishing
    def _publish_state(self, stamp_ns: int, force_transforms: bool) -> None:
        """Publish /joint_states, /odom and (if changed or forced) the transforms at ``stamp_ns``."""
        stamp = ns_to_stamp(stamp_ns)
        neck = np.array(self.driver.neck_angles(), dtype=float)
        t_odom_base = self.driver.T_odom_base()
        last = self._last_published
        dt_s = (stamp_ns - last["stamp_ns"]) * 1e-9 if "stamp_ns" in last else 0.0

        joints = JointState()
        joints.header.stamp = stamp
        joints.name = list(self.config.joint_names)
        joints.position = [float(v) for v in neck]
        joints.velocity = [float(v) for v in ((neck - last["neck"]) / dt_s if dt_s > 0 else np.zeros(2))]
        self._joint_pub.publish(joints)

        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = self.config.odom_frame
        odom.child_frame_id = self.config.base_frame
        odom.pose.pose = matrix_to_pose(t_odom_base)
        if dt_s > 0:
            delta = invert(last["base"]) @ t_odom_base  # motion in the previous base frame
            odom.twist.twist.linear.x = float(delta[0, 3] / dt_s)
            odom.twist.twist.linear.y = float(delta[1, 3] / dt_s)
            odom.twist.twist.angular.z = float(yaw_of(delta[:3, :3]) / dt_s)
        self._odom_pub.publish(odom)

        base_changed = "base" not in last or not np.allclose(last["base"], t_odom_base, atol=1e-9)
        neck_changed = "neck" not in last or not np.allclose(last["neck"], neck, atol=1e-12)
        if force_transforms or base_changed or neck_changed:
            self._publish_transforms(stamp_ns, t_odom_base)
        self._last_published = {"stamp_ns": stamp_ns, "neck": neck, "base": t_odom_base}

    def _relay_stereo(self, stamp_ns: int, t_odom_base: np.ndarray, cameras: tuple[np.ndarray, np.ndarray],
                      stereo: Any) -> None:
        """Topics driver: the robot's stereo set with its poses interpolated to its stamp: the transforms
        of that stamp, then the four messages unchanged on /stereo/...."""
        with self._lock:
            self._publish_transforms(stamp_ns, t_odom_base, cameras)
            left_pub, right_pub, left_info_pub, right_info_pub = self._image_pubs
            left_pub.publish(stereo.left_image)
            right_pub.publish(stereo.right_image)
            left_info_pub.publish(stereo.left_info)
            right_info_pub.publish(stereo.right_info)
            self.health.count("frames_relayed")
            self._report_driver()

    def _publish_transforms(self, stamp_ns: int, t_odom_base: np.ndarray,
                            cameras: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Publish (and remember) odom → base and base → both optical frames at ``stamp_ns``
        (``cameras``: the optical frames in the base; None: the driver's current ones)."""
        cfg = self.config
        left, right = self.driver.camera_poses_base() if cameras is None else cameras
        stamp = ns_to_stamp(stamp_ns)
        for parent, child, matrix in (
            (cfg.odom_frame, cfg.base_frame, t_odom_base),
            (cfg.base_frame, cfg.left_frame, left),
            (cfg.base_frame, cfg.right_frame, right),
        ):
            self.history.add(parent, child, stamp_ns, matrix)
            self._transform_pub.publish(matrix_to_transform(matrix, parent, child, stamp))
        self.health.count("transform_sets")

    def _publish_images(self, stamp_ns: int) -> None:
        """Render and publish the stereo set (images + camera infos, one stamp)."""
        start = time.perf_counter()
        rendered = self.driver.render()
        models = self.driver.camera_models()
        if rendered is None or models is None:
            return
        self.health.timing("render", time.perf_counter() - start)
        stamp = ns_to_stamp(stamp_ns)
        left_pub, right_pub, left_info_pub, right_info_pub = self._image_pubs
        for image, model, image_pub, info_pub, frame in (
            (rendered[0], models[0], left_pub, left_info_pub, self.config.left_frame),
            (rendered[1], models[1], right_pub, right_info_pub, self.config.right_frame),
        ):
            header = Header(stamp=stamp, frame_id=frame)
            image_pub.publish(array_to_image(image, "mono8", header))
            info_pub.publish(model_to_camera_info(model, Header(stamp=stamp, frame_id=frame)))
        self.health.count("frames")

    def _report_driver(self) -> None:
        """Copy the driver's own diagnostics values into the node's Health."""
        for key, value in self.driver.diagnostics().items():
            self.health.set(key, value)

    def destroy_node(self) -> None:
        """Close the driver, then destroy the node."""
        try:
            self.driver.close()
        finally:
            super().destroy_node()


def _planar_pose(pose: Any) -> tuple[float, float, float]:
    """``(x, y, yaw)`` of a ``geometry_msgs/Pose``; ValueError for non-finite values or a zero quaternion."""
    p, q = pose.position, pose.orientation
    values = (p.x, p.y, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"path pose {values} is not finite")
    if q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w < 1e-12:
        raise ValueError("path pose has a zero quaternion")
    return float(p.x), float(p.y), yaw_of(quat_to_matrix(q.x, q.y, q.z, q.w))


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run gaze_nav kobian_bridge``: the simulated KOBIAN in the paper's room by default."""
    return run_node(KobianBridge, args)


if __name__ == "__main__":
    raise SystemExit(main())
