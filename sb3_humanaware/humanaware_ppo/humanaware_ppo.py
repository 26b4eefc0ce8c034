"""HumanAwarePPO: PPO with an anticipation module and a utility module (Qin et al., RA-L 2025), done soundly.

One iteration, as :meth:`HumanAwarePPO.train` runs it after SB3 has collected a rollout::

    rollout     BatchedHuman (the person, batched over the envs) over HumanInTheLoop envs, reward task + gate·ŵ·φ;
                the policy sees [robot obs | predictor(joint history) at the foresight]; every step's infos go
                to the utility module (_update_info_buffer: each env's episode record, the robot's actions)
    1. PPO      SB3's PPO update on the rollout
    2. predict  after rollout 1 and then every anticipation interval, refit the predictor on windows cut from the
                latest rollouts (labels are later observations in the buffer, never PPO's input)
    3. utility  every utility interval: one round of evidence (paired replays and/or answered queries) into
                the one posterior; then the shaping weights and the success gate go to the envs

The person's co-training and the episode metrics are callbacks, as they are for the PPO and TD3 baselines.
Everything ``predict()`` needs is in the policy (the extractor holds the predictor) and the env wrapper (the
history), so ``EvalCallback``, ``evaluate_policy`` and rl-zoo's ``enjoy`` work unchanged.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from sb3_humanaware.common.co_training import (
    HUMAN_PPO_KWARGS,
    HUMAN_ROLLOUT_STEPS,
    HumanCoTraining,
    learning_rate_schedule,
    placeholder_env,
)
from sb3_humanaware.common.episode_metrics import EpisodeMetrics
from sb3_humanaware.common.files import save_atomically, saved_by_this_version
from sb3_humanaware.common.normalization import RobotVecNormalize
from sb3_humanaware.common.vec_env import human_in_the_loop_venv, human_learner_spec
from sb3_humanaware.humanaware_ppo.anticipation import FitReport, PredictorTraining, make_predictor
from sb3_humanaware.humanaware_ppo.policies import HumanAwareActorCriticPolicy
from sb3_humanaware.humanaware_ppo.settings import AnticipationSettings, UtilitySettings
from sb3_humanaware.humanaware_ppo.utility.posterior import PreferencePosterior
from sb3_humanaware.humanaware_ppo.utility.update import UtilityUpdate

SelfHumanAwarePPO = TypeVar("SelfHumanAwarePPO", bound="HumanAwarePPO")

#: The robot policy's network (the authors' code): separate 64-64 tanh actor and critic, log-std starting at -0.5.
ROBOT_POLICY_KWARGS: dict[str, Any] = {
    "net_arch": {"pi": [64, 64], "vf": [64, 64]},
    "activation_fn": th.nn.Tanh,
    "log_std_init": -0.5,
}
#: Steps per rollout over all envs (the authors' 4000-step epochs); ``n_steps`` defaults to this over the envs.
ROLLOUT_STEPS = 4000


class HumanAwarePPO(PPO):
    """Human-aware PPO: PPO whose robot anticipates the person's motion and infers the person's preferences.

    The method of Qin et al., "Learning Human-Aware Robot Policies for Adaptive Assistance" (RA-L 2025,
    arXiv 2412.11913), on SB3's PPO, with the fixes listed in docs/humanaware_ppo.md (no true weights on the
    robot side, a contrastive demonstration likelihood, consistent predictor windows, one posterior over all
    evidence).

    :param policy: ``"MlpPolicy"`` (:class:`HumanAwareActorCriticPolicy`) or a policy class.
    :param env: an env id (e.g. ``"humanaware/FeedingSawyer-v0"``, made with ``env_kwargs``: ``n_envs`` copies in
        ``vec_env_cls``, the person ``human`` batched over them), a two-agent env, a ``HumanInTheLoop`` env, or a
        VecEnv of them (with or without a ``BatchedHuman``). None only when loading.
    :param anticipation: feed the predicted human joints to the policy (False: the robot observation alone).
    :param anticipation_kwargs: the anticipation module's options (:class:`AnticipationSettings`: ``foresight``,
        ``architecture``, ``predictor_kwargs``, ``interval``, ``epochs``, ``learning_rate``, ``batch_size``,
        ``windows``).
    :param utility: add the estimated preference reward (False: the robot is paid the task reward alone).
    :param utility_kwargs: the utility module's options (:class:`UtilitySettings`: ``feedback``, ``interval``,
        ``merge_ratio``, the queries' budgets, the posterior's prior and rationality, the reward term's scale …).
    :param n_envs: envs to make when ``env`` is an id: 2 by default, in SubprocVecEnv workers (the rollout keeps
        its 4000 steps in all).
    :param vec_env_cls: the VecEnv class when ``env`` is an id (default: SubprocVecEnv for more than one env).
    :param env_kwargs: keyword arguments of ``gym.make`` when ``env`` is an id (e.g. ``preference="setting1"``).
    :param human: the person when HumanAwarePPO wraps the env itself (``"co-trained"``, ``"frozen:<path>"``, …).
    :param human_learning_rate: the co-trained person's learning rate: a number, or ``"lin_<number>"`` to anneal it
        with the robot's training progress.
    :param n_steps: steps per env per rollout; default :data:`ROLLOUT_STEPS` over the number of envs.
    The remaining parameters are PPO's.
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
        anticipation_kwargs: dict[str, Any] | None = None,
        utility: bool = True,
        utility_kwargs: dict[str, Any] | None = None,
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
        # every option is checked before any env, worker or file is made
        self.anticipation_settings = AnticipationSettings.from_kwargs(anticipation_kwargs)
        self.utility_settings = UtilitySettings.from_kwargs(utility_kwargs)
        if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
        learning_rate_schedule(human_learning_rate)
        self.anticipation, self.utility = anticipation, utility
        self.anticipation_kwargs = self.anticipation_settings.to_kwargs()
        self.utility_kwargs = self.utility_settings.to_kwargs()
        self.human_learning_rate = human_learning_rate
        reward_mode = "estimated" if utility else "misaligned"
        env = human_in_the_loop_venv(env, n_envs, vec_env_cls, env_kwargs or {}, human, reward_mode, seed)
        if n_steps is None:
            n_steps = max(ROLLOUT_STEPS // (env.num_envs if isinstance(env, VecEnv) else 1), 1)
        super().__init__(
            policy, env, learning_rate=learning_rate, n_steps=n_steps, batch_size=batch_size, n_epochs=n_epochs,
            gamma=gamma, gae_lambda=gae_lambda, clip_range=clip_range, clip_range_vf=clip_range_vf,
            normalize_advantage=normalize_advantage, ent_coef=ent_coef, vf_coef=vf_coef, max_grad_norm=max_grad_norm,
            target_kl=target_kl, stats_window_size=stats_window_size, tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs, verbose=verbose, seed=seed, device=device, _init_setup_model=False,
        )
        self.human_timesteps = 0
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
        allowed = {"estimated"} if self.utility else {"misaligned", "estimated"}
        if not modes <= allowed:
            raise ValueError(f"HumanAwarePPO(utility={self.utility}) needs HumanInTheLoop(reward_mode={reward_mode!r}), "
                             f"got {sorted(modes)}")
        extractor_kwargs = {
            "robot_obs_size": layout.robot_obs_size, "n_robot_joints": layout.n_robot_joints,
            "n_human_joints": layout.n_human_joints, "history_length": layout.history_length,
            "episode_steps": int(env.get_attr("episode_steps", indices=[0])[0] or 1),
            "anticipation": self.anticipation, "foresight": self.anticipation_settings.foresight,
        }
        self.policy_kwargs = {**ROBOT_POLICY_KWARGS, **self.policy_kwargs}
        self.policy_kwargs["features_extractor_kwargs"] = {
            **extractor_kwargs, **self.policy_kwargs.get("features_extractor_kwargs", {})
        }
        self.preference_feature_names = tuple(env.get_attr("feature_names", indices=[0])[0])
        self.human_spec = human_learner_spec(env)

    def _setup_model(self) -> None:
        """PPO's set-up, then the predictor, the posterior and the person's learner."""
        self.anticipation_settings = AnticipationSettings.from_kwargs(self.anticipation_kwargs)
        self.utility_settings = UtilitySettings.from_kwargs(self.utility_kwargs)
        super()._setup_model()
        if not isinstance(self.policy, HumanAwareActorCriticPolicy):
            raise ValueError(f"HumanAwarePPO needs a HumanAwareActorCriticPolicy, got {type(self.policy).__name__}")
        self.predictor = None
        if self.anticipation:
            settings = self.anticipation_settings
            self.predictor = make_predictor(self.policy.features_extractor.layout, settings.architecture,
                                            **settings.predictor_kwargs).to(self.device)
            self.predictor.eval()
            self.predictor_optimizer = th.optim.Adam(self.predictor.parameters(), lr=settings.learning_rate)
            self.policy.attach_predictor(self.predictor)
        self.posterior = PreferencePosterior(
            len(self.preference_feature_names), **_posterior_kwargs(self.utility_settings), seed=self.seed,
        )
        self.utility_update = UtilityUpdate(self.utility_settings, self.posterior, self.preference_feature_names,
                                            self.seed)
        self.human_learner = self._make_human_learner()

    def _make_human_learner(self) -> PPO | None:
        """The co-trained person's own PPO (None for a person who does not learn); saved inside this model."""
        if self.human_spec is None:
            return None
        n_steps = max(HUMAN_ROLLOUT_STEPS // self.n_envs, 1)
        with th.random.fork_rng(devices=[]):
            if self.seed is not None:
                th.manual_seed(self.seed + 1)
            learner = PPO(
                self.human_spec["policy_class"], placeholder_env(self.human_spec, self.n_envs), n_steps=n_steps,
                batch_size=n_steps * self.n_envs, policy_kwargs=self.human_spec["policy_kwargs"], device="cpu",
                **{**HUMAN_PPO_KWARGS, "learning_rate": learning_rate_schedule(self.human_learning_rate)},
            )
        learner.num_timesteps = self.human_timesteps
        learner.set_logger(Logger(folder=None, output_formats=[]))
        return learner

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
        try:
            super().learn(total_timesteps, self._callbacks(callback), log_interval, tb_log_name, reset_num_timesteps,
                          progress_bar)
        finally:
            self.utility_update.close()
        self.logger.dump(step=self.num_timesteps)  # the last iteration's update (SB3 dumps it with the next rollout)
        return self

    def _setup_learn(self, total_timesteps: int, callback: MaybeCallback = None, reset_num_timesteps: bool = True,
                     tb_log_name: str = "run", progress_bar: bool = False) -> tuple[int, BaseCallback]:
        """SB3's set-up; then the predictor's data and the utility module start for this learn() call, and a loaded
        or resumed model's first rollout already sees its estimate."""
        envs_reset = reset_num_timesteps or self._last_obs is None  # (as SB3 decides): every episode starts in this call
        total, callback = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        if self.predictor is not None:
            extractor = self.policy.features_extractor
            self.predictor_training = PredictorTraining(self.predictor, self.predictor_optimizer,
                                                        self.anticipation_settings, extractor.layout,
                                                        extractor.episode_steps, self.seed)
        if self.utility:
            self.utility_update.start(self.env, self, fresh=envs_reset)
            self.utility_update.push_shaping(self.logger)
        return total, callback

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        """SB3's episode statistics; the utility module reads every step's infos too."""
        super()._update_info_buffer(infos, dones)
        if self.utility and dones is not None:
            self.utility_update.observe(infos, dones)

    def train(self) -> None:
        """One iteration after the rollout, in order: PPO's update, the predictor when due, the posterior and the
        robot's reward term when due."""
        rollout = self.num_timesteps // (self.n_steps * self.n_envs)  # rollouts so far, 1 after the first
        if self.predictor is not None and not self.rollout_buffer.generator_ready:  # (before PPO flattens it)
            self.predictor_training.add_rollout(self.rollout_buffer.observations, rollout)
        super().train()
        if self.predictor is not None and self.predictor_training.due(rollout):
            _log_fit(self.logger, self.predictor_training.fit())
        if self.utility:
            if rollout % self.utility_settings.interval == 0:
                self.utility_update.update(self.logger)
            self.utility_update.push_shaping(self.logger)

    def _check_normalization(self) -> None:
        """Refuse a VecNormalize that scales the joint history and the step, which the method reads in their units."""
        normalize = self.get_vec_normalize_env()
        if normalize is not None and normalize.norm_obs and not isinstance(normalize, RobotVecNormalize) \
                and self.policy.features_extractor.layout.has_history:
            raise ValueError(
                "VecNormalize(norm_obs=True) would scale the joint history and the episode step, which HumanAwarePPO's "
                "predictor and features extractor read in their own units: wrap the envs in "
                "sb3_humanaware.common.normalization.RobotVecNormalize (what the zoo's normalize: true does), or pass "
                "norm_obs=False"
            )

    def _callbacks(self, callback: MaybeCallback) -> CallbackList:
        """The episode metrics and the person's co-training first, then the user's callbacks."""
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

    @classmethod
    def load(cls: type[SelfHumanAwarePPO], path: Any, env: GymEnv | None = None, device: th.device | str = "auto",
             custom_objects: dict[str, Any] | None = None, print_system_info: bool = False, force_reset: bool = True,
             **kwargs: Any) -> SelfHumanAwarePPO:
        """SB3's load; a model saved by sb3-humanaware 0.8.0 or earlier is refused with one line that says so."""
        with saved_by_this_version(path):
            return super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "anticipation_settings", "utility_settings", "predictor",
                "predictor_optimizer", "predictor_training", "posterior", "utility_update", "human_learner"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        if self.predictor is not None:
            state_dicts += ["predictor", "predictor_optimizer"]
        state_dicts += ["posterior", "utility_update"]
        if self.human_learner is not None:
            state_dicts += ["human_learner.policy", "human_learner.policy.optimizer"]
        return state_dicts, variables


def _posterior_kwargs(settings: UtilitySettings) -> dict[str, Any]:
    """The posterior's share of the utility module's options."""
    return {"rationality": settings.rationality, "merge": settings.merge, "merge_ratio": settings.merge_ratio,
            "archive_size": settings.archive_size, "evidence_size": settings.evidence_size, "prior": settings.prior}


def _log_fit(logger: Logger, report: FitReport | None) -> None:
    """The predictor's training loss and held-out errors (rad²) beside the constant-velocity and hold baselines."""
    if report is None:
        return
    logger.record("anticipation/train_loss", report.train_loss)
    logger.record("anticipation/val_mse", report.val_mse)
    logger.record("anticipation/val_mse_constant_velocity", report.val_mse_constant_velocity)
    logger.record("anticipation/val_mse_hold_last_frame", report.val_mse_hold_last_frame)
    for horizon, mse in report.val_mse_by_horizon.items():
        logger.record(f"anticipation/val_mse_h{horizon}", mse)
    logger.record("anticipation/windows", report.n_train + report.n_val)


def _flatten(callbacks: list[BaseCallback]) -> list[BaseCallback]:
    flat: list[BaseCallback] = []
    for callback in callbacks:
        flat.extend(_flatten(callback.callbacks) if isinstance(callback, CallbackList) else [callback])
    return flat
