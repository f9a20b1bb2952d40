"""A* on the 8-connected cell graph of a float costmap (numba).

Move model (shared with :mod:`offroad.planning.dstar_lite`): moving from a cell into a neighbour
``v`` costs ``resolution * step * (1 + w * cost[v])`` metres, where ``step`` is 1 for a
straight move and ``sqrt(2)`` for a diagonal one (or 1 in ``unit_diagonal`` mode, which
charges moves the way ``pyastar2d`` does) and ``w`` is ``cost_weight``. Cells with
non-finite cost cannot be entered. Without ``corner_cutting`` a diagonal move also needs
both cells it squeezes between to be passable. The start cell's own cost is never charged.

Heuristic: octile distance (Chebyshev in ``unit_diagonal`` mode) times the cheapest possible
step, ``resolution * (1 + w * min cost)``; it is consistent, so every cell is expanded once
and the result is optimal.

One pass over the cost array validates it, finds its finite minimum and maximum and writes a
passability mask with a one-cell impassable border (so the search needs no bounds checks).
Two search kernels share that mask:

* graded costs: a radix heap on f (:mod:`offroad.planning.radix_heap`) with lazy deletion;
* uniform costs (every passable cell costs the same, or ``w == 0``) with true ``sqrt(2)``
  diagonals: Jump Point Search (:mod:`offroad.planning.jps`), which returns a path of the same
  optimal cost while putting only jump points on its open list;
* uniform costs in ``unit_diagonal`` mode: every move then costs ``a`` and so does the
  heuristic, so g and f are exact integer pairs ``(p, q)`` meaning ``a * (p + q * step)``.
  Each move changes f by one of a few fixed amounts; one FIFO per amount holds its entries
  already sorted (f of the expanded cell never decreases), so the open list is a handful of
  queues and a pop compares their heads.

``PlanResult.expansions`` counts the cells the search expanded (closed before the goal) for
the A* kernels, and the distinct cells reached by its rays (start included) for JPS; when no
path exists both equal the number of cells reachable from the start (the goal excluded).
``PlanResult.stats["kernel"]`` names the kernel (``"graded"``, ``"jps"`` or ``"uniform"``);
JPS also reports ``stats["jump_points"]``, the jump points it expanded.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from offroad.mapping.grid import GridSpec
from offroad.mapping.serial import Serialized, serialized
from offroad.planning.costs import validate_cost_min
from offroad.planning.endpoints import cells_to_world, check_cell, resolve_endpoint, world_to_cell
from offroad.planning.jps import jps_kernel
from offroad.planning.radix_heap import float_bits, rh_pop, rh_push
from offroad.planning.result import PlanResult

SQRT2 = math.sqrt(2.0)
_INF_BITS = 0x7FF0000000000000  # bit pattern of +inf; finite non-negative floats are below
_CLOSED = 2  # cell flag bits: 1 passable, 2 closed, bits 2..5 the move into the cell
_START = 5  # move code of the start (code of a move dx, dy is (dx + 1) * 3 + dy + 2)
# Reduced-cost classes of the uniform kernel: f changes by (dp, dq), dp in [-3, 3],
# dq in [-2, 3]; slot = (dp + 3) * 6 + (dq + 2).
_N_CLASSES = 42


@njit(error_model="numpy", cache=True)
def octile(dx, dy, diag_step):
    """Octile distance in cells for ``|dx|, |dy|`` (Chebyshev when ``diag_step == 1``)."""
    ax = abs(dx)
    ay = abs(dy)
    if ax > ay:
        return ax + (diag_step - 1.0) * ay
    return ay + (diag_step - 1.0) * ax


@njit(cache=True)
def _prepare(bits, nx, ny, cells):
    """One pass over ``bits`` (the cost array viewed as int64): cell flags and cost range.

    Writes ``cells`` (``[(nx + 2) * (ny + 2)]`` uint8): 1 where ``cost < inf``, 0 elsewhere
    and on a one-cell border. For non-negative floats the int64 bit pattern orders like the
    value, so the minimum and finite maximum are integer reductions. Returns
    ``(suspect, lo, hi)``: ``suspect`` is True if some value is NaN or has its sign bit set
    (then the caller must check the array exactly); otherwise ``lo`` is the bit pattern of
    the minimum (``inf`` if none is finite) and ``hi`` that of the largest finite value
    (-1 if none).
    """
    w = ny + 2
    cells[:w] = 0
    cells[(nx + 1) * w :] = 0
    lo = _INF_BITS
    hi = -1
    suspect = 0
    for ix in range(nx):
        row = (ix + 1) * w
        cells[row] = 0
        cells[row + w - 1] = 0
        base = ix * ny
        for iy in range(ny):
            b = bits[base + iy]
            suspect |= (b < 0) | (b > _INF_BITS)
            lo = min(lo, b)
            fin = b < _INF_BITS
            hi = max(hi, b if fin else -1)
            cells[row + 1 + iy] = fin
    return suspect != 0, lo, hi


@njit(error_model="numpy", cache=True)
def _path_from_moves(cells, w, ny, goal):
    """Cells (unpadded flat indices) from the start to ``goal`` by following the moves."""
    k = 1
    n = goal
    while (cells[n] >> 2) != _START:
        m = (cells[n] >> 2) - 1
        n -= (m // 3 - 1) * w + (m % 3 - 1)
        k += 1
    path = np.empty(k, np.int64)
    n = goal
    for i in range(k - 1, -1, -1):
        x = n // w - 1
        path[i] = x * ny + (n - (x + 1) * w - 1)
        m = (cells[n] >> 2) - 1
        n -= (m // 3 - 1) * w + (m % 3 - 1)
    return path


@njit(error_model="numpy", cache=True)
def _move_tables(w, corner_cutting):
    """Tables over the 8-bit code of which neighbours are passable (bit k: move k, in the
    order dx, dy = (-1,-1), (-1,0), (-1,1), (0,-1), (0,1), (1,-1), (1,0), (1,1)).

    Returns ``(allowed, count, moves, offset, straight, code)``: the moves a passability
    code allows (with or without corner cutting), per move set its size and list, and per
    move the flat offset in the padded grid, whether it is straight and its move code.
    """
    offset = np.empty(8, np.int64)
    straight = np.empty(8, np.bool_)
    code = np.empty(8, np.uint8)
    k = 0
    for dx in range(-1, 2):
        for dy in range(-1, 2):
            if dx == 0 and dy == 0:
                continue
            offset[k] = dx * w + dy
            straight[k] = dx == 0 or dy == 0
            code[k] = ((dx + 1) * 3 + dy + 2) << 2
            k += 1
    # Side cells of each diagonal move: (dx, 0) and (0, dy).
    side_a = (1, 1, 1, 1, 1, 6, 6, 6)
    side_b = (3, 3, 4, 3, 4, 3, 3, 4)
    allowed = np.zeros(256, np.int64)
    count = np.zeros(256, np.int64)
    moves = np.zeros((256, 8), np.int64)
    for c in range(256):
        m = 0
        for k in range(8):
            if not (c >> k) & 1:
                continue
            sides = (c >> side_a[k]) & 1 and (c >> side_b[k]) & 1
            if not (straight[k] or corner_cutting or sides):
                continue
            m |= 1 << k
        allowed[c] = m
        n = 0
        for k in range(8):
            if (c >> k) & 1:
                moves[c, n] = k
                n += 1
        count[c] = n
    return allowed, count, moves, offset, straight, code


@njit(error_model="numpy", cache=True)
def _open_moves(cells, u, w, allowed):
    """Code of the moves out of ``u`` into passable, not yet closed cells."""
    r0 = u - w - 1
    r2 = u + w - 1
    n0 = cells[r0]
    n1 = cells[r0 + 1]
    n2 = cells[r0 + 2]
    n3 = cells[u - 1]
    n4 = cells[u + 1]
    n5 = cells[r2]
    n6 = cells[r2 + 1]
    n7 = cells[r2 + 2]
    pcode = (
        (n0 & 1)
        | (n1 & 1) << 1
        | (n2 & 1) << 2
        | (n3 & 1) << 3
        | (n4 & 1) << 4
        | (n5 & 1) << 5
        | (n6 & 1) << 6
        | (n7 & 1) << 7
    )
    ccode = (
        (n0 >> 1 & 1)
        | (n1 >> 1 & 1) << 1
        | (n2 >> 1 & 1) << 2
        | (n3 >> 1 & 1) << 3
        | (n4 >> 1 & 1) << 4
        | (n5 >> 1 & 1) << 5
        | (n6 >> 1 & 1) << 6
        | (n7 >> 1 & 1) << 7
    )
    return allowed[pcode] & ~ccode & 255


@njit(error_model="numpy", cache=True)
def _astar_graded(
    cost,
    cells,
    start,
    goal,
    cost_weight,
    resolution,
    diag_step,
    corner_cutting,
    h_scale,
    g,
    hkey,
    hnode,
    hnext,
):
    """A* on graded costs between padded flat cells ``start`` and ``goal``.

    ``cost`` is ``[nx, ny]``; ``cells`` the padded flags of :func:`_prepare` (the search
    adds the closed bit and the move into each reached cell); ``g`` (float64, padded size,
    any content) a work array; ``hkey`` (int64), ``hnode`` and ``hnext`` (int32) the entry
    pool of a radix heap on f (:mod:`offroad.planning.radix_heap`) with lazy deletion. Returns
    ``(status, total_cost, expansions, path_flat)`` with status 1 found, 0 unreachable, -1
    heap capacity exceeded (rerun with ``8 nx ny``).
    """
    nx, ny = cost.shape
    flat = cost.reshape(nx * ny)
    w = ny + 2
    allowed, count, moves, offset, straight, mcodes = _move_tables(w, corner_cutting)
    fofs = np.empty(8, np.int64)  # the same moves in the unpadded cost array
    mdx = np.empty(8, np.int64)  # and as (dx, dy)
    mdy = np.empty(8, np.int64)
    for k in range(8):
        fofs[k] = offset[k] - 2 * (-1 if k < 3 else (0 if k < 5 else 1))
        mdx[k] = -1 if k < 3 else (0 if k < 5 else 1)
        mdy[k] = offset[k] - mdx[k] * w
    cap = hnode.size - 8
    gx = goal // w
    gy = goal - gx * w
    g[start] = 0.0
    cells[start] |= _START << 2
    head = np.full(65, -1, np.int32)
    mask = np.int64(0)
    free = -1
    top = 0
    last = np.int64(0)
    mask, free, top = rh_push(hkey, hnode, hnext, head, mask, free, top, last, last, start)
    straight_len = resolution
    diag_len = resolution * diag_step
    dm1 = diag_step - 1.0
    inv_w = 1.0 / w  # floor(u / w) without an integer division; exact for u < 2**40
    expansions = 0
    found = False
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
        mc = _open_moves(cells, u, w, allowed)
        ncand = count[mc]
        if ncand == 0:
            continue
        ux = int((u + 0.5) * inv_w)
        uy = u - ux * w
        uflat = (ux - 1) * ny + uy - 1
        hx0 = ux - gx
        hy0 = uy - gy
        gu = g[u]
        for j in range(ncand):
            k = moves[mc, j]
            v = u + offset[k]
            step = straight_len if straight[k] else diag_len
            ng = gu + step * (1.0 + cost_weight * flat[uflat + fofs[k]])
            cv = cells[v]
            if cv > 1 and not ng < g[v]:
                continue
            if top >= cap:
                return -1, np.inf, expansions, np.empty(0, np.int64)
            g[v] = ng
            cells[v] = (cv & 3) | mcodes[k]
            ax = abs(hx0 + mdx[k])
            ay = abs(hy0 + mdy[k])
            h = max(ax, ay) + dm1 * min(ax, ay)  # octile, branch-free
            key = max(float_bits(ng + h_scale * h), last)
            mask, free, top = rh_push(hkey, hnode, hnext, head, mask, free, top, last, key, v)
    if not found:
        return 0, np.inf, expansions, np.empty(0, np.int64)
    return 1, g[goal], expansions, _path_from_moves(cells, w, ny, goal)


@njit(error_model="numpy", cache=True)
def _grow_queues(qkey, qnode, qhead, qtail, nact):
    """Double the capacity of the first ``nact`` ring-buffer queues (rows of ``qkey`` /
    ``qnode``, power-of-two capacity, ``head``/``tail`` counters), unwrapping each to start
    at 0; returns the new ``(keys, nodes)`` and resets ``qhead``/``qtail`` in place."""
    cap = qkey.shape[1]
    mask = cap - 1
    nk = np.empty((qkey.shape[0], 2 * cap), np.float64)
    nn = np.empty((qkey.shape[0], 2 * cap), np.int32)
    for a in range(nact):
        n = qtail[a] - qhead[a]
        for i in range(n):
            j = (qhead[a] + i) & mask
            nk[a, i] = qkey[a, j]
            nn[a, i] = qnode[a, j]
        qhead[a] = 0
        qtail[a] = n
    return nk, nn


@njit(error_model="numpy", cache=True)
def _astar_uniform(cells, ny, start, goal, diag_step, corner_cutting, gpq):
    """A* on a grid where every passable cell costs the same; see the module docstring.

    Costs are in units of one straight move: g of cell ``v`` is ``gpq[2v] + gpq[2v + 1] *
    diag_step``, integer counts of straight and diagonal moves (``gpq`` int32, twice the
    padded size, any content). ``cells`` as in :func:`_astar_graded`. Returns ``(status,
    p, q, expansions, path_flat)``.
    """
    w = ny + 2
    gx = goal // w
    gy = goal - gx * w
    inv_w = 1.0 / w
    allowed, count, moves, offset, straight, mcodes = _move_tables(w, corner_cutting)
    slot = np.full(_N_CLASSES, -1, np.int64)
    cap = 1024
    qkey = np.empty((_N_CLASSES, cap), np.float64)
    qnode = np.empty((_N_CLASSES, cap), np.int32)
    qhead = np.zeros(_N_CLASSES, np.int64)
    qtail = np.zeros(_N_CLASSES, np.int64)
    headkey = np.full(_N_CLASSES, np.inf)  # key at the head of each queue, inf if empty
    gpq[2 * start] = 0
    gpq[2 * start + 1] = 0
    cells[start] |= _START << 2
    # The start goes into the class of reduced cost (0, 0).
    slot[3 * 6 + 2] = 0
    nact = 1
    sx = start // w
    ax = abs(sx - gx)
    ay = abs(start - sx * w - gy)
    qkey[0, 0] = (max(ax, ay) - min(ax, ay)) + min(ax, ay) * diag_step
    headkey[0] = qkey[0, 0]
    qnode[0, 0] = start
    qtail[0] = 1
    expansions = 0
    found = False
    while True:
        # Pop: the smallest head over the queues (each queue is sorted).
        bc = 0
        best = headkey[0]
        for a in range(1, nact):
            kk = headkey[a]
            if kk < best:
                best = kk
                bc = a
        if best == np.inf:
            break
        mask = cap - 1
        h0 = qhead[bc]
        u = qnode[bc, h0 & mask]
        h0 += 1
        qhead[bc] = h0
        headkey[bc] = qkey[bc, h0 & mask] if qtail[bc] > h0 else np.inf
        cu = cells[u]
        if cu & _CLOSED:
            continue  # stale entry
        cells[u] = cu | _CLOSED
        if u == goal:
            found = True
            break
        expansions += 1
        mc = _open_moves(cells, u, w, allowed)
        ncand = count[mc]
        if ncand == 0:
            continue
        ux = int((u + 0.5) * inv_w)
        uy = u - ux * w
        pu = gpq[2 * u]
        qu = gpq[2 * u + 1]
        ax = abs(ux - gx)
        ay = abs(uy - gy)
        fp_u = pu + max(ax, ay) - min(ax, ay)
        fq_u = qu + min(ax, ay)
        gu_s = pu + 1 + qu * diag_step
        gu_d = pu + (qu + 1) * diag_step
        for j in range(ncand):
            k = moves[mc, j]
            v = u + offset[k]
            if straight[k]:
                np_ = pu + 1
                nq = qu
                ng = gu_s
            else:
                np_ = pu
                nq = qu + 1
                ng = gu_d
            cv = cells[v]
            if cv > 1 and not ng < gpq[2 * v] + gpq[2 * v + 1] * diag_step:
                continue
            gpq[2 * v] = np_
            gpq[2 * v + 1] = nq
            cells[v] = (cv & 3) | mcodes[k]
            vx = int((v + 0.5) * inv_w)
            ax = abs(vx - gx)
            ay = abs(v - vx * w - gy)
            mx = max(ax, ay)
            mn = min(ax, ay)
            fp = np_ + mx - mn
            fq = nq + mn
            c = (fp - fp_u + 3) * 6 + (fq - fq_u + 2)
            a = slot[c]
            if a < 0:
                a = nact
                slot[c] = a
                nact += 1
            if qtail[a] - qhead[a] == cap:
                qkey, qnode = _grow_queues(qkey, qnode, qhead, qtail, nact)
                cap *= 2
            key = fp + fq * diag_step
            t = qtail[a]
            if t == qhead[a]:
                headkey[a] = key
            qkey[a, t & (cap - 1)] = key
            qnode[a, t & (cap - 1)] = v
            qtail[a] = t + 1
    if not found:
        return 0, 0, 0, expansions, np.empty(0, np.int64)
    return 1, gpq[2 * goal], gpq[2 * goal + 1], expansions, _path_from_moves(cells, w, ny, goal)


class AStarPlanner(Serialized):
    """Optimal grid planner (A*) on a float costmap; a
    :class:`~offroad.planning.planner.GridPlanner` (``stats["planner"]`` is ``"astar"``).

    The planner keeps its work arrays between calls on grids of the same shape, so one
    instance must not be used from several threads at once.

    Args:
        cost_weight: ``w`` in the move cost ``step * resolution * (1 + w * cost)``; ``>= 0``.
        unit_diagonal: Charge diagonal moves like straight ones (``pyastar2d``'s model).
        corner_cutting: Allow a diagonal move between two impassable cells.
        snap_radius: If the start or goal cell is impassable, use the nearest passable cell
            within this radius, metres (0 disables snapping).
    """

    def __init__(
        self,
        *,
        cost_weight: float = 1.0,
        unit_diagonal: bool = False,
        corner_cutting: bool = False,
        snap_radius: float = 0.0,
    ) -> None:
        if not (math.isfinite(cost_weight) and cost_weight >= 0.0):
            raise ValueError(f"cost_weight must be finite and >= 0, got {cost_weight!r}")
        if not (math.isfinite(snap_radius) and snap_radius >= 0.0):
            raise ValueError(f"snap_radius must be finite and >= 0, got {snap_radius!r}")
        self.cost_weight = float(cost_weight)
        self.unit_diagonal = bool(unit_diagonal)
        self.corner_cutting = bool(corner_cutting)
        self.snap_radius = float(snap_radius)
        self._work: tuple | None = None
        self._jps_work: tuple | None = None
        self._heap_work: tuple | None = None
        self._jps_heap_cap: int | None = None  # initial JPS open-list capacity (None: auto)

    @property
    def diag_step(self) -> float:
        """Length of a diagonal step, cells."""
        return 1.0 if self.unit_diagonal else SQRT2

    @serialized
    def plan(self, spec: GridSpec, cost: np.ndarray, start_world, goal_world) -> PlanResult:
        """Plan between two world points ``(x, y)`` (metres, world frame).

        Args:
            spec: 2D grid geometry of ``cost``.
            cost: ``[nx, ny]`` float cell costs (``np.inf`` = impassable).
            start_world: Start ``(x, y[, yaw])``; only ``x, y`` are used.
            goal_world: Goal ``(x, y)``.

        Raises:
            OutsideMapError: start or goal outside the map.
            ValueError: bad cost array.
        """
        cost, lo, hi, passable = self._prepare(cost, spec)
        start = world_to_cell(spec, start_world, "start")
        goal = world_to_cell(spec, goal_world, "goal")
        return self._plan(spec, cost, lo, hi, passable, start, goal)

    @serialized
    def plan_cells(self, spec: GridSpec, cost: np.ndarray, start_cell, goal_cell) -> PlanResult:
        """Plan between two grid cells ``(ix, iy)``; see :meth:`plan`."""
        cost, lo, hi, passable = self._prepare(cost, spec)
        start = check_cell(spec.shape, start_cell, "start")
        goal = check_cell(spec.shape, goal_cell, "goal")
        return self._plan(spec, cost, lo, hi, passable, start, goal)

    def _buffers(self, shape: tuple[int, int]):
        """(cell flags, g) work arrays for the padded grid, reused between calls."""
        if self._work is None or self._work[0] != shape:
            size = (shape[0] + 2) * (shape[1] + 2)
            self._work = (shape, np.empty(size, np.uint8), np.empty(size, np.float64))
            self._jps_work = None
        return self._work[1:]

    def _heap_buffers(self, cap: int):
        """Entry pool of the graded kernel's radix heap, kept across calls (any content)."""
        if self._heap_work is None or self._heap_work[0].size < cap:
            self._heap_work = (
                np.empty(cap, np.int64),
                np.empty(cap, np.int32),
                np.empty(cap, np.int32),
            )
        return self._heap_work

    def _jps_buffers(self, heap_cap: int):
        """(parent, heap keys, heap cells, heap links) of the JPS kernel, reused."""
        size = self._work[1].size
        if self._jps_work is None or self._jps_work[1].size != heap_cap:
            self._jps_work = (
                np.empty(size, np.int32),
                np.empty(heap_cap, np.int64),
                np.empty(heap_cap, np.int32),
                np.empty(heap_cap, np.int32),
            )
        return self._jps_work

    def _prepare(self, cost: np.ndarray, spec: GridSpec):
        """Validate ``cost``; return it (float64, C order), its finite min and max, and the
        padded passability mask."""
        arr = np.asarray(cost)
        if not (arr.dtype == np.float64 and arr.ndim == 2 and arr.flags.c_contiguous):
            arr, _ = validate_cost_min(arr, spec)
        elif tuple(arr.shape) != tuple(spec.shape) or spec.ndim != 2:
            validate_cost_min(arr, spec)  # raises the layout error
        passable = self._buffers(arr.shape)[0]
        suspect, lo, hi = _prepare(arr.reshape(-1).view(np.int64), *arr.shape, passable)
        if suspect:
            # NaN, a negative value or -0.0: the exact check raises or gives the minimum.
            arr, lo_f = validate_cost_min(arr, spec)
            finite = arr[np.isfinite(arr)]
            return arr, lo_f, float(finite.max()) if finite.size else -math.inf, passable
        lo_f = float(np.int64(lo).view(np.float64))
        hi_f = float(np.int64(hi).view(np.float64)) if hi >= 0 else -math.inf
        return arr, lo_f, hi_f, passable

    @serialized
    def reset(self) -> None:
        """Nothing to forget: A* keeps only scratch buffers between queries."""

    def _plan(self, spec, cost, min_cost, max_cost, passable, start, goal) -> PlanResult:
        result = self._search(spec, cost, min_cost, max_cost, passable, start, goal)
        result.stats["planner"] = "astar"
        return result

    def _search(self, spec, cost, min_cost, max_cost, passable, start, goal) -> PlanResult:
        radius_cells = self.snap_radius / spec.resolution
        # the goal first, so that an impassable start snaps to a cell connected to it
        gcell, goal_why = resolve_endpoint(cost, goal, radius_cells, "goal")
        s, why = resolve_endpoint(
            cost, start, radius_cells, "start", gcell, corner_cutting=self.corner_cutting
        )
        if s is None:
            return PlanResult.no_path(why, 0, start, goal)
        if gcell is None:
            return PlanResult.no_path(goal_why, 0, s, goal)
        nx, ny = cost.shape
        w = ny + 2
        g = self._buffers(cost.shape)[1]
        sp = (s[0] + 1) * w + s[1] + 1
        gp = (gcell[0] + 1) * w + gcell[1] + 1
        if not math.isfinite(min_cost):
            min_cost = 0.0
        step = spec.resolution * (1.0 + self.cost_weight * min_cost)
        stats = {}
        uniform = min_cost == max_cost or self.cost_weight == 0.0
        if uniform and not self.unit_diagonal:
            # Rare overflow of the open list: rerun with a larger one.
            cap = self._jps_heap_cap or max(4096, nx * ny // 16)
            while True:
                parent, hkey, hnode, hnext = self._jps_buffers(cap)
                status, jump_points, expansions, path = jps_kernel(
                    passable, ny, sp, gp, self.corner_cutting, g, parent, hkey, hnode, hnext
                )
                if status >= 0:
                    break
                passable &= 1
                cap = 4 * hkey.size
            stats = {"kernel": "jps", "jump_points": int(jump_points)}
            if status == 1:
                d = np.abs(np.diff(np.stack([path // ny, path % ny], axis=1), axis=0))
                q = int(np.count_nonzero(d[:, 0] & d[:, 1]))
                total = step * ((len(path) - 1 - q) + q * SQRT2)
        elif uniform:
            status, p, q, expansions, path = _astar_uniform(
                passable, ny, sp, gp, self.diag_step, self.corner_cutting, g.view(np.int32)
            )
            total = step * (p + q * self.diag_step)
            stats = {"kernel": "uniform"}
        else:
            stats = {"kernel": "graded"}
            # Lazy deletion pushes at most 8 entries per cell; start smaller, rerun if needed.
            n = nx * ny
            for cap in (2 * n + 16, 8 * n + 16):
                hkey, hnode, hnext = self._heap_buffers(cap)
                status, total, expansions, path = _astar_graded(
                    cost,
                    passable,
                    sp,
                    gp,
                    self.cost_weight,
                    spec.resolution,
                    self.diag_step,
                    self.corner_cutting,
                    step,
                    g,
                    hkey,
                    hnode,
                    hnext,
                )
                if status >= 0:
                    break
                passable &= 1
        if status != 1:
            result = PlanResult.no_path(
                f"goal cell {gcell} is not reachable from start cell {s}", expansions, s, gcell
            )
            result.stats.update(stats)
            return result
        cells = np.stack([path // ny, path % ny], axis=1)
        return PlanResult(
            found=True,
            cells=cells,
            points_world=cells_to_world(spec, cells),
            cost=float(total),
            expansions=int(expansions),
            start_cell=s,
            goal_cell=gcell,
            stats=stats,
        )


def path_cost(
    cost: np.ndarray,
    cells: np.ndarray,
    resolution: float,
    cost_weight: float,
    unit_diagonal: bool = False,
) -> float:
    """Cost of a cell path under the move model (``inf`` if it enters an impassable cell)."""
    cells = np.asarray(cells, dtype=np.int64)
    if len(cells) < 2:
        return 0.0
    d = np.abs(np.diff(cells, axis=0))
    if np.any(d.max(axis=1) != 1):
        raise ValueError("cells must be a chain of 8-connected neighbours")
    diag = np.all(d == 1, axis=1)
    step = np.where(diag, 1.0 if unit_diagonal else SQRT2, 1.0)
    c = cost[cells[1:, 0], cells[1:, 1]]
    if not np.all(np.isfinite(c)):
        return float("inf")
    return float(np.sum(resolution * step * (1.0 + cost_weight * c)))
