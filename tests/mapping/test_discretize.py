"""OctoMap's discretisation: where the no-return beams end."""

from __future__ import annotations

import numpy as np
import pytest

from offroad.mapping.discretize import _beam_ends
from offroad.mapping.records import beam_limits


@pytest.mark.parametrize("per_beam", [False, True])
def test_no_returns_beyond_max_range_end_at_it_and_the_input_is_never_written(per_beam):
    rng = np.random.default_rng(4)
    n = 400
    o = np.array([1.0, -2.0, 0.5])
    origins = o + rng.normal(0.0, 0.3, (n, 3)) if per_beam else o
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = rng.uniform(0.5, 60.0, n)
    points = (origins if per_beam else o) + d * r[:, None]
    hit = rng.random(n) < 0.7
    hit[:50] = True  # the first row to pull in comes late: the rows before it stay
    before = points.copy()
    kernel_origins, limits = (origins if per_beam else tuple(o)), beam_limits(0.1, 30.0)
    ends = _beam_ends(points, hit, kernel_origins, limits)
    assert np.array_equal(points, before)
    pulled = ~hit & (r > 30.0)
    assert pulled.any() and not pulled[:50].any()
    start = origins[pulled] if per_beam else o
    np.testing.assert_allclose(np.linalg.norm(ends[pulled] - start, axis=1), 30.0, rtol=1e-12)
    np.testing.assert_allclose(ends[pulled], start + d[pulled] * 30.0, atol=1e-9)
    assert np.array_equal(ends[~pulled], points[~pulled])
    # a scan with nothing to pull in is read in place
    hit[:] = True
    assert (
        _beam_ends(points, hit, origins if per_beam else tuple(o), beam_limits(0.1, 30.0)) is points
    )
