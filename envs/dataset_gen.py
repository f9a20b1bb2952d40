"""``offroad dataset``: labelled LiDAR frames with ORAD-3D voxels, from closed-loop drives.

The pipeline, per sequence (one job on the experiment runner, :mod:`offroad.envs.
experiments`: Ray locally by default, a cluster with ``address``):

1. draw the sequence's domain-randomised world and its driver from its seed
   (:class:`~offroad.envs.dataset_config.DatasetConfig`);
2. drive ``OffRoadNav-v0`` in ``online`` mode, the mapper's 3D layer on, one frame per
   ``frame_every`` control steps; a drive that ends (goal, roll-over, off the map, a
   blow-up) or stalls goes on in a fresh world of the same sequence (``world`` in
   ``frames.csv``);
3. per frame, the scan, its labels, the pose, the ground-truth voxels, those the frame's
   beams reached and the online map (:func:`~offroad.envs.dataset_frame.capture_frame`),
   written by :class:`~offroad.envs.dataset_io.SequenceWriter`, published whole.

Finished sequences are in ``DIR/results.jsonl`` and skipped on a re-run, so a dataset
is resumable and can be extended (more ``--frames``, the same configuration). The card
(``DIR/README.md``), ``splits.json`` and ``label_map.json`` are rewritten from every
finished sequence at the end.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from offroad.envs.dataset_config import SPLITS, DatasetConfig
from offroad.envs.dataset_io import (
    SequenceWriter,
    remove_partials,
    sequence_name,
    write_json,
)
from offroad.sim.semantics import SemanticClass

#: Most sequences in one dataset.
MAX_SEQUENCES = 100_000
#: A drive that moved less than this over ``stall_s`` has stalled, metres.
STALL_DISTANCE_M = 0.5


class SequenceSpec(BaseModel):
    """One sequence of a dataset: its index, the dataset's folder and configuration."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    index: int = Field(ge=0, lt=MAX_SEQUENCES)
    out: str
    config: dict[str, Any]

    def key(self) -> str:
        """Stable id: the configuration and the index (not the folder)."""
        text = json.dumps({"index": self.index, "config": self.config}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _class_counts(labels: np.ndarray) -> np.ndarray:
    return np.bincount(labels.astype(np.int64) & 0xFFFF, minlength=len(SemanticClass))[
        : len(SemanticClass)
    ]


def _by_name(counts: np.ndarray) -> dict[str, int]:
    return {c.name.lower(): int(counts[c]) for c in SemanticClass}


def generate_sequence(spec: SequenceSpec, record=None) -> dict:
    """Drive and write sequence ``spec.index`` (a runner job); its statistics.

    ``record`` is the runner's recording option and is not used here.
    """
    from offroad.envs.dataset_frame import capture_frame
    from offroad.envs.drivers import make_driver_by_name
    from offroad.envs.offroad_nav import OffRoadNavEnv, env_mapper

    cfg = DatasetConfig.model_validate(spec.config)
    i = spec.index
    seed = cfg.seed + i
    world_cfg = cfg.world_of(i)
    driver_name = cfg.driver_of(i)
    # the env's own mapper (deferred traversability), with the 3D layer for the export
    mapper = env_mapper({"voxels": {"enabled": cfg.outputs.online_map}})
    t_start = time.perf_counter()
    env = OffRoadNavEnv(
        world_config=world_cfg,
        observation_mode="online",
        mapper_config=mapper,
        goal_distance=cfg.goal_distance,
    )
    writer = SequenceWriter(spec.out, i, bev_png=cfg.outputs.bev_png)
    n_classes = len(SemanticClass)
    point_counts = np.zeros(n_classes, np.int64)
    voxel_counts = np.zeros(n_classes, np.int64)
    visible_counts = np.zeros(n_classes, np.int64)
    worlds: list[dict] = []
    frame_s = 0.0
    try:
        obs, info = env.reset(seed=seed)
        driver = make_driver_by_name(driver_name, env, seed=seed)
        driver.reset()
        world = 0
        worlds.append(_world_entry(env))
        instances = env.world.objects.part_instances
        steps = 0
        anchor = (np.array(env.world.robot_state().position[:2]), 0.0)
        while len(writer.rows) < cfg.frames_per_sequence:
            obs, _, terminated, truncated, info = env.step(driver.act(obs, info))
            steps += 1
            t_sim = steps * env.control_dt
            if steps % cfg.frame_every == 0:
                t0 = time.perf_counter()
                frame = capture_frame(env, instances, online_map=cfg.outputs.online_map)
                writer.add(frame, t_sim, world)
                frame_s += time.perf_counter() - t0
                point_counts += _class_counts(frame.labels)
                voxel_counts += _class_counts(frame.gt_voxels[:, 3])
                visible_counts += _class_counts(frame.gt_visible_voxels[:, 3])
            here = np.array(env.world.robot_state().position[:2])
            if np.linalg.norm(here - anchor[0]) > STALL_DISTANCE_M:
                anchor = (here, t_sim)
            stalled = t_sim - anchor[1] > cfg.stall_s
            if terminated or truncated or stalled:
                worlds[-1]["end"] = _end_cause(info, terminated, truncated, stalled)
                obs, info = env.reset()
                driver.reset()
                world += 1
                worlds.append(_world_entry(env))
                instances = env.world.objects.part_instances
                steps = 0
                anchor = (np.array(env.world.robot_state().position[:2]), 0.0)
        pattern = env.world.lidar.pattern
        meta = {
            "index": i,
            "name": sequence_name(i),
            "seed": seed,
            "split": cfg.split_of(i),
            "driver": driver_name,
            "lidar": {
                "preset": world_cfg.lidar.preset,
                "channels": int(pattern.shape[0]),
                "columns": int(pattern.shape[1]),
                "max_range_m": float(pattern.max_range),
                "range_noise_m": world_cfg.lidar.range_noise,
                "dropout": world_cfg.lidar.dropout,
                "bush_porosity": world_cfg.lidar.bush_porosity,
                "mount": [float(v) for v in np.concatenate(env.world.lidar_mount())],
            },
            "worlds": worlds,
        }
        writer.publish(meta)
    except BaseException:
        writer.abandon()
        raise
    finally:
        env.close()
    frames = len(writer.rows)
    return {
        "frames": frames,
        "worlds": len(worlds),
        "split": meta["split"],
        "driver": driver_name,
        "lidar": f"{meta['lidar']['preset']} {meta['lidar']['channels']}x"
        f"{meta['lidar']['columns']}",
        "bytes": writer.bytes,
        "points": int(point_counts.sum()),
        "class_points": _by_name(point_counts),
        "class_voxels": _by_name(voxel_counts),
        "class_visible_voxels": _by_name(visible_counts),
        "seconds": time.perf_counter() - t_start,
        "frame_export_s": frame_s,
    }


def _world_entry(env) -> dict:
    cfg = env.world.config
    return {
        "seed": int(cfg.seed),
        "start": list(map(float, env.world.start)),
        "goal": list(map(float, env.goal)),
    }


def _end_cause(info: dict, terminated: bool, truncated: bool, stalled: bool) -> str:
    if info.get("success"):
        return "goal"
    if info.get("rolled_over"):
        return "rollover"
    if info.get("off_map"):
        return "off_map"
    if truncated:
        return "sim_unstable" if info.get("sim_unstable") else "truncated"
    return "stalled" if stalled else "ended"


def sequence_specs(config: DatasetConfig, out: str | Path, frames: int) -> list[SequenceSpec]:
    """The sequences of a ``frames``-frame dataset: ``ceil(frames / frames_per_sequence)``."""
    if not (isinstance(frames, int) and frames >= 1):
        raise ValueError(f"frames must be an integer >= 1, got {frames!r}")
    n = math.ceil(frames / config.frames_per_sequence)
    if n > MAX_SEQUENCES:
        raise ValueError(
            f"frames {frames} needs {n} sequences of {config.frames_per_sequence}, "
            f"more than {MAX_SEQUENCES}"
        )
    data = config.model_dump(mode="json")
    return [SequenceSpec(index=i, out=str(out), config=data) for i in range(n)]


def generate_dataset(
    out: str | Path,
    frames: int,
    config: DatasetConfig | None = None,
    *,
    backend: str = "auto",
    address: str | None = None,
    num_cpus: int | None = None,
    timeout_s: float = 3600.0,
    progress: bool = False,
    say=print,
) -> dict:
    """Generate (or complete) a dataset of at least ``frames`` frames in ``out``.

    Args:
        out: Dataset folder (created; a folder holding another configuration's dataset
            is refused).
        frames: Frames wanted; whole sequences are generated, so the count is rounded up
            to a multiple of ``frames_per_sequence``.
        config: The generator's configuration (default :class:`DatasetConfig`).
        backend, address, num_cpus, timeout_s, progress: As for
            :func:`offroad.envs.experiments.run_sweep` (one job per sequence).
        say: Where one-line notices go.

    Returns:
        ``{"sequences": [...rows], "frames": n, "failed": k, "card": path}``.
    """
    from offroad.envs.dataset_card import write_card
    from offroad.envs.experiments import run_sweep
    from offroad.envs.label_map import as_json

    config = config if config is not None else DatasetConfig()
    out = Path(out)
    specs = sequence_specs(config, out, frames)
    out.mkdir(parents=True, exist_ok=True)
    _check_same_config(out, config)
    removed = remove_partials(out)
    if removed:
        say(f"removed {removed} unfinished sequence folder(s) of an earlier run")
    _forget_missing(out)
    write_json(out / "label_map.json", as_json())
    rows = run_sweep(
        specs,
        out,
        backend=backend,
        timeout_s=timeout_s,
        address=address,
        num_cpus=num_cpus,
        progress=progress,
        say=say,
        job=generate_sequence,
    )
    done = [r for r in rows if r["status"] == "ok"]
    splits = {s: [] for s in SPLITS}
    for r in done:
        splits[r["metrics"]["split"]].append(sequence_name(r["spec"]["index"]))
    write_json(out / "splits.json", splits)
    card = write_card(out, config, done)
    failed = [r for r in rows if r["status"] != "ok"]
    for r in failed:
        say(f"sequence {r['spec']['index']}: {r['status']}: {r['error']}")
    return {
        "sequences": rows,
        "frames": sum(r["metrics"]["frames"] for r in done),
        "failed": len(failed),
        "card": card,
    }


def _check_same_config(out: Path, config: DatasetConfig) -> None:
    """Write ``dataset.yaml``, or check that the folder's is this configuration."""
    import yaml

    from offroad.mapping.atomic import atomic_write_bytes
    from offroad.mapping.config_base import load_yaml

    path = out / "dataset.yaml"
    if path.exists():
        existing = load_yaml(DatasetConfig, path, "dataset config")
        if existing != config:
            raise ValueError(
                f"--out {str(out)!r} holds a dataset of another configuration "
                f"({path}); use a new folder or the same configuration"
            )
        return
    text = yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False)
    atomic_write_bytes(path, text.encode())


def _forget_missing(out: Path) -> None:
    """Drop result rows of failed sequences and of those whose folder is gone, so that
    they run again."""
    from offroad.envs.experiments import ResultStore
    from offroad.mapping.atomic import atomic_write_bytes

    store = ResultStore(out)
    rows = store.rows()
    keep = [
        r
        for r in rows
        if r.get("status") == "ok"
        and (out / "sequences" / sequence_name(int(r["spec"]["index"])) / "sequence.json").is_file()
    ]
    if len(keep) != len(rows):
        text = "".join(json.dumps(r, allow_nan=False) + "\n" for r in keep)
        atomic_write_bytes(store.path, text.encode())
