"""Grid geometry shared by every map, costmap and raster in the project.

Index order
-----------
Array axis ``k`` follows world axis ``k``: a 2D grid is indexed ``[ix, iy]`` and a
3D grid ``[ix, iy, iz]``. Cell ``(ix, iy)`` covers the half-open world box
``[ox + ix*res, ox + (ix+1)*res) x [oy + iy*res, oy + (iy+1)*res)``, where
``origin = (ox, oy[, oz])`` is the world position of the *minimum corner* of cell 0.
World coordinates are metres in the ENU world frame (REP 103) unless a grid is
explicitly robot-centric.

Image exports (PNG, PGM) transpose and flip this layout; see ``offroad.mapping.costmap``.

Bounds
------
Every world->index and index->world function is pure (inputs are never modified) and
checks bounds explicitly. A negative index is *out of bounds*, never wrapped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GridSpec:
    """Axis-aligned regular grid geometry.

    Attributes:
        origin: World coordinates of the minimum corner of cell 0, metres, one per axis.
        resolution: Cell edge length, metres per cell (> 0, same on every axis).
        shape: Number of cells per axis, ``(nx, ny)`` or ``(nx, ny, nz)``.
    """

    origin: tuple[float, ...]
    resolution: float
    shape: tuple[int, ...]

    def __post_init__(self) -> None:
        origin = tuple(float(v) for v in np.asarray(self.origin, dtype=float).ravel())
        shape = tuple(int(v) for v in np.asarray(self.shape).ravel())
        if len(shape) not in (2, 3):
            raise ValueError(f"GridSpec.shape must have 2 or 3 axes, got {self.shape!r}")
        if len(origin) != len(shape):
            raise ValueError(
                f"GridSpec.origin has {len(origin)} axes but shape has {len(shape)}: "
                f"origin={self.origin!r}, shape={self.shape!r}"
            )
        if not all(math.isfinite(v) for v in origin):
            raise ValueError(f"GridSpec.origin must be finite, got {self.origin!r}")
        if any(n <= 0 for n in shape) or any(
            float(a) != int(a) for a in np.asarray(self.shape).ravel()
        ):
            raise ValueError(f"GridSpec.shape must be positive integers, got {self.shape!r}")
        res = float(self.resolution)
        if not math.isfinite(res) or res <= 0.0:
            raise ValueError(f"GridSpec.resolution must be > 0 and finite, got {self.resolution!r}")
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "resolution", res)

    # ------------------------------------------------------------------ factories
    @classmethod
    def from_extent(
        cls, lower: tuple[float, ...], upper: tuple[float, ...], resolution: float
    ) -> GridSpec:
        """Grid covering the box ``[lower, upper)`` (metres), rounded up to whole cells."""
        lower_a = np.asarray(lower, dtype=float)
        upper_a = np.asarray(upper, dtype=float)
        if np.any(upper_a <= lower_a):
            raise ValueError(f"GridSpec extent upper {upper!r} must exceed lower {lower!r}")
        shape = np.ceil((upper_a - lower_a) / float(resolution) - 1e-9).astype(int)
        return cls(tuple(lower_a), resolution, tuple(shape))

    @classmethod
    def centered(
        cls, center: tuple[float, ...], resolution: float, shape: tuple[int, ...]
    ) -> GridSpec:
        """Grid of ``shape`` cells whose geometric centre is ``center`` (metres)."""
        center_a = np.asarray(center, dtype=float)
        shape_a = np.asarray(shape, dtype=float)
        return cls(tuple(center_a - 0.5 * shape_a * float(resolution)), resolution, tuple(shape))

    # ------------------------------------------------------------------ properties
    @property
    def ndim(self) -> int:
        """Number of axes (2 or 3)."""
        return len(self.shape)

    @property
    def size(self) -> int:
        """Total number of cells."""
        return int(np.prod(self.shape))

    @property
    def lower(self) -> np.ndarray:
        """Minimum corner of the grid, metres."""
        return np.asarray(self.origin, dtype=float)

    @property
    def upper(self) -> np.ndarray:
        """Maximum corner of the grid, metres (exclusive)."""
        return self.lower + np.asarray(self.shape, dtype=float) * self.resolution

    @property
    def extent(self) -> np.ndarray:
        """Edge lengths per axis, metres."""
        return np.asarray(self.shape, dtype=float) * self.resolution

    def axis_centers(self, axis: int) -> np.ndarray:
        """World coordinates (metres) of the cell centres along ``axis``."""
        return self.origin[axis] + (np.arange(self.shape[axis]) + 0.5) * self.resolution

    def to_2d(self) -> GridSpec:
        """The x-y footprint of a 3D grid (a 2D grid is returned unchanged)."""
        return GridSpec(self.origin[:2], self.resolution, self.shape[:2])

    def with_origin(self, origin: tuple[float, ...]) -> GridSpec:
        """Same resolution and shape, new origin."""
        return GridSpec(tuple(origin), self.resolution, self.shape)

    # ------------------------------------------------------------------ world <-> index
    def _as_points(self, points: np.ndarray, name: str) -> np.ndarray:
        pts = np.asarray(points, dtype=float)
        if pts.ndim == 0 or pts.shape[-1] < self.ndim:
            raise ValueError(
                f"{name} must have a last axis of length >= {self.ndim}, got shape {pts.shape}"
            )
        return pts[..., : self.ndim]

    def world_to_index(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices of world points, with an explicit in-bounds mask.

        Args:
            points_world: ``[..., D]`` world coordinates in metres (extra trailing
                coordinates, e.g. z for a 2D grid, are ignored). Not modified.

        Returns:
            ``(index, in_bounds)``: ``index`` is ``[..., ndim]`` int64 (meaningful only
            where ``in_bounds``); ``in_bounds`` is ``[...]`` bool. Non-finite points are
            out of bounds. Nothing ever wraps.
        """
        pts = self._as_points(points_world, "points_world")
        with np.errstate(invalid="ignore"):
            scaled = (pts - self.lower) / self.resolution
            finite = np.all(np.isfinite(scaled), axis=-1)
            safe = np.where(np.isfinite(scaled), scaled, -1.0)
            idx = np.floor(safe).astype(np.int64)
        in_bounds = finite & np.all((idx >= 0) & (idx < np.asarray(self.shape)), axis=-1)
        return idx, in_bounds

    def world_to_index_strict(self, points_world: np.ndarray, name: str = "point") -> np.ndarray:
        """Cell indices of world points; raises ``IndexError`` if any is outside the grid."""
        idx, ok = self.world_to_index(points_world)
        if not np.all(ok):
            pts = np.asarray(points_world, dtype=float)
            bad = pts.reshape(-1, pts.shape[-1])[~np.asarray(ok).reshape(-1)][0]
            raise IndexError(
                f"{name} {bad.tolist()} is outside the grid "
                f"[{self.lower.tolist()}, {self.upper.tolist()})"
            )
        return idx

    def contains_index(self, index: np.ndarray) -> np.ndarray:
        """Bool mask: which integer indices ``[..., ndim]`` lie inside the grid."""
        idx = np.asarray(index)
        if idx.shape[-1] != self.ndim:
            raise ValueError(f"index must have a last axis of length {self.ndim}, got {idx.shape}")
        return np.all((idx >= 0) & (idx < np.asarray(self.shape)), axis=-1)

    def contains(self, points_world: np.ndarray) -> np.ndarray:
        """Bool mask: which world points (metres) fall inside the grid."""
        return self.world_to_index(points_world)[1]

    def point_index(self, point_world) -> tuple[int, ...] | None:
        """:meth:`world_to_index` for one point (metres; extra trailing coordinates
        ignored), without array overhead: its cell, or None outside the grid."""
        index = []
        for a in range(self.ndim):
            u = (float(point_world[a]) - self.origin[a]) / self.resolution
            if not math.isfinite(u):
                return None
            i = math.floor(u)
            if not 0 <= i < self.shape[a]:
                return None
            index.append(i)
        return tuple(index)

    def contains_point(self, point_world) -> bool:
        """:meth:`contains` for one point (see :meth:`point_index`): for per-step checks."""
        return self.point_index(point_world) is not None

    def index_to_world(self, index: np.ndarray) -> np.ndarray:
        """World coordinates (metres) of cell centres.

        Raises:
            IndexError: if any index is outside ``[0, shape)`` (negative ones included).
        """
        idx = np.asarray(index)
        if not np.issubdtype(idx.dtype, np.integer):
            if not np.all(np.equal(np.mod(idx, 1), 0)):
                raise ValueError(f"index must be integral, got {idx!r}")
            idx = idx.astype(np.int64)
        ok = self.contains_index(idx)
        if not np.all(ok):
            bad = idx.reshape(-1, self.ndim)[~np.asarray(ok).reshape(-1)][0]
            raise IndexError(f"index {bad.tolist()} is outside grid shape {self.shape}")
        return self.lower + (idx + 0.5) * self.resolution

    def ravel(self, index: np.ndarray) -> np.ndarray:
        """Flat (C-order) indices of in-bounds cell indices; raises ``IndexError`` otherwise."""
        idx = np.asarray(index, dtype=np.int64)
        ok = self.contains_index(idx)
        if not np.all(ok):
            bad = idx.reshape(-1, self.ndim)[~np.asarray(ok).reshape(-1)][0]
            raise IndexError(f"index {bad.tolist()} is outside grid shape {self.shape}")
        return np.ravel_multi_index(tuple(np.moveaxis(idx, -1, 0)), self.shape)

    def to_dict(self) -> dict:
        """Plain-type description, for metadata files."""
        return {
            "origin": list(self.origin),
            "resolution": self.resolution,
            "shape": list(self.shape),
        }

    @classmethod
    def from_dict(cls, data: dict) -> GridSpec:
        """Inverse of :meth:`to_dict`; raises ``ValueError`` naming a missing key."""
        try:
            return cls(tuple(data["origin"]), float(data["resolution"]), tuple(data["shape"]))
        except KeyError as exc:
            raise ValueError(f"GridSpec metadata is missing key {exc.args[0]!r}") from exc
