import numpy as np
import pytest

from offroad.mapping.grid import GridSpec
from offroad.planning.astar import AStarPlanner
from offroad.planning.rrt import RRTStarPlanner


def segment_cells(p0, p1, spec):
    t = np.linspace(0.0, 1.0, 200)[:, None]
    pts = p0[None, :] * (1 - t) + p1[None, :] * t
    idx, ok = spec.world_to_index(pts)
    assert np.all(ok)
    return idx


def wall_map():
    spec = GridSpec((0.0, 0.0), 0.25, (60, 60))
    cost = np.zeros(spec.shape)
    cost[28:32, 0:48] = np.inf  # wall with a gap at the top
    return spec, cost


def test_finds_collision_free_path_around_wall():
    spec, cost = wall_map()
    planner = RRTStarPlanner(max_iterations=3000, step=1.5, goal_tolerance=1.0, seed=3)
    start, goal = (2.0, 2.0), (13.0, 2.0)
    res = planner.plan(spec, cost, start, goal)
    assert res.found, res.reason
    assert tuple(res.cells[0]) == (8, 8) and tuple(res.cells[-1]) == (52, 8)
    for a, b in zip(res.points_world[:-1], res.points_world[1:], strict=True):
        idx = segment_cells(a, b, spec)
        assert np.all(np.isfinite(cost[idx[:, 0], idx[:, 1]]))
    # Any-angle paths beat 8-connected ones by at most the octile/Euclidean ratio.
    opt = AStarPlanner().plan(spec, cost, start, goal)
    assert res.cost >= opt.cost / (np.sqrt(4 - 2 * np.sqrt(2)) * 1.0001)
    assert res.cost <= opt.cost * 1.5
    assert res.length > 2 * (12.0 - 2.0)  # had to go up and over the wall


def test_reports_no_path_when_walled_off():
    spec, cost = wall_map()
    cost[28:32, :] = np.inf
    res = RRTStarPlanner(max_iterations=1500, seed=0).plan(spec, cost, (2.0, 2.0), (13.0, 2.0))
    assert not res.found
    assert "no path found within 1500 iterations" in res.reason
    assert res.cells.shape == (0, 2)


def test_seeded_determinism_and_errors():
    spec, cost = wall_map()
    planner = RRTStarPlanner(max_iterations=800, step=2.0, seed=11)
    a = planner.plan(spec, cost, (2.0, 2.0), (2.0, 13.0))
    planner.reset()
    b = planner.plan(spec, cost, (2.0, 2.0), (2.0, 13.0))
    assert a.found and np.array_equal(a.cells, b.cells) and a.cost == b.cost
    # without a reset the next query draws fresh samples: another tree, another path
    c = planner.plan(spec, cost, (2.0, 2.0), (2.0, 13.0))
    assert c.found and not (np.array_equal(a.cells, c.cells) and a.cost == c.cost)
    with pytest.raises(IndexError, match=r"goal \(20\.000, 2\.000\) is outside the map"):
        planner.plan(spec, cost, (2.0, 2.0), (20.0, 2.0))
    with pytest.raises(ValueError, match="seed"):
        RRTStarPlanner(seed="5")
