"""A PettingZoo ``ParallelEnv`` view of a two-agent assistive env.

Agents ``robot`` and ``human`` act at once; the robot is rewarded with the task
reward, the human with its own reward (task + its hidden preference).
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from pettingzoo import ParallelEnv

AGENTS = ("robot", "human")


class AssistiveParallelEnv(ParallelEnv):
    """PettingZoo view; build it from an env id (plus ``gym.make`` kwargs) or a made env."""

    metadata = {"name": "humanaware_v0", "render_modes": ["human", "rgb_array"], "is_parallelizable": True}

    def __init__(self, env: gym.Env | str, **kwargs: Any) -> None:
        self.env = gym.make(env, **kwargs) if isinstance(env, str) else env
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.render_mode = self.env.render_mode

    def observation_space(self, agent: str) -> gym.Space:
        return self.env.observation_space[agent]

    def action_space(self, agent: str) -> gym.Space:
        return self.env.action_space[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.agents = list(AGENTS)
        return dict(obs), {agent: dict(info) for agent in AGENTS}

    def step(self, actions: dict[str, np.ndarray]):
        missing = set(self.agents) - set(actions)
        if missing:
            raise ValueError(f"missing actions for agent(s) {sorted(missing)}; agents: {self.agents}")
        obs, reward, terminated, truncated, info = self.env.step({a: actions[a] for a in AGENTS})
        rewards = {"robot": float(reward), "human": float(info["human_reward"])}
        terminations = {a: bool(terminated) for a in AGENTS}
        truncations = {a: bool(truncated) for a in AGENTS}
        infos = {a: dict(info) for a in AGENTS}
        if terminated or truncated:
            self.agents = []
        return dict(obs), rewards, terminations, truncations, infos

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def parallel_env(env_id: str, **kwargs: Any) -> AssistiveParallelEnv:
    """``parallel_env("humanaware/FeedingSawyer-v0", preference="setting1")``."""
    return AssistiveParallelEnv(env_id, **kwargs)
