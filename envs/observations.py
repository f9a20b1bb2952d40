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

from typing import Protocol

import numpy as np
from gymnasium import spaces

from mapping.grid import GridSpec

GRID_CHANNELS = ("occupancy", "cost", "elevation", "known")
UNKNOWN_U8 = 128


class MapLayers(Protocol):
    """What the observation reads from a map source (all on one 2D world grid)."""

    grid: GridSpec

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

    def space(self) -> spaces.Box:
        return spaces.Box(0, 255, (len(GRID_CHANNELS), self.size, self.size), np.uint8)

    def cells_world(self, pose2d: np.ndarray) -> np.ndarray:
        """World ``(x, y)`` of every crop cell centre, ``[H, W, 2]`` metres."""
        x, y, yaw = (float(v) for v in pose2d)
        c, s = np.cos(yaw), np.sin(yaw)
        return np.stack(
            [x + c * self._fwd - s * self._left, y + s * self._fwd + c * self._left], axis=-1
        )

    def observe(self, layers: MapLayers, pose2d: np.ndarray, z_robot: float) -> np.ndarray:
        """``[4, H, W]`` uint8 crop at robot pose ``(x, y, yaw)`` (world, m and rad)."""
        idx, inside = layers.grid.world_to_index(self.cells_world(pose2d))
        ii = np.where(inside, idx[..., 0], 0)
        jj = np.where(inside, idx[..., 1], 0)
        known = layers.known()[ii, jj] & inside
        occ = layers.occupancy()[ii, jj]
        cost, lethal, unknown = layers.traversability()
        cost, lethal, unknown = cost[ii, jj], lethal[ii, jj], unknown[ii, jj]
        mean, valid = layers.elevation()
        elev = np.where(valid[ii, jj], mean[ii, jj] - z_robot, np.nan)
        out = np.empty((4, self.size, self.size), dtype=np.uint8)
        out[0] = np.where(known, np.clip(np.rint(occ * 255), 0, 255), UNKNOWN_U8)
        cost_u8 = np.where(lethal, 255, np.clip(np.rint(np.nan_to_num(cost) * 254), 0, 254))
        out[1] = np.where(known & ~unknown, cost_u8, UNKNOWN_U8)
        rel = np.clip(np.nan_to_num(elev) / self.elevation_range, -1.0, 1.0)
        out[2] = np.where(known & np.isfinite(elev), np.rint((rel + 1) * 127.5), UNKNOWN_U8)
        out[3] = np.where(known, 255, 0)
        return out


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
        dx, dy = goal[0] - pose2d[0], goal[1] - pose2d[1]
        bearing = np.arctan2(dy, dx) - pose2d[2]
        dist = min(float(np.hypot(dx, dy)), self.max_distance)
        return np.array([dist, np.sin(bearing), np.cos(bearing)], dtype=np.float32)


class StateObservation:
    """Proprioception: ``(forward speed [m/s], yaw rate [rad/s], roll [rad], pitch [rad])``."""

    LIMITS = np.array([5.0, 10.0, np.pi, np.pi / 2], dtype=np.float32)

    def space(self) -> spaces.Box:
        return spaces.Box(-self.LIMITS, self.LIMITS, dtype=np.float32)

    def observe(self, state) -> np.ndarray:
        raw = np.array(
            [state.linear_velocity[0], state.angular_velocity[2], state.rpy[0], state.rpy[1]],
            dtype=np.float32,
        )
        return np.clip(raw, -self.LIMITS, self.LIMITS)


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
