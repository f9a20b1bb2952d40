"""One LiDAR sweep -> :meth:`Mapper.update` input: the one path every scan takes.

The env (sim scans) and log replay (``offroad map``: point clouds from a bag) both call
:func:`sweep_to_mapper_input`, so a recorded episode replayed through the mapper gives the
maps the env built online, bit for bit.

A sweep is what a sensor driver publishes: points in the sensor frame, with NaN rows for
beams without a return (organised clouds; Ouster's driver writes such a row as
``(0, 0, 0)``, which counts as a no-return too), plus two poses:

| pose | frames | where it comes from |
|---|---|---|
| ``base_world`` | ``base_link`` in the map frame (ENU) | odometry or the TF chain |
| ``sensor_base`` | the sensor in ``base_link`` (FLU) | the static mount (``/tf_static``) |

A pose is ``(position [3] metres, quaternion [4] wxyz)``. No-returns clear space only if
the beam directions are known (the sensor's beam pattern): each is then placed at
``max_range`` along its beam and flagged ``hit=False``, as a real sensor's "nothing within
range" means. Without directions, NaN rows are dropped and counted.

Every operation is an IEEE float64 multiply or add in a fixed order (no BLAS, no
fused multiply-add), so the result does not depend on the machine's linear-algebra
library or its threads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

Pose = tuple[np.ndarray, np.ndarray]
"""``(position [3] metres, quaternion [4] wxyz)``: a child frame in its parent."""


def beam_directions(
    elevations: np.ndarray, azimuths: np.ndarray, dtype: np.dtype = np.float32
) -> np.ndarray:
    """``[C*H, 3]`` unit beam directions in the sensor frame (FLU), channel-major.

    Args:
        elevations: ``[C]`` channel elevations, radians (0 horizontal, up positive).
        azimuths: ``[H]`` column azimuths, radians (0 forward, counter-clockwise).
        dtype: Output float type.
    """
    el = np.asarray(elevations, np.float64)[:, None]
    az = np.asarray(azimuths, np.float64)[None, :]
    d = np.stack(
        [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el) * np.ones_like(az)],
        axis=-1,
    )
    return d.reshape(-1, 3).astype(dtype)


def points_from_ranges(
    ranges: np.ndarray, hit: np.ndarray, directions_sensor: np.ndarray
) -> np.ndarray:
    """``[N, 3]`` float32 sensor-frame points ``direction * range``, NaN rows where ``hit``
    is False (an organised cloud's no-returns).

    Args:
        ranges: ``[N]`` ranges, metres (any value where there is no return).
        hit: ``[N]`` bool, the beam returned.
        directions_sensor: ``[N, 3]`` float32 unit beam directions, sensor frame.
    """
    r = np.asarray(ranges, np.float32).reshape(-1)
    h = np.asarray(hit, bool).reshape(-1)
    xyz = np.asarray(directions_sensor, np.float32) * np.where(h, r, np.float32(0.0))[:, None]
    xyz[~h] = np.nan
    return xyz


def quat_to_matrix(wxyz: np.ndarray) -> np.ndarray:
    """``[3, 3]`` float64 rotation matrix (parent from child) of a unit wxyz quaternion."""
    w, x, y, z = (float(v) for v in np.asarray(wxyz, np.float64).reshape(4))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_to_matrices(wxyz: np.ndarray) -> np.ndarray:
    """``[K, 3, 3]`` :func:`quat_to_matrix` of ``[K, 4]`` unit wxyz quaternions,
    elementwise in the same order of operations (each the same bits)."""
    q = np.asarray(wxyz, np.float64).reshape(-1, 4)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        axis=1,
    ).reshape(-1, 3, 3)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of wxyz quaternions (``b`` applied first)."""
    w1, x1, y1, z1 = (float(v) for v in np.asarray(a, np.float64).reshape(4))
    w2, x2, y2, z2 = (float(v) for v in np.asarray(b, np.float64).reshape(4))
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def quat_to_rpy(wxyz: np.ndarray) -> np.ndarray:
    """``(roll, pitch, yaw)`` radians (ZYX convention) of a unit wxyz quaternion."""
    w, x, y, z = (float(v) for v in np.asarray(wxyz, np.float64).reshape(4))
    return np.array(
        [
            math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
            math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x)))),
            math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)),
        ]
    )


@numba.njit(cache=True, nogil=True)
def _to_world(xyz, dirs, rmax, rotation, position, keep_no_returns, origins):
    """Sensor-frame rows -> map-frame endpoints: ``(points [K, 3] float32, finite [N])``.

    Args:
        xyz: ``[N, 3]`` float32 points, sensor frame; a row with a non-finite coordinate,
            or at the origin, is a no-return.
        dirs: ``[N, 3]`` float32 beam directions (read for the no-returns only).
        rmax: float32 distance of a no-return's endpoint, metres.
        rotation: ``[3, 3]`` float64, map from sensor.
        position: ``[3]`` float64 sensor origin, map frame.
        keep_no_returns: True: no-returns become endpoints at ``rmax`` (K = N); False:
            they are dropped.
        origins: ``[N, 3]`` float64 each beam's origin in the sensor frame, where a
            no-return's endpoint starts from, or ``[0, 3]``: the sensor's.
    """
    n = xyz.shape[0]
    finite = np.empty(n, np.bool_)
    k = 0
    for i in range(n):
        x, y, z = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        finite[i] = (
            np.isfinite(x) and np.isfinite(y) and np.isfinite(z) and (x != 0 or y != 0 or z != 0)
        )
        k += finite[i]
    out = np.empty((n if keep_no_returns else k, 3), np.float32)
    local = np.empty(3)
    per_beam = origins.shape[0] > 0
    k = 0
    for i in range(n):
        if finite[i]:
            for j in range(3):
                local[j] = xyz[i, j]
        elif keep_no_returns:
            for j in range(3):
                local[j] = dirs[i, j] * rmax
                if per_beam:
                    local[j] = local[j] + origins[i, j]
        else:
            continue
        for j in range(3):
            v = local[0] * rotation[j, 0] + local[1] * rotation[j, 1]
            v = v + local[2] * rotation[j, 2]
            out[k, j] = v + position[j]
        k += 1
    return out, finite


@numba.njit(cache=True, nogil=True)
def _origins_to_world(origins, rotation, position):
    """``[N, 3]`` float64 sensor-frame beam origins -> map frame (the operations of
    :func:`_to_world`, in float64)."""
    out = np.empty_like(origins)
    for i in range(origins.shape[0]):
        for j in range(3):
            v = origins[i, 0] * rotation[j, 0] + origins[i, 1] * rotation[j, 1]
            v = v + origins[i, 2] * rotation[j, 2]
            out[i, j] = v + position[j]
    return out


def compose(parent: Pose, child: Pose) -> Pose:
    """``child`` (given in ``parent``'s frame) in ``parent``'s own parent frame."""
    p0 = [float(v) for v in np.asarray(parent[0], np.float64).reshape(3)]
    p1 = [float(v) for v in np.asarray(child[0], np.float64).reshape(3)]
    r = quat_to_matrix(parent[1]).tolist()
    position = np.array(
        [(r[i][0] * p1[0] + r[i][1] * p1[1]) + r[i][2] * p1[2] + p0[i] for i in range(3)]
    )
    return position, quat_multiply(parent[1], child[1])


def compose_many(parent_p: np.ndarray, parent_q: np.ndarray, child: Pose) -> Pose:
    """:func:`compose` of one ``child`` under ``K`` parents (``[K, 3]`` positions,
    ``[K, 4]`` wxyz), elementwise in the same order of operations, so each row is bit
    for bit what :func:`compose` gives for it."""
    p0 = np.asarray(parent_p, np.float64).reshape(-1, 3)
    q = np.asarray(parent_q, np.float64).reshape(-1, 4)
    p1 = [float(v) for v in np.asarray(child[0], np.float64).reshape(3)]
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    r = quat_to_matrices(q)
    position = np.stack(
        [
            (r[:, i, 0] * p1[0] + r[:, i, 1] * p1[1]) + r[:, i, 2] * p1[2] + p0[:, i]
            for i in range(3)
        ],
        axis=1,
    )
    w2, x2, y2, z2 = (float(v) for v in np.asarray(child[1], np.float64).reshape(4))
    quat = np.stack(
        [
            w * w2 - x * x2 - y * y2 - z * z2,
            w * x2 + x * w2 + y * z2 - z * y2,
            w * y2 - x * z2 + y * w2 + z * x2,
            w * z2 + x * y2 - y * x2 + z * w2,
        ],
        axis=1,
    )
    return position, quat


def interpolate_poses(
    t_samples: np.ndarray, positions: np.ndarray, quats: np.ndarray, t: np.ndarray
) -> Pose:
    """Poses at times ``t`` ``[H]`` from samples (``[K]`` ascending times, ``[K, 3]``
    positions, ``[K, 4]`` unit wxyz): linear in position, spherical (shortest arc) in
    orientation; a time outside the samples takes the nearest one's pose. Between two
    equal samples, or on a sample's time, the result is that sample exactly.

    Returns:
        ``([H, 3], [H, 4])`` float64.
    """
    ts = np.asarray(t_samples, np.float64)
    p = np.asarray(positions, np.float64)
    q = np.asarray(quats, np.float64)
    t = np.clip(np.asarray(t, np.float64), ts[0], ts[-1])
    i = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 1)
    j = np.minimum(i + 1, len(ts) - 1)
    span = ts[j] - ts[i]
    a = np.where(span > 0, (t - ts[i]) / np.where(span > 0, span, 1.0), 0.0)
    p0, p1, q0, q1 = p[i], p[j], q[i], q[j]
    pos = np.where(
        (a == 0)[:, None] | np.all(p0 == p1, axis=1)[:, None], p0, p0 + a[:, None] * (p1 - p0)
    )
    d = np.einsum("ij,ij->i", q0, q1)
    q1 = np.where((d < 0)[:, None], -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.minimum(d, 1.0))
    sin = np.sin(theta)
    near = d > 0.9995
    safe = np.where(near, 1.0, sin)
    w0 = np.where(near, 1.0 - a, np.sin((1.0 - a) * theta) / safe)
    w1 = np.where(near, a, np.sin(a * theta) / safe)
    quat = w0[:, None] * q0 + w1[:, None] * q1
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    same = (a == 0) | np.all(q0 == q1, axis=1)
    return pos, np.where(same[:, None], q0, quat)


def check_pose(pose: Pose, name: str) -> Pose:
    """``pose`` as float64 arrays; ``ValueError`` naming ``name`` for a wrong shape, a
    non-finite value or a quaternion far from unit length."""
    try:
        p = np.asarray(pose[0], np.float64).reshape(3)
        q = np.asarray(pose[1], np.float64).reshape(4)
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"{name} must be (position [3], wxyz [4]), got {pose!r}") from None
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise ValueError(f"{name} must be finite, got position {p.tolist()}, wxyz {q.tolist()}")
    norm = float(np.sqrt(np.dot(q, q)))
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"{name} quaternion must be unit length, got |q| = {norm:.6g}")
    return p, q


@dataclass(frozen=True)
class MapperInput:
    """The arguments of :meth:`offroad.mapping.Mapper.update` for one sweep.

    Attributes:
        points_world: ``[N, 3]`` float32 endpoints, metres, map frame; no-returns at
            ``max_range`` along their beam.
        origin_world: ``[3]`` float64 sensor position, metres, map frame.
        labels: ``[N]`` integer class ids, or None.
        hit: ``[N]`` bool, False for a no-return (clears only).
        robot_pose: ``(x, y, z, roll, pitch, yaw)`` of ``base_link``, metres/radians.
        nonfinite_dropped: No-return rows (NaN, inf or the origin) dropped because no beam
            direction was known.
        beam_origins_world: ``[N, 3]`` float64 where each beam starts, metres, map frame
            (a sweep taken while moving), or None: all start at ``origin_world``.
    """

    points_world: np.ndarray
    origin_world: np.ndarray
    labels: np.ndarray | None
    hit: np.ndarray
    robot_pose: np.ndarray
    nonfinite_dropped: int = 0
    beam_origins_world: np.ndarray | None = None

    def update(self, mapper):
        """``mapper.update(...)`` with this input; returns its ``MapperStats``."""
        return mapper.update(
            self.points_world,
            self.origin_world,
            labels=self.labels,
            hit=self.hit,
            robot_pose=self.robot_pose,
            beam_origins_world=self.beam_origins_world,
        )


def sweep_to_mapper_input(
    points_sensor: np.ndarray,
    base_world: Pose,
    sensor_base: Pose,
    *,
    labels: np.ndarray | None = None,
    no_return_directions: np.ndarray | None = None,
    max_range: float | None = None,
    beam_origins_sensor: np.ndarray | None = None,
) -> MapperInput:
    """Turn one sweep into mapper input (see the module table for the poses).

    Args:
        points_sensor: ``[N, 3]`` points, sensor frame (FLU), metres; a row with a
            non-finite coordinate, or at ``(0, 0, 0)``, is a beam without a return.
        base_world: ``base_link`` pose in the map frame.
        sensor_base: The sensor's pose in ``base_link``.
        labels: ``[N]`` class ids per row, or None.
        no_return_directions: ``[N, 3]`` unit beam directions in the sensor frame (the
            beam pattern, organised like ``points_sensor``), or None: drop no-returns.
        max_range: Where no-returns are placed, metres (needed with directions).
        beam_origins_sensor: For a sweep taken while moving, ``[N, 3]`` the sensor's
            position when each row's beam was fired, metres, in the sensor frame at the
            sweep's reference time (the time of ``base_world``, where ``points_sensor``
            are deskewed to); ``no_return_directions`` are then the beams' directions in
            that frame too, and a no-return is placed at ``max_range`` from its own
            origin. None: every beam starts at the sensor.

    Returns:
        The input; ``nonfinite_dropped`` counts the rows dropped.

    Raises:
        ValueError: naming the argument for a wrong shape or value.
    """
    xyz = np.asarray(points_sensor)
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise ValueError(f"points_sensor must be [N, 3], got shape {xyz.shape}")
    n = xyz.shape[0]
    if labels is not None:
        labels = np.asarray(labels).reshape(-1)
        if labels.shape[0] != n:
            raise ValueError(f"labels has {labels.shape[0]} rows, points_sensor has {n}")
    base_p, base_q = check_pose(base_world, "base_world")
    sensor_world = compose((base_p, base_q), check_pose(sensor_base, "sensor_base"))
    keep_no_returns = no_return_directions is not None
    if keep_no_returns:
        dirs = np.asarray(no_return_directions, np.float32)
        if dirs.shape != (n, 3):
            raise ValueError(f"no_return_directions must be [{n}, 3], got shape {dirs.shape}")
        if max_range is None or not (math.isfinite(max_range) and max_range > 0):
            raise ValueError(f"max_range must be a finite number > 0, got {max_range!r}")
    else:
        dirs, max_range = np.zeros((1, 3), np.float32), 0.0
    origins = None
    if beam_origins_sensor is not None:
        origins = np.asarray(beam_origins_sensor)
        if origins.shape != (n, 3) or origins.dtype.kind not in "fiu":
            raise ValueError(
                f"beam_origins_sensor must be a real [{n}, 3] array, got shape "
                f"{origins.shape} and dtype {origins.dtype}"
            )
        origins = np.ascontiguousarray(origins, np.float64)
        if not np.isfinite(origins).all():
            raise ValueError("beam_origins_sensor must be finite")
    rotation = quat_to_matrix(sensor_world[1])
    points_world, finite = _to_world(
        np.ascontiguousarray(xyz, np.float32),
        dirs,
        np.float32(max_range),
        rotation,
        sensor_world[0],
        keep_no_returns,
        np.zeros((0, 3)) if origins is None else origins,
    )
    dropped = n - points_world.shape[0]
    if dropped:
        labels = None if labels is None else labels[finite]
        hit = np.ones(points_world.shape[0], bool)
    else:
        hit = finite
    beam_origins_world = None
    if origins is not None:
        beam_origins_world = _origins_to_world(
            origins[finite] if dropped else origins, rotation, sensor_world[0]
        )
    return MapperInput(
        points_world=points_world,
        origin_world=sensor_world[0],
        labels=labels,
        hit=hit,
        robot_pose=np.concatenate([base_p, quat_to_rpy(base_q)]),
        nonfinite_dropped=dropped,
        beam_origins_world=beam_origins_world,
    )
