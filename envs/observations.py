"""Observation types (highway-env style): each provides ``space()`` and ``observe()``.

The egocentric grid is robot-aligned and channel-first, ``[C, H, W]`` uint8:

| axis | meaning |
|---|---|
| row 0 → H-1 | ahead of the robot → behind it (heading points up the image) |
| column 0 → W-1 | left of the robot → right of it |

The robot sits at the centre of the crop. Channels, all in [0, 255]:

| channel | encoding | unknown cells |
|---|---|---|
| ``occupancy`` | occupancy probability × 255 | 128 (p = 0.5) |
| ``cost`` | traversability cost × 254; 255 lethal | 128 (also where only free space is known) |
| ``elevation`` | height relative to the robot, ±``elevation_range`` m → 0..255 | 128 (0 m) |
| ``known`` | 255 observed, 0 never observed | 0 |
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numba
import numpy as np
from gymnasium import spaces

from offroad.mapping.grid import GridSpec

GRID_CHANNELS = ("occupancy", "cost", "elevation", "known")
UNKNOWN_U8 = 128


class CropLayers(NamedTuple):
    """The map layers the egocentric crop samples, each ``[nx, ny]`` on the source's grid
    (views, not copies). Masks read nonzero as true; a cell is known where
    ``occupancy_known`` or ``elevation_known`` is.

    Attributes:
        logodds: Occupancy log-odds (0: p = 0.5).
        occupancy_known: Observed by the occupancy layer.
        elevation_known: Observed by the elevation layer.
        cost: Traversability cost in [0, 1].
        lethal: Lethal cells.
        cost_unknown: Cells whose cost is unknown.
        elevation: Heights, metres, world z.
        elevation_valid: Cells whose height is valid.
    """

    logodds: np.ndarray
    occupancy_known: np.ndarray
    elevation_known: np.ndarray
    cost: np.ndarray
    lethal: np.ndarray
    cost_unknown: np.ndarray
    elevation: np.ndarray
    elevation_valid: np.ndarray


class MapLayers(Protocol):
    """What the observation reads from a map source (all on one 2D world grid)."""

    grid: GridSpec
    # Optional: True where observation_layers never changes (its result is then encoded
    # once per layers object, see crop_codes).
    static: bool

    # The layers the egocentric crop samples; they must be current under the square of
    # half-size ``half_size`` (metres) at ``pose2d`` (world x, y, yaw), or everywhere when
    # these are None.
    def observation_layers(self, pose2d=None, half_size=None) -> CropLayers: ...

    def occupancy(self) -> np.ndarray: ...  # [nx, ny] float probability, 0.5 unknown
    def traversability(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...  # cost, lethal, unknown
    def elevation(self) -> tuple[np.ndarray, np.ndarray]: ...  # heights [m], valid mask
    def known(self) -> np.ndarray: ...  # [nx, ny] bool


class EgoGridObservation:
    """Robot-aligned crop of the map layers.

    Args:
        size: Crop height and width, cells (>= 36 for SB3's CNN policies).
        resolution: Crop cell size, metres.
        elevation_range: Heights beyond ± this (metres, relative to the robot) saturate.
    """

    def __init__(
        self, *, size: int = 64, resolution: float = 0.25, elevation_range: float = 2.0
    ) -> None:
        if size < 36:
            raise ValueError(f"grid_size must be >= 36 (SB3 image policies), got {size}")
        if resolution <= 0:
            raise ValueError(f"grid_resolution must be > 0, got {resolution}")
        self.size = int(size)
        self.resolution = float(resolution)
        self.elevation_range = float(elevation_range)
        centers = (self.size / 2 - np.arange(self.size) - 0.5) * self.resolution
        fwd = centers  # row 0 is ahead
        left = centers  # column 0 is left
        self._fwd, self._left = np.meshgrid(fwd, left, indexing="ij")  # [H, W]
        self._static_src: CropLayers | None = None  # the static layers last encoded
        self._static_codes: np.ndarray | None = None

    def space(self) -> spaces.Box:
        return spaces.Box(0, 255, (len(GRID_CHANNELS), self.size, self.size), np.uint8)

    @property
    def reach(self) -> float:
        """Distance (metres, along the robot's axes) from the robot to the farthest crop
        cell centre."""
        return (0.5 * self.size - 0.5) * self.resolution

    def cells_world(self, pose2d: np.ndarray) -> np.ndarray:
        """World ``(x, y)`` of every crop cell centre, ``[H, W, 2]`` metres."""
        x, y, yaw = (float(v) for v in pose2d)
        c, s = np.cos(yaw), np.sin(yaw)
        return np.stack(
            [x + c * self._fwd - s * self._left, y + s * self._fwd + c * self._left], axis=-1
        )

    def observe(self, layers: MapLayers, pose2d: np.ndarray, z_robot: float) -> np.ndarray:
        """``[4, H, W]`` uint8 crop at robot pose ``(x, y, yaw)`` (world, m and rad).

        Layers that never change (``layers.static``: ground truth) are encoded to bytes
        once (:func:`crop_codes`) and the crop gathers those; the bytes are the same.
        """
        out = np.empty((4, self.size, self.size), dtype=np.uint8)
        g = layers.grid
        pose = (float(pose2d[0]), float(pose2d[1]), float(pose2d[2]))
        grid = (float(g.origin[0]), float(g.origin[1]), float(g.resolution))
        src = layers.observation_layers(pose2d, self.reach)
        if getattr(layers, "static", False):
            if self._static_src is not src:
                self._static_src, self._static_codes = src, crop_codes(src)
            _ego_crop_coded(
                pose, self._fwd, self._left, grid, self._static_codes, src.elevation,
                float(z_robot), self.elevation_range, out,
            )  # fmt: skip
        else:
            _ego_crop(
                pose, self._fwd, self._left, grid, src, float(z_robot), self.elevation_range, out
            )
        return out


def crop_codes(layers: CropLayers) -> np.ndarray:
    """``[nx, ny, 4]`` uint8 per-cell bytes of the crop's time-invariant channels:
    occupancy, cost, whether the height is valid (0/1) and known (0/255); unknown cells
    read 128, 128, 0, 0. The elevation channel is relative to the robot, so it is not
    here."""
    codes = np.empty((*layers.logodds.shape, 4), dtype=np.uint8)
    _encode_cells(layers, codes)
    return codes


@numba.njit(cache=True, inline="always")
def _occupancy_u8(logodds):
    """Occupancy byte of a log-odds value: ``rint(255 p)``."""
    p = 1.0 / (1.0 + np.exp(-logodds))
    return min(255, max(0, int(np.rint(p * 255.0))))


@numba.njit(cache=True, inline="always")
def _cost_u8(lethal, unknown, cost):
    """Cost byte: 255 lethal, 128 unknown, else ``rint(254 cost)`` (cost clipped to
    [0, 1], NaN read as 0)."""
    if lethal:
        return 255
    if unknown:
        return 128
    cost = 0.0 if cost != cost else min(max(cost, 0.0), 1.0)
    return int(np.rint(cost * 254.0))


@numba.njit(cache=True, inline="always")
def _elevation_u8(elevation, z_robot, elevation_range):
    """Elevation byte of a height (metres, world z) relative to ``z_robot``: ±
    ``elevation_range`` m to 0..255."""
    rel = min(max((elevation - z_robot) / elevation_range, -1.0), 1.0)
    return int(np.rint((rel + 1.0) * 127.5))


@numba.njit(cache=True, inline="always")
def source_cell(x, y, c, s, fwd, left, x0, y0, res, nx, ny):
    """The source-grid cell ``(i, j)`` under the crop offset ``(fwd, left)`` (metres,
    robot frame) of a robot at ``(x, y)`` with heading ``(cos, sin)``; ``(-1, -1)``
    outside the grid."""
    px = x + c * fwd - s * left
    py = y + s * fwd + c * left
    fi = np.floor((px - x0) / res)
    fj = np.floor((py - y0) / res)
    if fi >= 0 and fj >= 0 and fi < nx and fj < ny:
        return int(fi), int(fj)
    return -1, -1


@numba.njit(cache=True, inline="always")
def _write_unknown(out, r, k):
    out[0, r, k] = 128
    out[1, r, k] = 128
    out[2, r, k] = 128
    out[3, r, k] = 0


@numba.njit(cache=True, nogil=True)
def _encode_cells(layers, codes):
    """Fill ``codes`` (see :func:`crop_codes`) from :class:`CropLayers`."""
    logodds, known_a, known_b = layers.logodds, layers.occupancy_known, layers.elevation_known
    cost, lethal, cost_unknown = layers.cost, layers.lethal, layers.cost_unknown
    elevation_valid = layers.elevation_valid
    nx, ny = logodds.shape
    for i in range(nx):
        for j in range(ny):
            if not (known_a[i, j] or known_b[i, j]):
                codes[i, j, 0] = 128
                codes[i, j, 1] = 128
                codes[i, j, 2] = 0
                codes[i, j, 3] = 0
                continue
            codes[i, j, 0] = _occupancy_u8(logodds[i, j])
            codes[i, j, 1] = _cost_u8(lethal[i, j], cost_unknown[i, j], cost[i, j])
            codes[i, j, 2] = 1 if elevation_valid[i, j] else 0
            codes[i, j, 3] = 255


@numba.njit(cache=True, nogil=True)
def _ego_crop(pose2d, fwd, left, grid, layers, z_robot, elevation_range, out):
    """Nearest-cell sampling of the map layers into the ``[4, H, W]`` uint8 crop.

    Args:
        pose2d: Robot ``(x, y, yaw)``, world frame, metres and radians (floats).
        fwd, left: ``[H, W]`` crop cell offsets, metres, robot frame (FLU).
        grid: ``(x0, y0, res)``: the map grid's origin and cell size, metres.
        layers: :class:`CropLayers`.
        z_robot: Robot height, metres (world); elevations are relative to it.
        elevation_range: Heights beyond +- this (metres) saturate.
        out: ``[4, H, W]`` uint8 (written).
    """
    x, y, yaw = pose2d
    x0, y0, res = grid
    c = np.cos(yaw)
    s = np.sin(yaw)
    logodds, known_a, known_b = layers.logodds, layers.occupancy_known, layers.elevation_known
    cost, lethal, cost_unknown = layers.cost, layers.lethal, layers.cost_unknown
    elevation, elevation_valid = layers.elevation, layers.elevation_valid
    nx, ny = logodds.shape
    h, w = fwd.shape
    for r in range(h):
        for k in range(w):
            i, j = source_cell(x, y, c, s, fwd[r, k], left[r, k], x0, y0, res, nx, ny)
            if i < 0 or not (known_a[i, j] or known_b[i, j]):
                _write_unknown(out, r, k)
                continue
            out[0, r, k] = _occupancy_u8(logodds[i, j])
            out[1, r, k] = _cost_u8(lethal[i, j], cost_unknown[i, j], cost[i, j])
            if elevation_valid[i, j]:
                out[2, r, k] = _elevation_u8(elevation[i, j], z_robot, elevation_range)
            else:
                out[2, r, k] = 128
            out[3, r, k] = 255


@numba.njit(cache=True, nogil=True)
def _ego_crop_coded(pose2d, fwd, left, grid, codes, elevation, z_robot, elevation_range, out):
    """:func:`_ego_crop` from :func:`crop_codes` bytes (and the heights, ``[nx, ny]``
    metres, world z); the other arguments are :func:`_ego_crop`'s."""
    x, y, yaw = pose2d
    x0, y0, res = grid
    c = np.cos(yaw)
    s = np.sin(yaw)
    nx, ny = elevation.shape
    h, w = fwd.shape
    for r in range(h):
        for k in range(w):
            i, j = source_cell(x, y, c, s, fwd[r, k], left[r, k], x0, y0, res, nx, ny)
            if i < 0 or codes[i, j, 3] == 0:
                _write_unknown(out, r, k)
                continue
            out[0, r, k] = codes[i, j, 0]
            out[1, r, k] = codes[i, j, 1]
            if codes[i, j, 2]:
                out[2, r, k] = _elevation_u8(elevation[i, j], z_robot, elevation_range)
            else:
                out[2, r, k] = 128
            out[3, r, k] = 255


class GoalObservation:
    """The goal in the robot frame: ``(distance [m], sin(bearing), cos(bearing))``.

    Args:
        max_distance: Upper bound of the distance entry (finite bounds), metres.
    """

    def __init__(self, max_distance: float = 200.0) -> None:
        self.max_distance = float(max_distance)

    def space(self) -> spaces.Box:
        return spaces.Box(
            np.array([0.0, -1.0, -1.0], np.float32),
            np.array([self.max_distance, 1.0, 1.0], np.float32),
            dtype=np.float32,
        )

    def observe(self, pose2d: np.ndarray, goal: np.ndarray) -> np.ndarray:
        dx, dy = float(goal[0] - pose2d[0]), float(goal[1] - pose2d[1])
        bearing = math.atan2(dy, dx) - float(pose2d[2])
        dist = min(math.hypot(dx, dy), self.max_distance)
        return np.array([dist, math.sin(bearing), math.cos(bearing)], dtype=np.float32)


class StateObservation:
    """Proprioception: ``(forward speed [m/s], yaw rate [rad/s], roll [rad], pitch [rad])``."""

    LIMITS = np.array([5.0, 10.0, np.pi, np.pi / 2], dtype=np.float32)
    _limits = tuple(float(v) for v in LIMITS)  # the same, as floats

    def space(self) -> spaces.Box:
        return spaces.Box(-self.LIMITS, self.LIMITS, dtype=np.float32)

    def observe(self, state) -> np.ndarray:
        raw = (state.linear_velocity[0], state.angular_velocity[2], state.rpy[0], state.rpy[1])
        return np.array(
            [min(max(float(v), -lim), lim) for v, lim in zip(raw, self._limits, strict=True)],
            dtype=np.float32,
        )


class LidarRangeObservation:
    """Raw LiDAR ranges, min-pooled over blocks of adjacent columns and normalised.

    Each output cell holds the nearest return of ``columns_per_cell`` adjacent columns,
    divided by the max range; no return reads 1.0. Shape ``[channels, columns/k]`` float32.

    Args:
        channels, columns: The sensor's pattern shape.
        max_range: Sensor max range, metres.
        downsample: Adjacent columns merged per output cell.
    """

    def __init__(self, channels: int, columns: int, max_range: float, downsample: int = 8):
        if downsample < 1 or columns % downsample:
            raise ValueError(
                f"lidar_downsample ({downsample}) must divide the column count ({columns})"
            )
        self.shape = (channels, columns // downsample)
        self.k = downsample
        self.max_range = float(max_range)

    def space(self) -> spaces.Box:
        return spaces.Box(0.0, 1.0, self.shape, dtype=np.float32)

    def observe(self, ranges: np.ndarray) -> np.ndarray:
        r = np.minimum(ranges, self.max_range) / self.max_range
        return r.reshape(self.shape[0], self.shape[1], self.k).min(axis=2).astype(np.float32)
