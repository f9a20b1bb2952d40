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
def test_four_async_envs_through_autoresets_match_serial():
    seeds = [10, 11, 12, 13]
    steps = 500  # two time-limit autoresets per env and more where an episode ends early
    actions = _actions(len(seeds), steps, seed=1)
    vec = gym.vector.AsyncVectorEnv(
        [lambda: gym.make(envs.ENV_ID, max_episode_steps=200, **GT_KW) for _ in seeds],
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
        env = gym.make(envs.ENV_ID, max_episode_steps=200, **GT_KW)
        env.reset(seed=seed)
        ref = []
        for a in actions[:, i]:
            _, r, term, trunc, _ = env.step(a)
            ref.append(r)
            if term or trunc:
                env.reset()
        np.testing.assert_array_equal(rewards[:, i], ref)


def _lockstep(vec, ref, seed, actions) -> int:
    """Seed, reset and step two vector envs alike, asserting the same observations,
    rewards, dones and infos (terminal observations included); the episode ends seen."""
    for v in (ref, vec):
        v.seed(seed)
    got, want = vec.reset(), ref.reset()
    assert all(np.array_equal(got[k], want[k]) for k in want)
    ends = 0
    for a in actions:
        (o1, r1, d1, i1), (o2, r2, d2, i2) = vec.step(a), ref.step(a)
        assert all(np.array_equal(o1[k], o2[k]) for k in o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for x, y in zip(i1, i2, strict=True):
            assert x.keys() == y.keys()
            assert all(np.array_equal(x[k], y[k]) for k in y if k != "terminal_observation")
            if "terminal_observation" in y:
                ends += 1
                t1, t2 = x["terminal_observation"], y["terminal_observation"]
                assert all(np.array_equal(t1[k], t2[k]) for k in t2)
    return ends


def test_batched_subproc_vec_env_matches_dummy_bit_for_bit():
    from pathlib import Path

    from stable_baselines3.common.vec_env import DummyVecEnv

    from offroad.envs.vec_env import BatchedSubprocVecEnv, split_evenly

    assert split_evenly(5, 2) == [range(0, 3), range(3, 5)]
    assert [len(r) for r in split_evenly(8, 3)] == [3, 3, 2]
    with pytest.raises(ValueError, match="parts"):
        split_evenly(2, 3)
    kw = dict(GT_KW, max_episode_steps=20, episodes_per_world=2)
    fns = [make_env_fn(kw, 3, i, 3) for i in range(3)]  # split 2 + 1 over 2 workers
    ref, vec = DummyVecEnv(fns), BatchedSubprocVecEnv(fns, n_workers=2)
    blocks = [b.name for b in vec._blocks]
    assert all(Path("/dev/shm", name).exists() for name in blocks)
    assert (
        _lockstep(vec, ref, 7, _actions(3, 45, seed=2)) >= 6
    )  # every env ended at least twice (20-step limit)
    assert vec.get_attr("episodes") == ref.get_attr("episodes")
    vec.env_method("set_goal_distance", (3.0, 6.0), indices=[1, 2])
    gd = vec.get_attr("goal_distance", indices=[0, 1, 2])
    assert gd[1] == gd[2] == (3.0, 6.0) and gd[0] != (3.0, 6.0)
    vec.close()
    ref.close()
    assert not any(Path("/dev/shm", name).exists() for name in blocks)


@pytest.mark.parametrize("n_threads", [1, 2])
def test_in_process_vec_env_matches_dummy_bit_for_bit(n_threads):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from offroad.envs.vec_env import InProcessVecEnv

    kw = dict(GT_KW, max_episode_steps=15, episodes_per_world=2)
    fns = [make_env_fn(kw, 5, i, 3) for i in range(3)]  # shares of 2 + 1 on 2 threads
    ref, vec = DummyVecEnv(fns), InProcessVecEnv(fns, n_threads=n_threads)
    assert [len(s) for s in vec.shares] == ([3] if n_threads == 1 else [2, 1])
    assert (
        _lockstep(vec, ref, 9, _actions(3, 35, seed=4)) >= 6
    )  # every env ended at least twice (15-step limit)
    assert vec.reset_infos[0].keys() == ref.reset_infos[0].keys()
    vec.close()
    ref.close()


def test_in_process_vec_env_raises_an_env_error_after_every_share_has_stepped():
    from offroad.envs.vec_env import InProcessVecEnv

    class Fails(gym.Wrapper):
        def step(self, action):
            if action[0] > 0.5:
                raise RuntimeError("env 0 failed")
            return self.env.step(action)

    stepped = []

    class Counts(gym.Wrapper):
        def step(self, action):
            stepped.append(1)
            return self.env.step(action)

    def make(wrapper):
        return lambda: wrapper(gym.make(envs.ENV_ID, **GT_KW))

    vec = InProcessVecEnv([make(Fails), make(Counts)], n_threads=2)
    vec.reset()
    vec.step(np.zeros((2, 2), np.float32))
    with pytest.raises(RuntimeError, match="env 0 failed"):
        vec.step(np.array([[1.0, 0.0], [0.0, 0.0]], np.float32))
    assert len(stepped) == 2  # the other share finished its step before the error
    vec.close()
    with pytest.raises(ValueError, match="n_threads must be >= 1, got 0"):
        InProcessVecEnv([make(Counts)], n_threads=0)
