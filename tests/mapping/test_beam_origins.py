"""Per-beam origins (a sweep taken while moving): every layer traces each beam from its
own origin, and one origin repeated per beam is the single-origin scan, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from offroad.mapping.config import MapperConfig
from offroad.mapping.grid import GridSpec
from offroad.mapping.mapper import Mapper
from offroad.mapping.visibility import beam_voxels

GRID = GridSpec((-12.0, -12.0), 0.2, (120, 120))
# off the cell lattice: a beam through a cell corner is walked on either side of it,
# depending on where the walk starts (the obstacle horizon), so exact ties are avoided
ORIGIN = np.array([0.013, -0.021, 0.7])
POSE = np.array([0.013, -0.021, 0.165, 0.0, 0.0, 0.0])

CONFIGS = {
    "default": {},
    "ceiling, exact voxels in octomap mode": {
        "occupancy": {"clearing": "ceiling"},
        "voxels": {"mode": "octomap", "discretize": False},
    },
    "exact 2D, surface voxels exact": {
        "occupancy": {"discretize": False},
        "voxels": {"discretize": False},
    },
}


def config(name: str) -> MapperConfig:
    data = {"voxels": {"shape": (48, 48, 16)}, "occupancy": {"max_range": 11.0}}
    for k, v in CONFIGS[name].items():
        data.setdefault(k, {}).update(v)
    return MapperConfig.model_validate(data)


def half_scan(lidar, east: bool, origin):
    """Beams of one half-turn (towards +x or -x) from ``origin`` over flat ground with
    boxes on that side (rocks and bushes), some beyond the max range."""
    rng = np.random.default_rng(3 if east else 4)
    d = lidar.beam_directions(16, 720, -15, 15)
    d = d[(d[:, 0] > 0.05) if east else (d[:, 0] < -0.05)]
    sign = 1.0 if east else -1.0
    boxes = []
    for _ in range(10):
        c = rng.uniform([3.0, -8.0], [9.0, 8.0]) * [sign, 1.0]
        s = rng.uniform(0.3, 0.8)
        label = lidar.ROCK if rng.random() < 0.5 else lidar.BUSH
        boxes.append(
            ((c[0] - s, c[1] - s, 0.0), (c[0] + s, c[1] + s, rng.uniform(0.3, 1.5)), label)
        )
    pts, lab, hit = lidar.cast(
        origin, d, planes=[((0, 0, 1), 0.0, lidar.TERRAIN)], boxes=boxes, max_range=11.0
    )
    return pts, lab, hit


def layer_arrays(mapper: Mapper) -> dict[str, np.ndarray]:
    out = {}
    for name in ("occupancy2d", "elevation", "semantics2d", "dropoff", "voxels"):
        for key, a in mapper.layer(name).outputs().items():
            # the observed flags hold the id of the scan that last saw a cell: whether seen
            out[f"{name}.{key}"] = np.array(a) > 0 if key == "observed" else np.array(a)
    return out


def outside_the_start(key: str, shape, mapper: Mapper) -> np.ndarray:
    """Cells (2D) or voxels (3D) whose centre lies more than 1.5 m from x = 0: only one
    half's beams reach them."""
    if key.startswith("voxels"):
        spec = mapper.voxels.spec
        x = spec.lower[0] + (np.arange(spec.shape[0]) + 0.5) * spec.resolution
        keep = np.abs(x) > 1.5
        return keep.reshape((-1,) + (1,) * (len(shape) - 1))
    x = GRID.lower[0] + (np.arange(GRID.shape[0]) + 0.5) * GRID.resolution
    return (np.abs(x) > 1.5).reshape((-1,) + (1,) * (len(shape) - 1))


@pytest.mark.parametrize("name", list(CONFIGS))
def test_one_origin_per_beam_is_two_scans_from_their_own_origins(lidar, name):
    """Beams east from (0, -0.3) and west from (0, +0.3), in one scan with per-beam
    origins, map every cell away from the start exactly as two scans from those two
    origins do (their beams reach disjoint cells there): each beam is traced from its
    own origin in every layer. From the scan's one origin instead, the maps differ."""
    o_east, o_west = ORIGIN + [0.0, -0.3, 0.0], ORIGIN + [0.0, 0.3, 0.0]
    pe, le, he = half_scan(lidar, True, o_east)
    pw, lw, hw = half_scan(lidar, False, o_west)
    pts, lab, hit = np.vstack([pe, pw]), np.concatenate([le, lw]), np.concatenate([he, hw])
    origins = np.vstack([np.tile(o_east, (len(pe), 1)), np.tile(o_west, (len(pw), 1))])

    split = Mapper.from_config(config(name), GRID)
    split.update(pe, o_east, labels=le, hit=he, robot_pose=POSE)
    split.update(pw, o_west, labels=lw, hit=hw, robot_pose=POSE)
    per_beam = Mapper.from_config(config(name), GRID)
    stats = per_beam.update(
        pts, ORIGIN, labels=lab, hit=hit, robot_pose=POSE, beam_origins_world=origins
    )
    one = Mapper.from_config(config(name), GRID)
    one.update(pts, ORIGIN, labels=lab, hit=hit, robot_pose=POSE)

    assert stats.occupancy2d.free_updates > 0 and stats.voxels.free_updates > 0
    a, b, c = layer_arrays(split), layer_arrays(per_beam), layer_arrays(one)
    differs = []
    for key in a:
        keep = np.broadcast_to(outside_the_start(key, a[key].shape, split), a[key].shape)
        np.testing.assert_array_equal(a[key][keep], b[key][keep], err_msg=key)
        if not np.array_equal(b[key][keep], c[key][keep], equal_nan=True):
            differs.append(key)
    # every layer that traces beams or weighs returns by range sees the difference
    for key in ("occupancy2d.logodds", "voxels.logodds", "elevation.variance", "dropoff.ceiling"):
        assert key in differs


@pytest.mark.parametrize("name", list(CONFIGS))
def test_one_point_given_as_every_beams_origin_is_a_scan_from_that_point(lidar, name):
    """Every beam starting at one point, given per beam (the kernels' per-beam path, the
    scan's own origin 0.25 m away), maps exactly as a scan from that point; the scan's
    origin repeated per beam is the scan without per-beam origins."""
    d = lidar.beam_directions(16, 720, -15, 15)
    pts, lab, hit = lidar.cast(
        ORIGIN,
        d,
        planes=[((0, 0, 1), 0.0, lidar.TERRAIN)],
        boxes=[
            ((3.03, -1.07, 0.0), (4.01, 0.97, 1.0), lidar.ROCK),
            ((-5.05, 2.02, 0.0), (-4.03, 3.51, 0.8), lidar.BUSH),
        ],
        max_range=11.0,
    )
    maps = []
    for origin_world, origins in (
        (ORIGIN, None),
        (ORIGIN + [0.25, 0.0, 0.0], np.tile(ORIGIN, (len(pts), 1))),
        (ORIGIN, np.tile(ORIGIN, (len(pts), 1))),
    ):
        m = Mapper.from_config(config(name), GRID)
        for _ in range(3):
            m.update(
                pts, origin_world, labels=lab, hit=hit, robot_pose=POSE, beam_origins_world=origins
            )
        maps.append(layer_arrays(m))
    for key in maps[0]:
        np.testing.assert_array_equal(maps[0][key], maps[1][key], err_msg=key)
        np.testing.assert_array_equal(maps[0][key], maps[2][key], err_msg=key)


def test_bad_beam_origins_are_one_line_errors():
    m = Mapper.from_config(config("default"), GRID)
    pts = np.array([[3.0, 0.0, 0.0], [0.0, 3.0, 0.0]])
    for bad, match in (
        (np.zeros((3, 3)), r"beam_origins_world must have shape \[2, 3\]"),
        (np.array([[0.0, 0.0, np.nan], [0.0, 0.0, 0.7]]), "beam_origins_world must be finite"),
        (np.array([["a", "b", "c"]] * 2), "beam_origins_world must be a real numeric array"),
    ):
        with pytest.raises(ValueError, match=match):
            m.update(pts, ORIGIN, beam_origins_world=bad)


def test_a_nonfinite_point_drops_its_beam_origin_too():
    """Rows dropped for a NaN coordinate take their origin with them: the rest stay
    paired with their own."""
    rng = np.random.default_rng(0)
    pts = rng.uniform(-8, 8, (400, 3))
    pts[:, 2] = 0.0
    origins = ORIGIN + rng.normal(0.0, 0.1, (400, 3))
    bad = pts.copy()
    bad[::7] = np.nan
    a = Mapper.from_config(config("default"), GRID)
    a.update(bad, ORIGIN, beam_origins_world=origins, robot_pose=POSE)
    b = Mapper.from_config(config("default"), GRID)
    keep = np.isfinite(bad).all(axis=1)
    b.update(pts[keep], ORIGIN, beam_origins_world=origins[keep], robot_pose=POSE)
    for key, v in layer_arrays(a).items():
        np.testing.assert_array_equal(v, layer_arrays(b)[key], err_msg=key)


def test_beam_voxels_from_per_beam_origins_is_the_union_of_each_origin():
    rng = np.random.default_rng(1)
    ends = rng.uniform([-20, 0, -3], [20, 40, 5], (300, 3))
    origins = np.where(np.arange(300)[:, None] < 150, [0.1, 0.2, 0.6], [-0.3, 0.05, 0.7])
    lower, shape = (-25.0, 0.0, -3.0), (100, 100, 16)
    got = beam_voxels(origins, ends, lower, 0.5, shape)
    want = beam_voxels(origins[0], ends[:150], lower, 0.5, shape) | beam_voxels(
        origins[-1], ends[150:], lower, 0.5, shape
    )
    np.testing.assert_array_equal(got, want)
    assert not np.array_equal(got, beam_voxels(origins[0], ends, lower, 0.5, shape))
    with pytest.raises(ValueError, match=r"origin must have shape \[3\] or \[300, 3\]"):
        beam_voxels(origins[:5], ends, lower, 0.5, shape)


def test_the_layers_own_insert_takes_one_origin_or_one_per_point():
    """``ElevationMap.insert`` and ``DropoffLayer.update`` take ``[3]`` or ``[N, 3]``
    origins; an ``[N, 3]`` of one repeated point fuses as that point, and other shapes
    or NaN are one-line errors naming the argument."""
    m = Mapper.from_config(config("default"), GRID)
    pts = np.array([[3.0, 0.5, 0.1], [-2.0, 4.0, 0.2]])
    elevation = m.layer("elevation")
    elevation.insert(pts, ORIGIN)
    once = np.array(elevation.variance)
    elevation.reset()
    elevation.insert(pts, np.tile(ORIGIN, (2, 1)))
    np.testing.assert_array_equal(once, elevation.variance)
    dropoff = m.layer("dropoff")
    mean, count = np.array(elevation.mean), np.array(elevation.count)
    for insert, name in (
        (lambda o: elevation.insert(pts, o), "origin_world"),
        (lambda o: dropoff.update(pts, np.ones(2, bool), o, mean, count), "dropoff origin_world"),
    ):
        with pytest.raises(ValueError, match=rf"^{name} must have shape \[3\] or \[2, 3\]"):
            insert(np.zeros((3, 3)))
        with pytest.raises(ValueError, match=rf"^{name} must be finite$"):
            insert(np.array([0.0, np.nan, 0.7]))
