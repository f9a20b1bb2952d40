"""Closed-loop driver: plan on the costmap, follow with RPP, replan, detect being stuck.

Pure: each :meth:`PlanningDriver.step` takes the costmap (a 2D :class:`GridSpec` plus Nav2
``uint8`` costs), the robot pose ``(x, y, yaw)`` (world, metres/radians), the goal
``(x, y)`` and the time ``t`` (s), and returns ``(v, omega)`` with a status. Nothing here
knows the simulator.

The driver plans with any :class:`~offroad.planning.planner.GridPlanner`; the default
configuration's (:class:`~offroad.planning.dstar_lite.DStarLitePlanner`) answers the first
plan on a grid geometry and goal with A* and later replans with a D* Lite search that
repairs only the changed cells.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from scipy import ndimage

from offroad.mapping.grid import GridSpec
from offroad.planning.astar import AStarPlanner
from offroad.planning.costs import nav2_to_cost
from offroad.planning.follower import RegulatedPurePursuit
from offroad.planning.planner import GridPlanner
from offroad.planning.result import OutsideMapError, PlanResult
from offroad.planning.smoothing import shortcut_path_by_cost, smooth_path


class DriverStatus(StrEnum):
    """What the driver is doing."""

    DRIVING = "driving"
    REACHED = "reached"
    NO_PATH = "no_path"
    STUCK = "stuck"


@dataclass(frozen=True)
class DriveCommand:
    """Output of one driver step.

    Attributes:
        v: Forward speed command, m/s (robot FLU frame).
        omega: Yaw-rate command, rad/s.
        status: Driver status.
        reason: Human-readable explanation of the status.
        path_world: ``[K, 2]`` path being followed (world metres), for rendering.
        recoveries: Recoveries used so far for this goal.
        replanned: Whether this step ran the global planner.
        planner: Engine of the last plan (its ``PlanResult.stats["planner"]``, e.g.
            ``"astar"`` or ``"dstar_lite"``; ``""`` if none).
    """

    v: float
    omega: float
    status: DriverStatus
    reason: str
    path_world: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    recoveries: int = 0
    replanned: bool = False
    planner: str = ""


@dataclass(kw_only=True, eq=False, repr=False)
class PlanningDriver:
    """Goal-seeking driver; build it with :func:`offroad.planning.config.make_driver`.

    Args:
        planner: Global planner on the float costmap.
        follower: Path tracker.
        unknown_cost: Cost of unknown cells in ``[0, 1]`` (``None``: impassable).
        inscribed_is_lethal: Treat Nav2 inscribed cells (253) as impassable.
        shortcut: Line-of-sight shortcut the planned path.
        shortcut_max_cost: Shortcuts only cross cells with cost up to this (fraction of 252).
        smooth: Smooth the path (never crossing impassable cells).
        smoothing_spacing: Resampling step of the smoothed path, m.
        replan_rate_hz: Rate of periodic replans, Hz.
        goal_tolerance: Distance to the goal that counts as reached, m.
        stuck_timeout: Seconds without progress that count as stuck.
        stuck_min_progress: Translation that counts as progress, m.
        stuck_min_rotation: Rotation that counts as progress, rad.
        progress_window: The robot must end each window of this many seconds at least
            ``progress_min_distance`` from where it began it, or it counts as stuck
            (rocking in place resets the ``stuck_timeout`` check but not this one), s.
        progress_min_distance: Net translation per progress window, m.
        keepout_radius: Radius of the disk on the path ahead that each stuck event makes
            impassable to the planner for the rest of the episode, m (0: none). Kept-out
            disks that block every route are forgotten.
        keepout_ahead: Path distance from the robot to that disk's centre, m.
        max_recoveries: Recoveries before giving up (status ``stuck``).
        backup_speed: Reverse speed during a recovery, m/s.
        backup_duration: Reverse time, s (skipped if the cell behind is impassable).
        recovery_turn_rate: Turn rate during a recovery, rad/s (direction alternates).
        recovery_turn_duration: Turn time, s.
    """

    planner: GridPlanner
    follower: RegulatedPurePursuit
    unknown_cost: float | None = 0.2
    inscribed_is_lethal: bool = True
    shortcut: bool = True
    shortcut_max_cost: float = 0.5
    smooth: bool = True
    smoothing_spacing: float = 0.2
    replan_rate_hz: float = 1.0
    goal_tolerance: float = 1.0
    stuck_timeout: float = 5.0
    stuck_min_progress: float = 0.25
    stuck_min_rotation: float = 0.5
    progress_window: float = 15.0
    progress_min_distance: float = 1.0
    keepout_radius: float = 0.5
    keepout_ahead: float = 0.6
    max_recoveries: int = 3
    backup_speed: float = 0.3
    backup_duration: float = 1.5
    recovery_turn_rate: float = 1.0
    recovery_turn_duration: float = 1.5

    def __post_init__(self) -> None:
        for name in (
            "replan_rate_hz",
            "goal_tolerance",
            "stuck_timeout",
            "progress_window",
            "progress_min_distance",
        ):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"{name} must be > 0, got {val!r}")
        for name in ("keepout_radius", "keepout_ahead"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {val!r}")
        if not isinstance(self.planner, GridPlanner):
            raise TypeError(
                f"planner must have plan(spec, cost, start, goal) and reset(), got "
                f"{type(self.planner).__name__}"
            )
        self.reset()

    @property
    def replan_period(self) -> float:
        """Seconds between periodic replans."""
        return 1.0 / self.replan_rate_hz

    # ------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the goal, the path, the planner's and the follower's state and all
        recovery state."""
        self.planner.reset()
        self.follower.clear()
        self._goal: tuple[float, float] | None = None
        self._plan: PlanResult | None = None
        self._path = np.zeros((0, 2))
        self._last_plan_t = -math.inf
        self._anchor: np.ndarray | None = None
        self._anchor_t = 0.0
        self._recoveries = 0
        self._recovery_t0: float | None = None
        self._recovery_backup = True
        self._gave_up_reason = ""
        self._no_path_reason = ""
        self._last_v = 0.0
        self._planner_used = ""
        self._plan_hazard: np.ndarray | None = None
        self._trail: deque[tuple[float, float, float]] = deque()
        self._keepout: np.ndarray | None = None  # [nx, ny] bool, cells the robot failed at

    @property
    def path_world(self) -> np.ndarray:
        """Current path ``[K, 2]`` (world metres)."""
        return self._path

    def _out(self, v, omega, status, reason, replanned=False) -> DriveCommand:
        self._last_v = float(v)
        return DriveCommand(
            v=float(v),
            omega=float(omega),
            status=status,
            reason=reason,
            path_world=self._path.copy(),
            recoveries=self._recoveries,
            replanned=replanned,
            planner=self._planner_used,
        )

    # ------------------------------------------------------------ main step
    def step(
        self,
        spec: GridSpec,
        costmap: np.ndarray,
        pose,
        goal,
        t: float,
        speed: float | None = None,
        hazard: np.ndarray | None = None,
    ) -> DriveCommand:
        """One control step.

        Args:
            spec: 2D grid geometry of ``costmap``.
            costmap: ``[nx, ny]`` uint8 Nav2 costs.
            pose: Robot ``(x, y, yaw)``, world frame, metres and radians.
            goal: Goal ``(x, y)``, world frame, metres.
            t: Time, seconds (monotone).
            speed: Measured forward speed, m/s (default: the last command).
            hazard: ``[nx, ny]`` drop-off cost of each cell in [0, 1] on ``spec`` (0:
                none, > 0: a suspected drop, 1: a proven one), e.g.
                :attr:`offroad.mapping.dropoff.DropoffLayer.cost`; None: no drop-off
                layer. The follower slows near suspected drops on the path, the driver
                replans when the path's drop evidence changes (an edge resolved), and a
                ``no_path`` whose every route crosses a proven drop says so.

        Returns:
            The command and status.
        """
        pose = np.asarray(pose, dtype=float).ravel()
        if pose.size < 3 or not np.all(np.isfinite(pose[:3])):
            raise ValueError(f"pose must be finite (x, y, yaw), got {pose!r}")
        goal_xy = np.asarray(goal, dtype=float).ravel()
        if goal_xy.size < 2 or not np.all(np.isfinite(goal_xy[:2])):
            raise ValueError(f"goal must be finite (x, y), got {goal!r}")
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        if spec.ndim != 2 or tuple(np.shape(costmap)) != tuple(spec.shape):
            raise ValueError(
                f"costmap has shape {np.shape(costmap)} but the grid has shape {spec.shape}"
            )
        goal_t = (float(goal_xy[0]), float(goal_xy[1]))
        if goal_t != self._goal:
            self.reset()
            self._goal = goal_t
        if hazard is not None:
            hazard = np.asarray(hazard)
            if hazard.shape != tuple(spec.shape):
                raise ValueError(
                    f"hazard has shape {hazard.shape} but the grid has shape {spec.shape}"
                )
        cost = map_cost = nav2_to_cost(costmap, self.unknown_cost, self.inscribed_is_lethal)
        if self._keepout is not None:
            if self._keepout.shape != cost.shape:
                self._keepout = None  # a new grid: the old cells mean nothing on it
            else:
                cost = map_cost.copy()
                cost[self._keepout] = np.inf
        speed = self._last_v if speed is None else float(speed)

        if self._gave_up_reason:
            return self._out(0.0, 0.0, DriverStatus.STUCK, self._gave_up_reason)
        if math.hypot(pose[0] - goal_t[0], pose[1] - goal_t[1]) <= self.goal_tolerance:
            self._anchor = None
            return self._out(0.0, 0.0, DriverStatus.REACHED, "within goal tolerance")

        # Recovery manoeuvre in progress: back up, then turn, then replan.
        if self._recovery_t0 is not None:
            cmd = self._recovery_command(t)
            if cmd is not None:
                return self._out(
                    cmd[0],
                    cmd[1],
                    DriverStatus.DRIVING,
                    f"recovering ({self._recoveries}/{self.max_recoveries})",
                )
            self._recovery_t0 = None
            self._last_plan_t = -math.inf
            self._anchor = None

        # Stuck detection (only while driving a path).
        if self._plan is not None and self._plan.found and self._is_stuck(pose, t):
            self._recoveries += 1
            if self._recoveries > self.max_recoveries:
                self._recoveries = self.max_recoveries
                self._gave_up_reason = (
                    f"no progress for {self.stuck_timeout:.1f} s after "
                    f"{self.max_recoveries} recoveries"
                )
                return self._out(0.0, 0.0, DriverStatus.STUCK, self._gave_up_reason)
            self._keep_out(spec, cost)
            self._start_recovery(spec, cost, pose, t)
            cmd = self._recovery_command(t)
            return self._out(
                cmd[0] if cmd else 0.0,
                cmd[1] if cmd else 0.0,
                DriverStatus.DRIVING,
                f"recovering ({self._recoveries}/{self.max_recoveries})",
            )

        replanned = False
        ahead = self._hazard_ahead(spec, hazard)
        if self._needs_replan(spec, cost, t) or (ahead is not None and ahead[1]):
            replanned = True
            self._replan(spec, cost, pose, goal_t, t, hazard)
            if self._keepout is not None and not (self._plan and self._plan.found):
                # the kept-out spots block every route: forget them rather than give up
                self._keepout = None
                cost = map_cost
                self._replan(spec, cost, pose, goal_t, t, hazard)
            ahead = self._hazard_ahead(spec, hazard)
        if self._plan is None or not self._plan.found:
            self._anchor = None
            return self._out(0.0, 0.0, DriverStatus.NO_PATH, self._no_path_reason, replanned)

        pose_cost = self._cost_at(spec, cost, pose)
        v, omega = self.follower.compute_velocity(
            pose, speed, pose_cost=pose_cost, hazard_dist=math.inf if ahead is None else ahead[0]
        )
        return self._out(v, omega, DriverStatus.DRIVING, "following path", replanned)

    # ------------------------------------------------------------ drop-offs
    def _hazard_ahead(self, spec: GridSpec, hazard: np.ndarray | None):
        """``(path distance to the first suspected drop ahead, m; whether the drop
        evidence of the path cells ahead changed since the plan)``, within twice the
        hazard scaling distance; None without a layer or a path. A change (an edge
        resolved, a drop proven) triggers a replan."""
        if hazard is None or len(self._path) == 0 or self._plan_hazard is None:
            return None
        i = min(self.follower.progress_index, len(self._path) - 1)
        along = self._path_along[i:] - self._path_along[i]
        n = int(np.searchsorted(along, 2.0 * self.follower.hazard_scaling_dist, "right"))
        idx, ok = self._path_cells[i : i + n], self._path_ok[i : i + n]
        h = np.zeros(n, np.float32)
        h[ok] = hazard[idx[ok, 0], idx[ok, 1]]
        hit = np.flatnonzero(h > 0.0)
        dist = float(along[hit[0]]) if hit.size else math.inf
        changed = not np.array_equal(h, self._plan_hazard[i : i + n])
        return dist, changed

    def _remember_path_hazard(self, spec: GridSpec, hazard: np.ndarray | None) -> None:
        """Keep the path's cells and their drop evidence at plan time."""
        if hazard is None or len(self._path) == 0:
            self._plan_hazard = None
            return
        seg = np.linalg.norm(np.diff(self._path, axis=0), axis=1)
        self._path_along = np.concatenate([[0.0], np.cumsum(seg)])
        self._path_cells, self._path_ok = spec.world_to_index(self._path)
        h = np.zeros(len(self._path), np.float32)
        ok = self._path_ok
        h[ok] = hazard[self._path_cells[ok, 0], self._path_cells[ok, 1]]
        self._plan_hazard = h

    def _drop_reason(self, spec, cost, pose, goal, hazard) -> str:
        """Why no route exists when every one crosses a proven drop, or ``""``."""
        if hazard is None:
            return ""
        proven = hazard >= 1.0
        if not proven.any():
            return ""
        # the proven drops and their inflation ring, passable: is there a path then?
        ring = max(1, int(math.ceil(self.follower.inscribed_radius / spec.resolution)))
        near = ndimage.binary_dilation(proven, iterations=ring + 1)
        relaxed = np.where(near & ~np.isfinite(cost), 1.0, cost)
        try:
            found = AStarPlanner().plan(spec, relaxed, pose, goal).found
        except OutsideMapError:
            return ""
        if not found:
            return ""
        return (
            f"every route crosses a drop-off that cannot be descended "
            f"({int(proven.sum())} cells proven past the critical drop)"
        )

    # ------------------------------------------------------------ planning
    def _needs_replan(self, spec: GridSpec, cost: np.ndarray, t: float) -> bool:
        if self._plan is None or t - self._last_plan_t >= self.replan_period:
            return True
        return self._path_blocked(spec, cost)

    def _path_blocked(self, spec: GridSpec, cost: np.ndarray) -> bool:
        """Whether a cell of the remaining planned path is now impassable."""
        if self._plan is None or not self._plan.found:
            return False
        pts = self._plan.points_world
        if len(self._path):
            # Skip the part already driven past.
            p = self._path[min(self.follower.progress_index, len(self._path) - 1)]
            start = int(np.argmin(np.linalg.norm(pts - p, axis=1)))
            pts = pts[start:]
        idx, ok = spec.world_to_index(pts)
        idx = idx[ok]
        return bool(np.any(~np.isfinite(cost[idx[:, 0], idx[:, 1]])))

    def _replan(self, spec, cost, pose, goal, t, hazard=None) -> None:
        self._last_plan_t = t
        try:
            result = self.planner.plan(spec, cost, pose, goal)
        except OutsideMapError as exc:
            self._set_no_path(str(exc))
            return
        self._planner_used = result.stats.get("planner", "")
        if not result.found:
            self._set_no_path(self._drop_reason(spec, cost, pose, goal, hazard) or result.reason)
            return
        self._plan = result
        self._path = self._post_process(spec, cost, result.points_world, pose)
        self.follower.set_path(self._path)
        self._remember_path_hazard(spec, hazard)

    def _set_no_path(self, reason: str) -> None:
        self._plan = None
        self._path = np.zeros((0, 2))
        self._no_path_reason = reason
        self._plan_hazard = None
        self.follower.clear()

    def _post_process(self, spec, cost, points, pose) -> np.ndarray:
        path = np.asarray(points, dtype=float)
        # Start from the robot's actual position, not its cell centre.
        path = np.concatenate([pose[None, :2], path[1:]], axis=0) if len(path) > 1 else path
        blocked = ~np.isfinite(cost)
        if self.shortcut and len(path) > 2:
            # Shortcuts never cross costlier terrain than the planned path does there
            # (the planner went around mud for a reason), nor cells above the cap.
            capped = np.where(cost > self.shortcut_max_cost, np.inf, cost)
            path = shortcut_path_by_cost(spec, capped, path)
        if self.smooth and len(path) > 1:
            path = smooth_path(spec, blocked, path, spacing=self.smoothing_spacing)
        return path

    # ------------------------------------------------------------ stuck / recovery
    def _is_stuck(self, pose: np.ndarray, t: float) -> bool:
        """No translation or rotation for ``stuck_timeout``, or too little net translation
        over the last ``progress_window``."""
        fresh = self._anchor is None
        if fresh:
            self._anchor = pose[:3].copy()
            self._anchor_t = t
            self._trail.clear()
        trail = self._trail
        trail.append((t, float(pose[0]), float(pose[1])))
        while len(trail) > 1 and trail[1][0] <= t - self.progress_window:
            trail.popleft()
        t0, x0, y0 = trail[0]
        if t - t0 >= self.progress_window and (
            math.hypot(pose[0] - x0, pose[1] - y0) < self.progress_min_distance
        ):
            return True
        if fresh:
            return False
        moved = math.hypot(pose[0] - self._anchor[0], pose[1] - self._anchor[1])
        turned = abs((pose[2] - self._anchor[2] + math.pi) % (2 * math.pi) - math.pi)
        if moved >= self.stuck_min_progress or turned >= self.stuck_min_rotation:
            self._anchor = pose[:3].copy()
            self._anchor_t = t
            return False
        return t - self._anchor_t > self.stuck_timeout

    def _keep_out(self, spec: GridSpec, cost: np.ndarray) -> None:
        """Make the disk ``keepout_ahead`` along the path impassable from now on (the
        cost of this step included): the replan after the recovery goes another way."""
        if self.keepout_radius <= 0.0 or len(self._path) == 0:
            return
        i = min(self.follower.progress_index, len(self._path) - 1)
        seg = np.linalg.norm(np.diff(self._path[i:], axis=0), axis=1)
        along = np.concatenate([[0.0], np.cumsum(seg)])
        k = min(int(np.searchsorted(along, self.keepout_ahead)), len(along) - 1)
        centre = self._path[i + k]
        if self._keepout is None:
            self._keepout = np.zeros(spec.shape, bool)
        res, shape = spec.resolution, np.asarray(spec.shape[:2])
        lo = np.clip(np.floor((centre - self.keepout_radius - spec.lower) / res), 0, shape - 1)
        hi = np.clip(np.floor((centre + self.keepout_radius - spec.lower) / res), 0, shape - 1)
        cx, cy = np.meshgrid(
            np.arange(lo[0], hi[0] + 1, dtype=np.int64),
            np.arange(lo[1], hi[1] + 1, dtype=np.int64),
            indexing="ij",
        )
        centres = spec.lower + (np.stack([cx, cy], axis=-1) + 0.5) * res
        inside = np.linalg.norm(centres - centre, axis=-1) <= self.keepout_radius
        self._keepout[cx[inside], cy[inside]] = True
        cost[self._keepout] = np.inf

    def _start_recovery(self, spec, cost, pose, t) -> None:
        self._recovery_t0 = t
        behind = pose[:2] - 0.5 * np.array([math.cos(pose[2]), math.sin(pose[2])])
        idx, ok = spec.world_to_index(behind)
        self._recovery_backup = bool(ok) and bool(np.isfinite(cost[idx[0], idx[1]]))

    def _recovery_command(self, t: float) -> tuple[float, float] | None:
        dt = t - self._recovery_t0
        backup = self.backup_duration if self._recovery_backup else 0.0
        if dt < backup:
            return -self.backup_speed, 0.0
        if dt < backup + self.recovery_turn_duration:
            sign = 1.0 if self._recoveries % 2 == 1 else -1.0
            return 0.0, sign * self.recovery_turn_rate
        return None

    @staticmethod
    def _cost_at(spec: GridSpec, cost: np.ndarray, pose: np.ndarray) -> float:
        idx, ok = spec.world_to_index(pose[:2])
        if not ok:
            return float("nan")
        c = float(cost[idx[0], idx[1]])
        return c if math.isfinite(c) else 1.0
