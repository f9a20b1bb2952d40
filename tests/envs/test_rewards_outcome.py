"""Reward terms weighted by name, and the end cause of every episode row."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from offroad.envs.outcome import EndCause, EpisodeTally, end_cause, row_status
from offroad.envs.rewards import REWARD_TERMS, RewardConfig, StepOutcome


def _outcome(**kw):
    base = dict(
        prev_distance=10.0,
        distance=9.5,
        reached_goal=False,
        touching_obstacle=False,
        rolled_over=False,
        roll=0.0,
        pitch=0.1,
        dt=0.1,
    )
    return StepOutcome(**{**base, **kw})


def test_terms_are_weighted_by_name():
    terms = RewardConfig(progress=2.0, time=-1.0).terms(_outcome(touching_obstacle=True))
    assert terms == {
        "reward_progress": pytest.approx(1.0),
        "reward_goal": 0.0,
        "reward_collision": -0.5,
        "reward_rollover": -0.0,
        "reward_time": -1.0,
    }


def test_bad_weights_name_the_field():
    with pytest.raises(ValueError, match="goal"):
        RewardConfig.from_mapping({"goal": "lots"}, "rewards")
    with pytest.raises(ValueError, match="bonus"):
        RewardConfig.from_mapping({"bonus": 1.0}, "rewards")
    with pytest.raises(ValueError, match="time"):
        RewardConfig(time=float("nan"))


def test_a_new_term_is_one_function_and_one_weight(monkeypatch, small_kw):
    monkeypatch.setitem(REWARD_TERMS, "tilt", lambda o: abs(o.pitch))

    class TiltRewards(RewardConfig):
        tilt: float = -2.0

    env = gym.make(
        "OffRoadNav-v0", observation_mode="ground_truth", rewards=TiltRewards(), **small_kw
    )
    _, info = env.reset(seed=3)
    assert info["reward_tilt"] == 0.0
    _, reward, *_, info = env.step(np.array([0.5, 0.0], np.float32))
    pitch = info["pose"][4]
    assert info["reward_tilt"] == pytest.approx(-2.0 * abs(pitch))
    assert reward == pytest.approx(sum(v for k, v in info.items() if k.startswith("reward_")))
    env.close()


def test_env_takes_rewards_as_a_dict(small_kw):
    env = gym.make(
        "OffRoadNav-v0", observation_mode="ground_truth", rewards={"time": -1.0}, **small_kw
    )
    env.reset(seed=0)
    *_, info = env.step(np.zeros(2, np.float32))
    assert info["reward_time"] == -1.0
    env.close()
    with pytest.raises(ValueError, match="rewards: tme"):
        gym.make("OffRoadNav-v0", rewards={"tme": -1.0}, **small_kw)


@pytest.mark.parametrize(
    ("flags", "info", "status", "cause"),
    [
        ((True, False), {"success": True}, "following path", EndCause.GOAL),
        ((True, False), {"rolled_over": True}, "driving", EndCause.ROLLED_OVER),
        ((True, False), {"off_map": True}, None, EndCause.OFF_MAP),
        ((False, True), {"sim_unstable": True}, "driving", EndCause.SIM_UNSTABLE),
        ((False, True), {}, "driving", EndCause.TIME_LIMIT),
        ((False, False), {}, "no_path", EndCause.NO_PATH),
        ((False, False), {}, "stuck", EndCause.STUCK),
        ((False, False), {}, "driving", None),
    ],
)
def test_end_cause(flags, info, status, cause):
    assert end_cause(*flags, info, status) == cause


def test_tally_and_row_status():
    pose = np.zeros(6)
    tally = EpisodeTally({"pose": pose})
    pose2 = np.array([3.0, 4.0, 0.0, 0.0, np.radians(12.0), 0.0])
    assert not tally.step(False, False, {"pose": pose2, "collision": True}, "driving")
    assert tally.path_length == pytest.approx(5.0) and tally.collision_steps == 1
    assert tally.max_tilt_deg == pytest.approx(12.0)
    tally.out_of_steps()
    assert tally.cause is EndCause.TIME_LIMIT and not tally.success
    assert row_status(True, "following path") == "reached"
    assert row_status(False, None) == "driving"
    assert row_status(False, "stuck") == "stuck"
