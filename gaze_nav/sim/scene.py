"""The simulated room as ray-castable geometry, with a surface-fixed texture and footprint ground truth.

Pure numpy (+ ``cv2.remap`` as a fast bilinear lookup). Primitives:

* the room: a closed axis-aligned box (floor z = 0, four walls, ceiling at ``wall_height_m``); rays are
  cast from inside it, so every ray ends on a textured surface at a finite range;
* boxes with yaw (scenario boxes, and the legs, seat and back of chairs): slab test in the box frame;
* vertical cylinders standing on the floor: side quadric plus top cap.

Each obstacle is culled with its bounding sphere, then each of its parts (a chair's legs, seat and
back) with its own on the surviving rays, before the exact test: small obstacles cost little. Rays
are handled as separate x/y/z component arrays (faster than (N, 3) in numpy).

**Texture.** Every surface point carries a deterministic grey value that depends only on the surface
and the point's 2-D coordinates on it (metres in the face's own frame), never on the viewer: the left
and right cameras see the same value at the same point, so block matching finds the true disparity.
It is a sum of four octaves of bilinear value noise on random 256 × 256 lattices with cells of 1.1,
2.3, 4.7 and 9.7 cm (incommensurate, so the sum does not repeat at any practical scale; each surface
also gets its own random offset), added to a per-surface albedo with a fixed "shading" per face
orientation. Optionally (``pixel_angle_rad`` > 0) octaves finer than about two pixels at the hit's
range are faded out — a cheap mip-mapping that keeps far surfaces from aliasing into noise that would
differ between the two views. A 15 × 15 block then holds several texture features from 0.5 m to 6 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from gaze_nav.sim.scenario import Scenario

#: Robot height [m] (KOBIAN is 1.4 m tall): obstacles entirely above it are not collisions.
ROBOT_HEIGHT_M = 1.4
#: Side of the robot's square footprint [m] (paper: about 60 × 60 cm).
ROBOT_FOOTPRINT_M = 0.60

_TEXTURE_SEED = 0x6A2E5
_LATTICE_SIZE = 256
_OCTAVE_CELLS_M = (0.011, 0.023, 0.047, 0.097)
_OCTAVE_AMPLITUDES = (0.8, 1.0, 1.0, 0.8)
_TEXTURE_CONTRAST = 0.55
_LIGHT_DIRECTION = np.array([0.35, 0.55, 1.0]) / np.linalg.norm([0.35, 0.55, 1.0])
_EPS = 1e-9
# the two in-face coordinates for a face whose normal is along axis k
_IN_FACE_AXES = ((1, 2), (0, 2), (0, 1))


@dataclass(frozen=True, eq=False)
class RayHits:
    """Result of :meth:`Scene.cast` for N rays ``origin + t * direction``.

    ``depth_t`` (N,): the ray parameter of the hit (the range [m] for unit directions; ``inf`` for a
    miss); ``points`` (N, 3) [m] in odom (NaN for a miss); ``texture`` (N,) grey value in [0, 1];
    ``surface`` (N,) surface id (-1 for a miss); ``obstacle`` (N,) index into
    ``scenario.obstacles`` or -1 for the room (and for misses).
    """

    depth_t: np.ndarray
    points: np.ndarray
    texture: np.ndarray
    surface: np.ndarray
    obstacle: np.ndarray


@dataclass(frozen=True, eq=False)
class _Box:
    center: np.ndarray  # (3,) odom
    half: np.ndarray  # (3,) half sizes
    rotation: np.ndarray  # (3,3) odom-from-box
    obstacle: int
    surface0: int  # id of face (axis 0, low side); face id = surface0 + 2 * axis + high

    @property
    def sphere_center(self) -> np.ndarray:
        """Centre of the bounding sphere [m]."""
        return self.center

    @property
    def sphere_radius(self) -> float:
        """Radius of the bounding sphere [m]."""
        return float(np.linalg.norm(self.half)) + 1e-6


@dataclass(frozen=True, eq=False)
class _Cylinder:
    x: float
    y: float
    radius: float
    height: float
    obstacle: int
    surface0: int  # side = surface0, top cap = surface0 + 1

    @property
    def sphere_center(self) -> np.ndarray:
        """Centre of the bounding sphere [m]."""
        return np.array([self.x, self.y, self.height / 2.0])

    @property
    def sphere_radius(self) -> float:
        """Radius of the bounding sphere [m]."""
        return math.hypot(self.radius, self.height / 2.0) + 1e-6


@dataclass(frozen=True, eq=False)
class _Group:
    center: np.ndarray  # bounding sphere
    radius: float
    boxes: tuple[int, ...]
    cylinders: tuple[int, ...]


class Scene:
    """Ray-castable room built from a :class:`Scenario` (use :meth:`from_scenario`)."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        cx, cy = scenario.room_center_m
        sx, sy = scenario.room_size_m
        self._room_lo = np.array([cx - sx / 2.0, cy - sy / 2.0, 0.0])
        self._room_hi = np.array([cx + sx / 2.0, cy + sy / 2.0, scenario.wall_height_m])
        albedo: list[float] = []
        # room faces: x walls, y walls, floor (low z) and ceiling (high z)
        albedo += [0.60, 0.64, 0.58, 0.66, 0.42, 0.78]
        self._boxes: list[_Box] = []
        self._cylinders: list[_Cylinder] = []
        groups: list[_Group] = []
        for index, obstacle in enumerate(scenario.obstacles):
            base = obstacle.albedo if obstacle.albedo is not None else _default_albedo(index)
            box_ids, cyl_ids = [], []
            if obstacle.type == "cylinder":
                cyl_ids.append(len(self._cylinders))
                self._cylinders.append(
                    _Cylinder(
                        obstacle.center_m[0], obstacle.center_m[1], obstacle.radius_m,
                        obstacle.size_m[2], index, len(albedo),
                    )
                )
                albedo += [base * 0.85, base * _shade(np.array([0.0, 0.0, 1.0]))]
            for centre, size, yaw in obstacle.boxes():
                c, s = math.cos(yaw), math.sin(yaw)
                rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
                box_ids.append(len(self._boxes))
                self._boxes.append(_Box(centre, size / 2.0, rotation, index, len(albedo)))
                for axis in range(3):
                    for sign in (-1.0, 1.0):
                        albedo.append(base * _shade(sign * rotation[:, axis]))
            groups.append(
                _Group(
                    np.asarray(obstacle.center_m, dtype=float),
                    0.5 * float(np.linalg.norm(obstacle.size_m)) + 1e-3,
                    tuple(box_ids),
                    tuple(cyl_ids),
                )
            )
        self._groups = groups
        self._albedo = np.clip(np.asarray(albedo), 0.0, 1.0)
        rng = np.random.default_rng(_TEXTURE_SEED)
        self._offsets = rng.uniform(0.0, 100.0, size=(len(albedo), 2))
        self._lattices = rng.random((len(_OCTAVE_CELLS_M), _LATTICE_SIZE, _LATTICE_SIZE), dtype=np.float32)

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Scene:
        """The scene of a scenario."""
        return cls(scenario)

    @property
    def surface_count(self) -> int:
        """Number of distinct textured surfaces (room faces, box faces, cylinder sides and caps)."""
        return len(self._albedo)

    # ------------------------------------------------------------------------------------ ray casting
    def raycast(
        self, origins: np.ndarray, directions: np.ndarray, pixel_angle_rad: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cast rays ``origins + t * directions`` (origins (N,3) or (3,); directions (N,3)) [m].

        Returns ``(depth_t (N,), hit_points (N,3), texture (N,) in [0, 1])``; see :meth:`cast`.
        """
        hits = self.cast(origins, directions, pixel_angle_rad)
        return hits.depth_t, hits.points, hits.texture

    def cast(self, origins: np.ndarray, directions: np.ndarray, pixel_angle_rad: float = 0.0) -> RayHits:
        """Cast rays and return the full :class:`RayHits` (with surface and obstacle ids).

        ``pixel_angle_rad``: angular size of one pixel, to fade texture octaves finer than about two
        pixels at the hit's range (0: full-detail texture).
        """
        d = np.asarray(directions, dtype=float)
        if d.ndim != 2 or d.shape[1] != 3:
            raise ValueError(f"directions must be (N, 3), got {d.shape}")
        n = d.shape[0]
        o = np.asarray(origins, dtype=float)
        if o.shape == (3,):
            common = True
        elif o.shape == (n, 3):
            common = bool(np.all(o == o[:1]))
        else:
            raise ValueError(f"origins must be (3,) or ({n}, 3), got {o.shape}")
        d_rows = np.ascontiguousarray(d.T)  # (3, N): contiguous components
        norm = np.sqrt(d_rows[0] * d_rows[0] + d_rows[1] * d_rows[1] + d_rows[2] * d_rows[2])
        if not (np.all(np.isfinite(norm)) and np.all(norm > 0.0)):
            raise ValueError("directions must be finite and non-zero")
        dx, dy, dz = d_rows / norm
        if common:  # scalars broadcast: no per-ray origin arrays to build and gather
            o1 = o.reshape(-1, 3)[0]
            ox, oy, oz = (float(c) for c in o1)
        else:
            o1 = None
            ox, oy, oz = np.ascontiguousarray(o.T)
        dist, surface, u, v = self._cast_room(o1, ox, oy, oz, dx, dy, dz)
        obstacle = np.full(n, -1, dtype=np.int64)
        for gi, group in enumerate(self._groups):
            idx = np.nonzero(_sphere_mask(ox, oy, oz, dx, dy, dz, dist, group.center, group.radius))[0]
            if idx.size == 0:
                continue
            group_o = (ox, oy, oz) if o1 is not None else (ox[idx], oy[idx], oz[idx])
            group_d = (dx[idx], dy[idx], dz[idx])
            best = dist[idx]
            parts = [(self._cast_box, self._boxes[bi]) for bi in group.boxes]
            parts += [(self._cast_cylinder, self._cylinders[ci]) for ci in group.cylinders]
            for intersect, part in parts:
                # a second, tighter cull per part (chair legs are thin) on the group's rays
                near = _sphere_mask(*group_o, *group_d, best, part.sphere_center, part.sphere_radius)
                keep = np.nonzero(near)[0]
                if keep.size == 0:
                    continue
                part_o = group_o if o1 is not None else tuple(a[keep] for a in group_o)
                t, fid, fu, fv = intersect(part, *part_o, *(a[keep] for a in group_d))
                closer = t < best[keep]
                if np.any(closer):
                    pos = keep[closer]
                    best[pos] = t[closer]
                    sel = idx[pos]
                    dist[sel], surface[sel], u[sel], v[sel] = t[closer], fid[closer], fu[closer], fv[closer]
                    obstacle[sel] = gi
        hit = np.isfinite(dist)
        points = np.empty((n, 3))
        with np.errstate(invalid="ignore"):
            for k, (oa, da) in enumerate(((ox, dx), (oy, dy), (oz, dz))):
                points[:, k] = oa + dist * da
        texture = np.zeros(n)
        if hit.all():
            footprint = dist * pixel_angle_rad if pixel_angle_rad > 0.0 else None
            texture = self._texture(surface, u, v, footprint)
        else:
            points[~hit] = np.nan
            if np.any(hit):
                footprint = dist[hit] * pixel_angle_rad if pixel_angle_rad > 0.0 else None
                texture[hit] = self._texture(surface[hit], u[hit], v[hit], footprint)
            surface = np.where(hit, surface, -1)
        return RayHits(dist / norm, points, texture, surface, obstacle)

    def _cast_room(self, o1, ox, oy, oz, dx, dy, dz):
        """Exit of rays from inside the room box: (dist (inf from outside), surface id, u, v).

        ``o1`` is the common origin (3,) of all rays, or None when each ray has its own (``ox``...).
        """
        lo, hi = self._room_lo, self._room_hi
        if o1 is not None:
            inside = bool(np.all(o1 >= lo) and np.all(o1 <= hi))
            origin = o1
        else:
            inside = (
                (ox >= lo[0]) & (ox <= hi[0]) & (oy >= lo[1]) & (oy <= hi[1]) & (oz >= lo[2]) & (oz <= hi[2])
            )
            origin = (ox, oy, oz)
        with np.errstate(divide="ignore", invalid="ignore"):
            # |.| turns the -inf of a ray parallel to a face (d = -0.0) into +inf; elsewhere t >= 0 inside
            tx, ty, tz = (
                np.abs(np.where(da >= 0.0, hi[k] - origin[k], lo[k] - origin[k]) / da)
                for k, da in enumerate((dx, dy, dz))
            )
        txy = np.minimum(tx, ty)
        dist = np.minimum(txy, tz)
        axis = np.where(tz < txy, 2, np.where(ty < tx, 1, 0))
        dist = np.where(inside, dist, np.inf)
        surface = np.where(axis == 2, 4 + (dz > 0.0), np.where(axis == 1, 2 + (dy > 0.0), 0 + (dx > 0.0)))
        with np.errstate(invalid="ignore"):
            px, py, pz = ox + dist * dx, oy + dist * dy, oz + dist * dz
        # in-face coordinates: walls x (axis 0) -> (y, z); walls y -> (x, z); floor/ceiling -> (x, y)
        u = np.where(axis == 0, py, px)
        v = np.where(axis == 2, py, pz)
        return dist, surface, u, v

    @staticmethod
    def _cast_box(box: _Box, ox, oy, oz, dx, dy, dz):
        """Entry of rays into a yawed box: (dist (inf for a miss), surface id, u, v) in local coords."""
        r = box.rotation
        px, py, pz = ox - box.center[0], oy - box.center[1], oz - box.center[2]
        # local = R^T (p - c); R is a rotation about z only
        lo = (r[0, 0] * px + r[1, 0] * py, r[0, 1] * px + r[1, 1] * py, pz)
        ld = (r[0, 0] * dx + r[1, 0] * dy, r[0, 1] * dx + r[1, 1] * dy, dz)
        n = dx.shape[0]
        t_near = np.full(n, -np.inf)
        t_far = np.full(n, np.inf)
        axis = np.zeros(n, dtype=np.int64)
        with np.errstate(divide="ignore", invalid="ignore"):
            for k in range(3):
                inv = 1.0 / ld[k]
                t1 = (-box.half[k] - lo[k]) * inv
                t2 = (box.half[k] - lo[k]) * inv
                tmin = np.fmin(t1, t2)
                tmax = np.fmax(t1, t2)
                parallel = ld[k] == 0.0
                outside = parallel & (np.abs(lo[k]) > box.half[k])
                tmin = np.where(parallel, -np.inf, tmin)
                tmax = np.where(parallel, np.where(outside, -np.inf, np.inf), tmax)
                larger = tmin > t_near
                axis = np.where(larger, k, axis)
                t_near = np.maximum(t_near, tmin)
                t_far = np.minimum(t_far, tmax)
        hit = (t_near <= t_far) & (t_near > _EPS)
        dist = np.where(hit, t_near, np.inf)
        d_axis = np.where(axis == 2, ld[2], np.where(axis == 1, ld[1], ld[0]))
        surface = box.surface0 + 2 * axis + (d_axis < 0.0)  # entering from the high side if moving down
        local = [lo[k] + dist * ld[k] for k in range(3)]
        u = np.where(axis == 0, local[1], local[0])
        v = np.where(axis == 2, local[1], local[2])
        return dist, surface.astype(np.int64), u, v

    @staticmethod
    def _cast_cylinder(cyl: _Cylinder, ox, oy, oz, dx, dy, dz):
        """First hit of rays on a vertical cylinder (side or top cap): (dist, surface id, u, v)."""
        px, py = ox - cyl.x, oy - cyl.y
        a = dx * dx + dy * dy
        b = px * dx + py * dy
        c = px * px + py * py - cyl.radius**2
        disc = b * b - a * c
        with np.errstate(divide="ignore", invalid="ignore"):
            t_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
            z_side = oz + t_side * dz
            side_ok = (disc >= 0.0) & (a > 0.0) & (t_side > _EPS) & (z_side >= 0.0) & (z_side <= cyl.height)
            t_cap = (cyl.height - oz) / dz
            cx_, cy_ = px + t_cap * dx, py + t_cap * dy
            cap_ok = (dz < 0.0) & (t_cap > _EPS) & (cx_ * cx_ + cy_ * cy_ <= cyl.radius**2)
        t_side = np.where(side_ok, t_side, np.inf)
        t_cap = np.where(cap_ok, t_cap, np.inf)
        use_cap = t_cap < t_side
        dist = np.minimum(t_side, t_cap)
        with np.errstate(invalid="ignore"):
            sx, sy = px + t_side * dx, py + t_side * dy
            u = np.where(use_cap, cx_, cyl.radius * np.arctan2(sy, sx))
            v = np.where(use_cap, cy_, z_side)
        surface = cyl.surface0 + use_cap.astype(np.int64)
        return dist, surface, u, v

    def _texture(self, surface: np.ndarray, u: np.ndarray, v: np.ndarray, footprint_m) -> np.ndarray:
        """Grey value in [0, 1] of surface points: albedo + multi-octave value noise (see module doc)."""
        u = (u + self._offsets[surface, 0]).astype(np.float32)
        v = (v + self._offsets[surface, 1]).astype(np.float32)
        n = u.shape[0]
        inv_footprint = None
        if footprint_m is not None:
            inv_footprint = (1.0 / np.maximum(footprint_m, 1e-9)).astype(np.float32)
        width = _LATTICE_SIZE
        rows = -(-n // width)
        gx = np.zeros(rows * width, dtype=np.float32)
        gy = np.zeros(rows * width, dtype=np.float32)
        detail = np.zeros(n, dtype=np.float32)
        for k, (cell, amplitude) in enumerate(zip(_OCTAVE_CELLS_M, _OCTAVE_AMPLITUDES)):
            # lattice coordinates, wrapped into [0, 256)
            for src, dst in ((u, gx), (v, gy)):
                g = src * np.float32(1.0 / cell)
                dst[:n] = g - np.float32(_LATTICE_SIZE) * np.floor(g * np.float32(1.0 / _LATTICE_SIZE))
            sample = cv2.remap(
                self._lattices[k], gx.reshape(rows, width), gy.reshape(rows, width),
                cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP,
            ).reshape(-1)[:n]
            sample -= 0.5
            if inv_footprint is None:
                detail += np.float32(amplitude) * sample
            else:
                weight = np.clip(np.float32(cell) * inv_footprint - np.float32(1.0), 0.0, 1.0)
                detail += np.float32(amplitude) * weight * sample
        return np.clip(self._albedo[surface] + _TEXTURE_CONTRAST * detail, 0.0, 1.0)

    # ------------------------------------------------------------------------------------ ground truth
    def footprint_overlaps(self, x: float, y: float, yaw: float, size_m: float = ROBOT_FOOTPRINT_M) -> bool:
        """True when the robot's square footprint (side ``size_m`` [m], centred at ``(x, y)``, heading
        ``yaw`` [rad]) overlaps an obstacle's footprint or reaches a wall.

        Obstacles whose bottom is above :data:`ROBOT_HEIGHT_M` do not count.
        """
        half = size_m / 2.0
        c, s = math.cos(yaw), math.sin(yaw)
        corners = np.array([[half, half], [-half, half], [-half, -half], [half, -half]])
        corners = corners @ np.array([[c, -s], [s, c]]).T + (x, y)
        if np.any(corners < self._room_lo[:2]) or np.any(corners > self._room_hi[:2]):
            return True
        for obstacle in self.scenario.obstacles:
            if obstacle.bottom_m >= ROBOT_HEIGHT_M:
                continue
            if obstacle.type == "cylinder":
                # closest point of the square (robot frame) to the circle centre
                rel = np.asarray(obstacle.center_m[:2]) - (x, y)
                local = np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]])
                nearest = np.clip(local, -half, half)
                if float(np.hypot(*(local - nearest))) <= obstacle.radius_m:
                    return True
            elif _rectangles_overlap(corners, obstacle.footprint_corners()):
                return True
        return False

    def footprint_mask(self, xy: np.ndarray) -> np.ndarray:
        """Ground-truth occupancy of floor points ``xy`` (N,2) [m]: True inside an obstacle's footprint
        (obstacles lower than :data:`ROBOT_HEIGHT_M` at their bottom) or outside the walls."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        mask = np.any(xy < self._room_lo[:2], axis=1) | np.any(xy > self._room_hi[:2], axis=1)
        for obstacle in self.scenario.obstacles:
            if obstacle.bottom_m >= ROBOT_HEIGHT_M:
                continue
            rel = xy - np.asarray(obstacle.center_m[:2])
            if obstacle.type == "cylinder":
                mask |= np.einsum("ij,ij->i", rel, rel) <= obstacle.radius_m**2
            else:
                c, s = math.cos(obstacle.yaw_rad), math.sin(obstacle.yaw_rad)
                lx = c * rel[:, 0] + s * rel[:, 1]
                ly = -s * rel[:, 0] + c * rel[:, 1]
                mask |= (np.abs(lx) <= obstacle.size_m[0] / 2.0) & (np.abs(ly) <= obstacle.size_m[1] / 2.0)
        return mask


def _default_albedo(index: int) -> float:
    """A deterministic, well-spread albedo in [0.28, 0.72] for obstacle ``index``."""
    return 0.28 + 0.44 * ((0.618034 * (index + 1)) % 1.0)


def _shade(normal: np.ndarray) -> float:
    """View-independent brightness factor of a face with outward ``normal`` (fixed light)."""
    return 0.7 + 0.3 * max(float(np.dot(normal, _LIGHT_DIRECTION)), 0.0)


def _sphere_mask(ox, oy, oz, dx, dy, dz, limit, center: np.ndarray, radius: float) -> np.ndarray:
    """Rays (unit directions; origins scalars or per ray) that may meet the sphere before ``limit``."""
    cx, cy, cz = center[0] - ox, center[1] - oy, center[2] - oz
    tca = dx * cx + dy * cy + dz * cz
    d2 = (cx * cx + cy * cy + cz * cz) - tca * tca
    return (d2 <= radius * radius) & (tca > -radius) & (tca - radius < limit)


def _rectangles_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex quadrilaterals (4,2) (touching counts as overlap)."""
    for poly in (a, b):
        for i in range(4):
            edge = poly[(i + 1) % 4] - poly[i]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


__all__ = ["ROBOT_FOOTPRINT_M", "ROBOT_HEIGHT_M", "RayHits", "Scene"]
