"""Offscreen third-person rendering of a world (``MUJOCO_GL=egl`` on headless machines)."""

from __future__ import annotations

import mujoco
import numpy as np


class ChaseCamera:
    """A camera that tracks the robot from behind and above.

    Args:
        world: The world to render (``offroad.sim.world.World``).
        width, height: Image size, pixels.
        distance: Camera distance from the robot, metres.
        elevation: Camera elevation, degrees (negative looks down).
        shadows: Cast shadows. Off by default: on a headless machine without a GPU
            (software OpenGL) a frame with shadows takes about three times as long (about
            0.3 s against 0.1 s for 400 x 400 pixels on 2 cores).
    """

    def __init__(
        self,
        world,
        *,
        width: int = 640,
        height: int = 480,
        distance: float = 8.0,
        elevation: float = -25.0,
        shadows: bool = False,
    ) -> None:
        self.world = world
        self._renderer = mujoco.Renderer(world.model, height, width)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(shadows)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = world.robot.body_id
        self.camera.distance = distance
        self.camera.elevation = elevation
        self.option = mujoco.MjvOption()
        self.option.geomgroup[:] = 1  # robot (group 3) and decals (group 4) are visible

    def render(self) -> np.ndarray:
        """``[H, W, 3]`` uint8 RGB image; the camera looks along the robot's heading."""
        yaw = self.world.robot_state().rpy[2]
        self.camera.azimuth = float(np.degrees(yaw))
        self._renderer.update_scene(self.world.data, self.camera, self.option)
        return self._renderer.render().copy()

    def close(self) -> None:
        self._renderer.close()
