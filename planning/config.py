"""Configuration of the planning stack: pydantic sections (YAML-loadable) and the factories.

The factories unpack each section into plain keyword arguments, so the algorithms never see
the configuration tree.
"""

from __future__ import annotations

from pydantic import Field, field_validator

from offroad.mapping.config_base import Section as _Section
from offroad.planning.driver import PlanningDriver
from offroad.planning.follower import RegulatedPurePursuit
from offroad.planning.planner import DEFAULT_PLANNER, PLANNERS, GridPlanner, check_planner_name


class RRTStarConfig(_Section):
    """Options of the ``rrt_star`` planner (see :class:`~offroad.planning.rrt.RRTStarPlanner`)."""

    max_iterations: int = Field(5000, ge=1, description="samples per query")
    step: float = Field(1.0, gt=0.0, description="steering distance, metres")
    goal_bias: float = Field(0.05, ge=0.0, le=1.0, description="probability of sampling the goal")
    goal_tolerance: float = Field(1.0, gt=0.0, description="metres")
    seed: int = Field(0, ge=0)


class GridPlannerConfig(_Section):
    """Global planner: which one (a name in :data:`~offroad.planning.planner.PLANNERS`),
    its move model and endpoint snapping, and the options of the sampling planner."""

    kind: str = Field(
        DEFAULT_PLANNER,
        description="a name in offroad.planning.planner.PLANNERS; the default, dstar_lite, "
        "plans with A* on a new grid or goal and repairs with D* Lite while they stay put",
    )
    cost_weight: float = Field(3.0, ge=0.0, description="w in step * res * (1 + w * cost)")
    corner_cutting: bool = Field(False, description="astar and dstar_lite only")
    snap_radius: float = Field(1.0, ge=0.0, description="metres")
    rrt_star: RRTStarConfig = RRTStarConfig()

    @field_validator("kind")
    @classmethod
    def _known_planner(cls, kind: str) -> str:
        return check_planner_name(kind)


class FollowerConfig(_Section):
    """Regulated Pure Pursuit, Nav2 parameter names (see :class:`RegulatedPurePursuit`)."""

    desired_linear_vel: float = Field(1.0, gt=0.0)
    lookahead_dist: float = Field(0.6, gt=0.0)
    min_lookahead_dist: float = Field(0.3, gt=0.0)
    max_lookahead_dist: float = Field(0.9, gt=0.0)
    lookahead_time: float = Field(1.5, gt=0.0)
    use_velocity_scaled_lookahead_dist: bool = True
    use_regulated_linear_velocity_scaling: bool = True
    regulated_linear_scaling_min_radius: float = Field(0.9, gt=0.0)
    regulated_linear_scaling_min_speed: float = Field(0.25, ge=0.0)
    use_cost_regulated_linear_velocity_scaling: bool = True
    cost_scaling_dist: float = Field(0.6, gt=0.0)
    cost_scaling_gain: float = Field(1.0, ge=0.0)
    inflation_cost_scaling_factor: float = Field(3.0, gt=0.0)
    inscribed_radius: float = Field(0.3, ge=0.0)
    use_rotate_to_heading: bool = True
    rotate_to_heading_min_angle: float = Field(0.785, ge=0.0)
    rotate_to_heading_angular_vel: float = Field(1.8, gt=0.0)
    max_angular_accel: float = Field(3.2, gt=0.0)
    approach_velocity_scaling_dist: float = Field(0.6, ge=0.0)
    min_approach_linear_velocity: float = Field(0.05, ge=0.0)
    max_angular_vel: float = Field(2.0, gt=0.0)
    use_interpolation: bool = True
    use_hazard_regulated_linear_velocity_scaling: bool = True
    hazard_scaling_dist: float = Field(2.0, gt=0.0, description="metres")
    regulated_hazard_min_speed: float = Field(0.2, ge=0.0, description="m/s")


class DriverConfig(_Section):
    """Closed-loop behaviour: reading the costmap, post-processing the path, replanning,
    goal test, stuck detection and recovery."""

    unknown_cost: float | None = Field(
        0.2,
        ge=0.0,
        description="cost of unknown (255) cells; null = impassable. Below the cost of known "
        "costly terrain (mud 0.7, water 0.8), so unexplored ground is not mistaken for mud",
    )
    inscribed_is_lethal: bool = True
    shortcut: bool = True
    shortcut_max_cost: float = Field(
        0.5, ge=0.0, description="line-of-sight shortcuts only cross cells up to this cost"
    )
    smooth: bool = True
    smoothing_spacing: float = Field(0.2, gt=0.0, description="metres")
    replan_rate_hz: float = Field(1.0, gt=0.0)
    goal_tolerance: float = Field(1.0, gt=0.0, description="metres")
    stuck_timeout: float = Field(5.0, gt=0.0, description="seconds without progress")
    stuck_min_progress: float = Field(0.25, gt=0.0, description="metres that count as progress")
    stuck_min_rotation: float = Field(0.5, gt=0.0, description="radians that count as progress")
    progress_window: float = Field(
        15.0,
        gt=0.0,
        description="seconds: the robot must end each such window progress_min_distance from "
        "where it began it, or it counts as stuck (catches rocking in place, e.g. sliding "
        "back on a climb, that the stuck_timeout check resets on)",
    )
    progress_min_distance: float = Field(1.0, gt=0.0, description="metres")
    keepout_radius: float = Field(
        0.5,
        ge=0.0,
        description="metres; each stuck event makes a disk this wide on the path ahead "
        "impassable to the planner for the rest of the episode (where the robot failed to "
        "pass), so that the replan goes another way (forgotten if they block every "
        "route); 0 disables",
    )
    keepout_ahead: float = Field(
        0.6, ge=0.0, description="metres along the path from the robot to the disk's centre"
    )
    max_recoveries: int = Field(3, ge=0)
    backup_speed: float = Field(0.3, ge=0.0, description="m/s")
    backup_duration: float = Field(1.5, ge=0.0, description="seconds")
    recovery_turn_rate: float = Field(1.0, ge=0.0, description="rad/s")
    recovery_turn_duration: float = Field(1.5, ge=0.0, description="seconds")


class PlanningConfig(_Section):
    """All planning sections."""

    planner: GridPlannerConfig = GridPlannerConfig()
    follower: FollowerConfig = FollowerConfig()
    driver: DriverConfig = DriverConfig()


def make_planner(config: GridPlannerConfig | None = None) -> GridPlanner:
    """The planner its section names (defaults if None)."""
    config = config or GridPlannerConfig()
    return PLANNERS[config.kind](config)


def make_follower(config: FollowerConfig) -> RegulatedPurePursuit:
    """Regulated Pure Pursuit from its section."""
    return RegulatedPurePursuit(**config.model_dump())


def make_driver(config: PlanningConfig | None = None) -> PlanningDriver:
    """:class:`PlanningDriver` from a :class:`PlanningConfig` (defaults if None)."""
    config = config or PlanningConfig()
    return PlanningDriver(
        planner=make_planner(config.planner),
        follower=make_follower(config.follower),
        **config.driver.model_dump(),
    )
