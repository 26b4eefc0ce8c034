"""HumanAwarePPO's policy: SB3's actor-critic whose features extractor feeds it the anticipated human joints.

:class:`AnticipationExtractor` reads the flat observation of
:class:`~sb3_humanaware.common.human_in_the_loop.HumanInTheLoop` (robot obs | history | step) and returns
``[robot obs | the person's joints, f frames ahead]``, the paper's policy input (25 + 4 in Feeding). f follows
the foresight setting (:func:`~sb3_humanaware.humanaware_ppo.anticipation.foresight_rows`); ``foresight=0``
appends the person's current true joints instead (the ablation that isolates what the prediction adds);
``anticipation=False`` gives the robot observation alone (the baselines' input).

The predictor is owned by :class:`~sb3_humanaware.HumanAwarePPO` and handed in with
:meth:`AnticipationExtractor.attach_predictor`; the extractor keeps a plain reference, so the predictor is
not a submodule: SB3's orthogonal init, PPO's optimiser and PPO's gradients never touch it (it runs under
``no_grad``), and it is saved on its own.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from sb3_humanaware.common.layout import ObservationLayout
from sb3_humanaware.humanaware_ppo.anticipation import MotionPredictor, foresight_rows
from sb3_humanaware.humanaware_ppo.settings import HORIZON, check_foresight


class AnticipationExtractor(BaseFeaturesExtractor):
    """``[robot obs | predicted human joints at the foresight]`` from the flat human-in-the-loop observation.

    :param observation_space: the flat Box of ``HumanInTheLoop``.
    :param robot_obs_size: R, the two-agent env's robot observation size.
    :param n_robot_joints: robot joints per history frame.
    :param n_human_joints: human joints per history frame.
    :param history_length: frames in the history.
    :param episode_steps: T, to turn the step entry back into the episode step.
    :param anticipation: append the person's joints (predicted or current); False: robot obs only.
    :param foresight: ``"dynamic"``, a fixed number of frames ahead (1 … horizon), or 0 for the current joints.
    :param horizon: frames the predictor outputs.
    """

    def __init__(
        self,
        observation_space: gym.spaces.Box,
        robot_obs_size: int,
        n_robot_joints: int,
        n_human_joints: int,
        history_length: int,
        episode_steps: int,
        anticipation: bool = True,
        foresight: str | int = "dynamic",
        horizon: int = HORIZON,
    ) -> None:
        self.layout = ObservationLayout(robot_obs_size, n_robot_joints, n_human_joints, history_length)
        if observation_space.shape != (self.layout.size,):
            raise ValueError(
                f"AnticipationExtractor expects the flat HumanInTheLoop observation of size {self.layout.size} "
                f"(robot {robot_obs_size} + {history_length} frames × {self.layout.frame_size} + step), "
                f"got shape {observation_space.shape}"
            )
        super().__init__(observation_space, robot_obs_size + (n_human_joints if anticipation else 0))
        self.anticipation = anticipation
        self.foresight = check_foresight(foresight, horizon)
        self.episode_steps = episode_steps
        self.horizon = horizon
        self._predictor: MotionPredictor | None = None
        # the predicted row to read at each episode step 0 … T (a lookup: this runs at every env step)
        self.register_buffer("rows", foresight_rows(th.arange(episode_steps + 1), self.foresight or 1, horizon),
                             persistent=False)

    def attach_predictor(self, predictor: MotionPredictor) -> None:
        """Use ``predictor`` (kept as a plain reference, not a submodule)."""
        object.__setattr__(self, "_predictor", predictor)

    @property
    def uses_predictor(self) -> bool:
        return self.anticipation and self.foresight != 0

    def forward(self, observations: th.Tensor) -> th.Tensor:
        robot = observations[:, self.layout.robot]
        if not self.anticipation:
            return robot
        frames = self.layout.history_frames(observations)
        if self.foresight == 0:
            return th.cat([robot, frames[:, -1, self.layout.frame_human]], dim=1)
        if self._predictor is None:
            raise RuntimeError("AnticipationExtractor has no predictor: HumanAwarePPO attaches one in _setup_model")
        steps = (observations[:, self.layout.step] * self.episode_steps).round_().long().clamp_(0, self.episode_steps)
        # acting (grad already off, as in SB3's rollouts and predict) runs the predictor in inference mode, ~10 % faster
        with th.no_grad() if th.is_grad_enabled() else th.inference_mode():
            predicted = self._predictor(frames)  # (batch, horizon, n_human)
        ahead = predicted.gather(1, self.rows[steps][:, :, None].expand(-1, 1, predicted.shape[2]))
        return th.cat([robot, ahead[:, 0]], dim=1)


class HumanAwareActorCriticPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` whose features extractor defaults to :class:`AnticipationExtractor`.

    Its ``features_extractor_kwargs`` (the observation layout, foresight) are filled in by
    :class:`~sb3_humanaware.HumanAwarePPO` from the env.
    """

    def __init__(self, *args: Any, features_extractor_class: type = AnticipationExtractor, **kwargs: Any) -> None:
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)

    def attach_predictor(self, predictor: MotionPredictor) -> None:
        """Hand the predictor to every anticipation extractor of the policy (shared or separate)."""
        for extractor in (self.features_extractor, self.pi_features_extractor, self.vf_features_extractor):
            if isinstance(extractor, AnticipationExtractor):
                extractor.attach_predictor(predictor)


MlpPolicy = HumanAwareActorCriticPolicy
