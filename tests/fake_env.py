"""A pure-numpy two-agent env with the real envs' Dict spaces, observation layouts and info keys.

The robot's 7 joints move the tool and the person's joints move the mouth, both linearly; the task
reward is -distance - 0.01·|action|, plus 20 per "particle" delivered while the tool is within
3 cm of the mouth; the five preference features are simple functions of speed, contact and delivery.
It steps in microseconds, so the wrapper's and the learners' logic can be tested at length.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from humanaware_envs.preferences import HIGH_FORCE_THRESHOLD, PREFERENCE_FEATURES, resolve_preference_weights
from stable_baselines3.common.monitor import Monitor

from sb3_humanaware import HumanInTheLoop
from sb3_humanaware.common.human_in_the_loop import EPISODE_METRIC_KEYS

FAKE_ID = "humanaware_test/FakeFeeding-v0"
EPISODE_STEPS = 200
# task -> (robot obs size, human obs size, human joints, robot joint slice, human joint slice)
SIZES = {
    "feeding": (25, 23, 4, slice(10, 17), slice(10, 14)),
    "bed_bathing": (24, 28, 10, slice(7, 14), slice(7, 17)),
}
JOINT_SPEED = 0.05
PARTICLES = 8
SUCCESS_COUNT = 6


class FakeAssistiveEnv(gym.Env):
    """Stand-in for ``humanaware_envs`` task envs (same spaces, layouts and info keys).

    :param task: ``feeding`` or ``bed_bathing`` (the sizes and joint slices of the real tasks).
    :param preference: a named preference setting.
    :param preference_weights: explicit true weights (override ``preference``).
    :param terminate_on_success: end the episode at success (``terminated``), as the real envs do by default.
    """

    metadata = {"render_modes": []}

    def __init__(self, task: str = "feeding", preference: str = "setting0", preference_weights=None,
                 terminate_on_success: bool = True) -> None:
        self.task = task
        self.terminate_on_success = terminate_on_success
        robot_size, human_size, n_human, self._robot_joints, self._human_joints = SIZES[task]
        self._weights = resolve_preference_weights(preference, preference_weights)
        self.preference_feature_names = PREFERENCE_FEATURES
        box = lambda n, lo=-np.inf, hi=np.inf: spaces.Box(lo, hi, (n,), np.float32)  # noqa: E731
        self.observation_space = spaces.Dict(robot=box(robot_size), human=box(human_size))
        self.action_space = spaces.Dict(robot=box(7, -1.0, 1.0), human=box(n_human, -1.0, 1.0))
        layout_rng = np.random.default_rng(0)  # fixed kinematics: tool = T q_robot, mouth = M q_human
        self._tool_map = layout_rng.normal(0.0, 0.1, (3, 7))
        self._mouth_map = layout_rng.normal(0.0, 0.1, (3, n_human))
        self._mouth_home = np.array([0.0, -0.05, 0.3])

    def true_preference_weights(self) -> np.ndarray:
        return self._weights.copy()

    def _positions(self) -> tuple[np.ndarray, np.ndarray]:
        return self._tool_map @ self._q_robot + np.array([0.0, -0.3, 0.3]), self._mouth_map @ self._q_human + self._mouth_home

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._q_robot = self.np_random.uniform(-0.5, 0.5, 7)
        self._q_human = self.np_random.uniform(-0.3, 0.3, len(self._mouth_map.T))
        self._delivered = 0
        self._force = 0.0
        return self._observe(), {}

    def step(self, action: dict[str, np.ndarray]):
        robot_action = np.asarray(action["robot"], dtype=np.float64)
        human_action = np.asarray(action["human"], dtype=np.float64)
        raw_norm = float(np.linalg.norm(np.concatenate([robot_action, human_action])))
        tool_before, _ = self._positions()
        self._q_robot = np.clip(self._q_robot + JOINT_SPEED * np.clip(robot_action, -1, 1), -np.pi, np.pi)
        self._q_human = np.clip(self._q_human + JOINT_SPEED * np.clip(human_action, -1, 1), -1.0, 1.0)
        tool, mouth = self._positions()
        distance = float(np.linalg.norm(tool - mouth))
        speed = float(np.linalg.norm(tool - tool_before)) / 0.1
        self._force = max(0.0, 0.1 - distance) * 300.0
        delivered = int(distance < 0.03 and self._delivered < PARTICLES)
        self._delivered += delivered
        features = np.array([
            -speed,
            -self._force,
            -self._force if self._force >= HIGH_FORCE_THRESHOLD else 0.0,
            -float(speed > 0.5 and self._force > 0.0),
            -speed * delivered,
        ])
        task_reward = -distance + 20.0 * delivered - 0.01 * raw_norm
        info = {
            "preference_features": features.astype(np.float32),
            "task_reward": task_reward,
            "human_reward": task_reward + float(self._weights @ features),
            "success": self._delivered >= SUCCESS_COUNT,
            "task_progress": self._delivered,
            "robot_joint_angles": self._q_robot.astype(np.float32),
            "human_joint_angles": self._q_human.astype(np.float32),
            "impairment": "none",
            "gender": "male",
        }
        terminated = self.terminate_on_success and info["success"]
        return self._observe(), task_reward, terminated, False, info

    def _observe(self) -> dict[str, np.ndarray]:
        tool, mouth = self._positions()
        robot = np.zeros(self.observation_space["robot"].shape, dtype=np.float32)
        human = np.zeros(self.observation_space["human"].shape, dtype=np.float32)
        for obs in (robot, human):
            obs[0:3] = tool
            obs[3:7] = (0.0, 0.0, 0.0, 1.0)
        if self.task == "feeding":  # tool - mouth, head position, and the forces, as Feeding lays them out
            robot[7:10] = human[7:10] = tool - mouth
            robot[17:20] = human[14:17] = mouth
            robot[24] = human[22] = self._force
        robot[self._robot_joints] = (self._q_robot + np.pi) % (2 * np.pi) - np.pi
        human[self._human_joints] = self._q_human
        return {"robot": robot, "human": human}


class FakeEndsEarly(FakeAssistiveEnv):
    """The fake env whose episodes end with success (terminated) after a random 10 … 79 steps, or before that
    by its time limit (truncated at 60 steps, :data:`ENDS_EARLY_ID`), as the real envs end on success."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        observation, info = super().reset(seed=seed, options=options)
        self._length, self._t = int(self.np_random.integers(10, 80)), 0
        return observation, info

    def step(self, action: dict[str, np.ndarray]):
        observation, reward, _, truncated, info = super().step(action)
        self._t += 1
        info["success"] = self._t >= self._length
        return observation, reward, info["success"], truncated, info


gym.register(FAKE_ID, entry_point=FakeAssistiveEnv, max_episode_steps=EPISODE_STEPS)
ENDS_EARLY_ID = "humanaware_test/FakeEndsEarly-v0"
gym.register(ENDS_EARLY_ID, entry_point=FakeEndsEarly, max_episode_steps=60)


def make_fake(human: str = "co-trained", reward_mode: str = "misaligned", env_id: str = FAKE_ID, **env_kwargs: Any) -> gym.Env:
    """A module-level factory (SubprocVecEnv workers import it): Monitor(HumanInTheLoop(gym.make(env_id))).

    It runs torch on one thread, as SB3 advises for factories of envs that use torch.
    """
    th.set_num_threads(1)
    env = HumanInTheLoop(gym.make(env_id, **env_kwargs), human=human, reward_mode=reward_mode)
    return Monitor(env, info_keywords=EPISODE_METRIC_KEYS)


def make_feeding(human: str = "co-trained") -> gym.Env:
    """The same factory on the real FeedingSawyer env."""
    return make_fake(human, env_id="humanaware/FeedingSawyer-v0", preference="setting1")


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Import into a test module: its tests run torch on one thread (small nets; shared CPUs make more threads crawl)."""
    threads = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(threads)
