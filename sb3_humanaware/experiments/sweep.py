"""Grids of train + eval jobs on Ray: a local Ray started for the call, or an existing cluster (``address``).

Every job is one :class:`~sb3_humanaware.experiments.runs.RunSpec`: it trains (or resumes) the run and evaluates it,
in a Ray task with one CPU, writing into the run's folder under ``runs`` (which must be a path all
workers see), where ``sb3-humanaware table`` and ``plot`` find it.
"""
from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any, Sequence

from sb3_humanaware.experiments.runs import RunSpec, evaluate_run, train_run


def grid(algos: Sequence[str], envs: Sequence[str], settings: Sequence[str], seeds: Sequence[int], timesteps: int,
         params: dict[str, Any] | None = None, name: str = "", config: str | None = None) -> list[RunSpec]:
    """Every combination of algorithm, env, setting and seed, with the same steps, overrides and hyperparameter
    file (``config``: a path or a packaged preset's name; default each algorithm's packaged file)."""
    return [RunSpec(algo=a, env=e, setting=s, seed=k, timesteps=timesteps, name=name, params=dict(params or {}),
                    config=config) for a, e, s, k in itertools.product(algos, envs, settings, seeds)]


def run_job(spec: RunSpec, runs: str, episodes: int) -> dict[str, Any]:
    """Train then evaluate one run (in whichever process calls it); return its evaluation summary."""
    import torch as th

    th.set_num_threads(1)
    folder = train_run(spec, runs, progress=False)
    record = evaluate_run(folder, episodes=episodes)
    return {"folder": str(folder), "summary": record["summary"]}


def sweep(specs: list[RunSpec], runs: str | Path = "runs", episodes: int = 20, address: str | None = None,
          num_cpus: int | None = None) -> list[dict[str, Any]]:
    """Run the jobs on Ray, one CPU each; return their results in the order of ``specs``."""
    import ray

    if not specs:
        raise ValueError("the sweep has no jobs")
    runs = str(Path(runs).resolve())
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, num_cpus=None if address else num_cpus, include_dashboard=False,
                 log_to_driver=False, ignore_reinit_error=True)
    try:
        task = ray.remote(num_cpus=1)(run_job)
        return ray.get([task.remote(spec, runs, episodes) for spec in specs])
    finally:
        if started:
            ray.shutdown()
