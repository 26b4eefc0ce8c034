"""Human policies: choosing them by name, the scripted person, frozen and co-trained policies."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from fake_env import FAKE_ID, make_fake, one_torch_thread  # noqa: F401
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.utils import ConstantSchedule

from sb3_humanaware import (
    CoTrainedHuman,
    FrozenHuman,
    HumanCoTraining,
    HumanInTheLoop,
    ScriptedHuman,
    StillHuman,
    make_human,
)
from sb3_humanaware.common.humans import HUMAN_POLICY_KWARGS, HumanActorCriticPolicy

HUMAN_OBS = spaces.Box(-np.inf, np.inf, (23,), np.float32)
HUMAN_ACT = spaces.Box(-1.0, 1.0, (4,), np.float32)
RNG = np.random.default_rng(0)


@pytest.fixture(scope="module")
def saved_human(tmp_path_factory) -> str:
    """A co-trained human after two updates on the fake env, saved as HumanCoTraining saves it."""
    path = tmp_path_factory.mktemp("human") / "human.zip"
    model = PPO("MlpPolicy", make_vec_env(make_fake, n_envs=1, seed=0), n_steps=64, n_epochs=1, seed=0)
    model.learn(128, callback=HumanCoTraining(n_steps=64, save_path=path))
    return str(path)


# ---------------------------------------------------------------------------------------- by name
@pytest.mark.parametrize("name, cls", [("co-trained", CoTrainedHuman), ("scripted", ScriptedHuman), ("still", StillHuman)])
def test_humans_by_name(name, cls):
    assert isinstance(make_human(name, "feeding", HUMAN_OBS, HUMAN_ACT), cls)


def test_bad_humans_get_clear_errors(tmp_path):
    with pytest.raises(ValueError, match=r"valid choices: \['co-trained', 'frozen:<path"):
        make_human("cotrained", "feeding", HUMAN_OBS, HUMAN_ACT)
    missing = tmp_path / "nowhere" / "human.zip"
    with pytest.raises(FileNotFoundError, match=str(missing)):
        make_human(f"frozen:{missing}", "feeding", HUMAN_OBS, HUMAN_ACT)
    corrupt = tmp_path / "corrupt.zip"
    corrupt.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="could not load a PPO human policy"):
        FrozenHuman(corrupt)
    with pytest.raises(ValueError, match=r"acts with shape \(10,\)"):
        make_human(StillHuman(spaces.Box(-1, 1, (10,))), "feeding", HUMAN_OBS, HUMAN_ACT)
    with pytest.raises(TypeError, match="a name or a HumanPolicy"):
        make_human(3, "feeding", HUMAN_OBS, HUMAN_ACT)
    with pytest.raises(ValueError, match="valid tasks"):
        make_human("scripted", "dressing", HUMAN_OBS, HUMAN_ACT)


def test_still_human_does_not_move():
    np.testing.assert_array_equal(StillHuman(HUMAN_ACT).act(np.ones(23), RNG), np.zeros(4))


# ---------------------------------------------------------------------------------------- scripted
def delivery_obs(tool_minus_mouth=(0.0, -0.5, 0.0), head_angles=(0.0, 0.0, 0.0, 0.0), forces=(0.0, 0.0)) -> np.ndarray:
    obs = np.zeros(23, dtype=np.float32)
    obs[7:10], obs[10:14], obs[21:23] = tool_minus_mouth, head_angles, forces
    return obs


def test_scripted_human_turns_slightly_towards_the_tool():
    human = ScriptedHuman("feeding", HUMAN_ACT)
    action = human.act(delivery_obs(tool_minus_mouth=(0.2, -0.5, -0.01)), RNG)  # tool to +x and a bit low
    assert action[3] == pytest.approx(ScriptedHuman.TURN_ACTION)  # yaw towards +x, capped
    assert action[1] == pytest.approx(0.1)  # pitch: lower the mouth by 10 · 0.01
    assert action[0] == action[2] == 0.0  # neck and head roll stay still
    np.testing.assert_array_equal(action, human.act(delivery_obs(tool_minus_mouth=(0.2, -0.5, -0.01)), RNG))
    turned = delivery_obs(tool_minus_mouth=(0.2, -0.5, -0.01), head_angles=(0, 0, 0, ScriptedHuman.MAX_TURN))
    assert human.act(turned, RNG)[3] == 0.0  # turns only slightly


def test_scripted_human_flinches_away_from_high_forces():
    touching = delivery_obs(tool_minus_mouth=(0.02, -0.01, -0.01), forces=(4.0, 7.0))  # 11 N in all
    action = ScriptedHuman("feeding", HUMAN_ACT).act(touching, RNG)
    np.testing.assert_array_equal(action, [-1.0, -1.0, 0.0, -1.0])


def test_scripted_human_keeps_the_arm_still_in_bed_bathing():
    space = spaces.Box(-1.0, 1.0, (10,), np.float32)
    np.testing.assert_array_equal(ScriptedHuman("bed_bathing", space).act(np.ones(28), RNG), np.zeros(10))


def test_scripted_human_brings_the_mouth_towards_the_spoon_in_the_real_env():
    distances = {}
    for human in ("scripted", "still"):
        env = HumanInTheLoop(gym.make("humanaware/FeedingSawyer-v0", impairment="none"), human=human)
        env.reset(seed=1)
        for _ in range(40):
            obs, *_ = env.step(np.zeros(7, dtype=np.float32))
        distances[human] = np.linalg.norm(obs[7:10])  # the robot obs' spoon minus mouth
        env.close()
    assert distances["scripted"] < distances["still"] - 0.005


# ---------------------------------------------------------------------------------------- policies
def test_co_trained_human_scores_its_actions_like_its_policy():
    human = CoTrainedHuman(HUMAN_OBS, HUMAN_ACT)
    th.manual_seed(0)
    policy = HumanActorCriticPolicy(HUMAN_OBS, HUMAN_ACT, ConstantSchedule(3e-4), **human.policy_kwargs)
    human.set_parameters({k: v.numpy() for k, v in policy.state_dict().items()})
    obs = np.random.default_rng(1).normal(size=(3, 23)).astype(np.float32)
    rngs = lambda: [np.random.default_rng(seed) for seed in (7, 8, 9)]  # noqa: E731
    actions, log_probs, values = human.decide(obs, rngs())
    assert actions.shape == (3, 4) and log_probs.shape == values.shape == (3,)
    again, *_ = human.decide(obs, rngs())
    np.testing.assert_array_equal(actions, again)  # the noise comes from the given rngs only
    with th.no_grad():
        expected_values, expected_log_probs, _ = policy.evaluate_actions(th.as_tensor(obs), th.as_tensor(actions))
    np.testing.assert_allclose(log_probs, expected_log_probs.numpy(), rtol=1e-5)
    np.testing.assert_allclose(values, expected_values.numpy().ravel(), rtol=1e-5)
    for i, rng in enumerate(rngs()):  # each row as if it were decided alone, with its own env's rng
        action, log_prob, value = human.decide(obs[i:i + 1], [rng])
        np.testing.assert_allclose(action[0], actions[i], rtol=1e-6, atol=1e-6)
        assert log_prob[0] == pytest.approx(log_probs[i], rel=1e-5) and value[0] == pytest.approx(values[i], rel=1e-5)
    assert human.learner_spec()["policy_kwargs"]["log_std_init"] == -0.5


def test_human_critic_steps_with_the_methods_larger_learning_rate():
    policy = HumanActorCriticPolicy(HUMAN_OBS, HUMAN_ACT, ConstantSchedule(3e-4), **HUMAN_POLICY_KWARGS)
    before = {name: p.detach().clone() for name, p in policy.named_parameters()}
    values, log_probs, _ = policy.evaluate_actions(th.randn(8, 23), th.randn(8, 4))
    (values.pow(2).mean() - log_probs.mean()).backward()
    policy.optimizer.step()  # Adam's first step moves every parameter by about its learning rate
    moved = {name: (p.detach() - before[name]).abs().max().item() for name, p in policy.named_parameters()}
    assert moved["value_net.weight"] == pytest.approx(1e-3, rel=0.01)
    assert moved["mlp_extractor.value_net.0.weight"] == pytest.approx(1e-3, rel=0.01)
    assert moved["action_net.weight"] == pytest.approx(3e-4, rel=0.01)
    assert moved["log_std"] == pytest.approx(3e-4, rel=0.01)
    assert [group["lr"] for group in policy.optimizer.param_groups] == [3e-4, 3e-4]  # PPO's schedule still rules


def test_co_trained_human_warns_until_it_gets_parameters():
    env = HumanInTheLoop(gym.make(FAKE_ID), human="co-trained")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="untrained initial policy"):
        env.step(env.action_space.sample())


def test_frozen_human_acts_with_the_saved_policy(saved_human):
    saved = PPO.load(saved_human).policy
    obs = np.random.default_rng(2).normal(size=23).astype(np.float32)
    mean = FrozenHuman(saved_human, deterministic=True).act(obs, RNG)
    np.testing.assert_allclose(mean, saved.predict(obs, deterministic=True)[0], rtol=1e-6)
    sampled = [FrozenHuman(saved_human).act(obs, np.random.default_rng(3)) for _ in range(2)]
    np.testing.assert_array_equal(*sampled)
    assert not np.allclose(sampled[0], mean)
    batch = FrozenHuman(saved_human).act_batch(np.stack([obs, -obs]), [np.random.default_rng(3), np.random.default_rng(4)])
    np.testing.assert_allclose(batch[0], sampled[0], rtol=1e-6, atol=1e-6)  # one forward for both rows, each its own noise
    np.testing.assert_allclose(batch[1], FrozenHuman(saved_human).act(-obs, np.random.default_rng(4)), rtol=1e-6, atol=1e-6)
    env = HumanInTheLoop(gym.make(FAKE_ID), human=f"frozen:{saved_human}")
    env.reset(seed=0)
    assert "human_transition" not in env.step(env.action_space.sample())[4]  # frozen: nothing to learn
