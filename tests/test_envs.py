"""Two-agent env API: checkers, determinism, spaces, errors, info contents."""
from __future__ import annotations

import gymnasium as gym
import humanaware_envs
import numpy as np
import pybullet as p
import pytest
from gymnasium.utils.env_checker import check_env
from humanaware_envs import ENV_IDS, PREFERENCE_FEATURES, PREFERENCE_SETTINGS
from humanaware_envs.multiagent import parallel_env
from pettingzoo.test import parallel_api_test

OBS_SIZES = {"Feeding": (25, 23, 4), "Drinking": (25, 23, 4), "BedBathing": (24, 28, 10)}


def _sizes(env_id: str) -> tuple[int, int, int]:
    return next(v for k, v in OBS_SIZES.items() if f"/{k}" in env_id)


def test_every_task_and_robot_is_registered():
    assert len(ENV_IDS) == 15
    for env_id in ENV_IDS:
        assert gym.spec(env_id).max_episode_steps == 200


#: the ids the API checkers run on: every robot with Feeding and Bed Bathing, and Drinking with one. Drinking's
#: other robots add no code path (the robot classes are Feeding's, the task DrinkingSawyer's) and cost the
#: suite about 4 CPU-minutes: every reset settles 64 water particles.
CHECKED_IDS = [env_id for env_id in ENV_IDS if "/Drinking" not in env_id or env_id.endswith("/DrinkingSawyer-v0")]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_checker_and_spaces(env_id):
    env = gym.make(env_id)
    robot_obs, human_obs, human_act = _sizes(env_id)
    assert env.observation_space["robot"].shape == (robot_obs,)
    assert env.observation_space["human"].shape == (human_obs,)
    assert env.action_space["robot"].shape == (7,)
    assert env.action_space["human"].shape == (human_act,)
    if env_id in CHECKED_IDS:
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", CHECKED_IDS)
def test_pettingzoo_parallel_api(env_id):
    env = parallel_env(env_id)
    parallel_api_test(env, num_cycles=5)
    env.close()


def test_info_carries_features_rewards_and_joints():
    env = gym.make("humanaware/FeedingSawyer-v0", preference="setting1")
    env.reset(seed=3)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.unwrapped.preference_feature_names == PREFERENCE_FEATURES
    features = info["preference_features"]
    assert features.shape == (5,) and np.all(features <= 0)
    weights = np.array(PREFERENCE_SETTINGS["setting1"])
    assert info["human_reward"] == pytest.approx(reward + weights @ features, rel=1e-5, abs=1e-5)
    assert info["task_reward"] == reward
    assert isinstance(info["success"], bool)
    assert info["robot_joint_angles"].shape == (7,) and info["human_joint_angles"].shape == (4,)
    assert not terminated and not truncated
    env.close()


def test_truncation_comes_from_the_time_limit():
    env = gym.make("humanaware/FeedingJaco-v0")
    env.reset(seed=0)
    zero = {k: np.zeros(s.shape, np.float32) for k, s in env.action_space.items()}
    for step in range(200):
        _, _, terminated, truncated, _ = env.step(zero)
        assert not terminated
        assert truncated == (step == 199)
    env.close()


@pytest.mark.parametrize("env_id, history_seed, seed", [
    ("humanaware/FeedingSawyer-v0", 99, 7),
    ("humanaware/DrinkingPR2-v0", 99, 7),
    ("humanaware/BedBathingSawyer-v0", 99, 7),
    pytest.param("humanaware/BedBathingBaxter-v0", 1, 2, marks=pytest.mark.xfail(
        reason="known: after other episodes, Bed Bathing with Baxter can differ (seed 2 after seed 1; not 7 after "
               "99) by PyBullet solver state that no API resets; see docs/environments.md", strict=True)),
])
def test_seeded_episodes_are_identical(env_id, history_seed, seed):
    """Same seed, same actions -> same trajectory, whatever the env did before."""
    def rollout(env, seed):
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        trace = [np.concatenate([obs["robot"], obs["human"]])]
        for _ in range(15):
            action = {k: rng.uniform(-1, 1, s.shape).astype(np.float32) for k, s in env.action_space.items()}
            obs, reward, _, _, info = env.step(action)
            trace.append(np.concatenate([obs["robot"], obs["human"], [reward, info["human_reward"]]]))
        return trace

    fresh = gym.make(env_id)
    used = gym.make(env_id)
    rollout(used, history_seed)  # some history first
    for a, b in zip(rollout(fresh, seed), rollout(used, seed)):
        np.testing.assert_array_equal(a, b)
    fresh.close()
    used.close()


def test_robot_observation_never_contains_the_weights():
    """Different hidden weights, same seed and actions -> identical robot (and human) observations."""
    envs = [gym.make("humanaware/FeedingSawyer-v0", preference=s) for s in ("setting1", "setting3")]
    obs = [e.reset(seed=5)[0] for e in envs]
    np.testing.assert_array_equal(obs[0]["robot"], obs[1]["robot"])
    action = {k: np.full(s.shape, 0.3, np.float32) for k, s in envs[0].action_space.items()}
    steps = [e.step(action) for e in envs]
    np.testing.assert_array_equal(steps[0][0]["robot"], steps[1][0]["robot"])
    assert steps[0][1] == steps[1][1]  # the robot's reward is the task reward
    assert steps[0][4]["human_reward"] != steps[1][4]["human_reward"] or np.all(steps[0][4]["preference_features"] == 0)
    for e in envs:
        e.close()


@pytest.mark.parametrize("kwargs, match", [
    ({"preference": "setting9"}, "valid settings"),
    ({"preference_weights": [1, 2]}, "5 entries"),
    ({"preference_weights": {"speed": 1.0}}, "valid features"),
    ({"impairment": "blind"}, "valid values"),
    ({"gender": "x"}, "valid values"),
    ({"robot": "ur5"}, "valid robots"),
])
def test_bad_construction_arguments_name_the_valid_ones(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("humanaware/FeedingSawyer-v0", **kwargs)


def test_unknown_task_or_robot_in_helpers():
    with pytest.raises(ValueError, match="valid tasks"):
        humanaware_envs.env_id("scratching", "sawyer")
    with pytest.raises(ValueError, match="valid robots"):
        humanaware_envs.make("feeding", "stretch")


def test_bad_actions_are_rejected_and_close_twice_is_harmless():
    env = gym.make("humanaware/FeedingSawyer-v0").unwrapped
    env.reset(seed=0)
    good = {"robot": np.zeros(7), "human": np.zeros(4)}
    with pytest.raises(ValueError, match="shape"):
        env.step({"robot": np.zeros(6), "human": np.zeros(4)})
    with pytest.raises(ValueError, match="NaN"):
        env.step({"robot": np.full(7, np.nan), "human": np.zeros(4)})
    with pytest.raises(ValueError, match="keys"):
        env.step(np.zeros(11))
    env.step(good)
    env.close()
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(good)


def test_explicit_weights_override_the_setting():
    env = gym.make("humanaware/FeedingSawyer-v0", preference_weights={"particle_hit": 2.0})
    np.testing.assert_array_equal(env.unwrapped.true_preference_weights(), [0, 0, 0, 2.0, 0])
    env.close()


def test_rgb_array_render_is_headless():
    env = gym.make("humanaware/FeedingSawyer-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert frame.std() > 1.0  # not a blank image
    env.close()


def test_pettingzoo_view_ends_both_agents_at_success():
    """The scripted feeder succeeds: both agents terminate at that step (not truncated) and leave ``agents``."""
    from humanaware_envs.scripted import ScriptedFeeder

    env = parallel_env("humanaware/FeedingSawyer-v0", impairment="none")
    env.reset(seed=1)
    feeder, steps = ScriptedFeeder(env.env.unwrapped), 0
    while env.agents:
        _, _, terminations, truncations, infos = env.step(feeder())
        steps += 1
    env.close()
    assert infos["robot"]["success"] and steps < 200
    assert all(terminations.values()) and not any(truncations.values())


def test_rigid_water_rests_frozen_in_the_carried_cup_and_pours_once_tilted():
    """water='rigid_when_settled': the settled water is held in the cup (no contacts) until the lip pour tilts it,
    then is released inside the cup and simulated (it reaches the mouth)."""
    from humanaware_envs.scripted import scripted_robot

    with pytest.raises(ValueError, match=r"unknown water 'fast'; valid values: \['particles', 'rigid_when_settled'\]"):
        gym.make("humanaware/DrinkingSawyer-v0", water="fast")
    env = gym.make("humanaware/DrinkingSawyer-v0", impairment="none", terminate_on_success=False,
                   water="rigid_when_settled").unwrapped
    env.reset(seed=0)
    drinker, water, released = scripted_robot(env), env.particles, None
    for step in range(120):
        env.step(drinker())
        if step == 10:  # at rest in the upright cup, carried towards the mouth
            assert water.frozen.sum() == water.live.sum() == water.count
            assert not any(p.getContactPoints(bodyA=int(body), physicsClientId=env.client) for body in water.ids)
        if released is None and step > 10 and not water.frozen.any():
            released = step  # just put back, where the cup holds them now
            assert water.live.sum() == water.count and env._inside_tool(water.positions(range(water.count))).all()
    assert released is not None and water.in_mouth >= env.success_count
    env.close()
