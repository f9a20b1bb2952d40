"""D* Lite (Koenig & Likhachev 2002, optimized version) for replanning on a changing costmap.

Same graph and move model as :mod:`planning.astar`: entering cell ``v`` costs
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

import numpy as np
from numba import njit

from mapping.grid import GridSpec
from planning.astar import SQRT2, AStarPlanner
from planning.costs import validate_cost
from planning.endpoints import cells_to_world, check_cell, resolve_endpoint, world_to_cell
from planning.result import PlanResult

_DX = (-1, -1, -1, 0, 0, 1, 1, 1)
_DY = (-1, 0, 1, -1, 1, -1, 0, 1)


# ---------------------------------------------------------------- lazy 4-ary heap
# Entries (k1, k2, node) are pushed whenever a cell becomes or stays inconsistent and are
# never removed in place: a popped entry is stale if the cell is consistent or its
# min(g, rhs) is no longer the entry's k2 (every such change pushed a fresh entry).
@njit(cache=True)
def _key_less(a1, a2, b1, b2):
    return a1 < b1 or (a1 == b1 and a2 < b2)


@njit(cache=True)
def _push(k1, k2, hn, meta, a1, a2, n):
    i = meta[0]
    meta[0] = i + 1
    while i > 0:
        p = (i - 1) >> 2
        if _key_less(a1, a2, k1[p], k2[p]):
            k1[i] = k1[p]
            k2[i] = k2[p]
            hn[i] = hn[p]
            i = p
        else:
            break
    k1[i] = a1
    k2[i] = a2
    hn[i] = n


@njit(cache=True)
def _sift_down(k1, k2, hn, i, size):
    a1 = k1[i]
    a2 = k2[i]
    n = hn[i]
    while True:
        c = 4 * i + 1
        if c >= size:
            break
        e = min(c + 4, size)
        for q in range(c + 1, e):
            if _key_less(k1[q], k2[q], k1[c], k2[c]):
                c = q
        if _key_less(k1[c], k2[c], a1, a2):
            k1[i] = k1[c]
            k2[i] = k2[c]
            hn[i] = hn[c]
            i = c
        else:
            break
    k1[i] = a1
    k2[i] = a2
    hn[i] = n


@njit(cache=True)
def _pop(k1, k2, hn, meta):
    top = hn[0]
    size = meta[0] - 1
    meta[0] = size
    if size > 0:
        k1[0] = k1[size]
        k2[0] = k2[size]
        hn[0] = hn[size]
        _sift_down(k1, k2, hn, 0, size)
    return top


@njit(cache=True)
def _h(ux, uy, stx, sty, diag_step, h_scale):
    ax = abs(ux - stx)
    ay = abs(uy - sty)
    if ax > ay:
        return h_scale * (ax + (diag_step - 1.0) * ay)
    return h_scale * (ay + (diag_step - 1.0) * ax)


@njit(cache=True)
def _compact(k1, k2, hn, meta, g, rhs, mark, w, stx, sty, km, diag_step, h_scale):
    """Keep one entry, with its current key, per inconsistent cell; then heapify."""
    size = meta[0]
    n = 0
    for i in range(size):
        u = hn[i]
        if g[u] != rhs[u] and mark[u] == 0:
            mark[u] = 1
            m = min(g[u], rhs[u])
            ux = u // w
            k1[n] = m + _h(ux, u - ux * w, stx, sty, diag_step, h_scale) + km
            k2[n] = m
            hn[n] = u
            n += 1
    for i in range(n):
        mark[hn[i]] = 0
    meta[0] = n
    for i in range((n - 2) // 4, -1, -1):
        _sift_down(k1, k2, hn, i, n)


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
def _update_vertex(u, w, g, rhs, k1, k2, hn, meta, stx, sty, km, diag_step, h_scale):
    gu = g[u]
    ru = rhs[u]
    if gu != ru:
        m = min(gu, ru)
        ux = u // w
        _push(k1, k2, hn, meta, m + _h(ux, u - ux * w, stx, sty, diag_step, h_scale) + km, m, u)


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


@njit(cache=True)
def _compute_shortest_path(
    ce, border, w, g, rhs, k1, k2, hn, meta, mark, start, goal, km, diag_step, cc, h_scale
):
    off, offx, offy, diag = _moves(w)
    stx = start // w
    sty = start - stx * w
    expansions = 0
    cap = hn.size
    while meta[0] > 0:
        if meta[0] + 9 > cap:
            _compact(k1, k2, hn, meta, g, rhs, mark, w, stx, sty, km, diag_step, h_scale)
        s_min = min(g[start], rhs[start])
        ks1 = s_min + km  # h(start, start) == 0
        t1 = k1[0]
        t2 = k2[0]
        # Process keys up to and including ties with the start's key (within rounding),
        # and until the start itself is consistent: then every cell a greedy descent from
        # the start can step on has its final g.
        tol = 1e-9 * max(1.0, abs(ks1))
        if not (t1 <= ks1 + tol or rhs[start] != g[start]):
            break
        u = _pop(k1, k2, hn, meta)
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
            _push(k1, k2, hn, meta, n1, m, u)  # km or the start moved: re-key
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
                    _update_vertex(s, w, g, rhs, k1, k2, hn, meta, stx, sty, km, diag_step, h_scale)
        else:
            g_old = gu0
            g[u] = np.inf
            if u != goal:
                rhs[u] = _best_successor(u, ce, g, off, offx, offy, diag, diag_step, cc)[0]
            _update_vertex(u, w, g, rhs, k1, k2, hn, meta, stx, sty, km, diag_step, h_scale)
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
                    _update_vertex(s, w, g, rhs, k1, k2, hn, meta, stx, sty, km, diag_step, h_scale)
    return expansions


@njit(cache=True)
def _grow(arr, n):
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
def _apply_changes(
    cost,
    ce,
    border,
    w,
    changed,
    values,
    mark,
    g,
    rhs,
    k1,
    k2,
    hn,
    meta,
    start,
    goal,
    km,
    cw,
    res,
    diag_step,
    cc,
    h_scale,
    searched,
):
    """Write new costs (``changed``: unpadded flat indices into ``cost`` ``[nx * ny]``) and
    repair the rhs of cells whose out-edges changed.

    Only edges into a changed cell change cost, except that without corner cutting a
    change of passability also toggles the diagonals squeezing past it; the sources of all
    those edges are the cell's 8 neighbours. A cheaper edge can only lower rhs (O(1)); a
    dearer one forces a full rhs recomputation only where rhs ran through it. Before the
    first search (``searched`` False) only the costs change. Returns the number of cells
    whose rhs was recomputed in full.
    """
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
    if meta[0] + nf > hn.size:
        # Marks are in use here; _compact needs them clear, so clear and re-mark after.
        for i in range(nf):
            t = full[i]
            full[i] = t if mark[t] == 1 else -t - 1  # remember the kind in the sign
            mark[t] = 0
        _compact(k1, k2, hn, meta, g, rhs, mark, w, stx, sty, km, diag_step, h_scale)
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
        _update_vertex(s, w, g, rhs, k1, k2, hn, meta, stx, sty, km, diag_step, h_scale)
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
class DStarLite:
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
        # Lazy heap: compacted in place when full, so 2 entries per cell always suffice.
        self._k1 = np.empty(2 * n + 16)
        self._k2 = np.empty(2 * n + 16)
        self._hn = np.empty(2 * n + 16, np.int64)
        self._meta = np.zeros(1, np.int64)
        self._mark = np.zeros(n, np.uint8)
        self._diff_buf = np.empty(nx * ny, np.int64)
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
    def move_start(self, start_cell) -> None:
        """Move the robot to ``start_cell`` ``(ix, iy)``: ``km += h(last, start)``."""
        s = self._pad(check_cell(self.spec.shape, start_cell, "start"))
        w = self._w
        if self._needs_rekey:
            # First start: queue the goal with its key [h(start, goal); 0].
            self._start = s
            self._last = s
            h = _h(s // w, s % w, self._goal // w, self._goal % w, self.diag_step, self._h_scale)
            _push(self._k1, self._k2, self._hn, self._meta, h, 0.0, self._goal)
            self._needs_rekey = False
            return
        if s != self._start:
            last = self._last
            self._km += _h(s // w, s % w, last // w, last % w, self.diag_step, self._h_scale)
            self._last = s
            self._start = s

    def update_costs(self, cells: np.ndarray, new_costs: np.ndarray) -> int:
        """Set the cost of ``cells`` ``[M, 2]`` to ``new_costs`` ``[M]`` (e.g. every cell
        one scan observed; those whose cost stays the same are skipped).

        Returns:
            Number of cells whose rhs had to be recomputed in full.
        """
        cells = np.asarray(cells)
        vals = np.asarray(new_costs, dtype=np.float64).reshape(-1)
        if cells.ndim != 2 or cells.shape[1] != 2:
            raise ValueError(f"cells must be [M, 2] (ix, iy), got shape {cells.shape}")
        if vals.shape[0] != cells.shape[0]:
            raise ValueError(f"new_costs has {vals.shape[0]} values for {cells.shape[0]} cells")
        if np.isnan(vals).any():
            raise ValueError("new_costs contains NaN")
        self._check_floor(vals, "new_costs")
        flat = self.spec.ravel(cells).astype(np.int64).reshape(-1)
        # Duplicates: the last value wins, as with fancy assignment.
        uniq, last = np.unique(flat[::-1], return_index=True)
        vals = vals[::-1][last]
        # Cells re-observed at the cost they already have change nothing.
        moved = self._cost.reshape(-1)[uniq] != vals
        if not moved.any():
            return 0
        return self._apply(uniq[moved], vals[moved])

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

    def _apply(self, changed: np.ndarray, vals: np.ndarray) -> int:
        return int(
            _apply_changes(
                self._cost.reshape(-1),
                self._ce,
                self._border,
                self._w,
                changed,
                vals,
                self._mark,
                self._g,
                self._rhs,
                self._k1,
                self._k2,
                self._hn,
                self._meta,
                self._start,
                self._goal,
                self._km,
                self.cost_weight,
                self.spec.resolution,
                self.diag_step,
                self.corner_cutting,
                self._h_scale,
                not self._needs_rekey,
            )
        )

    # ------------------------------------------------------------ planning
    def plan(self, start_world) -> PlanResult:
        """Shortest path from a world start ``(x, y[, yaw])`` to the goal."""
        return self._plan(world_to_cell(self.spec, start_world, "start"))

    def plan_cell(self, start_cell) -> PlanResult:
        """Shortest path from start cell ``(ix, iy)`` to the goal."""
        return self._plan(check_cell(self.spec.shape, start_cell, "start"))

    def _plan(self, start: tuple[int, int]) -> PlanResult:
        goal = self.goal_cell
        if not np.isfinite(self._cost[goal]):
            return PlanResult.no_path(f"goal cell {goal} is impassable", 0, start, goal)
        s, why = resolve_endpoint(
            self._cost, start, self.snap_radius / self.spec.resolution, "start"
        )
        if s is None:
            return PlanResult.no_path(why, 0, start, goal)
        self.move_start(s)
        ny = self.spec.shape[1]
        expansions = _compute_shortest_path(
            self._ce,
            self._border,
            self._w,
            self._g,
            self._rhs,
            self._k1,
            self._k2,
            self._hn,
            self._meta,
            self._mark,
            self._start,
            self._goal,
            self._km,
            self.diag_step,
            self.corner_cutting,
            self._h_scale,
        )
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
