"""Validated configuration of a simulated world (pydantic sections, loadable from YAML).

Each section is unpacked by a small factory (``Terrain.from_config``, ``Lidar.from_config``,
...) into classes with plain typed arguments, so the components never see this tree.
All lengths are metres, angles degrees only where the field name says ``_deg``.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, model_validator

from offroad.mapping import limits
from offroad.mapping.config_base import Section

PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Probability = Annotated[float, Field(ge=0.0, le=1.0)]
XY = tuple[Finite, Finite]


class HillsConfig(Section):
    """Fractal (multi-octave value-noise) hills."""

    amplitude: NonNegFloat = 1.5
    """Peak-to-mean height of the largest octave, metres."""
    wavelength: PositiveFloat = 25.0
    """Wavelength of the largest octave, metres."""
    octaves: Annotated[int, Field(ge=1, le=8)] = 4
    persistence: Annotated[float, Field(gt=0.0, le=1.0)] = 0.45
    """Amplitude ratio between successive octaves."""


class RampConfig(Section):
    """A planar ramp rising along ``yaw`` at ``grade_deg`` and then a plateau of ``top_length``."""

    center: XY
    yaw: Finite = 0.0
    """Direction of ascent, radians from world x."""
    length: PositiveFloat = 10.0
    """Horizontal length of the sloped part, metres."""
    width: PositiveFloat = 6.0
    grade_deg: Annotated[float, Field(gt=0.0, lt=60.0)] = 15.0
    top_length: NonNegFloat = 4.0
    side_blend: NonNegFloat = 2.0
    """Width over which the sides blend into the terrain, metres; 0: vertical side edges
    (a causeway-like ramp whose sides drop off)."""


class HillConfig(Section):
    """A Gaussian hill (or hollow, with a negative height).

    Its steepest slope is ``atan(|height| / sigma * exp(-1/2))``.
    """

    center: XY
    height: Finite = 3.0
    sigma: PositiveFloat = 4.0
    """Gaussian radius, metres."""


class DitchConfig(Section):
    """A straight ditch from ``start`` to ``end`` with a smooth (cosine) cross-section."""

    start: XY
    end: XY
    width: PositiveFloat = 2.0
    depth: PositiveFloat = 0.6
    crossings: list[tuple[Probability, PositiveFloat]] = []
    """Filled-in crossing points: ``(position along the ditch in [0, 1], width [m])``."""


class StepConfig(Section):
    """A raised rectangular ledge with vertical edges."""

    center: XY
    yaw: Finite = 0.0
    length: PositiveFloat = 4.0
    width: PositiveFloat = 4.0
    height: Annotated[float, Field(allow_inf_nan=False)] = 0.25
    """Signed ledge height, metres (negative digs a pit)."""


class RoughConfig(Section):
    """A disc of white height noise."""

    center: XY
    radius: PositiveFloat = 5.0
    sigma: NonNegFloat = 0.05
    """Standard deviation of the height noise, metres."""


class PatchConfig(Section):
    """A disc of drivable surface with its own label (mud or water)."""

    kind: Literal["mud", "water"]
    center: XY
    radius: PositiveFloat = 3.0
    depth: NonNegFloat = 0.0
    """How far the patch is sunk below the surrounding terrain, metres."""


class TerrainConfig(Section):
    """Heightfield terrain: base hills plus explicit and seeded random features."""

    size: PositiveFloat = 100.0
    """Edge length of the square terrain, metres; centred on the world origin."""
    resolution: PositiveFloat = 0.2
    """Sample spacing, metres."""
    hills: HillsConfig = HillsConfig()
    hill_list: list[HillConfig] = []
    """Explicit Gaussian hills added to the fractal base."""
    ramps: list[RampConfig] = []
    ditches: list[DitchConfig] = []
    steps: list[StepConfig] = []
    rough: list[RoughConfig] = []
    patches: list[PatchConfig] = []
    random_ramps: Annotated[int, Field(ge=0, le=50)] = 2
    random_ditches: Annotated[int, Field(ge=0, le=50)] = 1
    random_steps: Annotated[int, Field(ge=0, le=50)] = 2
    random_rough: Annotated[int, Field(ge=0, le=50)] = 3
    random_mud: Annotated[int, Field(ge=0, le=50)] = 3
    random_water: Annotated[int, Field(ge=0, le=50)] = 2
    pad_radius: NonNegFloat = 3.0
    """Radius of the flat pads at the start and the goal, metres (each blends into the
    terrain over 3 m more); 0: no pads, the terrain as its features make it (a scenario
    that starts on a ledge keeps the ledge's edges)."""

    @model_validator(mode="after")
    def _check(self) -> TerrainConfig:
        n = self.size / self.resolution
        if abs(n - round(n)) > 1e-6:
            raise ValueError(
                f"terrain.size ({self.size}) must be a whole multiple of "
                f"terrain.resolution ({self.resolution})"
            )
        triangles = 2 * round(n) ** 2
        if triangles > limits.MAX_TERRAIN_TRIANGLES:
            raise limits.over_budget(
                "terrain.size/resolution",
                (self.size, self.resolution),
                triangles,
                limits.MAX_TERRAIN_TRIANGLES,
                "terrain triangles",
            )
        if round(n) + 1 > limits.MAX_TERRAIN_SAMPLES:
            raise limits.over_budget(
                "terrain.size/resolution",
                (self.size, self.resolution),
                round(n) + 1,
                limits.MAX_TERRAIN_SAMPLES,
                "samples along an edge",
            )
        half = self.size / 2
        for name in ("ramps", "steps", "rough", "patches", "hill_list"):
            for i, feat in enumerate(getattr(self, name)):
                if max(abs(feat.center[0]), abs(feat.center[1])) > half:
                    raise ValueError(
                        f"terrain.{name}[{i}].center {feat.center} is outside the terrain "
                        f"(±{half} m)"
                    )
        for i, ramp in enumerate(self.ramps):
            rise = ramp.length * math.tan(math.radians(ramp.grade_deg))
            if rise > 20.0:
                raise ValueError(
                    f"terrain.ramps[{i}] rises {rise:.1f} m (grade_deg={ramp.grade_deg}, "
                    f"length={ramp.length}); at most 20 m is supported"
                )
        return self


class _ScatterConfig(Section):
    """A seeded scatter of one object class over the whole map (or ``objects.region``).

    Diameters are drawn log-uniformly in ``[size_min, size_max]``, metres.
    """

    count: Annotated[int, Field(ge=0, le=limits.MAX_OBJECTS)]
    size_min: PositiveFloat
    size_max: PositiveFloat

    @model_validator(mode="after")
    def _check(self):
        if self.size_max < self.size_min:
            raise ValueError(f"size_max ({self.size_max}) must be >= size_min ({self.size_min})")
        return self


class RockFieldConfig(_ScatterConfig):
    count: Annotated[int, Field(ge=0, le=limits.MAX_OBJECTS)] = 120
    size_min: PositiveFloat = 0.2
    size_max: PositiveFloat = 2.0


class BushFieldConfig(_ScatterConfig):
    count: Annotated[int, Field(ge=0, le=limits.MAX_OBJECTS)] = 80
    size_min: PositiveFloat = 0.6
    size_max: PositiveFloat = 1.8


class TreeFieldConfig(Section):
    count: Annotated[int, Field(ge=0, le=limits.MAX_OBJECTS)] = 30
    trunk_radius_min: PositiveFloat = 0.12
    trunk_radius_max: PositiveFloat = 0.3
    canopy_base: PositiveFloat = 2.2
    """Height of the canopy's lowest point above the ground, metres (robot passes below)."""
    canopy_radius_min: PositiveFloat = 1.5
    canopy_radius_max: PositiveFloat = 3.0


class PlacedObject(Section):
    """An explicitly placed object."""

    kind: Literal["rock", "bush", "tree"]
    position: XY
    size: PositiveFloat = 1.0
    """Rock/bush diameter or tree trunk diameter, metres."""
    yaw: Finite = 0.0


class ObjectRowConfig(Section):
    """A straight row of identical objects (a hedge of bushes, a wall of rocks)."""

    kind: Literal["rock", "bush", "tree"]
    start: XY
    end: XY
    spacing: PositiveFloat = 1.0
    """Centre-to-centre distance, metres."""
    size: PositiveFloat = 1.0
    gaps: list[tuple[Finite, PositiveFloat]] = []
    """Stretches left empty: ``(distance along the row from start [m], width [m])``."""

    @model_validator(mode="after")
    def _bounded(self) -> ObjectRowConfig:
        n = self.slots()
        if n > limits.MAX_OBJECTS:
            raise limits.over_budget("spacing", self.spacing, n, limits.MAX_OBJECTS, "objects")
        return self

    def slots(self) -> int:
        """Objects along the row before the gaps are left out."""
        (x0, y0), (x1, y1) = self.start, self.end
        return int(math.hypot(x1 - x0, y1 - y0) // self.spacing) + 1

    def positions(self) -> list[tuple[float, float]]:
        """Object centres along the row, with the gaps left out (metres, world)."""
        (x0, y0), (x1, y1) = self.start, self.end
        length = math.hypot(x1 - x0, y1 - y0)
        n = int(length // self.spacing) + 1
        out = []
        for k in range(n):
            s = k * self.spacing
            if any(abs(s - g) < w / 2 for g, w in self.gaps):
                continue
            f = s / length if length > 0 else 0.0
            out.append((x0 + f * (x1 - x0), y0 + f * (y1 - y0)))
        return out


class ObjectFieldConfig(Section):
    """A seeded random field of one object class inside a box."""

    kind: Literal["rock", "bush", "tree"]
    region: tuple[Finite, Finite, Finite, Finite]
    """``(xmin, ymin, xmax, ymax)``, metres."""
    density: Annotated[float, Field(gt=0.0, le=limits.MAX_SCATTER_DENSITY)]
    """Objects per 100 m^2."""
    size_min: PositiveFloat = 0.5
    size_max: PositiveFloat = 1.5
    """Rock/bush diameter or trunk diameter range, metres."""

    @model_validator(mode="after")
    def _check(self) -> ObjectFieldConfig:
        x0, y0, x1, y1 = self.region
        if x1 <= x0 or y1 <= y0:
            raise ValueError(f"region {self.region} must be (xmin, ymin, xmax, ymax)")
        if self.size_max < self.size_min:
            raise ValueError(f"size_max ({self.size_max}) must be >= size_min ({self.size_min})")
        return self


class ObjectsConfig(Section):
    rocks: RockFieldConfig = RockFieldConfig()
    bushes: BushFieldConfig = BushFieldConfig()
    trees: TreeFieldConfig = TreeFieldConfig()
    placed: list[PlacedObject] = []
    rows: list[ObjectRowConfig] = []
    """Rows of explicitly placed objects."""
    fields: list[ObjectFieldConfig] = []
    """Extra random fields (class, density, region), placed after the explicit objects."""
    min_spacing: NonNegFloat = 0.5
    """Minimum clearance between random objects' footprints, metres."""
    region: tuple[Finite, Finite, Finite, Finite] | None = None
    """Optional ``(xmin, ymin, xmax, ymax)`` box for the random fields, metres."""


class RobotConfig(Section):
    max_speed: PositiveFloat = 1.0
    """Top forward speed, m/s."""
    max_yaw_rate: PositiveFloat = 2.0
    """Top yaw rate, rad/s."""
    rollover_limit_deg: Annotated[float, Field(gt=0.0, lt=90.0)] = 50.0
    """|roll| or |pitch| beyond this counts as rolled over, degrees."""


class LidarConfig(Section):
    preset: Literal["vlp16", "hdl32", "os1_64", "planar"] = "vlp16"
    channels: Annotated[int, Field(ge=1, le=512)] | None = None
    """Custom pattern: override the preset's vertical channel count."""
    columns: Annotated[int, Field(ge=1, le=8192)] | None = None
    elevation_min_deg: Annotated[float, Field(ge=-90, le=90)] | None = None
    elevation_max_deg: Annotated[float, Field(ge=-90, le=90)] | None = None
    max_range: PositiveFloat | None = None
    min_range: NonNegFloat = 0.3
    range_noise: NonNegFloat = 0.02
    """Gaussian range noise sigma, metres."""
    dropout: Probability = 0.0
    """Probability that a beam returns nothing."""
    bush_porosity: Probability = 0.5
    """Probability that a beam passes through a bush (and a canopy) it meets."""
    mount_height: Finite = 0.45
    """Sensor height above the robot base origin, metres."""
    backend: Literal["embree", "mujoco"] = "embree"
    motion_distortion: bool = False
    """Cast each column from the sensor's pose at its time in the sweep (the raw points a
    spinning LiDAR gives while moving); off, every beam is cast from the pose at the
    scan's time."""
    sweep_period: Annotated[float, Field(gt=0.0, le=1.0)] = 0.1
    """Time one sweep takes, seconds (10 Hz); column ``c`` of ``H`` is fired at
    ``t - (H - 1 - c) * sweep_period / H`` for a scan at time ``t``."""

    @model_validator(mode="after")
    def _beams(self) -> LidarConfig:
        # a field left out takes its preset's value: at most 64 channels, 2048 columns
        beams = (self.channels or 64) * (self.columns or 2048)
        if beams > limits.MAX_BEAMS:
            raise limits.over_budget(
                "channels x columns",
                (self.channels, self.columns),
                beams,
                limits.MAX_BEAMS,
                "beams per scan",
            )
        return self


class MissionConfig(Section):
    """Where the robot starts and where it should go.

    Left out (``null``), each is derived from the terrain size ``s``: the start at
    ``(-s/5, -s/5)`` facing north-east (yaw ``pi/4``), the goal at ``(s/5, s/5)``; on the
    default 100 m terrain that is ``(-20, -20, 0.785)`` and ``(20, 20)``. Read the
    resolved values from :attr:`WorldConfig.start` and :attr:`WorldConfig.goal`.
    """

    start: tuple[Finite, Finite, Finite] | None = None
    """Robot start ``(x, y, yaw)``: metres, metres, radians (world frame, ENU)."""
    goal: XY | None = None
    """Goal ``(x, y)``, metres (world frame)."""


class PhysicsConfig(Section):
    timestep: Annotated[float, Field(ge=limits.MIN_PHYSICS_TIMESTEP, le=0.02)] = 0.005
    """Physics timestep, seconds (at least ``limits.MIN_PHYSICS_TIMESTEP``)."""


class WorldConfig(Section):
    """Everything needed to build a world. The same config and seed give the same world."""

    seed: Annotated[int, Field(ge=0)] = 0
    terrain: TerrainConfig = TerrainConfig()
    objects: ObjectsConfig = ObjectsConfig()
    robot: RobotConfig = RobotConfig()
    lidar: LidarConfig = LidarConfig()
    mission: MissionConfig = MissionConfig()
    physics: PhysicsConfig = PhysicsConfig()

    @property
    def start(self) -> tuple[float, float, float]:
        """Robot start ``(x, y, yaw)`` (``mission.start``, or derived from the terrain
        size), metres and radians, world frame."""
        if self.mission.start is not None:
            return tuple(self.mission.start)
        d = self.terrain.size / 5.0
        return (-d, -d, round(math.pi / 4, 3))

    @property
    def goal(self) -> tuple[float, float]:
        """Goal ``(x, y)`` (``mission.goal``, or derived from the terrain size), metres."""
        if self.mission.goal is not None:
            return tuple(self.mission.goal)
        d = self.terrain.size / 5.0
        return (d, d)

    @model_validator(mode="after")
    def _check(self) -> WorldConfig:
        half = self.terrain.size / 2 - 1.0
        for name, pt in (("mission.start", self.start), ("mission.goal", self.goal)):
            if max(abs(pt[0]), abs(pt[1])) > half:
                raise ValueError(
                    f"{name} ({pt[0]}, {pt[1]}) is off the map: it must lie within ±{half} m"
                )
        self._check_object_budget()
        return self

    def object_counts(self) -> dict[str, int]:
        """Objects this config asks for, by source (an upper bound: random objects that
        find no room are left out)."""
        o = self.objects
        return {
            "rocks": o.rocks.count,
            "bushes": o.bushes.count,
            "trees": o.trees.count,
            "placed": len(o.placed),
            "rows": sum(row.slots() for row in o.rows),
            "fields": sum(
                round(f.density * (f.region[2] - f.region[0]) * (f.region[3] - f.region[1]) / 100)
                for f in o.fields
            ),
        }

    def _check_object_budget(self) -> None:
        counts = self.object_counts()
        n = sum(counts.values())
        if n > limits.MAX_OBJECTS:
            parts = " + ".join(f"{k} {v}" for k, v in counts.items() if v)
            raise limits.over_budget("objects", parts, n, limits.MAX_OBJECTS, "objects")
        o = self.objects
        x0, y0 = -self.terrain.size / 2 + 2.0, -self.terrain.size / 2 + 2.0
        x1, y1 = -x0, -y0
        if o.region is not None:
            x0, y0 = max(x0 - 2.0, o.region[0]), max(y0 - 2.0, o.region[1])
            x1, y1 = min(x1 + 2.0, o.region[2]), min(y1 + 2.0, o.region[3])
        area = max(x1 - x0, 0.0) * max(y1 - y0, 0.0)
        scattered = o.rocks.count + o.bushes.count + o.trees.count
        if scattered and scattered * 100.0 > limits.MAX_SCATTER_DENSITY * area:
            raise limits.over_budget(
                "objects.rocks/bushes/trees.count",
                (o.rocks.count, o.bushes.count, o.trees.count),
                scattered,
                limits.MAX_SCATTER_DENSITY * area / 100.0,
                f"objects on {area:.0f} m^2 (at most {limits.MAX_SCATTER_DENSITY:g} per 100 m^2)",
            )
