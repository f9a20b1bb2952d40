import math

import numpy as np
import pytest

from offroad.sim.config import LidarConfig, WorldConfig
from offroad.sim.lidar import make_pattern
from offroad.sim.presets import flat_world
from offroad.sim.semantics import SemanticClass
from offroad.sim.world import World

NOISELESS = dict(range_noise=0.0, dropout=0.0, bush_porosity=0.0)


def test_presets_have_documented_shapes():
    assert make_pattern("vlp16").shape == (16, 1800)
    os1 = make_pattern("os1_64")
    assert os1.shape == (64, 1024)
    assert math.degrees(os1.elevations[0]) == pytest.approx(-22.5)
    assert make_pattern("planar").shape == (1, 720)
    custom = make_pattern("vlp16", channels=4, columns=90, max_range=20.0)
    assert custom.name == "custom" and custom.shape == (4, 90) and custom.max_range == 20.0
    with pytest.raises(ValueError, match="lidar.preset 'nope'"):
        make_pattern("nope")


def test_flat_ground_beams_hit_at_h_over_sin_elevation():
    world = World(flat_world(lidar=LidarConfig(range_noise=0.02, bush_porosity=0.0)))
    scan = world.scan()
    origin = scan.origin_world
    h = origin[2] - world.terrain.height_at(origin[0], origin[1])
    el = world.lidar.pattern.elevations
    down = el < -math.radians(2.0)  # beams that reach the ground within 100 m
    expected = h / np.sin(np.abs(el[down]))
    ranges = scan.ranges[down]
    assert scan.hit[down].all()
    err = ranges - expected[:, None]
    assert np.abs(err).max() < 5 * 0.02  # 5 sigma of the range noise
    assert abs(err.mean()) < 0.005
    assert not scan.hit[el > 0].any()  # upward beams see nothing on flat empty ground
    assert np.all(np.isinf(scan.ranges[~scan.hit]))
    assert np.all(scan.labels[~scan.hit] == SemanticClass.NONE)
    assert len(scan.points_world) == scan.hit.sum()


def test_box_rock_at_known_distance_is_hit_there():
    # A rock ahead: the planar scanner's forward beam hits its near face.
    world = World(
        flat_world(
            placed=[("rock", (6.0, 0.0), 1.5)],
            lidar=LidarConfig(preset="planar", mount_height=0.1, **NOISELESS),
        )
    )
    scan = world.scan()
    rock = world.objects.objects[0].parts[0]
    origin = scan.origin_world
    # Expected distance: ray-cast analytically against the convex rock's faces.
    v, f = rock.vertices_world, rock.faces
    d = np.array([1.0, 0.0, 0.0])
    best = np.inf
    for tri in v[f]:
        e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
        p = np.cross(d, e2)
        det = e1 @ p
        if abs(det) < 1e-12:
            continue
        s = origin - tri[0]
        u = s @ p / det
        q = np.cross(s, e1)
        w = d @ q / det
        t = e2 @ q / det
        if u >= 0 and w >= 0 and u + w <= 1 and t > 0:
            best = min(best, t)
    assert np.isfinite(best)
    assert scan.hit[0, 0]
    assert scan.ranges[0, 0] == pytest.approx(best, abs=1e-4)
    assert scan.labels[0, 0] == SemanticClass.ROCK


def test_robot_never_sees_itself():
    # The sensor sits just above the chassis, so many beams cross the robot's own body.
    world = World(flat_world(lidar=LidarConfig(preset="os1_64", mount_height=0.05, **NOISELESS)))
    scan = world.scan()
    assert not np.any(scan.labels == SemanticClass.ROBOT)
    # The world holds only flat ground: every return lies on it, none on the robot.
    ground = world.terrain.height_at(0.0, 0.0)
    np.testing.assert_allclose(scan.points_world[:, 2], ground, atol=1e-3)
    # Without the group mask MuJoCo does hit the robot along those beams.
    import mujoco

    from offroad.sim.casters import MujocoCaster

    unmasked = MujocoCaster(world.model, world.data, np.ones(6, np.uint8), world.geom_labels)
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, scan.quat_world)
    dirs = world.lidar.pattern.directions_sensor() @ rot.reshape(3, 3).T
    o = np.tile(scan.origin_world, (len(dirs), 1))
    _, labels, _ = unmasked.cast(o, dirs, np.full(len(dirs), 100.0))
    assert np.sum(labels == SemanticClass.ROBOT) > 100
    masked = world.make_caster("mujoco")
    _, labels, _ = masked.cast(o, dirs, np.full(len(dirs), 100.0))
    assert not np.any(labels == SemanticClass.ROBOT)


def test_porous_bush_lets_beams_through_with_its_probability():
    placed = [("bush", (5.0, 0.0), 1.6), ("rock", (9.0, 0.0), 2.0)]
    base = dict(
        preset="vlp16",
        channels=1,
        columns=3600,
        elevation_min_deg=0.0,
        elevation_max_deg=0.0,
        mount_height=0.3,
        range_noise=0.0,
    )
    solid = World(flat_world(placed=placed, lidar=LidarConfig(bush_porosity=0.0, **base)))
    porous = World(flat_world(placed=placed, lidar=LidarConfig(bush_porosity=0.5, **base)))
    s0, s1 = solid.scan(), porous.scan()
    at_bush = s0.labels[0] == SemanticClass.BUSH
    assert at_bush.sum() > 20
    # With porosity about half of those beams pass the bush; some then reach the rock.
    labels = s1.labels[0][at_bush]
    passed = labels != SemanticClass.BUSH
    assert 0.3 < passed.mean() < 0.7
    on_rock = labels == SemanticClass.ROCK
    assert on_rock.sum() > 5
    assert np.all(s1.ranges[0][at_bush][on_rock] > s0.ranges[0][at_bush][on_rock] + 1.0)


def test_same_seed_gives_bit_identical_scans_and_model():
    cfg = WorldConfig(seed=7)
    a, b = World(cfg), World(cfg)
    assert np.array_equal(a.model.hfield_data, b.model.hfield_data)
    assert np.array_equal(a.model.geom_pos, b.model.geom_pos)
    assert np.array_equal(a.model.mesh_vert, b.model.mesh_vert)
    sa, sb = a.scan(), b.scan()
    assert np.array_equal(sa.ranges, sb.ranges)
    assert np.array_equal(sa.labels, sb.labels)
    assert np.array_equal(sa.points_world, sb.points_world)
    c = World(WorldConfig(seed=8))
    assert not np.array_equal(a.model.geom_pos, c.model.geom_pos)


def test_embree_agrees_with_mujoco_reference_on_default_world(default_world):
    world = default_world
    pos, quat = world.sensor_pose()
    pattern = world.lidar.pattern
    import mujoco

    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, quat)
    dirs = pattern.directions_sensor() @ rot.reshape(3, 3).T
    origins = np.tile(pos, (len(dirs), 1))
    tmax = np.full(len(dirs), pattern.max_range)
    d_fast, l_fast, _ = world.make_caster("embree").cast(origins, dirs, tmax)
    d_ref, l_ref, _ = world.make_caster("mujoco").cast(origins, dirs, tmax)
    hit_fast, hit_ref = np.isfinite(d_fast), np.isfinite(d_ref)
    assert hit_ref.sum() > 10000
    assert (hit_fast == hit_ref).mean() >= 0.999
    both = hit_fast & hit_ref
    assert np.abs(d_fast[both] - d_ref[both]).max() < 0.01
    assert (l_fast[both] == l_ref[both]).mean() >= 0.999


def test_beam_endpoints_place_no_returns_at_max_range(default_world):
    scan = default_world.scan()
    pts, hit = scan.beam_endpoints_world()
    assert pts.dtype == np.float32 and pts.shape == (scan.hit.size, 3)
    np.testing.assert_array_equal(hit, scan.hit.ravel())
    assert (~hit).any() and hit.any()
    np.testing.assert_array_equal(pts[hit], scan.points_world)
    r = np.linalg.norm(pts[~hit] - scan.origin_world, axis=1)
    np.testing.assert_allclose(r, scan.max_range, rtol=1e-5)
    short, _ = scan.beam_endpoints_world(max_range=20.0)
    np.testing.assert_allclose(
        np.linalg.norm(short[~hit] - scan.origin_world, axis=1), 20.0, rtol=1e-5
    )


# ---------------------------------------------------------------------- motion distortion
def _box_world(motion: bool, **lidar):
    """A flat world with rocks around the start: returns at many azimuths and ranges."""
    placed = [("rock", (6.0 * math.cos(a), 6.0 * math.sin(a)), 1.2) for a in np.arange(8) * 0.785]
    cfg = LidarConfig(columns=360, motion_distortion=motion, **{**NOISELESS, **lidar})
    return World(flat_world(placed=placed, lidar=cfg))


def test_a_still_robot_gives_the_same_scan_with_and_without_distortion():
    still, moving = _box_world(False), _box_world(True)
    a, b = still.scan(), moving.scan()
    assert not a.moving and b.moving
    np.testing.assert_array_equal(a.ranges, b.ranges)
    np.testing.assert_array_equal(a.points_sensor, b.points_sensor)
    np.testing.assert_array_equal(a.points_world, b.points_world)
    np.testing.assert_array_equal(b.points_undistorted, b.points_sensor)  # raw == deskewed
    # standing still after steps too (zero command): every column pose is the same
    for _ in range(3):
        moving.step(0.0, 0.0)
    c = moving.scan()
    assert np.abs(c.column_origins_world - c.origin_world).max() < 1e-6


def _sweep_poses(world, twist, period=0.1):
    """Per-column sensor poses of a constant body twist ``(v, omega)`` ending at the
    current pose: column ``c`` at ``dt_c = (H - 1 - c) * period / H`` before the end."""
    h = world.lidar.pattern.shape[1]
    end_p, end_q = world.sensor_pose()
    yaw = 2 * math.atan2(end_q[3], end_q[0])  # a level start: pure yaw
    v, omega = twist
    dt = (h - 1 - np.arange(h)) * period / h
    yaws = yaw - omega * dt
    # arc of a constant twist, integrated back from the end
    if omega:
        dx = v / omega * (np.sin(yaws) - math.sin(yaw))
        dy = -v / omega * (np.cos(yaws) - math.cos(yaw))
    else:
        dx, dy = -v * dt * math.cos(yaw), -v * dt * math.sin(yaw)
    origins = end_p + np.column_stack([dx, dy, np.zeros(h)])
    quats = np.column_stack([np.cos(yaws / 2), np.zeros(h), np.zeros(h), np.sin(yaws / 2)])
    return origins, quats, dt


@pytest.mark.parametrize("twist", [(0.0, 2.0), (1.0, 0.0), (1.0, 1.0)])
def test_distortion_matches_the_analytic_shift_of_a_constant_twist(twist):
    world = _box_world(True)
    origins, quats, dt = _sweep_poses(world, twist)
    scan = world.lidar.scan_sweep(origins, quats)
    h = scan.ranges.shape[1]
    col = np.flatnonzero(scan.hit.ravel()) % h
    raw, fixed = scan.points_sensor.astype(float), scan.points_undistorted.astype(float)
    v, omega = twist
    # the analytic deskew: the sensor at column c is the end pose moved back by the
    # twist over dt_c, i.e. turned by -omega dt_c and displaced along the arc
    a = -omega * dt[col]
    c, s = np.cos(a), np.sin(a)
    if omega:
        tx, ty = v / omega * np.sin(a), -v / omega * (np.cos(a) - 1.0)
    else:
        tx, ty = -v * dt[col], np.zeros(len(col))
    want = np.column_stack(
        [c * raw[:, 0] - s * raw[:, 1] + tx, s * raw[:, 0] + c * raw[:, 1] + ty, raw[:, 2]]
    )
    np.testing.assert_allclose(fixed, want, atol=2e-4)
    # deskewed points placed by the end pose are where the beams really hit
    from offroad.mapping.sweep import quat_to_matrix

    placed = fixed @ quat_to_matrix(scan.quat_world).T + scan.origin_world
    np.testing.assert_allclose(placed, scan.points_world, atol=2e-4)
    # and the raw ones are not, by up to the motion over the sweep
    shift = np.linalg.norm(raw @ quat_to_matrix(scan.quat_world).T + scan.origin_world
                           - scan.points_world, axis=1)  # fmt: skip
    far = np.linalg.norm(raw, axis=1) > 5.0
    expected = abs(omega) * 0.1 * 5.0 + abs(v) * 0.1  # at >= 5 m, the first columns
    assert shift[far & (col < h // 10)].max() > 0.8 * expected
    assert shift[col == h - 1].max() < 1e-4  # the last column is the end pose


def test_the_env_world_moving_scan_is_deskewed_for_the_mapper():
    world = _box_world(True)
    for _ in range(10):
        world.step(1.0, 0.5)
    scan = world.scan()
    times = world.column_times()
    assert times[-1] == pytest.approx(world.time) and times[0] < world.time - 0.09
    moved = np.linalg.norm(scan.column_origins_world[0] - scan.column_origins_world[-1])
    speed = np.linalg.norm(world.robot_state().linear_velocity[:2])
    assert speed > 0.3
    assert moved == pytest.approx(speed * (times[-1] - times[0]), rel=0.3)
    from offroad.mapping.sweep import quat_to_matrix

    placed = scan.points_undistorted @ quat_to_matrix(scan.quat_world).T + scan.origin_world
    np.testing.assert_allclose(placed, scan.points_world, atol=2e-4)


def test_a_moving_sweeps_beams_in_the_reference_frame_are_where_they_were_fired():
    """Each beam's origin and direction in the sensor frame at the sweep's end, placed
    back by the end pose, are the column's sensor position and the beam's world direction;
    a scan from one pose has no per-beam origins."""
    from offroad.mapping.sweep import quat_to_matrix

    world = _box_world(True)
    for _ in range(10):
        world.step(1.0, 1.0)
    scan = world.scan()
    directions, origins = scan.beams_in_reference_frame()
    rot = quat_to_matrix(scan.quat_world)
    h = scan.ranges.shape[1]
    np.testing.assert_allclose(origins @ rot.T + scan.origin_world,
                               np.tile(scan.column_origins_world, (scan.ranges.shape[0], 1)),
                               atol=1e-12)  # fmt: skip
    np.testing.assert_array_equal(
        scan.beam_origins_world()[5 * h : 6 * h], scan.column_origins_world
    )
    np.testing.assert_allclose(directions @ rot.T, scan.directions_world, atol=1e-6)
    assert np.linalg.norm(origins[0]) > 0.05  # the first column was fired well before the end
    assert not np.any(origins[h - 1 :: h])  # the last column is the reference pose
    still = _box_world(False).scan()
    assert still.beam_origins_world() is None and still.beams_in_reference_frame()[1] is None
