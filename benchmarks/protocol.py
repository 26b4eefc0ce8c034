"""What the paper's protocol (episodes end at success) changes in the scripted robots' statistics.

``python benchmarks/protocol.py --seeds 20`` runs each task's scripted robot
(``humanaware_envs.scripted``) on the same seeds twice, with ``terminate_on_success=True`` (the default
as the paper trains and evaluates) and ``False`` (every episode 200 steps), and
prints per task: the success rate with its Wilson 95 % interval, the episode length, the task and human
returns, and each preference penalty Σ_t w_i φ_i with the setting's true weights (what the paper's tables
report), as mean ± s.e.m. over the seeds. Success is the same under both (it is never lost once reached);
the sums after the success step are what the old protocol counted and the paper does not.
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import humanaware_envs  # noqa: F401
import numpy as np
from humanaware_envs.scripted import run_episode

from sb3_humanaware.experiments.evaluation import wilson_interval

TASKS = ("humanaware/FeedingSawyer-v0", "humanaware/FeedingJaco-v0", "humanaware/DrinkingJaco-v0",
         "humanaware/BedBathingSawyer-v0")


def _episodes(env_id: str, seeds: range, setting: str, terminate: bool) -> list[dict[str, float]]:
    env = gym.make(env_id, preference=setting, impairment="none", terminate_on_success=terminate)
    weights = env.unwrapped.true_preference_weights()
    names = env.unwrapped.preference_feature_names
    rows = []
    for seed in seeds:
        totals = run_episode(env, seed=seed)
        totals.update({f"penalty/{n}": w * totals[f"feature/{n}"] for n, w in zip(names, weights)})
        rows.append(totals)
    env.close()
    return rows


def _cell(values: list[float]) -> str:
    array = np.asarray(values)
    return f"{array.mean():.2f} ± {array.std(ddof=1) / np.sqrt(len(array)):.2f}"


def _rate(rows: list[dict[str, float]]) -> str:
    successes = sum(row["success"] for row in rows)
    low, high = wilson_interval(successes, len(rows))
    return f"{successes / len(rows):.2f} [{low:.2f}, {high:.2f}]"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--setting", default="setting1")
    parser.add_argument("--env", action="append", help=f"env id (repeatable; default: {', '.join(TASKS)})")
    args = parser.parse_args()
    for env_id in args.env or TASKS:
        cpu, wall = time.process_time(), time.perf_counter()
        runs = {terminate: _episodes(env_id, range(args.seeds), args.setting, terminate) for terminate in (True, False)}
        print(f"\n{env_id}, {args.setting}, scripted robot, seeds 0-{args.seeds - 1}, no impairment "
              f"({time.process_time() - cpu:.0f} s CPU, {time.perf_counter() - wall:.0f} s wall)\n")
        print("| | ends at success (paper, default) | 200 steps |\n|---|---|---|")
        print(f"| success rate [Wilson 95 %] | {_rate(runs[True])} | {_rate(runs[False])} |")
        keys = ["steps", "task_reward", "human_reward", *(k for k in runs[True][0] if k.startswith("penalty/"))]
        for key in keys:
            print(f"| {key} | {_cell([r[key] for r in runs[True]])} | {_cell([r[key] for r in runs[False]])} |")


if __name__ == "__main__":
    main()
