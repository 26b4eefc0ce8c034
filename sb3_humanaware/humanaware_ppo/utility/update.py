"""The utility module's update step: gather a round of evidence, update the posterior, set the robot's reward term.

HumanAwarePPO drives it: :meth:`UtilityUpdate.start` when ``learn()`` starts, :meth:`UtilityUpdate.observe` at
every vector step (each env's record [R, Φ], the robot's actions, the successes), and after PPO's update
:meth:`UtilityUpdate.update` every ``interval`` rollouts, then :meth:`UtilityUpdate.push_shaping`.

The evidence of a round (``feedback``):

- ``"replay"`` (passive, the paper's interaction-only inference): demonstrations against alternatives chosen
  by ``alternatives``: ``"replay"`` (paired counterfactuals: the latest ``counterfactual_episodes`` training
  episodes, each replayed in a copy of the training env from the same start with the same robot actions but a
  person who holds still), ``"counterfactual"`` (the episodes since the last update against new episodes of the
  current robot with a still person, unpaired) or ``"archive"`` (against the archive of earlier episodes);
- ``"queries"`` (explicit feedback): up to ``queries_per_update`` questions per round, at most ``query_budget``
  in the run, about the latest ``query_candidates`` training episodes, answered by the simulated person
  (:class:`~sb3_humanaware.common.oracle.PreferenceOracle`); only the answer reaches the posterior;
- ``"both"``: both, in one posterior.

The robot's reward term is ``gate · shaping·φ_t``: shaping = :meth:`PreferencePosterior.shaping` (scale,
confidence, spread bound) and the gate = the success rate of the last ``success_gate_episodes`` training
episodes (0 turns the term off). The true weights are read from the envs only for the evaluation scalars
``utility/cos_true``, ``utility/scale_true`` and ``utility/term_correlation``.
"""
from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import VecEnv

from sb3_humanaware.common.human_in_the_loop import HumanInTheLoop
from sb3_humanaware.common.normalization import normalized
from sb3_humanaware.common.oracle import PreferenceOracle
from sb3_humanaware.humanaware_ppo.settings import UtilitySettings
from sb3_humanaware.humanaware_ppo.utility.evidence import ReplayableEpisode, episode_record, replay_record, step_record
from sb3_humanaware.humanaware_ppo.utility.posterior import InferenceReport, PreferencePosterior, Shaping
from sb3_humanaware.humanaware_ppo.utility.queries import ask_queries


class UtilityUpdate:
    """The utility module's bookkeeping and its update step, around one :class:`PreferencePosterior`.

    Saved with the model (:meth:`state_dict`): the answers asked so far, the successes behind the gate and the
    episodes waiting for the next update (archive and counterfactual modes); the posterior is saved on its own.

    :param settings: the validated ``utility_kwargs``.
    :param posterior: the belief it updates.
    :param feature_names: the preference features' names (for the logged estimate).
    :param seed: seed of the round's random choices (counterfactual starts, random queries) and of the answers.
    """

    def __init__(self, settings: UtilitySettings, posterior: PreferencePosterior, feature_names: Sequence[str],
                 seed: int | None) -> None:
        self.settings, self.posterior, self.feature_names, self.seed = settings, posterior, tuple(feature_names), seed
        self.queries_asked = 0
        self.recent_successes: deque[float] = deque(maxlen=settings.success_gate_episodes)
        self.pending: list[np.ndarray] = []
        self.counterfactual_env: gym.Env | None = None

    # ----------------------------------------------------------------- a learn() call
    def start(self, env: VecEnv, robot: BaseAlgorithm, fresh: bool) -> None:
        """Begin a ``learn()`` call on ``env`` with the robot ``robot`` (``fresh``: the envs were just reset, so every
        episode is seen from its first step and can be replayed)."""
        settings, n_envs = self.settings, env.num_envs
        self.env, self.robot = env, robot
        self.running = np.zeros((n_envs, self.posterior.n_features + 1))
        self.true_weights = np.asarray(env.env_method("true_preference_weights", indices=[0])[0])
        if settings.demonstrations and settings.alternatives != "archive":
            self.counterfactual_env = self._make_counterfactual_env()
        self.oracle = PreferenceOracle.from_env(env, settings.query_rationality, self.seed) if settings.queries else None
        self.rng = np.random.default_rng(self.seed)
        self.replayable: deque[ReplayableEpisode] = deque(maxlen=settings.counterfactual_episodes)
        self.recent: deque[np.ndarray] = deque(maxlen=settings.query_candidates)
        self.actions: list[list[np.ndarray]] = [[] for _ in range(n_envs)]
        self.whole = np.full(n_envs, fresh)  # an episode is replayable only if all its actions were seen

    def close(self) -> None:
        """End the ``learn()`` call: close the counterfactual env."""
        if self.counterfactual_env is not None:
            self.counterfactual_env.close()
            self.counterfactual_env = None

    def _make_counterfactual_env(self) -> gym.Env:
        spec = self.env.get_attr("spec", indices=[0])[0]
        if spec is None:
            raise ValueError("replayed and counterfactual alternatives need a registered training env (env.spec); "
                             "use utility_kwargs alternatives='archive' or feedback='queries' for unregistered envs")
        layout = self.env.get_attr("layout", indices=[0])[0]
        spec = dataclasses.replace(spec, additional_wrappers=())  # the two-agent env as registered (no wrappers)
        env = HumanInTheLoop(gym.make(spec), human="still", reward_mode="misaligned", history_length=layout.history_length)
        return normalized(env, self.robot.get_vec_normalize_env())  # the robot acts on what it trains on

    # ----------------------------------------------------------------- every vector step
    def observe(self, infos: Sequence[dict[str, Any]], dones: np.ndarray) -> None:
        """Add a vector step to each env's episode record; file the episodes that end."""
        settings = self.settings
        replay = settings.demonstrations and settings.alternatives == "replay"
        for i, (info, done) in enumerate(zip(infos, dones)):
            self.running[i] += step_record(info)
            if replay:
                self.actions[i].append(info["robot_action"])
            if not done:
                continue
            if settings.queries:
                self.recent.append(self.running[i].copy())
            if settings.demonstrations and not replay:
                self.pending.append(self.running[i].copy())
            elif replay and self.whole[i]:
                self.replayable.append(ReplayableEpisode(int(info["episode_seed"]), np.stack(self.actions[i]),
                                                         self.running[i].copy()))
            self.running[i] = 0.0
            self.actions[i] = []
            self.whole[i] = True
            self.recent_successes.append(float(info["success"]))

    # ----------------------------------------------------------------- every `interval` rollouts
    def update(self, logger: Logger) -> InferenceReport | None:
        """One round: this round's answers and demonstrations into the posterior, then resample it."""
        asked = self._ask() if self.settings.queries else 0
        demonstrated = self._demonstrate() if self.settings.demonstrations else None
        report = None
        if demonstrated is not None:
            report = self.posterior.update(*demonstrated)
        elif asked:
            report = self.posterior.update(None)
        if self.settings.queries:
            logger.record("utility/queries", self.queries_asked)
            logger.record("utility/queries_this_update", asked)
        if report is not None:
            logger.record("utility/acceptance", report.acceptance)
            logger.record("utility/spread", report.spread)
            logger.record("utility/seconds", report.seconds)
            logger.record("utility/evidence", report.n_evidence)
            logger.record("utility/task_component", float(report.direction[0]))
            for kind, beta in report.rationality.items():
                logger.record(f"utility/rationality_{kind}", beta)
        return report

    def _ask(self) -> int:
        """This round's queries about the recent episodes (within the budgets); returns how many were asked."""
        left = min(self.settings.queries_per_update, self.settings.query_budget - self.queries_asked)
        if left <= 0 or len(self.recent) < 2:
            return 0
        assert self.oracle is not None
        asked = ask_queries(self.posterior, np.stack(self.recent), self.oracle, left, self.settings.query_selection,
                            self.rng)
        self.queries_asked += asked
        return asked

    def _demonstrate(self) -> tuple[np.ndarray, np.ndarray | None] | None:
        """This round's demonstrations and their alternatives (None: nothing to add yet)."""
        if self.settings.alternatives == "replay":
            if not self.replayable:
                return None
            assert self.counterfactual_env is not None
            demonstrations = np.stack([episode.record for episode in self.replayable])
            replays = np.stack([replay_record(self.counterfactual_env, e.seed, e.robot_actions) for e in self.replayable])
            self.replayable.clear()
            return demonstrations, replays[:, None]
        if len(self.pending) < 2:
            return None
        alternatives = self._counterfactual_records() if self.settings.alternatives == "counterfactual" else None
        demonstrations = np.stack(self.pending)
        self.pending.clear()
        return demonstrations, alternatives

    def _counterfactual_records(self) -> np.ndarray:
        """Records [R, Φ] of episodes by the current robot policy with a person who holds still."""
        assert self.counterfactual_env is not None
        seeds = self.rng.integers(2**31, size=self.settings.counterfactual_episodes)
        return np.stack([episode_record(self.counterfactual_env, self.robot, int(seed))[0] for seed in seeds])

    # ----------------------------------------------------------------- the robot's reward term
    def push_shaping(self, logger: Logger) -> Shaping:
        """Send the shaping weights and the success gate to the training envs, and log the estimate."""
        settings = self.settings
        shaping = self.posterior.shaping(settings.preference_scale, settings.preference_max_spread)
        gate = float(np.mean(self.recent_successes)) if self.recent_successes else 0.0
        self.env.env_method("set_preference_estimate", shaping.weights, gate)
        logger.record("utility/gate", gate)
        logger.record("utility/confidence", shaping.confidence)
        logger.record("utility/term_spread", shaping.spread_ratio)
        logger.record("utility/spread_capped", float(settings.preference_max_spread is not None
                                                     and shaping.raw_spread_ratio > settings.preference_max_spread))
        self._log_estimate(logger, shaping)
        return shaping

    def _log_estimate(self, logger: Logger, shaping: Shaping) -> None:
        """ŵ per feature; for evaluation only, how it compares with the true weights (never used to act)."""
        posterior = self.posterior
        if not posterior.has_estimate:
            return
        estimate = posterior.raw_direction()
        for name, value in zip(self.feature_names, estimate):
            logger.record(f"utility/w_{name}", float(value))
        norm = np.linalg.norm(self.true_weights)
        if norm == 0:
            return
        logger.record("utility/cos_true", float(estimate @ self.true_weights / norm))
        prior = posterior.raw_direction(posterior.prior_direction())
        logger.record("utility/cos_true_prior_mean", float(prior @ self.true_weights / norm))
        logger.record("utility/scale_true", float(np.linalg.norm(shaping.weights) / norm))
        correlation = term_correlation(posterior.episode_records(), shaping.weights, self.true_weights)
        if correlation is not None:
            logger.record("utility/term_correlation", correlation)

    # ----------------------------------------------------------------- persistence (tensors, for SB3's zip)
    def state_dict(self) -> dict[str, th.Tensor]:
        """The answers asked, the successes behind the gate and the episodes waiting for the next update."""
        width = self.posterior.n_features + 1
        return {
            "queries_asked": th.tensor(self.queries_asked),
            "recent_successes": th.tensor(list(self.recent_successes), dtype=th.float64),
            "pending": th.as_tensor(np.reshape(self.pending, (-1, width)), dtype=th.float64),
        }

    def load_state_dict(self, state: dict[str, th.Tensor], strict: bool = True) -> None:
        """Restore :meth:`state_dict` (``strict``: every key must be present)."""
        missing = {"queries_asked", "recent_successes", "pending"} - set(state)
        if strict and missing:
            raise ValueError(f"the utility module's state lacks {sorted(missing)}: it was not saved by "
                             "UtilityUpdate.state_dict()")
        self.queries_asked = int(state["queries_asked"])
        self.recent_successes.clear()
        self.recent_successes.extend(state["recent_successes"].tolist())
        self.pending = list(state["pending"].numpy().copy())


def term_correlation(records: np.ndarray, estimated: np.ndarray, true_weights: np.ndarray) -> float | None:
    """Correlation over episode records of the estimated preference term Φ·ŵ with the true one Φ·w (evaluation
    only); None with fewer than three records or a constant term."""
    if len(records) < 3:
        return None
    estimated_term, true_term = records[:, 1:] @ estimated, records[:, 1:] @ true_weights
    if estimated_term.std() == 0 or true_term.std() == 0:
        return None
    return float(np.corrcoef(estimated_term, true_term)[0, 1])
