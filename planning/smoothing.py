"""Path post-processing: line-of-sight shortcutting and collision-checked smoothing.

All functions take a ``blocked`` mask ``[nx, ny]`` (True = must not be crossed, e.g.
lethal and inscribed cells: ``~np.isfinite(cost)``) on a 2D :class:`GridSpec`, and world
paths ``[K, 2]`` in metres.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from offroad.mapping.grid import GridSpec


@njit(cache=True)
def _segment_max(values, x0, y0, x1, y1):
    """Largest value over the cells the segment (grid units) crosses (supercover
    traversal); ``inf`` if it leaves the grid. Passing exactly through a cell corner counts
    both side cells as crossed."""
    nx, ny = values.shape
    ix = int(math.floor(x0))
    iy = int(math.floor(y0))
    ex = int(math.floor(x1))
    ey = int(math.floor(y1))
    dx = x1 - x0
    dy = y1 - y0
    sx = 1 if dx > 0 else -1
    sy = 1 if dy > 0 else -1
    tdx = abs(1.0 / dx) if dx != 0 else np.inf
    tdy = abs(1.0 / dy) if dy != 0 else np.inf
    if dx > 0:
        tmx = (ix + 1 - x0) / dx
    elif dx < 0:
        tmx = (x0 - ix) / -dx
    else:
        tmx = np.inf
    if dy > 0:
        tmy = (iy + 1 - y0) / dy
    elif dy < 0:
        tmy = (y0 - iy) / -dy
    else:
        tmy = np.inf
    best = -np.inf
    limit = abs(ex - ix) + abs(ey - iy) + 2
    for _ in range(limit):
        if ix < 0 or ix >= nx or iy < 0 or iy >= ny:
            return np.inf
        best = max(best, values[ix, iy] * 1.0)
        if ix == ex and iy == ey:
            return best
        if tmx < tmy:
            ix += sx
            tmx += tdx
        elif tmy < tmx:
            iy += sy
            tmy += tdy
        else:
            ax = ix + sx
            ay = iy + sy
            if ax < 0 or ax >= nx or ay < 0 or ay >= ny:
                return np.inf
            best = max(best, values[ax, iy] * 1.0, values[ix, ay] * 1.0)
            ix = ax
            iy = ay
            tmx += tdx
            tmy += tdy
    if ix == ex and iy == ey:
        return max(best, values[ix, iy] * 1.0)
    return np.inf


@njit(cache=True)
def _los(blocked, x0, y0, x1, y1):
    """True if the segment (grid units) crosses no blocked cell."""
    return _segment_max(blocked, x0, y0, x1, y1) <= 0.0


def _grid_units(spec: GridSpec, points_world: np.ndarray) -> np.ndarray:
    return (np.asarray(points_world, dtype=float)[:, :2] - spec.lower) / spec.resolution


def _check(spec: GridSpec, blocked: np.ndarray, path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    blocked = np.asarray(blocked)
    if blocked.dtype != np.bool_ or blocked.shape != tuple(spec.shape):
        raise ValueError(
            f"blocked must be a bool array of shape {spec.shape}, got {blocked.dtype} "
            f"{blocked.shape}"
        )
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] < 2:
        raise ValueError(f"points_world must be [K, 2], got shape {path.shape}")
    if not np.all(np.isfinite(path[:, :2])):
        raise ValueError("points_world must be finite")
    return np.ascontiguousarray(blocked), path[:, :2].copy()


def line_of_sight(spec: GridSpec, blocked: np.ndarray, p0_world, p1_world) -> bool:
    """True if the straight segment between two world points crosses no blocked cell."""
    blocked, pts = _check(spec, blocked, np.array([p0_world[:2], p1_world[:2]], dtype=float))
    g = _grid_units(spec, pts)
    return bool(_los(blocked, g[0, 0], g[0, 1], g[1, 0], g[1, 1]))


@njit(cache=True)
def _shortcut(blocked, g):
    """Greedy line-of-sight shortcut of the grid path ``g`` (``[K, 2]`` cell coordinates):
    from each kept vertex, jump to the farthest one visible over unblocked cells; returns
    the indices of the kept vertices."""
    k = g.shape[0]
    keep = np.empty(k, np.int64)
    n = 0
    i = 0
    keep[n] = 0
    n += 1
    while i < k - 1:
        j = k - 1
        while j > i + 1 and not _los(blocked, g[i, 0], g[i, 1], g[j, 0], g[j, 1]):
            j -= 1
        keep[n] = j
        n += 1
        i = j
    return keep[:n]


@njit(cache=True)
def _shortcut_by_cost(cost, g, tolerance):
    """Like :func:`_shortcut`, but a shortcut is taken only if the worst cell cost it
    crosses is at most the worst cost of the path it replaces plus ``tolerance``;
    returns the indices of the kept vertices."""
    k = g.shape[0]
    edge = np.empty(k - 1)  # worst cell on each original segment
    for m in range(k - 1):
        edge[m] = _segment_max(cost, g[m, 0], g[m, 1], g[m + 1, 0], g[m + 1, 1])
    keep = np.empty(k, np.int64)
    worst = np.empty(k)
    n = 0
    i = 0
    keep[n] = 0
    n += 1
    while i < k - 1:
        worst[i + 1] = edge[i]
        for m in range(i + 2, k):
            worst[m] = max(worst[m - 1], edge[m - 1])
        j = k - 1
        while j > i + 1:
            seg = _segment_max(cost, g[i, 0], g[i, 1], g[j, 0], g[j, 1])
            if seg < np.inf and seg <= worst[j] + tolerance:
                break
            j -= 1
        keep[n] = j
        n += 1
        i = j
    return keep[:n]


def shortcut_path_by_cost(
    spec: GridSpec, cost: np.ndarray, points_world: np.ndarray, tolerance: float = 0.02
) -> np.ndarray:
    """Line-of-sight shortcut that keeps the planner's choice of terrain: a shortcut over
    vertices ``i..j`` is taken only if no cell it crosses costs more than the costliest
    cell the path itself crosses between them (plus ``tolerance``). Impassable cells are
    ``inf`` and are never crossed.

    Args:
        spec: 2D grid of ``cost``.
        cost: ``[nx, ny]`` float cell costs (``inf`` = impassable).
        points_world: ``[K, 2]`` path, world metres.
        tolerance: Cost slack, in the units of ``cost``.

    Returns:
        ``[K', 2]`` subset of the input vertices, same endpoints.
    """
    cost = np.asarray(cost, dtype=np.float64)
    _, path = _check(spec, np.zeros(spec.shape, dtype=bool), points_world)
    if len(path) <= 2:
        return path
    keep = _shortcut_by_cost(np.ascontiguousarray(cost), _grid_units(spec, path), float(tolerance))
    return path[keep]


def shortcut_path(spec: GridSpec, blocked: np.ndarray, points_world: np.ndarray) -> np.ndarray:
    """Greedy line-of-sight shortcut: from each kept vertex, jump to the farthest visible one.

    Consecutive input vertices are always kept connected, so the input's own steps are
    trusted (a planner path of 8-neighbours).

    Returns:
        ``[K', 2]`` subset of the input vertices, world metres, same endpoints.
    """
    blocked, path = _check(spec, blocked, points_world)
    if len(path) <= 2:
        return path
    keep = _shortcut(blocked, _grid_units(spec, path))
    return path[keep]


def resample_path(points_world: np.ndarray, spacing: float) -> np.ndarray:
    """Points every ``spacing`` metres along the polyline (vertices of the input kept)."""
    path = np.asarray(points_world, dtype=float)[:, :2]
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0, got {spacing!r}")
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / spacing)))
        t = (np.arange(1, n + 1) / n)[:, None]
        out.append(a + t * (b - a))
    return np.concatenate(out, axis=0)


@njit(cache=True)
def _smooth(blocked, g, w_data, w_smooth, iterations):
    """Gradient smoothing of the path ``g`` (``[K, 2]``, cells): each interior vertex is
    pulled towards its original position (``w_data``) and its neighbours' midpoint
    (``w_smooth``) for ``iterations`` sweeps; a move is kept only if both adjacent
    segments stay clear of ``blocked`` cells. Endpoints stay fixed."""
    x = g.copy()
    k = x.shape[0]
    for _ in range(iterations):
        for i in range(1, k - 1):
            nxp = (
                x[i, 0]
                + w_data * (g[i, 0] - x[i, 0])
                + w_smooth * (x[i - 1, 0] + x[i + 1, 0] - 2.0 * x[i, 0])
            )
            nyp = (
                x[i, 1]
                + w_data * (g[i, 1] - x[i, 1])
                + w_smooth * (x[i - 1, 1] + x[i + 1, 1] - 2.0 * x[i, 1])
            )
            if _los(blocked, x[i - 1, 0], x[i - 1, 1], nxp, nyp) and _los(
                blocked, nxp, nyp, x[i + 1, 0], x[i + 1, 1]
            ):
                x[i, 0] = nxp
                x[i, 1] = nyp
    return x


def smooth_path(
    spec: GridSpec,
    blocked: np.ndarray,
    points_world: np.ndarray,
    spacing: float = 0.2,
    weight_data: float = 0.1,
    weight_smooth: float = 0.3,
    iterations: int = 50,
) -> np.ndarray:
    """Resample at ``spacing`` metres, then gradient-smooth with a collision check.

    Each vertex moves toward its neighbours' midpoint (``weight_smooth``) and back toward
    its original place (``weight_data``); a move is rejected if either adjacent segment
    would cross a blocked cell, so the result never crosses one where the input did not.
    Endpoints are fixed.

    Returns:
        ``[M, 2]`` world points, metres.
    """
    blocked, path = _check(spec, blocked, points_world)
    if len(path) < 2:
        return path
    dense = resample_path(path, spacing)
    if len(dense) <= 2:
        return dense
    x = _smooth(
        blocked, _grid_units(spec, dense), float(weight_data), float(weight_smooth), int(iterations)
    )
    return spec.lower + x * spec.resolution
