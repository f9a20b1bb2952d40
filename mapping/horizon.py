"""The obstacle horizon of a 2D scan: how near its obstacle returns come in each direction.

Directions from the sensor are binned on the *pseudo-angle*, a monotone stand-in for
``atan2`` that needs no trigonometry. The free-band rule (:mod:`offroad.mapping.free_band`)
uses the horizon to skip, on each beam, the part that no obstacle return of the scan can
reach.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Direction bins over the pseudo-angle's range of 4 (a full turn), about 0.35 degrees
#: each on average: a bin's horizon is the nearest obstacle anywhere in its directions,
#: so finer bins let more beams skip further.
HORIZON_BINS = 1024


@njit(cache=True, nogil=True, inline="always")
def pseudo_angle(x, y):
    """A monotone stand-in for ``atan2(y, x)``, in ``(-2, 2]`` (0 for the zero vector)."""
    s = abs(x) + abs(y)
    if s == 0.0:
        return 0.0
    pa = y / s
    if x < 0.0:
        pa = (2.0 if y >= 0.0 else -2.0) - pa
    return pa


@njit(cache=True, nogil=True, inline="always")
def _bin_of(pa):
    """Direction bin (``[0, HORIZON_BINS)``) of pseudo-angle ``pa``."""
    b = int(np.floor((pa + 2.0) * (HORIZON_BINS / 4.0)))
    return min(max(b, 0), HORIZON_BINS - 1)


@njit(cache=True, nogil=True, inline="always")
def direction_bin(x, y):
    """Direction bin (``[0, HORIZON_BINS)``) of the vector ``(x, y)``."""
    return _bin_of(pseudo_angle(x, y))


@njit(cache=True, nogil=True, inline="always")
def direction_bins(x0, x1, y0, y1):
    """``(b_lo, b_hi)``: the direction bins ``b_lo..b_hi`` (modulo ``HORIZON_BINS``) that
    hold every direction from the origin into the box ``[x0, x1] x [y0, y1]``, which
    must not contain the origin; widened by one bin on each side."""
    lo = np.inf  # least and largest corner directions
    hi = -np.inf
    lo_pos = np.inf  # across the branch cut at -x: least of the positive ones,
    hi_neg = -np.inf  # largest of the negative ones
    for px, py in ((x0, y0), (x1, y0), (x0, y1), (x1, y1)):
        pa = pseudo_angle(px, py)
        lo = min(lo, pa)
        hi = max(hi, pa)
        if pa >= 0.0:
            lo_pos = min(lo_pos, pa)
        else:
            hi_neg = max(hi_neg, pa)
    if hi - lo > 2.0:  # a box spans less than a half turn: it is across the cut
        return _bin_of(lo_pos) - 1, _bin_of(hi_neg) + 1 + HORIZON_BINS
    return _bin_of(lo) - 1, _bin_of(hi) + 1


@njit(cache=True, nogil=True)
def obstacle_horizon(cells, ny, gx, gy, grow):
    """Per direction bin from a grid point, the least distance to one of the listed cells
    (each grown by ``grow`` on every side) that covers any direction of the bin.

    Args:
        cells: ``[K]`` int64 flat indices of 2D cells (``ix * ny + iy``).
        ny: Cells along y.
        gx, gy: The point, grid coordinates (the sensor's x-y position).
        grow: Growth of each cell on every side, cells (>= 0; 0: the cells as they are).

    Returns:
        ``[HORIZON_BINS]`` float64 distances, cells (inf: no listed cell in the bin; all 0
        when the point lies in a listed cell).
    """
    near = np.full(HORIZON_BINS, np.inf)
    for q in range(cells.shape[0]):
        ix = cells[q] // ny
        x0 = ix - gx - grow
        x1 = ix - gx + 1.0 + grow
        y0 = (cells[q] - ix * ny) - gy - grow
        y1 = (cells[q] - ix * ny) - gy + 1.0 + grow
        cx = min(max(0.0, x0), x1)
        cy = min(max(0.0, y0), y1)
        d = np.sqrt(cx * cx + cy * cy)
        if d <= 1e-9:  # the point is in (or on) the cell: every direction
            near[:] = 0.0
            return near
        b_lo, b_hi = direction_bins(x0, x1, y0, y1)
        for b in range(b_lo, b_hi + 1):
            k = b % HORIZON_BINS
            near[k] = min(near[k], d)
    return near
