"""Wall time per step of HumanAwarePPO against plain PPO on the same env and number of steps.

``python benchmarks/humanaware_overhead.py --steps 40000`` trains, one after the other and each on one
env in one process, (a) SB3's PPO with ``HumanCoTraining`` and (b) HumanAwarePPO (anticipation and
utility on, which also co-trains the person), on FeedingSawyer (setting1) with the same
``HumanInTheLoop`` observation and the same PPO settings. With 4000-step rollouts, 40k steps include two
predictor trainings and one posterior update (plus the warm-up batch) — the method's schedule.
Prints seconds per 1000 steps and the ratio.
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from sb3_humanaware import EPISODE_METRIC_KEYS, HumanAwarePPO, HumanCoTraining, HumanInTheLoop
from sb3_humanaware.ppo import ROBOT_POLICY_KWARGS

PPO_SETTINGS = {"n_steps": 4000, "batch_size": 250, "n_epochs": 10}


def env(reward_mode: str):
    return make_vec_env(
        lambda: HumanInTheLoop(gym.make("humanaware/FeedingSawyer-v0", preference="setting1"), "co-trained", reward_mode),
        n_envs=1, seed=0, monitor_kwargs={"info_keywords": EPISODE_METRIC_KEYS},
    )


def timed(model, steps: int, callback=None) -> float:
    start = time.perf_counter()
    model.learn(steps, callback=callback)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=40_000)
    args = parser.parse_args()
    th.set_num_threads(1)
    ppo = PPO("MlpPolicy", env("misaligned"), seed=0, policy_kwargs=ROBOT_POLICY_KWARGS, **PPO_SETTINGS)
    ppo_seconds = timed(ppo, args.steps, HumanCoTraining())
    ours = HumanAwarePPO("MlpPolicy", env("estimated"), seed=0, **PPO_SETTINGS)
    ours_seconds = timed(ours, args.steps)
    per_k = lambda s: 1000 * s / args.steps  # noqa: E731
    print(f"PPO + HumanCoTraining: {per_k(ppo_seconds):.2f} s / 1000 steps")
    print(f"HumanAwarePPO:         {per_k(ours_seconds):.2f} s / 1000 steps")
    print(f"ratio: {ours_seconds / ppo_seconds:.2f}")


if __name__ == "__main__":
    main()
