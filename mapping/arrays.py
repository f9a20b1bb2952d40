"""Array views shared by the map layers: read-only read-outs and flat kernel arguments."""

from __future__ import annotations

import numpy as np


def read_only_view(a: np.ndarray, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """A read-only view of ``a`` (reshaped to ``shape`` if given): what a layer hands out,
    so that no reader can write into the layer's own buffer."""
    v = (a if shape is None else a.reshape(shape)).view()
    v.flags.writeable = False
    return v


def flat_array(a, dtype, read_only: bool = False) -> np.ndarray:
    """``a`` flat and C-contiguous as ``dtype``, a view where it already is.

    ``read_only=True`` also makes it read-only, so that every caller passes a kernel the
    same argument types (numba compiles one specialisation per dtype and writeable flag).
    """
    flat = np.ascontiguousarray(a, dtype=dtype).ravel()
    if read_only and flat.flags.writeable:
        flat = read_only_view(flat)
    return flat
