"""World assembly: terrain, objects, robot and LiDAR composed into one MuJoCo model.

Each component adds its own part to a shared :class:`mujoco.MjSpec` and keeps handles
to the elements it created; the world compiles the spec and binds the components to
the compiled model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from offroad.mapping.sweep import compose, compose_many, interpolate_poses
from offroad.sim.casters import Caster, MujocoCaster
from offroad.sim.config import WorldConfig
from offroad.sim.ground_truth import GroundTruth
from offroad.sim.lidar import Lidar, LidarScan, pattern_from_config
from offroad.sim.objects import LIDAR_GEOMGROUP, ObjectField
from offroad.sim.robot import Robot, RobotState, yaw_quat
from offroad.sim.semantics import CLASS_TABLE, NUM_CLASSES, SemanticClass
from offroad.sim.terrain import Terrain

SETTLE_TIME = 0.5
"""Seconds of physics run at build/reset so that the robot rests on its wheels."""
MAX_SPEED_UNSTABLE = 50.0
"""A base speed above this (m/s or rad/s) means the simulation has blown up."""
MAX_CONSTRAINT_FORCE = 1e5
"""A contact/constraint force above this (N, 200 times the robot's weight) means the
simulation has blown up."""


@dataclass(frozen=True)
class Stability:
    """Result of a simulation health check."""

    ok: bool
    reason: str = ""


_STABLE_OK, _STABLE_NONFINITE, _STABLE_SPEED, _STABLE_FORCE = range(4)
_STABLE = Stability(True)


@njit(cache=True)
def _stability(qpos, qvel, root_dof, efc_force, max_speed, max_force):
    """``(code, value)``: ``_STABLE_OK``; or the first failed check and its value (the
    base's largest speed component, or the largest constraint force)."""
    for v in qpos:
        if not np.isfinite(v):
            return _STABLE_NONFINITE, 0.0
    for v in qvel:
        if not np.isfinite(v):
            return _STABLE_NONFINITE, 0.0
    speed = 0.0
    for i in range(root_dof, root_dof + 6):
        speed = max(speed, abs(qvel[i]))
    if speed > max_speed:
        return _STABLE_SPEED, speed
    force = 0.0
    for v in efc_force:
        if v != v:
            return _STABLE_FORCE, np.nan
        force = max(force, abs(v))
    if force > max_force:
        return _STABLE_FORCE, force
    return _STABLE_OK, force


class World:
    """A complete simulated world.

    | element | frame | unit |
    |---|---|---|
    | world | ENU, origin at the terrain centre | m |
    | robot base | FLU, origin at axle height | m, rad |
    | LiDAR | FLU at the ``lidar`` site | m |

    Args:
        config: Validated world configuration (defaults to the default world).
        rng: Optional generator to draw the world from (e.g. a Gymnasium env's
            ``np_random``); defaults to one seeded with ``config.seed``.
    """

    def __init__(
        self, config: WorldConfig | None = None, *, rng: np.random.Generator | None = None
    ):
        self.config = config = config if config is not None else WorldConfig()
        if rng is None:
            rng = np.random.default_rng(config.seed)
        terrain_rng, object_rng, lidar_rng = rng.spawn(3)
        self._lidar_seed = lidar_rng.bit_generator.seed_seq
        start, goal = config.start, config.goal
        self.start = np.array(start, dtype=float)
        self.goal = np.array(goal, dtype=float)

        # Components, each building its own part.
        self.terrain = Terrain.from_config(
            config.terrain, terrain_rng, keep_clear=[start[:2], goal]
        )
        pad = config.terrain.pad_radius
        self.objects = ObjectField.from_config(
            config.objects,
            self.terrain,
            object_rng,
            keep_clear=[(start[0], start[1], pad), (goal[0], goal[1], pad)],
        )
        self.robot = Robot.from_config(config.robot, lidar_height=config.lidar.mount_height)

        spec = mujoco.MjSpec()
        spec.modelname = "offroad_world"
        spec.option.timestep = config.physics.timestep
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.visual.global_.offwidth = 1280
        spec.visual.global_.offheight = 960
        spec.visual.map.zfar = 200.0
        sky = spec.add_texture()
        sky.name = "sky"
        sky.type = mujoco.mjtTexture.mjTEXTURE_SKYBOX
        sky.builtin = mujoco.mjtBuiltin.mjBUILTIN_GRADIENT
        sky.rgb1 = [0.55, 0.7, 0.9]
        sky.rgb2 = [0.9, 0.93, 0.97]
        sky.width = sky.height = 256
        light = spec.worldbody.add_light()
        light.name = "sun"
        light.pos = [0.0, 0.0, 60.0]
        light.dir = [0.3, 0.2, -1.0]
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        self.terrain.add_to_spec(spec)
        self.objects.add_to_spec(spec)
        z0 = float(self.terrain.height_at(start[0], start[1])) + Robot.WHEEL_RADIUS + 0.05
        self.robot.attach(spec, start[0], start[1], z0, start[2])
        self.spec = spec
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.robot.bind(self.model)
        # a view of the data's warning counter, read after every step
        self._bad_qacc = self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC]

        # Geom -> semantic class lookup, built once from the handles.
        labels = np.zeros(self.model.ngeom, dtype=np.uint8)
        labels[self.model.geom(self.terrain.geom.name).id] = SemanticClass.TERRAIN
        self.geom_part = np.full(self.model.ngeom, -1, dtype=np.int64)
        for k, part in enumerate(self.objects.parts):
            labels[self.model.geom(part.name).id] = part.label
            self.geom_part[self.model.geom(part.name).id] = k
        labels[self.robot.geom_ids] = SemanticClass.ROBOT
        self.geom_labels = labels
        traversable = np.array(
            [CLASS_TABLE[SemanticClass(i)].traversable for i in range(NUM_CLASSES)]
        )
        self.obstacle_geoms = (
            ~traversable[labels] & (labels != SemanticClass.ROBOT) & (labels != SemanticClass.NONE)
        )

        self.ground_truth = GroundTruth(self.terrain, self.objects.parts)
        self.lidar = self._make_lidar(config.lidar.backend)
        self._initial_qpos = None
        self._motion = bool(config.lidar.motion_distortion)
        self._pose_log: list[tuple[float, np.ndarray, np.ndarray]] = []
        self.reset()

    # ------------------------------------------------------------------ building blocks
    def _make_lidar(self, backend: str) -> Lidar:
        cfg = self.config.lidar
        pattern = pattern_from_config(cfg)
        return Lidar(
            pattern,
            self.make_caster(backend),
            range_noise=cfg.range_noise,
            dropout=cfg.dropout,
            porosity=Lidar.porosity_from_config(cfg),
            min_range=cfg.min_range,
            rng=np.random.default_rng(self._lidar_seed),
            convex=self.ground_truth.convex_parts,
        )

    def make_caster(self, backend: str) -> Caster:
        """A ray caster over this world's static geometry, ``"embree"`` or ``"mujoco"``."""
        if backend == "embree":
            return self.ground_truth.caster
        if backend == "mujoco":
            return MujocoCaster(
                self.model, self.data, LIDAR_GEOMGROUP, self.geom_labels, self.terrain.label_map
            )
        raise ValueError(f"lidar.backend {backend!r} is not one of ['embree', 'mujoco']")

    # ------------------------------------------------------------------ simulation
    @property
    def time(self) -> float:
        """Simulated time since the last reset, seconds."""
        return float(self.data.time)

    def set_mission(self, start: tuple[float, float, float], goal: tuple[float, float]) -> None:
        """Give the built world a new start pose ``(x, y, yaw)`` and goal ``(x, y)`` (world
        metres, radians) without rebuilding it; :meth:`reset` then places the robot there.

        The terrain's flat pads and the objects' clearings stay at the mission the world
        was built for (``config.mission``), so the new start and goal should be checked as
        passable by the caller.
        """
        s, g = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
        if (
            s.shape != (3,)
            or g.shape != (2,)
            or not (np.isfinite(s).all() and np.isfinite(g).all())
        ):
            raise ValueError(
                f"set_mission: start (x, y, yaw) and goal (x, y) must be finite, got "
                f"{start}, {goal}"
            )
        self.start, self.goal = s, g

    def reset(self) -> None:
        """Put the robot back at its start pose, at rest, and re-seed the LiDAR noise."""
        mujoco.mj_resetData(self.model, self.data)
        q0 = self.robot.root_qpos
        x, y, yaw = self.start
        self.data.qpos[q0 : q0 + 3] = [
            x,
            y,
            self.terrain.height_at(x, y) + Robot.WHEEL_RADIUS + 0.05,
        ]
        self.data.qpos[q0 + 3 : q0 + 7] = yaw_quat(yaw)
        self.robot.reset_controller()
        self.robot.apply(self.data, 0.0, 0.0)
        mujoco.mj_step(self.model, self.data, nstep=round(SETTLE_TIME / self.model.opt.timestep))
        self.data.time = 0.0
        mujoco.mj_forward(self.model, self.data)
        self.lidar.rng = np.random.default_rng(self._lidar_seed)
        self._pose_log = []
        if self._motion:
            self._log_pose()

    def step(self, v: float, omega: float, duration: float = 0.1) -> Stability:
        """Command ``(v [m/s], omega [rad/s])`` and advance the physics by ``duration`` s.

        Commands are clipped to the robot's limits. Non-finite commands raise
        ``ValueError`` before anything reaches MuJoCo.
        """
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"World.step: command must be finite, got v={v}, omega={omega}")
        if not (math.isfinite(duration) and duration > 0):
            raise ValueError(f"World.step: duration must be > 0, got {duration}")
        dt = self.model.opt.timestep
        nstep = max(1, round(duration / dt))
        per_control = max(1, round(self.robot.CONTROL_DT / dt))
        model, data, apply = self.model, self.data, self.robot.apply
        done = 0
        while done < nstep:
            n = min(per_control, nstep - done)
            apply(data, v, omega, n * dt)
            mujoco.mj_step(model, data, nstep=n)
            done += n
            if self._motion:
                self._log_pose()
        return self.check_stability()

    def _log_pose(self) -> None:
        """Keep the base pose now (a sample for the sweep's per-column poses), and drop
        the samples older than one sweep before the one just before it."""
        q0 = self.robot.root_qpos
        qpos = self.data.qpos
        log = self._pose_log
        log.append((float(self.data.time), qpos[q0 : q0 + 3].copy(), qpos[q0 + 3 : q0 + 7].copy()))
        horizon = log[-1][0] - self.config.lidar.sweep_period
        while len(log) > 2 and log[1][0] <= horizon:
            log.pop(0)

    def check_stability(self) -> Stability:
        """Detect a blown-up simulation: NaN/inf state, MuJoCo warnings, runaway speed or
        huge constraint forces."""
        d = self.data
        if self._bad_qacc.number:
            if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
                return Stability(False, "non-finite qpos/qvel")
            return Stability(False, "MuJoCo warning: bad qacc")
        code, value = _stability(
            d.qpos,
            d.qvel,
            self.robot.root_qvel,
            d.efc_force[: d.nefc],
            MAX_SPEED_UNSTABLE,
            MAX_CONSTRAINT_FORCE,
        )
        if code == _STABLE_OK:
            return _STABLE
        if code == _STABLE_NONFINITE:
            return Stability(False, "non-finite qpos/qvel")
        if code == _STABLE_SPEED:
            return Stability(False, f"base speed {value:.1f} exceeds {MAX_SPEED_UNSTABLE}")
        return Stability(
            False, f"constraint force {value:.3g} N exceeds {MAX_CONSTRAINT_FORCE:.0e} N"
        )

    def robot_state(self) -> RobotState:
        """The robot's pose, velocities, roll-over and obstacle-contact flags."""
        return self.robot.state(self.data, self.obstacle_geoms)

    def sensor_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """LiDAR pose now: ``(position [3] world m, quat [4] wxyz world from sensor)``.

        The base pose of the free joint (what :meth:`robot_state` reports, and what a
        recording's ``/odom`` holds) composed with :meth:`lidar_mount`, exactly as the
        mapper composes them (:func:`offroad.mapping.sweep.compose`). MuJoCo's own
        ``site_xpos`` is computed before the step's integration, one physics substep
        behind the state.
        """
        return compose(self.base_pose(), self.lidar_mount())

    def lidar_mount(self) -> tuple[np.ndarray, np.ndarray]:
        """The LiDAR's fixed pose on the robot: ``(position [3] m, quat [4] wxyz)`` in
        ``base_link`` (FLU), the ``base_link -> lidar`` static transform."""
        m, sid = self.model, self.robot.lidar_site
        if m.site_bodyid[sid] != self.robot.body_id:
            raise ValueError("the lidar site must sit on the robot's base body")
        return m.site_pos[sid].copy(), m.site_quat[sid].copy()

    def scan(self) -> LidarScan:
        """One LiDAR sweep ending now: from the current sensor pose, or, with
        ``lidar.motion_distortion``, each column from the sensor's pose at its time
        (:meth:`column_sensor_poses`)."""
        if self._motion:
            return self.lidar.scan_sweep(*self.column_sensor_poses())
        pos, quat = self.sensor_pose()
        return self.lidar.scan(pos, quat)

    def column_times(self) -> np.ndarray:
        """``[H]`` sim time of each column of a sweep ending now, seconds: column ``c``
        at ``time - (H - 1 - c) * sweep_period / H`` (the last column now)."""
        h = self.lidar.pattern.shape[1]
        period = self.config.lidar.sweep_period
        return self.time - (h - 1 - np.arange(h)) * (period / h)

    def column_sensor_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """The sensor's pose at each column's time (:meth:`column_times`): the logged base
        poses (one per 20 ms control tick) interpolated, composed with the mount as
        :meth:`sensor_pose` composes them; before the first logged pose (just after a
        reset) the robot stood at it. ``([H, 3] m, [H, 4] wxyz)``, world."""
        if not self._pose_log:
            self._log_pose()
        t, p, q = zip(*self._pose_log, strict=True)
        now_p, now_q = self.base_pose()
        base_p, base_q = interpolate_poses(
            np.array(t), np.array(p), np.array(q), self.column_times()
        )
        base_p[-1], base_q[-1] = now_p, now_q  # the last column: the state itself
        return compose_many(base_p, base_q, self.lidar_mount())

    def base_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The base pose of the free joint now: ``(position [3] m, quat [4] wxyz)``."""
        q0 = self.robot.root_qpos
        return self.data.qpos[q0 : q0 + 3].copy(), self.data.qpos[q0 + 3 : q0 + 7].copy()
