"""OctoMap-style scan insertion into a dense 3D log-odds voxel grid.

Per scan (OctoMap ``insertPointCloud``): the end voxels of the returns inside the range
limits get an occupied update first, then every beam clears the voxels it traverses
(exactly, see :mod:`offroad.mapping.traversal`), each voxel at most once per scan. The
surface mode replaces the clearing by a guarded one (:mod:`offroad.mapping.surface3d`).

Either rule gives every voxel the same update whatever the order of the beams, so the
clearing pass takes them by azimuth (:func:`offroad.mapping.beams.azimuth_order`), for
the cache, not in the order of the scan.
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
    in_range,
    truncated_end,
)
from offroad.mapping.label_counts import add_label
from offroad.mapping.origins import beam_origin
from offroad.mapping.records import (
    N_STATS,
    STAT_ENDPOINT_OUTSIDE,
    STAT_FREE_CELLS,
    STAT_OCC_CELLS,
)
from offroad.mapping.surface3d import forget_misses, quantise, record_return, traverse_guarded
from offroad.mapping.traversal import point_cell, traverse, update_cell


@njit(cache=True, nogil=True)
def mark_returns_3d(cells, scan_id, beams, grid, model, limits, counts, stats, surface, record):
    """Occupied update of the end voxels of the returns inside the range limits (pass 1
    of OctoMap's insertion; each voxel once per scan); arguments as in
    :func:`insert_scan_3d`, ``stats`` ``[N_STATS]`` int64 is added to (the returns whose
    end voxel lies outside the grid, here)."""
    points, hit, origins, labels = beams.points, beams.hit, beams.origins, beams.labels
    logodds = cells.logodds
    stamp = cells.stamp
    lower = grid.lower
    shape = grid.shape
    strides = grid.strides
    n = points.shape[0]
    g_e = np.empty(3)
    inv = 1.0 / grid.resolution
    count_labels = counts.shape[0] > 0
    extents = surface[0] if surface is not None else None
    for i in range(n):
        if not hit[i]:
            continue
        if not in_range(points, i, beam_origin(origins, i), limits):
            continue
        for a in range(3):
            g_e[a] = (points[i, a] - lower[a]) * inv
        idx = point_cell(g_e, shape, strides, 3)
        if idx < 0:
            stats[STAT_ENDPOINT_OUTSIDE] += 1
            continue
        if count_labels:
            add_label(counts, idx, labels[i])
        if surface is not None:
            if record:
                record_return(extents, idx, quantise(g_e[0], g_e[1], g_e[2]), scan_id)
            if stamp[idx] != scan_id:
                forget_misses(logodds, extents, idx, scan_id)
        if stamp[idx] != scan_id:
            update_cell(logodds, stamp, None, scan_id, idx, model.l_hit, model)
            stats[STAT_OCC_CELLS] += 1


@njit(cache=True, nogil=True)
def insert_scan_3d(cells, scan_id, beams, grid, model, limits, counts, surface, record):
    """OctoMap-style scan insertion into a dense 3D log-odds grid.

    Args:
        cells: :data:`offroad.mapping.records.LogOddsArrays` (modified in place).
        scan_id: Id of this scan (>= 2).
        beams: :data:`offroad.mapping.records.Beams3D`, the scan's beams.
        grid: :data:`offroad.mapping.records.GridArrays` (3D).
        model: :data:`offroad.mapping.records.LogOddsParams`.
        limits: :data:`offroad.mapping.records.BeamLimits`.
        counts: ``[cells, C]`` uint8 label counts, updated for every return inside max
            range whose end cell is in the grid (empty ``[0, C]`` to skip).
        surface: None for OctoMap's clearing, or ``(extents, guard)`` for the surface
            mode's guarded clearing (:mod:`offroad.mapping.surface3d`).
        record: Whether the returns widen the surface extents
            (:func:`offroad.mapping.surface3d.record_return`; False when the points are
            discretised cell centres, whose extents the discretisation recorded from the
            raw returns). Read only in the surface mode.

    Returns:
        ``[N_STATS]`` int64 statistics (see the ``STAT_*`` constants in
        :mod:`offroad.mapping.records`).
    """
    logodds = cells.logodds
    stamp = cells.stamp
    lower = grid.lower
    shape = grid.shape
    strides = grid.strides
    points, hit, origins, order = beams.points, beams.hit, beams.origins, beams.order
    stats = np.zeros(N_STATS, np.int64)
    n = points.shape[0]
    inv = 1.0 / grid.resolution
    mark_returns_3d(cells, scan_id, beams, grid, model, limits, counts, stats, surface, record)
    # the guarded clearing's scratch: the voxels of one beam at most
    n_held = shape[0] + shape[1] + shape[2] + 1 if surface is not None else 1
    held = np.empty(n_held, np.int64)
    # pass 2: free cells along every beam
    for j in range(n):
        i = order[j]
        o = beam_origin(origins, i)
        r = beam_length(points, i, o)
        kind = classify_beam(stats, r, hit[i], limits)
        if kind == BEAM_TOO_CLOSE:
            continue
        if kind == BEAM_TRUNCATED:
            ex, ey, ez = truncated_end(points, i, o, r, limits.max_range)
        else:
            ex, ey, ez = points[i, 0], points[i, 1], points[i, 2]
        g_o = ((o[0] - lower[0]) * inv, (o[1] - lower[1]) * inv, (o[2] - lower[2]) * inv)
        g_e = ((ex - lower[0]) * inv, (ey - lower[1]) * inv, (ez - lower[2]) * inv)
        if surface is not None:
            stats[STAT_FREE_CELLS] += traverse_guarded(
                cells,
                surface[0],
                scan_id,
                g_o,
                g_e,
                grid,
                model,
                surface[1],
                kind == BEAM_HIT,
                held,
            )
            continue
        stats[STAT_FREE_CELLS] += traverse(
            logodds,
            stamp,
            None,
            scan_id,
            g_o,
            g_e,
            shape,
            strides,
            model,
            False,
            3,
        )
    return stats
