"""Scene objects: rocks, porous bushes and trees, placed on the terrain.

Every object is a set of :class:`Part` s: one convex triangle mesh (world frame) with a
semantic label. The same triangles go into MuJoCo (as mesh geoms, or a cylinder for
trunks) and into the fast ray caster, so both see identical geometry.

Geom groups (MuJoCo has six):

| group | contents |
|---|---|
| 0 | terrain heightfield |
| 1 | colliding objects: rocks, tree trunks |
| 2 | LiDAR-visible, non-colliding objects: bushes, canopies |
| 3 | the robot (masked out of every LiDAR scan) |
| 4 | visual-only decals (mud and water) |
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import mujoco
import numba
import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from offroad.sim.casters import triangle_cross
from offroad.sim.config import ObjectsConfig, PlacedObject
from offroad.sim.semantics import CLASS_TABLE, SemanticClass
from offroad.sim.terrain import Terrain

GROUP_TERRAIN = 0
GROUP_SOLID = 1
GROUP_SOFT = 2
GROUP_ROBOT = 3
GROUP_DECAL = 4
LIDAR_GEOMGROUP = np.array([1, 1, 1, 0, 0, 0], dtype=np.uint8)
"""``geomgroup`` mask for MuJoCo ray casts: terrain and objects, never the robot."""

TRUNK_SECTIONS = 64


@dataclass
class Part:
    """One geom of an object.

    Attributes:
        name: Unique geom name.
        label: Semantic class.
        vertices_world: ``[V, 3]`` float64 mesh vertices, metres, world frame.
        faces: ``[F, 3]`` int triangle indices (outward winding).
        collides: Whether the robot makes contact with it.
        cylinder: ``(radius, half_height, cx, cy, cz)`` when MuJoCo models it as a cylinder.
        geom: The MuJoCo spec geom, once added.
    """

    name: str
    label: SemanticClass
    vertices_world: np.ndarray
    faces: np.ndarray
    collides: bool
    cylinder: tuple[float, float, float, float, float] | None = None
    geom: object = None

    @property
    def footprint_radius(self) -> float:
        c = self.vertices_world[:, :2].mean(axis=0)
        return float(np.max(np.linalg.norm(self.vertices_world[:, :2] - c, axis=1)))


@dataclass
class SceneObject:
    """A rock, a bush or a tree (trunk + canopy)."""

    kind: str
    position: tuple[float, float]
    parts: list[Part] = field(default_factory=list)

    @property
    def radius(self) -> float:
        """Footprint radius, metres (canopies excluded: the robot passes under them)."""
        return max(p.footprint_radius for p in self.parts if p.label != SemanticClass.TREE_CANOPY)


def _convex(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull of ``[N, 3]`` points: ``(vertices [V, 3], faces [F, 3])``, outward
    counter-clockwise triangles over the hull's vertices in input order.

    The mesh is the one ``trimesh.convex.convex_hull`` gives (the same qhull options, the
    same re-indexing and the same flip of the faces whose normal points to the centroid),
    without building a ``Trimesh`` and with the clean-up after qhull compiled
    (:func:`_outward_faces`), which a world with hundreds of rocks and bushes feels at
    every reset. A hull that is not a closed, consistently wound, outward surface after
    the flip (qhull precision, degenerate input) takes trimesh's own repairing path.
    """
    pts = np.asarray(points, dtype=np.float64)
    try:
        hull = ConvexHull(pts, qhull_options="QbB Pp Qt")
    except QhullError:
        return _convex_trimesh(pts)
    vid = np.sort(hull.vertices)
    index = np.zeros(len(pts), dtype=np.int64)
    index[vid] = np.arange(len(vid))
    vertices = pts[vid]
    faces, closed = _outward_faces(vertices, index[hull.simplices], float(trimesh.util.TOL_ZERO))
    if not closed:
        return _convex_trimesh(pts)
    return vertices, faces


@numba.njit(cache=True, nogil=True)
def _outward_faces(vertices, faces, tol):
    """trimesh's clean-up of a qhull hull, compiled: the faces ``[F, 3]`` int64 (indices
    into ``vertices [V, 3]``) whose normal is longer than ``tol``, each wound so that its
    normal points away from the faces' area-weighted centroid; and whether they then
    form a closed, consistently wound surface (every directed edge once, its reverse
    once) of positive volume."""
    nf = faces.shape[0]
    cross = np.empty((nf, 3))
    centre = np.empty((nf, 3))
    norm = np.empty(nf)
    keep = np.empty(nf, np.int64)
    m = 0
    for k in range(nf):
        a, b, c = faces[k, 0], faces[k, 1], faces[k, 2]
        cx, cy, cz = triangle_cross(vertices, a, b, c)
        n = np.sqrt(cx * cx + cy * cy + cz * cz)
        if not n > tol:  # too small for a unit normal: trimesh drops it
            continue
        keep[m] = k
        cross[m, 0], cross[m, 1], cross[m, 2] = cx, cy, cz
        for d in range(3):
            centre[m, d] = (vertices[a, d] + vertices[b, d] + vertices[c, d]) / 3.0
        norm[m] = n
        m += 1
    total = 0.0
    centroid = np.zeros(3)
    for k in range(m):
        total += norm[k]
        for d in range(3):
            centroid[d] += centre[k, d] * norm[k]
    for d in range(3):
        centroid[d] /= max(total, 1e-300)
    out = np.empty((m, 3), np.int64)
    for k in range(m):
        f = keep[k]
        facing = 0.0
        for d in range(3):
            facing += cross[k, d] * (centre[k, d] - centroid[d])
        if facing < 0.0:
            out[k, 0], out[k, 1], out[k, 2] = faces[f, 2], faces[f, 1], faces[f, 0]
        else:
            out[k, 0], out[k, 1], out[k, 2] = faces[f, 0], faces[f, 1], faces[f, 2]
    return out, _closed_outward(vertices, out)


@numba.njit(cache=True, nogil=True)
def _closed_outward(vertices, faces):
    """Whether ``faces`` ``[F, 3]`` int64 form a closed, consistently wound surface
    (every directed edge once, its reverse once) enclosing a positive volume."""
    n = vertices.shape[0]
    nf = faces.shape[0]
    if nf < 4:
        return False
    key = np.empty(3 * nf, np.int64)
    reverse = np.empty(3 * nf, np.int64)
    for k in range(nf):
        for e in range(3):
            a, b = faces[k, e], faces[k, (e + 1) % 3]
            key[3 * k + e] = a * n + b
            reverse[3 * k + e] = b * n + a
    key = np.sort(key)
    for i in range(1, key.shape[0]):
        if key[i] == key[i - 1]:
            return False
    at = np.searchsorted(key, reverse)
    for i in range(reverse.shape[0]):
        if at[i] >= key.shape[0] or key[at[i]] != reverse[i]:
            return False
    volume = 0.0
    for k in range(nf):
        a, b, c = faces[k, 0], faces[k, 1], faces[k, 2]
        x0, x1, x2 = vertices[b, 0], vertices[b, 1], vertices[b, 2]
        y0, y1, y2 = vertices[c, 0], vertices[c, 1], vertices[c, 2]
        volume += (
            vertices[a, 0] * (x1 * y2 - x2 * y1)
            + vertices[a, 1] * (x2 * y0 - x0 * y2)
            + vertices[a, 2] * (x0 * y1 - x1 * y0)
        )
    return volume > 0.0


def _convex_trimesh(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_convex` through trimesh, which repairs the winding of a difficult hull."""
    hull = trimesh.convex.convex_hull(points)
    hull.fix_normals()
    return np.asarray(hull.vertices), np.asarray(hull.faces)


@functools.cache
def _icosphere() -> np.ndarray:
    """Vertices of the unit icosphere (one subdivision) that bushes and canopies start
    from, ``[42, 3]`` (read-only; built once)."""
    v = np.array(trimesh.creation.icosphere(subdivisions=1).vertices, dtype=np.float64)
    v.flags.writeable = False
    return v


def _rotz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_rock(name, x, y, diameter, yaw, terrain: Terrain, rng) -> SceneObject:
    """A random convex rock of about ``diameter`` metres, resting (slightly sunk) on the terrain."""
    axes = diameter / 2 * np.array([1.0, rng.uniform(0.6, 1.0), rng.uniform(0.4, 0.8)])
    dirs = rng.normal(size=(48, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pts = dirs * axes * rng.uniform(0.75, 1.0, (48, 1))
    vertices, faces = _convex(pts)
    v = vertices @ _rotz(yaw).T
    ground = terrain.height_at(x + v[:, 0], y + v[:, 1])
    sink = 0.2 * (v[:, 2].max() - v[:, 2].min())
    z = float(np.max(ground)) - float(v[:, 2].min()) - sink
    part = Part(name, SemanticClass.ROCK, v + [x, y, z], faces, collides=True)
    return SceneObject("rock", (x, y), [part])


def make_bush(name, x, y, diameter, yaw, terrain: Terrain, rng) -> SceneObject:
    """A convex, LiDAR-visible but non-colliding bush."""
    sphere = _icosphere()
    axes = diameter / 2 * np.array([1.0, rng.uniform(0.8, 1.0), rng.uniform(0.5, 0.8)])
    pts = sphere * axes * rng.uniform(0.85, 1.0, (len(sphere), 1))
    vertices, faces = _convex(pts)
    v = vertices @ _rotz(yaw).T
    ground = float(terrain.height_at(x, y))
    z = ground - float(v[:, 2].min()) - 0.05
    part = Part(name, SemanticClass.BUSH, v + [x, y, z], faces, collides=False)
    return SceneObject("bush", (x, y), [part])


def make_tree(name, x, y, trunk_radius, canopy_radius, canopy_base, terrain, rng) -> SceneObject:
    """A tree: a colliding cylindrical trunk and a non-colliding ellipsoidal canopy."""
    ground = float(terrain.height_at(x, y))
    canopy_half_h = 0.7 * canopy_radius
    trunk_top = canopy_base + canopy_half_h
    trunk_bottom = -0.3
    height = trunk_top - trunk_bottom
    cyl = trimesh.creation.cylinder(radius=trunk_radius, height=height, sections=TRUNK_SECTIONS)
    cz = ground + trunk_bottom + height / 2
    trunk = Part(
        f"{name}_trunk",
        SemanticClass.TREE_TRUNK,
        cyl.vertices + [x, y, cz],
        cyl.faces.copy(),
        collides=True,
        cylinder=(trunk_radius, height / 2, x, y, cz),
    )
    sphere = _icosphere()
    axes = np.array([canopy_radius, canopy_radius * rng.uniform(0.8, 1.0), canopy_half_h])
    v, faces = _convex(sphere * axes * rng.uniform(0.9, 1.0, (len(sphere), 1)))
    v = v + [x, y, ground + canopy_base - v[:, 2].min()]
    canopy = Part(f"{name}_canopy", SemanticClass.TREE_CANOPY, v, faces, collides=False)
    return SceneObject("tree", (x, y), [trunk, canopy])


class ObjectField:
    """All scene objects of a world, generated from an :class:`ObjectsConfig`."""

    def __init__(self, objects: list[SceneObject]) -> None:
        self.objects = objects

    @property
    def parts(self) -> list[Part]:
        return [p for o in self.objects for p in o.parts]

    @property
    def part_instances(self) -> np.ndarray:
        """``[P]`` int64 instance id of each part of :attr:`parts`: its object's index + 1
        (a tree's trunk and canopy share one)."""
        return np.array([i + 1 for i, o in enumerate(self.objects) for _ in o.parts], np.int64)

    @classmethod
    def from_config(
        cls,
        config: ObjectsConfig,
        terrain: Terrain,
        rng: np.random.Generator,
        keep_clear: list[tuple[float, float, float]],
    ) -> ObjectField:
        """Seeded placement with a minimum spacing, clear of the ``(x, y, r)`` discs given."""
        placed: list[SceneObject] = []
        explicit = list(config.placed)
        for row in config.rows:
            explicit += [
                PlacedObject(kind=row.kind, position=p, size=row.size) for p in row.positions()
            ]
        for i, spec in enumerate(explicit):
            placed.append(_make_placed(i, spec, terrain, config, rng))
        occupied = [(o.position[0], o.position[1], o.radius) for o in placed]
        clear = list(keep_clear)
        xmin, ymin, xmax, ymax = terrain.bounds
        margin = 2.0
        if config.region is not None:
            rx0, ry0, rx1, ry1 = config.region
            xmin, ymin = max(xmin, rx0), max(ymin, ry0)
            xmax, ymax = min(xmax, rx1), min(ymax, ry1)
            margin = 0.0
        if xmax - xmin <= 2 * margin or ymax - ymin <= 2 * margin:
            raise ValueError(f"objects.region {config.region} leaves no room to place objects")

        def free(x, y, r):
            for cx, cy, cr in clear:
                if math.hypot(x - cx, y - cy) < cr + r:
                    return False
            for ox, oy, orad in occupied:
                if math.hypot(x - ox, y - oy) < orad + r + config.min_spacing:
                    return False
            return True

        def scatter(prefix, count, make, region):
            x0, y0, x1, y1 = region
            made = 0
            for _ in range(count):
                for _attempt in range(30):
                    x = float(rng.uniform(x0, x1))
                    y = float(rng.uniform(y0, y1))
                    obj = make(f"{prefix}_{made}", x, y)
                    if free(x, y, obj.radius):
                        placed.append(obj)
                        occupied.append((x, y, obj.radius))
                        made += 1
                        break

        def log_uniform(lo, hi):
            return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))

        def yaw():
            return float(rng.uniform(-math.pi, math.pi))

        trees = config.trees

        def maker(kind, size):
            if kind == "rock":
                return lambda name, x, y: make_rock(name, x, y, size(), yaw(), terrain, rng)
            if kind == "bush":
                return lambda name, x, y: make_bush(name, x, y, size(), yaw(), terrain, rng)
            return lambda name, x, y: make_tree(
                name,
                x,
                y,
                size() / 2,
                float(rng.uniform(trees.canopy_radius_min, trees.canopy_radius_max)),
                trees.canopy_base,
                terrain,
                rng,
            )

        for k, fld in enumerate(config.fields):
            fx0, fy0, fx1, fy1 = fld.region
            count = round(fld.density * (fx1 - fx0) * (fy1 - fy0) / 100.0)
            size = (lambda lo, hi: lambda: float(rng.uniform(lo, hi)))(fld.size_min, fld.size_max)
            scatter(f"field{k}_{fld.kind}", count, maker(fld.kind, size), fld.region)

        area = (xmin + margin, ymin + margin, xmax - margin, ymax - margin)
        rocks, bushes = config.rocks, config.bushes
        scatter(
            "tree",
            trees.count,
            maker(
                "tree",
                lambda: 2 * float(rng.uniform(trees.trunk_radius_min, trees.trunk_radius_max)),
            ),
            area,
        )
        scatter(
            "rock",
            rocks.count,
            maker("rock", lambda: log_uniform(rocks.size_min, rocks.size_max)),
            area,
        )
        scatter(
            "bush",
            bushes.count,
            maker("bush", lambda: log_uniform(bushes.size_min, bushes.size_max)),
            area,
        )
        return cls(placed)

    def add_to_spec(self, spec: mujoco.MjSpec) -> None:
        """Add every part as a static world geom; keeps the geom handle on each part."""
        for part in self.parts:
            rgba = [*(np.array(CLASS_TABLE[part.label].color) / 255.0), 1.0]
            geom = spec.worldbody.add_geom()
            geom.name = part.name
            if part.cylinder is not None:
                radius, half_h, cx, cy, cz = part.cylinder
                geom.type = mujoco.mjtGeom.mjGEOM_CYLINDER
                geom.size = [radius, half_h, 0.0]
                geom.pos = [cx, cy, cz]
            else:
                mesh = spec.add_mesh()
                mesh.name = f"{part.name}_mesh"
                mesh.uservert = part.vertices_world.astype(np.float32).ravel().tolist()
                mesh.userface = part.faces.astype(np.int32).ravel().tolist()
                geom.type = mujoco.mjtGeom.mjGEOM_MESH
                geom.meshname = mesh.name
            geom.rgba = rgba
            if part.collides:
                geom.group = GROUP_SOLID
                geom.contype = 1
                geom.conaffinity = 1
            else:
                geom.group = GROUP_SOFT
                geom.contype = 0
                geom.conaffinity = 0
            part.geom = geom


def _make_placed(i: int, spec: PlacedObject, terrain, config: ObjectsConfig, rng) -> SceneObject:
    x, y = spec.position
    name = f"placed_{spec.kind}_{i}"
    if spec.kind == "rock":
        return make_rock(name, x, y, spec.size, spec.yaw, terrain, rng)
    if spec.kind == "bush":
        return make_bush(name, x, y, spec.size, spec.yaw, terrain, rng)
    trees = config.trees
    return make_tree(
        name,
        x,
        y,
        spec.size / 2,
        0.5 * (trees.canopy_radius_min + trees.canopy_radius_max),
        trees.canopy_base,
        terrain,
        rng,
    )
