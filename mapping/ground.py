"""Per-scan ground segmentation: height of each return above the local ground.

Slope-based filter (Vosselman, 2000) on a coarse grid: the lowest return of each coarse
cell is a ground candidate; the local ground under a point ``p`` is the lowest cone
``z_c + tan(max_ground_slope) * |p_xy - c_xy|`` over the candidates ``c`` of the 3x3 coarse
cells around ``p``. A return is then

* ground (class 0) if it stands at most ``obstacle_height`` above that ground,
* an obstacle (class 1) if it stands higher, up to ``clearance_height``,
* overhead (class 2) if it stands more than ``clearance_height`` above the lowest
  candidate (tree canopies the robot passes under). The slope allowance of the cone is
  left out here, so that it never pulls a canopy down into the obstacle band.
"""

from __future__ import annotations

import numpy as np
from numba import njit

GROUND = 0
OBSTACLE = 1
OVERHEAD = 2


@njit(cache=True)
def _segment_kernel(
    points, hit, lower, cell, nx, ny, tan_slope, obstacle_height, clearance_height, cls, height
):
    n = points.shape[0]
    zmin = np.full(nx * ny, np.inf)
    xmin = np.zeros(nx * ny)
    ymin = np.zeros(nx * ny)
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    for i in range(n):
        if not hit[i]:
            cx[i] = -1
            cy[i] = -1
            continue
        gx = np.floor((points[i, 0] - lower[0]) / cell)
        gy = np.floor((points[i, 1] - lower[1]) / cell)
        if gx >= 0 and gx < nx and gy >= 0 and gy < ny:
            ix = int(gx)
            iy = int(gy)
            cx[i] = ix
            cy[i] = iy
            k = ix * ny + iy
            if points[i, 2] < zmin[k]:
                zmin[k] = points[i, 2]
                xmin[k] = points[i, 0]
                ymin[k] = points[i, 1]
        else:
            cx[i] = -1
            cy[i] = -1
    for i in range(n):
        if cx[i] < 0:
            cls[i] = GROUND
            height[i] = 0.0
            continue
        ground = np.inf
        lowest = np.inf
        for jx in range(max(cx[i] - 1, 0), min(cx[i] + 2, nx)):
            for jy in range(max(cy[i] - 1, 0), min(cy[i] + 2, ny)):
                k = jx * ny + jy
                if zmin[k] < np.inf:
                    if zmin[k] < lowest:
                        lowest = zmin[k]
                    ddx = points[i, 0] - xmin[k]
                    ddy = points[i, 1] - ymin[k]
                    g = zmin[k] + tan_slope * np.sqrt(ddx * ddx + ddy * ddy)
                    if g < ground:
                        ground = g
        h = points[i, 2] - ground
        if h < 0.0:
            h = 0.0
        height[i] = h
        if points[i, 2] - lowest > clearance_height:
            cls[i] = OVERHEAD
        elif h > obstacle_height:
            cls[i] = OBSTACLE
        else:
            cls[i] = GROUND


def segment_ground(
    points_world: np.ndarray,
    lower_xy: np.ndarray,
    extent_xy: np.ndarray,
    cell_size: float,
    max_ground_slope: float,
    obstacle_height: float,
    clearance_height: float,
    hit: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Classify returns as ground / obstacle / overhead.

    Args:
        points_world: ``[N, 3]`` finite float64 points, metres, world frame.
        lower_xy: ``[2]`` minimum corner of the area to segment, metres.
        extent_xy: ``[2]`` size of that area, metres; points outside are ground.
        cell_size: Coarse cell size, metres.
        max_ground_slope: Steepest slope still taken as ground, radians.
        obstacle_height: Minimum height above ground of an obstacle return, metres.
        clearance_height: Height above ground above which returns are overhead, metres.
        hit: Optional ``[N]`` bool; no-return rows never serve as ground candidates.

    Returns:
        ``(classes, height)``: ``[N]`` int8 (0 ground, 1 obstacle, 2 overhead) and
        ``[N]`` float64 height above the local ground, metres (0 for points outside).
    """
    pts = np.ascontiguousarray(points_world, dtype=np.float64)
    n = pts.shape[0]
    cls = np.zeros(n, dtype=np.int8)
    height = np.zeros(n, dtype=np.float64)
    nx = max(1, int(np.ceil(float(extent_xy[0]) / cell_size)))
    ny = max(1, int(np.ceil(float(extent_xy[1]) / cell_size)))
    hit_a = np.ones(n, dtype=np.bool_) if hit is None else np.ascontiguousarray(hit, dtype=bool)
    _segment_kernel(
        pts,
        hit_a,
        np.asarray(lower_xy, dtype=np.float64),
        float(cell_size),
        nx,
        ny,
        float(np.tan(max_ground_slope)),
        float(obstacle_height),
        float(clearance_height),
        cls,
        height,
    )
    return cls, height
