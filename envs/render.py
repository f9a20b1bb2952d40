"""Bird's-eye render of the env's map with the robot, its planned path and the goal."""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from offroad.envs.images import raster_to_image, scale_bar_length


def cost_colors(
    cost: np.ndarray, lethal: np.ndarray, unknown: np.ndarray, known: np.ndarray
) -> np.ndarray:
    """``[nx, ny, 3]`` uint8: green (free) to orange (costly), dark red lethal, grey where
    only free space is known, black never observed."""
    c = np.clip(np.nan_to_num(cost), 0.0, 1.0)[..., None]
    free = np.array([40, 170, 70], float)
    costly = np.array([230, 150, 30], float)
    rgb = free * (1 - c) + costly * c
    rgb[unknown] = (70, 70, 70)
    rgb[lethal] = (150, 20, 20)
    rgb[~known] = (0, 0, 0)
    return rgb.astype(np.uint8)


def nav2_palette() -> np.ndarray:
    """``[256, 3]`` uint8 colour of each Nav2 cost value, as :func:`cost_colors` paints
    it (inscribed cells, 253, a lighter red than lethal ones)."""
    values = np.arange(256)
    c = np.minimum(values / 252.0, 1.0)
    palette = cost_colors(c, values == 254, values == 255, np.ones(256, bool))
    palette[253] = (200, 60, 60)
    return palette


def nav2_colors(costmap: np.ndarray, known: np.ndarray) -> np.ndarray:
    """``[nx, ny, 3]`` uint8 colours of a Nav2 costmap (:func:`nav2_palette`); never
    observed cells black, except inscribed ones."""
    rgb = nav2_palette()[costmap]
    rgb[~known & (costmap != 253)] = 0
    return rgb


def map_view(
    maps,
    pose2d,
    goal,
    path_world=None,
    size: int = 480,
    costs: str = "traversability",
    driven_world=None,
) -> np.ndarray:
    """``[size, size, 3]`` uint8 image of the whole map (the Nav2 costmap of ``costs``),
    north up, with the robot (yellow), the plan (blue), the path driven so far (white),
    the goal (white ring) and a metre scale bar (bottom left)."""
    rgb = raster_to_image(nav2_colors(maps.costmap(costs), maps.known()))
    img = Image.fromarray(rgb).resize((size, size), Image.NEAREST)
    grid = maps.grid
    scale = size / np.asarray(grid.shape[:2], float)

    def px(points):
        p = (np.atleast_2d(points)[:, :2] - grid.lower[:2]) / grid.resolution
        return np.column_stack([p[:, 0] * scale[0], size - p[:, 1] * scale[1]])

    draw = ImageDraw.Draw(img)
    if driven_world is not None and len(driven_world) > 1:
        draw.line([tuple(p) for p in px(driven_world)], fill=(255, 255, 255), width=2)
    if path_world is not None and len(path_world) > 1:
        draw.line([tuple(p) for p in px(path_world)], fill=(60, 140, 255), width=3)
    g = px(goal)[0]
    draw.ellipse([g[0] - 5, g[1] - 5, g[0] + 5, g[1] + 5], outline=(255, 255, 255), width=2)
    x, y, yaw = (float(v) for v in pose2d)
    body = np.array([[0.8, 0.0], [-0.5, 0.45], [-0.5, -0.45]]) * 1.5
    c, s = np.cos(yaw), np.sin(yaw)
    tri = body @ np.array([[c, s], [-s, c]]) + [x, y]
    draw.polygon([tuple(p) for p in px(tri)], fill=(255, 230, 0), outline=(0, 0, 0))
    _scale_bar(draw, size, float(grid.shape[0] * grid.resolution))
    return np.asarray(img)


def _scale_bar(draw: ImageDraw.ImageDraw, size: int, span_m: float) -> None:
    """A round-length bar with its length in metres, bottom left."""
    length = scale_bar_length(span_m)
    px = length / span_m * size
    x0, y0 = 10, size - 14
    draw.rectangle([x0 - 4, y0 - 14, x0 + px + 4, y0 + 8], fill=(0, 0, 0))
    draw.rectangle([x0, y0, x0 + px, y0 + 4], fill=(255, 255, 255))
    draw.text((x0, y0 - 13), f"{length:g} m", fill=(255, 255, 255))


def side_by_side(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Concatenate two RGB images horizontally (the right one resized to the left's height)."""
    if right.shape[0] != left.shape[0]:
        h = left.shape[0]
        w = round(right.shape[1] * h / right.shape[0])
        right = np.asarray(Image.fromarray(right).resize((w, h), Image.BILINEAR))
    return np.concatenate([left, right], axis=1)
