"""The voxels a scan's beams reached (``offroad.mapping.visibility``)."""

from __future__ import annotations

import numpy as np
import pytest

from offroad.mapping.visibility import beam_voxels


def test_a_beam_marks_the_voxels_it_crosses_and_its_end():
    seen = beam_voxels([0.25, 0.25, 0.25], [[2.2, 0.25, 0.25]], [0, 0, 0], 0.5, (10, 2, 2))
    assert np.flatnonzero(seen[:, 0, 0]).tolist() == [0, 1, 2, 3, 4]
    assert seen.sum() == 5


def test_a_beam_from_outside_is_clipped_to_the_grid():
    # from x = -3 to x = 7 along a row of a 4-voxel grid (1 m voxels): all four
    seen = beam_voxels([-3.0, 0.5, 0.5], [[7.0, 0.5, 0.5]], [0, 0, 0], 1.0, (4, 1, 1))
    assert seen.all()
    # a beam that misses the grid marks nothing
    assert not beam_voxels([-3.0, 5.0, 0.5], [[7.0, 5.0, 0.5]], [0, 0, 0], 1.0, (4, 1, 1)).any()


def test_beams_match_dense_sampling():
    """Every voxel a densely sampled segment visits is marked, and every marked voxel is
    one that some segment's line crosses (checked with a slab test)."""
    rng = np.random.default_rng(3)
    shape, res, lower = (12, 9, 7), 0.5, np.array([-1.0, -2.0, 0.3])
    origin = np.array([1.3, 0.4, 1.9])
    ends = origin + rng.uniform(-5, 5, (200, 3))
    seen = beam_voxels(origin, ends, lower, res, shape)
    t = np.linspace(0, 1, 4001)[:, None]
    dense = np.zeros(shape, bool)
    crossed = np.zeros(shape, bool)
    cells = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    lo_box = lower + cells * res
    for e in ends:
        g = np.floor((origin + t * (e - origin) - lower) / res).astype(int)
        ok = np.all((g >= 0) & (g < shape), axis=1)
        dense[tuple(g[ok].T)] = True
        d = e - origin
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (lo_box - origin) / d
            tb = (lo_box + res - origin) / d
        t0 = np.nanmax(np.where(d != 0, np.minimum(ta, tb), -np.inf), axis=1)
        t1 = np.nanmin(np.where(d != 0, np.maximum(ta, tb), np.inf), axis=1)
        inside_flat = np.all((d != 0) | ((origin >= lo_box) & (origin < lo_box + res)), axis=1)
        hit = inside_flat & (np.maximum(t0, 0) <= np.minimum(t1, 1) + 1e-9)
        crossed[tuple(cells[hit].T)] = True
    assert dense.any()
    assert not np.any(dense & ~seen), "a voxel on a beam was missed"
    assert not np.any(seen & ~crossed), "a voxel no beam crosses was marked"


def test_bad_input_is_one_error():
    with pytest.raises(ValueError, match="resolution"):
        beam_voxels([0, 0, 0], [[1, 1, 1]], [0, 0, 0], 0.0, (2, 2, 2))
    with pytest.raises(ValueError, match="finite"):
        beam_voxels([0, 0, np.nan], [[1, 1, 1]], [0, 0, 0], 1.0, (2, 2, 2))
    with pytest.raises(ValueError, match="shape"):
        beam_voxels([0, 0, 0], [[1, 1, 1]], [0, 0, 0], 1.0, (2, 0, 2))
