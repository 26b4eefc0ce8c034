"""HumanAwarePPO's policy: SB3's actor-critic with the anticipation features extractor by default."""
from __future__ import annotations

from typing import Any

from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_humanaware.anticipation import MotionPredictor
from sb3_humanaware.features import AnticipationExtractor


class HumanAwareActorCriticPolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` whose features extractor defaults to :class:`AnticipationExtractor`.

    Its ``features_extractor_kwargs`` (the observation layout, foresight) are filled in by
    :class:`~sb3_humanaware.ppo.HumanAwarePPO` from the env.
    """

    def __init__(self, *args: Any, features_extractor_class: type = AnticipationExtractor, **kwargs: Any) -> None:
        super().__init__(*args, features_extractor_class=features_extractor_class, **kwargs)

    def attach_predictor(self, predictor: MotionPredictor) -> None:
        """Hand the predictor to every anticipation extractor of the policy (shared or separate)."""
        for extractor in (self.features_extractor, self.pi_features_extractor, self.vf_features_extractor):
            if isinstance(extractor, AnticipationExtractor):
                extractor.attach_predictor(predictor)


MlpPolicy = HumanAwareActorCriticPolicy
