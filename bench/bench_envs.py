"""Env throughput: OffRoadNav-v0 steps/s per observation mode, with a per-stage breakdown.

Run: ``python bench/bench_envs.py [--steps N] [--repeat R] [--columns C [C ...]]`` (one
process, one core; prints Markdown). The modes run interleaved, ``R`` rounds, each round
after a physics-alone anchor measurement, so that the machine's speed at the time is in
the table. The default env world is used (100 m, 230 objects, VLP-16 with 360 columns);
``--columns`` measures the LiDAR-driven modes at other azimuth resolutions as well, each
in every round (``ground_truth`` casts no beams and runs once per round). Actions are a
fixed random sequence, episodes reset on termination (reset time is reported apart).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def measure(mode: str, steps: int, seed: int = 0, columns: int | None = None) -> dict:
    """Steps/s of one env in ``mode``; ``columns``: the LiDAR's azimuth columns (None: the
    env's default world)."""
    import gymnasium as gym

    from offroad import envs
    from offroad.envs.offroad_nav import default_env_world

    kwargs = {} if columns is None else {"world_config": default_env_world(columns)}
    env = gym.make(envs.ENV_ID, observation_mode=mode, **kwargs)
    t = time.perf_counter()
    env.reset(seed=seed)
    reset_s = time.perf_counter() - t
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, 2)).astype(np.float32)
    actions[:, 0] = np.abs(actions[:, 0])  # mostly forward, so the robot explores
    for a in actions[:20]:  # warm-up (numba caches, first scans)
        env.step(a)
    base = env.unwrapped
    stage = {"physics": 0.0, "scan": 0.0, "mapping": 0.0, "observation": 0.0}
    world = base.world

    def timed(key, fn):
        def wrapper(*a, **k):
            t0 = time.perf_counter()
            out = fn(*a, **k)
            stage[key] += time.perf_counter() - t0
            return out

        return wrapper

    world.step, world.scan = timed("physics", world.step), timed("scan", world.scan)
    base.maps.update = timed("mapping", base.maps.update)
    base._observe = timed("observation", base._observe)
    resets, reset_wall = 0, 0.0
    t = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            t0 = time.perf_counter()
            env.reset()
            reset_wall += time.perf_counter() - t0
            resets += 1
            world = base.world
            world.step, world.scan = timed("physics", world.step), timed("scan", world.scan)
            base.maps.update = timed("mapping", base.maps.update)
    wall = time.perf_counter() - t - reset_wall
    env.close()
    return {
        "mode": mode,
        "steps": steps,
        "wall": wall,
        "reset_s": reset_s,
        "stage": stage,
        "resets": resets,
    }


def physics_anchor(seed: int = 0, steps: int = 4000) -> float:
    """Physics alone: ``mj_step`` steps/s on the default env world at its timestep (the
    issue's reference, 38 k steps/s at dt 0.005 there), the robot driving a slow arc."""
    import gymnasium as gym
    import mujoco

    from offroad import envs

    env = gym.make(envs.ENV_ID, observation_mode="ground_truth")
    env.reset(seed=seed)
    world = env.unwrapped.world
    model, data = world.model, world.data
    world.robot.apply(data, 0.5, 0.2)
    mujoco.mj_step(model, data, nstep=200)
    t = time.perf_counter()
    mujoco.mj_step(model, data, nstep=steps)
    rate = steps / (time.perf_counter() - t)
    env.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument(
        "--repeat", type=int, default=3, help="rounds; modes run interleaved in each round"
    )
    parser.add_argument(
        "--columns",
        type=int,
        nargs="+",
        default=None,
        help="LiDAR azimuth columns to measure (default: the env's, 360)",
    )
    args = parser.parse_args()
    import inspect

    from offroad.envs.offroad_nav import DEFAULT_LIDAR_COLUMNS as default_columns
    from offroad.envs.offroad_nav import OffRoadNavEnv

    # `lidar` mode pools the columns in blocks of the env's default lidar_downsample
    downsample = inspect.signature(OffRoadNavEnv).parameters["lidar_downsample"].default
    columns = args.columns or [default_columns]
    for c in columns:
        if c < 1 or c % downsample:
            parser.error(
                f"--columns: {c} is not a positive multiple of {downsample} (the env's "
                "lidar_downsample)"
            )
    targets = {"ground_truth": 1000, "online": 200, "lidar": 200}
    # (mode, columns): ground truth casts no beams, so it runs at the default only
    cases = [("ground_truth", None)] + [
        (mode, None if c == default_columns else c) for c in columns for mode in ("online", "lidar")
    ]
    runs: dict[tuple, list[dict]] = {case: [] for case in cases}
    anchors = []
    for _ in range(args.repeat):
        anchors.append(physics_anchor())
        for mode, c in cases:
            runs[(mode, c)].append(measure(mode, args.steps, columns=c))
    print(
        f"Physics alone (the anchor) in this run: {np.median(anchors) / 1e3:.1f} k steps/s "
        f"median ({min(anchors) / 1e3:.1f}-{max(anchors) / 1e3:.1f} k over {args.repeat} "
        "rounds).\n"
    )
    print(
        "| mode | LiDAR columns | steps/s median | steps/s range | target | per step [ms] "
        "| physics | scan | mapping | observation | reset [s] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for mode, c in cases:
        rates = [r["steps"] / r["wall"] for r in runs[(mode, c)]]
        r = runs[(mode, c)][int(np.argsort(rates)[len(rates) // 2])]  # the median run's stages
        per = r["wall"] / r["steps"] * 1e3
        st = {k: v / r["steps"] * 1e3 for k, v in r["stage"].items()}
        shown = "-" if mode == "ground_truth" else (c or default_columns)
        print(
            f"| {mode} | {shown} | {np.median(rates):.0f} | {min(rates):.0f}-{max(rates):.0f} "
            f"| {targets[mode]} | {per:.2f} | "
            f"{st['physics']:.2f} | {st['scan']:.2f} | {st['mapping']:.2f} | "
            f"{st['observation']:.2f} | {r['reset_s']:.2f} |"
        )


if __name__ == "__main__":
    main()
