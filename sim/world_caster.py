"""The world's ray caster: Embree's fast traversal, with every ray it may have let through
caught and cast again exactly.

Embree's robust traversal never lets a ray slip between two triangles that share an
edge; its default, fast traversal costs about 20% less per ray but lets roughly one ray
in a million through an edge (measured on LiDAR scans of the default world). A ray that
slips through a surface leaves evidence, and :class:`WorldCaster` checks every ray for
it in the same compiled pass that solves the hit distances. A ray is suspect when

* it found nothing, yet it ends on the other side of the terrain from where it entered
  the heightfield;
* it hit the terrain from below although it entered the heightfield above it;
* it hit an object part from inside (a back face) although it started outside that part;
* it hit an object part below the terrain surface although it entered the heightfield
  above it.

Suspect rays are cast again exactly: against the objects alone with Embree's robust
traversal, and against the terrain by walking its heightfield cells (both triangles of
each cell, as MuJoCo splits them), the nearer hit winning.

Left unseen, to keep the check cheap: a ray that slips into an object part and meets
another surface inside it before the part's far side (a trunk inside its canopy, the
ground inside a rock's buried base). It returns that surface, inside the part. Measured
on the default world, rays slip at about 7e-7 per ray, and this case needs a slip into
an object (about 8% of the returns) with a surface behind it; about one beam in ten
thousand scans.
"""

from __future__ import annotations

import numba
import numpy as np

from offroad.sim.casters import BeamHits, ConvexParts, EmbreeCaster, plane_hit, stack_meshes
from offroad.sim.semantics import SemanticClass
from offroad.sim.terrain import Terrain

TERRAIN_LABEL = int(SemanticClass.TERRAIN)
_TOL = 1e-9
"""Tolerance of the exact terrain walk and of the evidence tests, metres."""


def scene_mesh(terrain: Terrain, parts):
    """The whole scene as one mesh: the terrain's triangles (:meth:`Terrain.triangles`),
    then each part's.

    Args:
        terrain: The heightfield.
        parts: ``[(vertices_world [V, 3], faces [F, 3], label), ...]``.

    Returns:
        ``(vertices [V, 3], faces [F, 3], labels [F] uint8, face_part [F] int64)``;
        ``face_part`` is -1 on the terrain, ``k`` on part ``k``.
    """
    tv, tf = terrain.triangles()
    return _stack(
        [(tv, tf, TERRAIN_LABEL, -1)] + [(v, f, lab, k) for k, (v, f, lab) in enumerate(parts)]
    )


def parts_mesh(parts):
    """The object parts alone as one mesh, as :func:`scene_mesh` without the terrain
    (``face_part`` is ``k`` on part ``k``)."""
    return _stack([(v, f, lab, k) for k, (v, f, lab) in enumerate(parts)])


def _stack(meshes):
    """``[(vertices, faces, label, part), ...]`` as one mesh: ``(vertices, faces
    re-indexed, labels [F] uint8, face_part [F] int64)``."""
    vertices, faces, face_mesh = stack_meshes([(v, f) for v, f, _, _ in meshes])
    labels = np.array([label for _, _, label, _ in meshes], np.uint8)[face_mesh]
    face_part = np.array([part for *_, part in meshes], np.int64)[face_mesh]
    return vertices, faces, labels, face_part


class WorldCaster:
    """First-hit ray casting on the terrain and every object part; a
    :class:`~offroad.sim.casters.Caster` (with ``cast`` too, as
    :class:`~offroad.sim.casters.EmbreeCaster`). Results agree with Embree's robust
    traversal of the whole scene (see the module docstring).

    Args:
        terrain: The world's heightfield.
        parts: ``[(vertices_world [V, 3], faces [F, 3], label), ...]`` per object part;
            part ``k`` is the ``k``-th entry.
        convex: Face planes of the same parts.

    Attributes:
        objects: Robust :class:`~offroad.sim.casters.EmbreeCaster` of the object parts alone (None
            without parts).
        recast: Rays cast again so far (the guard's count).
        z_top: Highest vertex of the scene, metres (world z).
    """

    name = "embree"

    def __init__(self, terrain: Terrain, parts, convex: ConvexParts) -> None:
        parts = list(parts)
        self.surface_label_fn = terrain.label_map
        self._mesh = (terrain, parts)
        self._full: EmbreeCaster | None = None
        self.objects = None
        z_top = float(np.max(terrain.heights))
        if parts:
            vertices, faces, labels, face_part = parts_mesh(parts)
            self.objects = EmbreeCaster(vertices, faces, labels, face_part=face_part, robust=True)
            z_top = max(z_top, float(vertices[:, 2].max()))
        heights = np.ascontiguousarray(terrain.heights, dtype=np.float64)
        self._terrain = (
            heights,
            float(heights.max()),
            *map(float, terrain.origin),
            float(terrain.resolution),
        )
        self._parts = (convex.normals, convex.offsets, convex.start, convex.end)
        self.z_top = z_top
        self.recast = 0

    @property
    def scene(self) -> EmbreeCaster:
        """The whole scene with Embree's fast traversal (first hits without the guard).

        Built at the first cast: putting the terrain's triangles into Embree is most of
        a world's build time, and a world that is never scanned (an env in
        ``ground_truth`` mode, the ground-truth maps, which cast against the objects
        alone) never needs it.
        """
        if self._full is None:
            vertices, faces, labels, face_part = scene_mesh(*self._mesh)
            self._full = EmbreeCaster(
                vertices, faces, labels, self.surface_label_fn, face_part=face_part, robust=False
            )
        return self._full

    def cast(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray):
        """Cast rays: ``(dist [N] float64, inf where no hit; labels [N] uint8; back [N] bool)``,
        as :meth:`offroad.sim.casters.EmbreeCaster.cast`."""
        return self.cast_parts(origins, dirs, tmax)[:3]

    def cast_parts(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray):
        """As :meth:`cast`, plus ``part [N]``: the object part hit (-1: none, or terrain)."""
        origins = np.ascontiguousarray(origins, dtype=np.float32)
        dirs = np.ascontiguousarray(dirs, dtype=np.float32)
        tmax = np.ascontiguousarray(tmax, dtype=np.float32)
        full = self.scene
        prim = full.first_hits(origins, dirs, tmax)
        dist, labels, back, part, suspect = _resolve_guarded(
            prim,
            origins,
            dirs,
            tmax,
            full.normals,
            full.offsets,
            full.face_labels,
            full.face_part,
            self._terrain,
            self._parts,
        )
        if suspect.size:
            self.recast += int(suspect.size)
            o, d, t = origins[suspect], dirs[suspect], tmax[suspect]
            if self.objects is not None:
                objects = BeamHits(*self.objects.cast_parts(o, d, t))
            else:
                objects = BeamHits(
                    np.full(len(suspect), np.inf),
                    np.zeros(len(suspect), np.uint8),
                    np.zeros(len(suspect), bool),
                    np.full(len(suspect), -1, np.int64),
                )
            hits = BeamHits(dist, labels, back, part)
            _merge_exact(suspect, o, d, t, objects, self._terrain, hits)
        return dist, labels, back, part


@numba.njit(cache=True, nogil=True, inline="always")
def _height(heights, x0, y0, res, x, y):
    """Terrain height at world ``(x, y)`` (clamped to the field), as
    :meth:`offroad.sim.terrain.Terrain.height_at`."""
    nx, ny = heights.shape
    u = min(max((x - x0) / res, 0.0), nx - 1.0)
    v = min(max((y - y0) / res, 0.0), ny - 1.0)
    i = min(int(np.floor(u)), nx - 2)
    j = min(int(np.floor(v)), ny - 2)
    fu = u - i
    fv = v - j
    h00 = heights[i, j]
    h11 = heights[i + 1, j + 1]
    if fu >= fv:
        h10 = heights[i + 1, j]
        return h00 + fu * (h10 - h00) + fv * (h11 - h10)
    h01 = heights[i, j + 1]
    return h00 + fv * (h01 - h00) + fu * (h11 - h01)


@numba.njit(cache=True, nogil=True, inline="always")
def _field_span(heights, x0, y0, res, ox, oy, dx, dy, tmax):
    """``(ta, tb)``: the part of the ray ``[0, tmax]`` over the heightfield (``ta > tb``:
    none)."""
    nx, ny = heights.shape
    ta = 0.0
    tb = tmax
    for lo, hi, o, d in ((x0, x0 + (nx - 1) * res, ox, dx), (y0, y0 + (ny - 1) * res, oy, dy)):
        if d == 0.0:
            if o < lo or o > hi:
                return 1.0, 0.0
        else:
            t0 = (lo - o) / d
            t1 = (hi - o) / d
            if t0 > t1:
                t0, t1 = t1, t0
            ta = max(ta, t0)
            tb = min(tb, t1)
    return ta, tb


@numba.njit(cache=True, nogil=True, inline="always")
def _side(heights, x0, y0, res, ox, oy, oz, dx, dy, dz, t):
    """Height of the ray above the terrain at ``t``, metres."""
    return oz + t * dz - _height(heights, x0, y0, res, ox + t * dx, oy + t * dy)


@numba.njit(cache=True, nogil=True, inline="always")
def _inside_part(k, x, y, z, parts):
    """Whether world point ``(x, y, z)`` lies inside convex part ``k`` (within ``_TOL``)."""
    normals, offsets, start, end = parts[0], parts[1], parts[2], parts[3]
    for f in range(start[k], end[k]):
        if normals[f, 0] * x + normals[f, 1] * y + normals[f, 2] * z - offsets[f] > _TOL:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _resolve_guarded(
    prim, origins, dirs, tmax, normals, offsets, face_labels, face_part, terrain, parts
):
    """Exact float64 distance to each hit triangle's plane, its label, facing and part,
    and the rays that show evidence of having slipped through a surface (see the module
    docstring).

    Args:
        terrain: ``(heights, max height, x0, y0, resolution)`` of the heightfield.
        parts: ``(normals, offsets, start, end)``: the parts' face planes (as
            :class:`~offroad.sim.casters.ConvexParts`).

    Returns:
        ``(dist [N], labels [N] uint8, back [N] bool, part [N] int64, suspect [S])``.
    """
    heights, h_max, x0, y0, res = terrain
    n = prim.shape[0]
    dist = np.empty(n)
    labels = np.zeros(n, dtype=np.uint8)
    back = np.zeros(n, dtype=np.bool_)
    part = np.full(n, -1, dtype=np.int64)
    suspect = np.empty(n, dtype=np.int64)
    ns = 0
    # the terrain side of the last ray origin (rays of one scan share it)
    px = py = pz = np.nan
    side0 = 0.0
    for i in range(n):
        ox = np.float64(origins[i, 0])
        oy = np.float64(origins[i, 1])
        oz = np.float64(origins[i, 2])
        dx = np.float64(dirs[i, 0])
        dy = np.float64(dirs[i, 1])
        dz = np.float64(dirs[i, 2])
        p = prim[i]
        if p < 0:
            dist[i] = np.inf
            ta, tb = _field_span(heights, x0, y0, res, ox, oy, dx, dy, np.float64(tmax[i]))
            if ta > tb:
                continue
            if oz + tb * dz > h_max + _TOL:  # ends above all terrain: started below?
                if ta == 0.0:
                    if not (ox == px and oy == py and oz == pz):
                        px, py, pz = ox, oy, oz
                        side0 = _side(heights, x0, y0, res, ox, oy, oz, dx, dy, dz, 0.0)
                    sa = side0
                else:
                    sa = _side(heights, x0, y0, res, ox, oy, oz, dx, dy, dz, ta)
                if sa < -_TOL:
                    suspect[ns] = i
                    ns += 1
                continue
            sa = _side(heights, x0, y0, res, ox, oy, oz, dx, dy, dz, ta)
            sb = _side(heights, x0, y0, res, ox, oy, oz, dx, dy, dz, tb)
            if (sa > _TOL and sb < -_TOL) or (sa < -_TOL and sb > _TOL):
                suspect[ns] = i
                ns += 1
            continue
        k = face_part[p]
        t, nd = plane_hit(normals, offsets, p, ox, oy, oz, dx, dy, dz)
        dist[i] = t
        labels[i] = face_labels[p]
        bk = nd > 0.0
        back[i] = bk
        part[i] = k
        if k >= 0 and bk:  # an object's inside: did the ray start there?
            slipped = not _inside_part(k, ox, oy, oz, parts)
        elif k < 0 and not bk:  # the terrain from above
            continue
        elif bk or _side(heights, x0, y0, res, ox, oy, oz, dx, dy, dz, t) < -_TOL:
            # the terrain from below, or an object below ground: did it start above?
            ta, tb = _field_span(heights, x0, y0, res, ox, oy, dx, dy, t)
            slipped = ta <= tb and _side(heights, x0, y0, res, ox, oy, oz, dx, dy, dz, ta) > _TOL
        else:
            continue
        if slipped:
            suspect[ns] = i
            ns += 1
    return dist, labels, back, part, suspect[:ns]


@numba.njit(cache=True, nogil=True)
def terrain_hit(heights, x0, y0, res, ox, oy, oz, dx, dy, dz, tmax):
    """First crossing of the ray ``o + t d, t in [0, tmax]`` with the heightfield, walking
    its cells in order (both triangles of each, split from sample ``(i, j)`` to
    ``(i+1, j+1)``).

    Args:
        heights: ``[nx, ny]`` samples, metres; sample ``(i, j)`` at ``(x0 + i res, y0 + j
            res)``.
        ox, oy, oz, dx, dy, dz: Ray origin (metres) and direction (any length), world frame.
        tmax: Largest ``t``.

    Returns:
        ``(t, back)``: ``t = inf`` if none; ``back`` when the ray crosses from below.
    """
    nx, ny = heights.shape
    ta, tb = _field_span(heights, x0, y0, res, ox, oy, dx, dy, tmax)
    if ta > tb:
        return np.inf, False
    u0 = (ox - x0) / res
    v0 = (oy - y0) / res
    du = dx / res
    dv = dy / res
    i = min(max(int(np.floor(u0 + ta * du)), 0), nx - 2)
    j = min(max(int(np.floor(v0 + ta * dv)), 0), ny - 2)
    si = 1 if du > 0.0 else -1
    sj = 1 if dv > 0.0 else -1
    ti = ((i + (1 if du > 0.0 else 0)) - u0) / du if du != 0.0 else np.inf
    tj = ((j + (1 if dv > 0.0 else 0)) - v0) / dv if dv != 0.0 else np.inf
    dti = abs(1.0 / du) if du != 0.0 else np.inf
    dtj = abs(1.0 / dv) if dv != 0.0 else np.inf
    t_in = ta
    while True:
        t_out = min(ti, tj, tb)
        fu0 = u0 - i
        fv0 = v0 - j
        h00 = heights[i, j]
        h11 = heights[i + 1, j + 1]
        best = np.inf
        best_back = False
        for lower in (True, False):
            if lower:  # z = h00 + fu (h10 - h00) + fv (h11 - h10), where fu >= fv
                a = heights[i + 1, j] - h00
                b = h11 - heights[i + 1, j]
            else:  # z = h00 + fv (h01 - h00) + fu (h11 - h01), where fu < fv
                b = heights[i, j + 1] - h00
                a = h11 - heights[i, j + 1]
            g1 = dz - du * a - dv * b
            if g1 == 0.0:
                continue
            t = -(oz - h00 - fu0 * a - fv0 * b) / g1
            if t < t_in - _TOL or t > t_out + _TOL or t >= best:
                continue
            diag = (fu0 + t * du) - (fv0 + t * dv)
            if (lower and diag < -_TOL) or (not lower and diag > _TOL):
                continue
            best = max(t, ta)
            best_back = g1 > 0.0
        if best < np.inf:
            return best, best_back
        if t_out >= tb:
            return np.inf, False
        if ti < tj:
            i += si
            t_in = ti
            ti += dti
            if i < 0 or i > nx - 2:
                return np.inf, False
        else:
            j += sj
            t_in = tj
            tj += dtj
            if j < 0 or j > ny - 2:
                return np.inf, False


@numba.njit(cache=True, nogil=True)
def _merge_exact(suspect, origins, dirs, tmax, objects, terrain, hits):
    """Write the exact result of each suspect ray: the nearer of its robust object hit
    and its terrain hit.

    Args:
        suspect: ``[M]`` int64 indices (into ``hits``) of the rays cast again.
        origins, dirs, tmax: ``[M, 3]``, ``[M, 3]``, ``[M]`` float32 of those rays (world
            frame, metres).
        objects: :data:`~offroad.sim.casters.BeamHits` of those rays on the objects.
        terrain: The heightfield record of :class:`WorldCaster`.
        hits: :data:`~offroad.sim.casters.BeamHits` of every ray (written).
    """
    d_obj, l_obj, b_obj, p_obj = objects
    dist, labels, back, part = hits
    heights, _, x0, y0, res = terrain
    for k in range(suspect.shape[0]):
        i = suspect[k]
        t, bk = terrain_hit(
            heights,
            x0,
            y0,
            res,
            np.float64(origins[k, 0]),
            np.float64(origins[k, 1]),
            np.float64(origins[k, 2]),
            np.float64(dirs[k, 0]),
            np.float64(dirs[k, 1]),
            np.float64(dirs[k, 2]),
            np.float64(tmax[k]),
        )
        if t < d_obj[k]:
            dist[i] = t
            labels[i] = TERRAIN_LABEL
            back[i] = bk
            part[i] = -1
        else:
            dist[i] = d_obj[k]
            labels[i] = l_obj[k]
            back[i] = b_obj[k]
            part[i] = p_obj[k]
