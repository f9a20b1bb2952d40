import numpy as np
import pytest

from offroad.envs.drivers import PlannerDriver, RandomDriver, make_driver_by_name
from offroad.envs.offroad_nav import OffRoadNavEnv

from .conftest import SMALL_KW


def _run(env, driver, seed, max_steps=400):
    """One episode of at most ``max_steps``: ``(last info, actions [T, 2])``."""
    obs, info = env.reset(seed=seed)
    driver.reset()
    actions = []
    for _ in range(max_steps):
        actions.append(driver.act(obs, info))
        obs, _, terminated, truncated, info = env.step(actions[-1])
        if terminated or truncated:
            break
    return info, np.array(actions)


@pytest.mark.parametrize("mode", ["ground_truth", "online", "lidar"])
def test_astar_driver_reaches_goal_on_easy_world(mode):
    env = OffRoadNavEnv(observation_mode=mode, **SMALL_KW)
    info, _ = _run(env, PlannerDriver(env), seed=2)
    assert info["success"], info
    assert not info["rolled_over"]


def test_astar_episode_does_not_depend_on_the_one_before():
    env = OffRoadNavEnv(**SMALL_KW)
    driver = PlannerDriver(env)
    _, fresh = _run(env, driver, seed=2, max_steps=40)
    assert fresh[0][0] == 0.0 and fresh[0][1] < 0.0  # it starts turning right, in place
    # another episode, cut short while the robot turns left in place
    _, other = _run(env, driver, seed=3, max_steps=6)
    assert other[-1][0] == 0.0 and other[-1][1] > 0.3
    _, again = _run(env, driver, seed=2, max_steps=40)
    assert len(fresh) == 40
    np.testing.assert_array_equal(fresh, again)


def test_random_driver_is_seeded_and_in_range():
    a, b = RandomDriver(seed=3), RandomDriver(seed=3)
    xs = [a.act({}, {}) for _ in range(50)]
    ys = [b.act({}, {}) for _ in range(50)]
    assert np.array_equal(xs, ys)
    assert np.all(np.abs(xs) <= 1.0)
    a.reset()
    assert np.array_equal(a.act({}, {}), xs[0])


def test_occupancy_costmap_follows_the_growing_map():
    env = OffRoadNavEnv(**SMALL_KW)
    env.reset(seed=4)
    _, first = env.costmap("occupancy")
    first = first.copy()
    for _ in range(20):
        env.step(np.array([1.0, 0.3], np.float32))
    _, later = env.costmap("occupancy")
    _, trav = env.costmap("traversability")
    assert (later != 255).sum() > (first != 255).sum()  # more of the map is known now
    occupied = env.maps.mapper.occupancy2d.state() == 1
    assert np.all(later[occupied] == 254)  # every occupied cell is lethal in it
    assert trav.shape == later.shape


def test_driver_names():
    env = OffRoadNavEnv(**SMALL_KW)
    assert isinstance(make_driver_by_name("astar", env), PlannerDriver)
    with pytest.raises(ValueError, match="driver 'bogus'"):
        make_driver_by_name("bogus", env)


def test_simulator_class_table_matches_mapping_defaults():
    """mapping cannot import sim; its default label tables must agree with sim's table."""
    from offroad.mapping.labels import DEFAULT_COST, DEFAULT_LETHAL, DEFAULT_TRAVERSABLE
    from offroad.sim.semantics import SemanticClass, cost_lut, traversable_lut

    trav = traversable_lut()
    np.testing.assert_array_equal(cost_lut(), DEFAULT_COST)
    np.testing.assert_array_equal(trav, DEFAULT_TRAVERSABLE)
    lethal = ~trav
    lethal[SemanticClass.NONE] = False  # "no label" decides nothing
    np.testing.assert_array_equal(lethal, DEFAULT_LETHAL)
