"""Planning on 2D costmaps: A*, D* Lite, RRT* (one :class:`GridPlanner` interface, one
:data:`PLANNERS` table), path smoothing, Regulated Pure Pursuit and a closed-loop driver.

Arrays in, arrays out: float cost arrays ``[nx, ny]`` on a :class:`offroad.mapping.grid.GridSpec`
(``np.inf`` = impassable; :func:`offroad.planning.costs.nav2_to_cost` converts Nav2 ``uint8``),
world poses ``(x, y, yaw)`` in metres and radians. Nothing here imports the simulator.
"""

from offroad.planning.astar import AStarPlanner, path_cost
from offroad.planning.config import (
    DriverConfig,
    FollowerConfig,
    GridPlannerConfig,
    PlanningConfig,
    RRTStarConfig,
    make_driver,
    make_follower,
    make_planner,
)
from offroad.planning.costs import nav2_to_cost, validate_cost
from offroad.planning.driver import DriveCommand, DriverStatus, PlanningDriver
from offroad.planning.dstar_lite import DStarLite, DStarLitePlanner
from offroad.planning.follower import RegulatedPurePursuit
from offroad.planning.planner import PLANNERS, GridPlanner
from offroad.planning.result import OutsideMapError, PlanResult
from offroad.planning.rrt import RRTStarPlanner
from offroad.planning.smoothing import line_of_sight, resample_path, shortcut_path, smooth_path

__all__ = [
    "PLANNERS",
    "AStarPlanner",
    "DStarLite",
    "DStarLitePlanner",
    "DriveCommand",
    "DriverConfig",
    "DriverStatus",
    "FollowerConfig",
    "GridPlanner",
    "GridPlannerConfig",
    "OutsideMapError",
    "PlanResult",
    "PlanningConfig",
    "PlanningDriver",
    "RRTStarConfig",
    "RRTStarPlanner",
    "RegulatedPurePursuit",
    "line_of_sight",
    "make_driver",
    "make_follower",
    "make_planner",
    "nav2_to_cost",
    "path_cost",
    "resample_path",
    "shortcut_path",
    "smooth_path",
    "validate_cost",
]
