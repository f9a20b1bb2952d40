"""Episode sampling: a freshly seeded world with a start and a reachable goal."""

from __future__ import annotations

import math

import numpy as np

from offroad.mapping.grid import GridSpec
from offroad.sim.config import MissionConfig, WorldConfig


def sample_mission(
    rng: np.random.Generator,
    world_size: float,
    goal_distance: tuple[float, float],
    margin: float = 8.0,
    tries: int = 100,
) -> MissionConfig:
    """Start pose and goal ``goal_distance`` metres apart, both ``margin`` inside the map.

    Raises:
        ValueError: if no such pair fits in the map.
    """
    half = world_size / 2 - margin
    lo, hi = goal_distance
    if lo > hi or lo < 0:
        raise ValueError(
            f"goal_distance must be (min, max) with 0 <= min <= max, got {goal_distance}"
        )
    for _ in range(tries):
        sx, sy = rng.uniform(-half, half, 2)
        d = rng.uniform(lo, hi)
        ang = rng.uniform(-math.pi, math.pi)
        gx, gy = sx + d * math.cos(ang), sy + d * math.sin(ang)
        if abs(gx) <= half and abs(gy) <= half:
            yaw = rng.uniform(-math.pi, math.pi)
            return MissionConfig(
                start=(float(sx), float(sy), float(yaw)), goal=(float(gx), float(gy))
            )
    raise ValueError(
        f"goal_distance {goal_distance} does not fit a {world_size} m world with {margin} m margin"
    )


def episode_config(
    base: WorldConfig, rng: np.random.Generator, goal_distance: tuple[float, float]
) -> WorldConfig:
    """``base`` with a new world seed and a new mission drawn from ``rng``."""
    mission = sample_mission(rng, base.terrain.size, goal_distance)
    seed = int(rng.integers(0, 2**31 - 1))
    return base.model_copy(update={"seed": seed, "mission": mission})


def sample_mission_on_map(
    rng: np.random.Generator,
    grid: GridSpec,
    cost: np.ndarray,
    world_size: float,
    goal_distance: tuple[float, float],
    tries: int = 50,
) -> MissionConfig | None:
    """A new mission in an existing world: :func:`sample_mission`'s start and goal, redrawn
    until both lie on passable cells of ``cost`` (``[nx, ny]`` on ``grid``, ``inf``
    impassable: rocks, trunks and their inflation, too-steep ground).

    Returns:
        The mission, or None when ``tries`` draws found no passable pair (reachability
        between the two is the caller's check).
    """
    for _ in range(tries):
        mission = sample_mission(rng, world_size, goal_distance)
        ends = np.array([mission.start[:2], mission.goal], dtype=float)
        index, inside = grid.world_to_index(ends)
        if inside.all() and np.isfinite(cost[index[:, 0], index[:, 1]]).all():
            return mission
    return None
