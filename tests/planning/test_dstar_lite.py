import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from offroad.mapping.grid import GridSpec
from offroad.planning.astar import AStarPlanner, path_cost
from offroad.planning.dstar_lite import _Q_COMPACTIONS, _Q_TOP, DStarLite, _q_new


def check_against_astar(dstar, spec, cost, start, corner_cutting, unit_diagonal, w):
    res = dstar.plan_cell(start)
    ref = AStarPlanner(
        cost_weight=w, corner_cutting=corner_cutting, unit_diagonal=unit_diagonal
    ).plan_cells(spec, cost, start, dstar.goal_cell)
    assert res.found == ref.found, (res.reason, ref.reason)
    assert "fallback" not in res.stats  # the incremental search itself found it
    if ref.found:
        assert res.cost == pytest.approx(ref.cost, rel=1e-9, abs=1e-12)
        assert tuple(res.cells[0]) == tuple(start)
        assert tuple(res.cells[-1]) == dstar.goal_cell
        recomputed = path_cost(cost, res.cells, spec.resolution, w, unit_diagonal)
        assert recomputed == pytest.approx(ref.cost, rel=1e-9, abs=1e-12)
    return res


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    nx=st.integers(2, 14),
    ny=st.integers(2, 14),
    corner_cutting=st.booleans(),
    unit_diagonal=st.booleans(),
    n_rounds=st.integers(1, 6),
)
def test_incremental_equals_from_scratch(seed, nx, ny, corner_cutting, unit_diagonal, n_rounds):
    rng = np.random.default_rng(seed)
    spec = GridSpec((0.0, 0.0), 0.25, (nx, ny))
    cost = rng.random((nx, ny))
    cost[rng.random((nx, ny)) < 0.25] = np.inf
    w = float(rng.choice([0.0, 1.0, 4.0]))
    goal = (int(rng.integers(nx)), int(rng.integers(ny)))
    cost[goal] = 0.0
    start = (int(rng.integers(nx)), int(rng.integers(ny)))
    cost[start] = min(cost[start], 1.0)
    dstar = DStarLite(
        spec,
        cost,
        goal,
        goal_is_cell=True,
        cost_weight=w,
        corner_cutting=corner_cutting,
        unit_diagonal=unit_diagonal,
    )
    check_against_astar(dstar, spec, cost, start, corner_cutting, unit_diagonal, w)
    for _ in range(n_rounds):
        # Random local and global changes, some to/from impassable; a move of the start.
        k = int(rng.integers(1, max(2, nx * ny // 3)))
        cells = np.stack([rng.integers(0, nx, k), rng.integers(0, ny, k)], axis=1)
        vals = rng.random(k) * 2.0
        vals[rng.random(k) < 0.35] = np.inf
        if rng.random() < 0.5:
            dstar.update_costs(cells, vals)
            cost[cells[:, 0], cells[:, 1]] = vals
        else:
            new = cost.copy()
            new[cells[:, 0], cells[:, 1]] = vals
            dstar.update_cost_array(new)
            cost = new
        cost[goal] = dstar.cost[goal]
        if rng.random() < 0.7:
            start = (int(rng.integers(nx)), int(rng.integers(ny)))
        if not np.isfinite(cost[start]):
            dstar.update_costs(np.array([start]), np.array([0.5]))
            cost[start] = 0.5
        if not np.isfinite(cost[goal]):
            assert not dstar.plan_cell(start).found
            dstar.update_costs(np.array([goal]), np.array([0.0]))
            cost[goal] = 0.0
        np.testing.assert_array_equal(dstar.cost, cost)
        check_against_astar(dstar, spec, cost, start, corner_cutting, unit_diagonal, w)


def test_blocked_path_replans_around_new_wall():
    spec = GridSpec((0.0, 0.0), 1.0, (10, 10))
    cost = np.zeros((10, 10))
    dstar = DStarLite(spec, cost, (9, 5), goal_is_cell=True)
    first = dstar.plan_cell((0, 5))
    assert first.cost == pytest.approx(9.0)
    wall = np.array([[5, y] for y in range(0, 9)])
    repaired = dstar.update_costs(wall, np.full(len(wall), np.inf))
    assert repaired > 0
    second = dstar.plan_cell((0, 5))
    assert second.found and second.cost > first.cost
    assert not np.any((second.cells[:, 0] == 5) & (second.cells[:, 1] < 9))
    cost[5, 0:9] = np.inf
    ref = AStarPlanner().plan_cells(spec, cost, (0, 5), (9, 5))
    assert second.cost == pytest.approx(ref.cost)
    # Closing the gap makes the goal unreachable: a result, not an exception.
    dstar.update_costs(np.array([[5, 9]]), np.array([np.inf]))
    none = dstar.plan_cell((1, 5))
    assert not none.found and "not reachable" in none.reason


def test_reobserving_a_scan_region_at_its_costs_changes_nothing():
    spec = GridSpec((0.0, 0.0), 1.0, (12, 12))
    cost = np.random.default_rng(0).uniform(0.0, 1.0, (12, 12))
    dstar = DStarLite(spec, cost, (11, 11), goal_is_cell=True)
    first = dstar.plan_cell((0, 0))
    seen = np.argwhere(np.ones((6, 6), bool)) + 3
    assert dstar.update_costs(seen, cost[seen[:, 0], seen[:, 1]]) == 0
    again = dstar.plan_cell((0, 0))
    assert again.expansions == 0 and again.cost == first.cost
    # one cell of the region changes: only that one is applied, the result is exact
    cost2 = cost.copy()
    cost2[6, 6] = np.inf
    dstar.update_costs(seen, cost2[seen[:, 0], seen[:, 1]])
    np.testing.assert_array_equal(dstar.cost, cost2)
    check_against_astar(dstar, spec, cost2, (0, 0), False, False, dstar.cost_weight)


def test_world_api_snapping_and_errors():
    spec = GridSpec((0.0, 0.0), 0.5, (8, 8))
    cost = np.zeros((8, 8))
    cost[7, 7] = np.inf
    dstar = DStarLite(spec, cost, (3.9, 3.9), snap_radius=0.5)
    assert dstar.requested_goal_cell == (7, 7) and dstar.goal_cell == (6, 7)
    res = dstar.plan((0.1, 0.1, 0.0))
    assert res.found and res.cost == pytest.approx(0.5 * (6 * math.sqrt(2) + 1))
    with pytest.raises(IndexError, match=r"start \(5\.000, 0\.100\) is outside the map"):
        dstar.plan((5.0, 0.1))
    with pytest.raises(ValueError, match="below cost_floor"):
        DStarLite(spec, cost, (0.1, 0.1), cost_floor=0.5)
    with pytest.raises(ValueError, match="new_costs contains NaN"):
        dstar.update_costs(np.array([[0, 0]]), np.array([np.nan]))
    with pytest.raises(ValueError, match="new_cost has shape"):
        dstar.update_cost_array(np.zeros((8, 9)))


def test_long_update_sequence_exercises_queue_compaction():
    # Many rounds on a small grid overflow the lazy queue's entry pool repeatedly.
    rng = np.random.default_rng(42)
    spec = GridSpec((0.0, 0.0), 0.5, (6, 7))
    cost = rng.random((6, 7))
    goal = (5, 6)
    dstar = DStarLite(spec, cost, goal, goal_is_cell=True, cost_weight=2.0)
    # A smaller entry pool than the default 2 per cell (one per cell suffices after a
    # compaction, plus one expansion's pushes), so that stale entries fill it.
    capacity = dstar._g.size + 16
    dstar._queue = _q_new(capacity)
    qm = dstar._queue[-1]
    for _ in range(300):
        k = int(rng.integers(1, 15))
        cells = np.stack([rng.integers(0, 6, k), rng.integers(0, 7, k)], axis=1)
        vals = rng.random(k) * 3.0
        vals[rng.random(k) < 0.2] = np.inf
        dstar.update_costs(cells, vals)
        cost[cells[:, 0], cells[:, 1]] = vals
        dstar.update_costs(np.array([goal]), np.array([0.0]))
        cost[goal] = 0.0
        start = (int(rng.integers(6)), int(rng.integers(7)))
        if not np.isfinite(cost[start]):
            continue
        check_against_astar(dstar, spec, cost, start, False, False, 2.0)
        assert qm[_Q_TOP] <= capacity  # the pool's high-water mark
    assert qm[_Q_COMPACTIONS] > 0


@pytest.mark.parametrize("seed", range(12))
def test_incremental_equals_from_scratch_with_many_ties(seed):
    # Integer costs (and w = 0: every move the same) give many equal keys, which the queue
    # pops in no particular order; local bursts of changes near a start that moves a few
    # cells at a time, as a driving robot's scans make them.
    rng = np.random.default_rng(1000 + seed)
    nx, ny = (int(v) for v in rng.integers(8, 40, 2))
    spec = GridSpec((0.0, 0.0), 0.5, (nx, ny))
    cost = rng.integers(0, 3, (nx, ny)).astype(float)
    cost[rng.random((nx, ny)) < 0.2] = np.inf
    goal = (int(rng.integers(nx)), int(rng.integers(ny)))
    start = (int(rng.integers(nx)), int(rng.integers(ny)))
    cost[goal] = cost[start] = 0.0
    cc, ud = bool(seed % 2), bool(seed % 3 == 0)
    w = 0.0 if seed % 4 == 0 else 1.0
    dstar = DStarLite(
        spec, cost, goal, goal_is_cell=True, cost_weight=w, corner_cutting=cc, unit_diagonal=ud
    )
    for _ in range(15):
        k = int(rng.integers(1, 30))
        cx, cy = int(rng.integers(nx)), int(rng.integers(ny))
        cells = np.stack(
            [
                np.clip(cx + rng.integers(-4, 5, k), 0, nx - 1),
                np.clip(cy + rng.integers(-4, 5, k), 0, ny - 1),
            ],
            axis=1,
        )
        vals = rng.integers(0, 3, k).astype(float)
        vals[rng.random(k) < 0.3] = np.inf
        dstar.update_costs(cells, vals)
        cost[cells[:, 0], cells[:, 1]] = vals
        start = tuple(
            int(np.clip(start[a] + rng.integers(-2, 3), 0, spec.shape[a] - 1)) for a in (0, 1)
        )
        for cell, value in ((goal, 0.0), (start, 0.0)):
            if not np.isfinite(cost[cell]):
                dstar.update_costs(np.array([cell]), np.array([value]))
                cost[cell] = value
        check_against_astar(dstar, spec, cost, start, cc, ud, w)


def test_update_costs_errors_name_the_row():
    spec = GridSpec((0.0, 0.0), 0.5, (4, 4))
    dstar = DStarLite(spec, np.zeros((4, 4)), (3, 3), goal_is_cell=True)
    cells = np.array([[0, 0], [1, 4], [2, 2]])
    with pytest.raises(IndexError, match=r"cells row 1: index \[1, 4\] is outside"):
        dstar.update_costs(cells, np.zeros(3))
    with pytest.raises(IndexError, match=r"cells row 0: index \[-1, 0\]"):
        dstar.update_costs(np.array([[-1, 0]]), np.zeros(1))
    with pytest.raises(ValueError, match="cells row 2"):
        dstar.update_costs(np.array([[0, 0], [1, 1], [2, 2]]), np.array([0.0, 1.0, np.nan]))
    with pytest.raises(ValueError, match="integer indices"):
        dstar.update_costs(np.array([[0.5, 1.0]]), np.zeros(1))
    np.testing.assert_array_equal(dstar.cost, np.zeros((4, 4)))  # rejected: nothing written
    # Of duplicate cells the last value wins.
    dstar.update_costs(np.array([[1, 1], [1, 1]]), np.array([5.0, 2.0]))
    assert dstar.cost[1, 1] == 2.0 and np.count_nonzero(dstar.cost) == 1
