"""The person's co-training: an SB3 PPO learner for a ``human="co-trained"`` person, fed from the robot's rollouts.

:class:`HumanCoTraining` co-trains a ``human="co-trained"`` person with SB3's PPO while any robot
algorithm (PPO, TD3, ...) collects its own rollouts. Who calls what, per vector step::

    robot algorithm ──step──> BatchedHuman (main process; or HumanInTheLoop in each env, the person inside it)
                                CoTrainedHuman.decide(h_obs of all envs) -> actions, log-probs, values
                              VecEnv ──> HumanInTheLoop (each worker): two-agent env.step
                                infos[i]["human_transition"] = HumanTransition(...)
    HumanCoTraining._on_step (main process) reads self.locals["infos"]
        -> human PPO's RolloutBuffer.add (reward + γ·V(terminal obs) at a time-limit truncation,
           V from the learner, whose parameters are the ones the person acts with until the next update)
        -> buffer full: compute_returns_and_advantage, human PPO's own train() at the robot's training
           progress (its learning-rate schedule follows the robot's), "human/*" scalars
           into the robot's logger, push_human_parameters(numpy state dict) to the BatchedHuman
           (or to every env's copy), save
"""
from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.common.utils import FloatSchedule, LinearSchedule
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_humanaware.common.files import save_atomically, saved_by_this_version
from sb3_humanaware.common.humans import HumanTransition
from sb3_humanaware.common.vec_env import human_learner_spec, push_human_parameters

#: Transitions per human update, over all envs (the method's 4000-step epochs).
HUMAN_ROLLOUT_STEPS = 4000
#: The human learner's PPO settings (the authors' code) in SB3 terms: 80 full-batch epochs, KL early stop at
#: 1.5·target_kl (as Spinning Up), actor lr 3e-4 (the critic's 1e-3 comes from the policy's
#: ``critic_lr_scale``). Deviation from the method: the KL early stop ends the critic's epochs too
#: (SB3 has one loss); SB3's orthogonal initialisation instead of PyTorch's default.
HUMAN_PPO_KWARGS: dict[str, Any] = {
    "learning_rate": 3e-4,
    "n_epochs": 80,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "target_kl": 0.01,
    "max_grad_norm": float("inf"),  # the method clips no gradients
    "normalize_advantage": True,
}


def learning_rate_schedule(value: float | str) -> Schedule:
    """The person's learning rate as a schedule of the robot's training progress.

    :param value: a number (constant), or ``"lin_<number>"`` (rl-zoo's notation): from that number down to 0
        at the end of the robot's training, as the robot's own ``learning_rate: lin_<number>``.
    :return: a function of the progress remaining (1 at the start, 0 at the end).
    """
    if isinstance(value, str):
        kind, _, number = value.partition("_")
        try:
            start = float(number)
        except ValueError:
            start = -1.0
        if kind != "lin" or not start >= 0:
            raise ValueError(f"the person's learning rate must be a number >= 0 or 'lin_<number>' (annealed "
                             f"linearly to 0 over the robot's training), got {value!r}")
        return LinearSchedule(start, 0.0, 1.0)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
        raise ValueError(f"the person's learning rate must be a number >= 0 or 'lin_<number>', got {value!r}")
    return FloatSchedule(float(value))


class _SpacesOnlyEnv(gym.Env):
    """Stands in for the human's env so that SB3 can build a PPO on the human's spaces; it is never stepped."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space) -> None:
        self.observation_space = observation_space
        self.action_space = action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        raise RuntimeError("the human learner's placeholder env cannot be reset: its data comes from HumanCoTraining")

    def step(self, action):
        raise RuntimeError("the human learner's placeholder env cannot be stepped: its data comes from HumanCoTraining")


def placeholder_env(spec: dict[str, Any], n_envs: int) -> VecEnv:
    """A VecEnv of ``n_envs`` envs with a learner spec's spaces that cannot step: to build the human learner's PPO."""
    return DummyVecEnv([lambda: _SpacesOnlyEnv(spec["observation_space"], spec["action_space"])] * n_envs)


class HumanCoTraining(BaseCallback):
    """Co-train the person (``BatchedHuman(venv, human="co-trained")``, or ``HumanInTheLoop(..., human="co-trained")``
    in every env) with PPO from the robot's rollouts.

    The human learner is an SB3 ``PPO`` in the main process, fed from ``info["human_transition"]`` of
    every training env; it trains with its own ``train()`` whenever its buffer is full (every ``n_steps``
    steps per env), then sends its parameters to the acting person (and to ``sync_envs``' person, e.g. an eval env's).
    It logs ``human/ep_rew_mean`` (mean human return of the last 100 episodes), ``human/timesteps`` and
    PPO's ``train/*`` scalars as ``human/*`` through the robot model's logger.

    Saving and resuming: with ``save_path`` the learner is saved there (a PPO zip) after every update and
    at the end of training; ``load_path`` resumes from such a zip (its hyperparameters are kept, as
    ``PPO.load`` does). A saved human also serves as ``human="frozen:<path>"``. Typical layout: the robot
    in ``run/robot.zip``, the human in ``run/human.zip``.

    :param n_steps: steps per env between updates; default ``HUMAN_ROLLOUT_STEPS // n_envs``.
    :param batch_size: minibatch size; default the whole buffer (full-batch, as the method).
    :param ppo_kwargs: overrides of :data:`HUMAN_PPO_KWARGS`.
    :param learning_rate: the person's learning rate (see :func:`learning_rate_schedule`: a number, or
        ``"lin_<number>"`` to anneal it with the robot's training progress); default ``ppo_kwargs``' (3e-4),
        or, resuming, the saved learner's.
    :param seed: seed of the learner's initial weights; default the robot model's seed. Torch's global
        RNG is left as it was.
    :param load_path: a human learner zip to resume from.
    :param save_path: where to save the learner.
    :param human_model: an already built learner to train (HumanAwarePPO passes the one it owns and saves);
        default: build one from the training envs' spaces.
    :param sync_envs: more VecEnvs whose co-trained human should act with the learner's parameters.
    :param verbose: SB3 verbosity.
    """

    def __init__(
        self,
        n_steps: int | None = None,
        batch_size: int | None = None,
        ppo_kwargs: dict[str, Any] | None = None,
        learning_rate: float | str | None = None,
        seed: int | None = None,
        load_path: str | Path | None = None,
        save_path: str | Path | None = None,
        human_model: PPO | None = None,
        sync_envs: Sequence[VecEnv] = (),
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.n_steps = n_steps
        self.batch_size = batch_size
        self.ppo_kwargs = {**HUMAN_PPO_KWARGS, **(ppo_kwargs or {})}
        self.learning_rate = None if learning_rate is None else learning_rate_schedule(learning_rate)
        if self.learning_rate is not None:
            self.ppo_kwargs["learning_rate"] = self.learning_rate
        self.seed = seed
        self.load_path = Path(load_path) if load_path is not None else None
        self.save_path = Path(save_path) if save_path is not None else None
        self.sync_envs = tuple(sync_envs)
        self.human_model = human_model
        self.episode_rewards: deque[float] = deque(maxlen=100)

    # ----------------------------------------------------------------- hooks
    def _init_callback(self) -> None:
        if self.human_model is not None:  # a further learn() call continues with the same learner
            return
        spec = self._learner_spec()
        placeholder = placeholder_env(spec, self.training_env.num_envs)
        if self.load_path is not None:
            if not self.load_path.is_file():
                raise FileNotFoundError(f"human learner file not found: {self.load_path}")
            with saved_by_this_version(self.load_path):
                self.human_model = PPO.load(self.load_path, env=placeholder, device="cpu")
            if self.learning_rate is not None:
                self.human_model.learning_rate = self.learning_rate
                self.human_model._setup_lr_schedule()
        else:
            n_steps = self.n_steps or max(HUMAN_ROLLOUT_STEPS // placeholder.num_envs, 1)
            batch_size = self.batch_size or n_steps * placeholder.num_envs
            seed = self.seed if self.seed is not None else self.model.seed
            with th.random.fork_rng(devices=[]):
                if seed is not None:
                    th.manual_seed(seed)
                self.human_model = PPO(
                    spec["policy_class"], placeholder, n_steps=n_steps, batch_size=batch_size,
                    policy_kwargs=spec["policy_kwargs"], device="cpu", **self.ppo_kwargs,
                )
        self.human_model.set_logger(Logger(folder=None, output_formats=[]))

    def _on_training_start(self) -> None:
        self._push_parameters()

    def _on_step(self) -> bool:
        assert self.human_model is not None
        infos = self.locals["infos"]
        if any("human_transition" not in info for info in infos):
            raise RuntimeError("a training env step carries no info['human_transition']: is its human co-trained?")
        batch: list[HumanTransition] = [info["human_transition"] for info in infos]
        self._add(batch)
        for info in infos:
            if "episode_human_reward" in info:
                self.episode_rewards.append(info["episode_human_reward"])
                self.logger.record("human/ep_rew_mean", float(np.mean(self.episode_rewards)))
        if self.human_model.rollout_buffer.full:
            self._update(batch)
        return True

    def _on_training_end(self) -> None:
        if self.save_path is not None:
            self.save(self.save_path)

    # ----------------------------------------------------------------- pieces
    def save(self, path: str | Path) -> None:
        """Save the human learner (a PPO zip, loadable with ``load_path=`` or ``human="frozen:<path>"``)."""
        assert self.human_model is not None, "the human learner is built when training starts"
        save_atomically(self.human_model.save, path)

    def _learner_spec(self) -> dict[str, Any]:
        spec = human_learner_spec(self.training_env)
        if spec is None:
            raise ValueError("HumanCoTraining needs a co-trained person: BatchedHuman(venv, human='co-trained') or "
                             "human='co-trained' in every training env's HumanInTheLoop")
        return spec

    def _add(self, batch: list[HumanTransition]) -> None:
        """One transition per env into the human's RolloutBuffer; truncations bootstrap as SB3 does."""
        assert self.human_model is not None
        rewards = np.asarray([t.reward for t in batch], dtype=np.float32)
        truncated = [i for i, t in enumerate(batch) if t.truncated]
        if truncated:
            rewards[truncated] += self.human_model.gamma * self._values([batch[i].next_observation for i in truncated])
        self.human_model.rollout_buffer.add(
            np.stack([t.observation for t in batch]),
            np.stack([t.action for t in batch]),
            rewards,
            np.asarray([t.episode_start for t in batch], dtype=np.float32),
            th.as_tensor([t.value for t in batch]),
            th.as_tensor([t.log_prob for t in batch]),
        )
        self.human_model.num_timesteps += len(batch)

    def _update(self, last: list[HumanTransition]) -> None:
        """Train on the full buffer, log, send the new parameters out, save."""
        assert self.human_model is not None
        buffer = self.human_model.rollout_buffer
        last_values = th.as_tensor(self._values([t.next_observation for t in last]))
        buffer.compute_returns_and_advantage(last_values=last_values, dones=np.asarray([t.done for t in last]))
        self.human_model._current_progress_remaining = self.model._current_progress_remaining  # its schedule's clock
        self.human_model.train()
        self.human_model.policy.set_training_mode(False)
        buffer.reset()
        human_logger = self.human_model.logger
        for key, value in human_logger.name_to_value.items():
            self.logger.record(key.replace("train/", "human/", 1), value)
        human_logger.dump()  # no outputs: just clears the values
        self.logger.record("human/timesteps", self.human_model.num_timesteps)
        self._push_parameters()
        if self.save_path is not None:
            self.save(self.save_path)

    def _values(self, observations: list[np.ndarray]) -> np.ndarray:
        """The learner's critic on human observations (its parameters are the ones the envs act with)."""
        assert self.human_model is not None
        with th.no_grad():
            values = self.human_model.policy.predict_values(th.as_tensor(np.stack(observations), dtype=th.float32))
        return values.numpy().ravel()

    def _push_parameters(self) -> None:
        assert self.human_model is not None
        parameters = {name: tensor.detach().cpu().numpy() for name, tensor in self.human_model.policy.state_dict().items()}
        for env in (self.training_env, *self.sync_envs):
            push_human_parameters(env, parameters)
