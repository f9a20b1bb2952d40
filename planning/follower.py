"""Regulated Pure Pursuit (Macenski et al. 2023; Nav2 ``nav2_regulated_pure_pursuit_controller``).

Parameter names and defaults follow Nav2's RPP parameters; ``desired_linear_vel`` defaults
to the robot's top speed (1.0 m/s) rather than Nav2's 0.5, and velocity-scaled lookahead
and cost-regulated scaling are on. Poses are ``(x, y, yaw)`` in the world frame (metres,
radians, ENU); commands are ``(v [m/s], omega [rad/s])`` in the robot's FLU frame.
"""

from __future__ import annotations

import math

import numpy as np


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class RegulatedPurePursuit:
    """Path tracker for a differential/skid-steer robot.

    Args:
        desired_linear_vel: Cruise speed, m/s (Nav2 ``desired_linear_vel``).
        lookahead_dist: Fixed lookahead, m, when velocity scaling is off (``lookahead_dist``).
        min_lookahead_dist: Lower clamp of the scaled lookahead, m (``min_lookahead_dist``).
        max_lookahead_dist: Upper clamp, m (``max_lookahead_dist``).
        lookahead_time: Lookahead = speed * this, s (``lookahead_time``).
        use_velocity_scaled_lookahead_dist: Scale lookahead with speed.
        use_regulated_linear_velocity_scaling: Slow down on tight curvature.
        regulated_linear_scaling_min_radius: Curvature radius below which to slow, m.
        regulated_linear_scaling_min_speed: Floor of the regulated speed, m/s.
        use_cost_regulated_linear_velocity_scaling: Slow down near obstacles (by cost).
        cost_scaling_dist: Obstacle distance below which to slow, m (``cost_scaling_dist``).
        cost_scaling_gain: Multiplier of the cost slow-down (``cost_scaling_gain``).
        inflation_cost_scaling_factor: The costmap inflation layer's ``cost_scaling_factor``,
            1/m, used to turn a cost back into an obstacle distance.
        inscribed_radius: The robot's inscribed radius, m (from the costmap in Nav2).
        use_rotate_to_heading: Rotate in place when the path points far away.
        rotate_to_heading_min_angle: Heading error that triggers it, rad.
        rotate_to_heading_angular_vel: In-place rotation rate, rad/s.
        max_angular_accel: Angular acceleration limit while rotating in place, rad/s^2.
        approach_velocity_scaling_dist: Slow down within this path distance of the end, m.
        min_approach_linear_velocity: Floor of the approach speed, m/s.
        max_angular_vel: Robot's angular rate limit, rad/s; when ``v * curvature`` exceeds
            it, ``v`` is reduced so the commanded curvature is kept.
        use_interpolation: Interpolate the lookahead point on the path segment crossing
            the lookahead circle (``use_interpolation``).
        use_hazard_regulated_linear_velocity_scaling: Slow down as the path nears a
            suspected drop-off (an unseen cell below an occlusion edge), as cost
            regulation does near obstacles: ``v * d / hazard_scaling_dist`` at path
            distance ``d``.
        hazard_scaling_dist: Path distance to a suspected drop below which to slow, m.
        regulated_hazard_min_speed: Floor of the hazard-regulated speed, m/s.
    """

    def __init__(
        self,
        *,
        desired_linear_vel: float = 1.0,
        lookahead_dist: float = 0.6,
        min_lookahead_dist: float = 0.3,
        max_lookahead_dist: float = 0.9,
        lookahead_time: float = 1.5,
        use_velocity_scaled_lookahead_dist: bool = True,
        use_regulated_linear_velocity_scaling: bool = True,
        regulated_linear_scaling_min_radius: float = 0.9,
        regulated_linear_scaling_min_speed: float = 0.25,
        use_cost_regulated_linear_velocity_scaling: bool = True,
        cost_scaling_dist: float = 0.6,
        cost_scaling_gain: float = 1.0,
        inflation_cost_scaling_factor: float = 3.0,
        inscribed_radius: float = 0.3,
        use_rotate_to_heading: bool = True,
        rotate_to_heading_min_angle: float = 0.785,
        rotate_to_heading_angular_vel: float = 1.8,
        max_angular_accel: float = 3.2,
        approach_velocity_scaling_dist: float = 0.6,
        min_approach_linear_velocity: float = 0.05,
        max_angular_vel: float = 2.0,
        use_interpolation: bool = True,
        use_hazard_regulated_linear_velocity_scaling: bool = True,
        hazard_scaling_dist: float = 2.0,
        regulated_hazard_min_speed: float = 0.2,
    ) -> None:
        positive = {
            "desired_linear_vel": desired_linear_vel,
            "lookahead_dist": lookahead_dist,
            "min_lookahead_dist": min_lookahead_dist,
            "max_lookahead_dist": max_lookahead_dist,
            "regulated_linear_scaling_min_radius": regulated_linear_scaling_min_radius,
            "cost_scaling_dist": cost_scaling_dist,
            "inflation_cost_scaling_factor": inflation_cost_scaling_factor,
            "rotate_to_heading_angular_vel": rotate_to_heading_angular_vel,
            "max_angular_accel": max_angular_accel,
            "max_angular_vel": max_angular_vel,
            "hazard_scaling_dist": hazard_scaling_dist,
        }
        for name, val in positive.items():
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(f"{name} must be > 0, got {val!r}")
        if min_lookahead_dist > max_lookahead_dist:
            raise ValueError(
                f"min_lookahead_dist {min_lookahead_dist!r} exceeds max_lookahead_dist "
                f"{max_lookahead_dist!r}"
            )
        self.desired_linear_vel = float(desired_linear_vel)
        self.lookahead_dist = float(lookahead_dist)
        self.min_lookahead_dist = float(min_lookahead_dist)
        self.max_lookahead_dist = float(max_lookahead_dist)
        self.lookahead_time = float(lookahead_time)
        self.use_velocity_scaled_lookahead_dist = bool(use_velocity_scaled_lookahead_dist)
        self.use_regulated_linear_velocity_scaling = bool(use_regulated_linear_velocity_scaling)
        self.regulated_linear_scaling_min_radius = float(regulated_linear_scaling_min_radius)
        self.regulated_linear_scaling_min_speed = float(regulated_linear_scaling_min_speed)
        self.use_cost_regulated_linear_velocity_scaling = bool(
            use_cost_regulated_linear_velocity_scaling
        )
        self.cost_scaling_dist = float(cost_scaling_dist)
        self.cost_scaling_gain = float(cost_scaling_gain)
        self.inflation_cost_scaling_factor = float(inflation_cost_scaling_factor)
        self.inscribed_radius = float(inscribed_radius)
        self.use_rotate_to_heading = bool(use_rotate_to_heading)
        self.rotate_to_heading_min_angle = float(rotate_to_heading_min_angle)
        self.rotate_to_heading_angular_vel = float(rotate_to_heading_angular_vel)
        self.max_angular_accel = float(max_angular_accel)
        self.approach_velocity_scaling_dist = float(approach_velocity_scaling_dist)
        self.min_approach_linear_velocity = float(min_approach_linear_velocity)
        self.max_angular_vel = float(max_angular_vel)
        self.use_interpolation = bool(use_interpolation)
        self.use_hazard_regulated_linear_velocity_scaling = bool(
            use_hazard_regulated_linear_velocity_scaling
        )
        self.hazard_scaling_dist = float(hazard_scaling_dist)
        if not (math.isfinite(regulated_hazard_min_speed) and regulated_hazard_min_speed >= 0):
            raise ValueError(
                f"regulated_hazard_min_speed must be >= 0, got {regulated_hazard_min_speed!r}"
            )
        self.regulated_hazard_min_speed = float(regulated_hazard_min_speed)
        self.clear()

    # ------------------------------------------------------------ path
    def set_path(self, points_world: np.ndarray) -> None:
        """Follow a new path ``[K, 2]`` (world metres, K >= 1)."""
        path = np.asarray(points_world, dtype=float)
        if path.ndim != 2 or path.shape[0] < 1 or path.shape[1] < 2:
            raise ValueError(f"points_world must be [K, 2] with K >= 1, got shape {path.shape}")
        if not np.all(np.isfinite(path[:, :2])):
            raise ValueError("points_world must be finite")
        self._path = path[:, :2].copy()
        seg = np.linalg.norm(np.diff(self._path, axis=0), axis=1)
        self._cum = np.concatenate([[0.0], np.cumsum(seg)])
        self._index = 0

    def clear(self) -> None:
        """Drop the path and the last command; :meth:`compute_velocity` then commands zero."""
        self._path = np.zeros((0, 2))
        self._cum = np.zeros(0)
        self._index = 0
        self._last_omega = 0.0
        self.last_carrot_world = np.full(2, np.nan)
        self.last_lookahead = float("nan")

    @property
    def progress_index(self) -> int:
        """Index of the path vertex last matched as closest to the robot."""
        return self._index

    @property
    def path(self) -> np.ndarray:
        """The path being followed, ``[K, 2]`` world metres."""
        return self._path

    def _closest(self, p: np.ndarray) -> int:
        # Monotone search in a window ahead of the last match: the robot never jumps back,
        # nor ahead to a later pass of a self-crossing path.
        lo = self._index
        window = max(2.0, 3.0 * self.max_lookahead_dist)
        hi = int(np.searchsorted(self._cum, self._cum[lo] + window, side="right"))
        win = self._path[lo : max(hi, lo + 1)]
        d = np.einsum("ij,ij->i", win - p, win - p)
        best = lo + int(np.argmin(d))
        self._index = best
        return best

    def remaining_distance(self, pose) -> float:
        """Path length from the robot's closest path point to the end, metres."""
        if len(self._path) == 0:
            return 0.0
        i = self._closest(np.asarray(pose[:2], dtype=float))
        return float(self._cum[-1] - self._cum[i])

    # ------------------------------------------------------------ control
    def lookahead_distance(self, speed: float) -> float:
        """``clamp(|speed| * lookahead_time, min, max)`` or the fixed ``lookahead_dist``."""
        if not self.use_velocity_scaled_lookahead_dist:
            return self.lookahead_dist
        return min(
            max(abs(speed) * self.lookahead_time, self.min_lookahead_dist),
            self.max_lookahead_dist,
        )

    def _carrot(self, p: np.ndarray, start: int, lookahead: float) -> np.ndarray:
        path = self._path
        d = np.linalg.norm(path[start:] - p, axis=1)
        beyond = np.nonzero(d >= lookahead)[0]
        if len(beyond) == 0:
            return path[-1]
        j = start + int(beyond[0])
        if not self.use_interpolation or j == start:
            return path[j]
        # Intersection of the segment (j-1 -> j) with the lookahead circle.
        a = path[j - 1] - p
        b = path[j] - p
        seg = b - a
        qa = float(seg @ seg)
        if qa <= 0.0:
            return path[j]
        qb = 2.0 * float(a @ seg)
        qc = float(a @ a) - lookahead * lookahead
        disc = max(qb * qb - 4.0 * qa * qc, 0.0)
        t = (-qb + math.sqrt(disc)) / (2.0 * qa)
        return p + a + min(max(t, 0.0), 1.0) * seg

    def compute_velocity(
        self,
        pose,
        speed: float,
        pose_cost: float = 0.0,
        angular_speed: float | None = None,
        dt: float = 0.05,
        hazard_dist: float = math.inf,
    ) -> tuple[float, float]:
        """Velocity command for the current pose.

        Args:
            pose: ``(x, y, yaw)`` world frame, metres and radians.
            speed: Current forward speed, m/s (drives the lookahead).
            pose_cost: Cost of the robot's cell as a fraction of Nav2's 252 (``0`` free,
                ``1`` just outside the inscribed radius); NaN or ``<= 0`` disables cost
                regulation for this call.
            angular_speed: Current yaw rate, rad/s (for the rotate-in-place accel limit);
                ``None`` uses the last commanded one.
            dt: Control period, s.
            hazard_dist: Path distance from the robot to the nearest suspected drop-off,
                m (``inf``: none ahead).

        Returns:
            ``(v, omega)``: forward speed [m/s] and yaw rate [rad/s].
        """
        if len(self._path) == 0:
            self._last_omega = 0.0
            return 0.0, 0.0
        pose = np.asarray(pose, dtype=float)
        if pose.shape[0] < 3 or not np.all(np.isfinite(pose[:3])):
            raise ValueError(f"pose must be finite (x, y, yaw), got {pose!r}")
        p = pose[:2]
        yaw = float(pose[2])
        i = self._closest(p)
        lookahead = self.lookahead_distance(speed)
        carrot = self._carrot(p, i, lookahead)
        self.last_carrot_world = carrot.copy()
        self.last_lookahead = lookahead
        c, s = math.cos(yaw), math.sin(yaw)
        dxw, dyw = carrot - p
        cx = c * dxw + s * dyw  # carrot in the robot (FLU) frame
        cy = -s * dxw + c * dyw
        dist2 = cx * cx + cy * cy
        curvature = 2.0 * cy / dist2 if dist2 > 1e-3 else 0.0
        angle = math.atan2(cy, cx)
        if (
            self.use_rotate_to_heading
            and dist2 > 1e-6
            and abs(angle) > self.rotate_to_heading_min_angle
        ):
            target = math.copysign(self.rotate_to_heading_angular_vel, angle)
            w0 = self._last_omega if angular_speed is None else float(angular_speed)
            dw = self.max_angular_accel * dt
            omega = min(max(target, w0 - dw), w0 + dw)
            self._last_omega = float(omega)
            return 0.0, float(omega)
        v = self._regulated_speed(curvature, pose_cost, float(self._cum[-1] - self._cum[i]))
        if self.use_hazard_regulated_linear_velocity_scaling and hazard_dist < (
            self.hazard_scaling_dist
        ):
            scaled = self.desired_linear_vel * max(hazard_dist, 0.0) / self.hazard_scaling_dist
            v = min(v, max(scaled, self.regulated_hazard_min_speed))
        omega = v * curvature
        if abs(omega) > self.max_angular_vel:
            omega = math.copysign(self.max_angular_vel, omega)
            v = abs(omega / curvature)
        self._last_omega = float(omega)
        return float(v), float(omega)

    def _regulated_speed(self, curvature: float, pose_cost: float, remaining: float) -> float:
        v = self.desired_linear_vel
        curvature_vel = v
        cost_vel = v
        if self.use_regulated_linear_velocity_scaling and curvature != 0.0:
            radius = abs(1.0 / curvature)
            r_min = self.regulated_linear_scaling_min_radius
            if radius < r_min:
                curvature_vel *= 1.0 - abs(radius - r_min) / r_min
        if (
            self.use_cost_regulated_linear_velocity_scaling
            and math.isfinite(pose_cost)
            and pose_cost > 0.0
        ):
            # Invert Nav2's inflation: cost = 252 * exp(-factor * (d - inscribed)).
            frac = min(pose_cost, 1.0)
            d_obst = -math.log(frac) / self.inflation_cost_scaling_factor + self.inscribed_radius
            if d_obst < self.cost_scaling_dist:
                cost_vel *= self.cost_scaling_gain * d_obst / self.cost_scaling_dist
        v = min(curvature_vel, cost_vel)
        v = max(v, self.regulated_linear_scaling_min_speed)
        if remaining < self.approach_velocity_scaling_dist:
            scaled = v * remaining / self.approach_velocity_scaling_dist
            v = min(v, max(scaled, self.min_approach_linear_velocity))
        return min(v, self.desired_linear_vel)
