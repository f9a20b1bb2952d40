"""Traversability from elevation, slope, roughness, steps, semantics and occupancy.

Per cell (ETH traversability_estimation, Wermelinger et al. 2016):

* slope: ``acos(n_z)`` of the least-squares plane through the elevation means in a
  square window of radius ``slope_window_radius``;
* roughness: standard deviation of the residuals of that plane fit;
* step: the largest height difference between the cell and a cell of its window (radius
  ``step_window_radius``), i.e. ``max(max - h, h - min)`` over the window's elevation
  means (``max - min`` where the cell itself has no data);
* semantic cost: ``cost[label]`` of the cell's majority label;
* occupancy: the 2D occupancy state.

Each geometric layer becomes ``t = 1 - value / critical`` (0 at or above critical), the
semantic layer ``t = 1 - cost[label]``; the cost is
``max(1 - sum(w_i t_i) / sum(w_i), cost[label])`` over the layers that have data, in
[0, 1]. The semantic cost is a floor, not just one more term of the weighted mean: a
weighted mean dilutes it (flat mud, cost 0.5 at weight 0.2 of 1.0, would cost 0.1, and
a planner would never go round mud or water), while the floor keeps what the label says
and lets geometry only add to it (a steep bushy cell costs more than a flat one).

Lethal: any geometric layer at or above its critical value, a lethal majority label, or
an occupied cell. Cells whose majority label is *passable* (porous vegetation: bushes)
ignore the step and occupancy layers: they are occupied in the LiDAR but drivable, so
only their semantic cost counts. Unknown: no plane fit, no label and not occupied.
Unknown and lethal cells have cost 1; the masks are authoritative.

Critical values for the 4-wheel skid-steer robot (Husky-sized, 1.0 x 0.7 m, 50 kg,
wheel radius 0.165 m, climbs at most ~25 deg):

* ``slope_critical = 20 deg``: a margin below the ~25 deg failing slope (skid-steer
  turning on a slope needs extra traction);
* ``step_critical = 0.12 m``: below the 0.165 m wheel radius (a wheel climbs a step of
  well under its radius);
* ``roughness_critical = 0.05 m`` (ETH's default).

Measuring the step from the cell itself (rather than ``max - min`` over the whole window)
keeps a plain slope from reading as a step: a neighbour one diagonal away rises only
``sqrt(2) * res * tan(slope)`` (0.10 m at 0.2 m cells and 20 deg), so the slope layer,
not the step layer, decides on smooth slopes up to about 23 deg at that resolution.
Obstacle tops win in the elevation map (see :mod:`offroad.mapping.elevation`), so a cell that a
step edge crosses reads as the top and the full step height is seen next to it.

Only cells within the window radius of the cells touched by the latest scan are
recomputed (numba).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from offroad.mapping.arrays import flat_array, read_only_view
from offroad.mapping.config import TraversabilityConfig
from offroad.mapping.grid import GridSpec
from offroad.mapping.labels import DEFAULT_COST, DEFAULT_LETHAL, DEFAULT_PASSABLE, as_lut
from offroad.mapping.layer import LayerOutputs, ScanContext, register_layer

#: The inputs of a recompute, flat (``nx * ny``): elevation ``mean`` (float64, metres),
#: fused return ``count`` (uint32, 0 = no data), occupancy ``occ`` (int8: -1 unknown, 0
#: free, 1 occupied), majority ``label`` (int16, -1 none), and the drop-off layer's cost
#: floor ``drop_cost`` (float32 in [0, 1], 0: no hazard) and ``drop_lethal`` (bool), read
#: on cells without elevation data (:mod:`offroad.mapping.dropoff`).
TraversabilityInputs = namedtuple(
    "TraversabilityInputs", ["mean", "count", "occ", "label", "drop_cost", "drop_lethal"]
)

#: The cost model of a recompute: per-label tables ``cost_lut`` (float64 in [0, 1]),
#: ``lethal_lut`` and ``passable_lut`` (bool); cell size ``res`` (metres); window radii
#: ``rs`` (slope and roughness) and ``rh`` (step), cells; ``min_cells``, the known cells a
#: plane fit needs; ``crit``, the critical slope (rad), step (m) and roughness (m); and the
#: factor ``weights``.
TraversabilityModel = namedtuple(
    "TraversabilityModel",
    ["cost_lut", "lethal_lut", "passable_lut", "res", "rs", "rh", "min_cells", "crit", "weights"],
)

#: The per-cell state a recompute writes, flat (``nx * ny``): ``slope`` (rad), ``rough``
#: (m), ``step`` (m), ``cost`` in [0, 1], ``lethal``, ``unknown``, ``fitted``; and its
#: scratch: ``done`` (the id of the call that last computed each cell), ``changed`` (cells
#: whose state changed) and ``grade`` (cells to grade).
TraversabilityState = namedtuple(
    "TraversabilityState",
    [
        "slope",
        "rough",
        "step",
        "cost",
        "lethal",
        "unknown",
        "fitted",
        "done",
        "changed",
        "grade",
    ],
)


@njit(cache=True, nogil=True)
def _recompute_kernel(touched, n_window, nx, ny, inputs, model, state, done_id):
    """Recompute the traversability of the cells that ``touched`` reaches, in place.

    The first ``n_window`` flat indices of ``touched`` are cells whose elevation changed:
    every cell within ``max(rs, rh)`` cells of them is recomputed (slope, roughness and
    step read a window); the rest are cells whose occupancy or label changed, recomputed
    alone.

    Args:
        touched: ``[T]`` int64 flat indices (C order, grid ``nx x ny``).
        n_window: How many of ``touched`` (first) are elevation changes.
        nx, ny: Grid shape, cells.
        inputs: :data:`TraversabilityInputs`.
        model: :data:`TraversabilityModel`.
        state: :data:`TraversabilityState` (written; ``done`` gets ``done_id`` on every
            cell computed in this call, ``changed`` the cells whose lethal or unknown
            state or Nav2 grade ``round(252 * cost)`` changed).
        done_id: uint32 id of this call.

    Returns:
        ``(cells changed, cells recomputed, index of the first out-of-range touched
        cell or -1)``; nothing is written when an index is out of range.
    """
    mean, count, occ, label, drop_cost, drop_lethal = inputs
    cost_lut, lethal_lut, passable_lut, res, rs, rh, min_cells, crit, weights = model
    slope, rough, step, cost, lethal, unknown, fitted, done, changed, grade = state
    for t in range(touched.shape[0]):  # nothing is written for a bad index
        if touched[t] < 0 or touched[t] >= nx * ny:
            return 0, 0, t
    rd = max(rs, rh)
    n_changed = 0
    nlab = cost_lut.shape[0]
    n_grade = 0  # cells queued in ``grade`` (scratch) for step 4
    # 1. mark the cells to recompute, and the span of marked cells on each row
    row_lo = np.full(nx, ny, np.int64)
    row_hi = np.full(nx, -1, np.int64)
    # an elevation change reaches every window holding the cell (geometry and cost
    # recomputed); an occupancy or label change only the cell's cost (step 3)
    for t in range(n_window):
        k0 = touched[t]
        i0 = k0 // ny
        j0 = k0 % ny
        r = rd
        ja = max(j0 - r, 0)
        jb = min(j0 + r + 1, ny) - 1
        for i in range(max(i0 - r, 0), min(i0 + r + 1, nx)):
            for j in range(ja, jb + 1):
                done[i * ny + j] = done_id
            if ja < row_lo[i]:
                row_lo[i] = ja
            if jb > row_hi[i]:
                row_hi[i] = jb
    # 2. row by row, runs of marked cells: per-column sums over the window rows, then
    # per cell the sum of its window's columns. Every sum is taken in a fixed order
    # (rows, then columns, ascending), so a cell's result depends on its window only.
    width = ny + 2 * rs
    c_n = np.zeros(width, np.int64)
    c_a = np.zeros(width, np.int64)
    c_aa = np.zeros(width, np.int64)
    c_z = np.zeros(width)
    c_az = np.zeros(width)
    c_zz = np.zeros(width)
    c_lo = np.zeros(width)
    c_hi = np.zeros(width)
    for i in range(nx):
        if row_hi[i] < 0:
            continue
        j = row_lo[i]
        while j <= row_hi[i]:
            if done[i * ny + j] != done_id:
                j += 1
                continue
            ja = j
            while j <= row_hi[i] and done[i * ny + j] == done_id:
                j += 1
            jb = j - 1
            # column sums for the columns of this run's windows
            for b in range(max(ja - rs, 0), min(jb + rs + 1, ny)):
                n_b = 0
                a_b = 0
                aa_b = 0
                z_b = 0.0
                az_b = 0.0
                zz_b = 0.0
                lo_b = np.inf
                hi_b = -np.inf
                for a in range(max(i - rs, 0), min(i + rs + 1, nx)):
                    q = a * ny + b
                    if count[q] == 0:
                        continue
                    zq = mean[q]
                    da = a - i
                    n_b += 1
                    a_b += da
                    aa_b += da * da
                    z_b += zq
                    az_b += da * zq
                    zz_b += zq * zq
                    if abs(da) <= rh:
                        if zq < lo_b:
                            lo_b = zq
                        if zq > hi_b:
                            hi_b = zq
                c = b + rs
                c_n[c] = n_b
                c_a[c] = a_b
                c_aa[c] = aa_b
                c_z[c] = z_b
                c_az[c] = az_b
                c_zz[c] = zz_b
                c_lo[c] = lo_b
                c_hi[c] = hi_b
            for jc in range(ja, jb + 1):
                k = i * ny + jc
                ni = 0
                ia = 0
                ib = 0
                iaa = 0
                iab = 0
                ibb = 0
                sz = 0.0
                saz = 0.0
                sbz = 0.0
                szz = 0.0
                zlo = np.inf
                zhi = -np.inf
                for b in range(max(jc - rs, 0), min(jc + rs + 1, ny)):
                    c = b + rs
                    nb = c_n[c]
                    if nb == 0:
                        continue
                    db = b - jc
                    ni += nb
                    ia += c_a[c]
                    ib += db * nb
                    iaa += c_aa[c]
                    iab += db * c_a[c]
                    ibb += db * db * nb
                    sz += c_z[c]
                    saz += c_az[c]
                    sbz += db * c_z[c]
                    szz += c_zz[c]
                    if abs(db) <= rh:
                        if c_lo[c] < zlo:
                            zlo = c_lo[c]
                        if c_hi[c] > zhi:
                            zhi = c_hi[c]
                # moments in metres, heights centred on the window mean (exact x-y
                # moments from the integer offsets)
                n = float(ni)
                sx = ia * res
                sy = ib * res
                sxx = iaa * res * res
                sxy = iab * res * res
                syy = ibb * res * res
                zm = sz / n if ni > 0 else 0.0
                sxz = (saz - ia * zm) * res
                syz = (sbz - ib * zm) * res
                szz = szz - sz * zm
                sz = 0.0
                fit = False
                s_val = 0.0
                r_val = 0.0
                if n >= min_cells:
                    # Cramer's rule on the 3x3 normal equations
                    det = (
                        n * (sxx * syy - sxy * sxy)
                        - sx * (sx * syy - sxy * sy)
                        + sy * (sx * sxy - sxx * sy)
                    )
                    scale = n * (sxx + syy) * (sxx + syy) + 1e-300
                    if abs(det) > 1e-9 * scale:
                        inv_det = 1.0 / det
                        a0 = (
                            sz * (sxx * syy - sxy * sxy)
                            - sx * (sxz * syy - sxy * syz)
                            + sy * (sxz * sxy - sxx * syz)
                        ) * inv_det
                        bx = (
                            n * (sxz * syy - sxy * syz)
                            - sz * (sx * syy - sxy * sy)
                            + sy * (sx * syz - sxz * sy)
                        ) * inv_det
                        cy = (
                            n * (sxx * syz - sxz * sxy)
                            - sx * (sx * syz - sxz * sy)
                            + sz * (sx * sxy - sxx * sy)
                        ) * inv_det
                        fit = True
                        s_val = math.atan(math.sqrt(bx * bx + cy * cy))
                        sse = szz - (a0 * sz + bx * sxz + cy * syz)
                        r_val = math.sqrt(max(sse, 0.0) / n)
                if zhi < zlo:
                    h_val = 0.0
                elif count[k] > 0:
                    zc = mean[k]
                    h_val = max(zhi - zc, zc - zlo)
                else:
                    h_val = zhi - zlo
                fitted[k] = fit
                slope[k] = s_val
                rough[k] = r_val
                step[k] = h_val
                grade[n_grade] = k
                n_grade += 1
    # 3. cells whose occupancy or label changed, outside every recomputed window: their
    # geometry stands, only their cost is graded again
    for t in range(n_window, touched.shape[0]):
        k = touched[t]
        if done[k] != done_id:
            done[k] = done_id
            grade[n_grade] = k
            n_grade += 1
    # 4. grade: cost, lethal and unknown from the (stored) geometry, label and occupancy
    for q in range(n_grade):
        k = grade[q]
        fit = fitted[k]
        s_val = np.float64(slope[k])
        r_val = np.float64(rough[k])
        h_val = np.float64(step[k])
        lab = label[k]
        has_lab = lab >= 0 and lab < nlab
        passable = has_lab and passable_lut[lab]
        occupied = occ[k] == 1 and not passable
        is_lethal = occupied or (has_lab and lethal_lut[lab])
        wsum = 0.0
        tsum = 0.0
        if fit:
            ts = 1.0 - s_val / crit[0]
            tr = 1.0 - r_val / crit[1]
            if ts <= 0.0 or tr <= 0.0:
                is_lethal = True
            wsum += weights[0] + weights[1]
            tsum += weights[0] * max(ts, 0.0) + weights[1] * max(tr, 0.0)
            if not passable:
                th = 1.0 - h_val / crit[2]
                if th <= 0.0:
                    is_lethal = True
                wsum += weights[2]
                tsum += weights[2] * max(th, 0.0)
        if has_lab:
            wsum += weights[3]
            tsum += weights[3] * (1.0 - min(max(cost_lut[lab], 0.0), 1.0))
        # a suspected drop on a cell without data of its own: a floor, like the label
        floor = np.float64(drop_cost[k]) if count[k] == 0 else 0.0
        if floor > 0.0 and drop_lethal[k]:
            is_lethal = True
        is_unknown = not (fit or has_lab or occupied or floor > 0.0)
        if is_lethal or is_unknown:
            c_val = 1.0
        elif wsum <= 0.0:
            c_val = floor if floor > 0.0 else 1.0
        else:
            c_val = 1.0 - tsum / wsum
            if has_lab:
                # the semantic cost is a floor: geometry never dilutes it
                c_val = max(c_val, cost_lut[lab])
            c_val = min(max(c_val, floor, 0.0), 1.0)
        # report a change only when it shows in the graded (Nav2) cost
        if (
            lethal[k] != is_lethal
            or unknown[k] != is_unknown
            or round(cost[k] * 252.0) != round(c_val * 252.0)
        ):
            changed[n_changed] = k
            n_changed += 1
        cost[k] = c_val
        lethal[k] = is_lethal
        unknown[k] = is_unknown
    return n_changed, n_grade, -1


@njit(cache=True, nogil=True)
def _pend_add(cells, bit, mark):
    """Flag ``cells`` pending (``mark |= bit``); returns how many were not pending."""
    fresh = 0
    for q in range(cells.shape[0]):
        k = cells[q]
        if mark[k] == 0:
            fresh += 1
        mark[k] |= bit
    return fresh


@njit(cache=True, nogil=True)
def _pend_take(mark, nx, ny, i0, i1, j0, j1, rd, box):
    """Take the pending cells that reach cells ``[i0, i1) x [j0, j1)``: elevation changes
    (bit 1) within ``rd`` cells of it, occupancy/label changes (bit 2) in it; their bits
    are cleared. Returns ``(elevation cells, other cells, cells no longer pending)``.

    ``box`` (empty: unused) narrows the window to an oriented square, ``(x0, y0, res,
    cx, cy, cos, sin, reach_elevation, reach_other)``: a cell qualifies only if its
    centre (grid origin ``x0, y0``, cell size ``res``) lies within the reach (metres,
    per axis of the square's frame) of the square's centre ``cx, cy``.
    """
    a0 = max(i0 - rd, 0)
    a1 = min(i1 + rd, nx)
    b0 = max(j0 - rd, 0)
    b1 = min(j1 + rd, ny)
    n = (a1 - a0) * (b1 - b0) if a1 > a0 and b1 > b0 else 0
    elev = np.empty(n, np.int64)
    other = np.empty(n, np.int64)
    ne = 0
    no = 0
    cleared = 0
    oriented = box.shape[0] > 0
    for i in range(a0, a1):
        inner_i = i0 <= i < i1
        for j in range(b0, b1):
            k = i * ny + j
            m = mark[k]
            if m == 0:
                continue
            near_e = True
            near_o = inner_i and j0 <= j < j1
            if oriented:
                dx = box[0] + (i + 0.5) * box[2] - box[3]
                dy = box[1] + (j + 0.5) * box[2] - box[4]
                f = abs(box[5] * dx + box[6] * dy)
                lt = abs(box[5] * dy - box[6] * dx)
                near_e = f <= box[7] and lt <= box[7]
                near_o = near_o and f <= box[8] and lt <= box[8]
            if m & 1 and near_e:
                elev[ne] = k
                ne += 1
                m &= ~np.uint8(1)
            if m & 2 and near_o:
                other[no] = k
                no += 1
                m &= ~np.uint8(2)
            mark[k] = m
            if m == 0:
                cleared += 1
    return elev[:ne], other[:no], cleared


def _read_only(a, dtype) -> np.ndarray:
    """``a`` flat, C-contiguous and read-only (see :func:`flat_array`): every caller then
    passes the kernel the same argument types, so it compiles once."""
    return flat_array(a, dtype, read_only=True)


@register_layer("traversability", section="traversability", config=TraversabilityConfig)
class TraversabilityMap:
    """Traversability layers on a 2D :class:`GridSpec`.

    As a Mapper layer it reads the elevation (required), the 2D occupancy state and the
    2D semantic labels (when present), and can be deferred: each scan then only flags
    the cells whose inputs changed (elevation changes: every cell whose window holds one;
    occupancy and label changes: the cell), and :meth:`flush` computes them when read.

    Args:
        grid: 2D grid geometry.
        slope_window_radius: Half-size of the plane-fit window, metres (rounded to cells).
        step_window_radius: Half-size of the step window, metres (rounded to cells).
        slope_critical: Radians.
        step_critical: Metres.
        roughness_critical: Metres.
        weights: ``(slope, roughness, step, semantic)`` weights, >= 0.
        min_cells: Minimum cells with data for a plane fit (>= 3).
        semantic_cost: label -> cost in [0, 1].
        semantic_lethal: label -> lethal.
        semantic_passable: label -> porous vegetation (steps/occupancy ignored).
        deferred: As a Mapper layer, computed when read (see :meth:`flush`).
    """

    inputs = ("elevation",)
    optional_inputs = ("occupancy2d", "semantics2d", "dropoff")
    _OUTPUTS = {n: n for n in ("slope", "roughness", "step", "cost", "lethal", "unknown")}

    def __init__(
        self,
        grid: GridSpec,
        slope_window_radius: float = 0.4,
        step_window_radius: float = 0.2,
        slope_critical: float = math.radians(20.0),
        step_critical: float = 0.12,
        roughness_critical: float = 0.05,
        weights: tuple[float, float, float, float] = (0.3, 0.2, 0.3, 0.2),
        min_cells: int = 3,
        semantic_cost=DEFAULT_COST,
        semantic_lethal=DEFAULT_LETHAL,
        semantic_passable=DEFAULT_PASSABLE,
        deferred: bool = False,
    ):
        if grid.ndim != 2:
            raise ValueError(f"grid must be 2D, got shape {grid.shape}")
        for name, v in (
            ("slope_window_radius", slope_window_radius),
            ("step_window_radius", step_window_radius),
            ("slope_critical", slope_critical),
            ("step_critical", step_critical),
            ("roughness_critical", roughness_critical),
        ):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (4,) or np.any(w < 0) or not np.all(np.isfinite(w)) or w.sum() <= 0:
            raise ValueError(
                f"weights must be 4 finite values >= 0 with a positive sum, got {weights!r}"
            )
        if int(min_cells) < 3:
            raise ValueError(f"min_cells must be >= 3, got {min_cells!r}")
        self.grid = grid
        res = grid.resolution
        self.slope_radius_cells = max(1, int(round(slope_window_radius / res)))
        self.step_radius_cells = max(1, int(round(step_window_radius / res)))
        if self.step_radius_cells > self.slope_radius_cells:
            raise ValueError(
                f"step_window_radius ({step_window_radius!r}) must not exceed "
                f"slope_window_radius ({slope_window_radius!r})"
            )
        self.critical = np.array([slope_critical, roughness_critical, step_critical], dtype=float)
        self.weights = w
        self.min_cells = int(min_cells)
        self.semantic_cost = as_lut(semantic_cost, "semantic_cost", np.float64)
        if np.any(self.semantic_cost < 0) or np.any(self.semantic_cost > 1):
            raise ValueError(f"semantic_cost must lie in [0, 1], got {self.semantic_cost.tolist()}")
        n_lab = self.semantic_cost.size
        self.semantic_lethal = as_lut(semantic_lethal, "semantic_lethal", bool, n_lab)
        self.semantic_passable = as_lut(semantic_passable, "semantic_passable", bool, n_lab)
        n = grid.size
        self._slope = np.zeros(n, dtype=np.float32)
        self._rough = np.zeros(n, dtype=np.float32)
        self._step = np.zeros(n, dtype=np.float32)
        self._cost = np.ones(n, dtype=np.float32)
        self._lethal = np.zeros(n, dtype=np.bool_)
        self._unknown = np.ones(n, dtype=np.bool_)
        self._fitted = np.zeros(n, dtype=np.bool_)  # the plane fit succeeded
        self._done = np.zeros(n, dtype=np.uint32)
        self._changed = np.empty(n, dtype=np.int64)
        self._grade = np.empty(n, dtype=np.int64)
        self._done_id = 0
        self._no_drop: tuple[np.ndarray, np.ndarray] | None = None
        self.last_recomputed = 0
        self.deferred = bool(deferred)
        # deferred: cells whose inputs changed since they were computed (mark bit 1:
        # elevation, bit 2: occupancy or label), and how many cells have a bit
        self._pend_mark = np.zeros(n if self.deferred else 0, np.uint8)
        self._pend_count = 0

    @classmethod
    def from_config(cls, section: TraversabilityConfig, cfg, grid2d: GridSpec):
        """The layer of ``MapperConfig.traversability`` (None when disabled)."""
        if not section.enabled:
            return None
        return cls(
            grid2d,
            slope_window_radius=section.slope_window_radius,
            step_window_radius=section.step_window_radius,
            slope_critical=math.radians(section.slope_critical_deg),
            step_critical=section.step_critical,
            roughness_critical=section.roughness_critical,
            weights=section.weights,
            min_cells=section.min_cells,
            semantic_cost=section.semantic_cost,
            semantic_lethal=section.semantic_lethal,
            semantic_passable=section.semantic_passable,
            deferred=section.deferred,
        )

    # ------------------------------------------------------------------ layer
    def integrate(self, ctx: ScanContext) -> np.ndarray | None:
        """Recompute the cells whose inputs this scan changed (deferred: flag them).

        Returns:
            Flat indices of the cells whose graded output changed (see :meth:`update`);
            None when deferred.
        """
        elev = ctx.changed("elevation")
        cells = np.zeros(0, np.int64) if elev is None else elev
        # occupancy and label changes: only the cell itself
        parts = [ctx.changed(n) for n in ("occupancy2d", "semantics2d", "dropoff")]
        parts = [c for c in parts if c is not None]
        other = np.concatenate(parts) if parts else None
        if self.deferred:
            # noted for the next read; see flush()
            mark = self._pend_mark
            self._pend_count += _pend_add(np.asarray(cells, np.int64), np.uint8(1), mark)
            if other is not None:
                self._pend_count += _pend_add(np.asarray(other, np.int64), np.uint8(2), mark)
            return None
        changed = self._recompute(ctx, cells, other)
        ctx.stats.traversability_recomputed = self.last_recomputed
        ctx.stats.costmap_changed = int(changed.size)
        return changed

    def flush(self, ctx: ScanContext, window=None, box=None) -> np.ndarray | None:
        """Compute the pending cells (deferred layer): all, or those that reach cells
        ``window = (i0, i1, j0, j1)``, narrowed by an oriented square ``box`` (see
        :meth:`near_window`).

        Returns:
            Flat indices of the cells whose graded output changed, or None if nothing
            was computed.
        """
        if not self.deferred or self._pend_count == 0:
            return None
        nx, ny = self.grid.shape
        i0, i1, j0, j1 = (0, nx, 0, ny) if window is None else (int(v) for v in window)
        rd = max(self.slope_radius_cells, self.step_radius_cells)
        box = np.zeros(0) if box is None else box
        elev, other, cleared = _pend_take(self._pend_mark, nx, ny, i0, i1, j0, j1, rd, box)
        self._pend_count -= cleared
        if elev.size == 0 and other.size == 0:
            return None
        return self._recompute(ctx, elev, other)

    def _recompute(self, ctx: ScanContext, cells: np.ndarray, other: np.ndarray | None):
        elevation = ctx.outputs("elevation")
        occupancy = ctx.outputs("occupancy2d")
        semantics = ctx.outputs("semantics2d")
        dropoff = ctx.outputs("dropoff")
        return self.update(
            cells,
            elevation["mean"],
            elevation["count"],
            None if occupancy is None else occupancy["state"],
            None if semantics is None else semantics["label"],
            touched_cells=other,
            dropoff=None if dropoff is None else (dropoff["cost"], dropoff["lethal"]),
        )

    @property
    def pending(self) -> int:
        """Cells flagged and not yet computed (deferred layer)."""
        return self._pend_count

    def near_window(self, center_xy, yaw: float, half_size: float):
        """The ``(window, box)`` for :meth:`flush` that takes the pending cells reaching
        the cells under a square of half-size ``half_size`` (metres) centred at world
        ``center_xy`` and turned by ``yaw`` (radians)."""
        g = self.grid
        c, s = math.cos(yaw), math.sin(yaw)
        # the square's bounding box, and how far a qualifying cell centre may lie: a cell
        # under the square is within half a cell diagonal of it; one whose elevation
        # reaches such a cell, within (rd + 1/2) cell diagonals
        rd = max(self.slope_radius_cells, self.step_radius_cells)
        diag = g.resolution * math.sqrt(2.0)
        reach_o = half_size + 0.5 * diag
        reach_e = half_size + (rd + 0.5) * diag
        half_box = reach_o * (abs(c) + abs(s))
        window = []
        for a in (0, 1):
            lo = math.floor((float(center_xy[a]) - half_box - g.origin[a]) / g.resolution)
            hi = math.floor((float(center_xy[a]) + half_box - g.origin[a]) / g.resolution) + 1
            window += [min(max(lo, 0), g.shape[a]), min(max(hi, 0), g.shape[a])]
        box = np.array(
            [g.origin[0], g.origin[1], g.resolution, *center_xy[:2], c, s, reach_e, reach_o],
            dtype=np.float64,
        )
        return (window[0], window[1], window[2], window[3]), box

    def outputs(self) -> LayerOutputs:
        """``slope``, ``roughness``, ``step``, ``cost``, ``lethal``, ``unknown`` (see the
        properties; deferred: as last computed)."""
        return LayerOutputs(self, self._OUTPUTS)

    def update(
        self,
        touched: np.ndarray,
        elevation_mean: np.ndarray,
        elevation_count: np.ndarray,
        occupancy_state: np.ndarray | None = None,
        labels: np.ndarray | None = None,
        touched_cells: np.ndarray | None = None,
        dropoff: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """Recompute the cells within the window radius of ``touched``.

        Args:
            touched: Flat indices (C order) of cells whose elevation changed (every
                cell whose window holds one is recomputed).
            elevation_mean: ``[nx, ny]`` heights, metres.
            elevation_count: ``[nx, ny]`` returns per cell (0 = no data).
            occupancy_state: ``[nx, ny]`` int8 (-1 unknown, 0 free, 1 occupied) or None.
            labels: ``[nx, ny]`` majority label per cell (-1 none) or None.
            touched_cells: Flat indices of cells whose occupancy state, label or drop
                hazard changed (only these cells are recomputed: those inputs are not
                windowed).
            dropoff: ``(cost, lethal)`` ``[nx, ny]`` of the drop-off layer, or None.

        Returns:
            Flat indices of the cells whose lethal or unknown state, or graded cost
            ``round(252 * cost)``, changed.
        """
        shape = self.grid.shape
        for name, a in (
            ("elevation_mean", elevation_mean),
            ("elevation_count", elevation_count),
            ("occupancy_state", occupancy_state),
            ("labels", labels),
            ("dropoff cost", None if dropoff is None else dropoff[0]),
            ("dropoff lethal", None if dropoff is None else dropoff[1]),
        ):
            if a is not None and np.shape(a) != shape:
                raise ValueError(f"{name} must have shape {shape}, got {np.shape(a)}")
        touched = np.ascontiguousarray(touched, dtype=np.int64).ravel()
        n_window = touched.size
        if touched_cells is not None:
            touched = np.concatenate(
                [touched, np.ascontiguousarray(touched_cells, dtype=np.int64).ravel()]
            )
        occ = _read_only(
            np.zeros(self.grid.size, np.int8) if occupancy_state is None else occupancy_state,
            np.int8,
        )
        lab = _read_only(
            np.full(self.grid.size, -1, np.int16) if labels is None else labels, np.int16
        )
        self._done_id += 1
        if self._done_id >= 2**32 - 1:
            self._done[:] = 0
            self._done_id = 1
        changed = self._changed
        if dropoff is None:
            if self._no_drop is None:  # one zero pair, same argument types as a layer's
                self._no_drop = (
                    _read_only(np.zeros(self.grid.size, np.float32), np.float32),
                    _read_only(np.zeros(self.grid.size, np.bool_), np.bool_),
                )
            drop_cost, drop_lethal = self._no_drop
        else:
            drop_cost = _read_only(dropoff[0], np.float32)
            drop_lethal = _read_only(dropoff[1], np.bool_)
        inputs = TraversabilityInputs(
            _read_only(elevation_mean, np.float64),
            _read_only(elevation_count, np.uint32),
            occ,
            lab,
            drop_cost,
            drop_lethal,
        )
        model = TraversabilityModel(
            self.semantic_cost,
            self.semantic_lethal,
            self.semantic_passable,
            self.grid.resolution,
            self.slope_radius_cells,
            self.step_radius_cells,
            float(self.min_cells),
            self.critical,
            self.weights,
        )
        state = TraversabilityState(
            self._slope,
            self._rough,
            self._step,
            self._cost,
            self._lethal,
            self._unknown,
            self._fitted,
            self._done,
            changed,
            self._grade,
        )
        n_changed, n_rec, bad = _recompute_kernel(
            touched, n_window, shape[0], shape[1], inputs, model, state, np.uint32(self._done_id)
        )
        if bad >= 0:
            raise ValueError(
                f"touched indices must lie in [0, {self.grid.size}), got {int(touched[bad])}"
            )
        self.last_recomputed = int(n_rec)
        return changed[:n_changed].copy()

    def update_all(
        self, elevation_mean, elevation_count, occupancy_state=None, labels=None, dropoff=None
    ):
        """Recompute every cell (e.g. after loading a map)."""
        return self.update(
            np.arange(self.grid.size),
            elevation_mean,
            elevation_count,
            occupancy_state,
            labels,
            dropoff=dropoff,
        )

    def _view(self, a: np.ndarray) -> np.ndarray:
        return read_only_view(a, self.grid.shape)

    @property
    def slope(self) -> np.ndarray:
        """Slope per cell, radians (0 where no fit)."""
        return self._view(self._slope)

    @property
    def roughness(self) -> np.ndarray:
        """Plane-fit residual standard deviation per cell, metres."""
        return self._view(self._rough)

    @property
    def step(self) -> np.ndarray:
        """Step height per cell, metres."""
        return self._view(self._step)

    @property
    def cost(self) -> np.ndarray:
        """Traversal cost per cell in [0, 1] (1 where lethal or unknown)."""
        return self._view(self._cost)

    @property
    def lethal(self) -> np.ndarray:
        """Bool mask of lethal cells."""
        return self._view(self._lethal)

    @property
    def unknown(self) -> np.ndarray:
        """Bool mask of unknown cells."""
        return self._view(self._unknown)

    def reset(self) -> None:
        """All cells unknown."""
        self._slope[:] = 0
        self._rough[:] = 0
        self._step[:] = 0
        self._cost[:] = 1
        self._lethal[:] = False
        self._unknown[:] = True
        self._fitted[:] = False
        self._pend_mark[:] = 0
        self._pend_count = 0

    @property
    def nbytes(self) -> int:
        """Bytes held by the layer arrays (with the pending flags when deferred)."""
        return int(
            sum(
                a.nbytes
                for a in (
                    self._slope,
                    self._rough,
                    self._step,
                    self._cost,
                    self._lethal,
                    self._unknown,
                    self._fitted,
                    self._done,
                    self._changed,
                    self._grade,
                    self._pend_mark,
                )
            )
        )
