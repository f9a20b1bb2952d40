"""The env's map sources: what a sim scan gives the mapper."""

from __future__ import annotations

import numpy as np

from offroad.envs.maps import OnlineMaps, sweep_input
from offroad.sim.config import LidarConfig
from offroad.sim.presets import flat_world
from offroad.sim.world import World

NOISELESS = {"range_noise": 0.0, "dropout": 0.0, "bush_porosity": 0.0}


def _moving_world(motion: bool) -> World:
    placed = [("rock", (5.0, 2.0), 1.0), ("rock", (-4.0, -3.0), 1.0)]
    lidar = LidarConfig(columns=360, max_range=12.0, motion_distortion=motion, **NOISELESS)
    world = World(flat_world(placed=placed, lidar=lidar))
    for _ in range(10):
        world.step(1.0, 1.5)
    return world


def test_a_moving_sweep_reaches_the_mapper_with_each_beams_origin():
    """With motion distortion on, the mapper input traces every beam from where the
    sensor was when it fired: the origins are the column positions, the returns the true
    hits, and the no-returns lie at max range along the beam as it was fired."""
    world = _moving_world(True)
    scan = world.scan()
    state = world.robot_state()
    mi = sweep_input(world, scan, state)
    want_origins = scan.beam_origins_world()
    np.testing.assert_allclose(mi.beam_origins_world, want_origins, atol=1e-9)
    hit = scan.hit.ravel()
    assert mi.hit.sum() == hit.sum() and (~hit).any()
    np.testing.assert_allclose(mi.points_world[hit], scan.points_world, atol=2e-4)
    ends, _ = scan.beam_endpoints_world()
    np.testing.assert_allclose(mi.points_world[~hit], ends[~hit], atol=2e-4)
    # the maps take it: a no-return's beam clears from its own origin
    maps = OnlineMaps(world, resolution=0.2)
    maps.update(world, scan, state)
    assert maps.last_stats.occupancy2d.free_updates > 0


def test_a_sweep_from_one_pose_has_one_origin():
    world = _moving_world(False)
    mi = sweep_input(world, world.scan(), world.robot_state())
    assert mi.beam_origins_world is None
