"""``offroad snapshot``: build a world, take one scan and write pictures of both."""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np

from offroad.envs.figures import Overlay, class_legend, map_figure
from offroad.envs.images import colorize_labels, draw_points, hillshade, save_png
from offroad.mapping.atomic import atomic_write_bytes
from offroad.mapping.grid import GridSpec
from offroad.sim.config import WorldConfig
from offroad.sim.semantics import color_lut


def snapshot(
    seed: int,
    out: str | Path,
    *,
    config: WorldConfig | None = None,
    resolution: float = 0.2,
    render: bool = True,
) -> list[tuple[str, float, str]]:
    """Write the world's BEV, one scan (PNG + npz) and a third-person render into ``out``.

    Returns:
        ``[(step, seconds, path or detail), ...]`` in the order done.
    """
    from offroad.sim.world import World

    out = Path(out)
    steps: list[tuple[str, float, str]] = []
    cfg = (config or WorldConfig()).model_copy(update={"seed": seed})

    t = time.perf_counter()
    world = World(cfg)
    steps.append(
        (
            "build world",
            time.perf_counter() - t,
            f"{len(world.objects.objects)} objects, {world.model.ngeom} geoms",
        )
    )

    t = time.perf_counter()
    half = world.terrain.size / 2
    grid = GridSpec((-half, -half), resolution, (round(2 * half / resolution),) * 2)
    labels = world.ground_truth.semantic_bev(grid, include_canopy=True)
    elevation = world.ground_truth.elevation(grid, solid_only=False)
    shade = hillshade(elevation, resolution)
    bev = colorize_labels(labels, color_lut(), shade)
    steps.append(("ground-truth rasters", time.perf_counter() - t, f"{grid.shape} cells"))

    t = time.perf_counter()
    start = np.array(world.start, float)
    overlay = Overlay(pose2d=start[:3], goal=np.asarray(world.goal, float))
    png = map_figure(
        bev,
        grid,
        f"Ground-truth semantic classes, hill-shaded (seed {seed})",
        class_legend(),
        overlay,
    )
    path = atomic_write_bytes(out / "bev.png", png)
    steps.append(("write BEV", time.perf_counter() - t, str(path)))

    t = time.perf_counter()
    scan = world.scan()
    steps.append(
        (
            "LiDAR scan",
            time.perf_counter() - t,
            f"{world.lidar.pattern.name}: {int(scan.hit.sum())}/{scan.hit.size} returns",
        )
    )

    t = time.perf_counter()
    terrain_grey = (np.stack([shade] * 3, axis=-1) * 160 + 40).astype(np.uint8)
    img = draw_points(terrain_grey, grid, scan.points_world, color_lut()[scan.point_labels], 1)
    sensor = np.array([scan.origin_world])
    img = draw_points(img, grid, sensor, np.array([[255, 0, 0]], np.uint8), 3)
    legend = (
        ("sensor", (255, 0, 0)),
        *class_legend()[1:],
        ("ground (hill-shaded)", (120, 120, 120)),
    )
    png = map_figure(
        img,
        grid,
        f"One {world.lidar.pattern.name} sweep: returns by class, world frame (seed {seed})",
        legend,
        Overlay(goal=np.asarray(world.goal, float)),
    )
    path = atomic_write_bytes(out / "scan.png", png)
    steps.append(("write scan PNG", time.perf_counter() - t, str(path)))

    t = time.perf_counter()
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        ranges=scan.ranges,
        hit=scan.hit,
        labels=scan.labels,
        points_sensor=scan.points_sensor,
        points_world=scan.points_world,
        point_labels=scan.point_labels,
        origin_world=scan.origin_world,
        quat_world=scan.quat_world,
        max_range=scan.max_range,
    )
    path = atomic_write_bytes(out / "scan.npz", buf.getvalue())
    steps.append(("write scan npz", time.perf_counter() - t, str(path)))

    if render:
        from offroad.sim.render import ChaseCamera

        t = time.perf_counter()
        cam = ChaseCamera(world, shadows=True)  # one frame: the better picture
        frame = cam.render()
        cam.close()
        path = save_png(out / "render.png", frame)
        steps.append(("third-person render", time.perf_counter() - t, str(path)))
    return steps
