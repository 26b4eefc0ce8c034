"""MADDPG (Lowe et al., 2017) for the robot and the person, on the PettingZoo ``ParallelEnv`` view. Ours.

Why ours: the maintained libraries that have MADDPG either pull a heavy stack (AgileRL: jax, redis, wandb,
cloud storage) or need their own env and config system (TorchRL/BenchMARL: tensordict envs, hydra
configs); this is a compact version built from SB3 pieces (``create_mlp``, ``polyak_update``, the zip
format of ``save_util``).

Standard form: one deterministic tanh actor per agent on its own observation; one *centralised* critic per
agent, Q_i(o_robot, o_human, a_robot, a_human), trained on that agent's own reward (robot: the task reward,
the misaligned setting; person: task + its true preference); target copies with Polyak averaging;
Gaussian exploration noise; one shared replay buffer. Episodes bootstrap through time-limit truncation.
The authors' single shared critic on one reward is not this (docs/humanaware_ppo.md, baselines).
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from pettingzoo import ParallelEnv
from stable_baselines3.common.logger import Logger, configure
from stable_baselines3.common.save_util import load_from_zip_file, save_to_zip_file
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.common.utils import polyak_update
from torch import nn

from sb3_humanaware.common.humans import HumanPolicy

AGENTS = ("robot", "human")


class _Actor(nn.Module):
    def __init__(self, observations: int, actions: int, hidden: list[int]) -> None:
        super().__init__()
        self.net = nn.Sequential(*create_mlp(observations, actions, hidden, squash_output=True))

    def forward(self, observation: th.Tensor) -> th.Tensor:
        return self.net(observation)


class _Critic(nn.Module):
    def __init__(self, inputs: int, hidden: list[int]) -> None:
        super().__init__()
        self.net = nn.Sequential(*create_mlp(inputs, 1, hidden))

    def forward(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.net(th.cat([observations, actions], dim=1))


class _Buffer:
    """A ring buffer of joint transitions (both agents' observations, actions, rewards)."""

    def __init__(self, size: int, sizes: dict[str, tuple[int, int]]) -> None:
        self.size, self.position, self.full = size, 0, False
        self.data = {"terminated": np.zeros((size, 1), np.float32)}
        for agent, (n_obs, n_act) in sizes.items():
            self.data[f"obs_{agent}"] = np.zeros((size, n_obs), np.float32)
            self.data[f"next_{agent}"] = np.zeros((size, n_obs), np.float32)
            self.data[f"act_{agent}"] = np.zeros((size, n_act), np.float32)
            self.data[f"rew_{agent}"] = np.zeros((size, 1), np.float32)

    def add(self, **row: np.ndarray) -> None:
        for key, value in row.items():
            self.data[key][self.position] = value
        self.position = (self.position + 1) % self.size
        self.full = self.full or self.position == 0

    def __len__(self) -> int:
        return self.size if self.full else self.position

    def sample(self, batch: int, rng: np.random.Generator) -> dict[str, th.Tensor]:
        index = rng.integers(0, len(self), batch)
        return {key: th.as_tensor(value[index]) for key, value in self.data.items()}


class MADDPG:
    """Multi-agent DDPG with per-agent centralised critics on a two-agent (robot, human) ``ParallelEnv``.

    :param env: e.g. ``humanaware_envs.multiagent.parallel_env("humanaware/FeedingSawyer-v0", preference="setting1")``.
    :param actor_learning_rate: Adam lr of the actors (3e-4, as the authors' MADDPG pieces).
    :param critic_learning_rate: Adam lr of the critics (1e-3).
    :param buffer_size: replay transitions.
    :param batch_size: transitions per update (512).
    :param gamma: discount.
    :param tau: Polyak coefficient of the target networks.
    :param noise_std: std of the Gaussian exploration noise on the [-1, 1] actions.
    :param learning_starts: random-action steps before learning.
    :param train_freq: env steps per gradient step.
    :param hidden: hidden sizes of actors and critics.
    :param seed: seed of the networks, the noise and the env.
    """

    def __init__(
        self,
        env: ParallelEnv | None,
        actor_learning_rate: float = 3e-4,
        critic_learning_rate: float = 1e-3,
        buffer_size: int = 1_000_000,
        batch_size: int = 512,
        gamma: float = 0.99,
        tau: float = 0.01,
        noise_std: float = 0.1,
        learning_starts: int = 10_000,
        train_freq: int = 2,
        hidden: tuple[int, ...] = (256, 256),
        seed: int | None = None,
        observation_spaces: dict[str, spaces.Box] | None = None,
        action_spaces: dict[str, spaces.Box] | None = None,
    ) -> None:
        if env is not None:
            observation_spaces = {a: env.observation_space(a) for a in AGENTS}
            action_spaces = {a: env.action_space(a) for a in AGENTS}
            if set(env.possible_agents) != set(AGENTS):
                raise ValueError(f"MADDPG here needs agents {list(AGENTS)}, got {env.possible_agents}")
        if observation_spaces is None or action_spaces is None:
            raise ValueError("MADDPG needs an env, or the agents' observation and action spaces (when loading)")
        for name, value in (("batch_size", batch_size), ("train_freq", train_freq), ("buffer_size", buffer_size)):
            if value < 1:
                raise ValueError(f"{name} must be >= 1, got {value}")
        self.env = env
        self.hyperparameters = {
            "actor_learning_rate": actor_learning_rate, "critic_learning_rate": critic_learning_rate,
            "buffer_size": buffer_size, "batch_size": batch_size, "gamma": gamma, "tau": tau, "noise_std": noise_std,
            "learning_starts": learning_starts, "train_freq": train_freq, "hidden": list(hidden), "seed": seed,
        }
        self.observation_spaces, self.action_spaces = observation_spaces, action_spaces
        self.observation_space, self.action_space = observation_spaces["robot"], action_spaces["robot"]
        self.rng = np.random.default_rng(seed)
        if seed is not None:
            th.manual_seed(seed)
        n_obs = {a: int(np.prod(observation_spaces[a].shape)) for a in AGENTS}
        n_act = {a: int(np.prod(action_spaces[a].shape)) for a in AGENTS}
        joint = sum(n_obs.values()) + sum(n_act.values())
        self.actors = nn.ModuleDict({a: _Actor(n_obs[a], n_act[a], list(hidden)) for a in AGENTS})
        self.critics = nn.ModuleDict({a: _Critic(joint, list(hidden)) for a in AGENTS})
        self.target_actors = nn.ModuleDict({a: _Actor(n_obs[a], n_act[a], list(hidden)) for a in AGENTS})
        self.target_critics = nn.ModuleDict({a: _Critic(joint, list(hidden)) for a in AGENTS})
        self.target_actors.load_state_dict(self.actors.state_dict())
        self.target_critics.load_state_dict(self.critics.state_dict())
        self.actor_optimizer = th.optim.Adam(self.actors.parameters(), lr=actor_learning_rate)
        self.critic_optimizer = th.optim.Adam(self.critics.parameters(), lr=critic_learning_rate)
        self.buffer = _Buffer(buffer_size, {a: (n_obs[a], n_act[a]) for a in AGENTS})
        self.num_timesteps = 0
        self.logger: Logger = configure(None, ["stdout"])

    # ----------------------------------------------------------------- acting
    def act(self, agent: str, observation: np.ndarray, explore: bool) -> np.ndarray:
        """One agent's action in [-1, 1] (with exploration noise if ``explore``)."""
        with th.no_grad():
            action = self.actors[agent](th.as_tensor(np.asarray(observation, np.float32))[None])[0].numpy()
        if explore:
            action = action + self.hyperparameters["noise_std"] * self.rng.standard_normal(action.shape)
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """The robot's action, SB3-style (so evaluation and videos treat it like any robot model).

        The actor is deterministic, so ``deterministic`` changes nothing: the exploration noise belongs to
        training only, as in SB3's ``TD3.predict``. Sampled and deterministic evaluations of MADDPG agree.
        """
        return self.act("robot", observation, explore=False), None

    def human_policy(self) -> HumanPolicy:
        """The learnt person as a :class:`~sb3_humanaware.common.humans.HumanPolicy` (for ``HumanInTheLoop``)."""
        return _ActorHuman(self)

    # ----------------------------------------------------------------- learning
    def learn(self, total_timesteps: int, log_interval: int = 10) -> MADDPG:
        """Interact and learn for ``total_timesteps`` joint env steps; log every ``log_interval`` episodes."""
        if self.env is None:
            raise ValueError("this MADDPG has no env (loaded without one): pass env= to load()")
        h = self.hyperparameters
        observations, _ = self.env.reset(seed=None if h["seed"] is None else h["seed"] + self.num_timesteps)
        returns, episodes, start = {a: 0.0 for a in AGENTS}, 0, time.perf_counter()
        for _ in range(total_timesteps):
            random = self.num_timesteps < h["learning_starts"]
            actions = {a: (self.rng.uniform(-1, 1, self.action_spaces[a].shape).astype(np.float32) if random
                           else self.act(a, observations[a], explore=True)) for a in AGENTS}
            next_observations, rewards, terminations, truncations, infos = self.env.step(actions)
            terminated = any(terminations.values())
            row = {"terminated": np.float32(terminated)}
            for a in AGENTS:
                row.update({f"obs_{a}": observations[a], f"next_{a}": next_observations[a], f"act_{a}": actions[a],
                            f"rew_{a}": rewards[a]})
                returns[a] += rewards[a]
            self.buffer.add(**row)
            self.num_timesteps += 1
            observations = next_observations
            if not random and self.num_timesteps % h["train_freq"] == 0 and len(self.buffer) >= h["batch_size"]:
                self._train_step()
            if terminated or any(truncations.values()):
                episodes += 1
                for a in AGENTS:
                    self.logger.record_mean(f"rollout/{a}_return", returns[a])
                self.logger.record_mean("rollout/success", float(infos["robot"].get("success", 0.0)))
                returns = {a: 0.0 for a in AGENTS}
                observations, _ = self.env.reset()
                if episodes % log_interval == 0:
                    self.logger.record("time/total_timesteps", self.num_timesteps)
                    self.logger.record("time/fps", int(self.num_timesteps / (time.perf_counter() - start)))
                    self.logger.dump(self.num_timesteps)
        return self

    def _train_step(self) -> None:
        h = self.hyperparameters
        batch = self.buffer.sample(h["batch_size"], self.rng)
        observations = th.cat([batch[f"obs_{a}"] for a in AGENTS], dim=1)
        next_observations = th.cat([batch[f"next_{a}"] for a in AGENTS], dim=1)
        actions = th.cat([batch[f"act_{a}"] for a in AGENTS], dim=1)
        with th.no_grad():
            next_actions = th.cat([self.target_actors[a](batch[f"next_{a}"]) for a in AGENTS], dim=1)
        critic_loss = th.zeros(())
        for a in AGENTS:
            with th.no_grad():
                target = batch[f"rew_{a}"] + h["gamma"] * (1 - batch["terminated"]) * self.target_critics[a](
                    next_observations, next_actions)
            critic_loss = critic_loss + nn.functional.mse_loss(self.critics[a](observations, actions), target)
        self.critic_optimizer.zero_grad()
        critic_loss.backward()
        self.critic_optimizer.step()
        actor_loss = th.zeros(())
        for a in AGENTS:  # each actor ascends its own critic, the other agent's action from the buffer
            own = [self.actors[b](batch[f"obs_{b}"]) if b == a else batch[f"act_{b}"] for b in AGENTS]
            actor_loss = actor_loss - self.critics[a](observations, th.cat(own, dim=1)).mean()
        self.actor_optimizer.zero_grad()
        actor_loss.backward()
        self.actor_optimizer.step()
        polyak_update(self.actors.parameters(), self.target_actors.parameters(), h["tau"])
        polyak_update(self.critics.parameters(), self.target_critics.parameters(), h["tau"])
        self.logger.record_mean("train/critic_loss", float(critic_loss.detach()))
        self.logger.record_mean("train/actor_loss", float(actor_loss.detach()))

    # ----------------------------------------------------------------- persistence (SB3's zip layout)
    def save(self, path: str | Path) -> None:
        """One zip as SB3 writes them: ``data`` (JSON: hyperparameters, spaces, counter) and the state dicts."""
        data = {"hyperparameters": self.hyperparameters, "num_timesteps": self.num_timesteps,
                "observation_spaces": self.observation_spaces, "action_spaces": self.action_spaces}
        params = {name: getattr(self, name).state_dict() for name in _STATE}
        save_to_zip_file(path, data=data, params=params)

    @classmethod
    def load(cls, path: str | Path, env: ParallelEnv | None = None, device: str = "cpu") -> MADDPG:
        """Load a saved MADDPG (on the CPU); ``env`` to continue learning (the replay buffer is not saved)."""
        data, params, _ = load_from_zip_file(path, device="cpu")
        if data is None or "hyperparameters" not in data:
            raise ValueError(f"{path} is not a saved MADDPG")
        model = cls(env, observation_spaces=data["observation_spaces"], action_spaces=data["action_spaces"],
                    **data["hyperparameters"])
        for name in _STATE:
            getattr(model, name).load_state_dict(params[name])
        model.num_timesteps = data["num_timesteps"]
        return model


_STATE = ("actors", "critics", "target_actors", "target_critics", "actor_optimizer", "critic_optimizer")


class _ActorHuman(HumanPolicy):
    """The person acting with MADDPG's human actor (deterministic, as learnt)."""

    def __init__(self, model: MADDPG) -> None:
        super().__init__(model.action_spaces["human"], model.observation_spaces["human"])
        self.model = model

    def act(self, observation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return self.model.act("human", observation, explore=False)
