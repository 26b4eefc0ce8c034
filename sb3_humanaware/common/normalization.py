"""A trained robot's observation normalisation (SB3's ``VecNormalize`` statistics), applied wherever it acts.

A model trained with rl-zoo's ``normalize`` saw observations scaled by the running mean and variance that
``VecNormalize`` kept while it trained; the zoo saves them as ``vecnormalize.pkl`` beside the model
(``<run>/<env-name>/vecnormalize.pkl``). Evaluation, videos and tables must feed the robot the same
scaling, frozen, or they judge a policy on inputs it never saw. Rewards stay raw: the metrics are the
env's own.

On :class:`~sb3_humanaware.common.human_in_the_loop.HumanInTheLoop` envs the zoo normalises with :class:`RobotVecNormalize`:
only the robot's own observation is scaled; the joint history and the episode step stay in their units,
because HumanAwarePPO's predictor learns from the history (its labels are later frames) and its features
extractor reads the step back as an index. For the baselines, whose observation is the robot's alone, it is
SB3's ``VecNormalize`` exactly.
"""
from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from sb3_humanaware.common.files import saved_by_this_version

#: The statistics' file name in rl_zoo3's layout.
STATISTICS = "vecnormalize.pkl"


class RobotVecNormalize(VecNormalize):
    """SB3's ``VecNormalize`` that scales only the robot's own observation of ``HumanInTheLoop`` envs (the first
    ``layout.robot_obs_size`` entries); the joint history and the episode step pass through unchanged. Rewards
    are normalised as ``VecNormalize`` does."""

    def __init__(self, venv: VecEnv, **kwargs: Any) -> None:
        super().__init__(venv, **kwargs)
        layout = venv.get_attr("layout", indices=[0])[0]
        self.scaled = np.zeros(self.observation_space.shape, dtype=bool)
        self.scaled[layout.robot] = True

    def _normalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        return np.where(self.scaled, super()._normalize_obs(obs, obs_rms), obs)

    def _unnormalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        return np.where(self.scaled, super()._unnormalize_obs(obs, obs_rms), obs)


def load_statistics(path: str | Path) -> VecNormalize:
    """The ``VecNormalize`` saved at ``path`` (SB3's ``VecNormalize.save``), frozen: no more updates, rewards raw."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no VecNormalize statistics at {path}")
    with path.open("rb") as handle, saved_by_this_version(path):
        try:
            statistics = pickle.load(handle)  # SB3's own format (VecNormalize.load does the same)
        except (pickle.UnpicklingError, EOFError, AttributeError, IndexError, TypeError) as error:
            raise ValueError(f"{path} is not readable VecNormalize statistics (truncated or corrupt: "
                             f"{type(error).__name__}: {error})") from None
    if not isinstance(statistics, VecNormalize):
        raise ValueError(f"{path} holds a {type(statistics).__name__}, not SB3 VecNormalize statistics")
    statistics.training = False
    statistics.norm_reward = False
    return statistics


def statistics_beside(model_path: str | Path, env_name: str) -> Path | None:
    """The statistics rl_zoo3 saved with the model at ``model_path`` (``<its folder>/<env_name>/vecnormalize.pkl``),
    or None for a model trained without normalisation."""
    path = Path(model_path).parent / env_name / STATISTICS
    return path if path.is_file() else None


class NormalizedObservation(gym.ObservationWrapper):
    """Scale an env's observations with frozen ``VecNormalize`` statistics, as the robot saw them in training."""

    def __init__(self, env: gym.Env, statistics: VecNormalize) -> None:
        super().__init__(env)
        if not statistics.norm_obs:
            raise ValueError("these VecNormalize statistics do not normalise observations (norm_obs=False)")
        expected = statistics.observation_space.shape
        if env.observation_space.shape != expected:
            raise ValueError(f"the statistics are for observations of shape {expected}, "
                             f"but the env gives {env.observation_space.shape}: were they saved with another env?")
        self.statistics = statistics
        bound = float(statistics.clip_obs)
        self.observation_space = gym.spaces.Box(-bound, bound, expected, np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return self.statistics.normalize_obs(observation).astype(np.float32)


def normalized(env: gym.Env, statistics: VecNormalize | None) -> gym.Env:
    """``env`` with the robot's observations scaled by ``statistics`` when they normalise observations."""
    return NormalizedObservation(env, statistics) if statistics is not None and statistics.norm_obs else env
