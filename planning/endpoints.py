"""Start/goal handling shared by the grid planners: world -> cell, bounds, snapping."""

from __future__ import annotations

import math

import numpy as np

from offroad.mapping.grid import GridSpec
from offroad.planning.result import OutsideMapError


def world_to_cell(spec: GridSpec, point_world, name: str) -> tuple[int, int]:
    """Grid cell ``(ix, iy)`` of a world point ``(x, y[, ...])`` in metres.

    Raises:
        ValueError: if the point is not at least two finite numbers.
        OutsideMapError: if the point is outside the map (the message names ``name``).
    """
    p = point_world.ravel() if isinstance(point_world, np.ndarray) else point_world
    try:
        x, y = float(p[0]), float(p[1])
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"{name} must be finite (x, y) metres, got {point_world!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{name} must be finite (x, y) metres, got {point_world!r}")
    cell = spec.point_index((x, y))
    if cell is None:
        raise OutsideMapError(
            f"{name} ({x:.3f}, {y:.3f}) is outside the map "
            f"[{spec.lower.tolist()}, {spec.upper.tolist()})"
        )
    return cell[0], cell[1]


def check_cell(spec_shape: tuple[int, ...], cell, name: str) -> tuple[int, int]:
    """Validate an integer cell ``(ix, iy)``; raises ``OutsideMapError`` naming ``name``."""
    c = np.asarray(cell).ravel()
    if c.size != 2 or not np.all(np.equal(np.mod(c, 1), 0)):
        raise ValueError(f"{name} cell must be two integers (ix, iy), got {cell!r}")
    ix, iy = int(c[0]), int(c[1])
    if not (0 <= ix < spec_shape[0] and 0 <= iy < spec_shape[1]):
        raise OutsideMapError(
            f"{name} cell ({ix}, {iy}) is outside the map of shape {tuple(spec_shape)}"
        )
    return ix, iy


def snap_to_free(
    cost: np.ndarray,
    cell: tuple[int, int],
    radius_cells: float,
    toward: tuple[int, int] | None = None,
    corner_cutting: bool = False,
) -> tuple[int, int] | None:
    """Nearest cell with finite cost within ``radius_cells`` (cell-centre distance).

    With ``toward`` (a passable cell, the goal when snapping a start), the nearest cell
    from which ``toward`` can be reached wins over a nearer one in a pocket cut off from it
    (a robot whose own cell became impassable snaps to the open side, not into an enclosed
    unknown cell); if no cell in the radius connects, the nearest one is used. Reachability
    is the connectivity of the passable cells under the planners' move model: 4-connected
    without ``corner_cutting`` (a diagonal move needs both side cells), 8-connected with it.

    Returns ``cell`` itself if it is passable, ``None`` if no passable cell is near enough.
    Ties go to the lowest ``(ix, iy)`` in C order, so the result is deterministic.
    """
    ix, iy = cell
    if np.isfinite(cost[ix, iy]):
        return cell
    r = int(math.floor(radius_cells))
    if r <= 0:
        return None
    nx, ny = cost.shape
    x0, x1 = max(ix - r, 0), min(ix + r + 1, nx)
    y0, y1 = max(iy - r, 0), min(iy + r + 1, ny)
    win = cost[x0:x1, y0:y1]
    gx, gy = np.meshgrid(np.arange(x0, x1) - ix, np.arange(y0, y1) - iy, indexing="ij")
    d2 = (gx * gx + gy * gy).astype(np.float64)
    d2[~np.isfinite(win)] = np.inf
    d2[d2 > radius_cells * radius_cells] = np.inf
    if not np.isfinite(d2).any():
        return None
    if toward is not None and np.isfinite(cost[toward]):
        linked = _connected_to(np.isfinite(cost), toward, corner_cutting)[x0:x1, y0:y1]
        if np.isfinite(d2[linked]).any():
            d2[~linked] = np.inf
    k = int(np.argmin(d2))
    kx, ky = np.unravel_index(k, d2.shape)
    return int(x0 + kx), int(y0 + ky)


def _connected_to(passable: np.ndarray, cell: tuple[int, int], corner_cutting: bool):
    """``[nx, ny]`` bool: the passable cells in the connected component of ``cell``."""
    from scipy import ndimage

    structure = np.ones((3, 3), bool) if corner_cutting else None  # None: 4-connected
    labels, _ = ndimage.label(passable, structure=structure)
    return labels == labels[cell]


def resolve_endpoint(
    cost: np.ndarray,
    cell: tuple[int, int],
    snap_radius_cells: float,
    name: str,
    toward: tuple[int, int] | None = None,
    corner_cutting: bool = False,
) -> tuple[tuple[int, int] | None, str]:
    """Apply the snapping policy to a start or goal cell (``toward`` and
    ``corner_cutting``: see :func:`snap_to_free`).

    Returns:
        ``(cell, reason)``: the (possibly snapped) cell and ``""``, or ``None`` and the
        reason why it cannot be used.
    """
    if np.isfinite(cost[cell]):
        return cell, ""
    snapped = snap_to_free(cost, cell, snap_radius_cells, toward, corner_cutting)
    if snapped is None:
        if snap_radius_cells > 0:
            return None, (
                f"{name} cell {cell} is impassable and no passable cell lies within the snap radius"
            )
        return None, f"{name} cell {cell} is impassable"
    return snapped, ""


def cells_to_world(spec: GridSpec, cells: np.ndarray) -> np.ndarray:
    """``[K, 2]`` cell centres (metres) of ``[K, 2]`` integer cells inside the map (a
    planner's path; unchecked, unlike :meth:`GridSpec.index_to_world`)."""
    if len(cells) == 0:
        return np.zeros((0, 2), dtype=np.float64)
    return spec.lower + (cells + 0.5) * spec.resolution
