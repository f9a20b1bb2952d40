"""Block skipping for the 2D free-band rule: walk a beam block by block, not cell by cell.

Before the part of a beam that runs through the free band, only obstacle returns of the
scan matter (they may stop the beam, see :mod:`offroad.mapping.free_band`). The cells
holding them also flag their ``BLOCK x BLOCK`` block; the beam is walked over the
coarse block grid and cell by cell only inside flagged blocks, which checks the same
cells as a walk from the sensor. (A beam through a cell corner exactly, as one from a
sensor on the lattice to a cell centre can be, may go round the corner on either side,
depending on where its walk starts: such ties are measure-zero and either side is the
beam.)
"""

from __future__ import annotations

from numba import njit

from offroad.mapping.free_band import traverse_band_2d
from offroad.mapping.traversal import NO_AXIS, advance, axis_walk, cell_of, clip_axis

#: Fine cells per side of the blocks that flag obstacle returns of the scan (2D): a beam
#: crosses about ``BLOCK`` times fewer blocks than cells, and is walked cell by cell only
#: inside the flagged ones.
BLOCK = 8

#: Margin (fraction of the beam part before the band) by which a run of flagged blocks
#: is widened on both sides, so that rounding never drops a cell on a block boundary.
_RUN_MARGIN = 1e-9


@njit(cache=True, nogil=True, inline="always")
def blocks_along(n):
    """Blocks along an axis of ``n`` fine cells."""
    return (n + BLOCK - 1) // BLOCK


@njit(cache=True, nogil=True, inline="always")
def block_index(cx, cy, blk_ny):
    """Flat index of the block holding fine cell ``(cx, cy)``; ``blk_ny`` blocks along y."""
    return (cx // BLOCK) * blk_ny + cy // BLOCK


@njit(cache=True, nogil=True)
def band_beam_2d(arrays, scan_id, beam, t0, t1, grid, model, include_end, u_start):
    """Clear the part ``[t0, t1]`` of one beam (2D, ``t = 0`` at the sensor), stopping
    under obstacles as :func:`offroad.mapping.free_band.traverse_band_2d` does from the
    sensor.

    The part before ``t0`` is only looked at inside the blocks that hold obstacle
    returns of this scan (``blk_stamp == scan_id``): it is walked block by block, and
    cell by cell only inside those blocks. The walk begins at the fraction ``u_start``
    of that part (the caller knows that no obstacle return of the scan lies on it
    before; 1 or more: no walk).

    Args:
        arrays: :data:`offroad.mapping.records.Occupancy2DArrays` (modified in place).
        scan_id: Id of this scan (>= 2).
        beam: ``(x0, y0, x1, y1, z0, z1)``: sensor and end, x-y in grid coordinates, z in
            metres (world).
        t0, t1: The part to clear, fractions of the beam.
        grid: :data:`offroad.mapping.records.GridArrays`.
        model: :data:`offroad.mapping.records.LogOddsParams`.
        include_end: Whether the cell at ``t1`` is cleared too.
        u_start: Where the walk before ``t0`` begins, a fraction of ``[0, t0]``.

    Returns:
        Number of cells updated.
    """
    gx0, gy0, gx1, gy1, z_origin, z_end = beam
    dx = gx1 - gx0
    dy = gy1 - gy0
    dz = z_end - z_origin
    check_end = t0 > 0.0 and u_start < 1.0  # runtime flag: one signature for both calls
    if check_end:
        inv_b = 1.0 / BLOCK
        nbx = blocks_along(grid.shape[0])
        nby = blocks_along(grid.shape[1])
        bx0 = gx0 * inv_b
        by0 = gy0 * inv_b
        bdx = dx * t0 * inv_b
        bdy = dy * t0 * inv_b
        ix = 1.0 / bdx if bdx != 0.0 else 0.0
        iy = 1.0 / bdy if bdy != 0.0 else 0.0
        u0, u1 = clip_axis(bx0, bdx, ix, nbx, max(u_start, 0.0), 1.0)
        u0, u1 = clip_axis(by0, bdy, iy, nby, u0, u1)
        if u0 <= u1:
            cx = cell_of(bx0 + u0 * bdx, nbx)
            cy = cell_of(by0 + u0 * bdy, nby)
            ax = axis_walk(bx0, bdx, ix, cx, cell_of(bx0 + u1 * bdx, nbx), nby)
            ay = axis_walk(by0, bdy, iy, cy, cell_of(by0 + u1 * bdy, nby), 1)
            b = cx * nby + cy
            u_in = u0
            run_start = -1.0  # start of the current run of flagged blocks (-1: none)
            last = ax[3] + ay[3]
            for step in range(last + 1):
                u_out = min(ax[1], ay[1]) if step < last else u1
                flagged = arrays.blk_stamp[b] == scan_id
                if flagged and run_start < 0.0:
                    run_start = u_in
                if run_start >= 0.0 and (not flagged or step == last):
                    run_end = u_out if flagged else u_in
                    ta = max(run_start * t0 - _RUN_MARGIN, 0.0)
                    tb = min(run_end * t0 + _RUN_MARGIN, t0)
                    run = (
                        gx0 + ta * dx,
                        gy0 + ta * dy,
                        gx0 + tb * dx,
                        gy0 + tb * dy,
                        z_origin + ta * dz,
                        z_origin + tb * dz,
                    )
                    # s0 = 2 (past the run's end): nothing is cleared, only looked at
                    _, stopped = traverse_band_2d(arrays, scan_id, run, 2.0, grid, model, check_end)
                    if stopped:
                        return 0
                    run_start = -1.0
                if step == last:
                    break
                u_in = u_out
                b, ax, ay, _ = advance(b, ax, ay, NO_AXIS, 2)
    part = (
        gx0 + t0 * dx,
        gy0 + t0 * dy,
        gx0 + t1 * dx,
        gy0 + t1 * dy,
        z_origin + t0 * dz,
        z_origin + t1 * dz,
    )
    n, _ = traverse_band_2d(arrays, scan_id, part, 0.0, grid, model, include_end)
    return n
