"""Online mapping from point clouds: occupancy, semantic voxels, elevation, traversability.

Arrays in, arrays out: nothing here imports the simulator, so it works on real scans.
"""

from mapping.grid import GridSpec

__all__ = ["GridSpec"]
