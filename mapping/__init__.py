"""Online mapping from point clouds: occupancy, semantic voxels, elevation, traversability.

Arrays in, arrays out: nothing here imports the simulator, so it works on real scans.
The public classes are exported lazily, so that ``from mapping.grid import GridSpec``
stays light.
"""

from __future__ import annotations

import importlib

from mapping.grid import GridSpec

_EXPORTS = {
    "Costmap2D": "mapping.costmap",
    "ElevationMap": "mapping.elevation",
    "LogOddsModel": "mapping.occupancy",
    "Mapper": "mapping.mapper",
    "MapperConfig": "mapping.config",
    "MapperStats": "mapping.mapper",
    "OccupancyGrid2D": "mapping.occupancy",
    "SemanticGrid2D": "mapping.semantic",
    "TraversabilityMap": "mapping.traversability",
    "UpdateStats": "mapping.scan",
    "VoxelGrid3D": "mapping.occupancy",
}

__all__ = ["GridSpec", *sorted(_EXPORTS)]


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'mapping' has no attribute {name!r}")
