"""Scripted robots that do the task by inverse kinematics.

They read the simulator's state (they are demos, solvability checks and the
fidelity benchmark's fixed policies, not learners).  Feeding: the spoon first
goes to a point in front of the mouth, then into it, keeping the task
orientation so that it stays upright.  Drinking: the rim's lowest point (the
lip) goes in front of the mouth, then to it, and the cup tilts towards the person
about the lip to pour.  Bed Bathing: the cloth is
pressed onto the right arm and drawn from the shoulder to the wrist.
"""
from __future__ import annotations

from typing import Protocol, Sequence

import numpy as np
import pybullet as p

from humanaware_envs.bodies.human import SPECS
from humanaware_envs.bodies.tools import CUP_RIM, WIPER_CLOTH_LINK
from humanaware_envs.tasks.base import ACTION_SCALE, AssistiveEnv

APPROACH_DISTANCE = 0.10  # metres in front of the mouth
WAYPOINT_TOLERANCE = 0.02
SPEED_PER_ACTION = 5 * ACTION_SCALE  # gain * this ≈ radians moved per step at |a| = 1
POUR_RATE = np.deg2rad(1.0)  # cup tilt added per step once the lip is at the mouth
POUR_MAX = np.deg2rad(110.0)
LIP_POUR_START = 0.10  # metres from the lip to the mouth when the tilt starts (upright, the cup body stops it short)
LEVEL_TILT = np.deg2rad(5.0)  # about this far from upright, the rim's lowest point turns from `towards` to the lowest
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


class CupArm(Protocol):
    """What the lip pour needs from a simulator (ours, or the reference through an adapter)."""

    task_orientation: np.ndarray  # end-effector orientation that holds the cup upright
    joint_speed: float  # radians a joint moves per env step at |a| = 1

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]: ...
    def cup_pose(self) -> tuple[np.ndarray, np.ndarray]: ...  # our cup body convention (axis +z)
    def mouth(self) -> np.ndarray: ...
    def arm_angles(self) -> np.ndarray: ...
    def ik(self, pos: np.ndarray, orn: np.ndarray, rest: np.ndarray) -> np.ndarray: ...


def _rotation(orn: Sequence[float]) -> np.ndarray:
    return np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)


def lowest_rim_point(cup_orientation: Sequence[float], rim: tuple[float, float],
                     towards: np.ndarray) -> np.ndarray:
    """The rim's lowest point in the cup's body frame (``rim``: height and radius, ``tools.CUP_RIM``).

    A nearly level rim's lowest point would swing round the rim with the cup's slightest wobble, so the direction
    is the world's down in the rim's plane (its length is the sine of the tilt) plus ``towards`` in that plane
    scaled by ``sin(LEVEL_TILT)``: within a few degrees of upright the point on the side of the world direction
    ``towards``, beyond them the lowest one, turning smoothly in between (and the same as the lowest one
    whenever the cup tilts towards ``towards``).
    """
    rotation = _rotation(cup_orientation)
    axis = rotation[:, 2]
    down = np.array([0.0, 0.0, -1.0]) + axis * axis[2]  # world down, in the rim's plane
    side = towards - axis * (towards @ axis)  # (none when the axis points along `towards`: the rim is then vertical)
    direction = down + np.sin(LEVEL_TILT) * side / max(np.linalg.norm(side), 1e-12)
    if np.linalg.norm(direction) < 1e-9:  # tilted LEVEL_TILT exactly away from `towards`
        direction = down
    direction = rotation.T @ (direction / np.linalg.norm(direction))
    return np.array([0.0, 0.0, rim[0]]) + rim[1] * direction


class LipPour:
    """Pour from the lip: the rim's lowest point to a waypoint in front of the mouth, then to the mouth,
    then tilt the cup towards the person by ``POUR_RATE`` per step (up to ``POUR_MAX``), the lip held at
    the mouth. Simulator-neutral (``CupArm``); returns the robot's 7 joint actions.

    :param rim: the cup's rim (height, radius) in its body frame (``tools.CUP_RIM``).
    :param front: unit vector from the mouth towards the approach waypoint (the person faces -y).
    """

    def __init__(self, arm: CupArm, rim: tuple[float, float], front: Sequence[float] = (0.0, -1.0, 0.0)) -> None:
        self.arm = arm
        self.rim = rim
        self.front = np.asarray(front, dtype=float)
        self.reset()

    def reset(self) -> None:
        self.phase = "approach"  # approach -> reach -> pour
        self.tilt = 0.0

    def lip(self) -> np.ndarray:
        """World position of the rim's lowest point now."""
        pos, orn = self.arm.cup_pose()
        return np.asarray(p.multiplyTransforms(pos, orn, lowest_rim_point(orn, self.rim, -self.front),
                                               (0, 0, 0, 1))[0])

    def _advance(self, mouth: np.ndarray) -> np.ndarray:
        """Update the phase and tilt; return where the lip should go."""
        waypoint = mouth + APPROACH_DISTANCE * self.front
        lip = self.lip()
        if self.phase == "approach" and np.linalg.norm(lip - waypoint) < WAYPOINT_TOLERANCE:
            self.phase = "reach"
        if self.phase == "reach" and np.linalg.norm(lip - mouth) < LIP_POUR_START:
            self.phase = "pour"
        if self.phase == "pour":
            self.tilt = min(self.tilt + POUR_RATE, POUR_MAX)
        return waypoint if self.phase == "approach" else mouth

    def __call__(self) -> np.ndarray:
        arm = self.arm
        goal = self._advance(arm.mouth())
        axis = np.cross(self.front, (0.0, 0.0, 1.0))  # the cup's top turns towards the person (-front)
        tilt = p.getQuaternionFromAxisAngle(axis.tolist(), self.tilt)
        ee_orn = np.asarray(p.multiplyTransforms((0, 0, 0), tilt, (0, 0, 0), arm.task_orientation)[1])
        # the cup rides rigidly on the end effector: find where the lip will sit in the end-effector frame
        ee_pos, ee_now = arm.ee_pose()
        cup_pos, cup_orn = arm.cup_pose()
        rel_pos, rel_orn = p.multiplyTransforms(*p.invertTransform(ee_pos, ee_now), cup_pos, cup_orn)
        cup_goal = p.multiplyTransforms((0, 0, 0), ee_orn, (0, 0, 0), rel_orn)[1]
        lip_in_ee = p.multiplyTransforms(rel_pos, rel_orn, lowest_rim_point(cup_goal, self.rim, -self.front),
                                         (0, 0, 0, 1))[0]
        ee_target = goal - _rotation(ee_orn) @ np.asarray(lip_in_ee)
        q = arm.arm_angles()
        q_goal = arm.ik(ee_target, ee_orn, q)
        return np.clip((q_goal - q) / arm.joint_speed, -1.0, 1.0)


class _OurCupArm:
    """``CupArm`` of our Drinking env."""

    def __init__(self, env: AssistiveEnv) -> None:
        self.env = env
        self.task_orientation = env.task_orientation
        self.joint_speed = env.motor_gain * SPEED_PER_ACTION * max(env.solver_substeps, 1)

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.env.robot.ee_pose()

    def cup_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.env.tool_pose()

    def mouth(self) -> np.ndarray:
        return self.env.human.mouth_position()

    def arm_angles(self) -> np.ndarray:
        return self.env.robot.arm_angles()

    def ik(self, pos: np.ndarray, orn: np.ndarray, rest: np.ndarray) -> np.ndarray:
        return self.env.robot.ik(pos, orn, rest=rest)


class ScriptedDrinker:
    """Drinking policy: pour from the lip (``LipPour``) with our env's cup; the person stays still.

    :param env: the (unwrapped) Drinking env.
    :param front: unit vector from the mouth towards the approach waypoint (the person faces -y).
    """

    def __init__(self, env: AssistiveEnv, front: tuple[float, float, float] = (0.0, -1.0, 0.0)) -> None:
        self.env = env
        self.pour = LipPour(_OurCupArm(env), CUP_RIM[env.cup_profile], front)

    def reset(self) -> None:
        self.pour.reset()

    def __call__(self) -> dict[str, np.ndarray]:
        human_action = np.zeros(self.env.action_space["human"].shape, dtype=np.float32)
        return {"robot": self.pour().astype(np.float32), "human": human_action}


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
