import numpy as np
import pytest

from offroad.mapping.grid import GridSpec
from offroad.sim.ground_truth import orad_index
from offroad.sim.presets import flat_world
from offroad.sim.semantics import SemanticClass
from offroad.sim.world import World


@pytest.fixture(scope="module")
def rock_world():
    return World(flat_world(placed=[("rock", (6.0, 3.0), 1.6), ("bush", (-4.0, -4.0), 1.2)]))


def test_semantic_bev_and_elevation_rasters(rock_world):
    grid = GridSpec((-10.0, -10.0), 0.25, (80, 80))
    labels = rock_world.ground_truth.semantic_bev(grid)
    elev = rock_world.ground_truth.elevation(grid)
    (i, j), _ = grid.world_to_index(np.array([6.0, 3.0]))
    assert labels[i, j] == SemanticClass.ROCK
    (bi, bj), _ = grid.world_to_index(np.array([-4.0, -4.0]))
    assert labels[bi, bj] == SemanticClass.BUSH
    assert labels[0, 0] == SemanticClass.TERRAIN
    ground = rock_world.terrain.height_at(0.0, 0.0)
    assert elev[i, j] > ground + 0.3  # the rock stands up
    assert elev[bi, bj] == pytest.approx(rock_world.terrain.height_at(-4.0, -4.0), abs=1e-3)
    # Finer resolution works too (any resolution).
    fine = GridSpec((5.0, 2.0), 0.05, (40, 40))
    assert (rock_world.ground_truth.semantic_bev(fine) == SemanticClass.ROCK).any()


def test_surface_rasters_cast_once_for_both_rasters():
    """``surface_rasters`` goes on through bushes from where the labels' cast stopped;
    both rasters are still those of their own casts, on rocks under canopies, bushes
    and trees overlapping each other."""
    from offroad.sim.config import WorldConfig

    objects = {"rocks": {"count": 60}, "bushes": {"count": 60}, "trees": {"count": 40}}
    world = World(WorldConfig(seed=3, terrain={"size": 50.0}, objects=objects))
    gt = world.ground_truth
    grid = GridSpec((-20.0, -20.0), 0.1, (400, 400))
    labels, elevation = gt.surface_rasters(grid)
    want = gt.semantic_bev(grid)
    assert (want == SemanticClass.BUSH).sum() > 1000 and (want == SemanticClass.ROCK).sum() > 100
    np.testing.assert_array_equal(labels, want)
    np.testing.assert_array_equal(elevation, gt.elevation(grid))
    # the rays did go on: under a bush, the solid surface is the ground (or a rock)
    gx, gy = np.meshgrid(grid.axis_centers(0), grid.axis_centers(1), indexing="ij")
    bush = want == SemanticClass.BUSH
    ground = world.terrain.height_at(gx[bush], gy[bush])
    assert np.mean(elevation[bush] == ground) > 0.9


def test_orad_voxels_layout_and_axis_mapping(rock_world):
    ground = rock_world.terrain.height_at(0.0, 0.0)
    pose = (0.0, 0.0, ground, 0.0)  # robot at the origin facing +x
    vox = rock_world.ground_truth.orad_voxels(pose)
    assert vox.ndim == 2 and vox.shape[1] == 4 and vox.dtype == np.int64
    assert vox[:, 0].min() >= 0 and vox[:, 0].max() < 100
    assert vox[:, 1].min() >= 0 and vox[:, 1].max() < 100
    assert vox[:, 2].min() >= 0 and vox[:, 2].max() < 16
    rock = vox[vox[:, 3] == SemanticClass.ROCK]
    assert len(rock) > 0
    # Rock at world (6, 3): forward 6 m -> iy ~ 12; left 3 m -> lateral index (25-3)/0.5 = 44.
    assert abs(np.median(rock[:, 1]) - 12) <= 2
    assert abs(np.median(rock[:, 0]) - 44) <= 2
    # Flat ground at z=0 relative to the robot -> iz = 3/0.5 = 6.
    terrain = vox[vox[:, 3] == SemanticClass.TERRAIN]
    assert np.all(terrain[:, 2] == 6)
    # The bush is behind the robot (x < 0): outside ORAD's 0..50 m forward window.
    assert not np.any(vox[:, 3] == SemanticClass.BUSH)
    # Turning the robot around brings the bush into view.
    behind = rock_world.ground_truth.orad_voxels((0.0, 0.0, ground, np.pi))
    assert np.any(behind[:, 3] == SemanticClass.BUSH)


def test_orad_index_matches_documented_formula():
    idx = orad_index(np.array([[0.25, 24.9, -2.9], [49.9, -24.9, 4.9]]), 0.5, -25.0, 0.0, -3.0)
    np.testing.assert_array_equal(idx, [[0, 0, 0], [99, 99, 15]])


def test_orad_voxels_count_every_voxel_the_terrain_crosses():
    from offroad.sim.presets import ramp_world

    world = World(ramp_world(30.0, rise=2.5))
    pose = (0.0, 0.0, world.terrain.height_at(0.0, 0.0), 0.0)
    vox = world.ground_truth.orad_voxels(pose)
    terrain = vox[vox[:, 3] == SemanticClass.TERRAIN]
    occupied = np.zeros((100, 100, 16), bool)
    occupied[terrain[:, 0], terrain[:, 1], terrain[:, 2]] = True
    # brute force: per column, the voxels between the lowest and the highest surface
    # height over a finer 0.05 m sampling of the column
    res, ix = 0.5, 50  # the column straight ahead (lateral index 50: y_flu in (-0.5, 0])
    sub = np.linspace(0.0, res, 11)
    for iy in range(0, 40):
        x = iy * res + sub
        y = -(ix * res - 25.0) - sub
        xx, yy = np.meshgrid(x, y)
        h = world.terrain.height_at(xx.ravel(), yy.ravel()) - pose[2]
        lo, hi = (int(np.floor((v + 3.0) / res)) for v in (h.min(), h.max()))
        expect = np.zeros(16, bool)
        expect[max(lo, 0) : min(hi, 15) + 1] = True
        np.testing.assert_array_equal(occupied[ix, iy], expect, err_msg=f"column iy={iy}")
    # on the 30 degree ramp a 0.5 m column rises 0.29 m: some columns hold two voxels
    assert (occupied[ix].sum(axis=1) >= 2).any()
    with pytest.raises(ValueError, match="surface_step"):
        world.ground_truth.orad_voxels(pose, surface_step=0.0)


def _objects_by_brute_force(gt, pose, res=0.5, lateral_min=-25.0, forward_min=0.0, z_min=-3.0):
    """Object voxels the slow way: every sub-sample of every voxel in each part's box
    tested against every face plane (numpy), the voxel labelled if any is inside."""
    x0, y0, z0, yaw = pose
    c, s = np.cos(yaw), np.sin(yaw)
    grid = np.zeros((100, 100, 16), np.uint8)
    offs = (np.arange(5) + 0.5) / 5
    for part in gt.parts:
        v = part.vertices_world - [x0, y0, z0]
        flu = np.column_stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]])
        lo = orad_index(flu.min(axis=0), res, lateral_min, forward_min, z_min)
        hi = orad_index(flu.max(axis=0), res, lateral_min, forward_min, z_min)
        lo, hi = np.maximum(np.minimum(lo, hi), 0), np.minimum(np.maximum(lo, hi), [99, 99, 15])
        if np.any(hi < lo):
            continue
        r = [lo[a] + (np.arange(hi[a] - lo[a] + 1)[:, None] + offs).ravel() for a in range(3)]
        sx, sy, sz = np.meshgrid(*r, indexing="ij")
        pts = np.column_stack(
            [
                forward_min + sy.ravel() * res,
                -(lateral_min + sx.ravel() * res),
                z_min + sz.ravel() * res,
            ]
        )
        a, b, cc = (flu[part.faces[:, k]] for k in range(3))
        n = np.cross(b - a, cc - a)
        keep = np.linalg.norm(n, axis=1) > 1e-12
        n = n[keep] / np.linalg.norm(n[keep], axis=1)[:, None]
        inside = np.all(pts @ n.T - np.einsum("ij,ij->i", n, a[keep]) <= 1e-9, axis=1)
        idx = orad_index(pts[inside], res, lateral_min, forward_min, z_min)
        grid[idx[:, 0], idx[:, 1], idx[:, 2]] = part.label
    return grid


@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_orad_object_voxels_match_the_brute_force(yaw):
    from offroad.sim.config import WorldConfig

    objects = {"rocks": {"count": 40}, "bushes": {"count": 25}, "trees": {"count": 10}}
    world = World(WorldConfig(seed=4, terrain={"size": 40.0}, objects=objects))
    gt = world.ground_truth
    pose = (-10.0, -5.0, float(world.terrain.height_at(-10.0, -5.0)), yaw)
    vox = gt.orad_voxels(pose)
    got = np.zeros((100, 100, 16), np.uint8)
    got[vox[:, 0], vox[:, 1], vox[:, 2]] = vox[:, 3]
    objects = got.copy()
    objects[np.isin(got, [SemanticClass.TERRAIN, SemanticClass.MUD, SemanticClass.WATER])] = 0
    want = _objects_by_brute_force(gt, pose)
    # object voxels overwrite terrain ones: compare where either holds an object
    either = (objects > 0) | (want > 0)
    assert either.sum() > 50  # the window holds objects
    np.testing.assert_array_equal(got[either], want[either])


def _terrain_voxels_by_sampling(terrain, pose, step=0.1, res=0.5, shape=(100, 100, 16)):
    """The terrain's ORAD voxels by their definition, vectorised: per column, every voxel
    between the lowest and the highest of its surface samples (``Terrain.height_at``, the
    compiled code's float operations in its order)."""
    x0, y0, z0, yaw = pose
    c, s = np.cos(yaw), np.sin(yaw)
    nx, ny, nz = shape
    lat = -(-25.0 + (np.arange(nx) + 0.5) * res)
    fwd = 0.0 + (np.arange(ny) + 0.5) * res
    m = int(np.ceil(res / step)) + 1
    sub = np.linspace(-0.5 * res, 0.5 * res, m)
    su, sv = (a.ravel() for a in np.meshgrid(sub, sub, indexing="ij"))
    du, dv = c * su - s * sv, s * su + c * sv
    gx = x0 + c * fwd[None, :] - s * lat[:, None]
    gy = y0 + s * fwd[None, :] + c * lat[:, None]
    h = terrain.height_at((gx[..., None] + du).ravel(), (gy[..., None] + dv).ravel())
    h = np.asarray(h).reshape(nx, ny, m * m)
    k_lo = np.floor((h.min(axis=2) - z0 - -3.0) / res).astype(int)
    k_hi = np.floor((h.max(axis=2) - z0 - -3.0) / res).astype(int)
    k = np.arange(nz)
    return (k >= k_lo[..., None]) & (k <= k_hi[..., None])


@pytest.mark.parametrize("yaw", [0.0, 0.4, -2.3])
def test_orad_terrain_voxels_are_the_sampling_s_exactly(yaw):
    """The terrain voxels skip the sampling where the heights of a column's cells, or
    those and the lattice's corners, already settle its voxels: on steep, rough ground,
    at any yaw, the result is still the sampling's, voxel for voxel."""
    from offroad.sim.config import WorldConfig

    terrain = {
        "size": 60.0,
        "hills": {"amplitude": 4.0, "wavelength": 12.0},
        "random_ramps": 4,
        "random_steps": 3,
        "random_rough": 6,
        "random_ditches": 2,
    }
    objects = {"rocks": {"count": 0}, "bushes": {"count": 0}, "trees": {"count": 0}}
    world = World(WorldConfig(seed=11, terrain=terrain, objects=objects))
    pose = (-12.0, 3.0, float(world.terrain.height_at(-12.0, 3.0)), yaw)
    got = world.ground_truth.orad_grid(pose) > 0
    want = _terrain_voxels_by_sampling(world.terrain, pose)
    # both paths ran: columns whose surface stays in one voxel, and columns it crosses
    assert (want.sum(axis=2) == 1).sum() > 1000 and (want.sum(axis=2) >= 2).sum() > 100
    np.testing.assert_array_equal(got, want)
    rows = world.ground_truth.orad_voxels(pose)
    np.testing.assert_array_equal(rows[:, :3], np.argwhere(got))
