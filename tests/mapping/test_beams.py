"""Beam bookkeeping shared by the insertion kernels: the range test and the azimuth order."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from offroad.mapping.beams import azimuth_order, beam_length, in_range, pseudo_azimuth
from offroad.mapping.records import beam_limits


@njit(cache=True)
def _range_tests(points, o, limits):
    """``in_range`` and the square-root test it stands for, on every row."""
    n = points.shape[0]
    fast = np.empty(n, np.bool_)
    exact = np.empty(n, np.bool_)
    for i in range(n):
        fast[i] = in_range(points, i, o, limits)
        r = beam_length(points, i, o)
        exact[i] = r > limits.min_range and r <= limits.max_range
    return fast, exact


@pytest.mark.parametrize(
    "min_range, max_range",
    [(0.0, 50.0), (0.3, 100.0), (1e-200, 1e200), (0.0, np.inf), (2.5, 2.5 + 1e-12)],
)
def test_in_range_decides_as_the_square_root_does(min_range, max_range):
    # lengths on, and a few ulps either side of, each limit, and spread between them
    rng = np.random.default_rng(3)
    lengths = [0.0, 1e-160, 1e-152, 1e-140, 1.0, 1e300]
    for limit in (min_range, max_range):
        if np.isfinite(limit):
            for k in range(-6, 7):
                lengths.append(limit + k * np.spacing(limit))
                lengths.append(limit * (1.0 + k * 1e-10))
    lengths = np.array(lengths + list(rng.uniform(0.0, 2.0 * min(max_range, 1e3), 500)))
    o = (0.25, -1.0, 0.5)
    d = rng.normal(size=(lengths.size, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    points = np.asarray(o) + d * np.abs(lengths)[:, None]
    fast, exact = _range_tests(points, o, beam_limits(min_range, max_range))
    assert np.array_equal(fast, exact)
    assert exact.any() and not exact.all()


def test_pseudo_azimuth_increases_with_the_azimuth():
    a = np.sort(np.random.default_rng(0).uniform(-np.pi, np.pi, 5000))
    a = np.concatenate([a, np.deg2rad([-180.0, -135.0, -90.0, -45.0, 0.0, 45.0, 90.0, 135.0])])
    a = np.sort(a)
    # from -pi up, atan2's turn starts at the negative x axis; the pseudo azimuth's at +x
    a = np.concatenate([a[a >= 0], a[a < 0]])
    r = np.random.default_rng(1).uniform(0.1, 50.0, a.size)
    p = np.array([pseudo_azimuth(x, y) for x, y in zip(r * np.cos(a), r * np.sin(a), strict=True)])
    assert np.all((p >= 0.0) & (p < 4.0))
    assert np.all(np.diff(p) >= 0.0)
    assert pseudo_azimuth(0.0, 0.0) == 0.0
    assert pseudo_azimuth(1.0, 0.0) == 0.0 and pseudo_azimuth(0.0, 1.0) == 1.0
    assert pseudo_azimuth(-1.0, 0.0) == 2.0 and pseudo_azimuth(0.0, -1.0) == 3.0


@pytest.mark.parametrize("per_beam", [False, True])
def test_azimuth_order_is_a_stable_sort_by_azimuth_bin(per_beam):
    rng = np.random.default_rng(2)
    n, n_bins = 3000, 64
    o = np.array([1.0, -2.0, 0.5])
    origins = o + rng.normal(0.0, 0.5, (n, 3)) if per_beam else o
    d = rng.normal(size=(n, 3))
    d[:50, :2] = 0.0  # vertical beams: bin 0
    points = (origins if per_beam else o) + d
    order = azimuth_order(points, origins if per_beam else tuple(o), n_bins)
    assert np.array_equal(np.sort(order), np.arange(n))  # a permutation
    exact = np.array(
        [int(pseudo_azimuth(x, y) * n_bins / 4.0) for x, y in d[order, :2]], dtype=np.int64
    )
    assert np.all(np.diff(exact) >= 0)  # sorted by bin
    same = np.diff(exact) == 0
    assert np.all(np.diff(order)[same] > 0)  # and stable within a bin
    assert set(order[:50]) == set(range(50))  # the vertical beams come first


def test_azimuth_order_bins_an_overflowing_direction_safely():
    # ends near the float64 limit: the differences overflow to inf and the azimuth is NaN;
    # the row goes to bin 0 (no index from NaN), and the rest keep their order
    big = np.finfo(np.float64).max
    points = np.array([[1.0, 1.0, 0.0], [big, big, 0.0], [-1.0, -1.0, 0.0]])
    order = azimuth_order(points, (-big, -big, 0.0), 8)
    assert sorted(order.tolist()) == [0, 1, 2]
    per_beam = np.array([[0.0, 0.0, 0.0], [-big, -big, 0.0], [0.0, 0.0, 0.0]])
    order = azimuth_order(points, per_beam, 8)
    assert order.tolist() == [1, 0, 2]
