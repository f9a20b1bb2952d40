"""The semantic class table: one label per geom, shared by LiDAR returns and ground truth.

Label ids are small integers so that they fit the ``uint8`` rasters and the fourth
column of ORAD-3D's ``[N, 4]`` voxel layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class SemanticClass(IntEnum):
    """Semantic label ids. ``NONE`` marks a no-return or an unlabelled cell."""

    NONE = 0
    TERRAIN = 1
    ROCK = 2
    BUSH = 3
    TREE_TRUNK = 4
    TREE_CANOPY = 5
    MUD = 6
    WATER = 7
    ROBOT = 8


@dataclass(frozen=True)
class ClassInfo:
    """Per-class defaults.

    Attributes:
        traversable: Whether the robot may drive through / over it.
        cost: Semantic traversal cost in [0, 1] for traversable classes.
        color: RGB colour used by bird's-eye images, uint8 triple.
    """

    traversable: bool
    cost: float
    color: tuple[int, int, int]


CLASS_TABLE: dict[SemanticClass, ClassInfo] = {
    SemanticClass.NONE: ClassInfo(False, 0.0, (0, 0, 0)),
    SemanticClass.TERRAIN: ClassInfo(True, 0.0, (150, 120, 80)),
    SemanticClass.ROCK: ClassInfo(False, 1.0, (110, 110, 120)),
    SemanticClass.BUSH: ClassInfo(True, 0.3, (60, 170, 60)),
    SemanticClass.TREE_TRUNK: ClassInfo(False, 1.0, (100, 60, 30)),
    SemanticClass.TREE_CANOPY: ClassInfo(True, 0.0, (20, 100, 30)),
    SemanticClass.MUD: ClassInfo(True, 0.7, (90, 60, 40)),
    SemanticClass.WATER: ClassInfo(True, 0.8, (40, 90, 200)),
    SemanticClass.ROBOT: ClassInfo(False, 1.0, (230, 200, 20)),
}

NUM_CLASSES = len(SemanticClass)


def traversable_lut() -> np.ndarray:
    """``[NUM_CLASSES]`` bool: default traversable flag per label id."""
    return np.array([CLASS_TABLE[c].traversable for c in SemanticClass], dtype=bool)


def cost_lut() -> np.ndarray:
    """``[NUM_CLASSES]`` float64: default semantic cost per label id, in [0, 1]."""
    return np.array([CLASS_TABLE[c].cost for c in SemanticClass], dtype=float)


def color_lut() -> np.ndarray:
    """``[NUM_CLASSES, 3]`` uint8: display colour per label id."""
    return np.array([CLASS_TABLE[c].color for c in SemanticClass], dtype=np.uint8)
