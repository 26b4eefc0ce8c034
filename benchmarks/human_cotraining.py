"""Does the co-trained person learn?  Its episode reward before and after co-training.

``python benchmarks/human_cotraining.py --steps 100000`` trains the person (human PPO with the
method's settings, ``HumanCoTraining``) on FeedingSawyer (setting1) next to a still robot (the
robot's actions are replaced by zeros), so any change in the person's return is its own
learning.  2 SubprocVecEnv workers.  Prints the mean human episode reward of the episodes
before the first human update and of the last 50 episodes.
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

from sb3_humanaware import HumanCoTraining, HumanInTheLoop
from sb3_humanaware.common.co_training import HUMAN_ROLLOUT_STEPS


class StillRobot(gym.ActionWrapper):
    """The robot holds still whatever its policy says."""

    def action(self, action):
        return np.zeros_like(action)


class RecordingCoTraining(HumanCoTraining):
    """``HumanCoTraining`` that also keeps every finished episode's human reward, in order."""

    def __init__(self) -> None:
        super().__init__()
        self.history: list[float] = []

    def _on_step(self) -> bool:
        self.history.extend(i["episode_human_reward"] for i in self.locals["infos"] if "episode_human_reward" in i)
        return super()._on_step()


def make_env() -> gym.Env:
    env = gym.make("humanaware/FeedingSawyer-v0", preference="setting1")
    return StillRobot(HumanInTheLoop(env, human="co-trained"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=100_000)
    args = parser.parse_args()
    th.set_num_threads(1)
    env = make_vec_env(make_env, n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    model = PPO("MlpPolicy", env, seed=0, n_steps=2048)
    human = RecordingCoTraining()
    start = time.perf_counter()
    model.learn(args.steps, callback=human)
    wall = time.perf_counter() - start
    env.close()
    rewards = human.history
    before = np.array(rewards[: HUMAN_ROLLOUT_STEPS // 200])  # episodes of the first human rollout
    after = np.array(rewards[-50:])
    sem = lambda x: x.std() / np.sqrt(len(x))  # noqa: E731
    print(f"{args.steps} steps, {len(rewards)} episodes, {wall:.0f} s")
    print(f"human episode reward: initial policy {before.mean():.1f} ± {sem(before):.1f} "
          f"-> last 50 episodes {after.mean():.1f} ± {sem(after):.1f}")


if __name__ == "__main__":
    main()
