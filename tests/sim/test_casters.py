"""The ray-caster interface: every backend is a Caster, and the LiDAR runs on any Caster.

:class:`FlatGround` below is the smallest complete backend: a new sensor backend is a
class like it in :mod:`offroad.sim.casters`, handed to :class:`~offroad.sim.lidar.Lidar`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from offroad.sim.casters import Caster, EmbreeCaster, MujocoCaster
from offroad.sim.config import LidarConfig
from offroad.sim.lidar import Lidar, make_pattern
from offroad.sim.presets import flat_world
from offroad.sim.semantics import SemanticClass
from offroad.sim.world import World
from offroad.sim.world_caster import WorldCaster


class FlatGround:
    """The plane ``z = height`` (world frame, metres), seen from above, labelled TERRAIN."""

    def __init__(self, height: float, surface_label_fn=None) -> None:
        self.height = float(height)
        self.surface_label_fn = surface_label_fn

    def cast_parts(self, origins, dirs, tmax):
        origins = np.asarray(origins, dtype=np.float64)
        dirs = np.asarray(dirs, dtype=np.float64)
        down = dirs[:, 2] < 0.0
        t = np.full(len(dirs), np.inf)
        t[down] = (self.height - origins[down, 2]) / dirs[down, 2]
        t[(t < 0.0) | (t > tmax)] = np.inf
        labels = np.where(np.isfinite(t), SemanticClass.TERRAIN, SemanticClass.NONE)
        back = np.zeros(len(t), dtype=bool)
        part = np.full(len(t), -1, dtype=np.int64)
        return t, labels.astype(np.uint8), back, part


def test_every_backend_is_a_caster():
    world = World(flat_world(placed=[("rock", (6.0, 0.0), 1.5)]))
    default = world.make_caster("embree")
    assert isinstance(default, WorldCaster) and isinstance(default, Caster)
    assert isinstance(default.scene, EmbreeCaster) and isinstance(default.scene, Caster)
    assert isinstance(default.objects, EmbreeCaster) and isinstance(default.objects, Caster)
    mj = world.make_caster("mujoco")
    assert isinstance(mj, MujocoCaster) and isinstance(mj, Caster)
    assert isinstance(world.lidar.caster, Caster)
    assert isinstance(FlatGround(0.0), Caster)
    assert not isinstance(object(), Caster)


def test_lidar_on_a_custom_caster_sees_the_ground_where_it_is():
    pattern = make_pattern("vlp16", columns=90)
    height = 1.2  # sensor above the plane, metres
    lidar = Lidar(pattern, FlatGround(-0.5), range_noise=0.0, min_range=0.3)
    yaw = math.radians(30.0)
    quat = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])  # wxyz, about +z
    scan = lidar.scan(np.array([2.0, -1.0, height - 0.5]), quat)
    el = pattern.elevations
    down = el < 0.0
    expected = height / np.sin(-el[down])
    assert scan.hit[down].all() and not scan.hit[~down].any()
    np.testing.assert_allclose(scan.ranges[down], np.repeat(expected[:, None], 90, 1), rtol=1e-5)
    assert np.all(scan.labels[down] == SemanticClass.TERRAIN)
    assert np.all(scan.labels[~down] == SemanticClass.NONE)
    np.testing.assert_allclose(scan.points_world[:, 2], -0.5, atol=1e-4)
    # column 0 looks along the yaw: its returns lie on that bearing from the sensor
    first = scan.points_world[: int(down.sum()) * 90 : 90]  # channel-major: column 0 rows
    bearing = np.arctan2(first[:, 1] + 1.0, first[:, 0] - 2.0)
    np.testing.assert_allclose(bearing, yaw, atol=1e-5)


def test_lidar_relabels_terrain_through_the_casters_surface_function():
    def mud_east_of_zero(x, y):
        return np.where(np.asarray(x) > 0.0, SemanticClass.MUD, SemanticClass.TERRAIN).astype(
            np.uint8
        )

    pattern = make_pattern("vlp16", columns=180)
    lidar = Lidar(pattern, FlatGround(0.0, mud_east_of_zero), range_noise=0.0)
    scan = lidar.scan(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0]))
    east = scan.points_world[:, 0] > 1e-6
    west = scan.points_world[:, 0] < -1e-6
    assert east.sum() > 100 and west.sum() > 100
    assert np.all(scan.point_labels[east] == SemanticClass.MUD)
    assert np.all(scan.point_labels[west] == SemanticClass.TERRAIN)
    assert np.array_equal(scan.labels[scan.hit], scan.point_labels)


def test_custom_caster_matches_the_world_on_flat_ground():
    """The same pattern and pose give the same ranges on the world's own caster."""
    cfg = LidarConfig(
        preset="vlp16",
        channels=6,
        columns=90,
        elevation_min_deg=-30.0,
        elevation_max_deg=-5.0,  # every beam meets the ground within the 40 m world
        range_noise=0.0,
        bush_porosity=0.0,
    )
    world = World(flat_world(lidar=cfg))
    origin = np.array([0.0, 0.0, 1.0])
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    ground = world.terrain.height_at(0.0, 0.0)
    ours = Lidar(world.lidar.pattern, FlatGround(ground), range_noise=0.0).scan(origin, quat)
    ref = Lidar(world.lidar.pattern, world.make_caster("embree"), range_noise=0.0).scan(
        origin, quat
    )
    assert np.array_equal(ours.hit, ref.hit)
    np.testing.assert_allclose(ours.ranges[ours.hit], ref.ranges[ref.hit], rtol=1e-5)
    assert np.array_equal(ours.labels, ref.labels)
    assert ours.hit.all()
    assert ours.ranges[0, 0] == pytest.approx((1.0 - ground) / math.sin(math.radians(30.0)))


def test_compiled_face_normals_are_numpys_bit_for_bit():
    """The caster's face planes come from a compiled loop; they are numpy's cross
    product and norm to the last bit, so every hit distance solved against them is."""
    from offroad.sim.casters import _planes

    rng = np.random.default_rng(3)
    vertices = rng.normal(0.0, 20.0, (600, 3))
    faces = rng.integers(0, 600, (2000, 3))
    faces[:20, 1] = faces[:20, 0]  # zero-area faces
    normals, offsets = _planes(vertices, faces)
    a = vertices[faces[:, 0]]
    want = np.cross(vertices[faces[:, 1]] - a, vertices[faces[:, 2]] - a)
    want /= np.maximum(np.linalg.norm(want, axis=1, keepdims=True), 1e-300)
    np.testing.assert_array_equal(normals, want)
    np.testing.assert_array_equal(offsets, np.einsum("ij,ij->i", want, a))
    assert np.all(normals[:20] == 0.0)
