"""Does the robot learn?  A long training run on FeedingSawyer (``--setting``, default setting1) with a co-trained person.

``python benchmarks/feeding_learning.py --algo ppo --steps 500000 --out runs/learning/ppo`` trains plain
PPO on the misaligned reward (task only, the robot's own observation); ``--algo humanaware_ppo`` trains
HumanAwarePPO (anticipation + utility). Both share the robot's PPO settings (:data:`ROBOT_PPO_KWARGS`),
one env, and the person co-trained with the method's settings. The run writes TensorBoard logs, a
``0.monitor.csv`` with every training episode's metrics, checkpoints, the final models, and
``summary.json``: the metrics of the last 100 training episodes and of 20 evaluation episodes (sampled
actions, seeds 1000…, the co-trained person; ``--evaluate-only`` evaluates a saved run again).
Results go into docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from humanaware_envs.preferences import resolve_preference_weights
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env

from sb3_humanaware import HumanAwarePPO, HumanCoTraining, HumanInTheLoop
from sb3_humanaware.common.human_in_the_loop import EPISODE_METRIC_KEYS
from sb3_humanaware.experiments.evaluation import evaluate, evaluation_env, model_human, summarise

ENV_ID = "humanaware/FeedingSawyer-v0"
#: The robot's PPO settings for both algorithms: 4000-step rollouts as the method, SB3 minibatches.
ROBOT_PPO_KWARGS = {
    "n_steps": 4000,
    "batch_size": 250,
    "n_epochs": 10,
    "learning_rate": 3e-4,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "policy_kwargs": {"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": th.nn.Tanh, "log_std_init": -0.5},
}


def make_env(reward_mode: str, history_length: int, setting: str):
    def factory() -> gym.Env:
        return HumanInTheLoop(gym.make(ENV_ID, preference=setting), human="co-trained",
                              reward_mode=reward_mode, history_length=history_length)
    return factory


def build(algo: str, out: Path, seed: int, setting: str, feedback: str = "replay"):
    """The model and its callbacks (``feedback``: HumanAwarePPO's evidence, see docs/humanaware_ppo.md)."""
    checkpoints = CheckpointCallback(100_000, str(out / "checkpoints"), name_prefix="robot")
    if algo == "ppo":
        env = make_vec_env(make_env("misaligned", 0, setting), n_envs=1, seed=seed, monitor_dir=str(out),
                           monitor_kwargs={"info_keywords": EPISODE_METRIC_KEYS})
        model = PPO("MlpPolicy", env, seed=seed, tensorboard_log=str(out / "tb"), verbose=0, **ROBOT_PPO_KWARGS)
        return model, CallbackList([HumanCoTraining(save_path=out / "human.zip"), checkpoints])
    env = make_vec_env(make_env("estimated", 10, setting), n_envs=1, seed=seed, monitor_dir=str(out),
                       monitor_kwargs={"info_keywords": EPISODE_METRIC_KEYS})
    model = HumanAwarePPO("MlpPolicy", env, seed=seed, tensorboard_log=str(out / "tb"), verbose=0,
                          utility_kwargs={"feedback": feedback},
                          **ROBOT_PPO_KWARGS)
    return model, checkpoints


def training_summary(monitor: Path, last: int = 100) -> dict[str, float]:
    """Mean of each episode metric over the last ``last`` training episodes."""
    with monitor.open() as handle:
        handle.readline()  # Monitor's JSON header
        rows = list(csv.DictReader(handle))[-last:]
    return {key: float(np.mean([float(row[key]) for row in rows])) for key in ("r", *EPISODE_METRIC_KEYS)}


def evaluate_saved(algo: str, out: Path, episodes: int, setting: str) -> dict[str, list[float]]:
    """The final model against its co-trained person: the paper's columns, mean and 95 % CI half-width."""
    model_class = PPO if algo == "ppo" else HumanAwarePPO
    model = model_class.load(out / "robot.zip", device="cpu")
    human = model_human(model) or f"frozen:{out / 'human.zip'}"
    env = evaluation_env(ENV_ID, setting, model, human)
    return {key: list(value) for key, value in summarise(evaluate(model, env, episodes=episodes)).items()}


def preference_report(model: HumanAwarePPO, setting: str) -> dict[str, object]:
    """cos(ŵ, w_true) of the posterior, and of the prior's mean under the same scales (what the prior alone gives)."""
    utility = model.posterior
    true = resolve_preference_weights(setting, None)
    cos = lambda w: float(w @ true / np.linalg.norm(true))  # noqa: E731
    return {"cos_posterior": cos(utility.raw_direction()),
            "cos_prior_mean": cos(utility.raw_direction(utility.prior_direction())),
            "w_hat_unit": utility.raw_direction().tolist(), "w_hat_task_units": utility.reward_weights(1.0).tolist(),
            "updates": utility.n_updates}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=("ppo", "humanaware_ppo"), required=True)
    parser.add_argument("--steps", type=int, default=500_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--setting", default="setting1")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--feedback", choices=("replay", "queries", "both"), default="replay",
                        help="HumanAwarePPO's evidence: passive replays, the person's answers to queries, or both")
    parser.add_argument("--episodes", type=int, default=20, help="evaluation episodes after training")
    parser.add_argument("--evaluate-only", action="store_true", help="evaluate the run saved in --out")
    args = parser.parse_args()
    th.set_num_threads(1)
    if args.evaluate_only:
        summary = json.loads((args.out / "summary.json").read_text())
        summary["evaluation"] = evaluate_saved(args.algo, args.out, args.episodes, args.setting)
        if args.algo == "humanaware_ppo":
            summary["preference"] = preference_report(HumanAwarePPO.load(args.out / "robot.zip"), args.setting)
        (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
        print(json.dumps(summary, indent=2))
        return
    args.out.mkdir(parents=True, exist_ok=True)
    model, callback = build(args.algo, args.out, args.seed, args.setting, args.feedback)
    start = time.perf_counter()
    model.learn(args.steps, callback=callback, progress_bar=False)
    wall = time.perf_counter() - start
    model.save(args.out / "robot.zip")
    summary = {"algo": args.algo, "setting": args.setting, "steps": model.num_timesteps, "wall_s": wall,
               "last_100_training_episodes": training_summary(args.out / "0.monitor.csv"),
               "evaluation": evaluate_saved(args.algo, args.out, args.episodes, args.setting)}
    if args.algo == "humanaware_ppo":
        summary["preference"] = preference_report(model, args.setting)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
