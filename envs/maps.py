"""Map sources for the env: online maps from LiDAR scans, or privileged ground truth.

Both expose the same layers on one world-aligned 2D grid covering the whole terrain
(:class:`offroad.envs.observations.MapLayers`) plus a Nav2 costmap for planners.
"""

from __future__ import annotations

import functools

import numpy as np

from offroad.envs.observations import CropLayers
from offroad.mapping.config import MapperConfig
from offroad.mapping.costmap import grade_cost, inflate
from offroad.mapping.grid import GridSpec
from offroad.mapping.mapper import Mapper
from offroad.mapping.sweep import (
    MapperInput,
    beam_directions,
    points_from_ranges,
    sweep_to_mapper_input,
)
from offroad.sim.semantics import SemanticClass

LIDAR_OCCUPIED = (SemanticClass.ROCK, SemanticClass.TREE_TRUNK, SemanticClass.BUSH)
"""Classes a LiDAR sees as occupied at the robot's height (canopies are above it)."""


def sweep_input(world, scan, state) -> MapperInput:
    """A sim scan as mapper input, through :func:`offroad.mapping.sweep.sweep_to_mapper_input`
    like a replayed log: the organised sensor-frame cloud (NaN rows for no-returns), the
    base pose ``state`` and the LiDAR mount; no-returns at the sensor's max range.

    A sweep cast while moving (``lidar.motion_distortion``) goes in deskewed, as a
    deskewing driver gives it: its returns in the sensor frame at the sweep's end
    (``scan.points_undistorted``), so they land where they were hit, and with each beam's
    origin, the sensor's position when the beam was fired, so that every layer traces
    the beam from there (:meth:`offroad.sim.lidar.LidarScan.beams_in_reference_frame`).
    """
    origins = None
    if scan.moving:
        directions, origins = scan.beams_in_reference_frame()
        points = np.full((directions.shape[0], 3), np.nan, np.float32)
        points[scan.hit.ravel()] = scan.points_undistorted
    else:
        directions = pattern_directions(world.lidar.pattern)
        points = points_from_ranges(scan.ranges, scan.hit, directions)
    return sweep_to_mapper_input(
        points,
        (state.position, state.quat),
        world.lidar_mount(),
        labels=scan.labels.reshape(-1),
        no_return_directions=directions,
        max_range=scan.max_range,
        beam_origins_sensor=origins,
    )


def pattern_directions(pattern) -> np.ndarray:
    """Read-only ``[C*H, 3]`` float32 sensor-frame beam directions of a LiDAR pattern,
    computed once per pattern (the env's mapper input and the recorded clouds)."""
    return _directions(
        np.asarray(pattern.elevations, np.float64).tobytes(),
        np.asarray(pattern.azimuths, np.float64).tobytes(),
    )


@functools.lru_cache(maxsize=8)
def _directions(elevations: bytes, azimuths: bytes) -> np.ndarray:
    """Read-only float32 beam directions of a pattern (by its angle arrays' bytes)."""
    d = beam_directions(np.frombuffer(elevations), np.frombuffer(azimuths))
    d.flags.writeable = False
    return d


def world_grid(world, resolution: float) -> GridSpec:
    """2D grid covering the world's terrain at ``resolution`` metres."""
    xmin, ymin, xmax, ymax = world.terrain.bounds
    return GridSpec.from_extent((xmin, ymin), (xmax, ymax), resolution)


COSTMAP_SOURCES = ("traversability", "occupancy")


class _Costmaps:
    """Nav2 costmaps from either source, the occupancy one cached per map update."""

    def _init_costmaps(self, config: MapperConfig | None) -> None:
        cm = (config or MapperConfig()).costmap
        self._inflation = dict(
            inscribed_radius=cm.inscribed_radius,
            inflation_radius=cm.inflation_radius,
            cost_scaling_factor=cm.cost_scaling_factor,
        )
        self._occ_costmap = None

    def _invalidate(self) -> None:
        self._occ_costmap = None

    def drop_hazard(self) -> np.ndarray | None:
        """``[nx, ny]`` drop-off cost in [0, 1] of the map's drop-off layer (0: none, > 0:
        suspected, 1: proven), or None where the maps have none (ground truth knows every
        cell; a mapper without the ``dropoff`` layer)."""
        return None

    def costmap(self, source: str = "traversability") -> np.ndarray:
        """``[nx, ny]`` uint8 Nav2 costs.

        ``"traversability"``: graded traversability cost, lethal cells inflated.
        ``"occupancy"``: occupancy only (occupied cells lethal and inflated, free cells 0,
        never-observed cells unknown): the classical costmap that treats every LiDAR-
        occupied cell (bushes too) as an obstacle and sees no slopes.
        """
        if source == "traversability":
            return self._traversability_costmap()
        if source != "occupancy":
            raise ValueError(f"costmap source {source!r} is not one of {list(COSTMAP_SOURCES)}")
        if self._occ_costmap is None:
            occupied, known = self._occupied_known()
            base = grade_cost(np.zeros(self.grid.shape), occupied, ~known)
            self._occ_costmap = inflate(base, self.grid.resolution, **self._inflation)
        return self._occ_costmap


class GroundTruthMaps(_Costmaps):
    """Fully known maps computed once per episode from the world's geometry.

    Args:
        world: ``offroad.sim.world.World``.
        resolution: Map cell size, metres.
        config: Mapper configuration (its traversability and costmap sections are used).
    """

    privileged = True
    #: The layers never change: the observation encodes them once.
    static = True

    def __init__(self, world, resolution: float = 0.2, config: MapperConfig | None = None):
        self.grid = world_grid(world, resolution)
        gt = world.ground_truth
        labels, self._elevation = gt.surface_rasters(self.grid)
        occupied = np.isin(labels, LIDAR_OCCUPIED)
        self._occupancy = occupied.astype(np.float32)
        # Log-odds at the clamps of the default sensor model: occupied 0.97, free 0.12.
        self._logodds = np.where(occupied, 3.476, -1.995).astype(np.float32)
        self._known = np.ones(self.grid.shape, dtype=bool)
        # The same traversability and costmap layers as the online mapper, fed with the
        # true elevation (terrain + rocks + trunks) and the true top-most labels.
        layers = Mapper.from_config(config or MapperConfig(), grid2d=self.grid)
        trav, costmap = layers.traversability, layers.costmap_layer
        if trav is None or costmap is None:
            raise ValueError("ground_truth maps need mapper traversability and costmap enabled")
        trav.update_all(
            self._elevation,
            np.ones(self.grid.shape, np.int32),
            occupied.astype(np.int8),
            labels.astype(np.int16),
        )
        costmap.update(np.arange(self.grid.size), trav.cost, trav.lethal, trav.unknown)
        self._cost = np.array(trav.cost, dtype=np.float32)
        self._lethal = np.array(trav.lethal, dtype=bool)
        self._unknown = np.array(trav.unknown, dtype=bool)
        self._costmap = np.array(costmap.costmap)
        self.labels = labels
        self._crop_layers = CropLayers(
            logodds=self._logodds,
            occupancy_known=self._known,
            elevation_known=self._known,
            cost=self._cost,
            lethal=self._lethal,
            cost_unknown=self._unknown,
            elevation=self._elevation,
            elevation_valid=self._known,
        )
        self._init_costmaps(config)

    def update(self, world) -> None:
        """Nothing to do: ground truth does not change within an episode."""

    def occupancy(self) -> np.ndarray:
        return self._occupancy

    def traversability(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._cost, self._lethal, self._unknown

    def elevation(self) -> tuple[np.ndarray, np.ndarray]:
        return self._elevation, self._known

    def known(self) -> np.ndarray:
        return self._known

    def _traversability_costmap(self) -> np.ndarray:
        return self._costmap

    def observation_layers(self, pose2d=None, half_size=None) -> CropLayers:
        return self._crop_layers

    def _occupied_known(self):
        return self._occupancy > 0.5, self._known


class OnlineMaps(_Costmaps):
    """Maps built online by :class:`mapping.Mapper` from every LiDAR scan.

    Args:
        world: ``offroad.sim.world.World`` (only its terrain bounds are read).
        resolution: Map cell size, metres.
        config: Mapper configuration.
    """

    privileged = False
    static = False

    def __init__(self, world, resolution: float = 0.2, config: MapperConfig | None = None):
        self._setup(world_grid(world, resolution), config)

    @classmethod
    def on_grid(cls, grid: GridSpec, config: MapperConfig | None = None) -> OnlineMaps:
        """Online maps on the 2D grid ``grid`` (no world needed)."""
        maps = cls.__new__(cls)
        maps._setup(grid, config)
        return maps

    def _setup(self, grid: GridSpec, config: MapperConfig | None) -> None:
        self.grid = grid
        self.mapper = Mapper.from_config(config or MapperConfig(), grid2d=self.grid)
        self.last_stats = None
        self._init_costmaps(config)

    def update(self, world, scan, state=None) -> None:
        """Fuse one scan taken at the current robot pose (``state``: the world's current
        :meth:`robot_state`, if the caller has it).

        The scan goes the way a recorded one does (:func:`sweep_input`): sensor-frame
        points, placed by the ``base_link`` pose and the LiDAR mount.
        """
        state = world.robot_state() if state is None else state
        self.fuse(sweep_input(world, scan, state))

    def fuse(self, mapper_input: MapperInput):
        """Fuse one sweep's mapper input (:func:`sweep_input`, or a replayed log's);
        returns and keeps (``last_stats``) the mapper's statistics."""
        self.last_stats = mapper_input.update(self.mapper)
        self._invalidate()
        return self.last_stats

    def occupancy(self) -> np.ndarray:
        return self.mapper.occupancy2d.probability()

    def traversability(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = self.mapper.traversability
        return t.cost, t.lethal, t.unknown

    def elevation(self) -> tuple[np.ndarray, np.ndarray]:
        return self.mapper.elevation.mean, self.mapper.elevation.valid

    def known(self) -> np.ndarray:
        return self.mapper.occupancy2d.known() | self.mapper.elevation.valid

    def _traversability_costmap(self) -> np.ndarray:
        return self.mapper.costmap()

    def drop_hazard(self) -> np.ndarray | None:
        layer = self.mapper.layers.get("dropoff")
        return None if layer is None else layer.cost

    def observation_layers(self, pose2d=None, half_size=None) -> CropLayers:
        m = self.mapper
        if pose2d is None:
            t = m.traversability
        else:  # only the cells under the crop have to be current
            t = m.traversability_near(pose2d[:2], float(pose2d[2]), half_size)
        occ = m.occupancy2d
        elev = m.elevation
        count = elev.count  # > 0: has data (no full-grid masks per step)
        return CropLayers(
            logodds=occ.logodds,
            occupancy_known=occ.observed_flags,
            elevation_known=count,
            cost=t.cost,
            lethal=t.lethal,
            cost_unknown=t.unknown,
            elevation=elev.mean,
            elevation_valid=count,
        )

    def _occupied_known(self):
        occ = self.mapper.occupancy2d
        return occ.state() == 1, occ.known()
