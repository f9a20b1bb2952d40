"""Exact grid traversal (Amanatides & Woo, 1987) with OctoMap's once-per-scan update rule.

All kernels work in *grid coordinates* ``g = (p - lower) / resolution``, where a cell
``i`` along an axis covers ``[i, i + 1)``. Rays are clipped to the grid box first, so the
inner loop never checks bounds. The number of steps along each axis is known from the
start and end cells; an axis that has used up its steps is never stepped again, so a ray
always ends exactly in its end cell, whatever the rounding.

One step rule (:func:`advance`) and one segment loop (:func:`traverse`) serve the 2D and
the 3D maps. :func:`traverse` is compiled once per ``ndim``, in which ``ndim`` is a
constant, so the 2D loop carries no trace of the third axis. It is called once per beam
and takes arrays only where it needs them (every array argument of a call costs a
reference count update).

Once-per-scan rule (OctoMap ``insertPointCloud``): every cell is updated at most once per
scan and an occupied update wins over a free one. Both follow from one ``stamp`` array
(scan id of the last update of each cell): endpoints are written first, then the free
cells of every ray skip any cell already stamped with this scan's id. ``stamp == 0``
means "never observed".
"""

from __future__ import annotations

import numpy as np
from numba import literally, njit

#: The walk state of an axis the ray never steps along: ``(step, t_next, t_delta,
#: steps_left)`` with no step, no crossing and no steps left.
NO_AXIS = (0, np.inf, 0.0, 0)


@njit(cache=True, nogil=True, inline="always")
def clip_axis(g0, d, inv_d, n, t0, t1):
    """Narrow ``[t0, t1]`` to where ``g0 + t*d`` lies in ``[0, n)`` along one axis.

    Args:
        g0, d: Start and direction along the axis, grid coordinates.
        inv_d: ``1 / d`` (0 when ``d`` is 0).
        n: Cells along the axis.
        t0, t1: Parameter interval so far.

    Returns:
        ``(t0, t1)``, empty (``t0 > t1``) where the ray misses the slab.
    """
    if d == 0.0:
        if g0 < 0.0 or g0 >= n:
            return 1.0, 0.0
        return t0, t1
    ta = -g0 * inv_d
    tb = (n - g0) * inv_d
    if ta > tb:
        ta, tb = tb, ta
    return max(t0, ta), min(t1, tb)


@njit(cache=True, nogil=True, inline="always")
def cell_of(v, n):
    """Cell index of grid coordinate ``v`` along an axis of ``n`` cells, clamped to
    ``[0, n)`` (a clipped ray may end a rounding error outside)."""
    c = int(np.floor(v))
    if c < 0:
        return 0
    if c >= n:
        return n - 1
    return c


@njit(cache=True, nogil=True, inline="always")
def axis_walk(g0, d, inv_d, cs, ce, stride):
    """Walk state along one axis, from start cell ``cs`` to end cell ``ce``.

    Args:
        g0, d, inv_d: Ray start, direction and ``1 / d`` along the axis, grid coordinates.
        cs, ce: Start and end cell along the axis.
        stride: Flat stride of the axis, cells.

    Returns:
        ``(step, t_next, t_delta, steps_left)``: the flat index change of one step, the
        ray parameter of the next cell boundary (inf when no step is left), the parameter
        between two boundaries, and the number of steps to the end cell.
    """
    if d > 0.0:
        r = ce - cs
        step = stride
        tmax = (cs + 1.0 - g0) * inv_d
        tdel = inv_d
    elif d < 0.0:
        r = cs - ce
        step = -stride
        tmax = (cs - g0) * inv_d
        tdel = -inv_d
    else:
        r = 0
        step = 0
        tmax = np.inf
        tdel = 0.0
    if r <= 0:
        r = 0
        tmax = np.inf
    return step, tmax, tdel, r


@njit(cache=True, nogil=True, inline="always")
def advance(idx, ax, ay, az, ndim):
    """One Amanatides-Woo step: into the neighbour across the nearest cell boundary.

    A tie between two boundaries goes to the later axis (y over x, z over both). The
    axis stepped along uses up one step; once it has none left, its next boundary is
    at infinity, so it is never stepped again.

    Args:
        idx: Flat index of the current cell.
        ax, ay, az: Walk states of the three axes (see :func:`axis_walk`); ``az`` is
            ignored when ``ndim`` is 2.
        ndim: 2 or 3, a compile-time constant at each call.

    Returns:
        ``(idx, ax, ay, az)`` after the step.
    """
    sx, tx, dx, rx = ax
    sy, ty, dy, ry = ay
    sz, tz, dz, rz = az
    if tx < ty:
        if ndim == 2 or tx < tz:
            rx -= 1
            return idx + sx, (sx, tx + dx if rx > 0 else np.inf, dx, rx), ay, az
        rz -= 1
        return idx + sz, ax, ay, (sz, tz + dz if rz > 0 else np.inf, dz, rz)
    if ndim == 2 or ty < tz:
        ry -= 1
        return idx + sy, ax, (sy, ty + dy if ry > 0 else np.inf, dy, ry), az
    rz -= 1
    return idx + sz, ax, ay, (sz, tz + dz if rz > 0 else np.inf, dz, rz)


@njit(cache=True, nogil=True, inline="always")
def update_cell(logodds, stamp, changed, scan_id, idx, delta, model):
    """Log-odds update of cell ``idx`` by ``delta``, clamped, and stamped with ``scan_id``.

    Args:
        logodds, stamp: Flat map arrays (modified in place).
        changed: ``[cells + 1]`` int64: the cell is appended (length in ``changed[-1]``)
            when its state (-1 unknown, 0 free, 1 occupied at ``model.l_occ``) flips; or
            None, a constant at the call, for no such list (numba prunes the branch).
        scan_id: Id of this scan.
        idx: Flat cell index.
        delta: Log-odds increment (float32).
        model: :data:`offroad.mapping.records.LogOddsParams`.
    """
    before = stamp[idx]
    lo = logodds[idx]
    stamp[idx] = scan_id
    v = lo + delta
    v = model.l_min if v < model.l_min else (model.l_max if v > model.l_max else v)
    logodds[idx] = v
    if changed is not None:
        was = -1 if before == 0 else (1 if lo > model.l_occ else 0)
        if was != (1 if v > model.l_occ else 0):
            changed[changed[-1]] = idx
            changed[-1] += 1


@njit(cache=True, nogil=True, inline="always")
def walk_start(g_origin, g_end, shape, strides, include_end, ndim):
    """The walk of one segment: the segment clipped to the grid, its first cell and the
    walk state of each axis.

    Args:
        g_origin, g_end: Segment start and end, ``(x, y, z)`` grid coordinates (``z``
            is not read when ``ndim`` is 2).
        shape, strides: ``[ndim]`` int64 grid shape and flat strides.
        include_end: Whether the end cell is to be updated (set when the grid clips the
            segment's end: the exit cell always is).
        ndim: 2 or 3, a compile-time constant at each call.

    Returns:
        ``(n_steps, idx, ax, ay, az, include_end, end_inside)``: the steps to the last
        cell (-1 when the segment misses the grid), the flat index of the first cell, the
        three walk states (see :func:`axis_walk`; ``az`` is :data:`NO_AXIS` in 2D), the
        updated ``include_end``, and whether the segment's end lies in the grid (the
        last cell is then the end cell).
    """
    ox = g_origin[0]
    oy = g_origin[1]
    oz = g_origin[2] if ndim == 3 else 0.0  # 2D: a constant, so every z test folds away
    ex = g_end[0]
    ey = g_end[1]
    ez = g_end[2] if ndim == 3 else 0.0
    nx = shape[0]
    ny = shape[1]
    nz = shape[2] if ndim == 3 else 1
    dx = ex - ox
    dy = ey - oy
    dz = ez - oz
    ix = 1.0 / dx if dx != 0.0 else 0.0
    iy = 1.0 / dy if dy != 0.0 else 0.0
    iz = 1.0 / dz if dz != 0.0 else 0.0
    o_inside = ox >= 0.0 and ox < nx and oy >= 0.0 and oy < ny and oz >= 0.0 and oz < nz
    end_inside = ex >= 0.0 and ex < nx and ey >= 0.0 and ey < ny and ez >= 0.0 and ez < nz
    if o_inside and end_inside:
        sx0, sy0, sz0 = ox, oy, oz
    else:
        t0, t1 = clip_axis(ox, dx, ix, nx, 0.0, 1.0)
        t0, t1 = clip_axis(oy, dy, iy, ny, t0, t1)
        t0, t1 = clip_axis(oz, dz, iz, nz, t0, t1)
        if t0 > t1:
            return -1, 0, NO_AXIS, NO_AXIS, NO_AXIS, include_end, False
        if t0 > 0.0:
            sx0, sy0, sz0 = ox + t0 * dx, oy + t0 * dy, oz + t0 * dz
        else:
            sx0, sy0, sz0 = ox, oy, oz
        if t1 < 1.0:
            include_end = True
            end_inside = False
            ex, ey, ez = ox + t1 * dx, oy + t1 * dy, oz + t1 * dz
    cx = cell_of(sx0, nx)
    cy = cell_of(sy0, ny)
    ax = axis_walk(ox, dx, ix, cx, cell_of(ex, nx), strides[0])
    ay = axis_walk(oy, dy, iy, cy, cell_of(ey, ny), strides[1])
    idx = cx * strides[0] + cy * strides[1]
    if ndim == 3:
        cz = cell_of(sz0, nz)
        az = axis_walk(oz, dz, iz, cz, cell_of(ez, nz), strides[2])
        idx += cz * strides[2]
    else:
        az = NO_AXIS
    return ax[3] + ay[3] + az[3], idx, ax, ay, az, include_end, end_inside


@njit(cache=True, nogil=True)
def traverse(
    logodds, stamp, changed, scan_id, g_origin, g_end, shape, strides, model, include_end, ndim
):
    """Free-space update of the cells of one segment, in grid coordinates.

    Args:
        logodds, stamp: Flat map arrays (modified in place).
        changed: The list of the cells whose state flipped, or None (see
            :func:`update_cell`).
        scan_id: Id of this scan (>= 2).
        g_origin, g_end: Segment start and end, ``(x, y, z)`` grid coordinates (``z``
            is not read when ``ndim`` is 2).
        shape, strides: ``[ndim]`` int64 grid shape and flat strides.
        model: :data:`offroad.mapping.records.LogOddsParams`; cells get ``l_miss``.
        include_end: Whether the end cell is updated too (when the segment is clipped by
            the grid, the exit cell always is).
        ndim: 2 or 3, a literal at each call (one specialisation each).

    Returns:
        Number of cells updated.
    """
    literally(ndim)  # one specialisation per ndim, in which it is a constant
    n_steps, idx, ax, ay, az, include_end, _ = walk_start(
        g_origin, g_end, shape, strides, include_end, ndim
    )
    if n_steps < 0:
        return 0
    n_updated = 0
    for _ in range(n_steps):
        if stamp[idx] != scan_id:
            update_cell(logodds, stamp, changed, scan_id, idx, model.l_miss, model)
            n_updated += 1
        idx, ax, ay, az = advance(idx, ax, ay, az, ndim)
    if include_end and stamp[idx] != scan_id:
        update_cell(logodds, stamp, changed, scan_id, idx, model.l_miss, model)
        n_updated += 1
    return n_updated


@njit(cache=True, nogil=True)
def point_cell(g, shape, strides, ndim):
    """Flat index of the cell containing grid-coordinate point ``g`` (``[>= ndim]``
    float64), or -1 if it lies outside ``shape``."""
    idx = 0
    for a in range(ndim):
        c = np.floor(g[a])
        if not (c >= 0.0 and c < shape[a]):
            return -1
        idx += int(c) * strides[a]
    return idx
