"""The 2D free-band rule: a beam proves a cell free only where it runs near the ground.

A beam passing a cell at height ``h`` above the ground shows only that nothing standing
there reaches up to ``h``, so it clears a cell only where ``|h| <= free_height`` (see
:mod:`offroad.mapping.occupancy`), and never beyond an obstacle return of the scan that it
passes under, through or by (nothing beyond is proven free).
"""

from __future__ import annotations

from numba import njit

from offroad.mapping.traversal import NO_AXIS, advance, axis_walk, cell_of, clip_axis, update_cell


@njit(cache=True, nogil=True, inline="always")
def band_interval(h0, h1, free_height):
    """The part of a beam within the free band, as fractions of the beam.

    Args:
        h0, h1: Height of the beam above the ground at its start and end, metres (the
            height is linear along the beam).
        free_height: Half-width of the free band, metres.

    Returns:
        ``(t0, t1)``, empty (``not t0 < t1``) where the beam never enters the band.
    """
    dh = h1 - h0
    if dh == 0.0:
        if abs(h0) > free_height:
            return 1.0, 0.0
        return 0.0, 1.0
    ta = (-free_height - h0) / dh
    tb = (free_height - h0) / dh
    if ta > tb:
        ta, tb = tb, ta
    return max(ta, 0.0), min(tb, 1.0)


@njit(cache=True, nogil=True)
def traverse_band_2d(arrays, scan_id, beam, s0, grid, model, include_end):
    """Free-space update of the part ``t >= s0`` of a 2D segment, stopping under obstacles.

    The segment runs from ``(x0, y0)`` (``t = 0``, the sensor) to ``(x1, y1)`` (``t =
    1``); its height goes linearly from ``z0`` to ``z1``. The traversal starts at the
    origin, updates only the cells it meets at ``t >= s0``, and stops at the first cell
    holding an obstacle return of this scan (``occ_stamp == scan_id``) that it does not
    pass entirely above (``z <= occ_zmax`` somewhere in the cell): under or through an
    obstacle, nothing beyond is proven free.

    Args:
        arrays: :data:`offroad.mapping.records.Occupancy2DArrays` (modified in place;
            ``changed`` lists the cells whose state flipped).
        scan_id: Id of this scan (>= 2).
        beam: ``(x0, y0, x1, y1, z0, z1)``: x-y in grid coordinates, z in metres (world).
        s0: Cells met before this fraction of the segment are not updated.
        grid: :data:`offroad.mapping.records.GridArrays`.
        model: :data:`offroad.mapping.records.LogOddsParams`; cells get ``l_miss``.
        include_end: Whether the end cell is updated too (the exit cell of a segment
            clipped by the grid always is).

    Returns:
        ``(cells updated, stopped)``.
    """
    ox, oy, ex, ey, z_origin, z_end = beam
    strides = grid.strides
    nx = grid.shape[0]
    ny = grid.shape[1]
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
        t0, t1 = clip_axis(ox, dx, ix, nx, 0.0, 1.0)
        t0, t1 = clip_axis(oy, dy, iy, ny, t0, t1)
        if t0 > t1:
            return 0, False
        if t1 < 1.0:
            include_end = True
            t_end = t1
            ex, ey = ox + t1 * dx, oy + t1 * dy
        if t0 > 0.0:
            t_in = t0
    cx = cell_of(ox + t_in * dx, nx)
    cy = cell_of(oy + t_in * dy, ny)
    ax = axis_walk(ox, dx, ix, cx, cell_of(ex, nx), strides[0])
    ay = axis_walk(oy, dy, iy, cy, cell_of(ey, ny), strides[1])
    idx = cx * strides[0] + cy * strides[1]
    n_updated = 0
    last = ax[3] + ay[3]
    for step in range(last + 1):
        t_out = min(ax[1], ay[1]) if step < last else t_end
        if arrays.occ_stamp[idx] == scan_id:
            if min(z_origin + t_in * dz, z_origin + t_out * dz) <= arrays.occ_zmax[idx]:
                return n_updated, True
        elif (
            (t_out > s0 or s0 <= 0.0)
            and (step < last or include_end)
            and arrays.stamp[idx] != scan_id
        ):
            update_cell(
                arrays.logodds, arrays.stamp, arrays.changed, scan_id, idx, model.l_miss, model
            )
            n_updated += 1
        if step == last:
            break
        t_in = t_out
        idx, ax, ay, _ = advance(idx, ax, ay, NO_AXIS, 2)
    return n_updated, False
