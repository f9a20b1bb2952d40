"""``OffRoadNav-v0``: drive a skid-steer robot to a goal over off-road terrain."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from offroad.envs.allocator import release_free_heap
from offroad.envs.episode import episode_config, sample_mission_on_map
from offroad.envs.maps import GroundTruthMaps, OnlineMaps
from offroad.envs.observations import (
    EgoGridObservation,
    GoalObservation,
    LidarRangeObservation,
    StateObservation,
)
from offroad.envs.rewards import RewardConfig, StepOutcome, reward_keys
from offroad.mapping import limits
from offroad.mapping.config import MapperConfig
from offroad.mapping.config_base import validate_mapping
from offroad.sim.config import LidarConfig, WorldConfig

OBSERVATION_MODES = ("online", "ground_truth", "lidar")
REWARD_KEYS = reward_keys()
"""``info`` keys of the default reward terms (see :mod:`offroad.envs.rewards`)."""


#: Azimuth columns of the env's default LiDAR: 1 deg, one beam per 0.2 m map cell out to
#: 11.5 m, beyond the default crop's farthest cell (11.3 m). Against 450 and 900 columns
#: on the default world, the crop and the A* driver come out the same
#: (``bench/bench_lidar_resolution.py``), at 7-13% more env steps per second than 450.
DEFAULT_LIDAR_COLUMNS = 360


def default_env_world(lidar_columns: int = DEFAULT_LIDAR_COLUMNS) -> WorldConfig:
    """The env's default world: the default world with a VLP-16 of 16 x ``lidar_columns``
    beams (default :data:`DEFAULT_LIDAR_COLUMNS`, 360: 1 deg azimuth)."""
    return WorldConfig(lidar=LidarConfig(preset="vlp16", columns=lidar_columns))


def default_goal_distance(world_size: float) -> tuple[float, float]:
    """The env's default start-to-goal distance range for a square world of edge
    ``world_size`` metres: 0.3 to 0.6 times the edge (30-60 m on the default 100 m)."""
    return (0.3 * world_size, 0.6 * world_size)


def env_mapper(config: MapperConfig | dict | None) -> MapperConfig:
    """``config`` itself, :func:`default_env_mapper` for None, or for a dict that default
    with the dict's sections overriding its own (merged key by key, validated)."""
    if isinstance(config, MapperConfig):
        return config
    base = default_env_mapper()
    if config is None:
        return base
    if not isinstance(config, dict):
        raise TypeError(f"mapper_config must be a MapperConfig or a dict, got {config!r}")
    merged = base.model_dump()
    for key, value in config.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return validate_mapping(MapperConfig, merged, "mapper_config")


def default_env_mapper() -> MapperConfig:
    """The env's default mapper: every 2D layer, without the 3D voxel layer, with
    deferred traversability.

    The observation (occupancy, traversability, elevation, known mask) and the drivers
    read only the 2D layers; pass ``mapper_config=MapperConfig()`` to build the 3D
    semantic voxels (``env.unwrapped.maps.mapper.voxels``) as well. Traversability is
    computed when read: each step only around the robot, for the crop; the whole map
    when a driver reads the costmap. The values read are an eager update's (see
    ``TraversabilityConfig.deferred``).
    """
    config = MapperConfig()
    return config.model_copy(
        update={
            "voxels": config.voxels.model_copy(update={"enabled": False}),
            "traversability": config.traversability.model_copy(update={"deferred": True}),
        }
    )


def ground_truth_plan(gt: GroundTruthMaps, start_xy, goal_xy, cost: np.ndarray | None = None):
    """A* (1 m snap radius) from ``start_xy`` to ``goal_xy`` (world metres) on the
    ground-truth traversability costs; returns ``(plan, cost)``, ``cost`` being the float
    costs planned on (computed from ``gt`` unless given)."""
    from offroad.planning.astar import AStarPlanner
    from offroad.planning.costs import nav2_to_cost

    if cost is None:
        cost = nav2_to_cost(gt.costmap())
    start, goal = np.asarray(start_xy, float)[:2], np.asarray(goal_xy, float)[:2]
    return AStarPlanner(snap_radius=1.0).plan(gt.grid, cost, start, goal), cost


def shortest_drive(world, gt: GroundTruthMaps, tolerance: float) -> float:
    """Ground-truth shortest path length from start to goal, less ``tolerance`` (metres)."""
    from offroad.planning.smoothing import shortcut_path

    plan, cost = ground_truth_plan(gt, world.start, world.goal)
    if not plan.found:
        return float("inf")
    path = shortcut_path(gt.grid, ~np.isfinite(cost), plan.points_world)
    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    return max(length - tolerance, 0.0)


class OffRoadNavEnv(gym.Env):
    """Navigate to a goal 30–60 m away over a freshly seeded off-road world.

    The goal distance is ``goal_distance`` (default :func:`default_goal_distance`: 0.3
    to 0.6 times the terrain size, 30-60 m on the default 100 m world); the start and
    goal are drawn anew each episode (the world config's own mission is used only when
    the config is passed to ``reset(options={"world_config": ...})``).

    ## Action
    ``Box(-1, 1, (2,), float32)``, scaled to the robot's limits and clipped:

    | index | command | unit | scale |
    |---|---|---|---|
    | 0 | forward speed ``v`` | m/s | × ``max_speed`` (1.0) |
    | 1 | yaw rate ``omega`` | rad/s | × ``max_yaw_rate`` (2.0) |

    NaN, inf or a wrong shape raise ``ValueError`` before anything reaches MuJoCo.

    ## Observation
    A one-level ``Dict``:

    | key | space | content | unit |
    |---|---|---|---|
    | ``grid`` | ``(4, N, N)`` uint8 | egocentric map crop (``envs.observations``) | 0..255 |
    | ``lidar`` | ``(C, H/k)`` float32 | min-pooled ranges / max range | 1 |
    | ``goal`` | ``(3,)`` float32 | distance, sin and cos of the bearing (FLU) | m, 1, 1 |
    | ``state`` | ``(4,)`` float32 | forward speed, yaw rate, roll, pitch | m/s, rad/s, rad |

    ``grid`` is present in the ``online`` and ``ground_truth`` modes, ``lidar`` in the
    ``lidar`` mode.

    Observation modes: ``online`` (maps from ``mapping.Mapper`` and the LiDAR, default),
    ``ground_truth`` (privileged maps from the world's geometry, no LiDAR), ``lidar``
    (raw ranges; the env still maintains online maps for drivers that plan on them).
    Online maps use ``mapper_config``, by default :func:`default_env_mapper` (every 2D
    layer, no 3D voxels); a dict overrides sections of that default, e.g.
    ``{"dropoff": {"enabled": False}}`` (how sweeps and scenarios vary the mapper).

    ## Reward
    The weighted sum of named terms (:mod:`offroad.envs.rewards`), weighted by name by
    ``rewards`` (a :class:`RewardConfig` or a dict of its fields). Every weighted term
    is reported in ``info`` as ``reward_<name>`` (same keys from reset and step):

    | term | weight (default) | term value | unit |
    |---|---|---|---|
    | ``reward_progress`` | ``progress`` (1.0) | decrease of the goal distance | m |
    | ``reward_goal`` | ``goal`` (10.0) | 1 once, when the goal is reached | 1 |
    | ``reward_collision`` | ``collision`` (-0.5) | 1 per step touching a rock or trunk | 1 |
    | ``reward_rollover`` | ``rollover`` (-10.0) | 1 once, when rolled over | 1 |
    | ``reward_time`` | ``time`` (-0.01) | 1 per step | 1 |

    ## Episode end
    Terminated: goal within ``goal_tolerance`` m, rolled over, or left the map.
    Truncated: the registration's ``max_episode_steps`` (TimeLimit), or a simulation
    blow-up (``info["sim_unstable"] = True`` with ``info["sim_unstable_reason"]``).

    ## Timing
    | quantity | value | unit |
    |---|---|---|
    | control step | ``control_dt`` (0.1) | s |
    | LiDAR rate | one scan per control step (10 Hz) | |
    | LiDAR beams (default world) | 16 x ``DEFAULT_LIDAR_COLUMNS`` (360: 1 deg azimuth) | |
    | physics timestep | ``world_config.physics.timestep`` (0.005) | s |
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        *,
        world_config: WorldConfig | None = None,
        observation_mode: str = "online",
        grid_size: int = 64,
        grid_resolution: float = 0.25,
        map_resolution: float = 0.2,
        mapper_config: MapperConfig | dict | None = None,
        goal_distance: tuple[float, float] | None = None,
        goal_tolerance: float = 1.0,
        control_dt: float = 0.1,
        lidar_downsample: int = 5,
        new_world_each_episode: bool = True,
        episodes_per_world: int = 1,
        max_world_tries: int = 10,
        rewards: RewardConfig | dict | None = None,
        render_mode: str | None = None,
        render_third_person: bool = False,
    ) -> None:
        if observation_mode not in OBSERVATION_MODES:
            raise ValueError(
                f"observation_mode {observation_mode!r} is not one of {list(OBSERVATION_MODES)}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not one of ['rgb_array']")
        if not (math.isfinite(control_dt) and control_dt > 0):
            raise ValueError(f"control_dt must be > 0, got {control_dt}")
        if not (math.isfinite(goal_tolerance) and goal_tolerance > 0):
            raise ValueError(f"goal_tolerance must be > 0, got {goal_tolerance}")
        for name, value in (
            ("map_resolution", map_resolution),
            ("grid_resolution", grid_resolution),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        for name, value, hi in (
            ("grid_size", grid_size, 1024),
            ("lidar_downsample", lidar_downsample, 64),
            ("episodes_per_world", episodes_per_world, 100_000),
        ):
            if not (isinstance(value, int) and 1 <= value <= hi):
                raise ValueError(f"{name} must be an integer in [1, {hi}], got {value!r}")
        world = world_config if world_config is not None else default_env_world()
        substeps = control_dt / world.physics.timestep
        if substeps > limits.MAX_SUBSTEPS:
            raise limits.over_budget(
                "control_dt", control_dt, substeps, limits.MAX_SUBSTEPS, "physics steps per step"
            )
        cells = math.ceil(world.terrain.size / map_resolution) ** 2
        if cells > limits.MAX_GRID_CELLS:
            raise limits.over_budget(
                "map_resolution",
                map_resolution,
                cells,
                limits.MAX_GRID_CELLS,
                "map cells per layer",
            )
        self.world_config = world_config if world_config is not None else default_env_world()
        self.observation_mode = observation_mode
        self.map_resolution = float(map_resolution)
        self.mapper_config = env_mapper(mapper_config)
        if goal_distance is None:
            goal_distance = default_goal_distance(self.world_config.terrain.size)
        self.goal_distance = (float(goal_distance[0]), float(goal_distance[1]))
        self.goal_tolerance = float(goal_tolerance)
        self.control_dt = float(control_dt)
        self.new_world_each_episode = bool(new_world_each_episode)
        self.episodes_per_world = int(episodes_per_world)
        self._world_episodes = 0
        self.max_world_tries = int(max_world_tries)
        if rewards is None:
            rewards = RewardConfig()
        elif not isinstance(rewards, RewardConfig):
            rewards = RewardConfig.from_mapping(rewards, "rewards")
        self.rewards = rewards
        self.render_mode = render_mode
        self.render_third_person = bool(render_third_person)

        self._grid_obs = EgoGridObservation(size=grid_size, resolution=grid_resolution)
        self._goal_obs = GoalObservation(max_distance=200.0)
        self._state_obs = StateObservation()
        obs_spaces: dict[str, spaces.Space] = {}
        if observation_mode == "lidar":
            from offroad.sim.lidar import pattern_from_config

            pattern = pattern_from_config(self.world_config.lidar)
            self._lidar_obs = LidarRangeObservation(
                *pattern.shape, pattern.max_range, downsample=lidar_downsample
            )
            obs_spaces["lidar"] = self._lidar_obs.space()
        else:
            obs_spaces["grid"] = self._grid_obs.space()
        obs_spaces["goal"] = self._goal_obs.space()
        obs_spaces["state"] = self._state_obs.space()
        self.observation_space = spaces.Dict(obs_spaces)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

        self.world = None
        self.maps = None
        self.goal = np.zeros(2)
        self.path_world: np.ndarray | None = None
        self.render_costs = "traversability"
        """Costmap drawn by :meth:`render` (drivers set the one they plan on)."""
        self._episode_config: WorldConfig | None = None
        self._last_scan = None
        self._trail: list[np.ndarray] = []
        self._gt: GroundTruthMaps | None = None
        self._shortest: float | None = None
        self._camera = None

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode.

        Options:
            ``world_config``: a :class:`WorldConfig` (or dict) to use as is: a fixed
            scenario with its own seed and mission. Otherwise a new seed and mission are
            drawn from ``self.np_random``, with two exceptions when a world exists and no
            ``seed`` is given: with ``new_world_each_episode`` False the robot is put back
            at its start; with ``episodes_per_world`` k > 1, k - 1 episodes in a row keep
            the world and draw only a new mission in it (start and goal on passable
            ground-truth cells, the goal reachable), which skips the world build.
        """
        super().reset(seed=seed)
        options = options or {}
        from offroad.sim.world import World

        self._shortest = None
        reuse = self.world is not None and seed is None and "world_config" not in options
        mission = None
        if reuse and self.new_world_each_episode:
            reuse = self._world_episodes < self.episodes_per_world
            if reuse:
                mission = self._sample_mission_in_world()
                reuse = mission is not None
        if not reuse:
            self._gt = None
            self._world_episodes = 0
            if self.world is not None:
                self.close()
                # the last world and maps go by reference counting (they hold no
                # reference cycles, a test checks: no gc.collect, which took 0.16 s of
                # a 0.33 s world build), then their pages go back to the OS; a world
                # holds ~100 MB, and without this RSS wanders with the heap's high water
                self.world = self.maps = self._last_scan = None
                release_free_heap()
        if "world_config" in options:
            cfg = options["world_config"]
            cfg = cfg if isinstance(cfg, WorldConfig) else WorldConfig.model_validate(cfg)
            self.world = World(cfg)
        elif not reuse:
            self.world, self._gt = self._sample_reachable_world()
        else:
            if mission is not None:
                self.world.set_mission(mission.start, mission.goal)
            self.world.reset()
        self._world_episodes += 1
        self._episode_config = self.world.config
        self.goal = np.array(self.world.goal, dtype=float)
        if self.observation_mode == "ground_truth":
            self.maps = self.ground_truth_maps()
        else:
            self.maps = OnlineMaps(self.world, self.map_resolution, self.mapper_config)
        self.path_world = None
        self._steps = 0
        state = self.world.robot_state()
        self._trail = [state.position[:2].copy()]
        self._sense(state)
        self._prev_distance = self._distance(state)
        info = self._info(state, self.rewards.zero(), success=False)
        return self._observe(state), info

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,), got {a.shape}")
        a0, a1 = a.tolist()
        if not (math.isfinite(a0) and math.isfinite(a1)):
            raise ValueError(f"action must be finite, got {[a0, a1]}")
        robot = self.world.robot
        v = min(max(a0, -1.0), 1.0) * robot.max_speed
        omega = min(max(a1, -1.0), 1.0) * robot.max_yaw_rate
        stability = self.world.step(v, omega, self.control_dt)
        self._steps += 1
        if not stability.ok:
            rewards = self.rewards.zero()
            state = self.world.robot_state() if np.all(np.isfinite(self.world.data.qpos)) else None
            info = self._info(state, rewards, success=False)
            info["sim_unstable"] = True
            info["sim_unstable_reason"] = stability.reason
            obs = self._observe(state) if state is not None else self._blank_observation()
            return obs, 0.0, False, True, info

        state = self.world.robot_state()
        self._trail.append(state.position[:2].copy())
        self._sense(state)
        distance = self._distance(state)
        success = distance <= self.goal_tolerance
        off_map = not self.maps.grid.contains_point(state.position)
        rewards = self.rewards.terms(
            StepOutcome(
                prev_distance=self._prev_distance,
                distance=distance,
                reached_goal=success,
                touching_obstacle=bool(state.touching_obstacle),
                rolled_over=bool(state.rolled_over),
                roll=float(state.pose[3]),
                pitch=float(state.pose[4]),
                dt=self.control_dt,
            )
        )
        self._prev_distance = distance
        terminated = bool(success or state.rolled_over or off_map)
        info = self._info(state, rewards, success=success)
        info["off_map"] = bool(off_map)
        return self._observe(state), float(sum(rewards.values())), terminated, False, info

    # ------------------------------------------------------------------ internals
    def _sample_reachable_world(self):
        """A new world whose goal is reachable from the start on the ground-truth map."""
        from offroad.sim.world import World

        reasons = []
        for _ in range(self.max_world_tries):
            cfg = episode_config(self.world_config, self.np_random, self.goal_distance)
            world = World(cfg)
            gt = GroundTruthMaps(world, self.map_resolution, self.mapper_config)
            plan, _ = ground_truth_plan(gt, world.start, world.goal)
            if plan.found:
                return world, gt
            reasons.append(plan.reason)
        raise RuntimeError(
            f"no world with a reachable goal in {self.max_world_tries} tries: {reasons}"
        )

    def _sample_mission_in_world(self):
        """A new mission in the current world (see :meth:`reset`), or None."""
        from offroad.planning.costs import nav2_to_cost

        gt = self.ground_truth_maps()
        cost = nav2_to_cost(gt.costmap())
        size = self.world_config.terrain.size
        for _ in range(self.max_world_tries):
            m = sample_mission_on_map(self.np_random, gt.grid, cost, size, self.goal_distance)
            if m is None:
                return None
            if ground_truth_plan(gt, m.start, m.goal, cost)[0].found:
                return m
        return None

    def _sense(self, state=None) -> None:
        if self.observation_mode == "ground_truth":
            self._last_scan = None
            return
        self._last_scan = self.world.scan()
        self.maps.update(self.world, self._last_scan, state)

    def _distance(self, state) -> float:
        p, g = state.position, self.goal
        return math.hypot(float(p[0] - g[0]), float(p[1] - g[1]))

    def _observe(self, state) -> dict[str, np.ndarray]:
        pose2d = state.pose2d
        obs: dict[str, np.ndarray] = {}
        if self.observation_mode == "lidar":
            obs["lidar"] = self._lidar_obs.observe(self._last_scan.ranges)
        else:
            obs["grid"] = self._grid_obs.observe(self.maps, pose2d, float(state.position[2]))
        obs["goal"] = self._goal_obs.observe(pose2d, self.goal)
        obs["state"] = self._state_obs.observe(state)
        return obs

    def _blank_observation(self) -> dict[str, np.ndarray]:
        return {k: np.zeros(s.shape, s.dtype) for k, s in self.observation_space.spaces.items()}

    def _info(self, state, rewards: dict[str, float], success: bool) -> dict[str, Any]:
        info: dict[str, Any] = dict(rewards)
        info["success"] = bool(success)
        info["sim_unstable"] = False
        info["time"] = self._steps * self.control_dt
        info["goal"] = self.goal.copy()
        if state is not None:
            info["pose"] = state.pose.copy()
            info["distance_to_goal"] = self._distance(state)
            info["collision"] = bool(state.touching_obstacle)
            info["rolled_over"] = bool(state.rolled_over)
        return info

    @property
    def last_scan(self):
        """The :class:`offroad.sim.lidar.LidarScan` fused at the latest step or reset
        (ranges, labels, hit flags; origin and directions in the world frame), or None in
        ``ground_truth`` mode and before the first reset."""
        return self._last_scan

    # ------------------------------------------------------------------ privileged access
    def costmap(self, source: str = "traversability") -> tuple[Any, np.ndarray]:
        """``(GridSpec, Nav2 uint8 costmap)`` of the env's current map (for classical
        drivers; privileged in ``lidar`` mode, where the observation carries no map).

        ``source`` is ``"traversability"`` or ``"occupancy"`` (occupancy-only costs).
        """
        return self.maps.grid, self.maps.costmap(source)

    def drop_hazard(self) -> np.ndarray | None:
        """The online map's drop-off cost per cell (see
        :meth:`offroad.envs.maps.OnlineMaps.drop_hazard`), or None."""
        return self.maps.drop_hazard()

    def set_goal_distance(self, goal_distance: tuple[float, float]) -> None:
        """Goal distance range (metres) for the next sampled episodes (curriculum hook)."""
        lo, hi = float(goal_distance[0]), float(goal_distance[1])
        if not 0 <= lo <= hi:
            raise ValueError(
                f"goal_distance must be (min, max) with 0 <= min <= max, got {goal_distance}"
            )
        self.goal_distance = (lo, hi)

    def shortest_path_length(self) -> float:
        """Shortest drive (metres) from the start to within ``goal_tolerance`` of the goal on
        the ground-truth map: the A* path, line-of-sight shortcut over passable cells, less
        the tolerance; inf if there is none. Computed once per episode (the SPL reference).
        """
        if self._shortest is None:
            self._shortest = shortest_drive(
                self.world, self.ground_truth_maps(), self.goal_tolerance
            )
        return float(self._shortest)

    @property
    def grid_observation(self) -> EgoGridObservation:
        """The ``grid`` observation type (its ``observe`` crops any map source)."""
        return self._grid_obs

    def ground_truth_maps(self) -> GroundTruthMaps:
        """The episode's ground-truth maps (privileged), computed at most once per episode."""
        if self._gt is None:
            self._gt = GroundTruthMaps(self.world, self.map_resolution, self.mapper_config)
        return self._gt

    def set_path(self, path_world: np.ndarray | None) -> None:
        """Path to draw in renders, ``[K, 2]`` world metres (drivers call this)."""
        self.path_world = None if path_world is None else np.asarray(path_world, dtype=float)

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from offroad.envs.render import map_view

        state = self.world.robot_state()
        image = map_view(
            self.maps,
            state.pose2d,
            self.goal,
            self.path_world,
            costs=self.render_costs,
            driven_world=np.asarray(self._trail),
        )
        if self.render_third_person:
            from offroad.envs.render import side_by_side
            from offroad.sim.render import ChaseCamera

            if self._camera is None:
                self._camera = ChaseCamera(self.world, width=image.shape[1], height=image.shape[0])
            image = side_by_side(image, self._camera.render())
        return image

    def close(self) -> None:
        if self._camera is not None:
            self._camera.close()
            self._camera = None
