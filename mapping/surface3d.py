"""Surface-preserving scan insertion into the 3D log-odds voxel grid.

OctoMap's update (:mod:`offroad.mapping.insert3d`) lets every beam clear every voxel it
crosses. With a sparse LiDAR that loses most of the ground: the beams to the far rings
pass a few decimetres above the ground, through the 0.5 m voxels that hold the surface,
and clear them; voxels that an object fills only in part (rock and trunk edges) lose to
the beams that pass beside the object. A miss is evidence only for the part of a voxel
the beam went through, so this update keeps, per voxel, the box spanned by its returns
(the *surface extent*) and clears an occupied voxel only with a beam that passes
through that box:

1. **Extents.** Every return inside the range limits widens the extent of its voxel
   (stored in 1/256 of a voxel per axis, see :func:`quantise` and
   :func:`record_return`), in the pass that reads the raw returns: the discretisation,
   or the occupied update.
2. **Occupied endpoints** as in OctoMap (once per scan, occupied wins).
3. **Guarded clearing.** A beam clears a free or unknown voxel as in OctoMap. It clears
   an occupied voxel only where it passes through the voxel's extent widened by
   ``margin`` (the range noise), and not within ``protect`` voxels (Chebyshev) of its
   own return, where a grazing beam runs within the margin of the surface it ends on.

A voxel's first return forgets the misses before it (:func:`forget_misses`): they
could not be checked against a box. A voxel keeps its extent when it falls to free, so
a stray return there later does not make it occupied at once.

Dynamic clearing is kept: a beam that now passes through where an object's returns
were (the object moved away) clears it, as in OctoMap.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from offroad.mapping.traversal import advance, update_cell, walk_start

#: Bytes of one voxel's record: per axis ``255 - lowest`` and ``highest`` quantised
#: offset of its returns in the voxel (``floor(256 * u)``, ``u`` in ``[0, 1)``; all zero:
#: no returns, so a zeroed array is empty and widening is a maximum on every byte), then
#: the discretisation's mark (:data:`MARK_BYTE`) and the id of the scan that brought the
#: voxel's first return (:data:`FIRST_BYTE`). One record per voxel, 8 bytes: the
#: discretisation reads and writes one cache line per return.
EXTENT_BYTES = 8
MARK_BYTE = 6
FIRST_BYTE = 7

#: The clearing guard of the surface mode, in grid units: ``margin`` float64, the
#: widening of an extent on every side (voxels); ``protect`` int64, beams do not clear
#: occupied voxels within this Chebyshev distance (voxels) of their own return.
SurfaceGuard = namedtuple("SurfaceGuard", ["margin", "protect"])


def surface_guard(margin_m: float, protect_voxels: int, resolution: float) -> SurfaceGuard:
    """:data:`SurfaceGuard` from a margin in metres and a protection radius in voxels."""
    return SurfaceGuard(float(margin_m) / float(resolution), np.int64(protect_voxels))


@njit(cache=True, nogil=True, inline="always")
def has_extent(extents, base):
    """Whether the record at byte ``base`` holds returns (every axis is widened at
    once, so the x bounds tell)."""
    return np.int64(extents[base]) + np.int64(extents[base + 1]) >= 255


@njit(cache=True, nogil=True, inline="always")
def quantise(gx, gy, gz):
    """The quantised offsets of a return at grid coordinates ``(gx, gy, gz)`` (each
    ``>= 0``) in its voxel, ``floor(256 u)`` per axis, packed as ``x | y << 8 | z << 16``.
    ``floor(256 g) mod 256`` is ``floor(256 (g - floor(g)))`` exactly: the difference and
    the scaling by a power of two are exact in floating point."""
    return (
        (np.int64(gx * 256.0) & 255)
        | ((np.int64(gy * 256.0) & 255) << 8)
        | ((np.int64(gz * 256.0) & 255) << 16)
    )


@njit(cache=True, nogil=True, inline="always")
def widen_axis(extents, base, axis, q):
    """Widen the extent at byte ``base`` along ``axis`` to the quantised offset ``q`` in
    ``[0, 256)`` of a return."""
    extents[base + 2 * axis] = max(np.int64(extents[base + 2 * axis]), 255 - q)
    extents[base + 2 * axis + 1] = max(np.int64(extents[base + 2 * axis + 1]), q)


@njit(cache=True, nogil=True, inline="always")
def record_return(extents, idx, q, scan_id):
    """Widen the extent of voxel ``idx`` to a return at the packed quantised offsets
    ``q`` in it (:func:`quantise`); a first return (the extent was empty) is marked with
    ``scan_id`` (:func:`forget_misses` reads the mark)."""
    base = idx * EXTENT_BYTES
    if not has_extent(extents, base):
        extents[base + FIRST_BYTE] = scan_id
    widen_axis(extents, base, 0, q & 255)
    widen_axis(extents, base, 1, (q >> 8) & 255)
    widen_axis(extents, base, 2, (q >> 16) & 255)


@njit(cache=True, nogil=True, inline="always")
def forget_misses(logodds, extents, idx, scan_id):
    """Before the occupied update of voxel ``idx``: if this scan brought its first
    return, forget the misses before it. They cleared a voxel that holds a surface
    without a box to check them against, as the beams passing above the ground between
    the rings do. Its log-odds is raised to at least 0 (unknown), so the update makes it
    occupied."""
    if extents[idx * EXTENT_BYTES + FIRST_BYTE] == scan_id and logodds[idx] < 0.0:
        logodds[idx] = 0.0


@njit(cache=True, nogil=True, inline="always")
def slab(g0, d, inv_d, lo, hi, t0, t1):
    """Narrow ``[t0, t1]`` to where ``g0 + t d`` lies in ``[lo, hi]`` along one axis
    (empty: ``t0 > t1``)."""
    if d == 0.0:
        if g0 < lo or g0 > hi:
            return 1.0, 0.0
        return t0, t1
    ta = (lo - g0) * inv_d
    tb = (hi - g0) * inv_d
    if ta > tb:
        ta, tb = tb, ta
    return max(t0, ta), min(t1, tb)


@njit(cache=True, nogil=True, inline="always")
def extent_bounds(extents, base, axis, c, margin):
    """Lower and upper bound (grid coordinates) along ``axis`` of the part of cell ``c``
    (along it) that the extent at byte ``base``, widened by ``margin`` voxels, covers."""
    lo = (255 - np.int64(extents[base + 2 * axis])) * (1.0 / 256.0) - margin
    hi = (np.int64(extents[base + 2 * axis + 1]) + 1) * (1.0 / 256.0) + margin
    return c + max(lo, 0.0), c + min(hi, 1.0)


@njit(cache=True, nogil=True, inline="always")
def crosses_extent(extents, idx, cx, cy, cz, g_o, d, inv_d, margin):
    """Whether the segment ``g_o + t d``, ``t`` in ``[0, 1]`` (grid coordinates), passes
    through the extent of voxel ``idx`` (cell ``(cx, cy, cz)``), widened by ``margin``
    voxels, inside the voxel. A voxel without an extent counts as crossed (nothing is
    known about its inside). The z slab is tested first: it rejects the beams passing
    over the ground."""
    base = idx * EXTENT_BYTES
    if not has_extent(extents, base):
        return True
    lo, hi = extent_bounds(extents, base, 2, cz, margin)
    t0, t1 = slab(g_o[2], d[2], inv_d[2], lo, hi, 0.0, 1.0)
    if t0 > t1:
        return False
    lo, hi = extent_bounds(extents, base, 0, cx, margin)
    t0, t1 = slab(g_o[0], d[0], inv_d[0], lo, hi, t0, t1)
    if t0 > t1:
        return False
    lo, hi = extent_bounds(extents, base, 1, cy, margin)
    t0, t1 = slab(g_o[1], d[1], inv_d[1], lo, hi, t0, t1)
    return t0 <= t1


@njit(cache=True, nogil=True, inline="always")
def beyond_protect(ax, ay, az, protect):
    """Whether the walk's current cell lies farther than ``protect`` voxels (Chebyshev;
    -1: everywhere) from its last cell: some axis has more steps left (see
    :func:`offroad.mapping.traversal.axis_walk`)."""
    return max(ax[3], max(ay[3], az[3])) > protect


@njit(cache=True, nogil=True, inline="always")
def traverse_guarded(cells, extents, scan_id, g_o, g_e, grid, model, guard, has_return, held):
    """Guarded free-space update of the voxels of one beam, grid coordinates.

    The walk updates the free and unknown voxels as OctoMap does and keeps aside
    (``held``) the occupied ones that lie farther than ``guard.protect`` voxels from a
    return it ends in; they are then cleared only where the beam crosses their extent. A beam
    meets each voxel once, so the order does not change the result, and the walk's loop
    stays as small as OctoMap's.

    Args:
        cells: :data:`offroad.mapping.records.LogOddsArrays` (modified in place).
        extents: ``[cells * EXTENT_BYTES]`` uint8 surface extents.
        scan_id: Id of this scan (>= 2).
        g_o, g_e: Beam start and end, ``(x, y, z)`` grid coordinates.
        grid: :data:`offroad.mapping.records.GridArrays` (3D).
        model: :data:`offroad.mapping.records.LogOddsParams`.
        guard: :data:`SurfaceGuard`.
        has_return: Whether the beam ends in a return (``guard.protect`` then applies
            around its end cell). As in OctoMap, the end cell of a beam is not cleared
            unless the grid clips the beam.
        held: Scratch, ``[nx + ny + nz + 1]`` int64.

    Returns:
        Number of voxels updated.
    """
    logodds = cells.logodds
    stamp = cells.stamp
    strides = grid.strides
    n_steps, idx, ax, ay, az, include_end, end_inside = walk_start(
        g_o, g_e, grid.shape, strides, False, 3
    )
    if n_steps < 0:
        return 0
    protect = guard.protect if has_return and end_inside else -1
    n_updated = 0
    n_held = 0
    for _ in range(n_steps):
        if stamp[idx] != scan_id:
            if stamp[idx] != 0 and logodds[idx] > model.l_occ:
                if beyond_protect(ax, ay, az, protect):
                    held[n_held] = idx
                    n_held += 1
            else:
                update_cell(logodds, stamp, None, scan_id, idx, model.l_miss, model)
                n_updated += 1
        idx, ax, ay, az = advance(idx, ax, ay, az, 3)
    if include_end and stamp[idx] != scan_id:
        if stamp[idx] != 0 and logodds[idx] > model.l_occ:
            if beyond_protect(ax, ay, az, protect):
                held[n_held] = idx
                n_held += 1
        else:
            update_cell(logodds, stamp, None, scan_id, idx, model.l_miss, model)
            n_updated += 1
    if n_held == 0:
        return n_updated
    d = (g_e[0] - g_o[0], g_e[1] - g_o[1], g_e[2] - g_o[2])
    inv_d = (
        1.0 / d[0] if d[0] != 0.0 else 0.0,
        1.0 / d[1] if d[1] != 0.0 else 0.0,
        1.0 / d[2] if d[2] != 0.0 else 0.0,
    )
    for k in range(n_held):
        idx = held[k]
        cx = idx // strides[0]
        cy = (idx - cx * strides[0]) // strides[1]
        cz = idx - cx * strides[0] - cy * strides[1]
        if crosses_extent(extents, idx, cx, cy, cz, g_o, d, inv_d, guard.margin):
            update_cell(logodds, stamp, None, scan_id, idx, model.l_miss, model)
            n_updated += 1
    return n_updated
