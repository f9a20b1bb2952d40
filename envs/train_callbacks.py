"""What runs alongside PPO training: the curriculum, the progress bar, evaluation with its
learning curve and best model, checkpoints.

Evaluation plays ``episodes`` held-out episodes (the first world seeds of
:data:`~offroad.envs.hparams.EVAL_SEEDS`, the env's full goal range, the deterministic
policy) every ``every`` env steps and at the end, and writes:

- ``eval.csv``: one row per evaluation: env steps, wall time [s], success rate, SPL,
  collision steps per episode and episode length [steps];
- ``learning_curve.png``: success rate and SPL against env steps, wall time on the top
  axis;
- ``best_model.zip``: the model of the best evaluation (success, then SPL);
- TensorBoard scalars ``eval/*`` through SB3's logger, where ``tensorboard`` is installed.
"""

from __future__ import annotations

import csv
import io
import time
from pathlib import Path

import numpy as np

from offroad.envs.hparams import EVAL_SEEDS
from offroad.mapping.atomic import atomic_write_bytes

EVAL_COLUMNS = ("env_steps", "wall_s", "success", "spl", "collisions", "episode_steps")


def curriculum_distance(
    progress: float, start: tuple[float, float], end: tuple[float, float], fraction: float
) -> tuple[float, float]:
    """Goal-distance range after ``progress`` (0..1) of training."""
    a = 1.0 if fraction <= 0 else min(1.0, progress / fraction)
    return (start[0] + a * (end[0] - start[0]), start[1] + a * (end[1] - start[1]))


def learning_curve_png(rows: list[dict], title: str) -> bytes:
    """The learning curve of ``eval.csv`` rows (see the module)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([r["env_steps"] for r in rows], float)
    wall = np.array([r["wall_s"] for r in rows], float)
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    ax.plot(steps, [r["success"] for r in rows], "o-", color="#4c9f38", label="success rate")
    ax.plot(steps, [r["spl"] for r in rows], "s--", color="#3b6fb6", label="SPL")
    ax.set_xlabel("env steps")
    ax.set_ylabel(f"held-out evaluation ({rows[-1]['episodes']} episodes)")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    pad = 6.0
    if len(steps) > 1 and steps[-1] > steps[0] and wall[-1] > wall[0]:
        # wall time is close to linear in env steps: a fitted line labels the top axis
        slope, icept = np.polyfit(steps, wall, 1)
        if slope > 0:
            top = ax.secondary_xaxis(
                "top",
                functions=(lambda s: slope * s + icept, lambda w: (w - icept) / slope),
            )
            top.set_xlabel("wall time [s] (linear fit)")
            pad = 10.0
    ax.set_title(title, pad=pad)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def make_callbacks(
    *,
    total: int,
    out: Path,
    checkpoint_every: int,
    n_envs: int,
    curriculum: tuple[tuple[float, float], tuple[float, float], float] | None,
    progress_bar: bool,
    eval_env_fn,
    eval_every: int,
    eval_episodes: int,
    on_save=None,
    time_limit_s: float | None = None,
):
    """The SB3 ``CallbackList`` of a training run (see the module); ``on_save(path)`` is
    called after each ``best_model.zip`` is saved. With ``time_limit_s``, training stops
    at the first step past that wall time (seconds from the start of training), and the
    curriculum's progress is the larger of the steps' and the time's fraction."""
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback

    t_start = time.perf_counter()

    def time_fraction() -> float:
        """Wall time since the start over ``time_limit_s`` (0 without a limit)."""
        if time_limit_s is None:
            return 0.0
        return (time.perf_counter() - t_start) / time_limit_s

    class Curriculum(BaseCallback):
        """Widens the goal-distance range with training progress."""

        def _on_rollout_start(self) -> None:
            start, end, fraction = curriculum
            done = max(self.num_timesteps / total, time_fraction())
            rng = curriculum_distance(done, start, end, fraction)
            self.training_env.env_method("set_goal_distance", rng)

        def _on_step(self) -> bool:
            return True

    class WallClock(BaseCallback):
        """Stops training once ``time_limit_s`` has passed."""

        def _on_step(self) -> bool:
            return time_fraction() < 1.0

    class Progress(BaseCallback):
        """Env steps trained, exactly, never past ``total``; steps/s as the rate."""

        def _on_training_start(self) -> None:
            from tqdm import tqdm

            desc = "ppo" if time_limit_s is None else f"ppo (stops at {time_limit_s:.0f} s)"
            self.bar = tqdm(total=total, unit="step", desc=desc, smoothing=0.1)

        def _on_step(self) -> bool:
            n = min(self.num_timesteps, total) - self.bar.n
            if n > 0:
                self.bar.update(n)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    class Evaluation(BaseCallback):
        """Held-out evaluation, ``eval.csv``, the curve and ``best_model.zip``."""

        def _on_training_start(self) -> None:
            self.rows: list[dict] = []
            self.best: tuple[float, float] | None = None
            self.next = eval_every if eval_every > 0 else None
            self.t0 = time.perf_counter()
            self.env = None

        def _on_step(self) -> bool:
            if self.next is not None and self.num_timesteps >= self.next:
                self.evaluate()
                while self.next <= self.num_timesteps:
                    self.next += eval_every
            return True

        def _on_training_end(self) -> None:
            if not self.rows or self.rows[-1]["env_steps"] != self.num_timesteps:
                self.evaluate()
            if self.env is not None:
                self.env.close()

        def evaluate(self) -> None:
            from offroad.envs.drivers import PolicyDriver
            from offroad.envs.train import evaluate

            if self.env is None:
                self.env = eval_env_fn()
            results = evaluate(self.env, PolicyDriver(self.model), eval_episodes, EVAL_SEEDS.start)
            row = {
                "env_steps": int(self.num_timesteps),
                "wall_s": time.perf_counter() - self.t0,
                "success": float(np.mean([r["success"] for r in results])),
                "spl": float(np.mean([r["spl"] for r in results])),
                "collisions": float(np.mean([r["collisions"] for r in results])),
                "episode_steps": float(
                    np.mean([r["time"] for r in results]) / self.env.unwrapped.control_dt
                ),
                "episodes": len(results),
            }
            self.rows.append(row)
            for key in EVAL_COLUMNS[2:]:
                self.logger.record(f"eval/{key}", row[key])
            self.logger.dump(self.num_timesteps)
            score = (row["success"], row["spl"])
            if self.best is None or score > self.best:
                self.best = score
                self.model.save(out / "best_model.zip")
                if on_save is not None:
                    on_save(out / "best_model.zip")
            buf = io.StringIO()
            w = csv.DictWriter(buf, fieldnames=EVAL_COLUMNS, extrasaction="ignore")
            w.writeheader()
            w.writerows(self.rows)
            atomic_write_bytes(out / "eval.csv", buf.getvalue().encode())
            mode = self.env.unwrapped.observation_mode
            title = f"PPO, {mode} mode: held-out world seeds {EVAL_SEEDS.start} on"
            atomic_write_bytes(out / "learning_curve.png", learning_curve_png(self.rows, title))

    cbs = [
        CheckpointCallback(
            max(checkpoint_every // n_envs, 1), str(out / "checkpoints"), name_prefix="ppo"
        ),
        Evaluation(),
    ]
    if curriculum is not None:
        cbs.append(Curriculum())
    if time_limit_s is not None:
        cbs.append(WallClock())
    if progress_bar:
        cbs.append(Progress())
    return CallbackList(cbs)
