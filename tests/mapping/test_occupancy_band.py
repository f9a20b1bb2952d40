"""2D free space: beams clear only where they run within the free band around the ground."""

from __future__ import annotations

import math

import numpy as np
import pytest

from offroad.mapping.grid import GridSpec
from offroad.mapping.ground import GROUND, OBSTACLE, segment_ground
from offroad.mapping.occupancy import OccupancyGrid2D

GRID = GridSpec((-20.0, -20.0), 0.2, (200, 200))
BASE = 0.165  # robot base above the ground
ORIGIN = np.array([0.05, 0.05, BASE + 0.45])  # sensor 0.615 m above flat ground z = 0
GROUND_PLANE = ((0, 0, 1), 0.0, 1)


def grid2d(**kw) -> OccupancyGrid2D:
    kw.setdefault("max_range", 20.0)
    return OccupancyGrid2D(GRID, **kw)


def scan(lidar, boxes=(), n_el=16, n_az=720, el=(-15.0, 15.0)):
    d = lidar.beam_directions(n_el, n_az, *el)
    return lidar.cast(ORIGIN, d, planes=[GROUND_PLANE], boxes=boxes, max_range=20.0)


def cells_of(lower_xy, upper_xy, margin=0.0):
    """Mask of the cells lying inside a box (shrunk by ``margin``)."""
    x = GRID.lower[0] + (np.arange(GRID.shape[0]) + 0.5) * GRID.resolution
    y = GRID.lower[1] + (np.arange(GRID.shape[1]) + 0.5) * GRID.resolution
    mx = (x > lower_xy[0] + margin) & (x < upper_xy[0] - margin)
    my = (y > lower_xy[1] + margin) & (y < upper_xy[1] - margin)
    return mx[:, None] & my[None, :]


def segment_cells(start_xy, end_xy, include_end):
    """Cells a 2D segment crosses (dense sampling), optionally without its end cell."""
    t = np.linspace(0.0, 1.0, 20001)
    p = np.asarray(start_xy) + t[:, None] * (np.asarray(end_xy) - np.asarray(start_xy))
    idx, ok = GRID.world_to_index(p)
    cells = {tuple(i) for i in idx[ok]}
    end, _ = GRID.world_to_index(np.asarray(end_xy))
    if not include_end:
        cells.discard(tuple(end))
    return cells


def test_beams_over_a_hedge_do_not_clear_it(lidar):
    # a 3 m thick, 0.8 m tall solid hedge: beams pass over it (and over its top), and
    # upward no-returns run at sensor height and above all the way to max range
    lo, hi = (4.0, -6.0, 0.0), (7.0, 6.0, 0.8)
    pts, lab, hit = scan(lidar, [(lo, hi, lidar.BUSH)])
    over = (~hit) | (lab == lidar.TERRAIN) & (pts[:, 0] > hi[0])
    assert over.sum() > 1000  # plenty of beams run over the hedge
    hedge = cells_of(lo[:2], hi[:2], margin=0.2)
    band = grid2d()
    band.insert_scan(pts, ORIGIN, hit=hit, robot_z=BASE)
    state = band.state()
    assert not (state[hedge] == 0).any()
    face = cells_of((lo[0], -5.0), (lo[0] + 0.2, 5.0))
    assert (state[face] == 1).all()
    # the classic projection below the clearance ceiling clears the hedge from above
    ceiling = grid2d(clearing="ceiling")
    ceiling.insert_scan(pts, ORIGIN, hit=hit, robot_z=BASE)
    assert (ceiling.state()[hedge] == 0).mean() > 0.5


def test_level_and_upward_no_returns_clear_nothing(lidar):
    d = lidar.beam_directions(8, 360, 0.0, 15.0)
    pts = ORIGIN + 20.0 * d
    g = grid2d()
    st = g.insert_scan(pts, ORIGIN, hit=np.zeros(len(pts), bool), robot_z=BASE)
    assert st.no_returns == len(pts) and st.free_updates == 0
    assert not g.known().any()


@pytest.mark.parametrize("free_height", [0.1, 0.2, 0.3])
def test_ground_return_clears_exactly_its_low_part(free_height):
    h = ORIGIN[2]  # sensor height above the ground
    el = math.radians(-5.0)
    az = math.radians(23.0)
    r = h / math.sin(-el)
    end = ORIGIN + r * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -h / r])
    end[2] = 0.0
    g = grid2d(free_height=free_height)
    st = g.insert_scan(end[None], ORIGIN, robot_z=BASE)
    t0 = (h - free_height) / h  # where the beam comes down into the band
    start = ORIGIN[:2] + t0 * (end[:2] - ORIGIN[:2])
    expected = segment_cells(start, end[:2], include_end=True)
    free = {tuple(c) for c in np.argwhere(g.state() == 0)}
    assert free == expected
    assert st.free_updates == len(expected) and st.occupied_updates == 0


def test_descending_no_return_clears_only_around_the_ground(lidar):
    # a dropped-out beam that would have hit the ground at 3.49 m clears only where it
    # runs within the band around the ground level of the sensor
    el = math.radians(-10.0)
    d = np.array([[math.cos(el), 0.0, math.sin(el)]])
    pts = ORIGIN + 20.0 * d
    g = grid2d()
    g.insert_scan(pts, ORIGIN, hit=np.array([False]), robot_z=BASE)
    h = ORIGIN[2]
    f = g.free_height
    x = GRID.lower[0] + (np.argwhere(g.state() == 0)[:, 0] + 0.5) * GRID.resolution
    assert x.size > 0
    lo = ORIGIN[0] + (h - f) / math.tan(-el)
    hi = ORIGIN[0] + (h + f) / math.tan(-el)
    assert x.min() > lo - GRID.resolution and x.max() < hi + GRID.resolution


def test_beam_passing_under_an_overhang_clears_nothing_beyond_it(lidar):
    # a slab from 0.3 m to 1.0 m above the ground: low beams pass under it and reach the
    # ground under and behind it; the slab's face holds obstacle returns of the scan
    lo, hi = (3.0, -1.5, 0.3), (4.0, 1.5, 1.0)
    pts, lab, hit = scan(lidar, [(lo, hi, lidar.BUSH)], n_el=32, el=(-15.0, 15.0))
    under = hit & (lab == lidar.TERRAIN) & (pts[:, 0] > lo[0]) & (np.abs(pts[:, 1]) < 1.2)
    assert under.sum() > 20
    g = grid2d()
    g.insert_scan(pts, ORIGIN, hit=hit, robot_z=BASE)
    state = g.state()
    below = cells_of(lo[:2], hi[:2], margin=0.25)
    assert (state[cells_of((lo[0], -1.2), (lo[0] + 0.2, 1.2))] == 1).all()
    assert not (state[below] == 0).any()
    behind = cells_of((hi[0], -1.0), (hi[0] + 1.0, 1.0))
    assert not (state[behind] == 0).any()


def test_band_follows_a_planar_slope(lidar):
    # on a 10 deg slope the ground returns clear the same part of their beams as on
    # flat ground: the reference ground is linear between the sensor's and the return's
    slope = math.radians(10.0)
    normal = np.array([-math.sin(slope), 0.0, math.cos(slope)])
    ground_z0 = 0.0
    origin = ORIGIN.copy()
    d = lidar.beam_directions(16, 360, -15.0, 15.0)
    pts, lab, hit = lidar.cast(origin, d, planes=[(normal, ground_z0, 1)], max_range=20.0)
    g = grid2d()
    g.insert_scan(pts, origin, hit=hit, robot_z=BASE)
    ret = hit & (lab == 1)
    idx, ok = GRID.world_to_index(pts[ret][:, :2])
    assert (g.state()[tuple(idx[ok].T)] == 0).all()
    # uphill and downhill beams clear their last part: free cells on both sides
    free_x = GRID.lower[0] + (np.argwhere(g.state() == 0)[:, 0] + 0.5) * GRID.resolution
    assert (free_x > 3.0).sum() > 100 and (free_x < -3.0).sum() > 100
    assert not (g.state() == 1).any()


def test_clearing_arguments_checked():
    with pytest.raises(ValueError, match="clearing"):
        grid2d(clearing="sideways")
    with pytest.raises(ValueError, match="free_height"):
        grid2d(free_height=2.0)
    with pytest.raises(ValueError, match="base_height"):
        grid2d(base_height=float("nan"))


# ---------------------------------------------------------------------- segmentation
def _ground_and_box_points(box_lo, box_hi, spacing=0.1, extent=10.0, slope=0.0):
    xs = np.arange(-extent, extent, spacing) + spacing / 2
    x, y = np.meshgrid(xs, xs, indexing="ij")
    z = np.tan(slope) * x
    inside = (x >= box_lo[0]) & (x <= box_hi[0]) & (y >= box_lo[1]) & (y <= box_hi[1])
    z = np.where(inside, box_hi[2], z)
    return np.stack([x.ravel(), y.ravel(), z.ravel()], 1), inside.ravel()


@pytest.mark.parametrize(
    "lo, hi",
    [
        ((-2.0, -2.0), (2.0, 2.0, 1.5)),  # a 1.5 m rock, 4 m wide, seen from above
        ((-1.5, -6.0), (1.5, 6.0, 1.2)),  # a 3 m thick, 1.2 m tall hedge
    ],
)
def test_wide_tall_objects_are_not_absorbed_into_ground(lo, hi):
    pts, top = _ground_and_box_points(lo, hi)
    cls, height = segment_ground(
        pts, np.array([-10.0, -10.0]), np.array([20.0, 20.0]), 1.0, math.radians(20), 0.2, 1.5
    )
    # every top return, the middle included, is an obstacle (none overhead: the raw
    # lowest candidate around it is the top itself or the ground next to the object)
    assert (cls[top] == OBSTACLE).all()
    middle = top & (np.abs(pts[:, 0]) < 0.5) & (np.abs(pts[:, 1]) < 0.5)
    assert middle.sum() > 50 and (height[middle] > 0.2).all()
    assert (cls[~top & (np.abs(pts[:, 0]) > 4.0)] == GROUND).all()


@pytest.mark.parametrize("slope_deg", [0.0, 10.0, 18.0])
def test_slopes_below_the_limit_stay_ground(slope_deg):
    pts, _ = _ground_and_box_points((99, 99), (99, 99, 0.0), slope=math.radians(slope_deg))
    cls, height = segment_ground(
        pts, np.array([-10.0, -10.0]), np.array([20.0, 20.0]), 1.0, math.radians(20), 0.2, 1.5
    )
    assert (cls == GROUND).all() and height.max() < 0.2


@pytest.mark.parametrize("grow", [0.0, 0.5])
def test_obstacle_horizon_is_never_beyond_a_cell_a_beam_crosses(grow):
    """The per-direction nearest obstacle distance that lets beams skip their walk to the
    band: every point of a listed cell, seen from the sensor, lies at least that far in
    its direction bin (cells all around, across the -x branch cut, at 0.5-60 cells).
    With the cells grown by ``grow``, that holds seen from any point within ``grow`` of
    the sensor (the beam origins of a sweep taken while moving)."""
    from offroad.mapping.horizon import direction_bin, obstacle_horizon

    rng = np.random.default_rng(5)
    ny = 1000
    gx, gy = 500.37, 499.81
    ang = rng.uniform(-math.pi, math.pi, 400)
    ang[:40] = math.pi - rng.uniform(0, 0.05, 40) * rng.choice([-1, 1], 40)  # the cut
    dist = rng.uniform(0.5 + 2 * grow, 60.0, 400)
    ix = np.floor(gx + dist * np.cos(ang)).astype(np.int64)
    iy = np.floor(gy + dist * np.sin(ang)).astype(np.int64)
    cells = np.unique(ix * ny + iy)
    near = obstacle_horizon(cells, ny, gx, gy, grow)
    for c in cells:
        px = c // ny + rng.random(200)
        py = c % ny + rng.random(200)
        px[:4] = c // ny + np.array([0.0, 1.0, 0.0, 1.0])  # the corners too
        py[:4] = c % ny + np.array([0.0, 0.0, 1.0, 1.0])
        # seen from the sensor, or from points up to ``grow`` away (on the circle too)
        a = rng.uniform(-math.pi, math.pi, 200)
        s = grow * np.sqrt(rng.random(200))
        s[:8] = grow
        ox, oy = gx + s * np.cos(a), gy + s * np.sin(a)
        for x, y in zip(px - ox, py - oy, strict=True):
            assert near[direction_bin(x, y)] <= math.hypot(x, y) + 1e-12
    assert 0.0 < near.min() < near.max()
    one = obstacle_horizon(cells[-1:], ny, gx, gy, grow)  # one cell covers a few bins only
    assert 2 <= np.isfinite(one).sum() < 60
    inside = obstacle_horizon(np.array([int(gx) * ny + int(gy)]), ny, gx, gy, grow)
    assert (inside == 0.0).all()
