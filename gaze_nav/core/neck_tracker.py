"""Keeping a gaze point fixed in odom with the neck while the base moves: when to send a new neck
trajectory, and which (pure numpy; used by ``kobian_bridge``).

:class:`NeckTracker` keeps the trajectory last sent and an estimate of the base's twist (from the base
poses it is shown). For the current gaze target it predicts how fast the target's neck angles change
(the angles ``RATE_DELTA_S`` ahead at the current twist) and plans a trajectory
(:func:`~gaze_nav.core.neck_trajectory.plan_neck_trajectory`) from the previous one's position *and
velocity* now, moving with the target at that rate for ``TRACK_S`` and then braking to rest. It sends
one:

- for a new gaze target, at once;
- while the target moves (the base walks or turns), at most every ``TRACK_MIN_PERIOD_S``, when the
  planned target line is more than ``TRACK_TOLERANCE_RAD`` from the target now or ``TRACK_LOOKAHEAD_S``
  ahead, or that long before the trajectory would start braking: small continuous updates, not a new
  stop-and-go target per state tick;
- standing, only for a target more than ``COMMAND_EPSILON_RAD`` from the last one.

A commanded state more than ``NECK_RESYNC_RAD`` from the reported neck angles is abandoned: the next
trajectory starts from the reported angles at rest (a real neck that did not follow; :attr:`resyncs`).
A target within ``LIMIT_SNAP_RAD`` of a joint limit is taken at the limit (no chatter at the limit).
"""

from __future__ import annotations

import math

import numpy as np

from gaze_nav.core.kobian import HeadGeometry, gaze_angles
from gaze_nav.core.neck_trajectory import NeckTrajectory, plan_neck_trajectory
from gaze_nav.geometry import invert, planar_transform, transform_points, yaw_of

__all__ = ["COMMAND_EPSILON_RAD", "LIMIT_SNAP_RAD", "NECK_RESYNC_RAD", "RATE_DELTA_S", "TRACK_LOOKAHEAD_S",
           "TRACK_MIN_PERIOD_S", "TRACK_TOLERANCE_RAD", "NeckTracker"]

#: A standing robot's neck gets a new trajectory only for a target this far [rad] from the last one
#: (0.05°, about a fifth of a pixel at the mock's 277 px focal length).
COMMAND_EPSILON_RAD = math.radians(0.05)
#: While the target moves: a new trajectory when the planned target line is this far [rad] from the
#: target, now or ``TRACK_LOOKAHEAD_S`` ahead (0.2°: 1 cm at 3 m).
TRACK_TOLERANCE_RAD = math.radians(0.2)
#: How far ahead [s] a tracking trajectory is checked against the target's predicted motion; it is also
#: renewed this long before it would start braking.
TRACK_LOOKAHEAD_S = 0.3
#: Tracking updates come at most this often [s] (a new gaze target is sent at once).
TRACK_MIN_PERIOD_S = 0.1
#: The target's rate is estimated from the base pose this far [s] ahead at the current base twist.
RATE_DELTA_S = 0.1
#: A commanded neck state this far [rad] from the reported one is abandoned (module docstring).
NECK_RESYNC_RAD = math.radians(5.0)
#: A target this close [rad] to a joint limit is taken at the limit: a target hovering at the limit (the
#: floor just ahead while walking) would otherwise alternate between clamped and free every update.
LIMIT_SNAP_RAD = math.radians(0.5)


class NeckTracker:
    """The neck trajectories that keep a gaze point fixed (module docstring)."""

    def __init__(self, geometry: HeadGeometry) -> None:
        self.geometry = geometry
        #: The trajectory last sent, or None.
        self.trajectory: NeckTrajectory | None = None
        #: Commanded states abandoned for the reported angles.
        self.resyncs = 0
        self._base: tuple[int, np.ndarray, np.ndarray] | None = None  # (stamp, pose, twist)

    @property
    def base_twist(self) -> np.ndarray:
        """The base twist (vx, vy [m/s], wz [rad/s] in the base frame) between the last two poses shown."""
        return np.zeros(3) if self._base is None else self._base[2].copy()

    def observe_base(self, stamp_ns: int, t_odom_base: np.ndarray) -> None:
        """Show the base pose (4×4) at ``stamp_ns``; the twist is that since the previous newer pose."""
        if self._base is None:
            self._base = (int(stamp_ns), np.array(t_odom_base, dtype=float), np.zeros(3))
            return
        last_ns, last_pose, _ = self._base
        if stamp_ns <= last_ns:
            return
        delta = invert(last_pose) @ t_odom_base
        twist = np.array([delta[0, 3], delta[1, 3], yaw_of(delta[:3, :3])]) / ((stamp_ns - last_ns) * 1e-9)
        twist[np.abs(twist) < 1e-9] = 0.0
        self._base = (int(stamp_ns), np.array(t_odom_base, dtype=float), twist)

    def target_rate(self, t_odom_base: np.ndarray, point_odom: np.ndarray) -> np.ndarray:
        """How fast [rad/s] the (unclamped) neck angles of ``point_odom`` change at the current twist."""
        twist = self.base_twist
        if not np.any(twist):
            return np.zeros(2)
        ahead = t_odom_base @ planar_transform(*(twist * RATE_DELTA_S))
        point = np.asarray(point_odom, dtype=float).reshape(1, 3)
        try:
            now = np.array(gaze_angles(self.geometry, transform_points(invert(t_odom_base), point)[0]))
            later = np.array(gaze_angles(self.geometry, transform_points(invert(ahead), point)[0]))
        except ValueError:
            return np.zeros(2)
        delta = later - now
        delta[0] = math.atan2(math.sin(delta[0]), math.cos(delta[0]))
        return delta / RATE_DELTA_S

    def update(self, now_ns: int, t_odom_base: np.ndarray, point_odom: np.ndarray, goal: tuple[float, float],
               reported: tuple[float, float] | None, new_target: bool) -> NeckTrajectory | None:
        """The trajectory to send now for the target ``point_odom`` whose (clamped) neck angles are ``goal``
        [rad], or None (the current one still does); ``reported``: the neck's reported angles, if known."""
        previous = self.trajectory
        if previous is not None and not new_target and now_ns - previous.start_ns < TRACK_MIN_PERIOD_S * 1e9:
            return None
        if previous is None:
            position = np.array(reported if reported is not None else goal, dtype=float)
            velocity = np.zeros(2)
        else:
            position, velocity, _ = previous.sample(now_ns)
            if reported is not None and np.max(np.abs(position - np.asarray(reported))) > NECK_RESYNC_RAD:
                self.resyncs += 1
                position, velocity = np.array(reported, dtype=float), np.zeros(2)
        goal = np.asarray(goal, dtype=float).copy()
        for j, (low, high) in enumerate((self.geometry.yaw_limits_rad, self.geometry.pitch_limits_rad)):
            if goal[j] > high - LIMIT_SNAP_RAD:
                goal[j] = high + 1e-9  # beyond it: clamped, so its rate is dropped
            elif goal[j] < low + LIMIT_SNAP_RAD:
                goal[j] = low - 1e-9
        trajectory = plan_neck_trajectory(self.geometry, now_ns, position, velocity, goal,
                                          self.target_rate(t_odom_base, point_odom))
        if previous is not None and not new_target and not _drifted(previous, trajectory, now_ns):
            return None
        self.trajectory = trajectory
        return trajectory


def _drifted(previous: NeckTrajectory, candidate: NeckTrajectory, now_ns: int) -> bool:
    """True if ``previous`` no longer follows the target ``candidate`` was planned for (its target and
    rate as the planner kept them: a clamped joint's rate is 0)."""
    rate, old_rate = np.array(candidate.target_rate), np.array(previous.target_rate)
    moving = bool(np.any(rate)) or bool(np.any(old_rate))
    tolerance = TRACK_TOLERANCE_RAD if moving else COMMAND_EPSILON_RAD
    planned = np.array(previous.target) + old_rate * (now_ns - previous.start_ns) * 1e-9
    if np.max(np.abs(planned - np.array(candidate.target))) > tolerance:
        return True
    if np.max(np.abs(old_rate - rate)) * TRACK_LOOKAHEAD_S > tolerance:
        return True
    return moving and now_ns + TRACK_LOOKAHEAD_S * 1e9 >= previous.tracks_until_ns
