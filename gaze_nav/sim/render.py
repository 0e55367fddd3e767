"""Rendering of the simulated stereo head: rectified mono8 left/right images by ray casting the scene.

Pure numpy; the rays are cast, textured and noised by the scene's compiled kernel
(:mod:`gaze_nav.sim.caster`, numba). One ray per pixel through the pixel centre (OpenCV
convention: pixel ``(u, v)`` is centred on integer coordinates, so a point projected with ``K`` to
``(u, v)`` is drawn in pixel ``(round(u), round(v))``). The per-pixel ray directions in the optical
frame are computed once per camera model; a frame only rotates them into odom and casts them.
Grey level = ``255 * texture`` (the scene's surface-fixed texture, identical for both eyes) plus
independent Gaussian noise (``noise_std`` grey levels, drawn from the caller's ``rng`` in pixel order,
left image first), rounded and clipped; a ``realistic`` scene's appearance adds the cameras'
imperfections (:meth:`StereoRig.render_pair`).

The default rig is the paper's: 320 × 240 px, 60° horizontal field of view (fx = fy ≈ 277 px, so the
vertical field of view is ≈ 47°; with the cameras 1.25 m high and level the floor is visible from
≈ 2.9 m on), baseline from :class:`~gaze_nav.core.kobian.HeadGeometry` (6.5 cm, human-like: disparity
18 px at 1 m, 4.5 px at 4 m, within 64 disparities down to 0.3 m).

**Speed** (one core of the 2-core development machine, the other one busy; median of 60 pairs from 10
poses along each room's start-to-goal line, neck panned and tilted): 7.1 ms per stereo pair (2 × 76,800
rays) in ``corridor``, 7.5 ms in ``paper``, 7.8 ms in ``clutter`` (p90 8–10 ms); i.e. about 130 pairs/s
for the renderer alone. Inside the live bridge (its other work and the DDS traffic share the core) a
frame takes 9–12 ms of rendering, so the 30 Hz ``camera_rate_hz`` holds with the whole graph running
(29.6 Hz seen by an outside subscriber). The kernel is compiled once per machine (about 5 s, on the
first render after installing) and loaded from numba's cache afterwards (about 0.3 s for the first
render of a process). Measure with :func:`benchmark_render`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from gaze_nav.camera_model import CameraModel
from gaze_nav.core.kobian import HeadGeometry
from gaze_nav.sim.scene import Scene

LEFT_FRAME = "camera_left_optical_frame"
RIGHT_FRAME = "camera_right_optical_frame"


@lru_cache(maxsize=8)
def pixel_rays(camera: CameraModel) -> np.ndarray:
    """Unit ray directions (H*W, 3) in the camera's rectified optical frame, row-major pixel order.

    Uses the rectified projection ``P`` (the images are rendered already rectified, ``D`` = 0).
    """
    u, v = np.meshgrid(np.arange(camera.width, dtype=float), np.arange(camera.height, dtype=float))
    x = (u.ravel() - camera.cx) / camera.fx
    y = (v.ravel() - camera.cy) / camera.fy
    rays = np.stack([x, y, np.ones_like(x)], axis=1)
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    rays.setflags(write=False)
    return rays


def render_view(
    scene: Scene,
    T_odom_optical: np.ndarray,
    camera: CameraModel,
    rng: np.random.Generator | None = None,
    noise_std: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Render one rectified view from the optical-frame pose ``T_odom_optical`` (4,4).

    Returns ``(image uint8 (H, W), depth_m float (H, W))`` where ``depth_m`` is the optical-z depth of
    the surface drawn in each pixel (``inf`` where nothing was hit). Noise needs ``rng``.
    """
    pose = np.asarray(T_odom_optical, dtype=float)
    rays = pixel_rays(camera)
    image, depth_t = scene.render(pose[:3, 3], pose[:3, :3], rays, 1.0 / camera.fx, rng, noise_std)
    depth = depth_t * rays[:, 2]  # range along a unit pixel ray -> optical z
    return image.reshape(camera.height, camera.width), depth.reshape(camera.height, camera.width)


@dataclass(frozen=True)
class StereoRig:
    """The simulated rectified stereo pair: image size [px], horizontal field of view [rad],
    baseline [m] and image noise [grey levels]; ``left`` / ``right`` are the :class:`CameraModel` s
    (the right one with ``P[0, 3] = -fx * baseline_m``)."""

    width: int = 320
    height: int = 240
    hfov_rad: float = math.radians(60.0)
    baseline_m: float = HeadGeometry.baseline_m
    noise_std: float = 2.0
    left_frame_id: str = LEFT_FRAME
    right_frame_id: str = RIGHT_FRAME
    left: CameraModel = field(init=False, repr=False, compare=False)
    right: CameraModel = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"StereoRig: image size must be positive, got {self.width}x{self.height}")
        if not 0.0 < self.hfov_rad < math.pi:
            raise ValueError(f"StereoRig.hfov_rad must be in (0, pi), got {self.hfov_rad}")
        if not self.baseline_m > 0.0:
            raise ValueError(f"StereoRig.baseline_m must be > 0, got {self.baseline_m}")
        if self.noise_std < 0.0:
            raise ValueError(f"StereoRig.noise_std must be >= 0, got {self.noise_std}")
        left = CameraModel.ideal(self.width, self.height, self.hfov_rad, self.left_frame_id)
        right = CameraModel.ideal(
            self.width, self.height, self.hfov_rad, self.right_frame_id,
            baseline_m=self.baseline_m, right=True,
        )
        object.__setattr__(self, "left", left)
        object.__setattr__(self, "right", right)

    @classmethod
    def for_geometry(cls, geometry: HeadGeometry, **kwargs) -> StereoRig:
        """A rig whose baseline is that of ``geometry`` (other fields from ``kwargs`` or defaults)."""
        return cls(baseline_m=geometry.baseline_m, **kwargs)

    def render_pair(
        self,
        scene: Scene,
        T_odom_left_optical: np.ndarray,
        T_odom_right_optical: np.ndarray,
        rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Left and right rectified mono8 images (H, W) from the two optical-frame poses in odom.

        The scene's :class:`~gaze_nav.sim.scene.Appearance` adds the cameras' imperfections: its noise (if
        set) replaces the rig's, the right camera is turned by the rectification error, and the right
        image gets the gain and offset.
        """
        look = scene.appearance
        noise = self.noise_std if look.noise_std is None else look.noise_std
        right_pose = np.asarray(T_odom_right_optical, dtype=float)
        if any(look.right_rotation_deg):
            right_pose = right_pose.copy()
            right_pose[:3, :3] = right_pose[:3, :3] @ look.right_rotation()
        left, _ = render_view(scene, T_odom_left_optical, self.left, rng, noise)
        right, _ = render_view(scene, right_pose, self.right, rng, noise)
        if look.photometric:
            right = np.clip(np.rint(look.right_gain * right.astype(np.float32) + look.right_offset), 0, 255)
            right = right.astype(np.uint8)
        return left, right


def render_pair(
    scene: Scene,
    T_odom_left_optical: np.ndarray,
    T_odom_right_optical: np.ndarray,
    rng: np.random.Generator,
    rig: StereoRig | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Render a stereo pair with ``rig`` (default :class:`StereoRig()`); see :meth:`StereoRig.render_pair`."""
    return (rig or StereoRig()).render_pair(scene, T_odom_left_optical, T_odom_right_optical, rng)


def benchmark_render(
    scene: Scene, T_odom_left_optical: np.ndarray, rig: StereoRig | None = None, repeats: int = 10
) -> float:
    """Median wall time [s] of one stereo pair rendered from ``T_odom_left_optical`` (right = +B in x)."""
    rig = rig or StereoRig()
    right = np.asarray(T_odom_left_optical, dtype=float).copy()
    right[:3, 3] += right[:3, 0] * rig.baseline_m
    rng = np.random.default_rng(0)
    times = []
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        rig.render_pair(scene, T_odom_left_optical, right, rng)
        times.append(time.perf_counter() - start)
    return float(np.median(times))
