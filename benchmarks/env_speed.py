"""Env steps per second over full episodes (resets included), random actions, one process.

``python benchmarks/env_speed.py --episodes 5`` measures every task with Sawyer,
every robot on Feeding, and SubprocVecEnv with 2 workers; it prints a Markdown
table with the reference simulator's numbers beside ours. The physics ceiling is
the rate the env would reach if everything but PyBullet's ``stepSimulation``
(5 calls per env step) took no time: no Python-side speed-up can pass it.
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import pybullet
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

import humanaware_envs  # noqa: F401

# Assistive Gym 1.0, stock PyBullet, same machine kind, episodes incl. reset (steps/s)
REFERENCE = {
    "humanaware/FeedingSawyer-v0": 93,
    "humanaware/DrinkingSawyer-v0": 20,
    "humanaware/BedBathingSawyer-v0": 60,
    "humanaware/FeedingPR2-v0": 59,
    "humanaware/FeedingBaxter-v0": 53,
    "humanaware/FeedingJaco-v0": 107,
    "humanaware/FeedingPanda-v0": None,
}


class PhysicsClock:
    """Seconds spent inside ``pybullet.stepSimulation`` (the engine's own work), by wrapping it in this process."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._step = pybullet.stepSimulation

    def __enter__(self) -> "PhysicsClock":
        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return self._step(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - start

        pybullet.stepSimulation = timed
        return self

    def __exit__(self, *exc) -> None:
        pybullet.stepSimulation = self._step


def single_process(env_id: str, episodes: int, seed: int = 0) -> tuple[float, float]:
    """Steps per second, and the ceiling: steps per second of ``stepSimulation`` time alone."""
    env = gym.make(env_id)
    env.action_space.seed(seed)
    env.reset(seed=seed)  # construction is not part of the measurement
    steps = 0
    with PhysicsClock() as physics:
        start = time.perf_counter()
        for episode in range(episodes):
            env.reset(seed=seed + episode)
            done = False
            while not done:
                _, _, terminated, truncated, _ = env.step(env.action_space.sample())
                steps += 1
                done = terminated or truncated
        elapsed = time.perf_counter() - start
    env.close()
    return steps / elapsed, steps / physics.seconds


def subprocess_workers(env_id: str, episodes: int, n_envs: int = 2) -> float:
    """SB3 needs a flat action space; the two-agent Dict action is sampled per worker here."""
    vec = make_vec_env(env_id, n_envs=n_envs, seed=0, vec_env_cls=SubprocVecEnv)
    vec.reset()
    space = vec.action_space
    steps = 0
    start = time.perf_counter()
    for _ in range(episodes * 200):
        actions = [space.sample() for _ in range(n_envs)]
        vec.step_async(actions)
        vec.step_wait()
        steps += n_envs
    elapsed = time.perf_counter() - start
    vec.close()
    return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=5)
    args = parser.parse_args()
    print("| env | ours (steps/s) | reference (steps/s) | speed-up | physics ceiling (steps/s) | ceiling / reference |")
    print("|---|---|---|---|---|---|")
    for env_id, ref in REFERENCE.items():
        ours, ceiling = single_process(env_id, args.episodes)
        ratio = f"{ours / ref:.1f}×" if ref else "–"
        ceiling_ratio = f"{ceiling / ref:.1f}×" if ref else "–"
        print(f"| {env_id} | {ours:.0f} | {ref or '–'} | {ratio} | {ceiling:.0f} | {ceiling_ratio} |", flush=True)
    sub = subprocess_workers("humanaware/FeedingSawyer-v0", args.episodes)
    print(f"| humanaware/FeedingSawyer-v0, SubprocVecEnv ×2 | {sub:.0f} | – | "
          f"{sub / REFERENCE['humanaware/FeedingSawyer-v0']:.1f}× | – | – |")


if __name__ == "__main__":
    main()
