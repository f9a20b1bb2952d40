"""Elevation fusion and traversability on analytic terrains."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offroad.mapping.elevation import ElevationMap
from offroad.mapping.grid import GridSpec
from offroad.mapping.traversability import TraversabilityMap

GRID = GridSpec((-4.0, -4.0), 0.2, (40, 40))


def surface_points(height_fn, spacing=0.05, extent=4.0):
    xs = np.arange(-extent + spacing / 2, extent, spacing)
    x, y = np.meshgrid(xs, xs, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), height_fn(x, y).ravel()], axis=1)


def build(points, origin=(0.0, 0.0, 3.0), **kw):
    elev = ElevationMap(GRID)
    elev.insert(points, np.asarray(origin, dtype=float))
    trav = TraversabilityMap(GRID, **kw)
    trav.update_all(elev.mean, elev.count)
    return elev, trav


def interior(margin=3):
    m = np.zeros(GRID.shape, dtype=bool)
    m[margin:-margin, margin:-margin] = True
    return m


@pytest.mark.parametrize("slope_deg, azimuth_deg", [(5.0, 0.0), (12.0, 30.0), (18.0, 125.0)])
def test_plane_slope_within_one_degree(slope_deg, azimuth_deg):
    g = math.tan(math.radians(slope_deg))
    a = math.radians(azimuth_deg)
    _, trav = build(surface_points(lambda x, y: g * (math.cos(a) * x + math.sin(a) * y) + 0.3))
    s = np.degrees(trav.slope[interior()])
    assert np.all(np.abs(s - slope_deg) < 1.0), (s.min(), s.max())
    assert np.all(trav.roughness[interior()] < 0.01)
    assert not trav.unknown[interior()].any()
    # cost grows with slope, lethal only past the critical slope
    assert not trav.lethal[interior()].any()


def test_steeper_plane_costs_more_and_critical_is_lethal():
    costs = []
    for deg in (3.0, 10.0, 16.0):
        _, trav = build(surface_points(lambda x, y, d=deg: math.tan(math.radians(d)) * x))
        costs.append(float(np.median(trav.cost[interior()])))
    assert costs[0] < costs[1] < costs[2]
    _, trav = build(surface_points(lambda x, y: math.tan(math.radians(24.0)) * x))
    assert trav.lethal[interior()].all()


@pytest.mark.parametrize("height, edge", [(0.10, 0.3), (0.07, 0.0), (0.25, -1.13)])
def test_step_height_recovered(height, edge):
    pts = surface_points(lambda x, y: np.where(x >= edge, height, 0.0))
    _, trav = build(pts)
    ix_edge = int(math.floor((edge - GRID.origin[0]) / GRID.resolution))
    near = trav.step[ix_edge - 1 : ix_edge + 2, 5:-5]
    assert np.allclose(near.max(axis=0), height, atol=1e-6)
    far = np.r_[0 : ix_edge - 3, ix_edge + 4 : GRID.shape[0]]
    assert np.allclose(trav.step[far, 5:-5], 0.0, atol=1e-6)
    lethal_near = trav.lethal[ix_edge, 5:-5]
    assert lethal_near.all() == (height >= 0.12)


def test_range_dependent_variance_and_fusion():
    elev = ElevationMap(GRID, sigma0=0.01, sigma_per_metre=0.01)
    origin = np.array([0.0, 0.0, 0.0])
    near = np.array([[0.5, 0.1, 0.0]])
    far = np.array([[3.5, 0.1, 0.0]])
    elev.insert(near, origin)
    elev.insert(far, origin)
    i_near = GRID.world_to_index(near[0])[0]
    i_far = GRID.world_to_index(far[0])[0]
    r_near, r_far = np.linalg.norm(near), np.linalg.norm(far)
    assert math.isclose(elev.variance[tuple(i_near)], (0.01 + 0.01 * r_near) ** 2)
    assert math.isclose(elev.variance[tuple(i_far)], (0.01 + 0.01 * r_far) ** 2)
    # two consistent measurements fuse to the variance-weighted mean
    elev2 = ElevationMap(GRID, sigma0=0.05, sigma_per_metre=0.0)
    elev2.insert(np.array([[1.0, 1.0, 0.10], [1.01, 1.01, 0.14]]), origin)
    c = tuple(GRID.world_to_index(np.array([1.0, 1.0]))[0])
    assert math.isclose(elev2.mean[c], 0.12, rel_tol=1e-9)
    assert math.isclose(elev2.variance[c], 0.05**2 / 2, rel_tol=1e-9)
    assert elev2.count[c] == 2 and elev2.min[c] == 0.10 and elev2.max[c] == 0.14


def test_higher_surface_replaces_lower_gated_out():
    elev = ElevationMap(GRID, sigma0=0.01, sigma_per_metre=0.0)
    origin = np.zeros(3)
    p = np.array([[1.0, 1.0, 0.0]])
    elev.insert(p, origin)
    elev.insert(p + [0, 0, 0.5], origin)  # an obstacle top: taken
    c = tuple(GRID.world_to_index(p[0])[0])
    assert elev.mean[c] == 0.5
    elev.insert(p, origin)  # lower return: gated out, only adds variance
    assert elev.mean[c] == 0.5 and elev.variance[c] > 0.01**2
    assert elev.min[c] == 0.0 and elev.max[c] == 0.5


def test_non_physical_heights_never_fused():
    elev = ElevationMap(GRID)
    pts = np.array([[1.0, 1.0, 1e300], [1.0, 1.0, -1e150], [1.0, 1.0, 2e5], [2.0, 2.0, 0.5]])
    touched = elev.insert(pts, np.zeros(3))
    assert len(touched) == 1 and elev.count.sum() == 1
    assert np.isfinite(elev.mean).all() and np.isfinite(elev.variance).all()


def test_insert_reports_changed_cells_only():
    elev = ElevationMap(GRID, change_epsilon=0.01)
    origin = np.zeros(3)
    p = np.array([[1.0, 1.0, 0.0], [2.0, 2.0, 0.0]])
    assert len(elev.insert(p, origin)) == 2
    assert len(elev.insert(p + [0, 0, 0.001], origin)) == 0
    assert len(elev.insert(np.array([[-1.0, -1.0, 0.0]]), origin)) == 1


def test_small_moves_that_add_up_are_reported():
    # A tiny sensor noise: each higher return replaces the mean (it is gated out above).
    elev = ElevationMap(GRID, sigma0=1e-4, sigma_per_metre=0.0, change_epsilon=0.01)
    origin = np.zeros(3)
    reported = []
    for z in (0.0, 0.004, 0.008, 0.012, 0.016):
        reported.append(len(elev.insert(np.array([[1.0, 1.0, z]]), origin)))
        assert elev.mean.max() == z  # the setup: each return replaces the mean
    # 4 mm per scan, but 12 mm since the cell was last reported: reported again
    assert reported == [1, 0, 0, 1, 0]


def test_bad_rows_are_rejected_before_anything_is_written():
    from offroad.mapping.semantic import SemanticGrid2D

    elev = ElevationMap(GRID)
    pts = np.array([[1.0, 1.0, 0.1], [2.0, 2.0, np.nan]])
    with pytest.raises(ValueError, match=r"finite .* at row 1"):
        elev.insert(pts, np.zeros(3))
    assert elev.count.sum() == 0  # the finite row was not fused either
    sem = SemanticGrid2D(GRID, num_labels=4)
    with pytest.raises(ValueError, match=r"\[0, 4\), got 7 at row 1"):
        sem.insert(np.array([[1.0, 1.0, 0.0], [2.0, 2.0, 0.0]]), np.array([1, 7]))
    assert sem.counts.sum() == 0
    assert len(sem.insert(np.array([[1.0, 1.0, 0.0]]), np.array([2]))) == 1


def test_traversability_rejects_a_bad_index_before_writing():
    elev = ElevationMap(GRID)
    elev.insert(surface_points(lambda x, y: 0.1 * x), np.array([0.0, 0.0, 3.0]))
    trav = TraversabilityMap(GRID)
    before = trav.cost.copy()
    with pytest.raises(ValueError, match=r"touched indices must lie in \[0, 1600\), got -1"):
        trav.update(np.array([5, -1]), elev.mean, elev.count)
    with pytest.raises(ValueError, match="got 1600"):
        trav.update(np.array([5]), elev.mean, elev.count, touched_cells=np.array([1600]))
    np.testing.assert_array_equal(trav.cost, before)
    assert len(trav.update(np.array([5]), elev.mean, elev.count)) > 0


def test_semantic_lethal_and_passable():
    pts = surface_points(lambda x, y: np.where(np.abs(x) < 0.5, 0.6, 0.0))  # a 0.6 m wall
    elev = ElevationMap(GRID)
    elev.insert(pts, np.array([0.0, 0.0, 3.0]))
    labels = np.full(GRID.shape, 1, dtype=np.int16)  # terrain everywhere
    trav = TraversabilityMap(GRID)
    trav.update_all(elev.mean, elev.count, labels=labels)
    wall = (slice(16, 24), slice(5, -5))  # the 1 m wall and one cell either side
    edges = trav.lethal[[16, 17, 22, 23], 5:-5]
    assert edges.all()
    # the same geometry labelled bush: passable, cost from the semantic table
    labels[17:23, :] = 3
    occ = np.zeros(GRID.shape, dtype=np.int8)
    occ[18:22, :] = 1
    bush_elev = ElevationMap(GRID)
    bush_elev.insert(pts[np.abs(pts[:, 0]) >= 0.6], np.array([0.0, 0.0, 3.0]))  # no bush returns
    trav.update_all(bush_elev.mean, bush_elev.count, occupancy_state=occ, labels=labels)
    assert not trav.lethal[wall].any() and not trav.unknown[wall].any()
    bush = trav.cost[17:23, 5:-5]
    # semantic weight 0.2 of 1 at bush cost 0.3, with flat geometry around
    assert np.all(bush >= 0.3 * 0.2 / 1.0 - 1e-6) and np.all(bush < 0.5)
    # rock label: lethal even where geometry is flat
    labels[:] = 1
    labels[5, 5] = 2
    flat = ElevationMap(GRID)
    flat.insert(surface_points(lambda x, y: 0.0 * x), np.array([0.0, 0.0, 3.0]))
    trav.update_all(flat.mean, flat.count, labels=labels)
    assert trav.lethal[5, 5] and trav.lethal.sum() == 1


def test_incremental_update_matches_full_recompute():
    rng = np.random.default_rng(3)
    pts = surface_points(lambda x, y: 0.1 * np.sin(x) + 0.05 * y)
    elev = ElevationMap(GRID, change_epsilon=0.0)  # every change triggers a recompute
    origin = np.array([0.0, 0.0, 2.0])
    inc = TraversabilityMap(GRID)
    for chunk in np.array_split(rng.permutation(pts), 5):
        touched = elev.insert(chunk, origin)
        inc.update(touched, elev.mean, elev.count)
    full = TraversabilityMap(GRID)
    full.update_all(elev.mean, elev.count)
    for name in ("slope", "roughness", "step", "cost", "lethal", "unknown"):
        np.testing.assert_array_equal(getattr(inc, name), getattr(full, name), err_msg=name)


def test_unknown_without_data_and_bad_args():
    trav = TraversabilityMap(GRID)
    elev = ElevationMap(GRID)
    trav.update_all(elev.mean, elev.count)
    assert trav.unknown.all() and np.all(trav.cost == 1.0)
    with pytest.raises(ValueError, match="elevation_mean"):
        trav.update([0], np.zeros((3, 3)), elev.count)
    with pytest.raises(ValueError, match="weights"):
        TraversabilityMap(GRID, weights=(0, 0, 0, 0))
    with pytest.raises(ValueError, match="semantic_cost"):
        TraversabilityMap(GRID, semantic_cost=(0.0, 2.0))
    with pytest.raises(ValueError, match="step_critical"):
        TraversabilityMap(GRID, step_critical=-1.0)


def test_semantic_cost_is_a_floor_of_the_cell_cost():
    from offroad.mapping.labels import DEFAULT_COST

    mud, water, bush, rock = 6, 7, 3, 2
    flat = ElevationMap(GRID)
    flat.insert(surface_points(lambda x, y: 0.0 * x), np.array([0.0, 0.0, 3.0]))
    labels = np.full(GRID.shape, 1, dtype=np.int16)
    labels[5:15, 5:15] = mud
    labels[25:35, 5:15] = water
    labels[5:15, 25:35] = bush
    labels[25:35, 25:35] = rock
    trav = TraversabilityMap(GRID)
    trav.update_all(flat.mean, flat.count, labels=labels)
    inner = (slice(7, 13), slice(7, 13))
    # flat mud and water cost at least their semantic cost (the weighted mean gave 0.1)
    assert np.all(trav.cost[inner] >= DEFAULT_COST[mud] - 1e-6)
    assert np.all(trav.cost[25 + 2 : 35 - 2, 7:13] >= DEFAULT_COST[water] - 1e-6)
    assert not trav.lethal[5:15, 5:15].any() and not trav.lethal[25:35, 5:15].any()
    assert np.all(trav.cost[20, 20:] < 0.1)  # plain flat terrain stays cheap
    # bushes traversable, rocks lethal
    assert not trav.lethal[5:15, 25:35].any()
    assert np.all(trav.cost[7:13, 27:33] >= DEFAULT_COST[bush] - 1e-6)
    assert trav.lethal[25:35, 25:35].all()
    # a steep bushy cell still reflects the slope: costlier than a flat bushy one
    g = math.tan(math.radians(17.0))
    steep = ElevationMap(GRID)
    steep.insert(surface_points(lambda x, y: g * x), np.array([0.0, 0.0, 3.0]))
    bushy = np.full(GRID.shape, bush, dtype=np.int16)
    trav_steep = TraversabilityMap(GRID)
    trav_steep.update_all(steep.mean, steep.count, labels=bushy)
    trav_flat = TraversabilityMap(GRID)
    trav_flat.update_all(flat.mean, flat.count, labels=bushy)
    c_steep = trav_steep.cost[interior()]
    c_flat = trav_flat.cost[interior()]
    assert np.all(c_flat >= DEFAULT_COST[bush] - 1e-6)
    assert np.all(c_steep > c_flat + 0.1) and not trav_steep.lethal[interior()].any()
