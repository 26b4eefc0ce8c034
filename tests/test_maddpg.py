"""MADDPG on the PettingZoo view: learning on a small cooperative problem, acting, saving, errors."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from fake_env import FAKE_ID, one_torch_thread  # noqa: F401
from gymnasium import spaces
from humanaware_envs.multiagent import AssistiveParallelEnv
from pettingzoo import ParallelEnv

from sb3_humanaware import HumanInTheLoop
from sb3_humanaware.maddpg import MADDPG


class Reach(ParallelEnv):
    """Both agents push a point towards the origin; each is paid -|position| (its own copy of the reward)."""

    metadata = {"name": "reach"}
    possible_agents = ["robot", "human"]

    def __init__(self) -> None:
        self.rng = np.random.default_rng(0)
        self.agents: list[str] = []

    def observation_space(self, agent):
        return spaces.Box(-np.inf, np.inf, (2,), np.float32)

    def action_space(self, agent):
        return spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.agents, self.t = list(self.possible_agents), 0
        self.position = self.rng.uniform(-1, 1, 2).astype(np.float32)
        return {a: self.position.copy() for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        self.position = np.clip(self.position + 0.1 * (actions["robot"] + actions["human"]), -2, 2).astype(np.float32)
        self.t += 1
        reward = -float(np.linalg.norm(self.position))
        done = self.t >= 20
        obs = {a: self.position.copy() for a in self.possible_agents}
        return obs, {a: reward for a in obs}, {a: False for a in obs}, {a: done for a in obs}, {a: {} for a in obs}


def _returns(model: MADDPG, episodes: int = 10) -> float:
    env, total = Reach(), 0.0
    for episode in range(episodes):
        obs, _ = env.reset(seed=100 + episode)
        for _ in range(20):
            obs, rewards, *_ = env.step({a: model.act(a, obs[a], explore=False) for a in env.possible_agents})
            total += rewards["robot"]
    return total / episodes


def test_maddpg_learns_a_small_cooperative_problem():
    model = MADDPG(Reach(), batch_size=64, learning_starts=200, train_freq=1, hidden=(64, 64), seed=0)
    before = _returns(model)
    model.learn(3000, log_interval=1000)
    after = _returns(model)
    assert after > before + 3.0 and after > -6.0


def test_maddpg_on_the_assistive_view_saves_loads_and_serves_as_robot_and_person(tmp_path):
    env = AssistiveParallelEnv(gym.make(FAKE_ID))
    model = MADDPG(env, batch_size=32, learning_starts=50, seed=0)
    model.learn(300)
    model.save(tmp_path / "maddpg.zip")
    loaded = MADDPG.load(tmp_path / "maddpg.zip")
    observation = np.random.default_rng(0).normal(size=25).astype(np.float32)
    np.testing.assert_array_equal(model.predict(observation)[0], loaded.predict(observation)[0])
    assert loaded.num_timesteps == 300
    wrapped = HumanInTheLoop(gym.make(FAKE_ID), human=loaded.human_policy(), history_length=0)
    obs, _ = wrapped.reset(seed=0)
    action, _ = loaded.predict(obs)
    assert wrapped.step(action)[0].shape == (25,)
    with pytest.raises(ValueError, match="no env"):
        loaded.learn(10)


def test_maddpg_rejects_bad_settings_and_files(tmp_path):
    with pytest.raises(ValueError, match="batch_size"):
        MADDPG(Reach(), batch_size=0)
    (tmp_path / "bad.zip").write_bytes(b"not a zip")
    with pytest.raises(Exception):
        MADDPG.load(tmp_path / "bad.zip")


class Succeeding(Reach):
    """Reach whose episodes end ``terminated`` (a success) after 5 steps, before the 20-step timeout."""

    def step(self, actions):
        obs, rewards, _, truncations, infos = super().step(actions)
        terminated = self.t >= 5
        return obs, rewards, {a: terminated for a in obs}, truncations, infos


def test_maddpg_handles_episodes_that_end_on_success():
    """A success ends the episode: its transition is stored as terminal (no bootstrap) and a new episode starts."""
    model = MADDPG(Succeeding(), batch_size=16, learning_starts=20, train_freq=1, hidden=(16,), seed=0)
    model.learn(50)
    terminal = model.buffer.data["terminated"][:50, 0]
    np.testing.assert_array_equal(np.flatnonzero(terminal), np.arange(4, 50, 5))


def test_maddpg_evaluates_without_exploration_noise():
    """Sampled and deterministic evaluation agree: the noise is for training only (as SB3's TD3)."""
    model = MADDPG(Reach(), noise_std=0.5, seed=0)
    observation = np.array([0.3, -0.2], np.float32)
    sampled = [model.predict(observation, deterministic=False)[0] for _ in range(3)]
    for action in sampled:
        np.testing.assert_array_equal(action, model.predict(observation, deterministic=True)[0])
