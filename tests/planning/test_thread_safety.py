"""Planners shared between threads give the answers they give alone."""

from __future__ import annotations

import copy
import pickle
import sys
import threading

import numpy as np
import pytest

from offroad.mapping.grid import GridSpec
from offroad.planning.astar import AStarPlanner
from offroad.planning.dstar_lite import DStarLitePlanner
from offroad.planning.rrt import RRTStarPlanner

SPECS = [GridSpec((0.0, 0.0), 0.5, (60, 60)), GridSpec((0.0, 0.0), 0.5, (64, 72))]


def _maze(seed: int, shape=(60, 60)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cost = rng.uniform(0.0, 1.0, shape)
    for k in range(4):  # walls with one gap each
        wall = np.s_[10 + 12 * k, :] if k % 2 == 0 else np.s_[:, 10 + 12 * k]
        cost[wall] = np.inf
        gap = rng.integers(5, 55)
        if k % 2 == 0:
            cost[10 + 12 * k, gap] = 0.0
        else:
            cost[gap, 10 + 12 * k] = 0.0
    return cost


def _uniform(seed: int, shape=(60, 60)) -> np.ndarray:
    """Unit costs with walls: the planners' uniform-cost kernels (JPS)."""
    cost = _maze(seed, shape)
    return np.where(np.isfinite(cost), 0.0, np.inf)


def _queries(spec: GridSpec) -> list:
    """40 queries on ``spec``'s grid, graded and uniform costs alternating."""
    return [
        (
            spec,
            (_maze if s % 2 else _uniform)(s % 3, spec.shape),
            (1.0 + s % 5, 1.0),
            (28.0, 28.0 - s % 7),
        )
        for s in range(40)
    ]


QUERIES = [_queries(spec) for spec in SPECS]


def _answers(planner, queries):
    return [
        (r.found, round(r.cost, 9), r.cells.tobytes())
        for r in (planner.plan(spec, c, a, b) for spec, c, a, b in queries)
    ]


@pytest.mark.parametrize(
    "make",
    [
        lambda: AStarPlanner(cost_weight=3.0),
        lambda: AStarPlanner(cost_weight=3.0, corner_cutting=True),
        lambda: DStarLitePlanner(cost_weight=3.0),
        lambda: RRTStarPlanner(max_iterations=300, seed=3),
    ],
    ids=["astar", "astar-corner-cutting", "dstar_lite", "rrt_star"],
)
def test_a_shared_planner_answers_as_it_does_alone(make):
    # each thread on its own grid shape, as two env workers might be
    expected = [_answers(make(), q) for q in QUERIES]
    shared = make()
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter can
    results: dict[int, list] = {}

    def worker(k: int) -> None:
        results[k] = _answers(shared, QUERIES[k % 2])

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    sys.setswitchinterval(old)
    for k in range(4):
        assert results[k] == expected[k % 2], f"thread {k}"


STATEFUL = [
    lambda: DStarLitePlanner(cost_weight=3.0),
    lambda: RRTStarPlanner(max_iterations=1500, seed=3),
]


def _replanning(spec: GridSpec) -> list:
    """24 queries to one goal on a changing map, as a robot replanning would ask them:
    the incremental planners' own use (D* Lite repairs its search between them)."""
    out = []
    for s in range(24):
        cost = np.random.default_rng(s % 4).uniform(0.0, 1.0, spec.shape)
        if s % 2:
            cost = np.where(cost > 0.2, 0.0, 1.0)  # many equal-cost paths: ties
        out.append((spec, cost, (1.0 + 0.2 * s, 1.0), (25.0, 27.0)))
    return out


REPLANNING = [_replanning(spec) for spec in SPECS]


@pytest.mark.parametrize("queries", [QUERIES[0], REPLANNING[0]], ids=["mixed", "replanning"])
@pytest.mark.parametrize("make", STATEFUL, ids=["dstar_lite", "rrt_star"])
def test_threads_taking_strict_turns_get_their_own_answers(make, queries):
    # Two threads ask the same queries, strictly one after the other (forced order, no
    # timing luck): each gets the answers a planner of its own gives.
    expected = _answers(make(), queries)
    shared = make()
    turn = threading.Condition()
    state = {"next": 0}
    got: dict[int, list] = {0: [], 1: []}

    def worker(k: int) -> None:
        for q in queries:
            with turn:
                turn.wait_for(lambda: state["next"] == k)
                got[k] += _answers(shared, [q])
                state["next"] = 1 - k
                turn.notify_all()

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert got[0] == expected
    assert got[1] == expected


@pytest.mark.parametrize("make", STATEFUL, ids=["dstar_lite", "rrt_star"])
def test_a_copy_goes_on_as_the_original_would(make):
    planner = make()
    _answers(planner, REPLANNING[0][:7])
    twin = copy.deepcopy(planner)
    thawed = pickle.loads(pickle.dumps(planner))
    other = copy.deepcopy(planner)
    rest = REPLANNING[0][7:12]
    expected = _answers(planner, rest)
    assert _answers(twin, rest) == expected
    assert _answers(thawed, rest) == expected
    # a copy used from another thread starts where the copying thread was
    out: list = []
    thread = threading.Thread(target=lambda: out.append(_answers(other, rest)))
    thread.start()
    thread.join()
    assert out == [expected]
    planner.reset()
    twin.reset()
    assert _answers(twin, rest) == _answers(planner, rest) == _answers(make(), rest)


def test_planners_still_copy_and_pickle():
    for planner in (AStarPlanner(), DStarLitePlanner(), RRTStarPlanner(seed=1)):
        spec, c, a, b = QUERIES[0][0]
        planner.plan(spec, c, a, b)  # makes the lock
        twin = pickle.loads(pickle.dumps(planner))
        assert type(twin) is type(planner)
        copy.deepcopy(planner).plan(spec, c, a, b)
