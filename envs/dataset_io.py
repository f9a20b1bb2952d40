"""The dataset's files: one sequence folder per drive, SemanticKITTI-style.

::

    DIR/
      README.md                 the dataset card
      dataset.yaml              the generator's configuration
      label_map.json            project ids <-> SemanticKITTI ids, ORAD drivable
      splits.json               {"train": ["000000", ...], "val": [...], "test": [...]}
      results.jsonl             one line per finished sequence (the runner's store)
      sequences/SSSSSS/
        sequence.json           seed, split, driver, sensor, worlds, counts
        poses.txt               per frame, world from sensor: 12 floats, a 3x4 row-major
        frames.csv              per frame: time, world, base and ORAD poses, points
        velodyne/NNNNNN.bin     float32 [M, 4] x, y, z (m, sensor FLU), intensity (0..1)
        labels/NNNNNN.label     uint32 [M]: semantic id (low 16 bits), instance (high 16)
        points/NNNNNN.npz       ring, column (uint16), time (float32, s): per point;
                                xyz_undistorted (float32 [M, 3]) with motion distortion
        maps/NNNNNN.npz         ORAD voxels and BEV layers (see offroad.envs.dataset_frame)
        bev/NNNNNN.png          ground truth's top label per ORAD column, coloured (indexed)

A sequence is written into ``sequences/.SSSSSS.partial/``, its files flushed to disk,
and renamed to its final name in one step when complete: a crash never leaves a frame,
or a sequence, under a final name half-written. A later run removes leftovers.
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np

from offroad.envs.dataset_frame import Frame
from offroad.mapping.atomic import atomic_write_bytes
from offroad.mapping.sweep import quat_to_matrix

PARTIAL_SUFFIX = ".partial"
#: Per-frame files: (folder, suffix).
FRAME_FILES = (
    ("velodyne", ".bin"),
    ("labels", ".label"),
    ("points", ".npz"),
    ("maps", ".npz"),
)
MAP_ARRAYS = (
    "gt_voxels",
    "gt_visible_voxels",
    "gt_bev_label",
    "map_voxels",
    "map_bev_occupancy",
    "map_bev_cost",
    "map_bev_elevation",
)
#: The ``[N, 4]`` voxel rows are stored column-major (``numpy.load`` gives the same
#: array): sorted rows make each index column long runs, which deflate about 4x smaller
#: and 4x faster than the interleaved rows.
COLUMN_MAJOR = ("gt_voxels", "gt_visible_voxels", "map_voxels")
FRAME_COLUMNS = (
    "frame",
    "time_s",
    "world",
    "base_x",
    "base_y",
    "base_z",
    "base_qw",
    "base_qx",
    "base_qy",
    "base_qz",
    "orad_x",
    "orad_y",
    "orad_z",
    "orad_yaw",
    "points",
)


def sequence_name(index: int) -> str:
    return f"{index:06d}"


def frame_name(index: int) -> str:
    return f"{index:06d}"


#: zlib level of the ``.npz`` files: 1 compresses points' side arrays about 6x and the
#: maps about 2.6x at a third of the time of numpy's default (6), which saves 3 % more.
NPZ_LEVEL = 1


def _npz(**arrays) -> bytes:
    """An ``.npz`` (``numpy.load`` reads it) of ``arrays``, deflated at :data:`NPZ_LEVEL`."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=NPZ_LEVEL) as z:
        for name, a in arrays.items():
            with z.open(f"{name}.npy", "w") as f:
                np.lib.format.write_array(f, np.asanyarray(a), allow_pickle=False)
    return buf.getvalue()


def pose_matrix_row(position: np.ndarray, quat_wxyz: np.ndarray) -> list[float]:
    """KITTI pose line: the 3x4 ``[R | t]`` (world from frame) row-major, 12 floats."""
    r = quat_to_matrix(quat_wxyz)
    return np.column_stack([r, np.asarray(position, float)]).ravel().tolist()


class SequenceWriter:
    """Write one sequence's frames into its partial folder, then publish it.

    Args:
        root: The dataset folder.
        index: Sequence index.
        bev_png: Write the ``bev/`` PNGs.
    """

    def __init__(self, root: str | Path, index: int, bev_png: bool = True) -> None:
        self.root = Path(root)
        self.final = self.root / "sequences" / sequence_name(index)
        self.partial = self.root / "sequences" / f".{sequence_name(index)}{PARTIAL_SUFFIX}"
        if self.partial.exists():
            shutil.rmtree(self.partial)
        self.partial.mkdir(parents=True)
        folders = [f for f, _ in FRAME_FILES] + (["bev"] if bev_png else [])
        for sub in folders:
            (self.partial / sub).mkdir()
        self.bev_png = bev_png
        self.poses: list[list[float]] = []
        self.rows: list[list] = []
        self.bytes = 0

    def _write(self, sub: str, name: str, data: bytes) -> None:
        with open(self.partial / sub / name, "wb") as f:
            f.write(data)
        self.bytes += len(data)

    def add(self, frame: Frame, time_s: float, world: int) -> None:
        """Write frame number ``len(self.rows)``."""
        n = frame_name(len(self.rows))
        self._write("velodyne", f"{n}.bin", np.ascontiguousarray(frame.points, "<f4").tobytes())
        self._write("labels", f"{n}.label", np.ascontiguousarray(frame.labels, "<u4").tobytes())
        self._write(
            "points",
            f"{n}.npz",
            _npz(
                ring=frame.ring,
                column=frame.column,
                time=frame.time,
                **(
                    {}
                    if frame.points_undistorted is None
                    else {"xyz_undistorted": frame.points_undistorted}
                ),
            ),
        )
        arrays = {
            k: np.asfortranarray(a) if k in COLUMN_MAJOR else a
            for k in MAP_ARRAYS
            if (a := getattr(frame, k)) is not None
        }
        self._write("maps", f"{n}.npz", _npz(**arrays))
        if self.bev_png:
            self._write("bev", f"{n}.png", bev_png_bytes(frame.gt_bev_label))
        self.poses.append(pose_matrix_row(*frame.sensor_pose))
        pos, quat = frame.base_pose
        self.rows.append(
            [len(self.rows), round(time_s, 6), world, *map(float, pos), *map(float, quat)]
            + [float(v) for v in frame.orad_pose]
            + [len(frame.points)]
        )

    def publish(self, meta: dict) -> Path:
        """Write the sequence's own files, flush everything to disk and rename the
        folder to its final name (replacing an older copy); returns it."""
        self._write(
            "",
            "poses.txt",
            "".join(" ".join(f"{v:.9e}" for v in p) + "\n" for p in self.poses).encode(),
        )
        text = io.StringIO()
        w = csv.writer(text, lineterminator="\n")
        w.writerow(FRAME_COLUMNS)
        w.writerows(self.rows)
        self._write("", "frames.csv", text.getvalue().encode())
        meta = {**meta, "frames": len(self.rows), "bytes": self.bytes}
        self._write(
            "", "sequence.json", (json.dumps(meta, indent=1, sort_keys=True) + "\n").encode()
        )
        _fsync_tree(self.partial)
        if self.final.exists():
            old = self.final.with_name(self.final.name + ".old")
            if old.exists():
                shutil.rmtree(old)
            os.replace(self.final, old)
            os.replace(self.partial, self.final)
            shutil.rmtree(old)
        else:
            os.replace(self.partial, self.final)
        _fsync(self.final.parent)
        return self.final

    def abandon(self) -> None:
        shutil.rmtree(self.partial, ignore_errors=True)


def _fsync(path: str | Path) -> None:
    """Flush a file or a folder to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


#: Threads that flush a sequence's files to disk at once (waiting on the disk, not on
#: a core).
FSYNC_THREADS = 8


def _fsync_tree(root: Path) -> None:
    """Flush every file under ``root`` to disk (on :data:`FSYNC_THREADS` threads), then
    every folder."""
    from concurrent.futures import ThreadPoolExecutor

    folders, files = [], []
    for folder, _, names in os.walk(root):
        folders.append(folder)
        files.extend(os.path.join(folder, name) for name in names)
    with ThreadPoolExecutor(FSYNC_THREADS, thread_name_prefix="dataset-fsync") as pool:
        list(pool.map(_fsync, files))
    for folder in folders:
        _fsync(folder)


def remove_partials(root: str | Path) -> int:
    """Remove leftover partial sequence folders under ``root/sequences``; how many."""
    seq = Path(root) / "sequences"
    if not seq.is_dir():
        return 0
    removed = 0
    for p in seq.iterdir():
        if p.name.startswith(".") and p.name.endswith(PARTIAL_SUFFIX) and p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
            removed += 1
    return removed


def bev_png_bytes(labels: np.ndarray, scale: int = 2) -> bytes:
    """PNG of a ``[nx, ny]`` ORAD label raster, coloured by class: forward up, the
    robot's right to the right (ORAD x index grows to the right), ``scale`` pixels per
    column.

    The PNG is indexed, its palette the class colours (:func:`~offroad.sim.semantics.
    color_lut`): readers show, and ``imageio`` reads, the RGB image, and a pixel's
    index is its class id.
    """
    from PIL import Image

    from offroad.sim.semantics import color_lut

    lut = color_lut()
    labels = np.asarray(labels)
    if labels.size and int(labels.max()) >= len(lut):
        raise ValueError(f"labels: class id {int(labels.max())} has no colour")
    index = np.ascontiguousarray(labels.T[::-1], dtype=np.uint8)  # rows: forward, far first
    if scale > 1:
        index = index.repeat(scale, axis=0).repeat(scale, axis=1)
    image = Image.frombytes("P", (index.shape[1], index.shape[0]), index.tobytes())
    image.putpalette(np.ascontiguousarray(lut, dtype=np.uint8).ravel().tolist())
    buf = io.BytesIO()
    image.save(buf, format="PNG", optimize=False, compress_level=3)
    return buf.getvalue()


def write_json(path: Path, data) -> None:
    atomic_write_bytes(path, (json.dumps(data, indent=1, sort_keys=True) + "\n").encode())
