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


def occupancy_grey(probability: np.ndarray, known: np.ndarray) -> np.ndarray:
    """``[nx, ny]`` uint8: occupancy probability white (free) to black (occupied), 128
    where never observed."""
    return np.where(known, 255 - np.rint(probability * 255), 128).astype(np.uint8)


def scale_bar_length(span_m: float) -> float:
    """A round scale-bar length (1, 2 or 5 times a power of ten), at most a fifth of
    ``span_m``, metres."""
    target = span_m / 5.0
    base = 10.0 ** np.floor(np.log10(target))
    return float(max(m * base for m in (1, 2, 5) if m * base <= target))


def save_png(path: str | Path, image_rows: np.ndarray) -> Path:
    """Write an ``[H, W, 3]`` uint8 image as PNG, atomically."""
    img = Image.fromarray(np.asarray(image_rows, dtype=np.uint8))
    return atomic_write(path, lambda f: img.save(f, format="PNG"))
