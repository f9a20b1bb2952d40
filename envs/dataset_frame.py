"""One dataset frame from a running ``OffRoadNav-v0``: the scan, its labels, the pose,
the ground-truth and online voxels and the bird's-eye layers, all as arrays.

Frames (see the dataset card for the files):

| array | shape, type | content | unit, frame |
|---|---|---|---|
| ``points`` | ``[M, 4]`` float32 | x, y, z, intensity of each return | m, sensor (FLU) |
| ``labels`` | ``[M]`` uint32 | semantic id (low 16 bits), instance (high 16) | |
| ``ring``, ``column`` | ``[M]`` uint16 | the beam's channel (0 lowest) and column | |
| ``time`` | ``[M]`` float32 | the column's time in the sweep (``lidar.sweep_period``) | s |
| ``points_undistorted`` | ``[M, 3]`` float32 | deskewed: at the sweep's end | m, sensor |
| ``gt_voxels`` | ``[N, 4]`` uint8 | ORAD ``(ix, iy, iz, label)``, the world as is | ORAD |
| ``gt_visible_voxels`` | ``[N, 4]`` uint8 | those a beam of this frame passed or ended in | |
| ``map_voxels`` | ``[N, 4]`` uint8 | the online map's occupied voxels | |
| ``map_bev_*`` | ``[100, 100]`` | online occupancy, cost, elevation (:func:`map_bev`) | |
| ``gt_bev_label`` | ``[100, 100]`` uint8 | ground truth's top label per ORAD column | |

The ORAD window is ORAD-3D's: 0.5 m voxels, 100 x 100 x 16, lateral -25..25 m (index
grows to the robot's right), forward 0..50 m, up -3..5 m, in the robot's yaw-only frame
at its base (roll and pitch not applied, columns vertical).

Intensity is a simulated remission in [0, 1]: the class's reflectivity
(:data:`REFLECTIVITY`), times the cosine of the angle of incidence on terrain surfaces
(terrain, mud, water), whose normals are exact; object surfaces give their reflectivity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from offroad.envs.observations import source_cell
from offroad.mapping.semantic import (
    ORAD_FORWARD_MIN,
    ORAD_LATERAL_HALF,
    ORAD_RESOLUTION,
    ORAD_SHAPE,
    ORAD_Z_MIN,
)
from offroad.mapping.visibility import beam_voxels
from offroad.sim.ground_truth import occupied_rows, orad_axes
from offroad.sim.semantics import NUM_CLASSES, SemanticClass
from offroad.sim.terrain import surface_gradient_at

#: Simulated reflectivity per class, the intensity at normal incidence (0..1).
REFLECTIVITY = {
    SemanticClass.NONE: 0.0,
    SemanticClass.TERRAIN: 0.30,
    SemanticClass.ROCK: 0.40,
    SemanticClass.BUSH: 0.55,
    SemanticClass.TREE_TRUNK: 0.25,
    SemanticClass.TREE_CANOPY: 0.60,
    SemanticClass.MUD: 0.12,
    SemanticClass.WATER: 0.04,
    SemanticClass.ROBOT: 0.50,
}
_SURFACES = (SemanticClass.TERRAIN, SemanticClass.MUD, SemanticClass.WATER)


@dataclass
class Frame:
    """One frame's arrays (see the module table). ``map_*`` are None when the online map
    is not exported.

    Attributes:
        sensor_pose: ``(position [3] m, quat [4] wxyz)``, world from sensor.
        base_pose: ``(position [3] m, quat [4] wxyz)``, world from ``base_link``.
        orad_pose: ``(x, y, z, yaw)`` of the ORAD window in the world, metres, radians.
    """

    points: np.ndarray
    labels: np.ndarray
    ring: np.ndarray
    column: np.ndarray
    time: np.ndarray
    sensor_pose: tuple[np.ndarray, np.ndarray]
    base_pose: tuple[np.ndarray, np.ndarray]
    orad_pose: tuple[float, float, float, float]
    gt_voxels: np.ndarray
    gt_visible_voxels: np.ndarray
    gt_bev_label: np.ndarray
    points_undistorted: np.ndarray | None = None
    map_voxels: np.ndarray | None = None
    map_bev_occupancy: np.ndarray | None = None
    map_bev_cost: np.ndarray | None = None
    map_bev_elevation: np.ndarray | None = None


def _reflectivity_lut() -> np.ndarray:
    lut = np.zeros(NUM_CLASSES, np.float32)
    for c, v in REFLECTIVITY.items():
        lut[c] = v
    return lut


def remission(labels: np.ndarray, points_world: np.ndarray, origin_world, terrain) -> np.ndarray:
    """``[M]`` float32 intensity of returns (see the module): reflectivity by label,
    times ``|cos|`` of the incidence on terrain surfaces (the heightfield triangle's
    normal, as :meth:`Terrain.normal_at` gives it)."""
    surface = np.zeros(NUM_CLASSES, np.bool_)
    surface[list(_SURFACES)] = True
    return _remission(
        np.ascontiguousarray(labels, np.uint8),
        np.ascontiguousarray(points_world, np.float32),
        np.asarray(origin_world, np.float64),
        _reflectivity_lut(),
        surface,
        np.array([terrain.origin[0], terrain.origin[1], terrain.resolution]),
        terrain.heights,
    )


@numba.njit(cache=True, nogil=True)
def _remission(labels, points, origin, reflectivity, surface, raster, heights):
    """Intensity per return: ``reflectivity[label]``, times ``|d . n|`` where ``surface``
    marks the label (``d`` the unit beam from ``origin``, ``n`` the unit normal of the
    heightfield triangle under the point; ``raster = (x0, y0, resolution)`` of
    ``heights``, metres)."""
    x0, y0, res = raster[0], raster[1], raster[2]
    out = np.empty(labels.shape[0], np.float32)
    for k in range(labels.shape[0]):
        value = reflectivity[labels[k]]
        if surface[labels[k]]:
            px, py, pz = (
                np.float64(points[k, 0]),
                np.float64(points[k, 1]),
                np.float64(points[k, 2]),
            )
            dzdx, dzdy = surface_gradient_at(px, py, x0, y0, res, heights)
            dx, dy, dz = px - origin[0], py - origin[1], pz - origin[2]
            dn = np.sqrt(dx * dx + dy * dy + dz * dz) * np.sqrt(dzdx * dzdx + dzdy * dzdy + 1.0)
            if dn > 0.0:
                value *= abs(-dx * dzdx - dy * dzdy + dz) / dn
        out[k] = value
    return out


def world_to_orad_metric(points_world: np.ndarray, orad_pose) -> np.ndarray:
    """World points in the ORAD window's metric axes ``(lateral right, forward, up)``,
    relative to the pose ``(x, y, z, yaw)``: ``[K, 3]`` float64 metres."""
    x0, y0, z0, yaw = (float(v) for v in orad_pose)
    points = np.ascontiguousarray(points_world, dtype=np.float64).reshape(-1, 3)
    return _to_orad_metric(points, x0, y0, z0, np.cos(yaw), np.sin(yaw))


@numba.njit(cache=True, nogil=True)
def _to_orad_metric(points, x0, y0, z0, c, s):
    """:func:`world_to_orad_metric` of ``[K, 3]`` points, the pose given by its position
    (metres) and its yaw's cosine and sine."""
    out = np.empty((points.shape[0], 3))
    for k in range(points.shape[0]):
        out[k, 0], out[k, 1], out[k, 2] = orad_axes(
            points[k, 0] - x0, points[k, 1] - y0, points[k, 2] - z0, c, s
        )
    return out


@numba.njit(cache=True, nogil=True)
def frame_voxels(grid, seen):
    """A frame's ground truth from the dense ORAD label grid.

    Args:
        grid: ``[nx, ny, nz]`` uint8 labels, 0 empty (``GroundTruth.orad_grid``), each
            size at most 256.
        seen: ``[nx, ny, nz]`` bool, the voxels the frame's beams reached.

    Returns:
        ``(voxels [N, 4], visible [V, 4], top [nx, ny])`` uint8: the rows ``(ix, iy, iz,
        label)`` of the occupied voxels in flat order, those of them ``seen``, and the
        label of each column's highest occupied voxel (0 where none).
    """
    rows = occupied_rows(grid)  # flat order: up each column, so the top comes last
    n = rows.shape[0]
    voxels = np.empty((n, 4), np.uint8)
    keep = np.empty(n, np.bool_)
    top = np.zeros((grid.shape[0], grid.shape[1]), np.uint8)
    for r in range(n):
        i, j, k, label = rows[r, 0], rows[r, 1], rows[r, 2], rows[r, 3]
        voxels[r, 0], voxels[r, 1], voxels[r, 2], voxels[r, 3] = i, j, k, label
        keep[r] = seen[i, j, k]
        top[i, j] = label
    return voxels, voxels[keep], top


@numba.njit(cache=True, nogil=True)
def _point_arrays(hit, h, parts, point_labels, instances, points_sensor, intensity):
    """The per-return arrays of a scan of ``h`` columns, in beam order.

    Args:
        hit: ``[C * H]`` bool, which beams returned (beam ``ring * h + column``).
        h: Columns.
        parts: ``[C * H]`` int64 object part hit per beam (-1: none).
        point_labels: ``[M]`` uint8 semantic label per return.
        instances: ``[P]`` int64 instance id per part.
        points_sensor: ``[M, 3]`` float32 returns, metres, sensor frame.
        intensity: ``[M]`` float32 per return.

    Returns:
        ``(ring [M] uint16, column [M] uint16, labels [M] uint32 (semantic | instance <<
        16), points [M, 4] float32 (x, y, z, intensity))``.
    """
    m = points_sensor.shape[0]
    ring = np.empty(m, np.uint16)
    column = np.empty(m, np.uint16)
    labels = np.empty(m, np.uint32)
    points = np.empty((m, 4), np.float32)
    r = 0
    for b in range(hit.shape[0]):
        if not hit[b]:
            continue
        ring[r] = b // h
        column[r] = b % h
        instance = instances[parts[b]] if parts[b] >= 0 else 0
        labels[r] = np.uint32(point_labels[r]) | (np.uint32(instance) << np.uint32(16))
        points[r, 0] = points_sensor[r, 0]
        points[r, 1] = points_sensor[r, 1]
        points[r, 2] = points_sensor[r, 2]
        points[r, 3] = intensity[r]
        r += 1
    return ring, column, labels, points


def _as_uint8(voxels: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(voxels, dtype=np.uint8).reshape(-1, 4)


def capture_frame(env, instances: np.ndarray, online_map: bool = True) -> Frame:
    """The frame of the env's latest step (its ``last_scan``, the robot's pose now).

    Args:
        env: An ``OffRoadNav-v0`` env (unwrapped) in ``online`` mode, after a step or
            reset.
        instances: ``[P]`` instance id per object part (``ObjectField.part_instances``).
        online_map: Also export the online map (its voxels need the mapper's voxel
            layer).
    """
    world, scan = env.world, env.last_scan
    state = world.robot_state()
    x, y, z = (float(v) for v in state.position)
    orad_pose = (x, y, z, float(state.rpy[2]))

    h = scan.ranges.shape[1]
    intensity = remission(scan.point_labels, scan.points_world, scan.origin_world, world.terrain)
    ring, column, labels, points = _point_arrays(
        scan.hit.ravel(),
        h,
        scan.parts.ravel(),
        np.ascontiguousarray(scan.point_labels),
        np.ascontiguousarray(instances, dtype=np.int64),
        np.ascontiguousarray(scan.points_sensor, dtype=np.float32),
        intensity,
    )

    gt = world.ground_truth.orad_grid(orad_pose, resolution=ORAD_RESOLUTION)
    ends, _ = scan.beam_endpoints_world()
    lower = (-ORAD_LATERAL_HALF, ORAD_FORWARD_MIN, ORAD_Z_MIN)
    origins = scan.beam_origins_world()  # a moving sweep: each beam from where it was fired
    starts = world_to_orad_metric(scan.origin_world if origins is None else origins, orad_pose)
    seen = beam_voxels(
        starts[0] if origins is None else starts,
        world_to_orad_metric(ends, orad_pose),
        lower,
        ORAD_RESOLUTION,
        ORAD_SHAPE,
    )
    gt_voxels, visible, top = frame_voxels(gt, seen)
    frame = Frame(
        points=points,
        labels=labels,
        ring=ring,
        column=column,
        time=(column.astype(np.float32) * np.float32(world.config.lidar.sweep_period / h)),
        points_undistorted=scan.points_undistorted,
        sensor_pose=(scan.origin_world.copy(), scan.quat_world.copy()),
        base_pose=(state.position.copy(), state.quat.copy()),
        orad_pose=orad_pose,
        gt_voxels=gt_voxels,
        gt_visible_voxels=visible,
        gt_bev_label=top,
    )
    if online_map:
        maps = env.maps
        voxels = maps.mapper.voxels
        if voxels is not None:
            frame.map_voxels = _as_uint8(voxels.to_orad(np.array(orad_pose)))
        frame.map_bev_occupancy, frame.map_bev_cost, frame.map_bev_elevation = map_bev(
            maps.mapper, maps.grid, orad_pose
        )
    return frame


#: Half-size of the square around the ORAD window's centre on which deferred
#: traversability is brought current for the export: the window's half-diagonal, m.
_WINDOW_HALF_DIAGONAL = float(np.hypot(ORAD_LATERAL_HALF, ORAD_SHAPE[1] * ORAD_RESOLUTION / 2))


def map_bev(mapper, grid, orad_pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The online 2D layers at the ORAD columns' centres, ``[100, 100]`` each:

    * occupancy: uint8 probability x 254 (255: never observed or off the map);
    * cost: uint8 traversability cost x 253, 254 lethal, 255 unknown (not inflated);
    * elevation: float32 world z, metres (NaN: no estimate).
    """
    x0, y0, _, yaw = orad_pose
    half = ORAD_SHAPE[1] * ORAD_RESOLUTION / 2 + ORAD_FORWARD_MIN
    centre = (x0 + np.cos(yaw) * half, y0 + np.sin(yaw) * half)
    tr = mapper.traversability_near(centre, yaw, _WINDOW_HALF_DIAGONAL)
    occ, elev = mapper.occupancy2d, mapper.elevation
    nx, ny, _ = ORAD_SHAPE
    lateral = -ORAD_LATERAL_HALF + (np.arange(nx) + 0.5) * ORAD_RESOLUTION
    forward = ORAD_FORWARD_MIN + (np.arange(ny) + 0.5) * ORAD_RESOLUTION
    return _bev_sample(
        (float(x0), float(y0), float(np.cos(yaw)), float(np.sin(yaw))),
        forward,
        -lateral,  # FLU left of each ORAD column
        (float(grid.origin[0]), float(grid.origin[1]), float(grid.resolution)),
        occ.observed_flags,
        occ.logodds,
        tr.cost,
        tr.lethal,
        tr.unknown,
        elev.mean,
        elev.count,
    )


@numba.njit(cache=True, nogil=True)
def _bev_sample(pose, forward, left, grid, observed, logodds, cost, lethal, unknown, mean, count):
    """:func:`map_bev`'s layers at the ORAD column centres ``(forward[b], left[a])``
    (metres, the robot's yaw frame at ``pose = (x, y, cos yaw, sin yaw)``) on a 2D map
    of cells ``grid = (x0, y0, resolution)`` (:func:`~offroad.envs.observations.
    source_cell`'s cells; a centre off the map is unobserved, unknown and without
    elevation)."""
    x, y, c, s = pose
    x0, y0, res = grid
    nx, ny = left.shape[0], forward.shape[0]
    gx, gy = observed.shape
    occupancy = np.empty((nx, ny), np.uint8)
    graded = np.empty((nx, ny), np.uint8)
    elevation = np.empty((nx, ny), np.float32)
    for a in range(nx):
        for b in range(ny):
            i, j = source_cell(x, y, c, s, forward[b], left[a], x0, y0, res, gx, gy)
            if i < 0:
                occupancy[a, b] = 255
                graded[a, b] = 255
                elevation[a, b] = np.nan
                continue
            if observed[i, j] != 0:
                p = 1.0 / (1.0 + np.exp(-np.float64(logodds[i, j])))
                occupancy[a, b] = np.uint8(np.rint(p * 254))
            else:
                occupancy[a, b] = 255
            if unknown[i, j]:
                graded[a, b] = 255
            elif lethal[i, j]:
                graded[a, b] = 254
            else:
                clipped = min(max(cost[i, j], cost.dtype.type(0.0)), cost.dtype.type(1.0))
                graded[a, b] = np.uint8(np.rint(clipped * cost.dtype.type(253.0)))  # cost's dtype
            elevation[a, b] = np.float32(mean[i, j]) if count[i, j] > 0 else np.float32(np.nan)
    return occupancy, graded, elevation
