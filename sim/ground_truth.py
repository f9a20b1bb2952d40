"""Ground truth from the world's own geometry (never from scans).

* :meth:`GroundTruth.semantic_bev`: bird's-eye label raster at any resolution.
* :meth:`GroundTruth.elevation`: true elevation raster (terrain plus solid objects).
* :meth:`GroundTruth.orad_voxels`: robot-centric 3D semantic voxels in ORAD-3D's
  ``[N, 4]`` layout.

ORAD-3D axis mapping (robot FLU frame -> voxel index), defaults 0.5 m, 100 x 100 x 16:

| ORAD axis | index from FLU coordinates | range |
|---|---|---|
| x (lateral, to the right) | ``ix = floor((-y_flu - lateral_min) / res)`` | X ±25 m |
| y (forward) | ``iy = floor((x_flu - forward_min) / res)`` | Y 0..50 m |
| z (up) | ``iz = floor((z_flu - z_min) / res)`` | Z −3..+5 m |

The FLU frame here is the robot's yaw-only frame at the base position: x forward along
the heading, z along world up (roll and pitch are not applied), which keeps the voxel
columns vertical.
"""

from __future__ import annotations

import numpy as np

from offroad.mapping.grid import GridSpec
from offroad.sim.casters import ConvexParts
from offroad.sim.lidar import relabel_surface
from offroad.sim.objects import Part
from offroad.sim.semantics import SemanticClass
from offroad.sim.terrain import Terrain
from offroad.sim.world_caster import WorldCaster

DOWN = np.array([0.0, 0.0, -1.0], dtype=np.float32)


def orad_index(
    points_flu: np.ndarray, resolution: float, lateral_min: float, forward_min: float, z_min: float
) -> np.ndarray:
    """ORAD-3D voxel indices ``[..., 3]`` (int64) of FLU points (see the module table)."""
    p = np.asarray(points_flu, dtype=float)
    return np.floor(
        np.stack(
            [(-p[..., 1] - lateral_min), (p[..., 0] - forward_min), (p[..., 2] - z_min)], axis=-1
        )
        / resolution
    ).astype(np.int64)


class GroundTruth:
    """Privileged maps computed from the terrain and the object meshes.

    Args:
        terrain: The world's terrain.
        parts: Every object part (convex meshes with labels).
    """

    def __init__(self, terrain: Terrain, parts: list[Part]) -> None:
        self.terrain = terrain
        self.parts = parts
        self.convex_parts = ConvexParts([(p.vertices_world, p.faces) for p in parts])
        """Part ``k`` is ``parts[k]`` (the LiDAR uses it to cross porous parts)."""
        self.caster = WorldCaster(
            terrain, [(p.vertices_world, p.faces, p.label) for p in parts], self.convex_parts
        )
        """The fast caster of the whole scene (the LiDAR's)."""
        self.z_top = self.caster.z_top + 1.0

    # ------------------------------------------------------------------ rasters
    def _cast_down(self, xy: np.ndarray, skip: tuple[int, ...]):
        """Top surface under vertical rays from above: the terrain's exact height, or the
        first object surface above it (robust casts against the objects alone); surfaces
        with a label in ``skip`` are passed through."""
        n = len(xy)
        z_ground = np.asarray(self.terrain.height_at(xy[:, 0], xy[:, 1]), dtype=np.float64)
        z0 = self.z_top
        z = np.full(n, -np.inf)
        labels = np.zeros(n, np.uint8)
        objects = self.caster.objects
        if objects is not None:
            origins = np.column_stack([xy, np.full(n, z0)]).astype(np.float32)
            dirs = np.tile(DOWN, (n, 1))
            depth = (z0 - z_ground + 1.0).astype(np.float32)  # to just below the ground
            dist, labels, _ = objects.cast(origins, dirs, depth)
            total = dist.copy()
            for _ in range(16):
                again = np.isfinite(dist) & np.isin(labels, skip) & (z0 - total > z_ground)
                idx = np.flatnonzero(again)
                if len(idx) == 0:
                    break
                o2 = origins[idx].copy()
                o2[:, 2] = z0 - (total[idx] + 1e-3)
                d2, l2, _ = objects.cast(o2, dirs[idx], depth[idx])
                total[idx] = total[idx] + 1e-3 + d2
                dist[idx], labels[idx] = d2, l2
            z = z0 - total
        ground = ~(z > z_ground)
        z = np.where(ground, z_ground, z)
        labels = np.where(ground, np.uint8(SemanticClass.TERRAIN), labels).astype(np.uint8)
        labels = relabel_surface(labels, np.column_stack([xy, z]), self.terrain.label_at)
        return z, labels

    def _cell_centers(self, grid: GridSpec) -> np.ndarray:
        g = grid.to_2d()
        gx, gy = np.meshgrid(g.axis_centers(0), g.axis_centers(1), indexing="ij")
        return np.column_stack([gx.ravel(), gy.ravel()])

    def semantic_bev(self, grid: GridSpec, include_canopy: bool = False) -> np.ndarray:
        """Top-most label per cell, ``[nx, ny]`` uint8, sampled at cell centres.

        Canopies are passed through unless ``include_canopy`` (the robot drives beneath).
        """
        skip = () if include_canopy else (SemanticClass.TREE_CANOPY,)
        _, labels = self._cast_down(self._cell_centers(grid), skip)
        return labels.reshape(grid.shape[:2])

    def elevation(self, grid: GridSpec, solid_only: bool = True) -> np.ndarray:
        """Top surface height per cell, ``[nx, ny]`` float64 metres, at cell centres.

        With ``solid_only`` the surface is the terrain plus rocks and trunks; bushes and
        canopies (which the robot drives through or under) are ignored.
        """
        skip = (SemanticClass.BUSH, SemanticClass.TREE_CANOPY) if solid_only else ()
        z, _ = self._cast_down(self._cell_centers(grid), skip)
        return z.reshape(grid.shape[:2])

    # ------------------------------------------------------------------ ORAD voxels
    def orad_voxels(
        self,
        pose: tuple[float, float, float, float],
        *,
        resolution: float = 0.5,
        shape: tuple[int, int, int] = (100, 100, 16),
        lateral_min: float = -25.0,
        forward_min: float = 0.0,
        z_min: float = -3.0,
        supersample: int = 5,
        surface_step: float = 0.1,
    ) -> np.ndarray:
        """Robot-centric semantic voxel occupancy in ORAD-3D's layout.

        Terrain: every voxel the terrain surface passes through. The surface is sampled
        on a lattice of ``surface_step`` over each column, edges included, and every
        voxel between the lowest and the highest sample is crossed (the surface is
        continuous), so steep columns hold several voxels. Objects: every voxel holding a
        sub-sample inside a part. A pose snapped to multiples of ``resolution`` with yaw
        0 puts the voxels on the world lattice of :class:`offroad.mapping.VoxelGrid3D`.

        Args:
            pose: Robot ``(x, y, z, yaw)`` in the world: metres, radians.
            resolution, shape, lateral_min, forward_min, z_min: Voxel grid (see module).
            supersample: Sub-samples per voxel edge used for the object test.
            surface_step: Spacing of the terrain samples, metres.

        Returns:
            ``[N, 4]`` int64 rows ``(ix, iy, iz, label)``, sorted by flat index.
        """
        if resolution <= 0:
            raise ValueError(f"resolution must be > 0, got {resolution}")
        if not (np.isfinite(surface_step) and surface_step > 0):
            raise ValueError(f"surface_step must be finite and > 0, got {surface_step}")
        x0, y0, z0, yaw = (float(v) for v in pose)
        c, s = np.cos(yaw), np.sin(yaw)
        nx, ny, nz = shape
        grid = np.zeros(shape, dtype=np.uint8)
        # Voxel column centres in FLU, then world.
        ix = np.arange(nx)
        iy = np.arange(ny)
        lat = -(lateral_min + (ix + 0.5) * resolution)  # y_flu of ORAD x index
        fwd = forward_min + (iy + 0.5) * resolution
        fx, ly = np.meshgrid(fwd, lat, indexing="xy")  # [nx, ny] arrays indexed [ix, iy]
        gx = x0 + c * fx - s * ly
        gy = y0 + s * fx + c * ly
        # Terrain: every voxel the surface passes through, from samples over the column.
        m = int(np.ceil(resolution / surface_step)) + 1
        sub = np.linspace(-0.5 * resolution, 0.5 * resolution, m)
        su, sv = (a.ravel() for a in np.meshgrid(sub, sub, indexing="ij"))
        h_lo = np.full(gx.shape, np.inf)
        h_hi = np.full(gx.shape, -np.inf)
        for du, dv in zip(su, sv, strict=True):
            h = self.terrain.height_at(gx + c * du - s * dv, gy + s * du + c * dv)
            np.minimum(h_lo, h, out=h_lo)
            np.maximum(h_hi, h, out=h_hi)
        iz_lo = np.floor((h_lo - z0 - z_min) / resolution).astype(np.int64)
        iz_hi = np.floor((h_hi - z0 - z_min) / resolution).astype(np.int64)
        surf = self.terrain.label_at(gx, gy)
        levels = np.arange(nz)[None, None, :]
        crossed = (levels >= iz_lo[..., None]) & (levels <= iz_hi[..., None])
        grid[crossed] = np.broadcast_to(surf[..., None], crossed.shape)[crossed]
        # Objects: sub-samples inside the convex parts.
        k = supersample
        offs = (np.arange(k) + 0.5) / k
        for part in self.parts:
            v = part.vertices_world - [x0, y0, z0]
            flu = np.column_stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]])
            lo = orad_index(flu.min(axis=0), resolution, lateral_min, forward_min, z_min)
            hi = orad_index(flu.max(axis=0), resolution, lateral_min, forward_min, z_min)
            lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
            lo = np.maximum(lo, 0)
            hi = np.minimum(hi, np.array(shape) - 1)
            if np.any(hi < lo):
                continue
            rx = lo[0] + (np.arange(hi[0] - lo[0] + 1)[:, None] + offs).ravel()
            ry = lo[1] + (np.arange(hi[1] - lo[1] + 1)[:, None] + offs).ravel()
            rz = lo[2] + (np.arange(hi[2] - lo[2] + 1)[:, None] + offs).ravel()
            sx, sy, sz = np.meshgrid(rx, ry, rz, indexing="ij")
            pts_flu = np.column_stack(
                [
                    forward_min + sy.ravel() * resolution,
                    -(lateral_min + sx.ravel() * resolution),
                    z_min + sz.ravel() * resolution,
                ]
            )
            inside = _inside_convex(pts_flu, flu, part.faces)
            if not np.any(inside):
                continue
            idx = np.unique(
                orad_index(pts_flu[inside], resolution, lateral_min, forward_min, z_min), axis=0
            )
            grid[idx[:, 0], idx[:, 1], idx[:, 2]] = part.label
        occ = np.argwhere(grid > 0)
        return np.column_stack([occ, grid[occ[:, 0], occ[:, 1], occ[:, 2]]]).astype(np.int64)


def _inside_convex(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Bool mask of points inside the convex mesh (outward-wound faces)."""
    a, b, cc = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    normals = np.cross(b - a, cc - a)
    norm = np.linalg.norm(normals, axis=1)
    keep = norm > 1e-12
    normals = normals[keep] / norm[keep, None]
    offsets = np.einsum("ij,ij->i", normals, a[keep])
    return np.all(points @ normals.T - offsets <= 1e-9, axis=1)
