"""The online mapping pipeline: one scan in, every layer updated.

Per scan (:meth:`Mapper.update`):

1. validate the scan, drop NaN/inf rows and rows whose label is in the drop table;
2. 3D voxels: scroll the robot-centric window to the robot, insert the scan (with
   ``threads=2``, on a second thread while steps 3-8 run; its result is in before
   :meth:`Mapper.update` returns);
3. ground segmentation: height of each return above the local ground;
4. 2D occupancy: obstacle returns occupied, ground returns free, beams free only where
   they run through the free band near the ground (see :mod:`offroad.mapping.occupancy`);
5. elevation: fuse the supporting-surface returns (no vegetation, nothing overhead);
6. 2D semantics: majority label per cell;
7. traversability: recompute the cells whose inputs changed (around elevation changes,
   the cell itself for occupancy and label changes);
8. costmap: regrade and re-inflate the changed cells.

With deferred traversability (``traversability.deferred``) steps 7 and 8 only flag the
cells; they are computed when read (the whole map, or the cells a window or an oriented
square reaches), from the inputs current then: the values eager updates give
(bit-identical when the elevation's ``change_epsilon`` is 0; with it, eager cells may
lag up to that much height behind, deferred ones are computed from the latest).

All 2D layers share one world-fixed :class:`GridSpec` given by the user.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from offroad.mapping.config import MapperConfig
from offroad.mapping.costmap import Costmap2D
from offroad.mapping.elevation import ElevationMap
from offroad.mapping.grid import GridSpec
from offroad.mapping.ground import OVERHEAD, segment_ground
from offroad.mapping.labels import as_lut
from offroad.mapping.occupancy import LogOddsModel, OccupancyGrid2D, VoxelGrid3D
from offroad.mapping.scan import UpdateStats, validate_scan
from offroad.mapping.semantic import SemanticGrid2D
from offroad.mapping.traversability import TraversabilityMap


@njit(cache=True, nogil=True)
def _select_returns(
    points,
    origin,
    hit,
    classes,
    labels,
    has_labels,
    min_range,
    max_range,
    surface,
    exclude_overhead,
):
    """Split the returns: points for the elevation map, points and labels for the 2D
    semantics, and the count of each ground class among the hits.

    A return is a ``hit`` inside ``(min_range, max_range]``. Elevation takes the returns
    whose label is a surface label (all, without labels) and, if ``exclude_overhead``,
    not overhead; semantics takes the labelled returns that are not overhead.

    Returns:
        ``(elevation points [E, 3], semantic points [S, 3], semantic labels [S],
        class counts [3])``.
    """
    n = points.shape[0]
    elev = np.empty((n, 3))
    sem = np.empty((n if has_labels else 0, 3))
    sem_lab = np.empty(n if has_labels else 0, np.int64)
    counts = np.zeros(3, np.int64)
    ne = 0
    ns = 0
    for i in range(n):
        if not hit[i]:
            continue
        c = classes[i]
        counts[c] += 1
        dx = points[i, 0] - origin[0]
        dy = points[i, 1] - origin[1]
        dz = points[i, 2] - origin[2]
        r = np.sqrt(dx * dx + dy * dy + dz * dz)
        if r <= min_range or r > max_range:
            continue
        overhead = c == OVERHEAD
        if has_labels and not overhead:
            sem[ns, 0] = points[i, 0]
            sem[ns, 1] = points[i, 1]
            sem[ns, 2] = points[i, 2]
            sem_lab[ns] = labels[i]
            ns += 1
        if exclude_overhead and overhead:
            continue
        if has_labels and not surface[labels[i]]:
            continue
        elev[ne, 0] = points[i, 0]
        elev[ne, 1] = points[i, 1]
        elev[ne, 2] = points[i, 2]
        ne += 1
    return elev[:ne], sem[:ns], sem_lab[:ns], counts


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


@dataclass
class MapperStats:
    """What one :meth:`Mapper.update` did.

    Attributes:
        scan: Input counters (points in, NaN/inf dropped, label-dropped).
        voxels: 3D update statistics (None if the layer is off).
        occupancy2d: 2D update statistics (None if off).
        ground: Returns classified ``ground``, ``obstacle``, ``overhead``.
        elevation_points: Returns fused into the elevation map.
        traversability_recomputed: Cells recomputed (0 with deferred traversability: they
            are computed when read).
        costmap_changed: Cells whose traversability output changed (0 when deferred).
        timings_s: Wall time per stage, seconds.
    """

    scan: UpdateStats
    voxels: UpdateStats | None = None
    occupancy2d: UpdateStats | None = None
    ground: dict[str, int] = field(default_factory=dict)
    elevation_points: int = 0
    traversability_recomputed: int = 0
    costmap_changed: int = 0
    timings_s: dict[str, float] = field(default_factory=dict)


class Mapper:
    """Holds every mapping layer and updates them from one scan.

    Build it with :meth:`from_config`; layers that are switched off are ``None``.

    Args:
        grid2d: World-fixed 2D grid shared by occupancy, elevation, traversability and
            the costmap.
        occupancy2d, voxels, elevation, traversability, costmap, semantics2d: The layers
            (or None).
        num_labels: Size of the label tables.
        drop_labels: label -> drop the return (e.g. self-hits).
        surface_labels: label -> return is fused into the elevation map.
        exclude_overhead: Keep returns above the clearance out of the elevation map.
        ground_params: Ground segmentation parameters, used when the 2D occupancy layer
            is off (otherwise its own are used).
        max_range, min_range: Range limits, metres.
        threads: 1, or 2 to update the voxel layer on a second thread, concurrently
            with the 2D layers (same results either way).
        deferred_traversability: Compute traversability and the costmap when read (see
            :attr:`traversability`, :meth:`traversability_window`, :meth:`costmap`)
            instead of at every scan (see the module docstring).
    """

    def __init__(
        self,
        grid2d: GridSpec,
        occupancy2d: OccupancyGrid2D | None,
        voxels: VoxelGrid3D | None,
        elevation: ElevationMap | None,
        traversability: TraversabilityMap | None,
        costmap: Costmap2D | None,
        semantics2d: SemanticGrid2D | None,
        num_labels: int,
        drop_labels: np.ndarray,
        surface_labels: np.ndarray,
        exclude_overhead: bool,
        ground_params: dict,
        max_range: float,
        min_range: float,
        threads: int = 1,
        deferred_traversability: bool = False,
    ):
        if threads not in (1, 2):
            raise ValueError(f"threads must be 1 or 2, got {threads!r}")
        if grid2d.ndim != 2:
            raise ValueError(f"grid2d must be 2D, got shape {grid2d.shape}")
        if traversability is not None and elevation is None:
            raise ValueError("traversability needs an elevation layer")
        if costmap is not None and traversability is None:
            raise ValueError("costmap needs a traversability layer")
        self.grid2d = grid2d
        self.occupancy2d = occupancy2d
        self.voxels = voxels
        self.elevation = elevation
        self._trav = traversability
        self._costmap = costmap
        self.semantics2d = semantics2d
        self.num_labels = int(num_labels)
        self.drop_labels = as_lut(drop_labels, "drop_labels", bool, self.num_labels)
        self.drop_labels.flags.writeable = False
        self._drops_any = bool(self.drop_labels.any())
        self.surface_labels = as_lut(surface_labels, "surface_labels", bool, self.num_labels)
        self.exclude_overhead = bool(exclude_overhead)
        self.ground_params = dict(ground_params)
        self.max_range = float(max_range)
        self.min_range = float(min_range)
        self._occ_prev = np.full(grid2d.size, -1, dtype=np.int8)
        self._no_labels = np.zeros(0, np.int64)
        self.threads = int(threads)
        self._pool: ThreadPoolExecutor | None = None
        self.deferred_traversability = bool(deferred_traversability) and traversability is not None
        # deferred traversability: cells whose inputs changed since they were computed
        # (mark bit 1: elevation, bit 2: occupancy or label), and costmap cells to regrade
        self._pend_mark = np.zeros(grid2d.size if self.deferred_traversability else 0, np.uint8)
        self._pend_count = 0  # cells with a pending bit
        self._costmap_stale = np.zeros(grid2d.size if self.deferred_traversability else 0, bool)
        self._costmap_dirty = False

    @property
    def traversability(self) -> TraversabilityMap | None:
        """The traversability layer (None if disabled); with deferred traversability,
        every pending change is computed first."""
        if self.deferred_traversability:
            self.flush()
        return self._trav

    def traversability_window(self, i0: int, i1: int, j0: int, j1: int) -> TraversabilityMap:
        """The traversability layer, current on cells ``[i0, i1) x [j0, j1)`` of
        :attr:`grid2d` (with deferred traversability, cells outside may lag behind)."""
        if self._trav is None:
            raise RuntimeError("the traversability layer is disabled in this Mapper")
        if self.deferred_traversability:
            self.flush((i0, i1, j0, j1))
        return self._trav

    def traversability_near(self, center_xy, yaw: float, half_size: float) -> TraversabilityMap:
        """The traversability layer, current on the cells under a square of half-size
        ``half_size`` (metres) centred at world ``center_xy`` and turned by ``yaw``
        (radians); with deferred traversability, cells farther away may lag behind."""
        if self._trav is None:
            raise RuntimeError("the traversability layer is disabled in this Mapper")
        if not self.deferred_traversability:
            return self._trav
        g = self.grid2d
        c, s = math.cos(yaw), math.sin(yaw)
        # the square's bounding box, and how far a qualifying cell centre may lie: a cell
        # under the square is within half a cell diagonal of it; one whose elevation
        # reaches such a cell, within (rd + 1/2) cell diagonals
        rd = max(self._trav.slope_radius_cells, self._trav.step_radius_cells)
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
        self.flush((window[0], window[1], window[2], window[3]), box)
        return self._trav

    def flush(self, window: tuple[int, int, int, int] | None = None, box=None) -> None:
        """Compute the pending traversability changes (all, or those that reach the cell
        window ``(i0, i1, j0, j1)``, narrowed by an oriented ``box`` as in
        :meth:`traversability_near`); a no-op unless traversability is deferred."""
        if not self.deferred_traversability or self._pend_count == 0:
            return
        nx, ny = self.grid2d.shape
        i0, i1, j0, j1 = (0, nx, 0, ny) if window is None else (int(v) for v in window)
        tr = self._trav
        rd = max(tr.slope_radius_cells, tr.step_radius_cells)
        box = np.zeros(0) if box is None else box
        elev, other, cleared = _pend_take(self._pend_mark, nx, ny, i0, i1, j0, j1, rd, box)
        self._pend_count -= cleared
        if elev.size == 0 and other.size == 0:
            return
        changed = self._compute_traversability(elev, other)
        if self._costmap is not None and changed.size:
            self._costmap_stale[changed] = True  # regraded when the costmap is read
            self._costmap_dirty = True

    def _compute_traversability(self, cells: np.ndarray, other: np.ndarray | None):
        return self._trav.update(
            cells,
            self.elevation.mean,
            self.elevation.count,
            None if self.occupancy2d is None else self._occ_prev.reshape(self.grid2d.shape),
            None if self.semantics2d is None else self.semantics2d.label,
            touched_cells=other,
        )

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_pool"] = None  # threads are not copied or pickled; made again on use
        return state

    def close(self) -> None:
        """Stop the worker thread (if any); the mapper stays usable."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def _insert_voxels(self, scan, pose) -> tuple[UpdateStats, float]:
        t = time.perf_counter()
        stats = self.voxels.insert_scan(scan, scan.origin_world, center_world=pose[:3])
        return stats, time.perf_counter() - t

    # ------------------------------------------------------------------ factory
    @classmethod
    def from_config(cls, cfg: MapperConfig, grid2d: GridSpec) -> Mapper:
        """Build every enabled layer from the configuration sections."""
        occ = cfg.occupancy
        model = LogOddsModel(
            occ.p_hit, occ.p_miss, occ.clamp_min, occ.clamp_max, occ.occupied_threshold
        )
        ground = {
            "cell_size": occ.ground_cell_size,
            "max_ground_slope": math.radians(occ.max_ground_slope_deg),
            "obstacle_height": occ.obstacle_height,
            "clearance_height": occ.clearance_height,
        }
        occupancy2d = None
        if occ.enabled:
            occupancy2d = OccupancyGrid2D(
                grid2d,
                model,
                max_range=occ.max_range,
                min_range=occ.min_range,
                ground_cell_size=occ.ground_cell_size,
                max_ground_slope=ground["max_ground_slope"],
                obstacle_height=occ.obstacle_height,
                clearance_height=occ.clearance_height,
                discretize=occ.discretize,
                clearing=occ.clearing,
                free_height=occ.free_height,
                base_height=occ.base_height,
            )
        vox = cfg.voxels
        voxels = None
        if vox.enabled:
            voxels = VoxelGrid3D(
                resolution=vox.resolution,
                shape=vox.shape,
                z_below=vox.z_below,
                model=model,
                max_range=occ.max_range,
                min_range=occ.min_range,
                num_labels=cfg.num_labels,
                discretize=vox.discretize,
                traversable=vox.traversable,
                scroll_threshold=vox.scroll_threshold,
            )
        el = cfg.elevation
        elevation = None
        if el.enabled:
            elevation = ElevationMap(
                grid2d,
                el.sigma0,
                el.sigma_per_metre,
                el.mahalanobis_threshold,
                el.multi_height_noise,
                el.change_epsilon,
            )
        tr = cfg.traversability
        traversability = None
        semantics2d = None
        if tr.enabled:
            traversability = TraversabilityMap(
                grid2d,
                slope_window_radius=tr.slope_window_radius,
                step_window_radius=tr.step_window_radius,
                slope_critical=math.radians(tr.slope_critical_deg),
                step_critical=tr.step_critical,
                roughness_critical=tr.roughness_critical,
                weights=tr.weights,
                min_cells=tr.min_cells,
                semantic_cost=tr.semantic_cost,
                semantic_lethal=tr.semantic_lethal,
                semantic_passable=tr.semantic_passable,
            )
            semantics2d = SemanticGrid2D(grid2d, cfg.num_labels)
        cm = cfg.costmap
        costmap = None
        if cm.enabled:
            costmap = Costmap2D(
                grid2d, cm.inscribed_radius, cm.inflation_radius, cm.cost_scaling_factor
            )
        return cls(
            grid2d,
            occupancy2d,
            voxels,
            elevation,
            traversability,
            costmap,
            semantics2d,
            num_labels=cfg.num_labels,
            drop_labels=cfg.drop_labels,
            surface_labels=el.surface_labels,
            exclude_overhead=el.exclude_overhead,
            ground_params=ground,
            max_range=occ.max_range,
            min_range=occ.min_range,
            threads=cfg.threads,
            deferred_traversability=tr.deferred,
        )

    # ------------------------------------------------------------------ update
    def update(
        self,
        points_world: np.ndarray,
        origin_world: np.ndarray,
        labels: np.ndarray | None = None,
        hit: np.ndarray | None = None,
        robot_pose: np.ndarray | None = None,
    ) -> MapperStats:
        """Update every enabled layer from one scan.

        Args:
            points_world: ``[N, 3]`` endpoints, metres, world frame.
            origin_world: ``[3]`` sensor origin, metres, world frame.
            labels: ``[N]`` integer label ids in ``[0, num_labels)`` or None.
            hit: ``[N]`` bool; False rows are no-returns (clear only) or None (all hits).
            robot_pose: ``(x, y, z, roll, pitch, yaw)`` of the robot base, world frame,
                metres/radians; centres the voxel window and gives the ground under the
                sensor (``z - occupancy.base_height``) for the 2D free band. Default:
                ``(*origin_world, 0, 0, 0)``.

        Returns:
            Per-layer statistics and timings.

        Raises:
            ValueError: naming the argument for a wrong shape, dtype or value.
        """
        timings: dict[str, float] = {}
        t = time.perf_counter()
        scan = validate_scan(points_world, origin_world, labels, hit, self.num_labels)
        if robot_pose is None:
            pose = np.concatenate([scan.origin_world, np.zeros(3)])
        else:
            pose = np.asarray(robot_pose, dtype=np.float64)
            if pose.shape != (6,) or not all(math.isfinite(v) for v in pose.tolist()):
                raise ValueError(
                    f"robot_pose must be a finite (x, y, z, roll, pitch, yaw), got {robot_pose!r}"
                )
        stats = MapperStats(
            scan=UpdateStats(points_in=scan.points_in, nonfinite_dropped=scan.nonfinite_dropped)
        )
        if scan.labels is not None and self._drops_any:
            drop = self.drop_labels[scan.labels]
            if drop.any():
                stats.scan.label_dropped = int(np.count_nonzero(drop))
                scan = scan.select(~drop)
        timings["validate"] = time.perf_counter() - t

        if self.voxels is None:
            self._update_2d(scan, pose, stats, timings)
        elif self.threads == 1 or (self.occupancy2d is None and self.elevation is None):
            stats.voxels, timings["voxels"] = self._insert_voxels(scan, pose)
            self._update_2d(scan, pose, stats, timings)
        else:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(1, thread_name_prefix="mapper-voxels")
            job = self._pool.submit(self._insert_voxels, scan, pose)
            try:
                self._update_2d(scan, pose, stats, timings)
            finally:
                stats.voxels, timings["voxels"] = job.result()
        stats.timings_s = timings
        return stats

    def _update_2d(self, scan, pose, stats: MapperStats, timings: dict[str, float]) -> None:
        """Steps 3-8 of :meth:`update` (every 2D layer), filling ``stats``/``timings``."""
        if self.occupancy2d is None and self.elevation is None:
            return

        t = time.perf_counter()
        if self.occupancy2d is not None:
            classes, heights = self.occupancy2d.classify(scan)
        else:
            gp = self.ground_params
            classes, heights = segment_ground(
                scan.points_world,
                self.grid2d.lower,
                self.grid2d.extent,
                gp["cell_size"],
                gp["max_ground_slope"],
                gp["obstacle_height"],
                gp["clearance_height"],
                scan.hit,
            )
        timings["ground"] = time.perf_counter() - t

        touched = []  # cells whose elevation changed (windowed input)
        touched_cells = []  # cells whose occupancy state or label changed
        if self.occupancy2d is not None:
            t = time.perf_counter()
            stats.occupancy2d = self.occupancy2d.insert_scan(
                scan, scan.origin_world, robot_z=pose[2], classes=classes, heights=heights
            )
            touched_cells.append(self.occupancy2d.state_changes(self._occ_prev, latest_only=True))
            timings["occupancy2d"] = time.perf_counter() - t

        # returns that measure something at their end point
        has_labels = scan.labels is not None
        elev_pts, sem_pts, sem_lab, counts = _select_returns(
            scan.points_world,
            scan.origin_world,
            scan.hit,
            classes,
            scan.labels if has_labels else self._no_labels,
            has_labels,
            self.min_range,
            self.max_range,
            self.surface_labels,
            self.exclude_overhead,
        )
        stats.ground = {
            "ground": int(counts[0]),
            "obstacle": int(counts[1]),
            "overhead": int(counts[2]),
        }

        if self.elevation is not None:
            t = time.perf_counter()
            stats.elevation_points = int(elev_pts.shape[0])
            touched.append(self.elevation.insert(elev_pts, scan.origin_world))
            timings["elevation"] = time.perf_counter() - t

        if self.semantics2d is not None and has_labels:
            t = time.perf_counter()
            touched_cells.append(self.semantics2d.insert(sem_pts, sem_lab))
            timings["semantics2d"] = time.perf_counter() - t

        if self._trav is not None:
            t = time.perf_counter()
            cells = np.concatenate(touched) if touched else np.zeros(0, np.int64)
            other = np.concatenate(touched_cells) if touched_cells else None
            if self.deferred_traversability:
                # noted for the next read; see flush()
                mark = self._pend_mark
                self._pend_count += _pend_add(np.asarray(cells, np.int64), np.uint8(1), mark)
                if other is not None:
                    self._pend_count += _pend_add(np.asarray(other, np.int64), np.uint8(2), mark)
                timings["traversability"] = time.perf_counter() - t
                return
            changed = self._compute_traversability(cells, other)
            stats.traversability_recomputed = self._trav.last_recomputed
            stats.costmap_changed = int(changed.size)
            timings["traversability"] = time.perf_counter() - t
            if self._costmap is not None:
                t = time.perf_counter()
                tr = self._trav
                self._costmap.update(changed, tr.cost, tr.lethal, tr.unknown)
                timings["costmap"] = time.perf_counter() - t

    # ------------------------------------------------------------------ read-out
    def costmap(self) -> np.ndarray:
        """``[nx, ny]`` uint8 Nav2 costmap on :attr:`grid2d` (read-only view)."""
        if self._costmap is None:
            raise RuntimeError("the costmap layer is disabled in this Mapper's configuration")
        self.flush()
        if self._costmap_dirty:
            changed = np.flatnonzero(self._costmap_stale)
            self._costmap_stale[changed] = False
            self._costmap_dirty = False
            tr = self._trav
            self._costmap.update(changed, tr.cost, tr.lethal, tr.unknown)
        return self._costmap.costmap

    @property
    def costmap_layer(self) -> Costmap2D | None:
        """The :class:`Costmap2D` object (None if disabled), current."""
        if self._costmap is not None:
            self.costmap()
        return self._costmap

    def reset(self) -> None:
        """Forget everything in every layer."""
        for layer in (
            self.occupancy2d,
            self.voxels,
            self.elevation,
            self._trav,
            self._costmap,
            self.semantics2d,
        ):
            if layer is not None:
                layer.reset()
        self._occ_prev[:] = -1
        self._pend_mark[:] = 0
        self._pend_count = 0
        self._costmap_stale[:] = False
        self._costmap_dirty = False

    def nbytes(self) -> dict[str, int]:
        """Bytes held by each layer."""
        out = {}
        for name, layer in (
            ("occupancy2d", self.occupancy2d),
            ("voxels", self.voxels),
            ("elevation", self.elevation),
            ("traversability", self._trav),
            ("semantics2d", self.semantics2d),
            ("costmap", self._costmap),
        ):
            if layer is not None:
                out[name] = int(layer.nbytes)
        if "traversability" in out:  # with its pending flags (deferred)
            out["traversability"] += self._pend_mark.nbytes + self._costmap_stale.nbytes
        return out
