"""PPO training on ``OffRoadNav-v0`` (stable-baselines3, ``MultiInputPolicy``).

The recipe is a :class:`~offroad.envs.hparams.PPOHyperparams` (a YAML file with
``offroad train --hparams``). The curriculum starts with near goals and widens the goal
distance linearly to the env's full range over the first ``curriculum_fraction`` of
training. Training worlds come from :data:`~offroad.envs.hparams.TRAIN_SEEDS`,
evaluation worlds from the disjoint :data:`~offroad.envs.hparams.EVAL_SEEDS`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from offroad.envs.hparams import TRAIN_SEEDS, PPOHyperparams
from offroad.envs.policy_io import PolicySettings, export_policy, write_policy_settings
from offroad.envs.train_callbacks import curriculum_distance, make_callbacks

__all__ = [
    "TrainingSeeds",
    "curriculum_distance",
    "evaluate",
    "full_goal_distance",
    "make_env_fn",
    "train_ppo",
]


class TrainingSeeds(gym.Wrapper):
    """Every new world is the world of the next seed of this env's share of
    :data:`~offroad.envs.hparams.TRAIN_SEEDS`: env ``rank`` of ``n_envs`` takes seeds
    ``start + offset + rank + k * n_envs`` (k = 0, 1, ...), wrapping inside the range, so
    no training world is an evaluation world and no two envs share one.

    With the env's ``episodes_per_world`` = m > 1, a seed is passed every m-th reset
    only; the resets between keep the world and draw a new mission in it (from the env's
    generator, seeded by the world's reset, so the sequence is still fixed by the seeds).
    """

    def __init__(self, env: gym.Env, rank: int, n_envs: int, offset: int = 0) -> None:
        super().__init__(env)
        if not (0 <= rank < n_envs):
            raise ValueError(f"rank must be in [0, n_envs), got rank {rank}, n_envs {n_envs}")
        self.rank, self.n_envs, self.offset = int(rank), int(n_envs), int(offset)
        self.episodes = 0
        self.per_world = int(getattr(env.unwrapped, "episodes_per_world", 1))

    def next_seed(self) -> int:
        """The world seed of the next new world."""
        k = self.offset + self.rank + (self.episodes // self.per_world) * self.n_envs
        return TRAIN_SEEDS.start + k % len(TRAIN_SEEDS)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        world_seed = self.next_seed() if self.episodes % self.per_world == 0 else None
        self.episodes += 1
        return self.env.reset(seed=world_seed, options=options)


def make_env_fn(
    env_kwargs: dict[str, Any], seed: int, rank: int, n_envs: int | None = None
) -> Callable:
    """A picklable factory for vector envs: env ``rank`` draws its worlds from its share
    of the training seeds (:class:`TrainingSeeds`, offset ``seed``)."""

    def _make():
        from offroad import envs  # noqa: F401  (registers the id)

        env = TrainingSeeds(
            gym.make(envs.ENV_ID, **env_kwargs), rank, n_envs or rank + 1, offset=seed
        )
        env.reset()
        return env

    return _make


def vec_env_kind(vec_env: str, n_envs: int, observation_mode: str = "online") -> str:
    """``dummy``, ``threaded``, ``subproc`` or ``batched`` for a recipe's ``vec_env``.

    ``auto`` is ``dummy`` in ``ground_truth`` mode, where an env step (about 0.5 ms, most
    of it physics) is too cheap to pay for a process hop and releases the GIL only in
    ``mj_step`` calls of about 70 us, too short for threads to gain, and ``batched`` in
    the modes that cast the LiDAR and map each step (all measured by
    ``bench/bench_train.py``); one env is always ``dummy``.
    """
    if n_envs <= 1:
        return "dummy"
    if vec_env == "auto":
        return "dummy" if observation_mode == "ground_truth" else "batched"
    return vec_env


def make_vec_env(fns: list[Callable], kind: str):
    """The vector env of ``kind`` (see :func:`vec_env_kind`) over env factories: ``dummy``
    and ``threaded`` are :class:`~offroad.envs.vec_env.InProcessVecEnv` (one thread, or
    one per core)."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from offroad.envs.vec_env import BatchedSubprocVecEnv, InProcessVecEnv

    if kind == "subproc":
        return SubprocVecEnv(fns)
    if kind == "batched":
        return BatchedSubprocVecEnv(fns)
    return InProcessVecEnv(fns, n_threads=None if kind == "threaded" else 1)


def usable_cores() -> int:
    """The cores this process may run on."""
    import os

    affinity = getattr(os, "sched_getaffinity", None)
    return len(affinity(0)) if affinity else os.cpu_count() or 1


def full_goal_distance(env_kwargs: dict[str, Any]) -> tuple[float, float]:
    """The env's goal-distance range for these keyword arguments."""
    full = env_kwargs.get("goal_distance")
    if full is None:
        from offroad.envs.offroad_nav import default_env_world, default_goal_distance

        world = env_kwargs.get("world_config") or default_env_world()
        full = default_goal_distance(world.terrain.size)
    return tuple(float(v) for v in full)


def train_ppo(
    *,
    out: str | Path,
    hparams: PPOHyperparams | None = None,
    env_kwargs: dict[str, Any] | None = None,
    seed: int = 0,
    progress_bar: bool = True,
    **overrides: Any,
):
    """Train PPO and save ``out/model.zip``; checkpoints in ``out/checkpoints``, the
    evaluation files of :mod:`offroad.envs.train_callbacks` (``eval.csv``,
    ``learning_curve.png``, ``best_model.zip``) and ``policy.zip``, the best model in a
    small file for driving (:func:`~offroad.envs.policy_io.export_policy`). All three
    hold the env settings they were trained for
    (:class:`~offroad.envs.policy_io.PolicySettings`).

    Args:
        out: Output folder.
        hparams: The recipe (default: :class:`PPOHyperparams`'s defaults).
        env_kwargs: ``OffRoadNav-v0`` keyword arguments.
        seed: Seed of the policy and offset into the training world seeds.
        progress_bar: Show env steps and steps/s.
        overrides: ``PPOHyperparams`` fields to change (validated).

    Returns:
        The trained model.
    """
    from stable_baselines3 import PPO

    hp = hparams or PPOHyperparams()
    if overrides:
        hp = PPOHyperparams.from_mapping({**hp.model_dump(), **overrides}, "train_ppo")
    if hp.mmap_threshold_mb is not None:
        from offroad.envs.allocator import set_mmap_threshold

        set_mmap_threshold(hp.mmap_threshold_mb << 20)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = dict(env_kwargs or {})
    if hp.max_episode_steps is not None:
        env_kwargs["max_episode_steps"] = hp.max_episode_steps
    train_kwargs = {**env_kwargs, "episodes_per_world": hp.episodes_per_world}
    fns = [make_env_fn(train_kwargs, seed, i, hp.n_envs) for i in range(hp.n_envs)]
    mode = env_kwargs.get("observation_mode", "online")
    vec = make_vec_env(fns, vec_env_kind(hp.vec_env, hp.n_envs, mode))
    cur = None
    if hp.curriculum:
        cur = (hp.curriculum_start, full_goal_distance(env_kwargs), hp.curriculum_fraction)
    if hp.torch_threads is not None:
        import torch

        torch.set_num_threads(hp.torch_threads)
    from offroad.envs.policies import policy_kwargs

    model = PPO(
        "MultiInputPolicy",
        vec,
        policy_kwargs=policy_kwargs(hp.features_extractor),
        n_steps=hp.n_steps,
        batch_size=hp.batch_size,
        n_epochs=hp.n_epochs,
        learning_rate=hp.learning_rate,
        gamma=hp.gamma,
        gae_lambda=hp.gae_lambda,
        clip_range=hp.clip_range,
        ent_coef=hp.ent_coef,
        vf_coef=hp.vf_coef,
        max_grad_norm=hp.max_grad_norm,
        seed=seed,
        device="cpu",
        verbose=0,
        tensorboard_log=str(out / "tensorboard") if _has_tensorboard() else None,
    )
    if not _has_tensorboard():
        from stable_baselines3.common.logger import Logger

        # SB3's default logger would make an empty folder under the system's temp dir
        model.set_logger(Logger(folder=None, output_formats=[]))

    def eval_env():
        from offroad import envs  # noqa: F401  (registers the id)

        return gym.make(envs.ENV_ID, **env_kwargs)

    settings = PolicySettings(
        observation_mode=mode,
        world=_world_json(env_kwargs.get("world_config")),
        goal_distance=full_goal_distance(env_kwargs),
        max_episode_steps=env_kwargs.get("max_episode_steps"),
        features_extractor=hp.features_extractor,
    )

    def stamp(path: Path) -> None:
        trained = settings.model_copy(update={"trained_steps": int(model.num_timesteps)})
        write_policy_settings(path, trained)

    callbacks = make_callbacks(
        total=hp.timesteps,
        out=out,
        checkpoint_every=hp.checkpoint_every,
        n_envs=hp.n_envs,
        curriculum=cur,
        progress_bar=progress_bar,
        eval_env_fn=eval_env,
        eval_every=hp.eval_every,
        eval_episodes=hp.eval_episodes,
        on_save=stamp,
        time_limit_s=hp.time_limit_s,
    )
    try:
        model.learn(total_timesteps=hp.timesteps, callback=callbacks)
        model.save(out / "model.zip")
        stamp(out / "model.zip")
        best = out / "best_model.zip"
        export_policy(best, out / "policy.zip", vec.observation_space, vec.action_space)
    finally:
        vec.close()
    return model


def _world_json(world) -> dict:
    """A world config (``WorldConfig``, a dict or None: the default world) as JSON."""
    if world is None:
        return {}
    if isinstance(world, dict):
        return world
    return world.model_dump(mode="json")


def _has_tensorboard() -> bool:
    import importlib.util

    return importlib.util.find_spec("tensorboard") is not None


def evaluate(
    env, driver, episodes: int, seed: int = 0, progress: bool = False, at_end=None
) -> list[dict]:
    """Run ``episodes`` closed-loop episodes; one metrics dict per episode.

    Metrics: success, SPL (success weighted by shortest-path length over the path driven),
    time [s], collisions (steps in contact), peak roll and pitch [deg], path length [m],
    final distance [m], the
    driver's status (``reached`` on success) and the end cause
    (:class:`~offroad.envs.outcome.EndCause`). ``at_end(env, tally)``, if given, is
    called as each episode ends and returns more metrics for its row.
    """
    from tqdm import tqdm

    from offroad.envs.outcome import EpisodeTally, row_status

    rows = []
    for ep in tqdm(range(episodes), disable=not progress, desc="episodes"):
        obs, info = env.reset(seed=seed + ep)
        driver.reset()
        shortest = env.unwrapped.shortest_path_length()
        tally = EpisodeTally(info)
        ended = False
        while not ended:
            obs, _, terminated, truncated, info = env.step(driver.act(obs, info))
            ended = tally.step(terminated, truncated, info, getattr(driver, "status", None))
        rows.append(
            {
                "episode": ep,
                "seed": seed + ep,
                "success": tally.success,
                "spl": tally.spl(shortest),
                "time": float(info["time"]),
                "collisions": tally.collision_steps,
                "max_roll_deg": tally.max_roll_deg,
                "max_pitch_deg": tally.max_pitch_deg,
                "path_length": tally.path_length,
                "shortest_path": float(shortest),
                "final_distance": float(info.get("distance_to_goal", np.nan)),
                "status": row_status(tally.success, getattr(driver, "status", None)),
                "end_cause": str(tally.cause),
                **(at_end(env, tally) if at_end is not None else {}),
            }
        )
    return rows
