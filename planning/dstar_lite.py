"""D* Lite (Koenig & Likhachev 2002, optimized version) for replanning on a changing costmap.

Same graph and move model as :mod:`offroad.planning.astar`: entering cell ``v`` costs
``resolution * step * (1 + w * cost[v])`` with ``step`` 1 or ``sqrt(2)`` (1 in
``unit_diagonal`` mode), non-finite cost = impassable, and without ``corner_cutting`` a
diagonal move needs both side cells passable. The search runs from the goal towards the
start, so after a local cost change only the affected part of the cost-to-goal field is
repaired, and a moving start only shifts the priority offset ``km``.

The heuristic is the octile distance times ``resolution * (1 + w * cost_floor)``; every cost
ever given must be ``>= cost_floor`` (default 0) so that it stays admissible.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from offroad.mapping.grid import GridSpec
from offroad.mapping.serial import Serialized, serialized
from offroad.planning.astar import SQRT2, AStarPlanner
from offroad.planning.costs import validate_cost
from offroad.planning.endpoints import cells_to_world, check_cell, resolve_endpoint, world_to_cell
from offroad.planning.radix_heap import _ctlz, _cttz, bits_float, float_bits
from offroad.planning.result import PlanResult

_DX = (-1, -1, -1, 0, 0, 1, 1, 1)
_DY = (-1, 0, 1, -1, 1, -1, 0, 1)


# ---------------------------------------------------------------- lazy radix queue
# Entries (k1, k2, node) are pushed whenever a cell becomes or stays inconsistent and are
# never removed in place: a popped entry is stale if the cell is consistent or its
# min(g, rhs) is no longer the entry's k2 (every such change pushed a fresh entry).
#
# Within one ComputeShortestPath the popped k1 never decreases (consistent heuristic), so
# the queue is a radix heap on k1's bit pattern (:mod:`offroad.planning.radix_heap`). Entries with
# equal k1 (bucket 0) pop in any order: expanding a cell out of k2 order can only use a
# neighbour's g that a tied, not yet processed cell will still correct, and the correction
# re-queues the cell at the same k1, which is processed before the search stops (it stops
# only above the start's k1). Pushes between searches (cost changes, a moved start) may lie
# below the last popped key; they set ``dirty``, and the next search first refiles every
# entry against the new minimum.
#
# The queue ``q`` is a tuple of pool arrays: ``qkey`` int64 (k1 bits), ``qk2`` float64,
# ``qnode`` int32 and ``qnxt`` int32 (bucket links and free list); ``qhead`` int64[65]
# bucket heads (-1 empty); ``qm`` int64[7] = (bucket mask, free head, top, last popped
# key bits, entries, dirty, compactions so far).
_Q_MASK, _Q_FREE, _Q_TOP, _Q_LAST, _Q_COUNT, _Q_DIRTY, _Q_COMPACTIONS = range(7)


@njit(cache=True)
def _q_new(cap):
    """An empty priority queue with room for ``cap`` entries: ``(keys as ordered int64
    bits, second keys, nodes, next links, 65 bucket heads, 7 counters)`` (see the
    ``_Q_*`` indices of the counters)."""
    head = np.full(65, -1, np.int64)
    qm = np.zeros(7, np.int64)
    qm[_Q_FREE] = -1
    return (
        np.empty(cap, np.int64),
        np.empty(cap),
        np.empty(cap, np.int32),
        np.empty(cap, np.int32),
        head,
        qm,
    )


@njit(cache=True)
def _q_file(qkey, qnxt, qhead, qm, e, last):
    """Link entry ``e`` into its bucket relative to ``last`` (below ``last``: bucket 0)."""
    kb = qkey[e]
    if kb > last:
        b = 64 - _ctlz(kb ^ last)
        qm[_Q_MASK] |= np.int64(1) << (b - 1)
    else:
        b = 0
    qnxt[e] = qhead[b]
    qhead[b] = e


@njit(cache=True)
def _q_push(q, a1, a2, n):
    """Queue cell ``n`` with key ``(a1, a2)``; the caller keeps ``top < cap``."""
    qkey, qk2, qnode, qnxt, qhead, qm = q
    e = qm[_Q_FREE]
    if e >= 0:
        qm[_Q_FREE] = qnxt[e]
    else:
        e = qm[_Q_TOP]
        qm[_Q_TOP] = e + 1
    kb = float_bits(a1)
    qkey[e] = kb
    qk2[e] = a2
    qnode[e] = n
    last = qm[_Q_LAST]
    if kb < last:
        qm[_Q_DIRTY] = 1
    _q_file(qkey, qnxt, qhead, qm, e, last)
    qm[_Q_COUNT] += 1


@njit(cache=True)
def _q_pop(q):
    """Unlink an entry with the smallest k1 (queue not empty) and return its index; its
    key, k2 and node stay readable until the next push."""
    qkey, qk2, qnode, qnxt, qhead, qm = q
    if qhead[0] < 0:
        mask = qm[_Q_MASK]
        i = _cttz(mask) + 1
        e = qhead[i]
        mn = qkey[e]
        e = qnxt[e]
        while e >= 0:
            if qkey[e] < mn:
                mn = qkey[e]
            e = qnxt[e]
        qm[_Q_LAST] = mn
        e = qhead[i]
        qhead[i] = -1
        qm[_Q_MASK] = mask & ~(np.int64(1) << (i - 1))
        while e >= 0:
            x = qnxt[e]
            _q_file(qkey, qnxt, qhead, qm, e, mn)
            e = x
    e = qhead[0]
    qhead[0] = qnxt[e]
    qnxt[e] = qm[_Q_FREE]
    qm[_Q_FREE] = e
    qm[_Q_COUNT] -= 1
    return e


@njit(cache=True)
def _q_rebuild(q):
    """Refile every entry against the smallest key (after pushes below the last pop)."""
    qkey, qk2, qnode, qnxt, qhead, qm = q
    chain = -1
    mn = np.int64(0x7FFFFFFFFFFFFFFF)
    for b in range(65):
        e = qhead[b]
        qhead[b] = -1
        while e >= 0:
            x = qnxt[e]
            if qkey[e] < mn:
                mn = qkey[e]
            qnxt[e] = chain
            chain = e
            e = x
    qm[_Q_MASK] = 0
    qm[_Q_DIRTY] = 0
    if chain < 0:
        return
    qm[_Q_LAST] = mn
    e = chain
    while e >= 0:
        x = qnxt[e]
        _q_file(qkey, qnxt, qhead, qm, e, mn)
        e = x


@njit(cache=True)
def _h(ux, uy, stx, sty, diag_step, h_scale):
    """Octile distance from cell ``(ux, uy)`` to the start ``(stx, sty)``, in cells,
    scaled by ``h_scale`` (``diag_step``: cost of a diagonal move, in straight moves)."""
    ax = abs(ux - stx)
    ay = abs(uy - sty)
    if ax > ay:
        return h_scale * (ax + (diag_step - 1.0) * ay)
    return h_scale * (ay + (diag_step - 1.0) * ax)


@njit(cache=True)
def _compact(q, g, rhs, mark, w, stx, sty, km, diag_step, h_scale):
    """Keep one entry, with its current key, per inconsistent cell (pool full of stale
    entries); ``mark`` must be clear and is left clear."""
    qkey, qk2, qnode, qnxt, qhead, qm = q
    keep = np.empty(qm[_Q_COUNT], np.int64)
    n = 0
    for b in range(65):
        e = qhead[b]
        qhead[b] = -1
        while e >= 0:
            u = qnode[e]
            if g[u] != rhs[u] and mark[u] == 0:
                mark[u] = 1
                keep[n] = u
                n += 1
            e = qnxt[e]
    qm[_Q_MASK] = 0
    qm[_Q_FREE] = -1
    qm[_Q_TOP] = 0
    qm[_Q_COUNT] = 0
    qm[_Q_LAST] = 0
    qm[_Q_DIRTY] = 0
    qm[_Q_COMPACTIONS] += 1
    for i in range(n):
        u = keep[i]
        mark[u] = 0
        _update_vertex(u, w, g, rhs, q, stx, sty, km, diag_step, h_scale)  # u is inconsistent
    _q_rebuild(q)


# ---------------------------------------------------------------- D* Lite core
# Every array is over the padded grid (one border cell around the map, flat index
# (ix + 1) * w + iy + 1 with w = ny + 2). ``ce`` holds the cost of entering each cell,
# ``resolution * (1 + w * cost)``, inf where impassable and on the border; ``border`` is 1 on
# the border, whose cells are never queued or repaired.
@njit(cache=True)
def _moves(w):
    """Per move k (8-neighbourhood): flat offset, x part of the offset, y part, step."""
    off = np.empty(8, np.int64)
    offx = np.empty(8, np.int64)
    offy = np.empty(8, np.int64)
    diag = np.empty(8, np.bool_)
    k = 0
    for dx in range(-1, 2):
        for dy in range(-1, 2):
            if dx == 0 and dy == 0:
                continue
            off[k] = dx * w + dy
            offx[k] = dx * w
            offy[k] = dy
            diag[k] = dx != 0 and dy != 0
            k += 1
    return off, offx, offy, diag


@njit(cache=True)
def _update_vertex(u, w, g, rhs, q, stx, sty, km, diag_step, h_scale):
    """D* Lite's UpdateVertex: queue cell ``u`` (flat index, row width ``w``) with its
    key ``min(g, rhs) + h + km`` if it is inconsistent (``g != rhs``)."""
    gu = g[u]
    ru = rhs[u]
    if gu != ru:
        m = min(gu, ru)
        ux = u // w
        _q_push(q, m + _h(ux, u - ux * w, stx, sty, diag_step, h_scale) + km, m, u)


@njit(cache=True)
def _best_successor(s, ce, g, off, offx, offy, diag, diag_step, cc):
    """(min over successors v of c(s, v) + g(v), argmin v); (inf, -1) if none."""
    best = np.inf
    arg = -1
    for k in range(8):
        v = s + off[k]
        gv = g[v]
        if not gv < np.inf:
            continue
        c = ce[v]
        if diag[k]:
            if not cc and (not ce[s + offx[k]] < np.inf or not ce[s + offy[k]] < np.inf):
                continue
            c *= diag_step
        val = c + gv
        if val < best:
            best = val
            arg = v
    return best, arg


#: The search of :class:`DStarLite` on the padded grid (flat, row width ``w``): ``ce`` the
#: entry cost of each cell (metres; inf: blocked), ``border`` (1 on the padding), ``g`` and
#: ``rhs`` the cost-to-goal estimates (metres), ``q`` the priority queue (:func:`_q_new`)
#: and ``mark`` (int8 scratch, all 0 between calls).
Search = namedtuple("Search", ["ce", "border", "w", "g", "rhs", "q", "mark"])

#: The query of a D* Lite call: ``start`` and ``goal`` (padded flat indices), the key
#: modifier ``km`` (metres, accumulated as the start moves), the diagonal step factor
#: ``diag_step``, corner cutting ``cc`` (bool) and the heuristic scale ``h_scale``.
Query = namedtuple("Query", ["start", "goal", "km", "diag_step", "cc", "h_scale"])


@njit(cache=True)
def _compute_shortest_path(search, query):
    """D* Lite's ComputeShortestPath: pop and expand queued cells until the start is
    consistent and no queued key is below its key; returns the number of expansions.

    Args:
        search: :data:`Search` (updated in place).
        query: :data:`Query`.
    """
    ce, border, w, g, rhs, q, mark = search
    start, goal, km, diag_step, cc, h_scale = query
    qkey, qk2, qnode, qnxt, qhead, qm = q
    off, offx, offy, diag = _moves(w)
    stx = start // w
    sty = start - stx * w
    expansions = 0
    cap = qkey.size
    if qm[_Q_DIRTY]:
        _q_rebuild(q)
    while qm[_Q_COUNT] > 0:
        if qm[_Q_TOP] + 9 > cap:
            _compact(q, g, rhs, mark, w, stx, sty, km, diag_step, h_scale)
        e = _q_pop(q)
        u = qnode[e]
        t1 = bits_float(qkey[e])
        t2 = qk2[e]
        s_min = min(g[start], rhs[start])
        ks1 = s_min + km  # h(start, start) == 0
        # Process keys up to and including ties with the start's key (within rounding),
        # and until the start itself is consistent: then every cell a greedy descent from
        # the start can step on has its final g.
        tol = 1e-9 * max(1.0, abs(ks1))
        if not (t1 <= ks1 + tol or rhs[start] != g[start]):
            _q_push(q, t1, t2, u)  # not this search's: put it back
            break
        gu0 = g[u]
        ru0 = rhs[u]
        if gu0 == ru0:
            continue  # stale: consistent now
        m = min(gu0, ru0)
        if m != t2:
            continue  # stale: a fresher entry was pushed when min(g, rhs) changed
        ux = u // w
        uy = u - ux * w
        n1 = m + _h(ux, uy, stx, sty, diag_step, h_scale) + km
        if n1 > t1 + tol:
            _q_push(q, n1, m, u)  # km or the start moved: re-key
            continue
        expansions += 1
        cu = ce[u]
        if gu0 > ru0:
            g[u] = ru0
            if not cu < np.inf:
                continue  # nothing can enter u
            for k in range(8):
                s = u - off[k]  # predecessor: the move s -> u is move k
                if border[s] or s == goal:
                    continue
                c = cu
                if diag[k]:
                    if not cc and (not ce[s + offx[k]] < np.inf or not ce[s + offy[k]] < np.inf):
                        continue
                    c = cu * diag_step
                nr = c + ru0
                if nr < rhs[s]:
                    rhs[s] = nr
                    _update_vertex(s, w, g, rhs, q, stx, sty, km, diag_step, h_scale)
        else:
            g_old = gu0
            g[u] = np.inf
            if u != goal:
                rhs[u] = _best_successor(u, ce, g, off, offx, offy, diag, diag_step, cc)[0]
            _update_vertex(u, w, g, rhs, q, stx, sty, km, diag_step, h_scale)
            if not cu < np.inf:
                continue
            for k in range(8):
                s = u - off[k]
                if border[s] or s == goal:
                    continue
                c = cu
                if diag[k]:
                    if not cc and (not ce[s + offx[k]] < np.inf or not ce[s + offy[k]] < np.inf):
                        continue
                    c = cu * diag_step
                # rhs(s) went through u; recomputing when merely close is safe.
                if rhs[s] >= (c + g_old) * (1.0 - 1e-12):
                    rhs[s] = _best_successor(s, ce, g, off, offx, offy, diag, diag_step, cc)[0]
                    _update_vertex(s, w, g, rhs, q, stx, sty, km, diag_step, h_scale)
    return expansions


@njit(cache=True)
def _grow(arr, n):
    """``arr`` copied into an array of twice its size (first ``n`` entries kept)."""
    out = np.empty(2 * arr.size, arr.dtype)
    out[:n] = arr[:n]
    return out


@njit(cache=True)
def _scan_array(old, new, floor, out):
    """Flat indices where ``old != new`` into ``out``; returns (count, error, index) with
    error 1 for NaN, 2 for a value below ``floor`` at that index (then count is 0)."""
    n = 0
    size = old.size
    for b in range(0, size, 64):
        e = min(b + 64, size)
        diff = False
        for i in range(b, e):  # branch-free block test; most blocks are unchanged
            diff |= old[i] != new[i]
        if diff:
            for i in range(b, e):
                if old[i] != new[i]:
                    out[n] = i
                    n += 1
    for j in range(n):
        v = new[out[j]]
        if v != v:
            return 0, 1, out[j]
        if v < floor:
            return 0, 2, out[j]
    return n, 0, -1


@njit(cache=True)
def _select_cells(cells, vals, cost, floor, mark, w, out_idx, out_val):
    """The cells ``[M, 2]`` whose new value differs from ``cost`` (flat ``[nx, ny]``; of
    duplicates the last wins) into ``out_idx`` / ``out_val``, checking each row.

    Returns ``(count, error, row)``: error 1 = cell outside the grid, 2 = NaN value, 3 =
    value below ``floor``, at input row ``row`` (then count is 0). ``mark`` (padded grid)
    must be clear and is left clear.
    """
    m = cells.shape[0]
    ny = w - 2
    nx = cost.size // ny
    for i in range(m):
        ix = cells[i, 0]
        iy = cells[i, 1]
        if ix < 0 or ix >= nx or iy < 0 or iy >= ny:
            return 0, 1, i
        v = vals[i]
        if v != v:
            return 0, 2, i
        if v < floor:
            return 0, 3, i
    n = 0
    for i in range(m - 1, -1, -1):
        ix = cells[i, 0]
        iy = cells[i, 1]
        p = (ix + 1) * w + iy + 1
        if mark[p]:
            continue  # a later row of the same cell wins
        mark[p] = 1
        c = ix * ny + iy
        if cost[c] != vals[i]:
            out_idx[n] = c
            out_val[n] = vals[i]
            n += 1
    for i in range(m):
        mark[(cells[i, 0] + 1) * w + cells[i, 1] + 1] = 0
    return n, 0, -1


@njit(cache=True)
def _apply_changes(cost, changed, values, search, query, cw, res, searched):
    """Write new costs (``changed``: unpadded flat indices into ``cost`` ``[nx * ny]``) and
    repair the rhs of cells whose out-edges changed.

    Only edges into a changed cell change cost, except that without corner cutting a
    change of passability also toggles the diagonals squeezing past it; the sources of all
    those edges are the cell's 8 neighbours. A cheaper edge can only lower rhs (O(1)); a
    dearer one forces a full rhs recomputation only where rhs ran through it. Before the
    first search (``searched`` False) only the costs change.

    Args:
        cost: ``[nx * ny]`` float64 costs (unpadded; written).
        changed: ``[M]`` int64 unpadded flat indices of the changed cells.
        values: ``[M]`` float64 new costs.
        search: :data:`Search` (``ce``, ``rhs`` and the queue are updated).
        query: :data:`Query`.
        cw: Cost weight ``w`` of the move model; ``res``: cell size, metres.
        searched: Whether a search has run (False: only the costs change).

    Returns:
        The number of cells whose rhs was recomputed in full.
    """
    ce, border, w, g, rhs, q, mark = search
    start, goal, km, diag_step, cc, h_scale = query
    off, offx, offy, diag = _moves(w)
    ny = w - 2
    stx = start // w
    sty = start - stx * w
    m_changed = changed.size
    pad = np.empty(m_changed, np.int64)
    old = np.empty(m_changed)
    for i in range(m_changed):
        c = changed[i]
        p = c + w + 1 + 2 * (c // ny)
        pad[i] = p
        old[i] = ce[p]
        cost[c] = values[i]
        ce[p] = res * (1.0 + cw * values[i]) if values[i] < np.inf else np.inf
    if not searched:
        return 0
    full = np.empty(m_changed * 8 + 1, np.int64)
    nf = 0
    # Pass 1: passability flips (without corner cutting) -> full repair of all neighbours.
    if not cc:
        for i in range(m_changed):
            v = pad[i]
            if (old[i] < np.inf) == (ce[v] < np.inf):
                continue
            for k in range(8):
                s = v + off[k]
                if border[s] == 0 and mark[s] == 0:
                    mark[s] = 1
                    full[nf] = s
                    nf += 1
    # Pass 2: edges into each changed cell. Cells whose rhs only dropped are collected
    # (mark 2) so that each is re-queued once, however many of its edges changed.
    for i in range(m_changed):
        v = pad[i]
        gv = g[v]
        if not gv < np.inf:
            continue  # no rhs can run through v, and a cheaper edge into it offers nothing
        cu_old = old[i]
        cu_new = ce[v]
        for k in range(8):
            s = v - off[k]  # the move s -> v is move k
            if border[s] or s == goal or mark[s] == 1:
                continue
            # Side cells did not flip passability (else s would be marked), so the
            # side test is the same before and after.
            if diag[k]:
                if not cc and (not ce[s + offx[k]] < np.inf or not ce[s + offy[k]] < np.inf):
                    continue
                c_old = cu_old * diag_step
                c_new = cu_new * diag_step
            else:
                c_old = cu_old
                c_new = cu_new
            if c_new < c_old:
                if c_new + gv < rhs[s]:
                    rhs[s] = c_new + gv
                    if mark[s] == 0:
                        mark[s] = 2
                        if nf == full.size:
                            full = _grow(full, nf)
                        full[nf] = s
                        nf += 1
            elif c_new > c_old and rhs[s] >= (c_old + gv) * (1.0 - 1e-12):
                if mark[s] == 0:
                    if nf == full.size:
                        full = _grow(full, nf)
                    full[nf] = s
                    nf += 1
                mark[s] = 1
    qkey, qm = q[0], q[5]
    if qm[_Q_TOP] + nf > qkey.size:
        # Marks are in use here; _compact needs them clear, so clear and re-mark after.
        for i in range(nf):
            t = full[i]
            full[i] = t if mark[t] == 1 else -t - 1  # remember the kind in the sign
            mark[t] = 0
        _compact(q, g, rhs, mark, w, stx, sty, km, diag_step, h_scale)
        for i in range(nf):
            t = full[i]
            if t >= 0:
                mark[t] = 1
            else:
                full[i] = -t - 1
                mark[-t - 1] = 2
    # Pass 3: full recomputation where needed (mark 1), one queue update per cell.
    n_full = 0
    for i in range(nf):
        s = full[i]
        if mark[s] == 1 and s != goal:
            rhs[s] = _best_successor(s, ce, g, off, offx, offy, diag, diag_step, cc)[0]
            n_full += 1
        mark[s] = 0
        _update_vertex(s, w, g, rhs, q, stx, sty, km, diag_step, h_scale)
    return n_full


@njit(cache=True)
def _extract_path(ce, w, g, start, goal, diag_step, cc):
    """Greedy descent of ``c + g`` from ``start``; returns (path_flat, cost) or (empty, inf).

    ``path_flat`` holds unpadded flat indices.
    """
    off, offx, offy, diag = _moves(w)
    ny = w - 2
    limit = g.size
    cap = 64
    path = np.empty(cap, np.int64)
    path[0] = start
    k = 1
    u = start
    total = 0.0
    while u != goal:
        best, arg = _best_successor(u, ce, g, off, offx, offy, diag, diag_step, cc)
        if arg < 0 or not best < np.inf or k > limit:
            return np.empty(0, np.int64), np.inf
        total += best - g[arg]
        if k == cap:
            cap *= 2
            grown = np.empty(cap, np.int64)
            grown[:k] = path[:k]
            path = grown
        path[k] = arg
        k += 1
        u = arg
    out = np.empty(k, np.int64)
    for i in range(k):
        x = path[i] // w - 1
        out[i] = x * ny + path[i] - (x + 1) * w - 1
    return out, total


# ---------------------------------------------------------------- public class
class DStarLite(Serialized):
    """Incremental shortest paths to a fixed goal on a changing costmap.

    Args:
        spec: 2D grid geometry.
        cost: ``[nx, ny]`` float cell costs (``np.inf`` = impassable); copied.
        goal: Goal ``(x, y)`` in world metres (``goal_is_cell=False``) or ``(ix, iy)``.
        cost_weight: ``w`` of the move model (``>= 0``).
        unit_diagonal: Diagonal moves cost like straight ones.
        corner_cutting: Allow a diagonal move between two impassable cells.
        snap_radius: Snap an impassable start (each :meth:`plan`) or goal (once, here) to
            the nearest passable cell within this radius, metres.
        cost_floor: Lower bound of every cost ever given; scales the heuristic.
        goal_is_cell: Interpret ``goal`` as a grid cell.
    """

    def __init__(
        self,
        spec: GridSpec,
        cost: np.ndarray,
        goal,
        *,
        cost_weight: float = 1.0,
        unit_diagonal: bool = False,
        corner_cutting: bool = False,
        snap_radius: float = 0.0,
        cost_floor: float = 0.0,
        goal_is_cell: bool = False,
    ) -> None:
        if not (math.isfinite(cost_weight) and cost_weight >= 0.0):
            raise ValueError(f"cost_weight must be finite and >= 0, got {cost_weight!r}")
        if not (math.isfinite(snap_radius) and snap_radius >= 0.0):
            raise ValueError(f"snap_radius must be finite and >= 0, got {snap_radius!r}")
        if not (math.isfinite(cost_floor) and cost_floor >= 0.0):
            raise ValueError(f"cost_floor must be finite and >= 0, got {cost_floor!r}")
        self.spec = spec
        self.cost_weight = float(cost_weight)
        self.diag_step = 1.0 if unit_diagonal else SQRT2
        self.unit_diagonal = bool(unit_diagonal)
        self.corner_cutting = bool(corner_cutting)
        self.snap_radius = float(snap_radius)
        self.cost_floor = float(cost_floor)
        self._cost = validate_cost(cost, spec).copy()
        self._check_floor(self._cost, "cost")
        requested = (
            check_cell(spec.shape, goal, "goal")
            if goal_is_cell
            else world_to_cell(spec, goal, "goal")
        )
        snapped, _ = resolve_endpoint(
            self._cost, requested, self.snap_radius / spec.resolution, "goal"
        )
        self.goal_cell: tuple[int, int] = snapped if snapped is not None else requested
        self.requested_goal_cell = requested
        self._h_scale = spec.resolution * (1.0 + self.cost_weight * self.cost_floor)
        nx, ny = spec.shape
        self._w = ny + 2
        n = (nx + 2) * self._w
        self._goal = self._pad(self.goal_cell)
        # Padded grid: entry costs (inf on the border), border flags, g and rhs.
        ce = np.full((nx + 2, ny + 2), np.inf)
        finite = np.isfinite(self._cost)
        ce[1:-1, 1:-1][finite] = spec.resolution * (1.0 + self.cost_weight * self._cost[finite])
        self._ce = ce.reshape(-1)
        border = np.ones((nx + 2, ny + 2), np.uint8)
        border[1:-1, 1:-1] = 0
        self._border = border.reshape(-1)
        self._g = np.full(n, np.inf)
        self._rhs = np.full(n, np.inf)
        # Lazy queue: compacted in place when full, so 2 entries per cell always suffice.
        self._queue = _q_new(2 * n + 16)
        self._mark = np.zeros(n, np.uint8)
        self._diff_buf = np.empty(nx * ny, np.int64)
        self._diff_val = np.empty(nx * ny)
        self._km = 0.0
        self._last: int | None = None
        self._start = self._goal
        self._rhs[self._goal] = 0.0
        self._needs_rekey = True  # the goal is queued by the first move_start()

    def _pad(self, cell: tuple[int, int]) -> int:
        """Flat index of cell ``(ix, iy)`` in the padded grid."""
        return (cell[0] + 1) * self._w + cell[1] + 1

    # ------------------------------------------------------------ helpers
    def _check_floor(self, values: np.ndarray, name: str) -> None:
        if values.size and float(values.min()) < self.cost_floor:
            raise ValueError(
                f"{name} has value {float(values.min())!r} below cost_floor {self.cost_floor!r}"
            )

    @property
    def cost(self) -> np.ndarray:
        """Current cost array ``[nx, ny]`` (read-only view)."""
        view = self._cost.view()
        view.flags.writeable = False
        return view

    # ------------------------------------------------------------ updates
    @serialized
    def move_start(self, start_cell) -> None:
        """Move the robot to ``start_cell`` ``(ix, iy)``: ``km += h(last, start)``."""
        s = self._pad(check_cell(self.spec.shape, start_cell, "start"))
        w = self._w
        if self._needs_rekey:
            # First start: queue the goal with its key [h(start, goal); 0].
            self._start = s
            self._last = s
            h = _h(s // w, s % w, self._goal // w, self._goal % w, self.diag_step, self._h_scale)
            _q_push(self._queue, h, 0.0, self._goal)
            self._needs_rekey = False
            return
        if s != self._start:
            last = self._last
            self._km += _h(s // w, s % w, last // w, last % w, self.diag_step, self._h_scale)
            self._last = s
            self._start = s

    @serialized
    def update_costs(self, cells: np.ndarray, new_costs: np.ndarray) -> int:
        """Set the cost of ``cells`` ``[M, 2]`` to ``new_costs`` ``[M]`` (e.g. every cell
        one scan observed; those whose cost stays the same are skipped).

        Returns:
            Number of cells whose rhs had to be recomputed in full.
        """
        cells = np.asarray(cells)
        if cells.ndim != 2 or cells.shape[1] != 2:
            raise ValueError(f"cells must be [M, 2] (ix, iy), got shape {cells.shape}")
        if cells.size and not np.issubdtype(cells.dtype, np.integer):
            raise ValueError(f"cells must hold integer indices, got dtype {cells.dtype}")
        cells = np.ascontiguousarray(cells, dtype=np.int64)
        vals = np.ascontiguousarray(new_costs, dtype=np.float64).reshape(-1)
        if vals.shape[0] != cells.shape[0]:
            raise ValueError(f"new_costs has {vals.shape[0]} values for {cells.shape[0]} cells")
        # Duplicates: the last value wins, as with fancy assignment. Cells re-observed at
        # the cost they already have change nothing.
        count, error, row = _select_cells(
            cells,
            vals,
            self._cost.reshape(-1),
            self.cost_floor,
            self._mark,
            self._w,
            self._diff_buf,
            self._diff_val,
        )
        if error == 1:
            raise IndexError(
                f"cells row {row}: index {cells[row].tolist()} is outside grid shape "
                f"{self.spec.shape}"
            )
        if error == 2:
            raise ValueError(f"new_costs contains NaN, first at cells row {row}")
        if error == 3:
            raise ValueError(
                f"new_costs has value {float(vals[row])!r} below cost_floor "
                f"{self.cost_floor!r} at cells row {row}"
            )
        if count == 0:
            return 0
        return self._apply(self._diff_buf[:count], self._diff_val[:count])

    @serialized
    def update_cost_array(self, new_cost: np.ndarray) -> int:
        """Replace the whole cost array; only the cells that differ are processed.

        Returns:
            Number of cells whose rhs had to be recomputed in full.
        """
        arr = np.asarray(new_cost)
        if not np.issubdtype(arr.dtype, np.floating):
            raise ValueError(f"new_cost must be a floating-point array, got dtype {arr.dtype}")
        if arr.shape != self._cost.shape:
            raise ValueError(
                f"new_cost has shape {arr.shape} but the grid has shape {self._cost.shape}"
            )
        new = np.ascontiguousarray(arr, dtype=np.float64).reshape(-1)
        # One pass: the cells that differ (NaN differs from everything), then their values
        # are checked; only changed cells can hold a new bad value.
        count, error, at = _scan_array(self._cost.reshape(-1), new, self.cost_floor, self._diff_buf)
        if error:
            bad = tuple(int(v) for v in np.unravel_index(int(at), self._cost.shape))
            if error == 1:
                raise ValueError(f"new_cost contains NaN, first at cell {bad}")
            raise ValueError(
                f"new_cost has value {float(new[at])!r} below cost_floor {self.cost_floor!r}"
                f" at cell {bad}"
            )
        if count == 0:
            return 0
        changed = self._diff_buf[:count]
        return self._apply(changed, new[changed])

    def _search(self) -> Search:
        return Search(
            self._ce, self._border, int(self._w), self._g, self._rhs, self._queue, self._mark
        )

    def _query(self) -> Query:
        return Query(
            int(self._start),
            int(self._goal),
            float(self._km),
            float(self.diag_step),
            bool(self.corner_cutting),
            float(self._h_scale),
        )

    def _apply(self, changed: np.ndarray, vals: np.ndarray) -> int:
        return int(
            _apply_changes(
                self._cost.reshape(-1),
                changed,
                vals,
                self._search(),
                self._query(),
                self.cost_weight,
                self.spec.resolution,
                not self._needs_rekey,
            )
        )

    # ------------------------------------------------------------ planning
    @serialized
    def plan(self, start_world) -> PlanResult:
        """Shortest path from a world start ``(x, y[, yaw])`` to the goal."""
        return self._plan(world_to_cell(self.spec, start_world, "start"))

    @serialized
    def plan_cell(self, start_cell) -> PlanResult:
        """Shortest path from start cell ``(ix, iy)`` to the goal."""
        return self._plan(check_cell(self.spec.shape, start_cell, "start"))

    def _plan(self, start: tuple[int, int]) -> PlanResult:
        goal = self.goal_cell
        if not np.isfinite(self._cost[goal]):
            return PlanResult.no_path(f"goal cell {goal} is impassable", 0, start, goal)
        s, why = resolve_endpoint(
            self._cost,
            start,
            self.snap_radius / self.spec.resolution,
            "start",
            goal,
            corner_cutting=self.corner_cutting,
        )
        if s is None:
            return PlanResult.no_path(why, 0, start, goal)
        self.move_start(s)
        ny = self.spec.shape[1]
        expansions = _compute_shortest_path(self._search(), self._query())
        if not self._rhs[self._start] < np.inf:
            return PlanResult.no_path(
                f"goal cell {goal} is not reachable from start cell {s}", expansions, s, goal
            )
        path, total = _extract_path(
            self._ce, self._w, self._g, self._start, self._goal, self.diag_step, self.corner_cutting
        )
        if path.size == 0:
            # Defensive: should the descent ever fail, answer with a from-scratch search.
            fallback = AStarPlanner(
                cost_weight=self.cost_weight,
                unit_diagonal=self.unit_diagonal,
                corner_cutting=self.corner_cutting,
            ).plan_cells(self.spec, self._cost, s, goal)
            fallback.stats["fallback"] = "astar"
            return fallback
        cells = np.stack([path // ny, path % ny], axis=1)
        return PlanResult(
            found=True,
            cells=cells,
            points_world=cells_to_world(self.spec, cells),
            cost=float(total),
            expansions=int(expansions),
            start_cell=s,
            goal_cell=goal,
        )


@dataclass
class _Search:
    """One thread's D* Lite search and the (grid, goal cell) it was built for."""

    dstar: DStarLite | None = None
    key: tuple[GridSpec, tuple[int, int]] | None = None


class DStarLitePlanner(Serialized):
    """Incremental replanning as a :class:`~offroad.planning.planner.GridPlanner`: the
    first query on a grid geometry and goal is answered by A*, later ones by a D* Lite
    search that is repaired from the cost difference.

    Each thread keeps its own search: threads sharing one planner get the answers each
    would get from a planner of its own.

    A* on a new grid or goal is cheaper than a fresh D* Lite search and finds a path of
    the same (optimal) cost. The D* Lite search is built on the next query with the same
    :class:`GridSpec` and goal cell, and from then on each query with those diffs the cost
    array against the last one and repairs only what changed (:meth:`DStarLite.update_cost_array`).
    A new geometry or goal starts over with A*. Results name their engine in
    ``stats["planner"]``: ``"astar"`` or ``"dstar_lite"``.

    Args:
        cost_weight: ``w`` of the move model (``>= 0``).
        corner_cutting: Allow a diagonal move between two impassable cells.
        snap_radius: Snap an impassable start or goal cell to the nearest passable cell
            within this radius, metres.
    """

    def __init__(
        self, *, cost_weight: float = 1.0, corner_cutting: bool = False, snap_radius: float = 0.0
    ) -> None:
        self._astar = AStarPlanner(
            cost_weight=cost_weight, corner_cutting=corner_cutting, snap_radius=snap_radius
        )
        self.reset()

    @property
    def cost_weight(self) -> float:
        return self._astar.cost_weight

    @property
    def corner_cutting(self) -> bool:
        return self._astar.corner_cutting

    @property
    def snap_radius(self) -> float:
        """Metres."""
        return self._astar.snap_radius

    @serialized
    def reset(self) -> None:
        """Drop the D* Lite searches (of every thread); the next query is answered by A*."""
        self.reset_per_thread()

    @serialized
    def plan(self, spec: GridSpec, cost: np.ndarray, start_world, goal_world) -> PlanResult:
        """Plan between two world points ``(x, y)`` (metres); see :class:`AStarPlanner`."""
        world_to_cell(spec, start_world, "start")
        key = (spec, world_to_cell(spec, goal_world, "goal"))
        search = self.per_thread(_Search)
        if key != search.key:
            search.dstar = None
            search.key = key
            return self._astar.plan(spec, cost, start_world, goal_world)
        if search.dstar is None:
            search.dstar = self._new_dstar(spec, cost, goal_world)
        else:
            search.dstar.update_cost_array(cost)
        result = search.dstar.plan(start_world)
        if not result.found and not np.isfinite(cost[search.dstar.goal_cell]):
            # The snapped goal became impassable: snap again from scratch.
            search.dstar = self._new_dstar(spec, cost, goal_world)
            result = search.dstar.plan(start_world)
        result.stats["planner"] = "dstar_lite"
        return result

    def _new_dstar(self, spec: GridSpec, cost: np.ndarray, goal_world) -> DStarLite:
        return DStarLite(
            spec,
            cost,
            goal_world,
            cost_weight=self.cost_weight,
            corner_cutting=self.corner_cutting,
            snap_radius=self.snap_radius,
        )
