"""Human-aware assistive robot learning on Stable-Baselines3."""
from pathlib import Path

import humanaware_envs  # noqa: F401  (registers the env ids)

from sb3_humanaware.callbacks import HUMAN_PPO_KWARGS, HUMAN_ROLLOUT_STEPS, HumanCoTraining
from sb3_humanaware.human import (
    HUMAN_CHOICES,
    HUMAN_POLICY_KWARGS,
    CoTrainedHuman,
    FrozenHuman,
    HumanActorCriticPolicy,
    HumanPolicy,
    HumanTransition,
    ScriptedHuman,
    StillHuman,
    make_human,
)
from sb3_humanaware.anticipation import AnticipationTraining, MotionPredictor, make_predictor
from sb3_humanaware.callbacks import EpisodeMetrics
from sb3_humanaware.features import AnticipationExtractor
from sb3_humanaware.layout import TASK_JOINTS, ObservationLayout, TaskJoints, task_joints
from sb3_humanaware.maddpg import MADDPG
from sb3_humanaware.policies import HumanAwareActorCriticPolicy
from sb3_humanaware.ppo import HumanAwarePPO
from sb3_humanaware.oracle import PreferenceOracle
from sb3_humanaware.utility import PreferencePosterior, SamplerSettings, UtilityInference
from sb3_humanaware.wrappers import (
    EPISODE_METRIC_KEYS,
    REWARD_MODES,
    HumanInTheLoop,
    check_preference_estimate,
    episode_metric_keys,
)

__version__ = (Path(__file__).with_name("version.txt")).read_text().strip()

__all__ = [
    "EPISODE_METRIC_KEYS",
    "HUMAN_CHOICES",
    "HUMAN_POLICY_KWARGS",
    "HUMAN_PPO_KWARGS",
    "HUMAN_ROLLOUT_STEPS",
    "REWARD_MODES",
    "TASK_JOINTS",
    "AnticipationExtractor",
    "AnticipationTraining",
    "CoTrainedHuman",
    "EpisodeMetrics",
    "FrozenHuman",
    "HumanActorCriticPolicy",
    "HumanAwareActorCriticPolicy",
    "HumanAwarePPO",
    "HumanCoTraining",
    "HumanInTheLoop",
    "HumanPolicy",
    "HumanTransition",
    "MADDPG",
    "MotionPredictor",
    "ObservationLayout",
    "PreferenceOracle",
    "PreferencePosterior",
    "SamplerSettings",
    "ScriptedHuman",
    "StillHuman",
    "TaskJoints",
    "UtilityInference",
    "__version__",
    "check_preference_estimate",
    "episode_metric_keys",
    "make_human",
    "make_predictor",
    "task_joints",
]
