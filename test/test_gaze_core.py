"""Core tests of the gaze selection (paper eq. 5, 6, Fig. 4, 5, 9), no ROS.

Most grids are one row of columns along x (resolution 1 m, cell centres at integers) and a path
along that row at 1 cell/s, so column ``k`` is crossed during ``t`` in ``[k - 0.5, k + 0.5]``: a
hand-placed entropy maps directly to a known time along the path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_nav.core.gaze import (
    UNKNOWN_CELL_BITS,
    EntropyGrid,
    GazeCandidate,
    GazeConfig,
    GazeSelector,
    TimedPath,
    entropy_grid_from_cells,
    entropy_profile,
    gaze_height,
    path_entropy_bits,
    random_gaze,
    select_candidate,
    window_maxima,
)

Z_CENTRES = np.array([0.2, 0.5, 0.8, 1.1, 1.4])  # paper: 5 layers of 0.30 m, grid bottom at 0.05 m
BACKGROUND = 0.1  # bit per cell: a well observed cell


def row_grid(column_bits: dict[int, float | list[float]], n: int = 16) -> EntropyGrid:
    """n x 1 columns of 5 layers; ``column_bits[k]`` sets column k (a total spread evenly, or per layer)."""
    h = np.full((1, n, 5), BACKGROUND)
    for k, value in column_bits.items():
        h[0, k] = np.asarray(value, dtype=float) if isinstance(value, list) else value / 5.0
    return EntropyGrid(h_bits=h, x0_m=0.0, y0_m=0.0, resolution_m=1.0, z_centres_m=Z_CENTRES)


def row_path(n: int = 16) -> TimedPath:
    """Along the row from column 0 to column n - 1 at 1 cell/s (poses at the cell centres)."""
    x = np.arange(n, dtype=float)
    return TimedPath(np.column_stack((x, np.zeros(n))), x.copy())


def binary_entropy(p: float) -> float:
    """Eq. 4 [bit]."""
    return -p * math.log2(p) - (1 - p) * math.log2(1 - p)


# -- grid reconstruction ---------------------------------------------------------------------------
def contract_cells(h: np.ndarray, res: float = 0.15, res_z: float = 0.3, z_min: float = 0.05):
    """Cell centres in the topic contract's order (index = (iy*nx + ix)*nz + iz), float32."""
    ny, nx, nz = h.shape
    iy, ix, iz = np.meshgrid(np.arange(ny), np.arange(nx), np.arange(nz), indexing="ij")
    x = (ix - (nx - 1) / 2) * res
    y = (iy - (ny - 1) / 2) * res
    z = z_min + (iz + 0.5) * res_z
    return [a.ravel().astype(np.float32) for a in (x, y, z, h)]


def test_grid_rebuilt_from_coordinates_not_order():
    rng = np.random.default_rng(1)
    h = rng.uniform(0.0, 1.0, size=(7, 9, 5))
    cells = contract_cells(h)
    order = rng.permutation(h.size)
    grid = entropy_grid_from_cells(*(a[order] for a in cells))
    assert grid.shape == (7, 9, 5)
    np.testing.assert_allclose(grid.h_bits, h.astype(np.float32), atol=1e-7)
    assert grid.resolution_m == pytest.approx(0.15, abs=1e-6)
    np.testing.assert_allclose(grid.z_centres_m, [0.2, 0.5, 0.8, 1.1, 1.4], atol=1e-6)
    assert grid.column_centre_m(4, 3) == pytest.approx((0.0, 0.0), abs=1e-6)  # grid origin = centre cell
    np.testing.assert_allclose(grid.column_bits, h.sum(axis=2), atol=1e-5)  # eq. 5
    assert grid.missing_cells == 0


def test_missing_cells_are_unknown_and_bad_clouds_rejected():
    h = np.full((3, 3, 2), 0.25)
    x, y, z, e = contract_cells(h)
    keep = np.ones(x.size, bool)
    keep[0] = False  # cell (iy=0, ix=0, iz=0) absent
    grid = entropy_grid_from_cells(x[keep], y[keep], z[keep], e[keep])
    assert grid.missing_cells == 1
    assert grid.h_bits[0, 0, 0] == UNKNOWN_CELL_BITS and grid.h_bits[0, 0, 1] == 0.25
    with pytest.raises(ValueError, match="non-finite"):
        entropy_grid_from_cells(x, y, z, np.where(np.arange(e.size) == 3, np.nan, e))
    with pytest.raises(ValueError, match="duplicate"):
        entropy_grid_from_cells(*(np.append(a, a[0]) for a in (x, y, z, e)))
    with pytest.raises(ValueError, match="lattice"):
        entropy_grid_from_cells(np.append(x, 0.07), np.append(y, 0.0), np.append(z, z[0]), np.append(e, 0.5))
    with pytest.raises(ValueError, match="outside"):
        entropy_grid_from_cells(x, y, z, e * 8)


# -- H(c(t)) along the path --------------------------------------------------------------------------
def test_profile_samples_every_crossed_column_even_a_clipped_corner():
    grid = EntropyGrid(np.zeros((6, 6, 5)), 0.0, 0.0, 1.0, Z_CENTRES)
    rng = np.random.default_rng(7)
    for _ in range(20):
        a, b = rng.uniform(0.0, 5.0, size=(2, 2))
        profile = entropy_profile(grid, TimedPath(np.stack((a, b)), np.array([0.0, 1.0])))
        got = set(zip(profile.ix.tolist(), profile.iy.tolist()))
        s = np.linspace(0.0, 1.0, 200001)
        dense = a + s[:, None] * (b - a)
        ix, iy, _ = grid.column_index(dense)
        assert got == set(zip(ix.tolist(), iy.tolist()))
        assert np.all(np.diff(profile.t_s) > 0)
    # a segment passing 1 mm above the corner (1.5, 1.5) clips cell (1, 2): it is still sampled there
    slope = 0.501 / 1.5
    profile = entropy_profile(grid, TimedPath(np.array([[0.0, 1.0], [2.0, 1.0 + 2 * slope]]),
                                              np.array([0.0, 2.0])))
    assert [(int(i), int(j)) for i, j in zip(profile.ix, profile.iy)] == [(0, 1), (1, 1), (1, 2), (2, 2)]


def test_profile_pieces_of_a_polyline_are_exact_across_vertices_boundaries_and_repeated_poses():
    grid = EntropyGrid(np.zeros((6, 6, 5)), 0.0, 0.0, 1.0, Z_CENTRES)
    # x from 0 to 2 (boundaries at 0.5, 1.5), a repeated pose, then up from (2, 0) to (2, 1.5): the vertex
    # (2, 0) is a column centre, the last pose lies on the boundary y = 1.5
    xy = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 0.0], [2.0, 1.5]])
    profile = entropy_profile(grid, TimedPath(xy, np.array([0.0, 4.0, 5.0, 8.0])))
    # pieces [0, .25], [.25, .75], [.75, 1] of the first segment; the stop (a zero-length segment, 1 s) one
    # piece in its column; [0, 1/3], [1/3, 1] of the last (the boundary y = 0.5 at a third of it); each
    # sampled at its middle
    np.testing.assert_array_equal(profile.t_s, [0.5, 2.0, 3.5, 4.5, 5.5, 7.0])
    np.testing.assert_array_equal(profile.xy_m, [[0.25, 0.0], [1.0, 0.0], [1.75, 0.0], [2.0, 0.0], [2.0, 0.25],
                                                 [2.0, 1.0]])
    assert list(zip(profile.ix.tolist(), profile.iy.tolist())) == [(0, 0), (1, 0), (2, 0), (2, 0), (2, 0), (2, 1)]


def test_times_follow_the_pose_stamps():
    grid = row_grid({}, n=16)
    # 2 s per cell on the first half, 0.5 s per cell afterwards: t is from the stamps, not the arc length
    path = TimedPath(np.array([[0.0, 0.0], [4.0, 0.0], [8.0, 0.0]]), np.array([0.0, 8.0, 10.0]))
    profile = entropy_profile(grid, path)
    k = np.flatnonzero(profile.ix == 6)
    assert profile.t_s[k].min() >= 8.0 + 0.5 * 1.5 and profile.t_s[k].max() <= 8.0 + 0.5 * 2.5


# -- eq. 6 windows and the selection rule --------------------------------------------------------------
def test_maximum_in_second_window_found():
    grid = row_grid({4: 1.0, 7: 4.0, 8: 3.0})
    candidates = window_maxima(grid, entropy_profile(grid, row_path()), window_start_s=3.0, window_s=3.0)
    assert [c.window for c in candidates] == [0, 1, 2, 3]
    second = candidates[1]
    assert second.column == (7, 0) and 6.0 <= second.t_s < 9.0
    assert second.column_bits == pytest.approx(4.0)
    assert candidates[0].column == (4, 0)


def test_high_maximum_inside_first_3_s_is_ignored():
    grid = row_grid({1: 5.0, 4: 3.0})
    candidates = window_maxima(grid, entropy_profile(grid, row_path()), 3.0, 3.0)
    assert all(c.t_s >= 3.0 and c.column != (1, 0) for c in candidates)
    decision = GazeSelector(GazeConfig(uncertainty_threshold_bits=2.0)).decide(grid, row_path(), (15.0, 0.0))
    assert decision.source == "candidate" and decision.point_m[:2] == pytest.approx((4.0, 0.0))
    # without the 3 s start (eq. 6 from t = 0) the column next to the robot would win
    from_zero = GazeSelector(GazeConfig(window_start_s=0.0)).decide(grid, row_path(), (15.0, 0.0))
    assert from_zero.point_m[:2] == pytest.approx((1.0, 0.0))


def test_first_above_threshold_wins_over_a_later_higher_maximum():
    grid = row_grid({4: 2.5, 7: 4.5})
    selector = GazeSelector(GazeConfig(uncertainty_threshold_bits=2.0))
    decision = selector.decide(grid, row_path(), (15.0, 0.0))
    assert decision.source == "candidate"
    assert decision.candidates[decision.chosen].column == (4, 0)
    assert max(c.column_bits for c in decision.candidates) == pytest.approx(4.5)  # the later one is higher
    # "first" is by time, whatever the order of the sequence
    reordered = list(reversed(decision.candidates))
    assert reordered[select_candidate(reordered, 2.0)].column == (4, 0)
    # a threshold above the first maximum moves the gaze to the later one
    selector.config = GazeConfig(uncertainty_threshold_bits=3.0)
    assert selector.decide(grid, row_path(), (15.0, 0.0)).point_m[:2] == pytest.approx((7.0, 0.0))


def test_nothing_above_threshold_gazes_at_the_goal():
    grid = row_grid({4: 1.5, 7: 1.9})
    decision = GazeSelector(GazeConfig(uncertainty_threshold_bits=2.0, target_height_m=0.7)).decide(
        grid, row_path(), (15.5, 0.25))
    assert decision.source == "goal" and decision.chosen is None
    assert decision.point_m == pytest.approx((15.5, 0.25, 0.7))
    assert len(decision.candidates) == 4  # the maxima are still reported (for the markers)
    no_goal = GazeSelector(GazeConfig()).decide(grid, row_path(), None)
    assert no_goal.source == "path_end" and no_goal.point_m[:2] == pytest.approx((15.0, 0.0))
    assert GazeSelector(GazeConfig()).decide(grid, TimedPath(np.zeros((0, 2)), np.zeros(0)), None) is None


def test_target_strategy_always_gazes_at_the_goal():
    grid = row_grid({4: 5.0})
    decision = GazeSelector(GazeConfig(strategy="target")).decide(grid, row_path(), (3.0, 2.0))
    assert decision.source == "goal" and decision.point_m == pytest.approx((3.0, 2.0, 0.5))


# -- Fig. 5: the height ----------------------------------------------------------------------------------
def test_fig5_height_beats_argmax_and_centre_of_mass():
    # two high regions: layers 0-1 (a constant run, total 2.0 bit) and layer 4 (0.9 bit),
    # with a certain dip between them
    h = np.array([1.0, 1.0, 0.1, 0.1, 0.9])
    ours = gaze_height(h, Z_CENTRES)
    assert ours == pytest.approx((1.0 * 0.2 + 1.0 * 0.5) / 2.0)  # centre of mass of the larger region: 0.35 m
    argmax = Z_CENTRES[np.argmax(h)]
    assert argmax == pytest.approx(0.2)  # a limit of the column (its lowest layer), not the region's middle
    centre_of_mass = float((h * Z_CENTRES).sum() / h.sum())
    assert centre_of_mass == pytest.approx(2.15 / 3.1)  # 0.694 m: between the maxima ...
    assert abs(centre_of_mass - 0.8) < 0.15 and h[2] == pytest.approx(0.1)  # ... inside the certain layer
    # constant h: argmax lands on a limit, the rule on the middle
    flat = np.full(5, 0.8)
    assert Z_CENTRES[np.argmax(flat)] == pytest.approx(0.2)
    assert gaze_height(flat, Z_CENTRES) == pytest.approx(0.8)
    # equal totals: the lower region; no uncertainty at all: the fallback height
    assert gaze_height(np.array([0.9, 0.0, 0.0, 0.0, 0.9]), Z_CENTRES) == pytest.approx(0.2)
    assert gaze_height(np.zeros(5), Z_CENTRES, fallback_z_m=0.5) == 0.5


def test_candidate_point_uses_the_fig5_height():
    grid = row_grid({4: [1.0, 1.0, 0.1, 0.1, 0.9]})
    decision = GazeSelector(GazeConfig()).decide(grid, row_path(), None)
    assert decision.point_m == pytest.approx((4.0, 0.0, 0.35))


# -- random baseline ---------------------------------------------------------------------------------
def test_random_within_limits_and_reproducible():
    yaw, pitch = (math.radians(-60), math.radians(60)), (math.radians(-20), math.radians(50))
    head, base_yaw = np.array([0.5, -0.2, 1.3]), 0.7
    rng = np.random.default_rng(3)
    draws = [random_gaze(rng, yaw, pitch, head, base_yaw, 2.0) for _ in range(500)]
    pans = np.array([d.pan_rad for d in draws])
    tilts = np.array([d.tilt_rad for d in draws])
    assert pans.min() >= yaw[0] and pans.max() <= yaw[1]
    assert tilts.min() >= pitch[0] and tilts.max() <= pitch[1]
    assert pans.max() - pans.min() > 0.9 * (yaw[1] - yaw[0])  # spread over the whole range
    for d in draws[:20]:  # the point lies on the drawn view direction, 2 m from the head
        v = np.asarray(d.point_m) - head
        assert np.linalg.norm(v) == pytest.approx(2.0)
        assert math.atan2(v[1], v[0]) == pytest.approx(base_yaw + d.pan_rad)
        assert -math.asin(v[2] / 2.0) == pytest.approx(d.tilt_rad)  # tilt positive = looking down
    again = np.random.default_rng(3)
    assert [random_gaze(again, yaw, pitch, head, base_yaw, 2.0) for _ in range(500)] == draws
    other = random_gaze(np.random.default_rng(4), yaw, pitch, head, base_yaw, 2.0)
    assert other != draws[0]


def test_random_strategy_is_seeded_and_needs_the_head():
    grid = row_grid({4: 5.0})
    a = GazeSelector(GazeConfig(strategy="random"), seed=11)
    b = GazeSelector(GazeConfig(strategy="random"), seed=11)
    seq_a = [a.decide(grid, row_path(), None, (0.0, 0.0, 1.3), 0.0).point_m for _ in range(5)]
    seq_b = [b.decide(grid, row_path(), None, (0.0, 0.0, 1.3), 0.0).point_m for _ in range(5)]
    assert seq_a == seq_b and len(set(seq_a)) == 5
    with pytest.raises(ValueError, match="head"):
        a.decide(grid, row_path(), None)


# -- Fig. 9 metric ---------------------------------------------------------------------------------
def test_path_entropy_equals_hand_computation():
    h = np.zeros((2, 4, 2))
    h[0, :, :] = [[1.0, 1.0], [0.5, 0.3], [0.2, 0.0], [0.6, 0.6]]
    h[1, :, :] = 0.9  # the other row: not on the path
    grid = EntropyGrid(h, 0.0, 0.0, 1.0, np.array([0.2, 0.5]))
    # along row 0 from column 0 to column 2 and back to column 1: columns 0, 1, 2 each count once
    path = TimedPath(np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 0.0]]), np.array([0.0, 2.0, 3.0]))
    assert path_entropy_bits(grid, path) == pytest.approx((1.0 + 0.4 + 0.1) / 3)
    # paper probabilities: a column seen once free (P = 0.4) and one never seen (P = 0.5)
    h2 = np.array([[[binary_entropy(0.4)] * 5, [1.0] * 5]])
    grid2 = EntropyGrid(h2, 0.0, 0.0, 1.0, Z_CENTRES)
    path2 = TimedPath(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([0.0, 1.0]))
    assert path_entropy_bits(grid2, path2) == pytest.approx((0.970951 + 1.0) / 2, abs=1e-6)
    outside = TimedPath(np.array([[10.0, 10.0], [11.0, 10.0]]), np.array([0.0, 1.0]))
    assert math.isnan(path_entropy_bits(grid2, outside))


# -- validation ----------------------------------------------------------------------------------------
def test_bad_paths_and_configs_rejected():
    with pytest.raises(ValueError, match="increasing"):
        TimedPath(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), np.array([0.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="non-finite"):
        TimedPath(np.array([[0.0, np.nan]]), np.array([0.0]))
    with pytest.raises(ValueError, match="strategy"):
        GazeConfig(strategy="stare")
    with pytest.raises(ValueError, match="lower"):
        GazeConfig(neck_yaw_limits_rad=(1.0, -1.0))
    assert isinstance(GazeCandidate(0, 3.0, (1, 2), 2.0, (0.0, 0.0, 0.5)), GazeCandidate)
