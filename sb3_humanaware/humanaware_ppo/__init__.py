"""HumanAwarePPO: PPO with an anticipation module and a utility module (Qin et al., RA-L 2025), done soundly."""
from sb3_humanaware.humanaware_ppo.humanaware_ppo import HumanAwarePPO
from sb3_humanaware.humanaware_ppo.policies import AnticipationExtractor, HumanAwareActorCriticPolicy, MlpPolicy
from sb3_humanaware.humanaware_ppo.settings import AnticipationSettings, UtilitySettings

__all__ = ["AnticipationExtractor", "AnticipationSettings", "HumanAwareActorCriticPolicy", "HumanAwarePPO", "MlpPolicy",
           "UtilitySettings"]
