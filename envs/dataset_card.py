"""The dataset card (``DIR/README.md``): what was generated, how, and how to read it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from offroad.envs.dataset_config import SPLITS, DatasetConfig
from offroad.mapping.atomic import atomic_write_bytes

#: The licence of generated data (the generator is Apache-2.0).
DATA_LICENCE = "CC BY 4.0 (https://creativecommons.org/licenses/by/4.0/)"


def _share_table(totals: dict[str, int], what: str) -> list[str]:
    total = sum(totals.values()) or 1
    lines = [f"| class | {what} | share |", "|---|---|---|"]
    for name, n in totals.items():
        if name == "none":
            continue
        lines.append(f"| {name} | {n:,} | {100.0 * n / total:.2f} % |")
    return lines


def _sum(rows: list[dict], key: str) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in rows:
        for name, n in r["metrics"][key].items():
            out[name] = out.get(name, 0) + int(n)
    return out


def card_text(config: DatasetConfig, rows: list[dict]) -> str:
    """The card's Markdown for the finished sequences ``rows`` (runner rows)."""
    from offroad.envs.dataset_frame import REFLECTIVITY
    from offroad.envs.label_map import markdown

    rows = sorted(rows, key=lambda r: r["spec"]["index"])
    metrics = [r["metrics"] for r in rows]
    frames = sum(m["frames"] for m in metrics)
    nbytes = sum(m["bytes"] for m in metrics)
    per_split = {s: [m for m in metrics if m["split"] == s] for s in SPLITS}
    seeds = [config.seed + r["spec"]["index"] for r in rows]
    versions = sorted({r.get("version", "unknown") for r in rows})
    rates = [m["frames"] / m["seconds"] for m in metrics if m["seconds"] > 0]
    sensors = sorted({m["lidar"] for m in metrics})
    drivers = sorted({m["driver"] for m in metrics})
    lines = [
        "# Synthetic off-road labelled-occupancy dataset",
        "",
        "LiDAR frames with per-point semantics and instances, poses, and ORAD-3D-style "
        "voxel occupancy (0.5 m, 100 x 100 x 16; lateral -25..25 m, forward 0..50 m, up "
        "-3..5 m), from closed-loop drives in procedurally generated off-road worlds "
        "(offroad-testbed's `offroad dataset`). The ground truth comes from the world's own "
        "geometry, exact.",
        "",
        "## Summary",
        "",
        "| | |",
        "|---|---|",
        f"| generator | offroad-testbed {_package_version()} (source {', '.join(versions)}) |",
        f"| sequences | {len(rows)} (one world each, more after a drive ended early) |",
        f"| frames | {frames:,} |",
        "| frames per split | "
        + ", ".join(f"{s} {sum(m['frames'] for m in per_split[s]):,}" for s in SPLITS)
        + " |",
        "| sequences per split | " + ", ".join(f"{s} {len(per_split[s])}" for s in SPLITS) + " |",
        f"| worlds | {sum(m['worlds'] for m in metrics)} |",
        f"| sequence seeds | {_ranges(seeds)} |",
        f"| sensor(s) | {', '.join(sensors)} (channels x columns), 10 Hz |",
        f"| driver(s) | {', '.join(drivers)} |",
        f"| points | {sum(m['points'] for m in metrics):,} |",
        f"| size | {nbytes / 1e6:,.1f} MB ({nbytes / max(frames, 1) / 1e3:,.1f} kB a frame) |",
        (
            f"| generation | {np.median(rates):.1f} frames/s median per sequence job "
            f"(one core each; {min(rates):.1f}-{max(rates):.1f}) |"
            if rates
            else "| generation | - |"
        ),
        f"| licence of the data | {DATA_LICENCE} |",
        "",
        "Splits are by sequence, so by world: no world is in two splits (`splits.json`).",
        "",
        "## Class frequencies",
        "",
        "LiDAR returns:",
        "",
        *_share_table(_sum(rows, "class_points"), "points"),
        "",
        "Ground-truth voxels (summed over frames):",
        "",
        *_share_table(_sum(rows, "class_voxels"), "voxels"),
        "",
        "Ground-truth voxels a beam of the frame reached (`gt_visible_voxels`):",
        "",
        *_share_table(_sum(rows, "class_visible_voxels"), "voxels"),
        "",
        "## Labels",
        "",
        "Semantic ids are the project's; `label_map.json` and this table give the "
        "SemanticKITTI id and ORAD-3D's drivable flag of each:",
        "",
        markdown(),
        "",
        "Instance ids (the high 16 bits of a `.label`) number the objects of a world from "
        "1 (a tree's trunk and canopy share one); terrain, mud and water are 0.",
        "",
        "## Files",
        "",
        "```",
        "sequences/SSSSSS/",
        "  sequence.json        seed, split, driver, sensor, worlds, counts",
        "  poses.txt            per frame, world from sensor: 3x4 row-major (KITTI)",
        "  frames.csv           per frame: time, world, base and ORAD poses, points",
        "  velodyne/NNNNNN.bin  float32 [M, 4]: x, y, z (m, sensor frame FLU), intensity",
        "  labels/NNNNNN.label  uint32 [M]: semantic (low 16 bits) | instance << 16",
        "  points/NNNNNN.npz    ring, column (uint16), time (float32 s from the sweep start)",
        "  maps/NNNNNN.npz      voxels and bird's-eye layers, below",
        "  bev/NNNNNN.png       ground truth's top label per ORAD column (forward up)",
        "```",
        "",
        "`maps/NNNNNN.npz` (ORAD rows `(ix, iy, iz, label)` uint8; `ix` lateral, growing "
        "to the robot's right, `iy` forward, `iz` up; the window sits at the robot's base "
        "position, turned by its yaw only; the `[N, 4]` rows are stored column-major, "
        "which `numpy.load` reads as the same array):",
        "",
        "| array | content |",
        "|---|---|",
        "| `gt_voxels` | every voxel the world occupies: each voxel the terrain surface "
        "passes through (sampled every 0.1 m), and each voxel holding object volume |",
        "| `gt_visible_voxels` | the `gt_voxels` that a beam of this frame passed through "
        "or ended in (this frame only, not accumulated; with motion distortion, each beam "
        "traced from where the sensor was when it fired) |",
        "| `gt_bev_label` | `[100, 100]` top label per column of `gt_voxels` |",
        "| `map_voxels` | the online 3D map's occupied voxels at this frame |",
        "| `map_bev_occupancy` | `[100, 100]` uint8 online occupancy probability x 254 "
        "(255: unknown), at the column centres |",
        "| `map_bev_cost` | `[100, 100]` uint8 online traversability cost x 253 (254 "
        "lethal, 255 unknown; not inflated) |",
        "| `map_bev_elevation` | `[100, 100]` float32 online elevation, world z (NaN: unknown) |",
        "",
        "Points are the LiDAR's returns in the sensor frame (x forward, y left, z up), "
        "all beams cast from the sensor's pose at the frame's time. Intensity is "
        "simulated: the class's reflectivity ("
        + ", ".join(f"{c.name.lower()} {v:.2f}" for c, v in REFLECTIVITY.items() if v > 0)
        + ") times the cosine of the angle of incidence on terrain, mud and water. "
        "`time` is the column's nominal time in a 0.1 s sweep.",
        "",
        "Read it with `offroad.envs.dataset.OccupancyDataset(DIR, split='train')` "
        "(numpy), or `offroad.envs.dataset.torch_dataset(...)` (a PyTorch `Dataset`).",
        "",
        "## Configuration",
        "",
        "```yaml",
        yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False).rstrip(),
        "```",
        "",
    ]
    return "\n".join(lines)


def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("offroad-testbed")
    except PackageNotFoundError:
        return "unknown"


def _ranges(values: list[int]) -> str:
    """``1-3, 7`` for ``[1, 2, 3, 7]``."""
    if not values:
        return "-"
    values = sorted(values)
    out, start, prev = [], values[0], values[0]
    for v in values[1:] + [None]:
        if v is not None and v == prev + 1:
            prev = v
            continue
        out.append(str(start) if start == prev else f"{start}-{prev}")
        if v is not None:
            start = prev = v
    return ", ".join(out)


def write_card(out: str | Path, config: DatasetConfig, rows: list[dict]) -> Path:
    """Write ``out/README.md``; returns its path."""
    path = Path(out) / "README.md"
    atomic_write_bytes(path, card_text(config, rows).encode())
    return path
