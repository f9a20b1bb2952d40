"""``offroad dataset`` throughput: frames/s on one core and on two, bytes per frame, and
where a frame's time goes, with the ground-truth voxeliser of an earlier revision (the
anchor) timed on the same frames.

Run: ``python bench/bench_dataset.py [--frames 200] [--stage-frames 60] [--columns 1800 360]
[--against a6e0459]`` (prints Markdown; run it in a git checkout, on an idle machine).

1. Stages, one process: a sequence of the default config (its world, the A* driver) with
   the LiDAR at each ``--columns``; per frame the env step (physics, scan, mapping,
   driver), the frame's arrays (:func:`offroad.envs.dataset_frame.capture_frame`; its
   ground-truth voxels also apart) and the files; the anchor's ground truth on the same
   poses. Medians over the frames after the first ten.
2. Generation: ``generate_dataset`` of ``--frames`` frames (sequences of 100) into a
   fresh folder with a local Ray of one CPU, then of two: frames per wall second,
   sequences' world building included, and bytes per frame.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ground_truth import load_revision  # noqa: E402

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # a local Ray on loopback


def stages(columns: int, frames: int, anchor_module) -> dict:
    from offroad.envs.dataset_config import DatasetConfig
    from offroad.envs.dataset_frame import capture_frame
    from offroad.envs.dataset_io import SequenceWriter
    from offroad.envs.drivers import make_driver_by_name
    from offroad.envs.offroad_nav import OffRoadNavEnv, env_mapper
    from offroad.mapping.semantic import ORAD_RESOLUTION

    cfg = DatasetConfig.model_validate({"randomise": {"lidar": {"columns": columns}}})
    env = OffRoadNavEnv(
        world_config=cfg.world_of(0),
        mapper_config=env_mapper({"voxels": {"enabled": True}}),
        goal_distance=cfg.goal_distance,
    )
    obs, info = env.reset(seed=cfg.seed)
    driver = make_driver_by_name("astar", env, seed=cfg.seed)
    driver.reset()
    gt = env.world.ground_truth
    anchor = anchor_module.GroundTruth(env.world.terrain, gt.parts)
    instances = env.world.objects.part_instances
    tmp = Path(tempfile.mkdtemp())
    writer = SequenceWriter(tmp, 0)
    t = {k: [] for k in ("step", "frame", "gt", "write", "anchor_gt")}
    for _ in range(frames):
        t0 = time.perf_counter()
        obs, _, terminated, truncated, info = env.step(driver.act(obs, info))
        t1 = time.perf_counter()
        frame = capture_frame(env, instances)
        t2 = time.perf_counter()
        writer.add(frame, 0.0, 0)
        t3 = time.perf_counter()
        now = gt.orad_voxels(frame.orad_pose, resolution=ORAD_RESOLUTION)
        t4 = time.perf_counter()
        then = anchor.orad_voxels(frame.orad_pose, resolution=ORAD_RESOLUTION)
        t5 = time.perf_counter()
        assert np.array_equal(now, then), "the ground truth differs from the anchor's"
        for k, v in zip(t, (t1 - t0, t2 - t1, t4 - t3, t3 - t2, t5 - t4), strict=True):
            t[k].append(v)
        if terminated or truncated:
            obs, info = env.reset()
            driver.reset()
    out = {k: 1e3 * float(np.median(v[10:])) for k, v in t.items()}
    out["bytes"] = writer.bytes / frames
    env.close()
    shutil.rmtree(tmp)
    return out


def generation(frames: int, cpus: int) -> dict:
    import ray

    from offroad.envs.dataset_gen import generate_dataset
    from offroad.envs.experiments import init_ray

    if ray.is_initialized():
        ray.shutdown()
    init_ray(num_cpus=cpus)
    out = Path(tempfile.mkdtemp()) / "ds"
    t0 = time.perf_counter()
    result = generate_dataset(out, frames, backend="ray", say=lambda s: None)
    wall = time.perf_counter() - t0
    ray.shutdown()
    assert result["failed"] == 0
    n = result["frames"]
    nbytes = sum(r["metrics"]["bytes"] for r in result["sequences"])
    rates = [r["metrics"]["frames"] / r["metrics"]["seconds"] for r in result["sequences"]]
    shutil.rmtree(out.parent)
    return {
        "frames": n,
        "wall": wall,
        "fps": n / wall,
        "job_fps": np.median(rates),
        "bpf": nbytes / n,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--stage-frames", type=int, default=60)
    parser.add_argument("--columns", type=int, nargs="+", default=[1800, 360])
    parser.add_argument("--against", default="a6e0459")
    parser.add_argument("--skip-generation", action="store_true")
    args = parser.parse_args()
    anchor = load_revision(args.against)
    print(
        "| LiDAR (VLP-16) | env step [ms] | frame arrays [ms] | of which ground truth [ms] "
        f"| {args.against} ground truth [ms] | files [ms] | total [ms] | frames/s | kB/frame |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for columns in args.columns:
        s = stages(columns, args.stage_frames, anchor)
        total = s["step"] + s["frame"] + s["write"]
        print(
            f"| 16 x {columns} | {s['step']:.1f} | {s['frame']:.1f} | {s['gt']:.1f} | "
            f"{s['anchor_gt']:.1f} | {s['write']:.1f} | {total:.1f} | {1e3 / total:.1f} | "
            f"{s['bytes'] / 1e3:.0f} |"
        )
    if args.skip_generation:
        return
    print()
    print("| Ray CPUs | frames | wall [s] | frames/s | per job, median [frames/s] | kB/frame |")
    print("|---|---|---|---|---|---|")
    for cpus in (1, 2):
        g = generation(args.frames, cpus)
        print(
            f"| {cpus} | {g['frames']} | {g['wall']:.1f} | {g['fps']:.2f} | {g['job_fps']:.2f} | "
            f"{g['bpf'] / 1e3:.0f} |"
        )


if __name__ == "__main__":
    main()
