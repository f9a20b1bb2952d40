"""Exact grid traversal (Amanatides & Woo, 1987) with OctoMap's once-per-scan update rule.

All kernels work in *grid coordinates* ``g = (p - lower) / resolution``, where a cell
``i`` along an axis covers ``[i, i + 1)``. Rays are clipped to the grid box first, so the
inner loop never checks bounds. The number of steps along each axis is known from the
start and end cells; an axis that has used up its steps is never stepped again, so a ray
always ends exactly in its end cell, whatever the rounding.

Once-per-scan rule (OctoMap ``insertPointCloud``): every cell is updated at most once per
scan and an occupied update wins over a free one. Both follow from one ``stamp`` array
(scan id of the last update of each cell): endpoints are written first, then the free
cells of every ray skip any cell already stamped with this scan's id. ``stamp == 0``
means "never observed".
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Indices into the statistics vector returned by the kernels.
STAT_VALID = 0  # finite rays that were cast
STAT_HITS = 1  # returns inside max range with hit=True
STAT_NO_RETURN = 2  # rows with hit=False
STAT_BEYOND = 3  # hit=True returns beyond max range (truncated, clear only)
STAT_TOO_CLOSE = 4  # range <= min_range (dropped)
STAT_OCC_CELLS = 5  # cells updated as occupied
STAT_FREE_CELLS = 6  # cells updated as free
STAT_ENDPOINT_OUTSIDE = 7  # hits whose endpoint lies outside the grid
N_STATS = 8


@njit(cache=True, inline="always")
def _clip_axis(g0, d, inv_d, n, t0, t1):
    """Narrow ``[t0, t1]`` to where ``g0 + t*d`` lies in ``[0, n)`` along one axis."""
    if d == 0.0:
        if g0 < 0.0 or g0 >= n:
            return 1.0, 0.0
        return t0, t1
    ta = -g0 * inv_d
    tb = (n - g0) * inv_d
    if ta > tb:
        ta, tb = tb, ta
    return max(t0, ta), min(t1, tb)


@njit(cache=True, inline="always")
def _axis_setup(g0, d, inv_d, cs, ce, stride):
    """Step, first crossing, crossing spacing and step count along one axis."""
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


@njit(cache=True, inline="always")
def _cell(v, n):
    c = int(np.floor(v))
    if c < 0:
        return 0
    if c >= n:
        return n - 1
    return c


@njit(cache=True)
def traverse_update(
    logodds,
    stamp,
    scan_id,
    g_origin,
    g_end,
    shape,
    strides,
    ndim,
    include_end,
    delta,
    lmin,
    lmax,
):
    """Free-space update of the cells of one segment, in grid coordinates.

    Args:
        logodds: Flat float32 log-odds array (modified in place).
        stamp: Flat uint8 scan-id stamps (modified in place).
        scan_id: Id of this scan (>= 2).
        g_origin, g_end: Segment start and end, grid coordinates, ``[>= ndim]`` float64.
        shape, strides: Grid shape and flat strides, ``[ndim]`` int64.
        ndim: 2 or 3.
        include_end: Whether the end cell is updated too (when the segment is clipped
            by the grid, the exit cell always is).
        delta, lmin, lmax: Log-odds increment and clamping bounds.

    Returns:
        Number of cells updated.
    """
    ox = g_origin[0]
    oy = g_origin[1]
    oz = g_origin[2] if ndim == 3 else 0.0
    ex = g_end[0]
    ey = g_end[1]
    ez = g_end[2] if ndim == 3 else 0.0
    nz = shape[2] if ndim == 3 else 1
    dx = ex - ox
    dy = ey - oy
    dz = ez - oz
    ix = 1.0 / dx if dx != 0.0 else 0.0
    iy = 1.0 / dy if dy != 0.0 else 0.0
    iz = 1.0 / dz if dz != 0.0 else 0.0
    inside = (
        ox >= 0.0
        and ox < shape[0]
        and oy >= 0.0
        and oy < shape[1]
        and oz >= 0.0
        and oz < nz
        and ex >= 0.0
        and ex < shape[0]
        and ey >= 0.0
        and ey < shape[1]
        and ez >= 0.0
        and ez < nz
    )
    if inside:
        sx0, sy0, sz0 = ox, oy, oz
    else:
        t0, t1 = _clip_axis(ox, dx, ix, shape[0], 0.0, 1.0)
        t0, t1 = _clip_axis(oy, dy, iy, shape[1], t0, t1)
        t0, t1 = _clip_axis(oz, dz, iz, nz, t0, t1)
        if t0 > t1:
            return 0
        if t0 > 0.0:
            sx0, sy0, sz0 = ox + t0 * dx, oy + t0 * dy, oz + t0 * dz
        else:
            sx0, sy0, sz0 = ox, oy, oz
        if t1 < 1.0:
            include_end = True
            ex, ey, ez = ox + t1 * dx, oy + t1 * dy, oz + t1 * dz
    cx = _cell(sx0, shape[0])
    cy = _cell(sy0, shape[1])
    cz = _cell(sz0, nz)
    sx, tx, ddx, rx = _axis_setup(ox, dx, ix, cx, _cell(ex, shape[0]), strides[0])
    sy, ty, ddy, ry = _axis_setup(oy, dy, iy, cy, _cell(ey, shape[1]), strides[1])
    idx = cx * strides[0] + cy * strides[1]
    if ndim == 3:
        sz, tz, ddz, rz = _axis_setup(oz, dz, iz, cz, _cell(ez, nz), strides[2])
        idx += cz * strides[2]
    else:
        sz, tz, ddz, rz = 0, np.inf, 0.0, 0
    n_updated = 0
    for _ in range(rx + ry + rz):
        if stamp[idx] != scan_id:
            stamp[idx] = scan_id
            v = logodds[idx] + delta
            if v < lmin:
                v = lmin
            elif v > lmax:
                v = lmax
            logodds[idx] = v
            n_updated += 1
        if tx < ty:
            if tx < tz:
                idx += sx
                rx -= 1
                tx = tx + ddx if rx > 0 else np.inf
            else:
                idx += sz
                rz -= 1
                tz = tz + ddz if rz > 0 else np.inf
        elif ty < tz:
            idx += sy
            ry -= 1
            ty = ty + ddy if ry > 0 else np.inf
        else:
            idx += sz
            rz -= 1
            tz = tz + ddz if rz > 0 else np.inf
    if include_end and stamp[idx] != scan_id:
        stamp[idx] = scan_id
        v = logodds[idx] + delta
        if v < lmin:
            v = lmin
        elif v > lmax:
            v = lmax
        logodds[idx] = v
        n_updated += 1
    return n_updated


@njit(cache=True)
def traverse_update_2d(
    logodds, stamp, scan_id, g_origin, g_end, shape, strides, include_end, delta, lmin, lmax
):
    """2D specialisation of :func:`traverse_update` (same arguments, without ``ndim``)."""
    ox = g_origin[0]
    oy = g_origin[1]
    ex = g_end[0]
    ey = g_end[1]
    nx = shape[0]
    ny = shape[1]
    dx = ex - ox
    dy = ey - oy
    ix = 1.0 / dx if dx != 0.0 else 0.0
    iy = 1.0 / dy if dy != 0.0 else 0.0
    if not (
        ox >= 0.0 and ox < nx and oy >= 0.0 and oy < ny
        and ex >= 0.0 and ex < nx and ey >= 0.0 and ey < ny
    ):  # fmt: skip
        t0, t1 = _clip_axis(ox, dx, ix, nx, 0.0, 1.0)
        t0, t1 = _clip_axis(oy, dy, iy, ny, t0, t1)
        if t0 > t1:
            return 0
        if t1 < 1.0:
            include_end = True
            ex, ey = ox + t1 * dx, oy + t1 * dy
        sx0, sy0 = (ox + t0 * dx, oy + t0 * dy) if t0 > 0.0 else (ox, oy)
    else:
        sx0, sy0 = ox, oy
    cx = _cell(sx0, nx)
    cy = _cell(sy0, ny)
    sx, tx, ddx, rx = _axis_setup(ox, dx, ix, cx, _cell(ex, nx), strides[0])
    sy, ty, ddy, ry = _axis_setup(oy, dy, iy, cy, _cell(ey, ny), strides[1])
    idx = cx * strides[0] + cy * strides[1]
    n_updated = 0
    for _ in range(rx + ry):
        if stamp[idx] != scan_id:
            stamp[idx] = scan_id
            v = logodds[idx] + delta
            logodds[idx] = lmin if v < lmin else (lmax if v > lmax else v)
            n_updated += 1
        if tx < ty:
            idx += sx
            rx -= 1
            tx = tx + ddx if rx > 0 else np.inf
        else:
            idx += sy
            ry -= 1
            ty = ty + ddy if ry > 0 else np.inf
    if include_end and stamp[idx] != scan_id:
        stamp[idx] = scan_id
        v = logodds[idx] + delta
        logodds[idx] = lmin if v < lmin else (lmax if v > lmax else v)
        n_updated += 1
    return n_updated


@njit(cache=True)
def point_cell(g, shape, strides, ndim):
    """Flat index of the cell containing grid-coordinate point ``g``, or -1 if outside."""
    idx = 0
    for a in range(ndim):
        c = np.floor(g[a])
        if not (c >= 0.0 and c < shape[a]):
            return -1
        idx += int(c) * strides[a]
    return idx


@njit(cache=True)
def insert_scan_kernel(
    logodds,
    stamp,
    scan_id,
    points,
    hit,
    cls,
    origin,
    lower,
    resolution,
    shape,
    strides,
    ndim,
    max_range,
    min_range,
    l_hit,
    l_miss,
    lmin,
    lmax,
    z_ceiling,
    counts,
    labels,
    mark,
):
    """OctoMap-style scan insertion into a dense 2D or 3D log-odds grid.

    Args:
        logodds, stamp: Flat grid arrays (modified in place).
        scan_id: Id of this scan (>= 2).
        points: ``[N, 3]`` float64 endpoints, world frame, metres (all finite).
        hit: ``[N]`` bool, False for no-return rows.
        cls: ``[N]`` int8 return class for 2D grids: 0 ground (end cell free),
            1 obstacle (end cell occupied), 2 overhead (clear only). For 3D grids pass
            all ones.
        origin: ``[3]`` sensor origin, world frame, metres.
        lower: ``[ndim]`` grid minimum corner, metres.
        resolution: Cell size, metres.
        shape, strides: ``[ndim]`` int64.
        ndim: 2 or 3 (a 2D grid uses the x-y projection of each beam).
        max_range, min_range: Range limits, metres.
        l_hit, l_miss, lmin, lmax: Log-odds increments and clamping bounds.
        z_ceiling: 2D only: beams are clipped to ``z <= z_ceiling`` before clearing.
        counts: ``[cells, C]`` uint8 label counts, updated for every return inside max
            range whose end cell is in the grid (empty ``[0, C]`` to skip).
        labels: ``[N]`` int64 label ids (used only when ``counts`` is not empty).
        mark: 2D only: ``[2 * cells]`` uint8 marks enabling OctoMap-style
            discretisation of returns (one beam per end cell and end class, cast to the
            cell centre; ``mark[2k + ground] == scan_id`` once cast); empty to cast every
            beam exactly.

    Returns:
        ``[N_STATS]`` int64 statistics (see the ``STAT_*`` constants).
    """
    stats = np.zeros(N_STATS, np.int64)
    n = points.shape[0]
    g_o = np.empty(3)
    g_e = np.empty(3)
    g_o2 = np.empty(3)
    inv = 1.0 / resolution
    for a in range(ndim):
        g_o[a] = (origin[a] - lower[a]) * inv
    rng = np.empty(n)
    cell = np.full(n, -1, np.int64)
    count_labels = counts.shape[0] > 0
    nc = counts.shape[1]
    # pass 1: occupied endpoints
    for i in range(n):
        dx = points[i, 0] - origin[0]
        dy = points[i, 1] - origin[1]
        dz = points[i, 2] - origin[2]
        r = np.sqrt(dx * dx + dy * dy + dz * dz)
        rng[i] = r
        if r <= min_range or not hit[i]:
            continue
        if max_range >= 0.0 and r > max_range:
            continue
        for a in range(ndim):
            g_e[a] = (points[i, a] - lower[a]) * inv
        idx = point_cell(g_e, shape, strides, ndim)
        cell[i] = idx
        if idx >= 0 and count_labels:
            lab = labels[i]
            if counts[idx, lab] == 255:
                for c in range(nc):
                    counts[idx, c] = counts[idx, c] >> 1
            counts[idx, lab] += 1
        if idx < 0 or cls[i] != 1:
            continue
        if stamp[idx] != scan_id:
            stamp[idx] = scan_id
            v = logodds[idx] + l_hit
            if v > lmax:
                v = lmax
            elif v < lmin:
                v = lmin
            logodds[idx] = v
            stats[STAT_OCC_CELLS] += 1
    # pass 2: free cells along every beam
    # 2D: beams from the origin with the same x-y direction (same pseudo-angle to 1e-10)
    # cover the same cells up to the shorter one's length: only the longest is traversed.
    n_slots = 1
    if ndim == 2:
        while n_slots < 2 * n:
            n_slots *= 2
    slot_key = np.full(n_slots if ndim == 2 else 0, -(2**62), np.int64)
    slot_ray = np.full(n_slots if ndim == 2 else 0, -1, np.int64)
    seg = np.empty((n if ndim == 2 else 0, 5))
    for i in range(n):
        r = rng[i]
        if r <= min_range:
            stats[STAT_TOO_CLOSE] += 1
            continue
        stats[STAT_VALID] += 1
        include_end = False
        ex = points[i, 0]
        ey = points[i, 1]
        ez = points[i, 2]
        if max_range >= 0.0 and r > max_range:
            s = max_range / r
            ex = origin[0] + (ex - origin[0]) * s
            ey = origin[1] + (ey - origin[1]) * s
            ez = origin[2] + (ez - origin[2]) * s
            if hit[i]:
                stats[STAT_BEYOND] += 1
            else:
                stats[STAT_NO_RETURN] += 1
        elif not hit[i]:
            stats[STAT_NO_RETURN] += 1
        else:
            stats[STAT_HITS] += 1
            if cls[i] == 0:
                include_end = True
            if cell[i] < 0:
                stats[STAT_ENDPOINT_OUTSIDE] += 1
        if ndim == 3:
            g_e[0] = (ex - lower[0]) * inv
            g_e[1] = (ey - lower[1]) * inv
            g_e[2] = (ez - lower[2]) * inv
            stats[STAT_FREE_CELLS] += traverse_update(
                logodds, stamp, scan_id, g_o, g_e, shape, strides, 3, False, l_miss, lmin, lmax
            )
            continue
        # 2D: keep the part of the beam below the clearance ceiling
        ox = origin[0]
        oy = origin[1]
        oz = origin[2]
        sz = ez - oz
        t0 = 0.0
        t1 = 1.0
        if sz > 0.0:
            t1 = min(1.0, (z_ceiling - oz) / sz)
        elif sz < 0.0:
            t0 = max(0.0, (z_ceiling - oz) / sz)
        elif oz > z_ceiling:
            continue
        if t0 >= t1:
            continue
        if t1 < 1.0:
            include_end = True
        if (
            mark.shape[0] > 0
            and t0 == 0.0
            and t1 >= 1.0
            and hit[i]
            and cell[i] >= 0
            and (r <= max_range or max_range < 0.0)
        ):
            mk = 2 * cell[i] + (1 if include_end else 0)
            if mark[mk] == scan_id:
                continue
            mark[mk] = scan_id
            g_e[0] = np.floor((ex - lower[0]) * inv) + 0.5
            g_e[1] = np.floor((ey - lower[1]) * inv) + 0.5
            stats[STAT_FREE_CELLS] += traverse_update_2d(
                logodds,
                stamp,
                scan_id,
                g_o,
                g_e,
                shape,
                strides,
                include_end,
                l_miss,
                lmin,
                lmax,
            )
            continue
        wx = t1 * (ex - ox)
        wy = t1 * (ey - oy)
        if t0 > 0.0 or (wx == 0.0 and wy == 0.0):
            g_o2[0] = (ox + t0 * (ex - ox) - lower[0]) * inv
            g_o2[1] = (oy + t0 * (ey - oy) - lower[1]) * inv
            g_e[0] = (ox + wx - lower[0]) * inv
            g_e[1] = (oy + wy - lower[1]) * inv
            stats[STAT_FREE_CELLS] += traverse_update_2d(
                logodds,
                stamp,
                scan_id,
                g_o2,
                g_e,
                shape,
                strides,
                include_end,
                l_miss,
                lmin,
                lmax,
            )
            continue
        # pseudo-angle in (-2, 2], monotone in the azimuth
        pa = wy / (abs(wx) + abs(wy))
        if wx < 0.0:
            pa = (2.0 if wy >= 0.0 else -2.0) - pa
        key = np.int64(np.floor(pa * 1e10))
        length2 = wx * wx + wy * wy
        seg[i, 0] = ox + wx
        seg[i, 1] = oy + wy
        seg[i, 2] = length2
        seg[i, 3] = 1.0 if include_end else 0.0
        h = (key * np.int64(-7046029254386353131)) & (n_slots - 1)
        while True:
            if slot_ray[h] < 0:
                slot_key[h] = key
                slot_ray[h] = i
                break
            if slot_key[h] == key:
                j = slot_ray[h]
                if length2 > seg[j, 2] or (length2 == seg[j, 2] and include_end):
                    slot_ray[h] = i
                break
            h = (h + 1) & (n_slots - 1)
    if ndim == 2:
        g_o2[0] = g_o[0]
        g_o2[1] = g_o[1]
        for h in range(n_slots):
            j = slot_ray[h]
            if j < 0:
                continue
            g_e[0] = (seg[j, 0] - lower[0]) * inv
            g_e[1] = (seg[j, 1] - lower[1]) * inv
            stats[STAT_FREE_CELLS] += traverse_update_2d(
                logodds,
                stamp,
                scan_id,
                g_o2,
                g_e,
                shape,
                strides,
                seg[j, 3] > 0.5,
                l_miss,
                lmin,
                lmax,
            )
    return stats


@njit(cache=True)
def discretize_points(points, hit, lower, resolution):
    """OctoMap's ``discretize``: one point per distinct cell, moved to the cell centre.

    Cells are keyed on the infinite lattice of ``lower`` and ``resolution`` (so points
    outside the grid are de-duplicated too). The first row of each cell is kept, with its
    ``hit`` flag. Rows too far out for an integer key are kept as they are.

    Returns:
        ``(centres [M, 3], hit [M], rows [M])``: the kept rows' cell centres, flags and
        indices into the input.
    """
    n = points.shape[0]
    n_slots = 1
    while n_slots < 2 * n:
        n_slots *= 2
    keys = np.empty((n_slots, 3), np.int64)
    used = np.zeros(n_slots, np.bool_)
    out = np.empty((n, 3))
    out_hit = np.empty(n, np.bool_)
    rows = np.empty(n, np.int64)
    m = 0
    inv = 1.0 / resolution
    limit = 2.0**40
    for i in range(n):
        gx = np.floor((points[i, 0] - lower[0]) * inv)
        gy = np.floor((points[i, 1] - lower[1]) * inv)
        gz = np.floor((points[i, 2] - lower[2]) * inv)
        if abs(gx) > limit or abs(gy) > limit or abs(gz) > limit:
            out[m, 0] = points[i, 0]
            out[m, 1] = points[i, 1]
            out[m, 2] = points[i, 2]
            out_hit[m] = hit[i]
            rows[m] = i
            m += 1
            continue
        kx = np.int64(gx)
        ky = np.int64(gy)
        kz = np.int64(gz)
        h = (kx * np.int64(73856093)) ^ (ky * np.int64(19349663)) ^ (kz * np.int64(83492791))
        h = (h * np.int64(-7046029254386353131)) & (n_slots - 1)
        fresh = True
        while used[h]:
            if keys[h, 0] == kx and keys[h, 1] == ky and keys[h, 2] == kz:
                fresh = False
                break
            h = (h + 1) & (n_slots - 1)
        if not fresh:
            continue
        used[h] = True
        keys[h, 0] = kx
        keys[h, 1] = ky
        keys[h, 2] = kz
        out[m, 0] = lower[0] + (gx + 0.5) * resolution
        out[m, 1] = lower[1] + (gy + 0.5) * resolution
        out[m, 2] = lower[2] + (gz + 0.5) * resolution
        out_hit[m] = hit[i]
        rows[m] = i
        m += 1
    return out[:m].copy(), out_hit[:m].copy(), rows[:m].copy()


@njit(cache=True)
def count_labels_kernel(
    points, hit, labels, origin, min_range, max_range, lower, resolution, shape, strides, counts
):
    """Add each return inside ``(min_range, max_range]`` to its cell's label counts."""
    nc = counts.shape[1]
    g = np.empty(3)
    inv = 1.0 / resolution
    ndim = shape.shape[0]
    for i in range(points.shape[0]):
        if not hit[i]:
            continue
        dx = points[i, 0] - origin[0]
        dy = points[i, 1] - origin[1]
        dz = points[i, 2] - origin[2]
        r = np.sqrt(dx * dx + dy * dy + dz * dz)
        if r <= min_range or r > max_range:
            continue
        for a in range(ndim):
            g[a] = (points[i, a] - lower[a]) * inv
        k = point_cell(g, shape, strides, ndim)
        if k < 0:
            continue
        lab = labels[i]
        if counts[k, lab] == 255:
            for c in range(nc):
                counts[k, c] = counts[k, c] >> 1
        counts[k, lab] += 1
