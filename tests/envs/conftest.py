"""A small, quick world for env tests (40 m, a few objects, goals 10-15 m away)."""

from __future__ import annotations

import pytest

from sim.config import (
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
    lidar=LidarConfig(preset="vlp16", columns=360),
    mission=MissionConfig(start=(-8.0, -8.0, 0.0), goal=(5.0, 5.0)),
)

SMALL_KW = dict(world_config=SMALL_WORLD, goal_distance=(10.0, 15.0))


@pytest.fixture
def small_kw():
    return dict(SMALL_KW)
