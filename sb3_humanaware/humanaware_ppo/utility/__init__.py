"""The utility module: infer the person's preference weights from interaction (and answers) and serve them."""
from sb3_humanaware.humanaware_ppo.utility.evidence import (
    Evidence,
    episode_record,
    replay_record,
    synthetic_demonstrations,
)
from sb3_humanaware.humanaware_ppo.utility.posterior import InferenceReport, PreferencePosterior, Shaping
from sb3_humanaware.humanaware_ppo.utility.queries import ask_queries, query_information
from sb3_humanaware.humanaware_ppo.utility.sampler import SamplerSettings, sample_posterior
from sb3_humanaware.humanaware_ppo.utility.update import UtilityUpdate

__all__ = [
    "Evidence", "InferenceReport", "PreferencePosterior", "SamplerSettings", "Shaping", "UtilityUpdate",
    "ask_queries", "episode_record", "query_information", "replay_record", "sample_posterior",
    "synthetic_demonstrations",
]
