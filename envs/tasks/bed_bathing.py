"""Bed Bathing: wipe the right arm of a person lying in bed.

Wiping targets are points on the surface of the right upper arm and forearm;
a contact of the wiper's cloth link with the person clears every remaining
target within 2.5 cm of the contact point.  Success: at least 30 % cleared.
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from humanaware_envs.bodies import furniture, human as human_body, tools
from humanaware_envs.bodies.human import Human
from humanaware_envs.preferences import preference_features
from humanaware_envs.tasks.base import AssistiveEnv, StepTerms

CLEAR_RADIUS = 0.025
WIPE_REWARD = 5.0
SUCCESS_FRACTION = 0.3
START_JITTER = 0.1  # rad, every joint of the person at reset
WIPER_REACH = 0.02  # metres from the end effector to the wiper's base frame
SETTLED_CHEST_Z = 0.90
ARM_POINTS = (human_body.RIGHT_SHOULDER, human_body.RIGHT_ELBOW, human_body.RIGHT_WRIST)


def _transform(points: np.ndarray, pos: np.ndarray, orn: np.ndarray) -> np.ndarray:
    rotation = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    return points @ rotation.T + pos


class BedBathingEnv(AssistiveEnv):
    """The robot wipes the right arm (robot obs 24, human obs 28, human acts 10)."""

    task = "bed_bathing"
    motor_gain = 0.05
    human_joints = human_body.RIGHT_ARM_JOINTS
    human_gravity = -1.0
    tremor_degrees = 10.0
    ee_start = (-0.6, 0.2, 1.0)
    robot_obs_size = 24
    human_obs_size = 28
    tool_reach = WIPER_REACH
    camera = {"target": (-0.2, 0.2, 0.8), "distance": 1.9, "yaw": 80.0, "pitch": -35.0}

    def _human_base_pose(self, gender: str):
        """The reference spawns the chest at z 0.95 and lets the body drop onto the mattress;
        ours is placed at the height that body settles to (chest z 0.90), so no drop is needed."""
        x, y, _ = human_body.BED_BASE_POS
        return (x, y, SETTLED_CHEST_Z), human_body.BED_BASE_ORN

    def _human_start_angles(self, human: Human, rng: np.random.Generator) -> dict[int, float]:
        joints = [j for j in range(human_body.NUM_JOINTS) if j != human_body.FIXED_JOINT]
        return dict(zip(joints, rng.uniform(-START_JITTER, START_JITTER, len(joints))))

    def _build_furniture(self) -> list[int]:
        return [furniture.hospital_bed(self.client)]

    def _build_tool(self) -> int:
        return tools.wiper(self.client)

    def _build_task_objects(self) -> None:
        self._local_targets = {g: human_body.arm_surface_targets(g) for g in ("male", "female")}

    def placement_goals(self):
        return [(self._ee_goal, self.task_orientation)], [(pos, None) for pos in self._arm_points()]

    def _arm_points(self) -> list[np.ndarray]:
        return [self.human.link_pose(link)[0] for link in ARM_POINTS]

    def _reset_task(self, rng: np.random.Generator) -> None:
        upper, fore = self._local_targets[self.human.gender]
        self._target_links = np.concatenate([np.full(len(upper), human_body.RIGHT_SHOULDER),
                                             np.full(len(fore), human_body.RIGHT_ELBOW)])
        self._target_local = np.concatenate([upper, fore])
        self._remaining = np.ones(len(self._target_local), dtype=bool)

    def target_positions(self) -> np.ndarray:
        """World positions of all wiping targets (cleared ones included)."""
        out = np.empty_like(self._target_local)
        for link in (human_body.RIGHT_SHOULDER, human_body.RIGHT_ELBOW):
            rows = self._target_links == link
            out[rows] = _transform(self._target_local[rows], *self.human.link_pose(link))
        return out

    @property
    def cleared(self) -> int:
        return int((~self._remaining).sum())

    def _measure(self) -> None:
        c = self.client
        self._contacts = p.getContactPoints(self.tool, self.human.body, physicsClientId=c)
        cloth = sum(pt[9] for pt in self._contacts if pt[3] == tools.WIPER_CLOTH_LINK)
        wiper = sum(pt[9] for pt in self._contacts)
        anything = sum(pt[9] for pt in p.getContactPoints(bodyA=self.tool, physicsClientId=c))
        # robot→human, wiper→human, cloth→human, wiper→anything
        self._forces = (self.robot_force_on_human(), wiper, cloth, anything)

    def _wipe(self) -> int:
        """Clear targets near cloth contacts on the person's body (not its base)."""
        points = [pt[6] for pt in self._contacts if pt[3] == tools.WIPER_CLOTH_LINK and pt[4] != -1]
        if not points or not self._remaining.any():
            return 0
        targets = self.target_positions()
        near = np.zeros(len(targets), dtype=bool)
        for point in points:
            near |= np.linalg.norm(targets - np.asarray(point), axis=1) < CLEAR_RADIUS
        new = near & self._remaining
        self._remaining &= ~new
        return int(new.sum())

    def _task_step(self) -> StepTerms:
        c = self.client
        cleared_now = self._wipe()
        closest = p.getClosestPoints(self.tool, self.human.body, 5.0, physicsClientId=c)
        distance = min(pt[8] for pt in closest) if closest else 5.0
        robot_force, wiper_force, cloth_force, _ = self._forces
        features = preference_features(float(np.linalg.norm(self.robot.ee_velocity())), robot_force + wiper_force,
                                       cloth_force, tool_is_nontarget=False)
        reward = -distance + WIPE_REWARD * cleared_now
        success = self.cleared >= SUCCESS_FRACTION * len(self._remaining)
        return StepTerms(reward, features, success, self.cleared)

    def _observe(self) -> tuple[np.ndarray, np.ndarray]:
        cloth_pos, cloth_orn = p.getLinkState(self.tool, tools.WIPER_CLOTH_LINK, physicsClientId=self.client)[4:6]
        arm = self._arm_points()
        robot_force, wiper_force, cloth_force, anything = self._forces
        blocks = []
        for frame in (self.in_robot_frame, self.in_human_frame):
            pos, orn = frame(cloth_pos, cloth_orn)
            blocks.append((pos, orn, np.concatenate([frame(a)[0] for a in arm])))
        (rp, ro, ra), (hp, ho, ha) = blocks
        robot_obs = np.concatenate([rp, ro, self.robot_joint_observation(), ra, [anything]])
        human_obs = np.concatenate([hp, ho, self.human_q, ha, [robot_force + wiper_force, cloth_force]])
        return robot_obs.astype(np.float32), human_obs.astype(np.float32)
