"""Small deterministic worlds: flat ground with only what is placed on it, and a ramp.

For unit tests, benchmarks and experiments on the robot's behaviour.
"""

from __future__ import annotations

import math

from offroad.sim.config import (
    BushFieldConfig,
    HillsConfig,
    LidarConfig,
    MissionConfig,
    ObjectsConfig,
    PhysicsConfig,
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
    *,
    placed=(),
    size=40.0,
    lidar=None,
    ramps=(),
    start=(0.0, 0.0, 0.0),
    goal=(15.0, 15.0),
    seed=0,
    timestep: float = 0.005,
) -> WorldConfig:
    """A flat world with only the explicitly placed objects.

    Args:
        placed: ``(kind, (x, y), size)`` objects, metres.
        size: Side of the square world, metres.
        lidar: LiDAR section (default: the default VLP-16).
        ramps: Ramp sections.
        start: Robot ``(x, y, yaw)``, metres and radians; goal ``(x, y)``, metres.
        timestep: Physics timestep, seconds.
    """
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
        physics=PhysicsConfig(timestep=timestep),
    )


def ramp_world(grade_deg: float, rise: float = 2.5, timestep: float = 0.005) -> WorldConfig:
    """A flat 60 m world with a ``grade_deg`` ramp rising ``rise`` metres straight ahead
    of the robot, its foot 4 m away (its top from ``x = 4 + rise / tan(grade)``)."""
    length = rise / math.tan(math.radians(grade_deg))
    ramp = RampConfig(
        center=(4.0 + length + 3.0, 0.0),
        yaw=0.0,
        length=length,
        width=8.0,
        grade_deg=grade_deg,
        top_length=6.0,
    )
    return flat_world(size=60.0, ramps=[ramp], goal=(25.0, 25.0), timestep=timestep)
