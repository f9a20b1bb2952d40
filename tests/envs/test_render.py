"""The bird's-eye colours: each Nav2 cost class painted as documented."""

from __future__ import annotations

import numpy as np

from offroad.envs.render import cost_colors, nav2_colors


def test_nav2_colours_follow_cost_colors_cell_by_cell():
    rng = np.random.default_rng(4)
    costmap = rng.integers(0, 256, (60, 40)).astype(np.uint8)
    known = rng.random((60, 40)) > 0.3
    expected = cost_colors(np.minimum(costmap / 252.0, 1.0), costmap == 254, costmap == 255, known)
    expected[costmap == 253] = (200, 60, 60)
    assert np.array_equal(nav2_colors(costmap, known), expected)


def test_nav2_colour_classes():
    costmap = np.array([[0, 252, 253, 254, 255, 126]], np.uint8)
    rgb = nav2_colors(costmap, np.ones(costmap.shape, bool))
    assert rgb.tolist() == [
        [[40, 170, 70], [230, 150, 30], [200, 60, 60], [150, 20, 20], [70, 70, 70], [135, 160, 50]]
    ]
    unseen = nav2_colors(costmap, np.zeros(costmap.shape, bool))
    assert unseen[0, 2].tolist() == [200, 60, 60]  # inscribed cells show even unobserved
    assert not unseen[0, [0, 1, 3, 4, 5]].any()
