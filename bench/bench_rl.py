"""RL benchmark (not in CI): PPO from its recipe vs the random and A* drivers.

Run: ``python bench/bench_rl.py [--modes ground_truth online] [--episodes 50]
[--backend ray] [--trained MODE=DIR ...] [--time-limit S]``.

The task: ``OffRoadNav-v0`` on the 40 m world (``offroad/assets/small_world.yaml``),
goals 8-15 m away, 300-step episodes. For each mode, PPO trains from that mode's recipe
(``offroad/assets/hparams/ppo_small_<mode>.yaml``: a wall-time limit, 30 minutes for
``ground_truth``, 60 for ``online``, evaluation included) exactly as
``offroad train --hparams ... --out DIR`` does; ``--trained MODE=DIR`` evaluates such a
``DIR`` instead of training again. Then PPO (``best_model.zip``, picked on the training
run's own evaluation seeds), ``random`` and ``astar`` drive the same held-out worlds:
seeds ``EVAL_SEEDS.start + 10000`` on, disjoint from the training worlds and from the
seeds that picked the best model. Prints one Markdown table: success rate, SPL, collision
steps and time per driver and mode, PPO's share of A*'s success, and the training env
steps, wall time and steps/s (updates and evaluation included).
"""

from __future__ import annotations

import argparse
import csv
import tempfile
import time
from pathlib import Path

from offroad.envs.hparams import EVAL_SEEDS
from offroad.envs.presets import SMALL_WORLD

GOALS = (8.0, 15.0)
EPISODE_STEPS = 300
#: Held-out bench worlds: after the seeds evaluated during training.
BENCH_SEED = EVAL_SEEDS.start + 10_000
RECIPES = Path(__file__).resolve().parents[1] / "assets" / "hparams"


def train(mode: str, out: Path, time_limit: float | None) -> Path:
    """Train PPO from the mode's recipe into ``out``; returns ``out``."""
    from offroad.envs.hparams import PPOHyperparams
    from offroad.envs.train import train_ppo

    hp = PPOHyperparams.from_yaml(RECIPES / f"ppo_small_{mode}.yaml")
    if time_limit is not None:
        hp = hp.model_copy(update={"time_limit_s": time_limit})
    env = dict(world_config=SMALL_WORLD, goal_distance=GOALS, observation_mode=mode)
    train_ppo(out=out, hparams=hp, env_kwargs=env, progress_bar=False)
    return out


def training_figures(out: Path) -> tuple[int, float]:
    """``(env steps, wall seconds)`` of a training run, from its last ``eval.csv`` row."""
    with open(out / "eval.csv", newline="") as f:
        last = list(csv.DictReader(f))[-1]
    return int(last["env_steps"]), float(last["wall_s"])


def evaluate(mode: str, driver: str, episodes: int, backend: str, out: str) -> list[dict]:
    """Metrics of ``driver`` on the held-out bench worlds, one dict per episode."""
    from offroad.envs.experiments import RunSpec, run_sweep

    world = SMALL_WORLD.model_dump(mode="json")
    env = {"goal_distance": list(GOALS), "max_episode_steps": EPISODE_STEPS}
    specs = [
        RunSpec(seed=BENCH_SEED + k, driver=driver, mode=mode, world=world, env=env)
        for k in range(episodes)
    ]
    done = run_sweep(specs, out, backend=backend)
    failed = [r for r in done if r["status"] != "ok"]
    if failed:
        raise SystemExit(f"{driver}: run {failed[0]['key']} failed: {failed[0]['error']}")
    return [r["metrics"] for r in done]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--modes", nargs="+", default=["ground_truth", "online"])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--backend", default="serial", choices=["ray", "serial"])
    parser.add_argument("--trained", nargs="*", default=[], metavar="MODE=DIR")
    parser.add_argument("--time-limit", type=float, default=None, help="seconds per training")
    args = parser.parse_args()
    trained = dict(item.split("=", 1) for item in args.trained)
    lines = []
    with tempfile.TemporaryDirectory() as tmp:
        for mode in args.modes:
            if mode in trained:
                out = Path(trained[mode])
            else:
                out = train(mode, Path(tmp) / f"ppo_{mode}", args.time_limit)
            steps, wall = training_figures(out)
            results = {}
            for name, driver in (
                ("PPO", f"ppo:{out}/best_model.zip"),
                ("random", "random"),
                ("A*", "astar"),
            ):
                t = time.perf_counter()
                rows = evaluate(mode, driver, args.episodes, args.backend, f"{tmp}/{mode}-{name}")
                results[name] = (rows, time.perf_counter() - t)
            astar = sum(r["success"] for r in results["A*"][0]) / args.episodes
            for name, (rows, eval_s) in results.items():
                n = len(rows)
                success = sum(r["success"] for r in rows) / n
                share = f"{success / astar:.2f}" if astar > 0 else "-"
                training = f"{steps} / {wall:.0f} / {steps / wall:.0f}" if name == "PPO" else "-"
                lines.append(
                    f"| {mode} | {name} | {success:.2f} | {share} | "
                    f"{sum(r['spl'] for r in rows) / n:.2f} | "
                    f"{sum(r['collisions'] for r in rows) / n:.1f} | "
                    f"{sum(r['time'] for r in rows) / n:.1f} | {training} | {eval_s:.0f} |"
                )
    print(
        f"{args.episodes} held-out episodes per driver (world seeds {BENCH_SEED} on), "
        f"40 m world, goals {GOALS[0]:g}-{GOALS[1]:g} m, {EPISODE_STEPS}-step episodes\n"
    )
    print(
        "| mode | driver | success | of A*'s | SPL | collision steps | time [s] | "
        "training: env steps / wall [s] / steps/s | eval wall [s] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
