"""Drop-offs and negative obstacles from the beams that passed over unmapped cells.

Seen from the sensor, the lower side of a step down, a pit or a ramp's side edge lies in
the occlusion shadow of its edge: no beam ends there, so the elevation map has no data,
and a planner that finds unknown ground cheap drives over the edge. The beams still say
something about those cells. A beam that passed over a cell without ending in it bounds
the cell's surface from above by the beam's height there (the *clearance ceiling*).

Per scan, every downward return inside the range limits is walked back from its end cell
towards the sensor, over at most ``lookback`` metres, through the cells without elevation
data (numba). Each such cell's ceiling becomes the lowest beam height over it (metres,
world z). When the walk reaches a cell with elevation data (the *occlusion edge*; an
occupied cell ends it without evidence, as an obstacle's shadow says nothing about the
ground), every cell of the unknown run between gets two pieces of evidence, with
``z_beam`` the beam's lowest height over the cell and ``s`` its horizontal distance from
the edge:

* ``depth = z_edge - z_beam``: the ground there lies at least this far below the edge.
  At ``min_drop`` or more the cell is a *suspected drop* (``shadow``): the edge hides
  lower ground;
* ``excess = depth - s * tan(fall)``: how far the ground lies below the descent assumed
  from the edge. ``fall`` is the edge's own fall away from the sensor, measured over
  ``edge_base`` behind it, clamped to ``[descent_slope, max_descent]``: past a level edge
  (a step, a pit's rim) the ground is assumed to fall at ``descent_slope``, past the crest
  of a drivable downhill at the downhill's own slope. Ground that falls no faster gives no
  excess, so a gentle downhill stays drivable.

The ground somewhere between the edge and a cell lies at least that low, so every cell of
the run nearer the edge takes the largest evidence of the cells beyond it, as far as the
beam passed within ``drop_critical`` of the edge's height (its grazing shadow): the
hazard starts at the edge, not where it was proven, and cells the beam passed high over
(the ground round the sensor, between its rings) take none. Each cell keeps its largest
evidence over the scans.

On a suspected drop, ``hazard = min(max(excess, 0) / drop_critical, 1)`` in [0, 1], the
traversal cost floor is ``shadow_cost + (1 - shadow_cost) * hazard`` and the cell is
lethal at hazard 1 (a drop past ``drop_critical`` proven). Unknown cells without evidence
(open unexplored ground, every exploration goal) keep the planner's cheap unknown cost.
Once a cell has elevation data its evidence is dropped: the step and slope factors of
:mod:`offroad.mapping.traversability` judge it then.

Limits: water surfaces, overhangs and drops hidden behind obstacles are not seen. A drop
is proven only by a beam falling faster than the assumed descent past the edge: with a
VLP-16 0.6 m over level ground (lowest ring -15 deg), a vertical step of height ``h``
when ``h * (1 - tan 7 deg / tan 15 deg) >= drop_critical``, from about 0.28 m. A lower
step stays a suspected drop: costly and slowed for, not lethal.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit
from pydantic import Field, model_validator

from offroad.mapping.arrays import flat_array, read_only_view
from offroad.mapping.config_base import Section
from offroad.mapping.grid import GridSpec
from offroad.mapping.layer import LayerOutputs, ScanContext, register_layer
from offroad.mapping.origins import beam_origin, checked_origins

#: The parameters of one evidence pass: ``lower`` ``[2]`` float64 grid corner (world
#: frame, metres), ``resolution`` (metres), ``nx``, ``ny`` (cells); ``max_range``
#: (metres, longer returns are skipped); ``lookback`` (metres walked back from a return);
#: ``tan_descent`` (tangent of the descent assumed past a level edge) and
#: ``tan_max_descent`` (of the steepest edge fall assumed to go on); ``edge_base``
#: (metres behind an edge over which its fall is measured); ``min_drop`` and
#: ``drop_critical``
#: (metres); ``shadow_cost`` (cost floor of a suspected drop, in [0, 1]).
DropoffParams = namedtuple(
    "DropoffParams",
    [
        "lower",
        "resolution",
        "nx",
        "ny",
        "max_range",
        "lookback",
        "tan_descent",
        "tan_max_descent",
        "edge_base",
        "min_drop",
        "drop_critical",
        "shadow_cost",
    ],
)

#: The per-cell state, flat (C order, ``nx * ny``), float32 metres unless noted:
#: ``ceiling`` (NaN: no beam passed low over the cell), ``depth`` and ``excess`` (the
#: evidence, NaN: none), ``hazard`` in [0, 1], ``cost`` (the cost floor, 0 where no
#: suspected drop), ``shadow`` and ``lethal`` (bool); scratch: ``stamp`` (uint32, the pass
#: that last listed a cell) and ``changed`` (int64, the cells whose cost changed).
DropoffState = namedtuple(
    "DropoffState",
    ["ceiling", "depth", "excess", "hazard", "cost", "shadow", "lethal", "stamp", "changed"],
)


class DropoffConfig(Section):
    """Drop-off / negative-obstacle layer (see :mod:`offroad.mapping.dropoff`)."""

    enabled: bool = True
    drop_critical: float = Field(0.15, gt=0.0, le=5.0, allow_inf_nan=False)
    """Drop (metres) past the steepest descent that is lethal: the robot climbs down
    0.12-0.15 m safely, not 0.35 m."""
    min_drop: float = Field(0.05, gt=0.0, le=5.0, allow_inf_nan=False)
    """Smallest evidence (metres) that makes a suspected drop (above the elevation noise)."""
    descent_slope_deg: float = Field(7.0, ge=0.0, lt=80.0, allow_inf_nan=False)
    """Descent assumed past a level edge, degrees: unseen ground that falls no faster from
    the edge is no evidence of a drop. Past an edge that already falls away (measured over
    ``edge_base`` behind it), its own fall is assumed instead, up to ``max_descent_deg``."""
    max_descent_deg: float = Field(20.0, ge=0.0, lt=80.0, allow_inf_nan=False)
    """Steepest edge fall assumed to go on past the edge, degrees (the drivable slope)."""
    edge_base: float = Field(0.6, gt=0.0, le=5.0, allow_inf_nan=False)
    """Baseline behind an edge over which its fall is measured, metres."""
    lookback: float = Field(8.0, gt=0.0, le=50.0, allow_inf_nan=False)
    """How far each return is walked back towards the sensor, metres."""
    max_range: float = Field(15.0, gt=0.0, le=500.0, allow_inf_nan=False)
    """Returns farther from the sensor (horizontally) are not walked, metres: drops are
    proven near the robot, and far beams are nearly level."""
    shadow_cost: float = Field(0.6, ge=0.0, le=1.0, allow_inf_nan=False)
    """Cost floor of a suspected drop (hazard 0); it rises to 1 at the critical drop."""

    @model_validator(mode="after")
    def _check(self) -> DropoffConfig:
        if self.descent_slope_deg > self.max_descent_deg:
            raise ValueError(
                f"descent_slope_deg ({self.descent_slope_deg!r}) must not exceed "
                f"max_descent_deg ({self.max_descent_deg!r})"
            )
        if self.min_drop > self.drop_critical:
            raise ValueError(
                f"min_drop ({self.min_drop!r}) must not exceed drop_critical "
                f"({self.drop_critical!r})"
            )
        return self


@njit(cache=True, nogil=True, inline="always")
def _grade(state, params, k, stamp_id, n_changed):
    """Grade cell ``k`` from its evidence (none where NaN); list it if its cost changed.

    Returns the new number of listed cells."""
    cost = 0.0
    hz = 0.0
    shadow = state.depth[k] >= params.min_drop  # False for NaN
    if shadow:
        if state.excess[k] > 0.0:
            hz = min(state.excess[k] / params.drop_critical, 1.0)
        cost = params.shadow_cost + (1.0 - params.shadow_cost) * hz
    if state.cost[k] != cost or state.shadow[k] != shadow:
        state.hazard[k] = hz
        state.cost[k] = cost
        state.shadow[k] = shadow
        state.lethal[k] = hz >= 1.0
        if state.stamp[k] != stamp_id:
            state.stamp[k] = stamp_id
            state.changed[n_changed] = k
            n_changed += 1
    return n_changed


@njit(cache=True, nogil=True, inline="always")
def _edge_fall(
    cx, cy, tx, ty, dtx, dty, step_x, step_y, t_mid, length, z_edge, mean, count, params
):
    """Tangent of the descent assumed past an edge cell: the edge's own fall away from the
    sensor, measured from the farthest mapped cell within ``edge_base`` behind it on the
    walk (at least half of it away), clamped to ``[tan_descent, tan_max_descent]``
    (``tan_descent`` where none).

    The walk's DDA state (cells, along the walk towards the sensor) continues from the
    edge cell ``(cx, cy)``; ``t_mid`` is the walk distance of the edge cell's middle.
    """
    nx = params.nx
    ny = params.ny
    base = params.edge_base / params.resolution  # cells
    z_back = np.nan
    t_back = 0.0
    while True:
        t_enter = min(tx, ty)
        if t_enter >= length or t_enter - t_mid >= base:
            break
        if tx < ty:
            cx += step_x
            tx += dtx
        else:
            cy += step_y
            ty += dty
        if cx < 0 or cx >= nx or cy < 0 or cy >= ny:
            break
        kb = cx * ny + cy
        if count[kb] > 0:
            z_back = mean[kb]
            t_back = 0.5 * (t_enter + min(min(tx, ty), length))
    if np.isnan(z_back) or t_back - t_mid < 0.5 * base:
        return params.tan_descent
    fall = (z_back - z_edge) / ((t_back - t_mid) * params.resolution)
    return min(max(fall, params.tan_descent), params.tan_max_descent)


@njit(cache=True, nogil=True)
def dropoff_pass(points, hit, origins, mean, count, occ, known_now, params, state, stamp_id):
    """One scan's evidence: ceilings and drops of the cells without elevation data.

    Args:
        points: ``[N, 3]`` float64 beam ends, world frame, metres.
        hit: ``[N]`` bool, False for no-return rows (skipped).
        origins: Beam origins, world frame, metres: a ``(x, y, z)`` tuple for the scan,
            or ``[N, 3]`` float64, one per beam (:mod:`offroad.mapping.origins`).
        mean: ``[nx * ny]`` float64 elevation means, metres.
        count: ``[nx * ny]`` uint32 fused returns per cell (0: no data).
        occ: ``[nx * ny]`` int8 2D occupancy state (1: occupied), or ``[0]`` for none.
        known_now: int64 flat cells whose elevation this scan changed (their evidence is
            dropped where they now have data).
        params: :data:`DropoffParams`.
        state: :data:`DropoffState` (updated in place).
        stamp_id: uint32 id of this pass (> 0, new per pass).

    Returns:
        The number of cells listed in ``state.changed`` (their cost or shadow changed).
    """
    res = params.resolution
    inv = 1.0 / res
    nx = params.nx
    ny = params.ny
    max_cells = params.lookback * inv
    has_occ = occ.shape[0] > 0
    n_changed = 0
    run_k = np.empty(int(max_cells) + 3, np.int64)
    run_t = np.empty(int(max_cells) + 3)
    run_z = np.empty(int(max_cells) + 3)
    for q in range(known_now.shape[0]):
        k = known_now[q]
        if count[k] > 0 and not np.isnan(state.ceiling[k]):  # now seen: forget the bounds
            state.depth[k] = np.nan
            state.excess[k] = np.nan
            state.ceiling[k] = np.nan
            n_changed = _grade(state, params, k, stamp_id, n_changed)
    for i in range(points.shape[0]):
        if not hit[i]:
            continue
        o = beam_origin(origins, i)
        ox = (o[0] - params.lower[0]) * inv
        oy = (o[1] - params.lower[1]) * inv
        oz = o[2]
        ez = points[i, 2]
        rise = oz - ez  # the beam falls by this from the sensor to its end
        if not rise > 0.0:
            continue
        ex = (points[i, 0] - params.lower[0]) * inv
        ey = (points[i, 1] - params.lower[1]) * inv
        dx = ox - ex  # walking back: from the end towards the sensor, grid cells
        dy = oy - ey
        length = math.sqrt(dx * dx + dy * dy)  # horizontal beam length, cells
        if length < 1.0 or length * res > params.max_range:
            continue
        if not (ex >= 0.0 and ex < nx and ey >= 0.0 and ey < ny):
            continue
        cx = int(ex)
        cy = int(ey)
        ux = dx / length
        uy = dy / length
        step_x = 1 if ux > 0.0 else -1
        step_y = 1 if uy > 0.0 else -1
        # distance along the walk (cells) to the next x and y cell boundary
        tx = ((cx + 1 - ex) / ux if ux > 0.0 else (cx - ex) / ux) if ux != 0.0 else np.inf
        ty = ((cy + 1 - ey) / uy if uy > 0.0 else (cy - ey) / uy) if uy != 0.0 else np.inf
        dtx = abs(1.0 / ux) if ux != 0.0 else np.inf
        dty = abs(1.0 / uy) if uy != 0.0 else np.inf
        limit = min(length, max_cells)
        n_run = 0
        while True:
            # leave the current cell
            t_enter = min(tx, ty)
            if t_enter >= limit:
                break
            if tx < ty:
                cx += step_x
                tx += dtx
            else:
                cy += step_y
                ty += dty
            if cx < 0 or cx >= nx or cy < 0 or cy >= ny:
                break
            k = cx * ny + cy
            t_exit = min(min(tx, ty), length)
            z_low = ez + rise * (t_enter / length)  # lowest beam height over the cell
            if count[k] > 0:
                if has_occ and occ[k] == 1:
                    break  # an obstacle's shadow says nothing about the ground
                if n_run == 0:
                    break  # the return's neighbour is mapped: no unknown cell between
                z_edge = mean[k]
                t_mid = 0.5 * (t_enter + t_exit)
                tan_fall = _edge_fall(
                    cx,
                    cy,
                    tx,
                    ty,
                    dtx,
                    dty,
                    step_x,
                    step_y,
                    t_mid,
                    length,
                    z_edge,
                    mean,
                    count,
                    params,
                )
                deepest = -np.inf
                worst = -np.inf
                for r in range(n_run):  # from the far end of the run to the edge
                    depth = z_edge - run_z[r]
                    if depth < -params.drop_critical:
                        break  # the beam passed high over the rest: not in the shadow
                    deepest = max(deepest, depth)
                    worst = max(worst, depth - (t_mid - run_t[r]) * res * tan_fall)
                    if deepest >= params.min_drop:
                        kr = run_k[r]
                        grew = False
                        if not state.depth[kr] >= deepest:
                            state.depth[kr] = deepest
                            grew = True
                        if not state.excess[kr] >= worst:
                            state.excess[kr] = worst
                            grew = True
                        if grew:
                            n_changed = _grade(state, params, kr, stamp_id, n_changed)
                break
            if not state.ceiling[k] <= z_low:
                state.ceiling[k] = z_low
            run_k[n_run] = k
            run_t[n_run] = t_enter
            run_z[n_run] = z_low
            n_run += 1
            if n_run >= run_k.shape[0]:
                break
    return n_changed


@register_layer("dropoff", section="dropoff", config=DropoffConfig)
class DropoffLayer:
    """Drop-off / negative-obstacle layer on a 2D :class:`GridSpec` (see the module).

    As a Mapper layer it reads the elevation (required) and the 2D occupancy state (when
    present), after they took the scan; traversability reads its ``cost`` and ``lethal``.

    ========== ======= ===================================================================
    output     unit    meaning (per cell, world frame)
    ========== ======= ===================================================================
    ceiling    m       lowest beam height over a cell without elevation data (NaN: none)
    depth      m       how far below its occlusion edge the ground lies at least (NaN:
                       no evidence)
    excess     m       how far below the steepest descent from the edge (NaN: none)
    shadow     bool    suspected drop: ``depth >= min_drop``
    hazard     [0, 1]  ``min(max(excess, 0) / drop_critical, 1)`` on suspected drops
    cost       [0, 1]  traversal cost floor of a suspected drop (0: none)
    lethal     bool    ``hazard >= 1``: a drop past ``drop_critical`` proven
    ========== ======= ===================================================================

    Args:
        grid: 2D grid geometry.
        drop_critical: Lethal drop, metres (> 0).
        min_drop: Smallest evidence of a suspected drop, metres, in (0, drop_critical].
        descent_slope: Descent assumed past a level edge, radians, in [0, max_descent].
        max_descent: Steepest edge fall assumed to go on, radians, in [0, 80 deg).
        edge_base: Baseline behind an edge over which its fall is measured, metres (> 0).
        lookback: Metres walked back from each return (> 0).
        shadow_cost: Cost floor of a suspected drop, in [0, 1].
        max_range: Returns farther from the sensor are skipped, metres (> 0).
    """

    inputs = ("elevation",)
    optional_inputs = ("occupancy2d",)
    _OUTPUTS = {n: n for n in ("ceiling", "depth", "excess", "shadow", "hazard", "cost", "lethal")}

    def __init__(
        self,
        grid: GridSpec,
        drop_critical: float = 0.15,
        min_drop: float = 0.05,
        descent_slope: float = math.radians(7.0),
        max_descent: float = math.radians(20.0),
        edge_base: float = 0.6,
        lookback: float = 8.0,
        shadow_cost: float = 0.6,
        max_range: float = 15.0,
    ):
        if grid.ndim != 2:
            raise ValueError(f"grid must be 2D, got shape {grid.shape}")
        checks = (
            ("drop_critical", drop_critical, drop_critical > 0.0),
            ("min_drop", min_drop, 0.0 < min_drop <= drop_critical),
            ("descent_slope", descent_slope, 0.0 <= descent_slope <= max_descent),
            ("max_descent", max_descent, 0.0 <= max_descent < math.radians(80.0)),
            ("edge_base", edge_base, edge_base > 0.0),
            ("lookback", lookback, lookback > 0.0),
            ("shadow_cost", shadow_cost, 0.0 <= shadow_cost <= 1.0),
            ("max_range", max_range, max_range > 0.0),
        )
        for name, value, ok in checks:
            if not (math.isfinite(value) and ok):
                raise ValueError(f"dropoff {name} out of range: {value!r}")
        self.grid = grid
        self.params = DropoffParams(
            np.asarray(grid.origin[:2], np.float64),
            float(grid.resolution),
            int(grid.shape[0]),
            int(grid.shape[1]),
            float(max_range),
            float(lookback),
            math.tan(descent_slope),
            math.tan(max_descent),
            float(edge_base),
            float(min_drop),
            float(drop_critical),
            float(shadow_cost),
        )
        n = grid.size
        self._state = DropoffState(
            np.full(n, np.nan, np.float32),
            np.full(n, np.nan, np.float32),
            np.full(n, np.nan, np.float32),
            np.zeros(n, np.float32),
            np.zeros(n, np.float32),
            np.zeros(n, np.bool_),
            np.zeros(n, np.bool_),
            np.zeros(n, np.uint32),
            np.empty(n, np.int64),
        )
        self._pass_id = 0

    @classmethod
    def from_config(cls, section: DropoffConfig, cfg, grid2d: GridSpec):
        """The layer of ``MapperConfig.dropoff`` (None when disabled)."""
        if not section.enabled:
            return None
        return cls(
            grid2d,
            drop_critical=section.drop_critical,
            min_drop=section.min_drop,
            descent_slope=math.radians(section.descent_slope_deg),
            max_descent=math.radians(section.max_descent_deg),
            edge_base=section.edge_base,
            lookback=section.lookback,
            shadow_cost=section.shadow_cost,
            max_range=min(section.max_range, cfg.occupancy.max_range),
        )

    # ------------------------------------------------------------------ layer
    def integrate(self, ctx: ScanContext) -> np.ndarray:
        """Take one scan's evidence; returns the flat cells whose cost changed."""
        elevation = ctx.outputs("elevation")
        occupancy = ctx.outputs("occupancy2d")
        known = ctx.changed("elevation")
        if known is None:
            known = np.flatnonzero(~np.isnan(self._state.ceiling))
        # the Mapper's own arrays: validated where they were made, passed as they are
        return self._run(
            flat_array(ctx.scan.points_world, np.float64).reshape(-1, 3),
            flat_array(ctx.scan.hit, np.bool_),
            ctx.scan.kernel_origins,
            flat_array(elevation["mean"], np.float64),
            flat_array(elevation["count"], np.uint32),
            np.zeros(0, np.int8) if occupancy is None else flat_array(occupancy["state"], np.int8),
            flat_array(known, np.int64),
        )

    def update(
        self,
        points_world: np.ndarray,
        hit: np.ndarray,
        origin_world: np.ndarray,
        elevation_mean: np.ndarray,
        elevation_count: np.ndarray,
        occupancy_state: np.ndarray | None = None,
        known_cells: np.ndarray | None = None,
    ) -> np.ndarray:
        """Take the evidence of one scan, after the elevation (and occupancy) took it.

        Args:
            points_world: ``[N, 3]`` beam ends, metres, world frame (finite).
            hit: ``[N]`` bool, False for no-return rows.
            origin_world: ``[3]`` sensor origin, metres, world frame; or ``[N, 3]``, the
                start of each beam (a sweep taken while moving).
            elevation_mean: ``[nx, ny]`` elevation means, metres.
            elevation_count: ``[nx, ny]`` fused returns per cell (0: no data).
            occupancy_state: ``[nx, ny]`` int8 (1 occupied) or None.
            known_cells: Flat cells whose elevation changed since the last update (None:
                every cell is checked).

        Returns:
            Flat indices (C order) of the cells whose cost or shadow state changed.
        """
        shape = self.grid.shape
        for name, a in (
            ("elevation_mean", elevation_mean),
            ("elevation_count", elevation_count),
            ("occupancy_state", occupancy_state),
        ):
            if a is not None and np.shape(a) != shape:
                raise ValueError(f"dropoff {name} must have shape {shape}, got {np.shape(a)}")
        points = np.ascontiguousarray(points_world, dtype=np.float64).reshape(-1, 3)
        hit = np.ascontiguousarray(hit, dtype=np.bool_).ravel()
        if hit.shape[0] != points.shape[0]:
            raise ValueError(f"dropoff hit has {hit.shape[0]} rows for {points.shape[0]} points")
        origin = checked_origins(origin_world, points.shape[0], "dropoff origin_world")
        if known_cells is None:
            known = np.flatnonzero(~np.isnan(self._state.ceiling))
        else:
            known = np.ascontiguousarray(known_cells, dtype=np.int64).ravel()
            if known.size and (known.min() < 0 or known.max() >= self.grid.size):
                raise ValueError(f"dropoff known_cells must lie in [0, {self.grid.size})")
        occ = (
            np.zeros(0, np.int8)
            if occupancy_state is None
            else flat_array(occupancy_state, np.int8)
        )
        mean = flat_array(elevation_mean, np.float64)
        return self._run(
            points, hit, origin, mean, flat_array(elevation_count, np.uint32), occ, known
        )

    def _run(self, points, hit, origin, mean, count, occ, known) -> np.ndarray:
        """One :func:`dropoff_pass` on flat arrays of the kernel's types."""
        self._pass_id += 1
        if self._pass_id >= 2**32 - 1:
            self._state.stamp[:] = 0
            self._pass_id = 1
        n = dropoff_pass(
            points,
            hit,
            origin,
            mean,
            count,
            occ,
            known,
            self.params,
            self._state,
            np.uint32(self._pass_id),
        )
        return self._state.changed[:n].copy()

    def outputs(self) -> LayerOutputs:
        """The outputs of the table above (read-only ``[nx, ny]`` views)."""
        return LayerOutputs(self, self._OUTPUTS)

    def _view(self, a: np.ndarray) -> np.ndarray:
        return read_only_view(a, self.grid.shape)

    @property
    def ceiling(self) -> np.ndarray:
        """Lowest beam height over each cell without elevation data, metres (NaN: none)."""
        return self._view(self._state.ceiling)

    @property
    def depth(self) -> np.ndarray:
        """Least depth of the ground below its occlusion edge per cell, metres (NaN: none)."""
        return self._view(self._state.depth)

    @property
    def excess(self) -> np.ndarray:
        """Least depth below the steepest descent from the edge, metres (NaN: none)."""
        return self._view(self._state.excess)

    @property
    def shadow(self) -> np.ndarray:
        """Suspected drops: cells without data whose ground lies ``min_drop`` below an edge."""
        return self._view(self._state.shadow)

    @property
    def hazard(self) -> np.ndarray:
        """Drop hazard per cell in [0, 1] (0 off suspected drops)."""
        return self._view(self._state.hazard)

    @property
    def cost(self) -> np.ndarray:
        """Traversal cost floor per cell in [0, 1] (0 where no hazard)."""
        return self._view(self._state.cost)

    @property
    def lethal(self) -> np.ndarray:
        """Cells with a proven drop (hazard 1)."""
        return self._view(self._state.lethal)

    def reset(self) -> None:
        """Forget every ceiling and all evidence."""
        s = self._state
        for a in (s.ceiling, s.depth, s.excess):
            a[:] = np.nan
        for a in (s.hazard, s.cost, s.shadow, s.lethal):
            a[:] = 0

    @property
    def nbytes(self) -> int:
        """Bytes held by the layer arrays."""
        return int(sum(a.nbytes for a in self._state))
