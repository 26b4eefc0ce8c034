"""The person's policies: co-trained (an SB3 PPO learner), frozen (a saved policy), scripted, still.

A :class:`HumanPolicy` maps the person's own observation (``obs["human"]`` of the two-agent env)
to an action. :class:`~sb3_humanaware.common.vec_env.BatchedHuman` runs it once per vector step for all envs
of a VecEnv, in the main process (:meth:`HumanPolicy.act_batch`); :class:`~sb3_humanaware.common.human_in_the_loop.HumanInTheLoop`
can also run it inside one env's step (a batch of one). Choose one by name with :func:`make_human`:

- ``"co-trained"``: :class:`CoTrainedHuman`, a copy of a PPO learner's actor and critic. It acts and
  records a :class:`HumanTransition` per step; the learner itself lives in the main process
  (:class:`~sb3_humanaware.common.co_training.HumanCoTraining`) and sends it new parameters.
- ``"frozen:<path>"``: :class:`FrozenHuman`, a PPO policy loaded from a zip file (e.g. one that
  ``HumanCoTraining`` saved).
- ``"scripted"``: :class:`ScriptedHuman`, a deterministic heuristic person.
- ``"still"``: :class:`StillHuman`, zero actions.

Stochastic policies draw each env's noise from that env's ``rng``, which the wrapper passes (seeded from
the episode's seed), never from torch's global generator, so a run is the same under DummyVecEnv and
SubprocVecEnv, and the same whether the person acts batched or per env (up to the float rounding of a
batched matrix product, ~1e-7).
"""
from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np
import torch as th
from gymnasium import spaces
from humanaware_envs.preferences import HIGH_FORCE_THRESHOLD
from stable_baselines3 import PPO
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.common.utils import ConstantSchedule

from sb3_humanaware.common.files import SavedByEarlierVersion, saved_by_this_version
from sb3_humanaware.common.layout import task_joints

#: The human learner's network (the authors' code): separate 64-64 tanh actor and critic, log-std starting at
#: -0.5, and a critic that learns 1e-3 / 3e-4 times faster than the actor (the method's two learning rates).
HUMAN_POLICY_KWARGS: dict[str, Any] = {
    "net_arch": {"pi": [64, 64], "vf": [64, 64]},
    "activation_fn": th.nn.Tanh,
    "log_std_init": -0.5,
    "critic_lr_scale": 1e-3 / 3e-4,
}
HUMAN_CHOICES = ("co-trained", "frozen:<path to a PPO zip>", "scripted", "still")


class HumanTransition(NamedTuple):
    """One step of a co-trained human, as the wrapper puts it into ``info["human_transition"]``.

    :param observation: the human observation the action was chosen on.
    :param action: the sampled (unclipped) action; the env received it clipped to the action bounds.
    :param log_prob: log-probability of ``action`` under the acting policy.
    :param value: the critic's value of ``observation``.
    :param reward: the human's reward for the step (task + true preference).
    :param episode_start: whether ``observation`` is the first of an episode.
    :param done: whether the episode ended with this step (terminated or truncated).
    :param truncated: whether it ended by the time limit and not terminated (then the learner bootstraps
        with the value of ``next_observation``, as SB3 does with ``terminal_observation``).
    :param next_observation: the human observation after the step (the terminal one when done).
    """

    observation: np.ndarray
    action: np.ndarray
    log_prob: float
    value: float
    reward: float
    episode_start: bool
    done: bool
    truncated: bool
    next_observation: np.ndarray


def _scale_learning_rates(optimizer: th.optim.Optimizer, *_: Any) -> None:
    for group in optimizer.param_groups:
        group["lr"] *= group["lr_scale"]


def _unscale_learning_rates(optimizer: th.optim.Optimizer, *_: Any) -> None:
    for group in optimizer.param_groups:
        group["lr"] /= group["lr_scale"]


class HumanActorCriticPolicy(ActorCriticPolicy):
    """SB3's ``ActorCriticPolicy`` whose critic steps with ``critic_lr_scale`` times the learning rate.

    SB3's PPO has one optimiser and one learning rate; the method trains the critic at 1e-3 and the actor
    at 3e-4. The optimiser gets two parameter groups (actor, critic) and step hooks that multiply each
    group's learning rate by its ``lr_scale`` during a step, so PPO's own schedule still sets the base rate.

    :param critic_lr_scale: the critic's learning rate over the actor's (> 0).
    """

    def __init__(self, *args: Any, critic_lr_scale: float = 1.0, **kwargs: Any) -> None:
        if not critic_lr_scale > 0:
            raise ValueError(f"critic_lr_scale must be > 0, got {critic_lr_scale}")
        self.critic_lr_scale = critic_lr_scale
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        critic_modules = [self.mlp_extractor.value_net, self.value_net]
        if not self.share_features_extractor:
            critic_modules.append(self.vf_features_extractor)
        critic = {id(p) for module in critic_modules for p in module.parameters()}
        groups = [
            {"params": [p for p in self.parameters() if id(p) not in critic], "lr_scale": 1.0},
            {"params": [p for p in self.parameters() if id(p) in critic], "lr_scale": self.critic_lr_scale},
        ]
        self.optimizer = self.optimizer_class(groups, lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]
        self.optimizer.register_step_pre_hook(_scale_learning_rates)
        self.optimizer.register_step_post_hook(_unscale_learning_rates)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "critic_lr_scale": self.critic_lr_scale}


class HumanPolicy(ABC):
    """The person's policy, from its own observation to its action.

    :param action_space: the human's action space (a Box).
    :param observation_space: the human's observation space, or None if the policy accepts any.
    """

    def __init__(self, action_space: spaces.Box, observation_space: spaces.Box | None = None) -> None:
        self.action_space = action_space
        self.observation_space = observation_space

    @abstractmethod
    def act(self, observation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Choose an action.

        :param observation: the human observation of the current step.
        :param rng: the source of any randomness (owned and seeded by the wrapper).
        :return: the action; values outside the action bounds are clipped by the wrapper.
        """

    def act_batch(self, observations: np.ndarray, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        """Choose the actions of several envs at once (by default one :meth:`act` per env).

        :param observations: the human observations, one row per env.
        :param rngs: each env's source of randomness.
        :return: the actions, one row per env.
        """
        return np.stack([self.act(observation, rng) for observation, rng in zip(observations, rngs, strict=True)])

    def check_spaces(self, observation_space: spaces.Box, action_space: spaces.Box) -> None:
        """Raise ``ValueError`` unless this policy fits an env's human spaces."""
        if self.action_space.shape != action_space.shape:
            raise ValueError(
                f"{type(self).__name__} acts with shape {self.action_space.shape}, the env's human "
                f"action space has shape {action_space.shape}"
            )
        if self.observation_space is not None and self.observation_space.shape != observation_space.shape:
            raise ValueError(
                f"{type(self).__name__} observes shape {self.observation_space.shape}, the env's human "
                f"observation space has shape {observation_space.shape}"
            )


class StillHuman(HumanPolicy):
    """A person who does not move: zero actions (the joints hold their targets)."""

    def act(self, observation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return np.zeros(self.action_space.shape, dtype=np.float32)


# Feeding/Drinking human observation, in the person's chest frame: tool position 0:3, tool orientation 3:7,
# tool minus mouth 7:10, head joints 10:14 (neck, head x, head y, head z), head position 14:17,
# head orientation 17:21, force of the robot body on the person 21, force of the tool on the person 22.
_TOOL_TO_MOUTH = slice(7, 10)
_FORCES = slice(21, 23)
_NECK, _PITCH, _YAW = 0, 1, 3  # head x > 0 lowers the mouth; head z > 0 moves it towards +x


class ScriptedHuman(HumanPolicy):
    """A deterministic heuristic person, working from the human observation only.

    Feeding and Drinking: the neck and head roll stay still; the head turns slightly towards the tool
    (yaw and pitch move the mouth along the tool-minus-mouth offset, at most ``TURN_ACTION`` per step and
    never beyond ``MAX_TURN`` from straight); when the contact force on the person reaches
    ``HIGH_FORCE_THRESHOLD`` (10 N) it flinches: the head turns away at full speed and the neck pulls back.
    Bed Bathing: the arm stays still (zero actions).

    :param task: the env's task (``feeding``, ``drinking`` or ``bed_bathing``).
    :param action_space: the human's action space.
    """

    TURN_GAIN = 10.0  # action per metre of tool-mouth offset
    TURN_ACTION = 0.3
    MAX_TURN = np.deg2rad(15.0)
    FLINCH_ACTION = 1.0

    def __init__(self, task: str, action_space: spaces.Box) -> None:
        super().__init__(action_space)
        self.task = task
        self._joints = task_joints(task).human

    def act(self, observation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        action = np.zeros(self.action_space.shape, dtype=np.float32)
        if self.task == "bed_bathing":
            return action
        offset = observation[_TOOL_TO_MOUTH]
        # moving each joint positively moves the mouth by +x (yaw) and -z (pitch)
        towards = np.array([offset[0], -offset[2]])
        turn = [_YAW, _PITCH]
        if observation[_FORCES].sum() >= HIGH_FORCE_THRESHOLD:
            action[turn] = -self.FLINCH_ACTION * np.sign(towards)
            action[_NECK] = -self.FLINCH_ACTION
            return action
        push = np.clip(self.TURN_GAIN * towards, -self.TURN_ACTION, self.TURN_ACTION)
        angles = observation[self._joints][turn]
        push[(np.abs(angles) >= self.MAX_TURN) & (np.sign(push) == np.sign(angles))] = 0.0
        action[turn] = push
        return action


class PolicyHuman(HumanPolicy):
    """A person acting with an SB3 actor-critic policy with a diagonal Gaussian action distribution.

    :param policy: the policy (kept in evaluation mode, on the CPU).
    :param deterministic: act with the distribution's mean instead of sampling.
    """

    def __init__(self, policy: ActorCriticPolicy, deterministic: bool = False) -> None:
        if not isinstance(policy.action_dist, DiagGaussianDistribution):
            raise ValueError(
                f"a human policy needs a diagonal Gaussian action distribution (PPO/A2C on a Box, no gSDE), "
                f"got {type(policy.action_dist).__name__}"
            )
        super().__init__(policy.action_space, policy.observation_space)  # type: ignore[arg-type]
        self.policy = policy.to("cpu")
        self.policy.set_training_mode(False)
        self.deterministic = deterministic

    @th.no_grad()
    def _gaussian(self, observations: np.ndarray) -> tuple[th.Tensor, np.ndarray, np.ndarray]:
        """The observations as a tensor, and the mean and standard deviation of the action distribution at each."""
        tensor = th.as_tensor(np.asarray(observations, dtype=np.float32))
        normal = self.policy.get_distribution(tensor).distribution  # type: ignore[attr-defined]
        return tensor, normal.mean.numpy(), normal.stddev.numpy()

    def _sample(self, mean: np.ndarray, std: np.ndarray, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        if self.deterministic:
            return mean
        noise = np.stack([rng.standard_normal(mean.shape[1:]) for rng in rngs])
        return (mean + std * noise).astype(np.float32)

    def act_batch(self, observations: np.ndarray, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        _, mean, std = self._gaussian(observations)
        return self._sample(mean, std, rngs)

    def act(self, observation: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return self.act_batch(np.asarray(observation)[None], [rng])[0]


class FrozenHuman(PolicyHuman):
    """A saved human policy that no longer learns: the policy of a PPO zip file.

    :param path: the zip (``.zip`` may be left out, as in SB3), e.g. the ``human.zip`` that
        :class:`~sb3_humanaware.common.co_training.HumanCoTraining` saves.
    :param deterministic: act with the mean action; by default actions are sampled, as in the paper's evaluation.
    """

    def __init__(self, path: str | Path, deterministic: bool = False) -> None:
        path = Path(path)
        if not path.is_file() and not path.with_name(path.name + ".zip").is_file():
            raise FileNotFoundError(f"frozen human policy file not found: {path}")
        try:
            with saved_by_this_version(path):
                model = PPO.load(path, device="cpu")
        except SavedByEarlierVersion:
            raise
        except Exception as error:  # SB3 raises many types for a bad zip
            raise ValueError(f"could not load a PPO human policy from {path}: {error}") from error
        super().__init__(model.policy, deterministic)
        self.path = path


class CoTrainedHuman(PolicyHuman):
    """The acting copy of a co-trained human: a PPO actor-critic whose parameters come from the learner.

    It samples actions, records their log-probabilities and values (:meth:`decide`), and is updated with
    :meth:`set_parameters` by :class:`~sb3_humanaware.common.co_training.HumanCoTraining`. Until the first update
    it acts with an untrained policy and warns once.

    :param observation_space: the human's observation space.
    :param action_space: the human's action space.
    :param policy_kwargs: keyword arguments of the :class:`HumanActorCriticPolicy` (default
        :data:`HUMAN_POLICY_KWARGS`); the learner is built with the same ones.
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        policy_kwargs: Mapping[str, Any] | None = None,
    ) -> None:
        self.policy_kwargs = dict(HUMAN_POLICY_KWARGS if policy_kwargs is None else policy_kwargs)
        with th.random.fork_rng(devices=[]):  # the initial weights are replaced anyway: leave torch's RNG alone
            policy = HumanActorCriticPolicy(observation_space, action_space, ConstantSchedule(0.0), **self.policy_kwargs)
        super().__init__(policy)
        self.synced = False
        self._warned = False

    def decide(
        self, observations: np.ndarray, rngs: Sequence[np.random.Generator]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sample the actions of several envs with one forward pass, and score them.

        :param observations: the human observations, one row per env.
        :param rngs: each env's source of randomness.
        :return: (unclipped actions, their log-probabilities, the values of ``observations``), one row per env.
        """
        if not self.synced and not self._warned:
            warnings.warn(
                "the co-trained human acts with its untrained initial policy: no HumanCoTraining callback has "
                "sent it parameters (pass callback=HumanCoTraining() to learn(), or use a frozen/scripted human)",
                stacklevel=2,
            )
            self._warned = True
        tensor, mean, std = self._gaussian(observations)
        actions = self._sample(mean, std, rngs)
        # the diagonal Gaussian log-density, in closed form (torch.distributions is slow for small batches)
        log_probs = np.sum(-0.5 * ((actions - mean) / std) ** 2 - np.log(std) - 0.5 * np.log(2 * np.pi), axis=1)
        with th.no_grad():
            values = self.policy.predict_values(tensor)[:, 0].numpy()
        return actions, log_probs, values

    def set_parameters(self, parameters: Mapping[str, np.ndarray]) -> None:
        """Load the learner's parameters (a state dict of numpy arrays)."""
        self.policy.load_state_dict({name: th.as_tensor(value) for name, value in parameters.items()})
        self.synced = True

    def learner_spec(self) -> dict[str, Any]:
        """What the learner needs to build a matching PPO: the policy class, the spaces and the policy kwargs."""
        return {
            "policy_class": HumanActorCriticPolicy,
            "observation_space": self.observation_space,
            "action_space": self.action_space,
            "policy_kwargs": self.policy_kwargs,
        }


def make_human(
    human: str | HumanPolicy,
    task: str,
    observation_space: spaces.Box,
    action_space: spaces.Box,
) -> HumanPolicy:
    """Resolve a human by name (see :data:`HUMAN_CHOICES`), or check a given policy against the spaces.

    :param human: ``"co-trained"``, ``"frozen:<path>"``, ``"scripted"``, ``"still"`` or a :class:`HumanPolicy`.
    :param task: the env's task (for the scripted person).
    :param observation_space: the env's human observation space.
    :param action_space: the env's human action space.
    :return: the policy.
    """
    if isinstance(human, HumanPolicy):
        policy = human
    elif not isinstance(human, str):
        raise TypeError(f"human must be a name or a HumanPolicy, got {type(human).__name__}")
    elif human == "co-trained":
        policy = CoTrainedHuman(observation_space, action_space)
    elif human.startswith("frozen:"):
        policy = FrozenHuman(human.removeprefix("frozen:"))
    elif human == "scripted":
        policy = ScriptedHuman(task, action_space)
    elif human == "still":
        policy = StillHuman(action_space)
    else:
        raise ValueError(f"unknown human {human!r}; valid choices: {list(HUMAN_CHOICES)} or a HumanPolicy")
    policy.check_spaces(observation_space, action_space)
    return policy
