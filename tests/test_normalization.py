"""A robot trained with VecNormalize acts on the same frozen scaling wherever it is evaluated."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from fake_env import one_torch_thread  # noqa: F401
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_humanaware.common.normalization import NormalizedObservation, RobotVecNormalize, load_statistics, normalized
from sb3_humanaware.experiments import cli, zoo
from sb3_humanaware.experiments.evaluation import evaluation_env
from sb3_humanaware.experiments.runs import final_model, load_run_model, run_human, run_statistics

ENV = "humanaware/FeedingSawyer-v0"
TINY = ["n_steps:100", "batch_size:100", "n_epochs:1"]
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


def _trained_statistics(tmp_path, norm_obs: bool = True) -> VecNormalize:
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]), norm_obs=norm_obs)
    venv.seed(0)
    venv.reset()
    for _ in range(50):
        venv.step(np.array([venv.action_space.sample()]))
    venv.save(str(tmp_path / "vecnormalize.pkl"))
    return venv


def test_the_wrapper_scales_as_the_saved_statistics_and_stays_frozen(tmp_path):
    trained = _trained_statistics(tmp_path)
    statistics = load_statistics(tmp_path / "vecnormalize.pkl")
    assert not statistics.training and not statistics.norm_reward
    env = NormalizedObservation(gym.make("Pendulum-v1"), statistics)
    raw_env = gym.make("Pendulum-v1")
    mean, var = trained.obs_rms.mean.copy(), trained.obs_rms.var.copy()
    observation, _ = env.reset(seed=3)
    raw, _ = raw_env.reset(seed=3)
    for _ in range(20):
        expected = np.clip((raw - mean) / np.sqrt(var + trained.epsilon), -trained.clip_obs, trained.clip_obs)
        np.testing.assert_allclose(observation, expected, rtol=1e-5, atol=1e-6)
        action = raw_env.action_space.sample()
        observation, *_ = env.step(action)
        raw, *_ = raw_env.step(action)
    np.testing.assert_array_equal(statistics.obs_rms.mean, mean)  # evaluation never updates them


def test_statistics_that_do_not_fit_are_refused(tmp_path):
    _trained_statistics(tmp_path)
    with pytest.raises(ValueError, match=r"shape \(3,\).*gives \(4,\)"):
        NormalizedObservation(gym.make("CartPole-v1"), load_statistics(tmp_path / "vecnormalize.pkl"))
    with pytest.raises(FileNotFoundError, match="no VecNormalize statistics"):
        load_statistics(tmp_path / "missing.pkl")
    (tmp_path / "other.pkl").write_bytes(__import__("pickle").dumps({"mean": 0}))
    with pytest.raises(ValueError, match="holds a dict, not SB3 VecNormalize"):
        load_statistics(tmp_path / "other.pkl")
    _trained_statistics(tmp_path, norm_obs=False)
    env = gym.make("Pendulum-v1")
    assert normalized(env, load_statistics(tmp_path / "vecnormalize.pkl")) is env  # rewards only: nothing to scale


def test_eval_and_video_feed_the_robot_the_scaling_it_trained_on(tmp_path, monkeypatch):
    cli.main(["train", "--algo", "ppo", "--timesteps", "200", "--runs", str(tmp_path), "--no-progress",
              "--params", *TINY, "normalize:True"])
    folder = tmp_path / "ppo" / "humanaware-FeedingSawyer-v0" / "setting1" / "seed0"
    statistics = run_statistics(folder)
    assert statistics is not None and statistics.obs_rms.count > 100
    model = load_run_model(folder)
    raw_env = evaluation_env(ENV, "setting1", model, run_human(folder, model, "co-trained"))
    first_raw, _ = raw_env.reset(seed=1000)
    raw_env.close()
    seen: list[np.ndarray] = []
    predict = PPO.predict

    def spy(self, observation, *args, **kwargs):
        seen.append(np.array(observation))
        return predict(self, observation, *args, **kwargs)

    monkeypatch.setattr(PPO, "predict", spy)
    cli.main(["eval", str(folder), "--episodes", "1"])
    np.testing.assert_allclose(seen[0], statistics.normalize_obs(first_raw), rtol=1e-5, atol=1e-6)
    assert not np.allclose(seen[0], first_raw)
    seen.clear()
    cli.main(["video", str(folder), "--out", str(tmp_path / "episode.gif")])
    np.testing.assert_allclose(seen[0], statistics.normalize_obs(first_raw), rtol=1e-5, atol=1e-6)
    final_model(folder).with_name("humanaware-FeedingSawyer-v0").joinpath("vecnormalize.pkl").unlink()
    assert run_statistics(folder) is None  # a run without statistics is evaluated on raw observations


def test_zoo_enjoy_loads_the_saved_statistics(tmp_path, monkeypatch):
    zoo.main(["train", "--algo", "ppo_coopt", "--env", ENV, "-n", "200", "-f", str(tmp_path), "--eval-freq", "-1",
              "-params", *TINY, "normalize:True"])
    run = tmp_path / "ppo_coopt" / "humanaware-FeedingSawyer-v0_1"
    statistics = load_statistics(run / "humanaware-FeedingSawyer-v0" / "vecnormalize.pkl")
    assert isinstance(statistics, RobotVecNormalize)  # the zoo's normalize on our envs (robot obs only)
    loaded: list[str] = []
    load = VecNormalize.load

    def spy(path, venv):
        loaded.append(str(path))
        return load(path, venv)

    monkeypatch.setattr(VecNormalize, "load", staticmethod(spy))
    zoo.main(["enjoy", "--algo", "ppo_coopt", "--env", ENV, "-f", str(tmp_path), "--no-render", "-n", "20"])
    assert loaded and loaded[0].endswith("humanaware-FeedingSawyer-v0/vecnormalize.pkl")


def test_humanaware_ppo_normalises_the_robot_observation_only():
    from fake_env import make_fake
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_humanaware import HumanAwarePPO

    small = {"n_steps": 200, "batch_size": 100, "n_epochs": 1, "anticipation_kwargs": {"interval": 1, "epochs": 1},
             "utility_kwargs": {"interval": 1}, "seed": 0, "n_envs": 1}
    venv = lambda: make_vec_env(make_fake, n_envs=1, seed=0, env_kwargs={"human": "co-trained", "reward_mode": "estimated"})  # noqa: E731
    with pytest.raises(ValueError, match="would scale the joint history.*RobotVecNormalize"):
        HumanAwarePPO("MlpPolicy", VecNormalize(venv()), **small).learn(200)
    model = HumanAwarePPO("MlpPolicy", RobotVecNormalize(venv()), **small).learn(400)
    layout = model.policy.features_extractor.layout
    observations = model.rollout_buffer.observations.reshape(-1, layout.size)  # (flattened by train())
    steps = observations[:, layout.step][:, 0] * model.policy.features_extractor.episode_steps
    np.testing.assert_allclose(steps, np.rint(steps), atol=1e-4)  # the step index is still an index
    assert np.abs(observations[:, layout.robot]).max() <= 10.0  # the robot's own part is scaled and clipped
    raw = model.get_vec_normalize_env().get_original_obs()[0]
    scaled = model.get_vec_normalize_env().normalize_obs(raw)
    history = slice(layout.robot.stop, layout.step.start)
    np.testing.assert_array_equal(scaled[history], raw[history])
    assert not np.allclose(scaled[layout.robot], raw[layout.robot])


def test_statistics_saved_by_0_8_0_get_one_line_naming_the_version(tmp_path):
    from sb3_humanaware.common.files import SavedByEarlierVersion

    path = tmp_path / "vecnormalize.pkl"
    path.write_bytes(b"csb3_humanaware.normalization\nRobotVecNormalize\n.")  # the class's 0.8.0 module path
    with pytest.raises(SavedByEarlierVersion, match=r"saved by sb3-humanaware 0.8.0 or earlier "
                                                    r"\(sb3_humanaware.normalization moved in 0.9.0\)"):
        load_statistics(path)
    path.write_bytes(b"\x80\x04\x95")  # cut short
    with pytest.raises(ValueError, match="not readable VecNormalize statistics"):
        load_statistics(path)
