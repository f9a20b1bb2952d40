"""Per-cell semantic label counts, ORAD-3D export and bird's-eye images.

Counts are ``uint8`` per cell and class (bounded memory: ``cells x classes`` bytes). When
a count would pass 255, every count of that cell is halved first, so ratios (and thus
the majority) are kept.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from offroad.mapping.arrays import read_only_view
from offroad.mapping.label_counts import add_label
from offroad.mapping.layer import LayerOutputs, ScanContext, register_layer

#: Bird's-eye colours, RGB uint8.
BEV_DRIVABLE = (30, 200, 80)
BEV_NON_DRIVABLE = (140, 140, 140)
BEV_UNKNOWN = (0, 0, 0)

#: ORAD-3D voxel layout defaults (robot-centric FLU, metres).
ORAD_RESOLUTION = 0.5
ORAD_SHAPE = (100, 100, 16)
ORAD_LATERAL_HALF = 25.0
ORAD_FORWARD_MIN = 0.0
ORAD_Z_MIN = -3.0


@njit(cache=True, nogil=True)
def accumulate_labels(counts, flat_index, labels):
    """Add one return per row to ``counts[flat_index[i], labels[i]]`` (rows with index < 0
    are skipped), halving a cell's counts before one would overflow."""
    for i in range(flat_index.shape[0]):
        k = flat_index[i]
        if k < 0:
            continue
        add_label(counts, k, labels[i])


@njit(cache=True, nogil=True)
def _insert_2d_kernel(points, labels, lower, resolution, nx, ny, counts, label, stamp, scan_id):
    """Count the labels; returns ``(changed cells, -1)``, or ``(empty, row)`` for the first
    row whose label is outside ``[0, num_labels)`` (then nothing is counted)."""
    n = points.shape[0]
    nc = counts.shape[1]
    for i in range(n):
        if labels[i] < 0 or labels[i] >= nc:
            return np.empty(0, np.int64), i
    cells = np.empty(n, np.int64)
    n_cells = 0
    inv = 1.0 / resolution
    for i in range(n):
        gx = np.floor((points[i, 0] - lower[0]) * inv)
        gy = np.floor((points[i, 1] - lower[1]) * inv)
        if not (gx >= 0 and gx < nx and gy >= 0 and gy < ny):
            continue
        k = int(gx) * ny + int(gy)
        add_label(counts, k, labels[i])
        if stamp[k] != scan_id:
            stamp[k] = scan_id
            cells[n_cells] = k
            n_cells += 1
    n_changed = 0
    for t in range(n_cells):
        k = cells[t]
        best = 0
        for c in range(1, nc):
            if counts[k, c] > counts[k, best]:
                best = c
        if best != label[k]:
            label[k] = best
            cells[n_changed] = k
            n_changed += 1
    return cells[:n_changed].copy(), -1


def majority_label(counts: np.ndarray) -> np.ndarray:
    """Majority label per cell from ``[..., C]`` counts; -1 where a cell has no counts.
    Ties go to the lowest label id."""
    lab = np.argmax(counts, axis=-1).astype(np.int16)
    lab[counts.max(axis=-1) == 0] = -1
    return lab


def world_to_flu(points_world: np.ndarray, robot_pose: np.ndarray, yaw_only: bool = True):
    """Transform ``[N, 3]`` world points into the robot FLU frame.

    Args:
        points_world: ``[N, 3]`` metres, world ENU frame.
        robot_pose: ``(x, y, z, yaw)`` or ``(x, y, z, roll, pitch, yaw)``, metres/radians,
            world frame.
        yaw_only: Ignore roll and pitch (gravity-aligned FLU), the default.

    Returns:
        ``[N, 3]`` points in FLU, metres.
    """
    pose, rot = flu_rotation(robot_pose, yaw_only)
    return (np.asarray(points_world, dtype=float) - pose[:3]) @ rot


def flu_rotation(robot_pose: np.ndarray, yaw_only: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``(pose, R)``: the pose as a float64 vector and the rotation ``R`` (FLU -> world)
    of :func:`world_to_flu`, which maps ``p_flu = (p_world - pose[:3]) @ R``."""
    pose = np.asarray(robot_pose, dtype=float).ravel()
    if pose.size == 4:
        roll, pitch, yaw = 0.0, 0.0, pose[3]
    elif pose.size == 6:
        roll, pitch, yaw = pose[3], pose[4], pose[5]
    else:
        raise ValueError(f"robot_pose must have 4 or 6 entries, got {pose.size}")
    if not np.all(np.isfinite(pose)):
        raise ValueError(f"robot_pose must be finite, got {pose.tolist()}")
    if yaw_only:
        roll = pitch = 0.0
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    # R = Rz(yaw) Ry(pitch) Rx(roll): FLU -> world
    rot = np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
    return pose, rot


def flu_to_orad_index(
    points_flu: np.ndarray,
    resolution: float = ORAD_RESOLUTION,
    shape: tuple[int, int, int] = ORAD_SHAPE,
    lateral_half: float = ORAD_LATERAL_HALF,
    forward_min: float = ORAD_FORWARD_MIN,
    z_min: float = ORAD_Z_MIN,
) -> tuple[np.ndarray, np.ndarray]:
    """ORAD-3D voxel indices of FLU points.

    ``ix = floor((-y + lateral_half) / res)`` (lateral, increasing to the robot's right),
    ``iy = floor((x - forward_min) / res)`` (forward), ``iz = floor((z - z_min) / res)``.

    Returns:
        ``(index [N, 3] int64, in_bounds [N] bool)``.
    """
    p = np.asarray(points_flu, dtype=float)
    scaled = np.stack(
        [(-p[:, 1] + lateral_half), (p[:, 0] - forward_min), (p[:, 2] - z_min)], axis=1
    ) / float(resolution)
    with np.errstate(invalid="ignore"):
        ok = np.all(np.isfinite(scaled), axis=1)
        idx = np.floor(np.where(np.isfinite(scaled), scaled, -1.0)).astype(np.int64)
    ok &= np.all((idx >= 0) & (idx < np.asarray(shape)), axis=1)
    return idx, ok


def orad_to_volume(voxels: np.ndarray, shape: tuple[int, int, int] = ORAD_SHAPE) -> np.ndarray:
    """Dense ``int16`` label volume (-1 = empty) from ORAD ``[N, 4]`` voxels."""
    vol = np.full(shape, -1, dtype=np.int16)
    v = np.asarray(voxels)
    if v.size:
        vol[v[:, 0], v[:, 1], v[:, 2]] = v[:, 3]
    return vol


def bev_from_volume(label_volume: np.ndarray, traversable: np.ndarray) -> np.ndarray:
    """Bird's-eye image from a ``[nx, ny, nz]`` label volume (-1 = not occupied).

    A column with any occupied non-traversable voxel is grey (non-drivable), a column whose
    occupied voxels are all traversable is green (drivable), a column with none is black
    (unknown).

    Returns:
        ``[nx, ny, 3]`` uint8 RGB image, indexed like the volume's first two axes.
    """
    lut = np.asarray(traversable, dtype=bool)
    vol = np.asarray(label_volume)
    occ = vol >= 0
    safe = np.clip(vol, 0, lut.size - 1)
    blocked = (occ & ~lut[safe]).any(axis=2)
    seen = occ.any(axis=2)
    img = np.zeros(vol.shape[:2] + (3,), dtype=np.uint8)
    img[seen & ~blocked] = BEV_DRIVABLE
    img[blocked] = BEV_NON_DRIVABLE
    return img


@register_layer("semantics2d")
class SemanticGrid2D:
    """Per-cell label counts on a 2D grid, with the majority label kept up to date.

    As a Mapper layer (built with the traversability layer, which reads it) it counts
    the labels of the scan's labelled returns that are not overhead
    (:attr:`offroad.mapping.layer.ScanReturns.semantic_points`).

    Args:
        grid: 2D grid geometry.
        num_labels: Number of label ids.
    """

    needs_returns = True
    needs_labels = True
    _OUTPUTS = {"label": "label", "counts": "counts"}

    @classmethod
    def from_config(cls, section, cfg, grid2d):
        """The layer of a ``MapperConfig`` whose traversability is enabled, else None."""
        return cls(grid2d, cfg.num_labels) if cfg.traversability.enabled else None

    def integrate(self, ctx: ScanContext) -> np.ndarray:
        """Count the labels of the scan's semantic returns; returns the cells whose
        majority label changed."""
        returns = ctx.returns
        return self.insert(returns.semantic_points, returns.semantic_labels)

    def outputs(self) -> LayerOutputs:
        """``label``, ``counts`` (see the properties)."""
        return LayerOutputs(self, self._OUTPUTS)

    def __init__(self, grid, num_labels: int):
        if grid.ndim != 2:
            raise ValueError(f"grid must be 2D, got shape {grid.shape}")
        if not 1 <= num_labels <= 256:
            raise ValueError(f"num_labels must be in [1, 256], got {num_labels!r}")
        self.grid = grid
        self.num_labels = int(num_labels)
        self._counts = np.zeros((grid.size, self.num_labels), dtype=np.uint8)
        self._label = np.full(grid.size, -1, dtype=np.int16)
        self._stamp = np.zeros(grid.size, dtype=np.uint32)
        self._scan_id = 0

    def insert(self, points_world: np.ndarray, labels: np.ndarray) -> np.ndarray:
        """Count the labels of returns ``[N, 3]`` (metres, world); returns the flat indices
        of the cells whose majority label changed."""
        pts = np.ascontiguousarray(points_world, dtype=np.float64)
        lab = np.ascontiguousarray(labels, dtype=np.int64)
        if pts.ndim != 2 or pts.shape[1] != 3 or lab.shape != (pts.shape[0],):
            raise ValueError(
                f"points_world [N, 3] and labels [N] required, got {pts.shape}, {lab.shape}"
            )
        self._scan_id += 1
        changed, bad = _insert_2d_kernel(
            pts,
            lab,
            self.grid.lower,
            self.grid.resolution,
            self.grid.shape[0],
            self.grid.shape[1],
            self._counts,
            self._label,
            self._stamp,
            np.uint32(self._scan_id),
        )
        if bad >= 0:
            raise ValueError(
                f"labels must lie in [0, {self.num_labels}), got {int(lab[bad])} at row {bad}"
            )
        return changed

    @property
    def label(self) -> np.ndarray:
        """int16 majority label per cell, -1 where none (read-only view)."""
        return read_only_view(self._label, self.grid.shape)

    @property
    def counts(self) -> np.ndarray:
        """``[nx, ny, num_labels]`` uint8 counts (read-only view)."""
        return read_only_view(self._counts, self.grid.shape + (self.num_labels,))

    def reset(self) -> None:
        """Forget everything."""
        self._counts[:] = 0
        self._label[:] = -1

    @property
    def nbytes(self) -> int:
        return int(self._counts.nbytes + self._label.nbytes)
