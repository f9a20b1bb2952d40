"""npz save/load of maps with their GridSpec metadata (atomic writes, checked reads)."""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from offroad.mapping.atomic import atomic_write_bytes
from offroad.mapping.grid import GridSpec

FORMAT = "offroad-testbed-map"
VERSION = 1


def save_npz(path: str | os.PathLike, grid: GridSpec, layers: dict[str, np.ndarray]) -> None:
    """Save named layers of one grid to ``path`` (``.npz``), atomically.

    Args:
        path: Output file.
        grid: Geometry shared by the layers; every layer's leading axes must equal
            ``grid.shape``.
        layers: Name -> array (names must be identifiers, not ``"meta"``).
    """
    meta = {"format": FORMAT, "version": VERSION, "grid": grid.to_dict(), "layers": {}}
    arrays = {}
    for name, arr in layers.items():
        a = np.asarray(arr)
        if not name.isidentifier() or name == "meta":
            raise ValueError(f"layer name must be an identifier other than 'meta', got {name!r}")
        if a.shape[: grid.ndim] != tuple(grid.shape):
            raise ValueError(f"layer {name!r} has shape {a.shape}, grid shape is {grid.shape}")
        meta["layers"][name] = {"dtype": a.dtype.str, "shape": list(a.shape)}
        arrays[name] = a
    buf = io.BytesIO()
    np.savez_compressed(
        buf, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8), **arrays
    )
    atomic_write_bytes(path, buf.getvalue())


def load_npz(
    path: str | os.PathLike, expected_grid: GridSpec | None = None
) -> tuple[GridSpec, dict[str, np.ndarray]]:
    """Load a file written by :func:`save_npz`.

    Args:
        path: Input file.
        expected_grid: If given, the stored grid must equal it.

    Returns:
        ``(grid, layers)``.

    Raises:
        ValueError: for a truncated/corrupt file or mismatched metadata, naming the file
            and the field.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            contents = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: corrupt or truncated map file: {exc}") from exc
    if "meta" not in contents:
        raise ValueError(f"{path}: missing field 'meta'")
    try:
        meta = json.loads(contents.pop("meta").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: field 'meta' is not valid JSON: {exc}") from exc
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: field 'meta' must be a JSON object")
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path}: field 'format' is {meta.get('format')!r}, expected {FORMAT!r}")
    if meta.get("version") != VERSION:
        raise ValueError(f"{path}: field 'version' is {meta.get('version')!r}, expected {VERSION}")
    try:
        grid = GridSpec.from_dict(meta["grid"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: field 'grid' is invalid: {exc}") from exc
    if expected_grid is not None and grid != expected_grid:
        raise ValueError(f"{path}: field 'grid' is {grid}, expected {expected_grid}")
    declared = meta.get("layers")
    if not isinstance(declared, dict):
        raise ValueError(f"{path}: field 'layers' missing or not a mapping")
    for name, info in declared.items():
        if name not in contents:
            raise ValueError(f"{path}: layer {name!r} declared in 'layers' is missing")
        a = contents[name]
        if list(a.shape) != list(info.get("shape", [])) or a.dtype.str != info.get("dtype"):
            raise ValueError(
                f"{path}: layer {name!r} has {a.dtype.str} {list(a.shape)}, metadata says "
                f"{info.get('dtype')} {info.get('shape')}"
            )
        if a.shape[: grid.ndim] != tuple(grid.shape):
            raise ValueError(f"{path}: layer {name!r} shape {a.shape} does not match 'grid'")
    extra = set(contents) - set(declared)
    if extra:
        raise ValueError(f"{path}: undeclared layers {sorted(extra)}")
    return grid, contents
