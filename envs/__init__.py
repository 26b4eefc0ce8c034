"""PyBullet assistive environments (Feeding, Drinking, Bed Bathing) with a robot and a person as two agents.

Importing this package registers ``humanaware/<Task><Robot>-v0`` for every task
(Feeding, Drinking, BedBathing) and robot (Sawyer, Jaco, Baxter, PR2, Panda)::

    import gymnasium as gym
    import humanaware_envs  # noqa: F401

    env = gym.make("humanaware/FeedingSawyer-v0", preference="setting1")
"""
from humanaware_envs.preferences import PREFERENCE_FEATURES, PREFERENCE_SETTINGS
from humanaware_envs.registration import (
    ENV_IDS,
    ROBOTS,
    TASK_ENTRY_POINTS,
    env_id,
    make,
    preload_in_forkserver,
    register_envs,
)

TASKS = tuple(TASK_ENTRY_POINTS)
register_envs()
preload_in_forkserver()

__all__ = ["ENV_IDS", "PREFERENCE_FEATURES", "PREFERENCE_SETTINGS", "ROBOTS", "TASKS", "env_id", "make", "register_envs"]
