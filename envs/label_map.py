"""The project's semantic classes against SemanticKITTI's ids and ORAD-3D's drivable label.

| project id | class | SemanticKITTI id | SemanticKITTI name | ORAD drivable |
|---|---|---|---|---|
| 0 | none | 0 | unlabeled | 0 |
| 1 | terrain | 72 | terrain | 1 |
| 2 | rock | 99 | other-object | 0 |
| 3 | bush | 70 | vegetation | 0 |
| 4 | tree_trunk | 71 | trunk | 0 |
| 5 | tree_canopy | 70 | vegetation | 0 |
| 6 | mud | 49 | other-ground | 1 |
| 7 | water | 49 | other-ground | 0 |
| 8 | robot | 20 | other-vehicle | 0 |

ORAD-3D's occupancy voxels carry 1 for drivable ground and 0 for non-drivable space;
its other ids (objects) are not published with names, so the table gives the binary
label only. Drivable here is ground a wheeled robot drives on: terrain and mud (the
project's traversability gives mud a cost, not a ban), not water. A bush is
traversable for the planners but is not ground, so it is 0, as in ORAD-3D's vegetation.
"""

from __future__ import annotations

import numpy as np

from offroad.sim.semantics import NUM_CLASSES, SemanticClass

#: project class -> (SemanticKITTI id, SemanticKITTI name, ORAD drivable 0/1)
LABEL_MAP: dict[SemanticClass, tuple[int, str, int]] = {
    SemanticClass.NONE: (0, "unlabeled", 0),
    SemanticClass.TERRAIN: (72, "terrain", 1),
    SemanticClass.ROCK: (99, "other-object", 0),
    SemanticClass.BUSH: (70, "vegetation", 0),
    SemanticClass.TREE_TRUNK: (71, "trunk", 0),
    SemanticClass.TREE_CANOPY: (70, "vegetation", 0),
    SemanticClass.MUD: (49, "other-ground", 1),
    SemanticClass.WATER: (49, "other-ground", 0),
    SemanticClass.ROBOT: (20, "other-vehicle", 0),
}
LABEL_SPACES = ("project", "semantickitti", "orad_drivable")


def lookup(space: str) -> np.ndarray:
    """``[NUM_CLASSES]`` uint32 table from project ids to ``space``'s ids."""
    if space not in LABEL_SPACES:
        raise ValueError(f"label space {space!r} is not one of {list(LABEL_SPACES)}")
    if space == "project":
        return np.arange(NUM_CLASSES, dtype=np.uint32)
    column = 0 if space == "semantickitti" else 2
    return np.array([LABEL_MAP[c][column] for c in SemanticClass], dtype=np.uint32)


def convert(ids: np.ndarray, space: str) -> np.ndarray:
    """Project semantic ids (any integer array, values ``< NUM_CLASSES``) in ``space``."""
    ids = np.asarray(ids)
    if ids.size and (ids.min() < 0 or ids.max() >= NUM_CLASSES):
        raise ValueError(f"semantic ids must be in [0, {NUM_CLASSES}), got {int(ids.max())}")
    return lookup(space)[ids]


def as_json() -> list[dict]:
    """The table as rows for ``label_map.json`` and the dataset card."""
    return [
        {
            "id": int(c),
            "name": c.name.lower(),
            "semantickitti_id": LABEL_MAP[c][0],
            "semantickitti_name": LABEL_MAP[c][1],
            "orad_drivable": LABEL_MAP[c][2],
        }
        for c in SemanticClass
    ]


def markdown() -> str:
    rows = ["| project id | class | SemanticKITTI id | SemanticKITTI name | ORAD drivable |"]
    rows.append("|---|---|---|---|---|")
    for r in as_json():
        rows.append(
            f"| {r['id']} | {r['name']} | {r['semantickitti_id']} | "
            f"{r['semantickitti_name']} | {r['orad_drivable']} |"
        )
    return "\n".join(rows)
