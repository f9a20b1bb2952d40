"""Jump Point Search (the uniform-cost kernel of AStarPlanner) against scipy's Dijkstra."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import breadth_first_order

from offroad.mapping.grid import GridSpec
from offroad.planning.astar import AStarPlanner, path_cost

from .test_astar import dijkstra_cost, move_graph

RES = 0.25


def check_against_dijkstra(cost, start, goal, corner_cutting, cost_weight=1.0):
    """Plan with the JPS kernel; assert optimal cost, a valid cell path and the counters."""
    spec = GridSpec((0.0, 0.0), RES, cost.shape)
    planner = AStarPlanner(cost_weight=cost_weight, corner_cutting=corner_cutting)
    res = planner.plan_cells(spec, cost, start, goal)
    assert res.stats["kernel"] == "jps"
    expected = dijkstra_cost(cost, start, goal, RES, cost_weight, corner_cutting=corner_cutting)
    if math.isinf(expected):
        assert not res.found
        # An exhaustive search reaches every cell connected to the start.
        graph = move_graph(cost, RES, cost_weight, corner_cutting=corner_cutting)
        reachable = breadth_first_order(
            graph, start[0] * cost.shape[1] + start[1], return_predecessors=False
        )
        assert res.expansions == len(reachable)
        return res
    assert res.found
    assert res.cost == pytest.approx(expected, rel=1e-12)
    cells = res.cells
    assert tuple(cells[0]) == tuple(start) and tuple(cells[-1]) == tuple(goal)
    if len(cells) > 1:
        steps = np.abs(np.diff(cells, axis=0))
        assert np.all(steps.max(axis=1) == 1)  # 8-connected moves only
    assert np.all(np.isfinite(cost[cells[:, 0], cells[:, 1]]))
    if not corner_cutting:
        for (x0, y0), (x1, y1) in zip(cells[:-1], cells[1:], strict=True):
            if x0 != x1 and y0 != y1:
                assert np.isfinite(cost[x1, y0]) and np.isfinite(cost[x0, y1])
    assert path_cost(cost, cells, RES, cost_weight) == pytest.approx(res.cost, rel=1e-12)
    assert int(start != goal) <= res.stats["jump_points"] <= res.expansions
    np.testing.assert_allclose(res.points_world, (cells + 0.5) * RES)
    return res


def random_walls(rng, shape, p_wall, level=0.0):
    cost = np.full(shape, level)
    cost[rng.random(shape) < p_wall] = np.inf
    return cost


@pytest.mark.parametrize("corner_cutting", [False, True])
@pytest.mark.parametrize("seed", range(10))
def test_random_walls_equal_dijkstra(seed, corner_cutting):
    rng = np.random.default_rng(300 + seed)
    shape = (int(rng.integers(5, 60)), int(rng.integers(5, 60)))
    cost = random_walls(rng, shape, rng.uniform(0.0, 0.45))
    start = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
    goal = (int(rng.integers(shape[0])), int(rng.integers(shape[1])))
    cost[start] = cost[goal] = 0.0
    check_against_dijkstra(cost, start, goal, corner_cutting)


@pytest.mark.parametrize("corner_cutting", [False, True])
@pytest.mark.parametrize("shape", [(1, 40), (40, 1), (2, 33), (33, 2), (3, 3)])
def test_thin_grids(shape, corner_cutting):
    rng = np.random.default_rng(shape[0] * 100 + shape[1])
    for _ in range(4):
        cost = random_walls(rng, shape, 0.15)
        start = (0, 0)
        goal = (shape[0] - 1, shape[1] - 1)
        cost[start] = cost[goal] = 0.0
        check_against_dijkstra(cost, start, goal, corner_cutting)


def serpentine(n_walls, length):
    """One-cell corridors: walls across the grid with alternating gaps at the ends."""
    nx = 2 * n_walls + 1
    cost = np.zeros((nx, length))
    for k in range(n_walls):
        x = 2 * k + 1
        cost[x, :] = np.inf
        cost[x, length - 1 if k % 2 == 0 else 0] = 0.0
    return cost


@pytest.mark.parametrize("corner_cutting", [False, True])
def test_narrow_corridors(corner_cutting):
    cost = serpentine(6, 15)
    res = check_against_dijkstra(cost, (0, 0), (cost.shape[0] - 1, 0), corner_cutting)
    assert res.found
    # Diagonal gaps: a wall cell per row with a one-cell diagonal opening only.
    diag = np.zeros((12, 12))
    for i in range(12):
        diag[i, (i + 3) % 12] = np.inf
    diag[6, 6] = np.inf
    diag[5, 7] = np.inf
    for goal in [(11, 0), (0, 11), (11, 11)]:
        check_against_dijkstra(diag, (0, 0), goal, corner_cutting)


def test_squeeze_between_two_walls_only_with_corner_cutting():
    cost = np.zeros((3, 3))
    cost[0, 1] = cost[1, 0] = np.inf
    with_cut = check_against_dijkstra(cost, (0, 0), (2, 2), True)
    assert with_cut.found and with_cut.cells.tolist() == [[0, 0], [1, 1], [2, 2]]
    without = check_against_dijkstra(cost, (0, 0), (2, 2), False)
    assert not without.found and without.expansions == 1


@pytest.mark.parametrize("corner_cutting", [False, True])
def test_no_path_counts_the_reachable_cells(corner_cutting):
    rng = np.random.default_rng(9)
    cost = random_walls(rng, (30, 25), 0.2)
    cost[15, :] = np.inf
    cost[2, 3] = cost[25, 20] = 0.0
    res = check_against_dijkstra(cost, (2, 3), (25, 20), corner_cutting)
    assert not res.found and "not reachable" in res.reason


@pytest.mark.parametrize("corner_cutting", [False, True])
def test_uniform_level_and_zero_weight_use_jps(corner_cutting):
    rng = np.random.default_rng(21)
    cost = random_walls(rng, (25, 30), 0.25, level=0.6)
    cost[0, 0] = cost[24, 29] = 0.6
    check_against_dijkstra(cost, (0, 0), (24, 29), corner_cutting, cost_weight=2.0)
    graded = cost.copy()
    graded[np.isfinite(graded)] = rng.random(int(np.isfinite(graded).sum()))
    check_against_dijkstra(graded, (0, 0), (24, 29), corner_cutting, cost_weight=0.0)


def test_open_grid_needs_few_jump_points():
    cost = np.zeros((200, 120))
    cost[100, 10:110] = np.inf
    res = check_against_dijkstra(cost, (5, 60), (190, 60), False)
    astar_like = AStarPlanner(unit_diagonal=False).plan_cells(
        GridSpec((0.0, 0.0), RES, cost.shape), cost, (5, 60), (190, 60)
    )
    assert astar_like.cost == res.cost
    assert res.stats["jump_points"] < 20


def test_start_equals_goal():
    cost = np.zeros((5, 5))
    res = AStarPlanner().plan_cells(GridSpec((0.0, 0.0), 1.0, (5, 5)), cost, (2, 2), (2, 2))
    assert res.found and res.cost == 0.0 and res.cells.tolist() == [[2, 2]]


def test_heap_overflow_rerun_gives_the_same_result():
    rng = np.random.default_rng(4)
    cost = random_walls(rng, (90, 90), 0.3)
    cost[0, 0] = cost[89, 89] = 0.0
    spec = GridSpec((0.0, 0.0), RES, cost.shape)
    planner = AStarPlanner()
    ref = planner.plan_cells(spec, cost, (0, 0), (89, 89))
    tiny = AStarPlanner()
    tiny._jps_heap_cap = 8  # a 4-entry open list overflows at once
    res = tiny.plan_cells(spec, cost, (0, 0), (89, 89))
    assert res.found == ref.found and res.cost == ref.cost
    assert np.array_equal(res.cells, ref.cells) and res.expansions == ref.expansions


@st.composite
def uniform_grids(draw):
    nx = draw(st.integers(1, 16))
    ny = draw(st.integers(1, 16))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    cost = random_walls(rng, (nx, ny), draw(st.floats(0.0, 0.6)))
    start = (int(rng.integers(nx)), int(rng.integers(ny)))
    goal = (int(rng.integers(nx)), int(rng.integers(ny)))
    cost[start] = cost[goal] = 0.0
    return cost, start, goal, draw(st.booleans())


@settings(max_examples=200, deadline=None)
@given(uniform_grids())
def test_jps_property_optimal_valid_and_complete(case):
    cost, start, goal, corner_cutting = case
    check_against_dijkstra(cost, start, goal, corner_cutting)
