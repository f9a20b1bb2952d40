"""Reward terms of ``OffRoadNav-v0``: named functions, weighted by name.

As in highway-env's ``_rewards()``, the reward is the weighted sum of named terms, and
each weighted term is reported in ``info`` as ``reward_<name>``. A term is a function of
one :class:`StepOutcome`, registered in :data:`REWARD_TERMS`; its weight is the field of
the same name in :class:`RewardConfig`. Adding a term is one function and one weight::

    def tilt(o: StepOutcome) -> float:
        return abs(o.pitch)                      # radians

    REWARD_TERMS["tilt"] = tilt

    class MyRewards(RewardConfig):
        tilt: float = -0.1                      # per radian of pitch, per step

    env = gym.make("OffRoadNav-v0", rewards=MyRewards())

A weight of 0 keeps the term in ``info`` (as 0) and out of the reward.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pydantic import Field, model_validator

from offroad.mapping.config_base import Section

Weight = float


@dataclass(frozen=True)
class StepOutcome:
    """What one control step did, as the reward terms see it.

    Attributes:
        prev_distance: Distance to the goal before the step, metres.
        distance: Distance to the goal after the step, metres.
        reached_goal: Within the goal tolerance after the step.
        touching_obstacle: A wheel or the body touches a rock or trunk.
        rolled_over: ``|roll|`` or ``|pitch|`` past the robot's roll-over limit.
        roll: Roll after the step, radians (FLU).
        pitch: Pitch after the step, radians (FLU).
        dt: Control step, seconds.
    """

    prev_distance: float
    distance: float
    reached_goal: bool
    touching_obstacle: bool
    rolled_over: bool
    roll: float
    pitch: float
    dt: float


def progress(o: StepOutcome) -> float:
    """Decrease of the goal distance over the step, metres (negative when moving away)."""
    return o.prev_distance - o.distance


def goal_reached(o: StepOutcome) -> float:
    """1 on the step that reaches the goal."""
    return float(o.reached_goal)


def collision(o: StepOutcome) -> float:
    """1 on every step touching a rock or a trunk."""
    return float(o.touching_obstacle)


def rollover(o: StepOutcome) -> float:
    """1 on the step that rolls the robot over."""
    return float(o.rolled_over)


def time_step(o: StepOutcome) -> float:
    """1 on every step."""
    return 1.0


REWARD_TERMS: dict[str, Callable[[StepOutcome], float]] = {
    "progress": progress,
    "goal": goal_reached,
    "collision": collision,
    "rollover": rollover,
    "time": time_step,
}
"""Name -> unweighted term; each name has a weight of the same name in RewardConfig."""


class RewardConfig(Section):
    """Weights of the reward terms, by name (reward = sum of weight x term)."""

    progress: Weight = Field(1.0, allow_inf_nan=False, description="per metre of progress")
    goal: Weight = Field(10.0, allow_inf_nan=False, description="once, at the goal")
    collision: Weight = Field(-0.5, allow_inf_nan=False, description="per step in contact")
    rollover: Weight = Field(-10.0, allow_inf_nan=False, description="once, when rolled over")
    time: Weight = Field(-0.01, allow_inf_nan=False, description="per step")

    @model_validator(mode="after")
    def _every_weight_has_a_term(self) -> RewardConfig:
        missing = sorted(set(type(self).model_fields) - set(REWARD_TERMS))
        if missing:
            raise ValueError(f"reward weights without a term in REWARD_TERMS: {missing}")
        return self

    def terms(self, outcome: StepOutcome) -> dict[str, float]:
        """Weighted terms as ``{"reward_<name>": weight * term(outcome)}``, in field order."""
        return {
            f"reward_{name}": getattr(self, name) * REWARD_TERMS[name](outcome)
            for name in type(self).model_fields
        }

    def zero(self) -> dict[str, float]:
        """Every ``reward_<name>`` key at 0 (reset's and unstable steps' info)."""
        return {f"reward_{name}": 0.0 for name in type(self).model_fields}


def reward_keys(config: RewardConfig | None = None) -> tuple[str, ...]:
    """The ``info`` keys of the weighted terms, in order."""
    return tuple((config or RewardConfig()).zero())
