"""Map figures carry a title, a colour legend, a metre scale and the overlays."""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from offroad.envs.figures import (
    GOAL_COLOR,
    PLAN_COLOR,
    ROBOT_COLOR,
    TRAVERSABILITY_LEGEND,
    Overlay,
    class_legend,
    cost_legend,
    legend_strip,
    map_figure,
    with_strip,
)
from offroad.envs.images import scale_bar_length
from offroad.mapping.grid import GridSpec


def _has(img: np.ndarray, rgb, tol: int = 8) -> int:
    return int(np.count_nonzero(np.all(np.abs(img.astype(int) - rgb) <= tol, axis=-1)))


def _figure(overlay: Overlay | None) -> np.ndarray:
    grid = GridSpec((-10.0, -10.0), 0.2, (100, 100))
    image = np.full((100, 100, 3), (40, 170, 70), np.uint8)
    png = map_figure(image, grid, "a title", TRAVERSABILITY_LEGEND, overlay)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def test_the_overlay_and_every_legend_colour_are_drawn():
    t = np.linspace(0.0, 1.0, 40)[:, None]
    overlay = Overlay(
        pose2d=np.array([2.0, 2.0, 0.3]),
        driven=np.hstack([-8 + 10 * t, -8 + 10 * t]),
        plan=np.hstack([2 + 5 * t, 2 - 6 * t]),
        goal=np.array([7.0, -4.0]),
    )
    with_overlay, without = _figure(overlay), _figure(None)
    for rgb in (ROBOT_COLOR, PLAN_COLOR, GOAL_COLOR):
        assert _has(with_overlay, rgb) > _has(without, rgb) + 20, rgb
    for _, rgb in TRAVERSABILITY_LEGEND:  # a swatch per legend entry
        assert _has(without, rgb, tol=2) >= 50, rgb


def test_scale_bar_lengths_are_round():
    assert [scale_bar_length(s) for s in (100.0, 40.0, 8.0, 1000.0)] == [20.0, 5.0, 1.0, 200.0]


def test_legend_strip_under_a_frame():
    strip = legend_strip(960, cost_legend(), "costmap")
    assert strip.shape[1] == 960 and strip.dtype == np.uint8
    for _, rgb in cost_legend()[:-1]:
        assert _has(strip, rgb, tol=2) > 20, rgb
    frame = np.zeros((50, 960, 3), np.uint8)
    out = with_strip(frame, strip)
    assert out.shape == (50 + strip.shape[0], 960, 3)
    np.testing.assert_array_equal(out[50:], strip)


def test_class_legend_names_every_class_but_the_robot():
    names = [n for n, _ in class_legend()]
    assert names[0] == "no data" and "tree canopy" in names and "robot" not in names
