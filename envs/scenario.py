"""Scripted scenarios: a YAML world, a mission, driver settings and expected outcomes.

A scenario file (``assets/scenarios/NAME.yaml``)::

    description: The short way runs through bushes; the long way round is clear.
    world:                      # a offroad.sim.config.WorldConfig, without its mission
      seed: 3
      terrain: {size: 40, hills: {amplitude: 0.0}, random_ramps: 0}
      objects:
        rocks: {count: 0}
        placed: [{kind: bush, position: [0, 0], size: 1.6}]
        fields: [{kind: bush, region: [-2, -6, 2, 6], density: 20}]
    mission:
      start: [-12, 0, 0]        # x [m], y [m], yaw [rad]
      goal: [12, 0]             # x [m], y [m]
      lidar: vlp16              # preset
      lidar_columns: 360        # azimuth columns (default: the env's, 360)
      time_limit: 80            # seconds
      observation_mode: online
    runs:                       # one closed-loop run per driver (and mapper) setting
      - driver: {costs: traversability}
        expect:
          reach_goal: {within: 60}
          pass_through: [{box: [-2, -1, 2, 1]}]
      - driver: {costs: occupancy}
        expect:
          never_enter: [{box: [-2, -1, 2, 1]}]
      - driver: {planner: rrt_star}   # a planner other than the default (dstar_lite)
        expect:
          reach_goal: {within: 60}

Expected outcomes (all optional, all must hold):

| key | passes when |
|---|---|
| ``reach_goal: {within: T}`` | the goal is reached within T s |
| ``no_collision: true`` | the robot never touches a rock or trunk |
| ``report_no_path: {within: T}`` | the driver reports ``no_path`` or ``stuck`` within T s |
| ``never_enter: [region, ...]`` | no recorded pose lies in any region |
| ``pass_through: [region, ...]`` | some recorded pose lies in every region |
| ``max_path_length: L`` | the driven path is at most L m |
| ``max_tilt_deg: A`` | roll and pitch stay within ±A degrees (the robot avoided steep ground) |
| ``peak_tilt_at_least_deg: A`` | roll or pitch reached A degrees (it drove onto steep ground) |
| ``end_cause: C`` | the episode ended by C (``goal``, ``no_path``, ``rolled_over``, ...) |
| ``reason_contains: S`` | the driver's last reason contains S |

A region is ``{box: [xmin, ymin, xmax, ymax]}`` or ``{circle: [x, y, r]}`` (metres).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, ValidationError, field_validator, model_validator

from offroad.assets import ASSETS_DIR
from offroad.envs.offroad_nav import DEFAULT_LIDAR_COLUMNS
from offroad.envs.outcome import EndCause, EpisodeTally, row_status
from offroad.envs.recording import RecordOptions, written_files
from offroad.mapping.atomic import check_file_name
from offroad.mapping.config_base import (
    Section,
    format_validation_error,
    read_yaml,
    validate_mapping,
)
from offroad.mapping.grid import GridSpec
from offroad.planning.planner import DEFAULT_PLANNER, check_planner_name
from offroad.sim.config import LidarConfig, MissionConfig, WorldConfig

SCENARIO_DIR = ASSETS_DIR / "scenarios"
Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


_Model = Section


class Region(_Model):
    """An axis-aligned box or a circle in the world frame, metres."""

    box: tuple[Finite, Finite, Finite, Finite] | None = None
    circle: tuple[Finite, Finite, Positive] | None = None

    @model_validator(mode="after")
    def _one(self) -> Region:
        if (self.box is None) == (self.circle is None):
            raise ValueError("a region needs exactly one of 'box' or 'circle'")
        if self.box is not None and (self.box[2] <= self.box[0] or self.box[3] <= self.box[1]):
            raise ValueError(f"box {list(self.box)} must be [xmin, ymin, xmax, ymax]")
        return self

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Bool mask of the ``[N, 2]`` points inside."""
        xy = np.atleast_2d(xy)
        if self.box is not None:
            x0, y0, x1, y1 = self.box
            return (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)
        cx, cy, r = self.circle
        return np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) <= r


class Within(_Model):
    within: Positive
    """Seconds."""


class Expect(_Model):
    reach_goal: Within | None = None
    no_collision: bool = False
    report_no_path: Within | None = None
    never_enter: list[Region] = []
    pass_through: list[Region] = []
    max_path_length: Positive | None = None
    max_tilt_deg: Annotated[float, Field(gt=0.0, lt=90.0)] | None = None
    peak_tilt_at_least_deg: Annotated[float, Field(gt=0.0, lt=90.0)] | None = None
    end_cause: EndCause | None = None
    reason_contains: str | None = None


class DriverSettings(_Model):
    kind: Literal["astar", "random"] = "astar"
    costs: Literal["traversability", "occupancy"] = "traversability"
    """Plan on traversability (default) or on occupancy alone."""
    unknown_cost: Annotated[float, Field(ge=0.0)] | None = 0.2
    """Cost of never-observed cells; null makes them impassable."""
    planner: str = DEFAULT_PLANNER
    """Global planner of the ``astar`` driver, a name in ``offroad.planning.planner.PLANNERS``."""

    @field_validator("planner")
    @classmethod
    def _known_planner(cls, planner: str) -> str:
        return check_planner_name(planner)

    @model_validator(mode="after")
    def _planner_needs_planning(self) -> DriverSettings:
        if self.kind == "random" and self.planner != DEFAULT_PLANNER:
            raise ValueError("planner applies to the astar driver only")
        return self

    @property
    def name(self) -> str:
        """``random``, ``astar`` or ``astar-occupancy``, with ``-PLANNER`` appended for a
        planner other than the default and ``-unknown-lethal`` when never-observed cells
        are impassable."""
        if self.kind == "random":
            return "random"
        name = "astar" if self.costs == "traversability" else "astar-occupancy"
        if self.planner != DEFAULT_PLANNER:
            name += f"-{self.planner}"
        return name + ("-unknown-lethal" if self.unknown_cost is None else "")


class Run(_Model):
    driver: DriverSettings = DriverSettings()
    mapper: dict[str, Any] = {}
    """Sections of the env's online mapper to override (``MapperConfig`` keys), e.g.
    ``{dropoff: {enabled: false}}``."""
    expect: Expect = Expect()

    @field_validator("mapper")
    @classmethod
    def _valid_mapper(cls, v: dict[str, Any]) -> dict[str, Any]:
        from offroad.envs.offroad_nav import env_mapper

        env_mapper(v)  # raises naming the key and the value
        return v


class Mission(_Model):
    start: tuple[Finite, Finite, Finite]
    goal: tuple[Finite, Finite]
    lidar: Literal["vlp16", "hdl32", "os1_64", "planar"] = "vlp16"
    lidar_columns: Annotated[int, Field(ge=8, le=8192)] | None = DEFAULT_LIDAR_COLUMNS
    time_limit: Positive = 120.0
    observation_mode: Literal["online", "ground_truth"] = "online"
    goal_tolerance: Positive = 1.0


class Scenario(_Model):
    """A validated scenario (see the module docstring for the file format)."""

    name: str
    """Plain file name (letters, digits, ``_ . + -``, spaces): the output files are named
    after it; defaults to the file's name."""
    description: str = ""
    world: dict[str, Any] = {}
    mission: Mission
    runs: list[Run] = [Run()]
    slow: bool = False
    """Long closed-loop run (marked slow in the test suite; still run)."""

    @field_validator("name")
    @classmethod
    def _plain_name(cls, name: str) -> str:
        return check_file_name(name, "name")

    def world_config(self) -> WorldConfig:
        """The scenario's WorldConfig with its mission and LiDAR preset."""
        m = self.mission
        data = dict(self.world)
        if "mission" in data:
            raise ValueError("world.mission is not allowed: give the mission under 'mission'")
        lidar = dict(data.pop("lidar", {}))
        lidar.update({"preset": m.lidar, "columns": m.lidar_columns})
        data["lidar"] = LidarConfig.model_validate(lidar)
        data["mission"] = MissionConfig(start=m.start, goal=m.goal)
        return WorldConfig.model_validate(data)


def scenario_path(name: str | Path) -> Path:
    """Path of a packaged scenario by name, or the path given if it is a file."""
    p = Path(name)
    if p.suffix in (".yaml", ".yml") and p.exists():
        return p
    q = SCENARIO_DIR / f"{name}.yaml"
    if not q.exists():
        raise FileNotFoundError(
            f"no scenario named {str(name)!r} (known: {', '.join(list_scenarios())})"
        )
    return q


def list_scenarios() -> list[str]:
    """Names of the packaged scenarios, sorted."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def load_scenario(name: str | Path) -> Scenario:
    """Load and validate a scenario file; every error names the file, key path and value."""
    path = scenario_path(name)
    data = read_yaml(path, "scenario")
    data.setdefault("name", path.stem)
    scenario = validate_mapping(Scenario, data, str(path))
    try:
        scenario.world_config()
    except ValidationError as exc:
        msg = format_validation_error(exc)
        raise ValueError(
            f"{path}: world.{msg}" if not msg.startswith("mission") else f"{path}: {msg}"
        ) from exc
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    return scenario


def check_buildable(scenario: Scenario, world, maps) -> None:
    """Raise ``ValueError`` if the start or goal sits inside an obstacle."""
    from offroad.sim.semantics import SemanticClass

    blocked = (SemanticClass.ROCK, SemanticClass.TREE_TRUNK)
    for name, xy in (("mission.start", world.start[:2]), ("mission.goal", world.goal)):
        (i, j), inside = maps.grid.world_to_index(np.asarray(xy))
        if not inside:
            raise ValueError(f"{scenario.name}: {name} {tuple(xy)} is off the map")
        label = world.ground_truth.semantic_bev(GridSpec((xy[0] - 0.1, xy[1] - 0.1), 0.2, (1, 1)))
        label = label[0, 0]
        if label in blocked:
            raise ValueError(
                f"{scenario.name}: {name} {tuple(float(v) for v in xy)} lies inside "
                f"a {SemanticClass(label).name.lower()}"
            )


def evaluate_run(run: Run, trace: dict) -> tuple[bool, str]:
    """Check a run's expectations against its trace; ``(passed, reason)``."""
    e = run.expect
    poses = trace["poses"]
    fails = []
    if e.reach_goal is not None:
        t = trace["success_time"]
        if t is None:
            fails.append(
                f"goal not reached ({trace['final_distance']:.1f} m left, driver "
                f"{trace['status']}: {trace['reason']})"
            )
        elif t > e.reach_goal.within:
            fails.append(f"goal reached at {t:.1f} s > {e.reach_goal.within} s")
    if e.no_collision and trace["collisions"]:
        fails.append(f"{trace['collisions']} collision steps")
    if e.report_no_path is not None:
        t = trace["no_path_time"]
        if t is None:
            fails.append(f"driver never reported no_path/stuck (status {trace['status']})")
        elif t > e.report_no_path.within:
            fails.append(f"no_path reported at {t:.1f} s > {e.report_no_path.within} s")
    for k, region in enumerate(e.never_enter):
        if np.any(region.contains(poses)):
            fails.append(f"entered never_enter[{k}]")
    for k, region in enumerate(e.pass_through):
        if not np.any(region.contains(poses)):
            fails.append(f"did not pass through pass_through[{k}]")
    if e.max_path_length is not None and trace["path_length"] > e.max_path_length:
        fails.append(f"path {trace['path_length']:.1f} m > {e.max_path_length} m")
    if e.max_tilt_deg is not None and trace["max_tilt_deg"] > e.max_tilt_deg:
        fails.append(f"tilted {trace['max_tilt_deg']:.1f} deg > {e.max_tilt_deg} deg")
    if e.peak_tilt_at_least_deg is not None and trace["max_tilt_deg"] < e.peak_tilt_at_least_deg:
        fails.append(f"peak tilt {trace['max_tilt_deg']:.1f} deg < {e.peak_tilt_at_least_deg} deg")
    if e.end_cause is not None and trace["end_cause"] != str(e.end_cause):
        fails.append(f"ended by {trace['end_cause']}, not {e.end_cause}")
    if e.reason_contains is not None and e.reason_contains not in trace["reason"]:
        fails.append(f"driver reason {trace['reason']!r} lacks {e.reason_contains!r}")
    return (not fails), ("; ".join(fails) if fails else "all expectations met")


def run_scenario(
    scenario: Scenario | str,
    run_index: int = 0,
    *,
    out: str | Path | None = None,
    record: bool = False,
    frame_every: int = 5,
    logs: RecordOptions | None = None,
) -> dict:
    """Run one of the scenario's runs closed-loop; returns its trace and verdict.

    With ``out``, writes ``NAME-DRIVER.gif`` (if ``record``) and ``NAME-DRIVER.json``.
    With ``logs``, also records the run (``NAME-DRIVER.mcap``, ``NAME-DRIVER.rrd`` or a
    live viewer; see :class:`~offroad.envs.recording.RecordOptions`); the trace's
    ``recordings`` lists the files.
    """
    import json

    from offroad.envs.drivers import PlannerDriver, RandomDriver
    from offroad.envs.offroad_nav import OffRoadNavEnv
    from offroad.planning.config import DriverConfig, GridPlannerConfig, PlanningConfig

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    run = scenario.runs[run_index]
    m = scenario.mission
    cfg = scenario.world_config()
    env = OffRoadNavEnv(
        world_config=cfg,
        observation_mode=m.observation_mode,
        goal_tolerance=m.goal_tolerance,
        mapper_config=run.mapper or None,
        render_mode="rgb_array" if record else None,
    )
    stem = f"{scenario.name}-{run.driver.name}"
    stepper = env if logs is None else logs.wrap(env, name=lambda _: stem)
    obs, info = stepper.reset(seed=cfg.seed, options={"world_config": cfg})
    check_buildable(scenario, env.world, env.ground_truth_maps())
    if run.driver.kind == "random":
        driver = RandomDriver(seed=cfg.seed)
    else:
        planning = PlanningConfig(
            planner=GridPlannerConfig(kind=run.driver.planner),
            driver=DriverConfig(unknown_cost=run.driver.unknown_cost),
        )
        driver = PlannerDriver(env, planning, costs=run.driver.costs)
    driver.reset()
    steps = int(math.ceil(m.time_limit / env.control_dt))
    tally = EpisodeTally(info)
    frames = None
    if record:
        from offroad.envs.figures import EpisodeFrames

        frames = EpisodeFrames(
            env,
            f"{scenario.name} ({run.driver.name}): robot yellow, plan blue, driven path "
            "white, goal ring",
        )
    success_time = no_path_time = None
    status = reason = ""
    for k in range(1, steps + 1):
        obs, _, terminated, truncated, info = stepper.step(driver.act(obs, info))
        status = str(getattr(driver, "status", "") or "")
        reason = driver.last.reason if getattr(driver, "last", None) else ""
        ended = tally.step(terminated, truncated, info, status)
        if record and k % frame_every == 0:
            frames.add()
        if info["success"]:
            success_time = info["time"]
        if tally.cause in (EndCause.NO_PATH, EndCause.STUCK):
            no_path_time = info["time"]
        if ended:
            break
    tally.out_of_steps()
    trace = {
        "scenario": scenario.name,
        "driver": run.driver.name,
        "poses": np.array(tally.poses),
        "collisions": tally.collision_steps,
        "path_length": tally.path_length,
        "time": info["time"],
        "max_tilt_deg": tally.max_tilt_deg,
        "max_roll_deg": tally.max_roll_deg,
        "max_pitch_deg": tally.max_pitch_deg,
        "success_time": success_time,
        "no_path_time": no_path_time,
        "status": row_status(tally.success, status),
        "end_cause": str(tally.cause),
        "reason": reason,
        "final_distance": info.get("distance_to_goal", float("nan")),
        "sim_unstable": info["sim_unstable"],
    }
    passed, verdict = evaluate_run(run, trace)
    trace["passed"], trace["verdict"] = passed, verdict
    if out is not None:
        from offroad.mapping.atomic import atomic_write_bytes, output_path

        out = Path(out)
        stem = f"{scenario.name}-{run.driver.name}"
        gif_path = output_path(out, f"{stem}.gif", "scenario name")
        json_path = output_path(out, f"{stem}.json", "scenario name")
        if record:
            frames.add()
            atomic_write_bytes(gif_path, frames.gif(100 * frame_every))
        summary = {k: v for k, v in trace.items() if k != "poses"}
        summary["path_world"] = trace["poses"].round(3).tolist()
        atomic_write_bytes(json_path, json.dumps(summary, indent=2).encode())
    stepper.close()
    if logs is not None:
        trace["recordings"] = [str(p) for p in written_files(stepper)]
    return trace


def results_table(traces: list[dict]) -> str:
    """Markdown table, one row per scenario x driver."""
    lines = [
        "| scenario | driver | result | reason | end | time [s] | path [m] | collisions | "
        "max tilt [deg] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for t in traces:
        lines.append(
            f"| {t['scenario']} | {t['driver']} | {'pass' if t['passed'] else 'FAIL'} | "
            f"{t['verdict']} | {t.get('end_cause', '')} | {t['time']:.1f} | "
            f"{t['path_length']:.1f} | {t['collisions']} | "
            f"{t.get('max_tilt_deg', float('nan')):.1f} |"
        )
    return "\n".join(lines) + "\n"
