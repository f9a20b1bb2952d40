"""PPO training on ``OffRoadNav-v0`` (stable-baselines3, ``MultiInputPolicy``).

The curriculum starts with near goals and widens the goal distance linearly to the env's
full range over the first ``curriculum_fraction`` of training.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


def make_env_fn(env_kwargs: dict[str, Any], seed: int, rank: int) -> Callable:
    """A picklable factory for vector envs; env ``rank`` is seeded ``seed + rank``."""

    def _make():
        import gymnasium as gym

        from offroad import envs  # noqa: F401  (registers the id)

        env = gym.make(envs.ENV_ID, **env_kwargs)
        env.reset(seed=seed + rank)
        return env

    return _make


def curriculum_distance(
    progress: float, start: tuple[float, float], end: tuple[float, float], fraction: float
) -> tuple[float, float]:
    """Goal-distance range after ``progress`` (0..1) of training."""
    a = 1.0 if fraction <= 0 else min(1.0, progress / fraction)
    return (start[0] + a * (end[0] - start[0]), start[1] + a * (end[1] - start[1]))


def _callbacks(
    total: int,
    out: Path,
    checkpoint_every: int,
    n_envs: int,
    curriculum: tuple[tuple[float, float], tuple[float, float], float] | None,
    progress_bar: bool,
):
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback

    class Curriculum(BaseCallback):
        def _on_rollout_start(self) -> None:
            start, end, fraction = curriculum
            rng = curriculum_distance(self.num_timesteps / total, start, end, fraction)
            self.training_env.env_method("set_goal_distance", rng)

        def _on_step(self) -> bool:
            return True

    class Progress(BaseCallback):
        def _on_training_start(self) -> None:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="step", desc="ppo")

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    cbs = [
        CheckpointCallback(
            max(checkpoint_every // n_envs, 1), str(out / "checkpoints"), name_prefix="ppo"
        )
    ]
    if curriculum is not None:
        cbs.append(Curriculum())
    if progress_bar:
        cbs.append(Progress())
    return CallbackList(cbs)


def train_ppo(
    *,
    timesteps: int,
    out: str | Path,
    env_kwargs: dict[str, Any] | None = None,
    n_envs: int = 1,
    seed: int = 0,
    curriculum: bool = True,
    curriculum_start: tuple[float, float] = (5.0, 10.0),
    curriculum_fraction: float = 0.5,
    checkpoint_every: int = 10_000,
    n_steps: int = 512,
    batch_size: int = 64,
    learning_rate: float = 3e-4,
    progress_bar: bool = True,
    subprocess: bool = False,
):
    """Train PPO and save ``out/model.zip`` (plus checkpoints under ``out/checkpoints``).

    Returns:
        The trained model.
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if timesteps <= 0:
        raise ValueError(f"timesteps must be > 0, got {timesteps}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = dict(env_kwargs or {})
    fns = [make_env_fn(env_kwargs, seed, i) for i in range(n_envs)]
    vec = SubprocVecEnv(fns) if subprocess and n_envs > 1 else DummyVecEnv(fns)
    full = env_kwargs.get("goal_distance")
    if full is None:
        from offroad.envs.offroad_nav import default_env_world, default_goal_distance

        world = env_kwargs.get("world_config") or default_env_world()
        full = default_goal_distance(world.terrain.size)
    full = tuple(full)
    cur = (curriculum_start, full, curriculum_fraction) if curriculum else None
    model = PPO(
        "MultiInputPolicy",
        vec,
        n_steps=n_steps,
        batch_size=batch_size,
        learning_rate=learning_rate,
        seed=seed,
        device="cpu",
        verbose=0,
    )
    model.learn(
        total_timesteps=timesteps,
        callback=_callbacks(timesteps, out, checkpoint_every, n_envs, cur, progress_bar),
    )
    model.save(out / "model.zip")
    vec.close()
    return model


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
