"""HumanAwarePPO: PPO with an anticipation module and a utility module (Qin et al., RA-L 2025), done soundly.

Per rollout (4000 steps by default, over all envs), on top of SB3's PPO loop::

    BatchedHuman (the person, batched over the envs) over HumanInTheLoop envs (reward = task + gate·ŵ·φ)
      ─ obs: robot | joint history | step
      └─ policy: AnticipationExtractor ─ [robot obs | predictor(history) at the foresight] ─ MLP actor/critic
    callbacks, added by learn():
      EpisodeMetrics        metrics/* from the episodes' info
      HumanCoTraining       the person's PPO learner (owned and saved by the model)
      AnticipationTraining  rollout end: cut windows; after PPO's train(), every anticipation_interval rollouts:
                            refit the predictor (labels = later observations, never PPO's input)
      UtilityInference      every utility_interval rollouts: one round of evidence (paired replays and/or
                            answered queries) into the one posterior, resampled over all stored evidence;
                            training start and every rollout: set_preference_estimate(shaping weights, gate)

Everything ``predict()`` needs is in the policy (the extractor holds the predictor) and the env wrapper
(the history), so ``EvalCallback``, ``evaluate_policy`` and rl-zoo's ``enjoy`` work unchanged.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from sb3_humanaware.anticipation import PREDICTORS, AnticipationTraining, check_foresight, make_predictor
from sb3_humanaware.callbacks import (
    HUMAN_PPO_KWARGS, HUMAN_ROLLOUT_STEPS, EpisodeMetrics, HumanCoTraining, learning_rate_schedule, placeholder_env,
)
from sb3_humanaware.files import save_atomically
from sb3_humanaware.normalization import RobotVecNormalize
from sb3_humanaware.policies import HumanAwareActorCriticPolicy
from sb3_humanaware.utility import (
    ALTERNATIVES,
    MERGES,
    PreferencePosterior,
    UtilityInference,
    check_feedback,
    check_rationality,
)
from sb3_humanaware.vec_env import BatchedHuman, human_learner_spec, make_human_vec_env
from sb3_humanaware.wrappers import BATCHED, EPISODE_METRIC_KEYS, HumanInTheLoop

SelfHumanAwarePPO = TypeVar("SelfHumanAwarePPO", bound="HumanAwarePPO")

#: The robot policy's network (method.md §3): separate 64-64 tanh actor and critic, log-std starting at -0.5.
ROBOT_POLICY_KWARGS: dict[str, Any] = {
    "net_arch": {"pi": [64, 64], "vf": [64, 64]},
    "activation_fn": th.nn.Tanh,
    "log_std_init": -0.5,
}
#: Steps per rollout over all envs (method.md §3); ``n_steps`` defaults to this over the number of envs.
ROLLOUT_STEPS = 4000


class HumanAwarePPO(PPO):
    """Human-aware PPO: PPO whose robot anticipates the person's motion and infers the person's preferences.

    Based on SB3's PPO; the method of Qin et al., "Learning Human-Aware Robot Policies for Adaptive
    Assistance" (RA-L 2025, arXiv 2412.11913), with the fixes of method.md §7 (no true weights on the robot
    side, the contrastive demonstration likelihood, consistent predictor windows, one posterior over all evidence).

    :param policy: ``"MlpPolicy"`` (:class:`HumanAwareActorCriticPolicy`) or a policy class.
    :param env: an env id (e.g. ``"humanaware/FeedingSawyer-v0"``; made with ``env_kwargs``: ``n_envs`` copies in
        ``vec_env_cls``, the person ``human`` batched over them, :func:`~sb3_humanaware.vec_env.make_human_vec_env`),
        a two-agent env (wrapped in ``HumanInTheLoop`` with the person ``human`` batched above it), a
        ``HumanInTheLoop`` env, or a VecEnv of them (with or without a ``BatchedHuman``). None only when loading.
    :param anticipation: feed the predicted human joints to the policy (False: the robot observation alone).
    :param utility: add the estimated preference reward (needs ``reward_mode="estimated"`` in the wrapper;
        with ``utility=False`` an ``"estimated"`` wrapper stays at the task reward, as ``"misaligned"``).
    :param foresight: ``"dynamic"`` (the paper's 10/8/5 frames ahead), a fixed number of frames 1 … 10, or 0
        (append the current true human joints, no prediction: an ablation).
    :param predictor: ``"mlp"`` or ``"transformer"`` (:mod:`sb3_humanaware.anticipation`).
    :param predictor_kwargs: sizes of the predictor (e.g. the paper's transformer:
        ``dict(d_model=256, n_heads=8, d_ff=1024, n_layers=3)``).
    :param anticipation_interval: e_k, rollouts between predictor trainings (the first after rollout 1).
    :param anticipation_epochs: passes over the windows per training.
    :param anticipation_learning_rate: the predictor's Adam learning rate.
    :param anticipation_batch_size: windows per predictor minibatch.
    :param anticipation_windows: at most this many (the latest) windows per training.
    :param utility_interval: rollouts between posterior updates (the first batch sets scales and archive).
    :param alternatives: the likelihood's alternative episodes (:class:`~sb3_humanaware.callbacks.UtilityInference`):
        ``"replay"`` (each of the latest ``counterfactual_episodes`` training episodes replayed from its start with
        the same robot actions and a person who holds still: paired counterfactuals), ``"counterfactual"`` (new
        episodes of the current robot with a still person, unpaired) or ``"archive"`` (earlier training episodes).
    :param counterfactual_episodes: replayed (or counterfactual) episodes per inference.
    :param feedback: the evidence: ``"both"`` (default: demonstrations and the person's answers, in one posterior;
        measured in docs/benchmarks.md), ``"replay"`` (passive demonstrations against ``alternatives`` only, the
        paper's interaction-only inference) or ``"queries"`` (explicit feedback only: the person answers pairwise
        preference queries).
    :param queries_per_update: queries asked per posterior update (with ``"queries"``/``"both"``).
    :param query_budget: queries asked in the whole run, at most.
    :param query_candidates: the latest this many training episodes are the queries' candidates.
    :param query_selection: ``"information"`` (the pair with the most mutual information) or ``"random"``.
    :param query_rationality: the simulated person's β per task-reward unit when answering (its side, not inferred
        from this value: the posterior infers its own).
    :param merge: ``"power"`` (one posterior over all stored evidence, rounds weighted γ^age) or ``"mixture"``
        (0.3.0: per-round posteriors mixed, p_k = γ p_{k−1} + (1−γ) q_k).
    :param merge_ratio: γ, the weight on the previous belief; 1 with ``"power"`` = no forgetting.
    :param evidence_size: at most this many choices are stored (and saved), the oldest dropped first.
    :param preference_prior: ``"nonnegative"`` (the person's weights are ≥ 0: the features are costs) or
        ``"half"`` (weights of either sign); see :mod:`sb3_humanaware.utility`.
    :param rationality: ``"inferred"`` (β sampled with the weights) or a fixed β of the person in the likelihood.
    :param preference_scale: c in the estimated reward gate · c · confidence · ŵ·φ_t (ŵ in task-reward units).
    :param preference_max_spread: the term's per-episode spread is at most this times the task return's (None: no
        bound).
    :param success_gate_episodes: the gate is the success rate of this many latest training episodes.
    :param archive_size: earlier episodes kept as the likelihood's alternatives in archive mode.
    :param n_envs: envs to make when ``env`` is an id: 2 by default, in SubprocVecEnv workers (both cores of a
        2-core machine; the rollout keeps its 4000 steps in all).
    :param vec_env_cls: the VecEnv class when ``env`` is an id (default: SubprocVecEnv for more than one env, else
        DummyVecEnv).
    :param env_kwargs: keyword arguments of ``gym.make`` when ``env`` is an id (e.g. ``preference="setting1"``).
    :param human: the person when HumanAwarePPO wraps the env itself (``"co-trained"``, ``"frozen:<path>"``, …).
    :param human_learning_rate: the co-trained person's learning rate: a number, or ``"lin_<number>"`` to anneal it
        with the robot's training progress (:func:`~sb3_humanaware.callbacks.learning_rate_schedule`).
    :param n_steps: steps per env per rollout; default :data:`ROLLOUT_STEPS` (4000) over the number of envs.
    The remaining parameters are PPO's (defaults: method.md §3 with SB3 minibatches).
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": HumanAwareActorCriticPolicy}
    policy: HumanAwareActorCriticPolicy

    def __init__(
        self,
        policy: str | type[HumanAwareActorCriticPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 3e-4,
        n_steps: int | None = None,
        batch_size: int = 250,
        n_epochs: int = 10,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        clip_range: float | Schedule = 0.2,
        clip_range_vf: None | float | Schedule = None,
        normalize_advantage: bool = True,
        ent_coef: float = 0.0,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        target_kl: float | None = None,
        anticipation: bool = True,
        utility: bool = True,
        foresight: str | int = "dynamic",
        predictor: str = "mlp",
        predictor_kwargs: dict[str, Any] | None = None,
        anticipation_interval: int = 5,
        anticipation_epochs: int = 20,
        anticipation_learning_rate: float = 1e-3,
        anticipation_batch_size: int = 256,
        anticipation_windows: int = 10_000,
        utility_interval: int = 5,
        alternatives: str = "replay",
        counterfactual_episodes: int = 10,
        feedback: str = "both",
        queries_per_update: int = 10,
        query_budget: int = 200,
        query_candidates: int = 30,
        query_selection: str = "information",
        query_rationality: float = 1.0,
        merge: str = "power",
        merge_ratio: float = 1.0,
        evidence_size: int = 2000,
        preference_prior: str = "nonnegative",
        rationality: float | str = "inferred",
        preference_scale: float = 1.0,
        preference_max_spread: float | None = 1.0,
        success_gate_episodes: int = 20,
        archive_size: int = 300,
        n_envs: int = 2,
        vec_env_cls: type[DummyVecEnv | SubprocVecEnv] | None = None,
        env_kwargs: dict[str, Any] | None = None,
        human: str = "co-trained",
        human_learning_rate: float | str = HUMAN_PPO_KWARGS["learning_rate"],
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "cpu",
        _init_setup_model: bool = True,
    ) -> None:
        self.foresight = check_foresight(foresight)
        if predictor not in PREDICTORS:
            raise ValueError(f"unknown predictor {predictor!r}; valid: {list(PREDICTORS)}")
        for name, value in (("anticipation_interval", anticipation_interval), ("utility_interval", utility_interval),
                            ("success_gate_episodes", success_gate_episodes), ("n_envs", n_envs)):
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if alternatives not in ALTERNATIVES:
            raise ValueError(f"unknown alternatives {alternatives!r}; valid: {list(ALTERNATIVES)}")
        if not isinstance(counterfactual_episodes, int) or counterfactual_episodes < 1:
            raise ValueError(f"counterfactual_episodes must be an integer >= 1, got {counterfactual_episodes!r}")
        if preference_scale < 0:
            raise ValueError(f"preference_scale must be >= 0, got {preference_scale}")
        if preference_max_spread is not None and not preference_max_spread > 0:
            raise ValueError(f"preference_max_spread must be > 0 or None (no bound), got {preference_max_spread}")
        if merge not in MERGES:
            raise ValueError(f"unknown merge {merge!r}; valid: {list(MERGES)}")
        if not isinstance(query_candidates, int) or query_candidates < 2:
            raise ValueError(f"query_candidates must be an integer >= 2 (episodes to pair), got {query_candidates!r}")
        check_rationality(rationality)
        learning_rate_schedule(human_learning_rate)  # refuses a bad one before any env is made
        check_feedback(feedback, queries_per_update, query_budget, query_rationality, query_selection)
        self.anticipation, self.utility_enabled = anticipation, utility
        reward_mode = "estimated" if utility else "misaligned"
        env = _human_in_the_loop_env(env, n_envs, vec_env_cls, env_kwargs or {}, human, reward_mode, seed)
        if n_steps is None:
            n_steps = max(ROLLOUT_STEPS // (env.num_envs if isinstance(env, VecEnv) else 1), 1)
        super().__init__(
            policy, env, learning_rate=learning_rate, n_steps=n_steps, batch_size=batch_size, n_epochs=n_epochs,
            gamma=gamma, gae_lambda=gae_lambda, clip_range=clip_range, clip_range_vf=clip_range_vf,
            normalize_advantage=normalize_advantage, ent_coef=ent_coef, vf_coef=vf_coef, max_grad_norm=max_grad_norm,
            target_kl=target_kl, stats_window_size=stats_window_size, tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs, verbose=verbose, seed=seed, device=device, _init_setup_model=False,
        )
        self.predictor, self.predictor_kwargs = predictor, dict(predictor_kwargs or {})
        self.anticipation_interval, self.anticipation_epochs = anticipation_interval, anticipation_epochs
        self.anticipation_learning_rate, self.anticipation_batch_size = anticipation_learning_rate, anticipation_batch_size
        self.anticipation_windows = anticipation_windows
        self.utility_interval, self.merge, self.merge_ratio = utility_interval, merge, merge_ratio
        self.rationality, self.evidence_size, self.preference_prior = rationality, evidence_size, preference_prior
        self.preference_scale, self.success_gate_episodes = preference_scale, success_gate_episodes
        self.preference_max_spread = preference_max_spread
        self.feedback, self.queries_per_update, self.query_budget = feedback, queries_per_update, query_budget
        self.query_candidates, self.query_selection = query_candidates, query_selection
        self.query_rationality = query_rationality
        self.queries_asked = 0
        self.archive_size = archive_size
        self.alternatives, self.counterfactual_episodes = alternatives, counterfactual_episodes
        self.utility_episodes: list[list[float]] = []
        self.recent_successes: list[float] = []
        self.success_gate = 0.0
        self.human_timesteps = 0
        self.human_learning_rate = human_learning_rate
        if self.env is not None and _init_setup_model:  # (load() restores these from the file instead)
            self._read_env(self.env, reward_mode)
        if _init_setup_model:
            self._setup_model()

    # ----------------------------------------------------------------- set-up
    def _read_env(self, env: VecEnv, reward_mode: str) -> None:
        """Take the observation layout, feature names and the person's learner spec from the envs."""
        if not env.has_attr("layout"):
            raise ValueError("HumanAwarePPO needs envs wrapped in HumanInTheLoop (or an env id / a two-agent env)")
        layout = env.get_attr("layout", indices=[0])[0]
        if self.anticipation and not layout.has_history:
            raise ValueError("anticipation needs HumanInTheLoop(..., history_length >= 2); this env has no joint history")
        modes = set(env.get_attr("reward_mode"))
        # without the utility module no estimate is ever set, so "estimated" is the task reward as well
        allowed = {"estimated"} if self.utility_enabled else {"misaligned", "estimated"}
        if not modes <= allowed:
            raise ValueError(
                f"HumanAwarePPO(utility={self.utility_enabled}) needs HumanInTheLoop(reward_mode={reward_mode!r}), "
                f"got {sorted(modes)}"
            )
        extractor_kwargs = {
            "robot_obs_size": layout.robot_obs_size, "n_robot_joints": layout.n_robot_joints,
            "n_human_joints": layout.n_human_joints, "history_length": layout.history_length,
            "episode_steps": int(env.get_attr("episode_steps", indices=[0])[0] or 1),
            "anticipation": self.anticipation, "foresight": self.foresight,
        }
        self.policy_kwargs = {**ROBOT_POLICY_KWARGS, **self.policy_kwargs}
        self.policy_kwargs["features_extractor_kwargs"] = {
            **extractor_kwargs, **self.policy_kwargs.get("features_extractor_kwargs", {})
        }
        self.preference_feature_names = tuple(env.get_attr("feature_names", indices=[0])[0])
        self.human_spec = human_learner_spec(env)

    def _setup_model(self) -> None:
        super()._setup_model()
        if not isinstance(self.policy, HumanAwareActorCriticPolicy):
            raise ValueError(f"HumanAwarePPO needs a HumanAwareActorCriticPolicy, got {type(self.policy).__name__}")
        layout = self.policy.features_extractor.layout
        if self.anticipation:
            self.anticipation_model = make_predictor(layout, self.predictor, **self.predictor_kwargs).to(self.device)
            self.anticipation_model.eval()
            self.anticipation_optimizer = th.optim.Adam(self.anticipation_model.parameters(), lr=self.anticipation_learning_rate)
            self.policy.attach_predictor(self.anticipation_model)
        self.utility = PreferencePosterior(
            len(self.preference_feature_names), rationality=self.rationality, merge=self.merge,
            merge_ratio=self.merge_ratio, archive_size=self.archive_size, evidence_size=self.evidence_size,
            prior=self.preference_prior, seed=self.seed,
        )
        self.human_learner: PPO | None = None
        if self.human_spec is not None:
            placeholder = placeholder_env(self.human_spec, self.n_envs)
            n_steps = max(HUMAN_ROLLOUT_STEPS // self.n_envs, 1)
            with th.random.fork_rng(devices=[]):
                if self.seed is not None:
                    th.manual_seed(self.seed + 1)
                self.human_learner = PPO(
                    self.human_spec["policy_class"], placeholder, n_steps=n_steps, batch_size=n_steps * self.n_envs,
                    policy_kwargs=self.human_spec["policy_kwargs"], device="cpu",
                    **{**HUMAN_PPO_KWARGS, "learning_rate": learning_rate_schedule(self.human_learning_rate)},
                )
            self.human_learner.num_timesteps = self.human_timesteps
            self.human_learner.set_logger(Logger(folder=None, output_formats=[]))

    @property
    def anticipation_module(self):
        """The motion predictor (None with ``anticipation=False``)."""
        return getattr(self, "anticipation_model", None)

    # ----------------------------------------------------------------- training
    def learn(
        self: SelfHumanAwarePPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "HumanAwarePPO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfHumanAwarePPO:
        self._check_normalization()
        return super().learn(total_timesteps, self._callbacks(callback), log_interval, tb_log_name,
                             reset_num_timesteps, progress_bar)

    def _check_normalization(self) -> None:
        """Refuse a VecNormalize that scales the joint history and the step, which the method reads in their units."""
        normalize = self.get_vec_normalize_env()
        if normalize is not None and normalize.norm_obs and not isinstance(normalize, RobotVecNormalize) \
                and self.policy.features_extractor.layout.has_history:
            raise ValueError(
                "VecNormalize(norm_obs=True) would scale the joint history and the episode step, which HumanAwarePPO's "
                "predictor and features extractor read in their own units: wrap the envs in "
                "sb3_humanaware.normalization.RobotVecNormalize (what the zoo's normalize: true does), or pass norm_obs=False"
            )

    def _callbacks(self, callback: MaybeCallback) -> CallbackList:
        """The method's callbacks first, then the user's."""
        user: list[BaseCallback] = []
        if isinstance(callback, list):
            user = list(callback)
        elif callable(callback) and not isinstance(callback, BaseCallback):
            user = [ConvertCallback(callback)]
        elif callback is not None:
            user = [callback]
        if any(isinstance(c, HumanCoTraining) for c in _flatten(user)):
            raise ValueError("HumanAwarePPO co-trains the person itself: do not pass a HumanCoTraining callback")
        ours: list[BaseCallback] = [EpisodeMetrics()]
        if self.human_learner is not None:
            ours.append(HumanCoTraining(human_model=self.human_learner))
        if self.anticipation:
            ours.append(AnticipationTraining())
        if self.utility_enabled:
            ours.append(UtilityInference())
        return CallbackList(ours + user)

    # ----------------------------------------------------------------- persistence
    def save(self, path: Any, exclude: Any = None, include: Any = None) -> None:
        """SB3's save; a file path is written atomically (a temporary file, then renamed)."""
        if self.human_learner is not None:
            self.human_timesteps = self.human_learner.num_timesteps
        if isinstance(path, (str, Path)):
            save_atomically(lambda temporary: super(HumanAwarePPO, self).save(temporary, exclude, include), path)
        else:
            super().save(path, exclude, include)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "anticipation_model", "anticipation_optimizer", "utility", "human_learner"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        if self.anticipation:
            state_dicts += ["anticipation_model", "anticipation_optimizer"]
        state_dicts.append("utility")
        if self.human_learner is not None:
            state_dicts += ["human_learner.policy", "human_learner.policy.optimizer"]
        return state_dicts, variables


def _flatten(callbacks: list[BaseCallback]) -> list[BaseCallback]:
    flat: list[BaseCallback] = []
    for callback in callbacks:
        flat.extend(_flatten(callback.callbacks) if isinstance(callback, CallbackList) else [callback])
    return flat


def _is_two_agent(env: gym.Env) -> bool:
    return isinstance(env.observation_space, spaces.Dict) and set(env.observation_space.spaces) == {"robot", "human"}


def _human_in_the_loop_env(
    env: GymEnv | str | None, n_envs: int, vec_env_cls: type[DummyVecEnv | SubprocVecEnv] | None,
    env_kwargs: dict[str, Any], human: str, reward_mode: str, seed: int | None,
) -> GymEnv | None:
    """Make or wrap the env so that it is (a VecEnv of) HumanInTheLoop, with the person batched above the VecEnv;
    leave wrapped envs alone."""
    if isinstance(env, str):
        return make_human_vec_env(env, n_envs, human, reward_mode, env_kwargs=env_kwargs, seed=seed, vec_env_cls=vec_env_cls)
    if isinstance(env, gym.Env) and _is_two_agent(env):
        wrapped = Monitor(HumanInTheLoop(env, human=BATCHED, reward_mode=reward_mode), info_keywords=EPISODE_METRIC_KEYS)
        return BatchedHuman(DummyVecEnv([lambda: wrapped]), human)
    return env


