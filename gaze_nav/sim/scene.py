"""The simulated room as ray-castable geometry, with a surface-fixed texture and footprint ground truth.

Pure numpy; the rays are cast by a compiled kernel (:mod:`gaze_nav.sim.caster`). Primitives:

* the room: a closed axis-aligned box (floor z = 0, four walls, ceiling at ``wall_height_m``); rays are
  cast from inside it, so every ray ends on a textured surface at a finite range;
* boxes with yaw (scenario boxes, and the legs, seat and back of chairs): slab test in the box frame;
* vertical cylinders standing on the floor: side quadric plus top cap.

Each ray tests an obstacle's bounding sphere first, then the bounding sphere of each of its parts (a
chair's legs, seat and back), then the exact primitive; an obstacle that is farther than the nearest
hit so far is skipped at the sphere: small obstacles cost little.

**Texture.** Every surface point carries a deterministic grey value that depends only on the surface
and the point's 2-D coordinates on it (metres in the face's own frame), never on the viewer: the left
and right cameras see the same value at the same point, so block matching finds the true disparity.
It is a sum of four octaves of bilinear value noise on random 256 × 256 lattices with cells of 1.1,
2.3, 4.7 and 9.7 cm (incommensurate, so the sum does not repeat at any practical scale; each surface
also gets its own random offset), added to a per-surface albedo with a fixed "shading" per face
orientation. Optionally (``pixel_angle_rad`` > 0) octaves finer than about two pixels at the hit's
range are faded out — a cheap mip-mapping that keeps far surfaces from aliasing into noise that would
differ between the two views. A 15 × 15 block then holds several texture features from 0.5 m to 6 m.
**Appearance** (:class:`Appearance`, chosen by the scenario's ``texture``). ``ideal``: every surface has
the contrast above, both cameras see the same grey values (up to the rig's independent noise).
``realistic``: a room as a real stereo head sees it — painted walls and ceiling nearly without texture
(contrast 0.03: a few grey levels, about as much as the sensor noise), a uniform floor with some grain
(0.12), furniture with real contrast (0.40), brighter walls and ceiling; the right camera has a 6 % higher
gain and a +4 grey-level offset, both cameras 3 grey levels of noise (2 in ``ideal``), and the right
camera is rotated by a small rectification error (0.08° about its optical x axis, i.e. a vertical
misalignment of about 0.4 px, and 0.05° about its optical axis); the images are still published as
rectified, as a slightly miscalibrated real head's would be.

In-face coordinates: a box face (or a room face) whose normal is along axis k uses the other two axes
in increasing order (x walls: (y, z); y walls: (x, z); floor, ceiling and horizontal box faces: (x, y);
boxes in their own yawed frame, from their centre); a cylinder's side (arc length
``radius * atan2(y, x)``, z) and its cap (x, y) from its axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaze_nav.sim.caster import LATTICE_SIZE, cast_rays
from gaze_nav.sim.scenario import Scenario

#: Robot height [m] (KOBIAN is 1.4 m tall): obstacles entirely above it are not collisions.
ROBOT_HEIGHT_M = 1.4
#: Side of the robot's square footprint [m] (paper: about 60 × 60 cm).
ROBOT_FOOTPRINT_M = 0.60

_TEXTURE_SEED = 0x6A2E5
_BODY_TEXTURE_SEED = 0xB0D1
#: Grey level of the robot's body surfaces (before shading).
BODY_ALBEDO = 0.35
#: Lattice cells [m] and amplitudes of the texture's octaves, and the texture contrast.
_CELLS = np.array([0.011, 0.023, 0.047, 0.097])
_AMPLITUDES = np.array([0.8, 1.0, 1.0, 0.8])
_TEXTURE_CONTRAST = 0.55
_LIGHT_DIRECTION = np.array([0.35, 0.55, 1.0]) / np.linalg.norm([0.35, 0.55, 1.0])
#: Albedo of the room's faces: x walls, y walls, floor (low z), ceiling (high z).
_ROOM_ALBEDO = (0.60, 0.64, 0.58, 0.66, 0.42, 0.78)


@dataclass(frozen=True)
class Appearance:
    """How the room's surfaces and the two cameras look (see the module docstring).

    Attributes:
        wall_contrast, floor_contrast, ceiling_contrast, obstacle_contrast: texture contrast of each kind
            of surface (the amplitude of its value noise).
        room_albedo: mean grey level of the room's faces (x walls, y walls, floor, ceiling).
        noise_std: sensor noise of both cameras [grey levels] (None: the rig's own).
        right_gain, right_offset: the right image is ``gain * image + offset`` [grey levels] (rounded, clipped).
        right_rotation_deg: rectification error: the right camera's rays turned about its optical x, y and
            z axes by these angles [deg] (applied in that order).
    """

    wall_contrast: float = _TEXTURE_CONTRAST
    floor_contrast: float = _TEXTURE_CONTRAST
    ceiling_contrast: float = _TEXTURE_CONTRAST
    obstacle_contrast: float = _TEXTURE_CONTRAST
    room_albedo: tuple[float, ...] = _ROOM_ALBEDO
    noise_std: float | None = None
    right_gain: float = 1.0
    right_offset: float = 0.0
    right_rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def photometric(self) -> bool:
        """True when the right image gets a gain or offset."""
        return self.right_gain != 1.0 or self.right_offset != 0.0

    def right_rotation(self) -> np.ndarray:
        """(3, 3) the rectification error: right optical frame from its ideal (rectified) one."""
        rotation = np.eye(3)
        for axis, angle in enumerate(np.radians(self.right_rotation_deg)):
            c, s = math.cos(angle), math.sin(angle)
            i, j = [k for k in range(3) if k != axis]
            turn = np.eye(3)
            turn[i, i], turn[i, j], turn[j, i], turn[j, j] = c, -s, s, c
            rotation = rotation @ turn
        return rotation


#: The appearance of each scenario ``texture`` (:data:`gaze_nav.sim.scenario.TEXTURES`).
APPEARANCES = {
    "ideal": Appearance(),
    "realistic": Appearance(wall_contrast=0.03, floor_contrast=0.12, ceiling_contrast=0.03, obstacle_contrast=0.40,
                            room_albedo=(0.74, 0.78, 0.72, 0.80, 0.46, 0.86), noise_std=3.0, right_gain=1.06,
                            right_offset=4.0, right_rotation_deg=(0.08, 0.0, 0.05)),
}
_IDENTITY = np.eye(3)
# what the kernel is not asked to write
_NO_FLOATS = np.empty(0)
_NO_INTS = np.empty(0, dtype=np.int64)
_NO_POINTS = np.empty((0, 3))
_NO_IMAGE = np.empty(0, dtype=np.uint8)
_NO_RNG = np.random.default_rng(0)  # never drawn from: stands in for "no rng" (one compiled kernel)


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


class Scene:
    """Ray-castable room built from a :class:`Scenario` (use :meth:`from_scenario`)."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.appearance = look = APPEARANCES[scenario.texture]
        cx, cy = scenario.room_center_m
        sx, sy = scenario.room_size_m
        self._room_lo = np.array([cx - sx / 2.0, cy - sy / 2.0, 0.0])
        self._room_hi = np.array([cx + sx / 2.0, cy + sy / 2.0, scenario.wall_height_m])
        # room faces: x walls, y walls, floor (low z) and ceiling (high z)
        albedo: list[float] = list(look.room_albedo)
        boxes: list[list[float]] = []
        cylinders: list[list[float]] = []
        groups: list[list[float]] = []
        for index, obstacle in enumerate(scenario.obstacles):
            base = obstacle.albedo if obstacle.albedo is not None else _default_albedo(index)
            first_box, first_cylinder = len(boxes), len(cylinders)
            if obstacle.type == "cylinder":
                radius, height = obstacle.radius_m, obstacle.size_m[2]
                cylinders.append([
                    obstacle.center_m[0], obstacle.center_m[1], radius, height, len(albedo), index,
                    height / 2.0, math.hypot(radius, height / 2.0) + 1e-6,
                ])
                albedo += [base * 0.85, base * _shade(np.array([0.0, 0.0, 1.0]))]
            for centre, size, yaw in obstacle.boxes():
                c, s = math.cos(yaw), math.sin(yaw)
                rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
                half = np.asarray(size, dtype=float) / 2.0
                boxes.append([*centre, *half, c, s, len(albedo), index, float(np.linalg.norm(half)) + 1e-6])
                for axis in range(3):
                    for sign in (-1.0, 1.0):
                        albedo.append(base * _shade(sign * rotation[:, axis]))
            groups.append([
                *obstacle.center_m, 0.5 * float(np.linalg.norm(obstacle.size_m)) + 1e-3,
                first_box, len(boxes), first_cylinder, len(cylinders),
            ])
        self._boxes = np.array(boxes, dtype=float).reshape(-1, 11)
        self._cylinders = np.array(cylinders, dtype=float).reshape(-1, 8)
        self._groups = np.array(groups, dtype=float).reshape(-1, 8)
        self._albedo = np.clip(np.asarray(albedo), 0.0, 1.0)
        self._contrast = np.full(len(albedo), look.obstacle_contrast)
        self._contrast[:6] = (look.wall_contrast,) * 4 + (look.floor_contrast, look.ceiling_contrast)
        rng = np.random.default_rng(_TEXTURE_SEED)
        self._offsets = rng.uniform(0.0, 100.0, size=(len(albedo), 2))
        self._lattices = rng.random((len(_CELLS), LATTICE_SIZE, LATTICE_SIZE), dtype=np.float32)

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
        d = np.ascontiguousarray(directions, dtype=float)
        if d.ndim != 2 or d.shape[1] != 3:
            raise ValueError(f"directions must be (N, 3), got {d.shape}")
        n = d.shape[0]
        o = np.ascontiguousarray(origins, dtype=float)
        if o.shape == (3,):
            o = o.reshape(1, 3)
        elif o.shape != (n, 3):
            raise ValueError(f"origins must be (3,) or ({n}, 3), got {o.shape}")
        norm2 = np.einsum("ij,ij->i", d, d)
        if not (np.all(np.isfinite(norm2)) and np.all(norm2 > 0.0)):
            raise ValueError("directions must be finite and non-zero")
        depth_t = np.empty(n)
        texture = np.empty(n)
        surface = np.empty(n, dtype=np.int64)
        obstacle = np.empty(n, dtype=np.int64)
        points = np.empty((n, 3))
        self._cast(o, d, _IDENTITY, pixel_angle_rad, None, 0.0,
                   depth_t, texture, surface, obstacle, points, _NO_IMAGE)
        return RayHits(depth_t, points, texture, surface, obstacle)

    def render(
        self,
        origin: np.ndarray,
        rotation: np.ndarray,
        directions: np.ndarray,
        pixel_angle_rad: float,
        rng: np.random.Generator | None = None,
        noise_std: float = 0.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Grey levels and ray parameters of the rays ``origin + t * rotation @ directions``.

        ``origin`` (3,) [m] in odom; ``rotation`` (3, 3) odom from the directions' frame;
        ``directions`` (N, 3) finite, non-zero (a camera's pixel rays). Returns ``(image (N,) uint8,
        depth_t (N,))``: ``rint(255 * texture + noise_std * N(0, 1))`` clipped to [0, 255], the noise
        drawn from ``rng`` in ray order (needed when ``noise_std`` > 0), and the ray parameter of each
        hit (inf for a miss), as :meth:`cast` would return them.
        """
        if noise_std > 0.0 and rng is None:
            raise ValueError("render: noise_std > 0 needs an rng")
        directions = np.asarray(directions, dtype=float)
        if directions.ndim != 2 or directions.shape[1] != 3:
            raise ValueError(f"directions must be (N, 3), got {directions.shape}")
        n = directions.shape[0]
        image = np.empty(n, dtype=np.uint8)
        depth_t = np.empty(n)
        self._cast(np.asarray(origin, dtype=float).reshape(1, 3), directions, rotation,
                   pixel_angle_rad, rng, noise_std, depth_t, _NO_FLOATS, _NO_INTS, _NO_INTS, _NO_POINTS, image)
        return image, depth_t

    def _cast(self, origins, directions, rotation, pixel_angle_rad, rng, noise_std,
              depth_t, texture, surface, obstacle, points, image) -> None:
        # inputs as read-only C arrays: one compiled signature whatever the caller's flags
        cast_rays(
            _readonly(origins), _readonly(directions), _readonly(rotation), float(pixel_angle_rad),
            self._room_lo, self._room_hi, self._boxes, self._cylinders, self._groups, self._albedo,
            self._offsets, self._lattices, _CELLS, _AMPLITUDES, self._contrast,
            rng if rng is not None else _NO_RNG, float(noise_std),
            depth_t, texture, surface, obstacle, points, image,
        )

    def with_body(self, boxes: list[tuple[tuple[float, float, float], tuple[float, float, float], float]],
                  albedo: float = BODY_ALBEDO) -> Scene:
        """This scene plus the robot's body boxes ``[(centre (3,) [m], size (3,) [m], yaw [rad]), ...]`` in
        odom, for rendering only (footprint ground truth stays the room's). The room's surfaces keep their
        texture (the body's surfaces are appended with offsets of their own); the body is obstacle index
        ``len(scenario.obstacles)`` in :class:`RayHits`."""
        body = object.__new__(Scene)
        body.__dict__.update(self.__dict__)
        index = len(self.scenario.obstacles)
        rows, albedos = [], []
        first_surface = len(self._albedo)
        for centre, size, yaw in boxes:
            c, s = math.cos(yaw), math.sin(yaw)
            rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            half = np.asarray(size, dtype=float) / 2.0
            rows.append([*centre, *half, c, s, first_surface + len(albedos), index, float(np.linalg.norm(half)) + 1e-6])
            albedos += [albedo * _shade(sign * rotation[:, axis]) for axis in range(3) for sign in (-1.0, 1.0)]
        if not rows:
            return body
        centres = np.array([row[:3] for row in rows])
        reach = max(float(np.linalg.norm(np.array(row[:3]) - centres.mean(axis=0))) + row[10] for row in rows)
        body._boxes = np.vstack([self._boxes, np.array(rows)])
        body._groups = np.vstack([self._groups, [[*centres.mean(axis=0), reach + 1e-3, len(self._boxes),
                                                  len(body._boxes), len(self._cylinders), len(self._cylinders)]]])
        body._albedo = np.concatenate([self._albedo, np.clip(albedos, 0.0, 1.0)])
        offsets = np.random.default_rng(_BODY_TEXTURE_SEED).uniform(0.0, 100.0, size=(len(albedos), 2))
        body._offsets = np.vstack([self._offsets, offsets])
        return body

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


def _readonly(array: np.ndarray) -> np.ndarray:
    """A read-only, C-contiguous float64 view (a copy only if the layout or dtype differ)."""
    view = np.ascontiguousarray(array, dtype=float).view()
    view.flags.writeable = False
    return view


def _default_albedo(index: int) -> float:
    """A deterministic, well-spread albedo in [0.28, 0.72] for obstacle ``index``."""
    return 0.28 + 0.44 * ((0.618034 * (index + 1)) % 1.0)


def _shade(normal: np.ndarray) -> float:
    """View-independent brightness factor of a face with outward ``normal`` (fixed light)."""
    return 0.7 + 0.3 * max(float(np.dot(normal, _LIGHT_DIRECTION)), 0.0)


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
