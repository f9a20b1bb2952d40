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


@njit(cache=True, nogil=True, inline="always")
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


@njit(cache=True, nogil=True, inline="always")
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


@njit(cache=True, nogil=True, inline="always")
def _cell(v, n):
    c = int(np.floor(v))
    if c < 0:
        return 0
    if c >= n:
        return n - 1
    return c


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True, inline="always")
def _set_cell(logodds, stamp, scan_id, idx, delta, lmin, lmax, l_occ, changed):
    """Once-per-scan log-odds update of a 2D cell; appends it to ``changed`` (length in
    ``changed[-1]``) when its state (-1 unknown, 0 free, 1 occupied) flips."""
    before = stamp[idx]
    lo = logodds[idx]
    stamp[idx] = scan_id
    v = lo + delta
    v = lmin if v < lmin else (lmax if v > lmax else v)
    logodds[idx] = v
    was = -1 if before == 0 else (1 if lo > l_occ else 0)
    if was != (1 if v > l_occ else 0):
        changed[changed[-1]] = idx
        changed[-1] += 1


@njit(cache=True, nogil=True)
def traverse_update_2d(
    logodds,
    stamp,
    scan_id,
    g_origin,
    g_end,
    shape,
    strides,
    include_end,
    delta,
    lmin,
    lmax,
    upd,
    l_occ,
):
    """2D specialisation of :func:`traverse_update` (same arguments, without ``ndim``).

    ``upd``: int64 list of the cells whose state (at threshold ``l_occ``) flipped, its
    length in ``upd[-1]`` (appended to).
    """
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
            _set_cell(logodds, stamp, scan_id, idx, delta, lmin, lmax, l_occ, upd)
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
        _set_cell(logodds, stamp, scan_id, idx, delta, lmin, lmax, l_occ, upd)
        n_updated += 1
    return n_updated


@njit(cache=True, nogil=True, inline="always")
def traverse_band_2d(
    logodds,
    stamp,
    scan_id,
    g_origin,
    g_end,
    z_origin,
    z_end,
    s0,
    shape,
    strides,
    include_end,
    delta,
    lmin,
    lmax,
    occ_stamp,
    occ_zmax,
    upd,
    l_occ,
):
    """Free-space update of the part ``t >= s0`` of a 2D segment, stopping under obstacles.

    The segment runs from ``g_origin`` (``t = 0``, the sensor) to ``g_end`` (``t = 1``) in
    grid coordinates; its height goes linearly from ``z_origin`` to ``z_end`` (metres).
    The traversal starts at the origin, updates only the cells it meets at ``t >= s0``,
    and stops at the first cell holding an obstacle return of this scan
    (``occ_stamp == scan_id``) that it does not pass entirely above (``z <= occ_zmax``
    somewhere in the cell): under or through an obstacle, nothing beyond is proven free.

    ``upd``, ``l_occ``: as in :func:`traverse_update_2d`.

    Returns:
        ``(cells updated, stopped)``.
    """
    ox = g_origin[0]
    oy = g_origin[1]
    ex = g_end[0]
    ey = g_end[1]
    nx = shape[0]
    ny = shape[1]
    dx = ex - ox
    dy = ey - oy
    dz = z_end - z_origin
    ix = 1.0 / dx if dx != 0.0 else 0.0
    iy = 1.0 / dy if dy != 0.0 else 0.0
    t_in = 0.0
    t_end = 1.0
    if not (
        ox >= 0.0 and ox < nx and oy >= 0.0 and oy < ny
        and ex >= 0.0 and ex < nx and ey >= 0.0 and ey < ny
    ):  # fmt: skip
        t0, t1 = _clip_axis(ox, dx, ix, nx, 0.0, 1.0)
        t0, t1 = _clip_axis(oy, dy, iy, ny, t0, t1)
        if t0 > t1:
            return 0, False
        if t1 < 1.0:
            include_end = True
            t_end = t1
            ex, ey = ox + t1 * dx, oy + t1 * dy
        if t0 > 0.0:
            t_in = t0
    cx = _cell(ox + t_in * dx, nx)
    cy = _cell(oy + t_in * dy, ny)
    sx, tx, ddx, rx = _axis_setup(ox, dx, ix, cx, _cell(ex, nx), strides[0])
    sy, ty, ddy, ry = _axis_setup(oy, dy, iy, cy, _cell(ey, ny), strides[1])
    idx = cx * strides[0] + cy * strides[1]
    n_updated = 0
    last = rx + ry
    for step in range(last + 1):
        t_out = min(tx, ty) if step < last else t_end
        if occ_stamp[idx] == scan_id:
            if min(z_origin + t_in * dz, z_origin + t_out * dz) <= occ_zmax[idx]:
                return n_updated, True
        elif (t_out > s0 or s0 <= 0.0) and (step < last or include_end) and stamp[idx] != scan_id:
            _set_cell(logodds, stamp, scan_id, idx, delta, lmin, lmax, l_occ, upd)
            n_updated += 1
        if step == last:
            break
        t_in = t_out
        if tx < ty:
            idx += sx
            rx -= 1
            tx = tx + ddx if rx > 0 else np.inf
        else:
            idx += sy
            ry -= 1
            ty = ty + ddy if ry > 0 else np.inf
    return n_updated, False


#: Fine cells per side of the blocks that flag obstacle returns of the scan (2D).
BLOCK = 8
#: Direction bins over the pseudo-angle's range of 4 (see :func:`direction_bin`).
HORIZON_BINS = 1024


@njit(cache=True, nogil=True, inline="always")
def pseudo_angle(x, y):
    """A monotone stand-in for ``atan2(y, x)``, in ``(-2, 2]`` (0 for the zero vector)."""
    s = abs(x) + abs(y)
    if s == 0.0:
        return 0.0
    pa = y / s
    if x < 0.0:
        pa = (2.0 if y >= 0.0 else -2.0) - pa
    return pa


@njit(cache=True, nogil=True, inline="always")
def _bin_of(pa):
    b = int(np.floor((pa + 2.0) * (HORIZON_BINS / 4.0)))
    return min(max(b, 0), HORIZON_BINS - 1)


@njit(cache=True, nogil=True, inline="always")
def direction_bin(x, y):
    """Direction bin (``[0, HORIZON_BINS)``) of the vector ``(x, y)``."""
    return _bin_of(pseudo_angle(x, y))


@njit(cache=True, nogil=True, inline="always")
def direction_bins(x0, x1, y0, y1):
    """``(b_lo, b_hi)``: the direction bins ``b_lo..b_hi`` (modulo ``HORIZON_BINS``) that
    hold every direction from the origin into the box ``[x0, x1] x [y0, y1]``, which
    must not contain the origin; widened by one bin on each side."""
    lo = np.inf  # least and largest corner directions
    hi = -np.inf
    lo_pos = np.inf  # across the branch cut at -x: least of the positive ones,
    hi_neg = -np.inf  # largest of the negative ones
    for px, py in ((x0, y0), (x1, y0), (x0, y1), (x1, y1)):
        pa = pseudo_angle(px, py)
        lo = min(lo, pa)
        hi = max(hi, pa)
        if pa >= 0.0:
            lo_pos = min(lo_pos, pa)
        else:
            hi_neg = max(hi_neg, pa)
    if hi - lo > 2.0:  # a box spans less than a half turn: it is across the cut
        return _bin_of(lo_pos) - 1, _bin_of(hi_neg) + 1 + HORIZON_BINS
    return _bin_of(lo) - 1, _bin_of(hi) + 1


@njit(cache=True, nogil=True)
def _horizon(cells, ny, gx, gy):
    """``[HORIZON_BINS]``: per direction bin from grid point ``(gx, gy)``, the least
    distance (grid cells) to one of the listed cells that covers any direction of the
    bin (inf: none)."""
    near = np.full(HORIZON_BINS, np.inf)
    for q in range(cells.shape[0]):
        ix = cells[q] // ny
        x0 = ix - gx
        x1 = x0 + 1.0
        y0 = (cells[q] - ix * ny) - gy
        y1 = y0 + 1.0
        cx = min(max(0.0, x0), x1)
        cy = min(max(0.0, y0), y1)
        d = np.sqrt(cx * cx + cy * cy)
        if d <= 1e-9:  # the point is in (or on) the cell: every direction
            near[:] = 0.0
            return near
        b_lo, b_hi = direction_bins(x0, x1, y0, y1)
        for b in range(b_lo, b_hi + 1):
            k = b % HORIZON_BINS
            near[k] = min(near[k], d)
    return near


@njit(cache=True, nogil=True, inline="always")
def band_beam_2d(
    logodds,
    stamp,
    scan_id,
    g_origin,
    g_end,
    z_origin,
    z_end,
    t0,
    t1,
    shape,
    strides,
    include_end,
    delta,
    lmin,
    lmax,
    occ_stamp,
    occ_zmax,
    blk_stamp,
    blk_ny,
    g_a,
    g_b,
    upd,
    l_occ,
    u_start,
):
    """Clear the part ``[t0, t1]`` of one beam (2D, grid coordinates, ``t = 0`` at the
    sensor), stopping under obstacles as :func:`traverse_band_2d` does from the sensor.

    The part before ``t0`` is only looked at inside the ``BLOCK x BLOCK`` blocks that
    hold obstacle returns of this scan (``blk_stamp == scan_id``): it is walked block by
    block, and cell by cell only inside those blocks (the same cells are checked as by
    a walk from the sensor). The walk begins at the fraction ``u_start`` of that part
    (the caller knows that no obstacle return of the scan lies on it before; 1 or more:
    no walk). ``g_a``, ``g_b``: ``[2]`` scratch; ``upd``: as in :func:`traverse_band_2d`.

    Returns:
        Number of cells updated.
    """
    dx = g_end[0] - g_origin[0]
    dy = g_end[1] - g_origin[1]
    dz = z_end - z_origin
    check_end = t0 > 0.0 and u_start < 1.0  # runtime flag: one signature for both calls
    if check_end:
        inv_b = 1.0 / BLOCK
        nbx = (shape[0] + BLOCK - 1) // BLOCK
        nby = blk_ny
        bx0 = g_origin[0] * inv_b
        by0 = g_origin[1] * inv_b
        bdx = dx * t0 * inv_b
        bdy = dy * t0 * inv_b
        ix = 1.0 / bdx if bdx != 0.0 else 0.0
        iy = 1.0 / bdy if bdy != 0.0 else 0.0
        u0, u1 = _clip_axis(bx0, bdx, ix, nbx, max(u_start, 0.0), 1.0)
        u0, u1 = _clip_axis(by0, bdy, iy, nby, u0, u1)
        if u0 <= u1:
            cx = _cell(bx0 + u0 * bdx, nbx)
            cy = _cell(by0 + u0 * bdy, nby)
            sx, tx, ddx, rx = _axis_setup(bx0, bdx, ix, cx, _cell(bx0 + u1 * bdx, nbx), nby)
            sy, ty, ddy, ry = _axis_setup(by0, bdy, iy, cy, _cell(by0 + u1 * bdy, nby), 1)
            b = cx * nby + cy
            u_in = u0
            run_start = -1.0
            last = rx + ry
            for step in range(last + 1):
                u_out = min(tx, ty) if step < last else u1
                flagged = blk_stamp[b] == scan_id
                if flagged and run_start < 0.0:
                    run_start = u_in
                if run_start >= 0.0 and (not flagged or step == last):
                    run_end = u_out if flagged else u_in
                    ta = max(run_start * t0 - 1e-9, 0.0)
                    tb = min(run_end * t0 + 1e-9, t0)
                    g_a[0] = g_origin[0] + ta * dx
                    g_a[1] = g_origin[1] + ta * dy
                    g_b[0] = g_origin[0] + tb * dx
                    g_b[1] = g_origin[1] + tb * dy
                    _, stopped = traverse_band_2d(
                        logodds,
                        stamp,
                        scan_id,
                        g_a,
                        g_b,
                        z_origin + ta * dz,
                        z_origin + tb * dz,
                        2.0,
                        shape,
                        strides,
                        check_end,
                        delta,
                        lmin,
                        lmax,
                        occ_stamp,
                        occ_zmax,
                        upd,
                        l_occ,
                    )
                    if stopped:
                        return 0
                    run_start = -1.0
                if step == last:
                    break
                u_in = u_out
                if tx < ty:
                    b += sx
                    rx -= 1
                    tx = tx + ddx if rx > 0 else np.inf
                else:
                    b += sy
                    ry -= 1
                    ty = ty + ddy if ry > 0 else np.inf
    g_a[0] = g_origin[0] + t0 * dx
    g_a[1] = g_origin[1] + t0 * dy
    g_b[0] = g_origin[0] + t1 * dx
    g_b[1] = g_origin[1] + t1 * dy
    n, _ = traverse_band_2d(
        logodds,
        stamp,
        scan_id,
        g_a,
        g_b,
        z_origin + t0 * dz,
        z_origin + t1 * dz,
        0.0,
        shape,
        strides,
        include_end,
        delta,
        lmin,
        lmax,
        occ_stamp,
        occ_zmax,
        upd,
        l_occ,
    )
    return n


@njit(cache=True, nogil=True)
def point_cell(g, shape, strides, ndim):
    """Flat index of the cell containing grid-coordinate point ``g``, or -1 if outside."""
    idx = 0
    for a in range(ndim):
        c = np.floor(g[a])
        if not (c >= 0.0 and c < shape[a]):
            return -1
        idx += int(c) * strides[a]
    return idx


@njit(cache=True, nogil=True)
def insert_scan_kernel(
    logodds,
    stamp,
    scan_id,
    points,
    hit,
    origin,
    lower,
    resolution,
    shape,
    strides,
    max_range,
    min_range,
    l_hit,
    l_miss,
    lmin,
    lmax,
    counts,
    labels,
):
    """OctoMap-style scan insertion into a dense 3D log-odds grid.

    Args:
        logodds, stamp: Flat grid arrays (modified in place).
        scan_id: Id of this scan (>= 2).
        points: ``[N, 3]`` float64 endpoints, world frame, metres (all finite).
        hit: ``[N]`` bool, False for no-return rows.
        origin: ``[3]`` sensor origin, world frame, metres.
        lower: ``[3]`` grid minimum corner, metres.
        resolution: Cell size, metres.
        shape, strides: ``[3]`` int64.
        max_range, min_range: Range limits, metres.
        l_hit, l_miss, lmin, lmax: Log-odds increments and clamping bounds.
        counts: ``[cells, C]`` uint8 label counts, updated for every return inside max
            range whose end cell is in the grid (empty ``[0, C]`` to skip).
        labels: ``[N]`` int64 label ids (used only when ``counts`` is not empty).

    Returns:
        ``[N_STATS]`` int64 statistics (see the ``STAT_*`` constants).
    """
    stats = np.zeros(N_STATS, np.int64)
    n = points.shape[0]
    g_o = np.empty(3)
    g_e = np.empty(3)
    inv = 1.0 / resolution
    for a in range(3):
        g_o[a] = (origin[a] - lower[a]) * inv
    count_labels = counts.shape[0] > 0
    nc = counts.shape[1]
    # pass 1: occupied endpoints
    for i in range(n):
        if not hit[i]:
            continue
        dx = points[i, 0] - origin[0]
        dy = points[i, 1] - origin[1]
        dz = points[i, 2] - origin[2]
        r = np.sqrt(dx * dx + dy * dy + dz * dz)
        if r <= min_range or r > max_range:
            continue
        for a in range(3):
            g_e[a] = (points[i, a] - lower[a]) * inv
        idx = point_cell(g_e, shape, strides, 3)
        if idx < 0:
            continue
        if count_labels:
            lab = labels[i]
            if counts[idx, lab] == 255:
                for c in range(nc):
                    counts[idx, c] = counts[idx, c] >> 1
            counts[idx, lab] += 1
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
    for i in range(n):
        ex = points[i, 0]
        ey = points[i, 1]
        ez = points[i, 2]
        dx = ex - origin[0]
        dy = ey - origin[1]
        dz = ez - origin[2]
        r = np.sqrt(dx * dx + dy * dy + dz * dz)
        if r <= min_range:
            stats[STAT_TOO_CLOSE] += 1
            continue
        stats[STAT_VALID] += 1
        if r > max_range:
            s = max_range / r
            ex = origin[0] + dx * s
            ey = origin[1] + dy * s
            ez = origin[2] + dz * s
            if hit[i]:
                stats[STAT_BEYOND] += 1
            else:
                stats[STAT_NO_RETURN] += 1
        elif not hit[i]:
            stats[STAT_NO_RETURN] += 1
        else:
            stats[STAT_HITS] += 1
            g_e[0] = (ex - lower[0]) * inv
            g_e[1] = (ey - lower[1]) * inv
            g_e[2] = (ez - lower[2]) * inv
            if point_cell(g_e, shape, strides, 3) < 0:
                stats[STAT_ENDPOINT_OUTSIDE] += 1
        g_e[0] = (ex - lower[0]) * inv
        g_e[1] = (ey - lower[1]) * inv
        g_e[2] = (ez - lower[2]) * inv
        stats[STAT_FREE_CELLS] += traverse_update(
            logodds, stamp, scan_id, g_o, g_e, shape, strides, 3, False, l_miss, lmin, lmax
        )
    return stats


@njit(cache=True, nogil=True, inline="always")
def _free_update(logodds, stamp, scan_id, idx, delta, lmin, lmax):
    if stamp[idx] == scan_id:
        return 0
    stamp[idx] = scan_id
    v = logodds[idx] + delta
    logodds[idx] = lmin if v < lmin else (lmax if v > lmax else v)
    return 1


@njit(cache=True, nogil=True)
def insert_scan_2d_kernel(
    logodds,
    stamp,
    scan_id,
    points,
    hit,
    cls,
    height,
    origin,
    lower,
    resolution,
    shape,
    strides,
    max_range,
    min_range,
    l_hit,
    l_miss,
    lmin,
    lmax,
    band,
    ground_origin,
    free_height,
    z_ceiling,
    mark,
    occ_stamp,
    occ_zmax,
    blk_stamp,
    upd,
    l_occ,
):
    """Scan insertion into a 2D log-odds grid, on the x-y projection of every beam.

    Per scan, in this order (each cell updated at most once, occupied first):

    1. obstacle returns (``cls == 1``) inside the range limits mark their cell occupied;
    2. every beam clears the cells under the part of it that runs through the free band
       (``band``) or below the ceiling (otherwise), see :mod:`offroad.mapping.occupancy`. A part
       cut short by the band or ceiling includes its exit cell; the end cell of a
       truncated beam is not cleared (as in OctoMap); ground returns (``cls == 0``)
       clear their end cell.

    Band rule: the ground return's beam ends on the ground; a beam stops clearing at
    the first cell holding an obstacle return of this scan that it does not pass
    entirely above (it passes under an overhang there, or through a porous obstacle, or
    grazes it: the cells beyond are not proven free), see :func:`traverse_band_2d`.
    Ceiling rule: ground returns below the ceiling mark their cell free; beams with the
    same x-y direction from the origin (same pseudo-angle to 1e-10) lie on one line, so
    their parts are merged into disjoint intervals, each traversed once.

    Args:
        logodds, stamp: Flat grid arrays (modified in place).
        scan_id: Id of this scan (>= 2).
        points: ``[N, 3]`` float64 endpoints, world frame, metres (all finite).
        hit: ``[N]`` bool, False for no-return rows.
        cls: ``[N]`` int8 return class: 0 ground, 1 obstacle, 2 overhead.
        height: ``[N]`` float64 height of each return above its local ground, metres.
        origin: ``[3]`` sensor origin, world frame, metres.
        lower: ``[2]`` grid minimum corner, metres.
        resolution: Cell size, metres.
        shape, strides: ``[2]`` int64.
        max_range, min_range: Range limits, metres.
        l_hit, l_miss, lmin, lmax: Log-odds increments and clamping bounds.
        band: Free-band rule (True) or ceiling rule (False).
        ground_origin: Band rule: ground height under the sensor, metres (world z).
        free_height: Band rule: half-width of the free band around the ground, metres.
        z_ceiling: Ceiling rule: beams clear only where ``z <= z_ceiling``, metres.
        mark: ``[2 * cells]`` uint8 marks for OctoMap-style discretisation (one beam per
            end cell and end class, cast to the x-y cell centre; ``mark[2k + ground] ==
            scan_id`` once cast); empty to cast every beam exactly.
        occ_stamp: ``[cells]`` uint8, set to ``scan_id`` on the cells holding obstacle
            returns of this scan.
        occ_zmax: ``[cells]`` float64, the highest obstacle return of this scan in each
            such cell, metres.
        blk_stamp: ``[ceil(nx / BLOCK) * ceil(ny / BLOCK)]`` uint8, set to ``scan_id`` on
            the blocks of ``BLOCK x BLOCK`` cells holding obstacle returns of this scan.
        upd: ``[cells + 1]`` int64: receives the cells whose state (-1/0/1 at the
            log-odds threshold ``l_occ``) this scan flipped, their number in ``upd[-1]``
            (reset here).
        l_occ: float32 occupied threshold, log-odds.

    Returns:
        ``[N_STATS]`` int64 statistics (see the ``STAT_*`` constants).
    """
    stats = np.zeros(N_STATS, np.int64)
    upd[-1] = 0
    n = points.shape[0]
    nx = shape[0]
    ny = shape[1]
    inv = 1.0 / resolution
    ox = origin[0]
    oy = origin[1]
    oz = origin[2]
    g_o = np.empty(2)
    g_e = np.empty(2)
    g_a = np.empty(2)
    g_b = np.empty(2)
    blk_ny = (ny + BLOCK - 1) // BLOCK
    rng = np.empty(n)
    cell = np.full(n, -1, np.int64)
    obstacles = np.empty(n, np.int64)  # the cells holding obstacle returns of this scan
    n_obstacles = 0
    # 1. occupied endpoints
    for i in range(n):
        dx = points[i, 0] - ox
        dy = points[i, 1] - oy
        dz = points[i, 2] - oz
        r = np.sqrt(dx * dx + dy * dy + dz * dz)
        rng[i] = r
        if r <= min_range or r > max_range or not hit[i]:
            continue
        gx = np.floor((points[i, 0] - lower[0]) * inv)
        gy = np.floor((points[i, 1] - lower[1]) * inv)
        if not (gx >= 0.0 and gx < nx and gy >= 0.0 and gy < ny):
            continue
        idx = int(gx) * strides[0] + int(gy) * strides[1]
        cell[i] = idx
        if cls[i] != 1:
            continue
        if occ_stamp[idx] != scan_id:
            occ_stamp[idx] = scan_id
            occ_zmax[idx] = points[i, 2]
            blk_stamp[(int(gx) // BLOCK) * blk_ny + int(gy) // BLOCK] = scan_id
            obstacles[n_obstacles] = idx
            n_obstacles += 1
        elif points[i, 2] > occ_zmax[idx]:
            occ_zmax[idx] = points[i, 2]
        if stamp[idx] != scan_id:
            _set_cell(logodds, stamp, scan_id, idx, l_hit, lmin, lmax, l_occ, upd)
            stats[STAT_OCC_CELLS] += 1
    # ceiling rule: ground endpoints first
    if not band:
        for i in range(n):
            idx = cell[i]
            if idx >= 0 and cls[i] == 0 and points[i, 2] <= z_ceiling and stamp[idx] != scan_id:
                _set_cell(logodds, stamp, scan_id, idx, l_miss, lmin, lmax, l_occ, upd)
                stats[STAT_FREE_CELLS] += 1
    # band rule: how near the obstacle returns come in each direction from the sensor
    gx0 = (ox - lower[0]) * inv
    gy0 = (oy - lower[1]) * inv
    near = _horizon(obstacles[:n_obstacles], strides[0], gx0, gy0) if band else rng[:0]
    # 2. beams: clear interval [t0, t1] of each
    n_slots = 1
    if not band:
        while n_slots < 2 * n:
            n_slots *= 2
    slot_key = np.empty(n_slots, np.int64)
    slot_head = np.full(n_slots, -1, np.int64)
    n_seg = 0 if band else n
    used = np.empty(n_seg, np.int64)
    n_used = 0
    nxt = np.empty(n_seg, np.int64)
    seg = np.empty((n_seg, 6))
    h0 = oz - ground_origin
    for i in range(n):
        r = rng[i]
        if r <= min_range:
            stats[STAT_TOO_CLOSE] += 1
            continue
        stats[STAT_VALID] += 1
        ex = points[i, 0]
        ey = points[i, 1]
        ez = points[i, 2]
        measured = False
        if r > max_range:
            s = max_range / r
            ex = ox + (ex - ox) * s
            ey = oy + (ey - oy) * s
            ez = oz + (ez - oz) * s
            if hit[i]:
                stats[STAT_BEYOND] += 1
            else:
                stats[STAT_NO_RETURN] += 1
        elif not hit[i]:
            stats[STAT_NO_RETURN] += 1
        else:
            stats[STAT_HITS] += 1
            if cell[i] < 0:
                stats[STAT_ENDPOINT_OUTSIDE] += 1
            else:
                measured = True
        # the clear interval, as fractions of the beam
        if band:
            # height above the ground, linear between the sensor's ground and the
            # return's ground (the sensor's ground throughout for unmeasured ends)
            h1 = ez - ground_origin
            if measured:
                h1 = 0.0 if cls[i] == 0 else height[i]
            dh = h1 - h0
            if dh == 0.0:
                if abs(h0) > free_height:
                    continue
                t0 = 0.0
                t1 = 1.0
            else:
                ta = (-free_height - h0) / dh
                tb = (free_height - h0) / dh
                if ta > tb:
                    ta, tb = tb, ta
                t0 = max(ta, 0.0)
                t1 = min(tb, 1.0)
        else:
            sz = ez - oz
            t0 = 0.0
            t1 = 1.0
            if sz > 0.0:
                t1 = min(1.0, (z_ceiling - oz) / sz)
            elif sz < 0.0:
                t0 = max(0.0, (z_ceiling - oz) / sz)
            elif oz > z_ceiling:
                continue
        if not t0 < t1:
            continue
        include_end = t1 < 1.0 or (band and measured and cls[i] == 0)
        wx = ex - ox
        wy = ey - oy
        if mark.shape[0] > 0 and measured:
            mk = 2 * cell[i] + (1 if cls[i] == 0 else 0)
            if mark[mk] == scan_id:
                continue
            mark[mk] = scan_id
            # cast to the x-y centre of the end cell
            wx = lower[0] + (np.floor((ex - lower[0]) * inv) + 0.5) * resolution - ox
            wy = lower[1] + (np.floor((ey - lower[1]) * inv) + 0.5) * resolution - oy
        if band:
            g_o[0] = gx0
            g_o[1] = gy0
            g_e[0] = (ox + wx - lower[0]) * inv
            g_e[1] = (oy + wy - lower[1]) * inv
            # the first obstacle return of the scan the part before t0 may meet
            reach = t0 * np.sqrt(wx * wx + wy * wy) * inv
            u_start = (near[direction_bin(wx, wy)] - 1e-6) / reach if reach > 0.0 else 1.0
            stats[STAT_FREE_CELLS] += band_beam_2d(
                logodds,
                stamp,
                scan_id,
                g_o,
                g_e,
                oz,
                ez,
                t0,
                t1,
                shape,
                strides,
                include_end or (wx == 0.0 and wy == 0.0),
                l_miss,
                lmin,
                lmax,
                occ_stamp,
                occ_zmax,
                blk_stamp,
                blk_ny,
                g_a,
                g_b,
                upd,
                l_occ,
                u_start,
            )
            continue
        if (mark.shape[0] > 0 and measured) or (wx == 0.0 and wy == 0.0):
            g_o[0] = (ox + t0 * wx - lower[0]) * inv
            g_o[1] = (oy + t0 * wy - lower[1]) * inv
            g_e[0] = (ox + t1 * wx - lower[0]) * inv
            g_e[1] = (oy + t1 * wy - lower[1]) * inv
            stats[STAT_FREE_CELLS] += traverse_update_2d(
                logodds,
                stamp,
                scan_id,
                g_o,
                g_e,
                shape,
                strides,
                include_end or (wx == 0.0 and wy == 0.0),
                l_miss,
                lmin,
                lmax,
                upd,
                l_occ,
            )
            continue
        seg[i, 0] = ox + t0 * wx
        seg[i, 1] = oy + t0 * wy
        seg[i, 2] = ox + t1 * wx
        seg[i, 3] = oy + t1 * wy
        length = np.sqrt(wx * wx + wy * wy)
        seg[i, 4] = t0 * length
        # the end distance carries the include_end flag in its sign bit (> 0 always)
        seg[i, 5] = -t1 * length if include_end else t1 * length
        key = np.int64(np.floor(pseudo_angle(wx, wy) * 1e10))  # monotone in the azimuth
        h = (key * np.int64(-7046029254386353131)) & (n_slots - 1)
        while True:
            if slot_head[h] < 0:
                slot_key[h] = key
                slot_head[h] = i
                nxt[i] = -1
                used[n_used] = h
                n_used += 1
                break
            if slot_key[h] == key:
                nxt[i] = slot_head[h]
                slot_head[h] = i
                break
            h = (h + 1) & (n_slots - 1)
    # ceiling rule: one traversal per disjoint union of collinear parts
    order = np.empty(n_seg, np.int64)
    for u in range(n_used):
        # the parts on one line, sorted by start distance (insertion sort: few)
        m = 0
        j = slot_head[used[u]]
        while j >= 0:
            s0 = seg[j, 4]
            p = m
            while p > 0 and seg[order[p - 1], 4] > s0:
                order[p] = order[p - 1]
                p -= 1
            order[p] = j
            m += 1
            j = nxt[j]
        a = order[0]
        e = a
        e_end = abs(seg[a, 5])
        e_incl = seg[a, 5] < 0.0
        for q in range(1, m + 1):
            if q < m:
                j = order[q]
                if seg[j, 4] <= e_end:
                    je = abs(seg[j, 5])
                    if je > e_end:
                        e = j
                        e_end = je
                        e_incl = seg[j, 5] < 0.0
                    elif je == e_end and seg[j, 5] < 0.0:
                        e_incl = True
                    continue
            g_o[0] = (seg[a, 0] - lower[0]) * inv
            g_o[1] = (seg[a, 1] - lower[1]) * inv
            g_e[0] = (seg[e, 2] - lower[0]) * inv
            g_e[1] = (seg[e, 3] - lower[1]) * inv
            stats[STAT_FREE_CELLS] += traverse_update_2d(
                logodds,
                stamp,
                scan_id,
                g_o,
                g_e,
                shape,
                strides,
                e_incl,
                l_miss,
                lmin,
                lmax,
                upd,
                l_occ,
            )
            if q < m:
                a = order[q]
                e = a
                e_end = abs(seg[a, 5])
                e_incl = seg[a, 5] < 0.0
    return stats


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
def discretize_scan_3d(
    points,
    hit,
    labels,
    count,
    origin,
    min_range,
    max_range,
    lower,
    resolution,
    shape,
    strides,
    mark,
    scan_id,
    counts,
):
    """:func:`discretize_points` for a 3D window, with the label counting in the same pass.

    The same points are kept as by :func:`discretize_points` (first row per lattice
    cell), except that no-return rows (``hit`` False) are first pulled in to
    ``max_range`` (where their beams end), and cells inside the window are de-duplicated
    with ``mark`` (``[cells]`` uint8, ``== scan_id`` once taken) instead of the hash.
    With ``count``, every return inside ``(min_range, max_range]`` whose cell lies in
    the window adds its label to ``counts`` (as :func:`count_labels_kernel`).

    Returns:
        ``(centres [M, 3], hit [M])``.
    """
    n = points.shape[0]
    nc = counts.shape[1]
    inv = 1.0 / resolution
    out = np.empty((n, 3))
    out_hit = np.empty(n, np.bool_)
    outside = np.empty(n, np.int64)
    keep = np.zeros(n, np.bool_)
    n_out = 0
    # no-returns end at max range: they are keyed (and cast) there
    points = points.copy()
    for i in range(n):
        if hit[i]:
            continue
        dx = points[i, 0] - origin[0]
        dy = points[i, 1] - origin[1]
        dz = points[i, 2] - origin[2]
        r = np.sqrt(dx * dx + dy * dy + dz * dz)
        if r > max_range:
            s = max_range / r
            points[i, 0] = origin[0] + dx * s
            points[i, 1] = origin[1] + dy * s
            points[i, 2] = origin[2] + dz * s
    for i in range(n):
        gx = np.floor((points[i, 0] - lower[0]) * inv)
        gy = np.floor((points[i, 1] - lower[1]) * inv)
        gz = np.floor((points[i, 2] - lower[2]) * inv)
        if not (
            gx >= 0 and gx < shape[0] and gy >= 0 and gy < shape[1] and gz >= 0 and gz < shape[2]
        ):
            outside[n_out] = i
            n_out += 1
            continue
        k = int(gx) * strides[0] + int(gy) * strides[1] + int(gz) * strides[2]
        if count and hit[i]:
            dx = points[i, 0] - origin[0]
            dy = points[i, 1] - origin[1]
            dz = points[i, 2] - origin[2]
            r = np.sqrt(dx * dx + dy * dy + dz * dz)
            if r > min_range and r <= max_range:
                lab = labels[i]
                if counts[k, lab] == 255:
                    for c in range(nc):
                        counts[k, c] = counts[k, c] >> 1
                counts[k, lab] += 1
        if mark[k] != scan_id:
            mark[k] = scan_id
            keep[i] = True
    # points outside the window: de-duplicated on the lattice with the hash
    if n_out:
        c_out, h_out, rows = discretize_points(
            points[outside[:n_out]], hit[outside[:n_out]], lower, resolution
        )
        for j in range(rows.shape[0]):
            keep[outside[rows[j]]] = True
    m = 0
    for i in range(n):
        if not keep[i]:
            continue
        gx = np.floor((points[i, 0] - lower[0]) * inv)
        gy = np.floor((points[i, 1] - lower[1]) * inv)
        gz = np.floor((points[i, 2] - lower[2]) * inv)
        if abs(gx) > 2.0**40 or abs(gy) > 2.0**40 or abs(gz) > 2.0**40:
            out[m, 0] = points[i, 0]
            out[m, 1] = points[i, 1]
            out[m, 2] = points[i, 2]
        else:
            out[m, 0] = lower[0] + (gx + 0.5) * resolution
            out[m, 1] = lower[1] + (gy + 0.5) * resolution
            out[m, 2] = lower[2] + (gz + 0.5) * resolution
        out_hit[m] = hit[i]
        m += 1
    return out[:m], out_hit[:m]


@njit(cache=True, nogil=True)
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
