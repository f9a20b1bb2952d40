"""Where PPO training time goes, and what each throughput lever changes (not in CI).

Run: ``python bench/bench_train.py [--steps 4096] [--mode ground_truth]
[--levers baseline compact ...]`` (prints Markdown). Every configuration trains PPO for
``--steps`` env steps on the ``bench/bench_rl.py`` task (40 m world, goals 8-15 m,
300-step episodes) in this one run, side by side, and reports:

* env steps/s from the first rollout on, updates and later world builds included (the
  throughput target's figure: a long run's rate);
* the set-up before it: ``learn``'s first reset of every env, a world build each (a
  one-off, under a second per env);
* the share of the training time (from the first rollout on) in env steps, in env resets
  (each new world builds its ground-truth maps), in the rest of the rollout (policy
  forward, observation transfer, the rollout buffer) and in the gradient epochs.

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
| | one per core) |
| ``threaded8`` | ``sub8`` with the 8 envs in this process, a thread per core stepping |
| | 4 of them (``InProcessVecEnv``) |
| ``*_heap`` | that lever with glibc's mmap threshold at 1 GiB (``mmap_threshold_mb``), |
| | so large tensors are reused from the heap, not mapped afresh: |
| | ``threaded8_heap`` is the default recipe |

Each lever trains in a fresh process (glibc's heap settings are process-wide, and a
process's heap carries over from one lever to the next otherwise).

Env step and reset times are measured in the env's process (a wrapper), so with
subprocesses they overlap the main process's work and the shares add up to more than 1.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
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
    "inproc8": {**_EIGHT, "in_process": True},
    "threaded8": {**_EIGHT, "threaded": True},
}
LEVERS |= {
    f"{name}_heap": {**LEVERS[name], "mmap_threshold_mb": 1024}
    for name in ("dummy8", "inproc8", "batched8", "threaded8")
}
_SIXTEEN = {"n_envs": 16, "n_steps": 128}  # the same 2,048-step rollouts
LEVERS["inproc16_heap"] = {**LEVERS["inproc8_heap"], **_SIXTEEN}
LEVERS["batched16_heap"] = {**LEVERS["batched8_heap"], **_SIXTEEN}
LEVERS |= {
    f"{name}_t1": {**LEVERS[name], "torch_threads": 1}
    for name in ("batched8_heap", "threaded8_heap")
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

    from offroad.envs.allocator import set_mmap_threshold
    from offroad.envs.policies import policy_kwargs
    from offroad.envs.vec_env import BatchedSubprocVecEnv, InProcessVecEnv

    if lever.get("mmap_threshold_mb"):
        set_mmap_threshold(lever["mmap_threshold_mb"] << 20)
    n_envs = lever.get("n_envs", 1)
    threads = lever.get("torch_threads")
    before = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    per_world = lever.get("episodes_per_world", 1)
    fns = [_make(mode, i, n_envs, per_world) for i in range(n_envs)]
    if lever.get("batched"):
        vec = BatchedSubprocVecEnv(fns)
    elif lever.get("threaded") or lever.get("in_process"):
        vec = InProcessVecEnv(fns, n_threads=None if lever.get("threaded") else 1)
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
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            return True

    start = Start()
    with tempfile.TemporaryDirectory():
        t = time.perf_counter()
        model.learn(total_timesteps=steps, callback=start)
        end = time.perf_counter()
    setup, wall = start.t0 - t, end - start.t0
    now = vec.env_method("times")
    step_s = sum(v[0] - s0[0] for v, s0 in zip(now, start.at_start, strict=True))
    reset_s = sum(v[1] - s0[1] for v, s0 in zip(now, start.at_start, strict=True))
    vec.close()
    torch.set_num_threads(before)
    trained = model.num_timesteps
    in_proc = not (lever.get("subprocess") or lever.get("batched") or lever.get("threaded"))
    rest = phases["rollout"] - (step_s + reset_s if in_proc else 0.0)
    return {
        "lever": name,
        "steps": trained,
        "steps_per_s": trained / wall,
        "setup": setup,
        "wall": wall,
        "env_step": step_s / wall,
        "env_reset": reset_s / wall,
        "rollout_rest": max(rest, 0.0) / wall,
        "train": phases["train"] / wall,
    }


def _in_fresh_process(name: str, steps: int, mode: str) -> dict:
    """:func:`measure` of one lever in a new Python process (its result as JSON)."""
    cmd = [sys.executable, __file__, "--one", name, "--steps", str(steps), "--mode", mode]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"lever {name} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=4096)
    parser.add_argument("--mode", default="ground_truth", choices=["ground_truth", "online"])
    parser.add_argument("--levers", nargs="+", default=list(LEVERS), choices=list(LEVERS))
    parser.add_argument(
        "--rounds", type=int, default=1, help="runs per lever, interleaved; the best is shown"
    )
    parser.add_argument("--one", choices=list(LEVERS), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.steps < 512:
        parser.error(f"--steps must be >= 512 (one rollout), got {args.steps}")
    if args.rounds < 1:
        parser.error(f"--rounds must be >= 1, got {args.rounds}")
    if args.one:  # a child of the run below: one lever, its result as a JSON line
        print(json.dumps(measure(args.one, LEVERS[args.one], args.steps, args.mode)))
        return
    print(f"{os.cpu_count()} cores, {args.mode} mode, {args.steps} env steps per lever\n")
    warm = _make(args.mode, 0, 1)()  # compile the kernels before anything is timed
    warm.reset()
    for _ in range(20):
        warm.step(warm.action_space.sample())
    warm.close()
    runs: dict[str, list[dict]] = {name: [] for name in args.levers}
    for _ in range(args.rounds):  # interleaved: a drift of the machine hits all
        for name in args.levers:
            runs[name].append(_in_fresh_process(name, args.steps, args.mode))
    print(
        "| lever | env steps | steps/s | rounds' steps/s | first reset [s] | training [s] "
        "| env step | env reset | rest of rollout | gradient epochs |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for done in runs.values():
        r = max(done, key=lambda run: run["steps_per_s"])
        rates = [run["steps_per_s"] for run in done]
        spread = f"{min(rates):.0f}–{max(rates):.0f}"
        print(
            f"| {r['lever']} | {r['steps']} | {r['steps_per_s']:.0f} | {spread} | "
            f"{r['setup']:.1f} | {r['wall']:.1f} | "
            f"{r['env_step']:.0%} | {r['env_reset']:.0%} | {r['rollout_rest']:.0%} | "
            f"{r['train']:.0%} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
