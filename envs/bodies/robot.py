"""A robot loaded in one PyBullet client: arm state, kinematics, and holding poses."""
from __future__ import annotations

from typing import Sequence

import numpy as np
import pybullet as p

from humanaware_envs.bodies.robot_specs import TASKS, RobotSpec, robot_spec, robot_urdf_path

HOLD_GAIN = 0.05  # position gain holding the gripper and the idle arm
HOLD_FORCE = 500.0
IK_UNBOUNDED = 2 * np.pi  # IK limits (±) of joints that have none


class Robot:
    """One fixed-base robot; ``side`` is the arm the task uses.

    :param client: PyBullet physics client id.
    :param name: robot name (see ``robot_specs.ROBOTS``).
    :param task: task name; picks the arm, its action limits and the gripper opening.
    """

    def __init__(self, client: int, name: str, task: str) -> None:
        self.spec: RobotSpec = robot_spec(name)
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; valid tasks: {list(TASKS)}")
        self.client, self.task = client, task
        self.side: str = self.spec.task_arm[task]
        arm = self.spec.arms[self.side]
        self.body: int = p.loadURDF(str(robot_urdf_path(name)), useFixedBase=True,
                                    flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        count = p.getNumJoints(self.body, physicsClientId=client)
        info = [p.getJointInfo(self.body, j, physicsClientId=client) for j in range(count)]
        self._joint_index = {i[1].decode(): i[0] for i in info}
        self._link_index = {i[12].decode(): i[0] for i in info}
        self.movable = np.array([i[0] for i in info if i[2] != p.JOINT_FIXED])
        self.arm_joints: np.ndarray = self.joints(arm.joints)
        self.lower: np.ndarray = np.array([lo for lo, _ in arm.action_limits])
        self.upper: np.ndarray = np.array([hi for _, hi in arm.action_limits])
        self.ee_link: int = self.link(arm.ee_link)
        self.tool_link: int = self.link(arm.tool_link)
        self.gripper_joints = self.joints(arm.gripper_joints)
        self._gripper_opening = np.asarray(arm.gripper_opening[task], float)
        idle = self.spec.arms["left" if self.side == "right" else "right"]
        has_idle = idle.tuck_pose is not None  # two-armed robots tuck the arm the task does not use
        self._idle_joints = self.joints(idle.joints) if has_idle else np.zeros(0, int)
        self._idle_pose = np.asarray(idle.tuck_pose if has_idle else (), float)
        self._arm_columns = np.searchsorted(self.movable, self.arm_joints)  # arm joints among the DoFs
        lower, upper = (np.array([i[k] for i in info if i[2] != p.JOINT_FIXED]) for k in (8, 9))
        bounded = lower < upper  # PyBullet reports (0, -1) for joints without limits
        self._ik_lower = np.where(bounded, lower, -IK_UNBOUNDED)
        self._ik_upper = np.where(bounded, upper, IK_UNBOUNDED)
        self._ik_range = (self._ik_upper - self._ik_lower).tolist()

    # ---------------------------------------------------------------------- names
    def joint(self, name: str) -> int:
        """Joint index by name."""
        try:
            return self._joint_index[name]
        except KeyError:
            raise ValueError(f"{self.spec.name} has no joint {name!r}") from None

    def joints(self, names: Sequence[str]) -> np.ndarray:
        return np.array([self.joint(n) for n in names], dtype=int)

    def link(self, name: str) -> int:
        """Link index by name (the index of the joint above it)."""
        try:
            return self._link_index[name]
        except KeyError:
            raise ValueError(f"{self.spec.name} has no link {name!r}") from None

    # ---------------------------------------------------------------------- state
    def set_base_pose(self, pos: Sequence[float], orn: Sequence[float]) -> None:
        p.resetBasePositionAndOrientation(self.body, list(pos), list(orn), physicsClientId=self.client)

    def _reset(self, joints: np.ndarray, q: Sequence[float]) -> None:
        p.resetJointStatesMultiDof(self.body, joints.tolist(), [[float(v)] for v in q],
                                   targetVelocities=[[0.0]] * len(joints), physicsClientId=self.client)

    def _hold(self, joints: np.ndarray, q: Sequence[float]) -> None:
        n = len(joints)
        p.setJointMotorControlArray(self.body, joints.tolist(), p.POSITION_CONTROL, targetPositions=list(q),
                                    positionGains=[HOLD_GAIN] * n, forces=[HOLD_FORCE] * n,
                                    physicsClientId=self.client)

    def set_arm(self, q: Sequence[float]) -> None:
        """Reset the task arm's 7 joints to ``q`` with zero velocity (no motor command)."""
        self._reset(self.arm_joints, q)

    def arm_angles(self) -> np.ndarray:
        """Measured angles of the task arm (7,)."""
        states = p.getJointStates(self.body, self.arm_joints.tolist(), physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def _dof_angles(self) -> np.ndarray:
        states = p.getJointStates(self.body, self.movable.tolist(), physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def prepare(self) -> None:
        """Free all joints of the default velocity motors, tuck the idle arm, set the gripper; hold both."""
        n = len(self.movable)
        p.setJointMotorControlArray(self.body, self.movable.tolist(), p.VELOCITY_CONTROL,
                                    targetVelocities=[0.0] * n, forces=[0.0] * n, physicsClientId=self.client)
        for joints, q in ((self._idle_joints, self._idle_pose), (self.gripper_joints, self._gripper_opening)):
            if len(joints):
                self._reset(joints, q)
                self._hold(joints, q)

    # ----------------------------------------------------------------- kinematics
    def link_pose(self, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World position and quaternion (x, y, z, w) of a link's frame."""
        state = p.getLinkState(self.body, link, computeForwardKinematics=True, physicsClientId=self.client)
        return np.asarray(state[4]), np.asarray(state[5])

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World position and quaternion (x, y, z, w) of the end effector."""
        return self.link_pose(self.ee_link)

    def ee_velocity(self) -> np.ndarray:
        """World linear velocity of the end effector."""
        state = p.getLinkState(self.body, self.ee_link, computeLinkVelocity=True, computeForwardKinematics=True,
                               physicsClientId=self.client)
        return np.asarray(state[6])

    def ik(self, pos: Sequence[float], orn: Sequence[float] | None = None, rest: Sequence[float] | None = None,
           iterations: int = 100, threshold: float = 1e-4) -> np.ndarray:
        """Task-arm angles putting the end effector at ``pos`` (and ``orn``), clipped to the limits.

        PyBullet's null-space IK from the current joint state, within the joint limits, pulled
        towards ``rest`` (default: the current arm angles; the other joints rest where they are).
        """
        rest_all = self._dof_angles()
        if rest is not None:
            rest_all[self._arm_columns] = rest
        kwargs = {} if orn is None else {"targetOrientation": list(orn)}
        q = p.calculateInverseKinematics(
            self.body, self.ee_link, list(pos), lowerLimits=self._ik_lower.tolist(),
            upperLimits=self._ik_upper.tolist(), jointRanges=self._ik_range, restPoses=rest_all.tolist(),
            maxNumIterations=iterations, residualThreshold=threshold, physicsClientId=self.client, **kwargs)
        return np.clip(np.asarray(q)[self._arm_columns], self.lower, self.upper)

    def jacobian(self, q: Sequence[float]) -> np.ndarray:
        """6x7 Jacobian (linear rows, then angular) of the end effector w.r.t. the task arm at ``q``."""
        dofs = self._dof_angles()
        dofs[self._arm_columns] = q
        zeros = [0.0] * len(dofs)
        linear, angular = p.calculateJacobian(self.body, self.ee_link, [0.0, 0.0, 0.0], dofs.tolist(), zeros, zeros,
                                              physicsClientId=self.client)
        return np.vstack([linear, angular])[:, self._arm_columns]
