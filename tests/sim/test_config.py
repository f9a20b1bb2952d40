"""WorldConfig: the shipped example and the mission derived from the terrain size."""

from __future__ import annotations

import pytest

from offroad.assets import asset_path
from offroad.sim.config import MissionConfig, TerrainConfig, WorldConfig


def test_default_mission_is_unchanged():
    cfg = WorldConfig()
    assert cfg.start == (-20.0, -20.0, 0.785)
    assert cfg.goal == (20.0, 20.0)


@pytest.mark.parametrize("size", [20.0, 40.0, 60.0, 250.0])
def test_mission_follows_the_terrain_size(size):
    cfg = WorldConfig(terrain=TerrainConfig(size=size))
    assert cfg.start[:2] == (-size / 5, -size / 5)
    assert cfg.goal == (size / 5, size / 5)
    # what the user gives is kept, and still checked against the map
    cfg = WorldConfig(terrain=TerrainConfig(size=size), mission=MissionConfig(goal=(1.0, 2.0)))
    assert cfg.goal == (1.0, 2.0) and cfg.start[:2] == (-size / 5, -size / 5)
    with pytest.raises(ValueError, match="mission.goal"):
        WorldConfig(terrain=TerrainConfig(size=size), mission=MissionConfig(goal=(size, 0.0)))


def test_shipped_example_world_is_valid_and_small():
    cfg = WorldConfig.from_yaml(asset_path("world.yaml"))
    assert cfg.terrain.size == 40.0
    assert cfg.start == (-8.0, -8.0, 0.785) and cfg.goal == (8.0, 8.0)
    assert cfg != WorldConfig()
