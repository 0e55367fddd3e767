"""Core tests of the information-gain gaze (:mod:`gaze_nav.core.info_gain`), no ROS.

Ray tests use a one-row grid of 1 m cubes (cell ``ix`` spans ``[ix - 0.5, ix + 0.5)`` in x, one row in y,
one layer from z = 0 to 1) and a camera in cell 0 at mid-height looking along +x: every ray that stays in
the row crosses the cells in order, so visibilities are exact products. View tests use the paper's grid
(61 x 61 x 5 cells of 0.15 x 0.15 x 0.30 m, bottom at 0.05 m) with the robot at its centre.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_nav.core.gaze import EntropyGrid, GazeCandidate, GazeConfig, TimedPath
from gaze_nav.core.info_gain import (
    KIND_CURRENT,
    KIND_LATTICE,
    KIND_WINDOW,
    InfoGainConfig,
    InfoGainSelector,
    cell_gain_bits,
    free_factor,
    neck_angles_of_camera,
    swept_footprint,
    swept_path_entropy_bits,
    unknown_occupancy_of,
    view_visibility,
)
from gaze_nav.core.kobian import HeadGeometry, camera_poses, gaze_angles
from gaze_nav.core.occupancy import binary_entropy_bits
from gaze_nav.geometry import OPTICAL_FROM_BODY, invert, make_transform

CERTAIN_OCCUPIED = 1.0 / (1.0 + math.exp(-10.0))  # the clamp of the paper's L_max = 10
CERTAIN_FREE = 1.0 - CERTAIN_OCCUPIED


def row_grid(p_row: list[float]) -> EntropyGrid:
    p = np.asarray(p_row, dtype=float).reshape(1, -1, 1)
    return EntropyGrid(binary_entropy_bits(p), 0.0, 0.0, 1.0, np.array([0.5]), probability=p)


def looking_along_x(x: float = 0.0, z: float = 0.5) -> np.ndarray:
    """An optical frame at (x, 0, z) whose z (viewing) axis is +x."""
    return make_transform(OPTICAL_FROM_BODY, (x, 0.0, z))


def paper_grid(p: float | np.ndarray = 0.5) -> EntropyGrid:
    n, res = 61, 0.15
    prob = np.broadcast_to(np.asarray(p, dtype=float), (n, n, 5)).copy()
    z = 0.05 + 0.15 + 0.30 * np.arange(5)
    return EntropyGrid(binary_entropy_bits(prob), -30 * res, -30 * res, res, z, probability=prob)


def straight_path(length_m: float = 3.0) -> TimedPath:
    x = np.linspace(0.0, length_m, 21)
    return TimedPath(np.column_stack([x, np.zeros_like(x)]), x / 0.15)  # 1 cell/s


# ------------------------------------------------------------------------------------------ cells
def test_an_occluded_cell_contributes_nothing() -> None:
    #            camera  free?  free?  certain obstacle  ?    behind it
    grid = row_grid([0.5, 0.5, 0.5, CERTAIN_OCCUPIED, 0.5, 0.5, 0.5])
    config = InfoGainConfig(max_range_m=10.0, unknown_occupancy=0.5)  # unknown cells block as the prior says
    cells = np.array([2, 3, 5, 6])  # flat index (iy nx + ix) nz + iz = ix
    visibility = view_visibility(grid, looking_along_x()[None], cells, config)[0]
    # cell 2: behind cell 1 (0.5 free); the obstacle itself: behind cells 1 and 2; behind it: nothing
    assert visibility.tolist() == [0.5, 0.25, 0.0, 0.0]
    gain = cell_gain_bits(grid.probability.ravel()[cells], config)
    assert gain[2] > 0.0 and gain[3] > 0.0  # the occluded cells are uncertain: only the occlusion zeroes them
    assert (visibility * gain)[2:].tolist() == [0.0, 0.0]
    # behind an uncertain obstacle (p = 0.9) a cell is seen with the probability that all before are free
    grid = row_grid([0.5, 0.5, 0.5, 0.9, 0.5, 0.5])
    visibility = view_visibility(grid, looking_along_x()[None], np.array([4, 5]), config)[0]
    assert visibility == pytest.approx([0.25 * 0.1, 0.25 * 0.1 * 0.5], rel=1e-12)


def test_the_camera_cell_does_not_occlude_and_the_range_cuts_the_view() -> None:
    grid = row_grid([CERTAIN_OCCUPIED, CERTAIN_FREE, CERTAIN_FREE, 0.5, 0.5])
    cells = np.array([1, 3, 4])
    config = InfoGainConfig(max_range_m=10.0, unknown_occupancy=0.5)
    visibility = view_visibility(grid, looking_along_x()[None], cells, config)[0]
    assert visibility.tolist() == [1.0, 1.0, 0.5]  # certain free cells do not occlude at all
    # max_range_m = 2.4 m: the ray from x = 0 ends inside cell 2 (its entry at 1.5 m): cells 3, 4 unseen
    config = InfoGainConfig(max_range_m=2.4, unknown_occupancy=0.5)
    visibility = view_visibility(grid, looking_along_x()[None], cells, config)[0]
    assert visibility.tolist() == [1.0, 0.0, 0.0]


def test_a_certain_cell_contributes_nothing() -> None:
    config = InfoGainConfig()
    p = np.array([CERTAIN_OCCUPIED, CERTAIN_FREE, 0.0, 1.0, np.float32(CERTAIN_OCCUPIED), 0.5])
    gain = cell_gain_bits(p, config)
    assert gain[:5].tolist() == [0.0] * 5  # at the clamp (also after a float32 round trip): certain
    # an unknown cell: h(0.5) = 1 bit minus the expected entropy after 5 scans (occupied or free, 50:50)
    def h(L: float) -> float:
        q = 1.0 / (1.0 + math.exp(-L))
        return -(q * math.log2(q) + (1.0 - q) * math.log2(1.0 - q))

    expected = 1.0 - 0.5 * (h(5 * math.log(0.7 / 0.3)) + h(5 * math.log(0.4 / 0.6)))
    assert gain[5] == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(0.6867, abs=1e-4)
    # certain cells occlude exactly: an obstacle at the clamp blocks, free space at the clamp does not
    assert free_factor(p, InfoGainConfig(unknown_occupancy=0.5)).tolist() == [0.0, 1.0, 1.0, 0.0, 0.0, 0.5]
    # a view of certain cells only gains nothing: every candidate scores 0 and the gaze goes to the goal
    grid = paper_grid(CERTAIN_FREE)
    decision = InfoGainSelector(config).decide(grid, straight_path(), np.eye(4), (0.0, 0.0))
    assert decision.gain_bits.max() == 0.0 and decision.footprint_cells == 0
    assert (decision.chosen, decision.source, decision.point_m_chosen) == (None, "goal", None)


def test_never_observed_cells_block_as_often_as_the_observed_ones_are_occupied() -> None:
    # 2 of the 8 observed cells are occupied (p > 0.5): an unknown cell (p = 0.5) blocks a ray with 0.25
    p = np.array([0.9, 0.7, 0.3, 0.2, 0.1, 0.1, 0.4, 0.45, 0.5, 0.5])
    assert unknown_occupancy_of(p) == 0.25
    assert unknown_occupancy_of(np.full(4, 0.5)) == 0.5  # nothing observed: the prior
    estimated = InfoGainConfig(unknown_occupancy=None)
    np.testing.assert_allclose(free_factor(p, estimated), np.r_[1.0 - p[:8], 0.75, 0.75], rtol=0, atol=1e-15)
    assert free_factor(p, InfoGainConfig(unknown_occupancy=0.5))[8:].tolist() == [0.5, 0.5]  # the prior
    assert InfoGainConfig().unknown_occupancy is None  # the default: estimated
    assert free_factor(p, InfoGainConfig(unknown_occupancy=0.0))[8:].tolist() == [1.0, 1.0]
    # the ray test's row: cells 1, 2 never observed, the obstacle the only observed cell: they block fully
    grid = row_grid([0.5, 0.5, 0.5, 0.9, 0.5])
    config = InfoGainConfig(max_range_m=10.0, unknown_occupancy=None)
    assert view_visibility(grid, looking_along_x()[None], np.array([1, 2, 3]), config)[0].tolist() == [1.0, 0.0, 0.0]


def test_gains_are_never_negative() -> None:
    p = np.linspace(0.0, 1.0, 2001)
    assert cell_gain_bits(p, InfoGainConfig()).min() == 0.0
    assert cell_gain_bits(p, InfoGainConfig(scans_per_view=1)).min() == 0.0


# ------------------------------------------------------------------------------------------ path
def test_swept_footprint_columns_and_arrival_times() -> None:
    grid = paper_grid()
    path = TimedPath(np.array([[0.0, 0.0], [1.5, 0.0]]), np.array([0.0, 10.0]))
    swept = swept_footprint(grid, path, 0.60)
    # columns within 0.30 m of the segment: offsets -2..2 in y (0.30 m is on the edge) along x 0..1.5 m,
    # plus the caps' columns (within 0.30 m of the end points, beyond them)
    y = swept.iy - 30
    x = swept.ix - 30
    assert set(np.unique(y)) == {-2, -1, 0, 1, 2}
    assert x.min() == -2 and x.max() == 12
    centre = (y == 0) & (x >= 0)
    # a centre-line column is first covered 0.30 m before the robot's centre reaches it: (x res - 0.3) / v
    np.testing.assert_allclose(swept.arrival_s[centre], np.maximum(0.0, (x[centre] * 0.15 - 0.30) / 0.15),
                               atol=0.25 + 1e-9)  # sampled every quarter cell (0.25 s at 1 cell/s)
    assert swept.arrival_s[(x <= 0)].max() == 0.0  # the start's footprint: reached at once
    assert swept_footprint(grid, TimedPath(np.zeros((0, 2)), np.zeros(0)), 0.6).ix.size == 0


def test_swept_path_entropy_is_the_mean_over_the_swept_columns() -> None:
    p = np.full((61, 61, 5), CERTAIN_FREE)
    p[30, 35] = 0.5  # one unknown column on the centre line: 5 bits
    p[32, 35] = 0.5  # one unknown column 0.30 m beside it (on the footprint's edge)
    p[33, 35] = 0.5  # one unknown column 0.45 m beside it: outside the footprint
    grid = paper_grid(p)
    path = straight_path(1.5)
    swept = swept_footprint(grid, path, 0.60)
    background = float(binary_entropy_bits(CERTAIN_FREE))
    expected = (2 * 1.0 + (swept.ix.size - 2) * background) / swept.ix.size
    assert swept_path_entropy_bits(grid, path, 0.60) == pytest.approx(expected, rel=1e-9)
    assert math.isnan(swept_path_entropy_bits(grid, TimedPath(np.array([[50.0, 0.0]]), np.zeros(1)), 0.6))


# ------------------------------------------------------------------------------------------ views
def test_a_view_of_the_swept_path_beats_a_view_of_empty_floor_beside_it() -> None:
    p = np.full((61, 61, 5), 0.5)
    p[:, :, :] = 0.5
    iy = np.arange(61)[:, None]
    p[np.broadcast_to(iy > 34, (61, 61))] = 0.05  # the floor more than 0.6 m to the left: known, empty
    grid = paper_grid(p)
    tilt = math.radians(30.0)
    head = HeadGeometry(yaw_limits_rad=(0.0, math.radians(50.0)), pitch_limits_rad=(tilt, tilt))
    selector = InfoGainSelector(InfoGainConfig(pan_steps=2, tilt_steps=1, travel_cost_bits_per_rad=0.0), head)
    decision = selector.decide(grid, straight_path(), np.eye(4), (0.0, tilt))
    assert decision.kind.tolist() == [KIND_CURRENT, KIND_LATTICE, KIND_LATTICE]
    assert decision.pan_rad.tolist() == [0.0, 0.0, math.radians(50.0)]
    at_path, beside = decision.score_bits[1], decision.score_bits[2]
    assert at_path > beside >= 0.0
    assert decision.score_bits[0] == at_path  # the current pose is the same view
    assert (decision.chosen, decision.source) == (0, "info_gain")  # ties: the current pose first
    # the published point lies on the chosen view's optical axis: the bridge's IK gives back its angles
    yaw, pitch = gaze_angles(head, np.asarray(decision.point_m_chosen))
    assert (yaw, pitch) == pytest.approx((0.0, tilt), abs=1e-9)


def test_the_neck_limits_bound_every_candidate() -> None:
    head = HeadGeometry()
    selector = InfoGainSelector(InfoGainConfig(), head)
    (yaw_lo, yaw_hi), (pitch_lo, pitch_hi) = head.yaw_limits_rad, head.pitch_limits_rad
    behind_left = GazeCandidate(0, 3.0, (30, 40), 4.0, (-0.5, 1.5, 0.3))  # needs ~108 deg of pan
    at_feet = GazeCandidate(1, 4.0, (33, 30), 4.0, (0.45, 0.0, 0.2))  # needs ~66 deg of tilt
    reachable = GazeCandidate(2, 5.0, (45, 33), 3.0, (2.25, 0.45, 0.35))
    decision = selector.decide(paper_grid(), straight_path(), np.eye(4), (2.0, -1.0),
                               [behind_left, at_feet, reachable])
    assert decision.pan_rad.min() == yaw_lo and decision.pan_rad.max() == yaw_hi
    assert decision.tilt_rad.min() == pitch_lo and decision.tilt_rad.max() == pitch_hi
    assert (decision.pan_rad[0], decision.tilt_rad[0]) == (yaw_hi, pitch_lo)  # the current pose, clamped
    windows = decision.kind == KIND_WINDOW
    assert decision.window[windows].tolist() == [0, 1, 2]
    assert decision.pan_rad[windows][0] == yaw_hi and decision.tilt_rad[windows][1] == pitch_hi
    # a reachable window maximum keeps its point (the one the active strategy would publish)
    np.testing.assert_array_equal(decision.point_m[windows][2], reachable.point_m)
    assert int(np.sum(decision.kind == KIND_LATTICE)) == 13 * 8
    assert np.all(decision.cost_bits[1:] >= 0.0)


def test_neck_angles_are_read_back_from_the_camera_pose() -> None:
    head = HeadGeometry()
    for yaw, pitch in [(0.0, 0.0), (0.7, 0.3), (-1.0, -0.2), (0.2, 0.87)]:
        left, _ = camera_poses(head, yaw, pitch)
        assert neck_angles_of_camera(left) == pytest.approx((yaw, pitch), abs=1e-12)
        base = make_transform(None, (1.0, 2.0, 0.0))
        assert neck_angles_of_camera(invert(base) @ (base @ left)) == pytest.approx((yaw, pitch), abs=1e-12)


def test_info_gain_is_a_gaze_strategy_and_bad_settings_are_refused() -> None:
    assert GazeConfig(strategy="info_gain").strategy == "info_gain"
    for bad in ({"hfov_rad": 0.0}, {"p_free": 0.5}, {"p_occupied": 0.5}, {"horizon_s": 0.0},
                {"travel_cost_bits_per_rad": -1.0}, {"pan_steps": 0}, {"max_range_m": math.inf}):
        with pytest.raises(ValueError):
            InfoGainConfig(**bad)
    grid = EntropyGrid(np.ones((3, 3, 1)), 0.0, 0.0, 1.0, np.array([0.5]))
    with pytest.raises(ValueError, match="probability"):
        InfoGainSelector(InfoGainConfig()).decide(grid, straight_path(), np.eye(4), (0.0, 0.0))
