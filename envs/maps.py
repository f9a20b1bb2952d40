"""Map sources for the env: online maps from LiDAR scans, or privileged ground truth.

Both expose the same layers on one world-aligned 2D grid covering the whole terrain
(:class:`envs.observations.MapLayers`) plus a Nav2 costmap for planners.
"""

from __future__ import annotations

import numpy as np

from mapping.config import MapperConfig
from mapping.grid import GridSpec
from mapping.mapper import Mapper
from sim.semantics import SemanticClass

LIDAR_OCCUPIED = (SemanticClass.ROCK, SemanticClass.TREE_TRUNK, SemanticClass.BUSH)
"""Classes a LiDAR sees as occupied at the robot's height (canopies are above it)."""


def world_grid(world, resolution: float) -> GridSpec:
    """2D grid covering the world's terrain at ``resolution`` metres."""
    xmin, ymin, xmax, ymax = world.terrain.bounds
    return GridSpec.from_extent((xmin, ymin), (xmax, ymax), resolution)


class GroundTruthMaps:
    """Fully known maps computed once per episode from the world's geometry.

    Args:
        world: ``sim.world.World``.
        resolution: Map cell size, metres.
        config: Mapper configuration (its traversability and costmap sections are used).
    """

    privileged = True

    def __init__(self, world, resolution: float = 0.2, config: MapperConfig | None = None):
        self.grid = world_grid(world, resolution)
        gt = world.ground_truth
        labels = gt.semantic_bev(self.grid)
        self._elevation = gt.elevation(self.grid)
        occupied = np.isin(labels, LIDAR_OCCUPIED)
        self._occupancy = occupied.astype(np.float32)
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

    def costmap(self) -> np.ndarray:
        return self._costmap


class OnlineMaps:
    """Maps built online by :class:`mapping.Mapper` from every LiDAR scan.

    Args:
        world: ``sim.world.World`` (only its terrain bounds are read).
        resolution: Map cell size, metres.
        config: Mapper configuration.
    """

    privileged = False

    def __init__(self, world, resolution: float = 0.2, config: MapperConfig | None = None):
        self.grid = world_grid(world, resolution)
        self.mapper = Mapper.from_config(config or MapperConfig(), grid2d=self.grid)
        self.last_stats = None

    def update(self, world, scan) -> None:
        """Fuse one scan (world frame) taken at the current robot pose."""
        points, hit = scan.beam_endpoints_world()
        state = world.robot_state()
        self.last_stats = self.mapper.update(
            points, scan.origin_world, labels=scan.labels.ravel(), hit=hit, robot_pose=state.pose
        )

    def occupancy(self) -> np.ndarray:
        return self.mapper.occupancy2d.probability()

    def traversability(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = self.mapper.traversability
        return t.cost, t.lethal, t.unknown

    def elevation(self) -> tuple[np.ndarray, np.ndarray]:
        return self.mapper.elevation.mean, self.mapper.elevation.valid

    def known(self) -> np.ndarray:
        return self.mapper.occupancy2d.known() | self.mapper.elevation.valid

    def costmap(self) -> np.ndarray:
        return self.mapper.costmap()
