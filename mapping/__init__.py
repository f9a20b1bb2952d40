"""Online mapping from point clouds: occupancy, semantic voxels, elevation, traversability.

Arrays in, arrays out: nothing here imports the simulator, so it works on real scans.
The public classes are exported lazily, so that ``from offroad.mapping.grid import GridSpec``
stays light.
"""

from __future__ import annotations

import importlib

from offroad.mapping.grid import GridSpec

_EXPORTS = {
    "Costmap2D": "offroad.mapping.costmap",
    "ElevationMap": "offroad.mapping.elevation",
    "LogOddsModel": "offroad.mapping.occupancy",
    "MapLayer": "offroad.mapping.layer",
    "Mapper": "offroad.mapping.mapper",
    "MapperConfig": "offroad.mapping.config",
    "MapperStats": "offroad.mapping.mapper",
    "OccupancyGrid2D": "offroad.mapping.occupancy",
    "ScanContext": "offroad.mapping.layer",
    "SemanticGrid2D": "offroad.mapping.semantic",
    "TraversabilityMap": "offroad.mapping.traversability",
    "UpdateStats": "offroad.mapping.scan",
    "VoxelGrid3D": "offroad.mapping.occupancy",
    "register_layer": "offroad.mapping.layer",
}

__all__ = ["GridSpec", *sorted(_EXPORTS)]


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'mapping' has no attribute {name!r}")
