import math

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from offroad.mapping.grid import GridSpec
from offroad.planning.astar import AStarPlanner
from offroad.planning.config import DriverConfig, GridPlannerConfig, PlanningConfig, make_driver
from offroad.planning.driver import DriverStatus, PlanningDriver
from offroad.planning.follower import RegulatedPurePursuit
from offroad.planning.rrt import RRTStarPlanner

DT = 0.05


def inflate(obstacles, resolution, inscribed=0.3, factor=3.0, radius=1.5):
    """Nav2-like costmap: 254 obstacles, 253 inscribed, exponential decay outside."""
    d = distance_transform_edt(~obstacles) * resolution
    cost = np.where(d <= radius, 252.0 * np.exp(-factor * (d - inscribed)), 0.0)
    cost = np.minimum(cost, 252.0).astype(np.uint8)
    cost[d <= inscribed] = 253
    cost[obstacles] = 254
    return cost


def random_world(seed, n=200, resolution=0.2):
    rng = np.random.default_rng(seed)
    spec = GridSpec((0.0, 0.0), resolution, (n, n))
    xx, yy = np.meshgrid(spec.axis_centers(0), spec.axis_centers(1), indexing="ij")
    obstacles = np.zeros((n, n), bool)
    for _ in range(40):
        c = rng.uniform(5.0, 35.0, 2)
        r = rng.uniform(0.4, 1.5)
        obstacles |= (xx - c[0]) ** 2 + (yy - c[1]) ** 2 < r * r
    for p in ((3.0, 3.0), (36.0, 36.0)):
        obstacles[(xx - p[0]) ** 2 + (yy - p[1]) ** 2 < 3.0**2] = False
    return spec, inflate(obstacles, resolution)


def unicycle(pose, v, omega, dt=DT):
    x, y, yaw = pose
    return np.array([x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt, yaw + omega * dt])


@pytest.mark.parametrize("seed", [0, 1])
def test_reaches_goal_on_static_random_costmap(seed):
    spec, costmap = random_world(seed)
    driver = make_driver()
    pose = np.array([3.0, 3.0, 0.0])
    goal = (36.0, 36.0)
    statuses, planners, trail = [], set(), []
    t = 0.0
    while t < 150.0:
        cmd = driver.step(spec, costmap, pose, goal, t)
        statuses.append(cmd.status)
        if cmd.planner:
            planners.add(cmd.planner)
        if cmd.status is DriverStatus.REACHED:
            break
        assert cmd.status is DriverStatus.DRIVING, cmd.reason
        pose = unicycle(pose, cmd.v, cmd.omega)
        trail.append(pose[:2])
        t += DT
    assert statuses[-1] is DriverStatus.REACHED
    assert math.hypot(pose[0] - goal[0], pose[1] - goal[1]) <= 1.0
    straight = math.hypot(33.0, 33.0)
    assert t < 1.6 * straight  # cruises near 1 m/s on a sensible route
    idx, ok = spec.world_to_index(np.array(trail))
    assert np.all(ok)
    assert np.all(costmap[idx[:, 0], idx[:, 1]] < 253)  # never inside lethal/inscribed
    assert planners == {"astar", "dstar_lite"}  # first plan A*, replans incremental


@pytest.mark.parametrize("seed", [0, 1])
def test_drives_rrt_star_closed_loop(seed):
    spec, costmap = random_world(seed)
    driver = make_driver(PlanningConfig(planner=GridPlannerConfig(kind="rrt_star")))
    assert isinstance(driver.planner, RRTStarPlanner)
    pose = np.array([3.0, 3.0, 0.0])
    goal = (36.0, 36.0)
    planners, trail, replans = set(), [], 0
    t = 0.0
    while t < 150.0:
        cmd = driver.step(spec, costmap, pose, goal, t)
        planners.add(cmd.planner)
        replans += cmd.replanned
        if cmd.status is DriverStatus.REACHED:
            break
        assert cmd.status is DriverStatus.DRIVING, cmd.reason
        pose = unicycle(pose, cmd.v, cmd.omega)
        trail.append(pose[:2])
        t += DT
    assert cmd.status is DriverStatus.REACHED
    assert planners == {"rrt_star"}
    assert replans >= 0.9 * t  # a new tree every second
    assert t < 1.6 * math.hypot(33.0, 33.0)
    idx, ok = spec.world_to_index(np.array(trail))
    assert np.all(ok)
    assert np.all(costmap[idx[:, 0], idx[:, 1]] < 253)


def test_driver_takes_any_grid_planner():
    spec = GridSpec((0.0, 0.0), 0.2, (100, 50))
    costmap = np.zeros(spec.shape, np.uint8)
    driver = PlanningDriver(planner=AStarPlanner(cost_weight=3.0), follower=RegulatedPurePursuit())
    for k in range(3):  # from scratch every time
        cmd = driver.step(spec, costmap, (1.0, 5.0, 0.0), (18.0, 5.0), 1.0 * k)
        assert cmd.replanned and cmd.planner == "astar" and cmd.status is DriverStatus.DRIVING
    with pytest.raises(TypeError, match="planner must have plan"):
        PlanningDriver(planner=object(), follower=RegulatedPurePursuit())
    with pytest.raises(ValueError, match="replan_rate_hz"):
        PlanningDriver(planner=AStarPlanner(), follower=RegulatedPurePursuit(), replan_rate_hz=0)


def test_walled_off_goal_reports_no_path():
    spec = GridSpec((0.0, 0.0), 0.2, (100, 100))
    xx, yy = np.meshgrid(spec.axis_centers(0), spec.axis_centers(1), indexing="ij")
    r = np.hypot(xx - 15.0, yy - 15.0)
    costmap = inflate((r > 3.0) & (r < 3.6), 0.2)
    driver = make_driver()
    for k in range(3):
        cmd = driver.step(spec, costmap, (2.0, 2.0, 0.0), (15.0, 15.0), k * 0.5)
        assert cmd.status is DriverStatus.NO_PATH
        assert "not reachable" in cmd.reason
        assert cmd.v == 0.0 and cmd.omega == 0.0 and cmd.path_world.shape == (0, 2)
    out = driver.step(spec, costmap, (2.0, 2.0, 0.0), (50.0, 15.0), 2.0)
    assert out.status is DriverStatus.NO_PATH and "goal (50.000, 15.000) is outside" in out.reason


def test_unknown_space_is_traversable_by_default_and_configurable():
    spec = GridSpec((0.0, 0.0), 0.2, (100, 50))
    costmap = np.full(spec.shape, 255, np.uint8)
    costmap[:20, :] = 0  # only the start area is known
    cmd = make_driver().step(spec, costmap, (1.0, 5.0, 0.0), (18.0, 5.0), 0.0)
    assert cmd.status is DriverStatus.DRIVING and cmd.v > 0.0
    cfg = PlanningConfig.model_validate({"driver": {"unknown_cost": None}})
    cmd = make_driver(cfg).step(spec, costmap, (1.0, 5.0, 0.0), (18.0, 5.0), 0.0)
    assert cmd.status is DriverStatus.NO_PATH


def test_blocked_path_triggers_immediate_replan():
    spec = GridSpec((0.0, 0.0), 0.2, (100, 50))
    costmap = np.zeros(spec.shape, np.uint8)
    driver = make_driver()
    pose = (1.0, 5.0, 0.0)
    first = driver.step(spec, costmap, pose, (18.0, 5.0), 0.0)
    assert first.replanned and np.allclose(first.path_world[:, 1], 5.0, atol=0.2)
    assert not driver.step(spec, costmap, pose, (18.0, 5.0), 0.1).replanned
    obstacles = np.zeros(spec.shape, bool)
    obstacles[50:53, 15:35] = True  # across the straight path at x = 10 m
    blocked = inflate(obstacles, 0.2)
    cmd = driver.step(spec, blocked, pose, (18.0, 5.0), 0.2)
    assert cmd.replanned and cmd.status is DriverStatus.DRIVING
    ix, ok = spec.world_to_index(cmd.path_world)
    assert np.all(ok) and np.all(blocked[ix[:, 0], ix[:, 1]] < 253)


def test_stuck_detection_and_recoveries_then_give_up():
    spec = GridSpec((0.0, 0.0), 0.2, (100, 50))
    costmap = np.zeros(spec.shape, np.uint8)
    cfg = PlanningConfig(driver=DriverConfig(stuck_timeout=5.0, max_recoveries=3))
    driver = make_driver(cfg)
    pose = (2.0, 5.0, 0.0)  # the robot never moves, whatever it is told
    t, cmds = 0.0, []
    while t < 60.0:
        cmd = driver.step(spec, costmap, pose, (18.0, 5.0), t)
        cmds.append((t, cmd))
        t = round(t + DT, 6)
    times_stuck = [t for t, c in cmds if c.status is DriverStatus.STUCK]
    assert times_stuck, "never gave up"
    # 4 timeouts of 5 s and 3 recoveries of 1.5 s back-up + 1.5 s turn (plus a control
    # step of latency at each of the 7 transitions).
    assert times_stuck[0] == pytest.approx(4 * 5.0 + 3 * 3.0 + 7 * DT, abs=0.1)
    final = cmds[-1][1]
    assert final.recoveries == 3 and "3 recoveries" in final.reason
    assert final.v == 0.0 and final.omega == 0.0
    recovering = [c for _, c in cmds if c.reason.startswith("recovering")]
    assert any(c.v < 0 for c in recovering) and any(c.omega != 0 and c.v == 0 for c in recovering)
    before = [c for t, c in cmds if t < 5.0]
    assert all(c.status is DriverStatus.DRIVING and c.v >= 0 for c in before)


def test_rocking_in_place_counts_as_stuck_after_the_progress_window():
    # The robot slides back and forth over 0.6 m every 2 s, as on a climb it cannot make:
    # each swing passes stuck_min_progress (0.25 m), so only the progress window sees it.
    spec = GridSpec((0.0, 0.0), 0.2, (100, 50))
    costmap = np.zeros(spec.shape, np.uint8)
    cfg = DriverConfig(progress_window=15.0, progress_min_distance=1.0, keepout_radius=0.0)
    driver = make_driver(PlanningConfig(driver=cfg))
    t, first = 0.0, None
    while t < 30.0 and first is None:
        x = 2.0 + 0.6 * (round(t / 2.0) % 2)
        cmd = driver.step(spec, costmap, (x, 5.0, 0.0), (18.0, 5.0), t)
        if cmd.reason.startswith("recovering"):
            first = t
        t = round(t + DT, 6)
    assert first == pytest.approx(15.0, abs=2 * DT)
    # with a long window it is never stuck in the same time
    driver = make_driver(PlanningConfig(driver=cfg.model_copy(update={"progress_window": 60.0})))
    for k in range(600):
        t = k * DT
        x = 2.0 + 0.6 * (round(t / 2.0) % 2)
        assert driver.step(spec, costmap, (x, 5.0, 0.0), (18.0, 5.0), t).reason == "following path"


def _drive_past_an_unmapped_post(keepout_radius: float):
    """Unicycle runs from (2, 5) to (18, 5) past a post the map does not show: the robot
    cannot enter x in [6.0, 6.3] with |y - 5| < 0.3 (a spot it slips on, say)."""
    spec = GridSpec((0.0, 0.0), 0.2, (100, 50))
    costmap = np.zeros(spec.shape, np.uint8)
    cfg = DriverConfig(keepout_radius=keepout_radius)
    driver = make_driver(PlanningConfig(driver=cfg))
    pose, t, cmd = np.array([2.0, 5.0, 0.0]), 0.0, None
    while t < 120.0:
        cmd = driver.step(spec, costmap, pose, (18.0, 5.0), t)
        if cmd.status is not DriverStatus.DRIVING:
            break
        nxt = unicycle(pose, cmd.v, cmd.omega)
        if not (6.0 <= nxt[0] <= 6.3 and abs(nxt[1] - 5.0) < 0.3):
            pose = nxt
        t = round(t + DT, 6)
    return driver, cmd


def test_a_stuck_event_keeps_the_planner_out_of_the_spot_ahead():
    driver, cmd = _drive_past_an_unmapped_post(keepout_radius=0.5)
    assert cmd.status is DriverStatus.REACHED, cmd.reason
    assert 1 <= cmd.recoveries <= 3
    spec = GridSpec((0.0, 0.0), 0.2, (100, 50))
    kept = np.argwhere(driver._keepout)
    assert len(kept)
    centre = spec.lower + (kept.mean(axis=0) + 0.5) * 0.2
    assert 6.0 < centre[0] < 7.5 and abs(centre[1] - 5.0) < 0.6  # on the path, just ahead
    # without the keep-out the replans take the same straight line and it gives up
    _, cmd = _drive_past_an_unmapped_post(keepout_radius=0.0)
    assert cmd.status is DriverStatus.STUCK


def test_kept_out_cells_block_every_later_plan_and_reset_forgets_them():
    spec = GridSpec((0.0, 0.0), 0.2, (100, 50))
    costmap = np.zeros(spec.shape, np.uint8)
    driver = make_driver()
    driver.step(spec, costmap, (2.0, 5.0, 0.0), (18.0, 5.0), 0.0)
    driver._keep_out(spec, np.zeros(spec.shape))
    wall = driver._keepout.copy()
    assert wall.any()
    for t in (1.0, 2.0, 3.0):  # periodic replans
        cmd = driver.step(spec, costmap, (2.0, 5.0, 0.0), (18.0, 5.0), t)
        ix, ok = spec.world_to_index(cmd.path_world)
        assert np.all(ok) and not wall[ix[:, 0], ix[:, 1]].any()
    driver.reset()
    assert driver._keepout is None


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("progress_window", 0.0),
        ("progress_min_distance", -1.0),
        ("keepout_radius", float("nan")),
        ("keepout_ahead", -0.1),
    ],
)
def test_bad_progress_and_keepout_values_name_the_field(name, value):
    with pytest.raises(ValueError, match=name):
        PlanningDriver(planner=AStarPlanner(), follower=RegulatedPurePursuit(), **{name: value})


def test_kept_out_spots_that_block_every_route_are_forgotten():
    spec = GridSpec((0.0, 0.0), 0.2, (100, 50))
    obstacles = np.zeros(spec.shape, bool)
    obstacles[45:55, :] = True
    obstacles[45:55, 22:28] = False  # the one gap, at y = 5 m
    costmap = inflate(obstacles, 0.2)
    driver = make_driver()
    first = driver.step(spec, costmap, (2.0, 5.0, 0.0), (18.0, 5.0), 0.0)
    assert first.status is DriverStatus.DRIVING
    driver._keepout = np.zeros(spec.shape, bool)
    driver._keepout[45:55, 20:30] = True  # as if the robot had failed in the gap
    cmd = driver.step(spec, costmap, (2.0, 5.0, 0.0), (18.0, 5.0), 1.0)
    assert cmd.status is DriverStatus.DRIVING and driver._keepout is None
    ix, ok = spec.world_to_index(cmd.path_world)
    assert np.all(ok) and np.all(costmap[ix[:, 0], ix[:, 1]] < 253)


def test_reset_forgets_the_last_episode():
    """After reset() a driver commands what a fresh one does: nothing of the previous
    episode (path, turn rate, recovery) carries over."""
    spec = GridSpec((0.0, 0.0), 0.2, (100, 100))
    costmap = np.zeros(spec.shape, np.uint8)

    def drive(driver, pose, goal, steps):
        pose, cmds = np.array(pose, float), []
        for k in range(steps):
            cmd = driver.step(spec, costmap, pose, goal, k * DT)
            cmds.append((cmd.status, cmd.v, cmd.omega, cmd.path_world.copy()))
            pose = unicycle(pose, cmd.v, cmd.omega)
        return cmds

    used = make_driver()
    # the first episode ends turning in place to the left (its goal lies behind)
    first = drive(used, (10.0, 10.0, 0.0), (2.0, 11.0), 8)
    assert first[-1][1] == 0.0 and first[-1][2] > 0.5
    used.reset()
    # the second one starts turning to the right, as from rest
    fresh = drive(make_driver(), (10.0, 10.0, 0.0), (2.0, 9.0), 40)
    again = drive(used, (10.0, 10.0, 0.0), (2.0, 9.0), 40)
    assert fresh[0][2] < 0.0
    for a, b in zip(fresh, again, strict=True):
        assert a[:3] == b[:3]
        np.testing.assert_array_equal(a[3], b[3])


def test_config_from_yaml(tmp_path):
    p = tmp_path / "planning.yaml"
    p.write_text(
        "driver:\n  goal_tolerance: 0.5\n  replan_rate_hz: 2.0\n"
        "follower:\n  desired_linear_vel: 0.8\n"
    )
    cfg = PlanningConfig.from_yaml(p)
    driver = make_driver(cfg)
    assert driver.goal_tolerance == 0.5 and driver.replan_period == 0.5
    assert driver.follower.desired_linear_vel == 0.8
    assert driver.follower.lookahead_dist == 0.6  # untouched defaults stay Nav2's
    p.write_text("driver:\n  goal_tolerance: -1\n")
    with pytest.raises(ValueError, match="goal_tolerance"):
        PlanningConfig.from_yaml(p)
    p.write_text("driver:\n  not_a_key: 1\n")
    with pytest.raises(ValueError, match="not_a_key"):
        PlanningConfig.from_yaml(p)


# ---------------------------------------------------------------------- drop-offs
def _straight(spec, driver, hazard, t=0.0, pose=(1.0, 5.0, 0.0)):
    return driver.step(spec, np.zeros(spec.shape, np.uint8), pose, (18.0, 5.0), t, hazard=hazard)


def test_the_follower_slows_as_the_path_nears_a_suspected_drop():
    spec = GridSpec((0.0, 0.0), 0.2, (100, 50))
    free = _straight(spec, make_driver(), None)
    assert free.v == pytest.approx(1.0)
    hazard = np.zeros(spec.shape, np.float32)
    far = hazard.copy()
    far[40:45, :] = 0.6  # 7 m ahead: beyond the 2 m scaling distance
    assert _straight(spec, make_driver(), far).v == pytest.approx(1.0)
    for i0 in (10, 13, 5, 6):  # the drop's first cell row: x from 0.2 * i0 m
        near = hazard.copy()
        near[i0 : i0 + 3, :] = 0.6
        cmd = _straight(spec, make_driver(), near)
        # v * d / 2 m (floor 0.2 m/s), d the path distance to the first path point in the
        # drop: from its near edge to one path spacing (0.2 m) beyond
        d = max(0.2 * i0 - 1.0, 0.0)
        assert max(d / 2.0, 0.2) - 1e-6 <= cmd.v <= max((d + 0.21) / 2.0, 0.2) + 1e-6
    off = PlanningConfig.model_validate(
        {"follower": {"use_hazard_regulated_linear_velocity_scaling": False}}
    )
    near = hazard.copy()
    near[10:13, :] = 0.6
    assert _straight(spec, make_driver(off), near).v == pytest.approx(1.0)


def test_the_driver_replans_when_the_drop_evidence_on_its_path_changes():
    spec = GridSpec((0.0, 0.0), 0.2, (100, 50))
    driver = make_driver()
    hazard = np.zeros(spec.shape, np.float32)
    hazard[15:18, 20:30] = 0.6  # a suspected drop on the path, 2 m ahead
    assert _straight(spec, driver, hazard, 0.0).replanned
    assert not _straight(spec, driver, hazard, 0.1).replanned  # nothing changed
    resolved = hazard.copy()
    resolved[15:18, 20:30] = 0.0  # the edge was seen: no drop
    cmd = _straight(spec, driver, resolved, 0.2)
    assert cmd.replanned and cmd.v == pytest.approx(1.0)
    # evidence off the path changes nothing
    aside = resolved.copy()
    aside[15:18, 0:3] = 1.0
    assert not _straight(spec, driver, aside, 0.3).replanned
    with pytest.raises(ValueError, match=r"hazard has shape \(3, 3\)"):
        _straight(spec, driver, np.zeros((3, 3)), 0.4)


def test_no_path_across_a_proven_drop_names_the_drop():
    spec = GridSpec((0.0, 0.0), 0.2, (100, 50))
    drop = np.zeros(spec.shape, bool)
    drop[50:53, :] = True  # a proven drop across the whole map at x = 10 m
    costmap = inflate(drop, 0.2)
    hazard = drop.astype(np.float32)
    pose, goal = (1.0, 5.0, 0.0), (18.0, 5.0)
    cmd = make_driver().step(spec, costmap, pose, goal, 0.0, hazard=hazard)
    assert cmd.status is DriverStatus.NO_PATH
    assert "drop-off that cannot be descended" in cmd.reason and "150 cells" in cmd.reason
    # the same wall as an obstacle (no drop evidence): the planner's own reason
    cmd = make_driver().step(spec, costmap, pose, goal, 0.0, hazard=np.zeros(spec.shape))
    assert cmd.status is DriverStatus.NO_PATH and "drop-off" not in cmd.reason
    # a goal walled off by rocks beyond the drop is no drop's fault either
    rocks = drop.copy()
    xx, yy = np.meshgrid(spec.axis_centers(0), spec.axis_centers(1), indexing="ij")
    rocks |= np.abs(np.hypot(xx - 18.0, yy - 5.0) - 2.0) < 0.3
    cmd = make_driver().step(spec, inflate(rocks, 0.2), pose, goal, 0.0, hazard=hazard)
    assert cmd.status is DriverStatus.NO_PATH and "drop-off" not in cmd.reason
