"""``HumanInTheLoop``: the robot's single-agent view of a two-agent (robot + person) env.

The robot gets a flat Box observation (so ``PPO("MlpPolicy", env)`` works) and a reward chosen by
``reward_mode``; at episode end ``info`` carries the paper's metrics. The person's policy acts either
inside ``step`` (a single env, or any VecEnv), or, with ``human="batched"``, once per vector step for all
envs in a :class:`~sb3_humanaware.common.vec_env.BatchedHuman` above the VecEnv (the default of ``HumanAwarePPO``
and the shipped configs). Wrap the env *outside* its TimeLimit (as ``gym.make`` returns it) and inside
SB3's Monitor, e.g. ``make_vec_env(factory, monitor_kwargs={"info_keywords": EPISODE_METRIC_KEYS})``.

Data flow per step::

    robot action ──┐
    human policy(human obs) ──> two-agent env.step ──> robot obs ──> [robot obs | history | step/T]
    (here, or batched above)           └── info (task/human reward, features) ──> robot reward, metrics
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import warnings
from typing import Any, Mapping, Sequence, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from humanaware_envs.preferences import PREFERENCE_FEATURES
from stable_baselines3.common.monitor import Monitor

from sb3_humanaware.common.humans import CoTrainedHuman, HumanPolicy, HumanTransition, make_human
from sb3_humanaware.common.layout import ObservationLayout, task_joints

REWARD_MODES = ("misaligned", "coopt", "estimated")
HISTORY_LENGTH = 10
#: ``HumanInTheLoop(human=BATCHED)``: the person acts in a BatchedHuman above the VecEnv, not in the env.
BATCHED = "batched"
_HUMAN_RNG_STREAM = 1  # an episode's human noise comes from SeedSequence([episode seed, 1]): not the env's own RNG
_EPISODE_SEED_STREAM = 2  # the seeds of later episodes come from SeedSequence([seed, 2])


#: Set (to any value) by the training entry points, which always close their workers: there env workers ignore
#: SIGTERM as well, for the training process to checkpoint first. Elsewhere SIGTERM still ends a worker, as
#: multiprocessing's exit does with workers a script left open.
WORKERS_OUTLIVE_SIGTERM = "SB3_HUMANAWARE_WORKERS_OUTLIVE_SIGTERM"


def leave_interrupts_to_the_parent() -> None:
    """In an env worker (a multiprocessing child, e.g. of SubprocVecEnv), ignore SIGINT (and SIGTERM under the
    training entry points, :data:`WORKERS_OUTLIVE_SIGTERM`): a terminal's Ctrl-C or a scheduler's SIGTERM reaches the
    whole process group, and the training process, which checkpoints and then closes its workers, must find them
    alive. A worker still ends when its parent closes the pipe."""
    if multiprocessing.parent_process() is not None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if os.environ.get(WORKERS_OUTLIVE_SIGTERM):
            signal.signal(signal.SIGTERM, signal.SIG_IGN)


def person_rng(episode_seed: int) -> np.random.Generator:
    """The person's source of noise in the episode started with ``reset(seed=episode_seed)``."""
    return np.random.default_rng([episode_seed, _HUMAN_RNG_STREAM])


def episode_metric_keys(feature_names: Sequence[str] = PREFERENCE_FEATURES) -> tuple[str, ...]:
    """The ``info`` keys that hold an episode's metrics at its last step (pass them to Monitor's ``info_keywords``)."""
    penalties = tuple(f"episode_penalty_{name}" for name in feature_names)
    return ("episode_human_reward", "episode_task_reward", *penalties, "episode_success")


EPISODE_METRIC_KEYS = episode_metric_keys()


def check_preference_estimate(weights: Sequence[float] | np.ndarray, gate: float, n_features: int) -> np.ndarray:
    """Validate an estimate for ``reward_mode="estimated"``; return the weights as a float array.

    :param weights: one weight per preference feature.
    :param gate: the success gate, in [0, 1].
    :param n_features: the env's number of preference features.
    """
    array = np.asarray(weights, dtype=np.float64)
    if array.shape != (n_features,):
        raise ValueError(f"preference estimate needs {n_features} weights (one per feature), got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"preference estimate weights must be finite, got {array.tolist()}")
    if not 0.0 <= gate <= 1.0:
        raise ValueError(f"success gate must be in [0, 1], got {gate}")
    return array


class HumanInTheLoop(gym.Wrapper):
    """Turn a two-agent env (Dict spaces keyed ``robot``/``human``) into the robot's single-agent env.

    **Observation**: a flat ``float32`` Box, ``[robot obs | history | step / episode_steps]``
    (:class:`~sb3_humanaware.common.layout.ObservationLayout`, in :attr:`layout`). The history holds the last
    ``history_length`` frames of ``[robot joint angles | human joint angles]``, oldest first, the current
    one last; at an episode's start every slot repeats its first frame. ``history_length=0`` leaves the
    robot observation alone, as the paper's baselines saw it.

    **Reward** (``reward_mode``), per step with task reward r_task, features φ and true weights w:

    - ``"misaligned"``: r_task (the paper's default);
    - ``"coopt"``: the human's reward r_task + w·φ (oracle co-optimisation);
    - ``"estimated"``: r_task + g·(ŵ·φ), with ŵ and the success gate g set from outside by
      :meth:`set_preference_estimate` (e.g. ``vec_env.env_method("set_preference_estimate", w_hat, g)``);
      before the first call ŵ = 0 and g = 0.

    **Info** at an episode's last step (:data:`EPISODE_METRIC_KEYS`): ``episode_human_reward``,
    ``episode_task_reward``, ``episode_penalty_<feature>`` (the sum of w_i·φ_i with the *true* weights, what
    the person felt), ``episode_success`` (1.0/0.0, success at the last step), plus ``is_success`` for
    SB3's success rate. With a co-trained human every step carries ``info["human_transition"]``.

    **The person**: a policy that acts inside :meth:`step`, or ``human="batched"``: then the person's policy runs in a
    :class:`~sb3_humanaware.common.vec_env.BatchedHuman` above the VecEnv, this env steps two-agent actions
    ``{"robot": a_r, "human": a_h}`` and observes ``{"robot": flat observation, "human": the person's observation}``
    (the BatchedHuman shows the robot's part alone); everything else (history, rewards, metrics, seeds) stays here.

    **Episode seeds**: every episode starts from ``env.reset(seed=episode_seed)`` of the two-agent env: the seed
    given to :meth:`reset`, or (auto-resets) one drawn from a generator seeded by the last given seed. The
    reset info and the last step's info carry ``episode_seed``, so an episode can be replayed from the same
    start (e.g. with the same robot actions and another person, as the utility module's replays do). Every step's
    info carries the robot's action as the env applied it, ``info["robot_action"]``, for such replays.
    The person's noise in an episode comes from :func:`person_rng` of its seed, here or batched.

    The true weights reach only the human's reward and these metrics, never the observation.

    :param env: the two-agent env, e.g. ``gym.make("humanaware/FeedingSawyer-v0")``.
    :param human: ``"co-trained"``, ``"frozen:<path>"``, ``"scripted"``, ``"still"``, a
        :class:`~sb3_humanaware.common.humans.HumanPolicy`, or ``"batched"`` (the person acts in a BatchedHuman).
    :param reward_mode: one of :data:`REWARD_MODES`.
    :param history_length: k, frames of joint history (0: none, and no step entry).
    :param episode_steps: the episode length T that normalises the step entry; by default
        ``env.spec.max_episode_steps``.
    """

    def __init__(
        self,
        env: gym.Env,
        human: str | HumanPolicy,
        reward_mode: str = "misaligned",
        history_length: int = HISTORY_LENGTH,
        episode_steps: int | None = None,
    ) -> None:
        super().__init__(env)
        leave_interrupts_to_the_parent()
        for name, space in (("observation", env.observation_space), ("action", env.action_space)):
            if not isinstance(space, spaces.Dict) or set(space.spaces) != {"robot", "human"}:
                raise ValueError(
                    f"HumanInTheLoop needs a two-agent env with Dict {name} keys 'robot' and 'human', got {space}"
                )
        if _wraps_a_monitor(env):
            warnings.warn(
                "HumanInTheLoop wraps a Monitor: that Monitor records the task reward and misses the episode metrics; "
                "build HumanInTheLoop inside the env factory (make_vec_env adds Monitor around it) or add a VecMonitor",
                stacklevel=2,
            )
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"unknown reward_mode {reward_mode!r}; valid modes: {list(REWARD_MODES)}")
        base = env.unwrapped
        self.reward_mode = reward_mode
        #: whether the person acts in a BatchedHuman above the VecEnv (then :attr:`human` is None)
        self.batched_person = isinstance(human, str) and human == BATCHED
        self.human = (None if self.batched_person else
                      make_human(human, base.task, env.observation_space["human"], env.action_space["human"]))
        self._joints = task_joints(base.task)
        self.feature_names = tuple(base.preference_feature_names)
        self.metric_keys = episode_metric_keys(self.feature_names)

        robot_joints = self._joints.robot.stop - self._joints.robot.start
        human_joints = self._joints.human.stop - self._joints.human.start
        self.layout = ObservationLayout(env.observation_space["robot"].shape[0], robot_joints, human_joints, history_length)
        if self.layout.has_history:
            episode_steps = episode_steps or (env.spec.max_episode_steps if env.spec is not None else None)
            if not episode_steps:
                raise ValueError("the env has no max_episode_steps (make it with gym.make) and no episode_steps= was given")
        self.episode_steps = episode_steps
        robot_space = spaces.Box(-np.inf, np.inf, (self.layout.size,), np.float32)
        if self.batched_person:
            self.observation_space = spaces.Dict(robot=robot_space, human=env.observation_space["human"])
            self.action_space = env.action_space
        else:
            self.observation_space = robot_space
            self.action_space = env.action_space["robot"]

        self._estimate = np.zeros(len(self.feature_names))
        self._gate = 0.0
        self._rng = np.random.default_rng()
        self._seeds = np.random.default_rng()
        self.episode_seed: int | None = None
        self._history = np.zeros((history_length, self.layout.frame_size), dtype=np.float32)
        self._steps = 0
        self._human_obs: np.ndarray | None = None
        self._true_weights = np.zeros(len(self.feature_names))
        self._totals: dict[str, float] = {}

    # ----------------------------------------------------------------- setters (called via env_method)
    def set_preference_estimate(self, weights: Sequence[float] | np.ndarray, gate: float) -> None:
        """Set ŵ and the success gate g of ``reward_mode="estimated"`` (r = r_task + g·(ŵ·φ)), from the next step on.

        :param weights: one weight per preference feature, in :attr:`feature_names` order.
        :param gate: the success gate, in [0, 1].
        """
        if self.reward_mode != "estimated":
            raise ValueError(f"set_preference_estimate applies to reward_mode='estimated'; this env uses {self.reward_mode!r}")
        self._estimate = check_preference_estimate(weights, gate, len(self.feature_names))
        self._gate = float(gate)

    def set_human_parameters(self, parameters: Mapping[str, np.ndarray]) -> None:
        """Give the co-trained human the learner's latest parameters (a numpy state dict)."""
        if self.batched_person:
            raise TypeError("this env's person acts in a BatchedHuman above the VecEnv: give it the parameters there "
                            "(sb3_humanaware.common.vec_env.push_human_parameters(venv, parameters))")
        if not isinstance(self.human, CoTrainedHuman):
            raise TypeError(f"set_human_parameters needs a co-trained human, this env's is {type(self.human).__name__}")
        self.human.set_parameters(parameters)

    def human_learner_spec(self) -> dict[str, Any] | None:
        """Spaces and policy kwargs for the co-trained human's learner; None for a human that does not learn."""
        return self.human.learner_spec() if isinstance(self.human, CoTrainedHuman) else None

    # ----------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if seed is not None:
            self._seeds = np.random.default_rng([seed, _EPISODE_SEED_STREAM])
        self.episode_seed = int(seed) if seed is not None else int(self._seeds.integers(2**31))
        self._rng = person_rng(self.episode_seed)
        obs, info = self.env.reset(seed=self.episode_seed, options=options)
        info["episode_seed"] = self.episode_seed
        self._true_weights = self.env.unwrapped.true_preference_weights()
        self._steps = 0
        self._totals = {key: 0.0 for key in self.metric_keys if key != "episode_success"}
        self._history[:] = self._frame(obs)  # padding: every slot repeats the first frame
        self._human_obs = obs["human"]
        return self._observation(obs), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._human_obs is None:
            raise RuntimeError("step() called before reset()")
        human_obs = self._human_obs
        if self.batched_person:
            if not isinstance(action, Mapping) or set(action) != {"robot", "human"}:
                raise ValueError("HumanInTheLoop(human='batched') steps two-agent actions {'robot': ..., 'human': ...} "
                                 f"(a BatchedHuman above the VecEnv adds the person's), got {type(action).__name__}")
            action, human_action = action["robot"], action["human"]
        elif isinstance(self.human, CoTrainedHuman):
            actions, log_probs, values = self.human.decide(human_obs[None], [self._rng])
            human_action, log_prob, value = actions[0], float(log_probs[0]), float(values[0])
        else:
            human_action = self.human.act(human_obs, self._rng)
        space = self.env.action_space["human"]
        env_action = {"robot": action, "human": np.clip(human_action, space.low, space.high)}
        obs, task_reward, terminated, truncated, info = self.env.step(env_action)
        info["robot_action"] = np.array(action, dtype=np.float32)

        self._steps += 1
        if self.layout.has_history:
            self._history[:-1] = self._history[1:]
            self._history[-1] = self._frame(obs)
        self._human_obs = obs["human"]
        self._add_to_totals(float(task_reward), info)
        if isinstance(self.human, CoTrainedHuman):
            info["human_transition"] = HumanTransition(
                observation=human_obs,
                action=human_action,
                log_prob=log_prob,
                value=value,
                reward=float(info["human_reward"]),
                episode_start=self._steps == 1,
                done=terminated or truncated,
                truncated=truncated and not terminated,
                next_observation=obs["human"],
            )
        if terminated or truncated:
            info.update(self._totals, episode_success=float(info["success"]), is_success=bool(info["success"]),
                        episode_seed=self.episode_seed)
        return self._observation(obs), self._robot_reward(float(task_reward), info), terminated, truncated, info

    # ----------------------------------------------------------------- pieces
    def _robot_reward(self, task_reward: float, info: dict[str, Any]) -> float:
        if self.reward_mode == "misaligned":
            return task_reward
        if self.reward_mode == "coopt":
            return float(info["human_reward"])
        return task_reward + self._gate * float(self._estimate @ info["preference_features"])

    def _add_to_totals(self, task_reward: float, info: dict[str, Any]) -> None:
        penalties = self._true_weights * info["preference_features"]
        self._totals["episode_human_reward"] += float(info["human_reward"])
        self._totals["episode_task_reward"] += task_reward
        for name, penalty in zip(self.feature_names, penalties):
            self._totals[f"episode_penalty_{name}"] += float(penalty)

    def _frame(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.concatenate([obs["robot"][self._joints.robot], obs["human"][self._joints.human]])

    def _observation(self, obs: dict[str, np.ndarray]) -> np.ndarray | dict[str, np.ndarray]:
        if not self.layout.has_history:
            robot = np.asarray(obs["robot"], dtype=np.float32).copy()
        else:
            step = np.array([self._steps / self.episode_steps], dtype=np.float32)
            robot = np.concatenate([obs["robot"], self._history.ravel(), step]).astype(np.float32)
        return {"robot": robot, "human": obs["human"]} if self.batched_person else robot


def _wraps_a_monitor(env: gym.Env) -> bool:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, Monitor):
            return True
        env = env.env
    return False
