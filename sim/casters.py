"""Ray-casting backends of the LiDAR: the :class:`Caster` interface and its implementations.

A caster answers one question for a batch of rays: where does each one first meet the
world's static geometry, and what does it hit there. :class:`~offroad.sim.lidar.Lidar`
(the sensor model: pattern, porosity, dropout, noise) calls nothing else, so a new backend
is one class with :meth:`Caster.cast_parts` and :attr:`Caster.surface_label_fn`.

* :class:`EmbreeCaster`: Intel Embree (:mod:`offroad.sim.embree`, the library that
  ``embreex`` ships) on one static triangle mesh.
  :class:`offroad.sim.world_caster.WorldCaster`, the world's default (``"embree"``), is
  Embree's fast traversal of the terrain and every object with an exact check for the
  rays it lets through an edge. Fast: millions of rays per second on one core.
* :class:`MujocoCaster` (``"mujoco"``): MuJoCo's own ``mj_multiRay`` on the compiled model,
  masked to the LiDAR-visible geom groups. Slow on large heightfields; kept as the
  reference.

All rays and results are in the world frame (ENU), distances in metres.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Callable
from typing import Protocol, runtime_checkable

import mujoco
import numba
import numpy as np

from offroad.sim.embree import triangle_scene
from offroad.sim.terrain import SurfaceLabelMap


@runtime_checkable
class Caster(Protocol):
    """First-hit ray casting on the world's static geometry.

    Attributes:
        surface_label_fn: Relabels TERRAIN hits by the label painted at the hit point (mud,
            water): a :class:`~offroad.sim.terrain.SurfaceLabelMap` (looked up inside the
            LiDAR's compiled finalisation), any other ``f(x, y) -> labels`` callable, or
            ``None`` to keep TERRAIN.
    """

    surface_label_fn: SurfaceLabelMap | Callable[[np.ndarray, np.ndarray], np.ndarray] | None

    def cast_parts(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray):
        """Cast ``N`` rays ``origins + t * dirs``, ``0 <= t <= tmax``.

        Args:
            origins: ``[N, 3]`` ray origins, world frame, metres (the LiDAR passes float32).
            dirs: ``[N, 3]`` unit directions, world frame (float32).
            tmax: ``[N]`` largest distance per ray, metres (float32).

        Returns:
            ``(dist [N] float64, inf where no hit; labels [N] uint8 semantic label of the
            surface hit; back [N] bool, the hit is on the back of a surface (a ray leaving
            a closed mesh); part [N] int64, the convex object part hit, -1 for none or the
            terrain)``, new arrays: the LiDAR writes its porous passes into them.
        """
        ...


#: Per-ray results of :meth:`Caster.cast_parts`: ``ranges`` ``[N]`` float64 metres (inf:
#: no hit), ``labels`` ``[N]`` uint8, ``back`` ``[N]`` bool (a back-face hit), ``part``
#: ``[N]`` int64 (the convex part hit, -1 none).
BeamHits = namedtuple("BeamHits", ["ranges", "labels", "back", "part"])

#: Face planes of the convex parts for the kernels (:attr:`ConvexParts.planes`): unit
#: outward ``normals`` ``[F, 3]`` and ``offsets`` ``[F]`` (float64), and ``start``, ``end``
#: ``[K]`` (int64): part ``k``'s planes are rows ``start[k]:end[k]``.
PartPlanes = namedtuple("PartPlanes", ["normals", "offsets", "start", "end"])


class ConvexParts:
    """Face planes of the convex object parts, to find where a beam leaves a part it entered.

    Args:
        meshes: ``[(vertices [V, 3], faces [F, 3]), ...]`` per part, world frame, outward
            winding; part ``k`` is the ``k``-th mesh.

    Attributes:
        normals, offsets: ``[F, 3]`` unit outward normals and ``[F]`` offsets of every
            face plane (``n . p = d`` on the face).
        start, end: ``[K]``: part ``k``'s planes are rows ``start[k]:end[k]``.
    """

    def __init__(self, meshes) -> None:
        meshes = list(meshes)
        # every part's faces at once (row by row the same arithmetic as one at a time)
        vertices, faces, face_mesh = stack_meshes(meshes)
        n_faces = np.bincount(face_mesh, minlength=len(meshes)).astype(np.int64)
        self.end = np.cumsum(n_faces)
        self.start = self.end - n_faces
        self.normals, self.offsets = _planes(vertices, faces)

    @property
    def planes(self) -> PartPlanes:
        """The planes as a :data:`PartPlanes` record."""
        return PartPlanes(self.normals, self.offsets, self.start, self.end)


def stack_meshes(meshes):
    """``[(vertices [V, 3], faces [F, 3]), ...]`` as one mesh: ``(vertices [sum V, 3]
    float64, faces [sum F, 3] int64 re-indexed into them, face_mesh [sum F] int64)``,
    ``face_mesh`` the index of each face's mesh in the list."""
    meshes = list(meshes)
    if not meshes:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    n_vertices = np.array([len(v) for v, _ in meshes], dtype=np.int64)
    n_faces = np.array([len(f) for _, f in meshes], dtype=np.int64)
    face_mesh = np.repeat(np.arange(len(meshes), dtype=np.int64), n_faces)
    vertices = np.concatenate([np.asarray(v, dtype=np.float64) for v, _ in meshes])
    faces = np.concatenate([np.asarray(f, dtype=np.int64).reshape(-1, 3) for _, f in meshes])
    faces += (np.cumsum(n_vertices) - n_vertices)[face_mesh][:, None]
    return vertices, faces, face_mesh


def _planes(vertices, faces):
    """Unit normals ``[F, 3]`` (right-handed winding) and offsets ``[F]`` of each
    triangle's plane, ``normal . p = offset``; float64."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    n = _unit_normals(v, f)
    return n, np.einsum("ij,ij->i", n, v[f[:, 0]])


@numba.njit(cache=True, nogil=True)
def _unit_normals(vertices, faces):
    """``[F, 3]`` unit normals ``(b - a) x (c - a) / |...|`` of triangles ``faces`` ``[F,
    3]`` (int64) of ``vertices`` ``[V, 3]`` (float64): ``numpy.cross`` and
    ``numpy.linalg.norm``'s float operations, in their order (a zero-area face divides by
    1e-300)."""
    out = np.empty((faces.shape[0], 3))
    for k in range(faces.shape[0]):
        nx, ny, nz = triangle_cross(vertices, faces[k, 0], faces[k, 1], faces[k, 2])
        norm = max(np.sqrt(nx * nx + ny * ny + nz * nz), 1e-300)
        out[k, 0] = nx / norm
        out[k, 1] = ny / norm
        out[k, 2] = nz / norm
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def triangle_cross(vertices, ia, ib, ic):
    """``(b - a) x (c - a)`` of the triangle of vertices ``ia, ib, ic`` of ``vertices``
    ``[V, 3]`` float64: ``numpy.cross``'s float operations, in their order."""
    ax, ay, az = vertices[ia, 0], vertices[ia, 1], vertices[ia, 2]
    ux, uy, uz = vertices[ib, 0] - ax, vertices[ib, 1] - ay, vertices[ib, 2] - az
    wx, wy, wz = vertices[ic, 0] - ax, vertices[ic, 1] - ay, vertices[ic, 2] - az
    return uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx


class EmbreeCaster:
    """First-hit ray casting on a static triangle mesh with Embree; a :class:`Caster`.

    Args:
        vertices: ``[V, 3]`` world-frame vertices, metres.
        faces: ``[F, 3]`` triangle indices.
        face_labels: ``[F]`` uint8 semantic label per triangle.
        surface_label_fn: Optional ``f(x, y) -> labels`` that relabels TERRAIN hits (mud,
            water patches painted on the terrain).
        face_part: Optional ``[F]`` convex part index per triangle (-1: not a part).
        robust: Embree's robust traversal, which never lets a ray through an edge shared
            by two triangles; the fast one (False) costs about 20% less per ray and lets
            about one in a million through (see :mod:`offroad.sim.world_caster`).
    """

    name = "embree"

    def __init__(
        self, vertices, faces, face_labels, surface_label_fn=None, face_part=None, robust=True
    ) -> None:
        self._scene = triangle_scene(vertices, faces, robust=bool(robust))
        self.face_labels = np.asarray(face_labels, dtype=np.uint8)
        self.surface_label_fn = surface_label_fn
        self.normals, self.offsets = _planes(vertices, faces)
        self.face_part = (
            np.full(len(self.face_labels), -1, np.int64)
            if face_part is None
            else np.asarray(face_part, dtype=np.int64)
        )

    def cast(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray):
        """Cast rays: ``(dist [N] float64, inf where no hit; labels [N] uint8; back [N] bool)``.

        ``back`` flags hits on the back of a surface (a beam leaving a closed mesh).

        Embree reports which triangle each ray hits; the distance is then solved exactly
        against that triangle's plane in float64.
        """
        return self.cast_parts(origins, dirs, tmax)[:3]

    def cast_parts(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray):
        """As :meth:`cast`, plus ``part [N]``: the convex part hit (-1: none, or terrain)."""
        origins = np.ascontiguousarray(origins, dtype=np.float32)
        dirs = np.ascontiguousarray(dirs, dtype=np.float32)
        prim = self.first_hits(origins, dirs, tmax)
        return _resolve_hits(
            prim, origins, dirs, self.normals, self.offsets, self.face_labels, self.face_part
        )

    def first_hits(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray) -> np.ndarray:
        """Index of the triangle each ray hits first, ``[N]`` int32 (-1: none); float32
        ``[N, 3]`` origins and directions, ``[N]`` largest distances."""
        return self._scene.first_hits(origins, dirs, tmax)


@numba.njit(cache=True, nogil=True, inline="always")
def plane_hit(normals, offsets, p, ox, oy, oz, dx, dy, dz):
    """``(t, n . d)``: where the ray ``o + t d`` meets the plane of triangle ``p``
    (``n . x = offset``; t = 0 for a ray parallel to it), float64."""
    nd = normals[p, 0] * dx + normals[p, 1] * dy + normals[p, 2] * dz
    no = normals[p, 0] * ox + normals[p, 1] * oy + normals[p, 2] * oz
    return ((offsets[p] - no) / nd if nd != 0.0 else 0.0), nd


@numba.njit(cache=True, nogil=True)
def _resolve_hits(prim, origins, dirs, normals, offsets, face_labels, face_part):
    """Exact float64 distance to each hit triangle's plane, its label, facing and part."""
    n = prim.shape[0]
    dist = np.empty(n)
    labels = np.zeros(n, dtype=np.uint8)
    back = np.zeros(n, dtype=np.bool_)
    part = np.full(n, -1, dtype=np.int64)
    for i in range(n):
        p = prim[i]
        if p < 0:
            dist[i] = np.inf
            continue
        part[i] = face_part[p]
        o = origins[i]
        d = dirs[i]
        t, nd = plane_hit(
            normals,
            offsets,
            p,
            np.float64(o[0]),
            np.float64(o[1]),
            np.float64(o[2]),
            np.float64(d[0]),
            np.float64(d[1]),
            np.float64(d[2]),
        )
        dist[i] = t
        labels[i] = face_labels[p]
        back[i] = nd > 0.0
    return dist, labels, back, part


class MujocoCaster:
    """First-hit ray casting with MuJoCo's ``mj_multiRay`` / ``mj_ray`` (reference backend);
    a :class:`Caster`.

    Args:
        model, data: Compiled model and its data (kinematics must be current).
        geomgroup: ``[6]`` uint8 visible-group mask (the robot's group masked out).
        geom_labels: ``[ngeom]`` uint8 label per geom.
        surface_label_fn: As for :class:`EmbreeCaster`.
        geom_part: Optional ``[ngeom]`` convex part index per geom (-1: not a part).
    """

    name = "mujoco"

    def __init__(
        self, model, data, geomgroup, geom_labels, surface_label_fn=None, geom_part=None
    ) -> None:
        self.model, self.data = model, data
        self.geom_part = (
            np.full(model.ngeom, -1, np.int64)
            if geom_part is None
            else np.asarray(geom_part, dtype=np.int64)
        )
        self.geomgroup = np.asarray(geomgroup, dtype=np.uint8)
        self.geom_labels = np.asarray(geom_labels, dtype=np.uint8)
        self.surface_label_fn = surface_label_fn

    def cast(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray):
        """Cast rays: ``(dist, labels, back)`` as :meth:`EmbreeCaster.cast`."""
        return self.cast_parts(origins, dirs, tmax)[:3]

    def cast_parts(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray):
        """As :meth:`cast`, plus ``part [N]`` (see :meth:`EmbreeCaster.cast_parts`)."""
        n = len(origins)
        dist = np.full(n, np.inf)
        geomid = np.full(n, -1, dtype=np.int32)
        origins64 = np.asarray(origins, dtype=np.float64)
        dirs64 = np.ascontiguousarray(dirs, dtype=np.float64)
        normals = np.zeros((n, 3))
        same = n > 0 and np.all(origins64 == origins64[0])
        cutoff = float(np.max(tmax)) if n else 0.0
        if same:
            d = np.empty(n)
            mujoco.mj_multiRay(
                self.model,
                self.data,
                origins64[0].copy(),
                dirs64.ravel(),
                self.geomgroup,
                1,
                -1,
                geomid,
                d,
                normals.reshape(-1),
                n,
                cutoff,
            )
            ok = (geomid >= 0) & (d >= 0)
            dist[ok] = d[ok]
        else:
            gid = np.zeros(1, dtype=np.int32)
            for i in range(n):
                d = mujoco.mj_ray(
                    self.model,
                    self.data,
                    origins64[i],
                    dirs64[i],
                    self.geomgroup,
                    1,
                    -1,
                    gid,
                    normals[i],
                )
                if d >= 0:
                    dist[i], geomid[i] = d, gid[0]
        beyond = dist > np.asarray(tmax, dtype=np.float64)
        dist[beyond] = np.inf
        geomid[beyond] = -1
        labels = np.zeros(n, dtype=np.uint8)
        hit = geomid >= 0
        labels[hit] = self.geom_labels[geomid[hit]]
        back = hit & (np.einsum("ij,ij->i", normals, dirs64) > 0)
        part = np.where(hit, self.geom_part[np.maximum(geomid, 0)], -1)
        return dist, labels, back, part
