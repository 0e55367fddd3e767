"""The neck angle / velocity figure of ``gaze-nav-figures`` on a synthetic bag: three neck trajectories
(a gaze change, a second one that starts while the first still moves, a tracking trajectory) and the
joint states they produce."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from gaze_nav.conversions.time import ns_to_stamp
from gaze_nav.core.kobian import HeadGeometry
from gaze_nav.core.neck_trajectory import plan_neck_trajectory
from gaze_nav.drivers.topics import neck_trajectory_msg
from gaze_nav.tools import figures

GEOMETRY = HeadGeometry()
T0 = 20_000_000_000


def trajectories():
    first = plan_neck_trajectory(GEOMETRY, T0, [0.0, 0.0], [0.0, 0.0], [0.9, 0.3])
    at = T0 + 400_000_000
    p, v, _ = first.sample(at)
    second = plan_neck_trajectory(GEOMETRY, at, p, v, [-0.4, 0.6])
    at2 = at + 1_500_000_000
    p, v, _ = second.sample(at2)
    third = plan_neck_trajectory(GEOMETRY, at2, p, v, [-0.4, 0.6], [0.2, -0.05])
    return [first, second, third]


def write_bag(path: Path) -> list:
    typestore = get_typestore(Stores.ROS2_JAZZY)
    plans = trajectories()
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    try:
        commands = writer.add_connection(figures.NECK_COMMAND_TOPIC, "trajectory_msgs/msg/JointTrajectory",
                                         typestore=typestore)
        joints = writer.add_connection(figures.JOINT_TOPIC, "sensor_msgs/msg/JointState", typestore=typestore)
        for plan in plans:
            writer.write(commands, plan.start_ns, serialize_message(neck_trajectory_msg(["neck_yaw", "neck_pitch"],
                                                                                         plan)))
        for k in range(120):  # 4 s at 30 Hz
            stamp = T0 + k * 33_333_333
            plan = [p for p in plans if p.start_ns <= stamp][-1]
            position, velocity, _ = plan.sample(stamp)
            msg = JointState(header=Header(stamp=ns_to_stamp(stamp)), name=["neck_yaw", "neck_pitch"],
                             position=position.tolist(), velocity=velocity.tolist())
            writer.write(joints, stamp + 1_000_000, serialize_message(msg))
    finally:
        writer.close()
    return plans


def test_the_neck_figure_shows_a_command_stream_within_the_limits(tmp_path: Path):
    bag = tmp_path / "bag"
    plans = write_bag(bag)
    out = tmp_path / "neck.png"
    result = figures.render_neck_figure(bag, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    assert result["commands"] == 3 and result["joint_names"] == ["neck_yaw", "neck_pitch"]
    assert result["max_command_dps"] == pytest.approx(90.0, rel=1e-3) and result["max_command_dps"] <= 90.0 + 1e-9
    assert result["max_command_dps2"] <= 360.0 * (1 + 1e-9) and result["max_command_dps2"] > 350.0
    assert result["max_velocity_jump_dps"] == pytest.approx(0.0, abs=1e-9)
    assert result["max_joint_dps"] <= 90.0 + 1e-9
    motion = figures.neck_motion([neck_trajectory_msg(["neck_yaw", "neck_pitch"], p) for p in plans], [])
    # the commanded angle at 1 s is the second trajectory's
    i = int(np.argmin(np.abs(motion["command_t_s"] - 1.0)))
    expected = np.degrees(plans[1].sample(T0 + int(round(motion["command_t_s"][i] * 1e9)))[0])
    np.testing.assert_allclose(motion["command_deg"][i], expected, atol=1e-9)
    # a jump is measured: a command that restarts from rest mid-motion
    jumpy = [plans[0], plan_neck_trajectory(GEOMETRY, T0 + 300_000_000, plans[0].sample(T0 + 300_000_000)[0],
                                            [0.0, 0.0], [0.0, 0.0])]
    jumped = figures.neck_motion([neck_trajectory_msg(["neck_yaw", "neck_pitch"], p) for p in jumpy], [])
    assert jumped["max_velocity_jump_dps"] == pytest.approx(
        math.degrees(np.max(np.abs(plans[0].sample(T0 + 300_000_000)[1]))), rel=1e-9)
