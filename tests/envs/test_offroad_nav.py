import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from offroad import envs
from offroad.envs.offroad_nav import OBSERVATION_MODES, REWARD_KEYS, OffRoadNavEnv

from .conftest import SMALL_KW


@pytest.mark.parametrize("mode", OBSERVATION_MODES)
def test_gymnasium_and_sb3_env_checkers_pass(mode):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = OffRoadNavEnv(observation_mode=mode, **SMALL_KW)
    check_env(env, skip_render_check=True)
    sb3_check_env(OffRoadNavEnv(observation_mode=mode, **SMALL_KW), warn=True)


def test_registered_ids_and_time_limit():
    env = gym.make(envs.ENV_ID, **SMALL_KW)
    assert env.spec.max_episode_steps == envs.MAX_EPISODE_STEPS
    env2 = gym.make("offroad.envs:OffRoadNav-v0", **SMALL_KW)
    assert isinstance(env2.unwrapped, OffRoadNavEnv)
    short = gym.make(envs.ENV_ID, max_episode_steps=3, observation_mode="ground_truth", **SMALL_KW)
    short.reset(seed=0)
    truncated = [short.step(np.zeros(2, np.float32))[3] for _ in range(3)]
    assert truncated == [False, False, True]


def test_default_mapper_skips_the_voxels_a_given_config_builds_them():
    from offroad.mapping.config import MapperConfig

    env = OffRoadNavEnv(**SMALL_KW)
    env.reset(seed=2)
    env.step(np.array([0.5, 0.0], np.float32))
    mapper = env.maps.mapper
    assert mapper.voxels is None and mapper.occupancy2d is not None
    assert mapper.traversability is not None and env.maps.last_stats.voxels is None
    env = OffRoadNavEnv(**SMALL_KW, mapper_config=MapperConfig())
    env.reset(seed=2)
    env.step(np.array([0.5, 0.0], np.float32))
    assert env.maps.last_stats.voxels.occupied_updates > 0
    assert env.maps.mapper.voxels.to_orad(np.zeros(4)).shape[0] > 0


def test_observation_layout_and_reward_keys():
    env = OffRoadNavEnv(**SMALL_KW)
    obs, info = env.reset(seed=3)
    assert obs["grid"].dtype == np.uint8 and obs["grid"].shape == (4, 64, 64)
    assert obs["goal"][0] == pytest.approx(info["distance_to_goal"], abs=1e-4)
    assert 10.0 - 1.0 <= info["distance_to_goal"] <= 15.0 + 1.0
    # Right after the first scan the ground 3-6 m ahead is observed (row 0 is 8 m ahead at
    # 0.25 m per cell); the blind spot under the sensor (beams reach the ground only beyond
    # h / tan(15 deg) = 2.3 m) is not.
    known = obs["grid"][3] > 0
    assert known[8:20, 24:40].mean() > 0.9
    assert known.mean() > 0.5
    assert set(REWARD_KEYS) <= set(info)
    obs2, reward, term, trunc, info2 = env.step(np.array([1.0, 0.0], np.float32))
    assert {k for k in info if k.startswith("reward_")} == {
        k for k in info2 if k.startswith("reward_")
    }
    assert reward == pytest.approx(sum(info2[k] for k in REWARD_KEYS))


def test_reset_with_same_seed_is_bit_identical_and_other_seed_differs():
    a, b = OffRoadNavEnv(**SMALL_KW), OffRoadNavEnv(**SMALL_KW)
    oa, ia = a.reset(seed=11)
    ob, ib = b.reset(seed=11)
    for k in oa:
        assert np.array_equal(oa[k], ob[k])
    actions = np.random.default_rng(0).uniform(-1, 1, (15, 2)).astype(np.float32)
    for act in actions:
        ra = a.step(act)
        rb = b.step(act)
        for k in ra[0]:
            assert np.array_equal(ra[0][k], rb[0][k])
        assert ra[1] == rb[1]
    assert np.array_equal(a.world.data.qpos, b.world.data.qpos)
    assert np.array_equal(a.maps.mapper.occupancy2d.logodds, b.maps.mapper.occupancy2d.logodds)
    oc, _ = a.reset(seed=12)
    assert not np.array_equal(oc["grid"], oa["grid"]) or not np.array_equal(oc["goal"], oa["goal"])
    # reset(seed) again on a used env reproduces the first episode.
    od, _ = a.reset(seed=11)
    for k in oa:
        assert np.array_equal(oa[k], od[k])


@pytest.mark.parametrize(
    "action", [[np.nan, 0.0], [0.0, np.inf], [0.5], [[0.1, 0.2]], [0.1, 0.2, 0.3]]
)
def test_bad_actions_raise_before_mujoco(action):
    env = OffRoadNavEnv(observation_mode="ground_truth", **SMALL_KW)
    env.reset(seed=0)
    qpos = env.world.data.qpos.copy()
    t = env.world.data.time
    with pytest.raises(ValueError, match="action"):
        env.step(np.array(action, dtype=np.float32))
    assert np.array_equal(env.world.data.qpos, qpos) and env.world.data.time == t


def test_out_of_range_actions_are_clipped():
    a = OffRoadNavEnv(observation_mode="ground_truth", **SMALL_KW)
    b = OffRoadNavEnv(observation_mode="ground_truth", **SMALL_KW)
    a.reset(seed=1)
    b.reset(seed=1)
    for _ in range(5):
        a.step(np.array([5.0, -7.0], np.float32))
        b.step(np.array([1.0, -1.0], np.float32))
    assert np.array_equal(a.world.data.qpos, b.world.data.qpos)


def test_simulation_blow_up_truncates_and_reset_recovers():
    env = OffRoadNavEnv(**SMALL_KW)
    env.reset(seed=0)
    env.world.data.qvel[env.world.robot.root_qvel : env.world.robot.root_qvel + 3] = 1e7
    obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert truncated and not terminated
    assert info["sim_unstable"] is True and info["sim_unstable_reason"]
    assert env.observation_space.contains(obs)
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert not info["sim_unstable"] and not truncated
    assert np.all(np.isfinite(env.world.data.qpos))


def test_render_rgb_array_with_third_person_view():
    env = OffRoadNavEnv(render_mode="rgb_array", render_third_person=True, **SMALL_KW)
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[1] > frame.shape[0]  # map view and camera side by side
    assert frame.std() > 10
    env.close()


def test_fixed_scenario_through_reset_options():
    from offroad.sim.config import MissionConfig

    cfg = SMALL_KW["world_config"].model_copy(
        update={"seed": 5, "mission": MissionConfig(start=(-5.0, -5.0, 0.0), goal=(8.0, 3.0))}
    )
    env = OffRoadNavEnv(**SMALL_KW)
    _, info = env.reset(seed=0, options={"world_config": cfg})
    np.testing.assert_allclose(info["goal"], [8.0, 3.0])
    np.testing.assert_allclose(info["pose"][:2], [-5.0, -5.0], atol=0.05)


def test_deferred_traversability_gives_the_eager_observations():
    from offroad.envs.offroad_nav import default_env_mapper

    cfg = default_env_mapper()
    assert cfg.traversability.deferred
    # bit-identical only without the elevation's change threshold (with it, eager cells
    # keep values up to 5 mm of height behind; deferred ones are computed when read)
    cfg = cfg.model_copy(
        update={"elevation": cfg.elevation.model_copy(update={"change_epsilon": 0.0})}
    )
    eager_cfg = cfg.model_copy(
        update={"traversability": cfg.traversability.model_copy(update={"deferred": False})}
    )
    lazy = OffRoadNavEnv(**SMALL_KW, mapper_config=cfg)
    eager = OffRoadNavEnv(**SMALL_KW, mapper_config=eager_cfg)
    obs_l, _ = lazy.reset(seed=4)
    obs_e, _ = eager.reset(seed=4)
    actions = np.random.default_rng(2).uniform(-1, 1, (25, 2)).astype(np.float32)
    actions[:, 0] = np.abs(actions[:, 0])  # mostly forward, turning: the crop rotates
    for a in actions:
        np.testing.assert_array_equal(obs_l["grid"], obs_e["grid"])
        obs_l, *_ = lazy.step(a)
        obs_e, *_ = eager.step(a)
    # cells away from the crop were not computed
    assert lazy.maps.mapper.pending("traversability") > 0
    np.testing.assert_array_equal(lazy.costmap()[1], eager.costmap()[1])


def test_episodes_per_world_keeps_the_world_and_draws_passable_reachable_missions():
    from offroad.envs.train import TrainingSeeds
    from offroad.planning.costs import nav2_to_cost

    def missions(env, n):
        out = []
        for i in range(n):
            env.reset(seed=11 if i == 0 else None)
            w = env.unwrapped.world
            out.append((id(w), w.config.seed, tuple(w.start), tuple(w.goal)))
        return out

    kw = dict(observation_mode="ground_truth", episodes_per_world=3, **SMALL_KW)
    env = OffRoadNavEnv(**kw)
    got = missions(env, 4)
    assert len({m[0] for m in got[:3]}) == 1 and got[3][1] != got[0][1]  # 3 per world
    assert len({m[2] for m in got[:3]}) == 3  # a new start (and goal) each episode
    gt = env.ground_truth_maps()
    cost = nav2_to_cost(gt.costmap())
    for _, _, start, goal in got[3:]:
        d = float(np.hypot(goal[0] - start[0], goal[1] - start[1]))
        assert 10.0 <= d <= 15.0
        for p in (start[:2], goal):
            idx = gt.grid.point_index(p)
            assert idx is not None and np.isfinite(cost[idx])
    env.reset()
    assert np.isfinite(env.unwrapped.shortest_path_length())  # reachable on the GT map
    state = env.world.robot_state()
    assert np.hypot(*(state.position[:2] - np.asarray(env.world.start[:2]))) < 0.3
    # the same seed gives the same missions; a seeded reset always builds a new world
    assert [m[1:] for m in missions(OffRoadNavEnv(**kw), 4)] == [m[1:] for m in got]
    wrapped = TrainingSeeds(OffRoadNavEnv(**kw), rank=0, n_envs=1)
    seeds = [wrapped.env.unwrapped.world is None]
    worlds = []
    for _ in range(6):
        wrapped.reset()
        worlds.append(wrapped.env.unwrapped.world.config.seed)
    assert len(set(worlds)) == 2 and worlds[0] == worlds[2] != worlds[3] == worlds[5]
    assert seeds == [True]
    with pytest.raises(ValueError, match="episodes_per_world must be an integer"):
        OffRoadNavEnv(episodes_per_world=0, **SMALL_KW)


@pytest.mark.parametrize("mode", ["ground_truth", "online"])
def test_a_new_world_frees_the_last_one_by_reference_counting(mode):
    """Resets build worlds without a gc.collect: a reference cycle in the world, its maps
    or the env would keep ~100 MB per world alive until Python's collector ran."""
    import gc
    import weakref

    env = OffRoadNavEnv(observation_mode=mode, episodes_per_world=2, **SMALL_KW)
    gc.collect()
    gc.disable()
    try:
        env.reset(seed=3)
        for _ in range(3):
            env.step(np.array([0.6, 0.2], np.float32))
        old = [weakref.ref(o) for o in (env.world, env.maps, env.world.lidar, env.world.model)]
        env.reset()  # the second episode keeps the world (online mode maps it anew)
        assert all(r() is not None for r in old[:1] + old[2:])
        env.reset()  # a new world
        assert [r() is None for r in old] == [True] * len(old)
    finally:
        gc.enable()
        env.close()
