"""The simulated KOBIAN in its room: neck dynamics, walking base, stereo rendering, collision truth.

Pure numpy; time is simulated and advances only through :meth:`Simulator.step`, so runs are reproducible
(lockstep). It starts at :data:`EPOCH_NS`; a live run restarts it at the wall clock
(:meth:`Simulator.set_time_ns`) and steps it by the elapsed wall time. The neck moves each joint towards
its (clamped) target at ``HeadGeometry.max_speed_rad_s``. The base follows the current timed path: at
simulated time ``t`` its reference is the path pose interpolated at ``t`` (held before the first and
after the last stamp); the base tracks that reference with a walking-speed limit
(``max_walk_speed_mps``, ``max_turn_rate_rad_s``), which is exact for a path that starts where the robot
stands and only smooths the jump when a new path starts elsewhere (e.g. planned on a slightly older
pose). After every step the robot's 0.60 m square footprint is checked against the obstacles' footprints
and the walls, at intermediate poses no more than 2 cm apart, and :attr:`Simulator.collided` latches.
"""

from __future__ import annotations

import math

import numpy as np

from gaze_nav.core.kobian import HeadGeometry, camera_poses, clamp_angles, gaze_angles, step_towards
from gaze_nav.geometry import invert, planar_transform, transform_points
from gaze_nav.sim.render import StereoRig
from gaze_nav.sim.scenario import Scenario
from gaze_nav.sim.scene import ROBOT_FOOTPRINT_M, Scene

#: Simulated clock at construction [ns] (never 0: a zero stamp means "unset" in ROS).
EPOCH_NS = 1_000_000_000
_COLLISION_SAMPLE_M = 0.02
_COLLISION_SAMPLE_RAD = math.radians(2.0)


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


class Simulator:
    """A KOBIAN-like robot with a pan/tilt stereo head in a scenario room (see module doc).

    Args:
        scenario: the room, the start pose and the goal.
        geometry: neck/camera geometry and limits (default :class:`HeadGeometry()`).
        rig: the stereo cameras; its baseline must equal ``geometry.baseline_m`` (default: the
            default :class:`StereoRig` with that baseline).
        seed: seed of the image-noise generator.
        max_walk_speed_mps: walking speed limit of the base when catching up with its path [m/s].
        max_turn_rate_rad_s: turning-rate limit of the base [rad/s].
    """

    def __init__(
        self,
        scenario: Scenario,
        geometry: HeadGeometry | None = None,
        rig: StereoRig | None = None,
        seed: int = 0,
        *,
        max_walk_speed_mps: float = 0.5,
        max_turn_rate_rad_s: float = math.radians(90.0),
    ) -> None:
        geometry = geometry or HeadGeometry()
        rig = rig or StereoRig.for_geometry(geometry)
        if abs(rig.baseline_m - geometry.baseline_m) > 1e-9:
            raise ValueError(
                f"rig baseline {rig.baseline_m} m differs from the head geometry's {geometry.baseline_m} m"
            )
        self.scenario = scenario
        self.geometry = geometry
        self.rig = rig
        self.scene = Scene.from_scenario(scenario)
        self._rng = np.random.default_rng(seed)
        self._max_walk = float(max_walk_speed_mps)
        self._max_turn = float(max_turn_rate_rad_s)
        self.time_ns = EPOCH_NS
        self._neck = np.zeros(2)
        self._neck_target = np.zeros(2)
        x, y, yaw = scenario.robot_start
        self._pose = np.array([x, y, _wrap(yaw)], dtype=float)
        self._path_ns: np.ndarray | None = None  # (N,) int64 absolute stamps
        self._path_poses: np.ndarray | None = None  # (N,3) x, y, unwrapped yaw
        self._collided = bool(self.scene.footprint_overlaps(*self._pose, size_m=ROBOT_FOOTPRINT_M))
        self.first_collision_ns: int | None = self.time_ns if self._collided else None

    # ------------------------------------------------------------------------------------ state
    @property
    def neck_angles(self) -> tuple[float, float]:
        """Current neck ``(yaw, pitch)`` [rad]."""
        return float(self._neck[0]), float(self._neck[1])

    @property
    def neck_target(self) -> tuple[float, float]:
        """The (clamped) neck target ``(yaw, pitch)`` [rad]."""
        return float(self._neck_target[0]), float(self._neck_target[1])

    @property
    def base_pose(self) -> tuple[float, float, float]:
        """Base pose ``(x [m], y [m], yaw [rad])`` in odom (yaw wrapped to (-pi, pi])."""
        return float(self._pose[0]), float(self._pose[1]), _wrap(float(self._pose[2]))

    @property
    def T_odom_base(self) -> np.ndarray:  # noqa: N802 - transform naming convention
        """Pose (4,4) of ``base_footprint`` in ``odom``."""
        return planar_transform(*self.base_pose)

    @property
    def collided(self) -> bool:
        """True once the robot's footprint has overlapped an obstacle or a wall."""
        return self._collided

    @property
    def walking(self) -> bool:
        """True while the current path has not been completed (the base still has to move)."""
        if self._path_ns is None:
            return False
        target = self._reference(self.time_ns)
        return self.time_ns < self._path_ns[-1] or not np.allclose(target, self._pose, atol=1e-6)

    def camera_poses_base(self) -> tuple[np.ndarray, np.ndarray]:
        """``(T_base_left_optical, T_base_right_optical)`` (4,4) at the current neck angles."""
        return camera_poses(self.geometry, *self.neck_angles)

    def camera_poses_odom(self) -> tuple[np.ndarray, np.ndarray]:
        """``(T_odom_left_optical, T_odom_right_optical)`` (4,4) at the current state."""
        t_odom_base = self.T_odom_base
        left, right = self.camera_poses_base()
        return t_odom_base @ left, t_odom_base @ right

    def reached_goal(self, tolerance_m: float = 0.3) -> bool:
        """True when the base is within ``tolerance_m`` [m] of the scenario's goal (x, y)."""
        x, y, _ = self.base_pose
        return math.hypot(x - self.scenario.goal[0], y - self.scenario.goal[1]) <= tolerance_m

    # ------------------------------------------------------------------------------------ commands
    def set_neck_target(self, yaw: float, pitch: float) -> bool:
        """Set the neck target [rad], clamped to the joint limits; returns ``was_clamped``.

        Raises ``ValueError`` (target unchanged) for non-finite angles.
        """
        yaw_c, pitch_c, clamped = clamp_angles(self.geometry, yaw, pitch)
        self._neck_target = np.array([yaw_c, pitch_c])
        return clamped

    def look_at(self, point_odom: np.ndarray) -> bool:
        """Aim the left camera's optical axis at ``point_odom`` (3,) [m] (as the neck allows).

        Returns ``was_clamped``; raises ``ValueError`` (target unchanged) for a point the head cannot
        look at (see :func:`~gaze_nav.core.kobian.gaze_angles`).
        """
        point = np.asarray(point_odom, dtype=float).reshape(1, 3)
        point_base = transform_points(invert(self.T_odom_base), point)[0]
        return self.set_neck_target(*gaze_angles(self.geometry, point_base))

    def follow_path(self, times_s: np.ndarray, poses: np.ndarray, start_time_ns: int) -> None:
        """Walk along a timed path, replacing the current one.

        ``poses`` (N,3) = x [m], y [m], yaw [rad] in odom, pose ``i`` due at
        ``start_time_ns + times_s[i] * 1e9``; ``times_s`` (N,) non-decreasing. An empty path stops the
        robot where it stands. Raises ``ValueError`` (path unchanged) for bad input.
        """
        times = np.asarray(times_s, dtype=float).reshape(-1)
        poses = np.asarray(poses, dtype=float)
        if times.size == 0:
            self._path_ns, self._path_poses = None, None
            return
        if poses.shape != (times.size, 3):
            raise ValueError(f"poses must be ({times.size}, 3) for {times.size} times, got {poses.shape}")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(poses))):
            raise ValueError("path times and poses must be finite")
        if np.any(np.diff(times) < 0.0):
            raise ValueError("path times must be non-decreasing")
        unwrapped = poses.copy()
        unwrapped[:, 2] = np.unwrap(poses[:, 2])
        # continue from the robot's current heading (no full turn for a path yaw offset by 2 pi)
        unwrapped[:, 2] += 2.0 * math.pi * round((self._pose[2] - unwrapped[0, 2]) / (2.0 * math.pi))
        self._path_ns = int(start_time_ns) + np.rint(times * 1e9).astype(np.int64)
        self._path_poses = unwrapped

    def set_time_ns(self, time_ns: int) -> None:
        """Restart the simulated clock at ``time_ns`` [ns] (> 0), e.g. the wall clock of a live run.

        Only the clock moves: the robot stays where it is, a current path keeps its absolute stamps.
        Raises ``ValueError`` for a stamp <= 0 (a zero stamp means "unset" in ROS).
        """
        time_ns = int(time_ns)
        if time_ns <= 0:
            raise ValueError(f"time_ns must be > 0, got {time_ns}")
        if self.first_collision_ns == self.time_ns:
            self.first_collision_ns = time_ns
        self.time_ns = time_ns

    def step(self, dt_s: float) -> None:
        """Advance simulated time by ``dt_s`` [s]: neck, base and collision ground truth."""
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s}")
        dt_ns = int(round(dt_s * 1e9))
        self.time_ns += dt_ns
        self._neck = step_towards(self._neck, self._neck_target, self.geometry.max_speed_rad_s, dt_ns * 1e-9)
        if self._path_ns is not None:
            self._walk(self._reference(self.time_ns), dt_ns * 1e-9)

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """Rectified mono8 ``(left, right)`` images (H, W) at the current state."""
        left, right = self.camera_poses_odom()
        return self.rig.render_pair(self.scene, left, right, self._rng)

    # ------------------------------------------------------------------------------------ internals
    def _reference(self, time_ns: int) -> np.ndarray:
        """Path pose (x, y, yaw) interpolated at ``time_ns`` (held outside the path's time span)."""
        stamps, poses = self._path_ns, self._path_poses
        assert stamps is not None and poses is not None
        t = float(time_ns - stamps[0])
        rel = (stamps - stamps[0]).astype(float)
        return np.array([np.interp(t, rel, poses[:, k]) for k in range(3)])

    def _walk(self, target: np.ndarray, dt_s: float) -> None:
        """Move the base towards ``target`` within the speed limits, checking the footprint on the way."""
        start = self._pose.copy()
        delta = target - start
        distance = math.hypot(delta[0], delta[1])
        max_step = self._max_walk * dt_s
        if distance > max_step > 0.0:
            delta[:2] *= max_step / distance
        elif max_step == 0.0:
            delta[:2] = 0.0
        delta[2] = float(np.clip(delta[2], -self._max_turn * dt_s, self._max_turn * dt_s))
        samples = max(
            1,
            math.ceil(math.hypot(delta[0], delta[1]) / _COLLISION_SAMPLE_M),
            math.ceil(abs(delta[2]) / _COLLISION_SAMPLE_RAD),
        )
        if not self._collided:
            for i in range(1, samples + 1):
                pose = start + delta * (i / samples)
                if self.scene.footprint_overlaps(pose[0], pose[1], pose[2], size_m=ROBOT_FOOTPRINT_M):
                    self._collided = True
                    self.first_collision_ns = self.time_ns
                    break
        self._pose = start + delta
