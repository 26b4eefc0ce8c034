"""HumanAwarePPO: drop-in construction, one iteration in order, privacy, save/load, ablations, SB3 tooling."""
from __future__ import annotations

import csv

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from fake_env import FAKE_ID, make_fake, one_torch_thread  # noqa: F401
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_humanaware import HumanAwarePPO, HumanCoTraining, HumanInTheLoop
from sb3_humanaware.humanaware_ppo.anticipation import PredictorTraining
from sb3_humanaware.humanaware_ppo.utility import UtilityUpdate
from sb3_humanaware.humanaware_ppo.utility.evidence import (
    episode_record,
    replay_record,
    synthetic_demonstrations,
)

SMALL = {"n_steps": 200, "batch_size": 100, "n_epochs": 2}


def small(anticipation: dict | None = None, **utility) -> dict:
    """Tiny budgets, with extra options of the anticipation and the utility module."""
    return {**SMALL, "anticipation_kwargs": {"interval": 2, "epochs": 2, **(anticipation or {})},
            "utility_kwargs": {"interval": 2, **utility}}
pytestmark = pytest.mark.filterwarnings("ignore:the co-trained human acts with its untrained")


def _vec(human: str = "co-trained", reward_mode: str = "estimated", n_envs: int = 2, seed: int = 0, **env_kwargs):
    return make_vec_env(make_fake, n_envs=n_envs, seed=seed,
                        env_kwargs={"human": human, "reward_mode": reward_mode, **env_kwargs})


def _progress(model: HumanAwarePPO, tmp_path) -> list[dict[str, str]]:
    with open(tmp_path / "progress.csv") as handle:
        return list(csv.DictReader(handle))


def test_mlp_policy_from_an_id_a_two_agent_env_a_wrapped_env_and_a_vec_env():
    for env in (FAKE_ID, gym.make(FAKE_ID), HumanInTheLoop(gym.make(FAKE_ID), "co-trained", "estimated"), _vec()):
        model = HumanAwarePPO("MlpPolicy", env, **small(), seed=0, n_envs=1)  # (an id's default, 2 workers: test_vec_env)
        assert model.policy.features_extractor.features_dim == 25 + 4
        assert model.human_learner is not None
    model.learn(400)
    assert model.num_timesteps == 400 and model.human_learner.num_timesteps == 400


def test_wrong_envs_and_settings_get_clear_messages():
    with pytest.raises(ValueError, match="reward_mode='estimated'"):
        HumanAwarePPO("MlpPolicy", _vec(reward_mode="misaligned"))
    with pytest.raises(ValueError, match="reward_mode='misaligned'"):
        HumanAwarePPO("MlpPolicy", _vec(reward_mode="coopt"), utility=False)
    with pytest.raises(ValueError, match="HumanInTheLoop"):
        HumanAwarePPO("MlpPolicy", make_vec_env("Pendulum-v1"))
    with pytest.raises(ValueError, match="history"):
        HumanAwarePPO("MlpPolicy", HumanInTheLoop(gym.make(FAKE_ID), "still", "estimated", history_length=0))
    for kwargs, message in (
        ({"anticipation_kwargs": {"foresight": "far"}}, "foresight"),
        ({"anticipation_kwargs": {"architecture": "lstm"}}, "architecture"),
        ({"anticipation_kwargs": {"interval": 0}}, "interval must be an integer >= 1"),
        ({"anticipation_kwargs": {"predictor": "mlp"}}, r"unknown key\(s\) \['predictor'\]; allowed: \['foresight'"),
        ({"utility_kwargs": {"merge_ratio": 2.0}}, "merge_ratio"),
        ({"utility_kwargs": {"feedback": "demos"}}, "'replay', 'queries', 'both'"),
        ({"utility_kwargs": {"feedback": "queries", "query_budget": 0}}, "query_budget"),
        ({"utility_kwargs": {"feedback": "both", "queries_per_update": -2}}, "queries_per_update"),
        ({"utility_kwargs": {"query_rationality": -1.0}}, "query_rationality"),
        ({"utility_kwargs": {"rationality": "high"}}, "rationality"),
        ({"utility_kwargs": {"merge": "rowwise"}}, "merge"),
        ({"utility_kwargs": {"query_selection": "volume"}}, "query_selection"),
        ({"utility_kwargs": {"preference_max_spread": 0.0}}, "preference_max_spread"),
        ({"utility_kwargs": {"success_gate_episodes": 0}}, "success_gate_episodes"),
        ({"human_learning_rate": "cos_3e-4"}, "lin_<number>"),
        ({"n_envs": 0}, "n_envs"),
    ):
        with pytest.raises(ValueError, match=message):
            HumanAwarePPO("MlpPolicy", FAKE_ID, n_envs=kwargs.pop("n_envs", 1), **kwargs)
    model = HumanAwarePPO("MlpPolicy", _vec(), **small())
    with pytest.raises(ValueError, match="HumanCoTraining"):
        model.learn(200, callback=HumanCoTraining())


def test_a_run_logs_the_methods_scalars_and_the_predictor_beats_constant_velocity(tmp_path):
    model = HumanAwarePPO("MlpPolicy", _vec(), **small(), seed=0, env_kwargs={})
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(2400)
    rows = _progress(model, tmp_path)
    keys = set(rows[-1])
    for key in ("anticipation/val_mse", "anticipation/val_mse_constant_velocity",
                "anticipation/val_mse_hold_last_frame", "utility/cos_true", "utility/confidence", "utility/term_spread",
                "utility/rationality_demonstration", "utility/evidence", "utility/cos_true_prior_mean", "utility/gate",
                "utility/w_velocity", "metrics/human_reward", "metrics/success", "metrics/penalty_high_forces",
                "human/ep_rew_mean", "rollout/ep_rew_mean"):
        assert key in keys, key
    fits = [r for r in rows if r["anticipation/val_mse"]]
    assert len(fits) >= 3
    last = fits[-1]
    assert float(last["anticipation/val_mse"]) < float(last["anticipation/val_mse_constant_velocity"])
    assert model.posterior.n_updates >= 2 and model.posterior.has_estimate
    assert sum(len(e) for e in model.posterior.evidence) > 3  # one posterior over every round's evidence


@pytest.mark.parametrize("feedback", ["queries", "both"])
def test_query_feedback_asks_within_its_budgets_and_logs_the_answers(tmp_path, feedback):
    model = HumanAwarePPO("MlpPolicy", _vec(), **small(feedback=feedback, queries_per_update=3, query_budget=5,
                                                    counterfactual_episodes=2), seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(1600)  # 4 rollouts of 400 steps: updates after rollouts 2 and 4
    rows = _progress(model, tmp_path)
    asked = [float(r["utility/queries"]) for r in rows if r.get("utility/queries")]
    assert asked == [3.0, 5.0] and model.utility_update.queries_asked == 5
    kinds = {e.kind for e in model.posterior.evidence}
    assert kinds == ({"answer"} if feedback == "queries" else {"answer", "demonstration"})
    assert model.posterior.has_estimate


def test_a_loaded_model_pushes_its_estimate_into_the_envs_before_its_first_rollout(tmp_path):
    model = HumanAwarePPO("MlpPolicy", _vec(), **small(), seed=0)
    demonstrations, alternatives = synthetic_demonstrations(np.array([0.25, 0.01, 0.5, 10.0, 10.0]),
                                                            np.array([1.0, 20.0, 5.0, 10.0, 2.0, 1.0]), 100, 300, 20.0,
                                                            np.random.default_rng(0))
    model.posterior.update(demonstrations, alternatives)  # a confident estimate
    model.utility_update.recent_successes.extend([1.0, 0.0])
    model.save(tmp_path / "model.zip")
    loaded = HumanAwarePPO.load(tmp_path / "model.zip", env=_vec(seed=4))
    settings = loaded.utility_settings
    expected = loaded.posterior.shaping(settings.preference_scale, settings.preference_max_spread).weights
    assert np.any(expected)

    class FirstStep(BaseCallback):
        def _on_step(self) -> bool:
            if not hasattr(self, "seen"):
                self.seen = self.training_env.get_attr("_estimate"), self.training_env.get_attr("_gate")
            return True

    probe = FirstStep()
    loaded.learn(200, callback=probe, reset_num_timesteps=False)
    estimates, gates = probe.seen
    for estimate in estimates:
        np.testing.assert_allclose(estimate, expected)
    assert gates == [0.5, 0.5]
    assert len(loaded.posterior.evidence) == len(model.posterior.evidence)


def test_one_iteration_runs_ppo_then_the_predictor_then_the_utility_module(monkeypatch):
    calls: list[str] = []

    def spy(owner: type, name: str, label: str) -> None:
        original = getattr(owner, name)
        monkeypatch.setattr(owner, name, lambda *args, **kwargs: calls.append(label) or original(*args, **kwargs))

    spy(PPO, "train", "ppo")
    spy(PredictorTraining, "fit", "predictor")
    spy(UtilityUpdate, "update", "posterior")
    spy(UtilityUpdate, "push_shaping", "shaping")
    model = HumanAwarePPO("MlpPolicy", _vec(), **small(), seed=0)
    model.learn(2000)  # 5 rollouts of 400 steps: the predictor after 1, 3 and 5, the posterior after 2 and 4
    assert calls == ["shaping",  # a loaded or resumed model's first rollout already sees its estimate
                     "ppo", "predictor", "shaping", "ppo", "posterior", "shaping", "ppo", "predictor", "shaping",
                     "ppo", "posterior", "shaping", "ppo", "predictor", "shaping"]


def test_replay_alternatives_pair_each_latest_episode_with_its_still_person_replay(monkeypatch):
    model = HumanAwarePPO("MlpPolicy", _vec(), **small(alternatives="replay", counterfactual_episodes=3), seed=0)
    calls = []
    update = model.posterior.update
    monkeypatch.setattr(model.posterior, "update", lambda d, a=None: calls.append((np.shape(d), np.shape(a))) or update(d, a))
    model.learn(1600)
    assert calls and all(call == ((3, 6), (3, 1, 6)) for call in calls)
    assert model.posterior.has_estimate


def test_an_episode_replays_exactly_from_its_seed_and_robot_actions():
    def still_person_env() -> HumanInTheLoop:
        return HumanInTheLoop(gym.make("humanaware/FeedingSawyer-v0", preference="setting1"), human="still")

    env = still_person_env()
    env.action_space.seed(0)

    class RandomRobot:
        def predict(self, observation, deterministic=False):
            return env.action_space.sample(), None

    record, actions = episode_record(env, RandomRobot(), seed=5)
    assert actions.shape == (200, 7)
    np.testing.assert_array_equal(replay_record(still_person_env(), 5, actions), record)
    assert not np.array_equal(replay_record(still_person_env(), 6, actions), record)


def test_tensorboard_gets_the_methods_scalars(tmp_path):
    model = HumanAwarePPO("MlpPolicy", _vec(), **small(), seed=0, tensorboard_log=str(tmp_path))
    model.learn(1600)
    (run,) = (tmp_path).iterdir()
    events = EventAccumulator(str(run)).Reload()
    tags = set(events.Tags()["scalars"])
    assert {"anticipation/val_mse", "utility/gate", "utility/cos_true", "metrics/human_reward"} <= tags
    assert run.name.startswith("HumanAwarePPO")


def _runs_by_setting(feedback: str, people: tuple[dict, dict] = ({"preference": "setting0"}, {"preference": "setting4"})
                     ) -> list[HumanAwarePPO]:
    runs = []
    for person in people:
        model = HumanAwarePPO("MlpPolicy", _vec(human="scripted", **person),
                              **small(feedback=feedback, queries_per_update=10, query_rationality=50.0), seed=3)
        model.learn(1200)
        runs.append(model)
    return runs


def test_the_robot_side_never_sees_the_true_weights():
    """From interaction alone (a person that ignores its weights), runs that differ only in the true weights are
    identical: the posterior, the policy and the predictor."""
    a, b = _runs_by_setting("replay")
    np.testing.assert_array_equal(a.posterior.samples, b.posterior.samples)
    for p, q in zip(a.policy.parameters(), b.policy.parameters()):
        th.testing.assert_close(p, q, rtol=0, atol=0)
    for p, q in zip(a.predictor.parameters(), b.predictor.parameters()):
        th.testing.assert_close(p, q, rtol=0, atol=0)
    assert not np.array_equal(a.env.env_method("true_preference_weights")[0], b.env.env_method("true_preference_weights")[0])


def test_the_persons_answers_are_what_reveals_its_weights():
    """With queries the person answers from its own weights: only that bit differs, and the posterior follows it."""
    moving, pressing = ({"preference_weights": {"velocity": 100.0}}, {"preference_weights": {"force_nontarget": 100.0}})
    a, b = _runs_by_setting("both", (moving, pressing))
    assert a.utility_update.queries_asked == b.utility_update.queries_asked > 0
    assert not np.array_equal(a.posterior.samples, b.posterior.samples)


def test_ppo_gradients_do_not_change_the_predictor():
    model = HumanAwarePPO("MlpPolicy", _vec(), **small(), seed=0)
    model.learn(400)
    predictor_ids = {id(p) for p in model.predictor.parameters()}
    assert not predictor_ids & {id(p) for group in model.policy.optimizer.param_groups for p in group["params"]}
    assert not any(key.startswith("features_extractor") for key in model.policy.state_dict())
    before = [p.detach().clone() for p in model.predictor.parameters()]
    policy_before = [p.detach().clone() for p in model.policy.parameters()]
    PPO.train(model)  # PPO's update alone (HumanAwarePPO.train also refits the predictor when due)
    assert all(th.equal(p, q) for p, q in zip(before, model.predictor.parameters()))
    assert not all(th.equal(p, q) for p, q in zip(policy_before, model.policy.parameters()))


def test_save_load_keeps_predictor_posterior_human_and_counters_and_continues(tmp_path):
    model = HumanAwarePPO("MlpPolicy", _vec(), **small({"foresight": 8}, merge_ratio=0.1), seed=0,
                          human_learning_rate="lin_1e-3")
    model.learn(1200)
    model.save(tmp_path / "model.zip")
    env = _vec(seed=9)
    observations = env.reset()
    loaded = HumanAwarePPO.load(tmp_path / "model.zip", env=env)
    expected, _ = model.predict(observations, deterministic=True)
    actions, _ = loaded.predict(observations, deterministic=True)
    np.testing.assert_array_equal(actions, expected)
    np.testing.assert_array_equal(loaded.posterior.samples, model.posterior.samples)
    assert loaded.posterior.n_updates == model.posterior.n_updates
    assert loaded.human_timesteps == model.human_learner.num_timesteps == 1200
    assert loaded.utility_settings.merge_ratio == 0.1 and loaded.policy.features_extractor.foresight == 8
    assert loaded.utility_update.recent_successes == model.utility_update.recent_successes
    for learner in (model.human_learner, loaded.human_learner):  # the person's annealed learning rate
        assert learner.lr_schedule(1.0) == pytest.approx(1e-3) and learner.lr_schedule(0.25) == pytest.approx(2.5e-4)
    for p, q in zip(model.human_learner.policy.parameters(), loaded.human_learner.policy.parameters()):
        th.testing.assert_close(p, q, rtol=0, atol=0)
    standalone = HumanAwarePPO.load(tmp_path / "model.zip")  # predict() needs no env
    np.testing.assert_array_equal(standalone.predict(observations, deterministic=True)[0], expected)
    loaded.learn(400, reset_num_timesteps=False)
    assert loaded.num_timesteps == 1600 and loaded.human_learner.num_timesteps == 1600


@pytest.mark.parametrize(("kwargs", "features"), [
    ({"anticipation": False}, 25), ({"anticipation_kwargs": {"foresight": 0}}, 29),
    ({"anticipation_kwargs": {"foresight": 5}}, 29), ({"utility": False}, 29),
    ({"anticipation_kwargs": {"architecture": "transformer"}, "utility_kwargs": {"merge_ratio": 0.5}}, 29),
])
def test_ablation_switches(kwargs, features):
    reward_mode = "misaligned" if kwargs.get("utility") is False else "estimated"
    options = small(kwargs.pop("anticipation_kwargs", None), **kwargs.pop("utility_kwargs", {}))
    model = HumanAwarePPO("MlpPolicy", _vec(reward_mode=reward_mode), **options, seed=0, **kwargs)
    assert model.policy.features_extractor.features_dim == features
    model.learn(400)
    assert (model.predictor is None) == (kwargs.get("anticipation") is False)


def test_eval_callback_and_evaluate_policy_work():
    model = HumanAwarePPO("MlpPolicy", _vec(), **small(), seed=0)
    eval_env = _vec(human="scripted", n_envs=1, seed=7)
    model.learn(400, callback=EvalCallback(eval_env, eval_freq=100, n_eval_episodes=1, verbose=0))
    mean, _ = evaluate_policy(model, eval_env, n_eval_episodes=1)
    assert np.isfinite(mean)


def test_an_episode_that_ends_at_success_replays_to_the_same_end():
    """The paper's protocol: a successful episode is short; its paired replay stops at the same success step."""
    from humanaware_envs.scripted import ScriptedFeeder

    def still_person_env() -> HumanInTheLoop:
        return HumanInTheLoop(gym.make("humanaware/FeedingSawyer-v0", preference="setting1", impairment="none"),
                              human="still")

    env = still_person_env()

    class Feeder:
        def predict(self, observation, deterministic=False):
            if env.unwrapped._steps == 0:
                self.feeder = ScriptedFeeder(env.unwrapped)
            return self.feeder()["robot"], None

    record, actions = episode_record(env, Feeder(), seed=1)
    assert len(actions) < 200  # ended at success, not at the time limit
    replay_env = still_person_env()
    np.testing.assert_array_equal(replay_record(replay_env, 1, np.concatenate([actions, actions])), record)
    assert replay_env.unwrapped._steps == len(actions)  # stopped at its own success, not when the actions ran out
