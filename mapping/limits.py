"""Resource budgets: the most that one configuration may ask the testbed to build.

Validation checks each field's type and range, but fields that pass one by one can still
combine into a build that never returns or allocates gigabytes (a row of rocks every
micrometre, a timestep of a nanosecond). Each config section and the env's arguments
therefore estimate what they will build and reject anything over these limits, with an
error that names the field, its value, the estimate and the limit. The limits live here,
and only here.

Measured on the project's 2-core reference machine while other jobs shared it
(``MAX_OBJECTS`` worlds build in at most 14 s; the worst case, 1,500 bushes at the
highest scatter density, in 9-14 s).
"""

from __future__ import annotations

MAX_OBJECTS = 1500
"""Objects of one world, every source together (random fields, rows, placed objects)."""

MAX_SCATTER_DENSITY = 10.0
"""Seeded random objects per 100 m^2 of the area they are scattered over (placement
builds a candidate for each try, and crowded areas need many tries)."""

MIN_PHYSICS_TIMESTEP = 1e-4
"""Smallest physics timestep, seconds: at most 1,000 substeps per 0.1 s control step."""

MAX_GRID_CELLS = 16_000_000
"""Cells of one 2D map layer (4,000 x 4,000; about 0.5 GB over every layer)."""

MAX_VOXELS = 16_000_000
"""Voxels of the robot-centric 3D window (the default has 921,600)."""

MAX_TERRAIN_SAMPLES = 4097
"""Heightfield samples along one edge of the terrain (MuJoCo's heightfield limit)."""

MAX_TERRAIN_TRIANGLES = 8_388_608
"""Triangles of the terrain mesh the LiDAR casts against, ``2 (n - 1)^2`` for ``n``
samples an edge (a 409.6 m terrain at 0.2 m; about 0.5 GB in Embree). Objects add a
bounded number each (convex hulls of at most a few dozen points), so ``MAX_OBJECTS``
bounds their share."""

MAX_BEAMS = 1_048_576
"""Beams of one LiDAR scan, channels x columns (an OS1-128 at 2048 columns has 262,144)."""

MAX_SUBSTEPS = 10_000
"""Physics steps per control step (control period / physics timestep)."""


def over_budget(field: str, value, estimate: float, limit: float, what: str) -> ValueError:
    """The error for a field whose value would build more than a limit allows."""
    return ValueError(
        f"{field}={value!r} would build {estimate:,.0f} {what}, more than the limit of "
        f"{limit:,.0f} (offroad.mapping.limits)"
    )
