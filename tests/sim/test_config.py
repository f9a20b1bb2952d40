"""WorldConfig: the shipped example and the mission derived from the terrain size."""

from __future__ import annotations

import pytest

from offroad.assets import asset_path
from offroad.mapping import limits
from offroad.sim import config as wc
from offroad.sim.config import MissionConfig, TerrainConfig, WorldConfig

NO_OBJECTS = wc.ObjectsConfig(
    rocks=wc.RockFieldConfig(count=0),
    bushes=wc.BushFieldConfig(count=0),
    trees=wc.TreeFieldConfig(count=0),
)


def test_default_mission_is_unchanged():
    cfg = WorldConfig()
    assert cfg.start == (-20.0, -20.0, 0.785)
    assert cfg.goal == (20.0, 20.0)


@pytest.mark.parametrize("size", [20.0, 40.0, 60.0, 250.0])
def test_mission_follows_the_terrain_size(size):
    cfg = WorldConfig(terrain=TerrainConfig(size=size), objects=NO_OBJECTS)
    assert cfg.start[:2] == (-size / 5, -size / 5)
    assert cfg.goal == (size / 5, size / 5)
    # what the user gives is kept, and still checked against the map
    cfg = WorldConfig(
        terrain=TerrainConfig(size=size), objects=NO_OBJECTS, mission=MissionConfig(goal=(1.0, 2.0))
    )
    assert cfg.goal == (1.0, 2.0) and cfg.start[:2] == (-size / 5, -size / 5)
    with pytest.raises(ValueError, match="mission.goal"):
        WorldConfig(
            terrain=TerrainConfig(size=size),
            objects=NO_OBJECTS,
            mission=MissionConfig(goal=(size, 0.0)),
        )


def test_shipped_example_world_is_valid_and_small():
    cfg = WorldConfig.from_yaml(asset_path("world.yaml"))
    assert cfg.terrain.size == 40.0
    assert cfg.start == (-8.0, -8.0, 0.785) and cfg.goal == (8.0, 8.0)
    assert cfg != WorldConfig()


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"physics": {"timestep": 1e-7}}, "physics.timestep"),
        ({"physics": {"timestep": 1e-300}}, "physics.timestep"),
        (
            {
                "objects": {
                    "rows": [{"kind": "rock", "start": [0, 0], "end": [10, 0], "spacing": 1e-6}]
                }
            },
            "spacing=1e-06",
        ),
        (
            {
                "objects": {
                    "fields": [{"kind": "rock", "region": [-1e4, -1e4, 1e4, 1e4], "density": 1}]
                }
            },
            "fields 4000000",
        ),
        ({"objects": {"rocks": {"count": 5000}}}, "objects.rocks.count"),
        ({"objects": {"rocks": {"count": 1500}, "trees": {"count": 1}}}, "objects="),
        ({"terrain": {"size": 40.0}, "objects": {"rocks": {"count": 500}}}, "per 100 m^2"),
        ({"terrain": {"size": 2000.0, "resolution": 0.2}}, "terrain.size/resolution"),
        ({"terrain": {"size": 500.0, "resolution": 0.1}}, "terrain triangles"),
        ({"lidar": {"channels": 512, "columns": 8192}}, "beams per scan"),
        (
            {"objects": {"fields": [{"kind": "bush", "region": [0, 0, 5, 5], "density": 50}]}},
            "density",
        ),
    ],
)
def test_configs_over_the_resource_budget_are_refused(data, field):
    with pytest.raises(ValueError) as info:
        WorldConfig.from_mapping(data, "world.yaml")
    msg = str(info.value)
    assert msg.startswith("world.yaml: ") and field in msg, msg
    assert len(msg) < 600


def test_the_declared_maxima_fit_the_budget():
    """The largest config that passes asks for no more than the budget allows."""
    cfg = WorldConfig(
        terrain=TerrainConfig(size=128.0),
        objects=NO_OBJECTS.model_copy(
            update={"bushes": wc.BushFieldConfig(count=limits.MAX_OBJECTS)}
        ),
    )
    assert sum(cfg.object_counts().values()) == limits.MAX_OBJECTS
