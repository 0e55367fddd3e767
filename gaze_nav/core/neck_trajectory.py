"""Smooth neck trajectories: time-optimal, speed- and acceleration-limited, continuous across updates.

Pure numpy. A :class:`NeckTrajectory` is a list of points (``times_s`` from ``start_ns``, positions and
velocities of the two neck joints [rad, rad/s]). Between consecutive points every joint moves with a
constant acceleration (at most ``HeadGeometry.max_accel_rad_s2``), so the cubic Hermite interpolation of
positions and velocities between the points, which is what a joint trajectory controller does with
``positions`` + ``velocities`` (ros2_control's ``joint_trajectory_controller``), reproduces the planned
motion exactly: the points are the phase switches of the profile, not samples of it.

:func:`plan_neck_trajectory` plans from the neck's current position *and velocity* (the previous
trajectory evaluated at the start time, so consecutive trajectories join without a velocity jump) to a
target that may move at a constant rate (``target_rate``: the gaze point kept fixed in odom while the
base walks). Each joint is solved on its own, in the frame moving with the target: a time-optimal
bang-coast-bang profile (accelerate at the limit, coast at the speed limit, brake at the limit) brings
the error and its rate to zero; the joint then moves with the target for ``track_s`` and finally brakes
to rest at the limit, so a neck whose next update does not come stops smoothly instead of at once.
Joint limits: a moving target that would carry a joint (plus its braking distance) beyond its limit is
tracked only until braking ends at the limit; a profile that would still leave the limits falls back
to a static target. A static target (rate 0) gives the classic trapezoidal rest-to-rest move.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaze_nav.core.kobian import HeadGeometry, clamp_angles

__all__ = ["GRID_S", "NeckTrajectory", "TRACK_S", "hermite", "plan_neck_trajectory"]

#: How long [s] a trajectory keeps moving with a moving target before it brakes to rest.
TRACK_S = 1.0
#: Every piece of a trajectory is a whole number of these long [s], so the points of both joints fall
#: on one grid, at least a step apart, and each joint is one constant-acceleration piece between any
#: two consecutive points.
GRID_S = 0.001
#: A moving target's rate is kept at most this fraction of the speed limit (room to converge on it).
_MAX_RATE_FRACTION = 0.8
_EPS = 1e-12


@dataclass(frozen=True)
class NeckTrajectory:
    """A neck trajectory: points at ``start_ns + times_s[k]``; see the module docstring.

    ``times_s`` (K,) start at 0 and increase strictly; ``positions`` and ``velocities`` (K, 2) are
    (yaw, pitch) [rad] and [rad/s]; the last velocity is zero (the neck ends at rest).
    ``target`` is the (clamped) target at the start, ``target_rate`` its planned rate [rad/s],
    ``tracks_until_ns`` when the first joint moving with its target starts braking (0: no moving target).
    """

    start_ns: int
    times_s: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    target: tuple[float, float] = (0.0, 0.0)
    target_rate: tuple[float, float] = (0.0, 0.0)
    tracks_until_ns: int = 0

    def __post_init__(self) -> None:
        times = np.asarray(self.times_s, dtype=float).reshape(-1)
        positions = np.asarray(self.positions, dtype=float).reshape(-1, 2)
        velocities = np.asarray(self.velocities, dtype=float).reshape(-1, 2)
        if times.size == 0 or positions.shape != (times.size, 2) or velocities.shape != (times.size, 2):
            raise ValueError("NeckTrajectory: times (K,), positions and velocities (K, 2), K >= 1")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(positions)) and np.all(np.isfinite(velocities))):
            raise ValueError("NeckTrajectory: times, positions and velocities must be finite")
        if times[0] != 0.0 or np.any(np.diff(times) <= 0.0):
            raise ValueError("NeckTrajectory: times must start at 0 and increase strictly")
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "velocities", velocities)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last point [s]."""
        return float(self.times_s[-1])

    @property
    def end_ns(self) -> int:
        """Absolute time of the last point [ns]."""
        return self.start_ns + int(round(self.duration_s * 1e9))

    def sample(self, time_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(positions, velocities, accelerations)`` (2,) each at ``time_ns`` [ns].

        Before the start: the first point; after the end: the last point, at rest.
        """
        t = (int(time_ns) - self.start_ns) * 1e-9
        if t <= 0.0:
            return self.positions[0].copy(), self.velocities[0].copy(), np.zeros(2)
        if t >= self.duration_s:
            return self.positions[-1].copy(), np.zeros(2), np.zeros(2)
        k = int(np.searchsorted(self.times_s, t, side="right")) - 1
        return hermite(self.times_s[k], self.positions[k], self.velocities[k],
                       self.times_s[k + 1], self.positions[k + 1], self.velocities[k + 1], t)


def hermite(t0: float, p0: np.ndarray, v0: np.ndarray, t1: float, p1: np.ndarray, v1: np.ndarray,
            t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cubic Hermite interpolation between (t0, p0, v0) and (t1, p1, v1) at ``t`` [s]: position,
    velocity and acceleration (what a joint trajectory controller does between two points)."""
    h = t1 - t0
    s = (t - t0) / h
    dp = np.asarray(p1, float) - np.asarray(p0, float)
    v0, v1 = np.asarray(v0, float), np.asarray(v1, float)
    # p(s) = p0 + v0 h s + (3 dp - (2 v0 + v1) h) s^2 + (-2 dp + (v0 + v1) h) s^3
    c2 = 3.0 * dp - (2.0 * v0 + v1) * h
    c3 = -2.0 * dp + (v0 + v1) * h
    position = np.asarray(p0, float) + v0 * h * s + c2 * s * s + c3 * s ** 3
    velocity = v0 + (2.0 * c2 * s + 3.0 * c3 * s * s) / h
    acceleration = (2.0 * c2 + 6.0 * c3 * s) / (h * h)
    return position, velocity, acceleration


def _rest_to_rest(distance: float, u0: float, v_low: float, v_high: float,
                  accel: float) -> list[tuple[float, float]]:
    """Time-optimal ``[(duration [s], velocity at its end), ...]`` (constant acceleration within each)
    from position 0 at velocity ``u0`` to ``distance`` at velocity 0, with velocity in
    ``[v_low, v_high]`` (v_low < 0 < v_high) and ``|acceleration| <= accel``."""
    stop = u0 * abs(u0) / (2.0 * accel)  # where braking at once would stop
    if abs(distance - stop) <= _EPS:
        return [(abs(u0) / accel, 0.0)] if abs(u0) > _EPS else []
    s = 1.0 if distance > stop else -1.0
    dist, u = s * distance, s * u0  # in the direction of travel
    bound = v_high if s > 0 else -v_low
    segments: list[tuple[float, float]] = []
    if u > bound:  # faster than the bound in the direction of travel: brake to it first
        segments.append(((u - bound) / accel, s * bound))
        dist -= (u * u - bound * bound) / (2.0 * accel)
        u = bound
    peak = math.sqrt(max((2.0 * accel * dist + u * u) / 2.0, 0.0))
    if peak <= bound:
        segments.append(((peak - u) / accel, s * peak))
        segments.append((peak / accel, 0.0))
    else:
        segments.append(((bound - u) / accel, s * bound))
        cruise = dist - (bound * bound - u * u) / (2.0 * accel) - bound * bound / (2.0 * accel)
        segments.append((max(cruise, 0.0) / bound, s * bound))
        segments.append((bound / accel, 0.0))
    return [(d, v) for d, v in segments if d > _EPS]


def _on_grid(distance: float, u0: float, v_low: float, v_high: float,
             accel: float) -> list[tuple[float, float]]:
    """:func:`_rest_to_rest` with every piece a whole number of ``GRID_S`` long (the same motion,
    stretched by less than a grid step per piece): a first piece from ``u0``, an optional coasting
    piece and a last piece to rest, the coasting speed solved for the distance; a piece too short for
    the limits after the rounding gets one more grid step. Falls back to the exact profile if that
    does not fit within 1000 steps."""
    exact = _rest_to_rest(distance, u0, v_low, v_high, accel)
    if not exact:
        return []
    g = GRID_S

    def steps(d: float) -> int:
        return max(1, int(math.ceil(d / g - 1e-9)))

    if len(exact) == 1:  # a pure brake: split it so that a speed can be solved for
        n0 = n_last = steps(exact[0][0] / 2.0)
        n_mid = 0
    else:
        n0, n_last = steps(exact[0][0]), steps(exact[-1][0])
        n_mid = steps(sum(d for d, _ in exact[1:-1])) if len(exact) > 2 else 0
    for _ in range(1000):
        t0, t_mid, t_last = n0 * g, n_mid * g, n_last * g
        vp = (distance - u0 * t0 / 2.0) / (t0 / 2.0 + t_mid + t_last / 2.0)
        a0, a_last = abs(vp - u0) / t0, abs(vp) / t_last
        if a0 > accel * (1.0 + 1e-12):
            n0 += 1
        elif a_last > accel * (1.0 + 1e-12) or not (v_low <= vp <= v_high):
            n_mid += 1
        else:
            pieces = [(t0, vp)] + ([(t_mid, vp)] if n_mid else []) + [(t_last, 0.0)]
            return pieces
    return exact


def _pieces(q0: float, v0: float, target: float, rate: float, vmax: float, accel: float,
            limits: tuple[float, float], track_s: float) -> list[tuple[float, float, float]]:
    """One joint's motion as knots ``(t [s], q, v)`` with constant acceleration between consecutive ones."""
    knots = [(0.0, q0, v0)]

    def add(duration_s: float, v_end: float) -> None:
        """Append a constant-acceleration piece of ``duration_s`` [s] ending at ``v_end`` [rad/s]."""
        t, q, v = knots[-1]
        if duration_s <= _EPS:
            return
        v_end = min(max(v_end, -vmax), vmax)
        knots.append((t + duration_s, q + 0.5 * (v + v_end) * duration_s, v_end))

    # in the frame moving with the target, the acceleration is the absolute one (the target's is 0)
    for duration, v_rel in _on_grid(target - q0, v0 - rate, -vmax - rate, vmax - rate, accel):
        add(duration, rate + v_rel)
    if abs(rate) > _EPS:
        converged = knots[-1][0]
        braking_s = math.ceil(abs(rate) / accel / GRID_S - 1e-9) * GRID_S
        brake = rate * braking_s / 2.0  # distance
        room = (limits[1] - brake - target) if rate > 0 else (limits[0] - brake - target)
        until = min(converged + track_s, room / rate if room * rate > 0 else 0.0)
        until = math.floor(until / GRID_S + 1e-9) * GRID_S
        if until < converged:
            raise ValueError("the moving target reaches the joint limit before the joint converges on it")
        add(until - converged, rate)
        add(braking_s, 0.0)
    else:  # on the target (floating-point remainders of the pieces)
        knots[-1] = (knots[-1][0], target, 0.0)
    return knots


def _state(knots: list[tuple[float, float, float]], t: float) -> tuple[float, float]:
    """Position and velocity of a joint's knots at ``t`` [s] (held after the last one)."""
    for (t0, q0, v0), (t1, q1, v1) in zip(knots, knots[1:]):
        if t0 <= t <= t1:
            if t == t1:
                return q1, v1
            dt = t - t0
            a = (v1 - v0) / (t1 - t0)
            return q0 + v0 * dt + 0.5 * a * dt * dt, v0 + a * dt
    return knots[-1][1], knots[-1][2]


def _extremes(knots: list[tuple[float, float, float]]) -> tuple[float, float]:
    """Lowest and highest position a joint's knots reach."""
    values = [q for _, q, _ in knots]
    for (t0, q0, v0), (t1, _, v1) in zip(knots, knots[1:]):
        if v0 * v1 < 0.0:  # turns within the piece
            a = (v1 - v0) / (t1 - t0)
            values.append(q0 - v0 * v0 / (2.0 * a))
    return min(values), max(values)


def _knot_times_ns(joints: list[list[tuple[float, float, float]]]) -> list[int]:
    """The trajectory's point times [ns]: every joint's switch times (on the ``GRID_S`` grid)."""
    step_ns = int(round(GRID_S * 1e9))
    return sorted({int(round(t / GRID_S)) * step_ns for knots in joints for t, _, _ in knots})


def plan_neck_trajectory(geometry: HeadGeometry, start_ns: int, position: np.ndarray, velocity: np.ndarray,
                         target: np.ndarray, target_rate: np.ndarray | None = None,
                         track_s: float = TRACK_S) -> NeckTrajectory:
    """Plan from ``position``/``velocity`` (2,) [rad, rad/s] at ``start_ns`` to ``target`` (2,) [rad]
    moving at ``target_rate`` (2,) [rad/s] (None: static), within ``geometry``'s joint limits, speed
    limit and acceleration limit (module docstring). The target is clamped to the joint limits; a
    rate towards a limit the target already sits at is dropped. Raises ``ValueError`` for non-finite input.
    """
    position = np.asarray(position, dtype=float).reshape(2)
    velocity = np.asarray(velocity, dtype=float).reshape(2)
    rate = np.zeros(2) if target_rate is None else np.asarray(target_rate, dtype=float).reshape(2)
    raw = np.asarray(target, dtype=float).reshape(2)
    if not (np.all(np.isfinite(position)) and np.all(np.isfinite(velocity)) and np.all(np.isfinite(rate))):
        raise ValueError("plan_neck_trajectory: position, velocity and rate must be finite")
    yaw, pitch, _ = clamp_angles(geometry, float(raw[0]), float(raw[1]))
    goal = np.array([yaw, pitch])
    vmax, accel = float(geometry.max_speed_rad_s), float(geometry.max_accel_rad_s2)
    limits = (geometry.yaw_limits_rad, geometry.pitch_limits_rad)
    rate = np.clip(rate, -_MAX_RATE_FRACTION * vmax, _MAX_RATE_FRACTION * vmax)
    rate[goal != raw] = 0.0  # clamped: the target sits at a limit
    velocity = np.clip(velocity, -vmax, vmax)
    joints = []
    for j in range(2):
        pieces = None
        if rate[j] != 0.0:
            try:
                pieces = _pieces(position[j], velocity[j], goal[j], rate[j], vmax, accel, limits[j], track_s)
                low, high = _extremes(pieces)
                if low < limits[j][0] - 1e-9 or high > limits[j][1] + 1e-9:
                    pieces = None
            except ValueError:
                pieces = None
            if pieces is None:
                rate[j] = 0.0
        if pieces is None:
            pieces = _pieces(position[j], velocity[j], goal[j], 0.0, vmax, accel, limits[j], track_s)
        joints.append(pieces)
    switch_ns = _knot_times_ns(joints)
    times = np.array(switch_ns, dtype=float) * 1e-9
    states = np.array([[_state(knots, t) for knots in joints] for t in times])  # (K, 2 joints, 2)
    positions, velocities = states[:, :, 0], states[:, :, 1]
    velocities[-1] = 0.0
    positions[-1, rate == 0.0] = goal[rate == 0.0]
    # A start too close to a limit at too high a speed towards it cannot brake in time (the previous plan
    # braked there, so only rounding or a foreign start state gets here): the neck stops at the limit.
    for j, (low, high) in enumerate(limits):
        outside = (positions[:, j] < low) | (positions[:, j] > high)
        positions[:, j] = np.clip(positions[:, j], low, high)
        velocities[outside, j] = 0.0
    braking = [joints[j][-2][0] for j in range(2) if rate[j] != 0.0 and len(joints[j]) >= 2]
    tracks_until_ns = int(start_ns) + int(round(min(braking) * 1e9)) if braking else 0
    return NeckTrajectory(int(start_ns), times, positions, velocities, (float(goal[0]), float(goal[1])),
                          (float(rate[0]), float(rate[1])), tracks_until_ns)
