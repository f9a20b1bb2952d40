"""The grid-planner interface and the table of planners a configuration can name.

A grid planner answers one kind of query: a path on a float costmap (``[nx, ny]`` on a 2D
:class:`~offroad.mapping.grid.GridSpec`, ``np.inf`` = impassable) between two world points
(metres, world frame), as a :class:`~offroad.planning.result.PlanResult` whose
``stats["planner"]`` names the engine that answered. A planner may keep state between
queries (D* Lite repairs its search when only the costs changed; RRT* draws from its own
seeded generator); :meth:`GridPlanner.reset` forgets it, so the next query is answered as
by a fresh planner.

A new planner implements :class:`GridPlanner` in its own module and gets one entry in
:data:`PLANNERS`; :class:`offroad.planning.config.GridPlannerConfig` then accepts its name
as ``kind`` and :func:`offroad.planning.config.make_planner` builds it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from offroad.mapping.grid import GridSpec
from offroad.planning.astar import AStarPlanner
from offroad.planning.dstar_lite import DStarLitePlanner
from offroad.planning.result import PlanResult
from offroad.planning.rrt import RRTStarPlanner

if TYPE_CHECKING:
    from offroad.planning.config import GridPlannerConfig


@runtime_checkable
class GridPlanner(Protocol):
    """A path planner on a float costmap."""

    def plan(self, spec: GridSpec, cost: np.ndarray, start_world, goal_world) -> PlanResult:
        """Path from ``start_world`` ``(x, y[, yaw])`` to ``goal_world`` ``(x, y)``, metres.

        Args:
            spec: 2D grid geometry of ``cost``.
            cost: ``[nx, ny]`` float cell costs (``np.inf`` = impassable).
            start_world: Start, world frame; only ``x, y`` are used.
            goal_world: Goal, world frame.

        Returns:
            The path, or a "no path" result with its reason; ``stats["planner"]`` names
            the engine that answered.

        Raises:
            OutsideMapError: start or goal outside the map.
        """
        ...

    def reset(self) -> None:
        """Forget every state kept between queries."""
        ...


def _astar(config: GridPlannerConfig) -> AStarPlanner:
    return AStarPlanner(
        cost_weight=config.cost_weight,
        corner_cutting=config.corner_cutting,
        snap_radius=config.snap_radius,
    )


def _dstar_lite(config: GridPlannerConfig) -> DStarLitePlanner:
    return DStarLitePlanner(
        cost_weight=config.cost_weight,
        corner_cutting=config.corner_cutting,
        snap_radius=config.snap_radius,
    )


def _rrt_star(config: GridPlannerConfig) -> RRTStarPlanner:
    return RRTStarPlanner(
        cost_weight=config.cost_weight,
        snap_radius=config.snap_radius,
        **config.rrt_star.model_dump(),
    )


PLANNERS: dict[str, Callable[[GridPlannerConfig], GridPlanner]] = {
    "astar": _astar,
    "dstar_lite": _dstar_lite,
    "rrt_star": _rrt_star,
}
"""Planner name -> factory from the planner section (the only list of planners)."""

DEFAULT_PLANNER = "dstar_lite"
"""Incremental replanning: A* on a new grid or goal, D* Lite repairs while they stay put."""


def check_planner_name(name: str) -> str:
    """``name`` if it is a key of :data:`PLANNERS`; raises ``ValueError`` naming the known
    ones otherwise."""
    if name not in PLANNERS:
        raise ValueError(f"planner {name!r} is not one of {sorted(PLANNERS)}")
    return name
