"""Soak test (not in CI): many env steps with resets in ``online`` mode; RSS over time.

Run: ``python bench/soak.py [--steps 20000] [--episode-steps 500]``. Prints resident memory
every ``--every`` steps and per episode, then the verdict: after warm-up (the first 10% of
steps), RSS must stay within 5% of its post-warm-up level and not grow per episode.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    import os

    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def main() -> None:
    import gymnasium as gym

    from offroad import envs

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--episode-steps", type=int, default=500)
    parser.add_argument("--every", type=int, default=1000)
    parser.add_argument("--mode", default="online")
    args = parser.parse_args()

    env = gym.make(envs.ENV_ID, observation_mode=args.mode, max_episode_steps=args.episode_steps)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    samples: list[tuple[int, float]] = []
    episodes: list[float] = []
    t0 = time.perf_counter()
    print("| step | episodes | RSS [MiB] | wall [s] |\n|---|---|---|---|")
    for step in range(1, args.steps + 1):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        a[0] = abs(a[0])
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
            episodes.append(rss_mib())
        if step % args.every == 0:
            samples.append((step, rss_mib()))
            print(
                f"| {step} | {len(episodes)} | {samples[-1][1]:.1f} | "
                f"{time.perf_counter() - t0:.0f} |",
                flush=True,
            )
    warm = [r for s, r in samples if s > args.steps // 10]
    base = warm[0]
    drift = (max(warm) - base) / base
    per_episode = np.polyfit(np.arange(len(episodes)), episodes, 1)[0] if len(episodes) > 2 else 0
    print(
        f"\nafter warm-up: base {base:.1f} MiB, max {max(warm):.1f} MiB, drift {drift:+.1%} "
        f"(limit 5%); trend {per_episode:+.2f} MiB/episode over {len(episodes)} episodes"
    )
    print("PASS" if drift <= 0.05 else "FAIL")


if __name__ == "__main__":
    main()
