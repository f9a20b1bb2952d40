"""Where PPO training time goes, and what each throughput lever changes (not in CI).

Run: ``python bench/bench_train.py [--steps 4096] [--mode ground_truth]
[--levers baseline compact ...]`` (prints Markdown). Every configuration trains PPO for
``--steps`` env steps on the ``bench/bench_rl.py`` task (40 m world, goals 8-15 m,
300-step episodes) in this one run, side by side, and reports:

* env steps/s over the whole run, updates included (the throughput target's figure);
* the share of the wall time in env steps, in env resets (each builds a world and its
  ground-truth maps), in the rest of the rollout (policy forward, observation transfer,
  the rollout buffer) and in the gradient epochs (the first reset, before the first
  rollout, and the set-up are in the wall time only).

Levers (each a change from ``baseline``, the first recipe: NatureCNN, ``n_steps`` 512,
``batch_size`` 64, 10 epochs, one env in this process, a world per episode, torch's
default threads):

| lever | change |
|---|---|
| ``compact`` | ``features_extractor: compact`` |
| ``big_batch`` | ``batch_size`` 256, ``n_epochs`` 4 |
| ``threads1`` | ``torch.set_num_threads(1)`` |
| ``subproc2`` | 2 envs in subprocesses (``SubprocVecEnv``) |
| ``dummy2`` | 2 envs in this process (``DummyVecEnv``) |
| ``all`` | ``compact`` + ``big_batch`` + ``subproc2`` + ``threads1`` |
| ``reuse10`` | ``episodes_per_world`` 10 (a new start and goal in the same world) |
| ``all_reuse10`` | ``all`` + ``reuse10`` |
| ``sub8`` | ``compact``, 8 subprocess envs, ``n_steps`` 256, ``batch_size`` 512, |
| | 4 epochs, ``reuse10`` |
| ``dummy8`` | ``sub8`` with the 8 envs in this process |
| ``batched8`` | ``sub8`` with the 8 envs in 2 workers of 4 (``BatchedSubprocVecEnv``, |
| | one per core): the default recipe today |

Env step and reset times are measured in the env's process (a wrapper), so with
subprocesses they overlap the main process's work and the shares add up to more than 1.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import gymnasium as gym

from offroad.envs.presets import SMALL_WORLD

ENV_KW = dict(
    world_config=SMALL_WORLD,
    goal_distance=(8.0, 15.0),
    max_episode_steps=300,
)

_ALL = {
    "features_extractor": "compact",
    "batch_size": 256,
    "n_epochs": 4,
    "n_envs": 2,
    "subprocess": True,
    "torch_threads": 1,
}
_EIGHT = {
    "features_extractor": "compact",
    "n_steps": 256,
    "batch_size": 512,
    "n_epochs": 4,
    "n_envs": 8,
    "episodes_per_world": 10,
}
LEVERS: dict[str, dict] = {
    "baseline": {},
    "compact": {"features_extractor": "compact"},
    "big_batch": {"batch_size": 256, "n_epochs": 4},
    "threads1": {"torch_threads": 1},
    "subproc2": {"n_envs": 2, "subprocess": True},
    "dummy2": {"n_envs": 2, "subprocess": False},
    "all": _ALL,
    "reuse10": {"episodes_per_world": 10},
    "all_reuse10": {**_ALL, "episodes_per_world": 10},
    "sub8": {**_EIGHT, "subprocess": True},
    "batched8": {**_EIGHT, "batched": True},
    "dummy8": _EIGHT,
}


class Timed(gym.Wrapper):
    """Wall time spent in ``step`` and ``reset``, seconds (read with ``get_wrapper_attr``)."""

    def __init__(self, env):
        super().__init__(env)
        self.step_s = self.reset_s = 0.0

    def reset(self, **kwargs):
        t = time.perf_counter()
        out = self.env.reset(**kwargs)
        self.reset_s += time.perf_counter() - t
        return out

    def step(self, action):
        t = time.perf_counter()
        out = self.env.step(action)
        self.step_s += time.perf_counter() - t
        return out

    def times(self) -> tuple[float, float]:
        return self.step_s, self.reset_s


def _make(mode: str, rank: int, n_envs: int, episodes_per_world: int = 1):
    def make():
        from offroad import envs  # noqa: F401  (registers the id)
        from offroad.envs.train import TrainingSeeds

        inner = gym.make(
            envs.ENV_ID,
            observation_mode=mode,
            episodes_per_world=episodes_per_world,
            **ENV_KW,
        )
        return TrainingSeeds(Timed(inner), rank, n_envs)

    return make


def measure(name: str, lever: dict, steps: int, mode: str) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from offroad.envs.policies import policy_kwargs
    from offroad.envs.vec_env import BatchedSubprocVecEnv

    n_envs = lever.get("n_envs", 1)
    threads = lever.get("torch_threads")
    before = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    per_world = lever.get("episodes_per_world", 1)
    fns = [_make(mode, i, n_envs, per_world) for i in range(n_envs)]
    if lever.get("batched"):
        vec = BatchedSubprocVecEnv(fns)
    else:
        vec = SubprocVecEnv(fns) if lever.get("subprocess") else DummyVecEnv(fns)
    model = PPO(
        "MultiInputPolicy",
        vec,
        n_steps=lever.get("n_steps", 512),
        batch_size=lever.get("batch_size", 64),
        n_epochs=lever.get("n_epochs", 10),
        policy_kwargs=policy_kwargs(lever.get("features_extractor", "nature")),
        seed=0,
        device="cpu",
        verbose=0,
    )
    phases = {"rollout": 0.0, "train": 0.0}
    collect, train = model.collect_rollouts, model.train

    def timed_collect(*a, **k):
        t = time.perf_counter()
        out = collect(*a, **k)
        phases["rollout"] += time.perf_counter() - t
        return out

    def timed_train(*a, **k):
        t = time.perf_counter()
        out = train(*a, **k)
        phases["train"] += time.perf_counter() - t
        return out

    model.collect_rollouts, model.train = timed_collect, timed_train
    from stable_baselines3.common.callbacks import BaseCallback

    class Start(BaseCallback):
        """The env times at the first rollout: the first reset is not a rollout's."""

        def _on_training_start(self) -> None:
            self.at_start = [tuple(v) for v in self.training_env.env_method("times")]

        def _on_step(self) -> bool:
            return True

    start = Start()
    with tempfile.TemporaryDirectory():
        t = time.perf_counter()
        model.learn(total_timesteps=steps, callback=start)
        wall = time.perf_counter() - t
    now = vec.env_method("times")
    step_s = sum(v[0] - s0[0] for v, s0 in zip(now, start.at_start, strict=True))
    reset_s = sum(v[1] - s0[1] for v, s0 in zip(now, start.at_start, strict=True))
    vec.close()
    torch.set_num_threads(before)
    trained = model.num_timesteps
    in_proc = not (lever.get("subprocess") or lever.get("batched"))
    rest = phases["rollout"] - (step_s + reset_s if in_proc else 0.0)
    return {
        "lever": name,
        "steps": trained,
        "steps_per_s": trained / wall,
        "wall": wall,
        "env_step": step_s / wall,
        "env_reset": reset_s / wall,
        "rollout_rest": max(rest, 0.0) / wall,
        "train": phases["train"] / wall,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=4096)
    parser.add_argument("--mode", default="ground_truth", choices=["ground_truth", "online"])
    parser.add_argument("--levers", nargs="+", default=list(LEVERS), choices=list(LEVERS))
    args = parser.parse_args()
    if args.steps < 512:
        parser.error(f"--steps must be >= 512 (one rollout), got {args.steps}")
    print(f"{os.cpu_count()} cores, {args.mode} mode, {args.steps} env steps per lever\n")
    warm = _make(args.mode, 0, 1)()  # compile the kernels before anything is timed
    warm.reset()
    for _ in range(20):
        warm.step(warm.action_space.sample())
    warm.close()
    print(
        "| lever | env steps | steps/s | wall [s] | env step | env reset | rest of rollout "
        "| gradient epochs |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name in args.levers:
        r = measure(name, LEVERS[name], args.steps, args.mode)
        print(
            f"| {r['lever']} | {r['steps']} | {r['steps_per_s']:.0f} | {r['wall']:.1f} | "
            f"{r['env_step']:.0%} | {r['env_reset']:.0%} | {r['rollout_rest']:.0%} | "
            f"{r['train']:.0%} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
