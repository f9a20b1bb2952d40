"""The online mapping pipeline: one scan in, every layer updated.

Per scan (:meth:`Mapper.update`):

1. validate the scan, drop NaN/inf rows and rows whose label is in the drop table;
2. concurrent layers (the 3D voxels: scroll the robot-centric window to the robot, insert
   the scan): with ``threads=2`` on a second thread while steps 3-4 run (their results
   are in before :meth:`Mapper.update` returns), else first;
3. if a layer needs it, ground segmentation (height of each return above the local
   ground), and before the first layer that reads it, the split of the returns
   (supporting surface for the elevation, labelled and not overhead for the semantics);
4. every other layer, each after the layers it reads (see :mod:`offroad.mapping.layer`).
   The built-in ones, in that order: elevation (fuse the supporting-surface returns),
   2D occupancy (obstacle returns occupied, ground returns free, beams free only where
   they run through the free band near the ground, see :mod:`offroad.mapping.occupancy`),
   2D semantics (majority label per cell), traversability (recompute the cells whose
   inputs changed: around elevation changes, the cell itself for occupancy and label
   changes), costmap (regrade and re-inflate the changed cells).

With deferred traversability (``traversability.deferred``) the traversability layer only
flags the cells and the costmap is not updated per scan; they are computed when read
(the whole map, or the cells a window or an oriented square reaches), from the inputs
current then: the values eager updates give (bit-identical when the elevation's
``change_epsilon`` is 0; with it, eager cells may lag up to that much height behind,
deferred ones are computed from the latest).

All 2D layers share one world-fixed :class:`GridSpec` given by the user.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numba import njit

from offroad.mapping.beams import beam_length
from offroad.mapping.config import MapperConfig
from offroad.mapping.grid import GridSpec
from offroad.mapping.ground import OVERHEAD, segment_ground
from offroad.mapping.labels import as_lut
from offroad.mapping.layer import (
    LayerNode,
    MapLayer,
    ScanContext,
    ScanReturns,
    build_layers,
    is_registered,
    order_layers,
)
from offroad.mapping.origins import beam_origin, keep_origin, kept_origins, origin_buffer
from offroad.mapping.scan import UpdateStats, validate_scan
from offroad.mapping.serial import drop_lock, serialized


@njit(cache=True, nogil=True)
def _select_returns(
    points,
    origins,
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
    not overhead; semantics takes the labelled returns that are not overhead. ``origins``
    are the beam origins (:mod:`offroad.mapping.origins`).

    Returns:
        ``(elevation points [E, 3], their origins, semantic points [S, 3], semantic
        labels [S], class counts [3])``; the origins are ``[E, 3]`` with one per beam,
        else the scan's tuple.
    """
    n = points.shape[0]
    elev = np.empty((n, 3))
    elev_o = origin_buffer(origins, n)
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
        r = beam_length(points, i, beam_origin(origins, i))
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
        keep_origin(elev_o, ne, origins, i)
        ne += 1
    return elev[:ne], kept_origins(elev_o, ne, origins), sem[:ns], sem_lab[:ns], counts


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
    """Holds the mapping layers and updates them from one scan.

    Build it with :meth:`from_config`. Each layer is an attribute by its name
    (``mapper.occupancy2d``, ``mapper.voxels``, ``mapper.elevation``,
    ``mapper.semantics2d``, ``mapper.traversability``; None for a registered layer that
    is switched off) and an entry of :attr:`layers`; deferred layers read as attributes
    (or through :meth:`layer`) are computed first.

    Safe to share between threads: updates and reads take turns under a per-instance
    lock (:mod:`offroad.mapping.serial`).

    Args:
        grid2d: World-fixed 2D grid shared by every 2D layer.
        layers: Layer name -> layer (:class:`offroad.mapping.layer.MapLayer`; None
            entries are left out), updated in the order their declared inputs give.
        num_labels: Size of the label tables.
        drop_labels: label -> drop the return (e.g. self-hits).
        surface_labels: label -> return is fused into the elevation map.
        exclude_overhead: Keep returns above the clearance out of the elevation map.
        ground_params: Ground segmentation parameters (``cell_size``, metres;
            ``max_ground_slope``, radians; ``obstacle_height``, ``clearance_height``,
            metres), for every layer that reads the ground classes.
        max_range, min_range: Range limits of the returns split for the layers, metres.
        threads: 1, or 2 to update the concurrent layers (the voxels) on a second thread,
            beside the other layers (same results either way).

    Raises:
        ValueError: for a bad grid or thread count, or layers that cannot be ordered
            (see :func:`offroad.mapping.layer.order_layers`).
    """

    def __init__(
        self,
        grid2d: GridSpec,
        layers: Mapping[str, MapLayer | None],
        *,
        num_labels: int,
        drop_labels: np.ndarray,
        surface_labels: np.ndarray,
        exclude_overhead: bool,
        ground_params: dict,
        max_range: float,
        min_range: float,
        threads: int = 1,
    ):
        if threads not in (1, 2):
            raise ValueError(f"threads must be 1 or 2, got {threads!r}")
        if grid2d.ndim != 2:
            raise ValueError(f"grid2d must be 2D, got shape {grid2d.shape}")
        nodes = order_layers({k: v for k, v in layers.items() if v is not None})
        self.grid2d = grid2d
        self._nodes = {n.name: n for n in nodes}
        self._layers = {n.name: n.layer for n in nodes}
        self._concurrent = tuple(n for n in nodes if n.concurrent)
        self._per_scan = tuple(n for n in nodes if n.per_scan and not n.concurrent)
        self._needs_ground = any(n.needs_ground for n in self._per_scan)
        # the deferred layers that scans feed (flush()), and per layer the deferred
        # layers to compute before it is read (those it reads, directly or not, and itself)
        self._scan_fed = tuple(n for n in nodes if n.deferred and n.per_scan)
        self._read_chain = {n.name: self._upstream_deferred(n.name) for n in nodes}
        self.num_labels = int(num_labels)
        self.drop_labels = as_lut(drop_labels, "drop_labels", bool, self.num_labels)
        self.drop_labels.flags.writeable = False
        self._drops_any = bool(self.drop_labels.any())
        self.surface_labels = as_lut(surface_labels, "surface_labels", bool, self.num_labels)
        self.exclude_overhead = bool(exclude_overhead)
        self.ground_params = dict(ground_params)
        self.max_range = float(max_range)
        self.min_range = float(min_range)
        self._no_labels = np.zeros(0, np.int64)
        self.threads = int(threads)
        self._pool: ThreadPoolExecutor | None = None

    def _upstream_deferred(self, name: str) -> tuple[LayerNode, ...]:
        seen = set()
        stack = [name]
        while stack:
            n = stack.pop()
            if n not in seen:
                seen.add(n)
                stack.extend(self._nodes[n].reads)
        return tuple(n for n in self._nodes.values() if n.name in seen and n.deferred)

    # ------------------------------------------------------------------ layers
    @property
    def layers(self) -> Mapping[str, MapLayer]:
        """Layer name -> layer, in update order (read-only; deferred layers as they are,
        possibly behind: read those through :meth:`layer`)."""
        return MappingProxyType(self._layers)

    @serialized
    def layer(self, name: str) -> MapLayer:
        """The layer ``name``, current (the deferred layers it reads, and itself, are
        computed first).

        Raises:
            KeyError: if this Mapper has no such layer.
        """
        if name not in self._layers:
            raise KeyError(f"this Mapper has no layer {name!r} (layers: {list(self._layers)})")
        self._bring_current(name)
        return self._layers[name]

    def __getattr__(self, name: str):
        # only called for names that are not attributes: the layers, by name
        if name.startswith("_"):
            raise AttributeError(name)
        layers = self.__dict__.get("_layers")
        if layers is not None and name in layers:
            return self.layer(name)
        if layers is not None and is_registered(name):
            return None  # a registered layer that this Mapper does not have
        raise AttributeError(f"{type(self).__name__!r} object has no attribute or layer {name!r}")

    def is_deferred(self, name: str) -> bool:
        """Whether layer ``name`` is computed when read (False if absent)."""
        node = self._nodes.get(name)
        return node is not None and node.deferred

    def pending(self, name: str) -> int:
        """Cells of layer ``name`` waiting to be computed (0 unless it is deferred)."""
        node = self._nodes.get(name)
        return int(getattr(node.layer, "pending", 0)) if node is not None and node.deferred else 0

    @property
    def deferred_traversability(self) -> bool:
        """Whether the traversability layer (and so the costmap) is computed when read."""
        return self.is_deferred("traversability")

    @serialized
    def traversability_window(self, i0: int, i1: int, j0: int, j1: int):
        """The traversability layer, current on cells ``[i0, i1) x [j0, j1)`` of
        :attr:`grid2d` (with deferred traversability, cells outside may lag behind)."""
        tr = self._require("traversability")
        self._bring_current("traversability", (i0, i1, j0, j1))
        return tr

    @serialized
    def traversability_near(self, center_xy, yaw: float, half_size: float):
        """The traversability layer, current on the cells under a square of half-size
        ``half_size`` (metres) centred at world ``center_xy`` and turned by ``yaw``
        (radians); with deferred traversability, cells farther away may lag behind."""
        tr = self._require("traversability")
        if not self.is_deferred("traversability"):
            return tr
        window, box = tr.near_window(center_xy, yaw, half_size)
        self._bring_current("traversability", window, box)
        return tr

    def _require(self, name: str) -> MapLayer:
        if name not in self._layers:
            raise RuntimeError(f"the {name} layer is disabled in this Mapper")
        return self._layers[name]

    @serialized
    def flush(self, window: tuple[int, int, int, int] | None = None, box=None) -> None:
        """Compute the pending changes of the deferred layers that scans feed (the
        traversability): all, or those that reach the cell window ``(i0, i1, j0, j1)``,
        narrowed by an oriented ``box`` as in :meth:`traversability_near`. The layers that
        read them (the costmap) take the changes as pending, computed when read. A no-op
        without deferred layers."""
        for node in self._scan_fed:
            self._flush(node, window, box)

    def _bring_current(self, name: str, window=None, box=None) -> None:
        for node in self._read_chain[name]:
            # windows narrow the layers that scans feed; the others are computed whole
            if node.per_scan:
                self._flush(node, window, box)
            else:
                self._flush(node, None, None)

    def _flush(self, node: LayerNode, window, box) -> None:
        """Compute ``node``'s pending cells and pass the changed ones to its readers."""
        ctx = ScanContext(None, None, None, self._layers)
        ctx._reader = node
        changed = node.layer.flush(ctx, window, box)
        if changed is None or not node.readers:
            return
        ctx._changed[node.name] = changed
        for name in node.readers:  # deferred too: they flag the cells
            ctx._reader = self._nodes[name]
            self._layers[name].integrate(ctx)

    def __getstate__(self) -> dict:
        state = dict(drop_lock(self.__dict__))
        state["_pool"] = None  # threads are not copied or pickled; made again on use
        return state

    @serialized
    def close(self) -> None:
        """Stop the worker thread (if any); the mapper stays usable."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    # ------------------------------------------------------------------ factory
    @classmethod
    def from_config(
        cls,
        cfg: MapperConfig,
        grid2d: GridSpec,
        layers: Mapping[str, MapLayer | None] | None = None,
    ) -> Mapper:
        """Build every registered layer that ``cfg`` enables (or take ``layers``; ``cfg``
        then sets the scan handling only: labels, ground segmentation, range limits)."""
        occ = cfg.occupancy
        el = cfg.elevation
        ground = {
            "cell_size": occ.ground_cell_size,
            "max_ground_slope": math.radians(occ.max_ground_slope_deg),
            "obstacle_height": occ.obstacle_height,
            "clearance_height": occ.clearance_height,
        }
        return cls(
            grid2d,
            build_layers(cfg, grid2d) if layers is None else layers,
            num_labels=cfg.num_labels,
            drop_labels=cfg.drop_labels,
            surface_labels=el.surface_labels,
            exclude_overhead=el.exclude_overhead,
            ground_params=ground,
            max_range=occ.max_range,
            min_range=occ.min_range,
            threads=cfg.threads,
        )

    # ------------------------------------------------------------------ update
    @serialized
    def update(
        self,
        points_world: np.ndarray,
        origin_world: np.ndarray,
        labels: np.ndarray | None = None,
        hit: np.ndarray | None = None,
        robot_pose: np.ndarray | None = None,
        beam_origins_world: np.ndarray | None = None,
    ) -> MapperStats:
        """Update every layer from one scan.

        Args:
            points_world: ``[N, 3]`` endpoints, metres, world frame.
            origin_world: ``[3]`` sensor origin, metres, world frame (at the time the
                sweep ends, for a sweep taken while moving).
            labels: ``[N]`` integer label ids in ``[0, num_labels)`` or None.
            hit: ``[N]`` bool; False rows are no-returns (clear only) or None (all hits).
            robot_pose: ``(x, y, z, roll, pitch, yaw)`` of the robot base, world frame,
                metres/radians; centres the voxel window and gives the ground under the
                sensor (``z - occupancy.base_height``) for the 2D free band. Default:
                ``(*origin_world, 0, 0, 0)``.
            beam_origins_world: ``[N, 3]`` where each beam starts, metres, world frame:
                the sensor's position at the beam's time, for a sweep taken while moving
                (every layer then traces each beam from its own origin), or None: every
                beam starts at ``origin_world``.

        Returns:
            Per-layer statistics and timings.

        Raises:
            ValueError: naming the argument for a wrong shape, dtype or value.
        """
        timings: dict[str, float] = {}
        t = time.perf_counter()
        scan = validate_scan(
            points_world, origin_world, labels, hit, self.num_labels, beam_origins_world
        )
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

        ctx = ScanContext(scan, pose, stats, self._layers)
        if not self._concurrent:
            self._update_layers(ctx, timings)
        elif self.threads == 1 or not self._per_scan:
            timings.update(self._integrate_concurrent(ctx))
            self._update_layers(ctx, timings)
        else:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(1, thread_name_prefix="mapper-voxels")
            job = self._pool.submit(
                self._integrate_concurrent, ScanContext(scan, pose, stats, self._layers)
            )
            try:
                self._update_layers(ctx, timings)
            finally:
                timings.update(job.result())
        stats.timings_s = timings
        return stats

    def _integrate_concurrent(self, ctx: ScanContext) -> dict[str, float]:
        """Step 2 of :meth:`update`; returns the timings."""
        timings = {}
        for node in self._concurrent:
            t = time.perf_counter()
            ctx._reader = node
            node.layer.integrate(ctx)
            timings[node.name] = time.perf_counter() - t
        return timings

    def _update_layers(self, ctx: ScanContext, timings: dict[str, float]) -> None:
        """Steps 3-4 of :meth:`update`, filling ``ctx.stats``/``timings``."""
        if not self._per_scan:
            return
        scan = ctx.scan
        has_labels = scan.labels is not None
        if self._needs_ground:
            t = time.perf_counter()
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
            ctx.classes, ctx.heights = classes, heights
        changed = ctx._changed
        for node in self._per_scan:
            if node.needs_labels and not has_labels:
                continue
            if node.needs_returns and ctx.returns is None:
                # made before the first layer that reads them, after those that do not
                # (the occupancy): the order in which the big arrays were always made
                # (another order, on glibc, trims the heap and faults in its pages again
                # every scan)
                self._split_returns(ctx, timings)
            t = time.perf_counter()
            ctx._reader = node
            changed[node.name] = node.layer.integrate(ctx)
            timings[node.name] = time.perf_counter() - t
        if self._needs_ground and ctx.returns is None:
            self._split_returns(ctx, timings)  # the ground counts

    def _split_returns(self, ctx: ScanContext, timings: dict[str, float]) -> None:
        """Fill ``ctx.returns`` (the returns that measure something at their end point,
        split for the layers) and the ground counts of ``ctx.stats``; its time counts as
        ``ground``."""
        t = time.perf_counter()
        scan = ctx.scan
        has_labels = scan.labels is not None
        elev_pts, elev_origins, sem_pts, sem_lab, counts = _select_returns(
            scan.points_world,
            scan.kernel_origins,
            scan.hit,
            ctx.classes,
            scan.labels if has_labels else self._no_labels,
            has_labels,
            self.min_range,
            self.max_range,
            self.surface_labels,
            self.exclude_overhead,
        )
        ctx.returns = ScanReturns(elev_pts, sem_pts, sem_lab, elev_origins)
        ctx.stats.ground = {
            "ground": int(counts[0]),
            "obstacle": int(counts[1]),
            "overhead": int(counts[2]),
        }
        timings["ground"] += time.perf_counter() - t

    # ------------------------------------------------------------------ read-out
    @serialized
    def costmap(self) -> np.ndarray:
        """``[nx, ny]`` uint8 Nav2 costmap on :attr:`grid2d` (read-only view)."""
        if "costmap" not in self._layers:
            raise RuntimeError("the costmap layer is disabled in this Mapper's configuration")
        return self.layer("costmap").costmap

    @property
    def costmap_layer(self):
        """The :class:`offroad.mapping.costmap.Costmap2D` object (None if disabled),
        current."""
        return self.layer("costmap") if "costmap" in self._layers else None

    @serialized
    def reset(self) -> None:
        """Forget everything in every layer."""
        for layer in self._layers.values():
            layer.reset()

    def nbytes(self) -> dict[str, int]:
        """Bytes held by each layer."""
        return {name: int(layer.nbytes) for name, layer in self._layers.items()}
