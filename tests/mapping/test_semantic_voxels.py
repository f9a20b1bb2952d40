"""Semantic voxels: majority labels, ORAD-3D export, bird's-eye images."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offroad.mapping.occupancy import VoxelGrid3D
from offroad.mapping.semantic import (
    BEV_DRIVABLE,
    BEV_NON_DRIVABLE,
    accumulate_labels,
    flu_to_orad_index,
    majority_label,
    world_to_flu,
)


def hit_voxel(v, point_world, labels, origin=(0.05, 0.05, 0.3)):
    p = np.repeat(np.asarray(point_world, float)[None], len(labels), axis=0)
    v.insert_scan(p, np.asarray(origin, float), labels=np.asarray(labels))


def test_majority_label_and_bounded_counts():
    counts = np.zeros((2, 4), np.uint8)
    idx = np.array([0] * 300 + [1] * 3)
    labels = np.array([2] * 200 + [1] * 100 + [3, 3, 0])
    accumulate_labels(counts, idx, labels)
    assert counts.max() <= 255
    np.testing.assert_array_equal(majority_label(counts), [2, 3])
    assert counts[0, 2] > counts[0, 1] > 0  # ratio kept by halving
    assert majority_label(np.zeros((1, 4), np.uint8))[0] == -1


def test_voxel_labels_follow_majority():
    v = VoxelGrid3D(0.5, (40, 40, 12), z_below=3.0)
    hit_voxel(v, (4.1, 1.1, 0.2), [2, 2, 4])
    hit_voxel(v, (4.1, 1.1, 0.2), [4, 4, 4])
    idx = tuple(v.spec.world_to_index(np.array([4.1, 1.1, 0.2]))[0])
    assert v.labels()[idx] == 4
    assert v.class_counts[idx][2] == 2 and v.class_counts[idx][4] == 4
    assert (v.labels() >= 0).sum() == 1  # only occupied voxels carry a label


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0, 0.0), (5.0, 2.0, 0.0, math.pi / 2)])
def test_to_orad_axes(pose):
    flu = np.array([10.25, -3.25, 0.25])  # forward 10.25, 3.25 to the right, 0.25 up
    c, s = math.cos(pose[3]), math.sin(pose[3])
    world = np.array(
        [pose[0] + c * flu[0] - s * flu[1], pose[1] + s * flu[0] + c * flu[1], pose[2] + flu[2]]
    )
    v = VoxelGrid3D(0.5, (240, 240, 16), z_below=3.0)
    hit_voxel(v, world, [2, 2, 1], origin=(pose[0] + 0.05, pose[1] + 0.05, 0.6))
    orad = v.to_orad(np.array(pose))
    assert orad.dtype == np.int32 and orad.shape == (1, 4)
    ix = math.floor((-flu[1] + 25) / 0.5)
    iy = math.floor(flu[0] / 0.5)
    iz = math.floor((flu[2] + 3) / 0.5)
    np.testing.assert_array_equal(orad[0], [ix, iy, iz, 2])
    assert (ix, iy, iz) == (56, 20, 6)


def test_orad_bounds_and_transform():
    idx, ok = flu_to_orad_index(
        np.array(
            [[0.0, 0.0, 0.0], [-0.1, 0, 0], [49.9, 24.9, 4.9], [50.0, 0.0, 0.0], [1.0, -25.1, 0.0]]
        )
    )
    np.testing.assert_array_equal(ok, [True, False, True, False, False])
    np.testing.assert_array_equal(idx[0], [50, 0, 6])
    np.testing.assert_array_equal(idx[2], [0, 99, 15])
    pts = world_to_flu(
        np.array([[1.0, 1.0, 1.0]]), np.array([1.0, 0.0, 0.0, 0.1, 0.2, math.pi / 2])
    )
    np.testing.assert_allclose(pts, [[1.0, 0.0, 1.0]], atol=1e-12)  # yaw only by default
    with pytest.raises(ValueError, match="robot_pose"):
        world_to_flu(np.zeros((1, 3)), np.zeros(3))


def test_bev_image_colours():
    v = VoxelGrid3D(0.5, (20, 20, 12), z_below=3.0)
    origin = (0.05, 0.05, 1.0)
    hit_voxel(v, (2.2, 0.2, 0.1), [1], origin)  # terrain
    hit_voxel(v, (2.2, 0.2, 2.6), [5], origin)  # canopy above it: still drivable
    hit_voxel(v, (0.2, 2.2, 0.1), [1], origin)
    hit_voxel(v, (0.2, 2.2, 0.6), [4], origin)  # trunk: not drivable
    img = v.bev_image()
    assert img.shape == (20, 20, 3) and img.dtype == np.uint8
    a = tuple(v.spec.world_to_index(np.array([2.2, 0.2, 0.1]))[0][:2])
    b = tuple(v.spec.world_to_index(np.array([0.2, 2.2, 0.1]))[0][:2])
    assert tuple(img[a]) == BEV_DRIVABLE and tuple(img[b]) == BEV_NON_DRIVABLE
    assert (img.sum(axis=2) == 0).sum() == 20 * 20 - 2
    robot = v.bev_image(robot_pose=np.array([0.0, 0.0, 0.0, 0.0]))
    assert robot.shape == (100, 100, 3)
    assert (np.all(robot == BEV_DRIVABLE, axis=2)).sum() == 1


def _to_orad_reference(v, robot_pose, yaw_only=True):
    """``to_orad`` written with whole-array numpy: transform every occupied centre, bin
    it, keep per ORAD cell the voxel with the most label counts (first on a tie)."""
    centers, lab = v.occupied_voxels()
    occ = np.flatnonzero((v._logodds > np.float32(v.model.l_occ)) & (v._stamp != 0))
    weight = v._counts[occ].sum(axis=1, dtype=np.int64)
    idx, ok = flu_to_orad_index(world_to_flu(centers, robot_pose, yaw_only))
    idx, lab, weight = idx[ok], lab[ok], weight[ok]
    flat = np.ravel_multi_index(tuple(idx.T), (100, 100, 16))
    order = np.lexsort((-weight, flat))
    first = np.ones(len(order), bool)
    first[1:] = flat[order][1:] != flat[order][:-1]
    keep = order[first]
    return np.concatenate([idx[keep], lab[keep, None]], axis=1).astype(np.int32)


def test_to_orad_equals_the_whole_array_reference():
    rng = np.random.default_rng(5)
    v = VoxelGrid3D(0.5, (80, 80, 16), z_below=3.0)
    for _ in range(6):  # scans of labelled points around the robot, from a few origins
        pts = rng.uniform([-18, -18, -2.5], [18, 18, 4.5], (3000, 3))
        v.insert_scan(pts, rng.uniform(-1, 1, 3), labels=rng.integers(0, 8, 3000))
    assert v.occupied_voxels()[0].shape[0] > 1000
    for _ in range(12):
        pose = np.concatenate(
            [rng.uniform(-4, 4, 3), rng.uniform(-0.3, 0.3, 2), rng.uniform(-4, 4, 1)]
        )
        for yaw_only in (True, False):
            np.testing.assert_array_equal(
                v.to_orad(pose, yaw_only=yaw_only), _to_orad_reference(v, pose, yaw_only)
            )


def test_to_orad_of_a_window_larger_than_orads_sees_only_the_voxels_near_it():
    """A window 2.4x the ORAD grid's size, poses anywhere in it (tilted too) and off it:
    the voxels searched are those of the box around the ORAD grid, and the rows are the
    whole-array reference's, voxels just outside that box included."""
    rng = np.random.default_rng(8)
    v = VoxelGrid3D(0.5, (240, 240, 16), z_below=3.0)
    for _ in range(4):
        pts = rng.uniform([-60, -60, -2.9], [60, 60, 4.9], (40000, 3))
        v.insert_scan(pts, rng.uniform(-1, 1, 3), labels=rng.integers(0, 8, 40000))
    yaws = [0.0, np.pi / 2, -np.pi, 0.3, 2.0, -2.5] + list(rng.uniform(-4, 4, 6))
    for k, yaw in enumerate(yaws):
        tilt = rng.uniform(-0.4, 0.4, 2) if k % 2 else np.zeros(2)  # axis-aligned edges too
        pose = np.concatenate([rng.uniform(-40, 40, 2), rng.uniform(-2, 2, 1), tilt, [yaw]])
        for yaw_only in (True, False):
            got = v.to_orad(pose, yaw_only=yaw_only)
            np.testing.assert_array_equal(got, _to_orad_reference(v, pose, yaw_only))
    assert len(got) and v.to_orad(np.array([1e30, -1e30, 0.0, 0.3])).shape == (0, 4)
