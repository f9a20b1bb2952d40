"""Ray-cast semantic LiDAR with range noise, dropout and porous vegetation.

Two interchangeable ray-casting backends see the same geometry:

* ``"embree"`` (default): Intel Embree through ``embreex`` on one static triangle mesh of
  the terrain and every object. Fast: millions of rays per second on one core.
* ``"mujoco"``: MuJoCo's own ``mj_multiRay`` on the compiled model, masked to the
  LiDAR-visible geom groups. Slow on large heightfields; kept as the reference.

The sensor frame is FLU (x forward, y left, z up) at the ``lidar`` site. Beams are
ordered channel-major: ``ranges[channel, column]``, channel 0 the lowest elevation,
column 0 at azimuth 0 (straight ahead), azimuth increasing counter-clockwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numba
import numpy as np

from sim.config import LidarConfig
from sim.semantics import NUM_CLASSES, SemanticClass

RESUME_EPS = 1e-3
"""Distance (metres) a beam is advanced past a porous surface before it is cast again."""
MAX_PASSES = 8
"""Most porous surfaces one beam may pass through."""


@dataclass(frozen=True)
class LidarPattern:
    """Beam pattern of a spinning (or planar) LiDAR.

    Attributes:
        name: Preset name or ``"custom"``.
        elevations: ``[C]`` channel elevation angles, radians, ascending.
        azimuths: ``[H]`` column azimuth angles, radians.
        max_range: Maximum range, metres.
    """

    name: str
    elevations: np.ndarray
    azimuths: np.ndarray
    max_range: float

    @property
    def shape(self) -> tuple[int, int]:
        return (len(self.elevations), len(self.azimuths))

    @property
    def num_rays(self) -> int:
        return len(self.elevations) * len(self.azimuths)

    def directions_sensor(self) -> np.ndarray:
        """``[C*H, 3]`` unit beam directions in the sensor frame, channel-major."""
        el = self.elevations[:, None]
        az = self.azimuths[None, :]
        d = np.stack(
            [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el) * np.ones_like(az)],
            axis=-1,
        )
        return d.reshape(-1, 3)


PRESETS: dict[str, tuple[int, int, float, float, float]] = {
    # name: (channels, columns, elevation min [deg], elevation max [deg], max range [m])
    "vlp16": (16, 1800, -15.0, 15.0, 100.0),
    "hdl32": (32, 2048, -30.67, 10.67, 100.0),
    "os1_64": (64, 1024, -22.5, 22.5, 120.0),
    "planar": (1, 720, 0.0, 0.0, 30.0),
}


def make_pattern(
    preset: str = "vlp16",
    *,
    channels: int | None = None,
    columns: int | None = None,
    elevation_min_deg: float | None = None,
    elevation_max_deg: float | None = None,
    max_range: float | None = None,
) -> LidarPattern:
    """A preset pattern, with any of its parameters overridden (a custom pattern).

    Raises:
        ValueError: unknown preset, or an inconsistent elevation range.
    """
    if preset not in PRESETS:
        raise ValueError(f"lidar.preset {preset!r} is not one of {sorted(PRESETS)}")
    c, h, lo, hi, rng = PRESETS[preset]
    c = channels or c
    h = columns or h
    lo = lo if elevation_min_deg is None else elevation_min_deg
    hi = hi if elevation_max_deg is None else elevation_max_deg
    rng = max_range or rng
    if hi < lo:
        raise ValueError(f"lidar.elevation_max_deg ({hi}) must be >= elevation_min_deg ({lo})")
    if c > 1 and hi == lo:
        raise ValueError(f"lidar with {c} channels needs elevation_max_deg > elevation_min_deg")
    elevations = np.radians(np.linspace(lo, hi, c)) if c > 1 else np.radians([lo])
    azimuths = np.arange(h) * (2 * math.pi / h)
    custom = any(
        v is not None for v in (channels, columns, elevation_min_deg, elevation_max_deg, max_range)
    )
    return LidarPattern("custom" if custom else preset, elevations, azimuths, float(rng))


def pattern_from_config(config: LidarConfig) -> LidarPattern:
    """The beam pattern of a LiDAR config section (preset plus any overrides)."""
    return make_pattern(
        config.preset,
        channels=config.channels,
        columns=config.columns,
        elevation_min_deg=config.elevation_min_deg,
        elevation_max_deg=config.elevation_max_deg,
        max_range=config.max_range,
    )


@dataclass
class LidarScan:
    """One LiDAR sweep (all beams cast from one sensor pose).

    Attributes:
        ranges: ``[C, H]`` float32 range per beam, metres; ``inf`` where no return.
        hit: ``[C, H]`` bool: the beam returned. A no-return is never a point.
        labels: ``[C, H]`` uint8 semantic label per beam (``NONE`` where no return).
        points_sensor: ``[M, 3]`` float32 returns in the sensor frame (FLU), metres.
        points_world: ``[M, 3]`` float32 returns in the world frame (ENU), metres.
        point_labels: ``[M]`` uint8 labels of the returns.
        origin_world: ``[3]`` sensor position, world, metres.
        quat_world: ``[4]`` sensor orientation, wxyz, world from sensor.
        directions_world: ``[C*H, 3]`` float32 unit beam directions, world frame.
        max_range: The sensor's maximum range, metres.
    """

    ranges: np.ndarray
    hit: np.ndarray
    labels: np.ndarray
    points_sensor: np.ndarray
    points_world: np.ndarray
    point_labels: np.ndarray
    origin_world: np.ndarray
    quat_world: np.ndarray
    directions_world: np.ndarray
    max_range: float

    def beam_endpoints_world(self, max_range: float | None = None):
        """Every beam's endpoint for map updates: ``(points [C*H, 3], hit [C*H])``.

        Returns sit at their range; no-returns are placed at ``max_range`` along the beam
        (to clear space) and flagged ``hit=False``.
        """
        rmax = self.max_range if max_range is None else float(max_range)
        hit = self.hit.ravel()
        r = np.where(hit, self.ranges.ravel(), rmax).astype(np.float32)
        pts = self.origin_world.astype(np.float32) + self.directions_world * r[:, None]
        return pts, hit


class ConvexParts:
    """Face planes of the convex object parts, to find where a beam leaves a part it entered.

    Args:
        meshes: ``[(vertices [V, 3], faces [F, 3]), ...]`` per part, world frame, outward
            winding; part ``k`` is the ``k``-th mesh.
    """

    def __init__(self, meshes) -> None:
        normals, offsets, start, end = [], [], [], []
        count = 0
        for vertices, faces in meshes:
            n, d = _planes(vertices, faces)
            normals.append(n)
            offsets.append(d)
            start.append(count)
            count += len(faces)
            end.append(count)
        self.normals = np.concatenate(normals) if normals else np.zeros((0, 3))
        self.offsets = np.concatenate(offsets) if offsets else np.zeros(0)
        self.start = np.array(start, dtype=np.int64)
        self.end = np.array(end, dtype=np.int64)

    def exit_distance(self, part: np.ndarray, points: np.ndarray, dirs: np.ndarray):
        """Distance (metres) along ``dirs`` from ``points`` (on or in part ``part``) to the
        part's far side."""
        return _exit_distance(
            np.asarray(part, dtype=np.int64),
            np.ascontiguousarray(points, dtype=np.float64),
            np.ascontiguousarray(dirs, dtype=np.float64),
            self.normals,
            self.offsets,
            self.start,
            self.end,
        )


def _planes(vertices, faces):
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    a = v[f[:, 0]]
    n = np.cross(v[f[:, 1]] - a, v[f[:, 2]] - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    return n, np.einsum("ij,ij->i", n, a)


@numba.njit(cache=True, nogil=True)
def _exit_distance(part, points, dirs, normals, offsets, start, end):
    out = np.zeros(part.shape[0])
    for i in range(part.shape[0]):
        k = part[i]
        tmin = np.inf
        for f in range(start[k], end[k]):
            nd = (
                normals[f, 0] * dirs[i, 0] + normals[f, 1] * dirs[i, 1] + normals[f, 2] * dirs[i, 2]
            )
            if nd > 1e-12:
                no = (
                    normals[f, 0] * points[i, 0]
                    + normals[f, 1] * points[i, 1]
                    + normals[f, 2] * points[i, 2]
                )
                t = (offsets[f] - no) / nd
                if t < tmin:
                    tmin = t
        out[i] = max(tmin, 0.0) if tmin < np.inf else 0.0
    return out


class EmbreeCaster:
    """First-hit ray casting on a static triangle mesh with Embree.

    Args:
        vertices: ``[V, 3]`` world-frame vertices, metres.
        faces: ``[F, 3]`` triangle indices.
        face_labels: ``[F]`` uint8 semantic label per triangle.
        surface_label_fn: Optional ``f(x, y) -> labels`` that relabels TERRAIN hits (mud,
            water patches painted on the terrain).
        face_part: Optional ``[F]`` convex part index per triangle (-1: not a part).
    """

    name = "embree"

    def __init__(self, vertices, faces, face_labels, surface_label_fn=None, face_part=None) -> None:
        from embreex import mesh_construction, rtcore_scene

        self._scene = rtcore_scene.EmbreeScene()
        self._mesh = mesh_construction.TriangleMesh(
            self._scene,
            np.ascontiguousarray(vertices, dtype=np.float32),
            np.ascontiguousarray(faces, dtype=np.int32),
        )
        self.face_labels = np.asarray(face_labels, dtype=np.uint8)
        self.surface_label_fn = surface_label_fn
        self._normals, self._offsets = _planes(vertices, faces)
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
        prim = self._scene.run(
            origins, dirs, dists=np.ascontiguousarray(tmax, dtype=np.float32), query="INTERSECT"
        )
        return _resolve_hits(
            prim, origins, dirs, self._normals, self._offsets, self.face_labels, self.face_part
        )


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
        nd = 0.0
        no = 0.0
        for k in range(3):
            nd += normals[p, k] * dirs[i, k]
            no += normals[p, k] * origins[i, k]
        dist[i] = (offsets[p] - no) / nd if nd != 0.0 else 0.0
        labels[i] = face_labels[p]
        back[i] = nd > 0.0
    return dist, labels, back, part


class MujocoCaster:
    """First-hit ray casting with MuJoCo's ``mj_multiRay`` / ``mj_ray`` (reference backend).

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


@numba.njit(cache=True, nogil=True)
def _finalize(ranges, hit_idx, noise, dirs_sensor, dirs_world, origin, min_range, max_range):
    """Noisy ranges (inf where no return), the kept beam indices and their points."""
    n = ranges.shape[0]
    m = hit_idx.shape[0]
    out = np.full(n, np.inf, dtype=np.float32)
    kept = np.empty(m, dtype=np.int64)
    count = 0
    for k in range(m):
        i = hit_idx[k]
        r = ranges[i] + noise[k]
        if r < min_range or r > max_range:
            continue
        out[i] = r
        kept[count] = i
        count += 1
    points_sensor = np.empty((count, 3), dtype=np.float32)
    points_world = np.empty((count, 3), dtype=np.float32)
    for c in range(count):
        i = kept[c]
        r = out[i]
        for j in range(3):
            points_sensor[c, j] = dirs_sensor[i, j] * r
            points_world[c, j] = origin[j] + dirs_world[i, j] * r
    return out, points_sensor, points_world, kept[:count]


def relabel_surface(labels: np.ndarray, points_world: np.ndarray, fn) -> np.ndarray:
    """Replace TERRAIN labels by the surface label painted at the hit point (mud, water)."""
    if fn is None:
        return labels
    terrain = labels == SemanticClass.TERRAIN
    if np.any(terrain):
        labels = labels.copy()
        labels[terrain] = fn(points_world[terrain, 0], points_world[terrain, 1])
    return labels


class Lidar:
    """A simulated LiDAR: pattern, noise model and a ray-casting backend.

    | parameter | default | unit |
    |---|---|---|
    | range noise sigma | 0.02 | m |
    | dropout | 0.0 | probability per beam |
    | bush porosity | 0.5 | probability to pass a bush/canopy |
    | min range | 0.3 | m |

    Args:
        pattern: Beam pattern.
        caster: Ray-casting backend (an object with ``cast(origins, dirs, tmax)``).
        range_noise: Gaussian range noise sigma, metres.
        dropout: Probability a beam returns nothing.
        porosity: ``[NUM_CLASSES]`` probability per label that a beam passes through.
        min_range: Returns closer than this are dropped, metres.
        rng: Seeded generator for noise, dropout and porosity.
        convex: Planes of the convex parts: a beam passing a porous part jumps straight to
            its far side (otherwise it is cast again and leaves through the back face).
    """

    def __init__(
        self,
        pattern: LidarPattern,
        caster,
        *,
        range_noise: float = 0.02,
        dropout: float = 0.0,
        porosity: np.ndarray | None = None,
        min_range: float = 0.3,
        rng: np.random.Generator | None = None,
        convex: ConvexParts | None = None,
    ) -> None:
        if range_noise < 0:
            raise ValueError(f"range_noise must be >= 0, got {range_noise}")
        if not 0.0 <= dropout <= 1.0:
            raise ValueError(f"dropout must be in [0, 1], got {dropout}")
        self.pattern = pattern
        self.caster = caster
        self.range_noise = float(range_noise)
        self.dropout = float(dropout)
        self.porosity = np.zeros(NUM_CLASSES) if porosity is None else np.asarray(porosity, float)
        if self.porosity.shape != (NUM_CLASSES,) or np.any(
            (self.porosity < 0) | (self.porosity > 1)
        ):
            raise ValueError(f"porosity must be [{NUM_CLASSES}] probabilities, got {porosity!r}")
        self.min_range = float(min_range)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.convex = convex
        self._dirs_sensor = pattern.directions_sensor().astype(np.float32)

    @staticmethod
    def porosity_from_config(config: LidarConfig) -> np.ndarray:
        p = np.zeros(NUM_CLASSES)
        p[SemanticClass.BUSH] = config.bush_porosity
        p[SemanticClass.TREE_CANOPY] = config.bush_porosity
        return p

    def scan(self, origin_world: np.ndarray, quat_world: np.ndarray) -> LidarScan:
        """Cast every beam from the sensor pose.

        Args:
            origin_world: ``[3]`` sensor position, world frame, metres.
            quat_world: ``[4]`` sensor orientation, wxyz, world from sensor.
        """
        origin_world = np.asarray(origin_world, dtype=np.float64)
        quat_world = np.asarray(quat_world, dtype=np.float64)
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, quat_world)
        dirs_world = self._dirs_sensor @ rot.reshape(3, 3).T.astype(np.float32)
        n = len(dirs_world)
        rmax = self.pattern.max_range
        origin32 = origin_world.astype(np.float32)
        origins = np.broadcast_to(origin32, (n, 3))
        ranges, labels, back, part = self.caster.cast_parts(
            origins, dirs_world, np.full(n, rmax, np.float32)
        )

        # Porous surfaces: a beam entering one passes with the label's probability (one
        # draw per entry) and goes on from the part's far side; a beam that finds itself
        # inside (a back-face hit) always goes on. Only re-cast beams can meet another one.
        active = np.flatnonzero(self.porosity[labels] > 0)  # only hits carry a porous label
        for _ in range(MAX_PASSES):
            if len(active) == 0:
                break
            go = back[active].copy()
            front = np.flatnonzero(~go)
            go[front] = self.rng.random(len(front)) < self.porosity[labels[active[front]]]
            idx = active[go]
            if len(idx) == 0:
                break
            start = ranges[idx] + RESUME_EPS
            if self.convex is not None:
                convex = np.flatnonzero(part[idx] >= 0)
                ci = idx[convex]
                entry = origin_world + dirs_world[ci] * ranges[ci, None]
                start[convex] += self.convex.exit_distance(part[ci], entry, dirs_world[ci])
            o2 = origin32 + dirs_world[idx] * start[:, None].astype(np.float32)
            remaining = np.maximum(rmax - start, 0.0).astype(np.float32)
            d2, l2, b2, p2 = self.caster.cast_parts(o2, dirs_world[idx], remaining)
            ranges[idx] = start + d2
            labels[idx] = l2
            back[idx] = b2
            part[idx] = p2
            active = idx[self.porosity[l2] > 0]

        hit = np.isfinite(ranges)
        if self.dropout > 0:
            hit &= self.rng.random(n) >= self.dropout
        hit_idx = np.flatnonzero(hit)
        noise = self.rng.standard_normal(len(hit_idx), dtype=np.float32) * np.float32(
            self.range_noise
        )
        ranges, points_sensor, points_world, hit_idx = _finalize(
            ranges,
            hit_idx,
            noise,
            self._dirs_sensor,
            dirs_world,
            origin32,
            self.min_range,
            rmax,
        )
        hit = np.zeros(n, dtype=bool)
        hit[hit_idx] = True
        point_labels = relabel_surface(labels[hit_idx], points_world, self.caster.surface_label_fn)
        labels = np.zeros(n, dtype=np.uint8)
        labels[hit_idx] = point_labels
        shape = self.pattern.shape
        return LidarScan(
            ranges=ranges.reshape(shape),
            hit=hit.reshape(shape),
            labels=labels.reshape(shape),
            points_sensor=points_sensor,
            points_world=points_world,
            point_labels=point_labels,
            origin_world=origin_world.copy(),
            quat_world=quat_world.copy(),
            directions_world=dirs_world,
            max_range=rmax,
        )
