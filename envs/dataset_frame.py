"""One dataset frame from a running ``OffRoadNav-v0``: the scan, its labels, the pose,
the ground-truth and online voxels and the bird's-eye layers, all as arrays.

Frames (see the dataset card for the files):

| array | shape, type | content | unit, frame |
|---|---|---|---|
| ``points`` | ``[M, 4]`` float32 | x, y, z, intensity of each return | m, sensor (FLU) |
| ``labels`` | ``[M]`` uint32 | semantic id (low 16 bits), instance (high 16) | |
| ``ring``, ``column`` | ``[M]`` uint16 | the beam's channel (0 lowest) and column | |
| ``time`` | ``[M]`` float32 | the column's time in the sweep, from its start | s |
| ``gt_voxels`` | ``[N, 4]`` uint8 | ORAD ``(ix, iy, iz, label)``, the world as is | ORAD |
| ``gt_visible_voxels`` | ``[N, 4]`` uint8 | those a beam of this frame passed or ended in | |
| ``map_voxels`` | ``[N, 4]`` uint8 | the online map's occupied voxels | |
| ``map_bev_*`` | ``[100, 100]`` | online occupancy, cost, elevation per ORAD column | |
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

import numpy as np

from offroad.mapping.semantic import (
    ORAD_FORWARD_MIN,
    ORAD_LATERAL_HALF,
    ORAD_RESOLUTION,
    ORAD_SHAPE,
    ORAD_Z_MIN,
)
from offroad.mapping.visibility import beam_voxels
from offroad.sim.semantics import NUM_CLASSES, SemanticClass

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
#: The sweep period the per-column times span, seconds (a 10 Hz spinning LiDAR).
SWEEP_PERIOD_S = 0.1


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
    times ``|cos|`` of the incidence on terrain surfaces (``terrain.normal_at``)."""
    out = _reflectivity_lut()[labels]
    surface = np.isin(labels, _SURFACES)
    if np.any(surface):
        p = points_world[surface].astype(np.float64)
        d = p - np.asarray(origin_world, dtype=np.float64)
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
        n = terrain.normal_at(p[:, 0], p[:, 1])
        out[surface] *= np.abs(np.einsum("ij,ij->i", d, n)).astype(np.float32)
    return out


def world_to_orad_metric(points_world: np.ndarray, orad_pose) -> np.ndarray:
    """World points in the ORAD window's metric axes ``(lateral right, forward, up)``,
    relative to the pose ``(x, y, z, yaw)``: ``[K, 3]`` float64 metres."""
    x0, y0, z0, yaw = orad_pose
    c, s = np.cos(yaw), np.sin(yaw)
    d = np.asarray(points_world, dtype=np.float64).reshape(-1, 3) - [x0, y0, z0]
    forward = c * d[:, 0] + s * d[:, 1]
    left = -s * d[:, 0] + c * d[:, 1]
    return np.column_stack([-left, forward, d[:, 2]])


def orad_column_centres_world(orad_pose) -> np.ndarray:
    """``[nx, ny, 2]`` world ``(x, y)`` of the ORAD columns' centres, metres."""
    x0, y0, _, yaw = orad_pose
    c, s = np.cos(yaw), np.sin(yaw)
    nx, ny, _ = ORAD_SHAPE
    lateral = -ORAD_LATERAL_HALF + (np.arange(nx) + 0.5) * ORAD_RESOLUTION
    forward = ORAD_FORWARD_MIN + (np.arange(ny) + 0.5) * ORAD_RESOLUTION
    f, lat = np.meshgrid(forward, lateral, indexing="xy")  # [nx, ny]
    left = -lat
    return np.stack([x0 + c * f - s * left, y0 + s * f + c * left], axis=-1)


def top_labels(voxels: np.ndarray) -> np.ndarray:
    """``[nx, ny]`` uint8: the label of the highest occupied voxel of each ORAD column
    (0 where none), from ``[N, 4]`` rows."""
    nx, ny, _ = ORAD_SHAPE
    out = np.zeros((nx, ny), np.uint8)
    if len(voxels):
        v = voxels.astype(np.int64)
        order = np.argsort(v[:, 2], kind="stable")  # ascending z: the last write wins
        v = v[order]
        out[v[:, 0], v[:, 1]] = v[:, 3]
    return out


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

    hit = scan.hit.ravel()
    beams = np.flatnonzero(hit)
    h = scan.ranges.shape[1]
    ring = (beams // h).astype(np.uint16)
    column = (beams % h).astype(np.uint16)
    sem = scan.point_labels.astype(np.uint32)
    part = scan.parts.ravel()[beams]
    inst = np.where(part >= 0, instances[np.maximum(part, 0)], 0).astype(np.uint32)
    intensity = remission(scan.point_labels, scan.points_world, scan.origin_world, world.terrain)
    points = np.column_stack([scan.points_sensor, intensity]).astype(np.float32)

    gt = world.ground_truth.orad_voxels(orad_pose, resolution=ORAD_RESOLUTION)
    ends, _ = scan.beam_endpoints_world()
    lower = (-ORAD_LATERAL_HALF, ORAD_FORWARD_MIN, ORAD_Z_MIN)
    seen = beam_voxels(
        world_to_orad_metric(scan.origin_world, orad_pose)[0],
        world_to_orad_metric(ends, orad_pose),
        lower,
        ORAD_RESOLUTION,
        ORAD_SHAPE,
    )
    visible = gt[seen[gt[:, 0], gt[:, 1], gt[:, 2]]]
    frame = Frame(
        points=points,
        labels=sem | (inst << np.uint32(16)),
        ring=ring,
        column=column,
        time=(column.astype(np.float32) * np.float32(SWEEP_PERIOD_S / h)),
        sensor_pose=(scan.origin_world.copy(), scan.quat_world.copy()),
        base_pose=(state.position.copy(), state.quat.copy()),
        orad_pose=orad_pose,
        gt_voxels=_as_uint8(gt),
        gt_visible_voxels=_as_uint8(visible),
        gt_bev_label=top_labels(gt),
    )
    if online_map:
        maps = env.maps
        voxels = maps.mapper.voxels
        if voxels is not None:
            frame.map_voxels = _as_uint8(voxels.to_orad(np.array(orad_pose)))
        idx, ok = maps.grid.world_to_index(orad_column_centres_world(orad_pose))
        i, j = np.where(ok, idx[..., 0], 0), np.where(ok, idx[..., 1], 0)
        occ = maps.occupancy()
        known = maps.mapper.occupancy2d.known()
        p = np.where(ok & known[i, j], occ[i, j], np.nan)
        frame.map_bev_occupancy = np.where(
            np.isfinite(p), np.rint(np.nan_to_num(p) * 254), 255
        ).astype(np.uint8)
        frame.map_bev_cost = np.where(ok, maps.costmap()[i, j], 255).astype(np.uint8)
        mean, valid = maps.elevation()
        frame.map_bev_elevation = np.where(ok & valid[i, j], mean[i, j], np.nan).astype(np.float32)
    return frame
