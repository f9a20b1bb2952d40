"""Log-odds occupancy maps updated like OctoMap's ``insertPointCloud``.

Inverse sensor model (Moravec & Elfes; OctoMap defaults): a cell on a beam gets
``logit(p_miss)``, the end cell of a return gets ``logit(p_hit)``, and log-odds are
clamped to ``[logit(clamp_min), logit(clamp_max)]``. Every cell is updated at most once
per scan and an occupied update wins over a free one. A return past ``max_range`` and a
no-return row (``hit=False``) clear the beam up to ``max_range`` and mark nothing
occupied. As in OctoMap, the last cell of a truncated beam is not cleared.

Beams are traversed exactly (Amanatides-Woo, see :mod:`offroad.mapping.traversal`). The 3D
voxel grid follows OctoMap exactly (:mod:`offroad.mapping.insert3d`); the 2D grid projects
beams on x-y (:mod:`offroad.mapping.insert2d`), as follows.

2D: what a free cell means
--------------------------
A 2D cell is an obstacle when something stands in it more than ``obstacle_height`` above
the local ground (and below the robot's clearance): that is what returns classified as
obstacles by the ground segmentation (:mod:`offroad.mapping.ground`) mark. A beam that passes a
cell at height ``h`` above the ground shows only that nothing standing there reaches up
to ``h``: it says nothing about anything lower. So a beam proves a cell free only where
it runs *within the free band* ``|h| <= free_height`` around the ground (default
``free_height = obstacle_height``: nothing an obstacle could hide under). Beams passing
over a hedge, upward beams, horizontal no-returns at sensor height and canopy returns
therefore clear nothing under them; the beams that clear are the last part of every
beam that comes down to the ground. Ground returns mark their own cell free.

The ground under a beam is taken linear between the ground under the sensor
(``robot_z - base_height``) and the ground under the return (the return's height above
its local ground comes from the segmentation), so the beam's height above the ground is
linear along it and the cleared part is a single interval, exact on any planar slope.
Beams whose end measured nothing (no-returns, returns past max range or off the map) use
the sensor's ground all along. Over terrain that bends down between the sensor and the
return (a beam across a hollow), the true ground is lower than assumed and some cells
may be cleared from too high a beam; over a crest it is the other way round (fewer
cells cleared).

``clearing="ceiling"`` is the classic alternative (every beam clears its projection
below the ceiling ``robot_z + clearance_height``): more cells known sooner, but a beam
over a low obstacle clears it.

State convention for every map: ``-1`` unknown (never observed), ``0`` free, ``1``
occupied (probability above ``occupied_threshold``).
"""

from __future__ import annotations

import ctypes
import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from offroad.mapping import records
from offroad.mapping.arrays import read_only_view
from offroad.mapping.beams import AZIMUTH_BINS, azimuth_order
from offroad.mapping.blocks import BLOCK
from offroad.mapping.config import OccupancyConfig, VoxelConfig
from offroad.mapping.discretize import discretize_scan_3d
from offroad.mapping.grid import GridSpec
from offroad.mapping.ground import segment_ground
from offroad.mapping.insert2d import insert_scan_2d
from offroad.mapping.insert3d import insert_scan_3d
from offroad.mapping.labels import DEFAULT_TRAVERSABLE, NUM_LABELS, as_lut
from offroad.mapping.layer import LayerOutputs, ScanContext, register_layer
from offroad.mapping.scan import Scan, UpdateStats, validate_range, validate_scan
from offroad.mapping.semantic import (
    bev_from_volume,
    flu_rotation,
    majority_label,
    orad_to_volume,
)
from offroad.mapping.surface3d import EXTENT_BYTES, FIRST_BYTE, MARK_BYTE, surface_guard


@njit(cache=True, nogil=True)
def _state_changes(logodds, stamp, l_occ, prev, cells):
    """Flat indices among ``cells`` where the state (-1/0/1) differs from ``prev``;
    updates ``prev``."""
    out = np.empty(cells.shape[0], np.int64)
    n = 0
    for t in range(cells.shape[0]):
        k = cells[t]
        if stamp[k] == 0:
            s = -1
        elif logodds[k] > l_occ:
            s = 1
        else:
            s = 0
        if s != prev[k]:
            prev[k] = s
            out[n] = k
            n += 1
    return out[:n].copy()


#: The update modes of :class:`VoxelGrid3D`.
VOXEL_MODES = ("surface", "octomap")


def logit(p: float) -> float:
    """Log-odds of a probability in (0, 1)."""
    return math.log(p / (1.0 - p))


@dataclass(frozen=True)
class LogOddsModel:
    """Inverse sensor model and clamping, as probabilities (OctoMap's defaults).

    Attributes:
        p_hit: Occupancy probability given to the end cell of a return.
        p_miss: Occupancy probability given to a cell a beam passes through.
        clamp_min, clamp_max: Probability clamping bounds (OctoMap: 0.1192 / 0.971).
        occupied_threshold: A cell is occupied above this probability.
    """

    p_hit: float = 0.7
    p_miss: float = 0.4
    clamp_min: float = 0.1192
    clamp_max: float = 0.971
    occupied_threshold: float = 0.5

    def __post_init__(self) -> None:
        for name in ("p_hit", "p_miss", "clamp_min", "clamp_max", "occupied_threshold"):
            v = getattr(self, name)
            if not (0.0 < v < 1.0):
                raise ValueError(f"{name} must lie in (0, 1), got {v!r}")
        if not self.p_hit > 0.5:
            raise ValueError(f"p_hit must exceed 0.5, got {self.p_hit!r}")
        if not self.p_miss < 0.5:
            raise ValueError(f"p_miss must be below 0.5, got {self.p_miss!r}")
        if not self.clamp_min < self.occupied_threshold < self.clamp_max:
            raise ValueError(
                "need clamp_min < occupied_threshold < clamp_max, got "
                f"{self.clamp_min!r}, {self.occupied_threshold!r}, {self.clamp_max!r}"
            )

    @classmethod
    def from_config(cls, occupancy: OccupancyConfig) -> LogOddsModel:
        """The sensor model of ``MapperConfig.occupancy``."""
        o = occupancy
        return cls(o.p_hit, o.p_miss, o.clamp_min, o.clamp_max, o.occupied_threshold)

    @property
    def l_hit(self) -> float:
        return logit(self.p_hit)

    @property
    def l_miss(self) -> float:
        return logit(self.p_miss)

    @property
    def l_min(self) -> float:
        return logit(self.clamp_min)

    @property
    def l_max(self) -> float:
        return logit(self.clamp_max)

    @property
    def l_occ(self) -> float:
        return logit(self.occupied_threshold)


class _LogOddsGrid:
    """Dense log-odds storage shared by the 2D and 3D maps (flat arrays, C order)."""

    def __init__(self, spec: GridSpec, model: LogOddsModel, max_range: float, min_range: float):
        self.model = model
        self.max_range, self.min_range = validate_range(max_range, min_range)
        self._spec = spec
        self._logodds = np.zeros(spec.size, dtype=np.float32)
        # 0: never observed; >= 1: observed; == scan id: updated by the current scan.
        self._stamp = np.zeros(spec.size, dtype=np.uint8)
        self._scan_id = 1
        self._mark = np.zeros(0, dtype=np.uint8)
        self._occ_stamp = np.zeros(0, dtype=np.uint8)
        self._occ_zmax = np.zeros(0, dtype=np.float64)
        self._blk_stamp = np.zeros(0, dtype=np.uint8)
        self._changed = np.zeros(0, dtype=np.int64)
        self._strides = np.array(
            [int(np.prod(spec.shape[k + 1 :])) for k in range(spec.ndim)], dtype=np.int64
        )

    @property
    def spec(self) -> GridSpec:
        """Current grid geometry."""
        return self._spec

    def _next_scan_id(self) -> int:
        if self._scan_id >= 255:
            self._stamp[self._stamp != 0] = 1
            self._mark[:] = 0
            self._occ_stamp[:] = 0
            self._blk_stamp[:] = 0
            self._scan_id = 1
        self._scan_id += 1
        return self._scan_id

    def _kernel_records(self) -> tuple[records.GridArrays, records.LogOddsParams]:
        """The kernels' grid and sensor-model records, built again only when the window
        moves or the model is replaced (a model is frozen)."""
        spec, m = self._spec, self.model
        cached = getattr(self, "_records_cache", None)
        if cached is None or cached[0] is not spec or cached[1] is not m:
            grid = records.grid_arrays(spec.lower, spec.resolution, spec.shape, self._strides)
            model = records.log_odds_params(m.l_hit, m.l_miss, m.l_min, m.l_max, m.l_occ)
            cached = self._records_cache = (spec, m, (grid, model))
        return cached[2]

    @staticmethod
    def _stats(scan: Scan, raw: np.ndarray) -> UpdateStats:
        return UpdateStats(
            points_in=scan.points_in,
            nonfinite_dropped=scan.nonfinite_dropped,
            too_close=int(raw[records.STAT_TOO_CLOSE]),
            rays=int(raw[records.STAT_VALID]),
            hits=int(raw[records.STAT_HITS]),
            no_returns=int(raw[records.STAT_NO_RETURN]),
            beyond_range=int(raw[records.STAT_BEYOND]),
            endpoint_outside=int(raw[records.STAT_ENDPOINT_OUTSIDE]),
            occupied_updates=int(raw[records.STAT_OCC_CELLS]),
            free_updates=int(raw[records.STAT_FREE_CELLS]),
        )

    # ------------------------------------------------------------------ read-out
    @property
    def logodds(self) -> np.ndarray:
        """Log-odds per cell, float32, grid-shaped (read-only view; 0 where unknown)."""
        return read_only_view(self._logodds, self._spec.shape)

    def probability(self) -> np.ndarray:
        """Occupancy probability per cell, float32 (0.5 where unknown)."""
        return (1.0 / (1.0 + np.exp(-self._logodds))).astype(np.float32).reshape(self._spec.shape)

    @property
    def observed_flags(self) -> np.ndarray:
        """uint8 per cell, nonzero where observed (read-only view; ``known()`` without
        the copy)."""
        v = self._stamp.reshape(self._spec.shape).view()
        v.flags.writeable = False
        return v

    def known(self) -> np.ndarray:
        """Bool mask of cells observed at least once."""
        return (self._stamp != 0).reshape(self._spec.shape)

    def occupied(self) -> np.ndarray:
        """Bool mask of occupied cells."""
        return ((self._logodds > np.float32(self.model.l_occ)) & (self._stamp != 0)).reshape(
            self._spec.shape
        )

    def state(self) -> np.ndarray:
        """int8 state per cell: -1 unknown, 0 free, 1 occupied."""
        st = (self._logodds > np.float32(self.model.l_occ)).astype(np.int8)
        st[self._stamp == 0] = -1
        return st.reshape(self._spec.shape)

    def state_changes(self, prev_state: np.ndarray, latest_only: bool = False) -> np.ndarray:
        """Flat indices whose state differs from ``prev_state`` (flat int8, updated in
        place to the current state).

        With ``latest_only``, only the cells whose state the latest scan flipped are
        compared: the same result when ``prev_state`` is the state before that scan.
        """
        if latest_only and self._changed.shape[0]:
            # the 2D update lists the cells whose state it flipped
            cells = self._changed[: self._changed[-1]]
        else:
            cells = np.arange(self._stamp.shape[0])
        return _state_changes(
            self._logodds, self._stamp, np.float32(self.model.l_occ), prev_state, cells
        )

    def reset(self) -> None:
        """Forget everything (all cells unknown)."""
        self._logodds[:] = 0.0
        self._stamp[:] = 0
        self._mark[:] = 0
        self._occ_stamp[:] = 0
        self._blk_stamp[:] = 0
        self._changed[-1:] = 0
        self._scan_id = 1

    @property
    def nbytes(self) -> int:
        """Bytes held by the map arrays and the per-scan scratch arrays."""
        return int(
            sum(
                a.nbytes
                for a in (
                    self._logodds,
                    self._stamp,
                    self._mark,
                    self._occ_stamp,
                    self._occ_zmax,
                    self._blk_stamp,
                    self._changed,
                )
            )
        )


@register_layer("occupancy2d", section="occupancy", config=OccupancyConfig)
class OccupancyGrid2D(_LogOddsGrid):
    """World-fixed 2D occupancy grid from 3D scans, with ground segmentation.

    Returns standing above the local ground by more than ``obstacle_height`` (and at most
    ``clearance_height``) mark their cell occupied; ground returns mark their cell free
    (the floor-points problem); returns above the clearance (canopies) mark nothing.
    Beams clear the cells where they run through the free band around the ground (see
    the module docstring). See :mod:`offroad.mapping.ground` for the segmentation.

    Args:
        grid: 2D grid geometry (world frame).
        model: Log-odds sensor model.
        max_range, min_range: Range limits, metres.
        ground_cell_size: Coarse cell of the ground segmentation, metres.
        max_ground_slope: Steepest slope still taken as ground, radians.
        obstacle_height: Minimum height above ground of an obstacle, metres.
        clearance_height: Robot clearance above ground / above the robot base, metres.
        discretize: Like OctoMap's ``discretize``: one beam per distinct end cell (and
            end class: ground or obstacle), cast to the x-y centre of that cell (faster;
            free space then follows the cell centres). Default: one beam per return.
            Either way, beams from the origin with the same x-y direction lie on one
            line, and their cleared parts are merged and traversed once (exact).
        clearing: ``"band"`` (default): beams clear where they run within
            ``free_height`` of the ground; ``"ceiling"``: beams clear their whole
            projection below ``robot_z + clearance_height``.
        free_height: Half-width of the free band, metres (default ``obstacle_height``).
        base_height: Height of the robot base (``robot_z``) above the ground it stands
            on, metres (Husky-sized robot: the wheel axle, 0.165 m).

    As a Mapper layer it takes the Mapper's ground classes, and keeps the int8 state of
    every cell for the layers that read it (output ``state``; the cells whose state a
    scan flips are what :meth:`integrate` returns).
    """

    CLEARING_MODES = ("band", "ceiling")
    needs_ground = True
    _OUTPUTS = {"logodds": "logodds", "observed": "observed_flags", "state": "tracked_state"}
    _tracked_state: np.ndarray | None = None  # made by the first integrate()

    @classmethod
    def from_config(cls, section: OccupancyConfig, cfg, grid2d: GridSpec):
        """The layer of ``MapperConfig.occupancy`` (None when disabled)."""
        if not section.enabled:
            return None
        return cls(
            grid2d,
            LogOddsModel.from_config(section),
            max_range=section.max_range,
            min_range=section.min_range,
            ground_cell_size=section.ground_cell_size,
            max_ground_slope=math.radians(section.max_ground_slope_deg),
            obstacle_height=section.obstacle_height,
            clearance_height=section.clearance_height,
            discretize=section.discretize,
            clearing=section.clearing,
            free_height=section.free_height,
            base_height=section.base_height,
        )

    def __init__(
        self,
        grid: GridSpec,
        model: LogOddsModel | None = None,
        max_range: float = 50.0,
        min_range: float = 0.0,
        ground_cell_size: float = 1.0,
        max_ground_slope: float = math.radians(20.0),
        obstacle_height: float = 0.2,
        clearance_height: float = 1.5,
        discretize: bool = False,
        clearing: str = "band",
        free_height: float | None = None,
        base_height: float = 0.165,
    ):
        if grid.ndim != 2:
            raise ValueError(f"grid must be 2D, got shape {grid.shape}")
        super().__init__(grid, model or LogOddsModel(), max_range, min_range)
        if not ground_cell_size > 0:
            raise ValueError(f"ground_cell_size must be > 0, got {ground_cell_size!r}")
        if not 0.0 <= max_ground_slope < math.pi / 2:
            raise ValueError(f"max_ground_slope must be in [0, pi/2), got {max_ground_slope!r}")
        if not 0.0 < obstacle_height < clearance_height:
            raise ValueError(
                "need 0 < obstacle_height < clearance_height, got "
                f"{obstacle_height!r}, {clearance_height!r}"
            )
        if clearing not in self.CLEARING_MODES:
            raise ValueError(f"clearing must be one of {self.CLEARING_MODES}, got {clearing!r}")
        free_height = obstacle_height if free_height is None else free_height
        if not (math.isfinite(free_height) and 0.0 < free_height < clearance_height):
            raise ValueError(
                f"free_height must be in (0, clearance_height={clearance_height!r}), "
                f"got {free_height!r}"
            )
        if not math.isfinite(base_height):
            raise ValueError(f"base_height must be finite, got {base_height!r}")
        self.ground_cell_size = float(ground_cell_size)
        self.max_ground_slope = float(max_ground_slope)
        self.obstacle_height = float(obstacle_height)
        self.clearance_height = float(clearance_height)
        self.discretize = bool(discretize)
        self.clearing = clearing
        self.free_height = float(free_height)
        self.base_height = float(base_height)
        if self.discretize:
            self._mark = np.zeros(2 * grid.size, dtype=np.uint8)
        self._occ_stamp = np.zeros(grid.size, dtype=np.uint8)
        self._occ_zmax = np.zeros(grid.size, dtype=np.float64)
        nb = [-(-n // BLOCK) for n in grid.shape]
        self._blk_stamp = np.zeros(nb[0] * nb[1], dtype=np.uint8)
        self._changed = np.zeros(grid.size + 1, dtype=np.int64)
        self._arrays = records.Occupancy2DArrays(
            self._logodds,
            self._stamp,
            self._changed,
            self._mark,
            self._occ_stamp,
            self._occ_zmax,
            self._blk_stamp,
        )

    @property
    def grid(self) -> GridSpec:
        """The 2D grid geometry."""
        return self._spec

    # ------------------------------------------------------------------ layer
    def integrate(self, ctx: ScanContext) -> np.ndarray:
        """Update from the scan with the Mapper's ground classes (``robot_z`` from the
        pose); returns the flat cells whose state (-1/0/1) the scan flipped."""
        scan = ctx.scan
        ctx.stats.occupancy2d = self.insert_scan(
            scan, scan.origin_world, robot_z=ctx.pose[2], classes=ctx.classes, heights=ctx.heights
        )
        return self.state_changes(self._state_for_readers(), latest_only=True)

    def _state_for_readers(self) -> np.ndarray:
        if self._tracked_state is None:
            self._tracked_state = np.full(self._spec.size, -1, dtype=np.int8)
        return self._tracked_state

    @property
    def tracked_state(self) -> np.ndarray:
        """int8 state per cell (-1 unknown, 0 free, 1 occupied) as of the latest
        :meth:`integrate` (read-only view; :meth:`state` computes it afresh)."""
        return read_only_view(self._state_for_readers(), self._spec.shape)

    def outputs(self) -> LayerOutputs:
        """``logodds``, ``observed`` (:attr:`observed_flags`), ``state``
        (:attr:`tracked_state`)."""
        return LayerOutputs(self, self._OUTPUTS)

    def reset(self) -> None:
        """Forget everything (all cells unknown)."""
        super().reset()
        if self._tracked_state is not None:
            self._tracked_state[:] = -1

    @property
    def nbytes(self) -> int:
        """Bytes held by the map arrays, the per-scan scratch arrays and the state kept
        for the Mapper's other layers."""
        tracked = 0 if self._tracked_state is None else self._tracked_state.nbytes
        return int(super().nbytes + tracked)

    def classify(self, scan: Scan) -> tuple[np.ndarray, np.ndarray]:
        """Ground segmentation of a validated scan: ``(classes int8 [M], height [M])``."""
        return segment_ground(
            scan.points_world,
            self._spec.lower,
            self._spec.extent,
            self.ground_cell_size,
            self.max_ground_slope,
            self.obstacle_height,
            self.clearance_height,
            scan.hit,
        )

    def insert_scan(
        self,
        points_world: np.ndarray,
        origin_world: np.ndarray,
        labels: np.ndarray | None = None,
        max_range: float | None = None,
        hit: np.ndarray | None = None,
        robot_z: float | None = None,
        classes: np.ndarray | None = None,
        heights: np.ndarray | None = None,
        beam_origins_world: np.ndarray | None = None,
    ) -> UpdateStats:
        """Update from one scan.

        Args:
            points_world: ``[N, 3]`` endpoints, metres, world frame; or an already
                validated :class:`offroad.mapping.scan.Scan`, whose origins, labels and hit
                flags are then used instead of ``origin_world``, ``labels``, ``hit`` and
                ``beam_origins_world``.
            origin_world: ``[3]`` sensor origin, metres, world frame (the reference for
                ``robot_z``).
            labels: Unused by the geometric map; accepted for a uniform interface.
            max_range: Override of the configured max range, metres.
            hit: ``[N]`` bool; False rows are no-returns (clear only).
            robot_z: Robot base height, metres, world z: the ground under the sensor is
                ``robot_z - base_height`` and the clearance ceiling
                ``robot_z + clearance_height`` (default: the sensor height
                ``origin_world[2]``, i.e. a sensor at the base).
            classes, heights: Precomputed ``[N]`` classes and heights from
                :meth:`classify` of the same rows (only with an already validated
                :class:`Scan` as ``points_world``; both or neither).
            beam_origins_world: ``[N, 3]`` start of each beam, metres, world frame (a
                sweep taken while moving), or None: all start at ``origin_world``.

        Returns:
            Update statistics.
        """
        scan = (
            points_world
            if isinstance(points_world, Scan)
            else validate_scan(
                points_world, origin_world, labels, hit, beam_origins_world=beam_origins_world
            )
        )
        max_r = self.max_range if max_range is None else validate_range(max_range)[0]
        if (classes is None) != (heights is None):
            raise ValueError("classes and heights must be given together")
        if classes is None:
            classes, heights = self.classify(scan)
        z_ref = scan.origin_world[2] if robot_z is None else float(robot_z)
        grid, model = self._kernel_records()
        clearing = records.clearing_2d(
            self.min_range,
            max_r,
            self.clearing == "band",
            z_ref - self.base_height,
            self.free_height,
            z_ref + self.clearance_height,
            scan.origin_spread,
        )
        raw = insert_scan_2d(
            self._arrays,
            np.uint8(self._next_scan_id()),
            scan.points_world,
            scan.hit,
            classes,
            heights,
            scan.origin_world,
            scan.kernel_origins,
            grid,
            model,
            clearing,
        )
        return self._stats(scan, raw)


@register_layer("voxels", section="voxels", config=VoxelConfig)
class VoxelGrid3D(_LogOddsGrid):
    """Dense robot-centric 3D log-odds voxel window with semantic label counts.

    The window (``shape`` voxels of ``resolution`` metres) is placed so the robot sits at
    the centre in x-y and ``z_below`` metres above its bottom; its origin is always a
    multiple of the resolution (so voxels align with OctoMap keys). When the robot moves,
    :meth:`recenter` scrolls the window and keeps every voxel that stays inside.

    Each voxel keeps ``uint8`` counts of the labels of its returns; its label is the
    majority (see :mod:`offroad.mapping.semantic`).

    Two update modes:

    ========== ============================================================================
    mode       clearing
    ========== ============================================================================
    octomap    OctoMap's ``insertPointCloud``: every beam clears every voxel it crosses
               (voxel for voxel as OctoMap, oracle-tested).
    surface    (default) a beam clears an occupied voxel only where it passes through the
               box spanned by the voxel's returns, widened by ``surface_margin`` metres,
               and not within ``surface_protect`` voxels of its own return
               (:mod:`offroad.mapping.surface3d`). Keeps the ground and partly filled
               voxels that a sparse LiDAR's grazing beams clear; +8 bytes per voxel.
    ========== ============================================================================

    Args:
        resolution: Voxel edge, metres.
        shape: ``(nx, ny, nz)`` voxels.
        z_below: Window extent below the robot, metres.
        model: Log-odds sensor model.
        max_range, min_range: Range limits, metres.
        num_labels: Number of label ids counted per voxel (0 disables counting).
        center_world: Initial robot position, metres, world frame.
        discretize: OctoMap's ``discretize`` option: the scan is first reduced to one
            point per distinct voxel (returns past max range and no-returns included),
            moved to the voxel centre, and one beam is cast per such point (faster; free
            space then follows the voxel centres, and ``rays``/``hits`` in the stats count
            the distinct voxels). Default: exact, one beam per return.
        mode: ``"surface"`` (default) or ``"octomap"``, see the table above.
        surface_margin: Widening of a voxel's return box in the surface mode, metres
            (0: the box the returns span, range noise included).
        surface_protect: Chebyshev radius, voxels, around a beam's return in which the
            beam does not clear occupied voxels (surface mode).

    As a Mapper layer it is concurrent (it reads only the scan and the pose): with
    ``threads=2`` it updates on the Mapper's second thread.
    """

    concurrent = True
    _OUTPUTS = {"logodds": "logodds", "observed": "observed_flags", "class_counts": "class_counts"}

    @classmethod
    def from_config(cls, section: VoxelConfig, cfg, grid2d: GridSpec):
        """The layer of ``MapperConfig.voxels`` (None when disabled), with the sensor
        model and range limits of ``MapperConfig.occupancy``."""
        if not section.enabled:
            return None
        occ = cfg.occupancy
        return cls(
            resolution=section.resolution,
            shape=section.shape,
            z_below=section.z_below,
            model=LogOddsModel.from_config(occ),
            max_range=occ.max_range,
            min_range=occ.min_range,
            num_labels=cfg.num_labels,
            discretize=section.discretize,
            traversable=section.traversable,
            scroll_threshold=section.scroll_threshold,
            mode=section.mode,
            surface_margin=section.surface_margin,
            surface_protect=section.surface_protect,
        )

    def __init__(
        self,
        resolution: float = 0.5,
        shape: tuple[int, int, int] = (240, 240, 16),
        z_below: float = 3.0,
        model: LogOddsModel | None = None,
        max_range: float = 50.0,
        min_range: float = 0.0,
        num_labels: int = NUM_LABELS,
        center_world: tuple[float, float, float] = (0.0, 0.0, 0.0),
        discretize: bool = False,
        traversable=DEFAULT_TRAVERSABLE,
        scroll_threshold: float = 0.0,
        mode: str = "surface",
        surface_margin: float = 0.0,
        surface_protect: int = 2,
    ):
        shape = tuple(int(s) for s in shape)
        if mode not in VOXEL_MODES:
            raise ValueError(f"mode must be one of {VOXEL_MODES}, got {mode!r}")
        if not (np.isfinite(surface_margin) and 0.0 <= surface_margin < resolution):
            raise ValueError(
                f"surface_margin must be finite, >= 0 and below the resolution, got "
                f"{surface_margin!r}"
            )
        if not (isinstance(surface_protect, (int, np.integer)) and 0 <= surface_protect <= 8):
            raise ValueError(
                f"surface_protect must be an integer in [0, 8], got {surface_protect!r}"
            )
        self.mode = mode
        self.surface_margin = float(surface_margin)
        self.surface_protect = int(surface_protect)
        if not (np.isfinite(scroll_threshold) and scroll_threshold >= 0):
            raise ValueError(f"scroll_threshold must be finite and >= 0, got {scroll_threshold!r}")
        self.scroll_threshold = float(scroll_threshold)
        if len(shape) != 3:
            raise ValueError(f"shape must have 3 axes, got {shape!r}")
        if not z_below >= 0:
            raise ValueError(f"z_below must be >= 0, got {z_below!r}")
        if num_labels < 0 or num_labels > 256:
            raise ValueError(f"num_labels must be in [0, 256], got {num_labels!r}")
        self.z_below = float(z_below)
        self.discretize = bool(discretize)
        self.traversable = as_lut(traversable, "traversable", bool)
        spec = GridSpec((0.0, 0.0, 0.0), resolution, shape)
        super().__init__(spec, model or LogOddsModel(), max_range, min_range)
        self._spec = spec.with_origin(self._window_origin(np.asarray(center_world, float)))
        self.num_labels = int(num_labels)
        # [cells, labels]; a single all-zero row per voxel is not stored without labels
        self._counts = np.zeros((spec.size, self.num_labels), dtype=np.uint8)
        self._no_counts = np.zeros((0, max(self.num_labels, 1)), dtype=np.uint8)
        self._no_labels = np.zeros(0, dtype=np.int64)
        self._cells = records.LogOddsArrays(self._logodds, self._stamp)
        self._extents = np.zeros(
            spec.size * EXTENT_BYTES if mode == "surface" else 0, dtype=np.uint8
        )

    # ------------------------------------------------------------------ window
    def _window_origin(self, center_world: np.ndarray) -> tuple[float, float, float]:
        res = self._spec.resolution
        nx, ny, _ = self._spec.shape
        offset = np.array([0.5 * nx * res, 0.5 * ny * res, self.z_below])
        return tuple(float(v) for v in np.floor((center_world - offset) / res + 1e-9) * res)

    def recenter(self, center_world: np.ndarray, threshold: float = 0.0) -> tuple[int, int, int]:
        """Scroll the window to a new robot position, keeping overlapping voxels.

        Args:
            center_world: ``[3]`` robot position, metres, world frame.
            threshold: Do nothing while the window origin would move by at most this
                much (metres) on every axis.

        Returns:
            The shift applied, in voxels per axis.
        """
        c = np.asarray(center_world, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"center_world must be a finite [3] vector, got {c!r}")
        new_origin = self._window_origin(c)
        res = self._spec.resolution
        if threshold > 0.0 and np.all(
            np.abs(np.subtract(new_origin, self._spec.origin)) <= threshold + 1e-9
        ):
            return (0, 0, 0)
        shift = tuple(
            int(round((n - o) / res)) for n, o in zip(new_origin, self._spec.origin, strict=True)
        )
        if shift == (0, 0, 0):
            return shift
        shape = self._spec.shape
        _shift_inplace(self._logodds.reshape(shape), shift)
        _shift_inplace(self._stamp.reshape(shape), shift)
        if self.num_labels:
            _shift_inplace(self._counts.reshape(shape + (self.num_labels,)), shift)
        if self._extents.shape[0]:
            _shift_inplace(self._extents.reshape(shape + (EXTENT_BYTES,)), shift)
        self._spec = self._spec.with_origin(new_origin)
        return shift

    # ------------------------------------------------------------------ update
    def insert_scan(
        self,
        points_world: np.ndarray,
        origin_world: np.ndarray,
        labels: np.ndarray | None = None,
        max_range: float | None = None,
        hit: np.ndarray | None = None,
        center_world: np.ndarray | None = None,
        beam_origins_world: np.ndarray | None = None,
    ) -> UpdateStats:
        """Update from one scan.

        Args:
            points_world: ``[N, 3]`` endpoints, metres, world frame; or an already
                validated :class:`offroad.mapping.scan.Scan`, whose origins, labels and hit
                flags are then used instead of ``origin_world``, ``labels``, ``hit`` and
                ``beam_origins_world``.
            origin_world: ``[3]`` sensor origin, metres, world frame.
            labels: ``[N]`` label ids in ``[0, num_labels)`` (optional).
            max_range: Override of the configured max range, metres.
            hit: ``[N]`` bool; False rows are no-returns (clear only).
            center_world: If given, the window is first scrolled to this robot position.
            beam_origins_world: ``[N, 3]`` start of each beam, metres, world frame (a
                sweep taken while moving), or None: all start at ``origin_world``.

        Returns:
            Update statistics.
        """
        scan = (
            points_world
            if isinstance(points_world, Scan)
            else validate_scan(
                points_world,
                origin_world,
                labels,
                hit,
                num_labels=self.num_labels or None,
                beam_origins_world=beam_origins_world,
            )
        )
        if center_world is not None:
            self.recenter(center_world, self.scroll_threshold)
        max_r = self.max_range if max_range is None else validate_range(max_range)[0]
        counts = None
        if scan.labels is not None and self.num_labels:
            if scan.labels.size and scan.labels.max() >= self.num_labels:
                raise ValueError(
                    f"labels must lie in [0, {self.num_labels}), got max {scan.labels.max()}"
                )
            counts = self._counts
        grid, model = self._kernel_records()
        limits = records.beam_limits(self.min_range, max_r)
        scan_id = np.uint8(self._next_scan_id())
        pts, hit_a, origins = scan.points_world, scan.hit, scan.kernel_origins
        surface, record = None, False
        if self.mode == "surface":
            surface, record = (self._extents, self._guard()), True
        if self.discretize and pts.shape[0]:
            if self._mark.shape[0] != self._spec.size:
                # the surface mode keeps the marks in the voxels' extent records
                self._mark = (
                    self._extents.reshape(-1, EXTENT_BYTES)[:, MARK_BYTE]
                    if self.mode == "surface"
                    else np.zeros(self._spec.size, dtype=np.uint8)
                )
            pts, hit_a, origins = discretize_scan_3d(
                pts,
                hit_a,
                self._no_labels if counts is None else scan.labels,
                origins,
                grid,
                limits,
                self._mark,
                scan_id,
                self._no_counts if counts is None else counts,
                self._extents if record else None,
            )
            counts, record = None, False
        beams = records.Beams3D(
            pts,
            hit_a,
            origins,
            self._no_labels if scan.labels is None else scan.labels,
            azimuth_order(pts, origins, AZIMUTH_BINS),
        )
        raw = insert_scan_3d(
            self._cells,
            scan_id,
            beams,
            grid,
            model,
            limits,
            self._no_counts if counts is None else counts,
            surface,
            record,
        )
        return self._stats(scan, raw)

    def _guard(self):
        cached = getattr(self, "_guard_cache", None)
        key = (self.surface_margin, self.surface_protect, self._spec.resolution)
        if cached is None or cached[0] != key:
            cached = self._guard_cache = (key, surface_guard(*key))
        return cached[1]

    # ------------------------------------------------------------------ read-out
    @property
    def class_counts(self) -> np.ndarray:
        """``[nx, ny, nz, num_labels]`` uint8 label counts (read-only view)."""
        return read_only_view(self._counts, self._spec.shape + (self.num_labels,))

    def labels(self) -> np.ndarray:
        """int16 majority label per voxel, -1 where not occupied or never labelled."""
        if not self.num_labels:
            return np.where(self.occupied(), 0, -1).astype(np.int16)
        lab = majority_label(self._counts).reshape(self._spec.shape)
        lab[~self.occupied()] = -1
        return lab

    def occupied_voxels(self) -> tuple[np.ndarray, np.ndarray]:
        """World centres ``[K, 3]`` (metres) and majority labels ``[K]`` of occupied voxels.

        Voxels that are occupied but never labelled carry label 0 (NONE).
        """
        occ = np.flatnonzero((self._logodds > np.float32(self.model.l_occ)) & (self._stamp != 0))
        idx = np.stack(np.unravel_index(occ, self._spec.shape), axis=1)
        centers = self._spec.lower + (idx + 0.5) * self._spec.resolution
        if not self.num_labels:
            return centers, np.zeros(occ.size, dtype=np.int64)
        lab = majority_label(self._counts[occ]).astype(np.int64)
        lab[lab < 0] = 0
        return centers, lab

    def to_orad(
        self,
        robot_pose: np.ndarray,
        yaw_only: bool = True,
        resolution: float = 0.5,
        shape: tuple[int, int, int] = (100, 100, 16),
        lateral_half: float = 25.0,
        forward_min: float = 0.0,
        z_min: float = -3.0,
    ) -> np.ndarray:
        """Occupied voxels in ORAD-3D's robot-centric ``[N, 4]`` integer layout.

        Voxel centres are transformed into the robot FLU frame (yaw only by default) and
        binned into ORAD's grid (defaults: 0.5 m, 100 x 100 x 16; lateral +-25 m, forward
        0..50 m, up -3..+5 m):

        * ORAD x index = lateral, increasing to the robot's right:
          ``ix = floor((-y_flu + 25) / 0.5)``
        * ORAD y index = forward: ``iy = floor((x_flu - 0) / 0.5)``
        * ORAD z index = up: ``iz = floor((z_flu + 3) / 0.5)``

        When several voxels fall into one ORAD cell (rotated pose), the label of the voxel
        with the most returns is kept.

        Args:
            robot_pose: ``(x, y, z, yaw)`` or ``(x, y, z, roll, pitch, yaw)``, world frame,
                metres and radians.
            yaw_only: Use only the yaw of the pose.

        Returns:
            ``[N, 4]`` int32 rows ``(ix, iy, iz, label)``, sorted by flat ORAD index.
        """
        pose, rot = flu_rotation(robot_pose, yaw_only)
        window = OradWindow(
            float(resolution), float(lateral_half), float(forward_min), float(z_min),
            np.array(shape, np.int64),
        )  # fmt: skip
        spec = self._spec
        return _orad_rows(
            self._logodds,
            self._stamp,
            self._counts,
            np.float32(self.model.l_occ),
            np.array(spec.shape, np.int64),
            np.asarray(spec.lower, np.float64),
            float(spec.resolution),
            pose[:3].copy(),
            rot,
            window,
        )

    def bev_image(
        self,
        robot_pose: np.ndarray | None = None,
        traversable: np.ndarray | None = None,
    ) -> np.ndarray:
        """Bird's-eye image: green drivable, grey non-drivable, black unknown.

        Args:
            robot_pose: If given, the image is on ORAD's robot-centric grid (``[100, 100,
                3]`` indexed ``[ix lateral-right, iy forward]``, see :meth:`to_orad`);
                otherwise on the window's x-y grid (``[nx, ny, 3]`` indexed ``[ix, iy]``).
            traversable: label -> drivable bool table (default: the one given at
                construction, the project convention unless changed).

        Returns:
            uint8 RGB image.
        """
        lut = self.traversable if traversable is None else as_lut(traversable, "traversable", bool)
        if robot_pose is not None:
            vol = orad_to_volume(self.to_orad(robot_pose))
        else:
            vol = self.labels()
            occ = self.occupied()
            vol[occ & (vol < 0)] = 0
        return bev_from_volume(vol, lut)

    def reset(self) -> None:
        """Forget everything (window position kept)."""
        super().reset()
        self._counts[:] = 0
        self._extents[:] = 0

    @property
    def nbytes(self) -> int:
        """Bytes held by the map arrays (log-odds, stamps, label counts, surface
        extents)."""
        marks_in_extents = np.shares_memory(self._mark, self._extents)
        return int(
            super().nbytes
            + self._counts.nbytes
            + self._extents.nbytes
            - (self._mark.nbytes if marks_in_extents else 0)
        )

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        if np.shares_memory(self._mark, self._extents):
            # a view into the extent records: the copy makes its own at its next scan
            state["_mark"] = np.zeros(0, dtype=np.uint8)
        return state

    def _next_scan_id(self) -> int:
        if self._scan_id >= 255 and self._extents.shape[0]:
            # scan ids start again: the per-scan bytes of the extent records too
            records_ = self._extents.reshape(-1, EXTENT_BYTES)
            records_[:, MARK_BYTE] = 0
            records_[:, FIRST_BYTE] = 0
        return super()._next_scan_id()

    # ------------------------------------------------------------------ layer
    def integrate(self, ctx: ScanContext) -> None:
        """Scroll the window to the robot (the pose's position) and insert the scan."""
        scan = ctx.scan
        ctx.stats.voxels = self.insert_scan(scan, scan.origin_world, center_world=ctx.pose[:3])

    def outputs(self) -> LayerOutputs:
        """``logodds``, ``observed`` (:attr:`observed_flags`) and ``class_counts``, on the
        robot-centric window (:attr:`spec`, which moves with the robot)."""
        return LayerOutputs(self, self._OUTPUTS)


def _shift_inplace(arr: np.ndarray, shift: tuple[int, ...]) -> None:
    """In place on the first three axes of a C-contiguous array: ``new[i] = old[i +
    shift]``, zero where the source lies outside.

    Horizontal shifts move whole rows with ``memmove`` (overlap-safe, no temporary copy):
    one block for x, one per x-slab for y. A vertical shift goes through numpy.
    """
    if any(abs(s) >= n for s, n in zip(shift, arr.shape, strict=False)):
        arr[...] = 0
        return
    sx, sy, sz = (int(s) for s in shift[:3])
    if sz:
        src = tuple(
            slice(s, n) if s >= 0 else slice(0, n + s)
            for s, n in zip(shift, arr.shape, strict=False)
        )
        dst = tuple(
            slice(0, n - s) if s >= 0 else slice(-s, n)
            for s, n in zip(shift, arr.shape, strict=False)
        )
        arr[dst] = arr[src].copy()
        for axis, (s, n) in enumerate(zip(shift, arr.shape, strict=False)):
            if s:
                vacated = slice(n - s, n) if s > 0 else slice(0, -s)
                arr[(slice(None),) * axis + (vacated,)] = 0
        return
    nx, ny = arr.shape[:2]
    base = arr.ctypes.data
    row = arr[0].nbytes
    if sx:
        off = abs(sx) * row
        if sx > 0:
            ctypes.memmove(base, base + off, (nx - sx) * row)
            arr[nx - sx :] = 0
        else:
            ctypes.memmove(base + off, base, (nx + sx) * row)
            arr[:-sx] = 0
    if sy:
        col = arr[0, 0].nbytes
        off = abs(sy) * col
        n = (ny - abs(sy)) * col
        for i in range(nx):
            b = base + i * row
            if sy > 0:
                ctypes.memmove(b, b + off, n)
            else:
                ctypes.memmove(b + off, b, n)
        if sy > 0:
            arr[:, ny - sy :] = 0
        else:
            arr[:, :-sy] = 0


#: The ORAD-3D window of :meth:`VoxelGrid3D.to_orad` for compiled code: voxel edge
#: (m), lateral half-width (m), forward and z lower bounds (m, FLU) and ``[3]`` shape.
OradWindow = namedtuple(
    "OradWindow", ["resolution", "lateral_half", "forward_min", "z_min", "shape"]
)


@njit(cache=True, nogil=True)
def _orad_rows(logodds, stamp, counts, l_occ, shape, lower, res, origin, rot, window):
    """:meth:`VoxelGrid3D.to_orad` in one pass over the voxels that can reach the window
    (those of the world box around it): each occupied voxel's centre, moved into FLU
    (``(c - origin) @ rot``), binned into the ORAD ``window`` (an :data:`OradWindow`); per
    ORAD cell the voxel with the most label counts wins (the lowest voxel index on a
    tie), labelled with its majority label (0 if none).

    Returns:
        ``[N, 4]`` int32 rows ``(ix, iy, iz, label)`` in flat ORAD order.
    """
    nx, ny, nz = window.shape[0], window.shape[1], window.shape[2]
    wres = window.resolution
    best_w = np.full(nx * ny * nz, -1, np.int64)
    best_l = np.zeros(nx * ny * nz, np.int64)
    sy, sz = shape[1], shape[2]
    n_labels = counts.shape[1]
    # only the voxels inside the world box that holds the ORAD window (a box widened by
    # a voxel: every voxel whose centre can fall in the window), in flat order
    f_lo = (window.forward_min, window.lateral_half - nx * wres, window.z_min)
    f_hi = (window.forward_min + ny * wres, window.lateral_half, window.z_min + nz * wres)
    box = np.empty((3, 2), np.int64)
    for a in range(3):
        d_lo = 0.0
        d_hi = 0.0
        for b in range(3):
            u, v = rot[a, b] * f_lo[b], rot[a, b] * f_hi[b]
            d_lo += min(u, v)
            d_hi += max(u, v)
        # clamped as floats first: a far pose must not overflow the cast
        lo = np.floor((origin[a] + d_lo - lower[a]) / res - 0.5) - 1.0
        hi = np.ceil((origin[a] + d_hi - lower[a]) / res - 0.5) + 1.0
        box[a, 0] = int(min(max(lo, 0.0), float(shape[a])))
        box[a, 1] = int(min(max(hi, -1.0), shape[a] - 1.0))
    for i in range(box[0, 0], box[0, 1] + 1):
        for j in range(box[1, 0], box[1, 1] + 1):
            for k in range(box[2, 0], box[2, 1] + 1):
                f = (i * sy + j) * sz + k
                if not (logodds[f] > l_occ and stamp[f] != 0):
                    continue
                dx = (lower[0] + (i + 0.5) * res) - origin[0]
                dy = (lower[1] + (j + 0.5) * res) - origin[1]
                dz = (lower[2] + (k + 0.5) * res) - origin[2]
                fx = dx * rot[0, 0] + dy * rot[1, 0] + dz * rot[2, 0]
                fy = dx * rot[0, 1] + dy * rot[1, 1] + dz * rot[2, 1]
                fz = dx * rot[0, 2] + dy * rot[1, 2] + dz * rot[2, 2]
                a = np.floor((-fy + window.lateral_half) / wres)
                b = np.floor((fx - window.forward_min) / wres)
                c = np.floor((fz - window.z_min) / wres)
                if not (0 <= a < nx and 0 <= b < ny and 0 <= c < nz):
                    continue
                w = 0
                label = 0
                top = 0
                for q in range(n_labels):
                    n = counts[f, q]
                    w += n
                    if n > top:
                        top = n
                        label = q
                cell = (int(a) * ny + int(b)) * nz + int(c)
                if w > best_w[cell]:
                    best_w[cell] = w
                    best_l[cell] = label
    n = 0
    for cell in range(best_w.shape[0]):
        n += best_w[cell] >= 0
    out = np.empty((n, 4), np.int32)
    r = 0
    for cell in range(best_w.shape[0]):
        if best_w[cell] >= 0:
            out[r, 0] = cell // (ny * nz)
            out[r, 1] = (cell // nz) % ny
            out[r, 2] = cell % nz
            out[r, 3] = best_l[cell]
            r += 1
    return out
