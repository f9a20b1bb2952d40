"""The skid-steer robot: loads its MJCF, attaches it to a world spec, maps ``(v, omega)``
commands to wheel velocity actuators and reports its state.

Frames follow REP 103: the base frame is FLU (x forward, y left, z up); world is ENU.
Quaternions are wxyz, as MuJoCo stores them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from offroad.assets import asset_path
from offroad.sim.config import RobotConfig

WHEELS = ("wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr")
LEFT = np.array([1.0, 0.0, 1.0, 0.0])


@dataclass(frozen=True)
class RobotState:
    """Pose and velocity of the robot base.

    Attributes:
        position: ``(x, y, z)`` world, metres.
        quat: Orientation, wxyz, world from base.
        rpy: ``(roll, pitch, yaw)``, radians (ZYX Euler).
        linear_velocity: Base-frame (FLU) linear velocity, m/s.
        angular_velocity: Base-frame (FLU) angular velocity, rad/s.
        rolled_over: ``|roll|`` or ``|pitch|`` beyond the configured limit.
        touching_obstacle: In contact with a non-traversable object (rock, trunk).
    """

    position: np.ndarray
    quat: np.ndarray
    rpy: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    rolled_over: bool
    touching_obstacle: bool

    @property
    def pose(self) -> np.ndarray:
        """``(x, y, z, roll, pitch, yaw)``: metres and radians."""
        return np.concatenate([self.position, self.rpy])

    @property
    def pose2d(self) -> np.ndarray:
        """``(x, y, yaw)``: metres and radians."""
        return np.array([self.position[0], self.position[1], self.rpy[2]])


@njit(cache=True)
def quat_to_rpy(q: np.ndarray) -> np.ndarray:
    """wxyz quaternion ``[4]`` -> ``(roll, pitch, yaw)`` radians (ZYX convention)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    rpy = np.empty(3)
    rpy[0] = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    rpy[1] = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    rpy[2] = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return rpy


@njit(cache=True)
def _state_kernel(qpos, qvel, q0, v0, geom1, geom2, is_robot, obstacle):
    """Free-joint state: ``(position [3], quat [4], rpy [3], base-frame linear velocity
    [3], base-frame angular velocity [3], touching)`` (see :meth:`Robot.state`)."""
    pos = qpos[q0 : q0 + 3].copy()
    quat = qpos[q0 + 3 : q0 + 7].copy()
    rpy = quat_to_rpy(quat)
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    # rotation matrix world <- base (mju_quat2Mat), then R^T v: free-joint qvel holds the
    # linear velocity in the world frame and the angular one in the base frame
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    r00 = ww + xx - yy - zz
    r01 = 2 * (x * y - w * z)
    r02 = 2 * (x * z + w * y)
    r10 = 2 * (x * y + w * z)
    r11 = ww - xx + yy - zz
    r12 = 2 * (y * z - w * x)
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    r22 = ww - xx - yy + zz
    vx, vy, vz = qvel[v0], qvel[v0 + 1], qvel[v0 + 2]
    lin = np.empty(3)
    lin[0] = r00 * vx + r10 * vy + r20 * vz
    lin[1] = r01 * vx + r11 * vy + r21 * vz
    lin[2] = r02 * vx + r12 * vy + r22 * vz
    ang = qvel[v0 + 3 : v0 + 6].copy()
    touching = False
    for c in range(geom1.shape[0]):
        a = geom1[c]
        b = geom2[c]
        if (is_robot[a] and obstacle[b]) or (is_robot[b] and obstacle[a]):
            touching = True
            break
    return pos, quat, rpy, lin, ang, touching


def yaw_quat(yaw: float) -> np.ndarray:
    """wxyz quaternion of a rotation by ``yaw`` radians about world z."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


class Robot:
    """A Husky-sized 4-wheel skid-steer UGV.

    | quantity | value | unit |
    |---|---|---|
    | footprint | 0.99 x 0.67 | m |
    | mass | 50 | kg |
    | wheel radius | 0.165 | m |
    | track (wheel centres) | 0.555 | m |
    | top speed | ``max_speed`` (1.0) | m/s |

    Args:
        max_speed: Top forward speed, m/s.
        max_yaw_rate: Top yaw rate, rad/s.
        rollover_limit: ``|roll|`` or ``|pitch|`` that counts as rolled over, radians.
        lidar_height: LiDAR site height above the base origin, metres.
        prefix: Name prefix of every robot element in the world model.
    """

    WHEEL_RADIUS = 0.165
    TRACK = 0.555
    SKID_FACTOR = 2.0
    """Effective-track multiplier of skid steering (wheels slip laterally when turning)."""
    YAW_KP = 1.5
    YAW_KI = 4.0
    """Gains of the low-level yaw-rate loop (gyro feedback), 1 and 1/s."""
    CONTROL_DT = 0.02
    """Period of the low-level wheel controller, seconds (50 Hz)."""

    def __init__(
        self,
        *,
        max_speed: float = 1.0,
        max_yaw_rate: float = 2.0,
        rollover_limit: float = math.radians(50.0),
        lidar_height: float = 0.45,
        prefix: str = "robot/",
    ) -> None:
        self.max_speed = float(max_speed)
        self.max_yaw_rate = float(max_yaw_rate)
        self.rollover_limit = float(rollover_limit)
        self.lidar_height = float(lidar_height)
        self.prefix = prefix
        self.spec = mujoco.MjSpec.from_file(str(asset_path("husky.xml")))
        self.spec.site("lidar").pos = [0.0, 0.0, self.lidar_height]
        self.frame = None
        self._model = None
        self._yaw_integral = 0.0

    @classmethod
    def from_config(cls, config: RobotConfig, lidar_height: float) -> Robot:
        return cls(
            max_speed=config.max_speed,
            max_yaw_rate=config.max_yaw_rate,
            rollover_limit=math.radians(config.rollover_limit_deg),
            lidar_height=lidar_height,
        )

    # ------------------------------------------------------------------ model
    def attach(self, spec: mujoco.MjSpec, x: float, y: float, z: float, yaw: float) -> None:
        """Attach the robot to ``spec`` at world pose ``(x, y, z, yaw)``; keeps the frame."""
        frame = spec.worldbody.add_frame()
        frame.pos = [x, y, z]
        frame.quat = yaw_quat(yaw).tolist()
        self.frame = spec.attach(self.spec, prefix=self.prefix, frame=frame)

    def bind(self, model: mujoco.MjModel) -> None:
        """Resolve ids in the compiled model."""
        p = self.prefix
        self._model = model
        self.body_id = model.body(p + "base").id
        self.root_qpos = model.jnt_qposadr[model.joint(p + "root").id]
        self.root_qvel = model.jnt_dofadr[model.joint(p + "root").id]
        self.actuator_ids = np.array([model.actuator(p + w).id for w in WHEELS])
        self._wheel_sides = [
            (int(i), bool(side > 0)) for i, side in zip(self.actuator_ids, LEFT, strict=True)
        ]
        self.lidar_site = model.site(p + "lidar").id
        self.geom_ids = np.flatnonzero(
            np.isin(model.geom_bodyid, [model.body(p + b).id for b in ("base", *WHEELS)])
        )
        self.is_robot_geom = np.zeros(model.ngeom, dtype=bool)
        self.is_robot_geom[self.geom_ids] = True
        self.max_wheel_speed = float(model.actuator_ctrlrange[self.actuator_ids, 1].max())

    # ------------------------------------------------------------------ command
    def apply(self, data: mujoco.MjData, v: float, omega: float, dt: float = 0.0) -> None:
        """Write the wheel velocity targets for ``(v, omega)`` into ``data.ctrl``.

        Skid steering slips, so the yaw rate is closed around the base gyro with a PI
        loop (``dt`` > 0 advances its integrator); ``dt=0`` applies the open-loop map.
        """
        # scalar clips with min/max: this runs at 50 Hz inside every env step
        v = min(max(float(v), -self.max_speed), self.max_speed)
        omega = min(max(float(omega), -self.max_yaw_rate), self.max_yaw_rate)
        correction = 0.0
        if dt > 0:
            measured = float(data.qvel[self.root_qvel + 5])  # body-frame yaw rate
            error = omega - measured
            self._yaw_integral = min(max(self._yaw_integral + error * dt, -1.0), 1.0)
            correction = self.YAW_KP * error + self.YAW_KI * self._yaw_integral
        half = 0.5 * self.TRACK * self.SKID_FACTOR
        w = omega + correction
        left = (v - w * half) / self.WHEEL_RADIUS
        right = (v + w * half) / self.WHEEL_RADIUS
        ctrl = data.ctrl
        for i, is_left in self._wheel_sides:
            ctrl[i] = left if is_left else right

    def reset_controller(self) -> None:
        """Clear the yaw-rate loop's integrator."""
        self._yaw_integral = 0.0

    # ------------------------------------------------------------------ state
    def state(self, data: mujoco.MjData, obstacle_geoms: np.ndarray) -> RobotState:
        """Read the robot state; ``obstacle_geoms`` is a bool mask of non-traversable geoms."""
        n = data.ncon
        contact = data.contact
        pos, quat, rpy, lin_body, ang_body, touching = _state_kernel(
            data.qpos,
            data.qvel,
            self.root_qpos,
            self.root_qvel,
            # contiguous always (MuJoCo's contact fields are strided views): one
            # specialisation of the kernel instead of one per layout
            np.ascontiguousarray(contact.geom1[:n]),
            np.ascontiguousarray(contact.geom2[:n]),
            self.is_robot_geom,
            obstacle_geoms,
        )
        rolled = abs(rpy[0]) > self.rollover_limit or abs(rpy[1]) > self.rollover_limit
        return RobotState(pos, quat, rpy, lin_body, ang_body, bool(rolled), bool(touching))
