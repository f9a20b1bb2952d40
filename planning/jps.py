"""Jump Point Search on uniform-cost 8-connected grids (numba).

Harabor & Grastien, "Online Graph Pruning for Pathfinding on Grid Maps" (AAAI 2011), in two
variants: with corner cutting (a diagonal move only needs its target cell, the paper's rules)
and without (a diagonal move also needs both cells it squeezes between; the pruning rules of
the no-corner-cutting variant). Straight moves cost 1, diagonal ones ``sqrt(2)``; the path
returned has exactly the optimal cost of the same 8-connected graph.

Search, step by step:

1. Pop the open point with the smallest ``f = g + h`` (octile ``h``) from a radix heap
   (:mod:`offroad.planning.radix_heap`; ``f`` never decreases with the consistent octile ``h``).
2. From its arrival direction, keep only the natural and forced neighbour directions.
3. Scan a ray in each kept direction. A straight ray stops at a blocked cell, the goal or a
   cell with a forced neighbour (a jump point, pushed on the heap). A diagonal ray scans both
   straight rays from each of its cells and pushes the jump points they find with the
   diagonal ray's origin as their parent (intermediate pruning, Harabor & Grastien 2014);
   with corner cutting it also stops at a cell with a forced neighbour and pushes it.
4. Every scanned cell records its cost-so-far ``g``; a ray stops early at a cell already
   reached at no greater cost (the duplicate detection of canonical A*, Sturtevant & Rabin
   2016), so most cells are scanned once.

A parent -> child segment is always the diagonal-first octile line between them, which is
how the full 8-connected cell path is rebuilt from the jump points.

Cell flags (``uint8``, padded grid of :func:`offroad.planning.astar._prepare`: one impassable border
cell all round, so rays need no bounds checks): bit 0 passable, bit 1 closed, bit 2 reached
(has ``g``), bits 4..7 the direction of the ray that reached the cell,
``(dx + 1) * 3 + (dy + 1)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from offroad.planning.radix_heap import float_bits, rh_pop, rh_push

SQRT2 = math.sqrt(2.0)
_CLOSED = 2
_REACHED = 4
_START_DIR = 4 << 4  # direction (0, 0): every neighbour is a successor


@njit(error_model="numpy", cache=True)
def _scan(cells, n, d, s, goal, corner_cutting, g, parent, origin, g0, code):
    """Straight ray into ``n`` along flat offset ``d`` (``s``: the perpendicular offset).

    Writes ``g``, ``parent = origin`` and the direction ``code`` of each cell it improves.
    Returns ``(jump point or -1, cells newly reached)``.
    """
    k = 1.0
    new = 0
    a_prev = cells[n - d + s] & 1
    b_prev = cells[n - d - s] & 1
    while True:
        c = cells[n]
        if not c & 1:
            return -1, new
        ng = g0 + k
        if c & _REACHED:
            if not ng < g[n]:
                return -1, new
        else:
            new += 1
        g[n] = ng
        parent[n] = origin
        cells[n] = (c & 3) | _REACHED | code
        if n == goal:
            return n, new
        a = cells[n + s] & 1
        b = cells[n - s] & 1
        if corner_cutting:
            # Forced: a blocked side cell with a passable cell diagonally ahead of it.
            if ((a ^ 1) & cells[n + d + s]) | ((b ^ 1) & cells[n + d - s]):
                return n, new
        elif (a & (a_prev ^ 1)) | (b & (b_prev ^ 1)):
            # Forced: a passable side cell whose cell behind is blocked (a wall ends).
            return n, new
        a_prev = a
        b_prev = b
        n += d
        k += 1.0


@njit(error_model="numpy", cache=True)
def _f_key(v, gv, w, inv_w, gx, gy, last):
    """Radix-heap key of cell ``v`` at cost ``gv``: bits of ``gv + octile(v, goal)``, at
    least ``last`` (rounding must not undercut the popped key)."""
    vx = int((v + 0.5) * inv_w)
    hx = abs(vx - gx)
    hy = abs(v - vx * w - gy)
    f = gv + (max(hx, hy) + (SQRT2 - 1.0) * min(hx, hy))
    return max(float_bits(f), last)


@njit(error_model="numpy", cache=True)
def jps_kernel(cells, ny, start, goal, corner_cutting, g, parent, hkey, hnode, hnext):
    """Jump Point Search between padded flat cells ``start`` and ``goal``.

    Args:
        cells: Padded cell flags (see the module docstring); the search sets bits 1..7.
        ny: Unpadded grid size along y (the padded row length is ``ny + 2``).
        start: Padded flat index of the start cell (passable).
        goal: Padded flat index of the goal cell (passable).
        corner_cutting: Allow diagonal moves between two blocked cells.
        g: ``float64`` work array of the padded size (any content).
        parent: ``int32`` work array of the padded size (any content).
        hkey: ``int64`` radix-heap entry keys (any content); its size is the capacity.
        hnode: ``int32`` radix-heap entry cells, the same size.
        hnext: ``int32`` radix-heap entry links, the same size.

    Returns:
        ``(status, jump_points_expanded, cells_reached, path_flat)``: status 1 found, 0 not
        reachable, -1 heap capacity exceeded (rerun with a larger heap and fresh flags);
        ``cells_reached`` counts the distinct cells the rays reached, the start included;
        ``path_flat`` the unpadded flat cells from start to goal (empty if not found).
    """
    w = ny + 2
    gx = goal // w
    gy = goal - gx * w
    inv_w = 1.0 / w  # floor(u / w) without an integer division; exact for u < 2**40
    cap = hkey.size - 4  # a diagonal step pushes at most 3 points
    head = np.full(65, -1, np.int32)
    mask = np.int64(0)
    free = -1
    top = 0
    last = np.int64(0)
    g[start] = 0.0
    cells[start] = (cells[start] & 1) | _REACHED | _START_DIR
    parent[start] = -1
    mask, free, top = rh_push(hkey, hnode, hnext, head, mask, free, top, last, last, start)
    expansions = 0
    reached = 1
    found = False
    ddx = np.empty(8, np.int64)
    ddy = np.empty(8, np.int64)
    while True:
        u, mask, free, last = rh_pop(hkey, hnode, hnext, head, mask, free, last, cells, _CLOSED)
        if u < 0:
            break
        cu = cells[u]
        if cu & _CLOSED:
            continue  # stale entry
        cells[u] = cu | _CLOSED
        if u == goal:
            found = True
            break
        expansions += 1
        gu = g[u]
        code = cu >> 4
        ax = code // 3 - 1
        ay = code % 3 - 1
        # Successor directions: natural and forced neighbours of the arrival direction.
        nd = 0
        if ax == 0 and ay == 0:
            for dx in range(-1, 2):
                for dy in range(-1, 2):
                    if dx != 0 or dy != 0:
                        ddx[nd] = dx
                        ddy[nd] = dy
                        nd += 1
        elif ax == 0 or ay == 0:
            ddx[0] = ax
            ddy[0] = ay
            nd = 1
            for sgn in (-1, 1):
                px = ay * sgn  # perpendicular (px, py)
                py = ax * sgn
                side = u + px * w + py
                if corner_cutting:
                    if not cells[side] & 1:
                        ddx[nd] = ax + px
                        ddy[nd] = ay + py
                        nd += 1
                elif cells[side] & 1 and not cells[side - ax * w - ay] & 1:
                    ddx[nd] = px
                    ddy[nd] = py
                    ddx[nd + 1] = ax + px
                    ddy[nd + 1] = ay + py
                    nd += 2
        else:
            ddx[0] = ax
            ddy[0] = ay
            ddx[1] = ax
            ddy[1] = 0
            ddx[2] = 0
            ddy[2] = ay
            nd = 3
            if corner_cutting:
                if not cells[u - ax * w] & 1:
                    ddx[nd] = -ax
                    ddy[nd] = ay
                    nd += 1
                if not cells[u - ay] & 1:
                    ddx[nd] = ax
                    ddy[nd] = -ay
                    nd += 1
        for j in range(nd):
            dx = ddx[j]
            dy = ddy[j]
            if top > cap:
                return -1, expansions, reached, np.empty(0, np.int64)
            if dx == 0 or dy == 0:
                d = dx * w + dy
                code = ((dx + 1) * 3 + dy + 1) << 4
                jp, new = _scan(
                    cells, u + d, d, dy * w + dx, goal, corner_cutting, g, parent, u, gu, code
                )
                reached += new
                if jp >= 0:
                    k = _f_key(jp, g[jp], w, inv_w, gx, gy, last)
                    mask, free, top = rh_push(
                        hkey, hnode, hnext, head, mask, free, top, last, k, jp
                    )
                continue
            # Diagonal ray with its two straight rays from every cell.
            dxw = dx * w
            dd = dxw + dy
            dcode = ((dx + 1) * 3 + dy + 1) << 4
            xcode = ((dx + 1) * 3 + 1) << 4
            ycode = (3 + dy + 1) << 4
            n = u
            gd = gu
            while True:
                if not cells[n + dd] & 1:
                    break
                if not corner_cutting and not (cells[n + dxw] & cells[n + dy] & 1):
                    break
                n += dd
                gd += SQRT2
                cn = cells[n]
                if cn & _REACHED:
                    if not gd < g[n]:
                        break
                else:
                    reached += 1
                g[n] = gd
                parent[n] = u
                cells[n] = (cn & 3) | _REACHED | dcode
                if top > cap:
                    return -1, expansions, reached, np.empty(0, np.int64)
                stop = n == goal
                if corner_cutting and not stop:
                    # Forced: a blocked cell behind a side with a passable cell beyond it.
                    fa = ((cells[n - dxw] & 1) ^ 1) & cells[n - dxw + dy]
                    fb = ((cells[n - dy] & 1) ^ 1) & cells[n + dxw - dy]
                    stop = (fa | fb) & 1 != 0
                if stop:
                    # The goal or a forced diagonal point: an open point itself.
                    k = _f_key(n, gd, w, inv_w, gx, gy, last)
                    mask, free, top = rh_push(hkey, hnode, hnext, head, mask, free, top, last, k, n)
                    break
                jp, new = _scan(
                    cells, n + dxw, dxw, dx, goal, corner_cutting, g, parent, u, gd, xcode
                )
                reached += new
                if jp >= 0:
                    k = _f_key(jp, g[jp], w, inv_w, gx, gy, last)
                    mask, free, top = rh_push(
                        hkey, hnode, hnext, head, mask, free, top, last, k, jp
                    )
                jp, new = _scan(
                    cells, n + dy, dy, dy * w, goal, corner_cutting, g, parent, u, gd, ycode
                )
                reached += new
                if jp >= 0:
                    k = _f_key(jp, g[jp], w, inv_w, gx, gy, last)
                    mask, free, top = rh_push(
                        hkey, hnode, hnext, head, mask, free, top, last, k, jp
                    )
    if not found:
        return 0, expansions, reached, np.empty(0, np.int64)
    return 1, expansions, reached, _expand_path(parent, w, ny, goal)


@njit(error_model="numpy", cache=True)
def _expand_path(parent, w, ny, goal):
    """Unpadded flat cells start -> goal; each parent -> child segment drawn diagonal first."""
    k = 1
    n = goal
    while parent[n] >= 0:
        p = parent[n]
        px = p // w
        nx_ = n // w
        k += max(abs(nx_ - px), abs((n - nx_ * w) - (p - px * w)))
        n = p
    path = np.empty(k, np.int64)
    i = k - 1
    n = goal
    while True:
        x = n // w
        y = n - x * w
        p = parent[n]
        if p < 0:
            path[i] = (x - 1) * ny + y - 1
            break
        px = p // w
        ddx = x - px
        ddy = y - (p - px * w)
        sx = (ddx > 0) - (ddx < 0)
        sy = (ddy > 0) - (ddy < 0)
        adx = abs(ddx)
        ady = abs(ddy)
        nd = min(adx, ady)
        # Walk back from the child: the straight part, then the diagonal part.
        for _ in range(max(adx, ady) - nd):
            path[i] = (x - 1) * ny + y - 1
            i -= 1
            if adx > ady:
                x -= sx
            else:
                y -= sy
        for _ in range(nd):
            path[i] = (x - 1) * ny + y - 1
            i -= 1
            x -= sx
            y -= sy
        n = p
    return path
