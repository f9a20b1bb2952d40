"""Log-odds occupancy: inverse sensor model, once-per-scan rule, ranges, scrolling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from offroad.mapping.grid import GridSpec
from offroad.mapping.occupancy import LogOddsModel, OccupancyGrid2D, VoxelGrid3D, logit

M = LogOddsModel()


def voxels(**kw):
    kw.setdefault("resolution", 0.2)
    kw.setdefault("shape", (60, 60, 20))
    kw.setdefault("z_below", 2.0)
    kw.setdefault("mode", "octomap")  # the update rules below are OctoMap's
    return VoxelGrid3D(**kw)


def cell(v: VoxelGrid3D, p):
    idx, ok = v.spec.world_to_index(np.asarray(p, dtype=float))
    assert ok
    return tuple(int(i) for i in idx)


def test_single_beam_free_then_occupied():
    v = voxels()
    origin = np.array([0.05, 0.05, 0.05])
    end = np.array([2.05, 0.05, 0.05])
    st_ = v.insert_scan(end[None], origin)
    state = v.state()
    o, e = cell(v, origin), cell(v, end)
    assert state[e] == 1
    assert math.isclose(v.logodds[e], M.l_hit, rel_tol=1e-6)
    free = np.argwhere(state == 0)
    # exactly the cells strictly between origin and end along x
    expected = [(x, o[1], o[2]) for x in range(o[0], e[0])]
    assert sorted(map(tuple, free)) == expected
    np.testing.assert_allclose(v.logodds[tuple(np.array(expected).T)], M.l_miss, rtol=1e-6)
    assert st_.hits == 1 and st_.occupied_updates == 1 and st_.free_updates == len(expected)
    assert (state == -1).sum() == state.size - len(expected) - 1
    assert v.known().sum() == len(expected) + 1


def test_diagonal_beam_is_connected_supercover():
    v = voxels()
    origin = np.array([0.01, 0.03, 0.07])
    end = np.array([3.3, 2.1, 1.5])
    v.insert_scan(end[None], origin)
    free = np.argwhere(v.state() == 0)
    # AW visits |dx|+|dy|+|dz| + 1 cells including the end cell
    o, e = np.array(cell(v, origin)), np.array(cell(v, end))
    assert len(free) == np.abs(e - o).sum()
    # every cell the segment crosses (dense sampling) is free or the end cell
    t = np.linspace(0, 1, 20001)[:-1]
    samples = origin + t[:, None] * (end - origin)
    idx, ok = v.spec.world_to_index(samples)
    crossed = {tuple(i) for i in idx[ok]} - {tuple(e)}
    assert crossed <= {tuple(f) for f in free}


def test_clamping_bounds_reached_and_never_exceeded():
    v = voxels()
    origin = np.array([0.05, 0.05, 0.05])
    end = np.array([1.05, 0.05, 0.05])
    for _ in range(30):
        v.insert_scan(end[None], origin)
    assert math.isclose(v.logodds[cell(v, end)], M.l_max, rel_tol=1e-6)
    assert math.isclose(v.logodds[cell(v, origin)], M.l_min, rel_tol=1e-6)
    p = v.probability()
    assert math.isclose(p[cell(v, end)], 0.971, rel_tol=1e-5)
    assert math.isclose(p[cell(v, origin)], 0.1192, rel_tol=1e-4)


def test_once_per_scan_and_occupied_wins():
    v = voxels()
    origin = np.array([0.05, 0.05, 0.05])
    # three returns in one cell, and a longer beam passing through that cell
    pts = np.array([[1.01, 0.05, 0.05], [1.09, 0.06, 0.04], [1.15, 0.1, 0.1], [2.05, 0.05, 0.05]])
    v.insert_scan(pts, origin)
    c = cell(v, pts[0])
    assert math.isclose(v.logodds[c], M.l_hit, rel_tol=1e-6)  # once, and not cleared
    near = cell(v, [0.45, 0.05, 0.05])
    assert math.isclose(v.logodds[near], M.l_miss, rel_tol=1e-6)  # once despite 4 beams


def test_max_range_and_no_return_clear_only():
    v = voxels(max_range=1.0)
    origin = np.array([0.05, 0.05, 0.05])
    far = np.array([[3.05, 0.05, 0.05]])
    st_ = v.insert_scan(far, origin)
    assert st_.beyond_range == 1 and st_.hits == 0
    state = v.state()
    assert not (state == 1).any()
    xs = np.argwhere(state == 0)[:, 0]
    # cleared up to max range (last cell of the truncated beam excluded, as OctoMap)
    assert xs.max() * 0.2 + v.spec.origin[0] < 1.05 + 1e-9
    assert xs.max() >= cell(v, [0.85, 0.05, 0.05])[0]
    assert state[cell(v, far[0])] == -1
    v2 = voxels()
    st2 = v2.insert_scan(far, origin, hit=np.array([False]))
    assert st2.no_returns == 1 and not (v2.state() == 1).any()
    assert (v2.state() == 0).sum() == cell(v2, far[0])[0] - cell(v2, origin)[0]


@pytest.mark.parametrize("discretize", [False, True])
@pytest.mark.parametrize("mode", ["octomap", "surface"])
def test_stats_count_each_kind_of_beam(mode, discretize):
    # 12 x 12 x 4 m window; origin at its centre, 1 m above its bottom
    v = voxels(mode=mode, discretize=discretize, max_range=10.0, min_range=0.5)
    origin = v.spec.lower + np.array([6.0, 6.0, 1.0]) + 0.01
    rng = np.random.default_rng(4)
    d = rng.normal(size=(400, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    r = rng.choice([0.3, 2.0, 5.0, 9.0, 12.0], 400)
    pts = origin + d * r[:, None]
    hit = rng.random(400) < 0.8
    st_ = v.insert_scan(pts, origin, hit=hit)
    inside = np.all((pts >= v.spec.lower) & (pts < v.spec.lower + v.spec.extent), axis=1)
    ranged = (r > 0.5) & (r <= 10.0)
    if discretize:
        # one beam per distinct lattice cell: count the cells, not the rows
        keys = np.floor((pts - v.spec.lower) / v.spec.resolution).astype(np.int64)
        kept = np.zeros(400, bool)
        kept[np.unique(keys, axis=0, return_index=True)[1]] = True
        # (no-returns beyond max range are keyed at max range, 1 m past the farthest
        # hits in range, so they share no cell with those)
        assert st_.rays < 400
    else:
        kept = np.ones(400, bool)
        assert st_.rays == 400 - (r <= 0.5).sum()
        assert st_.too_close == (r <= 0.5).sum()
        assert st_.beyond_range == (hit & (r > 10.0)).sum()
        assert st_.no_returns == (~hit & (r > 0.5)).sum()
    assert st_.hits == (kept & hit & ranged).sum()
    assert st_.endpoint_outside == (kept & hit & ranged & ~inside).sum() > 0


def test_nonfinite_and_degenerate_points_are_dropped():
    v = voxels()
    origin = np.array([0.05, 0.05, 0.05])
    pts = np.array([[np.nan, 0, 0], [np.inf, 0, 0], [1.0, -np.inf, 0], origin, [1.05, 0.05, 0.05]])
    st_ = v.insert_scan(pts, origin)
    assert st_.points_in == 5 and st_.nonfinite_dropped == 3 and st_.too_close == 1
    assert st_.hits == 1
    assert np.isfinite(v.logodds).all()
    assert v.state()[cell(v, origin)] == 0  # only cleared by the valid beam


def test_empty_scan_is_noop():
    v = voxels()
    st_ = v.insert_scan(np.zeros((0, 3)), np.zeros(3))
    assert st_.points_in == 0 and not v.known().any()


def test_origin_outside_window():
    v = voxels()  # window x in [-6, 6)
    origin = np.array([-10.05, 0.05, 0.05])
    end = np.array([-4.05, 0.05, 0.05])
    v.insert_scan(end[None], origin)
    state = v.state()
    assert state[cell(v, end)] == 1
    free = np.argwhere(state == 0)
    assert len(free) == cell(v, end)[0]  # cells 0 .. end-1 on that row
    assert free[:, 0].min() == 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"points_world": np.zeros((3, 2))}, "points_world"),
        ({"points_world": np.zeros((3, 3), dtype=bool)}, "points_world"),
        ({"origin_world": np.zeros(2)}, "origin_world"),
        ({"origin_world": np.array([0.0, np.nan, 0.0])}, "origin_world"),
        ({"labels": np.zeros(2, dtype=int)}, "labels"),
        ({"labels": np.zeros(3)}, "labels"),
        ({"labels": np.full(3, 99)}, "labels"),
        ({"hit": np.ones(3, dtype=int)}, "hit"),
    ],
)
def test_bad_input_names_argument(kwargs, match):
    args = {"points_world": np.ones((3, 3)), "origin_world": np.zeros(3)}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        voxels().insert_scan(**args)


def test_scrolling_keeps_overlap():
    v = voxels(center_world=(0.0, 0.0, 0.0))
    origin = np.array([0.05, 0.05, 0.05])
    end = np.array([2.05, 1.05, 0.05])
    v.insert_scan(end[None], origin, labels=np.array([4]))
    lo_before = v.logodds.copy()
    world_known = v.spec.lower + (np.argwhere(v.known()) + 0.5) * v.spec.resolution
    shift = v.recenter(np.array([1.0, -0.4, 0.0]))
    assert shift == (5, -2, 0)
    idx, ok = v.spec.world_to_index(world_known)
    assert ok.all()
    old_idx = np.argwhere(lo_before != 0)
    np.testing.assert_array_equal(v.logodds[tuple(idx.T)], lo_before[tuple(old_idx.T)])
    assert v.known().sum() == len(world_known)
    assert v.labels()[cell(v, end)] == 4
    # a move larger than the window forgets everything
    v.recenter(np.array([100.0, 0.0, 0.0]))
    assert not v.known().any()


def test_window_origin_is_resolution_aligned():
    v = voxels(resolution=0.5, center_world=(3.37, -2.21, 0.9))
    assert all(abs(o / 0.5 - round(o / 0.5)) < 1e-9 for o in v.spec.origin)


def test_discretize_casts_one_beam_per_end_voxel():
    pts = np.array([[2.01, 0.03, 0.02], [2.15, 0.17, 0.18], [2.05, 0.1, 0.1]])
    origin = np.array([0.1, 0.1, 0.1])
    a = voxels(discretize=True)
    st_ = a.insert_scan(pts, origin)
    b = voxels(discretize=False)
    b.insert_scan(np.array([[2.1, 0.1, 0.1]]), origin)  # the voxel centre
    np.testing.assert_array_equal(a.state(), b.state())
    # in discretize mode the counters count distinct end voxels
    assert st_.points_in == 3 and st_.hits == 1 and st_.occupied_updates == 1


def test_discretize_keys_no_returns_at_max_range():
    # two no-returns along one beam, placed past max range at different distances: both
    # end at max range, so they are one beam, cast to that voxel's centre
    origin = np.array([0.1, 0.1, 0.1])
    far = np.array([[14.0, 0.1, 0.1], [19.0, 0.1, 0.1]])
    a = voxels(discretize=True, max_range=4.0)
    st_ = a.insert_scan(far, origin, hit=np.array([False, False]))
    assert st_.no_returns == 1 and st_.occupied_updates == 0
    b = voxels(discretize=False, max_range=4.0)
    end = a.spec.index_to_world(a.spec.world_to_index(origin + [4.0, 0.0, 0.0])[0])
    b.insert_scan(end[None], origin, hit=np.array([False]))
    np.testing.assert_array_equal(a.state(), b.state())


@given(
    arrays(
        np.float64,
        st.tuples(st.integers(0, 40), st.just(3)),
        elements=st.one_of(
            st.floats(-20, 20),
            st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 0.0]),
        ),
    ),
    st.lists(st.floats(-2, 2), min_size=3, max_size=3),
    st.booleans(),
)
@settings(max_examples=60, deadline=None)
def test_property_logodds_within_clamps_no_nan(points, origin, discretize):
    v = voxels(shape=(20, 20, 10), discretize=discretize)
    g = OccupancyGrid2D(GridSpec((-4.0, -4.0), 0.4, (20, 20)))
    o = np.array(origin)
    hit = np.arange(points.shape[0]) % 3 != 0
    for _ in range(2):
        v.insert_scan(points, o, hit=hit)
        g.insert_scan(points, o, hit=hit)
    for m in (v, g):
        lo = m.logodds
        assert np.isfinite(lo).all()
        assert lo.min() >= np.float32(M.l_min) and lo.max() <= np.float32(M.l_max)
        assert set(np.unique(m.state())) <= {-1, 0, 1}
        assert not np.any(lo[~m.known()])


def test_custom_model_and_logit():
    model = LogOddsModel(p_hit=0.9, p_miss=0.2, clamp_min=0.05, clamp_max=0.99)
    v = voxels(model=model)
    v.insert_scan(np.array([[1.05, 0.05, 0.05]]), np.array([0.05, 0.05, 0.05]))
    assert math.isclose(v.logodds[cell(v, [1.05, 0.05, 0.05])], logit(0.9), rel_tol=1e-6)
    with pytest.raises(ValueError, match="p_hit"):
        LogOddsModel(p_hit=0.4)
    with pytest.raises(ValueError, match="occupied_threshold"):
        LogOddsModel(occupied_threshold=0.99)


# ---------------------------------------------------------------------- 2D occupancy
def flat_ground_scan(lidar, origin, boxes=()):
    d = lidar.beam_directions(16, 360, -15, 15)
    return lidar.cast(
        origin, d, planes=[((0, 0, 1), 0.0, lidar.TERRAIN)], boxes=boxes, max_range=20.0
    )


def test_2d_floor_points_are_free_obstacles_occupied(lidar):
    grid = GridSpec((-20.0, -20.0), 0.2, (200, 200))
    g = OccupancyGrid2D(grid, max_range=20.0)
    origin = np.array([0.05, 0.05, 0.7])
    box = ((3.0, -0.5, 0.0), (3.6, 0.5, 0.8), lidar.ROCK)
    pts, lab, hit = flat_ground_scan(lidar, origin, [box])
    g.insert_scan(pts, origin, hit=hit, robot_z=g.base_height)
    state = g.state()
    ground_pts = pts[hit & (lab == lidar.TERRAIN)]
    idx, ok = grid.world_to_index(ground_pts)
    gs = state[tuple(idx[ok].T)]
    # a ground return whose beam crosses a cell holding the box (grazing its edge) is in
    # the box's shadow; every other ground return marks its cell free
    occupied = state == 1
    t = np.linspace(0.0, 1.0, 400)
    seg = origin[:2] + t[None, :, None] * (ground_pts[ok, None, :2] - origin[:2])
    sidx, sok = grid.world_to_index(seg.reshape(-1, 2))
    shadow = (occupied[tuple(sidx.T)] & sok).reshape(seg.shape[:2]).any(axis=1)
    assert (gs[~shadow] == 0).all() and (~shadow).sum() > 0.95 * len(gs)
    # ground returns never mark occupied (except cells also holding the box's face)
    box_x = (
        (ground_pts[ok, 0] > 2.8) & (ground_pts[ok, 0] < 3.8) & (np.abs(ground_pts[ok, 1]) < 0.7)
    )
    assert (gs[~box_x] != 1).all()
    face = g.grid.world_to_index(np.array([3.01, 0.0]))[0]
    assert state[tuple(face)] == 1
    assert (state == 1).sum() <= 20


def test_2d_canopy_above_clearance_does_not_block(lidar):
    grid = GridSpec((-20.0, -20.0), 0.2, (200, 200))
    g = OccupancyGrid2D(grid, max_range=20.0, clearance_height=1.5)
    origin = np.array([0.05, 0.05, 0.7])
    canopy = ((2.0, -2.0, 1.8), (8.0, 2.0, 3.0), lidar.CANOPY)
    pts, lab, hit = flat_ground_scan(lidar, origin, [canopy])
    assert (lab == lidar.CANOPY).sum() > 50
    g.insert_scan(pts, origin, hit=hit, robot_z=0.0)
    state = g.state()
    under = state[
        grid.world_to_index(np.array([4.0, 0.0]))[0][0],
        grid.world_to_index(np.array([4.0, 0.0]))[0][1],
    ]
    assert under == 0
    assert (state == 1).sum() == 0
