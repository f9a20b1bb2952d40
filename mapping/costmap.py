"""Nav2-style costmaps: cost values, inflation and ROS map_server / OccupancyGrid export."""

from __future__ import annotations

# Nav2 cost values (nav2_costmap_2d/cost_values.hpp).
FREE_SPACE = 0
MAX_NON_OBSTACLE = 252
INSCRIBED_INFLATED_OBSTACLE = 253
LETHAL_OBSTACLE = 254
NO_INFORMATION = 255
