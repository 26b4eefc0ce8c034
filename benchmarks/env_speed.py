"""Env steps per second over full episodes (resets included), random actions, one process.

``python benchmarks/env_speed.py --episodes 5`` measures every task with Sawyer,
every robot on Feeding, and SubprocVecEnv with 2 workers; it prints a Markdown
table with the reference simulator's numbers beside ours. Each row gives wall time
and CPU time (``time.process_time`` of this process: on a shared, loaded machine
wall time swings with the load, CPU time much less): env steps per wall-second,
env steps per CPU-second, CPU milliseconds per step and per reset. The physics
ceiling is the rate the env would reach if everything but PyBullet's
``stepSimulation`` (5 calls per env step) took no CPU time: no Python-side speed-up
can pass it.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import humanaware_envs  # noqa: F401
import pybullet
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import SubprocVecEnv

# Assistive Gym 1.0 on the reference kit (../shared/reference-sim: stock PyBullet with the fork's per-body gravity
# emulated, so that food and water settle as in the fork), env steps per CPU-second incl. reset, random actions:
# `python3 bench.py --task T --episodes 5` (steps_per_cpu_s_excl_emulation), measured beside this script on the
# same idle machine (docs/benchmarks.md, "Environment speed"). No reference figures for the other robots.
# 2026-12-21, 3 episodes from seed 0 (this machine's speed varies from day to day: compare the ratio column).
REFERENCE_FEEDING, REFERENCE_DRINKING, REFERENCE_BED_BATHING = 28.03, 6.24, 18.48
#: (env id, env kwargs, the reference's figure for the same task and robot)
ROWS: list[tuple[str, dict[str, Any], float | None]] = [
    ("humanaware/FeedingSawyer-v0", {}, REFERENCE_FEEDING),
    ("humanaware/DrinkingSawyer-v0", {}, REFERENCE_DRINKING),
    ("humanaware/DrinkingSawyer-v0", {"water": "rigid_when_settled"}, REFERENCE_DRINKING),
    ("humanaware/BedBathingSawyer-v0", {}, REFERENCE_BED_BATHING),
    ("humanaware/FeedingPR2-v0", {}, None),
    ("humanaware/FeedingBaxter-v0", {}, None),
    ("humanaware/FeedingJaco-v0", {}, None),
    ("humanaware/FeedingPanda-v0", {}, None),
]


@dataclass
class Speed:
    """One env's measurement over full episodes, resets included."""

    steps: int
    wall: float  # seconds
    cpu: float  # CPU seconds of this process
    reset_cpu: float  # CPU seconds inside reset
    physics_cpu: float  # CPU seconds inside stepSimulation
    resets: int

    def row(self, env_id: str, reference: float | None) -> str:
        per_cpu = self.steps / self.cpu
        ratio = f"{per_cpu / reference:.2f}×" if reference else "–"
        return (f"| {env_id} | {self.steps / self.wall:.0f} | {per_cpu:.1f} | {1e3 * self.cpu / self.steps:.2f} | "
                f"{1e3 * self.reset_cpu / self.resets:.0f} | {reference or '–'} | {ratio} | "
                f"{self.steps / self.physics_cpu:.0f} |")


class PhysicsClock:
    """CPU seconds spent inside ``pybullet.stepSimulation`` (the engine's own work), by wrapping it in this process."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._step = pybullet.stepSimulation

    def __enter__(self) -> "PhysicsClock":
        def timed(*args, **kwargs):
            start = time.process_time()
            try:
                return self._step(*args, **kwargs)
            finally:
                self.seconds += time.process_time() - start

        pybullet.stepSimulation = timed
        return self

    def __exit__(self, *exc) -> None:
        pybullet.stepSimulation = self._step


def single_process(env_id: str, episodes: int, seed: int = 0, **env_kwargs: Any) -> Speed:
    """Full random-action episodes of one env, resets included."""
    env = gym.make(env_id, **env_kwargs)
    env.action_space.seed(seed)
    env.reset(seed=seed)  # construction is not part of the measurement
    steps, reset_cpu = 0, 0.0
    with PhysicsClock() as physics:
        start, start_cpu = time.perf_counter(), time.process_time()
        for episode in range(episodes):
            reset_start = time.process_time()
            env.reset(seed=seed + episode)
            reset_cpu += time.process_time() - reset_start
            done = False
            while not done:
                _, _, terminated, truncated, _ = env.step(env.action_space.sample())
                steps += 1
                done = terminated or truncated
        wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    env.close()
    return Speed(steps, wall, cpu, reset_cpu, physics.seconds, episodes)


def subprocess_workers(env_id: str, episodes: int, n_envs: int = 2) -> float:
    """Total env steps per wall-second of ``n_envs`` SubprocVecEnv workers (the workers' CPU is not this
    process's). SB3 needs a flat action space; the two-agent Dict action is sampled per worker here."""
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
    print("| env | steps per wall-s | steps per CPU-s | CPU ms per step | CPU ms per reset | "
          "reference (steps per CPU-s) | ours / reference (CPU) | physics ceiling (steps per CPU-s) |")
    print("|---|---|---|---|---|---|---|---|")
    for env_id, kwargs, ref in ROWS:
        label = env_id + "".join(f", {key}={value}" for key, value in kwargs.items())
        print(single_process(env_id, args.episodes, **kwargs).row(label, ref), flush=True)
    sub = subprocess_workers("humanaware/FeedingSawyer-v0", args.episodes)
    print(f"| humanaware/FeedingSawyer-v0, SubprocVecEnv ×2 | {sub:.0f} | – | – | – | – | – | – |")


if __name__ == "__main__":
    main()
