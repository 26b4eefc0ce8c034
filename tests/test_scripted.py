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


def _scripted_episode(env, seed: int) -> tuple[int, int | None, bool, bool, dict]:
    """Steps taken, the first step with success, and the last step's flags and info."""
    from humanaware_envs.scripted import ScriptedFeeder

    env.reset(seed=seed)
    feeder, steps, first_success = ScriptedFeeder(env.unwrapped), 0, None
    while True:
        _, _, terminated, truncated, info = env.step(feeder())
        steps += 1
        if info["success"] and first_success is None:
            first_success = steps
        if terminated or truncated:
            return steps, first_success, terminated, truncated, info


def test_success_ends_the_episode_as_the_paper_does():
    """Default protocol: the scripted feeder's success is ``terminated`` at that very step, not a timeout."""
    env = gym.make("humanaware/FeedingSawyer-v0", impairment="none")
    steps, first_success, terminated, truncated, info = _scripted_episode(env, seed=1)
    env.close()
    assert terminated and not truncated and info["success"]
    assert steps == first_success < 200


def test_terminate_on_success_false_runs_to_the_time_limit():
    """The same seed without termination: success comes at the same step, the episode runs on to 200 steps."""
    ending = gym.make("humanaware/FeedingSawyer-v0", impairment="none")
    running = gym.make("humanaware/FeedingSawyer-v0", impairment="none", terminate_on_success=False)
    short, long = _scripted_episode(ending, seed=1), _scripted_episode(running, seed=1)
    ending.close()
    running.close()
    assert long[0] == 200 and long[3] and not long[2]
    assert long[1] == short[1] == short[0]


def test_terminate_on_success_must_be_a_bool():
    with pytest.raises(ValueError, match="terminate_on_success must be True or False"):
        gym.make("humanaware/FeedingSawyer-v0", terminate_on_success="yes")
