"""Action-to-motion mapping and zero per-body gravity, against Assistive Gym's measured values."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

# Assistive Gym 1.0, measured joint motion per env step (assistive-envs.md §1.3)
ROBOT_SPEED = {
    ("Feeding", "Sawyer"): 0.030, ("Feeding", "Jaco"): 0.030, ("Feeding", "PR2"): 0.029,
    ("Feeding", "Baxter"): 0.029, ("Drinking", "Sawyer"): 0.024, ("BedBathing", "Sawyer"): 0.055,
}
HUMAN_SPEED = {"Feeding": 0.0149, "Drinking": 0.0119}  # head joint at a = 0.5
TOLERANCE = 0.2


def _zero(env):
    return {k: np.zeros(s.shape, np.float32) for k, s in env.action_space.items()}


def _speed(env, agent: str, joint: int, magnitude: float, spin_up: int = 4, steps: int = 4) -> float:
    """Steady motion per step of one joint driven alone, towards its farther limit.

    From rest the 1 N·m cap needs a few steps to accelerate the arm's inertia, so the
    first ``spin_up`` steps are not measured.
    """
    base = env.unwrapped
    lower, upper = (base.robot.lower, base.robot.upper) if agent == "robot" else (base.human.lower, base.human.upper)
    key = "robot_joint_angles" if agent == "robot" else "human_joint_angles"
    angle = base.robot.arm_angles()[joint] if agent == "robot" else base.human.joint_angles()[joint]
    action = _zero(env)
    action[agent][joint] = magnitude if upper[joint] - angle > angle - lower[joint] else -magnitude
    angles = [env.step(action)[4][key][joint] for _ in range(spin_up + steps + 1)]
    return float(np.mean(np.abs(np.diff(angles[spin_up:]))))


@pytest.mark.parametrize("task, robot", list(ROBOT_SPEED))
def test_robot_joint_speed_matches_reference(task, robot):
    env = gym.make(f"humanaware/{task}{robot}-v0", impairment="none")
    env.reset(seed=1)
    speed = _speed(env, "robot", joint=3, magnitude=1.0)
    assert speed == pytest.approx(ROBOT_SPEED[(task, robot)], rel=TOLERANCE)
    env.close()


@pytest.mark.parametrize("task", list(HUMAN_SPEED))
def test_human_head_speed_matches_reference(task):
    env = gym.make(f"humanaware/{task}Sawyer-v0", impairment="none")
    env.reset(seed=2)
    speed = _speed(env, "human", joint=3, magnitude=0.5)  # head z
    assert speed == pytest.approx(HUMAN_SPEED[task], rel=TOLERANCE)
    env.close()


@pytest.mark.parametrize("env_id", ["humanaware/FeedingSawyer-v0", "humanaware/FeedingJaco-v0",
                                    "humanaware/FeedingPR2-v0", "humanaware/FeedingBaxter-v0",
                                    "humanaware/FeedingPanda-v0", "humanaware/BedBathingSawyer-v0"])
def test_bodies_hold_still_without_gravity_when_commanded_to_hold(env_id):
    """Zero actions, no payload: robot arm, tool and person stay put for a whole episode.

    The food is parked first: its weight is a real load on the 1 N·m motors (as in the
    reference), while robot, tool and person themselves must feel no gravity.
    """
    env = gym.make(env_id, impairment="none")
    env.reset(seed=0)
    base = env.unwrapped
    if hasattr(base, "particles"):
        base.particles._park(np.arange(base.particles.count))
        base.world.set_gravity("particles", [])
    tool_start = base.tool_pose()[0]
    start = env.step(_zero(env))[4]
    for _ in range(199):
        _, _, _, truncated, info = env.step(_zero(env))
    np.testing.assert_allclose(info["robot_joint_angles"], start["robot_joint_angles"], atol=2e-3)
    if base.human_gravity == 0:  # in Bed Bathing the arm rests on the bed under its own -1 m/s²
        np.testing.assert_allclose(info["human_joint_angles"], start["human_joint_angles"], atol=2e-3)
    assert np.linalg.norm(base.tool_pose()[0] - tool_start) < 0.005
    assert truncated
    env.close()
