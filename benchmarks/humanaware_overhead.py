"""Wall time per step of HumanAwarePPO against plain PPO on the same env and number of steps.

``python benchmarks/humanaware_overhead.py --steps 40000`` trains, one after the other and each on one
env in one process, (a) SB3's PPO with ``HumanCoTraining`` and (b) HumanAwarePPO (anticipation and
utility on, which also co-trains the person), on FeedingSawyer (setting1) with the same
``HumanInTheLoop`` observation and the same PPO settings. With 4000-step rollouts, 40k steps include two
predictor trainings and one posterior update (plus the warm-up batch) — the method's schedule.
Prints wall and CPU seconds per 1000 steps and the ratios (CPU is the one to read on a shared machine).
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from sb3_humanaware import HumanAwarePPO, HumanCoTraining, HumanInTheLoop
from sb3_humanaware.common.human_in_the_loop import EPISODE_METRIC_KEYS
from sb3_humanaware.humanaware_ppo.humanaware_ppo import ROBOT_POLICY_KWARGS

PPO_SETTINGS = {"n_steps": 4000, "batch_size": 250, "n_epochs": 10}


def env(reward_mode: str):
    return make_vec_env(
        lambda: HumanInTheLoop(gym.make("humanaware/FeedingSawyer-v0", preference="setting1"), "co-trained", reward_mode),
        n_envs=1, seed=0, monitor_kwargs={"info_keywords": EPISODE_METRIC_KEYS},
    )


def timed(model, steps: int, callback=None) -> tuple[float, float]:
    """Wall and CPU seconds (this process: everything runs in it) of ``model.learn(steps)``."""
    start, cpu = time.perf_counter(), time.process_time()
    model.learn(steps, callback=callback)
    return time.perf_counter() - start, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=40_000)
    parser.add_argument("--feedback", choices=("replay", "queries", "both"), default=None,
                        help="HumanAwarePPO's evidence (default: its default)")
    args = parser.parse_args()
    th.set_num_threads(1)
    ppo = PPO("MlpPolicy", env("misaligned"), seed=0, policy_kwargs=ROBOT_POLICY_KWARGS, **PPO_SETTINGS)
    ppo_wall, ppo_cpu = timed(ppo, args.steps, HumanCoTraining())
    utility_kwargs = {"feedback": args.feedback} if args.feedback else {}
    ours = HumanAwarePPO("MlpPolicy", env("estimated"), seed=0, **PPO_SETTINGS, utility_kwargs=utility_kwargs)
    ours_wall, ours_cpu = timed(ours, args.steps)
    per_k = lambda s: 1000 * s / args.steps  # noqa: E731
    print(f"PPO + HumanCoTraining: {per_k(ppo_wall):.2f} s wall, {per_k(ppo_cpu):.2f} s CPU / 1000 steps")
    print(f"HumanAwarePPO ({ours.utility_settings.feedback}): {per_k(ours_wall):.2f} s wall, {per_k(ours_cpu):.2f} s CPU / 1000 steps")
    print(f"ratio: wall {ours_wall / ppo_wall:.2f}, CPU {ours_cpu / ppo_cpu:.2f}")


if __name__ == "__main__":
    main()
