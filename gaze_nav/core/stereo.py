"""Stereo processor: a rectified (or raw + calibrated) image pair → disparity → 3D points.

The paper's sensor: two head cameras at 320 × 240 and OpenCV block matching (``StereoBM``), with
``StereoSGBM`` as an option. Pure numpy/OpenCV, no ROS: the node converts messages to arrays and
:class:`gaze_nav.camera_model.CameraModel` and calls :meth:`StereoProcessor.process`.

Geometry (rectified pair, both ``P`` matrices from the CameraInfo pair): a left pixel ``(u, v)`` with
disparity ``d`` [px] is the point

    Z = fx · B / (d - (cx_left - cx_right)),  X = (u - cx) · Z / fx,  Y = (v - cy) · Z / fy

in the rectified left optical frame (z forward, x right, y down), with the baseline
``B = -P_right[0, 3] / P_right[0, 0]`` [m]. This is the ``Q`` matrix of :func:`reprojection_matrix`, built
from the ``P`` matrices, never from ``cv2.stereoRectify``. Points are then rotated by ``R_left^T`` into
the left camera's own optical frame (a no-op for the identity ``R`` of already rectified cameras).

Only valid pixels are reprojected (vectorized over the valid set), so the cost scales with the number
of valid points. A pixel is valid when the matcher found a disparity (``>= min_disparity``) and its depth
lies in ``[min_depth_m, max_depth_m]``.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields
from typing import Any

import cv2
import numpy as np

from gaze_nav.camera_model import CameraModel, stereo_baseline_m
from gaze_nav.core.stereo_alignment import AlignmentEstimate, VerticalAlignment

#: Matching algorithms: ``bm`` = ``cv2.StereoBM`` (the paper), ``sgbm`` = ``cv2.StereoSGBM``.
ALGORITHMS = ("bm", "sgbm")
#: Image encodings :func:`to_grey` accepts (``sensor_msgs/image_encodings`` names).
SUPPORTED_ENCODINGS = ("mono8", "mono16", "bgr8", "rgb8", "bgra8", "rgba8")
#: Distortion models rectification understands (CameraInfo ``distortion_model``).
SUPPORTED_DISTORTION_MODELS = ("plumb_bob", "rational_polynomial", "equidistant")
#: OpenCV disparities are fixed point with 4 fractional bits.
DISPARITY_SCALE = 16.0
#: Largest relative difference of the left and right rectified focal lengths of one pair.
FOCAL_MISMATCH_TOLERANCE = 1e-3


class StereoInputError(ValueError):
    """A stereo pair (or its calibration) that cannot be processed; the message names the problem.

    ``reason`` is a short machine-readable key (``size_mismatch``, ``camera_info_size``, ``encoding``,
    ``focal_length``, ``baseline``, ``calibration``, ``matcher``) for counting rejections.
    """

    def __init__(self, message: str, reason: str = "invalid_input") -> None:
        super().__init__(message)
        self.reason = reason


# --- parameter checks (also used by the node's ParamSpec.validate: value -> error string or None) ---

def check_num_disparities(value: int) -> str | None:
    """``num_disparities`` must be a positive multiple of 16 (OpenCV requirement)."""
    if value <= 0 or value % 16 != 0:
        return f"num_disparities must be a positive multiple of 16, got {value}"
    return None


def check_block_size(value: int) -> str | None:
    """``block_size`` [px] must be odd and in [5, 255] (``StereoBM``'s range; SGBM accepts it too)."""
    if value % 2 == 0 or not 5 <= value <= 255:
        return f"block_size must be odd and in [5, 255], got {value}"
    return None


def check_algorithm(value: str) -> str | None:
    """``algorithm`` must be one of :data:`ALGORITHMS`."""
    if value not in ALGORITHMS:
        return f"algorithm must be one of {ALGORITHMS}, got {value!r}"
    return None


@dataclass(frozen=True)
class StereoConfig:
    """Stereo matching parameters (the node's parameters, same names).

    Attributes:
        algorithm: ``bm`` (paper) or ``sgbm``.
        num_disparities: disparity search range [px], a positive multiple of 16.
        block_size: matching window side [px], odd, in [5, 255].
        min_disparity: smallest disparity searched [px].
        uniqueness_ratio: margin [%] by which the best match must beat the second best.
        texture_threshold: minimum window texture for ``bm`` (ignored by ``sgbm``).
        speckle_window_size: largest speckle region [px] removed as noise (0 disables).
        speckle_range: largest disparity variation [px] inside one connected component.
        prefilter_cap: clip of the prefiltered image, in [1, 63].
        min_depth_m: nearest depth [m] kept.
        max_depth_m: farthest depth [m] kept.
        max_disparity_jump_px: depth-discontinuity filter: a pixel is dropped when the disparities
            within half a block of it (3 rows) differ by more than this [px]; 0 disables. Block
            matching smears a foreground disparity up to half a block onto the background beside an
            occluding edge ("foreground fattening"); on the floor behind an obstacle those pixels become
            points between the two depths, above the floor, which the map would take for low obstacles.
        rectify: undistort and rectify the images with their CameraInfo before matching.
        vertical_alignment: measure the pair's residual vertical misalignment from the images and
            resample the right image to remove it before matching (:mod:`gaze_nav.core.stereo_alignment`).
        alignment_period: measure it on the first pair, then on every this many-th pair half a period
            later (:func:`measures_alignment`); the correction of the last measurements applies to every
            pair.
    """

    algorithm: str = "bm"
    num_disparities: int = 64
    block_size: int = 15
    min_disparity: int = 0
    uniqueness_ratio: int = 10
    texture_threshold: int = 10
    speckle_window_size: int = 100
    speckle_range: int = 4
    prefilter_cap: int = 31
    min_depth_m: float = 0.3
    max_depth_m: float = 6.0
    max_disparity_jump_px: float = 1.5
    rectify: bool = False
    vertical_alignment: bool = True
    alignment_period: int = 15

    def __post_init__(self) -> None:
        problem = config_problem(self)
        if problem is not None:
            raise ValueError(problem)

    @classmethod
    def from_mapping(cls, values: Any) -> StereoConfig:
        """Build from a mapping that holds (at least) every field name, e.g. the node's parameters."""
        return cls(**{f.name: values[f.name] for f in fields(cls)})


def config_problem(config: StereoConfig) -> str | None:
    """The first reason ``config`` is invalid, or None. Checks single values and their combinations."""
    for problem in (
        check_algorithm(config.algorithm),
        check_num_disparities(config.num_disparities),
        check_block_size(config.block_size),
    ):
        if problem is not None:
            return problem
    if not 1 <= config.prefilter_cap <= 63:
        return f"prefilter_cap must be in [1, 63], got {config.prefilter_cap}"
    for name in ("uniqueness_ratio", "texture_threshold", "speckle_window_size", "speckle_range"):
        if getattr(config, name) < 0:
            return f"{name} must be >= 0, got {getattr(config, name)}"
    if not (math.isfinite(config.min_depth_m) and config.min_depth_m > 0.0):
        return f"min_depth_m must be a positive finite depth, got {config.min_depth_m}"
    if not (math.isfinite(config.max_disparity_jump_px) and config.max_disparity_jump_px >= 0.0):
        return f"max_disparity_jump_px must be a finite value >= 0, got {config.max_disparity_jump_px}"
    if config.alignment_period < 1:
        return f"alignment_period must be >= 1, got {config.alignment_period}"
    if not config.max_depth_m > config.min_depth_m:  # also rejects NaN
        return f"max_depth_m ({config.max_depth_m}) must be greater than min_depth_m ({config.min_depth_m})"
    return None


@dataclass(frozen=True)
class StereoTimings:
    """Wall time of each stage of one pair [s]: ``match_s`` = the OpenCV matcher; ``reproject_s`` = depth
    limits, valid mask and points (of the match used); ``total_s`` = the whole pair; ``rectify_s`` = the
    rest: grey conversion, input checks, (with ``rectify``) remapping and the vertical alignment (its
    correction on every pair; on a measuring pair, the wait for the measurement beyond the overlapped
    match, and a second match if the new estimate moved the pixels)."""

    rectify_s: float
    match_s: float
    reproject_s: float
    total_s: float


@dataclass(frozen=True)
class StereoResult:
    """The output of one pair.

    Attributes:
        disparity_px: (H, W) float32 disparity [px] of the (rectified) left image; pixels that are not
            valid hold ``min_disparity - 1`` (the ``stereo_msgs/DisparityImage`` convention).
        valid: (H, W) bool, True where a point was produced.
        points_m: (N, 3) float32 points [m] in the left camera's optical frame, one per valid pixel in
            row-major order (N = ``valid.sum()``).
        focal_px: rectified focal length fx [px] (DisparityImage ``f``).
        baseline_m: stereo baseline [m] (DisparityImage ``T``).
        min_disparity_px / max_disparity_px: the disparity search range [px].
        valid_window: (x, y, width, height) of the image region where matching is possible [px].
        timings: per-stage wall time.
        alignment: the vertical misalignment model in use (zero tracks: none measured, or disabled).
    """

    disparity_px: np.ndarray
    valid: np.ndarray
    points_m: np.ndarray
    focal_px: float
    baseline_m: float
    min_disparity_px: float
    max_disparity_px: float
    valid_window: tuple[int, int, int, int]
    timings: StereoTimings
    alignment: AlignmentEstimate = AlignmentEstimate()


def to_grey(image: np.ndarray, encoding: str) -> np.ndarray:
    """An 8-bit single channel image for the matchers, from an image of ``encoding``.

    ``mono8`` passes through; colour encodings are converted with OpenCV's luminance weights; ``mono16``
    is scaled by 1/256. Raises :class:`StereoInputError` for other encodings or a shape that does not
    match the encoding.
    """
    if encoding not in SUPPORTED_ENCODINGS:
        raise StereoInputError(f"unsupported encoding {encoding!r}; expected one of {SUPPORTED_ENCODINGS}",
                               "encoding")
    channels = {"mono8": 1, "mono16": 1, "bgr8": 3, "rgb8": 3, "bgra8": 4, "rgba8": 4}[encoding]
    image = np.asarray(image)
    shape_ok = image.ndim == 2 if channels == 1 else (image.ndim == 3 and image.shape[2] == channels)
    if not shape_ok:
        raise StereoInputError(f"image of shape {image.shape} does not match encoding {encoding!r}",
                               "encoding")
    if encoding == "mono8":
        return np.ascontiguousarray(image, dtype=np.uint8)
    if encoding == "mono16":
        return (np.asarray(image, dtype=np.uint16) >> 8).astype(np.uint8)
    code = {
        "bgr8": cv2.COLOR_BGR2GRAY, "rgb8": cv2.COLOR_RGB2GRAY,
        "bgra8": cv2.COLOR_BGRA2GRAY, "rgba8": cv2.COLOR_RGBA2GRAY,
    }[encoding]
    return cv2.cvtColor(np.ascontiguousarray(image, dtype=np.uint8), code)


def reprojection_matrix(left: CameraModel, right: CameraModel) -> np.ndarray:
    """The 4x4 ``Q`` with ``[X, Y, Z, W]^T = Q [u, v, d, 1]^T`` from the pair's ``P`` matrices.

    Same convention as ``cv2.reprojectImageTo3D`` and ``image_geometry.StereoCameraModel``; the
    point is ``(X, Y, Z) / W`` in the rectified left optical frame [m].
    """
    fx, fy, cx, cy = left.fx, left.fy, left.cx, left.cy
    baseline = stereo_baseline_m(right)
    return np.array([
        [1.0, 0.0, 0.0, -cx],
        [0.0, fx / fy, 0.0, -cy * fx / fy],
        [0.0, 0.0, 0.0, fx],
        [0.0, 0.0, 1.0 / baseline, -(cx - right.cx) / baseline],
    ])


def check_pair(
    left_image: np.ndarray, right_image: np.ndarray, left: CameraModel, right: CameraModel
) -> float:
    """Validate a grey pair and its calibration; returns the baseline [m].

    Raises :class:`StereoInputError` naming the problem: left/right size mismatch, an image size that
    differs from its CameraInfo, a zero or non-finite focal length, a non-positive baseline, or left
    and right focal lengths that differ (not a rectified pair).
    """
    if left_image.shape != right_image.shape:
        raise StereoInputError(
            f"left image is {left_image.shape[1]}x{left_image.shape[0]} but right image is "
            f"{right_image.shape[1]}x{right_image.shape[0]}", "size_mismatch")
    for side, image, model in (("left", left_image, left), ("right", right_image, right)):
        if (image.shape[1], image.shape[0]) != (model.width, model.height):
            raise StereoInputError(
                f"{side} image is {image.shape[1]}x{image.shape[0]} but its CameraInfo says "
                f"{model.width}x{model.height}", "camera_info_size")
        if not np.all(np.isfinite(model.P)):
            raise StereoInputError(f"{side} CameraInfo P has non-finite entries", "calibration")
        if model.fx == 0.0 or model.fy == 0.0:
            raise StereoInputError(
                f"{side} CameraInfo has zero focal length (P[0,0]={model.fx}, P[1,1]={model.fy})",
                "focal_length")
    if abs(left.fx - right.fx) > FOCAL_MISMATCH_TOLERANCE * abs(left.fx):
        raise StereoInputError(f"left fx {left.fx} and right fx {right.fx} differ: not a rectified pair",
                               "calibration")
    baseline = -right.Tx / right.fx
    if not baseline > 0.0:
        raise StereoInputError(
            f"stereo baseline must be positive, got {baseline} m (right CameraInfo P[0,3] = {right.Tx})",
            "baseline")
    return baseline


def measures_alignment(index: int, period: int) -> bool:
    """True for the pairs (0-based ``index`` of the processor's pairs) that measure the vertical alignment:
    the first, then every ``period``-th from ``period // 2`` on (period 15: 0, 7, 22, 37, ...).

    A measuring pair costs more CPU (the measurement runs beside the match). The map's iteration is
    closed by the first pair and then by a whole number of camera periods (30 pairs at 30 Hz and 1 s, 5 in
    the lockstep experiment), usually a multiple of the period: measuring half a period later keeps the
    measurement off the pair whose map, plan and gaze decision the graph is waiting for."""
    if index == 0:
        return True
    offset = index - period // 2
    return offset >= 0 and offset % period == 0


class StereoProcessor:
    """Disparity and 3D points from stereo pairs, with a fixed :class:`StereoConfig`.

    The matcher is built once per config (:meth:`set_config` swaps it); rectification maps are cached
    until a camera's calibration changes.
    """

    def __init__(self, config: StereoConfig | None = None) -> None:
        self._rect_cache: dict[str, tuple[CameraModel, np.ndarray, np.ndarray]] = {}
        self._ray_cache: tuple[tuple, np.ndarray, np.ndarray] | None = None
        self._alignment: VerticalAlignment | None = None
        self._measure_pool: ThreadPoolExecutor | None = None
        self._pairs = 0
        self.set_config(config or StereoConfig())

    @property
    def config(self) -> StereoConfig:
        """The current configuration."""
        return self._config

    def set_config(self, config: StereoConfig) -> None:
        """Use ``config`` from the next :meth:`process` call on (rectification maps are kept)."""
        self._config = config
        self._matcher = make_matcher(config)
        if config.vertical_alignment and self._alignment is None:
            self._alignment = VerticalAlignment(max_disparity_px=config.num_disparities)
        elif not config.vertical_alignment:
            self._alignment = None

    def rectify(self, side: str, image: np.ndarray, model: CameraModel) -> np.ndarray:
        """Undistort and rectify ``image`` with its CameraInfo (K, D, R, P); maps cached per side."""
        cached = self._rect_cache.get(side)
        if cached is None or cached[0] != model:
            cached = (model, *_rectify_maps(model))
            self._rect_cache[side] = cached
        return cv2.remap(image, cached[1], cached[2], cv2.INTER_LINEAR)

    def process(
        self,
        left: np.ndarray,
        right: np.ndarray,
        left_model: CameraModel,
        right_model: CameraModel,
        encoding: str = "mono8",
    ) -> StereoResult:
        """Match one pair and reproject its valid pixels.

        On a pair that measures the vertical alignment (:func:`measures_alignment`), the measurement
        runs in a helper thread (OpenCV releases the GIL) while this thread matches the pair corrected with
        the estimate *before* it; if the new estimate corrects the right image to the very same pixels (it
        stays below ``min_correction_px``, or does not move), that match is the result, else the pair is
        matched again with the new correction. The result is the same as measuring first, then matching.

        Args:
            left, right: images of ``encoding`` (see :func:`to_grey`), rectified unless ``config.rectify``.
            left_model, right_model: their calibration (CameraInfo); ``P`` gives the rectified geometry.
            encoding: ``sensor_msgs`` encoding name of both images.

        Raises:
            StereoInputError: naming the problem (see :func:`check_pair`, :func:`to_grey`).
        """
        cfg = self._config
        t0 = time.perf_counter()
        left_grey, right_grey = to_grey(left, encoding), to_grey(right, encoding)
        baseline = check_pair(left_grey, right_grey, left_model, right_model)
        if cfg.rectify:
            left_grey = self.rectify("left", left_grey, left_model)
            right_grey = self.rectify("right", right_grey, right_model)
        alignment = AlignmentEstimate()
        matched = None
        if self._alignment is not None:
            camera = (right_model.fx, right_model.cx, right_model.cy)
            corrected = self._alignment.correct(right_grey, *camera)  # with the estimate so far
            if measures_alignment(self._pairs, cfg.alignment_period):
                measuring = self._measurer().submit(self._alignment.update, left_grey, right_grey, *camera)
                try:
                    matched = self._match(left_grey, corrected, left_model, right_model, baseline)
                except Exception:
                    measuring.result()  # a failed measurement comes first, as when it ran first
                    self._pairs += 1  # the pair counts, as when the matcher failed after the measurement
                    raise
                measuring.result()  # the measurement's own exception, if any, goes to the caller
                updated = self._alignment.correct(right_grey, *camera)
                if updated is not corrected and not np.array_equal(updated, corrected):
                    matched = None  # the new estimate moves pixels: match the newly corrected image
                corrected = updated
            right_grey = corrected
            alignment = self._alignment.estimate
        self._pairs += 1
        if matched is None:
            matched = self._match(left_grey, right_grey, left_model, right_model, baseline)
        disparity, valid, points, match_s, reproject_s = matched
        total = time.perf_counter() - t0

        height, width = left_grey.shape
        window = _valid_window(width, height, cfg)
        return StereoResult(
            disparity_px=disparity, valid=valid, points_m=points, focal_px=left_model.fx, baseline_m=baseline,
            min_disparity_px=float(cfg.min_disparity),
            max_disparity_px=float(cfg.min_disparity + cfg.num_disparities - 1),
            valid_window=window,
            timings=StereoTimings(rectify_s=total - match_s - reproject_s, match_s=match_s,
                                  reproject_s=reproject_s, total_s=total),
            alignment=alignment,
        )

    def _measurer(self) -> ThreadPoolExecutor:
        """The helper thread of the alignment measurements (made on first use)."""
        if self._measure_pool is None:
            self._measure_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="stereo_alignment")
        return self._measure_pool

    def _match(self, left_grey: np.ndarray, right_grey: np.ndarray, left_model: CameraModel,
               right_model: CameraModel, baseline: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
        """Match a grey pair ready for the matcher and reproject its valid pixels: ``(disparity, valid,
        points, match_s, reproject_s)`` (the two wall times [s])."""
        cfg = self._config
        t1 = time.perf_counter()
        try:
            raw = self._matcher.compute(left_grey, right_grey)
        except cv2.error as exc:
            raise StereoInputError(f"OpenCV matcher rejected the pair: {exc}", "matcher") from exc
        t2 = time.perf_counter()

        fx = left_model.fx
        delta_cx = left_model.cx - right_model.cx
        fb = fx * baseline
        # Depth limits in raw fixed-point disparity: Z in [min, max]  <=>  d - dcx in [fB/max, fB/min].
        lo = max(cfg.min_disparity, delta_cx + fb / cfg.max_depth_m) * DISPARITY_SCALE
        hi = (delta_cx + fb / cfg.min_depth_m) * DISPARITY_SCALE
        valid = (raw >= lo) & (raw <= hi)
        if cfg.max_disparity_jump_px > 0.0:
            valid &= _smooth_disparity(raw, valid, cfg.block_size // 2 + 1,
                                       cfg.max_disparity_jump_px * DISPARITY_SCALE)
        disparity = raw.astype(np.float32) * np.float32(1.0 / DISPARITY_SCALE)
        disparity[~valid] = cfg.min_disparity - 1

        ray_x, ray_y = self._rays(left_model)
        with np.errstate(over="ignore"):  # an absurd calibration (f B beyond float32): inf depths, dropped later
            depth = np.float32(fb) / (disparity[valid] - np.float32(delta_cx))
        points = np.empty((depth.size, 3), dtype=np.float32)
        points[:, 0] = ray_x[valid] * depth
        points[:, 1] = ray_y[valid] * depth
        points[:, 2] = depth
        if not np.array_equal(left_model.R, np.eye(3)):
            points = points @ left_model.R.astype(np.float32)  # rows: R^T p, rectified -> camera frame
        t3 = time.perf_counter()
        return disparity, valid, points, t2 - t1, t3 - t2

    def _rays(self, model: CameraModel) -> tuple[np.ndarray, np.ndarray]:
        """Per-pixel ``(u - cx) / fx`` and ``(v - cy) / fy`` (float32, (H, W)), cached per geometry."""
        key = (model.width, model.height, model.fx, model.fy, model.cx, model.cy)
        if self._ray_cache is None or self._ray_cache[0] != key:
            u = (np.arange(model.width, dtype=np.float64) - model.cx) / model.fx
            v = (np.arange(model.height, dtype=np.float64) - model.cy) / model.fy
            ray_x = np.broadcast_to(u.astype(np.float32), (model.height, model.width)).copy()
            ray_y = np.broadcast_to(v.astype(np.float32)[:, None], (model.height, model.width)).copy()
            self._ray_cache = (key, ray_x, ray_y)
        return self._ray_cache[1], self._ray_cache[2]


def _smooth_disparity(raw: np.ndarray, valid: np.ndarray, half_width_px: int, max_jump: float) -> np.ndarray:
    """True where the valid disparities within ``half_width_px`` columns and one row of a pixel span at
    most ``max_jump`` (raw units); invalid neighbours are ignored."""
    kernel = np.ones((3, 2 * half_width_px + 1), np.uint8)
    as_max = np.where(valid, raw, np.int16(-32768)).astype(np.int16)
    as_min = np.where(valid, raw, np.int16(32767)).astype(np.int16)
    spread = cv2.dilate(as_max, kernel).astype(np.int32) - cv2.erode(as_min, kernel).astype(np.int32)
    return spread <= max_jump


def make_matcher(cfg: StereoConfig) -> Any:
    """The OpenCV matcher object for ``cfg``."""
    if cfg.algorithm == "bm":
        matcher = cv2.StereoBM_create(numDisparities=cfg.num_disparities, blockSize=cfg.block_size)
        matcher.setMinDisparity(cfg.min_disparity)
        matcher.setUniquenessRatio(cfg.uniqueness_ratio)
        matcher.setTextureThreshold(cfg.texture_threshold)
        matcher.setSpeckleWindowSize(cfg.speckle_window_size)
        matcher.setSpeckleRange(cfg.speckle_range)
        matcher.setPreFilterCap(cfg.prefilter_cap)
        return matcher
    area = cfg.block_size * cfg.block_size
    return cv2.StereoSGBM_create(
        minDisparity=cfg.min_disparity,
        numDisparities=cfg.num_disparities,
        blockSize=cfg.block_size,
        P1=8 * area,  # OpenCV's recommended smoothness penalties for one channel
        P2=32 * area,
        preFilterCap=cfg.prefilter_cap,
        uniquenessRatio=cfg.uniqueness_ratio,
        speckleWindowSize=cfg.speckle_window_size,
        speckleRange=cfg.speckle_range,
        mode=cv2.STEREO_SGBM_MODE_SGBM,
    )


def _rectify_maps(model: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """``initUndistortRectifyMap`` from K, D, R, P (fisheye variant for ``equidistant``)."""
    if model.distortion_model not in SUPPORTED_DISTORTION_MODELS:
        raise StereoInputError(
            f"unsupported distortion model {model.distortion_model!r}; expected one of "
            f"{SUPPORTED_DISTORTION_MODELS}", "calibration")
    size = (int(model.width), int(model.height))
    new_k = model.P[:, :3]
    if model.distortion_model == "equidistant":
        return cv2.fisheye.initUndistortRectifyMap(model.K, model.D[:4], model.R, new_k, size, cv2.CV_16SC2)
    return cv2.initUndistortRectifyMap(model.K, model.D, model.R, new_k, size, cv2.CV_16SC2)


def _valid_window(width: int, height: int, cfg: StereoConfig) -> tuple[int, int, int, int]:
    """(x, y, width, height) [px] where the matcher can produce disparities (OpenCV's valid ROI)."""
    full = (0, 0, width, height)
    x, y, w, h = cv2.getValidDisparityROI(full, full, cfg.min_disparity, cfg.num_disparities, cfg.block_size)
    return int(x), int(y), int(w), int(h)
