"""Scan insertion into the 2D log-odds grid, on the x-y projection of every beam.

Per scan, in this order (each cell updated at most once, occupied first):

1. obstacle returns inside the range limits mark their cell occupied;
2. every beam clears the cells under the part of it that runs through the free band
   (:mod:`offroad.mapping.free_band`, the default) or below the ceiling
   (:mod:`offroad.mapping.ceiling`), see :mod:`offroad.mapping.occupancy`. A part cut
   short by the band or ceiling includes its exit cell; the end cell of a truncated beam
   is not cleared (as in OctoMap); ground returns clear their end cell.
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
def insert_scan_2d(arrays, scan_id, points, hit, cls, height, origin, grid, model, params):
    """Scan insertion into a 2D log-odds grid, on the x-y projection of every beam.

    Band rule: the ground return's beam ends on the ground; a beam stops clearing at
    the first cell holding an obstacle return of this scan that it does not pass
    entirely above (it passes under an overhang there, or through a porous obstacle, or
    grazes it: the cells beyond are not proven free), see
    :func:`offroad.mapping.free_band.traverse_band_2d`.
    Ceiling rule: ground returns below the ceiling mark their cell free; beams with the
    same x-y direction from the origin lie on one line, so their parts are merged into
    disjoint intervals, each traversed once (:mod:`offroad.mapping.ceiling`).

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
        origin: ``[3]`` sensor origin, world frame, metres.
        grid: :data:`offroad.mapping.records.GridArrays` (2D).
        model: :data:`offroad.mapping.records.LogOddsParams`.
        params: :data:`offroad.mapping.records.Clearing2D`.

    Returns:
        ``[N_STATS]`` int64 statistics (see the ``STAT_*`` constants in
        :mod:`offroad.mapping.records`).
    """
    logodds = arrays.logodds
    stamp = arrays.stamp
    changed = arrays.changed
    mark = arrays.mark
    occ_stamp = arrays.occ_stamp
    occ_zmax = arrays.occ_zmax
    lower = grid.lower
    resolution = grid.resolution
    shape = grid.shape
    strides = grid.strides
    band = params.band
    stats = np.zeros(N_STATS, np.int64)
    changed[-1] = 0
    n = points.shape[0]
    nx = shape[0]
    ny = shape[1]
    inv = 1.0 / resolution
    ox = origin[0]
    oy = origin[1]
    oz = origin[2]
    blk_ny = blocks_along(ny)
    rng = np.empty(n)
    cell = np.full(n, -1, np.int64)
    obstacles = np.empty(n, np.int64)  # the cells holding obstacle returns of this scan
    n_obstacles = 0
    # 1. occupied endpoints
    for i in range(n):
        r = beam_length(points, i, origin)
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
            update_cell(logodds, stamp, changed, scan_id, idx, model.l_hit, model)
            stats[STAT_OCC_CELLS] += 1
    # ceiling rule: ground endpoints first
    if not band:
        for i in range(n):
            idx = cell[i]
            if (
                idx >= 0
                and cls[i] == GROUND
                and points[i, 2] <= params.ceiling_z
                and stamp[idx] != scan_id
            ):
                update_cell(logodds, stamp, changed, scan_id, idx, model.l_miss, model)
                stats[STAT_FREE_CELLS] += 1
    # band rule: how near the obstacle returns come in each direction from the sensor
    gx0 = (ox - lower[0]) * inv
    gy0 = (oy - lower[1]) * inv
    near = obstacle_horizon(obstacles[:n_obstacles], strides[0], gx0, gy0) if band else rng[:0]
    # 2. beams: clear interval [t0, t1] of each (ceiling rule: collected per line first)
    parts = collinear_parts(0 if band else n, 1 if band else table_slots(n))
    n_used = 0
    h0 = oz - params.ground_z
    for i in range(n):
        r = rng[i]
        kind = classify_beam(stats, r, hit[i], params)
        if kind == BEAM_TOO_CLOSE:
            continue
        if kind == BEAM_TRUNCATED:
            ex, ey, ez = truncated_end(points, i, origin, r, params.max_range)
        else:
            ex, ey, ez = points[i, 0], points[i, 1], points[i, 2]
        measured = False
        if kind == BEAM_HIT:
            if cell[i] < 0:
                stats[STAT_ENDPOINT_OUTSIDE] += 1
            else:
                measured = True
        # the clear interval, as fractions of the beam
        if band:
            # height above the ground, linear between the sensor's ground and the
            # return's ground (the sensor's ground throughout for unmeasured ends)
            h1 = ez - params.ground_z
            if measured:
                h1 = 0.0 if cls[i] == GROUND else height[i]
            t0, t1 = band_interval(h0, h1, params.free_height)
        else:
            t0, t1 = ceiling_interval(oz, ez, params.ceiling_z)
        if not t0 < t1:
            continue
        include_end = t1 < 1.0 or (band and measured and cls[i] == GROUND)
        wx = ex - ox
        wy = ey - oy
        if mark.shape[0] > 0 and measured:
            if not take_mark(mark, 2 * cell[i] + (1 if cls[i] == GROUND else 0), scan_id):
                continue
            # cast to the x-y centre of the end cell
            wx = cell_centre(ex, lower[0], inv, resolution) - ox
            wy = cell_centre(ey, lower[1], inv, resolution) - oy
        if band:
            beam = (gx0, gy0, (ox + wx - lower[0]) * inv, (oy + wy - lower[1]) * inv, oz, ez)
            # the first obstacle return of the scan the part before t0 may meet
            reach = t0 * np.sqrt(wx * wx + wy * wy) * inv
            u_start = (
                (near[direction_bin(wx, wy)] - _HORIZON_MARGIN) / reach if reach > 0.0 else 1.0
            )
            stats[STAT_FREE_CELLS] += band_beam_2d(
                arrays,
                scan_id,
                beam,
                t0,
                t1,
                grid,
                model,
                include_end or (wx == 0.0 and wy == 0.0),
                u_start,
            )
            continue
        if (mark.shape[0] > 0 and measured) or (wx == 0.0 and wy == 0.0):
            g_o = ((ox + t0 * wx - lower[0]) * inv, (oy + t0 * wy - lower[1]) * inv, 0.0)
            g_e = ((ox + t1 * wx - lower[0]) * inv, (oy + t1 * wy - lower[1]) * inv, 0.0)
            stats[STAT_FREE_CELLS] += traverse(
                logodds,
                stamp,
                changed,
                scan_id,
                g_o,
                g_e,
                shape,
                strides,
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
    # ceiling rule: one traversal per disjoint union of collinear parts
    stats[STAT_FREE_CELLS] += clear_parts(arrays, scan_id, grid, model, parts, n_used)
    return stats
