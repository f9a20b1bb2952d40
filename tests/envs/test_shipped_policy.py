"""The PPO policy shipped in ``offroad/assets/policies`` drives better than chance.

Evaluated in a fresh interpreter (torch must not meet the native libraries the suite's
earlier tests loaded), on held-out world seeds, with the env settings the policy records.
"""

from __future__ import annotations

import json

import pytest

from offroad.envs import cli
from offroad.envs.hparams import EVAL_SEEDS, TRAIN_SEEDS
from offroad.envs.policy_io import SHIPPED_MODES, read_policy_settings, shipped_policy

from .conftest import fresh_python

EPISODES = 4
#: The shipped policy must succeed in at least this many more of the held-out episodes
#: (as a fraction) than RandomDriver does on the same worlds.
MARGIN = 0.3

_EVAL = r"""
import json, sys
import gymnasium as gym
from offroad import envs
from offroad.envs.drivers import RandomDriver, make_driver_by_name
from offroad.envs.policy_io import read_policy_settings, shipped_policy
from offroad.envs.train import evaluate
from offroad.sim.config import WorldConfig

episodes, seed, mode = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
trained = read_policy_settings(shipped_policy(mode))
env = gym.make(
    envs.ENV_ID,
    observation_mode=trained.observation_mode,
    world_config=WorldConfig.model_validate(trained.world),
    goal_distance=trained.goal_distance,
    max_episode_steps=trained.max_episode_steps,
)
said = {}
for name, driver in (("ppo", make_driver_by_name("ppo", env)), ("random", RandomDriver(0))):
    rows = evaluate(env, driver, episodes, seed=seed)
    said[name] = sum(r["success"] for r in rows) / episodes
print(json.dumps(said))
"""


@pytest.mark.parametrize("mode", SHIPPED_MODES)
def test_shipped_policy_records_its_env_and_beats_random_on_held_out_worlds(mode):
    path = shipped_policy(mode)
    assert path.stat().st_size < 3 * 2**20  # a small file
    trained = read_policy_settings(path)
    assert trained.observation_mode == mode and trained.trained_steps > 0
    assert trained.goal_distance is not None and trained.max_episode_steps is not None
    seed = EVAL_SEEDS.start + 500  # held out, and not the seeds evaluated during training
    assert seed not in TRAIN_SEEDS
    proc = fresh_python(_EVAL, EPISODES, seed, mode, timeout=600)
    said = json.loads(proc.stdout.strip().splitlines()[-1])
    assert said["ppo"] >= said["random"] + MARGIN, said


def test_a_mode_without_a_shipped_policy_is_a_one_line_error(tmp_path, capsys):
    missing = next(m for m in ("online", "lidar") if m not in SHIPPED_MODES)
    out = str(tmp_path / "out")
    assert cli.main(["run", "--driver", "ppo", "--mode", missing, "--out", out]) == 2
    err = capsys.readouterr().err.strip()
    assert f"mode {missing!r}: no policy ships for it" in err and "\n" not in err
    assert cli.main(["eval", "--mode", missing, "--out", out]) == 2
    assert f"mode {missing!r}: no policy ships for it" in capsys.readouterr().err
