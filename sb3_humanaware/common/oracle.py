"""The simulated person's answers to preference queries (the person's side, explicit feedback).

The person is shown two episodes, by their records [task return R, raw features Φ], and says which it
preferred, Boltzmann-rationally on its own return U = R + w·Φ with its true weights w:
P(first) = σ(β·(U_first − U_second)), β the rationality per task-reward unit. The weights stay here;
only the answer (a bit) goes back to the robot's side (:func:`~sb3_humanaware.humanaware_ppo.utility.queries.ask_queries`).
"""
from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnv


class PreferenceOracle:
    """A Boltzmann-rational person answering "which of these two episodes did you prefer?".

    :param true_weights: the person's preference weights on the raw features.
    :param rationality: β per task-reward unit (large: nearly always the better episode; small: coin flips).
    :param seed: seed of the answers' noise.
    """

    def __init__(self, true_weights: np.ndarray, rationality: float, seed: int | None = None) -> None:
        if not np.isfinite(rationality) or rationality <= 0:
            raise ValueError(f"the person's query rationality must be a number > 0, got {rationality!r}")
        self._weights = np.asarray(true_weights, dtype=np.float64)
        self.rationality = float(rationality)
        self._rng = np.random.default_rng([seed if seed is not None else 0, 3])
        self.n_answers = 0

    @classmethod
    def from_env(cls, env: VecEnv, rationality: float, seed: int | None = None) -> PreferenceOracle:
        """The person of a VecEnv of ``HumanInTheLoop`` envs (its true weights are read from the first env)."""
        return cls(np.asarray(env.env_method("true_preference_weights", indices=[0])[0]), rationality, seed)

    def preference_probability(self, first: np.ndarray, second: np.ndarray) -> float:
        """P(the person prefers ``first``), for records [R, Φ]."""
        gap = (first[0] - second[0]) + self._weights @ (np.asarray(first[1:]) - np.asarray(second[1:]))
        return float(1.0 / (1.0 + np.exp(-np.clip(self.rationality * gap, -50.0, 50.0))))

    def answer(self, first: np.ndarray, second: np.ndarray) -> bool:
        """True if the person says it preferred ``first``."""
        self.n_answers += 1
        return bool(self._rng.random() < self.preference_probability(first, second))
