"""Result type shared by every planner."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class OutsideMapError(IndexError, ValueError):
    """A start or goal lies outside the map (an ``IndexError`` and a ``ValueError``)."""


@dataclass(frozen=True)
class PlanResult:
    """Outcome of one planning query.

    Attributes:
        found: Whether a path was found.
        cells: ``[K, 2]`` int64 grid cells ``[ix, iy]`` from start to goal (``K = 0`` if none).
        points_world: ``[K, 2]`` float64 world coordinates of the cell centres, metres.
        cost: Total path cost (metres times ``1 + w * cell cost``); ``inf`` if none.
        expansions: Number of node expansions (or iterations for sampling planners).
        reason: Empty when found; otherwise why there is no path.
        start_cell: Grid cell the search started from (after snapping), ``(ix, iy)``.
        goal_cell: Grid cell the search aimed at (after snapping), ``(ix, iy)``.
    """

    found: bool
    cells: np.ndarray
    points_world: np.ndarray
    cost: float
    expansions: int
    reason: str = ""
    start_cell: tuple[int, int] | None = None
    goal_cell: tuple[int, int] | None = None
    stats: dict = field(default_factory=dict)

    @classmethod
    def no_path(
        cls,
        reason: str,
        expansions: int = 0,
        start_cell: tuple[int, int] | None = None,
        goal_cell: tuple[int, int] | None = None,
    ) -> PlanResult:
        """A "no path" result with an explanation."""
        return cls(
            found=False,
            cells=np.zeros((0, 2), dtype=np.int64),
            points_world=np.zeros((0, 2), dtype=np.float64),
            cost=float("inf"),
            expansions=int(expansions),
            reason=reason,
            start_cell=start_cell,
            goal_cell=goal_cell,
        )

    @property
    def length(self) -> float:
        """Euclidean length of the path, metres."""
        if len(self.points_world) < 2:
            return 0.0
        return float(np.sum(np.linalg.norm(np.diff(self.points_world, axis=0), axis=1)))
