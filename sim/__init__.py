"""The simulated off-road world: terrain, objects, robot, LiDAR and ground truth.

This is the only package that knows MuJoCo. Offscreen rendering defaults to EGL
(``MUJOCO_GL=egl``, which works on headless machines through Mesa); set ``MUJOCO_GL``
before importing ``sim`` to choose another backend.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
