"""RL benchmark (not in CI): PPO after N steps vs the random and A* drivers.

Run: ``python bench/bench_rl.py [--timesteps 100000] [--episodes 30]``. Trains PPO
(``MultiInputPolicy``, near-goals-first curriculum) on ``OffRoadNav-v0`` in
``ground_truth`` mode on a 40 m world with goals 8–15 m away, then evaluates the three
drivers on the same held-out seeds and prints the success rates and wall times.
"""

from __future__ import annotations

import argparse
import tempfile
import time

from offroad.envs.presets import SMALL_WORLD

ENV_KW = dict(world_config=SMALL_WORLD, goal_distance=(8.0, 15.0), observation_mode="ground_truth")


def main() -> None:
    import gymnasium as gym

    from offroad import envs
    from offroad.envs.drivers import PlannerDriver, PolicyDriver, RandomDriver
    from offroad.envs.train import evaluate, train_ppo

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--timesteps", type=int, default=100_000)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--n-envs", type=int, default=2)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        model = train_ppo(
            timesteps=args.timesteps,
            out=out,
            env_kwargs=dict(ENV_KW, max_episode_steps=300),
            n_envs=args.n_envs,
            curriculum_start=(3.0, 6.0),
            curriculum_fraction=0.6,
            progress_bar=False,
            subprocess=True,
        )
        train_s = time.perf_counter() - t
        env = gym.make(envs.ENV_ID, max_episode_steps=300, **ENV_KW)
        rows = []
        for name, driver in (
            ("PPO", PolicyDriver(model)),
            ("random", RandomDriver(seed=0)),
            ("A*", PlannerDriver(env)),
        ):
            t = time.perf_counter()
            res = evaluate(env, driver, args.episodes, seed=10_000)
            rows.append((name, res, time.perf_counter() - t))
    print(
        f"PPO trained for {args.timesteps} steps in {train_s:.0f} s "
        f"({args.timesteps / train_s:.0f} steps/s, {args.n_envs} envs)\n"
    )
    print("| driver | success rate | SPL | mean time [s] | eval wall [s] |")
    print("|---|---|---|---|---|")
    for name, res, wall in rows:
        n = len(res)
        print(
            f"| {name} | {sum(r['success'] for r in res) / n:.2f} | "
            f"{sum(r['spl'] for r in res) / n:.2f} | {sum(r['time'] for r in res) / n:.1f} | "
            f"{wall:.0f} |"
        )


if __name__ == "__main__":
    main()
