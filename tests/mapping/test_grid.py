"""GridSpec geometry: round trips, bounds, negative coordinates, no wrapping."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offroad.mapping.grid import GridSpec

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
resolutions = st.floats(0.01, 5.0, allow_nan=False)


@st.composite
def grids(draw):
    ndim = draw(st.sampled_from([2, 3]))
    origin = tuple(draw(finite) for _ in range(ndim))
    shape = tuple(draw(st.integers(1, 60)) for _ in range(ndim))
    return GridSpec(origin, draw(resolutions), shape)


@given(grids(), st.data())
@settings(max_examples=200, deadline=None)
def test_index_world_index_round_trip(grid, data):
    idx = np.array([data.draw(st.integers(0, n - 1)) for n in grid.shape])
    world = grid.index_to_world(idx)
    back, ok = grid.world_to_index(world)
    assert ok
    np.testing.assert_array_equal(back, idx)


@given(grids(), st.data())
@settings(max_examples=200, deadline=None)
def test_world_index_world_within_half_cell(grid, data):
    frac = np.array([data.draw(st.floats(0.0, 0.999)) for _ in grid.shape])
    world = grid.lower + frac * grid.extent
    idx, ok = grid.world_to_index(world)
    if ok:
        centre = grid.index_to_world(idx)
        assert np.all(np.abs(centre - world) <= 0.5 * grid.resolution * (1 + 1e-6) + 1e-9)


@given(grids(), st.data())
@settings(max_examples=200, deadline=None)
def test_out_of_bounds_never_wraps(grid, data):
    axis = data.draw(st.integers(0, grid.ndim - 1))
    below = data.draw(st.booleans())
    cells = data.draw(st.integers(1, 100))
    world = grid.lower + 0.5 * grid.extent
    if below:
        world[axis] = grid.lower[axis] - cells * grid.resolution * 0.999
    else:
        world[axis] = grid.upper[axis] + (cells - 1) * grid.resolution + 1e-6
    _, ok = grid.world_to_index(world)
    assert not ok
    bad = np.zeros(grid.ndim, dtype=np.int64)
    bad[axis] = -cells if below else grid.shape[axis] + cells - 1
    assert not grid.contains_index(bad)
    with pytest.raises(IndexError):
        grid.index_to_world(bad)


def test_negative_coordinates_and_floor():
    grid = GridSpec((-10.0, -10.0), 0.5, (40, 40))
    idx, ok = grid.world_to_index(
        np.array([[-10.0, -10.0], [-0.01, -0.01], [0.0, 0.0], [9.99, -9.76]])
    )
    assert ok.all()
    np.testing.assert_array_equal(idx, [[0, 0], [19, 19], [20, 20], [39, 0]])
    # just below the lower corner is outside, not cell 0 or a wrapped last cell
    idx, ok = grid.world_to_index(np.array([[-10.001, 0.0], [10.0, 0.0]]))
    assert not ok.any()


def test_strict_raises_naming_point():
    grid = GridSpec((0.0, 0.0), 1.0, (4, 4))
    with pytest.raises(IndexError, match="goal"):
        grid.world_to_index_strict(np.array([5.0, 1.0]), name="goal")


def test_nonfinite_points_are_out_of_bounds():
    grid = GridSpec((0.0, 0.0, 0.0), 1.0, (4, 4, 4))
    pts = np.array([[np.nan, 1, 1], [1, np.inf, 1], [1, 1, -np.inf], [1, 1, 1]], dtype=float)
    _, ok = grid.world_to_index(pts)
    np.testing.assert_array_equal(ok, [False, False, False, True])


def test_inputs_never_mutated():
    grid = GridSpec((-1.0, -2.0, -3.0), 0.25, (10, 10, 10))
    pts = np.array([[0.1, -1.9, -2.5], [np.nan, 0, 0]])
    before = pts.copy()
    grid.world_to_index(pts)
    grid.contains(pts)
    np.testing.assert_array_equal(pts, before)
    idx = np.array([[1, 2, 3]])
    idx_before = idx.copy()
    grid.index_to_world(idx)
    grid.ravel(idx)
    np.testing.assert_array_equal(idx, idx_before)


def test_ravel_matches_numpy_and_rejects_negative():
    grid = GridSpec((0.0, 0.0, 0.0), 1.0, (3, 4, 5))
    idx = np.array([[2, 3, 4], [0, 1, 2]])
    np.testing.assert_array_equal(grid.ravel(idx), np.ravel_multi_index(idx.T, grid.shape))
    with pytest.raises(IndexError):
        grid.ravel(np.array([[-1, 0, 0]]))


def test_bad_specs_raise_value_error():
    with pytest.raises(ValueError, match="resolution"):
        GridSpec((0.0, 0.0), 0.0, (2, 2))
    with pytest.raises(ValueError, match="shape"):
        GridSpec((0.0, 0.0), 1.0, (2, 0))
    with pytest.raises(ValueError, match="origin"):
        GridSpec((0.0, np.nan), 1.0, (2, 2))


@given(grids(), st.data())
@settings(max_examples=200, deadline=None)
def test_contains_point_agrees_with_contains(grid, data):
    # near and on the edges, outside, and non-finite
    coords = [
        data.draw(
            st.one_of(
                st.floats(lo - 2 * grid.resolution, hi + 2 * grid.resolution),
                st.sampled_from([lo, hi, np.nextafter(hi, -np.inf), np.nan, np.inf]),
            )
        )
        for lo, hi in zip(grid.lower, grid.upper, strict=True)
    ]
    point = np.array(coords + [0.0])  # an extra trailing coordinate is ignored
    assert grid.contains_point(point) == bool(grid.contains(point[None, : grid.ndim])[0])
    idx, ok = grid.world_to_index(point[None, : grid.ndim])
    cell = grid.point_index(point)
    assert (cell is not None) == bool(ok[0])
    if cell is not None:
        assert cell == tuple(int(v) for v in idx[0])
