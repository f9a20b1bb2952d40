"""What the LiDAR's azimuth resolution changes: the `online` crop against the ground
truth, and the A* driver's outcomes, per column count.

Run: ``python bench/bench_lidar_resolution.py [--columns C [C ...]] [--episodes N]
[--seed S]`` (prints Markdown). For each column count the A* driver runs the same
``N`` seeded episodes of ``OffRoadNav-v0`` in ``online`` mode (VLP-16, 16 channels; the
default world otherwise). At every step the observation's ``grid`` crop is compared with
the crop that the ground-truth maps give at the same pose:

* known: fraction of the crop's cells that the online maps have observed;
* occupancy: on known cells, whether the occupancy channel agrees (both above or both
  at or below 0.5);
* lethal: on known cells, whether the cost channel agrees on lethal (255);
* elevation: on known cells with an elevation on both sides, the mean absolute
  difference, metres.

Env steps/s per column count: ``bench/bench_envs.py --columns ...``.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

from offroad import envs
from offroad.envs.drivers import PlannerDriver
from offroad.envs.maps import GroundTruthMaps
from offroad.envs.offroad_nav import DEFAULT_LIDAR_COLUMNS, default_env_world
from offroad.envs.train import evaluate


class CropAgreement(gym.Wrapper):
    """Scores every ``grid`` observation against the ground-truth crop at the same pose.

    Attributes:
        known, occupancy, lethal, elevation: One value per step (see the module
            docstring); ``elevation`` in metres.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.known: list[float] = []
        self.occupancy: list[float] = []
        self.lethal: list[float] = []
        self.elevation: list[float] = []
        self._truth: GroundTruthMaps | None = None

    def reset(self, **kwargs):
        out = self.env.reset(**kwargs)
        base = self.env.unwrapped
        self._truth = GroundTruthMaps(base.world, resolution=base.maps.grid.resolution)
        return out

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        base = self.env.unwrapped
        state = base.world.robot_state()
        grid_obs = base._grid_obs
        truth = grid_obs.observe(self._truth, state.pose2d, float(state.position[2]))
        online = obs["grid"]
        known = online[3] > 127
        self.known.append(float(known.mean()))
        if known.any():
            self.occupancy.append(float(((online[0] > 127) == (truth[0] > 127))[known].mean()))
            self.lethal.append(float(((online[1] == 255) == (truth[1] == 255))[known].mean()))
            both = known & (online[2] != 128) & (truth[2] != 128)
            if both.any():
                diff = np.abs(online[2].astype(np.int32) - truth[2].astype(np.int32))[both]
                scale = 2.0 * grid_obs.elevation_range / 255.0  # metres per channel step
                self.elevation.append(float(diff.mean() * scale))
        return obs, reward, terminated, truncated, info


def measure(columns: int, episodes: int, seed: int) -> dict:
    env = CropAgreement(
        gym.make(envs.ENV_ID, observation_mode="online", world_config=default_env_world(columns))
    )
    rows = evaluate(env, PlannerDriver(env), episodes, seed=seed)
    env.close()
    return {
        "columns": columns,
        "episodes": episodes,
        "success": float(np.mean([r["success"] for r in rows])),
        "spl": float(np.mean([r["spl"] for r in rows])),
        "failed": [r["seed"] for r in rows if not r["success"]],
        "steps": len(env.known),
        "known": float(np.mean(env.known)),
        "occupancy": float(np.mean(env.occupancy)),
        "lethal": float(np.mean(env.lethal)),
        "elevation": float(np.mean(env.elevation)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--columns", type=int, nargs="+", default=[DEFAULT_LIDAR_COLUMNS, 450])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=200, help="first episode seed")
    args = parser.parse_args()
    for c in args.columns:
        if c < 1:  # online mode: any column count (LidarConfig bounds it too)
            parser.error(f"--columns: {c} is not a positive column count")
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    print(
        "| LiDAR columns | azimuth [deg] | episodes | A* success | SPL | failed seeds | steps "
        "| known | occupancy agrees | lethal agrees | elevation error [m] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for c in args.columns:
        r = measure(c, args.episodes, args.seed)
        failed = ", ".join(map(str, r["failed"])) or "-"
        print(
            f"| {c} | {360.0 / c:.2f} | {r['episodes']} | {r['success']:.2f} | {r['spl']:.3f} "
            f"| {failed} | {r['steps']} | {r['known']:.3f} | {r['occupancy']:.4f} "
            f"| {r['lethal']:.4f} | {r['elevation']:.4f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
