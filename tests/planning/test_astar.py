import math

import numpy as np
import pyastar2d
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from offroad.mapping.grid import GridSpec
from offroad.planning.astar import AStarPlanner, path_cost
from offroad.planning.result import OutsideMapError

SQ2 = math.sqrt(2.0)

# ---- oracle: the planners' move model as an explicit scipy sparse graph
OFFSETS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def move_graph(cost, resolution, cost_weight, unit_diagonal=False, corner_cutting=False):
    """CSR matrix of move costs u -> v (entering v), flat C-order indices."""
    nx, ny = cost.shape
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    passable = np.isfinite(cost)
    rows, cols, vals = [], [], []
    for dx, dy in OFFSETS:
        vx, vy = ix + dx, iy + dy
        ok = (vx >= 0) & (vx < nx) & (vy >= 0) & (vy < ny)
        ux_, uy_, vx_, vy_ = ix[ok], iy[ok], vx[ok], vy[ok]
        enter = passable[vx_, vy_]
        diag = dx != 0 and dy != 0
        if diag and not corner_cutting:
            enter &= passable[vx_, uy_] & passable[ux_, vy_]
        step = (1.0 if unit_diagonal else math.sqrt(2.0)) if diag else 1.0
        c = cost[vx_[enter], vy_[enter]]
        rows.append(ux_[enter] * ny + uy_[enter])
        cols.append(vx_[enter] * ny + vy_[enter])
        vals.append(resolution * step * (1.0 + cost_weight * c))
    rows, cols, vals = (np.concatenate(a) for a in (rows, cols, vals))
    # Zero-cost edges would vanish from a sparse matrix; the move model has none (step > 0).
    return csr_matrix((vals, (rows, cols)), shape=(nx * ny, nx * ny))


def dijkstra_cost(cost, start, goal, resolution, cost_weight, **kw):
    """Optimal cost start -> goal (cells) by scipy's Dijkstra."""
    nx, ny = cost.shape
    graph = move_graph(cost, resolution, cost_weight, **kw)
    dist = dijkstra(graph, directed=True, indices=start[0] * ny + start[1])
    return float(dist[goal[0] * ny + goal[1]])


def random_cost(rng, shape, p_wall=0.2, max_cost=1.0):
    """Random graded costs in [0, max_cost] with impassable cells."""
    cost = rng.random(shape) * max_cost
    cost[rng.random(shape) < p_wall] = np.inf
    return cost


def spec_for(cost, resolution=1.0, origin=(0.0, 0.0)):
    return GridSpec(origin, resolution, cost.shape)


def assert_valid_path(res, cost, start, goal):
    cells = res.cells
    assert tuple(cells[0]) == tuple(start) and tuple(cells[-1]) == tuple(goal)
    steps = np.abs(np.diff(cells, axis=0))
    assert np.all(steps.max(axis=1) == 1)
    assert np.all(np.isfinite(cost[cells[1:, 0], cells[1:, 1]]))


def corridor():
    cost = np.full((3, 3), np.inf)
    for c in [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (1, 2), (0, 2)]:
        cost[c] = 0.0
    return cost


def test_corridor_exact_path_without_corner_cutting():
    cost = corridor()
    res = AStarPlanner().plan_cells(spec_for(cost, 0.5), cost, (0, 0), (0, 2))
    assert res.found
    assert res.cells.tolist() == [[0, 0], [1, 0], [2, 0], [2, 1], [2, 2], [1, 2], [0, 2]]
    assert res.cost == pytest.approx(6 * 0.5)
    np.testing.assert_allclose(res.points_world[0], [0.25, 0.25])
    np.testing.assert_allclose(res.points_world[-1], [0.25, 1.25])


def test_corridor_exact_path_with_corner_cutting():
    cost = corridor()
    res = AStarPlanner(corner_cutting=True).plan_cells(spec_for(cost), cost, (0, 0), (0, 2))
    assert res.cells.tolist() == [[0, 0], [1, 0], [2, 1], [1, 2], [0, 2]]
    assert res.cost == pytest.approx(2.0 + 2.0 * SQ2)


def test_graded_costs_charge_entered_cells():
    cost = np.array([[0.0, 0.5, 1.0, 0.25]])  # one row: x = 0, y = 0..3
    res = AStarPlanner(cost_weight=2.0).plan_cells(spec_for(cost, 0.5), cost, (0, 0), (0, 3))
    assert res.cells.tolist() == [[0, 0], [0, 1], [0, 2], [0, 3]]
    assert res.cost == pytest.approx(0.5 * ((1 + 1.0) + (1 + 2.0) + (1 + 0.5)))


def test_open_grid_is_diagonal():
    cost = np.zeros((6, 6))
    res = AStarPlanner().plan_cells(spec_for(cost, 0.2), cost, (0, 0), (5, 5))
    assert res.cells.tolist() == [[i, i] for i in range(6)]
    assert res.cost == pytest.approx(5 * SQ2 * 0.2)


def test_detour_around_wall_cost():
    cost = np.zeros((5, 5))
    cost[2, 0:4] = np.inf
    res = AStarPlanner().plan_cells(spec_for(cost), cost, (0, 0), (4, 0))
    assert res.found
    assert_valid_path(res, cost, (0, 0), (4, 0))
    assert res.cost == pytest.approx(8.0 + 2.0 * SQ2)
    assert res.cost == pytest.approx(path_cost(cost, res.cells, 1.0, 1.0))


def test_no_path_is_a_result_not_an_exception():
    cost = np.zeros((6, 6))
    cost[3, :] = np.inf
    res = AStarPlanner().plan_cells(spec_for(cost), cost, (0, 0), (5, 5))
    assert not res.found
    assert res.cost == math.inf
    assert res.cells.shape == (0, 2) and res.points_world.shape == (0, 2)
    assert "not reachable" in res.reason
    assert res.expansions == 18  # the whole reachable half is searched


def test_world_interface_and_outside_errors():
    cost = np.zeros((10, 10))
    spec = GridSpec((-1.0, 2.0), 0.5, (10, 10))
    res = AStarPlanner().plan(spec, cost, (-0.9, 2.1, 0.3), (3.9, 6.9))
    assert res.start_cell == (0, 0) and res.goal_cell == (9, 9)
    with pytest.raises(OutsideMapError, match=r"start \(-1\.100, 2\.100\) is outside the map"):
        AStarPlanner().plan(spec, cost, (-1.1, 2.1), (0.0, 3.0))
    with pytest.raises(IndexError, match=r"goal \(4\.000, 3\.000\) is outside the map"):
        AStarPlanner().plan(spec, cost, (0.0, 3.0), (4.0, 3.0))
    with pytest.raises(ValueError, match="goal cell"):
        AStarPlanner().plan_cells(spec, cost, (0, 0), (-1, 3))


def test_snapping_to_nearest_free_cell():
    cost = np.zeros((9, 9))
    cost[3:6, 3:6] = np.inf
    spec = spec_for(cost, 0.5)
    no_snap = AStarPlanner().plan_cells(spec, cost, (0, 0), (4, 4))
    assert not no_snap.found and "goal cell (4, 4) is impassable" in no_snap.reason
    too_small = AStarPlanner(snap_radius=0.9).plan_cells(spec, cost, (0, 0), (4, 4))
    assert not too_small.found and "snap radius" in too_small.reason
    snapped = AStarPlanner(snap_radius=1.0).plan_cells(spec, cost, (0, 0), (4, 4))
    assert snapped.found
    assert snapped.goal_cell == (2, 4)  # distance 2 cells; first in C order among ties
    start_snap = AStarPlanner(snap_radius=1.0).plan_cells(spec, cost, (3, 3), (8, 8))
    assert start_snap.found and start_snap.start_cell == (2, 3)


def test_bad_cost_arrays_raise():
    spec = GridSpec((0.0, 0.0), 1.0, (4, 4))
    planner = AStarPlanner()
    nan = np.zeros((4, 4))
    nan[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"cost contains NaN.*\(1, 2\)"):
        planner.plan_cells(spec, nan, (0, 0), (3, 3))
    with pytest.raises(ValueError, match="cost has shape"):
        planner.plan_cells(spec, np.zeros((4, 5)), (0, 0), (3, 3))
    with pytest.raises(ValueError, match="dtype"):
        planner.plan_cells(spec, np.zeros((4, 4), np.uint8), (0, 0), (3, 3))
    with pytest.raises(ValueError, match="cost must be >= 0"):
        planner.plan_cells(spec, -np.ones((4, 4)), (0, 0), (3, 3))
    with pytest.raises(ValueError, match="cost_weight"):
        AStarPlanner(cost_weight=-1.0)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("corner_cutting", [False, True])
def test_cost_equals_scipy_dijkstra(seed, corner_cutting):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(15, 40)), int(rng.integers(15, 40)))
    cost = random_cost(rng, shape, p_wall=0.25)
    start = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
    goal = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
    cost[start] = cost[goal] = 0.3
    res_m = 0.2
    w = float(rng.uniform(0.0, 5.0))
    planner = AStarPlanner(cost_weight=w, corner_cutting=corner_cutting)
    res = planner.plan_cells(spec_for(cost, res_m), cost, start, goal)
    expected = dijkstra_cost(cost, start, goal, res_m, w, corner_cutting=corner_cutting)
    if math.isinf(expected):
        assert not res.found
    else:
        assert res.found
        assert res.cost == pytest.approx(expected, rel=1e-12)
        assert_valid_path(res, cost, start, goal)
        assert path_cost(cost, res.cells, res_m, w) == pytest.approx(res.cost, rel=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_unit_diagonal_mode_equals_pyastar2d(seed):
    rng = np.random.default_rng(100 + seed)
    n = 60
    cost = rng.integers(0, 10, (n, n)).astype(float)  # weights 1..10
    cost[rng.random((n, n)) < 0.2] = np.inf
    start, goal = (0, 0), (n - 1, int(rng.integers(n)))
    cost[start] = cost[goal] = 0.0
    weights = (1.0 + cost).astype(np.float32)
    ref = pyastar2d.astar_path(weights, start, goal, allow_diagonal=True)
    planner = AStarPlanner(unit_diagonal=True, corner_cutting=True)
    res = planner.plan_cells(spec_for(cost), cost, start, goal)
    if ref is None:
        assert not res.found
        return
    ref_cost = float(np.sum(weights[ref[1:, 0], ref[1:, 1]], dtype=np.float64))
    assert res.found
    assert res.cost == pytest.approx(ref_cost, rel=1e-6)
    assert path_cost(cost, res.cells, 1.0, 1.0, unit_diagonal=True) == pytest.approx(res.cost)


def test_deterministic():
    rng = np.random.default_rng(7)
    cost = random_cost(rng, (50, 50))
    cost[0, 0] = cost[49, 49] = 0.0
    a = AStarPlanner().plan_cells(spec_for(cost), cost, (0, 0), (49, 49))
    b = AStarPlanner().plan_cells(spec_for(cost), cost, (0, 0), (49, 49))
    assert a.found and np.array_equal(a.cells, b.cells) and a.cost == b.cost


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("corner_cutting", [False, True])
@pytest.mark.parametrize("unit_diagonal", [False, True])
def test_uniform_cost_grids_equal_scipy_dijkstra(seed, corner_cutting, unit_diagonal):
    # One cost value everywhere (or w = 0): the search runs on exact integer keys.
    rng = np.random.default_rng(200 + seed)
    shape = (int(rng.integers(10, 45)), int(rng.integers(10, 45)))
    level = float(rng.choice([0.0, 0.7]))
    cost = np.full(shape, level)
    cost[rng.random(shape) < rng.uniform(0.05, 0.4)] = np.inf
    w = float(rng.choice([0.0, 2.5]))
    if w == 0.0:
        cost[np.isfinite(cost)] = rng.random(int(np.isfinite(cost).sum()))
    start = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
    goal = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
    cost[start] = cost[goal] = level if w else 0.25
    planner = AStarPlanner(
        cost_weight=w, corner_cutting=corner_cutting, unit_diagonal=unit_diagonal
    )
    res = planner.plan_cells(spec_for(cost, 0.2), cost, start, goal)
    expected = dijkstra_cost(
        cost, start, goal, 0.2, w, corner_cutting=corner_cutting, unit_diagonal=unit_diagonal
    )
    if math.isinf(expected):
        assert not res.found
        return
    assert res.found
    assert res.cost == pytest.approx(expected, rel=1e-12)
    assert_valid_path(res, cost, start, goal)
    if not corner_cutting:
        for (x0, y0), (x1, y1) in zip(res.cells[:-1], res.cells[1:], strict=True):
            if x0 != x1 and y0 != y1:
                assert np.isfinite(cost[x1, y0]) and np.isfinite(cost[x0, y1])
    recomputed = path_cost(cost, res.cells, 0.2, w, unit_diagonal=unit_diagonal)
    assert recomputed == pytest.approx(res.cost, rel=1e-12)


def test_planner_reuse_across_grids_matches_fresh_planners():
    # Work arrays are kept between calls; results must not depend on earlier calls.
    rng = np.random.default_rng(11)
    planner = AStarPlanner(cost_weight=1.5)
    for shape in [(30, 20), (30, 20), (12, 33), (30, 20)]:
        for graded in (True, False):
            cost = rng.random(shape) if graded else np.zeros(shape)
            cost[rng.random(shape) < 0.2] = np.inf
            cost[0, 0] = cost[-1, -1] = 0.0
            spec = spec_for(cost)
            a = planner.plan_cells(spec, cost, (0, 0), (shape[0] - 1, shape[1] - 1))
            b = AStarPlanner(cost_weight=1.5).plan_cells(
                spec, cost, (0, 0), (shape[0] - 1, shape[1] - 1)
            )
            assert a.found == b.found and a.cost == b.cost
            assert np.array_equal(a.cells, b.cells) and a.expansions == b.expansions


def test_float32_and_strided_costs_are_accepted():
    rng = np.random.default_rng(3)
    cost = rng.random((20, 30))
    cost[rng.random((20, 30)) < 0.2] = np.inf
    cost[0, 0] = cost[19, 19] = 0.0
    strided = cost[:, :20]
    expected = dijkstra_cost(np.ascontiguousarray(strided), (0, 0), (19, 19), 1.0, 1.0)
    res = AStarPlanner().plan_cells(spec_for(strided), strided, (0, 0), (19, 19))
    assert res.cost == pytest.approx(expected, rel=1e-12)
    as32 = strided.astype(np.float32)
    r32 = AStarPlanner().plan_cells(spec_for(as32), as32, (0, 0), (19, 19))
    expected32 = dijkstra_cost(as32.astype(np.float64), (0, 0), (19, 19), 1.0, 1.0)
    assert r32.cost == pytest.approx(expected32, rel=1e-12)


def test_negative_zero_cost_is_valid():
    cost = np.zeros((5, 5))
    cost[2, 2] = -0.0
    cost[1, 3] = np.inf
    res = AStarPlanner().plan_cells(spec_for(cost), cost, (0, 0), (4, 4))
    assert res.found and res.cost == pytest.approx(4 * SQ2)
