"""PPO training recipes: hyperparameters per task in a YAML file (RL-Zoo style).

``offroad train --hparams FILE`` reads one :class:`PPOHyperparams` section; every key is
optional, unknown keys and out-of-range values are errors naming the file and the key.
The shipped recipe is ``offroad/assets/hparams/ppo.yaml``.

World seeds: training episodes draw their worlds from :data:`TRAIN_SEEDS`, evaluation
(during training, ``offroad eval``, ``bench/bench_rl.py``) from :data:`EVAL_SEEDS`; the
two ranges are disjoint, so an evaluation world is never a training world.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from offroad.mapping.config_base import Section

TRAIN_SEEDS = range(0, 1_000_000)
"""World seeds of training episodes."""
EVAL_SEEDS = range(1_000_000, 1_100_000)
"""World seeds of held-out evaluation episodes (disjoint from :data:`TRAIN_SEEDS`)."""


class PPOHyperparams(Section):
    """One training recipe. The defaults are the fast CPU configuration measured by
    ``bench/bench_train.py`` (a compact CNN, 16 envs of 128 steps: 2048-sample rollouts
    in 512-sample minibatches, 4 epochs, 10 episodes per world, the heap setting).

    Attributes:
        timesteps: Env steps to train.
        n_envs: Parallel envs.
        n_steps: Rollout length per env, steps.
        batch_size: Minibatch size, samples.
        n_epochs: Gradient epochs per rollout.
        learning_rate: Adam step size.
        gamma: Discount.
        gae_lambda: GAE lambda.
        clip_range: PPO clip range.
        ent_coef: Entropy bonus weight.
        vf_coef: Value loss weight.
        max_grad_norm: Gradient clipping norm.
        curriculum: Near goals first (False: the full goal range from the start).
        curriculum_start: Goal-distance range at the start, metres.
        curriculum_fraction: Fraction of training over which the range widens to the
            env's full one.
        eval_every: Evaluate every this many env steps (0: only at the end).
        eval_episodes: Episodes per evaluation (the first of :data:`EVAL_SEEDS`).
        checkpoint_every: Save a checkpoint every this many env steps.
        max_episode_steps: Episode length, steps (None: the env's default).
        features_extractor: ``nature`` (SB3's NatureCNN) or ``compact``
            (:mod:`offroad.envs.policies`).
        torch_threads: Threads of torch in the training process (None: torch's default).
        time_limit_s: Stop training after this wall time, seconds (None: at
            ``timesteps``); the curriculum then widens by time or steps, whichever is
            further along.
        episodes_per_world: Episodes in a row on one training world, each with a new
            start and goal (the env's ``episodes_per_world``: 1 builds a world per
            episode; more skips most world builds, which cost about as much as a few
            hundred env steps each).
        vec_env: ``dummy`` (every env in the training process, stepped in turn),
            ``threaded`` (every env in the training process, a thread per core stepping
            its share), ``subproc`` (an env per subprocess), ``batched`` (a subprocess
            per core, each stepping its share of the envs) or ``auto``: see
            :func:`~offroad.envs.train.vec_env_kind` (:mod:`offroad.envs.vec_env`).
        mmap_threshold_mb: glibc's mmap threshold for the training process, MiB (None:
            glibc's default): blocks below it are reused from the heap instead of being
            mapped afresh (:mod:`offroad.envs.allocator`).
    """

    timesteps: int = Field(100_000, ge=1)
    n_envs: int = Field(16, ge=1, le=64)
    n_steps: int = Field(128, ge=2)
    batch_size: int = Field(512, ge=2)
    n_epochs: int = Field(4, ge=1)
    learning_rate: float = Field(3e-4, gt=0.0, allow_inf_nan=False)
    gamma: float = Field(0.99, gt=0.0, le=1.0)
    gae_lambda: float = Field(0.95, ge=0.0, le=1.0)
    clip_range: float = Field(0.2, gt=0.0, allow_inf_nan=False)
    ent_coef: float = Field(0.0, ge=0.0, allow_inf_nan=False)
    vf_coef: float = Field(0.5, ge=0.0, allow_inf_nan=False)
    max_grad_norm: float = Field(0.5, gt=0.0, allow_inf_nan=False)
    curriculum: bool = True
    curriculum_start: tuple[float, float] = (5.0, 10.0)
    curriculum_fraction: float = Field(0.5, ge=0.0, le=1.0)
    eval_every: int = Field(10_000, ge=0)
    eval_episodes: int = Field(10, ge=1, le=len(EVAL_SEEDS))
    checkpoint_every: int = Field(10_000, ge=1)
    max_episode_steps: int | None = Field(None, ge=1)
    features_extractor: Literal["nature", "compact"] = "compact"
    torch_threads: int | None = Field(None, ge=1, le=256)
    time_limit_s: float | None = Field(None, gt=0.0, allow_inf_nan=False)
    episodes_per_world: int = Field(10, ge=1, le=100_000)
    vec_env: Literal["auto", "dummy", "threaded", "subproc", "batched"] = "auto"
    mmap_threshold_mb: int | None = Field(1024, ge=1, le=1024)

    @model_validator(mode="after")
    def _consistent(self) -> PPOHyperparams:
        lo, hi = self.curriculum_start
        if not (0.0 < lo <= hi):
            raise ValueError(f"curriculum_start must be 0 < MIN <= MAX, got {[lo, hi]}")
        if self.batch_size > self.n_steps * self.n_envs:
            raise ValueError(
                f"batch_size ({self.batch_size}) must not exceed n_steps * n_envs "
                f"({self.n_steps * self.n_envs})"
            )
        return self
