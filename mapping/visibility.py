"""Which voxels a scan's beams reached: every voxel a beam passed through or ended in.

A dataset restricts its ground truth to what the sensor could have seen with this: a
voxel counts as seen when a beam of the scan crossed it (a miss, on the way to a
return or to the maximum range) or ended in it (the return's own voxel). The walk is
the maps' exact grid traversal (:mod:`offroad.mapping.traversal`), on any box grid given
by its lower corner and voxel edge, in whatever frame the points are given.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from offroad.mapping.origins import beam_origin, kernel_origins
from offroad.mapping.traversal import advance, walk_start


@njit(cache=True, nogil=True)
def _mark_segments(seen, g_origins, g_ends, shape, strides):
    """Set ``seen`` on every cell of each segment ``g_origins[k] -> g_ends[k]`` (grid
    coordinates: a cell ``i`` covers ``[i, i + 1)``), the end cell included.

    Args:
        seen: Flat ``[nx * ny * nz]`` bool, written in place.
        g_origins: ``[K, 3]`` float64 segment starts, or an ``(x, y, z)`` tuple for all
            (:mod:`offroad.mapping.origins`).
        g_ends: ``[K, 3]`` float64 segment ends.
        shape, strides: ``[3]`` int64 grid shape and flat strides.
    """
    for k in range(g_ends.shape[0]):
        g_origin = beam_origin(g_origins, k)
        n_steps, idx, ax, ay, az, _, _ = walk_start(g_origin, g_ends[k], shape, strides, True, 3)
        if n_steps < 0:
            continue
        for _ in range(n_steps):
            seen[idx] = True
            idx, ax, ay, az = advance(idx, ax, ay, az, 3)
        seen[idx] = True


def beam_voxels(
    origin: np.ndarray,
    ends: np.ndarray,
    lower: np.ndarray,
    resolution: float,
    shape: tuple[int, int, int],
) -> np.ndarray:
    """The voxels that beams from ``origin`` to ``ends`` passed through or ended in.

    Args:
        origin: ``[3]`` beam origin, metres (the grid's frame); or ``[K, 3]``, each
            beam's own (a sweep taken while moving).
        ends: ``[K, 3]`` beam ends, metres: the return, or the maximum range along the
            beam for a no-return.
        lower: ``[3]`` the grid's lower corner, metres.
        resolution: Voxel edge, metres.
        shape: Voxels along each axis.

    Returns:
        ``shape`` bool: True where a beam passed or ended.
    """
    shape = tuple(int(n) for n in shape)
    if len(shape) != 3 or min(shape) < 1:
        raise ValueError(f"shape must be three positive sizes, got {shape}")
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be finite and > 0, got {resolution}")
    lower = np.asarray(lower, dtype=np.float64)
    g_ends = (np.asarray(ends, dtype=np.float64).reshape(-1, 3) - lower) / resolution
    origin = np.asarray(origin, dtype=np.float64)
    if origin.shape not in ((3,), (g_ends.shape[0], 3)):
        raise ValueError(
            f"beam_voxels: origin must have shape [3] or [{g_ends.shape[0]}, 3], got {origin.shape}"
        )
    g_origin = (origin.reshape(-1, 3) - lower) / resolution
    if not (np.all(np.isfinite(g_origin)) and np.all(np.isfinite(g_ends))):
        raise ValueError("beam_voxels: origin and ends must be finite")
    seen = np.zeros(int(np.prod(shape)), dtype=np.bool_)
    strides = np.array([shape[1] * shape[2], shape[2], 1], dtype=np.int64)
    _mark_segments(
        seen,
        kernel_origins(g_origin, origin.ndim == 2),
        np.ascontiguousarray(g_ends),
        np.array(shape, np.int64),
        strides,
    )
    return seen.reshape(shape)
