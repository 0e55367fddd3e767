"""The stereo pair's online pitch/roll correction (:mod:`gaze_nav.core.stereo_alignment`). No ROS."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gaze_nav.core.stereo import StereoConfig, StereoProcessor, measures_alignment
from gaze_nav.core.stereo_alignment import AlignmentEstimate, VerticalAlignment, fit_rotation
from gaze_nav.sim.scenario import load_scenario
from gaze_nav.sim.scene import APPEARANCES
from gaze_nav.sim.world import Simulator

PAPER = Path(__file__).resolve().parents[1] / "config" / "scenarios" / "paper.yaml"


def test_the_fit_recovers_pitch_and_roll_exactly_and_ignores_outliers():
    rng = np.random.default_rng(4)
    f = 277.0
    x, y = rng.uniform(-160, 160, 80), rng.uniform(-120, 120, 80)
    truth = AlignmentEstimate(theta_x=0.0014, theta_z=-0.0009)
    dy = truth.vertical_shift_px(x, y, f)
    dy[:6] += 5.0  # six wrong tracks
    fitted = fit_rotation(x, y, dy, f)
    assert fitted is not None and fitted.tracks == 74
    assert fitted.theta_x == pytest.approx(0.0014, abs=1e-12)
    assert fitted.theta_z == pytest.approx(-0.0009, abs=1e-12)
    assert fitted.theta_y == 0.0
    assert fit_rotation(x[:11], y[:11], dy[:11], f) is None  # too few tracks


def _pair(texture: str) -> tuple[np.ndarray, np.ndarray, Simulator]:
    sim = Simulator(replace(load_scenario(PAPER), texture=texture))
    sim.set_neck_target(0.0, math.radians(30.0))
    for _ in range(40):
        sim.step(0.05)
    left, right = sim.render()
    return left, right, sim


def test_the_mocks_rectification_error_is_measured_and_removed():
    left, right, sim = _pair("realistic")
    cam = (sim.rig.right.fx, sim.rig.right.cx, sim.rig.right.cy)
    pitch, _yaw, roll = APPEARANCES["realistic"].right_rotation_deg
    alignment = VerticalAlignment()
    measured = alignment.update(left, right, *cam)
    assert math.degrees(measured.theta_x) == pytest.approx(pitch, abs=0.01)
    assert math.degrees(measured.theta_z) == pytest.approx(roll, abs=0.015)
    corrected = alignment.correct(right, *cam)
    residual = VerticalAlignment().measure(left, corrected, *cam)
    assert residual is not None
    assert residual.max_shift_px(320, 240, cam[0]) < 0.05  # was ~0.6 px at the image corners


def test_a_well_aligned_pair_is_matched_untouched():
    left, right, sim = _pair("ideal")
    cam = (sim.rig.right.fx, sim.rig.right.cx, sim.rig.right.cy)
    alignment = VerticalAlignment()
    estimate = alignment.update(left, right, *cam)
    assert estimate.tracks > 50 and estimate.max_shift_px(320, 240, cam[0]) < 0.05
    assert alignment.correct(right, *cam) is right
    with_alignment = StereoProcessor(StereoConfig()).process(left, right, sim.rig.left, sim.rig.right)
    without = StereoProcessor(StereoConfig(vertical_alignment=False)).process(left, right, sim.rig.left,
                                                                            sim.rig.right)
    np.testing.assert_array_equal(with_alignment.disparity_px, without.disparity_px)


def test_the_processor_measures_on_the_first_pair_then_every_period_half_a_period_later():
    assert [i for i in range(40) if measures_alignment(i, 15)] == [0, 7, 22, 37]
    assert [i for i in range(8) if measures_alignment(i, 3)] == [0, 1, 4, 7]
    assert all(measures_alignment(i, 1) for i in range(5))
    # at 30 Hz and 1 s iterations (and 5 pairs an iteration in lockstep) the iteration is closed by pair 0,
    # then by every 30th (5th): after the first, no closing pair measures
    assert not any(measures_alignment(i, 15) for i in range(5, 3000, 5))
    left, right, sim = _pair("realistic")
    processor = StereoProcessor(StereoConfig(alignment_period=3))
    estimates = [processor.process(left, right, sim.rig.left, sim.rig.right).alignment for _ in range(7)]
    measured = processor._alignment.pairs  # pairs 0, 1 and 4
    assert measured == 3
    assert estimates[0].tracks > 0  # between measurements the estimate stays:
    assert estimates[1] == estimates[2] == estimates[3] and estimates[4] == estimates[5] == estimates[6]
    with pytest.raises(ValueError, match="alignment_period"):
        StereoConfig(alignment_period=0)


@pytest.mark.parametrize("texture", ["ideal", "realistic"])
def test_the_overlapped_measurement_gives_what_measuring_first_gives(texture: str):
    """The processor measures in a helper thread while it matches with the previous estimate: its points,
    disparities and estimates are exactly those of measuring first, then correcting and matching (ideal:
    the correction stays off, the overlapped match is kept; realistic: every new estimate moves the pixels,
    the pair is matched again)."""
    sim = Simulator(replace(load_scenario(PAPER), texture=texture))
    cam = (sim.rig.right.fx, sim.rig.right.cx, sim.rig.right.cy)
    processor = StereoProcessor(StereoConfig(alignment_period=2))
    plain = StereoProcessor(StereoConfig(vertical_alignment=False))
    reference = VerticalAlignment(max_disparity_px=StereoConfig().num_disparities)
    corrections = 0
    for i in range(5):
        sim.set_neck_target(math.radians(8.0 * i), math.radians(30.0))
        for _ in range(10):
            sim.step(0.05)
        left, right = sim.render()
        result = processor.process(left, right, sim.rig.left, sim.rig.right)
        if measures_alignment(i, 2):  # pairs 0, 1 and 3
            reference.update(left, right, *cam)
        corrected = reference.correct(right, *cam)
        corrections += corrected is not right
        expected = plain.process(left, corrected, sim.rig.left, sim.rig.right)
        np.testing.assert_array_equal(result.points_m, expected.points_m)
        np.testing.assert_array_equal(result.disparity_px, expected.disparity_px)
        assert result.alignment == reference.estimate
    assert corrections == (0 if texture == "ideal" else 5)
