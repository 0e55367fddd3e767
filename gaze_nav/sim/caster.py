"""The compiled ray caster of :class:`gaze_nav.sim.scene.Scene`: one loop over the rays, one ray at a time.

A numba kernel (``cache=True``: compiled once per machine and loaded from the cache afterwards;
``nogil=True``: it releases the GIL, so the bridge's other callbacks keep running while it renders;
single-threaded on purpose: the other core runs the rest of the graph). For each ray it

1. rotates the given direction into odom (``rotation``) and normalises it,
2. finds where it leaves the room box (rays start inside it),
3. tests each obstacle's bounding sphere, then each part's own bounding sphere (a chair's legs, seat
   and back), then the exact primitive (slab test for a yawed box, side quadric and top cap for a
   vertical cylinder), keeping the nearest hit,
4. evaluates the surface-fixed texture at the hit (:mod:`gaze_nav.sim.scene` explains it) and,
   for an image, adds Gaussian noise drawn from the caller's ``numpy.random.Generator`` in pixel
   order and rounds to a grey level.

The scene arrives as flat arrays (built once by the scene, layouts below), so the kernel knows
nothing of scenarios. Pure numpy + numba; no rclpy.

Layouts (float64 rows):

* ``boxes`` (B, 11): centre x, y, z [m], half sizes x, y, z [m], cos yaw, sin yaw, id of the first
  face (face id = first + 2 * axis + high side), obstacle index, bounding-sphere radius [m];
* ``cylinders`` (C, 8): axis x, y [m], radius [m], height [m], id of the side (the top cap is
  side + 1), obstacle index, bounding-sphere centre z [m], bounding-sphere radius [m];
* ``groups`` (G, 8), one per obstacle: bounding-sphere centre x, y, z [m], radius [m], first box,
  end box, first cylinder, end cylinder (index ranges into ``boxes`` and ``cylinders``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: A hit closer than this to the ray origin [m] does not count (the ray starts on that surface).
EPS = 1e-9
#: Side of the texture's value-noise lattices (each octave wraps around after this many cells).
LATTICE_SIZE = 256
#: Rays culled together: a block's rays test only the obstacle parts that may meet its cone.
BLOCK = 16

# fast-math without "nnan"/"ninf": a miss is an infinite range, and comparisons with inf must hold
_KERNEL = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": {"nsz", "arcp", "contract", "reassoc"}}
# helpers are inlined into the kernel (no call, no array reference counting per ray)
_INLINE = {**_KERNEL, "inline": "always"}


@numba.njit(**_INLINE)
def _room_exit(ox, oy, oz, dx, dy, dz, lo, hi):
    """Where a ray from inside the room box (corners ``lo``, ``hi``) leaves it: (t [m] (inf from
    outside), face id, u, v)."""
    if not (lo[0] <= ox <= hi[0] and lo[1] <= oy <= hi[1] and lo[2] <= oz <= hi[2]):
        return math.inf, -1, 0.0, 0.0
    tx = (hi[0] - ox) / dx if dx > 0.0 else ((lo[0] - ox) / dx if dx < 0.0 else math.inf)
    ty = (hi[1] - oy) / dy if dy > 0.0 else ((lo[1] - oy) / dy if dy < 0.0 else math.inf)
    tz = (hi[2] - oz) / dz if dz > 0.0 else ((lo[2] - oz) / dz if dz < 0.0 else math.inf)
    txy = min(tx, ty)
    if tz < txy:  # floor (face 4) or ceiling (5): in-face coordinates (x, y)
        return tz, 4 + (1 if dz > 0.0 else 0), ox + tz * dx, oy + tz * dy
    if ty < tx:  # y walls (2, 3): (x, z)
        return ty, 2 + (1 if dy > 0.0 else 0), ox + ty * dx, oz + ty * dz
    return tx, 0 + (1 if dx > 0.0 else 0), oy + tx * dy, oz + tx * dz  # x walls (0, 1): (y, z)


@numba.njit(**_INLINE)
def _sphere_reject(ox, oy, oz, dx, dy, dz, limit, cx, cy, cz, radius):
    """True if a ray (unit direction) surely misses the sphere, or meets it only beyond ``limit``."""
    rx, ry, rz = cx - ox, cy - oy, cz - oz
    tca = dx * rx + dy * ry + dz * rz
    if tca <= -radius or tca - radius >= limit:
        return True
    return rx * rx + ry * ry + rz * rz - tca * tca > radius * radius


@numba.njit(**_INLINE)
def _box_entry(boxes, b, ox, oy, oz, dx, dy, dz):
    """Entry of a ray into yawed box ``b``: (t [m] (inf: miss), face id, u, v) in the box's own frame."""
    c, s = boxes[b, 6], boxes[b, 7]
    px, py, pz = ox - boxes[b, 0], oy - boxes[b, 1], oz - boxes[b, 2]
    lo0, lo1, lo2 = c * px + s * py, -s * px + c * py, pz  # local = R^T (p - centre), R about z
    ld0, ld1, ld2 = c * dx + s * dy, -s * dx + c * dy, dz
    t_near, t_far, axis = -math.inf, math.inf, 0
    for k in range(3):
        lo_k = lo0 if k == 0 else (lo1 if k == 1 else lo2)
        ld_k = ld0 if k == 0 else (ld1 if k == 1 else ld2)
        half = boxes[b, 3 + k]
        if ld_k == 0.0:  # parallel to the slab: inside it or a miss
            if abs(lo_k) > half:
                return math.inf, -1, 0.0, 0.0
            continue
        inv = 1.0 / ld_k
        t1 = (-half - lo_k) * inv
        t2 = (half - lo_k) * inv
        if t1 > t2:
            t1, t2 = t2, t1
        if t1 > t_near:
            t_near, axis = t1, k
        t_far = min(t_far, t2)
    if not (t_near <= t_far and t_near > EPS):
        return math.inf, -1, 0.0, 0.0
    l0, l1, l2 = lo0 + t_near * ld0, lo1 + t_near * ld1, lo2 + t_near * ld2
    ld_axis = ld0 if axis == 0 else (ld1 if axis == 1 else ld2)
    face = int(boxes[b, 8]) + 2 * axis + (1 if ld_axis < 0.0 else 0)  # entering the high side if moving down
    if axis == 0:
        return t_near, face, l1, l2
    if axis == 1:
        return t_near, face, l0, l2
    return t_near, face, l0, l1


@numba.njit(**_INLINE)
def _cylinder_entry(cylinders, c, ox, oy, oz, dx, dy, dz):
    """First hit of a ray on vertical cylinder ``c`` (side or top cap): (t [m] (inf: miss), face id, u, v).

    The side's coordinates are (arc length [m], z [m]), the cap's (x, y) [m] from the axis.
    """
    radius, height = cylinders[c, 2], cylinders[c, 3]
    px, py = ox - cylinders[c, 0], oy - cylinders[c, 1]
    a = dx * dx + dy * dy
    b = px * dx + py * dy
    q = px * px + py * py - radius * radius
    disc = b * b - a * q
    t_side = math.inf
    z_side = 0.0
    if disc >= 0.0 and a > 0.0:
        t = (-b - math.sqrt(disc)) / a
        z_side = oz + t * dz
        if t > EPS and 0.0 <= z_side <= height:
            t_side = t
    t_cap = math.inf
    qx = qy = 0.0
    if dz < 0.0:
        t = (height - oz) / dz
        qx, qy = px + t * dx, py + t * dy
        if t > EPS and qx * qx + qy * qy <= radius * radius:
            t_cap = t
    if t_cap < t_side:
        return t_cap, int(cylinders[c, 4]) + 1, qx, qy
    if t_side < math.inf:
        return t_side, int(cylinders[c, 4]), radius * math.atan2(py + t_side * dy, px + t_side * dx), z_side
    return math.inf, -1, 0.0, 0.0


@numba.njit(**_INLINE)
def surface_texture(face, u, v, footprint_m, albedo, offsets, lattices, inv_cells, amplitudes, contrast):
    """Grey value in [0, 1] of the point ``(u, v)`` [m] of surface ``face``.

    Albedo plus ``contrast[face]`` times the sum over the octaves ``k`` of ``amplitudes[k] * (noise - 0.5)``,
    ``noise`` the bilinear interpolation of lattice ``lattices[k]`` (L × L, L a power of two, wrapping
    around; row = v, column = u) at ``((u, v) + offsets[face]) * inv_cells[k]``. Octaves finer than the
    pixel footprint ``footprint_m`` [m] (0: full detail) fade out: their weight is
    ``clip(cell / footprint - 1, 0, 1)``.
    """
    su = u + offsets[face, 0]
    sv = v + offsets[face, 1]
    inv_footprint = 1.0 / footprint_m if footprint_m > 0.0 else 0.0
    mask = lattices.shape[1] - 1
    detail = 0.0
    for k in range(lattices.shape[0]):
        weight = 1.0
        if footprint_m > 0.0:
            weight = min(max(inv_footprint / inv_cells[k] - 1.0, 0.0), 1.0)
            if weight == 0.0:
                continue
        gx = su * inv_cells[k]
        gy = sv * inv_cells[k]
        cx, cy = math.floor(gx), math.floor(gy)
        fx, fy = gx - cx, gy - cy
        x0, y0 = int(cx) & mask, int(cy) & mask  # two's complement: wraps negative cells too
        x1, y1 = (x0 + 1) & mask, (y0 + 1) & mask
        top = (1.0 - fx) * lattices[k, y0, x0] + fx * lattices[k, y0, x1]
        bottom = (1.0 - fx) * lattices[k, y1, x0] + fx * lattices[k, y1, x1]
        detail += amplitudes[k] * weight * ((1.0 - fy) * top + fy * bottom - 0.5)
    return min(max(albedo[face] + contrast[face] * detail, 0.0), 1.0)


@numba.njit(**_INLINE)
def _cone_may_meet(ax, ay, az, cos_cone, sin_cone, rx, ry, rz, radius):
    """True if a sphere (centre ``(rx, ry, rz)`` from the apex, ``radius``) may meet a cone from the
    apex (unit axis ``a``, half-angle given by its cosine and sine; wider than 90°: always true)."""
    d2 = rx * rx + ry * ry + rz * rz
    if d2 <= radius * radius or cos_cone <= 0.0:
        return True
    distance = math.sqrt(d2)
    sin_sphere = radius / distance
    cos_sphere = math.sqrt(1.0 - sin_sphere * sin_sphere)
    # angle(axis, centre) <= cone + sphere half-angles  <=>  cos(angle) >= cos(cone + sphere)
    return ax * rx + ay * ry + az * rz >= distance * (cos_cone * cos_sphere - sin_cone * sin_sphere)


@numba.njit(**_KERNEL)
def cast_rays(origins, directions, rotation, pixel_angle_rad, room_lo, room_hi, boxes, cylinders, groups,
              albedo, offsets, lattices, cells, amplitudes, contrast, rng, noise_std,
              out_t, out_texture, out_surface, out_obstacle, out_points, out_image):
    """Cast N rays ``origin + t * (rotation @ direction)``; write what the ``out_*`` arrays ask for.

    The rays are taken in blocks of :data:`BLOCK` consecutive ones (a run of pixels of an image row):
    with a common origin, a block first keeps the obstacle parts whose bounding sphere meets the cone
    around the block's rays, and its rays test only those (then each part's sphere again, then the
    exact primitive): culling only, the hits are those of testing every part. The block's textures
    (and noise) are evaluated after its hits, in a second, tighter loop.

    Args:
        origins: (1, 3) common origin or (N, 3) one per ray [m] in odom.
        directions: (N, 3) ray directions (any non-zero length) before ``rotation``.
        rotation: (3, 3) rotation applied to every direction (odom from the directions' frame).
        pixel_angle_rad: angular size of a pixel for the texture's octave fade (0: full detail).
        room_lo, room_hi: (3,) corners of the room box [m].
        boxes, cylinders, groups: the obstacles (module docstring).
        albedo: (S,) surface albedo; offsets: (S, 2) texture offsets [m]; lattices: (K, L, L) noise.
        cells: (K,) octave cells [m]; amplitudes: (K,); contrast: (S,) texture contrast per surface.
        rng: a ``numpy.random.Generator``: the image noise, drawn in ray order (only if ``noise_std``
            > 0 and an image is asked for).
        noise_std: image noise [grey levels].
        out_t: (N,) ray parameter of the hit (range [m] / |direction|; inf for a miss).
        out_texture: (N,) texture in [0, 1] (0 for a miss), or empty (not asked for).
        out_surface, out_obstacle: (N,) int64 surface id / obstacle index (-1: miss / room), or empty.
        out_points: (N, 3) hit points [m] (NaN for a miss), or empty.
        out_image: (N,) uint8 grey levels ``rint(255 * texture + noise)`` clipped to [0, 255], or empty.
    """
    n = directions.shape[0]
    per_ray_origin = origins.shape[0] > 1
    want_texture = out_texture.shape[0] > 0
    want_ids = out_surface.shape[0] > 0
    want_points = out_points.shape[0] > 0
    want_image = out_image.shape[0] > 0
    noisy = want_image and noise_std > 0.0
    inv_cells = 1.0 / cells
    lo = (room_lo[0], room_lo[1], room_lo[2])
    hi = (room_hi[0], room_hi[1], room_hi[2])
    r = rotation
    n_boxes, n_parts = boxes.shape[0], boxes.shape[0] + cylinders.shape[0]
    block = np.empty((BLOCK, 4))  # unit direction, 1 / |direction|
    hit_face = np.empty(BLOCK, dtype=np.int64)  # the block's hits: face id (-1: miss),
    hit_uv = np.empty((BLOCK, 3))  # in-face coordinates u, v [m] and range [m]
    parts = np.empty(n_parts, dtype=np.int64)  # the block's candidates: box b, or cylinder n_boxes + c
    ox, oy, oz = origins[0, 0], origins[0, 1], origins[0, 2]
    for start in range(0, n, BLOCK):
        stop = min(start + BLOCK, n)
        sx = sy = sz = 0.0
        for i in range(start, stop):
            ax, ay, az = directions[i, 0], directions[i, 1], directions[i, 2]
            dx = r[0, 0] * ax + r[0, 1] * ay + r[0, 2] * az
            dy = r[1, 0] * ax + r[1, 1] * ay + r[1, 2] * az
            dz = r[2, 0] * ax + r[2, 1] * ay + r[2, 2] * az
            inv_norm = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
            j = i - start
            block[j, 0], block[j, 1], block[j, 2], block[j, 3] = dx * inv_norm, dy * inv_norm, dz * inv_norm, inv_norm
            sx += block[j, 0]
            sy += block[j, 1]
            sz += block[j, 2]
        # the block's candidate parts
        n_candidates = 0
        if per_ray_origin:
            for p in range(n_parts):
                parts[p] = p
            n_candidates = n_parts
        elif n_parts > 0:
            length = math.sqrt(sx * sx + sy * sy + sz * sz)
            cos_cone = -1.0
            if length > 1e-9:
                sx, sy, sz = sx / length, sy / length, sz / length
                cos_cone = 1.0
                for j in range(stop - start):
                    cos_cone = min(cos_cone, sx * block[j, 0] + sy * block[j, 1] + sz * block[j, 2])
                cos_cone -= 1e-9  # rounding: never cull a ray of the block
            sin_cone = math.sqrt(max(0.0, 1.0 - cos_cone * cos_cone))
            for g in range(groups.shape[0]):
                if not _cone_may_meet(sx, sy, sz, cos_cone, sin_cone, groups[g, 0] - ox, groups[g, 1] - oy,
                                      groups[g, 2] - oz, groups[g, 3]):
                    continue
                for b in range(int(groups[g, 4]), int(groups[g, 5])):
                    if _cone_may_meet(sx, sy, sz, cos_cone, sin_cone, boxes[b, 0] - ox, boxes[b, 1] - oy,
                                      boxes[b, 2] - oz, boxes[b, 10]):
                        parts[n_candidates] = b
                        n_candidates += 1
                for c in range(int(groups[g, 6]), int(groups[g, 7])):
                    if _cone_may_meet(sx, sy, sz, cos_cone, sin_cone, cylinders[c, 0] - ox,
                                      cylinders[c, 1] - oy, cylinders[c, 6] - oz, cylinders[c, 7]):
                        parts[n_candidates] = n_boxes + c
                        n_candidates += 1
        for i in range(start, stop):
            if per_ray_origin:
                ox, oy, oz = origins[i, 0], origins[i, 1], origins[i, 2]
            j = i - start
            dx, dy, dz, inv_norm = block[j, 0], block[j, 1], block[j, 2], block[j, 3]
            best, face, u, v = _room_exit(ox, oy, oz, dx, dy, dz, lo, hi)
            obstacle = -1
            for k in range(n_candidates):
                p = parts[k]
                if p < n_boxes:
                    if _sphere_reject(ox, oy, oz, dx, dy, dz, best, boxes[p, 0], boxes[p, 1], boxes[p, 2],
                                      boxes[p, 10]):
                        continue
                    t, f, fu, fv = _box_entry(boxes, p, ox, oy, oz, dx, dy, dz)
                    if t < best:
                        best, face, u, v, obstacle = t, f, fu, fv, int(boxes[p, 9])
                else:
                    c = p - n_boxes
                    if _sphere_reject(ox, oy, oz, dx, dy, dz, best, cylinders[c, 0], cylinders[c, 1],
                                      cylinders[c, 6], cylinders[c, 7]):
                        continue
                    t, f, fu, fv = _cylinder_entry(cylinders, c, ox, oy, oz, dx, dy, dz)
                    if t < best:
                        best, face, u, v, obstacle = t, f, fu, fv, int(cylinders[c, 5])
            out_t[i] = best * inv_norm
            hit_face[j] = face if best < math.inf else -1
            hit_uv[j, 0] = u
            hit_uv[j, 1] = v
            hit_uv[j, 2] = best
            if want_ids:
                out_surface[i] = face if best < math.inf else -1
                out_obstacle[i] = obstacle
            if want_points:
                if best < math.inf:
                    out_points[i, 0] = ox + best * dx
                    out_points[i, 1] = oy + best * dy
                    out_points[i, 2] = oz + best * dz
                else:
                    out_points[i, 0] = out_points[i, 1] = out_points[i, 2] = math.nan
        if not (want_texture or want_image):
            continue
        for i in range(start, stop):
            j = i - start
            face = hit_face[j]
            texture = 0.0
            if face >= 0:
                texture = surface_texture(face, hit_uv[j, 0], hit_uv[j, 1], hit_uv[j, 2] * pixel_angle_rad,
                                          albedo, offsets, lattices, inv_cells, amplitudes, contrast)
            if want_texture:
                out_texture[i] = texture
            if want_image:
                grey = 255.0 * texture
                if noisy:
                    grey += noise_std * rng.standard_normal()
                out_image[i] = np.uint8(min(max(np.rint(grey), 0.0), 255.0))


__all__ = ["BLOCK", "EPS", "LATTICE_SIZE", "cast_rays", "surface_texture"]
