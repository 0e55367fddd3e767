"""The transform history (tf2 buffer stand-in) and the stereo pairer (message_filters stand-in)."""

import math

import numpy as np
import pytest

from gaze_nav.geometry import make_transform, planar_transform, rot_z, yaw_of
from gaze_nav.stereo_pairer import StereoPairer
from gaze_nav.transform_history import ExtrapolationError, TransformHistory, UnknownFrameError

S = 1_000_000_000


def test_interpolates_translation_and_slerps_rotation():
    history = TransformHistory()
    history.add("odom", "base", 1 * S, planar_transform(0.0, 0.0, 0.0))
    history.add("odom", "base", 2 * S, planar_transform(1.0, 2.0, math.pi / 2))
    mid = history.lookup("odom", "base", int(1.25 * S))
    np.testing.assert_allclose(mid[:3, 3], [0.25, 0.5, 0.0], atol=1e-12)
    assert yaw_of(mid[:3, :3]) == pytest.approx(math.pi / 8)
    np.testing.assert_allclose(history.lookup("odom", "base", 2 * S), planar_transform(1.0, 2.0, math.pi / 2),
                               atol=1e-12)


def test_chains_through_the_tree_and_inverts():
    history = TransformHistory()
    odom_base = planar_transform(1.0, 0.0, math.pi / 2)
    base_camera = make_transform(rot_z(0.0), (0.0, 0.0, 1.25))
    odom_grid = planar_transform(-1.0, 3.0, 0.3)
    history.add("odom", "base", S, odom_base)
    history.add("base", "camera", S, base_camera)
    history.add("odom", "grid", S, odom_grid)
    np.testing.assert_allclose(history.lookup("odom", "camera", S), odom_base @ base_camera, atol=1e-12)
    np.testing.assert_allclose(history.lookup("camera", "odom", S), np.linalg.inv(odom_base @ base_camera),
                               atol=1e-12)
    expected = np.linalg.inv(odom_grid) @ odom_base @ base_camera
    np.testing.assert_allclose(history.lookup("grid", "camera", S), expected, atol=1e-12)
    point_in_camera = np.array([0.0, 0.0, 0.0, 1.0])
    assert (history.lookup("odom", "camera", S) @ point_in_camera)[:3] == pytest.approx([1.0, 0.0, 1.25])


def test_unknown_and_unconnected_frames():
    history = TransformHistory()
    history.add("odom", "base", S, np.eye(4))
    history.add("map", "other", S, np.eye(4))
    with pytest.raises(UnknownFrameError, match="'nowhere'"):
        history.lookup("odom", "nowhere", S)
    with pytest.raises(UnknownFrameError, match="not connected"):
        history.lookup("odom", "other", S)
    assert not history.can_transform("odom", "other", S)


def test_extrapolation_outside_the_tolerance():
    history = TransformHistory(window_s=10.0, tolerance_s=0.05)
    history.add("odom", "base", 10 * S, planar_transform(1.0, 0.0, 0.0))
    history.add("odom", "base", 11 * S, planar_transform(2.0, 0.0, 0.0))
    # Within the tolerance: the nearest sample.
    assert history.lookup("odom", "base", 11 * S + 40_000_000)[0, 3] == pytest.approx(2.0)
    assert history.lookup("odom", "base", 10 * S - 40_000_000)[0, 3] == pytest.approx(1.0)
    with pytest.raises(ExtrapolationError, match="after the newest"):
        history.lookup("odom", "base", 12 * S)
    with pytest.raises(ExtrapolationError, match="before the oldest"):
        history.lookup("odom", "base", 9 * S)


def test_window_is_bounded_and_clock_jump_resets():
    history = TransformHistory(window_s=1.0)
    for k in range(50):
        history.add("odom", "base", k * S // 10, planar_transform(k, 0.0, 0.0))
    with pytest.raises(ExtrapolationError):
        history.lookup("odom", "base", 0)
    assert len(history._edges[("odom", "base")].stamps) <= 11
    # The clock jumps back (a bag loops): the edge restarts instead of failing forever.
    history.add("odom", "base", S // 10, planar_transform(7.0, 0.0, 0.0))
    assert history.resets == 1
    assert history.lookup("odom", "base", S // 10)[0, 3] == pytest.approx(7.0)


def test_rejects_malformed_input():
    history = TransformHistory()
    with pytest.raises(ValueError):
        history.add("odom", "odom", S, np.eye(4))
    with pytest.raises(ValueError, match="finite"):
        history.add("odom", "base", S, np.full((4, 4), np.nan))
    history.add("odom", "base", S, np.eye(4))
    with pytest.raises(ValueError, match="already has parent"):
        history.add("map", "base", S, np.eye(4))
    assert history.frames() == {"odom", "base"}


def test_static_edges_answer_any_stamp():
    history = TransformHistory()
    history.add("base", "camera", 0, make_transform(None, (0.0, 0.0, 1.25)), static=True)
    assert history.lookup("base", "camera", 999 * S)[2, 3] == pytest.approx(1.25)


# -- stereo pairer ------------------------------------------------------------------------------
def test_pairs_by_exact_stamp_in_any_order():
    pairer = StereoPairer(queue_size=4)
    assert pairer.add("left_image", 5, "L5") is None
    assert pairer.add("right_info", 5, "RI5") is None
    assert pairer.add("right_image", 6, "R6") is None
    assert pairer.add("left_info", 5, "LI5") is None
    result = pairer.add("right_image", 5, "R5")
    assert result is not None
    assert (result.stamp_ns, result.left_image, result.right_image, result.left_info, result.right_info) == (
        5, "L5", "R5", "LI5", "RI5")
    assert pairer.dropped == 0 and len(pairer) == 1  # stamp 6 still waits


def test_unpaired_messages_are_dropped_and_counted():
    pairer = StereoPairer(queue_size=2)
    for stamp in range(5):
        pairer.add("left_image", stamp, stamp)
    assert len(pairer) == 2 and pairer.dropped == 3 and pairer.dropped_sets == 3
    # Completing a newer stamp drops the older incomplete ones.
    for slot in StereoPairer.SLOTS:
        result = pairer.add(slot, 10, slot)
    assert result is not None and pairer.dropped == 5 and pairer.dropped_sets == 5 and len(pairer) == 0
    with pytest.raises(ValueError, match="unknown slot"):
        pairer.add("depth", 1, None)
