"""Small deterministic worlds for the simulator tests."""

from __future__ import annotations

import math

import pytest

from sim.config import (
    BushFieldConfig,
    HillsConfig,
    LidarConfig,
    MissionConfig,
    ObjectsConfig,
    PlacedObject,
    RampConfig,
    RockFieldConfig,
    TerrainConfig,
    TreeFieldConfig,
    WorldConfig,
)

NO_RANDOM_FEATURES = dict(
    random_ramps=0,
    random_ditches=0,
    random_steps=0,
    random_rough=0,
    random_mud=0,
    random_water=0,
)


def flat_world(
    *, placed=(), size=40.0, lidar=None, ramps=(), start=(0.0, 0.0, 0.0), goal=(15.0, 15.0), seed=0
) -> WorldConfig:
    """A flat world with only the explicitly placed objects."""
    return WorldConfig(
        seed=seed,
        terrain=TerrainConfig(
            size=size, hills=HillsConfig(amplitude=0.0), ramps=list(ramps), **NO_RANDOM_FEATURES
        ),
        objects=ObjectsConfig(
            rocks=RockFieldConfig(count=0),
            bushes=BushFieldConfig(count=0),
            trees=TreeFieldConfig(count=0),
            placed=[PlacedObject(kind=k, position=p, size=s) for k, p, s in placed],
        ),
        lidar=lidar or LidarConfig(),
        mission=MissionConfig(start=start, goal=goal),
    )


def ramp_world(grade_deg: float, rise: float = 2.5) -> WorldConfig:
    """A flat world with a ramp straight ahead of the robot, its foot 4 m away."""
    length = rise / math.tan(math.radians(grade_deg))
    ramp = RampConfig(
        center=(4.0 + length + 3.0, 0.0),
        yaw=0.0,
        length=length,
        width=8.0,
        grade_deg=grade_deg,
        top_length=6.0,
    )
    return flat_world(size=60.0, ramps=[ramp], goal=(25.0, 25.0))


@pytest.fixture(scope="session")
def default_world():
    from sim.world import World

    return World(WorldConfig())
