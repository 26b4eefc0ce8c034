"""The posterior's evidence and the episodes it comes from: records, stored choices, replays.

**Records.** One per episode, Ψ(ξ) = [R(ξ), Φ(ξ)]: the episode's task return R (the task reward is shared by
robot and person and known to the robot) and Φ = Σ_t φ_t, the raw per-step preference features of
``info["preference_features"]`` (all ≤ 0).

**Evidence** is a list of *choices*: a chosen record against alternatives, of two kinds: ``"demonstration"``
(passive, the paper's interaction-only inference: a training episode against, by default, its own replay with
the same robot actions and a person who holds still) and ``"answer"`` (explicit feedback: the person was shown two
episodes and said which it preferred).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_humanaware.humanaware_ppo.utility.sampler import normalise


def step_record(info: dict[str, Any]) -> np.ndarray:
    """One step's share of an episode record [task return, Φ]: the task reward and the raw preference features."""
    return np.concatenate([[info["task_reward"]], info["preference_features"]])


@dataclass
class Evidence:
    """One batch of choices of one kind, from one round: raw records ``chosen`` ``(D, n + 1)`` and their
    ``alternatives``, ``(D, K, n + 1)`` (each choice's own) or ``(A, n + 1)`` (shared)."""

    kind: str
    chosen: np.ndarray
    alternatives: np.ndarray
    round: int

    def __len__(self) -> int:
        return len(self.chosen)

    def drop_oldest(self, count: int) -> None:
        self.chosen = self.chosen[count:]
        if self.alternatives.ndim == 3:
            self.alternatives = self.alternatives[count:]


class ReplayableEpisode(NamedTuple):
    """A finished training episode: its start (``episode_seed``), the robot's actions and its record [R, Φ]."""

    seed: int
    robot_actions: np.ndarray
    record: np.ndarray


def episode_record(env: gym.Env, model: BaseAlgorithm, seed: int, deterministic: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """One episode of ``model`` in a ``HumanInTheLoop`` env started with ``reset(seed=seed)``.

    :return: its record [R, Φ] and the robot's actions (as the env received them), for :func:`replay_record`.
    """
    observation, _ = env.reset(seed=seed)
    total, done, actions = 0.0, False, []
    while not done:
        action, _ = model.predict(observation, deterministic=deterministic)
        actions.append(action)
        observation, _, terminated, truncated, info = env.step(action)
        total = total + step_record(info)
        done = terminated or truncated
    return np.asarray(total), np.stack(actions)


def replay_record(env: gym.Env, seed: int, robot_actions: np.ndarray) -> np.ndarray:
    """The record [R, Φ] of an episode replayed open loop: ``reset(seed=seed)``, then the given robot actions
    (with whatever person ``env`` holds), until the actions run out or the episode ends."""
    env.reset(seed=seed)
    total = 0.0
    for action in robot_actions:
        _, _, terminated, truncated, info = env.step(action)
        total = total + step_record(info)
        if terminated or truncated:
            break
    return np.asarray(total)


def synthetic_demonstrations(
    true_weights: np.ndarray,
    scales: np.ndarray,
    n_demonstrations: int,
    n_alternatives: int,
    rationality: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Episodes of a Boltzmann-rational person with known raw weights, inside the posterior's own model family.

    Candidate episodes have a task return R = s_R·z_0 and raw features Φ = −s_Φ ⊙ |z| (z standard normal);
    the person picks each demonstration from the candidates with probability ∝ exp(β · v·Ψ̃), v the unit
    direction of its utility R + w·Φ in scaled units (∝ [s_R, w ⊙ s_Φ]). (An independent generator outside
    the family is ``benchmarks/utility_synthetic.py``.)

    :param scales: ``[s_R, s_Φ…]``.
    :return: (demonstrations ``(D, n + 1)``, alternatives ``(A, n + 1)``), raw records [task return, Φ].
    """
    z = rng.standard_normal((n_alternatives, len(scales)))
    candidates = np.column_stack([scales[0] * z[:, 0], -scales[1:] * np.abs(z[:, 1:])])
    direction = normalise(np.concatenate([[scales[0]], np.asarray(true_weights) * scales[1:]]))
    utility = rationality * (candidates / scales) @ direction
    probability = np.exp(utility - utility.max())
    probability /= probability.sum()
    chosen = rng.choice(n_alternatives, size=n_demonstrations, p=probability)
    return candidates[chosen], candidates
