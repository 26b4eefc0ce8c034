"""Scripted robots that do the task by inverse kinematics.

They read the simulator's state (they are demos, solvability checks and the
fidelity benchmark's fixed policies, not learners).  Feeding: the spoon first
goes to a point in front of the mouth, then into it, keeping the task
orientation so that it stays upright.  Drinking: the same with the cup's rim,
then the cup tilts towards the person to pour.  Bed Bathing: the cloth is
pressed onto the right arm and drawn from the shoulder to the wrist.
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from humanaware_envs.bodies.human import SPECS
from humanaware_envs.bodies.tools import WIPER_CLOTH_LINK
from humanaware_envs.tasks.base import ACTION_SCALE, AssistiveEnv

APPROACH_DISTANCE = 0.10  # metres in front of the mouth
WAYPOINT_TOLERANCE = 0.02
SPEED_PER_ACTION = 5 * ACTION_SCALE  # gain * this ≈ radians moved per step at |a| = 1
POUR_RATE = np.deg2rad(1.0)  # cup tilt added per step once the rim is at the mouth
POUR_MAX = np.deg2rad(110.0)
POUR_START_DISTANCE = 0.10  # rim centre to mouth, metres (the rim cannot reach the lips upright)
WIPE_PRESS = 0.02  # metres the cloth target sits inside the arm's surface line
WIPE_STEPS_PER_SEGMENT = 60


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

    def _point_target(self, point: np.ndarray, target: np.ndarray, orientation: np.ndarray) -> np.ndarray:
        """End-effector position that puts the world ``point`` (moving with the hand) at ``target``
        once the end effector has the world ``orientation``."""
        ee_pos, ee_orn = self.env.robot.ee_pose()
        rotation_now = np.asarray(p.getMatrixFromQuaternion(ee_orn)).reshape(3, 3)
        rotation_goal = np.asarray(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
        return target - rotation_goal @ (rotation_now.T @ (point - ee_pos))

    def _act(self, ee_target: np.ndarray, orientation: np.ndarray) -> dict[str, np.ndarray]:
        """Joint-space step towards the IK solution, the person still."""
        env = self.env
        q = env.robot.arm_angles()
        q_goal = env.robot.ik(ee_target, orientation, rest=q)
        step_size = env.motor_gain * SPEED_PER_ACTION
        robot_action = np.clip((q_goal - q) / step_size, -1.0, 1.0)
        human_action = np.zeros(env.action_space["human"].shape, dtype=np.float32)
        return {"robot": robot_action.astype(np.float32), "human": human_action}

    def _orientation(self) -> np.ndarray:
        """End-effector orientation to hold (the task orientation: the tool upright)."""
        return self.env.task_orientation

    def __call__(self) -> dict[str, np.ndarray]:
        env = self.env
        mouth = env.human.mouth_position()
        waypoint = mouth + APPROACH_DISTANCE * self.front
        if np.linalg.norm(env.delivery_point() - waypoint) < WAYPOINT_TOLERANCE:
            self.reached_waypoint = True
        goal = mouth if self.reached_waypoint else waypoint
        orientation = self._orientation()
        return self._act(self._point_target(env.delivery_point(), goal, orientation), orientation)


class ScriptedDrinker(ScriptedFeeder):
    """Drinking policy: the cup's rim to the mouth as the feeder, then tilt it towards the person.

    The tilt grows by ``POUR_RATE`` per step (up to ``POUR_MAX``) about the horizontal axis
    across the approach direction, once the rim is within ``POUR_START_DISTANCE`` of the mouth.
    """

    def reset(self) -> None:
        super().reset()
        self.tilt = 0.0

    def __init__(self, env: AssistiveEnv, front: tuple[float, float, float] = (0.0, -1.0, 0.0)) -> None:
        super().__init__(env, front)
        self.tilt = 0.0

    def _orientation(self) -> np.ndarray:
        env = self.env
        if self.reached_waypoint and np.linalg.norm(env.delivery_point() - env.human.mouth_position()) < POUR_START_DISTANCE:
            self.tilt = min(self.tilt + POUR_RATE, POUR_MAX)
        axis = np.cross(self.front, (0.0, 0.0, 1.0))  # the rim turns towards the person (-front)
        tilt = p.getQuaternionFromAxisAngle(axis.tolist(), self.tilt)
        return np.asarray(p.multiplyTransforms((0, 0, 0), tilt, (0, 0, 0), env.task_orientation)[1])


class ScriptedWiper(ScriptedFeeder):
    """Bed Bathing policy: press the cloth onto the right arm and draw it shoulder → elbow → wrist.

    The cloth's target slides along the arm's bone line, ``WIPE_PRESS`` below its top (so that
    the cloth presses on the skin), ``WIPE_STEPS_PER_SEGMENT`` steps per segment, then stays at the wrist.
    """

    def __init__(self, env: AssistiveEnv) -> None:
        super().__init__(env)
        self.steps = 0

    def reset(self) -> None:
        super().reset()
        self.steps = 0

    def __call__(self) -> dict[str, np.ndarray]:
        env = self.env
        points = env._arm_points()
        fraction = min(self.steps / WIPE_STEPS_PER_SEGMENT, len(points) - 1.0)
        k = min(int(fraction), len(points) - 2)
        line = points[k] + (fraction - k) * (points[k + 1] - points[k])
        self.steps += 1
        cloth = np.asarray(p.getLinkState(env.tool, WIPER_CLOTH_LINK, physicsClientId=env.client)[0])
        target = line + np.array([0.0, 0.0, SPECS[env.human.gender].upper_arm[0] - WIPE_PRESS])
        orientation = self._orientation()
        return self._act(self._point_target(cloth, target, orientation), orientation)


SCRIPTED_ROBOTS = {"feeding": ScriptedFeeder, "drinking": ScriptedDrinker, "bed_bathing": ScriptedWiper}


def scripted_robot(env: AssistiveEnv) -> ScriptedFeeder:
    """The scripted robot of the (unwrapped) env's task."""
    return SCRIPTED_ROBOTS[env.task](env)


def run_episode(env, seed: int | None = None) -> dict[str, float]:
    """Run one episode of a made env (id) with its task's scripted robot; return its totals."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    feeder = scripted_robot(base)
    totals = {"task_reward": 0.0, "human_reward": 0.0}
    features = np.zeros(len(base.preference_feature_names))
    done, steps = False, 0
    while not done:
        obs, reward, terminated, truncated, info = env.step(feeder())
        steps += 1
        totals["task_reward"] += reward
        totals["human_reward"] += info["human_reward"]
        features += info["preference_features"]
        done = terminated or truncated
    totals.update({f"feature/{n}": float(v) for n, v in zip(base.preference_feature_names, features)})
    totals["success"] = float(info["success"])
    totals["progress"] = float(info["task_progress"])
    totals["steps"] = float(steps)
    return totals
