"""Scan insertion into the 2D log-odds grid, on the x-y projection of every beam.

Per scan, in this order (each cell updated at most once, occupied first):

1. obstacle returns inside the range limits mark their cell occupied;
2. every beam clears the cells under the part of it that runs through the free band
   (:mod:`offroad.mapping.free_band`, the default) or below the ceiling
   (:mod:`offroad.mapping.ceiling`), see :mod:`offroad.mapping.occupancy`. A part cut
   short by the band or ceiling includes its exit cell; the end cell of a truncated beam
   is not cleared (as in OctoMap); ground returns clear their end cell.

Each clearing rule has its own kernel (:func:`insert_scan_2d_band`,
:func:`insert_scan_2d_ceiling`; :func:`insert_scan_2d` picks one), so a first run
compiles only the rule its map uses. Stage 1 and the per-beam preamble are shared.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from offroad.mapping.beams import (
    BEAM_HIT,
    BEAM_TOO_CLOSE,
    BEAM_TRUNCATED,
    beam_length,
    classify_beam,
    truncated_end,
)
from offroad.mapping.blocks import band_beam_2d, block_index, blocks_along
from offroad.mapping.ceiling import (
    add_part,
    ceiling_interval,
    clear_parts,
    collinear_parts,
    direction_key,
)
from offroad.mapping.discretize import cell_centre, take_mark
from offroad.mapping.free_band import band_interval
from offroad.mapping.ground import GROUND, OBSTACLE
from offroad.mapping.hash_table import table_slots
from offroad.mapping.horizon import direction_bin, obstacle_horizon
from offroad.mapping.origins import beam_origin, has_beam_origins
from offroad.mapping.records import (
    N_STATS,
    STAT_ENDPOINT_OUTSIDE,
    STAT_FREE_CELLS,
    STAT_OCC_CELLS,
)
from offroad.mapping.traversal import traverse, update_cell

#: Margin (grid cells) by which the obstacle horizon is taken nearer than computed, so
#: that rounding never starts the walk past an obstacle cell.
_HORIZON_MARGIN = 1e-6


@njit(cache=True, nogil=True)
def mark_occupied(arrays, scan_id, points, hit, cls, origins, grid, model, params, stats):
    """Stage 1: obstacle returns inside the range limits mark their cell occupied.

    Also stamps the cells and blocks holding obstacle returns of this scan (``occ_stamp``,
    ``occ_zmax``, ``blk_stamp``), for the band rule.

    Args:
        arrays: :data:`offroad.mapping.records.Occupancy2DArrays` (modified in place;
            ``changed`` is reset here).
        scan_id: Id of this scan (>= 2).
        points: ``[N, 3]`` float64 endpoints, world frame, metres (all finite).
        hit: ``[N]`` bool, False for no-return rows.
        cls: ``[N]`` int8 return class (:mod:`offroad.mapping.ground`).
        origins: Beam origins, world frame, metres: a ``(x, y, z)`` tuple for the scan,
            or ``[N, 3]``, one per beam (:mod:`offroad.mapping.origins`).
        grid: :data:`offroad.mapping.records.GridArrays` (2D).
        model: :data:`offroad.mapping.records.LogOddsParams`.
        params: :data:`offroad.mapping.records.Clearing2D`.
        stats: ``[N_STATS]`` int64 statistics (modified in place).

    Returns:
        ``(rng, cell, obstacles)``: ``[N]`` beam lengths (metres), ``[N]`` flat index of
        each return's cell (-1: not a return inside the range limits and the grid), and
        the flat indices of the cells holding obstacle returns of this scan.
    """
    logodds = arrays.logodds
    stamp = arrays.stamp
    occ_stamp = arrays.occ_stamp
    occ_zmax = arrays.occ_zmax
    lower = grid.lower
    strides = grid.strides
    arrays.changed[-1] = 0
    n = points.shape[0]
    nx = grid.shape[0]
    ny = grid.shape[1]
    inv = 1.0 / grid.resolution
    blk_ny = blocks_along(ny)
    rng = np.empty(n)
    cell = np.full(n, -1, np.int64)
    obstacles = np.empty(n, np.int64)
    n_obstacles = 0
    for i in range(n):
        r = beam_length(points, i, beam_origin(origins, i))
        rng[i] = r
        if r <= params.min_range or r > params.max_range or not hit[i]:
            continue
        gx = np.floor((points[i, 0] - lower[0]) * inv)
        gy = np.floor((points[i, 1] - lower[1]) * inv)
        if not (gx >= 0.0 and gx < nx and gy >= 0.0 and gy < ny):
            continue
        idx = int(gx) * strides[0] + int(gy) * strides[1]
        cell[i] = idx
        if cls[i] != OBSTACLE:
            continue
        if occ_stamp[idx] != scan_id:
            occ_stamp[idx] = scan_id
            occ_zmax[idx] = points[i, 2]
            arrays.blk_stamp[block_index(int(gx), int(gy), blk_ny)] = scan_id
            obstacles[n_obstacles] = idx
            n_obstacles += 1
        elif points[i, 2] > occ_zmax[idx]:
            occ_zmax[idx] = points[i, 2]
        if stamp[idx] != scan_id:
            update_cell(logodds, stamp, arrays.changed, scan_id, idx, model.l_hit, model)
            stats[STAT_OCC_CELLS] += 1
    return rng, cell, obstacles[:n_obstacles]


@njit(cache=True, nogil=True, inline="always")
def beam_end(stats, points, rng, cell, i, kind, o, params):
    """The end of beam ``i`` (of kind ``kind``, not too close) as the clearing rules see it.

    Returns:
        ``(x, y, z, measured)``: the end (world frame, metres; cut at the maximum range
        for a truncated beam), and whether it is a return inside the grid (a measured
        cell; a return outside is counted in ``stats``).
    """
    if kind == BEAM_TRUNCATED:
        ex, ey, ez = truncated_end(points, i, o, rng[i], params.max_range)
    else:
        ex, ey, ez = points[i, 0], points[i, 1], points[i, 2]
    measured = False
    if kind == BEAM_HIT:
        if cell[i] < 0:
            stats[STAT_ENDPOINT_OUTSIDE] += 1
        else:
            measured = True
    return ex, ey, ez, measured


@njit(cache=True, nogil=True, inline="always")
def aim_at_cell_centre(mark, slot, scan_id, ex, ey, ox, oy, grid, inv):
    """OctoMap-style discretisation of one beam: whether this scan casts it (the first
    beam to take ``slot``), and its x-y direction from its origin ``(ox, oy)`` to the x-y
    centre of its end cell (metres); ``inv`` is ``1 / grid.resolution``."""
    if not take_mark(mark, slot, scan_id):
        return False, 0.0, 0.0
    wx = cell_centre(ex, grid.lower[0], inv, grid.resolution) - ox
    wy = cell_centre(ey, grid.lower[1], inv, grid.resolution) - oy
    return True, wx, wy


@njit(cache=True, nogil=True)
def insert_scan_2d_band(
    arrays, scan_id, points, hit, cls, height, origin, origins, grid, model, params
):
    """Scan insertion with the band rule; arguments and result as :func:`insert_scan_2d`.

    The ground return's beam ends on the ground; a beam stops clearing at the first cell
    holding an obstacle return of this scan that it does not pass entirely above (it
    passes under an overhang there, or through a porous obstacle, or grazes it: the cells
    beyond are not proven free), see :func:`offroad.mapping.free_band.traverse_band_2d`.

    The obstacle horizon is taken from the scan's origin ``origin``, with every obstacle
    cell grown by ``params.origin_spread``: then it holds for a beam from any origin
    within that distance (a point of a cell, seen from an origin moved by ``v``, lies in
    the same direction as the point moved by ``-v`` seen from ``origin``, which is in the
    grown cell, and no nearer than the grown cell).
    """
    stats = np.zeros(N_STATS, np.int64)
    rng, cell, obstacles = mark_occupied(
        arrays, scan_id, points, hit, cls, origins, grid, model, params, stats
    )
    lower = grid.lower
    inv = 1.0 / grid.resolution
    # how near the obstacle returns come in each direction from the sensor
    near = obstacle_horizon(
        obstacles,
        grid.strides[0],
        (origin[0] - lower[0]) * inv,
        (origin[1] - lower[1]) * inv,
        params.origin_spread * inv,
    )
    # the sensor's height above its ground (the mount is rigid over a sweep)
    h0 = origin[2] - params.ground_z
    discretize = arrays.mark.shape[0] > 0
    for i in range(points.shape[0]):
        # (written out here, not through beam_end: in this hot loop the helper's inlined
        # form ran the 2D insert 30% slower)
        r = rng[i]
        kind = classify_beam(stats, r, hit[i], params)
        if kind == BEAM_TOO_CLOSE:
            continue
        o = beam_origin(origins, i)
        ox, oy, oz = o
        if kind == BEAM_TRUNCATED:
            ex, ey, ez = truncated_end(points, i, o, r, params.max_range)
        else:
            ex, ey, ez = points[i, 0], points[i, 1], points[i, 2]
        measured = False
        if kind == BEAM_HIT:
            if cell[i] < 0:
                stats[STAT_ENDPOINT_OUTSIDE] += 1
            else:
                measured = True
        # the clear interval, as fractions of the beam: height above the ground, linear
        # between the sensor's ground and the return's ground (the sensor's ground
        # throughout for unmeasured ends)
        h1 = ez - params.ground_z
        ground = measured and cls[i] == GROUND
        if measured:
            h1 = 0.0 if ground else height[i]
        t0, t1 = band_interval(h0, h1, params.free_height)
        if not t0 < t1:
            continue
        wx = ex - ox
        wy = ey - oy
        if discretize and measured:
            cast, wx, wy = aim_at_cell_centre(
                arrays.mark, 2 * cell[i] + (1 if ground else 0), scan_id, ex, ey, ox, oy, grid, inv
            )
            if not cast:
                continue
        gx0 = (ox - lower[0]) * inv
        gy0 = (oy - lower[1]) * inv
        beam = (gx0, gy0, (ox + wx - lower[0]) * inv, (oy + wy - lower[1]) * inv, oz, ez)
        # the first obstacle return of the scan the part before t0 may meet
        reach = t0 * np.sqrt(wx * wx + wy * wy) * inv
        u_start = (near[direction_bin(wx, wy)] - _HORIZON_MARGIN) / reach if reach > 0.0 else 1.0
        include_end = t1 < 1.0 or ground or (wx == 0.0 and wy == 0.0)
        stats[STAT_FREE_CELLS] += band_beam_2d(
            arrays, scan_id, beam, t0, t1, grid, model, include_end, u_start
        )
    return stats


@njit(cache=True, nogil=True)
def insert_scan_2d_ceiling(
    arrays, scan_id, points, hit, cls, height, origin, origins, grid, model, params
):
    """Scan insertion with the ceiling rule; arguments and result as :func:`insert_scan_2d`.

    Ground returns below the ceiling mark their cell free; every beam clears its x-y
    projection below the ceiling. Beams with the same x-y direction from the origin lie on
    one line, so their parts are merged into disjoint intervals, each traversed once
    (:mod:`offroad.mapping.ceiling`); beams from their own origins (a sweep taken while
    moving) are parallel there, not on one line, and each is traversed by itself.
    ``height`` is not used.
    """
    stats = np.zeros(N_STATS, np.int64)
    rng, cell, _ = mark_occupied(
        arrays, scan_id, points, hit, cls, origins, grid, model, params, stats
    )
    logodds = arrays.logodds
    stamp = arrays.stamp
    n = points.shape[0]
    for i in range(n):  # ground endpoints below the ceiling first
        idx = cell[i]
        if (
            idx >= 0
            and cls[i] == GROUND
            and points[i, 2] <= params.ceiling_z
            and stamp[idx] != scan_id
        ):
            update_cell(logodds, stamp, arrays.changed, scan_id, idx, model.l_miss, model)
            stats[STAT_FREE_CELLS] += 1
    lower = grid.lower
    inv = 1.0 / grid.resolution
    # beams from their own origins are traversed one by one: no collinear parts
    n_parts = 0 if has_beam_origins(origins) else n
    parts = collinear_parts(n_parts, table_slots(n_parts))
    n_used = 0
    discretize = arrays.mark.shape[0] > 0
    for i in range(n):
        kind = classify_beam(stats, rng[i], hit[i], params)
        if kind == BEAM_TOO_CLOSE:
            continue
        o = beam_origin(origins, i)
        ox, oy, oz = o
        ex, ey, ez, measured = beam_end(stats, points, rng, cell, i, kind, o, params)
        t0, t1 = ceiling_interval(oz, ez, params.ceiling_z)
        if not t0 < t1:
            continue
        include_end = t1 < 1.0
        wx = ex - ox
        wy = ey - oy
        if discretize and measured:
            cast, wx, wy = aim_at_cell_centre(
                arrays.mark, 2 * cell[i] + (1 if cls[i] == GROUND else 0), scan_id, ex, ey,
                ox, oy, grid, inv,
            )  # fmt: skip
            if not cast:
                continue
        if (discretize and measured) or (wx == 0.0 and wy == 0.0) or n_parts == 0:
            g_o = ((ox + t0 * wx - lower[0]) * inv, (oy + t0 * wy - lower[1]) * inv, 0.0)
            g_e = ((ox + t1 * wx - lower[0]) * inv, (oy + t1 * wy - lower[1]) * inv, 0.0)
            stats[STAT_FREE_CELLS] += traverse(
                logodds,
                stamp,
                arrays.changed,
                scan_id,
                g_o,
                g_e,
                grid.shape,
                grid.strides,
                model,
                include_end or (wx == 0.0 and wy == 0.0),
                2,
            )
            continue
        length = np.sqrt(wx * wx + wy * wy)
        # the end distance carries the include_end flag in its sign bit (> 0 always)
        part = (
            ox + t0 * wx,
            oy + t0 * wy,
            ox + t1 * wx,
            oy + t1 * wy,
            t0 * length,
            -t1 * length if include_end else t1 * length,
        )
        n_used = add_part(parts, n_used, i, direction_key(wx, wy), part)
    # one traversal per disjoint union of collinear parts
    stats[STAT_FREE_CELLS] += clear_parts(arrays, scan_id, grid, model, parts, n_used)
    return stats


def insert_scan_2d(arrays, scan_id, points, hit, cls, height, origin, origins, grid, model, params):
    """Scan insertion into a 2D log-odds grid, on the x-y projection of every beam, with
    the clearing rule ``params.band`` names (band or ceiling kernel).

    Args:
        arrays: :data:`offroad.mapping.records.Occupancy2DArrays` (modified in place).
            ``mark`` non-empty: OctoMap-style discretisation (one beam per end cell and
            end class, cast to the x-y cell centre); empty: every beam cast exactly.
            ``changed`` receives the cells whose state this scan flipped (reset here).
        scan_id: Id of this scan (>= 2).
        points: ``[N, 3]`` float64 endpoints, world frame, metres (all finite).
        hit: ``[N]`` bool, False for no-return rows.
        cls: ``[N]`` int8 return class (:mod:`offroad.mapping.ground`: ground,
            obstacle, overhead).
        height: ``[N]`` float64 height of each return above its local ground, metres.
        origin: ``[3]`` the scan's sensor origin, world frame, metres.
        origins: Beam origins, world frame, metres: ``[N, 3]``, one per beam (a sweep
            taken while moving, each within ``params.origin_spread`` of ``origin``), or
            the ``(x, y, z)`` tuple of the scan (:mod:`offroad.mapping.origins`).
        grid: :data:`offroad.mapping.records.GridArrays` (2D).
        model: :data:`offroad.mapping.records.LogOddsParams`.
        params: :data:`offroad.mapping.records.Clearing2D`.

    Returns:
        ``[N_STATS]`` int64 statistics (see the ``STAT_*`` constants in
        :mod:`offroad.mapping.records`).
    """
    kernel = insert_scan_2d_band if params.band else insert_scan_2d_ceiling
    return kernel(arrays, scan_id, points, hit, cls, height, origin, origins, grid, model, params)
