"""HumanInTheLoop and HumanCoTraining: layout, reward modes, privacy, history, metrics, learners, VecEnvs."""
from __future__ import annotations

import csv

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from fake_env import FAKE_ID, FakeAssistiveEnv, make_fake, make_feeding, one_torch_thread  # noqa: F401
from stable_baselines3 import PPO, TD3
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_humanaware import BatchedHuman, HumanCoTraining, HumanInTheLoop, make_human_vec_env
from sb3_humanaware.common.human_in_the_loop import EPISODE_METRIC_KEYS

pytestmark = pytest.mark.filterwarnings("ignore:the co-trained human acts with its untrained")

DISTINCT_WEIGHTS = (0.1234567, 0.0345678, 0.4567891, 7.6543219, 3.1415927)


class LastObservation(gym.Wrapper):
    """Keeps the two-agent observation that HumanInTheLoop last received."""

    def reset(self, **kwargs):
        self.last, info = self.env.reset(**kwargs)
        return self.last, info

    def step(self, action):
        self.last, *rest = self.env.step(action)
        return self.last, *rest


def fake(human: str = "still", task: str = "feeding", **wrapper_kwargs) -> HumanInTheLoop:
    return HumanInTheLoop(LastObservation(gym.make(FAKE_ID, task=task)), human=human, **wrapper_kwargs)


def frame_of(env: HumanInTheLoop) -> np.ndarray:
    """The expected history frame, from the two-agent observation and the documented joint slices."""
    robot, human = {"feeding": (slice(10, 17), slice(10, 14)), "bed_bathing": (slice(7, 14), slice(7, 17))}[env.unwrapped.task]
    return np.concatenate([env.env.last["robot"][robot], env.env.last["human"][human]])


def test_every_episode_has_a_seed_that_reproduces_its_start():
    env = fake()
    _, info = env.reset(seed=3)
    assert info["episode_seed"] == 3
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        done = terminated or truncated
    assert info["episode_seed"] == 3
    observation, info = env.reset()
    drawn = info["episode_seed"]
    assert drawn != 3
    again = fake()
    again.reset(seed=3)
    assert again.reset()[1]["episode_seed"] == drawn  # the seeds of later episodes follow from the given one
    np.testing.assert_array_equal(fake().reset(seed=drawn)[0], observation)


# ---------------------------------------------------------------------------------------- layout
@pytest.mark.parametrize("task, size, frame", [("feeding", 25 + 10 * 11 + 1, 11), ("bed_bathing", 24 + 10 * 17 + 1, 17)])
def test_flat_observation_follows_the_documented_layout(task, size, frame):
    env = fake(task=task)
    obs, _ = env.reset(seed=0)
    layout = env.layout
    assert env.observation_space.shape == obs.shape == (size,) and obs.dtype == np.float32
    assert (layout.size, layout.frame_size) == (size, frame)
    np.testing.assert_array_equal(obs[layout.robot], env.env.last["robot"])
    assert layout.history_frames(obs).shape == (10, frame)
    assert obs[layout.step] == 0.0
    assert env.action_space == env.env.action_space["robot"]
    check_env(env)
    PPO("MlpPolicy", env)  # SB3 accepts the flat Box with "MlpPolicy"


def test_history_off_gives_the_robot_observation_alone():
    env = fake(history_length=0)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs, env.env.last["robot"])
    obs, *_ = env.step(env.action_space.sample())
    np.testing.assert_array_equal(obs, env.env.last["robot"])
    assert env.layout.history == slice(25, 25) and env.layout.step == slice(25, 25)


def test_bad_envs_and_orders_get_clear_messages():
    with pytest.raises(ValueError, match="two-agent env"):
        HumanInTheLoop(gym.make("Pendulum-v1"), human="still")
    with pytest.warns(UserWarning, match="wraps a Monitor"):
        HumanInTheLoop(Monitor(gym.make(FAKE_ID)), human="still")
    with pytest.raises(ValueError, match="max_episode_steps"):
        HumanInTheLoop(FakeAssistiveEnv(), human="still")


# ---------------------------------------------------------------------------------------- rewards
class ConstructedTransition(FakeAssistiveEnv):
    """Every step reports the same task reward and preference features."""

    TASK = -1.25
    FEATURES = np.array([-0.5, -2.0, -12.0, -1.0, -0.25], dtype=np.float32)

    def step(self, action):
        obs, _, terminated, truncated, info = super().step(action)
        human = self.TASK + float(self.true_preference_weights() @ self.FEATURES)
        info.update(preference_features=self.FEATURES, task_reward=self.TASK, human_reward=human)
        return obs, self.TASK, terminated, truncated, info


@pytest.mark.parametrize("mode", ["misaligned", "coopt", "estimated"])
def test_each_reward_mode_on_a_constructed_transition(mode):
    env = HumanInTheLoop(ConstructedTransition(preference="setting1"), "still", mode, episode_steps=200)
    env.reset(seed=0)
    w_true = np.array([0.25, 0.01, 0.5, 10.0, 10.0])
    phi = ConstructedTransition.FEATURES.astype(np.float64)
    expected = {"misaligned": -1.25, "coopt": -1.25 + w_true @ phi, "estimated": -1.25}[mode]
    assert env.step(env.action_space.sample())[1] == pytest.approx(expected)
    if mode == "estimated":
        w_hat = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
        env.set_preference_estimate(w_hat, 0.5)
        assert env.step(env.action_space.sample())[1] == pytest.approx(-1.25 + 0.5 * (w_hat @ phi))


def test_preference_estimate_is_validated_and_reaches_workers_through_env_method():
    venv = make_vec_env(lambda: make_fake("still", "estimated"), n_envs=2, seed=0)
    venv.reset()
    venv.env_method("set_preference_estimate", [0.0, 0.0, 0.0, 1.0, 0.0], 1.0)
    _, rewards, _, infos = venv.step(np.zeros((2, 7), dtype=np.float32))
    for reward, info in zip(rewards, infos):
        assert reward == pytest.approx(info["task_reward"] + info["preference_features"][3], rel=1e-5)
    env = fake(reward_mode="estimated")
    bad = [([1.0] * 4, 1.0, "5 weights"), ([np.nan] * 5, 1.0, "finite"), ([1.0] * 5, 1.5, r"\[0, 1\]")]
    for weights, gate, message in bad:
        with pytest.raises(ValueError, match=message):
            env.set_preference_estimate(weights, gate)
    with pytest.raises(ValueError, match="reward_mode='estimated'"):
        fake().set_preference_estimate([1.0] * 5, 1.0)
    with pytest.raises(ValueError, match="valid modes"):
        fake(reward_mode="oracle")


# ---------------------------------------------------------------------------------------- privacy
def test_robot_observation_never_sees_the_true_weights_or_the_human_reward():
    """Two real envs whose people weigh their preferences differently look the same to the robot."""
    envs = [
        HumanInTheLoop(gym.make("humanaware/FeedingSawyer-v0", preference_weights=w), human="scripted")
        for w in (DISTINCT_WEIGHTS, DISTINCT_WEIGHTS[::-1])
    ]
    observations = [env.reset(seed=4)[0] for env in envs]
    np.testing.assert_array_equal(*observations)
    actions = np.random.default_rng(0).uniform(-1, 1, (40, 7)).astype(np.float32)
    human_rewards = []
    for action in actions:
        (obs_a, _, _, _, info_a), (obs_b, _, _, _, info_b) = (env.step(action) for env in envs)
        np.testing.assert_array_equal(obs_a, obs_b)
        for secret in (*DISTINCT_WEIGHTS, info_a["human_reward"], info_b["human_reward"]):
            assert not np.isclose(obs_a, secret, rtol=1e-6, atol=0).any(), secret
        human_rewards.append(info_a["human_reward"] - info_b["human_reward"])
    assert np.any(np.abs(human_rewards) > 0)  # the two people did feel differently
    for env in envs:
        env.close()


# ---------------------------------------------------------------------------------------- history
def test_history_pads_with_the_first_frame_slides_and_restarts_at_reset():
    env = fake()
    obs, _ = env.reset(seed=1)
    frames = [frame_of(env)]
    np.testing.assert_array_equal(env.layout.history_frames(obs), np.tile(frames[0], (10, 1)))
    for t in range(1, 13):
        obs, *_ = env.step(env.action_space.sample())
        frames.append(frame_of(env))
        padded = [frames[0]] * max(0, 10 - len(frames)) + frames[-10:]
        np.testing.assert_array_equal(env.layout.history_frames(obs), np.stack(padded))  # oldest first
        assert obs[env.layout.step] == pytest.approx(t / 200)
    obs, _ = env.reset(seed=2)
    np.testing.assert_array_equal(env.layout.history_frames(obs), np.tile(frame_of(env), (10, 1)))
    assert obs[env.layout.step] == 0.0


@pytest.mark.parametrize("env_id", ["humanaware/FeedingSawyer-v0", "humanaware/BedBathingSawyer-v0"])
def test_history_frames_hold_the_real_envs_joint_readings(env_id):
    env = HumanInTheLoop(gym.make(env_id), human="still")
    env.reset(seed=0)
    for _ in range(3):
        obs, _, _, _, info = env.step(env.action_space.sample())
    last = env.layout.history_frames(obs)[-1]
    wrapped = (info["robot_joint_angles"] + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(last[env.layout.frame_robot], wrapped, atol=1e-5)
    np.testing.assert_array_equal(last[env.layout.frame_human], info["human_joint_angles"])
    env.close()


# ---------------------------------------------------------------------------------------- metrics
def test_episode_metrics_are_the_sums_of_the_step_terms():
    env = make_fake("co-trained", preference="setting1")  # Monitor(HumanInTheLoop), as make_vec_env builds it
    weights = env.unwrapped.true_preference_weights()
    env.reset(seed=3)
    sums = dict.fromkeys(EPISODE_METRIC_KEYS, 0.0)
    robot_return, done = 0.0, False
    while not done:
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        done = terminated or truncated
        assert done == ("episode_human_reward" in info) == ("is_success" in info)
        sums["episode_human_reward"] += info["human_reward"]
        sums["episode_task_reward"] += info["task_reward"]
        for name, penalty in zip(env.unwrapped.preference_feature_names, weights * info["preference_features"]):
            sums[f"episode_penalty_{name}"] += penalty
        robot_return += reward
    sums["episode_success"] = float(info["success"])
    assert info["is_success"] == info["success"]
    for key in EPISODE_METRIC_KEYS:
        assert info[key] == pytest.approx(sums[key]), key
        assert info["episode"][key] == info[key]  # Monitor's info_keywords
    penalties = sum(info[f"episode_penalty_{n}"] for n in env.unwrapped.preference_feature_names)
    assert info["episode_human_reward"] == pytest.approx(info["episode_task_reward"] + penalties)
    assert info["episode"]["r"] == pytest.approx(robot_return, abs=1e-4)
    assert min(info[f"episode_penalty_{n}"] for n in env.unwrapped.preference_feature_names) < 0


# ---------------------------------------------------------------------------------------- co-training
class RecordSteps(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.rewards: list[np.ndarray] = []
        self.observations: list[np.ndarray] = []
        self.infos: list[list[dict]] = []

    def _on_step(self) -> bool:
        self.rewards.append(np.asarray(self.locals["rewards"], dtype=np.float32))
        self.observations.append(self.locals["new_obs"].copy())
        self.infos.append(self.locals["infos"])
        return True


def per_env(factory=make_fake):
    """Two envs, the person inside each (``factory`` builds one)."""
    return lambda vec_env_cls, seed: make_vec_env(factory, n_envs=2, seed=seed, vec_env_cls=vec_env_cls)


def batched(env_id: str = FAKE_ID, **env_kwargs):
    """Two envs, the person batched above them."""
    return lambda vec_env_cls, seed: make_human_vec_env(env_id, n_envs=2, seed=seed, vec_env_cls=vec_env_cls,
                                                        env_kwargs=env_kwargs)


def co_train(vec_env_cls, seed: int = 3, steps: int = 300, make=per_env(), **callback_kwargs):
    model = PPO("MlpPolicy", make(vec_env_cls, seed), n_steps=64, batch_size=64, n_epochs=2, seed=seed)
    record, human = RecordSteps(), HumanCoTraining(**callback_kwargs)
    model.learn(steps, callback=[human, record])
    return model, human, record


@pytest.mark.parametrize("make, steps", [(per_env(), 300), (per_env(make_feeding), 256),
                                         (batched("humanaware/FeedingSawyer-v0", preference="setting1"), 256)],
                         ids=["per-env-fake", "per-env-feeding", "batched-feeding"])
def test_subproc_run_equals_dummy_run_step_for_step(make, steps):
    dummy = co_train(DummyVecEnv, steps=steps, make=make, n_steps=100)
    subproc = co_train(SubprocVecEnv, steps=steps, make=make, n_steps=100)
    for run in (dummy, subproc):
        run[0].get_env().close()
    for a, b in zip(dummy[2].rewards, subproc[2].rewards, strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(dummy[2].observations, subproc[2].observations, strict=True):
        np.testing.assert_array_equal(a, b)
    assert dummy[1].human_model._n_updates == subproc[1].human_model._n_updates > 0
    subproc_parameters = subproc[1].human_model.policy.state_dict()
    for name, tensor in dummy[1].human_model.policy.state_dict().items():
        assert th.equal(tensor, subproc_parameters[name]), name


def test_the_learner_gets_the_same_data_from_a_batched_person_as_from_one_in_each_env():
    runs = [co_train(DummyVecEnv, steps=512, make=make, n_steps=300) for make in (per_env(), batched())]
    inside, above = (run[1].human_model.rollout_buffer for run in runs)  # 256 steps per env: not trained yet
    assert inside.pos == above.pos == 256
    for name in ("observations", "actions", "rewards", "episode_starts", "values", "log_probs"):
        np.testing.assert_allclose(getattr(above, name), getattr(inside, name), rtol=1e-4, atol=1e-4, err_msg=name)


@pytest.mark.parametrize("make", [per_env(), batched()], ids=["per-env", "batched"])
def test_buffer_holds_what_the_person_acted_on_and_bootstraps_truncations(make):
    model, human, record = co_train(DummyVecEnv, steps=512, make=make, n_steps=300)  # 256 steps per env: not trained yet
    learner = human.human_model
    buffer = learner.rollout_buffer
    assert buffer.pos == 256 and learner._n_updates == 0
    obs = th.as_tensor(buffer.observations[:256].reshape(512, -1))
    actions = th.as_tensor(buffer.actions[:256].reshape(512, -1))
    with th.no_grad():
        values, log_probs, _ = learner.policy.evaluate_actions(obs, actions)
    np.testing.assert_allclose(log_probs.numpy(), buffer.log_probs[:256].ravel(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(values.numpy().ravel(), buffer.values[:256].ravel(), rtol=1e-5, atol=1e-5)
    last = record.infos[199][0]["human_transition"]  # env 0's step 200: the time limit
    assert last.truncated and last.done and record.infos[200][0]["human_transition"].episode_start
    with th.no_grad():
        terminal_value = learner.policy.predict_values(th.as_tensor(last.next_observation[None])).item()
    assert buffer.rewards[199, 0] == pytest.approx(last.reward + learner.gamma * terminal_value, rel=1e-5)
    assert buffer.rewards[198, 0] == pytest.approx(record.infos[198][0]["human_transition"].reward)


@pytest.mark.parametrize("make", [per_env(), batched()], ids=["per-env", "batched"])
def test_the_person_gets_the_new_parameters_and_the_robot_logger_gets_human_scalars(make, tmp_path):
    venv = make(DummyVecEnv, 0)
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=64, n_epochs=1, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv", "tensorboard"]))
    human = HumanCoTraining(n_steps=100)
    model.learn(512, callback=human)
    learner = human.human_model.policy.state_dict()
    assert human.human_model._n_updates > 0
    persons = [venv.human] if isinstance(venv, BatchedHuman) else venv.get_attr("human")
    for person in persons:
        for name, tensor in person.policy.state_dict().items():
            assert th.equal(tensor, learner[name]), name
    with open(tmp_path / "progress.csv") as f:
        columns = next(csv.reader(f))
    events = EventAccumulator(str(tmp_path))
    events.Reload()
    for key in ("human/ep_rew_mean", "human/timesteps", "human/policy_gradient_loss", "human/approx_kl", "human/std"):
        assert key in columns
        assert key in events.Tags()["scalars"]  # the same scalars reach TensorBoard


def test_human_learner_saves_resumes_and_serves_as_a_frozen_human(tmp_path):
    path = tmp_path / "human.zip"
    _, first, _ = co_train(DummyVecEnv, steps=256, n_steps=64, save_path=path)
    assert path.is_file()
    saved = {k: v.clone() for k, v in first.human_model.policy.state_dict().items()}
    venv = make_vec_env(make_fake, n_envs=2, seed=5)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=5)
    resumed = HumanCoTraining(load_path=path)
    model.learn(32, callback=resumed)  # 16 steps per env: no update yet
    assert resumed.human_model.n_steps == 64 and resumed.human_model._n_updates == first.human_model._n_updates
    for name, tensor in resumed.human_model.policy.state_dict().items():
        assert th.equal(tensor, saved[name]), name
    model.learn(128, callback=resumed, reset_num_timesteps=False)  # continues with the same learner
    assert resumed.human_model._n_updates > first.human_model._n_updates
    frozen = make_fake(f"frozen:{path}")
    frozen.reset(seed=0)
    frozen.step(frozen.action_space.sample())


class PersonLearningRates(BaseCallback):
    """After each of the person's updates: the robot's progress remaining and the person's actor learning rate."""

    def __init__(self, human: HumanCoTraining) -> None:
        super().__init__()
        self.human, self.updates, self.rates = human, 0, []

    def _on_step(self) -> bool:
        learner = self.human.human_model
        if learner._n_updates != self.updates:
            self.updates = learner._n_updates
            self.rates.append((self.model._current_progress_remaining, learner.policy.optimizer.param_groups[0]["lr"]))
        return True


def test_the_persons_learning_rate_anneals_with_the_robots_progress_and_a_bad_one_is_refused():
    model = PPO("MlpPolicy", make_vec_env(make_fake, n_envs=2, seed=0), n_steps=32, batch_size=64, n_epochs=1, seed=0)
    human = HumanCoTraining(n_steps=64, learning_rate="lin_1e-3")
    rates = PersonLearningRates(human)
    model.learn(640, callback=[human, rates])
    assert len(rates.rates) == 5
    for progress, rate in rates.rates:
        assert rate == pytest.approx(1e-3 * progress)
    assert [rate for _, rate in rates.rates] == sorted((rate for _, rate in rates.rates), reverse=True)
    assert rates.rates[-1][1] < 3e-4  # the robot's progress, not the person's own step count (never advanced)
    constant = HumanCoTraining(n_steps=64)  # the default stays the method's constant 3e-4
    constant_rates = PersonLearningRates(constant)
    PPO("MlpPolicy", make_vec_env(make_fake, n_envs=2, seed=0), n_steps=32, batch_size=64, n_epochs=1,
        seed=0).learn(256, callback=[constant, constant_rates])
    assert [rate for _, rate in constant_rates.rates] == [3e-4, 3e-4]
    for bad in ("cos_1e-3", "lin_fast", "lin_-1", -1e-3, True):
        with pytest.raises(ValueError, match="lin_<number>"):
            HumanCoTraining(learning_rate=bad)


@pytest.mark.parametrize("algo", [PPO, TD3])
def test_robot_algorithms_train_with_a_co_trained_human_on_the_real_env(algo):
    env = HumanInTheLoop(gym.make("humanaware/FeedingSawyer-v0", preference="setting1"), human="co-trained")
    kwargs = {"n_steps": 64, "batch_size": 32, "n_epochs": 1} if algo is PPO else {"learning_starts": 64, "buffer_size": 1000}
    model = algo("MlpPolicy", env, seed=0, **kwargs)
    human = HumanCoTraining(n_steps=64)
    model.learn(128, callback=human)
    assert human.human_model._n_updates > 0 and human.human_model.num_timesteps == 128
    env.close()


def test_co_training_needs_co_trained_humans():
    model = PPO("MlpPolicy", make_vec_env(lambda: make_fake("still"), n_envs=1), n_steps=64)
    with pytest.raises(ValueError, match="human='co-trained'"):
        model.learn(64, callback=HumanCoTraining())
    with pytest.raises(TypeError, match="StillHuman"):
        fake("still").set_human_parameters({})


# ---------------------------------------------------------------------------------------- short episodes
class SucceedsAtStepFive(FakeAssistiveEnv):
    """The fake env whose task succeeds at every episode's 5th step (so the episode ends ``terminated``)."""

    def reset(self, **kwargs):
        self._t = 0
        return super().reset(**kwargs)

    def step(self, action):
        self._t += 1
        obs, reward, _, truncated, info = super().step(action)
        info["success"] = self._t >= 5
        return obs, reward, self.terminate_on_success and info["success"], truncated, info


def _succeeding(human: str = "co-trained") -> gym.Env:
    env = HumanInTheLoop(gym.wrappers.TimeLimit(SucceedsAtStepFive(), 200), human=human, episode_steps=200)
    return Monitor(env, info_keywords=EPISODE_METRIC_KEYS)


def _succeeding_batched(vec_env_cls, seed: int):
    return BatchedHuman(make_vec_env(lambda: _succeeding("batched"), n_envs=2, seed=seed, vec_env_cls=vec_env_cls))


@pytest.mark.parametrize("make", [per_env(_succeeding), _succeeding_batched], ids=["per-env", "batched"])
def test_episodes_that_end_on_success_are_terminal_for_robot_and_person(make):
    """A success ends the episode: metrics close at that step, neither learner bootstraps it, the next one starts."""
    model, human, record = co_train(DummyVecEnv, steps=128, n_steps=300, make=make)
    end, after = record.infos[4][0], record.infos[5][0]
    assert end["episode"]["l"] == 5 and end["episode_success"] == 1.0 and end["is_success"]
    assert not end["TimeLimit.truncated"]  # SB3 bootstraps only truncations: this value target is the reward alone
    transition = end["human_transition"]
    assert transition.done and not transition.truncated and after["human_transition"].episode_start
    buffer = human.human_model.rollout_buffer
    assert buffer.rewards[4, 0] == pytest.approx(transition.reward)  # no bootstrap on a success
    np.testing.assert_array_equal(model.rollout_buffer.episode_starts[[0, 5, 10], 0], 1.0)
    assert model.rollout_buffer.episode_starts[4, 0] == 0.0
