"""Read a dataset that ``offroad dataset`` generated: numpy frames, or a PyTorch ``Dataset``.

:class:`OccupancyDataset` needs only numpy; :func:`torch_dataset` wraps it in a
``torch.utils.data.Dataset`` and imports torch only when called (the ``rl`` extra).
Files are checked as they are read (sizes, dtypes, shapes, voxel indices inside the
ORAD grid; ``.npz`` files without pickles); a bad file raises ``ValueError`` naming the
file and the problem.

A sample (a dict):

| key | shape, type | content |
|---|---|---|
| ``points`` | ``[M, 4]`` float32 | x, y, z (m, sensor FLU), intensity |
| ``semantic`` | ``[M]`` uint32 | class id, in the dataset's ``label_space`` |
| ``instance`` | ``[M]`` uint32 | object instance (0: terrain) |
| ``ring``, ``column`` | ``[M]`` uint16 | beam channel and column |
| ``time`` | ``[M]`` float32 | column time in the sweep, s |
| ``points_undistorted`` | ``[M, 3]`` float32 | deskewed points (motion distortion only) |
| ``pose`` | ``[4, 4]`` float64 | world from sensor |
| ``gt_voxels``, ``gt_visible_voxels``, ``map_voxels`` | ``[N, 4]`` int64 | ORAD rows |
| ``gt_bev_label``, ``map_bev_*`` | ``[100, 100]`` | bird's-eye layers |
| ``sequence``, ``frame`` | str, int | where the sample comes from |

Voxel rows are ``(ix, iy, iz, label)``, the label in the dataset's ``label_space``.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from offroad.envs.dataset_config import SPLITS
from offroad.envs.dataset_io import MAP_ARRAYS, frame_name
from offroad.envs.label_map import lookup
from offroad.mapping.semantic import ORAD_SHAPE

#: Largest file read, bytes (a 131,072-beam frame is 2 MB).
MAX_FILE_BYTES = 512 * 1024 * 1024
_VOXEL_ARRAYS = ("gt_voxels", "gt_visible_voxels", "map_voxels")
_BEV_DTYPES = {
    "gt_bev_label": np.uint8,
    "map_bev_occupancy": np.uint8,
    "map_bev_cost": np.uint8,
    "map_bev_elevation": np.float32,
}


def _read(path: Path) -> bytes:
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise ValueError(f"{path}: cannot read ({exc.strerror})") from None
    if not path.is_file():
        raise ValueError(f"{path}: not a regular file")
    if size > MAX_FILE_BYTES:
        raise ValueError(f"{path}: {size} bytes, more than the {MAX_FILE_BYTES} read")
    return path.read_bytes()


def _npz(path: Path) -> dict[str, np.ndarray]:
    _read(path)  # the size and kind checks
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: np.ascontiguousarray(z[k]) for k in z.files}  # C order, as any file
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: not a readable .npz ({exc})") from None


def _json(path: Path):
    try:
        return json.loads(_read(path))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not JSON ({exc})") from None


class OccupancyDataset:
    """The frames of a generated dataset folder, in sequence and frame order.

    Args:
        root: The dataset folder.
        split: ``train``, ``val``, ``test`` or None (every sequence).
        label_space: ``project`` (the generator's ids), ``semantickitti`` or
            ``orad_drivable`` (:mod:`offroad.envs.label_map`) for point and voxel labels.
        maps: Also read ``maps/`` (voxels and bird's-eye layers).
    """

    def __init__(
        self,
        root: str | Path,
        split: str | None = None,
        label_space: str = "project",
        maps: bool = True,
    ) -> None:
        self.root = Path(root)
        if split is not None and split not in SPLITS:
            raise ValueError(f"split {split!r} is not one of {list(SPLITS)}")
        self._lut = lookup(label_space)
        self.label_space = label_space
        self.maps = bool(maps)
        splits = _json(self.root / "splits.json")
        if not isinstance(splits, dict) or not all(
            isinstance(v, list) and all(isinstance(s, str) for s in v) for v in splits.values()
        ):
            raise ValueError(f"{self.root / 'splits.json'}: expected {{split: [sequence, ...]}}")
        names = sorted({s for k, v in splits.items() if split in (None, k) for s in v})
        self.index: list[tuple[str, int]] = []
        for name in names:
            if not (name.isdigit() and len(name) == 6):
                raise ValueError(f"{self.root / 'splits.json'}: bad sequence name {name!r}")
            meta = _json(self.root / "sequences" / name / "sequence.json")
            frames = meta.get("frames") if isinstance(meta, dict) else None
            if not (isinstance(frames, int) and 0 <= frames <= 10_000_000):
                raise ValueError(f"{self.root / 'sequences' / name}: bad frame count {frames!r}")
            self.index.extend((name, k) for k in range(frames))
        self._poses: dict[str, np.ndarray] = {}

    def __len__(self) -> int:
        return len(self.index)

    def _pose(self, name: str, k: int) -> np.ndarray:
        if name not in self._poses:
            path = self.root / "sequences" / name / "poses.txt"
            try:
                rows = np.loadtxt(path, ndmin=2, dtype=np.float64)
            except (OSError, ValueError) as exc:
                raise ValueError(f"{path}: not a KITTI pose file ({exc})") from None
            if rows.shape[1] != 12 or not np.all(np.isfinite(rows)):
                raise ValueError(f"{path}: expected rows of 12 finite numbers")
            self._poses[name] = rows
        rows = self._poses[name]
        if k >= len(rows):
            raise ValueError(f"{self.root / 'sequences' / name / 'poses.txt'}: no pose {k}")
        pose = np.eye(4)
        pose[:3, :] = rows[k].reshape(3, 4)
        return pose

    def __getitem__(self, i: int) -> dict:
        if not -len(self) <= i < len(self):
            raise IndexError(f"sample {i} of {len(self)}")
        name, k = self.index[i]
        seq = self.root / "sequences" / name
        f = frame_name(k)
        raw = _read(seq / "velodyne" / f"{f}.bin")
        if len(raw) % 16:
            raise ValueError(f"{seq / 'velodyne' / f}.bin: {len(raw)} bytes, not [M, 4] float32")
        points = np.frombuffer(raw, "<f4").reshape(-1, 4).astype(np.float32)
        m = len(points)
        labels = np.frombuffer(_read(seq / "labels" / f"{f}.label"), "<u4")
        if len(labels) != m:
            raise ValueError(f"{seq / 'labels' / f}.label: {len(labels)} labels for {m} points")
        semantic = labels & 0xFFFF
        if m and semantic.max() >= len(self._lut):
            raise ValueError(f"{seq / 'labels' / f}.label: unknown class {int(semantic.max())}")
        extra = _npz(seq / "points" / f"{f}.npz")
        sample = {
            "points": points,
            "semantic": self._lut[semantic],
            "instance": (labels >> 16).astype(np.uint32),
            "pose": self._pose(name, k),
            "sequence": name,
            "frame": k,
        }
        for key, dtype in (("ring", np.uint16), ("column", np.uint16), ("time", np.float32)):
            a = extra.get(key)
            if a is None or a.shape != (m,) or a.dtype != dtype:
                raise ValueError(f"{seq / 'points' / f}.npz: {key} must be [{m}] {np.dtype(dtype)}")
            sample[key] = a
        undistorted = extra.get("xyz_undistorted")
        if undistorted is not None:
            if undistorted.shape != (m, 3) or undistorted.dtype != np.float32:
                raise ValueError(
                    f"{seq / 'points' / f}.npz: xyz_undistorted must be [{m}, 3] float32"
                )
            sample["points_undistorted"] = undistorted
        if self.maps:
            sample.update(self._maps(seq / "maps" / f"{f}.npz"))
        return sample

    def _maps(self, path: Path) -> dict:
        data = _npz(path)
        out = {}
        for key in MAP_ARRAYS:
            if key not in data:
                continue
            a = data[key]
            if key in _VOXEL_ARRAYS:
                if a.ndim != 2 or a.shape[1] != 4 or a.dtype != np.uint8:
                    raise ValueError(f"{path}: {key} must be [N, 4] uint8, got {a.shape} {a.dtype}")
                v = a.astype(np.int64)
                if len(v) and (
                    np.any(v[:, :3].max(axis=0) >= ORAD_SHAPE) or v[:, 3].max() >= len(self._lut)
                ):
                    raise ValueError(
                        f"{path}: {key} has a voxel outside {ORAD_SHAPE} or a bad label"
                    )
                v[:, 3] = self._lut[v[:, 3]]
                out[key] = v
            else:
                if a.shape != ORAD_SHAPE[:2] or a.dtype != _BEV_DTYPES[key]:
                    raise ValueError(f"{path}: {key} must be {ORAD_SHAPE[:2]} {_BEV_DTYPES[key]}")
                out[key] = self._lut[a] if key == "gt_bev_label" else a
        return out


def torch_dataset(root: str | Path, split: str | None = None, **kwargs):
    """A ``torch.utils.data.Dataset`` over :class:`OccupancyDataset` (same arguments):
    arrays become tensors (unsigned point labels as int64), strings and ints stay.
    Samples differ in point and voxel counts: batch them with your own ``collate_fn``."""
    import torch
    from torch.utils.data import Dataset

    frames = OccupancyDataset(root, split, **kwargs)

    class _Frames(Dataset):
        def __len__(self) -> int:
            return len(frames)

        def __getitem__(self, i: int) -> dict:
            out = {}
            for k, v in frames[i].items():
                if isinstance(v, np.ndarray):
                    if v.dtype in (np.uint32, np.uint16):
                        v = v.astype(np.int64)
                    out[k] = torch.from_numpy(np.ascontiguousarray(v))
                else:
                    out[k] = v
            return out

    return _Frames()
