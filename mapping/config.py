"""Mapper configuration: pydantic sections, loadable from YAML.

Angles in the configuration are in degrees (``*_deg``) for readability; everything else
is SI. Unknown keys are rejected and every value is range-checked; errors name the field.
Besides the built-in sections, ``MapperConfig`` takes the section of every layer
registered with :func:`offroad.mapping.layer.register_layer`.
"""

from __future__ import annotations

from typing import Literal

from pydantic import ConfigDict, Field, ValidationError, field_validator, model_validator
from pydantic_core import InitErrorDetails

from offroad.mapping import limits
from offroad.mapping.config_base import Section as _Section
from offroad.mapping.labels import (
    DEFAULT_COST,
    DEFAULT_DROP,
    DEFAULT_LETHAL,
    DEFAULT_PASSABLE,
    DEFAULT_SURFACE,
    DEFAULT_TRAVERSABLE,
    NUM_LABELS,
)
from offroad.mapping.layer import layer_sections


class OccupancyConfig(_Section):
    """2D occupancy grid, plus the sensor model and range limits shared with the voxels."""

    enabled: bool = True
    p_hit: float = Field(0.7, gt=0.5, lt=1.0)
    p_miss: float = Field(0.4, gt=0.0, lt=0.5)
    clamp_min: float = Field(0.1192, gt=0.0, lt=0.5)
    clamp_max: float = Field(0.971, gt=0.5, lt=1.0)
    occupied_threshold: float = Field(0.5, gt=0.0, lt=1.0)
    max_range: float = Field(50.0, gt=0.0, allow_inf_nan=False)
    min_range: float = Field(0.0, ge=0.0, allow_inf_nan=False)
    ground_cell_size: float = Field(1.0, gt=0.0, allow_inf_nan=False)
    max_ground_slope_deg: float = Field(20.0, ge=0.0, lt=90.0)
    obstacle_height: float = Field(0.2, gt=0.0, allow_inf_nan=False)
    clearance_height: float = Field(1.5, gt=0.0, allow_inf_nan=False)
    discretize: bool = True
    clearing: Literal["band", "ceiling"] = "band"
    """Beams clear the 2D cells where they run within ``free_height`` of the ground
    (``band``), or their whole projection below the clearance ceiling (``ceiling``);
    see :mod:`offroad.mapping.occupancy`."""
    free_height: float | None = Field(None, gt=0.0, allow_inf_nan=False)
    """Half-width of the free band around the ground, metres (None: obstacle_height)."""
    base_height: float = Field(0.165, allow_inf_nan=False)
    """Height of the robot pose origin above the ground it stands on, metres."""

    @model_validator(mode="after")
    def _check(self) -> OccupancyConfig:
        if not self.clamp_min < self.occupied_threshold < self.clamp_max:
            raise ValueError("occupied_threshold must lie between clamp_min and clamp_max")
        if self.min_range >= self.max_range:
            raise ValueError("min_range must be below max_range")
        if self.obstacle_height >= self.clearance_height:
            raise ValueError("obstacle_height must be below clearance_height")
        if self.free_height is not None and self.free_height >= self.clearance_height:
            raise ValueError("free_height must be below clearance_height")
        return self


class VoxelConfig(_Section):
    """Robot-centric 3D voxel window (defaults cover ORAD-3D's export at any yaw)."""

    enabled: bool = True
    resolution: float = Field(0.5, gt=0.0, allow_inf_nan=False)
    shape: tuple[int, int, int] = (240, 240, 16)
    z_below: float = Field(3.0, ge=0.0, allow_inf_nan=False)
    discretize: bool = True
    scroll_threshold: float = Field(4.0, ge=0.0, allow_inf_nan=False)
    """Metres the robot may move off the window centre before the window scrolls. The
    default window reaches 60 m from its centre and beams 50 m (``occupancy.max_range``),
    so every beam stays inside while the ~14 MB window moves a quarter as often as at
    1 m."""
    traversable: tuple[bool, ...] = DEFAULT_TRAVERSABLE
    mode: Literal["surface", "octomap"] = "surface"
    """``surface``: beams clear an occupied voxel only through the box of its returns
    (keeps the ground a sparse LiDAR's grazing beams clear); ``octomap``: OctoMap's
    update, voxel for voxel (see ``offroad.mapping.occupancy.VoxelGrid3D``)."""
    surface_margin: float = Field(0.0, ge=0.0, allow_inf_nan=False)
    """Widening of a voxel's return box, metres (surface mode; below ``resolution``).
    0, the box the returns span, scored best (``bench/bench_voxels.py``)."""
    surface_protect: int = Field(2, ge=0, le=8)
    """Voxels (Chebyshev) around a beam's return that it does not clear (surface mode)."""

    @model_validator(mode="after")
    def _margin_below_resolution(self) -> VoxelConfig:
        if not self.surface_margin < self.resolution:
            raise ValueError(
                f"surface_margin must be below resolution ({self.resolution}), got "
                f"{self.surface_margin}"
            )
        return self

    @field_validator("shape")
    @classmethod
    def _shape(cls, v: tuple[int, int, int]) -> tuple[int, int, int]:
        if any(n <= 0 for n in v):
            raise ValueError(f"all entries must be positive, got {v}")
        n = v[0] * v[1] * v[2]
        if n > limits.MAX_VOXELS:
            raise limits.over_budget("shape", v, n, limits.MAX_VOXELS, "voxels")
        return v


class ElevationConfig(_Section):
    """2.5D elevation map (Kalman fusion, range-dependent noise)."""

    enabled: bool = True
    sigma0: float = Field(0.01, gt=0.0, allow_inf_nan=False)
    sigma_per_metre: float = Field(0.002, ge=0.0, allow_inf_nan=False)
    mahalanobis_threshold: float = Field(2.5, gt=0.0, allow_inf_nan=False)
    multi_height_noise: float = Field(1e-5, ge=0.0, allow_inf_nan=False)
    change_epsilon: float = Field(0.005, ge=0.0, allow_inf_nan=False)
    """A cell's traversability is recomputed once its mean has moved more than this
    since it was last recomputed, metres: half the sensor's range-independent noise
    (``sigma0``), a tenth of ``roughness_critical``."""
    surface_labels: tuple[bool, ...] = DEFAULT_SURFACE
    exclude_overhead: bool = True


class TraversabilityConfig(_Section):
    """Traversability layers and their critical values (see offroad.mapping.traversability)."""

    enabled: bool = True
    slope_window_radius: float = Field(0.4, gt=0.0, allow_inf_nan=False)
    step_window_radius: float = Field(0.2, gt=0.0, allow_inf_nan=False)
    slope_critical_deg: float = Field(20.0, gt=0.0, lt=90.0)
    step_critical: float = Field(0.12, gt=0.0, allow_inf_nan=False)
    roughness_critical: float = Field(0.05, gt=0.0, allow_inf_nan=False)
    weights: tuple[float, float, float, float] = (0.3, 0.2, 0.3, 0.2)
    min_cells: int = Field(3, ge=3)
    semantic_cost: tuple[float, ...] = DEFAULT_COST
    semantic_lethal: tuple[bool, ...] = DEFAULT_LETHAL
    semantic_passable: tuple[bool, ...] = DEFAULT_PASSABLE
    deferred: bool = False
    """Compute traversability (and the costmap) when read instead of at every scan: a
    read of the whole map, or of a window (``Mapper.traversability_window``), first
    computes the cells the scans since changed. The values are an eager update's
    (bit-identical with ``elevation.change_epsilon = 0``); cells changed by
    several scans in between are computed once."""

    @field_validator("weights")
    @classmethod
    def _weights(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(w < 0 for w in v) or sum(v) <= 0:
            raise ValueError(f"weights must be >= 0 with a positive sum, got {v}")
        return v

    @field_validator("semantic_cost")
    @classmethod
    def _costs(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(not 0.0 <= c <= 1.0 for c in v):
            raise ValueError(f"costs must lie in [0, 1], got {v}")
        return v


class CostmapConfig(_Section):
    """Nav2 costmap with inflation."""

    enabled: bool = True
    inscribed_radius: float = Field(0.35, ge=0.0, allow_inf_nan=False)
    inflation_radius: float = Field(0.55, ge=0.0, allow_inf_nan=False)
    cost_scaling_factor: float = Field(10.0, ge=0.0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _check(self) -> CostmapConfig:
        if self.inflation_radius < self.inscribed_radius:
            raise ValueError("inflation_radius must be >= inscribed_radius")
        return self


class MapperConfig(_Section):
    """All mapping layers. Label tables are indexed by label id (``num_labels`` entries).

    The sections of registered layers (:func:`offroad.mapping.layer.register_layer`) are
    accepted besides the built-in ones, validated by their own model (defaults when
    absent) and read like them (``cfg.<section>``); any other key is an error naming it.
    """

    model_config = ConfigDict(extra="allow")  # registered layer sections only, see below

    num_labels: int = Field(NUM_LABELS, ge=1, le=256)
    drop_labels: tuple[bool, ...] = DEFAULT_DROP
    threads: int = Field(2, ge=1, le=2)
    """1: the layers update one after another; 2: the 3D voxel layer updates on a second
    thread while the 2D layers update (every kernel releases the GIL)."""
    occupancy: OccupancyConfig = OccupancyConfig()
    voxels: VoxelConfig = VoxelConfig()
    elevation: ElevationConfig = ElevationConfig()
    traversability: TraversabilityConfig = TraversabilityConfig()
    costmap: CostmapConfig = CostmapConfig()

    @model_validator(mode="wrap")
    @classmethod
    def _layer_sections(cls, data, handler):
        if not isinstance(data, dict):
            return handler(data)
        sections = layer_sections()
        known, errors = {}, []
        for key, value in data.items():
            if key in cls.model_fields:
                known[key] = value
            elif key in sections:
                try:
                    known[key] = sections[key].model_validate(value)
                except ValidationError as exc:
                    errors += _line_errors(exc, (key,))
            else:
                errors.append(InitErrorDetails(type="extra_forbidden", loc=(key,), input=value))
        for key, model in sections.items():
            if key not in cls.model_fields and key not in known:
                known[key] = model()
        try:
            out = handler(known)
        except ValidationError as exc:
            if not errors:
                raise
            errors = _line_errors(exc, ()) + errors
        if errors:
            raise ValidationError.from_exception_data(cls.__name__, errors)
        return out

    @model_validator(mode="after")
    def _check(self) -> MapperConfig:
        n = self.num_labels
        tables = {
            "drop_labels": self.drop_labels,
            "voxels.traversable": self.voxels.traversable,
            "elevation.surface_labels": self.elevation.surface_labels,
            "traversability.semantic_cost": self.traversability.semantic_cost,
            "traversability.semantic_lethal": self.traversability.semantic_lethal,
            "traversability.semantic_passable": self.traversability.semantic_passable,
        }
        for name, table in tables.items():
            if len(table) != n:
                raise ValueError(f"{name} must have num_labels={n} entries, got {len(table)}")
        if self.traversability.enabled and not self.elevation.enabled:
            raise ValueError("traversability.enabled requires elevation.enabled")
        if self.costmap.enabled and not self.traversability.enabled:
            raise ValueError("costmap.enabled requires traversability.enabled")
        return self


def _line_errors(exc: ValidationError, prefix: tuple) -> list[InitErrorDetails]:
    """The errors of ``exc``, their locations under ``prefix``."""
    out = []
    for e in exc.errors(include_url=False):
        d = InitErrorDetails(type=e["type"], loc=prefix + tuple(e["loc"]), input=e["input"])
        if "ctx" in e:
            d["ctx"] = e["ctx"]
        out.append(d)
    return out
