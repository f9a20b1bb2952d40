"""The grid-planner interface: every planner in the table answers the same query."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from offroad.mapping.grid import GridSpec
from offroad.planning.astar import AStarPlanner, path_cost
from offroad.planning.config import GridPlannerConfig, PlanningConfig, make_planner
from offroad.planning.dstar_lite import DStarLitePlanner
from offroad.planning.planner import DEFAULT_PLANNER, PLANNERS, GridPlanner
from offroad.planning.rrt import RRTStarPlanner

# Any-angle paths beat 8-connected ones by at most the octile/Euclidean ratio.
OCTILE_OVER_EUCLID = math.sqrt(4 - 2 * math.sqrt(2))


def wall_map():
    """15 x 15 m at 0.25 m: graded costs and a wall with a gap at the top."""
    spec = GridSpec((0.0, 0.0), 0.25, (60, 60))
    xx, yy = np.meshgrid(np.arange(60), np.arange(60), indexing="ij")
    cost = 0.3 * (1.0 + np.sin(xx / 7.0) * np.cos(yy / 5.0)) / 2.0
    cost[28:32, 0:48] = np.inf
    return spec, cost


def test_every_planner_in_the_table_is_a_grid_planner():
    assert DEFAULT_PLANNER in PLANNERS
    assert set(PLANNERS) == {"astar", "dstar_lite", "rrt_star"}
    for kind in PLANNERS:
        assert isinstance(make_planner(GridPlannerConfig(kind=kind)), GridPlanner), kind
    for planner in (AStarPlanner(), DStarLitePlanner(), RRTStarPlanner()):
        assert isinstance(planner, GridPlanner)
    assert not isinstance(object(), GridPlanner)
    assert isinstance(make_planner(), DStarLitePlanner)
    rrt = make_planner(GridPlannerConfig(kind="rrt_star", rrt_star={"seed": 4, "step": 2.0}))
    assert rrt.seed == 4 and rrt.step == 2.0 and rrt.cost_weight == 3.0


def test_unknown_planner_kind_is_a_validation_error():
    with pytest.raises(ValidationError, match=r"planner 'dijkstra' is not one of \['astar'"):
        GridPlannerConfig(kind="dijkstra")
    with pytest.raises(ValidationError, match="planner.kind"):
        PlanningConfig.model_validate({"planner": {"kind": "dijkstra"}})


@pytest.mark.parametrize("kind", sorted(PLANNERS))
def test_the_same_query_gives_a_path_of_plausible_cost(kind):
    spec, cost = wall_map()
    start, goal = (2.0, 2.0), (13.0, 2.0)
    config = GridPlannerConfig(kind=kind, cost_weight=2.0, snap_radius=0.0)
    res = make_planner(config).plan(spec, cost, start, goal)
    assert res.found, res.reason
    assert res.stats["planner"] in PLANNERS
    assert tuple(res.cells[0]) == (8, 8) and tuple(res.cells[-1]) == (52, 8)
    opt = AStarPlanner(cost_weight=2.0).plan(spec, cost, start, goal)
    if kind == "rrt_star":
        # sampled edges: any-angle, their cost the mean of the cells they cross
        assert res.stats["planner"] == "rrt_star"
        assert opt.cost / (OCTILE_OVER_EUCLID * 1.05) <= res.cost <= 1.5 * opt.cost
        assert res.length > 2 * (12.0 - 2.0)  # had to go up and over the wall
    else:
        assert res.stats["planner"] == "astar"  # a first query is always A*'s
        assert res.cost == pytest.approx(opt.cost, rel=1e-12)
        assert path_cost(cost, res.cells, 0.25, 2.0) == pytest.approx(res.cost, rel=1e-9)


def test_dstar_lite_repairs_a_cost_change_to_the_fresh_astar_cost():
    spec, cost = wall_map()
    start, goal = (2.0, 2.0), (13.0, 2.0)
    planner = DStarLitePlanner(cost_weight=2.0, snap_radius=0.5)
    first = planner.plan(spec, cost, start, goal)
    second = planner.plan(spec, cost, (2.5, 2.0), goal)  # same grid and goal: D* Lite
    assert first.stats["planner"] == "astar" and second.stats["planner"] == "dstar_lite"
    fresh = AStarPlanner(cost_weight=2.0, snap_radius=0.5)
    assert second.cost == pytest.approx(fresh.plan(spec, cost, (2.5, 2.0), goal).cost, rel=1e-9)
    # the gap narrows and the near side turns costly: repaired, not rebuilt
    changed = cost.copy()
    changed[28:32, 48:52] = np.inf
    changed[5:20, 40:60] += 0.6
    repaired = planner.plan(spec, changed, (3.0, 2.5), goal)
    ref = fresh.plan(spec, changed, (3.0, 2.5), goal)
    assert repaired.stats["planner"] == "dstar_lite" and repaired.found and ref.found
    assert repaired.cost == pytest.approx(ref.cost, rel=1e-9)
    assert repaired.cost > second.cost
    assert path_cost(changed, repaired.cells, 0.25, 2.0) == pytest.approx(ref.cost, rel=1e-9)
    # the snapped goal turns impassable: the search is rebuilt and snaps it again
    blocked = changed.copy()
    blocked[repaired.goal_cell] = np.inf
    moved = planner.plan(spec, blocked, (3.0, 2.5), goal)
    assert moved.found and moved.goal_cell != repaired.goal_cell
    assert moved.cost == pytest.approx(fresh.plan(spec, blocked, (3.0, 2.5), goal).cost, rel=1e-9)
    # a new goal, a new grid or a reset starts over with A*
    assert planner.plan(spec, blocked, (3.0, 2.5), (13.0, 4.0)).stats["planner"] == "astar"
    planner.reset()
    assert planner.plan(spec, blocked, (3.0, 2.5), (13.0, 4.0)).stats["planner"] == "astar"
    assert planner.plan(spec, blocked, (3.0, 2.5), (13.0, 4.0)).stats["planner"] == "dstar_lite"
    shifted = GridSpec((0.25, 0.0), 0.25, (60, 60))
    assert planner.plan(shifted, blocked, (3.0, 2.5), (13.0, 4.0)).stats["planner"] == "astar"


@pytest.mark.parametrize("kind", sorted(PLANNERS))
def test_an_impassable_start_snaps_to_the_side_the_goal_is_on(kind):
    # The robot's cell (10, 10) is impassable. The nearest passable cell, (9, 10), is in a
    # one-cell pocket walled off from the goal; (12, 10), farther, is on the open side.
    cost = np.zeros((30, 21))
    cost[7:12, 8:13] = np.inf
    cost[9, 10] = 0.0  # the pocket
    spec = GridSpec((0.0, 0.0), 0.25, cost.shape)
    start, goal = spec.index_to_world((10, 10)), spec.index_to_world((27, 10))
    config = GridPlannerConfig(kind=kind, snap_radius=0.6)
    res = make_planner(config).plan(spec, cost, start, goal)
    assert res.found, res.reason
    assert tuple(res.cells[0]) == (12, 10)
    # with no cell in the radius connected to the goal, the nearest one is still used
    cost[12:14, 7:14] = np.inf
    cost[7:14, 13] = np.inf
    res = make_planner(config).plan(spec, cost, start, goal)
    assert not res.found and res.start_cell == (9, 10)
