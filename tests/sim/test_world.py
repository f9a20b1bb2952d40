import math

import numpy as np
import pytest

from offroad.sim.config import LidarConfig
from offroad.sim.presets import flat_world, ramp_world
from offroad.sim.semantics import SemanticClass
from offroad.sim.world import World


def _drive(world, v, omega, seconds):
    for _ in range(round(seconds / 0.1)):
        assert world.step(v, omega, 0.1).ok


def test_drives_two_metres_in_four_seconds_at_half_speed():
    world = World(flat_world())
    p0 = world.robot_state().position.copy()
    _drive(world, 0.5, 0.0, 4.0)
    state = world.robot_state()
    assert np.linalg.norm(state.position[:2] - p0[:2]) == pytest.approx(2.0, rel=0.1)
    assert abs(state.position[1] - p0[1]) < 0.1  # straight
    assert state.linear_velocity[0] == pytest.approx(0.5, abs=0.05)


@pytest.mark.parametrize(
    ("v", "omega", "low"), [(0.0, 1.0, 0.6), (0.5, 0.5, 0.8), (1.0, -0.3, 0.8)]
)
def test_follows_commanded_yaw_rate(v, omega, low):
    # Skid steering slips; the gyro loop keeps the yaw rate near the command (in-place
    # turns at low rate stick-slip, hence the lower bound there).
    world = World(flat_world())
    _drive(world, v, omega, 1.0)  # spin up
    yaw0 = world.robot_state().rpy[2]
    _drive(world, v, omega, 2.0)
    dyaw = (world.robot_state().rpy[2] - yaw0 + math.pi) % (2 * math.pi) - math.pi
    assert low * abs(omega) * 2.0 < math.copysign(1, omega) * dyaw < 1.15 * abs(omega) * 2.0


def test_climbs_gentle_ramp_but_not_forty_degrees():
    gentle = World(ramp_world(15.0))
    steep = World(ramp_world(40.0))
    _drive(gentle, 1.0, 0.0, 20.0)
    _drive(steep, 1.0, 0.0, 20.0)
    assert gentle.robot_state().position[0] > 15.0  # over the top
    assert steep.robot_state().position[0] < 6.0  # stuck at the foot (x = 4 m)


def test_drives_through_a_bush_that_the_lidar_sees():
    world = World(
        flat_world(
            placed=[("bush", (3.0, 0.0), 1.5)],
            lidar=LidarConfig(bush_porosity=0.0, range_noise=0.0),
        )
    )
    scan = world.scan()
    assert np.any(scan.labels == SemanticClass.BUSH)
    _drive(world, 1.0, 0.0, 7.0)
    state = world.robot_state()
    assert state.position[0] > 5.0
    assert not state.touching_obstacle


def test_rock_blocks_and_is_reported_as_contact():
    world = World(flat_world(placed=[("rock", (2.5, 0.0), 1.8)]))
    touched = False
    for _ in range(50):
        world.step(1.0, 0.0, 0.1)
        touched |= world.robot_state().touching_obstacle
    assert touched
    assert world.robot_state().position[0] < 2.5


def test_rollover_is_detected():
    world = World(flat_world())
    q = world.robot.root_qpos
    world.data.qpos[q + 3 : q + 7] = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0]
    world.data.qpos[q + 2] += 0.5
    world.step(0.0, 0.0, 0.5)
    assert world.robot_state().rolled_over


def test_non_finite_command_is_rejected_before_mujoco():
    world = World(flat_world())
    qpos = world.data.qpos.copy()
    with pytest.raises(ValueError, match="v=nan"):
        world.step(float("nan"), 0.0)
    assert np.array_equal(world.data.qpos, qpos)


def test_huge_contact_force_is_reported():
    world = World(flat_world())
    # Drive the base deep into the ground: the contact solver answers with huge forces.
    q = world.robot.root_qpos
    world.data.qpos[q + 2] -= 0.6
    stability = world.step(0.0, 0.0, 0.005)
    assert not stability.ok
    assert "exceeds" in stability.reason


def test_stability_check_names_each_failure():
    world = World(flat_world())
    world.step(0.0, 0.0, 0.05)
    assert world.check_stability().ok
    d, v = world.data, world.robot.root_qvel
    d.qvel[v + 1] = -60.0
    assert world.check_stability().reason == "base speed 60.0 exceeds 50.0"
    d.qvel[v + 1] = 0.0
    assert d.nefc > 0  # resting on its wheels
    d.efc_force[d.nefc - 1] = -2e5
    assert world.check_stability().reason == "constraint force 2e+05 N exceeds 1e+05 N"
    d.efc_force[0] = np.nan
    assert world.check_stability().reason == "constraint force nan N exceeds 1e+05 N"
    d.efc_force[: d.nefc] = 0.0
    assert world.check_stability().ok
    d.qpos[0] = np.inf
    assert world.check_stability().reason == "non-finite qpos/qvel"


def test_instability_is_reported_and_reset_recovers():
    world = World(flat_world())
    world.data.qvel[world.robot.root_qvel] = 1e6
    assert not world.step(0.0, 0.0, 0.1).ok
    world.reset()
    assert world.step(0.0, 0.0, 0.1).ok
    assert np.all(np.isfinite(world.data.qpos))


def test_default_world_builds_with_all_classes(default_world):
    labels = set(np.unique(default_world.geom_labels).tolist())
    for cls in (
        SemanticClass.TERRAIN,
        SemanticClass.ROCK,
        SemanticClass.BUSH,
        SemanticClass.TREE_TRUNK,
        SemanticClass.TREE_CANOPY,
        SemanticClass.ROBOT,
    ):
        assert cls in labels
    surface = set(np.unique(default_world.terrain.surface_labels).tolist())
    assert {SemanticClass.MUD, SemanticClass.WATER} <= surface
    # Objects are clear of the start and goal pads and keep their spacing.
    start, goal = default_world.start[:2], default_world.goal
    for obj in default_world.objects.objects:
        for pad in (start, goal):
            assert np.hypot(*(np.array(obj.position) - pad)) > obj.radius
