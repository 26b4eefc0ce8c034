"""The two-agent assistive env that every task specialises.

One PyBullet client lives as long as the env.  Everything is built once in
``__init__`` (robot, both human sizes, furniture, tool, particles); ``reset``
re-poses bodies instead of rebuilding the world.  The dynamics follow Assistive
Gym 1.0: 0.02 s physics steps, 5 per env step, joint target = measured angle +
0.25·a clamped to the limits, POSITION_CONTROL with the task's gain and a
1 N·m force cap for robot and human alike.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Sequence

import gymnasium as gym
import numpy as np
import pybullet as p
from gymnasium import spaces

from humanaware_envs.bodies.human import Face, Human
from humanaware_envs.bodies.robot import Robot
from humanaware_envs.bodies.robot_specs import robot_spec
from humanaware_envs.placement import Placement, placement_for
from humanaware_envs.preferences import PREFERENCE_FEATURES, resolve_preference_weights
from humanaware_envs.world import FRAME_SKIP, PhysicsWorld, pose_in_frame

ACTION_SCALE = 0.25  # Assistive Gym adds 0.05·a once per frame, 5 frames per step
MOTOR_FORCE = 1.0  # N·m, robot and human
ACTION_PENALTY = 0.01
IMPAIRMENTS = ("none", "limits", "weakness", "tremor")
GENDERS = ("male", "female")
EE_START_NOISE = 0.05
PARK_POSITION = (0.0, 60.0, 50.0)  # where the robot waits between episodes (far from everything)


@dataclass
class StepTerms:
    """What a task reports for one env step."""

    task_reward: float  # without the action penalty (added by the base env)
    features: np.ndarray  # raw preference features, PREFERENCE_FEATURES order
    success: bool
    progress: int  # particles in the mouth / targets cleared so far


def _wrap_angles(q: np.ndarray) -> np.ndarray:
    return (q + np.pi) % (2 * np.pi) - np.pi


class AssistiveEnv(gym.Env):
    """A robot assists a person; both are agents (Dict spaces keyed ``robot`` / ``human``).

    The scalar reward is the robot's task reward.  The person's reward, task reward
    plus its hidden preference weights times the preference features, is in
    ``info["human_reward"]``.  The weights never enter any observation.  An episode ends
    ``terminated`` at success (unless ``terminate_on_success=False``) and ``truncated`` at the
    registered 200-step time limit.

    :param robot: one of ``sawyer, jaco, baxter, pr2, panda``.
    :param preference: a named preference setting, ``setting0`` … ``setting4``.
    :param preference_weights: explicit weights (5 values or a name→weight mapping); overrides ``preference``.
    :param impairment: ``random`` (uniform over none/limits/weakness/tremor, as Assistive Gym) or one of them.
    :param gender: ``random`` (uniform) or ``male`` / ``female``.
    :param placement: ``pool`` (draw the robot base from precomputed reachability-scored poses)
        or ``search`` (run the scored base-pose search at every reset, as Assistive Gym does; slow).
    :param render_mode: ``None``, ``rgb_array`` (headless TinyRenderer) or ``human`` (PyBullet GUI).
    :param terminate_on_success: end the episode (``terminated=True``) at the step the task succeeds, as the
        paper trains and evaluates; ``False`` runs every episode to the time limit (``truncated``), as the
        reference env class does.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    task: ClassVar[str]
    motor_gain: ClassVar[float]
    human_joints: ClassVar[tuple[int, ...]]
    tremor_degrees: ClassVar[float]
    human_gravity: ClassVar[float] = 0.0  # the person's own gravity (Bed Bathing: -1 m/s²)
    ee_start: ClassVar[tuple[float, float, float]]
    solver_substeps: ClassVar[int] = 0
    solver_iterations: ClassVar[int] = 50
    tool_reach: ClassVar[float]
    robot_obs_size: ClassVar[int]
    human_obs_size: ClassVar[int]
    camera: ClassVar[dict[str, Any]] = {"target": (-0.2, -0.2, 0.9), "distance": 1.8, "yaw": 60.0, "pitch": -25.0}

    def __init__(
        self,
        robot: str = "sawyer",
        preference: str = "setting0",
        preference_weights: Sequence[float] | dict[str, float] | None = None,
        impairment: str = "random",
        gender: str = "random",
        placement: str = "pool",
        render_mode: str | None = None,
        terminate_on_success: bool = True,
    ) -> None:
        super().__init__()
        robot_spec(robot)  # validates the name before any PyBullet work
        self._preference_weights = resolve_preference_weights(preference, preference_weights)
        check_choice("impairment", impairment, ("random",) + IMPAIRMENTS)
        check_choice("gender", gender, ("random",) + GENDERS)
        check_choice("placement", placement, ("pool", "search"))
        check_choice("render_mode", render_mode, (None,) + tuple(self.metadata["render_modes"]))
        if not isinstance(terminate_on_success, bool):
            raise ValueError(f"terminate_on_success must be True or False, got {terminate_on_success!r}")
        self.robot_name = robot
        self.impairment_mode = impairment
        self.gender_mode = gender
        self.placement_mode = placement
        self.render_mode = render_mode
        self.terminate_on_success = terminate_on_success

        self.world = PhysicsWorld(
            gui=render_mode == "human",
            solver_substeps=self.solver_substeps,
            solver_iterations=self.solver_iterations,
        )
        c = self.world.client
        p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 0, physicsClientId=c)
        self.humans = {g: Human(c, g, self.human_joints, *self._human_base_pose(g), face=self._human_face(g))
                       for g in GENDERS}
        for human in self.humans.values():
            human.park()
        self.human = self.humans["male"]
        self.robot = Robot(c, robot, self.task)
        self.exempt_robot_links: dict[int, int] = {}  # obstacle -> first robot link that may not touch it
        arm = self.robot.spec.arms[self.robot.side]
        self.task_orientation = np.array(p.getQuaternionFromEuler(arm.task_orientation[self.task]))
        self.obstacles: list[int] = self._build_furniture()
        self.tool = self._build_tool()
        self._attach_tool()
        self._build_task_objects()
        p.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 1, physicsClientId=c)
        # Restored at every reset. Robot and tool are saved away from everything, so the
        # collision pass after the restore finds no pair and drops the last episode's contacts.
        self.robot.set_base_pose(PARK_POSITION, (0, 0, 0, 1))
        self._place_tool()
        self._initial_state = p.saveState(physicsClientId=c)

        n_human = len(self.human_joints)
        box = lambda n, lo=-np.inf, hi=np.inf: spaces.Box(lo, hi, (n,), np.float32)  # noqa: E731
        self.observation_space = spaces.Dict(robot=box(self.robot_obs_size), human=box(self.human_obs_size))
        self.action_space = spaces.Dict(robot=box(7, -1.0, 1.0), human=box(n_human, -1.0, 1.0))
        self.preference_feature_names = PREFERENCE_FEATURES
        self._steps = 0
        self._tremor = np.zeros(n_human)
        self._human_target = np.zeros(n_human)
        self._impairment = "none"
        self._closed = False

    # ----------------------------------------------------------------- hooks
    def _human_base_pose(self, gender: str) -> tuple[Sequence[float], Sequence[float]]:
        """Base position and orientation of the person for this task."""
        raise NotImplementedError

    def _human_start_angles(self, human: Human, rng: np.random.Generator) -> dict[int, float]:
        """Joint angles of the person at the start of an episode."""
        raise NotImplementedError

    def _human_face(self, gender: str) -> Face | None:
        """The person's face spheres for this task (``None``: the gender's default, ``SPECS[gender].face``)."""
        return None

    def _build_furniture(self) -> list[int]:
        """Create the furniture; return the bodies the robot must not start inside."""
        raise NotImplementedError

    def _build_tool(self) -> int:
        raise NotImplementedError

    def _build_task_objects(self) -> None:
        """Particles or wiping targets (optional)."""

    def _reset_task(self, rng: np.random.Generator) -> None:
        """Per-episode task state, after robot, tool and person are placed."""

    def _measure(self) -> None:
        """Read, once per step, the task state its reward and observations share (forces, mouth, ...)."""

    def _task_step(self) -> StepTerms:
        raise NotImplementedError

    def _observe(self) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def placement_goals(self) -> tuple[list[tuple[np.ndarray, np.ndarray | None]], list[tuple[np.ndarray, np.ndarray | None]]]:
        """(start goals that must all be reachable, extra goals) for base placement."""
        raise NotImplementedError

    def _tool_pose_offset(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose of the tool body in the end-effector frame.

        Assistive Gym's tool offsets are written in the link frames of its robot
        meshes, which our generated bodies do not share.  So the offset is derived:
        the tool sits ``tool_reach`` ahead of the end effector along its approach
        axis and, when the end effector holds the task orientation, the tool is
        upright (body +z up) with its body +y axis along the horizontal approach
        direction (the spoon's handle points back along -y, into the gripper).
        """
        approach = self._approach_axis()
        rotation = np.asarray(p.getMatrixFromQuaternion(self.task_orientation)).reshape(3, 3)
        ahead = rotation @ approach
        yaw = np.arctan2(ahead[1], ahead[0]) - np.pi / 2 if np.hypot(ahead[0], ahead[1]) > 0.3 else 0.0
        upright = p.getQuaternionFromEuler((0.0, 0.0, yaw))
        _, inverse = p.invertTransform((0, 0, 0), self.task_orientation)
        _, orn = p.multiplyTransforms((0, 0, 0), inverse, (0, 0, 0), upright)
        return approach * self.tool_reach, np.asarray(orn)

    def _approach_axis(self) -> np.ndarray:
        """Unit vector, in the end-effector frame, from the wrist towards the end effector."""
        c = self.client
        ee_pos, ee_orn = self.robot.ee_pose()
        link = self.robot.ee_link
        while link >= 0:
            link = p.getJointInfo(self.robot.body, link, physicsClientId=c)[16]
            wrist = self.robot.link_pose(link)[0] if link >= 0 else np.asarray(
                p.getBasePositionAndOrientation(self.robot.body, physicsClientId=c)[0])
            if np.linalg.norm(ee_pos - wrist) > 1e-3:
                break
        rotation = np.asarray(p.getMatrixFromQuaternion(ee_orn)).reshape(3, 3)
        local = rotation.T @ (ee_pos - wrist)
        return local / np.linalg.norm(local)

    # ------------------------------------------------------------ properties
    @property
    def client(self) -> int:
        return self.world.client

    def true_preference_weights(self) -> np.ndarray:
        """The person's hidden weights: for the human's reward and evaluation only."""
        return self._preference_weights.copy()

    # ----------------------------------------------------------------- reset
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self._closed:
            raise RuntimeError("reset() called on a closed env")
        rng = self.np_random
        p.restoreState(stateId=self._initial_state, physicsClientId=self.client)
        # Contact pairs of the last episode survive restoreState; one collision pass over the
        # restored (parked) scene drops them, so their cached impulses cannot warm-start this one.
        p.performCollisionDetection(physicsClientId=self.client)
        p.removeConstraint(self._tool_constraint, physicsClientId=self.client)
        self._create_tool_constraint()
        self._steps = 0
        self.world.set_ground_friction(float(rng.uniform(0.025, 0.5)))
        gender = self.gender_mode if self.gender_mode != "random" else GENDERS[rng.integers(2)]
        self._place_human(gender)
        self._draw_impairment(rng)
        self.human.set_pose(self._human_start_angles(self.human, rng))
        self._human_target = self.human.joint_angles()

        self._ee_goal = np.asarray(self.ee_start) + rng.uniform(-EE_START_NOISE, EE_START_NOISE, 3)
        placement = self._draw_placement(rng)
        self.robot.set_base_pose(placement.base_position, placement.base_orientation)
        self.robot.prepare()
        self.robot.set_arm(placement.arm_angles)
        self._reach(self._ee_goal, rest=placement.arm_angles)
        self._place_tool()
        self._hold_pose()
        self._reset_task(rng)
        self._read_state()
        robot_obs, human_obs = self._observe()
        return {"robot": robot_obs, "human": human_obs}, {}

    def _read_state(self) -> None:
        """Joint angles and tool pose after the physics, then the task's own measurements."""
        self.robot_q = self.robot.arm_angles()
        self.human_q = self.human.joint_angles()
        self.tool_position, self.tool_orientation = self.tool_pose()
        self._measure()

    def _reach(self, goal: np.ndarray, rest: np.ndarray, rounds: int = 4, tolerance: float = 0.005) -> None:
        """Set the arm by repeated IK until the end effector is at ``goal`` in the task orientation."""
        for _ in range(rounds):
            self.robot.set_arm(self.robot.ik(goal, self.task_orientation, rest=rest))
            if np.linalg.norm(self.robot.ee_pose()[0] - goal) < tolerance:
                break

    def _place_human(self, gender: str) -> None:
        for other in self.humans.values():  # every person starts without cached contacts
            if other.gender != gender:
                other.park()
        self.human = self.humans[gender]
        self.human.place(*self._human_base_pose(gender))
        if self.human_gravity:
            c, body = self.client, self.human.body
            masses = [(body, j, p.getDynamicsInfo(body, j, physicsClientId=c)[0]) for j in self.human.controllable]
            self.world.set_gravity("human", [row for row in masses if row[2] > 0], g_z=self.human_gravity)

    def _draw_impairment(self, rng: np.random.Generator) -> None:
        mode = self.impairment_mode
        self._impairment = IMPAIRMENTS[rng.integers(len(IMPAIRMENTS))] if mode == "random" else mode
        self.human.set_limit_scale(float(rng.uniform(0.5, 1.0)) if self._impairment == "limits" else 1.0)
        n = len(self.human_joints)
        amplitude = np.deg2rad(self.tremor_degrees)
        self._tremor = rng.uniform(-amplitude, amplitude, n) if self._impairment == "tremor" else np.zeros(n)

    def _draw_placement(self, rng: np.random.Generator) -> Placement:
        return placement_for(self, rng, search=self.placement_mode == "search")

    def _attach_tool(self) -> None:
        c = self.client
        self._tool_offset = self._tool_pose_offset()
        self._create_tool_constraint()
        for link in range(-1, p.getNumJoints(self.robot.body, physicsClientId=c)):
            for tool_link in range(-1, p.getNumJoints(self.tool, physicsClientId=c)):
                p.setCollisionFilterPair(self.robot.body, self.tool, link, tool_link, 0, physicsClientId=c)

    def _create_tool_constraint(self) -> None:
        """The fixed grip; re-created each episode so no solver warm-start carries over."""
        c = self.client
        pos, orn = self._tool_offset
        self._tool_constraint = p.createConstraint(
            self.robot.body, self.robot.ee_link, self.tool, -1, p.JOINT_FIXED, (0, 0, 0),
            parentFramePosition=pos.tolist(), childFramePosition=(0, 0, 0),
            parentFrameOrientation=orn.tolist(), physicsClientId=c,
        )
        p.changeConstraint(self._tool_constraint, maxForce=500, physicsClientId=c)

    def _place_tool(self) -> None:
        ee_pos, ee_orn = self.robot.ee_pose()
        pos, orn = p.multiplyTransforms(ee_pos, ee_orn, *self._tool_offset)
        p.resetBasePositionAndOrientation(self.tool, pos, orn, physicsClientId=self.client)
        p.resetBaseVelocity(self.tool, (0, 0, 0), (0, 0, 0), physicsClientId=self.client)

    def _hold_pose(self) -> None:
        """Command both agents to hold their current angles (before settling steps)."""
        self._command(self.robot.body, self.robot.arm_joints, self.robot.arm_angles())
        self._command(self.human.body, self.human.controllable, self.human.joint_angles())

    def _command(self, body: int, joints: np.ndarray, targets: np.ndarray) -> None:
        n = len(joints)
        p.setJointMotorControlArray(
            body, joints.tolist(), p.POSITION_CONTROL, targetPositions=targets.tolist(),
            positionGains=[self.motor_gain] * n, forces=[MOTOR_FORCE] * n, physicsClientId=self.client,
        )

    def settle(self, steps: int) -> None:
        """Run physics steps without new commands (e.g. to drop food onto the spoon)."""
        for _ in range(steps):
            self.world.step_once()
            self.human.clamp_to_limits()

    # ------------------------------------------------------------------ step
    def step(self, action: dict[str, np.ndarray]):
        if self._closed:
            raise RuntimeError("step() called on a closed env")
        robot_action, human_action = self._check_action(action)
        raw_norm = float(np.linalg.norm(np.concatenate([robot_action, human_action])))
        robot_action = np.clip(robot_action, -1.0, 1.0)
        human_action = np.clip(human_action, -1.0, 1.0)

        robot_q = self.robot.arm_angles()
        robot_target = np.clip(robot_q + ACTION_SCALE * robot_action, self.robot.lower, self.robot.upper)
        self._command(self.robot.body, self.robot.arm_joints, robot_target)
        self._command(self.human.body, self.human.controllable, self._human_command(human_action))
        for _ in range(FRAME_SKIP):
            self.world.step_once()
            self.human.clamp_to_limits()
        self._steps += 1
        self._read_state()

        terms = self._task_step()
        task_reward = terms.task_reward - ACTION_PENALTY * raw_norm
        preference_reward = float(self._preference_weights @ terms.features)
        robot_obs, human_obs = self._observe()
        info = {
            "preference_features": terms.features.astype(np.float32),
            "task_reward": task_reward,
            "human_reward": task_reward + preference_reward,
            "success": bool(terms.success),
            "task_progress": terms.progress,
            "robot_joint_angles": self.robot_q.astype(np.float32),
            "human_joint_angles": self.human_q.astype(np.float32),
            "impairment": self._impairment,
            "gender": self.human.gender,
        }
        terminated = self.terminate_on_success and bool(terms.success)
        return {"robot": robot_obs, "human": human_obs}, task_reward, terminated, False, info

    def _human_command(self, action: np.ndarray) -> np.ndarray:
        """Human joint targets; with tremor a running target plus an alternating offset."""
        lower, upper = self.human.lower, self.human.upper
        if self._impairment != "tremor":
            return np.clip(self.human.joint_angles() + ACTION_SCALE * action, lower, upper)
        self._human_target = np.clip(self._human_target + ACTION_SCALE * action, lower, upper)
        sign = 1.0 if self._steps % 2 == 0 else -1.0
        return self._human_target + sign * self._tremor

    def _check_action(self, action: Any) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(action, dict) or set(action) != {"robot", "human"}:
            got = sorted(action) if isinstance(action, dict) else type(action).__name__
            raise ValueError(f"action must be a dict with keys 'robot' and 'human', got {got}")
        out = []
        for key in ("robot", "human"):
            a = np.asarray(action[key], dtype=np.float64)
            expected = self.action_space[key].shape
            if a.shape != expected:
                raise ValueError(f"action[{key!r}] must have shape {expected}, got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"action[{key!r}] contains NaN or inf: {a.tolist()}")
            out.append(a)
        return out[0], out[1]

    # ------------------------------------------------------ shared observers
    def in_robot_frame(self, pos, orn=(0, 0, 0, 1)) -> tuple[np.ndarray, np.ndarray]:
        base = p.getBasePositionAndOrientation(self.robot.body, physicsClientId=self.client)
        return pose_in_frame(pos, orn, base[0], base[1], self.client)

    def in_human_frame(self, pos, orn=(0, 0, 0, 1)) -> tuple[np.ndarray, np.ndarray]:
        base = p.getBasePositionAndOrientation(self.human.body, physicsClientId=self.client)
        return pose_in_frame(pos, orn, base[0], base[1], self.client)

    def robot_joint_observation(self) -> np.ndarray:
        return _wrap_angles(self.robot_q)

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        pos, orn = p.getBasePositionAndOrientation(self.tool, physicsClientId=self.client)
        return np.asarray(pos), np.asarray(orn)

    def robot_force_on_human(self) -> float:
        return self.world.normal_force(self.robot.body, self.human.body)

    # ------------------------------------------------------------- rendering
    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        cam = self.camera
        view = p.computeViewMatrixFromYawPitchRoll(cam["target"], cam["distance"], cam["yaw"], cam["pitch"], 0, 2)
        proj = p.computeProjectionMatrixFOV(60, 4 / 3, 0.05, 10)
        _, _, rgba, _, _ = p.getCameraImage(
            320, 240, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=self.client
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(240, 320, 4)[..., :3]

    def close(self) -> None:
        if not self._closed:
            self.world.close()
            self._closed = True


def check_choice(name: str, value: Any, allowed: Sequence[Any]) -> None:
    if value not in allowed:
        raise ValueError(f"unknown {name} {value!r}; valid values: {list(allowed)}")
