import argparse
import csv
import io
import json

import numpy as np

from offroad.envs.cli import build_parser, main
from offroad.envs.demo import run_demo
from offroad.envs.offroad_nav import OffRoadNavEnv
from offroad.envs.outcome import EndCause
from offroad.envs.train import curriculum_distance, evaluate

from .conftest import SMALL_KW, fresh_python


def test_curriculum_widens_goal_distance():
    assert curriculum_distance(0.0, (5, 10), (30, 60), 0.5) == (5, 10)
    assert curriculum_distance(0.25, (5, 10), (30, 60), 0.5) == (17.5, 35.0)
    assert curriculum_distance(0.9, (5, 10), (30, 60), 0.5) == (30, 60)


_PPO_SMOKE = """
import json, sys
from pathlib import Path
from offroad.envs.cli import main
from offroad.envs.drivers import PolicyDriver
from offroad.envs.offroad_nav import OffRoadNavEnv
from offroad.sim.config import WorldConfig
world, out = sys.argv[1], Path(sys.argv[2])
code = main(["train", "--config", world, "--mode", "ground_truth", "--goal-distance", "10",
             "15", "--hparams", str(out / "ppo.yaml"), "--out", str(out)])
assert code == 0, code
env = OffRoadNavEnv(world_config=WorldConfig.from_yaml(world), observation_mode="ground_truth")
driver = PolicyDriver(out / "best_model.zip", env)
obs, info = env.reset(seed=0)
a = driver.act(obs, info)
same = bool((PolicyDriver(out / "policy.zip", env).act(obs, info) == a).all())
env.step(a)
# eval without --mode, --config or --goal-distance: the env the policy was trained for
ev = main(["eval", "--model", str(out / "best_model.zip"), "--episodes", "1",
           "--out", str(out / "eval")])
wrong = main(["eval", "--model", str(out / "model.zip"), "--mode", "online",
              "--out", str(out / "eval2")])
# a wall-time limit stops training early, and the run still evaluates and saves
from offroad.envs.hparams import PPOHyperparams
from offroad.envs.train import train_ppo
hp = PPOHyperparams.from_yaml(out / "ppo.yaml").model_copy(
    update={"timesteps": 1_000_000, "time_limit_s": 2.0, "eval_every": 0})
timed = train_ppo(out=out / "timed", hparams=hp, progress_bar=False,
                  env_kwargs={"world_config": env.world_config, "observation_mode": "ground_truth"})
print(json.dumps({"action": [float(v) for v in a], "eval": ev, "wrong_mode": wrong,
                  "timed_steps": int(timed.num_timesteps), "same_action": same}))
"""

# 200 steps in rollouts of 128: SB3 trains 256, the bar must stop at 200
_RECIPE = """
timesteps: 200
n_envs: 1
n_steps: 128
batch_size: 64
n_epochs: 1
eval_every: 100
eval_episodes: 1
checkpoint_every: 128
max_episode_steps: 60
"""


def test_ppo_train_from_a_recipe_evaluates_checkpoints_and_drives(tmp_path):
    import yaml

    from offroad.envs.presets import SMALL_WORLD

    world = tmp_path / "world.yaml"
    world.write_text(yaml.safe_dump(SMALL_WORLD.model_dump(mode="json")))
    (tmp_path / "ppo.yaml").write_text(_RECIPE)
    proc = fresh_python(_PPO_SMOKE, world, tmp_path)
    assert (tmp_path / "model.zip").exists() and (tmp_path / "best_model.zip").exists()
    # policy.zip: the best model without the optimizer's moments or the last rollout
    import zipfile

    with zipfile.ZipFile(tmp_path / "policy.zip") as z:
        assert z.getinfo("policy.optimizer.pth").file_size < 16_384  # no Adam moments
        assert json.loads(z.read("data"))["_last_obs"] is None
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("ppo_*_steps.zip")) == [
        "ppo_128_steps.zip",
        "ppo_256_steps.zip",
    ]
    with open(tmp_path / "eval.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    # evaluated every 100 env steps, and at the end (SB3 trains whole rollouts: 256)
    assert [int(r["env_steps"]) for r in rows] == [100, 200, 256]
    assert all(0.0 <= float(r["success"]) <= 1.0 for r in rows)
    assert float(rows[2]["wall_s"]) > float(rows[1]["wall_s"]) > float(rows[0]["wall_s"]) > 0
    assert (tmp_path / "learning_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"learning curve: {tmp_path}/learning_curve.png" in proc.stdout
    lines = proc.stderr.replace("\r", "\n").splitlines()
    bars = [line for line in lines if line.startswith("ppo:") and "/200" in line]
    assert bars and "200/200" in bars[-1] and "256/200" not in proc.stderr
    said = json.loads(proc.stdout.strip().splitlines()[-1])
    a = np.array(said["action"])
    assert a.shape == (2,) and np.all(np.abs(a) <= 1.0)
    # the models record what they were trained for, and eval uses it
    from offroad.envs.policy_io import read_policy_settings

    trained = read_policy_settings(tmp_path / "model.zip")
    assert trained.observation_mode == "ground_truth" and trained.max_episode_steps == 60
    assert trained.goal_distance == (10.0, 15.0) and trained.trained_steps == 256
    assert trained.world == SMALL_WORLD.model_dump(mode="json")
    assert read_policy_settings(tmp_path / "best_model.zip").observation_mode == "ground_truth"
    assert said["eval"] == 0
    with open(tmp_path / "eval" / "results.jsonl") as f:
        (row,) = [json.loads(line) for line in f]
    assert row["spec"]["mode"] == "ground_truth" and row["spec"]["seed"] == 1_000_000
    assert row["spec"]["env"] == {"goal_distance": [10.0, 15.0], "max_episode_steps": 60}
    assert row["metrics"]["time"] <= 6.0 + 1e-9  # 60 steps of 0.1 s at most
    assert said["wrong_mode"] == 2
    assert said["same_action"]  # policy.zip drives as best_model.zip does
    assert 0 < said["timed_steps"] < 1_000_000  # stopped by time_limit_s
    assert (tmp_path / "timed" / "model.zip").exists() and (
        tmp_path / "timed" / "eval.csv"
    ).exists()
    assert "was trained in ground_truth mode" in proc.stderr


def test_training_and_evaluation_worlds_never_overlap():
    from offroad.envs.hparams import EVAL_SEEDS, TRAIN_SEEDS
    from offroad.envs.train import TrainingSeeds

    assert TRAIN_SEEDS.stop <= EVAL_SEEDS.start or EVAL_SEEDS.stop <= TRAIN_SEEDS.start
    assert build_parser().parse_args(["eval", "--model", "m.zip"]).seed == EVAL_SEEDS.start

    class Recorder:
        def __init__(self):
            self.seeds = []

        def reset(self, *, seed=None, options=None):
            self.seeds.append(seed)
            return None, {}

    n_envs, seen = 3, []
    for rank in range(n_envs):
        inner = Recorder()
        wrapped = TrainingSeeds.__new__(TrainingSeeds)  # no gym.Env checks for the stub
        wrapped.env, wrapped.rank, wrapped.n_envs, wrapped.offset = inner, rank, n_envs, 7
        wrapped.episodes, wrapped.per_world = 0, 1
        for _ in range(50):
            wrapped.reset(seed=123)  # a seed from outside is not used
        seen.append(inner.seeds)
    flat = [s for seeds in seen for s in seeds]
    assert len(set(flat)) == len(flat)  # no two envs, no two episodes share a world
    assert all(s in TRAIN_SEEDS and s not in EVAL_SEEDS for s in flat)
    wrapped.episodes = len(TRAIN_SEEDS)  # wraps inside the range
    assert wrapped.next_seed() in TRAIN_SEEDS


def test_bad_recipes_name_the_file_and_key(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("n_steps: 64\nn_envs: 2\nbatch_size: 512\n")
    assert main(["train", "--hparams", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "batch_size (512) must not exceed" in err
    bad.write_text("learning_rte: 0.1\n")
    assert main(["train", "--hparams", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "learning_rte" in capsys.readouterr().err
    bad.write_text("mmap_threshold_mb: 0\n")
    assert main(["train", "--hparams", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "mmap_threshold_mb" in capsys.readouterr().err
    bad.write_text("vec_env: threads\n")
    assert main(["train", "--hparams", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "vec_env" in err and "threads" in err


def test_evaluate_reports_metrics():
    env = OffRoadNavEnv(observation_mode="ground_truth", **SMALL_KW)
    from offroad.envs.drivers import PlannerDriver

    rows = evaluate(env, PlannerDriver(env), episodes=1, seed=2)
    (row,) = rows
    assert row["success"] and 0.5 < row["spl"] <= 1.0
    assert row["path_length"] >= 0.9 * row["shortest_path"]
    assert row["status"] == "reached" and row["end_cause"] == "goal"


def test_demo_end_to_end_writes_its_files(tmp_path):
    lines = []
    metrics = run_demo(
        seed=2, out=tmp_path, max_steps=30, frame_every=10, env_kwargs=SMALL_KW, log=lines.append
    )
    for name in (
        "episode.gif",
        "occupancy.png",
        "traversability.png",
        "semantic_bev.png",
        "metrics.json",
    ):
        assert (tmp_path / name).stat().st_size > 0
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["steps"] == metrics["steps"] <= 30
    # 30 steps (3 s) cannot reach a goal 10-15 m away: the step budget ran out
    assert saved["end_cause"] == "time_limit" and not saved["success"]
    assert saved["driver_status"] not in ("", "reached")
    assert any("wrote" in line for line in lines)


def test_cli_run_writes_tables(tmp_path, capsys, monkeypatch):
    import yaml

    cfg = tmp_path / "world.yaml"
    cfg.write_text(yaml.safe_dump(SMALL_KW["world_config"].model_dump(mode="json")))
    rc = main(
        [
            "run",
            "--driver",
            "random",
            "--episodes",
            "1",
            "--mode",
            "ground_truth",
            "--config",
            str(cfg),
            "--goal-distance",
            "10",
            "15",
            "--out",
            str(tmp_path),
        ]
    )
    assert rc == 0
    assert (tmp_path / "metrics.csv").read_text().startswith("episode,")
    assert "| episodes | success |" in (tmp_path / "metrics.md").read_text()
    (row,) = list(csv.DictReader(io.StringIO((tmp_path / "metrics.csv").read_text())))
    assert row["status"] in ("driving", "reached")  # random drivers have a status too
    assert row["end_cause"] in {c.value for c in EndCause}


def test_cli_help_documents_every_option():
    parser = build_parser()
    assert "`" not in parser.format_help()
    commands = parser._subparsers._group_actions[0].choices
    for name, sub in commands.items():
        assert "`" not in sub.format_help(), name
        formatter = sub._get_formatter()
        for action in sub._actions:
            if action.dest == "help":
                continue
            where = f"offroad {name} {'/'.join(action.option_strings) or action.dest}"
            assert action.help, where
            if action.option_strings and action.default not in (None, False, argparse.SUPPRESS):
                assert "%(default)" in formatter._get_help_string(action), where
    driver = next(a for a in commands["run"]._actions if a.dest == "driver")
    assert "astar-occupancy" in driver.help


def test_cli_reports_bad_config_cleanly(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("terrain: {size: -1}\n")
    assert main(["snapshot", "--config", str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "terrain.size" in err and "-1" in err
