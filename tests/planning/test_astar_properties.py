"""Property tests (hypothesis): A* never crosses an impassable cell, never beats Dijkstra."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offroad.mapping.grid import GridSpec
from offroad.planning.astar import AStarPlanner, path_cost

from .test_astar import dijkstra_cost


@st.composite
def grids(draw):
    nx = draw(st.integers(2, 14))
    ny = draw(st.integers(2, 14))
    seed = draw(st.integers(0, 2**32 - 1))
    p_wall = draw(st.floats(0.0, 0.5))
    rng = np.random.default_rng(seed)
    cost = rng.random((nx, ny)) * draw(st.floats(0.0, 5.0))
    cost[rng.random((nx, ny)) < p_wall] = np.inf
    start = (int(rng.integers(nx)), int(rng.integers(ny)))
    goal = (int(rng.integers(nx)), int(rng.integers(ny)))
    cost[start] = min(cost[start], 1.0) if np.isfinite(cost[start]) else 0.5
    cost[goal] = min(cost[goal], 1.0) if np.isfinite(cost[goal]) else 0.5
    return cost, start, goal, draw(st.floats(0.0, 4.0)), draw(st.booleans())


@settings(max_examples=150, deadline=None)
@given(grids())
def test_astar_never_crosses_impassable_cells_and_never_beats_dijkstra(case):
    cost, start, goal, w, corner_cutting = case
    spec = GridSpec((0.0, 0.0), 0.5, cost.shape)
    planner = AStarPlanner(cost_weight=w, corner_cutting=corner_cutting)
    result = planner.plan_cells(spec, cost, start, goal)
    best = dijkstra_cost(cost, start, goal, 0.5, w, corner_cutting=corner_cutting)
    if not result.found:
        assert not np.isfinite(best)
        return
    cells = result.cells
    assert np.all(np.isfinite(cost[cells[:, 0], cells[:, 1]]))
    steps = np.abs(np.diff(cells, axis=0))
    assert np.all(steps.max(axis=1) == 1)  # 8-connected moves only
    if not corner_cutting:
        for (x0, y0), (x1, y1) in zip(cells[:-1], cells[1:], strict=True):
            if x0 != x1 and y0 != y1:
                assert np.isfinite(cost[x1, y0]) and np.isfinite(cost[x0, y1])
    assert result.cost >= best - 1e-9
    assert result.cost == pytest.approx(best, rel=1e-9, abs=1e-9)
    assert path_cost(cost, cells, 0.5, w) == pytest.approx(result.cost, rel=1e-9)
