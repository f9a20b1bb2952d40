"""Bird's-eye images of rasters and scans (numpy + Pillow, no simulator).

Rasters are indexed ``[ix, iy]`` (x east, y north); images put north up, so an array is
transposed and flipped vertically before it becomes pixels.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from offroad.mapping.atomic import atomic_write
from offroad.mapping.grid import GridSpec


def raster_to_image(raster: np.ndarray) -> np.ndarray:
    """``[nx, ny, ...]`` raster -> ``[ny, nx, ...]`` image rows, north up."""
    return np.ascontiguousarray(np.swapaxes(raster, 0, 1)[::-1])


def hillshade(
    elevation: np.ndarray, resolution: float, azimuth: float = 2.36, altitude: float = 0.8
) -> np.ndarray:
    """Lambertian shading in [0, 1] of an ``[nx, ny]`` height raster (metres)."""
    gx, gy = np.gradient(elevation, resolution)
    normal = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    light = np.array(
        [np.cos(altitude) * np.cos(azimuth), np.cos(altitude) * np.sin(azimuth), np.sin(altitude)]
    )
    return np.clip(normal @ light, 0.0, 1.0)


def colorize_labels(
    labels: np.ndarray, color_lut: np.ndarray, shade: np.ndarray | None = None
) -> np.ndarray:
    """``[nx, ny]`` labels -> ``[nx, ny, 3]`` uint8 colours, optionally hill-shaded."""
    rgb = color_lut[labels].astype(float)
    if shade is not None:
        rgb *= (0.45 + 0.55 * shade)[..., None]
    return np.clip(rgb, 0, 255).astype(np.uint8)


def draw_points(
    image_xy: np.ndarray,
    grid: GridSpec,
    points_world: np.ndarray,
    colors: np.ndarray,
    radius: int = 0,
) -> np.ndarray:
    """Paint world points onto an ``[nx, ny, 3]`` raster image (copy returned)."""
    out = image_xy.copy()
    idx, ok = grid.world_to_index(points_world)
    idx, colors = idx[ok], np.asarray(colors)[ok]
    for dx in range(-radius, radius + 1):
        for dy in range(-radius, radius + 1):
            i = np.clip(idx[:, 0] + dx, 0, grid.shape[0] - 1)
            j = np.clip(idx[:, 1] + dy, 0, grid.shape[1] - 1)
            out[i, j] = colors
    return out


def save_png(path: str | Path, image_rows: np.ndarray) -> Path:
    """Write an ``[H, W, 3]`` uint8 image as PNG, atomically."""
    img = Image.fromarray(np.asarray(image_rows, dtype=np.uint8))
    return atomic_write(path, lambda f: img.save(f, format="PNG"))
