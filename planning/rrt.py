"""RRT* (Karaman & Frazzoli 2011) on the same float costmap, the sampling-based
:class:`~offroad.planning.planner.GridPlanner`.

Vertices are cell centres. An edge is valid if points sampled every quarter cell along it
all fall on passable cells; its cost approximates the grid move model, ``length * (1 + w *
mean cost of the sampled cells)``. Random numbers come from the planner's seeded
``numpy.random.Generator`` (drawn up front for each query), so a seed gives bit-identical
trees.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from offroad.mapping.grid import GridSpec
from offroad.mapping.serial import Serialized, serialized
from offroad.planning.costs import validate_cost
from offroad.planning.endpoints import resolve_endpoint, world_to_cell
from offroad.planning.result import PlanResult


@njit(cache=True)
def _segment(flat, nx, ny, res, x0, y0, x1, y1, w):
    """(free, cost) of the straight edge between two points in grid units (cells)."""
    dx = x1 - x0
    dy = y1 - y0
    length = math.sqrt(dx * dx + dy * dy)
    n = max(1, int(math.ceil(length * 4.0)))
    acc = 0.0
    for i in range(1, n + 1):
        t = i / n
        ix = int(math.floor(x0 + t * dx))
        iy = int(math.floor(y0 + t * dy))
        if ix < 0 or ix >= nx or iy < 0 or iy >= ny:
            return False, np.inf
        c = flat[ix * ny + iy]
        if not c < np.inf:
            return False, np.inf
        acc += c
    return True, res * length * (1.0 + w * acc / n)


@njit(cache=True)
def _rrt_star(cost, start, goal, samples, step, goal_bias, goal_tol, gamma, w, res):
    """Grow an RRT* tree in cell units; returns (found, path_cells[K, 2], cost, nodes)."""
    nx, ny = cost.shape
    flat = cost.reshape(nx * ny)
    m = samples.shape[0]
    cap = m + 1
    px = np.empty(cap)
    py = np.empty(cap)
    parent = np.full(cap, -1, np.int64)
    cst = np.empty(cap)
    first_child = np.full(cap, -1, np.int64)
    next_sib = np.full(cap, -1, np.int64)
    occupied = np.zeros(nx * ny, np.uint8)
    near = np.empty(cap, np.int64)
    near_cost = np.empty(cap)
    stack = np.empty(cap, np.int64)
    candidates = np.empty(cap, np.int64)
    n_cand = 0
    gx = goal[0] + 0.5
    gy = goal[1] + 0.5
    px[0] = start[0] + 0.5
    py[0] = start[1] + 0.5
    cst[0] = 0.0
    occupied[start[0] * ny + start[1]] = 1
    n = 1
    if start[0] == goal[0] and start[1] == goal[1]:
        candidates[0] = 0
        n_cand = 1
    for it in range(m):
        if samples[it, 2] < goal_bias:
            sx = gx
            sy = gy
        else:
            sx = samples[it, 0] * nx
            sy = samples[it, 1] * ny
        best = np.inf
        k_near = 0
        for k in range(n):
            d = (px[k] - sx) ** 2 + (py[k] - sy) ** 2
            if d < best:
                best = d
                k_near = k
        d = math.sqrt(best)
        if d > step:
            sx = px[k_near] + (sx - px[k_near]) * step / d
            sy = py[k_near] + (sy - py[k_near]) * step / d
        ix = min(max(int(math.floor(sx)), 0), nx - 1)
        iy = min(max(int(math.floor(sy)), 0), ny - 1)
        cell = ix * ny + iy
        if occupied[cell] or not flat[cell] < np.inf:
            continue
        qx = ix + 0.5
        qy = iy + 0.5
        ok, c_near = _segment(flat, nx, ny, res, px[k_near], py[k_near], qx, qy, w)
        if not ok:
            continue
        # Choose the cheapest parent among the nodes within the shrinking RRT* radius.
        radius = min(gamma * math.sqrt(math.log(n + 1.0) / (n + 1.0)), 2.0 * step)
        r2 = radius * radius
        n_near = 0
        best_parent = k_near
        best_cost = cst[k_near] + c_near
        for k in range(n):
            if (px[k] - qx) ** 2 + (py[k] - qy) ** 2 > r2 or k == k_near:
                continue
            ok, c = _segment(flat, nx, ny, res, px[k], py[k], qx, qy, w)
            if not ok:
                continue
            near[n_near] = k
            near_cost[n_near] = c
            n_near += 1
            if cst[k] + c < best_cost:
                best_cost = cst[k] + c
                best_parent = k
        q = n
        n += 1
        px[q] = qx
        py[q] = qy
        cst[q] = best_cost
        parent[q] = best_parent
        next_sib[q] = first_child[best_parent]
        first_child[best_parent] = q
        occupied[cell] = 1
        # Rewire: neighbours that are cheaper through q (edge costs are symmetric here
        # only approximately, so re-evaluate the reverse edge).
        for j in range(n_near):
            k = near[j]
            if k == best_parent:
                continue
            ok, c = _segment(flat, nx, ny, res, qx, qy, px[k], py[k], w)
            if not ok or best_cost + c >= cst[k]:
                continue
            old = parent[k]
            prev = -1
            ch = first_child[old]
            while ch != k:
                prev = ch
                ch = next_sib[ch]
            if prev < 0:
                first_child[old] = next_sib[k]
            else:
                next_sib[prev] = next_sib[k]
            parent[k] = q
            next_sib[k] = first_child[q]
            first_child[q] = k
            delta = best_cost + c - cst[k]
            top = 0
            stack[0] = k
            top = 1
            while top > 0:
                top -= 1
                u = stack[top]
                cst[u] += delta
                ch = first_child[u]
                while ch >= 0:
                    stack[top] = ch
                    top += 1
                    ch = next_sib[ch]
        if (qx - gx) ** 2 + (qy - gy) ** 2 <= goal_tol * goal_tol:
            candidates[n_cand] = q
            n_cand += 1
    best_total = np.inf
    best_k = -1
    for j in range(n_cand):
        k = candidates[j]
        if px[k] == gx and py[k] == gy:
            total = cst[k]
        else:
            ok, c = _segment(flat, nx, ny, res, px[k], py[k], gx, gy, w)
            if not ok:
                continue
            total = cst[k] + c
        if total < best_total:
            best_total = total
            best_k = k
    if best_k < 0:
        return False, np.empty((0, 2), np.int64), np.inf, n
    length = 1
    k = best_k
    while parent[k] >= 0:
        k = parent[k]
        length += 1
    ends_at_goal = px[best_k] == gx and py[best_k] == gy
    total_len = length if ends_at_goal else length + 1
    path = np.empty((total_len, 2), np.int64)
    if not ends_at_goal:
        path[total_len - 1, 0] = goal[0]
        path[total_len - 1, 1] = goal[1]
    k = best_k
    for i in range(length - 1, -1, -1):
        path[i, 0] = int(math.floor(px[k]))
        path[i, 1] = int(math.floor(py[k]))
        k = parent[k]
    return True, path, best_total, n


class RRTStarPlanner(Serialized):
    """Sampling-based planner (RRT*) with the same interface and result as A*; a
    :class:`~offroad.planning.planner.GridPlanner` (``stats["planner"]`` is ``"rrt_star"``).

    Every query grows a new tree from the start, drawing its samples from the planner's own
    generator: a sequence of queries after :meth:`reset` (or construction) gives
    bit-identical trees, and each query of the sequence draws fresh samples. Each thread
    has its own generator, so threads sharing one planner get the trees each would grow
    with a planner of its own.

    Args:
        max_iterations: Sample budget; no path within it is reported as "no path".
        step: Steering distance, metres.
        goal_bias: Probability of sampling the goal.
        goal_tolerance: A vertex this close to the goal (metres) may connect to it.
        cost_weight: ``w`` in the edge cost ``length * (1 + w * mean cost)``.
        snap_radius: Snap an impassable start/goal to a passable cell within this radius, m.
        seed: Seed of the generator (``max_iterations x 3`` uniforms are drawn per query).
    """

    def __init__(
        self,
        *,
        max_iterations: int = 5000,
        step: float = 1.0,
        goal_bias: float = 0.05,
        goal_tolerance: float = 1.0,
        cost_weight: float = 1.0,
        snap_radius: float = 0.0,
        seed: int = 0,
    ) -> None:
        if int(max_iterations) < 1:
            raise ValueError(f"max_iterations must be >= 1, got {max_iterations!r}")
        for name, val in (("step", step), ("goal_tolerance", goal_tolerance)):
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"{name} must be > 0, got {val!r}")
        if not 0.0 <= goal_bias <= 1.0:
            raise ValueError(f"goal_bias must be in [0, 1], got {goal_bias!r}")
        if not (math.isfinite(cost_weight) and cost_weight >= 0.0):
            raise ValueError(f"cost_weight must be finite and >= 0, got {cost_weight!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        self.max_iterations = int(max_iterations)
        self.step = float(step)
        self.goal_bias = float(goal_bias)
        self.goal_tolerance = float(goal_tolerance)
        self.cost_weight = float(cost_weight)
        self.snap_radius = float(snap_radius)
        self.seed = int(seed)
        self.reset()

    @serialized
    def reset(self) -> None:
        """Restart the generator (of every thread) from the seed."""
        self.reset_per_thread()

    def _rng(self) -> np.random.Generator:
        """The calling thread's generator."""
        return self.per_thread(lambda: np.random.default_rng(self.seed))

    @serialized
    def plan(self, spec: GridSpec, cost: np.ndarray, start_world, goal_world) -> PlanResult:
        """Plan between world points ``(x, y)`` (metres); see :class:`AStarPlanner`."""
        cost = validate_cost(cost, spec)
        start = world_to_cell(spec, start_world, "start")
        goal = world_to_cell(spec, goal_world, "goal")
        radius_cells = self.snap_radius / spec.resolution
        gcell, goal_why = resolve_endpoint(cost, goal, radius_cells, "goal")
        s, why = resolve_endpoint(cost, start, radius_cells, "start", gcell)
        if s is None:
            return self._no_path(why, 0, start, goal)
        if gcell is None:
            return self._no_path(goal_why, 0, s, goal)
        samples = self._rng().random((self.max_iterations, 3))
        res = spec.resolution
        free_cells = float(np.count_nonzero(np.isfinite(cost)))
        # gamma > 2 (1 + 1/d)^(1/d) (|X_free| / zeta_d)^(1/d), d = 2, in cell units.
        gamma = 2.0 * math.sqrt(1.5) * math.sqrt(free_cells / math.pi) * 1.1
        found, cells, total, nodes = _rrt_star(
            cost,
            np.array(s, np.int64),
            np.array(gcell, np.int64),
            samples,
            self.step / res,
            self.goal_bias,
            self.goal_tolerance / res,
            gamma,
            self.cost_weight,
            res,
        )
        if not found:
            return self._no_path(
                f"no path found within {self.max_iterations} iterations",
                self.max_iterations,
                s,
                gcell,
            )
        return PlanResult(
            found=True,
            cells=cells,
            points_world=spec.index_to_world(cells),
            cost=float(total),
            expansions=self.max_iterations,
            start_cell=s,
            goal_cell=gcell,
            stats={"planner": "rrt_star", "nodes": int(nodes)},
        )

    @staticmethod
    def _no_path(reason, expansions, start_cell, goal_cell) -> PlanResult:
        result = PlanResult.no_path(reason, expansions, start_cell, goal_cell)
        result.stats["planner"] = "rrt_star"
        return result
