"""3D occupancy against OctoMap itself (pyoctomap as a test-only oracle)."""

from __future__ import annotations

import numpy as np
import pytest

from offroad.mapping.occupancy import VoxelGrid3D

pyoctomap = pytest.importorskip("pyoctomap")


def scene_scans(lidar, n_scans=3, seed=0):
    rng = np.random.default_rng(seed)
    boxes = []
    for _ in range(12):
        c = rng.uniform(-10, 10, 2)
        s = rng.uniform(0.4, 2.0, 3)
        boxes.append(
            ((c[0] - s[0] / 2, c[1] - s[1] / 2, -0.3), (c[0] + s[0] / 2, c[1] + s[1] / 2, s[2]), 2)
        )
    d = lidar.beam_directions(24, 256, -20, 15)
    scans = []
    for k in range(n_scans):
        origin = np.array([0.37 * k + 0.013, -0.29 * k + 0.021, 0.75 + 0.05 * k])
        pts, _, hit = lidar.cast(
            origin, d, planes=[((0.02, 0.01, 1.0), -0.1, 1)], boxes=boxes, max_range=14.0
        )
        pts = pts + rng.normal(0, 0.01, pts.shape)
        # returns past max range are fed as points: both must clear them to max range only
        far = ~hit
        pts[far] = origin + (pts[far] - origin) * 1.3
        scans.append((pts, origin))
    return scans


def octomap_dense(tree, res, spec):
    """OctoMap's state (-1/0/1) and log-odds on our window, from its leaves."""
    state = np.full(spec.shape, -1, dtype=np.int8)
    logodds = np.zeros(spec.shape, dtype=np.float64)
    for leaf in tree.begin_leafs():
        node = leaf.current_node
        c = np.asarray(leaf.getCoordinate(), dtype=float)
        size = leaf.getSize()
        lo_idx, _ = spec.world_to_index(c - 0.5 * size + 0.5 * res)
        n = int(round(size / res))
        sl = tuple(slice(max(i, 0), max(i + n, 0)) for i in lo_idx)
        state[sl] = 1 if tree.isNodeOccupied(node) else 0
        logodds[sl] = node.getLogOdds()
    return state, logodds


@pytest.mark.parametrize("res, shape", [(0.2, (160, 160, 30)), (0.5, (64, 64, 12))])
@pytest.mark.parametrize("discretize", [False, True])
def test_matches_octomap(lidar, res, shape, discretize):
    scans = scene_scans(lidar)
    ours = VoxelGrid3D(
        res,
        shape,
        z_below=2.0,
        max_range=14.0,
        discretize=discretize,
        center_world=(0.0, 0.0, 0.75),
        mode="octomap",
    )
    tree = pyoctomap.OcTree(res)
    for pts, origin in scans:
        ours.insert_scan(pts, origin)
        tree.insertPointCloud(pts, origin, max_range=14.0, lazy_eval=True, discretize=discretize)
    tree.updateInnerOccupancy()
    spec = ours.spec
    theirs, lo_theirs = octomap_dense(tree, res, spec)
    mine = ours.state()
    either = (mine >= 0) | (theirs >= 0)
    assert either.sum() > (5000 if res == 0.2 else 1000)
    agree = np.mean(mine[either] == theirs[either])
    assert agree >= 0.99, f"agreement {agree:.4f} on {either.sum()} voxels"
    n_occ = int((theirs == 1).sum())
    assert abs(int((mine == 1).sum()) - n_occ) <= 0.02 * n_occ + 5
    # log-odds agree where both are known
    both = (mine >= 0) & (theirs >= 0)
    close = np.abs(lo_theirs[both] - ours.logodds[both]) < 1e-3
    assert close.mean() >= 0.98
