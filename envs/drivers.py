"""Drivers for ``OffRoadNav-v0``: ``act(obs, info) -> action`` and ``reset()``.

Actions are the env's normalised ``(v / max_speed, omega / max_yaw_rate)`` in [-1, 1].
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from offroad.planning.config import PlanningConfig, make_driver
from offroad.planning.driver import DriveCommand, DriverStatus


class Driver(Protocol):
    """The common driver interface."""

    def reset(self) -> None: ...

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray: ...


class RandomDriver:
    """Uniformly random actions (a lower baseline), seeded.

    Args:
        seed: Seed of the driver's own generator.
    """

    def __init__(self, seed: int | None = None) -> None:
        self._seed = seed
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self._seed)

    def act(self, obs, info) -> np.ndarray:
        return self._rng.uniform(-1.0, 1.0, 2).astype(np.float32)


class PlannerDriver:
    """The classical baseline: planning's :class:`~offroad.planning.driver.PlanningDriver`
    on the env's own costmap (the planner its configuration names; by default A* with
    D* Lite replanning).

    Privileged access, documented: it reads the env's map (``env.costmap()``: the online
    mapper's costmap in ``online`` and ``lidar`` modes, the ground-truth costmap in
    ``ground_truth`` mode) and the robot pose from ``info["pose"]``, instead of the
    egocentric observation. In ``lidar`` mode the observation holds no map at all, so this
    is what lets the same driver run in every mode.

    Args:
        env: The (possibly wrapped) ``OffRoadNavEnv``.
        config: Planning configuration (planner, follower, driver sections).
        costs: ``"traversability"`` (default) or ``"occupancy"``: plan on occupancy alone,
            where every LiDAR-occupied cell is an obstacle and slopes are invisible.
    """

    def __init__(
        self, env, config: PlanningConfig | None = None, costs: str = "traversability"
    ) -> None:
        from offroad.envs.maps import COSTMAP_SOURCES

        if costs not in COSTMAP_SOURCES:
            raise ValueError(f"costs {costs!r} is not one of {list(COSTMAP_SOURCES)}")
        self.env = env.unwrapped
        self.driver = make_driver(config)
        self.costs = costs
        self.env.render_costs = costs
        self.last: DriveCommand | None = None

    def reset(self) -> None:
        self.driver.reset()
        self.last = None

    @property
    def status(self) -> DriverStatus | None:
        return None if self.last is None else self.last.status

    def act(self, obs, info) -> np.ndarray:
        env = self.env
        grid, costmap = env.costmap(self.costs)
        pose = info["pose"]
        pose2d = np.array([pose[0], pose[1], pose[5]])
        speed = float(obs["state"][0]) if "state" in obs else None
        # the drop-off evidence goes with the traversability costs it is part of
        hazard = env.drop_hazard() if self.costs == "traversability" else None
        cmd = self.driver.step(
            grid, costmap, pose2d, info["goal"], float(info["time"]), speed=speed, hazard=hazard
        )
        self.last = cmd
        env.set_path(cmd.path_world)
        robot = env.world.robot
        return np.clip(
            np.array([cmd.v / robot.max_speed, cmd.omega / robot.max_yaw_rate], dtype=np.float32),
            -1.0,
            1.0,
        )


class PolicyDriver:
    """A trained stable-baselines3 policy.

    Args:
        model: A loaded SB3 model, or the path of a PPO ``model.zip``: loaded without
            running code from the file (:func:`offroad.envs.policy_io.load_ppo`), for the
            spaces of ``env``.
        env: The env the policy drives (needed with a path).
        deterministic: Use the policy's mode instead of sampling.
    """

    def __init__(self, model, env=None, deterministic: bool = True) -> None:
        if isinstance(model, (str, bytes)) or hasattr(model, "__fspath__"):
            from offroad.envs.policy_io import load_ppo

            if env is None:
                raise ValueError("PolicyDriver: a model path needs the env (its spaces)")
            path = model.decode() if isinstance(model, bytes) else model
            model = load_ppo(path, env.observation_space, env.action_space)
        self.model = model
        self.deterministic = bool(deterministic)

    def reset(self) -> None:
        """Stateless (feed-forward policies)."""

    def act(self, obs, info) -> np.ndarray:
        action, _ = self.model.predict(obs, deterministic=self.deterministic)
        return np.asarray(action, dtype=np.float32)


#: Driver names without an argument (``ppo:PATH`` and ``py:MODULE:FACTORY`` take one).
DRIVER_NAMES = ("astar", "astar-occupancy", "random", "ppo")
_KNOWN_DRIVERS = ", ".join(f"'{n}'" for n in (*DRIVER_NAMES, "ppo:PATH", "py:MODULE:FACTORY"))


def check_driver_name(name: str) -> None:
    """Raise the ``ValueError`` of :func:`make_driver_by_name` for a name it rejects,
    without building anything."""
    if name in DRIVER_NAMES:
        return
    if name.startswith("ppo:") and len(name) > 4:
        from pathlib import Path

        if not Path(name[4:]).is_file():
            raise ValueError(f"driver {name!r}: {name[4:]}: no such model file")
        return
    if name.startswith("py:"):
        module, _, attr = name[3:].partition(":")
        if module and attr:
            return
        raise ValueError(f"driver {name!r}: expected 'py:MODULE:FACTORY'")
    raise ValueError(f"driver {name!r} is not one of {_KNOWN_DRIVERS}")


def make_driver_by_name(name: str, env, *, seed: int | None = None) -> Driver:
    """``"astar"`` (a :class:`PlannerDriver` with the default planning configuration),
    ``"astar-occupancy"``, ``"random"``, ``"ppo"`` (the policy shipped for the env's
    observation mode, :func:`offroad.envs.policy_io.shipped_policy`), ``"ppo:PATH"``, or
    ``"py:MODULE:FACTORY"`` (your own driver: ``FACTORY(env, seed)`` imported from
    ``MODULE``, which must be importable where the run executes); raises ``ValueError``
    otherwise."""
    if name.startswith("py:"):
        import importlib

        module, _, attr = name[3:].partition(":")
        if not module or not attr:
            raise ValueError(f"driver {name!r}: expected 'py:MODULE:FACTORY'")
        try:
            factory = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"driver {name!r}: {exc}") from None
        return factory(env, seed)
    if name == "astar":
        return PlannerDriver(env)
    if name == "astar-occupancy":
        return PlannerDriver(env, costs="occupancy")
    if name == "random":
        return RandomDriver(seed)
    if name.startswith("ppo:"):
        return PolicyDriver(name[4:], env)
    if name == "ppo":
        from offroad.envs.policy_io import shipped_policy

        return PolicyDriver(shipped_policy(env.unwrapped.observation_mode), env)
    raise ValueError(f"driver {name!r} is not one of {_KNOWN_DRIVERS}")
