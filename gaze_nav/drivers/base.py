"""The robot-driver interface of ``kobian_bridge`` and the registry that maps a driver name to a factory.

``kobian_bridge`` never talks to a robot directly: it holds one object that satisfies
:class:`KobianDriver` and calls it to command the neck, read the joint angles, the base pose and the
camera poses, hand over a timed path to walk, and (simulated drivers only) advance time and render
the stereo cameras. The parameter ``driver`` picks a factory from :data:`DRIVERS`:

- ``mock``: the simulated KOBIAN in a scenario room (:mod:`gaze_nav.drivers.mock`), which also
  renders the stereo pair; time is the simulator's and only advances when stepped.
- ``topics``: a real robot over ROS topics (:mod:`gaze_nav.drivers.topics`); time is the robot's
  (the stamps of its messages) and its cameras come from its own camera driver.

Factories import their driver module lazily, so choosing ``topics`` never imports the simulator.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from gaze_nav.core.body import KOBIAN_BODY_BOXES

if TYPE_CHECKING:
    from gaze_nav.camera_model import CameraModel
    from gaze_nav.core.kobian import HeadGeometry
    from gaze_nav.core.neck_trajectory import NeckTrajectory

__all__ = [
    "DRIVERS",
    "DriverSettings",
    "KobianDriver",
    "RejectFn",
    "TopicsDriverTopics",
    "make_driver",
]

#: ``reject(reason_key, message)``: how a driver reports a bad message it received (the node routes it
#: to its :class:`gaze_nav.ros.diagnostics.Health`, i.e. a throttled warning plus a counter).
RejectFn = Callable[[str, str], None]


@runtime_checkable
class KobianDriver(Protocol):
    """What ``kobian_bridge`` needs from a robot, real or simulated.

    Angles in radians; poses are 4×4 homogeneous transforms (pose of the child frame expressed in the
    parent frame, mapping child coordinates to parent coordinates); times in integer nanoseconds.
    """

    #: True if the driver owns time and the cameras (the mock): the node calls :meth:`step` to advance
    #: time and :meth:`render` to get images. False for a real robot: time is the robot's own.
    simulated: bool

    def ready(self) -> bool:
        """True once joint angles and base pose are known (a real robot: after its first messages)."""
        ...

    def time_ns(self) -> int:
        """The time of the current state [ns]: simulated time, or the newest robot message stamp."""
        ...

    def set_neck_target(self, yaw_rad: float, pitch_rad: float) -> None:
        """Command the neck towards (yaw, pitch) [rad]; already within limits (the node clamps)."""
        ...

    def send_neck_trajectory(self, trajectory: NeckTrajectory) -> None:
        """Make the neck follow ``trajectory`` from its ``start_ns`` on (replacing the current one).

        The bridge plans it (:mod:`gaze_nav.core.neck_trajectory`) from the previous one's state at
        the start, within the joint, speed and acceleration limits; what ``kobian_bridge`` uses.
        """
        ...

    def neck_angles(self) -> tuple[float, float]:
        """Current neck (yaw, pitch) [rad]."""
        ...

    def T_odom_base(self) -> np.ndarray:  # noqa: N802 - transform naming convention
        """Current pose of ``base_footprint`` in ``odom`` (4×4)."""
        ...

    def camera_poses_base(self) -> tuple[np.ndarray, np.ndarray]:
        """Current poses of the left and right optical frames in ``base_footprint`` (two 4×4)."""
        ...

    def follow_path(self, times_s: np.ndarray, poses: np.ndarray, start_time_ns: int) -> None:
        """Walk along a timed path, replacing the current one.

        Args:
            times_s: (N,) non-decreasing times of the poses [s] after ``start_time_ns``.
            poses: (N, 3) base poses (x [m], y [m], yaw [rad]) in ``odom``.
            start_time_ns: the time the path's t = 0 refers to (the plan time) [ns].
        """
        ...

    def step(self, dt_s: float) -> None:
        """Advance simulated time by ``dt_s`` [s] (neck and base move). No-op on a real robot."""
        ...

    def camera_models(self) -> tuple[CameraModel, CameraModel] | None:
        """The rectified left and right camera models if the driver renders images, else None."""
        ...

    def render(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Rendered (left, right) mono8 images (H, W) uint8 at the current time, or None (real robot)."""
        ...

    def diagnostics(self) -> dict[str, Any]:
        """Driver-specific values for ``/diagnostics`` (the mock: collision and goal ground truth)."""
        ...

    def close(self) -> None:
        """Release what the driver holds (subscriptions, publishers)."""
        ...


@dataclass(frozen=True)
class TopicsDriverTopics:
    """Topic names of the real-robot (``topics``) driver."""

    #: Where the neck command goes (``trajectory_msgs/JointTrajectory``).
    neck_command_topic: str = "/kobian/neck_controller/joint_trajectory"
    #: Where the robot publishes its joint angles (``sensor_msgs/JointState``).
    joint_states_topic: str = "/kobian/joint_states"
    #: Where the robot publishes its odometry (``nav_msgs/Odometry``, odom → base).
    odom_topic: str = "/kobian/odom"
    #: Where the timed path to walk goes (``nav_msgs/Path`` in odom, poses stamped with their times).
    walk_path_topic: str = "/kobian/walk_path"
    #: Where the robot's camera driver publishes the rectified stereo set:
    #: ``{prefix}/{left,right}/image_rect`` and ``{prefix}/{left,right}/camera_info``.
    stereo_prefix: str = "/kobian/stereo"


@dataclass(frozen=True)
class DriverSettings:
    """Everything a driver factory needs, built by ``kobian_bridge`` from its parameters."""

    #: Neck/camera geometry, joint limits and neck speed and acceleration limits.
    geometry: HeadGeometry
    #: Names of the neck (yaw, pitch) joints.
    joint_names: tuple[str, str] = ("neck_yaw", "neck_pitch")
    #: Scenario file of the mock (empty: the installed ``paper.yaml``).
    scenario_path: str = ""
    #: Seed of the mock's image noise.
    seed: int = 0
    #: Frame ids of the left and right optical frames (the mock's camera models carry them).
    camera_frames: tuple[str, str] = ("camera_left_optical_frame", "camera_right_optical_frame")
    #: Topic names of the ``topics`` driver.
    topics: TopicsDriverTopics = TopicsDriverTopics()
    #: Topics driver: an image is used only if the joint states (and the odometry) it is interpolated
    #: from lie at most this far [s] from its stamp (the larger distance to the two bracketing samples).
    stamp_tolerance_s: float = 0.025
    #: The robot's own body (flat ``body_boxes``, :mod:`gaze_nav.core.body`).
    body_boxes: tuple[float, ...] = KOBIAN_BODY_BOXES
    #: Mock: render the body riding on the base (the cameras see the robot's own torso, arms, feet).
    render_body: bool = False


#: ``factory(node, settings, reject)`` → a driver. ``node`` is the bridge node (the topics driver
#: creates its publishers/subscriptions on it); ``reject`` reports bad incoming messages.
DriverFactory = Callable[[Any, DriverSettings, "RejectFn | None"], KobianDriver]


def _lazy(module: str, attribute: str) -> DriverFactory:
    """A factory that imports ``module`` only when called and forwards to its ``attribute``."""

    def factory(node: Any, settings: DriverSettings, reject: RejectFn | None = None) -> KobianDriver:
        return getattr(importlib.import_module(module), attribute)(node, settings, reject)

    factory.__doc__ = f"Build a driver with ``{module}.{attribute}``."
    return factory


#: Driver name (the ``driver`` parameter) → factory.
DRIVERS: Mapping[str, DriverFactory] = MappingProxyType(
    {
        "mock": _lazy("gaze_nav.drivers.mock", "create"),
        "topics": _lazy("gaze_nav.drivers.topics", "create"),
    }
)


def make_driver(
    name: str, node: Any, settings: DriverSettings, reject: RejectFn | None = None
) -> KobianDriver:
    """Build the driver registered as ``name``.

    Raises:
        ValueError: ``name`` is not a registered driver (the message lists the known ones).
    """
    try:
        factory = DRIVERS[name]
    except KeyError:
        raise ValueError(f"unknown driver {name!r}; expected one of {sorted(DRIVERS)}") from None
    return factory(node, settings, reject)
