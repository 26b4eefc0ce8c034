"""Env ids ``humanaware/<Task><Robot>-v0`` for every task × robot."""
from __future__ import annotations

from typing import Any

import gymnasium as gym

from humanaware_envs.bodies.robot_specs import ROBOTS as ROBOT_SPECS

EPISODE_STEPS = 200
NAMESPACE = "humanaware"

# task name -> (id prefix, "module:Class")
TASK_ENTRY_POINTS = {
    "feeding": ("Feeding", "humanaware_envs.tasks.delivery:FeedingEnv"),
    "drinking": ("Drinking", "humanaware_envs.tasks.delivery:DrinkingEnv"),
    "bed_bathing": ("BedBathing", "humanaware_envs.tasks.bed_bathing:BedBathingEnv"),
}
ROBOT_ID_NAMES = {"sawyer": "Sawyer", "jaco": "Jaco", "baxter": "Baxter", "pr2": "PR2", "panda": "Panda"}
ROBOTS = tuple(ROBOT_ID_NAMES)
assert set(ROBOTS) == set(ROBOT_SPECS), "every robot spec needs an id name"


def env_id(task: str, robot: str) -> str:
    """The registered id of a task and robot, e.g. ``humanaware/FeedingSawyer-v0``."""
    if task not in TASK_ENTRY_POINTS:
        raise ValueError(f"unknown task {task!r}; valid tasks: {list(TASK_ENTRY_POINTS)}")
    if robot not in ROBOT_ID_NAMES:
        raise ValueError(f"unknown robot {robot!r}; valid robots: {list(ROBOTS)}")
    return f"{NAMESPACE}/{TASK_ENTRY_POINTS[task][0]}{ROBOT_ID_NAMES[robot]}-v0"


TASK_AND_ROBOT = {env_id(t, r): (t, r) for t in TASK_ENTRY_POINTS for r in ROBOTS}
ENV_IDS = tuple(TASK_AND_ROBOT)


def task_and_robot(name: str) -> tuple[str, str]:
    """The task and robot names of a registered id, e.g. ``("drinking", "sawyer")``."""
    if name not in TASK_AND_ROBOT:
        raise ValueError(f"unknown env id {name!r}; valid ids: {list(ENV_IDS)}")
    return TASK_AND_ROBOT[name]


def make(task: str, robot: str = "sawyer", **kwargs: Any) -> gym.Env:
    """``gym.make`` by task and robot names, with the registered 200-step time limit."""
    return gym.make(env_id(task, robot), **kwargs)


def register_envs() -> None:
    """Register every id (idempotent)."""
    for task, (_, entry_point) in TASK_ENTRY_POINTS.items():
        for robot in ROBOTS:
            name = env_id(task, robot)
            if name not in gym.registry:
                gym.register(name, entry_point=entry_point, max_episode_steps=EPISODE_STEPS,
                             kwargs={"robot": robot}, disable_env_checker=False)


def preload_in_forkserver() -> None:
    """Have the multiprocessing forkserver import this package, so ids resolve in its workers.

    SB3's SubprocVecEnv starts workers with ``forkserver``; the server process imports
    only the modules on its preload list (by default the main script), so without
    this a plain id string is unknown there.  Has no effect once the server runs.
    """
    import multiprocessing.forkserver as forkserver

    current = list(getattr(forkserver._forkserver, "_preload_modules", None) or ["__main__"])
    if "humanaware_envs" not in current:
        forkserver.set_forkserver_preload(current + ["humanaware_envs"])
