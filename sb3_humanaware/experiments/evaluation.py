"""The paper's evaluation: episodes of a trained robot with a chosen person, and their metrics.

Columns (per episode, then mean and 95 % confidence interval over episodes): the person's reward
(task + true preference), the weighted penalties of particle hits, force on non-target and high forces
(Σ_t w_i φ_i with the true weights, in reward units, as the paper reports them), the other two
penalties, and the success rate. Actions are sampled, as in the paper, unless ``deterministic``; episodes end
at success, as in the paper, unless the env is made with ``terminate_on_success=False``.

Intervals: Student-t (mean ± half-width) for the rewards and penalties; for rates (:data:`RATES`: success,
0 or 1 per episode) the Wilson score interval, inside [0, 1] (written ``mean [low, high]``).
"""
from __future__ import annotations

import math
from typing import Any, Iterable

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from sb3_humanaware.common.human_in_the_loop import HISTORY_LENGTH, HumanInTheLoop
from sb3_humanaware.common.humans import HumanPolicy, PolicyHuman
from sb3_humanaware.common.normalization import normalized
from sb3_humanaware.humanaware_ppo.humanaware_ppo import HumanAwarePPO
from sb3_humanaware.maddpg.maddpg import MADDPG

#: (metric key, column title), the paper's columns first.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("human_reward", "Human reward"),
    ("penalty_particle_hit", "Hit"),
    ("penalty_force_nontarget", "Force"),
    ("penalty_high_forces", "High force"),
    ("success", "Success rate"),
    ("penalty_velocity", "Velocity"),
    ("penalty_particle_velocity", "Particle velocity"),
    ("task_reward", "Task reward"),
)
#: Columns that are rates in [0, 1].
RATES = frozenset({"success"})
_Z95 = 1.959964
# two-sided 95 % Student-t quantiles for 1 … 30 degrees of freedom (beyond: the normal 1.96)
_T95 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
        2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def t_quantile_95(dof: int) -> float:
    """The two-sided 95 % Student-t quantile for ``dof`` >= 1 degrees of freedom."""
    return _T95[dof - 1] if dof <= len(_T95) else 1.96


def mean_ci(values: Iterable[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % Student-t confidence interval (0 for a single value)."""
    array = np.asarray(list(values), dtype=np.float64)
    if len(array) == 0:
        return math.nan, math.nan
    if len(array) == 1:
        return float(array[0]), 0.0
    return float(array.mean()), float(t_quantile_95(len(array) - 1) * array.std(ddof=1) / math.sqrt(len(array)))


def evaluation_protocol(env: gym.Env, human: str, episodes: int, deterministic: bool) -> dict[str, Any]:
    """How a run was evaluated, as ``eval.json`` records it and ``table`` compares it."""
    return {"human": human, "episodes": episodes, "actions": "deterministic" if deterministic else "sampled",
            "terminate_on_success": bool(env.unwrapped.terminate_on_success)}


def describe_protocol(protocol: dict[str, Any], timesteps: int | None = None) -> str:
    """A protocol in words, e.g. '20 episodes, person co-trained, sampled actions, episodes end on success'."""
    ending = "episodes end on success" if protocol["terminate_on_success"] else "episodes run to the time limit"
    text = f"{protocol['episodes']} episodes, person {protocol['human']}, {protocol['actions']} actions, {ending}"
    return text + (f", trained {timesteps} steps" if timesteps is not None else "")


def wilson_interval(successes: float, n: int) -> tuple[float, float]:
    """The 95 % Wilson score interval of a rate from ``successes`` out of ``n`` trials (inside [0, 1])."""
    p, z2 = successes / n, _Z95**2
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = _Z95 / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    low, high = max(0.0, centre - half), min(1.0, centre + half)
    return (0.0 if successes == 0 else low), (1.0 if successes == n else high)  # exact at the ends


def confidence_interval(values: Iterable[float], rate: bool = False) -> tuple[float, float, float]:
    """(mean, low, high) of the 95 % confidence interval of the mean: Student-t; for a ``rate`` (0/1 values, e.g.
    episodes' success), the Wilson score interval, which stays inside [0, 1]."""
    array = np.asarray(list(values), dtype=np.float64)
    if len(array) == 0:
        return math.nan, math.nan, math.nan
    mean = float(array.mean())
    if rate:
        if not np.isin(array, (0.0, 1.0)).all():
            raise ValueError(f"a rate's values must be 0 or 1, got {sorted(set(array.tolist()))[:5]}")
        return (mean, *wilson_interval(float(array.sum()), len(array)))
    half = mean_ci(array)[1]
    return mean, mean - half, mean + half


def model_human(model: Any) -> HumanPolicy | None:
    """The person trained and saved inside a HumanAwarePPO or MADDPG model (None for other models)."""
    if isinstance(model, HumanAwarePPO) and model.human_learner is not None:
        return PolicyHuman(model.human_learner.policy)
    if isinstance(model, MADDPG):
        return model.human_policy()
    return None


def evaluation_env(env_id: str, setting: str, model: BaseAlgorithm, human: str | HumanPolicy,
                   statistics: VecNormalize | None = None, **env_kwargs: Any) -> gym.Env:
    """The robot's env for ``model``: the joint history only if the model's observation has one, and the
    observations scaled by the model's frozen ``VecNormalize`` ``statistics`` if it was trained with them."""
    env = gym.make(env_id, preference=setting, **env_kwargs)
    robot_size = env.observation_space["robot"].shape[0]
    observed = model.observation_space.shape[0]
    history = 0 if observed == robot_size else HISTORY_LENGTH
    wrapped = HumanInTheLoop(env, human=human, reward_mode="misaligned", history_length=history)
    if wrapped.observation_space.shape != model.observation_space.shape:
        raise ValueError(
            f"the model observes {model.observation_space.shape}, but {env_id} gives {wrapped.observation_space.shape}: "
            "was it trained on another env?"
        )
    return normalized(wrapped, statistics)


def evaluate(
    model: BaseAlgorithm,
    env: gym.Env,
    episodes: int = 20,
    seed: int = 1000,
    deterministic: bool = False,
) -> list[dict[str, float]]:
    """Run ``episodes`` episodes (seeds ``seed``, ``seed + 1``, …); one row of metrics per episode.

    :param deterministic: the robot's mean action instead of a sample from its policy, for every algorithm alike
        (TD3 and MADDPG have deterministic actors, so they act the same either way; exploration noise is never
        part of an evaluation). An episode ends at success or at the time limit, as ``env`` is made.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    rows = []
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed + episode)
        done = False
        while not done:
            action, _ = model.predict(observation, deterministic=deterministic)
            observation, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        rows.append({key: float(info[f"episode_{key}"]) for key, _ in COLUMNS})
    return rows


def summarise(rows: list[dict[str, float]]) -> dict[str, tuple[float, float, float]]:
    """(mean, low, high) of each column's 95 % confidence interval over the rows (:func:`confidence_interval`)."""
    return {key: confidence_interval((row[key] for row in rows), rate=key in RATES) for key, _ in COLUMNS}


def format_cell(mean: float, low: float, high: float, digits: int = 2) -> str:
    """``mean ± half-width`` for a symmetric interval, else ``mean [low, high]``."""
    if math.isclose(high - mean, mean - low, rel_tol=1e-9, abs_tol=1e-12):
        return f"{mean:.{digits}f} ± {high - mean:.{digits}f}"
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def summary_markdown(summary: dict[str, tuple[float, float, float]]) -> str:
    header = [title for _, title in COLUMNS]
    return markdown_table(header, [[format_cell(*summary[key]) for key, _ in COLUMNS]])


def rows_csv(rows: list[dict[str, float]]) -> str:
    """Per-episode rows as CSV text."""
    lines = [",".join(key for key, _ in COLUMNS)]
    lines += [",".join(repr(row[key]) for key, _ in COLUMNS) for row in rows]
    return "\n".join(lines) + "\n"


def results_record(rows: list[dict[str, float]], **metadata: Any) -> dict[str, Any]:
    """The evaluation record ``table`` reads (JSON-ready): metadata, the summary as [mean, low, high] and the rows."""
    summary = {key: list(value) for key, value in summarise(rows).items()}
    return {**metadata, "summary": summary, "episodes": rows}
