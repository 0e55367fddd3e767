"""The simulated KOBIAN in its room: neck dynamics, walking base, stereo rendering, collision truth.

Pure numpy; time is simulated and advances only through :meth:`Simulator.step`, so runs are reproducible
(lockstep). It starts at :data:`EPOCH_NS`; a live run restarts it at the wall clock
(:meth:`Simulator.set_time_ns`) and steps it by the elapsed wall time.

Neck: it follows a :class:`~gaze_nav.core.neck_trajectory.NeckTrajectory` exactly (the cubic Hermite
interpolation of its points, as a joint trajectory controller does), so the head pose at an image stamp
is the commanded trajectory's at that stamp. :meth:`Simulator.set_neck_trajectory` takes one from the
bridge; :meth:`Simulator.set_neck_target` plans one itself (from the current position and velocity,
within ``HeadGeometry``'s speed and acceleration limits, to a static target).

Base: it follows the current timed path *geometrically*. It keeps a progress along the path's polyline
(x, y and yaw interpolated along each segment) and advances it at the path's own pace (a segment takes
its planned duration, longer if the speed limits ``max_walk_speed_mps`` / ``max_turn_rate_rad_s`` need
it), but never ahead of the path's schedule: a path whose stamp is old is walked at its own speed from
where the robot stands, not raced through to catch up, and its corners are walked, not cut. A path
handed over while the robot is off it is joined at the point nearest to the robot (within the part
the schedule has reached); the robot's offset from that point then shrinks at ``converge_speed_mps``
(and its heading offset at ``converge_turn_rate_rad_s``) while it walks, so it converges slowly onto
the path instead of cutting across to a later point. An empty path stops the robot where it stands.
With a ``body`` the cameras also see the robot's own body (:mod:`gaze_nav.core.body` boxes riding on
the base, for rendering only). After every step the robot's 0.60 m square footprint is checked against the obstacles'
footprints and the walls at intermediate poses along the way no more than 2 cm (2°) apart, and
:attr:`Simulator.collided` latches.
"""

from __future__ import annotations

import math

import numpy as np

from gaze_nav.core.body import BodyModel
from gaze_nav.core.kobian import HeadGeometry, camera_poses, clamp_angles, gaze_angles
from gaze_nav.core.neck_trajectory import NeckTrajectory, plan_neck_trajectory
from gaze_nav.core.walk_path import pose_at, progress_at, project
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
        max_walk_speed_mps: walking speed limit of the base [m/s] (a faster path is walked slower).
        max_turn_rate_rad_s: turning-rate limit of the base [rad/s].
        converge_speed_mps: how fast the base's offset from a path it was handed off shrinks [m/s].
        converge_turn_rate_rad_s: how fast its heading offset from such a path shrinks [rad/s].
        body: the robot's own body, rendered riding on the base (e.g. the KOBIAN boxes of
            :mod:`gaze_nav.core.body`); None (default): not rendered.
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
        converge_speed_mps: float = 0.05,
        converge_turn_rate_rad_s: float = math.radians(90.0),
        body: BodyModel | None = None,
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
        self.body = body
        self._rng = np.random.default_rng(seed)
        self._max_walk = float(max_walk_speed_mps)
        self._max_turn = float(max_turn_rate_rad_s)
        self._converge = float(converge_speed_mps)
        self._converge_turn = float(converge_turn_rate_rad_s)
        self.time_ns = EPOCH_NS
        self._neck_trajectory = NeckTrajectory(EPOCH_NS, np.zeros(1), np.zeros((1, 2)), np.zeros((1, 2)))
        self._neck_target = np.zeros(2)
        x, y, yaw = scenario.robot_start
        self._pose = np.array([x, y, _wrap(yaw)], dtype=float)
        self._path_ns: np.ndarray | None = None  # (N,) int64 absolute stamps
        self._path_poses: np.ndarray | None = None  # (N,3) x, y, unwrapped yaw
        self._progress = 0.0  # along the path: segment index + fraction
        self._offset = np.zeros(3)  # the base's pose minus the path's at the progress (x, y, yaw)
        self._collided = bool(self.scene.footprint_overlaps(*self._pose, size_m=ROBOT_FOOTPRINT_M))
        self.first_collision_ns: int | None = self.time_ns if self._collided else None

    # ------------------------------------------------------------------------------------ state
    @property
    def neck_angles(self) -> tuple[float, float]:
        """Current neck ``(yaw, pitch)`` [rad]."""
        position = self._neck_trajectory.sample(self.time_ns)[0]
        # the joint stops (a trajectory's rounding may graze a limit by ~1e-10 rad)
        yaw, pitch, _ = clamp_angles(self.geometry, float(position[0]), float(position[1]))
        return yaw, pitch

    @property
    def neck_velocities(self) -> tuple[float, float]:
        """Current neck joint velocities ``(yaw, pitch)`` [rad/s]."""
        velocity = self._neck_trajectory.sample(self.time_ns)[1]
        return float(velocity[0]), float(velocity[1])

    @property
    def neck_trajectory(self) -> NeckTrajectory:
        """The trajectory the neck follows."""
        return self._neck_trajectory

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
        return self._progress < len(self._path_ns) - 1 or bool(np.any(np.abs(self._offset) > 1e-9))

    @property
    def path(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The path being followed: ``(stamps_ns (N,) int64, poses (N, 3))``, or None."""
        if self._path_ns is None or self._path_poses is None:
            return None
        return self._path_ns.copy(), self._path_poses.copy()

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
        position, velocity, _ = self._neck_trajectory.sample(self.time_ns)
        self._neck_trajectory = plan_neck_trajectory(self.geometry, self.time_ns, position, velocity,
                                                     np.array([yaw_c, pitch_c]))
        self._neck_target = np.array([yaw_c, pitch_c])
        return clamped

    def set_neck_trajectory(self, trajectory: NeckTrajectory) -> None:
        """Follow ``trajectory`` from its start on (replacing the current one). Raises ``ValueError``
        (nothing changed) for one that leaves the joint limits (1e-6 rad slack) at its points."""
        low = np.array([self.geometry.yaw_limits_rad[0], self.geometry.pitch_limits_rad[0]]) - 1e-6
        high = np.array([self.geometry.yaw_limits_rad[1], self.geometry.pitch_limits_rad[1]]) + 1e-6
        if np.any(trajectory.positions < low) or np.any(trajectory.positions > high):
            raise ValueError("neck trajectory leaves the joint limits")
        self._neck_trajectory = trajectory
        self._neck_target = np.array(trajectory.target, dtype=float)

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
        path_ns = int(start_time_ns) + np.rint(times * 1e9).astype(np.int64)
        # joined where the robot is nearest, within what the schedule has reached
        reached = progress_at((path_ns - path_ns[0]) * 1e-9, (self.time_ns - path_ns[0]) * 1e-9)
        progress, _ = project(unwrapped, self._pose, max_u=reached)
        offset = self._pose - pose_at(unwrapped, progress)
        offset[2] = _wrap(float(offset[2]))
        self._path_ns, self._path_poses = path_ns, unwrapped
        self._progress, self._offset = progress, offset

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
        if self._path_ns is not None:
            self._walk(dt_ns * 1e-9)

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """Rectified mono8 ``(left, right)`` images (H, W) at the current state."""
        left, right = self.camera_poses_odom()
        return self.rig.render_pair(self.render_scene(), left, right, self._rng)

    def render_scene(self) -> Scene:
        """The scene as the cameras see it now: the room plus the robot's body at the base pose."""
        if self.body is None:
            return self.scene
        return self.scene.with_body(self.body.world_boxes(self.T_odom_base))

    # ------------------------------------------------------------------------------------ internals
    def _segment_durations(self) -> np.ndarray:
        """Each segment's duration [s]: planned, or longer where the speed limits need it."""
        poses, stamps = self._path_poses, self._path_ns
        assert poses is not None and stamps is not None
        planned = np.diff(stamps).astype(float) * 1e-9
        length = np.hypot(np.diff(poses[:, 0]), np.diff(poses[:, 1]))
        turn = np.abs(np.diff(poses[:, 2]))
        needed = np.maximum(length / max(self._max_walk, 1e-9), turn / max(self._max_turn, 1e-9))
        return np.maximum(planned, needed)

    def _walk(self, dt_s: float) -> None:
        """Advance along the path by ``dt_s`` [s] (module docstring), checking the footprint on the way."""
        stamps, poses = self._path_ns, self._path_poses
        assert stamps is not None and poses is not None
        last = len(stamps) - 1
        # never ahead of the schedule
        reached = progress_at((stamps - stamps[0]) * 1e-9, (self.time_ns - stamps[0]) * 1e-9)
        durations = self._segment_durations()
        u, budget = self._progress, dt_s
        while u < min(reached, last) - 1e-12 and budget > 0.0:
            k = min(int(math.floor(u)), last - 1)
            stop = min(k + 1.0, reached)
            need = (stop - u) * durations[k]
            if need <= budget or durations[k] <= 0.0:
                u, budget = stop, budget - max(need, 0.0)
            else:
                u, budget = u + budget / durations[k], 0.0
        u = min(u, reached)
        if u > reached - 1e-9:  # floating-point remainders: on schedule
            u = reached
        offset = self._offset.copy()
        distance = math.hypot(offset[0], offset[1])
        if distance > 0.0:
            offset[:2] *= max(distance - self._converge * dt_s, 0.0) / distance
        offset[2] = math.copysign(max(abs(offset[2]) - self._converge_turn * dt_s, 0.0), offset[2])
        self._check_collision(self._progress, u, self._offset, offset)
        self._progress, self._offset = u, offset
        self._pose = pose_at(poses, u) + offset

    def _check_collision(self, u0: float, u1: float, offset0: np.ndarray, offset1: np.ndarray) -> None:
        """Check the footprint at poses along the path from progress ``u0`` to ``u1`` (offsets
        interpolated), no more than 2 cm / 2° apart."""
        if self._collided:
            return
        poses = self._path_poses
        assert poses is not None
        cuts = [u0] + [float(k) for k in range(int(math.floor(u0)) + 1, int(math.ceil(u1)))] + [u1]
        samples = [0.0]
        for a, b in zip(cuts, cuts[1:]):
            pa, pb = pose_at(poses, a), pose_at(poses, b)
            n = max(1, math.ceil(math.hypot(*(pb[:2] - pa[:2])) / _COLLISION_SAMPLE_M),
                    math.ceil(abs(pb[2] - pa[2]) / _COLLISION_SAMPLE_RAD))
            samples.extend(a + (b - a) * i / n for i in range(1, n + 1))
        n_offset = max(1, math.ceil(math.hypot(*(offset1[:2] - offset0[:2])) / _COLLISION_SAMPLE_M),
                       math.ceil(abs(offset1[2] - offset0[2]) / _COLLISION_SAMPLE_RAD))
        if len(samples) == 1:
            samples = [u0] * (n_offset + 1)
        span = (u1 - u0) or 1.0
        for i, u in enumerate(samples[1:], start=1):
            fraction = (u - u0) / span if u1 != u0 else i / (len(samples) - 1)
            pose = pose_at(poses, u) + offset0 + fraction * (offset1 - offset0)
            if self.scene.footprint_overlaps(pose[0], pose[1], pose[2], size_m=ROBOT_FOOTPRINT_M):
                self._collided = True
                self.first_collision_ns = self.time_ns
                return
