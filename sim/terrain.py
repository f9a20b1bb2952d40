"""Procedural off-road terrain: a seeded heightfield with hills, ramps, ditches, steps,
rough patches, mud and water, and flat pads at the start and the goal.

Heights are stored per *sample* (vertex) in the world ENU frame, indexed ``[ix, iy]``
(x-major, like every grid here). ``sample_grid`` is a :class:`offroad.mapping.grid.GridSpec`
whose cell centres are the samples. MuJoCo stores heightfields row-major with rows
along y, and normalised to [0, 1]; :meth:`Terrain.add_to_spec` handles both, and the
heights kept here are already quantised to exactly what MuJoCo collides with.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numba
import numpy as np
from scipy import ndimage

from offroad.mapping.grid import GridSpec
from offroad.sim.config import (
    DitchConfig,
    PatchConfig,
    RampConfig,
    RoughConfig,
    StepConfig,
    TerrainConfig,
)
from offroad.sim.semantics import SemanticClass

Disc = tuple[float, float, float]  # (x, y, radius), metres


@dataclass(frozen=True)
class SurfaceLabelMap:
    """Labels painted on the terrain surface (mud, water): the nearest raster sample.

    A callable ``f(x, y) -> labels``; its fields also let compiled kernels look labels up
    without a Python call.

    Attributes:
        origin: World ``(x0, y0)`` of sample ``(0, 0)``, metres.
        resolution: Sample spacing, metres.
        labels: ``[nx, ny]`` uint8 label per sample, indexed ``[ix, iy]``.
    """

    origin: tuple[float, float]
    resolution: float
    labels: np.ndarray

    def __call__(self, x, y) -> np.ndarray:
        """uint8 label(s) of the sample nearest to world ``(x, y)`` (clamped to the raster)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        shape = np.broadcast_shapes(x.shape, y.shape)
        xs = np.ascontiguousarray(np.broadcast_to(x, shape)).ravel()
        ys = np.ascontiguousarray(np.broadcast_to(y, shape)).ravel()
        out = _nearest_label(xs, ys, self.origin[0], self.origin[1], self.resolution, self.labels)
        return out.reshape(shape)


class Terrain:
    """A heightfield terrain with a per-sample surface label.

    Args:
        heights: ``[nx, ny]`` sample heights, metres, world z. Sample ``(i, j)`` lies at
            ``(x0 + i*res, y0 + j*res)``.
        resolution: Sample spacing, metres.
        origin: World ``(x0, y0)`` of sample ``(0, 0)``, metres.
        surface_labels: ``[nx, ny]`` uint8 label of the surface near each sample
            (TERRAIN, MUD or WATER).
    """

    def __init__(
        self,
        heights: np.ndarray,
        resolution: float,
        origin: tuple[float, float],
        surface_labels: np.ndarray | None = None,
    ) -> None:
        heights = np.asarray(heights, dtype=float)
        if heights.ndim != 2 or min(heights.shape) < 2:
            raise ValueError(
                f"heights must be a [nx, ny] array with nx, ny >= 2, got {heights.shape}"
            )
        if not np.all(np.isfinite(heights)):
            raise ValueError("heights must be finite")
        if resolution <= 0:
            raise ValueError(f"resolution must be > 0, got {resolution}")
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        # Quantise exactly as MuJoCo stores the field: zmin + float32(normalised) * range.
        self.z_min = float(heights.min())
        self.z_range = max(float(heights.max()) - self.z_min, 1e-3)
        self.normalized = ((heights - self.z_min) / self.z_range).astype(np.float32)
        self.heights = self.z_min + self.normalized.astype(float) * self.z_range
        if surface_labels is None:
            surface_labels = np.full(heights.shape, SemanticClass.TERRAIN, np.uint8)
        if surface_labels.shape != heights.shape:
            raise ValueError(
                f"surface_labels shape {surface_labels.shape} != heights shape {heights.shape}"
            )
        self.surface_labels = np.asarray(surface_labels, dtype=np.uint8)
        self.hfield = None
        self.geom = None

    # ------------------------------------------------------------------ geometry
    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape  # type: ignore[return-value]

    @property
    def sample_grid(self) -> GridSpec:
        """GridSpec whose cell centres are the height samples."""
        r = self.resolution
        return GridSpec((self.origin[0] - r / 2, self.origin[1] - r / 2), r, self.shape)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the heightfield, metres."""
        nx, ny = self.shape
        r = self.resolution
        return (
            self.origin[0],
            self.origin[1],
            self.origin[0] + (nx - 1) * r,
            self.origin[1] + (ny - 1) * r,
        )

    @property
    def size(self) -> float:
        """Edge length along x, metres."""
        return (self.shape[0] - 1) * self.resolution

    def _cell_coords(self, x: np.ndarray, y: np.ndarray):
        nx, ny = self.shape
        u = (np.asarray(x, dtype=float) - self.origin[0]) / self.resolution
        v = (np.asarray(y, dtype=float) - self.origin[1]) / self.resolution
        bad = ~(np.isfinite(u) & np.isfinite(v))
        if np.any(bad):
            raise _not_finite("normal_at", x, y, np.flatnonzero(np.ravel(bad))[0])
        u = np.clip(u, 0.0, nx - 1.0)
        v = np.clip(v, 0.0, ny - 1.0)
        i = np.minimum(np.floor(u).astype(np.int64), nx - 2)
        j = np.minimum(np.floor(v).astype(np.int64), ny - 2)
        return i, j, u - i, v - j

    def height_at(self, x, y) -> np.ndarray:
        """Surface height (metres) at world ``(x, y)``, exactly as MuJoCo triangulates it.

        Each cell is split along the diagonal from sample ``(i, j)`` to ``(i+1, j+1)``;
        points outside the field are clamped to its edge.
        """
        xb, yb = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        xf, yf = np.ascontiguousarray(xb).ravel(), np.ascontiguousarray(yb).ravel()
        out, bad = _heights_at(
            xf,
            yf,
            float(self.origin[0]),
            float(self.origin[1]),
            float(self.resolution),
            self.heights,
        )
        if bad >= 0:
            raise _not_finite("height_at", xf, yf, bad)
        return out.reshape(xb.shape) if xb.ndim else float(out[0])

    def normal_at(self, x, y) -> np.ndarray:
        """Unit surface normal(s) ``[..., 3]`` at world ``(x, y)`` (of the MuJoCo triangle)."""
        i, j, fu, fv = self._cell_coords(x, y)
        h = self.heights
        r = self.resolution
        lower = fu >= fv
        dzdx = np.where(lower, h[i + 1, j] - h[i, j], h[i + 1, j + 1] - h[i, j + 1]) / r
        dzdy = np.where(lower, h[i + 1, j + 1] - h[i + 1, j], h[i, j + 1] - h[i, j]) / r
        n = np.stack([-dzdx, -dzdy, np.ones_like(dzdx)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    @property
    def label_map(self) -> SurfaceLabelMap:
        """The surface labels as a callable raster (see :class:`SurfaceLabelMap`)."""
        return SurfaceLabelMap(self.origin, self.resolution, self.surface_labels)

    def label_at(self, x, y) -> np.ndarray:
        """Surface label (uint8) of the nearest sample to world ``(x, y)`` (clamped to the
        field)."""
        return self.label_map(x, y)

    def triangles(self) -> tuple[np.ndarray, np.ndarray]:
        """Triangle mesh of the surface with MuJoCo's split: ``(vertices [V,3], faces [F,3])``."""
        nx, ny = self.shape
        xs = self.origin[0] + np.arange(nx) * self.resolution
        ys = self.origin[1] + np.arange(ny) * self.resolution
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        vertices = np.stack([gx, gy, self.heights], axis=-1).reshape(-1, 3)
        base = (np.arange(nx - 1)[:, None] * ny + np.arange(ny - 1)[None, :]).ravel()
        # Vertex (i, j) is i*ny + j. Lower triangle: (i,j),(i+1,j),(i+1,j+1);
        # upper triangle: (i,j),(i+1,j+1),(i,j+1).
        lower = np.stack([base, base + ny, base + ny + 1], axis=1)
        upper = np.stack([base, base + ny + 1, base + 1], axis=1)
        faces = np.concatenate([lower, upper], axis=0)
        return vertices, faces

    # ------------------------------------------------------------------ MuJoCo
    def add_to_spec(self, spec: mujoco.MjSpec, name: str = "terrain", group: int = 0):
        """Add the heightfield asset and its geom to ``spec``; keeps handles on ``self``."""
        nx, ny = self.shape
        half_x = (nx - 1) * self.resolution / 2
        half_y = (ny - 1) * self.resolution / 2
        hfield = spec.add_hfield()
        hfield.name = name
        hfield.nrow = ny  # rows run along y
        hfield.ncol = nx
        hfield.size = [half_x, half_y, self.z_range, 1.0]
        hfield.userdata = self.normalized.T.ravel().tolist()
        geom = spec.worldbody.add_geom()
        geom.name = name
        geom.type = mujoco.mjtGeom.mjGEOM_HFIELD
        geom.hfieldname = name
        geom.pos = [self.origin[0] + half_x, self.origin[1] + half_y, self.z_min]
        geom.group = group
        geom.friction = [0.7, 0.01, 0.001]
        geom.rgba = [0.55, 0.45, 0.32, 1.0]
        geom.material = ""
        self.hfield, self.geom = hfield, geom
        return geom

    # ------------------------------------------------------------------ generation
    @classmethod
    def from_config(
        cls,
        config: TerrainConfig,
        rng: np.random.Generator,
        keep_clear: Sequence[tuple[float, float]] = (),
    ) -> Terrain:
        """Generate a terrain from ``config``; random features avoid the pads in ``keep_clear``.

        Args:
            config: Validated terrain section.
            rng: Seeded generator; the only source of randomness.
            keep_clear: ``(x, y)`` pad centres (start, goal) kept flat and feature-free.
        """
        n = round(config.size / config.resolution) + 1
        r = config.resolution
        origin = (-config.size / 2, -config.size / 2)
        xs = origin[0] + np.arange(n) * r
        gx, gy = np.meshgrid(xs, xs, indexing="ij")
        heights = _fractal_hills(gx, gy, config.hills, rng)
        labels = np.full((n, n), SemanticClass.TERRAIN, np.uint8)
        pads = [(float(x), float(y), config.pad_radius) for x, y in keep_clear]
        placer = _FeaturePlacer(config.size, pads, rng)

        for hill in config.hill_list:
            d2 = (gx - hill.center[0]) ** 2 + (gy - hill.center[1]) ** 2
            heights = heights + hill.height * np.exp(-0.5 * d2 / hill.sigma**2)

        ramps = list(config.ramps)
        for _ in range(config.random_ramps):
            c = placer.place(12.0)
            if c is not None:
                ramps.append(_random_ramp(c, rng))
        for ramp in ramps:
            heights = _apply_ramp(heights, gx, gy, ramp)

        ditches = list(config.ditches)
        for _ in range(config.random_ditches):
            c = placer.place(10.0)
            if c is not None:
                ang = rng.uniform(0, math.pi)
                half = rng.uniform(6.0, 10.0)
                d = np.array([math.cos(ang), math.sin(ang)]) * half
                ditches.append(
                    _ditch_cfg(c - d, c + d, rng.uniform(1.5, 3.0), rng.uniform(0.3, 0.8))
                )
        for ditch in ditches:
            heights = _apply_ditch(heights, gx, gy, ditch)

        steps = list(config.steps)
        for _ in range(config.random_steps):
            c = placer.place(4.0)
            if c is not None:
                steps.append(_step_cfg(c, rng))
        for step in steps:
            heights = _apply_step(heights, gx, gy, step)

        rough = list(config.rough)
        for _ in range(config.random_rough):
            c = placer.place(5.0)
            if c is not None:
                rough.append(_rough_cfg(c, rng))
        for patch in rough:
            mask = (gx - patch.center[0]) ** 2 + (gy - patch.center[1]) ** 2 < patch.radius**2
            heights = heights + mask * rng.normal(0.0, patch.sigma, heights.shape)

        surface = list(config.patches)
        for kind, count in (("mud", config.random_mud), ("water", config.random_water)):
            for _ in range(count):
                c = placer.place(4.0)
                if c is not None:
                    surface.append(_patch_cfg(kind, c, rng))
        for patch in surface:
            d2 = (gx - patch.center[0]) ** 2 + (gy - patch.center[1]) ** 2
            inside = d2 < patch.radius**2
            labels[inside] = SemanticClass.MUD if patch.kind == "mud" else SemanticClass.WATER
            if patch.depth > 0:
                w = np.clip(1.0 - np.sqrt(d2) / patch.radius, 0.0, 1.0)
                heights = heights - patch.depth * np.minimum(1.0, 3.0 * w)

        for x, y, radius in pads:
            heights = _apply_pad(heights, gx, gy, x, y, radius, r)
            labels[(gx - x) ** 2 + (gy - y) ** 2 < radius**2] = SemanticClass.TERRAIN
        return cls(heights, r, origin, labels)


@numba.njit(cache=True, nogil=True)
def nearest_label_at(x, y, x0, y0, res, labels):
    """Label of the heightfield sample nearest to world ``(x, y)`` (metres; samples from
    origin ``(x0, y0)`` every ``res`` metres, ``labels`` ``[nx, ny]``), clamped to the grid."""
    nx, ny = labels.shape
    fi = min(max(np.rint((x - x0) / res), 0.0), nx - 1.0)
    fj = min(max(np.rint((y - y0) / res), 0.0), ny - 1.0)
    return labels[int(fi), int(fj)]


@numba.njit(cache=True, nogil=True)
def _nearest_label(x, y, x0, y0, res, labels):
    """:func:`nearest_label_at` of each world point ``(x[k], y[k])``."""
    out = np.empty(x.shape[0], dtype=np.uint8)
    for k in range(x.shape[0]):
        out[k] = nearest_label_at(x[k], y[k], x0, y0, res, labels)
    return out


@numba.njit(cache=True, nogil=True)
def surface_gradient_at(x, y, x0, y0, res, heights):
    """``(dz/dx, dz/dy)`` of the heightfield triangle under world ``(x, y)`` (see
    :func:`surface_height_at`): :meth:`Terrain.normal_at` is ``(-dz/dx, -dz/dy, 1)``
    normalised."""
    nx, ny = heights.shape
    u = min(max((x - x0) / res, 0.0), nx - 1.0)
    v = min(max((y - y0) / res, 0.0), ny - 1.0)
    i = min(int(u), nx - 2)
    j = min(int(v), ny - 2)
    if u - i >= v - j:  # triangle (0,0)-(1,0)-(1,1)
        return (heights[i + 1, j] - heights[i, j]) / res, (
            heights[i + 1, j + 1] - heights[i + 1, j]
        ) / res
    return (heights[i + 1, j + 1] - heights[i, j + 1]) / res, (
        heights[i, j + 1] - heights[i, j]
    ) / res


@numba.njit(cache=True, nogil=True)
def surface_height_at(x, y, x0, y0, res, heights):
    """Height (metres) of the heightfield ``heights`` ``[nx, ny]`` (samples from origin
    ``(x0, y0)`` every ``res`` metres) at world ``(x, y)``: :meth:`Terrain.height_at` for
    one finite point in compiled code, the same float operations in the same order."""
    nx, ny = heights.shape
    u = min(max((x - x0) / res, 0.0), nx - 1.0)
    v = min(max((y - y0) / res, 0.0), ny - 1.0)
    i = min(int(u), nx - 2)  # u, v >= 0: truncation is the floor
    j = min(int(v), ny - 2)
    fu = u - i
    fv = v - j
    h00 = heights[i, j]
    if fu >= fv:  # triangle (0,0)-(1,0)-(1,1)
        return (
            h00 + fu * (heights[i + 1, j] - h00) + fv * (heights[i + 1, j + 1] - heights[i + 1, j])
        )
    return h00 + fv * (heights[i, j + 1] - h00) + fu * (heights[i + 1, j + 1] - heights[i, j + 1])


def _not_finite(name: str, x, y, k: int) -> ValueError:
    """The one-line error of ``name`` for the ``k``-th point (flat, after broadcasting)
    of world ``x``, ``y``, which is not finite in grid coordinates."""
    xs, ys = (a.ravel() for a in np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float)))
    return ValueError(f"{name}: x and y must be finite, got ({xs[k]}, {ys[k]})")


@numba.njit(cache=True, nogil=True)
def _heights_at(x, y, x0, y0, res, heights):
    """:func:`surface_height_at` of each world point ``(x[k], y[k])``: ``([N] float64
    heights, index of the first point off the finite grid coordinates or -1)``."""
    out = np.empty(x.shape[0])
    for k in range(x.shape[0]):
        if not (np.isfinite((x[k] - x0) / res) and np.isfinite((y[k] - y0) / res)):
            return out, k
        out[k] = surface_height_at(x[k], y[k], x0, y0, res, heights)
    return out, -1


# ---------------------------------------------------------------------- features
def _fractal_hills(gx, gy, cfg, rng) -> np.ndarray:
    heights = np.zeros_like(gx)
    if cfg.amplitude == 0.0:
        return heights
    x0, y0 = gx[0, 0], gy[0, 0]
    size = max(gx[-1, 0] - x0, gy[0, -1] - y0)
    for k in range(cfg.octaves):
        wl = cfg.wavelength / 2**k
        amp = cfg.amplitude * cfg.persistence**k
        m = int(math.ceil(size / wl)) + 4
        lattice = rng.uniform(-1.0, 1.0, (m, m))
        u = (gx - x0) / wl + 1.0
        v = (gy - y0) / wl + 1.0
        heights += amp * ndimage.map_coordinates(lattice, [u, v], order=3, mode="nearest")
    return heights


class _FeaturePlacer:
    """Rejection-samples feature centres away from the pads and the map edge."""

    def __init__(self, size: float, pads: list[Disc], rng: np.random.Generator) -> None:
        self.half = size / 2
        self.pads = pads
        self.rng = rng

    def place(self, extent: float, tries: int = 50) -> np.ndarray | None:
        lim = self.half - extent - 2.0
        if lim <= 0:
            return None
        for _ in range(tries):
            c = self.rng.uniform(-lim, lim, 2)
            if all(math.hypot(c[0] - x, c[1] - y) > r + extent + 2.0 for x, y, r in self.pads):
                return c
        return None


def _random_ramp(c, rng):
    return RampConfig(
        center=(float(c[0]), float(c[1])),
        yaw=float(rng.uniform(-math.pi, math.pi)),
        length=float(rng.uniform(5.0, 9.0)),
        width=float(rng.uniform(4.0, 7.0)),
        grade_deg=float(rng.uniform(8.0, 20.0)),
        top_length=float(rng.uniform(2.0, 5.0)),
    )


def _ditch_cfg(a, b, width, depth):
    return DitchConfig(
        start=(float(a[0]), float(a[1])),
        end=(float(b[0]), float(b[1])),
        width=float(width),
        depth=float(depth),
    )


def _step_cfg(c, rng):
    return StepConfig(
        center=(float(c[0]), float(c[1])),
        yaw=float(rng.uniform(0, math.pi)),
        length=float(rng.uniform(2.0, 5.0)),
        width=float(rng.uniform(2.0, 5.0)),
        height=float(rng.uniform(0.1, 0.35)),
    )


def _rough_cfg(c, rng):
    return RoughConfig(
        center=(float(c[0]), float(c[1])),
        radius=float(rng.uniform(3.0, 6.0)),
        sigma=float(rng.uniform(0.02, 0.06)),
    )


def _patch_cfg(kind, c, rng):
    return PatchConfig(
        kind=kind,
        center=(float(c[0]), float(c[1])),
        radius=float(rng.uniform(2.0, 4.0)),
        depth=float(rng.uniform(0.05, 0.15)) if kind == "water" else 0.0,
    )


def _local_frame(gx, gy, center, yaw):
    dx, dy = gx - center[0], gy - center[1]
    c, s = math.cos(yaw), math.sin(yaw)
    return c * dx + s * dy, -s * dx + c * dy  # along, lateral


def _apply_ramp(heights, gx, gy, ramp) -> np.ndarray:
    """Planar ramp: up at the grade, a plateau, down at the grade; its sides blend into the
    terrain over ``side_blend`` metres (vertical side edges at 0)."""
    along, lat = _local_frame(gx, gy, ramp.center, ramp.yaw)
    tan = math.tan(math.radians(ramp.grade_deg))
    rise = ramp.length * tan
    total = 2 * ramp.length + ramp.top_length
    s = along + total / 2  # 0 at the foot of the ascent
    profile = np.clip(np.minimum(s, total - s) * tan, 0.0, rise)
    blend = 2.0
    if ramp.side_blend > 0.0:
        side = np.clip((ramp.width / 2 + ramp.side_blend - np.abs(lat)) / ramp.side_blend, 0, 1)
    else:
        side = (np.abs(lat) <= ramp.width / 2).astype(float)
    foot = np.clip(np.minimum(s, total - s) / blend + 1.0, 0.0, 1.0)
    weight = side * foot
    inside = weight > 0
    if not np.any(inside):
        return heights
    core = (np.abs(lat) <= ramp.width / 2) & (s >= 0) & (s <= total)
    base = float(np.mean(heights[core])) if np.any(core) else float(np.mean(heights[inside]))
    flat_full = np.where(np.abs(lat) <= ramp.width / 2, 1.0, side)
    return heights * (1 - weight) + weight * (base + profile * flat_full)


def _apply_ditch(heights, gx, gy, ditch) -> np.ndarray:
    a = np.asarray(ditch.start, float)
    b = np.asarray(ditch.end, float)
    ab = b - a
    length2 = max(float(ab @ ab), 1e-9)
    t = np.clip(((gx - a[0]) * ab[0] + (gy - a[1]) * ab[1]) / length2, 0.0, 1.0)
    d = np.hypot(gx - (a[0] + t * ab[0]), gy - (a[1] + t * ab[1]))
    half = ditch.width / 2
    profile = np.where(d < half, 0.5 * (1 + np.cos(np.pi * d / half)), 0.0)
    length = math.sqrt(length2)
    for position, width in ditch.crossings:
        along = np.abs(t - position) * length  # distance along the ditch, metres
        profile = profile * np.clip((along - width / 2) / 1.0, 0.0, 1.0)
    return heights - ditch.depth * profile


def _apply_step(heights, gx, gy, step) -> np.ndarray:
    along, lat = _local_frame(gx, gy, step.center, step.yaw)
    inside = (np.abs(along) <= step.length / 2) & (np.abs(lat) <= step.width / 2)
    if not np.any(inside):
        return heights
    # A ledge: flat top at (mean surface + height), vertical edges.
    top = float(np.mean(heights[inside])) + step.height
    return np.where(inside, top, heights)


def _apply_pad(heights, gx, gy, x, y, radius, res) -> np.ndarray:
    d = np.hypot(gx - x, gy - y)
    inside = d < radius
    if not np.any(inside):
        return heights
    level = float(np.mean(heights[inside]))
    blend = 3.0
    w = np.clip((radius + blend - d) / blend, 0.0, 1.0)
    w = w * w * (3 - 2 * w)  # smoothstep
    return heights * (1 - w) + level * w
