"""The env's arguments and the mapper's voxel window stay inside the resource budget."""

from __future__ import annotations

import pytest

from offroad.envs.offroad_nav import OffRoadNavEnv
from offroad.mapping.config import MapperConfig


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"map_resolution": 0.001}, "map_resolution=0.001 would build"),
        ({"map_resolution": float("nan")}, "map_resolution"),
        ({"map_resolution": -1.0}, "map_resolution"),
        ({"grid_resolution": 0.0}, "grid_resolution"),
        ({"grid_size": 0}, "grid_size"),
        ({"grid_size": 100_000}, "grid_size"),
        ({"lidar_downsample": 0}, "lidar_downsample"),
        ({"goal_tolerance": float("inf")}, "goal_tolerance"),
        ({"control_dt": 1000.0}, "control_dt=1000.0 would build 200,000 physics steps"),
    ],
)
def test_env_arguments_over_budget_are_refused_before_any_allocation(kw, field):
    with pytest.raises(ValueError, match=field):
        OffRoadNavEnv(**kw)


def test_voxel_window_over_budget_is_refused():
    with pytest.raises(ValueError, match=r"voxels\.shape.*would build 10,000,000,000 voxels"):
        MapperConfig.from_mapping({"voxels": {"shape": [10000, 10000, 100]}}, "mapper.yaml")
    MapperConfig(voxels={"shape": (240, 240, 16)})  # the default fits
