"""Human-aware assistive robot learning on Stable-Baselines3: what a user imports.

The algorithms (:class:`HumanAwarePPO`, :class:`MADDPG`), the robot's view of a two-agent env
(:class:`HumanInTheLoop`), the vec-env factory and the batched person (:func:`make_human_vec_env`,
:class:`BatchedHuman`), the person's policies and their co-training (:class:`HumanCoTraining`).
Everything else lives in its concept's module (``sb3_humanaware.common``, ``sb3_humanaware.humanaware_ppo``,
``sb3_humanaware.experiments``).
"""
from pathlib import Path

import humanaware_envs  # noqa: F401  (registers the env ids)

from sb3_humanaware.common.co_training import HumanCoTraining
from sb3_humanaware.common.human_in_the_loop import HumanInTheLoop
from sb3_humanaware.common.humans import CoTrainedHuman, FrozenHuman, HumanPolicy, ScriptedHuman, StillHuman, make_human
from sb3_humanaware.common.normalization import RobotVecNormalize
from sb3_humanaware.common.vec_env import BatchedHuman, make_human_vec_env
from sb3_humanaware.humanaware_ppo import HumanAwarePPO
from sb3_humanaware.maddpg import MADDPG

__version__ = (Path(__file__).with_name("version.txt")).read_text().strip()

__all__ = [
    "BatchedHuman",
    "CoTrainedHuman",
    "FrozenHuman",
    "HumanAwarePPO",
    "HumanCoTraining",
    "HumanInTheLoop",
    "HumanPolicy",
    "MADDPG",
    "RobotVecNormalize",
    "ScriptedHuman",
    "StillHuman",
    "__version__",
    "make_human",
    "make_human_vec_env",
]
