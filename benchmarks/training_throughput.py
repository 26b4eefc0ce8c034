"""Training throughput of HumanAwarePPO on FeedingSawyer: how many envs, which VecEnv, where the person acts.

``python benchmarks/training_throughput.py --steps 20000`` trains a fresh HumanAwarePPO (setting1, the shipped
PPO settings: 4000 rollout steps in all, minibatches of 250, 10 epochs; anticipation and utility on) for
``--steps`` steps in each configuration, one after the other:

- ``1-dummy-per-env``: one env, the person inside it;
- ``2-subproc-per-env``: 2 SubprocVecEnv workers, the person inside each (its forward in every worker);
- ``2-subproc-batched``: 2 SubprocVecEnv workers, the person batched above them (the default now).

It prints wall time and CPU time per 1000 steps: the main process's, its workers' (read with psutil
while they run: the forkserver's children are not in this process's RUSAGE_CHILDREN) and their sum. On a
loaded machine wall time mostly measures the others' load, so it also prints the critical path main CPU +
the busiest worker's CPU: main and workers take turns each step while the workers step side by side, so
that is about the wall time on an idle 2-core machine (a lower bound: it leaves out the pipes' latency and
the workers' step-to-step imbalance). Every process runs torch on one thread. Then it times the person's
forward alone, per env against batched.
"""
from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np
import psutil
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from sb3_humanaware import CoTrainedHuman, HumanAwarePPO, HumanInTheLoop, make_human_vec_env
from sb3_humanaware.common.human_in_the_loop import EPISODE_METRIC_KEYS
from sb3_humanaware.humanaware_ppo.humanaware_ppo import ROLLOUT_STEPS

ENV_ID = "humanaware/FeedingSawyer-v0"
CONFIGS = {"1-dummy-per-env": (1, DummyVecEnv, False), "2-subproc-per-env": (2, SubprocVecEnv, False),
           "2-subproc-batched": (2, SubprocVecEnv, True)}


def per_env_person() -> gym.Env:
    th.set_num_threads(1)  # in a worker: the person's forward on one thread
    return HumanInTheLoop(gym.make(ENV_ID, preference="setting1"), human="co-trained", reward_mode="estimated")


def training_env(n_envs: int, vec_env_cls: type, batched: bool) -> VecEnv:
    if batched:
        return make_human_vec_env(ENV_ID, n_envs, reward_mode="estimated", env_kwargs={"preference": "setting1"},
                                  seed=0, vec_env_cls=vec_env_cls)
    return make_vec_env(per_env_person, n_envs=n_envs, seed=0, vec_env_cls=vec_env_cls,
                        monitor_kwargs={"info_keywords": EPISODE_METRIC_KEYS})


def cpu_seconds(processes: list[psutil.Process]) -> np.ndarray:
    """User + system CPU seconds so far of this process and of each of ``processes``."""
    return np.array([time.process_time(), *(sum(p.cpu_times()[:2]) for p in processes)])


def train(name: str, steps: int) -> dict[str, Any]:
    n_envs, vec_env_cls, batched = CONFIGS[name]
    env = training_env(n_envs, vec_env_cls, batched)
    base = env.unwrapped
    workers = [psutil.Process(p.pid) for p in getattr(base, "processes", [])]
    model = HumanAwarePPO("MlpPolicy", env, n_steps=ROLLOUT_STEPS // n_envs, seed=0)
    wall, cpu = time.perf_counter(), cpu_seconds(workers)
    model.learn(steps)
    wall, cpu = time.perf_counter() - wall, cpu_seconds(workers) - cpu
    env.close()
    per_k = 1000 / steps
    workers = cpu[1:] if len(cpu) > 1 else np.zeros(1)
    return {"config": name, "wall": per_k * wall, "main": per_k * cpu[0], "workers": per_k * workers.sum(),
            "cpu": per_k * cpu.sum(), "critical": per_k * (cpu[0] + workers.max())}


def person_forward(n_envs: int, repeats: int = 2000) -> tuple[float, float]:
    """Microseconds per vector step of the co-trained person's forward: once per env, and batched."""
    observation_space = gym.spaces.Box(-np.inf, np.inf, (23,), np.float32)
    person = CoTrainedHuman(observation_space, gym.spaces.Box(-1.0, 1.0, (4,), np.float32))
    person.synced = True
    observations = np.random.default_rng(0).normal(size=(n_envs, 23)).astype(np.float32)
    rngs = [np.random.default_rng(i) for i in range(n_envs)]
    start = time.process_time()
    for _ in range(repeats):
        for i in range(n_envs):
            person.decide(observations[i:i + 1], rngs[i:i + 1])
    per_env = time.process_time() - start
    start = time.process_time()
    for _ in range(repeats):
        person.decide(observations, rngs)
    batched = time.process_time() - start
    return 1e6 * per_env / repeats, 1e6 * batched / repeats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    args = parser.parse_args()
    th.set_num_threads(1)
    print(f"load average before: {' '.join(f'{x:.1f}' for x in psutil.getloadavg())}")
    print("| configuration | wall | CPU, all processes | main | workers | main + busiest worker |\n|---|---|---|---|---|---|")
    for name in args.configs:
        row = train(name, args.steps)
        print(f"| {row['config']} | " + " | ".join(f"{row[k]:.2f}" for k in ("wall", "cpu", "main", "workers", "critical"))
              + " |", flush=True)
    print(f"load average after: {' '.join(f'{x:.1f}' for x in psutil.getloadavg())}")
    print("\n| envs | person forward per env (µs CPU / vector step) | batched (µs CPU / vector step) |\n|---|---|---|")
    for n_envs in (1, 2, 8):
        per_env, batched = person_forward(n_envs)
        print(f"| {n_envs} | {per_env:.0f} | {batched:.0f} |")


if __name__ == "__main__":
    main()
