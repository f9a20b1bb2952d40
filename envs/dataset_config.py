"""The dataset generator's configuration: how sequences are driven, split and randomised.

A dataset is a list of sequences. Sequence ``i`` has the seed ``seed + i``; that seed
alone draws its world (the domain-randomised world config below, then the env's own
start, goal and terrain from it), its driver and its split, so a sequence is the same
whatever the worker, the order or how many sequences the dataset has.

Loaded from YAML with :func:`offroad.mapping.config_base.load_yaml` (unknown keys are
errors; every range is checked ``min <= max``). The default file is
``assets/dataset/default.yaml``.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, ValidationError, field_validator, model_validator

from offroad.mapping.config_base import Section, format_validation_error
from offroad.sim.config import LidarConfig, WorldConfig

NonNeg = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Prob = Annotated[float, Field(ge=0.0, le=1.0)]
Count = Annotated[int, Field(ge=0, le=50)]
ObjectCount = Annotated[int, Field(ge=0, le=2000)]
SPLITS = ("train", "val", "test")
#: Golden-ratio fraction: sequence ``i`` falls in the split whose share of [0, 1)
#: holds ``frac((i + 1) * GOLDEN)``, an assignment that stays balanced as sequences are
#: added and never moves a sequence once assigned.
GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def _ordered(name: str, pair: tuple) -> tuple:
    if pair[0] > pair[1]:
        raise ValueError(f"{name} must be [min, max] with min <= max, got {list(pair)}")
    return pair


class _Ranges(Section):
    """A section whose ``(min, max)`` tuple fields must have ``min <= max``."""

    @model_validator(mode="after")
    def _ranges(self) -> _Ranges:
        for name in type(self).model_fields:
            value = getattr(self, name)
            if isinstance(value, tuple) and len(value) == 2:
                _ordered(name, value)
        return self


class TerrainRanges(_Ranges):
    """Terrain features per world, each drawn uniformly from ``[min, max]`` (counts are
    integers, both ends included)."""

    hills_amplitude: tuple[NonNeg, NonNeg] = (0.5, 2.5)
    random_ramps: tuple[Count, Count] = (0, 4)
    random_ditches: tuple[Count, Count] = (0, 2)
    random_steps: tuple[Count, Count] = (0, 3)
    random_rough: tuple[Count, Count] = (1, 5)
    random_mud: tuple[Count, Count] = (0, 5)
    random_water: tuple[Count, Count] = (0, 3)


class ObjectRanges(_Ranges):
    """Objects per world (the scatters' counts over the default 100 m map)."""

    rocks: tuple[ObjectCount, ObjectCount] = (60, 180)
    bushes: tuple[ObjectCount, ObjectCount] = (40, 140)
    trees: tuple[ObjectCount, ObjectCount] = (10, 50)


class LidarRanges(_Ranges):
    """The sensor per sequence: a preset (uniform over ``presets``) with its own columns
    (``columns``: None keeps the preset's), and its noise, dropout and porosity."""

    presets: list[Literal["vlp16", "hdl32", "os1_64"]] = Field(["vlp16"], min_length=1)
    columns: Annotated[int, Field(ge=8, le=8192)] | None = None
    range_noise: tuple[NonNeg, NonNeg] = (0.01, 0.03)
    dropout: tuple[Prob, Prob] = (0.0, 0.05)
    bush_porosity: tuple[Prob, Prob] = (0.3, 0.7)
    motion_distortion: bool = False
    """Cast each column from the sensor's pose at its time (``lidar.motion_distortion``):
    raw points as a moving spinning LiDAR gives them, the deskewed ones beside them."""


class Randomisation(Section):
    """Domain randomisation of each sequence's world."""

    terrain: TerrainRanges = TerrainRanges()
    objects: ObjectRanges = ObjectRanges()
    lidar: LidarRanges = LidarRanges()


class DatasetOutputs(Section):
    """What each frame writes beside its points and labels (see the dataset card)."""

    online_map: bool = True
    """The online mapper's ORAD voxels and BEV layers at the frame (``maps/`` arrays
    ``map_*``); off, the mapper runs without its 3D layer."""
    bev_png: bool = True
    """A bird's-eye PNG of the ground truth's top label per ORAD column (``bev/``)."""


class DatasetConfig(Section):
    """The dataset generator (``offroad dataset``).

    Attributes:
        seed: Seed of sequence 0 (sequence ``i`` has ``seed + i``).
        frames_per_sequence: Frames one sequence writes, one per ``frame_every``
            control steps (0.1 s each).
        frame_every: Control steps between frames.
        drivers: Driver name -> weight; each sequence draws one (``offroad run
            --driver`` names).
        splits: Share of sequences per split (train, val, test), summing to 1; a whole
            sequence, and so its world, is in one split.
        goal_distance: Start-to-goal distance range of the drives, metres.
        stall_s: A drive that has moved less than 0.5 m over this many seconds gets a
            new world (a driver with no path stands still), seconds.
        world: Overrides of the base world config before randomisation (any
            ``WorldConfig`` keys, e.g. ``{terrain: {size: 60}}``); the randomised
            fields then replace theirs.
        randomise: Domain randomisation ranges.
        outputs: Optional per-frame outputs.
    """

    seed: Annotated[int, Field(ge=0, le=2**31 - 1)] = 0
    frames_per_sequence: Annotated[int, Field(ge=1, le=100_000)] = 100
    frame_every: Annotated[int, Field(ge=1, le=1000)] = 1
    drivers: dict[str, Annotated[float, Field(gt=0.0, allow_inf_nan=False)]] = {"astar": 1.0}
    splits: dict[Literal["train", "val", "test"], Prob] = {"train": 0.8, "val": 0.1, "test": 0.1}
    goal_distance: tuple[NonNeg, NonNeg] = (30.0, 60.0)
    stall_s: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] = 10.0
    world: dict[str, Any] = {}
    randomise: Randomisation = Randomisation()
    outputs: DatasetOutputs = DatasetOutputs()

    @field_validator("world")
    @classmethod
    def _valid_world(cls, v: dict) -> dict:
        try:
            WorldConfig.model_validate(v)
        except ValidationError as exc:
            raise ValueError(f"not a world config: {format_validation_error(exc)}") from None
        return v

    @field_validator("drivers")
    @classmethod
    def _some_driver(cls, v: dict) -> dict:
        if not v:
            raise ValueError("needs at least one driver")
        return v

    @model_validator(mode="after")
    def _checks(self) -> DatasetConfig:
        total = sum(self.splits.values())
        if not math.isclose(total, 1.0, abs_tol=1e-9):
            raise ValueError(f"splits must sum to 1, got {total:g}")
        _ordered("goal_distance", self.goal_distance)
        return self

    # ------------------------------------------------------------------ per sequence
    def split_of(self, index: int) -> str:
        """The split of sequence ``index`` (see :data:`GOLDEN`)."""
        u = ((index + 1) * GOLDEN) % 1.0
        edge = 0.0
        named = [s for s in SPLITS if self.splits.get(s, 0.0) > 0]
        for name in named:
            edge += self.splits[name]
            if u < edge:
                return name
        return named[-1]

    def driver_of(self, index: int) -> str:
        """The driver of sequence ``index``, drawn from its seed by weight."""
        names = sorted(self.drivers)
        w = np.array([self.drivers[n] for n in names], float)
        rng = np.random.default_rng([self.seed + index, 1])
        return names[int(rng.choice(len(names), p=w / w.sum()))]

    def world_of(self, index: int) -> WorldConfig:
        """The domain-randomised base world of sequence ``index`` (the env then draws
        its terrain, objects, start and goal from the sequence's seed)."""
        rng = np.random.default_rng([self.seed + index, 2])
        r = self.randomise

        def count(pair):
            return int(rng.integers(pair[0], pair[1] + 1))

        def uniform(pair):
            return float(rng.uniform(pair[0], pair[1]))

        t = r.terrain
        base = WorldConfig.model_validate(self.world)
        terrain = base.terrain.model_copy(
            update={
                "hills": base.terrain.hills.model_copy(
                    update={"amplitude": uniform(t.hills_amplitude)}
                ),
                **{
                    name: count(getattr(t, name))
                    for name in (
                        "random_ramps",
                        "random_ditches",
                        "random_steps",
                        "random_rough",
                        "random_mud",
                        "random_water",
                    )
                },
            }
        )
        o = r.objects
        objects = base.objects.model_copy(
            update={
                "rocks": base.objects.rocks.model_copy(update={"count": count(o.rocks)}),
                "bushes": base.objects.bushes.model_copy(update={"count": count(o.bushes)}),
                "trees": base.objects.trees.model_copy(update={"count": count(o.trees)}),
            }
        )
        li = r.lidar
        lidar = LidarConfig(
            preset=li.presets[int(rng.integers(len(li.presets)))],
            columns=li.columns,
            range_noise=uniform(li.range_noise),
            dropout=uniform(li.dropout),
            bush_porosity=uniform(li.bush_porosity),
            motion_distortion=li.motion_distortion,
        )
        return WorldConfig.model_validate(
            {
                **base.model_dump(),
                "seed": self.seed + index,
                "terrain": terrain.model_dump(),
                "objects": objects.model_dump(),
                "lidar": lidar.model_dump(),
            }
        )
