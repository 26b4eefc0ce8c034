"""Demo: run scripted-robot episodes and print the task and preference metrics.

``python -m humanaware_envs.demo --env humanaware/FeedingSawyer-v0 --episodes 5``
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import humanaware_envs  # noqa: F401  (registers the ids)
from humanaware_envs.scripted import run_episode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="humanaware/FeedingSawyer-v0",
                        help="any id: the task's scripted robot feeds, pours (Drinking) or wipes (Bed Bathing)")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--preference", default="setting1")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    env = gym.make(args.env, preference=args.preference, impairment="none")
    rows = []
    start = time.perf_counter()
    for episode in range(args.episodes):
        totals = run_episode(env, seed=args.seed + episode)
        rows.append(totals)
        print(f"episode {episode}: success={int(totals['success'])} progress={int(totals['progress'])} "
              f"task_reward={totals['task_reward']:.1f} human_reward={totals['human_reward']:.1f}")
    elapsed = time.perf_counter() - start
    env.close()
    print(f"\n{args.env}, {args.preference}, {args.episodes} episodes ({elapsed:.1f} s)")
    for key in rows[0]:
        values = np.array([r[key] for r in rows])
        print(f"  {key:28s} {values.mean():10.3f} ± {values.std():.3f}")


if __name__ == "__main__":
    main()
