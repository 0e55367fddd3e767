"""Neck trajectories: the planner's profiles (exact), and the bridge's command stream over a walk played
into a fake joint trajectory controller that fails on a joint, speed or acceleration limit or on a velocity
jump between consecutive trajectories.

The fake controller interpolates each ``JointTrajectory`` as ros2_control's joint_trajectory_controller
does with positions + velocities (cubic Hermite between points, its own implementation here), starts a
trajectory at its ``header.stamp`` and replaces the running one there.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped
from std_msgs.msg import Header
from test_walk_path import path_msg

from gaze_nav.conversions.time import stamp_to_ns
from gaze_nav.core.kobian import HeadGeometry, camera_poses, clamp_angles, gaze_angles
from gaze_nav.core.neck_trajectory import GRID_S, TRACK_S, NeckTrajectory, plan_neck_trajectory
from gaze_nav.drivers.mock import MockDriver
from gaze_nav.geometry import invert, transform_points
from gaze_nav.nodes.kobian_bridge import KobianBridge
from gaze_nav.sim.render import StereoRig
from gaze_nav.sim.scenario import parse_scenario
from gaze_nav.sim.world import Simulator

GEOMETRY = HeadGeometry()
V, A = GEOMETRY.max_speed_rad_s, GEOMETRY.max_accel_rad_s2
EMPTY_ROOM = {"name": "empty", "room": {"size_m": [8.0, 8.0], "wall_height_m": 2.5},
              "robot": {"x": 0.0, "y": 0.0, "yaw_deg": 0.0}, "goal": {"x": 2.0, "y": 0.0}, "obstacles": []}


def dense(trajectory: NeckTrajectory, step_s: float = 0.001):
    """(times [s], positions, velocities, accelerations) sampled every ``step_s`` over the trajectory."""
    times = np.arange(0.0, trajectory.duration_s + step_s, step_s)
    samples = [trajectory.sample(trajectory.start_ns + int(round(t * 1e9))) for t in times]
    return times, *(np.array([s[i] for s in samples]) for i in range(3))


# ------------------------------------------------------------------------------------ the planner
def test_a_gaze_change_is_the_time_optimal_trapezoid_on_a_millisecond_grid():
    trajectory = plan_neck_trajectory(GEOMETRY, 5_000, [0.0, 0.0], [0.0, 0.0], [math.radians(60.0),
                                                                                  math.radians(5.0)])
    # yaw: 0.25 s ramp to 90 deg/s (11.25 deg), coast 37.5 deg (0.41667 s, rounded up to 0.417 s at a
    # speed solved for the distance), 0.25 s brake; pitch: a triangle of 2 x sqrt(5 / 360) = 0.118 s
    ramp, coast = 0.25, 0.417
    top = math.radians(60.0) / (ramp + coast)
    half = math.ceil(math.sqrt(math.radians(5.0) / A) / GRID_S) * GRID_S
    assert trajectory.duration_s == pytest.approx(2 * ramp + coast, abs=1e-12)
    assert trajectory.start_ns == 5_000 and trajectory.times_s[0] == 0.0
    np.testing.assert_array_equal(trajectory.positions[-1], [math.radians(60.0), math.radians(5.0)])
    np.testing.assert_array_equal(trajectory.velocities[-1], [0.0, 0.0])
    np.testing.assert_allclose(trajectory.times_s, [0.0, half, 2 * half, ramp, ramp + coast, 2 * ramp + coast],
                               atol=1e-12)
    times, positions, velocities, accelerations = dense(trajectory)
    assert np.abs(velocities).max() <= V and top <= V and top == pytest.approx(V, rel=1e-3)
    assert np.abs(accelerations).max() <= A * (1 + 1e-9)
    i = int(round(0.5 / 0.001))  # coasting
    assert velocities[i, 0] == pytest.approx(top, abs=1e-9) and velocities[i, 1] == pytest.approx(0.0, abs=1e-12)
    assert positions[i, 0] == pytest.approx(0.5 * top * ramp + top * (0.5 - ramp), abs=1e-9)
    # every piece on the millisecond grid: a controller's nanosecond times are exact
    np.testing.assert_allclose(trajectory.times_s / GRID_S, np.round(trajectory.times_s / GRID_S), atol=1e-9)


def test_a_moving_start_brakes_first_and_a_moving_target_is_tracked_then_braked():
    # moving away from the target at full speed: brake (0.25 s), come back
    away = plan_neck_trajectory(GEOMETRY, 0, [0.0, 0.0], [-V, 0.0], [0.2, 0.0])
    _, positions, velocities, accelerations = dense(away)
    # (the brake's 0.25 s on the millisecond grid: the turning point within 0.2 % of the exact one)
    assert velocities[0, 0] == pytest.approx(-V) and positions[:, 0].min() == pytest.approx(-V * V / (2 * A), rel=2e-3)
    assert np.abs(accelerations).max() <= A * (1 + 1e-6) and positions[-1, 0] == pytest.approx(0.2, abs=1e-12)
    # a target moving at 20 deg/s: converged, the joint moves with it for TRACK_S, then brakes to rest
    rate = math.radians(20.0)
    moving = plan_neck_trajectory(GEOMETRY, 0, [0.0, 0.0], [0.0, 0.0], [0.3, 0.0], [rate, 0.0])
    assert moving.target_rate == (pytest.approx(rate), 0.0)
    times, positions, velocities, accelerations = dense(moving)
    braking = (moving.tracks_until_ns - moving.start_ns) * 1e-9
    tracking = (times > braking - TRACK_S + 1e-3) & (times < braking - 1e-3)
    assert tracking.sum() > 900  # a whole TRACK_S of tracking
    np.testing.assert_allclose(positions[tracking, 0], 0.3 + rate * times[tracking], atol=1e-9)
    np.testing.assert_allclose(velocities[tracking, 0], rate, atol=1e-9)
    assert moving.duration_s == pytest.approx(braking + math.ceil(rate / A / GRID_S) * GRID_S, abs=1e-9)
    assert np.abs(velocities).max() <= V * (1 + 1e-12) and np.abs(accelerations).max() <= A * (1 + 1e-6)


def test_a_moving_target_near_a_limit_stops_at_the_limit():
    high = GEOMETRY.yaw_limits_rad[1]
    rate = math.radians(30.0)
    # tracking already: it moves with the target until braking ends at the limit, not beyond it
    trajectory = plan_neck_trajectory(GEOMETRY, 0, [high - 0.1, 0.0], [rate, 0.0], [high - 0.1, 0.0], [rate, 0.0])
    _, positions, _, _ = dense(trajectory)
    assert trajectory.target_rate == (rate, 0.0)
    assert positions[:, 0].max() <= high and positions[-1, 0] == pytest.approx(high, abs=rate * GRID_S)
    # too far behind a target about to reach the limit: the target is taken as static
    behind = plan_neck_trajectory(GEOMETRY, 0, [high - 0.3, 0.0], [0.0, 0.0], [high - 0.1, 0.0], [rate, 0.0])
    assert behind.target_rate == (0.0, 0.0) and behind.positions[-1, 0] == high - 0.1
    # a target already clamped at the limit does not move
    clamped = plan_neck_trajectory(GEOMETRY, 0, [0.0, 0.0], [0.0, 0.0], [high + 0.5, 0.0], [rate, 0.0])
    assert clamped.target == (high, 0.0) and clamped.target_rate == (0.0, 0.0)


def test_a_start_that_cannot_brake_before_the_limit_stops_at_the_limit_and_the_bridge_survives_a_refusal():
    high = GEOMETRY.yaw_limits_rad[1]
    vmax = GEOMETRY.max_speed_rad_s
    # at the limit, at full speed towards it: no braking distance is left
    trajectory = plan_neck_trajectory(GEOMETRY, 0, [high - 1e-4, 0.0], [vmax, 0.0], [0.0, 0.0])
    assert trajectory.positions[:, 0].max() <= high
    assert trajectory.positions[-1, 0] == 0.0 and trajectory.velocities[-1, 0] == 0.0

    class RefusingDriver:
        """Stands in for a neck controller that refuses a trajectory."""

        def __init__(self) -> None:
            self.targets: list[tuple[float, float]] = []

        def send_neck_trajectory(self, _trajectory: NeckTrajectory) -> None:
            raise ValueError("neck trajectory leaves the joint limits")

        def set_neck_target(self, yaw: float, pitch: float) -> None:
            self.targets.append((yaw, pitch))

    driver = RefusingDriver()
    sent = []

    class Health:
        def reject(self, key: str, text: str) -> None:
            sent.append((key, text))

    # the bridge's fallback, as its gaze callback runs it: the target still reaches the neck
    bridge = KobianBridge.__new__(KobianBridge)
    bridge.driver, bridge.health = driver, Health()
    KobianBridge._send_neck(bridge, trajectory, 0.1, 0.2)
    assert driver.targets == [(0.1, 0.2)] and sent[0][0] == "neck_trajectory"


def test_consecutive_trajectories_join_without_a_jump():
    first = plan_neck_trajectory(GEOMETRY, 0, [0.0, 0.0], [0.0, 0.0], [0.8, -0.2])
    at = 300_000_000
    position, velocity, _ = first.sample(at)
    second = plan_neck_trajectory(GEOMETRY, at, position, velocity, [-0.5, 0.4])
    np.testing.assert_array_equal(second.positions[0], position)
    np.testing.assert_array_equal(second.velocities[0], velocity)
    _, positions, velocities, accelerations = dense(second)
    assert np.abs(velocities).max() <= V * (1 + 1e-12) and np.abs(accelerations).max() <= A * (1 + 1e-6)
    assert positions[-1] == pytest.approx([-0.5, 0.4], abs=1e-12)


# ------------------------------------------------------------------------------------ the fake controller
class LimitViolationError(AssertionError):
    """The command stream broke a limit of the neck or jumped in velocity."""


def hermite_state(t0, p0, v0, t1, p1, v1, t):
    """Position, velocity, acceleration of the cubic Hermite segment at ``t`` (the controller's own)."""
    h = t1 - t0
    s = (t - t0) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    e00, e10, e01, e11 = 12 * s - 6, 6 * s - 4, -12 * s + 6, 6 * s - 2
    position = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
    velocity = (d00 * p0 + d10 * h * v0 + d01 * p1 + d11 * h * v1) / h
    acceleration = (e00 * p0 + e10 * h * v0 + e01 * p1 + e11 * h * v1) / (h * h)
    return position, velocity, acceleration


class FakeNeckController:
    """Plays ``JointTrajectory`` commands like a joint trajectory controller and checks them."""

    def __init__(self, geometry: HeadGeometry, joint_names=("neck_yaw", "neck_pitch")) -> None:
        self.low = np.array([geometry.yaw_limits_rad[0], geometry.pitch_limits_rad[0]])
        self.high = np.array([geometry.yaw_limits_rad[1], geometry.pitch_limits_rad[1]])
        self.vmax, self.amax = geometry.max_speed_rad_s, geometry.max_accel_rad_s2
        self.joint_names = list(joint_names)
        self.current: tuple[int, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.received = 0
        self.checked_s = 0.0

    def state(self, time_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The controller's desired (position, velocity, acceleration) at ``time_ns``."""
        assert self.current is not None
        start, times, positions, velocities = self.current
        t = (time_ns - start) * 1e-9
        if t >= times[-1]:
            return positions[-1], np.zeros(2), np.zeros(2)
        k = max(int(np.searchsorted(times, t, side="right")) - 1, 0)
        return hermite_state(times[k], positions[k], velocities[k], times[k + 1], positions[k + 1],
                             velocities[k + 1], t)

    def receive(self, msg) -> None:
        if list(msg.joint_names) != self.joint_names:
            raise LimitViolationError(f"joint names {list(msg.joint_names)}")
        start = stamp_to_ns(msg.header.stamp)
        times = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in msg.points])
        positions = np.array([list(p.positions) for p in msg.points], dtype=float)
        velocities = np.array([list(p.velocities) for p in msg.points], dtype=float)
        if times[0] != 0.0 or np.any(np.diff(times) <= 0):
            raise LimitViolationError(f"time_from_start must start at 0 and increase: {times}")
        if np.any(velocities[-1] != 0.0):
            raise LimitViolationError("a trajectory must end at rest")
        if self.current is not None:
            if start < self.current[0]:
                raise LimitViolationError("a trajectory starts before the running one")
            self._check_span(start)
            position, velocity, _ = self.state(start)
            if np.max(np.abs(positions[0] - position)) > 1e-9:
                raise LimitViolationError(f"position jump {positions[0] - position} at {start}")
            if np.max(np.abs(velocities[0] - velocity)) > 1e-6:
                raise LimitViolationError(f"velocity jump {velocities[0] - velocity} rad/s at {start}")
        self.current = (start, times, positions, velocities)
        self.received += 1

    def finish(self) -> None:
        """Check the running trajectory to its end."""
        if self.current is not None:
            self._check_span(self.current[0] + int(round(self.current[1][-1] * 1e9)))

    def _check_span(self, until_ns: int) -> None:
        """The running trajectory from its start to ``until_ns``, every millisecond and at its points."""
        start, times, _, _ = self.current
        stamps = np.unique(np.concatenate([np.arange(start, until_ns + 1, 1_000_000),
                                           start + np.rint(times * 1e9).astype(np.int64)]))
        for stamp in stamps[stamps <= until_ns]:
            position, velocity, acceleration = self.state(int(stamp))
            if np.any(position < self.low - 1e-9) or np.any(position > self.high + 1e-9):
                raise LimitViolationError(f"position {position} beyond the joint limits at {stamp}")
            if np.max(np.abs(velocity)) > self.vmax * (1 + 1e-9):
                raise LimitViolationError(f"velocity {velocity} beyond {self.vmax} rad/s at {stamp}")
            if np.max(np.abs(acceleration)) > self.amax * (1 + 1e-6):
                raise LimitViolationError(f"acceleration {acceleration} beyond {self.amax} rad/s^2 at {stamp}")
        self.checked_s += (until_ns - start) * 1e-9


def test_the_fake_controller_catches_a_jump_and_a_speed_limit():
    from gaze_nav.drivers.topics import neck_trajectory, neck_trajectory_msg

    controller = FakeNeckController(GEOMETRY)
    controller.receive(neck_trajectory_msg(["neck_yaw", "neck_pitch"],
                                           plan_neck_trajectory(GEOMETRY, 1, [0, 0], [0, 0], [0.5, 0.0])))
    with pytest.raises(LimitViolationError, match="start at 0"):  # the old one-point command
        controller.receive(neck_trajectory(["neck_yaw", "neck_pitch"], (0.0, 0.0), (0.6, 0.0), V, 200_000_001))
    moving_state = plan_neck_trajectory(GEOMETRY, 200_000_001, [0.1, 0.0], [0.0, 0.0], [0.6, 0.0])  # from rest
    with pytest.raises(LimitViolationError, match="jump"):
        controller.receive(neck_trajectory_msg(["neck_yaw", "neck_pitch"], moving_state))
    fast = FakeNeckController(GEOMETRY)
    fast.receive(neck_trajectory_msg(["neck_yaw", "neck_pitch"], NeckTrajectory(
        1, np.array([0.0, 0.1]), np.array([[0.0, 0.0], [0.3, 0.0]]), np.array([[0.0, 0.0], [0.0, 0.0]]))))
    with pytest.raises(LimitViolationError, match="velocity|acceleration"):
        fast.finish()


# ------------------------------------------------------------------------------------ a walk
_path_msg = path_msg  # the walking tests' timed /planner/path


def corner_path():
    """1.5 m along x at 0.15 m/s, a quarter turn left in 3 s, 0.9 m along y (19 s): (times, poses)."""
    xs = np.arange(0.0, 1.5001, 0.15)
    poses = [(x, 0.0, 0.0) for x in xs]
    poses += [(1.5, 0.0, k * math.pi / 6) for k in (1, 2, 3)]
    poses += [(1.5, y, math.pi / 2) for y in np.arange(0.15, 0.9001, 0.15)]
    times = np.arange(len(poses), dtype=float)
    return times, np.array(poses)


def gaze_msg(point) -> PointStamped:
    msg = PointStamped(header=Header(frame_id="odom"))
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in point)
    return msg


def test_a_walk_with_gaze_changes_keeps_every_limit_and_has_no_velocity_jumps(ros):
    rig = StereoRig(width=32, height=24, baseline_m=GEOMETRY.baseline_m)
    driver = MockDriver(Simulator(parse_scenario(EMPTY_ROOM), GEOMETRY, rig))
    node = ros.node(KobianBridge, parameter_overrides={"lockstep": True, "camera_rate_hz": 0.5, "walk": True},
                    driver=driver)
    controller = FakeNeckController(GEOMETRY)
    original = node._command_pub.publish
    node._command_pub.publish = lambda msg: (controller.receive(msg), original(msg))
    sim = driver.simulator
    times, poses = corner_path()
    node._on_path(_path_msg(sim.time_ns, times, poses))
    targets = {0: (3.0, 1.0, 0.3), 60: (2.0, -1.0, 0.0), 130: (1.5, 1.5, 0.0), 200: (0.5, 2.5, 0.5),
               260: (3.0, 2.0, 0.2)}
    errors = []  # angle [deg] between the left optical axis and the gaze point, once converged
    last_change = reachable_since = 0
    for step in range(400):  # 20 s at 20 Hz
        if step in targets:
            node._on_gaze_target(gaze_msg(targets[step]))
            last_change = step
        node.step(0.05)
        # the mock's neck is the commanded trajectory at the sim time
        position, _, _ = controller.state(sim.time_ns)
        assert sim.neck_angles == pytest.approx(tuple(position), abs=1e-9)
        target = np.array([targets[last_change]])
        reachable = not clamp_angles(GEOMETRY, *gaze_angles(
            GEOMETRY, transform_points(invert(sim.T_odom_base), target)[0]))[2]
        reachable_since = reachable_since if reachable else step + 1
        if step - max(last_change, reachable_since) >= 20:  # 1 s after a gaze change, within the neck's reach
            left, _ = camera_poses(GEOMETRY, *sim.neck_angles)
            point = transform_points(invert(sim.T_odom_base @ left), target)[0]
            errors.append(math.degrees(math.acos(min(1.0, point[2] / np.linalg.norm(point)))))
    controller.finish()
    snapshot = node.health.snapshot()
    assert sim.base_pose == pytest.approx((1.5, 0.9, math.pi / 2), abs=1e-9) and not sim.walking
    assert controller.received == snapshot["neck_commands"] == len(targets) + snapshot["neck_tracking_updates"]
    assert controller.checked_s == pytest.approx(20.0, abs=1.5)
    # small continuous updates while walking, not a command per state tick
    assert 10 <= snapshot["neck_tracking_updates"] <= 400 / 4, snapshot["neck_tracking_updates"]
    assert len(errors) > 150 and max(errors) < 0.5, (len(errors), max(errors))  # on the optical axis while walking
    print(f"tracking updates {snapshot['neck_tracking_updates']}, commands {controller.received}, "
          f"gaze error max {max(errors):.3f} deg, median {np.median(errors):.3f} deg over {len(errors)} steps")


def test_the_tracker_sends_only_what_is_needed_and_resyncs_a_neck_that_did_not_follow():
    from gaze_nav.core.neck_tracker import COMMAND_EPSILON_RAD, TRACK_MIN_PERIOD_S, NeckTracker
    from gaze_nav.geometry import planar_transform

    tracker = NeckTracker(GEOMETRY)
    base, point = planar_transform(0.0, 0.0, 0.0), np.array([2.0, 1.0, 0.5])
    tracker.observe_base(0, base)
    first = tracker.update(0, base, point, (0.4, 0.1), (0.0, 0.0), new_target=True)
    assert first is not None and first.target == (0.4, 0.1) and first.target_rate == (0.0, 0.0)
    # standing: the same target (within the epsilon) is not sent again, a new one is
    assert tracker.update(200_000_000, base, point, (0.4 + 0.5 * COMMAND_EPSILON_RAD, 0.1), None, False) is None
    assert tracker.update(300_000_000, base, point, (0.5, 0.1), None, False) is not None
    # walking at 0.15 m/s: the target's rate comes from the base's twist, updates at most every 0.1 s
    moving_base = planar_transform(0.06, 0.0, 0.0)  # 0.06 m in 0.4 s
    tracker.observe_base(400_000_000, moving_base)
    assert tracker.base_twist == pytest.approx([0.15, 0.0, 0.0])
    update = tracker.update(400_000_000, moving_base, point, (0.5, 0.1), None, False)
    assert update is not None and update.target_rate[0] > 0.0  # the point drifts to the left
    assert tracker.update(400_000_000 + int(TRACK_MIN_PERIOD_S * 1e9) - 1, moving_base, point, (0.6, 0.1),
                          None, False) is None
    # the neck reports 10 deg off the commanded state: start from the reported angles at rest
    resync = tracker.update(900_000_000, moving_base, point, (0.5, 0.1), (0.0, 0.5), True)
    assert tracker.resyncs == 1 and list(resync.positions[0]) == [0.0, 0.5]
    assert list(resync.velocities[0]) == [0.0, 0.0]
