import gymnasium as gym
import numpy as np
import pytest

from offroad import envs
from offroad.envs.train import make_env_fn

from .conftest import SMALL_KW

GT_KW = dict(SMALL_KW, observation_mode="ground_truth")


def _actions(n, steps, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, (steps, n, 2)).astype(np.float32)


def _serial(seeds, actions):
    """Per-env reward and observation digests, run one env after the other."""
    out = []
    for i, seed in enumerate(seeds):
        env = gym.make(envs.ENV_ID, **GT_KW)
        obs, _ = env.reset(seed=seed)
        rewards, grids = [], []
        for a in actions[:, i]:
            obs, r, term, trunc, _ = env.step(a)
            rewards.append(r)
            grids.append(obs["grid"].sum())
            if term or trunc:
                obs, _ = env.reset()
        out.append((np.array(rewards), np.array(grids)))
        env.close()
    return out


@pytest.mark.parametrize("vector_cls", [gym.vector.SyncVectorEnv, gym.vector.AsyncVectorEnv])
def test_gymnasium_vector_envs_match_serial_runs(vector_cls):
    seeds = [0, 1]
    steps = 60
    actions = _actions(len(seeds), steps)
    vec = vector_cls(
        [lambda: gym.make(envs.ENV_ID, **GT_KW) for _ in seeds],
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )
    obs, _ = vec.reset(seed=seeds)
    rewards, grids = [], []
    for a in actions:
        obs, r, term, trunc, _ = vec.step(a)
        rewards.append(r)
        grids.append(obs["grid"].reshape(len(seeds), -1).sum(axis=1))
    vec.close()
    serial = _serial(seeds, actions)
    for i in range(len(seeds)):
        np.testing.assert_array_equal(np.array(rewards)[:, i], serial[i][0])


def test_sb3_subproc_vec_env_runs():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    vec = SubprocVecEnv([make_env_fn(GT_KW, 0, i) for i in range(2)])
    obs = vec.reset()
    assert obs["grid"].shape == (2, 4, 64, 64)
    for _ in range(10):
        obs, rewards, dones, infos = vec.step(np.zeros((2, 2), np.float32))
    assert np.all(np.isfinite(rewards)) and "reward_progress" in infos[0]
    vec.close()


@pytest.mark.slow
def test_four_async_envs_a_thousand_steps_match_serial():
    seeds = [10, 11, 12, 13]
    steps = 1000  # two time-limit autoresets per env and more where an episode ends early
    actions = _actions(len(seeds), steps, seed=1)
    vec = gym.vector.AsyncVectorEnv(
        [lambda: gym.make(envs.ENV_ID, max_episode_steps=400, **GT_KW) for _ in seeds],
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )
    vec.reset(seed=seeds)
    rewards = []
    for a in actions:
        _, r, _, _, _ = vec.step(a)
        rewards.append(r)
    vec.close()
    rewards = np.array(rewards)
    # Serial reference with the same seeds, time limit and same-step autoreset.
    for i, seed in enumerate(seeds):
        env = gym.make(envs.ENV_ID, max_episode_steps=400, **GT_KW)
        env.reset(seed=seed)
        ref = []
        for a in actions[:, i]:
            _, r, term, trunc, _ = env.step(a)
            ref.append(r)
            if term or trunc:
                env.reset()
        np.testing.assert_array_equal(rewards[:, i], ref)
