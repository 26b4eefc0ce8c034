"""Robot base placement: Assistive Gym's search chains its IK goals, and its starts are solvable."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from humanaware_envs import placement
from humanaware_envs.scripted import run_episode


@pytest.mark.parametrize("robot", ["Sawyer", "PR2"])
def test_search_chains_each_candidates_ik_from_the_home_pose(robot, monkeypatch):
    """Per candidate, the first IK starts at the home pose (zeros, or the tuck) and each later goal
    starts where the previous solve left the arm, as ``position_robot_toc`` does: so the start
    configuration is one from which the mouth was reached, not one from an unrelated IK branch."""
    env = gym.make(f"humanaware/Feeding{robot}-v0", placement="search").unwrapped
    env.reset(seed=0)
    robot_body, starts, solutions = env.robot, [], []
    real_ik = robot_body.ik

    def spy(pos, orn=None, rest=None, **kwargs):
        starts.append(robot_body.arm_angles())
        solutions.append(real_ik(pos, orn, rest=rest, **kwargs))
        return solutions[-1]

    monkeypatch.setattr(robot_body, "ik", spy)
    placement.search_placement(env, np.random.default_rng(0), candidates=4)
    env.close()
    home = placement.home_angles(env)
    first_of_candidate = [i for i, q in enumerate(starts) if np.allclose(q, home, atol=1e-9)]
    assert first_of_candidate[0] == 0 and len(first_of_candidate) == 4, "each of the 4 candidates starts at home"
    chained = [i for i in range(1, len(starts)) if i not in first_of_candidate]
    assert chained, "Feeding has more than one goal per candidate"
    for i in chained:
        np.testing.assert_allclose(starts[i], solutions[i - 1], atol=1e-6)


@pytest.mark.parametrize("mode", ["pool", "search"])
def test_scripted_feeder_solves_every_start(mode):
    """With the chained search (live, or the pool built from it), the scripted feeder, which only
    steps locally in joint space, succeeds on each of these starts (the pool before the chaining
    failed 2007 and 2011 of them: its arm starts needed a reconfiguration)."""
    env = gym.make("humanaware/FeedingSawyer-v0", preference="setting1", placement=mode)
    results = {seed: run_episode(env, seed=seed)["success"] for seed in range(2000, 2012)}
    env.close()
    assert all(results.values()), results
