"""Ray-cast semantic LiDAR: beam pattern, porous vegetation, dropout, range noise.

The sensor model (:class:`Lidar`) casts its beams through any
:class:`~offroad.sim.casters.Caster` (the backends live in :mod:`offroad.sim.casters`):
it rotates the pattern into the world, lets beams pass porous surfaces (bushes,
canopies) with their label's probability and goes on from the part's far side, drops
beams out, adds range noise and returns a :class:`LidarScan`.

The sensor frame is FLU (x forward, y left, z up) at the ``lidar`` site. Beams are
ordered channel-major: ``ranges[channel, column]``, channel 0 the lowest elevation,
column 0 at azimuth 0 (straight ahead), azimuth increasing counter-clockwise.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import mujoco
import numba
import numpy as np

from offroad.mapping.sweep import beam_directions, quat_to_matrices
from offroad.sim.casters import BeamHits, Caster, ConvexParts
from offroad.sim.config import LidarConfig
from offroad.sim.semantics import NUM_CLASSES, SemanticClass
from offroad.sim.terrain import SurfaceLabelMap

RESUME_EPS = 1e-3
"""Distance (metres) a beam is advanced past a porous surface before it is cast again."""
MAX_PASSES = 8
"""Most porous surfaces one beam may pass through."""
TERRAIN_LABEL = int(SemanticClass.TERRAIN)
#: The terrain's painted labels (:class:`~offroad.sim.terrain.SurfaceLabelMap`) for the
#: kernels: world ``x0``, ``y0`` of sample ``(0, 0)`` and spacing ``res`` (float64
#: metres), ``labels`` ``[nx, ny]`` uint8 (``[0, 0]``: none).
SurfaceRaster = namedtuple("SurfaceRaster", ["x0", "y0", "res", "labels"])

_NO_SURFACE = SurfaceLabelMap((0.0, 0.0), 1.0, np.zeros((0, 0), dtype=np.uint8))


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

    def directions_sensor(self, dtype: np.dtype = np.float64) -> np.ndarray:
        """``[C*H, 3]`` unit beam directions in the sensor frame, channel-major."""
        return beam_directions(self.elevations, self.azimuths, dtype)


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
        parts: ``[C, H]`` int64 index of the object part each beam returned from (into
            ``GroundTruth.parts``); -1 for the terrain and no-returns.
        points_undistorted: For a sweep cast while moving (:meth:`Lidar.scan_sweep`):
            ``[M, 3]`` float32 the returns in the sensor frame at the reference pose
            (``origin_world``, ``quat_world``: the sweep's end), where ``points_sensor``
            holds them raw, each in the sensor frame at its column's time; else None.
        column_origins_world, column_quats_world: For such a sweep, ``[H, 3]`` and
            ``[H, 4]`` the sensor pose of each column (world, wxyz); else None.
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
    parts: np.ndarray | None = None
    points_undistorted: np.ndarray | None = None
    column_origins_world: np.ndarray | None = None
    column_quats_world: np.ndarray | None = None

    @property
    def moving(self) -> bool:
        """Whether each column was cast from its own pose (:meth:`Lidar.scan_sweep`)."""
        return self.column_origins_world is not None

    def beams_in_reference_frame(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Every beam in the sensor frame at the reference pose (``origin_world``,
        ``quat_world``): ``(directions [C*H, 3] float32, origins)``, the unit directions
        and, for a sweep taken while moving, ``[C*H, 3]`` float64 the sensor's position
        when each beam was fired (None for a scan from one pose: its beams all start at
        the frame's origin). Beams are in the order of ``ranges.ravel()``."""
        rot_ref = quat_to_matrices(self.quat_world[None])[0]
        columns = self.column_origins_world if self.moving else self.origin_world[None]
        directions, origins = _to_reference_frame(
            self.directions_world, columns, self.origin_world, rot_ref
        )
        return directions, origins if self.moving else None

    def beam_origins_world(self) -> np.ndarray | None:
        """For a sweep taken while moving, ``[C*H, 3]`` float64 the sensor's position
        when each beam was fired, world frame, metres, in the order of
        ``ranges.ravel()``; None for a scan from one pose (every beam starts at
        ``origin_world``)."""
        if not self.moving:
            return None
        return np.tile(self.column_origins_world, (self.ranges.shape[0], 1))

    def beam_endpoints_world(self, max_range: float | None = None):
        """Every beam's endpoint for map updates: ``(points [C*H, 3], hit [C*H])``.

        Returns sit at their range; no-returns are placed at ``max_range`` along the beam
        (to clear space) and flagged ``hit=False``.
        """
        rmax = self.max_range if max_range is None else float(max_range)
        hit = self.hit.ravel()
        if self.moving:
            origins = self.beam_origins_world().astype(np.float32)
            r = np.where(hit, self.ranges.ravel(), np.float32(rmax)).astype(np.float32)
            return origins + self.directions_world * r[:, None], hit
        pts = _endpoints(
            self.origin_world.astype(np.float32),
            self.directions_world,
            self.ranges.ravel(),
            hit,
            np.float32(rmax),
        )
        return pts, hit


@numba.njit(cache=True, nogil=True)
def _to_reference_frame(dirs_world, columns_world, origin_world, rot):
    """Beams in the reference sensor frame (``rot``: world from that frame, at
    ``origin_world``): ``(directions [N, 3] float32, origins [N, 3] float64)``, beam
    ``k`` fired from ``columns_world[k % H]`` (``H`` rows; one row: every beam from
    there). ``rot.T @ v`` per row, in a fixed order of float64 operations."""
    n = dirs_world.shape[0]
    h = columns_world.shape[0]
    directions = np.empty((n, 3), np.float32)
    origins = np.empty((n, 3))
    for k in range(n):
        c = k % h
        dx = np.float64(dirs_world[k, 0])
        dy = np.float64(dirs_world[k, 1])
        dz = np.float64(dirs_world[k, 2])
        ox = columns_world[c, 0] - origin_world[0]
        oy = columns_world[c, 1] - origin_world[1]
        oz = columns_world[c, 2] - origin_world[2]
        for j in range(3):
            directions[k, j] = dx * rot[0, j] + dy * rot[1, j] + dz * rot[2, j]
            origins[k, j] = ox * rot[0, j] + oy * rot[1, j] + oz * rot[2, j]
    return directions, origins


@numba.njit(cache=True, nogil=True)
def _endpoints(origin, dirs, ranges, hit, rmax):
    """``origin + dirs * r`` per beam in float32, ``r`` the range or ``rmax`` if no return."""
    n = dirs.shape[0]
    out = np.empty((n, 3), dtype=np.float32)
    for i in range(n):
        r = ranges[i] if hit[i] else rmax
        for j in range(3):
            out[i, j] = origin[j] + dirs[i, j] * r
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _exit_t(k, p, d, planes):
    """Distance along ``d`` from ``p`` (on or in convex part ``k``) to the part's far side.

    Args:
        k: Index of the part.
        p, d: ``(x, y, z)`` point (metres, world frame) and unit direction.
        planes: :data:`PartPlanes`.
    """
    px, py, pz = p
    dx, dy, dz = d
    normals, offsets, start, end = planes
    # The exit plane is the one with the least t = num / nd over the planes the beam
    # leaves through (nd > 0); compared as num * best_nd < best_num * nd, one division.
    best_num = np.inf
    best_nd = 1.0
    for f in range(start[k], end[k]):
        nd = normals[f, 0] * dx + normals[f, 1] * dy + normals[f, 2] * dz
        if nd > 1e-12:
            num = offsets[f] - (normals[f, 0] * px + normals[f, 1] * py + normals[f, 2] * pz)
            if num * best_nd < best_num * nd:
                best_num = num
                best_nd = nd
    return max(best_num / best_nd, 0.0) if best_num < np.inf else 0.0


@numba.njit(cache=True, nogil=True)
def _beams_world(dirs_sensor, rot, origin, max_range):
    """World beam directions ``[N, 3]``, per-beam origins ``[N, 3]`` and ``tmax [N]`` (float32)."""
    n = dirs_sensor.shape[0]
    dirs = np.empty((n, 3), dtype=np.float32)
    origins = np.empty((n, 3), dtype=np.float32)
    tmax = np.full(n, max_range, dtype=np.float32)
    ox, oy, oz = np.float32(origin[0]), np.float32(origin[1]), np.float32(origin[2])
    for i in range(n):
        sx, sy, sz = dirs_sensor[i, 0], dirs_sensor[i, 1], dirs_sensor[i, 2]
        dirs[i, 0] = rot[0, 0] * sx + rot[0, 1] * sy + rot[0, 2] * sz
        dirs[i, 1] = rot[1, 0] * sx + rot[1, 1] * sy + rot[1, 2] * sz
        dirs[i, 2] = rot[2, 0] * sx + rot[2, 1] * sy + rot[2, 2] * sz
        origins[i, 0] = ox
        origins[i, 1] = oy
        origins[i, 2] = oz
    return dirs, origins, tmax


def _column_rotations(quats_world: np.ndarray) -> np.ndarray:
    """``[H, 3, 3]`` rotation of each column's wxyz quaternion. The last column (the
    reference pose) takes MuJoCo's conversion (``mju_quat2Mat``, which :meth:`Lidar.scan`
    uses); where every column has the same quaternion (a still sensor), that one
    conversion serves them all, so the sweep is cast exactly as :meth:`Lidar.scan` casts
    it."""
    one = np.empty(9)
    mujoco.mju_quat2Mat(one, quats_world[-1])
    if np.all(quats_world == quats_world[-1]):
        return np.ascontiguousarray(np.broadcast_to(one.reshape(3, 3), (len(quats_world), 3, 3)))
    rots = quat_to_matrices(quats_world)
    rots[-1] = one.reshape(3, 3)  # the reference column: exactly MuJoCo's
    return rots


@numba.njit(cache=True, nogil=True)
def _beams_world_sweep(dirs_sensor, rots, origins_world, max_range):
    """:func:`_beams_world` with a pose per column: beam ``i`` (column ``i % H``) is turned
    by ``rots[i % H]`` and starts at ``origins_world[i % H]``."""
    n = dirs_sensor.shape[0]
    h = rots.shape[0]
    dirs = np.empty((n, 3), dtype=np.float32)
    origins = np.empty((n, 3), dtype=np.float32)
    tmax = np.full(n, max_range, dtype=np.float32)
    for i in range(n):
        c = i % h
        sx, sy, sz = dirs_sensor[i, 0], dirs_sensor[i, 1], dirs_sensor[i, 2]
        for j in range(3):
            dirs[i, j] = rots[c, j, 0] * sx + rots[c, j, 1] * sy + rots[c, j, 2] * sz
            origins[i, j] = np.float32(origins_world[c, j])
    return dirs, origins, tmax


def _relative_poses(rots, origins_world, quats_world):
    """Each column's sensor pose in the reference (last column's) sensor frame:
    ``(R [H, 3, 3], t [H, 3])``, exactly the identity where a column's pose is the
    reference's."""
    ref_rot, ref_o, ref_q = rots[-1], origins_world[-1], quats_world[-1]
    rel_rot = np.einsum("ji,cjk->cik", ref_rot, rots)
    rel_t = (origins_world - ref_o) @ ref_rot
    same = np.all(quats_world == ref_q, axis=1) & np.all(origins_world == ref_o, axis=1)
    rel_rot[same] = np.eye(3)
    rel_t[same] = 0.0
    return np.ascontiguousarray(rel_rot), np.ascontiguousarray(rel_t)


@numba.njit(cache=True, nogil=True)
def _undistort(points_sensor, columns, rel_rot, rel_t):
    """``[M, 3]`` float32 raw sensor-frame points (point ``k`` in column ``columns[k]``)
    moved into the reference sensor frame: ``rel_rot[c] @ p + rel_t[c]``."""
    m = points_sensor.shape[0]
    out = np.empty((m, 3), dtype=np.float32)
    for k in range(m):
        c = columns[k]
        x = np.float64(points_sensor[k, 0])
        y = np.float64(points_sensor[k, 1])
        z = np.float64(points_sensor[k, 2])
        for j in range(3):
            out[k, j] = (
                rel_rot[c, j, 0] * x + rel_rot[c, j, 1] * y + rel_rot[c, j, 2] * z + rel_t[c, j]
            )
    return out


@numba.njit(cache=True, nogil=True)
def _porous_hits(labels, porosity):
    """Indices of the beams whose current hit carries a porous label."""
    out = np.empty(labels.shape[0], dtype=np.int64)
    count = 0
    for i in range(labels.shape[0]):
        if porosity[labels[i]] > 0.0:
            out[count] = i
            count += 1
    return out[:count]


@numba.njit(cache=True, nogil=True)
def _pass_through(active, draws, hits, porosity, dirs, origins, max_range, planes):
    """The porous hits a beam passes, and where each such beam is cast again.

    A beam passes a front-face hit when its draw is below the label's porosity, and always
    passes a back-face hit (it was inside). It resumes just past the far side of the
    convex part it entered (no parts: just past the surface).

    Args:
        active: ``[M]`` int64 beams whose hit is porous.
        draws: ``[M]`` uniform draws in [0, 1), one per active beam.
        hits: :data:`BeamHits` of every beam.
        porosity: ``[labels]`` float64 pass probability per label.
        dirs: ``[N, 3]`` float32 beam directions, world frame.
        origins: ``[K, 3]`` float64 sensor origin, world frame, metres: one row for the
            whole scan (``K = 1``) or one per column (``K = H``, beam ``i`` in column
            ``i % H``).
        max_range: Metres.
        planes: :data:`PartPlanes` of the convex parts.

    Returns:
        ``(idx [M], resume [M] metres, origins [M, 3], dirs [M, 3], remaining [M])``.
    """
    ranges, labels, back, part = hits
    start = planes.start
    n_rows = origins.shape[0]
    m = active.shape[0]
    idx = np.empty(m, dtype=np.int64)
    resume = np.empty(m)
    count = 0
    for k in range(m):
        i = active[k]
        if not back[i] and draws[k] >= porosity[labels[i]]:
            continue
        s = ranges[i] + RESUME_EPS
        p = part[i]
        if p >= 0 and p < start.shape[0]:
            r = ranges[i]
            o = 0 if n_rows == 1 else i % n_rows
            s += _exit_t(
                p,
                (
                    origins[o, 0] + dirs[i, 0] * r,
                    origins[o, 1] + dirs[i, 1] * r,
                    origins[o, 2] + dirs[i, 2] * r,
                ),
                (dirs[i, 0], dirs[i, 1], dirs[i, 2]),
                planes,
            )
        idx[count] = i
        resume[count] = s
        count += 1
    origins2 = np.empty((count, 3), dtype=np.float32)
    dirs2 = np.empty((count, 3), dtype=np.float32)
    remaining = np.empty(count, dtype=np.float32)
    for c in range(count):
        i = idx[c]
        o = 0 if n_rows == 1 else i % n_rows
        for j in range(3):
            origins2[c, j] = origins[o, j] + dirs[i, j] * resume[c]
            dirs2[c, j] = dirs[i, j]
        remaining[c] = max(max_range - resume[c], 0.0)
    return idx[:count], resume[:count], origins2, dirs2, remaining


@numba.njit(cache=True, nogil=True)
def _merge_pass(idx, resume, new, hits, porosity):
    """Write the re-cast beams' results back; return those that hit a porous label again.

    Args:
        idx: ``[M]`` int64 re-cast beams; ``resume``: ``[M]`` where each was cast from
            (metres along the beam).
        new: :data:`BeamHits` of the re-cast (ranges from the resume point).
        hits: :data:`BeamHits` of every beam (written).
        porosity: ``[labels]`` float64 pass probability per label.
    """
    dist, lab, bk, prt = new
    ranges, labels, back, part = hits
    out = np.empty(idx.shape[0], dtype=np.int64)
    count = 0
    for k in range(idx.shape[0]):
        i = idx[k]
        ranges[i] = resume[k] + dist[k]
        labels[i] = lab[k]
        back[i] = bk[k]
        part[i] = prt[k]
        if porosity[lab[k]] > 0.0:
            out[count] = i
            count += 1
    return out[:count]


@numba.njit(cache=True, nogil=True)
def _returns(ranges, drop_draws, dropout):
    """Indices of the beams that return: a finite range and not dropped out."""
    n = ranges.shape[0]
    out = np.empty(n, dtype=np.int64)
    count = 0
    for i in range(n):
        if np.isfinite(ranges[i]) and (dropout <= 0.0 or drop_draws[i] >= dropout):
            out[count] = i
            count += 1
    return out[:count]


@numba.njit(cache=True, nogil=True)
def _finalize(
    ranges, labels, hit_idx, noise, noise_scale, dirs_sensor, dirs_world, origins, limits, raster
):
    """Noisy ranges (``noise * noise_scale``, float32), the hit mask, labels and the points
    of one scan.

    A return keeps its noisy range if it lies in ``limits = (min_range, max_range)``
    (metres). ``origins`` is ``[K, 3]`` float32: the sensor position for the whole scan
    (``K = 1``) or per column (``K = H``, beam ``i`` in column ``i % H``). TERRAIN hits
    take the label painted at their world point (``raster``, a :data:`SurfaceRaster`; an
    empty one leaves them TERRAIN).

    Returns:
        ``(ranges [N] float32 inf where none, hit [N], labels [N], points_sensor [M, 3],
        points_world [M, 3], point_labels [M])``.
    """
    min_range, max_range = limits
    surface_x0, surface_y0, surface_res, surface_labels = raster
    n = ranges.shape[0]
    m = hit_idx.shape[0]
    out = np.full(n, np.inf, dtype=np.float32)
    hit = np.zeros(n, dtype=np.bool_)
    labels_out = np.zeros(n, dtype=np.uint8)
    kept = np.empty(m, dtype=np.int64)
    count = 0
    for k in range(m):
        i = hit_idx[k]
        r = np.float32(ranges[i] + noise[k] * noise_scale)
        if r < min_range or r > max_range:
            continue
        out[i] = r
        hit[i] = True
        kept[count] = i
        count += 1
    points_sensor = np.empty((count, 3), dtype=np.float32)
    points_world = np.empty((count, 3), dtype=np.float32)
    point_labels = np.empty(count, dtype=np.uint8)
    nx, ny = surface_labels.shape
    n_rows = origins.shape[0]
    for c in range(count):
        i = kept[c]
        r = out[i]
        o = 0 if n_rows == 1 else i % n_rows
        for j in range(3):
            points_sensor[c, j] = dirs_sensor[i, j] * r
            points_world[c, j] = origins[o, j] + dirs_world[i, j] * r
        label = labels[i]
        if label == TERRAIN_LABEL and nx > 0:
            fi = min(
                max(np.rint((np.float64(points_world[c, 0]) - surface_x0) / surface_res), 0.0),
                nx - 1.0,
            )
            fj = min(
                max(np.rint((np.float64(points_world[c, 1]) - surface_y0) / surface_res), 0.0),
                ny - 1.0,
            )
            label = surface_labels[int(fi), int(fj)]
        point_labels[c] = label
        labels_out[i] = label
    return out, hit, labels_out, points_sensor, points_world, point_labels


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
        caster: Ray-casting backend (:class:`~offroad.sim.casters.Caster`).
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
        caster: Caster,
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
        self.convex = convex if convex is not None else ConvexParts([])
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
        dirs_world, origins, tmax = _beams_world(
            self._dirs_sensor, rot.reshape(3, 3), origin_world, self.pattern.max_range
        )
        return self._cast(
            dirs_world, origins, tmax, origin_world[None], origins[:1], origin_world, quat_world
        )

    def scan_sweep(self, origins_world: np.ndarray, quats_world: np.ndarray) -> LidarScan:
        """Cast each column of beams from its own sensor pose: a sweep taken while moving.

        The scan's reference pose (``origin_world``, ``quat_world``) is the last column's,
        the time the sweep ends. Points in ``points_sensor`` are raw, each in the sensor
        frame at its own column's time, as a spinning sensor reports them;
        ``points_undistorted`` holds the same returns in the sensor frame at the reference
        pose, and ``points_world`` where they really are.

        Args:
            origins_world: ``[H, 3]`` sensor position per column, world frame, metres.
            quats_world: ``[H, 4]`` sensor orientation per column, wxyz, world from sensor.
        """
        h = self.pattern.shape[1]
        origins_world = np.ascontiguousarray(origins_world, dtype=np.float64)
        quats_world = np.ascontiguousarray(quats_world, dtype=np.float64)
        if origins_world.shape != (h, 3) or quats_world.shape != (h, 4):
            raise ValueError(
                f"scan_sweep needs [{h}, 3] origins and [{h}, 4] quaternions, got "
                f"{origins_world.shape} and {quats_world.shape}"
            )
        rots = _column_rotations(quats_world)
        dirs_world, origins, tmax = _beams_world_sweep(
            self._dirs_sensor, rots, origins_world, self.pattern.max_range
        )
        ref_origin, ref_quat = origins_world[-1].copy(), quats_world[-1].copy()
        scan = self._cast(
            dirs_world,
            origins,
            tmax,
            origins_world,
            origins_world.astype(np.float32),
            ref_origin,
            ref_quat,
        )
        rel_rot, rel_t = _relative_poses(rots, origins_world, quats_world)
        scan.points_undistorted = _undistort(
            scan.points_sensor, np.flatnonzero(scan.hit.ravel()) % h, rel_rot, rel_t
        )
        scan.column_origins_world = origins_world
        scan.column_quats_world = quats_world
        return scan

    def _cast(self, dirs_world, origins, tmax, origins64, origins32, origin_world, quat_world):
        """Cast the beams (``[N, 3]`` world directions, per-beam float32 origins, ``[N]``
        max distances), through porous surfaces, with dropout and noise; the scan.
        ``origins64``/``origins32``: the sensor position, ``[1, 3]`` for the whole scan or
        ``[H, 3]`` per column (float64 and float32); ``origin_world``, ``quat_world``: the
        scan's reference pose."""
        rmax = self.pattern.max_range
        n = len(dirs_world)
        ranges, labels, back, part = self.caster.cast_parts(origins, dirs_world, tmax)

        # Porous surfaces: a beam entering one passes with the label's probability (one
        # draw per porous hit) and goes on from the part's far side; a beam that finds
        # itself inside (a back-face hit) always goes on. Only re-cast beams can meet
        # another one.
        hits = BeamHits(ranges, labels, back, part)
        planes = self.convex.planes
        active = _porous_hits(labels, self.porosity)
        for _ in range(MAX_PASSES):
            if len(active) == 0:
                break
            idx, resume, origins2, dirs2, remaining = _pass_through(
                active,
                self.rng.random(len(active)),
                hits,
                self.porosity,
                dirs_world,
                origins64,
                rmax,
                planes,
            )
            if len(idx) == 0:
                break
            new = BeamHits(*self.caster.cast_parts(origins2, dirs2, remaining))
            active = _merge_pass(idx, resume, new, hits, self.porosity)

        drop = self.rng.random(n) if self.dropout > 0 else ranges[:0]
        hit_idx = _returns(ranges, drop, self.dropout)
        noise = self.rng.standard_normal(len(hit_idx), dtype=np.float32)
        surface = self.caster.surface_label_fn
        table = surface if isinstance(surface, SurfaceLabelMap) else _NO_SURFACE
        ranges, hit, labels, points_sensor, points_world, point_labels = _finalize(
            ranges,
            labels,
            hit_idx,
            noise,
            np.float32(self.range_noise),
            self._dirs_sensor,
            dirs_world,
            origins32,
            (float(self.min_range), float(rmax)),
            SurfaceRaster(
                float(table.origin[0]),
                float(table.origin[1]),
                float(table.resolution),
                table.labels,
            ),
        )
        if surface is not None and table is _NO_SURFACE:  # any other labelling callable
            point_labels = relabel_surface(point_labels, points_world, surface)
            labels[hit] = point_labels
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
            parts=np.where(hit, part, -1).reshape(shape),
        )
