"""Map fidelity: how well a map built from scans matches the world's ground truth.

Arrays in, numbers out, on any map and any ground truth: nothing here knows the
simulator, so the same functions score maps built from real robot logs against a
surveyed reference.

2D fidelity (:func:`grid_fidelity`)
-----------------------------------
On the cells the map has observed (``known``), against the ground truth on the same
grid: **occupancy agreement** (both above or both at or below 0.5), **lethal precision
and recall** against the ground truth's own lethal mask (slope and step cells are lethal
there too), **elevation RMSE** on the cells with an elevation on both sides, and the
**coverage** of known cells among the cells near the driven path (``near``).

3D voxel fidelity (:func:`voxel_fidelity`)
------------------------------------------
* **Lattice.** Map and ground truth are scored on the map's own lattice: voxel
  boundaries at multiples of the resolution. The robot-centric ORAD-3D grid is placed at
  the pose snapped to the lattice, yaw 0 (:func:`lattice_pose`), so each ORAD voxel is
  one map voxel.
* **Ground truth.** Every lattice voxel that the terrain surface passes through, plus
  every voxel an object fills (``GroundTruth.orad_voxels`` in the simulator).
* **Where.** In the *footprint*: the columns (x-y cells) that hold at least one LiDAR
  return over the drive, over the grid's full height. The footprint depends on the
  returns only, not on how a map clears, so a map cannot score higher by clearing less.
* **Scores**, over the footprint's voxels, with ``P`` the map's occupied voxels and ``T``
  the true ones: IoU ``|P & T| / |P | T|``, precision ``|P & T| / |P|``, recall
  ``|P & T| / |T|``, and per class (the ground truth's label) the recall of that class's
  voxels. **+-1-voxel F1**: a voxel counts as matched when the other map has one in the
  same column within one voxel up or down; precision and recall of matched voxels give
  the F1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class GridFidelity:
    """Scores of a 2D map against the ground truth (see the module docstring).

    Attributes:
        occupancy_agreement: Fraction of known cells whose occupancy agrees.
        lethal_precision, lethal_recall: Of the map's lethal cells, on known cells.
        elevation_rmse: Metres, on cells with an elevation on both sides.
        coverage: Fraction of the ``near`` cells that are known.
        known_cells: Cells the map has observed.
    """

    occupancy_agreement: float
    lethal_precision: float
    lethal_recall: float
    elevation_rmse: float
    coverage: float
    known_cells: int


def grid_fidelity(
    occupancy: np.ndarray,
    lethal: np.ndarray,
    elevation: np.ndarray,
    elevation_valid: np.ndarray,
    known: np.ndarray,
    truth_occupancy: np.ndarray,
    truth_lethal: np.ndarray,
    truth_elevation: np.ndarray,
    truth_elevation_valid: np.ndarray,
    near: np.ndarray,
) -> GridFidelity:
    """Score a 2D map against the ground truth on one grid.

    Args:
        occupancy, truth_occupancy: ``[nx, ny]`` occupancy probability.
        lethal, truth_lethal: ``[nx, ny]`` bool lethal masks.
        elevation, truth_elevation: ``[nx, ny]`` heights, metres.
        elevation_valid, truth_elevation_valid: ``[nx, ny]`` bool, where each height is
            defined.
        known: ``[nx, ny]`` bool, the map's observed cells.
        near: ``[nx, ny]`` bool, the cells whose coverage is scored (for example within
            a radius of the driven path).

    Returns:
        The scores (NaN where a denominator is zero).

    Raises:
        ValueError: if the shapes disagree.
    """
    arrays = {
        "occupancy": occupancy,
        "lethal": lethal,
        "elevation": elevation,
        "elevation_valid": elevation_valid,
        "known": known,
        "truth_occupancy": truth_occupancy,
        "truth_lethal": truth_lethal,
        "truth_elevation": truth_elevation,
        "truth_elevation_valid": truth_elevation_valid,
        "near": near,
    }
    shape = np.shape(occupancy)
    for name, a in arrays.items():
        if np.shape(a) != shape or len(shape) != 2:
            raise ValueError(f"{name} has shape {np.shape(a)}, expected {shape} (2D)")
    k = np.asarray(known, dtype=bool)
    occ = np.asarray(occupancy) > 0.5
    t_occ = np.asarray(truth_occupancy) > 0.5
    leth = np.asarray(lethal, dtype=bool) & k
    t_leth = np.asarray(truth_lethal, dtype=bool) & k
    both = np.asarray(elevation_valid, bool) & np.asarray(truth_elevation_valid, bool) & k
    diff = (np.asarray(elevation, float) - np.asarray(truth_elevation, float))[both]
    nr = np.asarray(near, dtype=bool)
    tp = int(np.count_nonzero(leth & t_leth))
    return GridFidelity(
        occupancy_agreement=_ratio(int(np.count_nonzero((occ == t_occ) & k)), int(k.sum())),
        lethal_precision=_ratio(tp, int(leth.sum())),
        lethal_recall=_ratio(tp, int(t_leth.sum())),
        elevation_rmse=float(np.sqrt(np.mean(diff**2))) if diff.size else float("nan"),
        coverage=_ratio(int(np.count_nonzero(k & nr)), int(nr.sum())),
        known_cells=int(k.sum()),
    )


def near_path(shape: tuple[int, int], path_index: np.ndarray, radius_cells: float) -> np.ndarray:
    """``[nx, ny]`` bool: cells within ``radius_cells`` of any cell of ``path_index``
    (``[K, 2]`` int, the driven path's cells)."""
    from scipy.ndimage import distance_transform_edt

    mask = np.ones(shape, dtype=bool)
    idx = np.asarray(path_index, dtype=np.int64).reshape(-1, 2)
    ok = (idx >= 0).all(axis=1) & (idx[:, 0] < shape[0]) & (idx[:, 1] < shape[1])
    mask[idx[ok, 0], idx[ok, 1]] = False
    if mask.all():
        return np.zeros(shape, dtype=bool)
    return distance_transform_edt(mask) <= radius_cells


def lattice_pose(position_world, resolution: float) -> tuple[float, float, float, float]:
    """``(x, y, z, 0.0)``: a position (metres, world frame) snapped down to multiples of
    ``resolution``, yaw 0: the ORAD grid placed there lies on the map's lattice."""
    p = np.asarray(position_world, dtype=float).ravel()[:3]
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"position_world must be a finite [3] vector, got {position_world!r}")
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be finite and > 0, got {resolution!r}")
    x, y, z = (float(v) for v in np.floor(p / resolution + 1e-9) * resolution)
    return x, y, z, 0.0


def column_footprint(index: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """``[nx, ny]`` bool: the columns holding at least one of the voxel indices
    ``index`` (``[N, >=2]`` int, rows outside the grid ignored)."""
    idx = np.asarray(index)
    fp = np.zeros(shape[:2], dtype=bool)
    if idx.size:
        ok = (idx[:, 0] >= 0) & (idx[:, 0] < shape[0]) & (idx[:, 1] >= 0) & (idx[:, 1] < shape[1])
        fp[idx[ok, 0], idx[ok, 1]] = True
    return fp


@dataclass(frozen=True)
class VoxelFidelity:
    """Scores of a 3D map against the ground truth (see the module docstring).

    Attributes:
        iou, precision, recall: Of the occupied voxels, in the footprint (NaN where the
            denominator is zero).
        f1_pm1, precision_pm1, recall_pm1: With a match allowed one voxel up or down.
        class_recall: Ground-truth label -> recall of that class's voxels.
        class_voxels: Ground-truth label -> number of its voxels in the footprint.
        predicted, truth: Occupied voxels of the map and of the ground truth in the
            footprint.
        columns: Columns in the footprint.
    """

    iou: float
    precision: float
    recall: float
    f1_pm1: float
    precision_pm1: float
    recall_pm1: float
    class_recall: dict[int, float] = field(default_factory=dict)
    class_voxels: dict[int, int] = field(default_factory=dict)
    predicted: int = 0
    truth: int = 0
    columns: int = 0


def _ratio(a: int, b: int) -> float:
    return float(a) / float(b) if b else float("nan")


def _within_one_vertically(occ: np.ndarray) -> np.ndarray:
    """Voxels with an occupied voxel in the same column at most one level away."""
    out = occ.copy()
    out[:, :, 1:] |= occ[:, :, :-1]
    out[:, :, :-1] |= occ[:, :, 1:]
    return out


def voxel_fidelity(
    predicted: np.ndarray, truth_labels: np.ndarray, footprint: np.ndarray
) -> VoxelFidelity:
    """Score a 3D occupancy map against the ground truth on one lattice.

    Args:
        predicted: ``[nx, ny, nz]`` bool, the map's occupied voxels.
        truth_labels: ``[nx, ny, nz]`` int, the true label per voxel, negative where
            empty (``offroad.mapping.semantic.orad_to_volume``'s convention).
        footprint: ``[nx, ny]`` bool, the columns scored (see the module docstring).

    Returns:
        The scores.

    Raises:
        ValueError: if the shapes disagree.
    """
    pred = np.asarray(predicted, dtype=bool)
    lab = np.asarray(truth_labels)
    fp = np.asarray(footprint, dtype=bool)
    if pred.ndim != 3 or lab.shape != pred.shape or fp.shape != pred.shape[:2]:
        raise ValueError(
            f"predicted {pred.shape}, truth_labels {lab.shape} and footprint {fp.shape} "
            "must be [nx, ny, nz], [nx, ny, nz] and [nx, ny]"
        )
    mask = np.broadcast_to(fp[:, :, None], pred.shape)
    truth = (lab >= 0) & mask
    pred = pred & mask
    tp = int(np.count_nonzero(pred & truth))
    n_pred = int(np.count_nonzero(pred))
    n_truth = int(np.count_nonzero(truth))
    union = n_pred + n_truth - tp
    p1 = _ratio(int(np.count_nonzero(pred & _within_one_vertically(truth))), n_pred)
    r1 = _ratio(int(np.count_nonzero(truth & _within_one_vertically(pred))), n_truth)
    f1 = 2.0 * p1 * r1 / (p1 + r1) if (p1 + r1) > 0 else float("nan")
    classes = np.unique(lab[truth])
    class_voxels = {int(c): int(np.count_nonzero(truth & (lab == c))) for c in classes}
    class_recall = {
        int(c): _ratio(int(np.count_nonzero(pred & truth & (lab == c))), class_voxels[int(c)])
        for c in classes
    }
    return VoxelFidelity(
        iou=_ratio(tp, union),
        precision=_ratio(tp, n_pred),
        recall=_ratio(tp, n_truth),
        f1_pm1=f1,
        precision_pm1=p1,
        recall_pm1=r1,
        class_recall=class_recall,
        class_voxels=class_voxels,
        predicted=n_pred,
        truth=n_truth,
        columns=int(np.count_nonzero(fp)),
    )
