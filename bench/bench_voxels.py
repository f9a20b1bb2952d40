"""3D voxel fidelity: OctoMap's update against the surface-preserving mode, on the same
scans.

Run: ``python bench/bench_voxels.py [--episodes N] [--seed S] [--steps K] [--out DIR]
[--backend serial|ray]`` (prints Markdown). Episodes are jobs on the experiment runner
(:func:`offroad.envs.experiments.run_sweep`), in this process by default so that the
insert times of the modes are taken side by side on one core; their rows land in
``DIR/results.jsonl``, and a re-run into the same folder reuses them.

Each episode is an A* drive (``PlannerDriver``) of up to ``K`` steps in ``online`` mode
on a default world (seeds ``S .. S+N-1``). Every scan of the drive is kept and replayed,
in order, into one :class:`offroad.mapping.VoxelGrid3D` per mode (the default
``MapperConfig().voxels``, 0.5 m, discretize, with only the mode and its
parameters changed), so every mode sees exactly the same beams. A "hits only" map
(every voxel that ever held a return, never cleared) is the upper reference.

Each map is scored at the final pose with :func:`offroad.mapping.metrics.voxel_fidelity`:
ORAD-3D's 100 x 100 x 16 grid placed at the pose snapped to the lattice, yaw 0; the
ground truth from ``GroundTruth.orad_voxels`` (every voxel the terrain surface crosses,
plus the object voxels); scored in the columns that hold at least one return of the
drive. ``insert`` is the mean time of one scan's 3D update, one core.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import tempfile
import time
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from pydantic import BaseModel, ConfigDict

from offroad import envs
from offroad.envs.drivers import PlannerDriver
from offroad.envs.offroad_nav import default_env_mapper
from offroad.mapping.config import MapperConfig
from offroad.mapping.metrics import (
    VoxelFidelity,
    column_footprint,
    lattice_pose,
    voxel_fidelity,
)
from offroad.mapping.occupancy import VoxelGrid3D
from offroad.mapping.semantic import flu_to_orad_index, orad_to_volume, world_to_flu
from offroad.sim.semantics import SemanticClass

#: Modes compared: name -> VoxelConfig overrides.
MODES = {
    "octomap": {"mode": "octomap"},
    "surface, margin 0.05 m, protect 1": {"surface_margin": 0.05, "surface_protect": 1},
    "surface, margin 0.02 m, protect 2": {"surface_margin": 0.02, "surface_protect": 2},
    "surface, margin 0, protect 0": {"surface_margin": 0.0, "surface_protect": 0},
    "surface, margin 0, protect 1": {"surface_margin": 0.0, "surface_protect": 1},
    "surface (default: margin 0, protect 2)": {},
}
HITS_ONLY = "hits only (never cleared)"
CLASSES = (
    SemanticClass.TERRAIN,
    SemanticClass.ROCK,
    SemanticClass.TREE_TRUNK,
    SemanticClass.BUSH,
    SemanticClass.TREE_CANOPY,
    SemanticClass.MUD,
    SemanticClass.WATER,
)


@dataclass
class Drive:
    """The scans of one drive: per scan ``(points_world, origin_world, labels, hit,
    robot_pose)``, and the final robot pose."""

    scans: list = field(default_factory=list)
    final_pose: np.ndarray | None = None


def record_drive(seed: int, steps: int) -> tuple[Drive, object]:
    """Drive the A* driver for up to ``steps`` steps; the scans and the world."""
    env = gym.make(
        envs.ENV_ID,
        observation_mode="online",
        mapper_config=default_env_mapper(),
        goal_distance=(15.0, 25.0),
    )
    driver = PlannerDriver(env)
    base = env.unwrapped
    drive = Drive()

    def keep():
        scan = base.last_scan
        pts, hit = scan.beam_endpoints_world()
        pose = base.world.robot_state().pose
        drive.scans.append(
            (
                pts.astype(np.float64),
                scan.origin_world.copy(),
                scan.labels.ravel().copy(),
                hit.copy(),
                pose,
            )
        )

    obs, info = env.reset(seed=seed)
    driver.reset()
    keep()
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(driver.act(obs, info))
        keep()
        if terminated or truncated:
            break
    drive.final_pose = base.world.robot_state().pose
    world = base.world
    env.close()
    return drive, world


def replay(drive: Drive, overrides: dict) -> tuple[VoxelGrid3D, float]:
    """The voxel map of a mode after the drive, and the mean insert time (s)."""
    cfg = MapperConfig(voxels=MapperConfig().voxels.model_copy(update=overrides))
    grid = VoxelGrid3D.from_config(cfg.voxels, cfg, None)
    pts, origin, lab, hit, pose = drive.scans[0]
    grid.insert_scan(pts[:10], origin, lab[:10], hit=hit[:10], center_world=pose[:3])  # compile
    grid.reset()
    t = 0.0
    for pts, origin, lab, hit, pose in drive.scans:
        t0 = time.perf_counter()
        grid.insert_scan(pts, origin, lab, hit=hit, center_world=pose[:3])
        t += time.perf_counter() - t0
    return grid, t / len(drive.scans)


def returns_index(drive: Drive, pose, max_range: float) -> np.ndarray:
    """ORAD indices ``[K, 3]`` of every return of the drive inside max range."""
    out = []
    for pts, origin, _, hit, _ in drive.scans:
        keep = hit & (np.linalg.norm(pts - origin, axis=1) <= max_range)
        idx, ok = flu_to_orad_index(world_to_flu(pts[keep], pose))
        out.append(idx[ok])
    return np.concatenate(out)


def score_episode(seed: int, steps: int, figure: str | None = None) -> dict:
    drive, world = record_drive(seed, steps)
    pose = lattice_pose(drive.final_pose[:3], MapperConfig().voxels.resolution)
    truth = orad_to_volume(world.ground_truth.orad_voxels(pose))
    hits = returns_index(drive, pose, MapperConfig().occupancy.max_range)
    footprint = column_footprint(hits, truth.shape)
    result = {"seed": seed, "scans": len(drive.scans)}
    volumes = {"ground truth": truth}
    for name, overrides in MODES.items():
        grid, dt = replay(drive, overrides)
        labels = orad_to_volume(grid.to_orad(pose))
        volumes[name] = labels
        result[name] = (voxel_fidelity(labels >= 0, truth, footprint), dt)
    pred = np.zeros(truth.shape, dtype=bool)
    pred[hits[:, 0], hits[:, 1], hits[:, 2]] = True
    result[HITS_ONLY] = (voxel_fidelity(pred, truth, footprint), float("nan"))
    if figure:
        default = next(n for n in MODES if n.startswith("surface (default"))
        panels = {
            "ground truth": (volumes["ground truth"], None),
            "octomap": (volumes["octomap"], result["octomap"][0]),
            "surface (default)": (volumes[default], result[default][0]),
        }
        save_figure(figure, panels, footprint, drive, pose, seed)
    return result


def save_figure(path: str, panels: dict, footprint, drive: Drive, pose, seed: int) -> None:
    """Side by side 3D views of the ground truth and the two modes' maps in the drive's
    footprint, voxels coloured by class, with the driven path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from offroad.sim.semantics import color_lut

    lut = color_lut() / 255.0
    path_flu = world_to_flu(np.array([s[4][:3] for s in drive.scans]), pose)
    # ORAD axes -> metres: x lateral (right), y forward, z up; plot forward, left, up
    fig = plt.figure(figsize=(16, 5.6))
    shown = set()
    for k, (title, (labels, fid)) in enumerate(panels.items()):
        ax = fig.add_subplot(1, len(panels), k + 1, projection="3d")
        occ = (labels >= 0) & footprint[:, :, None]
        ix, iy, iz = np.nonzero(occ)
        lab = labels[ix, iy, iz]
        lab = np.where(lab > 0, lab, 1)
        shown.update(int(v) for v in np.unique(lab))
        fwd, left, up = (iy + 0.5) * 0.5, -((ix + 0.5) * 0.5 - 25.0), (iz + 0.5) * 0.5 - 3.0
        ax.scatter(fwd, left, up, c=lut[lab], marker="s", s=4, depthshade=False, linewidths=0)
        ax.plot(path_flu[:, 0], path_flu[:, 1], path_flu[:, 2] + 0.2, color="black", lw=2)
        ax.set_xlabel("forward (m)")
        ax.set_ylabel("left (m)")
        ax.set_zlabel("up (m)")
        ax.set_zlim(-3.0, 5.0)
        ax.view_init(elev=35, azim=-120)
        sub = (
            ""
            if fid is None
            else f"\nIoU {fid.iou:.2f}, recall {fid.recall:.2f}, precision {fid.precision:.2f}"
        )
        ax.set_title(f"{title}: {int(occ.sum())} voxels{sub}")
    handles = [
        Patch(color=lut[c], label=SemanticClass(c).name.lower().replace("_", " "))
        for c in sorted(shown)
    ]
    handles.append(plt.Line2D([], [], color="black", lw=2, label="driven path"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), frameon=False)
    fig.suptitle(
        f"Occupied 0.5 m voxels after an A* drive (seed {seed}), in the columns that hold "
        "a return; ORAD-3D grid at the final pose, snapped to the lattice"
    )
    fig.tight_layout(rect=(0, 0.06, 1, 0.95))
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _mean(values) -> float:
    a = np.asarray([v for v in values if np.isfinite(v)], dtype=float)
    return float(a.mean()) if a.size else float("nan")


def table(results: list[dict]) -> list[str]:
    names = list(MODES) + [HITS_ONLY]
    cls = " | ".join(f"recall {SemanticClass(c).name.lower()}" for c in CLASSES)
    rows = [
        f"| mode | IoU | precision | recall | +-1 F1 | {cls} | insert (ms) |",
        "|---" * (6 + len(CLASSES)) + "|",
    ]
    for name in names:
        fids = [r[name][0] for r in results]
        cells = [
            f"{_mean(f.iou for f in fids):.3f}",
            f"{_mean(f.precision for f in fids):.3f}",
            f"{_mean(f.recall for f in fids):.3f}",
            f"{_mean(f.f1_pm1 for f in fids):.3f}",
        ]
        for c in CLASSES:
            cells.append(f"{_mean(f.class_recall.get(int(c), np.nan) for f in fids):.3f}")
        dt = _mean(r[name][1] for r in results)
        cells.append("-" if not np.isfinite(dt) else f"{1e3 * dt:.2f}")
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    return rows


class VoxelEpisode(BaseModel):
    """One episode of this benchmark, as a runner spec."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    seed: int
    steps: int
    figure: str | None = None

    def key(self) -> str:
        text = json.dumps(self.model_dump(mode="json"), sort_keys=True)
        return "voxels-" + hashlib.sha256(text.encode()).hexdigest()[:16]


def voxel_episode(spec: VoxelEpisode, record=None) -> dict:
    """The runner job: :func:`score_episode`, as JSON (fidelities as dicts)."""
    result = score_episode(spec.seed, spec.steps, spec.figure)
    out = {"seed": result["seed"], "scans": result["scans"]}
    for name in list(MODES) + [HITS_ONLY]:
        fid, dt = result[name]
        d = dataclasses.asdict(fid)
        d["class_recall"] = {str(k): v for k, v in fid.class_recall.items()}
        d["class_voxels"] = {str(k): v for k, v in fid.class_voxels.items()}
        out[name] = {"fidelity": d, "insert_s": dt}
    return _json_safe(out)


def _json_safe(v):
    """``v`` with every NaN or infinite float as None (the runner stores strict JSON)."""
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, (float, np.floating)):
        return float(v) if np.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def _from_row(metrics: dict) -> dict:
    """:func:`score_episode`'s result back from a runner row's metrics."""
    out = {"seed": metrics["seed"], "scans": metrics["scans"]}
    for name in list(MODES) + [HITS_ONLY]:
        d = dict(metrics[name]["fidelity"])
        d["class_recall"] = {int(k): _num(v) for k, v in d["class_recall"].items()}
        d["class_voxels"] = {int(k): v for k, v in d["class_voxels"].items()}
        d = {k: _num(v) if isinstance(v, float) or v is None else v for k, v in d.items()}
        out[name] = (VoxelFidelity(**d), _num(metrics[name]["insert_s"]))
    return out


def _num(v) -> float:
    """A runner row's float (NaN is stored as null)."""
    return float("nan") if v is None else float(v)


def main() -> None:
    from offroad.envs.experiments import run_sweep

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=500, help="first episode seed")
    parser.add_argument("--steps", type=int, default=250, help="drive length, steps")
    parser.add_argument("--figure", help="PNG path: the first episode's maps side by side")
    parser.add_argument("--out", help="results folder (default: a new temporary one)")
    parser.add_argument("--backend", default="serial", choices=["serial", "ray"])
    args = parser.parse_args()
    if args.backend == "ray":  # the workers import this script's module
        here = os.path.dirname(os.path.abspath(__file__))
        os.environ["PYTHONPATH"] = os.pathsep.join(
            p for p in (here, os.environ.get("PYTHONPATH", "")) if p
        )
    specs = [
        VoxelEpisode(seed=args.seed + k, steps=args.steps, figure=args.figure if k == 0 else None)
        for k in range(args.episodes)
    ]
    rows = run_sweep(
        specs,
        args.out or tempfile.mkdtemp(prefix="bench_voxels-"),
        backend=args.backend,
        job=voxel_episode,
        say=lambda s: None,
    )
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        raise SystemExit(f"{len(failed)} episodes failed: {failed[0]['error']}")
    results = [_from_row(r["metrics"]) for r in rows]
    seeds = ", ".join(str(r["seed"]) for r in results)
    scans = sum(r["scans"] for r in results)
    print(
        f"### 3D voxel fidelity after A* drives of up to {args.steps} steps, "
        f"{len(results)} default worlds (seeds {seeds}; {scans} scans)\n"
    )
    print("\n".join(table(results)))
    ious = {
        name: ", ".join(f"{r[name][0].iou:.2f}" for r in results) for name in ("octomap", HITS_ONLY)
    }
    default = next(n for n in MODES if n.startswith("surface (default"))
    ious[default] = ", ".join(f"{r[default][0].iou:.2f}" for r in results)
    print("\nPer-episode IoU:\n")
    for name, v in ious.items():
        print(f"- {name}: {v}")


if __name__ == "__main__":
    main()
