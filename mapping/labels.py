"""Default label tables (label id -> property), as plain immutable tuples.

The ids follow the simulator's semantic convention, which real-robot users may replace
with their own tables of the same form (index = label id):

    0 NONE, 1 TERRAIN, 2 ROCK, 3 BUSH, 4 TREE_TRUNK, 5 TREE_CANOPY, 6 MUD, 7 WATER, 8 ROBOT

Traversable: terrain, bush, canopy (overhead), mud, water. Not traversable: rock, trunk.
``NONE`` means "no label" and never decides anything by itself.
"""

from __future__ import annotations

import numpy as np

NUM_LABELS = 9
LABEL_NONE = 0
LABEL_BUSH = 3
LABEL_CANOPY = 5
LABEL_ROBOT = 8

#: label -> drivable (used by bird's-eye images and the lethal table).
DEFAULT_TRAVERSABLE: tuple[bool, ...] = (False, True, False, True, False, True, True, True, False)
#: label -> semantic traversal cost in [0, 1].
DEFAULT_COST: tuple[float, ...] = (0.0, 0.0, 1.0, 0.3, 1.0, 0.0, 0.7, 0.8, 1.0)
#: label -> lethal when it is the majority label of a cell.
DEFAULT_LETHAL: tuple[bool, ...] = (False, False, True, False, True, False, False, False, True)
#: label -> porous vegetation: occupied in the LiDAR but drivable, so geometry (steps,
#: occupancy) of such cells is ignored and only the semantic cost counts.
DEFAULT_PASSABLE: tuple[bool, ...] = (False, False, False, True, False, True, False, False, False)
#: label -> return describes the supporting surface (fused into the elevation map).
#: Vegetation (bush, canopy) and the robot itself are left out.
DEFAULT_SURFACE: tuple[bool, ...] = (True, True, True, False, True, False, True, True, False)
#: label -> drop the return entirely (self-hits on the robot body).
DEFAULT_DROP: tuple[bool, ...] = (False, False, False, False, False, False, False, False, True)


def as_lut(values, name: str, dtype, num_labels: int | None = None) -> np.ndarray:
    """A 1D lookup table as a numpy array; raises ValueError naming ``name``."""
    arr = np.asarray(values)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1D table, got shape {arr.shape}")
    if num_labels is not None and arr.size != num_labels:
        raise ValueError(f"{name} must have {num_labels} entries, got {arr.size}")
    if dtype is bool:
        return arr.astype(bool)
    out = arr.astype(dtype)
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return out
