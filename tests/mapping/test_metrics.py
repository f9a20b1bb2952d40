"""Map fidelity metrics on hand-made volumes with exact expectations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offroad.mapping.metrics import column_footprint, lattice_pose, voxel_fidelity


def volumes():
    truth = np.full((4, 3, 5), -1, dtype=np.int16)
    truth[:, :, 1] = 1  # a terrain layer
    truth[2, 1, 2:4] = 2  # a rock column on it
    pred = np.zeros(truth.shape, dtype=bool)
    return truth, pred


def test_perfect_map_scores_one():
    truth, _ = volumes()
    f = voxel_fidelity(truth >= 0, truth, np.ones((4, 3), bool))
    assert (f.iou, f.precision, f.recall, f.f1_pm1) == (1.0, 1.0, 1.0, 1.0)
    assert f.class_recall == {1: 1.0, 2: 1.0} and f.class_voxels == {1: 12, 2: 2}
    assert f.truth == f.predicted == 14 and f.columns == 12


def test_counts_and_the_one_voxel_tolerance():
    truth, pred = volumes()
    pred[:, :, 2] = True  # terrain one voxel too high everywhere
    pred[2, 1, 3] = True  # the rock's top voxel
    f = voxel_fidelity(pred, truth, np.ones((4, 3), bool))
    # TP: the rock's two voxels (its lower one lies in the raised layer); 13 predicted,
    # 14 true, union 25
    assert f.predicted == 13 and f.truth == 14
    assert f.iou == pytest.approx(2 / 25) and f.precision == pytest.approx(2 / 13)
    assert f.recall == pytest.approx(2 / 14)
    assert f.class_recall == {1: 0.0, 2: 1.0}
    # within one voxel vertically every voxel is matched, both ways
    assert f.precision_pm1 == 1.0 and f.recall_pm1 == 1.0 and f.f1_pm1 == 1.0


def test_only_the_footprint_is_scored():
    truth, pred = volumes()
    pred[0, 0, 1] = True
    fp = np.zeros((4, 3), bool)
    fp[0, 0] = True
    f = voxel_fidelity(pred, truth, fp)
    assert (f.iou, f.truth, f.predicted, f.columns) == (1.0, 1, 1, 1)
    empty = voxel_fidelity(pred, truth, np.zeros((4, 3), bool))
    assert math.isnan(empty.iou) and empty.truth == 0


def test_shape_mismatch_is_an_error():
    truth, pred = volumes()
    with pytest.raises(ValueError, match="footprint"):
        voxel_fidelity(pred, truth, np.ones((3, 3), bool))


def test_lattice_pose_snaps_down_with_yaw_zero():
    assert lattice_pose([1.26, -0.01, 2.5], 0.5) == (1.0, -0.5, 2.5, 0.0)
    with pytest.raises(ValueError, match="position_world"):
        lattice_pose([0.0, np.nan, 0.0], 0.5)
    with pytest.raises(ValueError, match="resolution"):
        lattice_pose([0.0, 0.0, 0.0], 0.0)


def test_footprint_ignores_rows_outside():
    fp = column_footprint(np.array([[0, 1, 3], [3, 2, 0], [-1, 0, 0], [4, 0, 0]]), (4, 3, 5))
    assert fp.sum() == 2 and fp[0, 1] and fp[3, 2]
