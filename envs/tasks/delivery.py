"""Feeding and Drinking: deliver particles held in a tool to the seated person's mouth.

Both tasks share the scene (wheelchair, person with a controllable head and
neck), the observation layout and the particle rules; they differ in the tool,
the particle lattice, the rewards per particle and Drinking's cup-tilt term.
"""
from __future__ import annotations

from typing import ClassVar, Sequence

import numpy as np
import pybullet as p

from humanaware_envs.bodies import furniture, human as human_body, tools
from humanaware_envs.bodies.human import Human
from humanaware_envs.particles import Particles
from humanaware_envs.preferences import preference_features
from humanaware_envs.tasks.base import AssistiveEnv, StepTerms, check_choice

HEAD_START_DEGREES = 30.0
CUP_CHECK_RADIUS = 0.05  # water within this radius of the cup axis is still in the cup
MOUNT_LINKS = 3  # robot links (after the base) that may overlap the wheelchair they are mounted on
SPOON_REACH = 0.12  # metres from the end effector to the spoon's bowl
#: The reference's grip on the cup: the cup origin's offset from the end effector, world axes, when the
#: end effector has the Drinking task orientation (measured in Assistive Gym 1.0 after reset; Baxter shares
#: Sawyer's gripper and offsets; Panda, absent from the reference, gets the common 5 cm below)
CUP_GRIP: dict[str, tuple[float, float, float]] = {
    "sawyer": (-0.008, 0.0, -0.05), "baxter": (-0.008, 0.0, -0.05),
    "jaco": (0.0, -0.005, -0.05), "pr2": (-0.01, 0.0, -0.05),
}
CUP_GRIP_DEFAULT = (0.0, 0.0, -0.05)
#: the reference's cup frame for reward and particles, in its mesh frame: translate (0, 0.06, 0), then Rx(π/2)
REFERENCE_CUP_FRAME = ((0.0, 0.06, 0.0), tuple(p.getQuaternionFromEuler((np.pi / 2, 0.0, 0.0))))
#: Drinking's water: every particle simulated (the reference's), or held rigid in the cup while it rests there
WATER_MODELS = ("particles", "rigid_when_settled")
FREEZE_TILT = np.deg2rad(10.0)  # rigid_when_settled: the cup's axis within this of vertical, water at rest ...
SETTLED_SPEED = 0.02  # ... every live particle slower than this (m/s) relative to the cup: the water freezes
RELEASE_TILT = np.deg2rad(20.0)  # tilted beyond this, frozen water is simulated again


class MouthDeliveryEnv(AssistiveEnv):
    """Shared machinery of Feeding and Drinking (robot obs 25, human obs 23, human acts 4)."""

    human_joints = human_body.HEAD_JOINTS
    tremor_degrees = 20.0
    robot_obs_size = 25
    human_obs_size = 23
    wheelchair_position = furniture.WHEELCHAIR_POS

    particles_per_axis: ClassVar[int]
    lattice_origin: ClassVar[tuple[float, float, float]]
    settle_steps: ClassVar[int]
    mouth_reward: ClassVar[float]
    spill_penalty: ClassVar[float]
    success_count: ClassVar[int]
    tool_name: ClassVar[str]  # a key of tools.TOOL_CORE

    # ---------------------------------------------------------------- scene
    def _human_base_pose(self, gender: str):
        return human_body.SPECS[gender].wheelchair_base, (0.0, 0.0, 0.0, 1.0)

    def _human_start_angles(self, human: Human, rng: np.random.Generator) -> dict[int, float]:
        angles = dict(human_body.SEATED_POSE)
        head = np.deg2rad(rng.uniform(-HEAD_START_DEGREES, HEAD_START_DEGREES, 3))
        angles.update(zip(human_body.HEAD_JOINTS[1:], head))
        angles[human_body.HEAD_JOINTS[0]] = 0.0  # the neck starts straight
        return angles

    def _build_furniture(self) -> list[int]:
        chair = furniture.wheelchair(self.client)
        if self.robot.spec.arms[self.robot.side].wheelchair_mounted[self.task]:
            # the mount: the arm's base and shoulder links sit in the chair's armrest
            for link in range(-1, MOUNT_LINKS):
                p.setCollisionFilterPair(self.robot.body, chair, link, -1, 0, physicsClientId=self.client)
            self.exempt_robot_links[chair] = MOUNT_LINKS
        return [chair]

    def _build_task_objects(self) -> None:
        self.particles = Particles(self.world, self.particles_per_axis, self.lattice_origin)

    def placement_goals(self):
        mouth = self.human.mouth_position()
        start = [(self._ee_goal, self.task_orientation), (mouth, None)]
        return start, [(mouth, self.task_orientation)]

    def _reset_task(self, rng: np.random.Generator) -> None:
        self.particles.reset(self.tool_pose()[0])
        self.settle(self.settle_steps)

    # ----------------------------------------------------------------- step
    def _measure(self) -> None:
        self._tool_force = self.world.normal_force(self.tool, self.human.body)
        self._robot_force = self.robot_force_on_human()
        self._mouth = self.human.mouth_position()

    def _inside_tool(self, positions: np.ndarray) -> np.ndarray:
        """Particles inside the tool are exempt from the mouth and spill checks (the cup's water)."""
        return np.zeros(len(positions), dtype=bool)

    def _task_step(self) -> StepTerms:
        mouth = self._mouth
        core = p.multiplyTransforms(self.tool_position, self.tool_orientation, tools.TOOL_CORE[self.tool_name],
                                    (0, 0, 0, 1))[0]
        events = self.particles.update(mouth, self.tool, self.human.body, self._inside_tool, np.asarray(core))
        distance = float(np.linalg.norm(mouth - self.delivery_point()))
        reward = -distance + self.mouth_reward * events.entered_mouth - self.spill_penalty * events.spilled
        reward += self._extra_reward()
        # the tool touching the face counts as non-target force
        features = preference_features(float(np.linalg.norm(self.robot.ee_velocity())),
                                       self._robot_force + self._tool_force, self._tool_force,
                                       tool_is_nontarget=True, hits=events.hit, mouth_speed=events.mouth_speed)
        progress = self.particles.in_mouth
        return StepTerms(reward, features, progress >= self.success_count, progress)

    def delivery_point(self) -> np.ndarray:
        """The point of the tool that should reach the mouth."""
        return self.tool_position

    def _extra_reward(self) -> float:
        return 0.0

    def _observe(self) -> tuple[np.ndarray, np.ndarray]:
        tool_pos, tool_orn = self.tool_position, self.tool_orientation
        mouth = self._mouth
        head_pos, head_orn = self.human.link_pose(human_body.HEAD)
        blocks = []
        for frame in (self.in_robot_frame, self.in_human_frame):
            t_pos, t_orn = frame(tool_pos, tool_orn)
            m_pos, _ = frame(mouth)
            h_pos, h_orn = frame(head_pos, head_orn)
            blocks.append((t_pos, t_orn, t_pos - m_pos, h_pos, h_orn))
        (rt, ro, rd, rh, rho), (ht, ho, hd, hh, hho) = blocks
        robot_obs = np.concatenate([rt, ro, rd, self.robot_joint_observation(), rh, rho, [self._tool_force]])
        human_obs = np.concatenate(
            [ht, ho, hd, self.human_q, hh, hho, [self._robot_force, self._tool_force]]
        )
        return robot_obs.astype(np.float32), human_obs.astype(np.float32)


class FeedingEnv(MouthDeliveryEnv):
    """Feed 8 food particles from a spoon; success when at least 6 reach the mouth."""

    task = "feeding"
    motor_gain = 0.025
    ee_start = (-0.15, -0.65, 1.15)
    particles_per_axis = 2
    lattice_origin = (-0.005, 0.0, 0.01)
    settle_steps = 25
    mouth_reward = 20.0
    spill_penalty = 5.0
    success_count = 6
    tool_reach = SPOON_REACH
    tool_name = "spoon"
    bowl_position = furniture.BOWL_POS

    def _build_furniture(self) -> list[int]:
        self.table = furniture.table(self.client)
        self.bowl = furniture.bowl(self.client, self.bowl_position)
        return super()._build_furniture() + [self.table]

    def _build_tool(self) -> int:
        return tools.spoon(self.client)

    def _reset_task(self, rng: np.random.Generator) -> None:
        offset = np.array([*rng.uniform(-0.05, 0.05, 2), 0.0])
        p.resetBasePositionAndOrientation(
            self.bowl, (np.asarray(self.bowl_position) + offset).tolist(), (0, 0, 0, 1), physicsClientId=self.client
        )
        super()._reset_task(rng)


class DrinkingEnv(MouthDeliveryEnv):
    """Pour 64 water particles from a cup; success when at least 48 reach the mouth."""

    task = "drinking"
    motor_gain = 0.005
    solver_substeps = 4
    solver_iterations = 10
    ee_start = (-0.2, -0.5, 1.1)
    particles_per_axis = 4
    lattice_origin = (-0.02, -0.02, 0.075)
    settle_steps = 50
    mouth_reward = 10.0
    spill_penalty = 1.0
    success_count = 48
    tilt_weight = 0.1
    tool_name = "cup"
    cup_profile = "tapered"  # a key of tools.CUP_RIM

    def __init__(self, *args, water: str = "particles", **kwargs) -> None:
        """:param water: ``particles`` (every particle simulated, as the reference) or ``rigid_when_settled``
            (faster: water at rest in a near-upright cup is held rigid in it until the cup tilts past
            ``RELEASE_TILT``; docs/environments.md). Other arguments: :class:`AssistiveEnv`."""
        check_choice("water", water, WATER_MODELS)
        self.water = water
        super().__init__(*args, **kwargs)

    def _task_step(self) -> StepTerms:
        if self.water == "particles":
            return super()._task_step()
        tilt = cup_tilt(self.tool_orientation)
        if self.particles.frozen.any() and tilt > RELEASE_TILT:
            self.particles.release(self.tool_position, self.tool_orientation, *self._cup_velocity())
        terms = super()._task_step()
        if not self.particles.frozen.any() and tilt < FREEZE_TILT and self._water_at_rest():
            self.particles.freeze(self.tool, self.tool_position, self.tool_orientation)
        return terms

    def _cup_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        linear, angular = p.getBaseVelocity(self.tool, physicsClientId=self.client)
        return np.asarray(linear), np.asarray(angular)

    def _water_at_rest(self) -> bool:
        """Every live particle is inside the cup and moves with it (within ``SETTLED_SPEED``)."""
        live = np.flatnonzero(self.particles.live)
        if not len(live):
            return False
        positions = self.particles.positions(live)
        linear, angular = self._cup_velocity()
        with_cup = linear + np.cross(angular, positions - self.tool_position)
        relative = np.linalg.norm(self.particles.velocities(live) - with_cup, axis=1)
        return bool(self._inside_tool(positions).all() and (relative < SETTLED_SPEED).all())

    def _build_tool(self) -> int:
        return tools.cup(self.client, profile=self.cup_profile)

    def _human_face(self, gender: str) -> human_body.Face:
        """The face spheres that put the mouth target just inside the face, as the reference's head mesh."""
        return human_body.LIPS_FACE[gender]

    def _tool_pose_offset(self) -> tuple[np.ndarray, np.ndarray]:
        """The reference's grip: at the task orientation the cup hangs ``CUP_GRIP`` from the end effector
        (world axes), upright, its body axes along the world's (measured in Assistive Gym 1.0)."""
        grip = np.asarray(CUP_GRIP.get(self.robot_name, CUP_GRIP_DEFAULT))
        rotation = np.asarray(p.getMatrixFromQuaternion(self.task_orientation)).reshape(3, 3)
        _, inverse = p.invertTransform((0, 0, 0), self.task_orientation)
        return rotation.T @ grip, np.asarray(inverse)

    def delivery_point(self) -> np.ndarray:
        pos, orn = self.tool_position, self.tool_orientation
        return np.asarray(p.multiplyTransforms(pos, orn, tools.CUP_TOP, (0, 0, 0, 1))[0])

    def _extra_reward(self) -> float:
        return self.tilt_weight * cup_tilt_term(self.tool_orientation)

    def _inside_tool(self, positions: np.ndarray) -> np.ndarray:
        pos, orn = self.tool_position, self.tool_orientation
        rot = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        local = (positions - pos) @ rot  # world -> cup frame (rows times R = R^T applied)
        bottom, top = tools.CUP_BOTTOM[2], tools.CUP_TOP[2]
        return (np.hypot(local[:, 0], local[:, 1]) < CUP_CHECK_RADIUS) & (local[:, 2] > bottom) & (local[:, 2] < top)


def reference_cup_frame(cup_orientation: Sequence[float]) -> tuple[float, float, float, float]:
    """Orientation of the reference's cup frame for one of our cup orientations.

    Our body is the reference mesh turned by ``tools.UPSTREAM_TO_BODY["cup"]``; the reference composes its
    mesh pose with ``REFERENCE_CUP_FRAME`` (drinking.py, step and get_water_rewards).
    """
    _, to_mesh = p.invertTransform((0, 0, 0), tools.UPSTREAM_TO_BODY["cup"])
    _, mesh = p.multiplyTransforms((0, 0, 0), cup_orientation, (0, 0, 0), to_mesh)
    return tuple(p.multiplyTransforms((0, 0, 0), mesh, *REFERENCE_CUP_FRAME)[1])


def cup_tilt(cup_orientation: Sequence[float]) -> float:
    """Angle in radians between the cup's axis (its body z, up when upright) and the world's vertical."""
    return float(np.arccos(np.clip(p.getMatrixFromQuaternion(cup_orientation)[8], -1.0, 1.0)))


def cup_tilt_term(cup_orientation: Sequence[float]) -> float:
    """The reference's unweighted tilt term, -|roll of its cup frame - π/2| (upright: -π/2; tilted 90°
    towards the person: 0; away from them: -π; it jumps from -π/2 to -3π/2 just past upright away)."""
    roll = p.getEulerFromQuaternion(reference_cup_frame(cup_orientation))[0]
    return -abs(roll - np.pi / 2)
