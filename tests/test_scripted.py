"""The tasks are solvable: a scripted IK robot feeds the person for most seeds."""
from __future__ import annotations

import gymnasium as gym
import pytest

from humanaware_envs.scripted import run_episode


@pytest.mark.parametrize("robot", ["Sawyer", "Jaco"])
def test_scripted_robot_succeeds_at_feeding_for_most_seeds(robot):
    env = gym.make(f"humanaware/Feeding{robot}-v0", impairment="none")
    results = [run_episode(env, seed=s) for s in range(6)]
    env.close()
    successes = sum(r["success"] for r in results)
    assert successes >= 4, [r["progress"] for r in results]
