"""Timed walking paths: projection onto a path, re-anchoring at the robot, material-change tests.

Pure numpy. A path is ``times_s`` (N,) non-decreasing [s] after a start time and ``poses`` (N, 3) =
x [m], y [m], yaw [rad] in odom, straight segments between consecutive poses (x, y and yaw
interpolated linearly in time along a segment).

- :func:`project`: the point of a path nearest to a pose (position, plus heading weighted by
  ``yaw_weight_m`` metres per radian so that turns in place are told apart), as a progress
  ``u = segment index + fraction``.
- :func:`reanchor`: the path as it should be handed to a walking controller *now*: starting at the
  robot's current pose and joining the path at the pose after the robot's projection; times re-timed
  from now with the path's own segment durations (the part of the segment the robot has covered is
  dropped), so a path planned on an older pose neither makes the robot rush to catch up with its old
  schedule nor walk back to where the plan started.
- :func:`deviation`: how much two paths differ over the next ``horizon_s`` seconds: the largest
  lateral distance of either path's stretch from the other's polyline, and the largest heading
  difference at equal times.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["YAW_WEIGHT_M", "deviation", "pose_at", "project", "reanchor", "stretch"]

#: Metres a radian of heading difference counts as when projecting a pose onto a path (about the
#: footprint's half width: a quarter turn weighs like half a metre).
YAW_WEIGHT_M = 0.3
#: Spacing [m] of the points a stretch of path is compared at.
_SAMPLE_M = 0.02


def _wrap(angle: np.ndarray | float) -> np.ndarray | float:
    return np.arctan2(np.sin(angle), np.cos(angle))


def pose_at(poses: np.ndarray, u: float) -> np.ndarray:
    """Pose (3,) at progress ``u`` (segment index + fraction, clipped to the path)."""
    poses = np.asarray(poses, dtype=float)
    if len(poses) == 1:
        return poses[0].copy()
    u = min(max(float(u), 0.0), len(poses) - 1.0)
    k = min(int(math.floor(u)), len(poses) - 2)
    f = u - k
    return poses[k] + f * (poses[k + 1] - poses[k])


def time_at(times_s: np.ndarray, u: float) -> float:
    """Path time [s] at progress ``u``."""
    times = np.asarray(times_s, dtype=float)
    if len(times) == 1:
        return float(times[0])
    u = min(max(float(u), 0.0), len(times) - 1.0)
    k = min(int(math.floor(u)), len(times) - 2)
    return float(times[k] + (u - k) * (times[k + 1] - times[k]))


def progress_at(times_s: np.ndarray, t_s: float) -> float:
    """Progress ``u`` the path's schedule reaches at path time ``t_s`` (0 before, N - 1 after)."""
    times = np.asarray(times_s, dtype=float)
    if len(times) == 1 or t_s <= times[0]:
        return 0.0
    if t_s >= times[-1]:
        return len(times) - 1.0
    k = int(np.searchsorted(times, t_s, side="right")) - 1
    span = times[k + 1] - times[k]
    return k + ((t_s - times[k]) / span if span > 0 else 1.0)


def project(poses: np.ndarray, pose: np.ndarray, max_u: float | None = None,
            yaw_weight_m: float = YAW_WEIGHT_M) -> tuple[float, float]:
    """``(u, distance)``: the progress of the path point nearest to ``pose`` (x, y, yaw) and its
    weighted distance [m] (module docstring); only progress ``<= max_u`` (None: the whole path).
    The earliest of equally near points wins."""
    poses = np.asarray(poses, dtype=float)
    pose = np.asarray(pose, dtype=float)
    if len(poses) == 1:
        return 0.0, float(math.hypot(*(pose[:2] - poses[0, :2])))
    last = len(poses) - 1 if max_u is None else min(max(max_u, 0.0), len(poses) - 1.0)
    best_u, best_d = 0.0, math.inf
    for k in range(min(int(math.ceil(last)), len(poses) - 1)):
        a, b = poses[k], poses[k + 1]
        delta = b - a
        rel = pose - a
        rel[2] = _wrap(rel[2])
        w2 = yaw_weight_m * yaw_weight_m
        denom = delta[0] ** 2 + delta[1] ** 2 + w2 * delta[2] ** 2
        f = 0.0 if denom <= 0.0 else (rel[0] * delta[0] + rel[1] * delta[1] + w2 * rel[2] * delta[2]) / denom
        f = min(max(f, 0.0), min(1.0, last - k))
        diff = rel - f * delta
        d = math.sqrt(diff[0] ** 2 + diff[1] ** 2 + w2 * _wrap(diff[2]) ** 2)
        if d < best_d - 1e-12:
            best_u, best_d = k + f, d
    return best_u, best_d


def reanchor(times_s: np.ndarray, poses: np.ndarray, elapsed_s: float,
             current: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The path re-anchored at the robot's ``current`` pose (3,) ``elapsed_s`` [s] after the path's t = 0:
    ``(times_s, poses)`` with t = 0 now at ``current`` (module docstring). The projection looks at the
    path up to where its schedule is 2 s after ``elapsed_s`` (a robot ahead of a slow plan is found too).
    An empty path stays empty."""
    times = np.asarray(times_s, dtype=float).reshape(-1)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    current = np.asarray(current, dtype=float).reshape(3)
    if times.size == 0:
        return times.copy(), poses.copy()
    u, _ = project(poses, current, max_u=progress_at(times, max(elapsed_s, 0.0) + 2.0))
    t_u = time_at(times, u)
    nxt = int(math.floor(u)) + 1
    if nxt < len(times) and times[nxt] - t_u < 1e-3:  # on (or within 1 ms of) that pose already
        nxt += 1
    out_times = np.concatenate([[0.0], times[nxt:] - t_u])
    out_poses = np.vstack([current.reshape(1, 3), poses[nxt:]])
    # continue from the robot's heading (no full turn for a path yaw 2 pi away)
    out_poses[:, 2] = np.unwrap(out_poses[:, 2])
    return out_times, out_poses


def stretch(times_s: np.ndarray, poses: np.ndarray, horizon_s: float) -> np.ndarray:
    """Points (M, 2) along the first ``horizon_s`` [s] of the path, at most 2 cm apart (M >= 1)."""
    times = np.asarray(times_s, dtype=float)
    poses = np.asarray(poses, dtype=float)
    end_u = progress_at(times, times[0] + horizon_s)
    points = [poses[0, :2]]
    for k in range(int(math.ceil(end_u))):
        f_end = min(1.0, end_u - k)
        a, b = poses[k, :2], poses[k + 1, :2]
        n = max(1, int(math.ceil(np.linalg.norm(b - a) * f_end / _SAMPLE_M)))
        points.extend(a + (b - a) * (f_end * i / n) for i in range(1, n + 1))
    return np.array(points)


def _distance_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance [m] of each of ``points`` (M, 2) from the polyline ``line`` (L, 2)."""
    if len(line) == 1:
        return np.linalg.norm(points - line[0], axis=1)
    a, b = line[:-1], line[1:]
    ab = b - a
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
    rel = points[:, None, :] - a[None, :, :]
    f = np.clip(np.sum(rel * ab[None], axis=2) / length2[None], 0.0, 1.0)
    nearest = a[None] + f[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None, :] - nearest, axis=2), axis=1)


def deviation(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray],
              horizon_s: float) -> tuple[float, float]:
    """``(lateral [m], heading [rad])`` difference of two paths ``(times_s, poses)`` (both timed from
    the same t = 0) over the next ``horizon_s`` [s] (module docstring)."""
    sa, sb = stretch(*a, horizon_s), stretch(*b, horizon_s)
    lateral = max(float(_distance_to_polyline(sa, sb).max()), float(_distance_to_polyline(sb, sa).max()))
    heading = 0.0
    for t in np.linspace(0.0, horizon_s, 13):
        ya = pose_at(a[1], progress_at(a[0], t))[2]
        yb = pose_at(b[1], progress_at(b[0], t))[2]
        heading = max(heading, abs(float(_wrap(ya - yb))))
    return lateral, heading
