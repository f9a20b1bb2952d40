"""Mapping benchmark: VoxelGrid3D vs OctoMap, and the full Mapper per-scan budget.

Prints Markdown tables. Run from the repository root::

    python bench/bench_mapping.py            # everything
    python bench/bench_mapping.py --quick    # fewer repetitions

1. Five OS1-64-like scans (64 x 1024 beams, -22.5..+22.5 deg, max range 50 m) of a
   synthetic outdoor scene (ground plane plus boxes), fed to OctoMap (pyoctomap,
   ``insertPointCloud`` with ``lazy_eval`` and ``discretize``, then
   ``updateInnerOccupancy``) and to :class:`offroad.mapping.occupancy.VoxelGrid3D` at 0.2 m
   (500 x 500 x 50) and 0.5 m (200 x 200 x 20), side by side in this run: each of 5
   rounds times OctoMap and then every variant, and the ratios are given per round too.
2. The full :class:`offroad.mapping.mapper.Mapper` update for VLP-16 scans (16 x 1800 beams,
   -15..+15 deg), per layer, with ``threads=1`` (one core) and ``threads=2`` (the
   voxel layer on a second thread): scans of the synthetic scene while the robot drives
   at 1 m/s, and real LiDAR scans of the default simulated world (``sim.World``) while
   its robot drives at 0.8 m/s; 10 Hz.
3. ``Mapper.update`` with the voxel layer in the ``octomap`` and the ``surface`` mode,
   each scan fed to both mappers in turn (``threads=2``), in ``--rounds`` fresh processes
   with the mappers' order turned by one each round (the first mapper built and fed in a
   process ran up to 1 ms slower than an identical one). With ``--against REV`` (such
   as 6e8586a, the revision before the surface mode, when ``octomap`` was the only one),
   also to the default mapper of revision ``REV``'s ``mapping`` package, loaded beside
   this tree's in the same process (``--only-modes``: this section alone).
4. Map memory, and numba first-call compile time in fresh processes (cold and warm
   cache).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time

import numpy as np

from offroad.mapping.config import MapperConfig
from offroad.mapping.grid import GridSpec
from offroad.mapping.mapper import Mapper
from offroad.mapping.occupancy import VoxelGrid3D


# ---------------------------------------------------------------------- scene
def beam_directions(n_el: int, n_az: int, el_min_deg: float, el_max_deg: float) -> np.ndarray:
    el = np.deg2rad(np.linspace(el_min_deg, el_max_deg, n_el))
    az = np.linspace(-np.pi, np.pi, n_az, endpoint=False)
    e, a = np.meshgrid(el, az, indexing="ij")
    return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], -1).reshape(-1, 3)


def make_boxes(rng: np.random.Generator, n: int = 80, extent: float = 45.0):
    boxes = []
    for _ in range(n):
        c = rng.uniform(-extent, extent, 2)
        s = rng.uniform(0.4, 3.0, 3)
        label = int(rng.choice([2, 3, 4]))  # rock, bush, trunk
        boxes.append(
            (
                (c[0] - s[0] / 2, c[1] - s[1] / 2, 0.0),
                (c[0] + s[0] / 2, c[1] + s[1] / 2, s[2]),
                label,
            )
        )
    return boxes


def cast(origin, directions, boxes, max_range, rng, noise=0.01):
    """Ray-cast ground plane z=0 (label 1) plus boxes; no-returns at max range."""
    o = np.asarray(origin, dtype=float)
    d = directions
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d[:, 2] < 0, -o[2] / d[:, 2], np.inf)
    lab = np.ones(d.shape[0], dtype=np.int64)
    for lo, hi, label in boxes:
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (np.asarray(lo) - o) / d
            t2 = (np.asarray(hi) - o) / d
        tn = np.nanmax(np.minimum(t1, t2), axis=1)
        tf = np.nanmin(np.maximum(t1, t2), axis=1)
        ok = (tf >= tn) & (tn > 0) & (tn < t)
        t[ok] = tn[ok]
        lab[ok] = label
    hit = t <= max_range
    t = np.where(hit, t, max_range)
    lab[~hit] = 0
    pts = o + d * t[:, None]
    pts[hit] += rng.normal(0.0, noise, (int(hit.sum()), 3))
    return pts, lab, hit


# ---------------------------------------------------------------------- 1. OctoMap
def bench_octomap_vs_voxels(reps: int) -> list[str]:
    import pyoctomap

    rng = np.random.default_rng(0)
    boxes = make_boxes(rng)
    d = beam_directions(64, 1024, -22.5, 22.5)
    scans = []
    for k in range(5):
        origin = np.array([0.1 * k + 0.03, 0.02 * k + 0.01, 0.8])
        pts, _, hit = cast(origin, d, boxes, 50.0, rng)
        scans.append((np.ascontiguousarray(pts[hit]), origin))  # returns only, like OctoMap
    n_rays = sum(p.shape[0] for p, _ in scans)

    def run_octomap(res):
        tree = pyoctomap.OcTree(res)
        t = time.perf_counter()
        for pts, origin in scans:
            tree.insertPointCloud(pts, origin, max_range=50.0, lazy_eval=True, discretize=True)
        tree.updateInnerOccupancy()
        return time.perf_counter() - t

    def run_ours(res, shape, discretize, mode):
        grid = VoxelGrid3D(
            res,
            shape,
            z_below=5.0,
            max_range=50.0,
            discretize=discretize,
            num_labels=0,
            center_world=(0.0, 0.0, 0.8),
            mode=mode,
        )
        grid.insert_scan(scans[0][0][:10], scans[0][1])  # compile outside the timing
        grid.reset()
        t = time.perf_counter()
        for pts, origin in scans:
            grid.insert_scan(pts, origin)
        return time.perf_counter() - t, grid.nbytes

    variants = (
        (True, "octomap", "VoxelGrid3D octomap, discretize (as OctoMap)"),
        (False, "octomap", "VoxelGrid3D octomap, exact"),
        (True, "surface", "VoxelGrid3D surface, discretize (the default)"),
    )
    rows = [
        "### 3D occupancy: 5 OS1-64-like scans "
        f"({n_rays / 5:.0f} returns each, max range 50 m), one core, {reps} rounds",
        "",
        "Each round times OctoMap and then every VoxelGrid3D variant, so that each ratio "
        "compares runs made in the same state of the machine. Times are the best round; "
        "'x OctoMap' is the ratio of the best times, with the lowest and highest ratio of "
        "one round in brackets.",
        "",
        "| resolution | window | implementation | time per scan (ms) | rays/s (M) | x OctoMap |",
        "|---|---|---|---|---|---|",
    ]
    memory = []
    for res, shape in ((0.2, (500, 500, 50)), (0.5, (200, 200, 20))):
        t_oct, t_ours, nbytes = [], [[] for _ in variants], 0
        for _ in range(reps):
            t_oct.append(run_octomap(res))
            for k, (discretize, mode, _name) in enumerate(variants):
                t, nbytes_k = run_ours(res, shape, discretize, mode)
                t_ours[k].append(t)
                nbytes = nbytes_k if mode == "surface" else nbytes
        best_oct = min(t_oct)
        rows.append(
            f"| {res} m | unbounded | OctoMap (lazy_eval, discretize) | "
            f"{1e3 * best_oct / 5:.1f} | {n_rays / best_oct / 1e6:.3f} | 1.0 |"
        )
        for (_d, _m, name), times in zip(variants, t_ours, strict=True):
            best = min(times)
            ratios = [a / b for a, b in zip(t_oct, times, strict=True)]
            rows.append(
                f"| {res} m | {'x'.join(map(str, shape))} | {name} | {1e3 * best / 5:.1f} | "
                f"{n_rays / best / 1e6:.3f} | {best_oct / best:.1f} "
                f"({min(ratios):.1f}-{max(ratios):.1f}) |"
            )
        memory.append(
            (f"VoxelGrid3D {res} m {'x'.join(map(str, shape))} (surface, no labels)", nbytes)
        )
    return rows, memory


# ---------------------------------------------------------------------- 2. Mapper
def synthetic_scans(n: int):
    """VLP-16 scans of the ground-plane-and-boxes scene, the robot at 1 m/s, 10 Hz."""
    rng = np.random.default_rng(1)
    boxes = make_boxes(rng, n=60, extent=40.0)
    d = beam_directions(16, 1800, -15.0, 15.0)
    for k in range(n):
        x = 0.1 * k
        # robot base 0.165 m above the ground (the default base_height), sensor at 0.7 m
        pose = np.array([x, 0.3 * np.sin(0.05 * k), 0.165, 0.0, 0.0, 0.02 * k])
        origin = pose[:3] + np.array([0.0, 0.0, 0.535])
        pts, lab, hit = cast(origin, d, boxes, 50.0, rng)
        yield pts, origin, lab, hit, pose


def world_scans(n: int):
    """VLP-16 scans (noise, porous bushes, labels) of the default simulated world while
    the robot drives at 0.8 m/s, 10 Hz."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from offroad.sim.config import WorldConfig
    from offroad.sim.world import World

    world = World(WorldConfig())
    for k in range(n):
        world.step(0.8, 0.2 * np.sin(0.1 * k), 0.1)
        scan = world.scan()
        pts, hit = scan.beam_endpoints_world()
        yield pts, scan.origin_world, scan.labels.ravel(), hit, world.robot_state().pose


def bench_mapper(n_scans: int, source: str, threads: int) -> tuple[list[str], list]:
    grid = GridSpec((-50.0, -50.0), 0.2, (500, 500))
    mapper = Mapper.from_config(MapperConfig(threads=threads), grid)
    warmup = 3
    per_layer: dict[str, list[float]] = {}
    totals = []
    n_rays = 0
    scans = synthetic_scans if source == "synthetic" else world_scans
    for k, (pts, origin, lab, hit, pose) in enumerate(scans(warmup + n_scans)):
        t = time.perf_counter()
        stats = mapper.update(pts, origin, labels=lab, hit=hit, robot_pose=pose)
        dt = time.perf_counter() - t
        if k >= warmup:
            totals.append(dt)
            n_rays = pts.shape[0]
            for name, v in stats.timings_s.items():
                per_layer.setdefault(name, []).append(v)
    mapper.close()
    scene = (
        "synthetic scene (ground plane + 60 boxes, 50 m), robot at 1 m/s"
        if source == "synthetic"
        else "the default simulated world, robot at 0.8 m/s"
    )
    rows = [
        f"### Mapper.update, {n_rays} VLP-16 rays (16 x 1800), {scene}, 10 Hz; "
        f"threads={threads}; {n_scans} scans after {warmup} warm-up",
        "",
        "Default MapperConfig: 2D layers on a 500 x 500 grid at 0.2 m; voxels 0.5 m "
        "240 x 240 x 16 (discretize)"
        + (
            "; voxels on a second thread, concurrently with the 2D layers." if threads == 2 else "."
        ),
        "",
        "| stage | mean (ms) | median (ms) | max (ms) |",
        "|---|---|---|---|",
    ]
    for name, v in per_layer.items():
        a = 1e3 * np.asarray(v)
        rows.append(f"| {name} | {a.mean():.2f} | {np.median(a):.2f} | {a.max():.2f} |")
    a = 1e3 * np.asarray(totals)
    rows.append(f"| **total** | **{a.mean():.2f}** | **{np.median(a):.2f}** | **{a.max():.2f}** |")
    memory = [(f"Mapper.{name}", nbytes) for name, nbytes in mapper.nbytes().items()]
    return rows, memory


def interleaved_updates(
    configs: dict, scans, n_scans: int, stage: str, warmup: int = 3
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Feed each scan of ``scans(warmup + n_scans)`` to one ``Mapper`` per config in turn
    (the order alternating), so that the machine's drift hits them alike. A config is a
    ``MapperConfig``, or a callable that builds a mapper for a grid's ``(lower,
    resolution, shape)`` (another revision's ``Mapper``).

    Returns:
        ``(totals, stages)``: per config, the ``Mapper.update`` wall times and the
        ``timings_s[stage]`` of the scans after the warm-up, seconds.
    """
    box = ((-50.0, -50.0), 0.2, (500, 500))
    mappers = {
        name: cfg(*box) if callable(cfg) else Mapper.from_config(cfg, GridSpec(*box))
        for name, cfg in configs.items()
    }
    names = list(mappers)
    totals: dict[str, list[float]] = {n: [] for n in names}
    stages: dict[str, list[float]] = {n: [] for n in names}
    for k, (pts, origin, lab, hit, pose) in enumerate(scans(warmup + n_scans)):
        for name in names if k % 2 else names[::-1]:
            t = time.perf_counter()
            stats = mappers[name].update(pts, origin, labels=lab, hit=hit, robot_pose=pose)
            dt = time.perf_counter() - t
            if k >= warmup:
                totals[name].append(dt)
                stages[name].append(stats.timings_s.get(stage, 0.0))
    for mapper in mappers.values():
        mapper.close()
    return (
        {n: np.asarray(v) for n, v in totals.items()},
        {n: np.asarray(v) for n, v in stages.items()},
    )


def anchor_mapper(rev: str):
    """A builder of revision ``rev``'s default ``Mapper`` for a grid's ``(lower,
    resolution, shape)``, from its own ``mapping`` package loaded beside this tree's."""
    from bench_ground_truth import load_package

    load_package(rev, "mapping")
    mod = {
        n: importlib.import_module(f"offroad_{rev}.mapping.{n}")
        for n in ("config", "grid", "mapper")
    }

    def build(lower, resolution, shape):
        grid = mod["grid"].GridSpec(lower, resolution, shape)
        return mod["mapper"].Mapper.from_config(mod["config"].MapperConfig(), grid)

    return build


def mode_names(against: str | None) -> list[str]:
    """Section 3's mappers: this tree's default config with the voxel layer in each mode,
    and revision ``against``'s default mapper if given."""
    return ["octomap", "surface"] + ([f"{against}'s default"] if against else [])


def mode_configs(against: str | None) -> dict:
    """The configs of :func:`mode_names` (see :func:`interleaved_updates`); the other
    revision's package is loaded here, in the round's own process."""
    configs = {m: MapperConfig(voxels={"mode": m}) for m in ("octomap", "surface")}
    if against:
        configs[f"{against}'s default"] = anchor_mapper(against)
    return configs


def modes_round(path: str, against: str | None, rotate: int) -> None:
    """``--modes-round``: one round of section 3 on the pickled scans at ``path``, the
    mappers built and fed in their order rotated by ``rotate``; prints JSON."""
    with open(path, "rb") as f:
        scans = pickle.load(f)
    configs = mode_configs(against)
    names = list(configs)
    names = names[rotate % len(names) :] + names[: rotate % len(names)]
    totals, voxels = interleaved_updates(
        {n: configs[n] for n in names}, lambda _: scans, len(scans) - 3, "voxels"
    )
    out = {n: {"total": totals[n].tolist(), "voxels": voxels[n].tolist()} for n in names}
    print(json.dumps(out))


def bench_mapper_modes(
    n_scans: int, source: str, against: str | None = None, rounds: int = 6
) -> list[str]:
    """``Mapper.update`` (``threads=2``) with the voxel layer in each mode, and with
    revision ``against``'s default mapper if given. Each round is a fresh process that
    feeds the same scans to every mapper in turn, so that the machine's drift hits them
    alike; the mappers' order turns by one from round to round, so that no mapper keeps
    the place of the first built or first fed."""
    warmup = 3
    scans = list((synthetic_scans if source == "synthetic" else world_scans)(warmup + n_scans))
    names = mode_names(against)
    totals = {n: [] for n in names}
    voxels = {n: [] for n in names}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "scans.pkl")
        with open(path, "wb") as f:
            pickle.dump(scans, f)
        env = dict(os.environ)
        if against:
            # numba types the two copies' records alike, so this tree's cached kernels
            # would come to name the other revision's package: a cache of their own
            env["NUMBA_CACHE_DIR"] = os.path.join(
                os.path.expanduser("~"), ".cache", "offroad-bench", f"numba-{against}"
            )
        for r in range(rounds):
            cmd = [sys.executable, __file__, "--modes-round", path, "--rotate", str(r)]
            out = subprocess.run(
                cmd + (["--against", against] if against else []),
                env=env,
                capture_output=True,
                text=True,
                check=True,
            ).stdout
            result = json.loads(out.strip().splitlines()[-1])
            for n in names:
                totals[n].append(1e3 * np.asarray(result[n]["total"]))
                voxels[n].append(1e3 * np.asarray(result[n]["voxels"]))
    rows = [
        f"### Mapper.update by voxel mode, {source} scans, threads=2, {n_scans} scans x "
        f"{rounds} rounds (each scan to every mapper in turn, a process per round)",
        "",
        "| voxel mode | total median (ms) | total mean (ms) | voxels median (ms) |",
        "|---|---|---|---|",
    ]
    for n in names:
        a, v = np.concatenate(totals[n]), np.concatenate(voxels[n])
        rows.append(f"| {n} | {np.median(a):.2f} | {a.mean():.2f} | {np.median(v):.2f} |")
    for n in names[:1] + names[2:]:
        # scan by scan, within a round: the same input on the same machine state
        d = np.concatenate([s - o for s, o in zip(totals["surface"], totals[n], strict=True)])
        rounds_median = " / ".join(
            f"{np.median(s - o):+.2f}" for s, o in zip(totals["surface"], totals[n], strict=True)
        )
        rows.append(
            f"| surface − {n}, per scan (rounds: {rounds_median}) | {np.median(d):+.2f} | "
            f"{d.mean():+.2f} | |"
        )
    return rows


# ---------------------------------------------------------------------- 3. compile
_COMPILE_SNIPPET = """
import time
t0 = time.perf_counter()
import numpy as np
from offroad.mapping.config import MapperConfig
from offroad.mapping.grid import GridSpec
from offroad.mapping.mapper import Mapper
from offroad.mapping.occupancy import VoxelGrid3D
t1 = time.perf_counter()
m = Mapper.from_config(MapperConfig(), GridSpec((-10.0, -10.0), 0.2, (100, 100)))
pts = np.array([[3.0, 0.1, 0.0], [2.0, 1.0, 0.5], [5.0, -1.0, 3.0]])
m.update(pts, np.array([0.0, 0.0, 0.7]), labels=np.array([1, 2, 5]),
         hit=np.array([True, True, False]))
VoxelGrid3D(0.2, (20, 20, 10), discretize=False).insert_scan(pts, np.zeros(3))
m.voxels.to_orad(np.zeros(4))
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def bench_compile() -> list[str]:
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    rows = [
        "### numba first call (fresh process: import, then first Mapper.update + exact insert)",
        "",
        "| cache | import (s) | first calls (s) |",
        "|---|---|---|",
    ]
    with tempfile.TemporaryDirectory() as cache_dir:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
        for label in ("cold (empty cache)", "warm (cached)"):
            out = subprocess.run(
                [sys.executable, "-c", _COMPILE_SNIPPET],
                cwd=root,
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            t_import, t_first = (float(v) for v in out.stdout.split())
            rows.append(f"| {label} | {t_import:.2f} | {t_first:.2f} |")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions and scans")
    parser.add_argument("--skip-compile", action="store_true", help="skip the compile-time runs")
    parser.add_argument(
        "--against",
        metavar="REV",
        help="also time Mapper.update against the mapping package of git revision REV "
        "(6e8586a: the revision before the surface mode)",
    )
    parser.add_argument(
        "--only-modes", action="store_true", help="run section 3 (the voxel modes) only"
    )
    parser.add_argument(
        "--rounds",
        type=int,
        default=6,
        help="rounds of section 3 (a multiple of 2 and 3 turns every mapper through every place)",
    )
    parser.add_argument("--modes-round", help=argparse.SUPPRESS)
    parser.add_argument("--rotate", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.modes_round:
        modes_round(args.modes_round, args.against, args.rotate)
        return
    n_scans = 10 if args.quick else 40
    if args.only_modes:
        for source in ("synthetic", "world"):
            print("\n".join(bench_mapper_modes(n_scans, source, args.against, args.rounds)))
            print()
        return
    reps = 1 if args.quick else 5
    rows3d, mem3d = bench_octomap_vs_voxels(reps)
    print("\n".join(rows3d))
    print()
    mem_mapper = []
    for source in ("synthetic", "world"):
        for threads in (1, 2):
            rows_mapper, mem_mapper = bench_mapper(10 if args.quick else 40, source, threads)
            print("\n".join(rows_mapper))
            print()
    for source in ("synthetic", "world"):
        print("\n".join(bench_mapper_modes(n_scans, source, args.against, args.rounds)))
        print()
    print("### Memory (bytes), bounded by each map's window")
    print()
    print("| map | bytes |")
    print("|---|---|")
    for name, nbytes in mem3d + mem_mapper:
        print(f"| {name} | {nbytes:,} |")
    if not args.skip_compile:
        print()
        print("\n".join(bench_compile()))


if __name__ == "__main__":
    main()
