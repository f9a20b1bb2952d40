"""Planning benchmarks: A* vs pyastar2d and scipy Dijkstra; D* Lite vs A* replanning.

Prints Markdown tables. Every number is measured in this run, side by side with its
reference (single thread; the A* table: best of ``--repeat`` interleaved rounds).

    python bench/bench_planning.py            # everything
    python bench/bench_planning.py --quick    # 1024^2 grids only, skip scipy on 2048^2
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import pyastar2d
from scipy.ndimage import gaussian_filter
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from offroad.mapping.grid import GridSpec
from offroad.planning.astar import AStarPlanner
from offroad.planning.dstar_lite import DStarLite

# ---------------------------------------------------------------- grids


def grid_walls(n: int, seed: int) -> np.ndarray:
    """Unit cost (cell cost 0) with 20 % random impassable cells."""
    rng = np.random.default_rng(seed)
    cost = np.zeros((n, n))
    cost[rng.random((n, n)) < 0.2] = np.inf
    cost[:4, :4] = 0.0
    cost[-4:, -4:] = 0.0
    return cost


def grid_discs(n: int, seed: int) -> np.ndarray:
    """Cell weights 1..10 (cost 0..9 with w = 1) plus random disc obstacles."""
    rng = np.random.default_rng(seed)
    cost = rng.integers(0, 10, (n, n)).astype(float)
    for _ in range(n // 8):
        cx, cy = rng.integers(0, n, 2)
        r = int(rng.integers(3, n // 40 + 4))
        x0, x1 = max(cx - r, 0), min(cx + r + 1, n)
        y0, y1 = max(cy - r, 0), min(cy + r + 1, n)
        gx, gy = np.meshgrid(np.arange(x0, x1) - cx, np.arange(y0, y1) - cy, indexing="ij")
        block = cost[x0:x1, y0:y1]
        block[gx * gx + gy * gy < r * r] = np.inf
    m = n // 32
    cost[:m, :m] = np.minimum(cost[:m, :m], 9.0)
    cost[-m:, -m:] = np.minimum(cost[-m:, -m:], 9.0)
    return cost


def best_of(repeat: int, fn, *args, **kwargs) -> tuple[float, object]:
    """Best wall time (ms) of ``repeat`` calls, and the last result."""
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        best = min(best, time.perf_counter() - t0)
    return best * 1e3, out


def interleaved_best(repeat: int, *calls) -> list[tuple[float, object]]:
    """``(best ms, last result)`` per ``(fn, args, kwargs)``, the calls made in turn,
    ``repeat`` rounds."""
    best = [math.inf] * len(calls)
    out: list[object] = [None] * len(calls)
    for _ in range(repeat):
        for i, (fn, args, kwargs) in enumerate(calls):
            t0 = time.perf_counter()
            out[i] = fn(*args, **kwargs)
            best[i] = min(best[i], time.perf_counter() - t0)
    return [(b * 1e3, o) for b, o in zip(best, out, strict=True)]


def fresh_plan(spec, cost, start, goal):
    """A* with a new planner (new work arrays) per call."""
    return AStarPlanner(cost_weight=1.0).plan_cells(spec, cost, start, goal)


def scipy_graph(cost: np.ndarray) -> csr_matrix:
    """8-connected graph of the A* move model (sqrt(2) diagonals, no corner cutting)."""
    nx, ny = cost.shape
    passable = np.isfinite(cost)
    flat = np.arange(nx * ny, dtype=np.int64).reshape(nx, ny)
    rows, cols, vals = [], [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            if dx == 0 and dy == 0:
                continue
            us = (slice(max(-dx, 0), nx - max(dx, 0)), slice(max(-dy, 0), ny - max(dy, 0)))
            vs = (slice(max(dx, 0), nx + min(dx, 0)), slice(max(dy, 0), ny + min(dy, 0)))
            ok = passable[vs].copy()
            if dx != 0 and dy != 0:
                side_a = (vs[0], us[1])
                side_b = (us[0], vs[1])
                ok &= passable[side_a] & passable[side_b]
            step = math.sqrt(2.0) if dx and dy else 1.0
            rows.append(flat[us][ok])
            cols.append(flat[vs][ok])
            vals.append(step * (1.0 + cost[vs][ok]))
    r, c, v = (np.concatenate(a) for a in (rows, cols, vals))
    return csr_matrix((v, (r, c)), shape=(nx * ny, nx * ny))


# ---------------------------------------------------------------- A* table


def bench_astar(sizes, repeat: int, scipy_max: int) -> None:
    print("\n## A* (numba) vs pyastar2d (C++) vs scipy Dijkstra, corner to corner\n")
    print(
        "Columns: A* with true sqrt(2) diagonals, default (no corner cutting) and with "
        "corner cutting (pyastar2d's connectivity); A* in pyastar2d's own move model (unit "
        "diagonals, cell weight on entry: the same problem pyastar2d solves). Ratios are A* "
        "time / pyastar2d time (below 1: A* is faster). Each planner instance is reused "
        "across repeats, as a replanning robot would (work arrays are kept); the column "
        "'fresh' is A* sqrt2 with a new planner per call (its arrays' first-touch cost "
        "included). Uniform-cost grids (walls) run Jump Point Search for sqrt(2) diagonals "
        "(expansions: distinct cells its rays reached; jump points: points it expanded) and "
        "the exact multi-queue A* kernel for unit diagonals; graded grids run A* on a radix "
        "heap (expansions: cells closed).\n"
    )
    print(
        "| grid | A* sqrt2 ms | A* sqrt2 fresh ms | A* sqrt2 corner-cut ms | A* unit-diag ms "
        "| pyastar2d ms | ratio sqrt2 | ratio sqrt2 corner-cut | ratio unit-diag "
        "| scipy Dijkstra ms | A* cost == Dijkstra | A* sqrt2 expansions | A* sqrt2 jump points |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n in sizes:
        for label, make in (("unit + 20% walls", grid_walls), ("cost 1-10 + discs", grid_discs)):
            cost = make(n, seed=n)
            spec = GridSpec((0.0, 0.0), 1.0, (n, n))
            start, goal = (0, 0), (n - 1, n - 1)
            weights = (1.0 + cost).astype(np.float32)
            a_sq = AStarPlanner(cost_weight=1.0)
            a_cc = AStarPlanner(cost_weight=1.0, corner_cutting=True)
            a_unit = AStarPlanner(cost_weight=1.0, unit_diagonal=True, corner_cutting=True)
            # Interleaved rounds (every variant once per round), best round per variant:
            # all of them see the same machine load.
            (t_sq, r_sq), (t_fr, _), (t_cc, _), (t_un, r_un), (t_py, p_py) = interleaved_best(
                repeat,
                (a_sq.plan_cells, (spec, cost, start, goal), {}),
                (fresh_plan, (spec, cost, start, goal), {}),
                (a_cc.plan_cells, (spec, cost, start, goal), {}),
                (a_unit.plan_cells, (spec, cost, start, goal), {}),
                (pyastar2d.astar_path, (weights, start, goal), {"allow_diagonal": True}),
            )
            if p_py is not None:
                py_cost = float(np.sum(weights[p_py[1:, 0], p_py[1:, 1]], dtype=np.float64))
                assert abs(py_cost - r_un.cost) <= 1e-5 * py_cost, (py_cost, r_un.cost)
            if n <= scipy_max:
                graph = scipy_graph(cost)
                t_dj, dist = best_of(1, dijkstra, graph, directed=True, indices=0, min_only=True)
                same = abs(float(dist[n * n - 1]) - r_sq.cost) <= 1e-9 * r_sq.cost
                dj, agree = f"{t_dj:.0f}", "yes" if same else "NO"
                del graph
            else:
                dj, agree = "skipped", "-"
            print(
                f"| {n}^2 {label} | {t_sq:.1f} | {t_fr:.1f} | {t_cc:.1f} | {t_un:.1f} "
                f"| {t_py:.1f} | "
                f"{t_sq / t_py:.2f} | {t_cc / t_py:.2f} | {t_un / t_py:.2f} | {dj} | {agree} "
                f"| {r_sq.expansions} | {r_sq.stats.get('jump_points', '-')} |"
            )


# ---------------------------------------------------------------- D* Lite table


def replan_world(kind: str, seed: int):
    """True world, 100 m x 100 m at 0.2 m: graded (smooth noise in [0, 1]) or unit cost,
    plus 150 disc obstacles; the robot's lane y = 50 m and the goal area are kept clear."""
    n, res = 500, 0.2
    rng = np.random.default_rng(seed)
    spec = GridSpec((0.0, 0.0), res, (n, n))
    if kind == "graded":
        f = gaussian_filter(rng.random((n, n)), 4.0)
        cost = (f - f.min()) / (f.max() - f.min())
    else:
        cost = np.zeros((n, n))
    xx, yy = np.meshgrid(spec.axis_centers(0), spec.axis_centers(1), indexing="ij")
    for _ in range(150):
        c = rng.uniform(0.0, 100.0, 2)
        r = rng.uniform(0.3, 1.5)
        cost[(xx - c[0]) ** 2 + (yy - c[1]) ** 2 < r * r] = np.inf
    lane = (np.abs(yy - 50.0) < 1.0) & (xx > 20.0) & (xx < 35.0)
    cost[lane | ((xx - 75.0) ** 2 + (yy - 50.0) ** 2 < 4.0)] = np.where(
        np.isfinite(cost), cost, 0.0
    )[lane | ((xx - 75.0) ** 2 + (yy - 50.0) ** 2 < 4.0)]
    return spec, cost, xx, yy


def observe(belief, truth, xx, yy, robot, rng, noise=0.03, radius=10.0):
    """One scan: every cell within ``radius`` of the robot is re-observed (true cost plus
    N(0, noise) on graded cells), the rest of the belief map is kept."""
    disc = (xx - robot[0]) ** 2 + (yy - robot[1]) ** 2 < radius * radius
    new = belief.copy()
    seen = truth[disc]
    finite = np.isfinite(seen)
    seen = seen.copy()
    seen[finite] = np.clip(seen[finite] + rng.normal(0.0, noise, int(finite.sum())), 0.0, 1.0)
    new[disc] = seen
    return new, int(np.count_nonzero(new != belief)), np.argwhere(disc)


def bench_dstar(repeat_updates: int) -> None:
    print("\n## D* Lite update + replan vs from-scratch A* (goal 50 m away, 0.2 m cells)\n")
    print(
        "Each update: the robot advances 0.5 m and a scan observes the 10 m disc around it "
        "(cells newly seen get their true cost; with re-measurement noise every graded cell "
        "in the disc changes). D* Lite gets the update either as the cells the scan saw "
        "(`update_costs`, what a mapper reports) or as the whole new cost array "
        "(`update_cost_array`, diffed cell by cell). All planners then answer the same query "
        "on the same cost array (path costs agree to 1e-9). Defaults of the driver: w = 3, "
        "unknown = 0.5.\n"
    )
    print(
        "| map | w | unknown cells | noise | changed cells / update | A* ms "
        "| D* Lite ms, the scan's cells (repair + plan) | speedup "
        "| D* Lite ms, whole array (diff + repair + plan) | speedup "
        "| A* expansions | D* Lite expansions |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    cases = (
        # label, world, w, cost of unknown cells (None: map fully known), re-observation noise
        ("graded, unknown beyond scans, scan reveals new cells", "graded", 3.0, 0.5, 0.0),
        ("graded, unknown beyond scans, whole disc re-measured", "graded", 3.0, 0.5, 0.03),
        ("unit, unknown beyond scans, scan reveals new cells", "unit", 3.0, 0.5, 0.0),
        ("graded, fully known, whole disc re-measured", "graded", 3.0, None, 0.03),
        ("graded, fully known, whole disc re-measured", "graded", 1.0, None, 0.03),
        ("unit, fully known, whole disc re-measured", "unit", 0.0, None, 0.03),
    )
    for label, kind, w, unknown, noise in cases:
        spec, truth, xx, yy = replan_world(kind, 5)
        rng = np.random.default_rng(6)
        robot = np.array([25.0, 50.0])
        goal = (75.0, 50.0)
        belief = truth.copy() if unknown is None else np.full(truth.shape, unknown)
        belief, _, _ = observe(belief, truth, xx, yy, robot, rng, noise)
        astar = AStarPlanner(cost_weight=w)
        # the same updates, given as the whole new array (diffed) or as the scan's cells
        dstar = DStarLite(spec, belief, goal, cost_weight=w)
        dstar_cells = DStarLite(spec, belief, goal, cost_weight=w)
        dstar.plan(robot)
        dstar_cells.plan(robot)
        t_a, t_d, t_c, e_a, e_d, changed = [], [], [], [], [], []
        for _ in range(repeat_updates):
            robot = robot + np.array([0.5, 0.0])
            belief, k, seen = observe(belief, truth, xx, yy, robot, rng, noise)
            changed.append(k)
            t0 = time.perf_counter()
            dstar.update_cost_array(belief)
            rd = dstar.plan(robot)
            t_d.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            dstar_cells.update_costs(seen, belief[seen[:, 0], seen[:, 1]])
            rc = dstar_cells.plan(robot)
            t_c.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            ra = astar.plan(spec, belief, robot, goal)
            t_a.append(time.perf_counter() - t0)
            assert rd.found == ra.found and abs(rd.cost - ra.cost) <= 1e-9 * ra.cost
            assert rc.found == ra.found and abs(rc.cost - ra.cost) <= 1e-9 * ra.cost
            e_a.append(ra.expansions)
            e_d.append(rd.expansions)
        ta, td, tc = (1e3 * np.median(t) for t in (t_a, t_d, t_c))
        unk = "-" if unknown is None else f"cost {unknown:g}"
        print(
            f"| {label} | {w:g} | {unk} | {noise:g} | {int(np.median(changed))} | {ta:.2f} | "
            f"{tc:.2f} | {ta / tc:.1f}x | {td:.2f} | {ta / td:.1f}x "
            f"| {int(np.median(e_a))} | {int(np.median(e_d))} |"
        )


# ---------------------------------------------------------------- compile time

_FIRST_CALL = """
import time, numpy as np
t0 = time.perf_counter()
from offroad.mapping.grid import GridSpec
from offroad.planning.astar import AStarPlanner
from offroad.planning.dstar_lite import DStarLite
spec = GridSpec((0.0, 0.0), 1.0, (8, 8))
cost = np.zeros((8, 8))
t1 = time.perf_counter()
AStarPlanner().plan_cells(spec, cost, (0, 0), (7, 7))
t2 = time.perf_counter()
AStarPlanner().plan_cells(spec, np.arange(64.0).reshape(8, 8), (0, 0), (7, 7))
t2b = time.perf_counter()
AStarPlanner(unit_diagonal=True).plan_cells(spec, cost, (0, 0), (7, 7))
t2c = time.perf_counter()
d = DStarLite(spec, cost, (7, 7), goal_is_cell=True)
d.plan_cell((0, 0))
d.update_costs(np.array([[3, 3]]), np.array([np.inf]))
d.plan_cell((0, 1))
t3 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f} {t2b - t2:.3f} {t2c - t2b:.3f} {t3 - t2c:.3f}")
"""


def bench_compile() -> None:
    print("\n## numba first-call time (fresh process)\n")
    print(
        "| cache | import s | A* first call, uniform (JPS) s | A* first call, graded s "
        "| A* first call, uniform unit-diag s | D* Lite first calls s |"
    )
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold (compile)", "warm (load from cache)"):
            out = subprocess.run(
                [sys.executable, "-c", _FIRST_CALL],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            ).stdout.split()
            print(f"| {label} | {' | '.join(out)} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="1024^2 grids only")
    ap.add_argument("--repeat", type=int, default=5, help="interleaved rounds of the A* table")
    ap.add_argument("--updates", type=int, default=20, help="scan updates per D* Lite case")
    args = ap.parse_args()
    bench_compile()
    # Warm the JIT before timing.
    warm = np.zeros((16, 16))
    AStarPlanner().plan_cells(GridSpec((0, 0), 1.0, (16, 16)), warm, (0, 0), (15, 15))
    sizes = (1024,) if args.quick else (1024, 2048)
    bench_astar(sizes, args.repeat, scipy_max=1024 if args.quick else 2048)
    bench_dstar(args.updates)


if __name__ == "__main__":
    main()
