"""OctoMap-style discretisation: one beam per distinct end cell, cast to the cell centre.

OctoMap's ``insertPointCloud(..., discretize=True)`` keeps one point per distinct cell
of the scan and moves it to the cell centre: fewer beams to cast, and free space then
follows the cell centres.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from offroad.mapping.beams import beam_length, in_range, truncated_end
from offroad.mapping.hash_table import first_slot, next_slot, table_slots
from offroad.mapping.label_counts import add_label
from offroad.mapping.origins import beam_origin, keep_origin, kept_origins, origin_buffer
from offroad.mapping.surface3d import quantise, record_return

#: Lattice cells farther out than this (per axis) have no integer key: their rows are kept
#: as they are (the float-to-int64 cast stays exact far below 2**63).
KEY_LIMIT = 2.0**40

#: Multipliers of the spatial hash of a lattice cell (Teschner et al., 2003, "Optimized
#: spatial hashing for collision detection of deformable objects"): large primes, one per
#: axis, combined with xor.
_PRIME_X = np.int64(73856093)
_PRIME_Y = np.int64(19349663)
_PRIME_Z = np.int64(83492791)


@njit(cache=True, nogil=True, inline="always")
def lattice_cell(points, i, lower, inv):
    """Lattice cell ``(gx, gy, gz)`` (floats, floored) of row ``i`` of ``[N, 3]``
    ``points`` (metres) on the lattice of minimum corner ``lower`` and ``1 / inv``
    metres per cell."""
    return (
        np.floor((points[i, 0] - lower[0]) * inv),
        np.floor((points[i, 1] - lower[1]) * inv),
        np.floor((points[i, 2] - lower[2]) * inv),
    )


@njit(cache=True, nogil=True, inline="always")
def cell_centre(v, lower, inv, resolution):
    """Centre (metres) of the lattice cell holding coordinate ``v`` along one axis."""
    return lower + (np.floor((v - lower) * inv) + 0.5) * resolution


@njit(cache=True, nogil=True, inline="always")
def take_mark(mark, k, scan_id):
    """Whether this scan takes slot ``k`` of ``mark`` first (then it is marked with
    ``scan_id``), so that one beam per slot is cast."""
    if mark[k] == scan_id:
        return False
    mark[k] = scan_id
    return True


@njit(cache=True, nogil=True)
def discretize_points(points, hit, lower, resolution):
    """OctoMap's ``discretize``: one point per distinct cell, moved to the cell centre.

    Cells are keyed on the infinite lattice of ``lower`` and ``resolution`` (so points
    outside the grid are de-duplicated too). The first row of each cell is kept, with its
    ``hit`` flag. Rows too far out for an integer key (:data:`KEY_LIMIT`) are kept as
    they are.

    Args:
        points: ``[N, 3]`` float64, metres (world frame).
        hit: ``[N]`` bool.
        lower: ``[3]`` lattice minimum corner, metres.
        resolution: Lattice cell edge, metres.

    Returns:
        ``(centres [M, 3], hit [M], rows [M])``: the kept rows' cell centres, flags and
        indices into the input.
    """
    n = points.shape[0]
    n_slots = table_slots(n)
    keys = np.empty((n_slots, 3), np.int64)
    used = np.zeros(n_slots, np.bool_)
    out = np.empty((n, 3))
    out_hit = np.empty(n, np.bool_)
    rows = np.empty(n, np.int64)
    m = 0
    inv = 1.0 / resolution
    for i in range(n):
        gx, gy, gz = lattice_cell(points, i, lower, inv)
        if abs(gx) > KEY_LIMIT or abs(gy) > KEY_LIMIT or abs(gz) > KEY_LIMIT:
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
        h = first_slot((kx * _PRIME_X) ^ (ky * _PRIME_Y) ^ (kz * _PRIME_Z), n_slots)
        fresh = True
        while used[h]:
            if keys[h, 0] == kx and keys[h, 1] == ky and keys[h, 2] == kz:
                fresh = False
                break
            h = next_slot(h, n_slots)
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
def _beam_ends(points, hit, origins, limits):
    """``[N, 3]`` beam ends: ``points`` with the no-return rows (``hit`` False) beyond
    ``limits.max_range`` pulled in to it along their beams (metres, the frame of
    ``points``). A copy; ``points`` itself where no row needs it (rebinding an array inside
    the caller's loops would slow them)."""
    n = points.shape[0]
    first = n
    for i in range(n):
        if not hit[i] and beam_length(points, i, beam_origin(origins, i)) > limits.max_range:
            first = i
            break
    ends = points.copy() if first < n else points
    for i in range(first, n):
        if hit[i]:
            continue
        o = beam_origin(origins, i)
        r = beam_length(ends, i, o)
        if r > limits.max_range:
            ends[i, 0], ends[i, 1], ends[i, 2] = truncated_end(ends, i, o, r, limits.max_range)
    return ends


@njit(cache=True, nogil=True)
def _window_cells(points, grid, quantised):
    """Per row of ``[N, 3]`` ``points`` (metres): the flat index of its cell in the window
    of ``grid`` (:data:`offroad.mapping.records.GridArrays`; -1 outside) and, where
    ``quantised`` is set, its packed offsets in the cell
    (:func:`offroad.mapping.surface3d.quantise`). A loop without a branch, apart from the
    discretisation's: LLVM vectorises it."""
    lower, shape, strides = grid.lower, grid.shape, grid.strides
    inv = 1.0 / grid.resolution
    n = points.shape[0]
    cells = np.empty(n, np.int64)
    q = np.empty(n if quantised else 0, np.int64)
    for i in range(n):
        x = (points[i, 0] - lower[0]) * inv
        y = (points[i, 1] - lower[1]) * inv
        z = (points[i, 2] - lower[2]) * inv
        gx, gy, gz = np.floor(x), np.floor(y), np.floor(z)
        inside = (
            (gx >= 0) & (gx < shape[0]) & (gy >= 0) & (gy < shape[1]) & (gz >= 0) & (gz < shape[2])
        )
        k = int(gx) * strides[0] + int(gy) * strides[1] + int(gz) * strides[2]
        cells[i] = k if inside else -1
        if quantised:
            q[i] = quantise(x, y, z)
    return cells, q


@njit(cache=True, nogil=True)
def discretize_scan_3d(points, hit, labels, origins, grid, limits, mark, scan_id, counts, record):
    """:func:`discretize_points` for a 3D window, with the label counting in the same pass.

    The same points are kept as by :func:`discretize_points` (first row per lattice
    cell), except that no-return rows (``hit`` False) are first pulled in to
    ``max_range`` (where their beams end), and cells inside the window are de-duplicated
    with ``mark`` instead of the hash.

    Args:
        points: ``[N, 3]`` float64 endpoints, world frame, metres (all finite).
        hit: ``[N]`` bool, False for no-return rows.
        labels: ``[N]`` int64 label ids (used only when ``counts`` is not empty).
        origins: Beam origins, world frame, metres: a ``(x, y, z)`` tuple for the scan,
            or ``[N, 3]``, one per beam (:mod:`offroad.mapping.origins`).
        grid: :data:`offroad.mapping.records.GridArrays` of the window.
        limits: :data:`offroad.mapping.records.BeamLimits`.
        mark: ``[cells]`` uint8, ``== scan_id`` on the cells already taken (modified).
        scan_id: Id of this scan (>= 2).
        counts: ``[cells, C]`` uint8 label counts: every return inside ``(min_range,
            max_range]`` whose cell lies in the window adds its label (empty ``[0, C]``
            to skip).
        record: None, or the surface extents (``[cells * EXTENT_BYTES]`` uint8): those
            returns also widen them (:func:`offroad.mapping.surface3d.record_return`).

    Returns:
        ``(centres [M, 3], hit [M], origins)``: ``origins`` the kept beams' rows of
        ``origins`` (``[M, 3]``: each cell's beam is cast from the origin of the first
        beam that ended in it), or the tuple itself with one origin for the scan.
    """
    lower = grid.lower
    resolution = grid.resolution
    count = counts.shape[0] > 0
    n = points.shape[0]
    inv = 1.0 / resolution
    out = np.empty((n, 3))
    out_hit = np.empty(n, np.bool_)
    outside = np.empty(n, np.int64)
    keep = np.zeros(n, np.bool_)
    n_out = 0
    # no-returns end at max range: they are keyed (and cast) there (a copy only where
    # one needs it: a scan of returns is read in place)
    points = _beam_ends(points, hit, origins, limits)
    cells, q = _window_cells(points, grid, record is not None)
    for i in range(n):
        k = cells[i]
        if k < 0:
            outside[n_out] = i
            n_out += 1
            continue
        if (
            (count or record is not None)
            and hit[i]
            and in_range(points, i, beam_origin(origins, i), limits)
        ):
            if count:
                add_label(counts, k, labels[i])
            if record is not None:
                record_return(record, k, q[i], scan_id)
        keep[i] = take_mark(mark, k, scan_id)
    # points outside the window: de-duplicated on the lattice with the hash
    if n_out:
        c_out, h_out, rows = discretize_points(
            points[outside[:n_out]], hit[outside[:n_out]], lower, resolution
        )
        for j in range(rows.shape[0]):
            keep[outside[rows[j]]] = True
    out_o = origin_buffer(origins, n)
    m = 0
    for i in range(n):
        if not keep[i]:
            continue
        keep_origin(out_o, m, origins, i)
        gx, gy, gz = lattice_cell(points, i, lower, inv)
        if abs(gx) > KEY_LIMIT or abs(gy) > KEY_LIMIT or abs(gz) > KEY_LIMIT:
            out[m, 0] = points[i, 0]
            out[m, 1] = points[i, 1]
            out[m, 2] = points[i, 2]
        else:
            out[m, 0] = lower[0] + (gx + 0.5) * resolution
            out[m, 1] = lower[1] + (gy + 0.5) * resolution
            out[m, 2] = lower[2] + (gz + 0.5) * resolution
        out_hit[m] = hit[i]
        m += 1
    return out[:m], out_hit[:m], kept_origins(out_o, m, origins)
