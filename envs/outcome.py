"""How an episode ended, and its running totals: one bookkeeping for every episode loop.

``offroad run`` / ``offroad eval`` rows, the demo's ``metrics.json`` and the scenario
traces all come from an :class:`EpisodeTally`, so they report the same quantities the
same way, each with its :class:`EndCause`.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import Any

import numpy as np


class EndCause(StrEnum):
    """Why an episode ended."""

    GOAL = "goal"
    """Reached the goal (within the goal tolerance)."""
    ROLLED_OVER = "rolled_over"
    """``|roll|`` or ``|pitch|`` past the robot's roll-over limit."""
    OFF_MAP = "off_map"
    """Left the map."""
    TIME_LIMIT = "time_limit"
    """Ran out of steps (the env's time limit or the runner's step budget)."""
    SIM_UNSTABLE = "sim_unstable"
    """The simulation blew up (``info["sim_unstable_reason"]`` says how)."""
    NO_PATH = "no_path"
    """The driver found no path to the goal and stopped."""
    STUCK = "stuck"
    """The driver made no progress through its recoveries and gave up."""


#: Driver statuses that end an episode (the planning driver's give-up states).
DRIVER_STOPS = {"no_path": EndCause.NO_PATH, "stuck": EndCause.STUCK}


def end_cause(
    terminated: bool, truncated: bool, info: dict[str, Any], driver_status: str | None = None
) -> EndCause | None:
    """The end cause after a step, or None while the episode goes on.

    Args:
        terminated, truncated: The step's flags.
        info: The step's info (``success``, ``sim_unstable``, ``rolled_over``,
            ``off_map``).
        driver_status: The driver's status after the step (``no_path`` and ``stuck`` end
            the episode), if it has one.
    """
    if info.get("success"):
        return EndCause.GOAL
    if info.get("sim_unstable"):
        return EndCause.SIM_UNSTABLE
    if info.get("rolled_over"):
        return EndCause.ROLLED_OVER
    if info.get("off_map"):
        return EndCause.OFF_MAP
    if driver_status in DRIVER_STOPS:
        return DRIVER_STOPS[driver_status]
    if truncated or terminated:
        return EndCause.TIME_LIMIT
    return None


class EpisodeTally:
    """Running totals of one episode, fed the reset info and then every step's.

    Attributes:
        poses: Robot ``(x, y)`` after reset and after each step, metres, world frame.
        path_length: Distance driven, metres.
        collision_steps: Steps touching a rock or trunk.
        max_tilt_deg: Largest ``|roll|`` or ``|pitch|`` seen, degrees.
        max_roll_deg: Largest ``|roll|`` seen, degrees.
        max_pitch_deg: Largest ``|pitch|`` seen, degrees.
        steps: Steps taken.
        cause: The end cause once the episode has ended (see :meth:`step`).
        info: The latest info.
    """

    def __init__(self, reset_info: dict[str, Any]) -> None:
        self.poses = [np.asarray(reset_info["pose"][:2], dtype=float).copy()]
        self.path_length = 0.0
        self.collision_steps = 0
        self.max_tilt_deg = 0.0
        self.max_roll_deg = 0.0
        self.max_pitch_deg = 0.0
        self.steps = 0
        self.cause: EndCause | None = None
        self.info = reset_info

    def step(
        self, terminated: bool, truncated: bool, info: dict[str, Any], driver_status=None
    ) -> bool:
        """Add one step; True when the episode has ended (then :attr:`cause` is set)."""
        self.steps += 1
        self.info = info
        if "pose" in info:
            xy = np.asarray(info["pose"][:2], dtype=float)
            self.path_length += float(np.hypot(*(xy - self.poses[-1])))
            self.poses.append(xy.copy())
            roll, pitch = np.degrees(np.abs(np.asarray(info["pose"][3:5], dtype=float)))
            self.max_roll_deg = max(self.max_roll_deg, float(roll))
            self.max_pitch_deg = max(self.max_pitch_deg, float(pitch))
            self.max_tilt_deg = max(self.max_roll_deg, self.max_pitch_deg)
        self.collision_steps += int(info.get("collision", False))
        self.cause = end_cause(terminated, truncated, info, driver_status)
        return self.cause is not None

    def out_of_steps(self) -> None:
        """The runner's step budget ran out before the episode ended."""
        if self.cause is None:
            self.cause = EndCause.TIME_LIMIT

    @property
    def success(self) -> bool:
        return self.cause is EndCause.GOAL

    def spl(self, shortest: float) -> float:
        """Success weighted by path length: ``success * shortest / max(driven, shortest)``
        (0 without a finite shortest path)."""
        if not math.isfinite(shortest):
            return 0.0
        return float(self.success * shortest / max(self.path_length, shortest, 1e-9))


def row_status(success: bool, driver_status: str | None) -> str:
    """The status column of an episode row: ``reached`` on success, else the driver's
    last status (``driving`` for drivers without one)."""
    if success:
        return "reached"
    return str(driver_status) if driver_status else "driving"
