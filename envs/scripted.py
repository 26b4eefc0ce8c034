"""A scripted robot that brings the tool to the mouth by inverse kinematics.

It reads the simulator's state (it is a demo and a solvability check, not a
learner): the tool first goes to a point in front of the mouth, then into it,
keeping the task orientation so that the spoon or cup stays upright.
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from humanaware_envs.tasks.base import ACTION_SCALE, AssistiveEnv

APPROACH_DISTANCE = 0.10  # metres in front of the mouth
WAYPOINT_TOLERANCE = 0.02
SPEED_PER_ACTION = 5 * ACTION_SCALE  # gain * this ≈ radians moved per step at |a| = 1


class ScriptedFeeder:
    """Feeding policy: ``action = feeder()`` for the robot, zero for the person.

    :param env: the (unwrapped) Feeding env.
    :param front: unit vector from the mouth towards the approach waypoint (the person faces -y).
    """

    def __init__(self, env: AssistiveEnv, front: tuple[float, float, float] = (0.0, -1.0, 0.0)) -> None:
        self.env = env
        self.front = np.asarray(front)
        self.reached_waypoint = False

    def reset(self) -> None:
        self.reached_waypoint = False

    def _ee_target(self, tool_target: np.ndarray) -> np.ndarray:
        """End-effector position that puts the tool's delivery point at ``tool_target``."""
        env = self.env
        ee_pos, ee_orn = env.robot.ee_pose()
        offset = env.delivery_point() - ee_pos
        rotation_now = np.asarray(p.getMatrixFromQuaternion(ee_orn)).reshape(3, 3)
        rotation_goal = np.asarray(p.getMatrixFromQuaternion(env.task_orientation)).reshape(3, 3)
        return tool_target - rotation_goal @ (rotation_now.T @ offset)

    def __call__(self) -> dict[str, np.ndarray]:
        env = self.env
        mouth = env.human.mouth_position()
        waypoint = mouth + APPROACH_DISTANCE * self.front
        if np.linalg.norm(env.delivery_point() - waypoint) < WAYPOINT_TOLERANCE:
            self.reached_waypoint = True
        goal = mouth if self.reached_waypoint else waypoint
        q = env.robot.arm_angles()
        q_goal = env.robot.ik(self._ee_target(goal), env.task_orientation, rest=q)
        step_size = env.motor_gain * SPEED_PER_ACTION
        robot_action = np.clip((q_goal - q) / step_size, -1.0, 1.0)
        human_action = np.zeros(env.action_space["human"].shape, dtype=np.float32)
        return {"robot": robot_action.astype(np.float32), "human": human_action}


def run_episode(env, seed: int | None = None) -> dict[str, float]:
    """Run one episode of a made env (id) with the scripted feeder; return its totals."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    feeder = ScriptedFeeder(base)
    totals = {"task_reward": 0.0, "human_reward": 0.0}
    features = np.zeros(len(base.preference_feature_names))
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(feeder())
        totals["task_reward"] += reward
        totals["human_reward"] += info["human_reward"]
        features += info["preference_features"]
        done = terminated or truncated
    totals.update({f"feature/{n}": float(v) for n, v in zip(base.preference_feature_names, features)})
    totals["success"] = float(info["success"])
    totals["progress"] = float(info["task_progress"])
    return totals
