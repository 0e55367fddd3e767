"""Fixed, recorded inputs of ``gaze-nav-bench``: stereo pairs rendered once by the simulator.

The bench must not count the simulator's cost, so the pairs are rendered once here and then replayed.
A recording is a head sweep in the paper's room (:func:`gaze_nav.sim.scenario.default_scenario_path`):
the robot stands at its start pose and the neck pans and tilts smoothly (yaw ``±sweep_yaw_deg``, pitch
around ``pitch_deg``) over exactly one period, so cycling through the frames replays a seamless,
continuous motion at the camera rate. Stamps start at :data:`EPOCH_NS` and advance by the camera period.

Only the images are costly; they are cached in the bench cache directory (:func:`cache_dir`) as one
``.npz`` per recording, under a key hashing the recording's parameters, the scenario file and the
simulator's source, so a changed renderer or scene is re-rendered. Camera models and poses are
recomputed from the neck angles (cheap and exact).

Pure numpy + the simulator; no ROS.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gaze_nav.camera_model import CameraModel
from gaze_nav.geometry import planar_transform

#: First stamp of a recording [ns] (a fixed epoch, never 0).
EPOCH_NS = 1_000_000_000
#: Bump when the cache layout changes.
_FORMAT = 1


def cache_dir() -> Path:
    """The bench cache: ``$GAZE_NAV_CACHE_DIR``, else ``$XDG_CACHE_HOME/gaze_nav``, else
    ``~/.cache/gaze_nav``."""
    override = os.environ.get("GAZE_NAV_CACHE_DIR")
    if override:
        return Path(override)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "gaze_nav"


@dataclass(frozen=True)
class RecordingSpec:
    """What to record.

    Attributes:
        n_frames: stereo pairs (one period of the head sweep).
        width, height: image size [px].
        rate_hz: camera rate [Hz] (stamp spacing).
        sweep_yaw_deg: neck yaw amplitude [deg].
        pitch_deg: mean neck pitch [deg] (positive = looking down).
        sweep_pitch_deg: neck pitch amplitude [deg].
        seed: image noise seed.
        scenario_path: scenario YAML ("" = the default paper scenario).
    """

    n_frames: int = 90
    width: int = 320
    height: int = 240
    rate_hz: float = 30.0
    sweep_yaw_deg: float = 35.0
    pitch_deg: float = 20.0
    sweep_pitch_deg: float = 10.0
    seed: int = 0
    scenario_path: str = ""

    def neck_angles(self) -> np.ndarray:
        """(n_frames, 2) neck ``(yaw, pitch)`` [rad] of each frame: one period of a smooth sweep."""
        phase = 2.0 * math.pi * np.arange(self.n_frames) / self.n_frames
        yaw = np.radians(self.sweep_yaw_deg) * np.sin(phase)
        pitch = np.radians(self.pitch_deg) + np.radians(self.sweep_pitch_deg) * np.cos(phase)
        return np.stack([yaw, pitch], axis=1)


@dataclass(frozen=True, eq=False)
class Recording:
    """Recorded stereo pairs and everything needed to replay them.

    Attributes:
        spec: what was recorded.
        left, right: (n, H, W) uint8 rectified mono8 images.
        neck: (n, 2) neck ``(yaw, pitch)`` [rad] per frame.
        left_model, right_model: the rectified pair's calibration (frame ids = optical frames).
        t_odom_base: (4, 4) the robot base pose (it stands still).
        t_base_left, t_base_right: (n, 4, 4) optical frames in ``base_footprint`` per frame.
        goal_xy_m: the scenario's walk goal (x, y) in odom [m].
    """

    spec: RecordingSpec
    left: np.ndarray
    right: np.ndarray
    neck: np.ndarray
    left_model: CameraModel
    right_model: CameraModel
    t_odom_base: np.ndarray
    t_base_left: np.ndarray
    t_base_right: np.ndarray
    goal_xy_m: tuple[float, float]

    def __len__(self) -> int:
        return len(self.left)

    @property
    def period_ns(self) -> int:
        """Camera period [ns]."""
        return int(round(1e9 / self.spec.rate_hz))

    def stamp_ns(self, index: int) -> int:
        """Stamp of replayed frame ``index`` (any non-negative int; frames cycle)."""
        return EPOCH_NS + index * self.period_ns

    def t_odom_left(self, index: int) -> np.ndarray:
        """(4, 4) left optical frame in odom for (cycled) frame ``index``."""
        return self.t_odom_base @ self.t_base_left[index % len(self)]


def _source_hash(spec: RecordingSpec, scenario_file: Path) -> str:
    """Cache key: the spec, the scenario file and the simulator's / head model's source."""
    import gaze_nav.camera_model as camera_module
    import gaze_nav.core.kobian as kobian_module
    import gaze_nav.sim.render as render_module
    import gaze_nav.sim.scenario as scenario_module
    import gaze_nav.sim.scene as scene_module

    digest = hashlib.sha256(f"{_FORMAT}|{spec!r}".encode())
    for path in [scenario_file] + [Path(m.__file__) for m in (camera_module, kobian_module, render_module,
                                                              scenario_module, scene_module)]:
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def record(spec: RecordingSpec | None = None, directory: Path | None = None,
           use_cache: bool = True) -> Recording:
    """Render (or load from the cache) the recording of ``spec``.

    Raises ``ImportError`` when the simulator is not available.
    """
    from gaze_nav.core.kobian import HeadGeometry, camera_poses
    from gaze_nav.sim.render import StereoRig
    from gaze_nav.sim.scenario import default_scenario_path, load_scenario
    from gaze_nav.sim.scene import Scene

    spec = spec or RecordingSpec()
    scenario_file = Path(spec.scenario_path) if spec.scenario_path else default_scenario_path()
    scenario = load_scenario(scenario_file)
    geometry = HeadGeometry()
    rig = StereoRig.for_geometry(geometry, width=spec.width, height=spec.height)
    neck = spec.neck_angles()
    poses = [camera_poses(geometry, float(yaw), float(pitch)) for yaw, pitch in neck]
    t_base_left = np.stack([p[0] for p in poses])
    t_base_right = np.stack([p[1] for p in poses])
    x, y, yaw = scenario.robot_start
    t_odom_base = planar_transform(x, y, yaw)

    directory = directory or cache_dir()
    path = directory / f"bench_inputs-{spec.width}x{spec.height}-{_source_hash(spec, scenario_file)}.npz"
    images = None
    if use_cache and path.is_file():
        try:
            with np.load(path) as data:
                images = (data["left"], data["right"])
        except (OSError, KeyError, ValueError):
            images = None  # a damaged cache file: render again
    if images is None:
        scene = Scene.from_scenario(scenario)
        rng = np.random.default_rng(spec.seed)
        left = np.empty((spec.n_frames, spec.height, spec.width), dtype=np.uint8)
        right = np.empty_like(left)
        for i, (t_left, t_right) in enumerate(poses):
            left[i], right[i] = rig.render_pair(scene, t_odom_base @ t_left, t_odom_base @ t_right, rng)
        images = (left, right)
        if use_cache:
            directory.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=directory, suffix=".npz", delete=False) as tmp:
                np.savez(tmp, left=left, right=right)
            os.replace(tmp.name, path)
            for stale in directory.glob(f"bench_inputs-{spec.width}x{spec.height}-*.npz"):
                if stale != path:  # recordings of an older simulator / scenario
                    stale.unlink(missing_ok=True)
    return Recording(spec, images[0], images[1], neck, rig.left, rig.right, t_odom_base, t_base_left,
                     t_base_right, (float(scenario.goal[0]), float(scenario.goal[1])))
