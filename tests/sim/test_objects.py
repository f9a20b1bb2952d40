"""Object meshes: the fast convex hull against trimesh's, and the face planes of the parts."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from offroad.sim import objects
from offroad.sim.casters import ConvexParts, _planes


def _trimesh_hull(points):
    hull = trimesh.convex.convex_hull(points)
    hull.fix_normals()
    return np.asarray(hull.vertices), np.asarray(hull.faces)


def _point_sets(rng, n):
    sphere = np.asarray(trimesh.creation.icosphere(subdivisions=1).vertices)
    for k in range(n):
        scale = rng.uniform(0.05, 3.0)
        if k % 2:  # a rock's points
            dirs = rng.normal(size=(48, 3))
            dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
            axes = [1.0, rng.uniform(0.6, 1.0), rng.uniform(0.4, 0.8)]
            yield dirs * axes * rng.uniform(0.75, 1.0, (48, 1)) * scale
        else:  # a bush's or canopy's
            axes = [1.0, rng.uniform(0.8, 1.0), rng.uniform(0.5, 0.8)]
            yield sphere * axes * rng.uniform(0.85, 1.0, (len(sphere), 1)) * scale + rng.normal(
                0.0, 20.0, 3
            )


def test_convex_is_trimeshs_hull():
    rng = np.random.default_rng(3)
    for pts in _point_sets(rng, 200):
        v, f = objects._convex(pts)
        want_v, want_f = _trimesh_hull(pts)
        np.testing.assert_array_equal(v, want_v)
        np.testing.assert_array_equal(f, want_f)
        assert objects._closed_outward(v, f)


@pytest.mark.parametrize(
    "points",
    [
        # coplanar: qhull fails without joggling
        np.c_[np.random.default_rng(0).uniform(-1, 1, (30, 2)), np.zeros(30)],
        # a box with repeated corners and interior points
        np.r_[
            np.array(np.meshgrid([0, 1], [0, 2], [0, 3])).reshape(3, -1).T.repeat(2, axis=0),
            np.random.default_rng(1).uniform(0.2, 0.8, (20, 3)),
        ],
    ],
    ids=["coplanar", "box"],
)
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")  # trimesh's own
def test_convex_difficult_input_matches_trimesh(points):
    v, f = objects._convex(points)
    want_v, want_f = _trimesh_hull(points)
    np.testing.assert_array_equal(v, want_v)
    np.testing.assert_array_equal(f, want_f)


def test_closed_outward_rejects_open_inverted_and_duplicated():
    v, f = objects._convex(np.array(np.meshgrid([0, 1], [0, 1], [0, 1])).reshape(3, -1).T * 1.0)
    assert objects._closed_outward(v, f)
    assert not objects._closed_outward(v, f[1:])  # a hole
    assert not objects._closed_outward(v, f[:, ::-1])  # inside out
    assert not objects._closed_outward(v, np.r_[f, f[:1]])  # a face twice
    flipped = f.copy()
    flipped[0] = flipped[0, ::-1]
    assert not objects._closed_outward(v, flipped)  # one face wound against its neighbours


def test_convex_parts_planes_per_part():
    rng = np.random.default_rng(5)
    meshes = [objects._convex(pts) for pts in _point_sets(rng, 12)]
    parts = ConvexParts(meshes)
    for k, (v, f) in enumerate(meshes):
        n, d = _planes(v, f)
        rows = slice(parts.start[k], parts.end[k])
        np.testing.assert_array_equal(parts.normals[rows], n)
        np.testing.assert_array_equal(parts.offsets[rows], d)
    assert parts.end[-1] == len(parts.normals) == sum(len(f) for _, f in meshes)
    empty = ConvexParts([])
    assert empty.normals.shape == (0, 3) and empty.start.shape == (0,) == empty.end.shape
