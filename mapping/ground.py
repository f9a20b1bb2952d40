"""Per-scan ground segmentation: height of each return above the local ground.

Slope-based filter (Vosselman, 2000) on a coarse grid. The lowest return of each coarse
cell is a ground candidate. Ground cannot rise faster than ``tan(max_ground_slope)``, so
each candidate is first lowered to the lowest cone ``z_c' + tan(max_ground_slope) * d``
reaching it from any other candidate ``c'`` (a two-pass chamfer propagation over the
coarse grid; empty cells pass the cones on from their centres). This is what keeps the
middle of a wide object from being taken as ground: the lowest return in a cell inside a
3 m thick hedge, or on top of a 1.5 m rock, is far from every real ground candidate and
stands higher than the slope allows, so the propagated ground lies below it.

The local ground under a point ``p`` is then the lowest cone
``z_c + tan(max_ground_slope) * |p_xy - c_xy|`` over the (propagated) candidates ``c`` of
the 3x3 coarse cells around ``p``. A return is

* ground (class 0) if it stands at most ``obstacle_height`` above that ground,
* an obstacle (class 1) if it stands higher, up to ``clearance_height``,
* overhead (class 2) if it stands more than ``clearance_height`` above the lowest raw
  candidate of those 3x3 cells (tree canopies the robot passes under). Neither the
  slope allowance nor the propagation is used here, so that neither pulls a canopy down
  into the obstacle band nor pushes a hillside up into the overhead class.
"""

from __future__ import annotations

import numpy as np
from numba import njit

GROUND = 0
OBSTACLE = 1
OVERHEAD = 2


@njit(cache=True, nogil=True, inline="always")
def _cone(zk, xk, yk, zq, xq, yq, tan_slope):
    """``zk`` lowered to the cone from ``(xq, yq, zq)`` at ``(xk, yk)`` if that is lower
    (branch-free: a square root costs less than a mispredicted test)."""
    dx = xk - xq
    dy = yk - yq
    return min(zk, zq + tan_slope * np.sqrt(dx * dx + dy * dy))


@njit(cache=True, nogil=True)
def _chamfer(zeff, px, py, ny, x0, x1, y0, y1, tan_slope):
    """Two raster passes over ``[x0, x1] x [y0, y1]``: lower each cell to the cones from
    its four already-visited neighbours (those before it in C order, then those after)."""
    for s in (1, -1):
        _chamfer_pass(zeff, px, py, ny, x0, x1, y0, y1, tan_slope, s)


@njit(cache=True, nogil=True)
def _chamfer_pass(zeff, px, py, ny, x0, x1, y0, y1, tan_slope, s):
    """One raster pass of :func:`_chamfer` (``s = 1`` forward, ``-1`` backward)."""
    forward = s > 0
    for a in range(x1 - x0 + 1):
        ix = x0 + a if forward else x1 - a
        for b in range(y1 - y0 + 1):
            iy = y0 + b if forward else y1 - b
            k = ix * ny + iy
            zk = zeff[k]
            xk = px[k]
            yk = py[k]
            if b > 0:
                q = k - s
                zk = _cone(zk, xk, yk, zeff[q], px[q], py[q], tan_slope)
            if a > 0:
                q = k - s * ny
                zk = _cone(zk, xk, yk, zeff[q], px[q], py[q], tan_slope)
                if iy > y0:
                    zk = _cone(zk, xk, yk, zeff[q - 1], px[q - 1], py[q - 1], tan_slope)
                if iy < y1:
                    zk = _cone(zk, xk, yk, zeff[q + 1], px[q + 1], py[q + 1], tan_slope)
            zeff[k] = zk


@njit(cache=True, nogil=True)
def _segment_kernel(
    points, hit, lower, cell, nx, ny, tan_slope, obstacle_height, clearance_height, cls, height
):
    """The work of :func:`segment_ground`, writing ``cls`` and ``height`` in place.

    The lowest hit per coarse cell (``nx x ny`` cells of ``cell`` metres from ``lower``)
    is a ground candidate. The local ground under a return is the lowest of the cones
    ``z + tan_slope * distance`` rising from the candidates (spread over the grid by a
    two-pass chamfer, read from the return's 3x3 cells): its height above that (metres)
    makes it an obstacle above ``obstacle_height``, ground otherwise; a return more than
    ``clearance_height`` above the lowest candidate of its 3x3 cells is overhead.
    """
    n = points.shape[0]
    # the coarse grid with a ring of empty cells around it: the 3x3 search below never
    # leaves it (empty cells are inf, their cones too)
    pny = ny + 2
    size = (nx + 2) * pny
    zmin = np.full(size, np.inf)
    px = np.zeros(size)
    py = np.zeros(size)
    ck = np.empty(n, np.int64)
    inv = 1.0 / cell
    x0 = np.int64(nx)
    x1 = np.int64(-1)
    y0 = np.int64(ny)
    y1 = np.int64(-1)
    for i in range(n):
        ck[i] = -1
        if not hit[i]:
            continue
        gx = np.floor((points[i, 0] - lower[0]) * inv)
        gy = np.floor((points[i, 1] - lower[1]) * inv)
        if gx >= 0 and gx < nx and gy >= 0 and gy < ny:
            ix = int(gx)
            iy = int(gy)
            k = (ix + 1) * pny + iy + 1
            ck[i] = k
            if points[i, 2] < zmin[k]:
                zmin[k] = points[i, 2]
                px[k] = points[i, 0]
                py[k] = points[i, 1]
            x0 = min(x0, ix)
            x1 = max(x1, ix)
            y0 = min(y0, iy)
            y1 = max(y1, iy)
    zeff = zmin.copy()
    # empty cells relay the cones from their centres (one cell beyond the candidates'
    # box too: the 3x3 search below reads them)
    for ix in range(max(x0 - 1, 0), min(x1 + 2, nx)):
        for iy in range(max(y0 - 1, 0), min(y1 + 2, ny)):
            k = (ix + 1) * pny + iy + 1
            if zmin[k] == np.inf:
                px[k] = lower[0] + (ix + 0.5) * cell
                py[k] = lower[1] + (iy + 0.5) * cell
    # two-pass chamfer propagation of the candidate cones over the candidates' box
    if x1 >= x0:
        _chamfer(zeff, px, py, pny, x0 + 1, x1 + 1, y0 + 1, y1 + 1, tan_slope)
    for i in range(n):
        k0 = ck[i]
        if k0 < 0:
            cls[i] = GROUND
            height[i] = 0.0
            continue
        x = points[i, 0]
        y = points[i, 1]
        # the lowest cone of the 3x3 cells, branch-free
        ground = np.inf
        lowest = np.inf
        for dk in (-pny - 1, -pny, -pny + 1, -1, 0, 1, pny - 1, pny, pny + 1):
            k = k0 + dk
            lowest = min(lowest, zmin[k])
            ground = _cone(ground, x, y, zeff[k], px[k], py[k], tan_slope)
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
        ``[N]`` float64 height above the local ground, metres, >= 0 (0 for points outside
        and for no-return rows).
    """
    pts = np.ascontiguousarray(points_world, dtype=np.float64)
    n = pts.shape[0]
    cls = np.empty(n, dtype=np.int8)
    height = np.empty(n, dtype=np.float64)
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
