"""Named world presets for quick experiments, tests and benchmarks."""

from __future__ import annotations

from offroad.envs.offroad_nav import DEFAULT_LIDAR_COLUMNS
from offroad.sim.config import (
    BushFieldConfig,
    LidarConfig,
    MissionConfig,
    ObjectsConfig,
    RockFieldConfig,
    TerrainConfig,
    TreeFieldConfig,
    WorldConfig,
)

SMALL_WORLD = WorldConfig(
    terrain=TerrainConfig(
        size=40.0,
        random_ramps=0,
        random_ditches=0,
        random_steps=1,
        random_rough=1,
        random_mud=1,
        random_water=1,
    ),
    objects=ObjectsConfig(
        rocks=RockFieldConfig(count=25),
        bushes=BushFieldConfig(count=15),
        trees=TreeFieldConfig(count=4),
    ),
    lidar=LidarConfig(preset="vlp16", columns=DEFAULT_LIDAR_COLUMNS),
    mission=MissionConfig(start=(-8.0, -8.0, 0.0), goal=(5.0, 5.0)),
)
"""A 40 m world with a few dozen objects and the env's default LiDAR (16 x 360): builds in ~0.2 s.
Use it with ``goal_distance`` of about (8, 15) m; the mission is replaced per episode."""
