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

from typing import NamedTuple

import numba
import numpy as np

from offroad.mapping.grid import GridSpec
from offroad.sim.casters import ConvexParts, stack_meshes
from offroad.sim.lidar import relabel_surface
from offroad.sim.objects import Part
from offroad.sim.semantics import SemanticClass
from offroad.sim.terrain import Terrain, nearest_label_at, surface_height_at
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
        # every part packed for one compiled call, world frame: vertices, face planes
        # (part k owns rows start[k]:start[k + 1]), and a bounding sphere to skip far parts
        self._packed = _pack(parts)
        self._centres = np.array([p.vertices_world.mean(axis=0) for p in parts]).reshape(-1, 3)
        self._radii = np.array(
            [
                np.linalg.norm(p.vertices_world - m, axis=1).max()
                for p, m in zip(parts, self._centres, strict=True)
            ]
        )
        """Part ``k`` is ``parts[k]`` (the LiDAR uses it to cross porous parts)."""
        self.caster = WorldCaster(
            terrain, [(p.vertices_world, p.faces, p.label) for p in parts], self.convex_parts
        )
        """The fast caster of the whole scene (the LiDAR's)."""
        self.z_top = self.caster.z_top + 1.0

    # ------------------------------------------------------------------ rasters
    def _cast_down(self, xy: np.ndarray, *skips: tuple[int, ...]):
        """Top surface under vertical rays from above: the terrain's exact height, or the
        first object surface above it (robust casts against the objects alone); surfaces
        with a label in a skip set are passed through.

        Each skip set holds the one before it; the rays go on from where the last set
        stopped them, so that each result is a cast with its own set alone. Returns
        ``[(z [N] float64, labels [N] uint8), ...]``, one per set.
        """
        n = len(xy)
        z_ground = np.asarray(self.terrain.height_at(xy[:, 0], xy[:, 1]), dtype=np.float64)
        z0 = self.z_top
        objects = self.caster.objects
        if objects is not None:
            origins = np.column_stack([xy, np.full(n, z0)]).astype(np.float32)
            dirs = np.tile(DOWN, (n, 1))
            depth = (z0 - z_ground + 1.0).astype(np.float32)  # to just below the ground
            dist, labels, _ = objects.cast(origins, dirs, depth)
            total = dist.copy()
            passes = np.zeros(n, np.int64)  # each ray is cast again at most 16 times
        out = []
        for skip in skips:
            if objects is None:
                z, labels = np.full(n, -np.inf), np.zeros(n, np.uint8)
            else:
                while True:
                    again = np.isfinite(dist) & np.isin(labels, skip) & (z0 - total > z_ground)
                    idx = np.flatnonzero(again & (passes < 16))
                    if len(idx) == 0:
                        break
                    passes[idx] += 1
                    o2 = origins[idx].copy()
                    o2[:, 2] = z0 - (total[idx] + 1e-3)
                    d2, l2, _ = objects.cast(o2, dirs[idx], depth[idx])
                    total[idx] = total[idx] + 1e-3 + d2
                    dist[idx], labels[idx] = d2, l2
                z = z0 - total
            ground = ~(z > z_ground)
            top = np.where(ground, np.uint8(SemanticClass.TERRAIN), labels).astype(np.uint8)
            out.append((np.where(ground, z_ground, z), top))
        return out

    def surface_rasters(self, grid: GridSpec) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`semantic_bev` and :meth:`elevation` of ``grid`` (their defaults) at
        once, casting each cell's ray once: ``(labels [nx, ny] uint8, elevation [nx, ny]
        float64)``."""
        xy = self._cell_centers(grid)
        (z_top, labels), (z_solid, _) = self._cast_down(
            xy, (SemanticClass.TREE_CANOPY,), (SemanticClass.BUSH, SemanticClass.TREE_CANOPY)
        )
        labels = self._relabel(labels, xy, z_top)
        return labels.reshape(grid.shape[:2]), z_solid.reshape(grid.shape[:2])

    def _relabel(self, labels: np.ndarray, xy: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Terrain labels of the top surfaces relabelled by the ground's patches."""
        return relabel_surface(labels, np.column_stack([xy, z]), self.terrain.label_at)

    def _cell_centers(self, grid: GridSpec) -> np.ndarray:
        g = grid.to_2d()
        gx, gy = np.meshgrid(g.axis_centers(0), g.axis_centers(1), indexing="ij")
        return np.column_stack([gx.ravel(), gy.ravel()])

    def semantic_bev(self, grid: GridSpec, include_canopy: bool = False) -> np.ndarray:
        """Top-most label per cell, ``[nx, ny]`` uint8, sampled at cell centres.

        Canopies are passed through unless ``include_canopy`` (the robot drives beneath).
        """
        skip = () if include_canopy else (SemanticClass.TREE_CANOPY,)
        xy = self._cell_centers(grid)
        ((z, labels),) = self._cast_down(xy, skip)
        return self._relabel(labels, xy, z).reshape(grid.shape[:2])

    def elevation(self, grid: GridSpec, solid_only: bool = True) -> np.ndarray:
        """Top surface height per cell, ``[nx, ny]`` float64 metres, at cell centres.

        With ``solid_only`` the surface is the terrain plus rocks and trunks; bushes and
        canopies (which the robot drives through or under) are ignored.
        """
        skip = (SemanticClass.BUSH, SemanticClass.TREE_CANOPY) if solid_only else ()
        ((z, _),) = self._cast_down(self._cell_centers(grid), skip)
        return z.reshape(grid.shape[:2])

    # ------------------------------------------------------------------ ORAD voxels
    def orad_voxels(self, pose: tuple[float, float, float, float], **window) -> np.ndarray:
        """Robot-centric semantic voxel occupancy in ORAD-3D's layout: the occupied
        voxels of :meth:`orad_grid` (``window``: its keyword arguments) as ``[N, 4]``
        int64 rows ``(ix, iy, iz, label)``, sorted by flat index."""
        return occupied_rows(self.orad_grid(pose, **window))

    def orad_grid(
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
        """Robot-centric semantic voxels in ORAD-3D's layout, dense: ``shape`` uint8
        labels, 0 where empty.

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
            ``[nx, ny, nz]`` uint8 labels, indexed as the module table gives.
        """
        if resolution <= 0:
            raise ValueError(f"resolution must be > 0, got {resolution}")
        if not (np.isfinite(surface_step) and surface_step > 0):
            raise ValueError(f"surface_step must be finite and > 0, got {surface_step}")
        x0, y0, z0, yaw = (float(v) for v in pose)
        c, s = np.cos(yaw), np.sin(yaw)
        nx, ny, nz = shape
        grid = np.zeros(shape, dtype=np.uint8)
        # voxel column centres in FLU: ORAD x index -> y_flu, ORAD y index -> x_flu
        lat = -(lateral_min + (np.arange(nx) + 0.5) * resolution)
        fwd = forward_min + (np.arange(ny) + 0.5) * resolution
        # terrain samples over a column, offsets from its centre (FLU)
        m = int(np.ceil(resolution / surface_step)) + 1
        sub = np.linspace(-0.5 * resolution, 0.5 * resolution, m)
        su, sv = (np.ascontiguousarray(a.ravel()) for a in np.meshgrid(sub, sub, indexing="ij"))
        terrain = self.terrain
        frame = np.array([x0, y0, z0, c, s, resolution, z_min])
        raster = np.array([terrain.origin[0], terrain.origin[1], terrain.resolution])
        corners = np.array([0, m - 1, m * (m - 1), m * m - 1], np.int64)
        _mark_terrain(
            grid,
            lat,
            fwd,
            su,
            sv,
            corners,
            frame,
            raster,
            terrain.heights,
            terrain.surface_labels,
        )
        # objects: every voxel holding a sub-sample inside a convex part
        near = _window_parts(
            self._centres - np.array([x0, y0, z0]),
            self._radii,
            (c, s),
            shape,
            resolution,
            lateral_min,
            forward_min,
            z_min,
        )
        geom = np.array([resolution, lateral_min, forward_min, z_min, supersample], float)
        _mark_parts(grid, np.flatnonzero(near), self._packed, np.array([x0, y0, z0, c, s]), geom)
        return grid


@numba.njit(cache=True, nogil=True)
def occupied_rows(grid):
    """``[N, 4]`` int64 rows ``(i, j, k, label)`` of the non-zero cells of a ``[nx, ny,
    nz]`` uint8 label grid, in flat (C) order."""
    nx, ny, nz = grid.shape
    n = 0
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if grid[i, j, k] != 0:
                    n += 1
    out = np.empty((n, 4), np.int64)
    r = 0
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if grid[i, j, k] != 0:
                    out[r, 0] = i
                    out[r, 1] = j
                    out[r, 2] = k
                    out[r, 3] = grid[i, j, k]
                    r += 1
    return out


def _window_parts(
    centres: np.ndarray,
    radii: np.ndarray,
    yaw_cs: tuple[float, float],
    shape: tuple[int, int, int],
    resolution: float,
    lateral_min: float,
    forward_min: float,
    z_min: float,
) -> np.ndarray:
    """``[P]`` bool: parts whose bounding sphere (centre relative to the pose, world axes)
    can reach the ORAD window."""
    c, s = yaw_cs
    fwd = c * centres[:, 0] + s * centres[:, 1]
    left = -s * centres[:, 0] + c * centres[:, 1]
    lateral = -left  # ORAD x grows to the right
    spans = (
        (lateral, lateral_min, lateral_min + shape[0] * resolution),
        (fwd, forward_min, forward_min + shape[1] * resolution),
        (centres[:, 2], z_min, z_min + shape[2] * resolution),
    )
    near = np.ones(len(radii), bool)
    for value, lo, hi in spans:
        near &= (value + radii >= lo) & (value - radii <= hi)
    return near


def _planes(vertices: np.ndarray, faces: np.ndarray):
    """Unit outward normals ``[F', 3]`` and offsets ``[F']`` of convex meshes' faces
    (outward-wound; degenerate faces dropped), inside is ``normal . p <= offset``; and
    ``[F]`` bool, the faces kept."""
    a, b, cc = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    normals = np.cross(b - a, cc - a)
    norm = np.linalg.norm(normals, axis=1)
    keep = norm > 1e-12
    normals = np.ascontiguousarray(normals[keep] / norm[keep, None])
    return normals, np.einsum("ij,ij->i", normals, a[keep]), keep


def _pack(parts: list[Part]) -> _PackedParts:
    """Every part in one :class:`_PackedParts`, the face planes of all of them in one
    pass (row by row the arithmetic of one part at a time)."""
    vertices, faces, face_part = stack_meshes([(p.vertices_world, p.faces) for p in parts])
    normals, offsets, keep = _planes(vertices, faces)
    return _PackedParts(
        vertices=vertices,
        vertex_start=_starts([len(p.vertices_world) for p in parts]),
        normals=np.ascontiguousarray(normals, dtype=np.float64),
        offsets=np.ascontiguousarray(offsets, dtype=np.float64),
        plane_start=_starts(np.bincount(face_part[keep], minlength=len(parts))),
        labels=np.array([p.label for p in parts], np.uint8),
    )


class _PackedParts(NamedTuple):
    """Every object part in flat arrays, world frame, for compiled code: part ``k`` owns
    ``vertices[vertex_start[k]:vertex_start[k + 1]]`` and the face planes ``normals``,
    ``offsets`` rows ``plane_start[k]:plane_start[k + 1]`` (inside: ``normal . p <=
    offset``); ``labels[k]`` is its uint8 label."""

    vertices: np.ndarray
    vertex_start: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray
    plane_start: np.ndarray
    labels: np.ndarray


def _starts(counts: list[int]) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(counts, dtype=np.int64)]).astype(np.int64)


@numba.njit(cache=True, nogil=True)
def _mark_terrain(grid, lat, fwd, su, sv, probe, frame, raster, heights, labels):
    """Label every ORAD voxel the terrain surface passes through: per column, the voxels
    from the lowest to the highest surface sample, with the surface label at the column
    centre.

    Args:
        grid: ``[nx, ny, nz]`` uint8 labels, written in place.
        lat, fwd: ``[nx]``, ``[ny]`` FLU ``y`` and ``x`` of the column centres, metres.
        su, sv: ``[m]`` FLU ``x``, ``y`` offsets of the samples from a column centre.
        probe: int64 indices of the samples tried first (the lattice's corners).
        frame: ``(x0, y0, z0, cos yaw, sin yaw, resolution, z_min)``: the robot's
            yaw-only frame in the world (metres, the yaw's cosine and sine) and the
            grid's voxel edge and lower z bound (metres, FLU).
        raster: ``(x0, y0, resolution)`` of the heightfield's sample ``(0, 0)``, metres.
        heights, labels: ``[hx, hy]`` heightfield heights (metres) and surface labels.
    """
    x0, y0, z0, c, s, res, z_min = (
        frame[0],
        frame[1],
        frame[2],
        frame[3],
        frame[4],
        frame[5],
        frame[6],
    )
    hx0, hy0, hres = raster[0], raster[1], raster[2]
    nz = grid.shape[2]
    hnx, hny = heights.shape
    m = su.shape[0]
    every = np.arange(m)
    du = np.empty(m)  # the samples' world offsets from a column centre
    dv = np.empty(m)
    reach_u = 0.0  # and their largest, in heightfield cells
    reach_v = 0.0
    for q in range(m):
        du[q] = c * su[q] - s * sv[q]
        dv[q] = s * su[q] + c * sv[q]
        reach_u = max(reach_u, abs(du[q]) / hres)
        reach_v = max(reach_v, abs(dv[q]) / hres)
    for i in range(lat.shape[0]):
        for j in range(fwd.shape[0]):
            gx = x0 + c * fwd[j] - s * lat[i]
            gy = y0 + s * fwd[j] + c * lat[i]
            # The surface is linear over each triangle, so every sample lies between the
            # lowest and highest heightfield vertex of the cells the column covers. When
            # that bound (widened far beyond rounding) maps to one voxel, so does every
            # sample: the result is the sampling's own without sampling.
            u = (gx - hx0) / hres
            v = (gy - hy0) / hres
            a0 = _vertex_below(u - reach_u - 1e-6, hnx)
            a1 = _vertex_below(u + reach_u + 1e-6, hnx) + 1
            b0 = _vertex_below(v - reach_v - 1e-6, hny)
            b1 = _vertex_below(v + reach_v + 1e-6, hny) + 1
            lo = np.inf
            hi = -np.inf
            for a in range(a0, a1 + 1):
                for b in range(b0, b1 + 1):
                    lo = min(lo, heights[a, b])
                    hi = max(hi, heights[a, b])
            k_lo = int(np.floor((lo - 1e-9 - z0 - z_min) / res))
            k_hi = int(np.floor((hi + 1e-9 - z0 - z_min) / res))
            if k_lo != k_hi:
                # The lowest sample lies between the vertex bound and the lowest of a few
                # samples (the lattice's corners, where a near-planar patch has its
                # extremes); when both map to one voxel, that is the lowest sample's
                # voxel. The same for the highest; otherwise every sample decides.
                lo, hi = _sample_range(gx, gy, du, dv, probe, raster, heights)
                probe_lo = int(np.floor((lo - z0 - z_min) / res))
                probe_hi = int(np.floor((hi - z0 - z_min) / res))
                if probe_lo != k_lo or probe_hi != k_hi:
                    lo, hi = _sample_range(gx, gy, du, dv, every, raster, heights)
                    k_lo = int(np.floor((lo - z0 - z_min) / res))
                    k_hi = int(np.floor((hi - z0 - z_min) / res))
            k_lo = max(k_lo, 0)
            k_hi = min(k_hi, nz - 1)
            if k_lo > k_hi:
                continue
            label = nearest_label_at(gx, gy, hx0, hy0, hres, labels)
            for k in range(k_lo, k_hi + 1):
                grid[i, j, k] = label


@numba.njit(cache=True, nogil=True, inline="always")
def _sample_range(gx, gy, du, dv, samples, raster, heights):
    """``(lowest, highest)`` surface height of the samples ``samples`` (indices into the
    offsets ``du``, ``dv``) around world ``(gx, gy)``, metres; ``raster`` as in
    :func:`_mark_terrain`."""
    lo = np.inf
    hi = -np.inf
    for e in range(samples.shape[0]):
        q = samples[e]
        h = surface_height_at(gx + du[q], gy + dv[q], raster[0], raster[1], raster[2], heights)
        lo = min(lo, h)
        hi = max(hi, h)
    return lo, hi


@numba.njit(cache=True, nogil=True, inline="always")
def orad_axes(dx, dy, dz, c, s):
    """ORAD-3D's metric axes ``(lateral right, forward, up)`` of a world offset ``(dx,
    dy, dz)`` from the window's pose (metres), the pose's yaw given by its cosine and
    sine: lateral-right is ``-y_flu``, forward ``x_flu`` (see the module table)."""
    return -(-s * dx + c * dy), c * dx + s * dy, dz


@numba.njit(cache=True, nogil=True, inline="always")
def _vertex_below(u, n):
    """The lower vertex row of the heightfield cell :func:`surface_height_at` reads at
    cell coordinate ``u`` (clamped to the ``n`` rows)."""
    return min(int(min(max(u, 0.0), n - 1.0)), n - 2)


@numba.njit(cache=True, nogil=True)
def _mark_parts(grid, parts, packed, frame, geom):
    """:func:`_mark_inside` for each part in ``parts`` (indices into ``packed``, a
    :class:`_PackedParts`, in order: a later part overwrites an earlier one), each moved
    into the robot's yaw-only frame ``frame = (x0, y0, z0, cos yaw, sin yaw)`` (world
    metres) and searched over the voxels whose sub-samples reach its vertices' box,
    widened by 1 mm. A sub-sample inside every face plane (to their 1e-9 m tolerance)
    lies within the part's vertices' box, widened by far less than that."""
    x0, y0, z0, c, s = frame[0], frame[1], frame[2], frame[3], frame[4]
    res, lateral_min, forward_min, z_min = geom[0], geom[1], geom[2], geom[3]
    n = geom[4]
    first, last = 0.5 / n, (n - 0.5) / n  # the outermost sub-samples, in voxel edges
    nx, ny, nz = grid.shape
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    for k in parts:
        v0, v1 = packed.vertex_start[k], packed.vertex_start[k + 1]
        fmin = np.full(3, np.inf)
        fmax = np.full(3, -np.inf)
        centre = np.zeros(3)
        for v in range(v0, v1):
            dx = packed.vertices[v, 0] - x0
            dy = packed.vertices[v, 1] - y0
            dz = packed.vertices[v, 2] - z0
            q = orad_axes(dx, dy, dz, c, s)
            for a in range(3):
                fmin[a] = min(fmin[a], q[a])
                fmax[a] = max(fmax[a], q[a])
                centre[a] += q[a] / (v1 - v0)
        mins = (lateral_min, forward_min, z_min)
        dims = (nx, ny, nz)
        for a in range(3):
            lo[a] = max(int(np.ceil((fmin[a] - 1e-3 - mins[a]) / res - last)), 0)
            hi[a] = min(int(np.floor((fmax[a] + 1e-3 - mins[a]) / res - first)), dims[a] - 1)
        if lo[0] > hi[0] or lo[1] > hi[1] or lo[2] > hi[2]:
            continue
        p0, p1 = packed.plane_start[k], packed.plane_start[k + 1]
        normals = np.empty((p1 - p0, 3))
        offsets = np.empty(p1 - p0)
        for f in range(p0, p1):
            n0, n1, n2 = packed.normals[f, 0], packed.normals[f, 1], packed.normals[f, 2]
            normals[f - p0, 0] = n0 * c + n1 * s
            normals[f - p0, 1] = -n0 * s + n1 * c
            normals[f - p0, 2] = n2
            offsets[f - p0] = packed.offsets[f] - (n0 * x0 + n1 * y0 + n2 * z0)
        _mark_inside(grid, packed.labels[k], normals, offsets, lo, hi, geom, centre)


@numba.njit(cache=True, nogil=True)
def _mark_inside(grid, label, normals, offsets, lo, hi, geom, centre):
    """Set ``grid[i, j, k] = label`` for each ORAD voxel in ``lo..hi`` that holds one of
    its ``n^3`` sub-samples inside the convex part (the planes ``normals . p <= offsets +
    1e-9``, FLU); a voxel stops at its first sub-sample inside, and tries first the one
    nearest ``centre`` (the part's inside lies towards it).

    Args:
        grid: ``[nx, ny, nz]`` uint8 labels, written in place.
        label: uint8 label of the part.
        normals, offsets: ``[F, 3]``, ``[F]`` the part's face planes, FLU, metres.
        lo, hi: ``[3]`` int64 inclusive voxel bounds of the part's box, inside the grid.
        geom: ``(resolution, lateral_min, forward_min, z_min, n)``: the ORAD grid
            (metres) and the sub-samples per voxel edge.
        centre: ``[3]`` the part's vertex centroid, ORAD metric axes (lateral right,
            forward, up), metres.
    """
    res, lateral_min, forward_min, z_min = geom[0], geom[1], geom[2], geom[3]
    n = int(geom[4])
    f = normals.shape[0]
    # the centre in sub-samples from the grid's corner (lateral, forward, up)
    cs = (
        (centre[0] - lateral_min) / res * n,
        (centre[1] - forward_min) / res * n,
        (centre[2] - z_min) / res * n,
    )
    first, last = 0.5 / n, (n - 0.5) / n  # the outermost sub-samples, in voxel edges
    half = 0.5 * (last - first) * res  # half the sub-samples' span, metres
    reach = np.empty(f)  # each plane's reach over the sub-samples' box, metres
    for q in range(f):
        reach[q] = half * (abs(normals[q, 0]) + abs(normals[q, 1]) + abs(normals[q, 2]))
    cut = np.empty(f, np.int64)  # the planes that cross a voxel's sub-samples' box
    partial = np.empty(f)  # n . (x, y, 0) of a row of sub-samples, per such plane
    for i in range(lo[0], hi[0] + 1):
        yc = -(lateral_min + (i + 0.5) * res)
        for j in range(lo[1], hi[1] + 1):
            xc = forward_min + (j + 0.5) * res
            for k in range(lo[2], hi[2] + 1):
                zc = z_min + (k + 0.5) * res
                # The sub-samples' box against each plane: wholly outside one plane, no
                # sub-sample is inside; inside every plane, all are. The 1e-7 m margins
                # dwarf rounding, so the answer is the sub-sample test's own.
                # Only the planes that cross the box can reject a sub-sample.
                outside = False
                m = 0
                for q in range(f):
                    d = normals[q, 0] * xc + normals[q, 1] * yc + normals[q, 2] * zc - offsets[q]
                    if d - reach[q] > 1e-9 + 1e-7:
                        outside = True
                        break
                    if d + reach[q] > 1e-9 - 1e-7:
                        cut[m] = q
                        m += 1
                if outside:
                    continue
                if m == 0:
                    grid[i, j, k] = label
                    continue
                a = min(max(int(np.floor(cs[0] - i * n)), 0), n - 1)
                b = min(max(int(np.floor(cs[1] - j * n)), 0), n - 1)
                cc = min(max(int(np.floor(cs[2] - k * n)), 0), n - 1)
                y = -(lateral_min + (i + (a + 0.5) / n) * res)
                x = forward_min + (j + (b + 0.5) / n) * res
                z = z_min + (k + (cc + 0.5) / n) * res
                inside = True
                for e in range(m):
                    q = cut[e]
                    # the loops' own float operations, in their order
                    d = normals[q, 0] * x + normals[q, 1] * y + normals[q, 2] * z - offsets[q]
                    if d > 1e-9:
                        inside = False
                        break
                if inside:
                    grid[i, j, k] = label
                    continue
                found = False
                for a in range(n):
                    y = -(lateral_min + (i + (a + 0.5) / n) * res)
                    for b in range(n):
                        x = forward_min + (j + (b + 0.5) / n) * res
                        # n . p sums left to right, so the row's x and y terms are
                        # shared by its z sub-samples with the same bits
                        for e in range(m):
                            q = cut[e]
                            partial[e] = normals[q, 0] * x + normals[q, 1] * y
                        for cc in range(n):
                            z = z_min + (k + (cc + 0.5) / n) * res
                            inside = True
                            for e in range(m):
                                q = cut[e]
                                if partial[e] + normals[q, 2] * z - offsets[q] > 1e-9:
                                    inside = False
                                    break
                            if inside:
                                found = True
                                break
                        if found:
                            break
                    if found:
                        break
                if found:
                    grid[i, j, k] = label
