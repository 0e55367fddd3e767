"""The simulated driver of ``kobian_bridge``: a KOBIAN-like robot, its stereo head and a room.

A thin adapter from :class:`~gaze_nav.drivers.base.KobianDriver` to
:class:`gaze_nav.sim.world.Simulator` (pure numpy): time is the simulator's and only advances in
:meth:`MockDriver.step`, so a run driven step by step (lockstep) is reproducible; a live bridge first
moves the clock to the wall time (:meth:`MockDriver.set_time_ns`) and then steps it by the elapsed
wall time. The rectified stereo pair is rendered by ray casting the scenario room
(:mod:`gaze_nav.sim.render`, a compiled kernel that releases the GIL), with the robot's own body
(``DriverSettings.body_boxes``) riding on the base if ``DriverSettings.render_body``. No rclpy here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gaze_nav.camera_model import CameraModel
from gaze_nav.core.body import BodyModel
from gaze_nav.core.neck_trajectory import NeckTrajectory
from gaze_nav.drivers.base import DriverSettings, RejectFn
from gaze_nav.sim.render import StereoRig
from gaze_nav.sim.scenario import default_scenario_path, load_scenario
from gaze_nav.sim.world import Simulator

__all__ = ["MockDriver", "create"]


class MockDriver:
    """:class:`~gaze_nav.drivers.base.KobianDriver` over a :class:`~gaze_nav.sim.world.Simulator`.

    The simulator stays reachable as :attr:`simulator` for ground truth (collision, goal reached).
    """

    simulated = True

    def __init__(self, simulator: Simulator) -> None:
        self.simulator = simulator

    @classmethod
    def from_settings(cls, settings: DriverSettings) -> MockDriver:
        """Build the simulator from the settings' scenario (empty: the installed ``paper.yaml``).

        Raises:
            gaze_nav.sim.scenario.ScenarioError: the scenario file is missing or malformed (a
                ``ValueError`` naming the file and the bad field).
        """
        scenario = load_scenario(settings.scenario_path or default_scenario_path())
        left_frame, right_frame = settings.camera_frames
        rig = StereoRig.for_geometry(settings.geometry, left_frame_id=left_frame, right_frame_id=right_frame)
        body = BodyModel.from_flat(settings.body_boxes) if settings.render_body else None
        return cls(Simulator(scenario, settings.geometry, rig, seed=settings.seed, body=body))

    def ready(self) -> bool:
        """Always True: the simulated state exists from the start."""
        return True

    def time_ns(self) -> int:
        """Simulated time [ns]."""
        return int(self.simulator.time_ns)

    def set_time_ns(self, time_ns: int) -> None:
        """Restart simulated time at ``time_ns`` [ns] (> 0): the live bridge's wall clock at start."""
        self.simulator.set_time_ns(time_ns)

    def set_neck_target(self, yaw_rad: float, pitch_rad: float) -> None:
        """Set the simulated neck's target [rad]; it moves there within the speed and acceleration limits."""
        self.simulator.set_neck_target(yaw_rad, pitch_rad)

    def send_neck_trajectory(self, trajectory: NeckTrajectory) -> None:
        """The simulated neck follows ``trajectory`` exactly (its head pose at an image stamp comes from it)."""
        self.simulator.set_neck_trajectory(trajectory)

    def neck_angles(self) -> tuple[float, float]:
        """Simulated neck (yaw, pitch) [rad]."""
        return self.simulator.neck_angles

    def T_odom_base(self) -> np.ndarray:  # noqa: N802 - transform naming convention
        """Simulated base pose in odom (4×4)."""
        return self.simulator.T_odom_base

    def camera_poses_base(self) -> tuple[np.ndarray, np.ndarray]:
        """Simulated optical-frame poses in ``base_footprint``."""
        return self.simulator.camera_poses_base()

    def follow_path(self, times_s: np.ndarray, poses: np.ndarray, start_time_ns: int) -> None:
        """Walk the simulated base along the timed path (``ValueError`` for a malformed one)."""
        self.simulator.follow_path(times_s, poses, start_time_ns)

    def step(self, dt_s: float) -> None:
        """Advance simulated time by ``dt_s`` [s]."""
        self.simulator.step(dt_s)

    def camera_models(self) -> tuple[CameraModel, CameraModel]:
        """The simulated rig's rectified left and right camera models."""
        return self.simulator.rig.left, self.simulator.rig.right

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """Render the stereo pair (mono8 (H, W) uint8 each) at the current simulated state."""
        return self.simulator.render()

    def diagnostics(self) -> dict[str, Any]:
        """Ground-truth values for ``/diagnostics``: collision, goal reached, walking."""
        return {
            "collided": self.simulator.collided,
            "reached_goal": self.simulator.reached_goal(),
            "walking": self.simulator.walking,
        }

    def close(self) -> None:
        """Nothing to release."""


def create(node: Any, settings: DriverSettings, reject: RejectFn | None = None) -> MockDriver:
    """Factory registered as ``mock`` in :data:`gaze_nav.drivers.base.DRIVERS` (``node`` is unused)."""
    return MockDriver.from_settings(settings)
