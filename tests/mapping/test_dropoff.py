"""Drop-off layer on analytic terrains: what the beams that passed over unmapped cells
prove about them, through the Mapper and into traversability."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError
from scipy import ndimage

from offroad.mapping.config import MapperConfig
from offroad.mapping.dropoff import DropoffConfig, DropoffLayer
from offroad.mapping.grid import GridSpec
from offroad.mapping.mapper import Mapper

GRID = GridSpec((-10.0, -10.0), 0.2, (100, 100))
SMALL = {"voxels": {"shape": (40, 40, 16)}, "occupancy": {"max_range": 20.0}}
SENSOR_HEIGHT = 0.6  # over the ground under the sensor, metres (as on the robot)
CELL_X = np.arange(GRID.shape[0]) * GRID.resolution + GRID.origin[0]  # lower cell edges


def pit(x, y):
    """Flat ground with a 0.5 m pit, x in (4, 6), |y| < 1.5."""
    return np.where((x > 4.0) & (x < 6.0) & (np.abs(y) < 1.5), -0.5, 0.0)


def plateau(x, y):
    """A plateau ending in a 1 m vertical edge at x = 5."""
    return np.where(x < 5.0, 0.0, -1.0)


def ramp_side(x, y):
    """A 0.4 m high causeway |y| < 1 (the top of a ramp), its side edges vertical."""
    return np.where(np.abs(y) < 1.0, 0.4, 0.0)


def ditch(x, y):
    """A 0.6 m deep, 1.2 m wide ditch x in (5, 6.2) whose far bank is 0.3 m higher."""
    return np.where(x < 5.0, 0.0, np.where(x < 6.2, -0.6, 0.3))


def downhill(x, y, deg=6.0):
    """Level to x = 4, then a downhill of ``deg`` degrees past a sharp crest."""
    return np.where(x < 4.0, 0.0, -(x - 4.0) * math.tan(math.radians(deg)))


def drive(lidar, height, xs, y0=0.0, cfg=None):
    """Scan ``height`` from the sensor at ``(x, y0)`` for each ``x`` in turn."""
    mapper = Mapper.from_config(cfg or MapperConfig.model_validate(SMALL), GRID)
    d = lidar.beam_directions(16, 720, -15, 15)  # a VLP-16's rings
    for x0 in xs:
        origin = np.array([x0, y0, float(height(np.array(x0), np.array(y0))) + SENSOR_HEIGHT])
        pts, hit = lidar.cast_heightfield(origin, d, height)
        mapper.update(pts, origin, labels=np.ones(len(pts), np.int64), hit=hit)
    return mapper


def cell_ground_min(height, n=5):
    """Lowest true ground height per cell (sampled ``n x n``), ``[nx, ny]``."""
    f = np.linspace(0.0, GRID.resolution, n)
    xs = CELL_X[:, None] + f[None, :]
    ys = (np.arange(GRID.shape[1]) * GRID.resolution + GRID.origin[1])[:, None] + f[None, :]
    z = height(xs[:, None, :, None], ys[None, :, None, :])
    z = np.broadcast_to(z, (GRID.shape[0], GRID.shape[1], n, n))
    return z.reshape(GRID.shape[0], GRID.shape[1], -1).min(axis=-1)


def row(a, x0, x1, y=0.0):
    """Cells of ``a`` on the line y from x0 to x1 (cell centres inside)."""
    i = np.flatnonzero((x0 < CELL_X + 0.1) & (x1 > CELL_X + 0.1))
    j = int((y - GRID.origin[1]) // GRID.resolution)
    return np.asarray(a)[i, j]


def check_bounds(mapper, height):
    """The evidence is sound: a ceiling never lies below the ground it bounds."""
    layer = mapper.layers["dropoff"]
    ceiling = layer.ceiling
    has = ~np.isnan(ceiling)
    assert has.any()
    assert np.all(ceiling[has] >= cell_ground_min(height)[has] - 1e-4)
    # evidence only on cells without elevation data
    count = mapper.layers["elevation"].count
    assert not np.any(layer.shadow & (count > 0))
    assert np.all(layer.lethal == (layer.hazard >= 1.0))


def test_a_pit_is_a_suspected_drop_and_clear_ground_round_it_is_not(lidar):
    m = drive(lidar, pit, [0.0, 1.0, 2.0])
    check_bounds(m, pit)
    layer = m.layers["dropoff"]
    tr = m.layers["traversability"]
    ground = cell_ground_min(pit)
    # the near part of the pit, in the shadow of its edge: suspected, costly, not unknown
    assert np.all(row(layer.shadow, 4.1, 5.8))
    assert np.all(row(tr.cost, 4.1, 5.8) >= 0.6)
    assert not np.any(row(tr.unknown, 4.1, 5.8))
    # depth proven: at least what the lowest ring shows, never more than the pit's 0.5 m
    depth = row(layer.depth, 4.1, 5.8)
    assert np.all((depth > 0.4) & (depth <= 0.5 + 1e-4))
    # evidence starts at the last seen cell before the pit: nothing farther off it (the
    # unseen cells between that cell and the pit rim share the pit's evidence)
    near_pit = ndimage.binary_dilation(ground < -0.05, iterations=2)
    assert not np.any(layer.shadow & ~near_pit)
    # open unexplored ground behind the pit keeps the planner's unknown cost
    behind = row(tr.unknown, 6.5, 9.0)
    assert behind.any() and not np.any(row(layer.shadow, 6.5, 9.0))


@pytest.mark.parametrize("x0", [2.5, 3.0])
def test_a_plateau_edge_is_lethal_from_the_edge_on(lidar, x0):
    m = drive(lidar, plateau, [0.0, 1.5, x0])
    check_bounds(m, plateau)
    layer = m.layers["dropoff"]
    tr = m.layers["traversability"]
    # the steepest ring that clears the edge from x0 reaches the 1 m lower ground at
    # x_return: depth 1 m there, past the descent assumed from the level edge by
    # `expected`, so
    # every cell between the edge and that return is a proven drop (from the edge on)
    rings = np.tan(np.radians(-np.linspace(-15, 15, 16)))
    tan_ring = max(t for t in rings if t > 0 and x0 + SENSOR_HEIGHT / t > 5.0)
    x_return = x0 + (SENSOR_HEIGHT + 1.0) / tan_ring
    descent = math.radians(DropoffConfig().descent_slope_deg)
    expected = 1.0 - (x_return - 5.0) * math.tan(descent)
    assert expected > 0.15  # past the critical drop: lethal
    lethal = row(layer.lethal, 5.05, x_return - 0.2)
    assert lethal.size > 10 and np.all(lethal)
    assert np.all(row(tr.lethal, 5.05, x_return - 0.2))
    assert not np.any(row(layer.shadow, 0.0, 4.9))
    excess = row(layer.excess, 5.05, x_return - 0.2)
    np.testing.assert_allclose(excess, expected, atol=0.06)


def test_a_ramps_side_edge_is_a_suspected_drop_its_top_is_not(lidar):
    m = drive(lidar, ramp_side, [-2.0, 0.0, 2.0])
    check_bounds(m, ramp_side)
    layer = m.layers["dropoff"]
    tr = m.layers["traversability"]
    j_top = np.abs(np.arange(GRID.shape[1]) * 0.2 + GRID.origin[1] + 0.1) < 0.9
    i_mid = np.abs(CELL_X + 0.1) < 3.0
    side = (np.arange(GRID.shape[1]) * 0.2 + GRID.origin[1] + 0.1 > 1.05) & (
        np.arange(GRID.shape[1]) * 0.2 + GRID.origin[1] + 0.1 < 1.6
    )
    # just off the side edge, at the robot's flank: hidden lower ground, suspected
    assert layer.shadow[np.ix_(i_mid, side)].mean() > 0.9
    assert np.all(tr.cost[np.ix_(i_mid, side)][layer.shadow[np.ix_(i_mid, side)]] >= 0.6)
    # the top is seen and hazard-free
    assert not np.any(layer.shadow[np.ix_(i_mid, j_top)])
    assert not np.any(tr.lethal[np.ix_(i_mid, j_top)])


def test_a_ditch_whose_far_side_is_hidden(lidar):
    m = drive(lidar, ditch, [0.0, 1.0, 2.0, 2.8])
    check_bounds(m, ditch)
    layer = m.layers["dropoff"]
    tr = m.layers["traversability"]
    # the ditch floor lies in the shadow of its near bank: suspected all across
    assert np.all(row(layer.shadow, 5.1, 6.0))
    assert np.all(row(tr.cost, 5.1, 6.0) >= 0.6)
    # its far bank, seen, is no drop: the layer says nothing there
    assert not np.any(row(layer.shadow, 6.5, 8.0))
    assert np.all(row(layer.depth, 5.1, 6.0) <= 0.6 + 1e-4)


@pytest.mark.parametrize("deg", [6.0, 8.0])
def test_a_gentle_downhill_stays_drivable(lidar, deg):
    def hill(x, y):
        return downhill(x, y, deg)

    m = drive(lidar, hill, [0.0, 1.0, 2.0, 3.0])
    check_bounds(m, hill)
    layer = m.layers["dropoff"]
    tr = m.layers["traversability"]
    slope = np.abs(CELL_X + 0.1 - 6.0) < 2.0
    # never a proven drop: the shadow past the crest is at most suspected, and drivable
    assert not np.any(layer.lethal)
    assert not np.any(tr.lethal[np.abs(CELL_X + 0.1) < 9.0][:, 45:55])
    assert np.all(tr.cost[slope][:, 45:55] < 1.0)
    if deg < DropoffConfig().descent_slope_deg:
        # gentler than the descent assumed past a level edge: hardly any excess at all
        assert np.nanmax(layer.hazard) < 0.25
        assert np.all(tr.cost[slope][:, 45:55] < 0.8)
    # the part of the slope the rings reach is seen and cheap
    seen = m.layers["elevation"].count[slope][:, 45:55] > 0
    assert seen.sum() > 10 and np.all(tr.cost[slope][:, 45:55][seen] < 0.5)


def test_the_layer_forgets_a_suspected_drop_once_it_is_seen(lidar):
    m = drive(lidar, ditch, [0.0, 1.0, 2.0])
    layer = m.layers["dropoff"]
    assert row(layer.shadow, 5.1, 6.0).any()
    # seen from above (a sensor 2 m over the ditch, looking down), the ditch floor has
    # data: no drop evidence is left on any cell that now has data
    d = lidar.beam_directions(16, 720, -89, -30)
    for x0 in (5.3, 5.9):
        origin = np.array([x0, 0.0, 2.0])
        pts, hit = lidar.cast_heightfield(origin, d, ditch)
        m.update(pts, origin, labels=np.ones(len(pts), np.int64), hit=hit)
    seen = m.layers["elevation"].count > 0
    assert seen[GRID.world_to_index(np.array([5.9, 0.0]))[0][0], 50]
    assert not np.any(layer.shadow & seen)
    assert np.all(np.isnan(layer.depth[seen]))


def test_a_scan_with_no_beam_over_a_cell_leaves_its_ceiling_unknown():
    layer = DropoffLayer(GRID)
    count = np.zeros(GRID.shape, np.uint32)
    mean = np.zeros(GRID.shape)
    origin = np.array([0.0, 0.1, 0.6])
    pts = np.array([[3.1, 0.1, 0.0], [0.1, 3.1, 1.0]])  # one return, one upward beam
    changed = layer.update(pts, np.array([True, True]), origin, mean, count)
    assert changed.size == 0  # no known edge: no evidence
    # the cells the downward beam crossed, from the sensor's to the one before its end,
    # are bounded by the beam's height where it leaves them: 0.6 (1 - x / 3.1)
    i0, j = GRID.world_to_index(origin[:2])[0]
    crossed = np.isfinite(layer.ceiling)
    assert np.flatnonzero(crossed.any(axis=0)).tolist() == [j]
    i = np.flatnonzero(crossed[:, j])
    assert i.tolist() == list(range(i0, i0 + 15))
    x_far = CELL_X[i] + GRID.resolution
    np.testing.assert_allclose(layer.ceiling[i, j], 0.6 * (1.0 - x_far / 3.1), atol=1e-6)
    layer.reset()
    assert np.all(np.isnan(layer.ceiling)) and not layer.shadow.any()


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("drop_critical", 0.0),
        ("drop_critical", float("nan")),
        ("min_drop", -0.1),
        ("descent_slope_deg", 85.0),
        ("lookback", float("inf")),
        ("shadow_cost", 1.5),
    ],
)
def test_bad_dropoff_config_names_the_key_and_the_value(key, value):
    with pytest.raises(ValidationError) as err:
        MapperConfig.model_validate({"dropoff": {key: value}})
    assert key in str(err.value) and repr(value).strip("'") in str(err.value).replace("inf", "inf")


def test_min_drop_above_the_critical_drop_is_an_error():
    with pytest.raises(ValidationError, match=r"min_drop \(0\.3\).*drop_critical \(0\.15\)"):
        DropoffConfig(min_drop=0.3)
    with pytest.raises(ValueError, match="dropoff shadow_cost out of range: 2.0"):
        DropoffLayer(GRID, shadow_cost=2.0)
    with pytest.raises(ValueError, match="elevation_count must have shape"):
        DropoffLayer(GRID).update(
            np.zeros((1, 3)), np.ones(1, bool), np.zeros(3), np.zeros(GRID.shape), np.zeros(3)
        )


def test_disabled_the_layer_is_absent_and_traversability_as_before(lidar):
    off = MapperConfig.model_validate({**SMALL, "dropoff": {"enabled": False}})
    m_off = drive(lidar, pit, [0.0, 1.0, 2.0], cfg=off)
    assert "dropoff" not in m_off.layers
    tr = m_off.layers["traversability"]
    assert np.all(row(tr.unknown, 4.1, 5.8))  # the pit's shadow: cheap unknown ground
