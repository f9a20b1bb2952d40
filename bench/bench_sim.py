"""Simulator benchmark: LiDAR rays/s per backend, physics steps/s, world build time.

Run: ``python bench/bench_sim.py [--build-against d5e629f]`` (one core is enough; prints
Markdown tables; ``--build-against`` needs a git checkout).

The world build is timed in fresh processes, this tree's and one with revision
``--build-against``'s ``sim`` package first on ``PYTHONPATH`` (the anchor), in
alternating rounds, on the same seeds of the default world.

Every LiDAR row casts the same beams from the same pose on the default world. The fast
backend runs complete scans (noise, porosity, labels and world points included); the
MuJoCo-based rows (raw ``mj_multiRay`` and the ``mujoco-lidar`` package's CPU backend,
which wraps the same call) are timed on an evenly spaced subset of the scan's beams
because they need seconds per scan.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from offroad.sim.config import LidarConfig, PhysicsConfig, WorldConfig  # noqa: E402
from offroad.sim.lidar import make_pattern  # noqa: E402
from offroad.sim.objects import LIDAR_GEOMGROUP  # noqa: E402
from offroad.sim.presets import ramp_world  # noqa: E402
from offroad.sim.world import World  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_motion import anchor_tree  # noqa: E402

_BUILD_SNIPPET = """
import json, sys, time
from offroad.envs.offroad_nav import OffRoadNavEnv
from offroad.sim.config import WorldConfig
from offroad.sim.world import World
seeds = json.loads(sys.argv[1])
World(WorldConfig(seed=seeds[0] + 1000)).scan()  # imports, numba caches, first calls
envs = {m: OffRoadNavEnv(observation_mode=m) for m in ("ground_truth", "online")}
for env in envs.values():
    env.reset(seed=seeds[0] + 1000)
out = []
for s in seeds:
    t = time.perf_counter()
    world = World(WorldConfig(seed=s))
    t1 = time.perf_counter()
    world.scan()
    t2 = time.perf_counter()
    del world
    row = [t1 - t, t2 - t]
    for env in envs.values():
        t = time.perf_counter()
        env.reset(seed=s)
        row.append(time.perf_counter() - t)
    out.append(row)
print(json.dumps(out))
"""

#: The columns of :data:`_BUILD_SNIPPET`'s rows.
_BUILD_COLUMNS = (
    "World()",
    "World() and its first scan",
    "env reset, ground_truth",
    "env reset, online",
)


def build_rows(rev: str, seeds: list[int], rounds: int) -> list[str]:
    """World build times of this tree and of revision ``rev``'s ``sim`` package, each in
    fresh processes, rounds alternating which goes first; Markdown rows."""
    anchor_env = dict(
        os.environ,
        PYTHONPATH=anchor_tree(rev, ("sim",)) + os.pathsep + os.environ.get("PYTHONPATH", ""),
    )
    runs = {"this tree": (dict(os.environ), []), rev: (anchor_env, [])}
    for r in range(rounds):
        for name in list(runs) if r % 2 == 0 else list(runs)[::-1]:
            env, times = runs[name]
            out = subprocess.run(
                [sys.executable, "-c", _BUILD_SNIPPET, json.dumps(seeds)],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            times.extend(json.loads(out.stdout.strip().splitlines()[-1]))
    cols = range(len(_BUILD_COLUMNS))
    base = [statistics.median(t[k] for t in runs[rev][1]) for k in cols]
    rows = [
        f"## World build (default world and OffRoadNav-v0's, seeds {seeds[0]}..{seeds[-1]}, "
        f"{rounds} rounds of fresh processes; medians, min-max)\n",
        "| sim package | " + " | ".join(f"{c} [s] | x anchor" for c in _BUILD_COLUMNS) + " |",
        "|---|" + "---|---|" * len(_BUILD_COLUMNS),
    ]
    for name, (_, times) in runs.items():
        cells = []
        for k in cols:
            v = [t[k] for t in times]
            m = statistics.median(v)
            cells.append(f"{m:.2f} ({min(v):.2f}-{max(v):.2f}) | {m / base[k]:.2f}")
        rows.append(f"| {name} | {' | '.join(cells)} |")
    return rows


def scan_rays(world, pattern):
    """The beams of a full scan of ``pattern`` from the world's sensor pose now:
    ``(origins [N, 3], dirs [N, 3], tmax [N])`` float32, world frame, and the pose
    itself, ``(position [3], rotation [3, 3] world from sensor)`` float64."""
    pos, quat = world.sensor_pose()
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, quat)
    rot = rot.reshape(3, 3)
    dirs = (pattern.directions_sensor() @ rot.T).astype(np.float32)
    origins = np.tile(pos.astype(np.float32), (len(dirs), 1))
    tmax = np.full(len(dirs), pattern.max_range, np.float32)
    return origins, dirs, tmax, (pos, rot)


def scene_rows(repeat: int) -> list[str]:
    """The default world's whole scene (terrain and objects, fast traversal) put into
    Embree on shared buffers (:class:`offroad.sim.embree.TriangleScene`) and by
    embreex's element-by-element copy (the anchor), alternating: the build until the
    first cast can run (the BVH build included), then first hits of a full VLP-16 scan
    from the robot's start; Markdown rows, medians (min-max)."""
    from offroad.sim.embree import EmbreexScene, TriangleScene
    from offroad.sim.world_caster import scene_mesh

    world = World(WorldConfig())
    vertices, faces, _, _ = scene_mesh(*world.ground_truth.caster._mesh)
    origins, dirs, tmax, _ = scan_rays(world, make_pattern("vlp16"))
    kinds = {"shared buffers (TriangleScene)": TriangleScene, "embreex copy (anchor)": EmbreexScene}
    times = {name: ([], []) for name in kinds}
    hits = {}
    for r in range(repeat):
        for name in list(kinds) if r % 2 == 0 else list(kinds)[::-1]:
            t = time.perf_counter()
            scene = kinds[name](vertices, faces, robust=False)
            scene.first_hits(origins[:1], dirs[:1], tmax[:1])  # embreex builds its BVH here
            t1 = time.perf_counter()
            hits[name] = scene.first_hits(origins, dirs, tmax)
            t2 = time.perf_counter()
            times[name][0].append(t1 - t)
            times[name][1].append(t2 - t1)
            del scene
    same = all(np.array_equal(h, next(iter(hits.values()))) for h in hits.values())
    rows = [
        f"## Embree scene of the default world ({len(faces):,} triangles, fast traversal; "
        f"{repeat} alternating rounds; first hits identical: {same})\n",
        "| scene | build until the first cast [ms] | VLP-16 scan first hits [ms] |",
        "|---|---|---|",
    ]
    for name, (build, cast) in times.items():
        cells = [
            f"{statistics.median(v) * 1e3:.1f} ({min(v) * 1e3:.1f}-{max(v) * 1e3:.1f})"
            for v in (build, cast)
        ]
        rows.append(f"| {name} | {' | '.join(cells)} |")
    return rows


def _best(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def lidar_rows(preset: str, subset: int, repeat: int) -> list[tuple[str, int, float]]:
    world = World(WorldConfig(lidar=LidarConfig(preset=preset)))
    world.scan()  # warm-up (numba compile / cache load)
    pattern = make_pattern(preset)
    n = pattern.num_rays
    rows = [("offroad embree, full scan", n, n / _best(world.scan, repeat))]

    origins, all_dirs, tmax, (pos, rot) = scan_rays(world, pattern)
    pick = np.linspace(0, n - 1, subset).astype(int)
    dirs = pattern.directions_sensor()[pick] @ rot.T
    geomid = np.zeros(subset, np.int32)
    dist = np.zeros(subset)

    def multiray():
        mujoco.mj_multiRay(
            world.model,
            world.data,
            pos,
            dirs.ravel(),
            LIDAR_GEOMGROUP,
            1,
            -1,
            geomid,
            dist,
            None,
            subset,
            pattern.max_range,
        )

    rows.append(("raw mj_multiRay", subset, subset / _best(multiray, 2)))
    scene = world.ground_truth.caster.scene
    rows.insert(
        1,
        (
            "Embree first hit only (fast traversal; no guard, noise, labels, porosity)",
            n,
            n / _best(lambda: scene.first_hits(origins, all_dirs, tmax), repeat),
        ),
    )
    from mujoco_lidar import MjLidarWrapper

    site = world.model.site(world.robot.lidar_site).name
    wrapper = MjLidarWrapper(
        world.model,
        site,
        backend="cpu",
        cutoff_dist=pattern.max_range,
        args={"geomgroup": LIDAR_GEOMGROUP},
    )
    el = np.repeat(pattern.elevations, len(pattern.azimuths))[pick]
    az = np.tile(pattern.azimuths, len(pattern.elevations))[pick]
    rows.append(
        (
            "mujoco-lidar backend=cpu",
            subset,
            subset / _best(lambda: wrapper.trace_rays(world.data, az, el), 2),
        )
    )
    return rows


def physics_rows(repeat: int) -> list[tuple[str, float, float]]:
    rows = []
    for dt in (0.002, 0.005):
        world = World(WorldConfig(physics=PhysicsConfig(timestep=dt)))
        steps = round(2.0 / dt)

        def raw(world=world, steps=steps):
            mujoco.mj_step(world.model, world.data, nstep=steps)

        def env_like(world=world):
            for _ in range(20):
                world.step(0.8, 0.3, 0.1)

        rows.append((f"mj_step, dt={dt}", steps / _best(raw, repeat), dt))
        rows.append((f"World.step(0.1 s), dt={dt}", 20 / _best(env_like, repeat), dt))
    return rows


def behaviour_rows() -> list[tuple[float, float, float, float]]:
    """Per timestep: distance covered in 4 s at 0.5 m/s, yaw turned in 2 s at 0.5 rad/s,
    and how far (x, metres) the robot gets in 20 s at 1 m/s on a 15 deg ramp whose top
    starts at x = 13.3 m."""
    import math

    from offroad.sim.config import MissionConfig

    rows = []
    for dt in (0.002, 0.005, 0.01):
        cfg = WorldConfig(
            physics=PhysicsConfig(timestep=dt), mission=MissionConfig(start=(-20.0, -20.0, 0.785))
        )
        world = World(cfg)
        p0 = world.robot_state().position.copy()
        for _ in range(40):
            world.step(0.5, 0.0, 0.1)
        dist = float(np.linalg.norm(world.robot_state().position[:2] - p0[:2]))
        yaw0 = world.robot_state().rpy[2]
        for _ in range(20):
            world.step(0.5, 0.5, 0.1)
        dyaw = (world.robot_state().rpy[2] - yaw0 + math.pi) % (2 * math.pi) - math.pi
        ramp = World(ramp_world(15.0, timestep=dt))
        for _ in range(200):
            ramp.step(1.0, 0.0, 0.1)
        rows.append((dt, dist, dyaw, float(ramp.robot_state().position[0])))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--subset", type=int, default=2048, help="beams for MuJoCo rows")
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument(
        "--build-against", default="d5e629f", help="anchor revision of the world build"
    )
    parser.add_argument("--build-rounds", type=int, default=4)
    parser.add_argument("--build-seeds", type=int, default=4, help="worlds per process")
    args = parser.parse_args()

    if args.build_against:
        seeds = list(range(1, 1 + args.build_seeds))
        print("\n".join(build_rows(args.build_against, seeds, args.build_rounds)) + "\n")

    print("\n".join(scene_rows(max(4, args.repeat // 2))) + "\n")

    for preset in ("vlp16", "os1_64"):
        rows = lidar_rows(preset, args.subset, args.repeat)
        fast = rows[0][2]
        print(f"## LiDAR {preset} on the default world\n")
        print("| method | rays timed | rays/s | ms per full scan | fast / this |")
        print("|---|---|---|---|---|")
        n = make_pattern(preset).num_rays
        for name, rays, rate in rows:
            print(
                f"| {name} | {rays} | {rate / 1e6:.3f} M | {n / rate * 1e3:.1f} | "
                f"{fast / rate:.1f}x |"
            )
        print()

    print("## Physics (default world)\n")
    print("| loop | steps/s |\n|---|---|")
    for name, rate, _ in physics_rows(max(3, args.repeat // 5)):
        print(f"| {name} | {rate:,.0f} |")
    print("\n## Robot behaviour per timestep\n")
    print(
        "| timestep [s] | 4 s at 0.5 m/s [m] | yaw after 2 s at 0.5 rad/s, v 0.5 [rad] "
        "| x after 20 s at 1 m/s at a 15 deg ramp (top from 13.3 m) |"
    )
    print("|---|---|---|---|")
    for dt, dist, dyaw, x in behaviour_rows():
        print(f"| {dt} | {dist:.3f} | {dyaw:.3f} | {x:.1f} |")


if __name__ == "__main__":
    main()
