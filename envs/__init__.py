"""Gymnasium environments, drivers and the ``offroad`` command line.

Importing this package registers ``OffRoadNav-v0``::

    import gymnasium as gym
    from offroad import envs  # noqa: F401  (registers the env)
    env = gym.make("OffRoadNav-v0")

or, without the explicit import, ``gym.make("offroad.envs:OffRoadNav-v0")`` (Gymnasium imports the
module named before the colon, which registers the id).
"""

from gymnasium.envs.registration import register, registry

ENV_ID = "OffRoadNav-v0"
MAX_EPISODE_STEPS = 1500
"""Time limit: 1500 control steps of 0.1 s = 150 s, enough for 60 m at half speed."""

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="offroad.envs.offroad_nav:OffRoadNavEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )

__all__ = ["ENV_ID", "MAX_EPISODE_STEPS"]
