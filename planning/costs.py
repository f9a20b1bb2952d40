"""Cost conversion and validation: Nav2 ``uint8`` costmaps to float cell costs.

The planners work on float cost arrays ``[nx, ny]`` indexed like ``GridSpec``
(``[ix, iy]``): a finite value ``>= 0`` is the cell's traversal cost (``0`` free, ``1`` the most
expensive graded Nav2 cell), ``np.inf`` marks an impassable cell.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from offroad.mapping.costmap import (
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    MAX_NON_OBSTACLE,
    NO_INFORMATION,
)
from offroad.mapping.grid import GridSpec


def nav2_to_cost(
    costmap: np.ndarray,
    unknown_cost: float | None = None,
    inscribed_is_lethal: bool = True,
) -> np.ndarray:
    """Convert a Nav2 costmap to float cell costs.

    Args:
        costmap: ``[nx, ny]`` uint8 Nav2 costs (0 free, 1..252 graded, 253 inscribed,
            254 lethal, 255 unknown).
        unknown_cost: Cost given to unknown (255) cells, in ``[0, inf]``; ``None`` makes
            them impassable (``np.inf``).
        inscribed_is_lethal: If True, inscribed cells (253) are impassable; otherwise they
            cost ``253/252`` (just above the most expensive graded cell).

    Returns:
        ``[nx, ny]`` float64: ``c / 252`` for graded cells, ``np.inf`` where impassable.

    Raises:
        ValueError: if ``costmap`` is not a 2D uint8 array or ``unknown_cost`` is invalid.
    """
    arr = np.asarray(costmap)
    if arr.dtype != np.uint8:
        raise ValueError(f"costmap must be uint8 Nav2 costs, got dtype {arr.dtype}")
    if arr.ndim != 2:
        raise ValueError(f"costmap must be 2D [nx, ny], got shape {arr.shape}")
    if unknown_cost is not None:
        unknown_cost = float(unknown_cost)
        if np.isnan(unknown_cost) or unknown_cost < 0.0:
            raise ValueError(f"unknown_cost must be >= 0 or None, got {unknown_cost!r}")
    lut = np.arange(256, dtype=np.float64) / float(MAX_NON_OBSTACLE)
    lut[LETHAL_OBSTACLE] = np.inf
    if inscribed_is_lethal:
        lut[INSCRIBED_INFLATED_OBSTACLE] = np.inf
    lut[NO_INFORMATION] = np.inf if unknown_cost is None else unknown_cost
    return _gather(np.ascontiguousarray(arr), lut)


@njit(cache=True, nogil=True)
def _gather(costmap, lut):
    """``lut[costmap]`` of a ``[nx, ny]`` uint8 costmap, ``[nx, ny]`` float64: one pass,
    without numpy's fancy-indexing set-up."""
    out = np.empty(costmap.shape)
    for i in range(costmap.shape[0]):
        for j in range(costmap.shape[1]):
            out[i, j] = lut[costmap[i, j]]
    return out


@njit(cache=True)
def _scan(flat):
    """(first NaN index or -1, first negative index or -1, minimum finite value)."""
    nan_at = -1
    neg_at = -1
    m = np.inf
    for i in range(flat.size):
        v = flat[i]
        if v < m:
            m = v
        if v != v and nan_at < 0:
            nan_at = i
        if v < 0.0 and neg_at < 0:
            neg_at = i
    return nan_at, neg_at, m


def validate_cost_min(
    cost: np.ndarray, spec: GridSpec | None = None, name: str = "cost"
) -> tuple[np.ndarray, float]:
    """:func:`validate_cost` plus the minimum finite cost (``inf`` if none), in one pass."""
    arr = _check_layout(cost, spec, name)
    nan_at, neg_at, m = _scan(arr.reshape(-1))
    if nan_at >= 0:
        bad = np.unravel_index(nan_at, arr.shape)
        raise ValueError(f"{name} contains NaN, first at cell {tuple(int(v) for v in bad)}")
    if neg_at >= 0:
        bad = np.unravel_index(neg_at, arr.shape)
        raise ValueError(
            f"{name} must be >= 0, got {arr[bad]!r} at cell {tuple(int(v) for v in bad)}"
        )
    return arr, float(m)


def validate_cost(cost: np.ndarray, spec: GridSpec | None = None, name: str = "cost") -> np.ndarray:
    """Check a float cost array and return it as C-contiguous float64 (no copy if it is one).

    Args:
        cost: ``[nx, ny]`` float cell costs, ``>= 0``, ``np.inf`` = impassable.
        spec: If given, the cost array must have ``spec.shape``.
        name: Argument name used in error messages.

    Raises:
        ValueError: wrong dtype (not floating), wrong shape, NaN or negative values.
    """
    return validate_cost_min(cost, spec, name)[0]


def _check_layout(cost: np.ndarray, spec: GridSpec | None, name: str) -> np.ndarray:
    arr = np.asarray(cost)
    if not np.issubdtype(arr.dtype, np.floating):
        raise ValueError(
            f"{name} must be a floating-point array (np.inf = impassable), got dtype {arr.dtype}"
        )
    if arr.ndim != 2:
        raise ValueError(f"{name} must be 2D [nx, ny], got shape {arr.shape}")
    if spec is not None:
        if spec.ndim != 2:
            raise ValueError(f"spec must be a 2D GridSpec, got shape {spec.shape}")
        if tuple(arr.shape) != tuple(spec.shape):
            raise ValueError(f"{name} has shape {arr.shape} but the grid has shape {spec.shape}")
    return np.ascontiguousarray(arr, dtype=np.float64)


def impassable_mask(cost: np.ndarray) -> np.ndarray:
    """``[nx, ny]`` bool: cells that cannot be entered (non-finite cost)."""
    return ~np.isfinite(np.asarray(cost))
