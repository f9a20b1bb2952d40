"""A* on the 8-connected cell graph of a float costmap (numba, array-based binary heap).

Move model (shared with :mod:`planning.dstar_lite`): moving from a cell into a neighbour
``v`` costs ``resolution * step * (1 + w * cost[v])`` metres, where ``step`` is 1 for a
straight move and ``sqrt(2)`` for a diagonal one (or 1 in ``unit_diagonal`` mode, which
charges moves the way ``pyastar2d`` does) and ``w`` is ``cost_weight``. Cells with
non-finite cost cannot be entered. Without ``corner_cutting`` a diagonal move also needs
both cells it squeezes between to be passable. The start cell's own cost is never charged.

Heuristic: octile distance (Chebyshev in ``unit_diagonal`` mode) times the cheapest possible
step, ``resolution * (1 + w * min cost)``; it is consistent, so every cell is expanded once
and the result is optimal. The open list is a 4-ary heap on f with lazy deletion.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mapping.grid import GridSpec
from planning.costs import validate_cost_min
from planning.endpoints import cells_to_world, check_cell, resolve_endpoint, world_to_cell
from planning.result import PlanResult

SQRT2 = math.sqrt(2.0)
_DX = (-1, -1, -1, 0, 0, 1, 1, 1)
_DY = (-1, 0, 1, -1, 1, -1, 0, 1)


@njit(error_model="numpy", cache=True)
def octile(dx, dy, diag_step):
    """Octile distance in cells for ``|dx|, |dy|`` (Chebyshev when ``diag_step == 1``)."""
    ax = abs(dx)
    ay = abs(dy)
    if ax > ay:
        return ax + (diag_step - 1.0) * ay
    return ay + (diag_step - 1.0) * ax


@njit(error_model="numpy", cache=True)
def _astar_kernel(
    cost,
    start,
    goal,
    cost_weight,
    resolution,
    diag_step,
    corner_cutting,
    h_scale,
    state,
    g,
    par,
    hk,
    hn,
):
    """A* from flat ``start`` to flat ``goal`` on ``cost`` ``[nx, ny]``.

    Work arrays: ``state`` (``[nx * ny]`` uint8, all zero: 0 new, 1 open, 2 closed), ``g``
    (float64) and ``par`` (int64), and a 4-ary min-heap on f with lazy deletion, ``hk``
    (float64 keys) and ``hn`` (int64 nodes). Only entries the search writes are read, so
    they may be uninitialised. Returns ``(status, total_cost, expansions, path_flat)`` with
    status 1 found, 0 unreachable, -1 heap capacity exceeded (rerun with ``8 nx ny``).
    """
    nx, ny = cost.shape
    flat = cost.reshape(nx * ny)
    cap = hn.size
    gx = goal // ny
    gy = goal % ny
    g[start] = 0.0
    par[start] = -1
    state[start] = 1
    hk[0] = 0.0
    hn[0] = start
    size = 1
    straight = resolution
    diag = resolution * diag_step
    dm1 = diag_step - 1.0
    # floor(u / ny) without an integer division; exact for u < 2**40.
    inv_ny = 1.0 / ny
    expansions = 0
    found = False
    while size > 0:
        # Pop the root of the 4-ary heap.
        u = hn[0]
        size -= 1
        kf = hk[size]
        kn = hn[size]
        i = 0
        while True:
            c = 4 * i + 1
            if c >= size:
                break
            m = c
            mk = hk[c]
            e = min(c + 4, size)
            for q in range(c + 1, e):
                if hk[q] < mk:
                    mk = hk[q]
                    m = q
            if mk < kf:
                hk[i] = mk
                hn[i] = hn[m]
                i = m
            else:
                break
        hk[i] = kf
        hn[i] = kn
        if state[u] == 2:
            continue  # stale entry
        state[u] = 2
        if u == goal:
            found = True
            break
        expansions += 1
        ux = int((u + 0.5) * inv_ny)
        uy = u - ux * ny
        gu = g[u]
        for dx in range(-1, 2):
            vx = ux + dx
            if vx < 0 or vx >= nx:
                continue
            for dy in range(-1, 2):
                if dx == 0 and dy == 0:
                    continue
                vy = uy + dy
                if vy < 0 or vy >= ny:
                    continue
                v = vx * ny + vy
                sv = state[v]
                if sv == 2:
                    continue
                cv = flat[v]
                if not cv < np.inf:
                    continue
                if dx != 0 and dy != 0:
                    if not corner_cutting and (
                        not flat[vx * ny + uy] < np.inf or not flat[ux * ny + vy] < np.inf
                    ):
                        continue
                    step = diag
                else:
                    step = straight
                ng = gu + step * (1.0 + cost_weight * cv)
                if sv == 0 or ng < g[v]:
                    if size == cap:
                        return -1, np.inf, expansions, np.empty(0, np.int64)
                    g[v] = ng
                    par[v] = u
                    state[v] = 1
                    ax = abs(vx - gx)
                    ay = abs(vy - gy)
                    h = ax + dm1 * ay if ax > ay else ay + dm1 * ax
                    f = ng + h_scale * h
                    # Push: sift up from the new last slot.
                    j = size
                    size += 1
                    while j > 0:
                        p = (j - 1) >> 2
                        if f < hk[p]:
                            hk[j] = hk[p]
                            hn[j] = hn[p]
                            j = p
                        else:
                            break
                    hk[j] = f
                    hn[j] = v
    if not found:
        return 0, np.inf, expansions, np.empty(0, np.int64)
    k = 1
    n = goal
    while par[n] >= 0:
        n = par[n]
        k += 1
    path = np.empty(k, np.int64)
    n = goal
    for i in range(k - 1, -1, -1):
        path[i] = n
        n = par[n]
    return 1, g[goal], expansions, path


class AStarPlanner:
    """Optimal grid planner (A*) on a float costmap.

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

    @property
    def diag_step(self) -> float:
        """Length of a diagonal step, cells."""
        return 1.0 if self.unit_diagonal else SQRT2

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
        cost, min_cost = validate_cost_min(cost, spec)
        start = world_to_cell(spec, start_world, "start")
        goal = world_to_cell(spec, goal_world, "goal")
        return self._plan(spec, cost, min_cost, start, goal)

    def plan_cells(self, spec: GridSpec, cost: np.ndarray, start_cell, goal_cell) -> PlanResult:
        """Plan between two grid cells ``(ix, iy)``; see :meth:`plan`."""
        cost, min_cost = validate_cost_min(cost, spec)
        start = check_cell(spec.shape, start_cell, "start")
        goal = check_cell(spec.shape, goal_cell, "goal")
        return self._plan(spec, cost, min_cost, start, goal)

    def _plan(self, spec, cost, min_cost, start, goal) -> PlanResult:
        radius_cells = self.snap_radius / spec.resolution
        s, why = resolve_endpoint(cost, start, radius_cells, "start")
        if s is None:
            return PlanResult.no_path(why, 0, start, goal)
        gcell, why = resolve_endpoint(cost, goal, radius_cells, "goal")
        if gcell is None:
            return PlanResult.no_path(why, 0, s, goal)
        nx, ny = cost.shape
        n = nx * ny
        if not math.isfinite(min_cost):
            min_cost = 0.0
        h_scale = spec.resolution * (1.0 + self.cost_weight * min_cost)
        # calloc'ed / uninitialised work arrays: only pages the search touches are mapped.
        # Lazy deletion pushes at most 8 entries per cell; start smaller, rerun if needed.
        for cap in (2 * n + 16, 8 * n + 16):
            status, total, expansions, path = _astar_kernel(
                cost,
                s[0] * ny + s[1],
                gcell[0] * ny + gcell[1],
                self.cost_weight,
                spec.resolution,
                self.diag_step,
                self.corner_cutting,
                h_scale,
                np.zeros(n, np.uint8),
                np.empty(n, np.float64),
                np.empty(n, np.int64),
                np.empty(cap, np.float64),
                np.empty(cap, np.int64),
            )
            if status >= 0:
                break
        found = status == 1
        if not found:
            return PlanResult.no_path(
                f"goal cell {gcell} is not reachable from start cell {s}", expansions, s, gcell
            )
        cells = np.stack([path // ny, path % ny], axis=1)
        return PlanResult(
            found=True,
            cells=cells,
            points_world=cells_to_world(spec, cells),
            cost=float(total),
            expansions=int(expansions),
            start_cell=s,
            goal_cell=gcell,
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
