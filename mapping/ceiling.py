"""The 2D ceiling rule: every beam clears its x-y projection below a ceiling.

Beams from the sensor with the same x-y direction lie on one line, so their parts below
the ceiling are collected per line (a hash table keyed on the direction), merged into
disjoint intervals, and each interval is traversed once.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from offroad.mapping.hash_table import EMPTY, first_slot, next_slot
from offroad.mapping.horizon import pseudo_angle
from offroad.mapping.traversal import traverse

#: Direction key resolution: beams whose pseudo-angles (see
#: :func:`offroad.mapping.horizon.pseudo_angle`) agree to 1e-10 share one line.
DIRECTION_KEY_SCALE = 1e10

#: Collinear beam parts of one scan, by beam row: ``slot_key``, ``slot_head``
#: ``[n_slots]`` int64, the direction key of each slot and the first part on its line
#: (``EMPTY``: free slot); ``used`` ``[n]`` int64, the slots taken, in order; ``chain``
#: ``[n]`` int64, the next part on the same line (``EMPTY``: none); ``part`` ``[n, 6]``
#: float64, per part its start and end ``x, y`` (metres, world frame), its start distance
#: from the sensor and its end distance (x-y metres), negative when its end cell is
#: cleared too; ``order`` ``[n]`` int64 scratch.
CollinearParts = namedtuple(
    "CollinearParts", ["slot_key", "slot_head", "used", "chain", "part", "order"]
)


@njit(cache=True, nogil=True, inline="always")
def ceiling_interval(oz, ez, ceiling_z):
    """The part of a beam from height ``oz`` to ``ez`` (metres) at or below
    ``ceiling_z``, as fractions ``(t0, t1)`` of the beam (empty: ``not t0 < t1``)."""
    sz = ez - oz
    t0 = 0.0
    t1 = 1.0
    if sz > 0.0:
        t1 = min(1.0, (ceiling_z - oz) / sz)
    elif sz < 0.0:
        t0 = max(0.0, (ceiling_z - oz) / sz)
    elif oz > ceiling_z:
        return 1.0, 0.0
    return t0, t1


@njit(cache=True, nogil=True, inline="always")
def direction_key(wx, wy):
    """int64 key of the x-y direction ``(wx, wy)``, monotone in the azimuth."""
    return np.int64(np.floor(pseudo_angle(wx, wy) * DIRECTION_KEY_SCALE))


@njit(cache=True, nogil=True, inline="always")
def collinear_parts(n, n_slots):
    """An empty :data:`CollinearParts` for up to ``n`` beams in ``n_slots`` slots (a
    power of two, at least ``2 n`` for short probe runs)."""
    return CollinearParts(
        np.empty(n_slots, np.int64),
        np.full(n_slots, EMPTY, np.int64),
        np.empty(n, np.int64),
        np.empty(n, np.int64),
        np.empty((n, 6)),
        np.empty(n, np.int64),
    )


@njit(cache=True, nogil=True, inline="always")
def add_part(parts, n_used, i, key, part):
    """Add the part of beam ``i`` (``(x0, y0, x1, y1, s0, s1)``, see
    :data:`CollinearParts`) to the line of direction ``key``.

    Returns:
        The number of slots taken (``n_used``, plus one for a new line).
    """
    seg = parts.part
    seg[i, 0] = part[0]
    seg[i, 1] = part[1]
    seg[i, 2] = part[2]
    seg[i, 3] = part[3]
    seg[i, 4] = part[4]
    seg[i, 5] = part[5]
    n_slots = parts.slot_key.shape[0]
    h = first_slot(key, n_slots)
    while True:
        if parts.slot_head[h] < 0:
            parts.slot_key[h] = key
            parts.slot_head[h] = i
            parts.chain[i] = EMPTY
            parts.used[n_used] = h
            return n_used + 1
        if parts.slot_key[h] == key:
            parts.chain[i] = parts.slot_head[h]
            parts.slot_head[h] = i
            return n_used
        h = next_slot(h, n_slots)


@njit(cache=True, nogil=True)
def clear_parts(arrays, scan_id, grid, model, parts, n_used):
    """Clear the union of the collected parts, one traversal per disjoint interval of
    each line.

    Args:
        arrays: :data:`offroad.mapping.records.Occupancy2DArrays` (modified in place).
        scan_id: Id of this scan (>= 2).
        grid: :data:`offroad.mapping.records.GridArrays`.
        model: :data:`offroad.mapping.records.LogOddsParams`.
        parts: :data:`CollinearParts`.
        n_used: Slots taken.

    Returns:
        Number of cells updated.
    """
    # the arrays as locals: taking one out of a record per call costs a reference count
    logodds = arrays.logodds
    stamp = arrays.stamp
    changed = arrays.changed
    lower = grid.lower
    shape = grid.shape
    strides = grid.strides
    inv = 1.0 / grid.resolution
    seg = parts.part
    order = parts.order
    slot_head = parts.slot_head
    used = parts.used
    chain = parts.chain
    n_updated = 0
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
            j = chain[j]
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
            g_o = ((seg[a, 0] - lower[0]) * inv, (seg[a, 1] - lower[1]) * inv, 0.0)
            g_e = ((seg[e, 2] - lower[0]) * inv, (seg[e, 3] - lower[1]) * inv, 0.0)
            n_updated += traverse(
                logodds, stamp, changed, scan_id, g_o, g_e, shape, strides, model, e_incl, 2
            )
            if q < m:
                a = order[q]
                e = a
                e_end = abs(seg[a, 5])
                e_incl = seg[a, 5] < 0.0
    return n_updated
