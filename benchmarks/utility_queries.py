"""Preference inference from pairwise queries on the real env: cos(ŵ, w_true) against the number of queries.

``python benchmarks/utility_queries.py --env humanaware/FeedingSawyer-v0 --setting setting1 --queries 40``

A robot that acts — by default the scripted feeder (:class:`humanaware_envs.scripted.ScriptedFeeder`) with
Gaussian action noise and a per-episode speed factor, so that episodes differ in how fast, how hard and how
cleanly the food arrives (for BedBathing, which the feeder does not serve, smoothed random actions), with the
scripted person; ``--model RUN_DIR`` (a run folder of ``sb3-humanaware run``, a ``feeding_learning.py`` folder or a HumanAwarePPO
zip) for a trained robot (acting on its saved observation normalisation, if any) and its
co-trained person — runs ``--episodes`` episodes. Their records [task return, Φ] are the queries' candidates.
The simulated person (:class:`~sb3_humanaware.common.oracle.PreferenceOracle`, explicit feedback) answers each query
Boltzmann-rationally on its own return (task + w·Φ) with ``--rationality`` per task-reward unit; only its answer
reaches the posterior (the defaults of :class:`~sb3_humanaware.humanaware_ppo.utility.posterior.PreferencePosterior`).

It prints cos(ŵ, w_true) every ``--every`` queries for active selection (mutual information) and for random
pairs (medians over ``--repeats`` answer/selection seeds), beside the prior mean's cos, all also over the
features that vary across the candidates only (one that never varies, e.g. particle hits under the scripted
feeder, cannot be inferred from any answer, which caps cos); then the shaping term's per-episode spread.
The last line is ``cos=<value>``, active selection after ``--queries`` queries.
"""
from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from humanaware_envs.scripted import ScriptedFeeder

from sb3_humanaware import HumanAwarePPO, HumanInTheLoop
from sb3_humanaware.common.oracle import PreferenceOracle
from sb3_humanaware.experiments.evaluation import evaluation_env, model_human
from sb3_humanaware.experiments.runs import load_run_model, run_statistics
from sb3_humanaware.humanaware_ppo.settings import QUERY_SELECTIONS
from sb3_humanaware.humanaware_ppo.utility.evidence import episode_record
from sb3_humanaware.humanaware_ppo.utility.posterior import PreferencePosterior
from sb3_humanaware.humanaware_ppo.utility.queries import ask_queries


class NoisyScriptedRobot:
    """The scripted feeder's robot action × a per-episode speed factor + Gaussian noise (smoothed random actions
    where the feeder does not apply); ``predict`` as an SB3 model's."""

    def __init__(self, env: HumanInTheLoop, noise: float, rng: np.random.Generator) -> None:
        self.base, self.noise, self.rng = env.unwrapped, noise, rng
        self.feeder = ScriptedFeeder(self.base) if hasattr(self.base, "delivery_point") else None
        self.shape = env.action_space.shape
        self.new_episode()

    def new_episode(self) -> None:
        self.speed = self.rng.uniform(0.3, 1.0)
        self.scale = self.rng.uniform(0.0, self.noise)
        self.drift = np.zeros(self.shape)
        if self.feeder is not None:
            self.feeder.reset()

    def predict(self, observation: np.ndarray, deterministic: bool = False) -> tuple[np.ndarray, None]:
        self.drift = 0.8 * self.drift + 0.2 * self.rng.standard_normal(self.shape)
        action = self.speed * self.feeder()["robot"] if self.feeder is not None else 0.5 * self.drift
        return np.clip(action + self.scale * self.rng.standard_normal(self.shape), -1.0, 1.0).astype(np.float32), None


def candidate_records(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray]:
    """The candidate episodes' records and the person's true weights (for the oracle and the score only)."""
    rng = np.random.default_rng(args.seed)
    if args.model:
        path = Path(args.model)
        if (path / "run.json").is_file():  # a run folder of sb3-humanaware train/run
            model, statistics = load_run_model(path), run_statistics(path)
        else:  # a benchmarks/feeding_learning.py folder or a zip
            model, statistics = HumanAwarePPO.load(path / "robot.zip" if path.is_dir() else path, device="cpu"), None
        person = model_human(model)
        if person is None:
            raise SystemExit(f"{args.model} holds no co-trained person")
        env = evaluation_env(args.env, args.setting, model, person, statistics)
        robot = model
    else:
        env = HumanInTheLoop(gym.make(args.env, preference=args.setting), human="scripted")
        robot = NoisyScriptedRobot(env, args.noise, rng)
    records = []
    for seed in rng.integers(2**31, size=args.episodes):
        if isinstance(robot, NoisyScriptedRobot):
            robot.new_episode()
        records.append(episode_record(env, robot, int(seed))[0])
    true_weights = env.unwrapped.true_preference_weights()
    env.close()
    return np.asarray(records), true_weights


def cosine(estimate: np.ndarray, true: np.ndarray) -> float:
    norm = np.linalg.norm(estimate) * np.linalg.norm(true)
    return float(estimate @ true / norm) if norm > 0 else 0.0


def curve(records: np.ndarray, true_weights: np.ndarray, selection: str, args: argparse.Namespace, repeat: int
          ) -> tuple[list[float], PreferencePosterior]:
    """cos after every ``--every`` queries (one answer/selection seed), and the final posterior."""
    posterior = PreferencePosterior(len(true_weights), seed=repeat)
    oracle = PreferenceOracle(true_weights, args.rationality, seed=repeat)
    rng, asked, cosines = np.random.default_rng(repeat), set(), []
    varies = records[:, 1:].std(axis=0) > 0
    for _ in range(0, args.queries, args.every):
        ask_queries(posterior, records, oracle, args.every, selection, rng, asked)
        posterior.update(None)
        estimate = posterior.raw_direction()
        cosines.append((cosine(estimate, true_weights), cosine(estimate[varies], true_weights[varies])))
    return cosines, posterior


def term_spread(records: np.ndarray, weights: np.ndarray) -> float:
    """Per-episode standard deviation of the term weights·Φ over the candidates, over the task return's."""
    return float((records[:, 1:] @ weights).std() / records[:, 0].std())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="humanaware/FeedingSawyer-v0")
    parser.add_argument("--setting", default="setting1")
    parser.add_argument("--queries", type=int, default=40)
    parser.add_argument("--every", type=int, default=5, help="report (and fully resample) every this many queries")
    parser.add_argument("--episodes", type=int, default=30, help="candidate episodes")
    parser.add_argument("--rationality", type=float, default=1.0, help="the person's β per task-reward unit")
    parser.add_argument("--noise", type=float, default=0.5, help="largest robot action noise (std)")
    parser.add_argument("--repeats", type=int, default=3, help="answer/selection seeds")
    parser.add_argument("--model", help="a HumanAwarePPO run folder (sb3-humanaware run's, or robot.zip inside) or zip, with its co-trained person")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.queries < 1 or args.every < 1 or args.episodes < 2:
        parser.error("--queries and --every must be >= 1 and --episodes >= 2")
    th.set_num_threads(1)
    start, cpu = time.perf_counter(), time.process_time()
    records, true_weights = candidate_records(args)
    utility = records[:, 0] + records[:, 1:] @ true_weights
    print(f"{args.env} {args.setting}: {len(records)} candidate episodes in {time.perf_counter() - start:.0f} s; "
          f"task return {records[:, 0].mean():.1f} ± {records[:, 0].std():.1f}, person's return "
          f"{utility.mean():.1f} ± {utility.std():.1f}")
    prior = PreferencePosterior(len(true_weights))
    prior.fit_scales(records)
    prior_cos = cosine(prior.raw_direction(prior.prior_direction()), true_weights)
    varies = records[:, 1:].std(axis=0) > 0
    ceiling = float(np.linalg.norm(true_weights[varies]) / np.linalg.norm(true_weights))
    print(f"features that vary over the candidates: {varies.astype(int).tolist()}; the best reachable cos "
          f"(a feature that never varies cannot be inferred): {ceiling:.3f}")
    runs = {selection: [curve(records, true_weights, selection, args, r) for r in range(args.repeats)]
            for selection in QUERY_SELECTIONS}
    results = {selection: np.median([c for c, _ in run], axis=0) for selection, run in runs.items()}  # (points, 2)
    prior_varying = cosine(prior.raw_direction(prior.prior_direction())[varies], true_weights[varies])
    print("| queries | cos active (information) | cos random | cos prior mean | the same over the features that vary: "
          "active | random | prior mean |")
    print("|---|---|---|---|---|---|---|")
    for i, n in enumerate(range(args.every, args.queries + 1, args.every)):
        (active, active_varying), (random, random_varying) = results["information"][i], results["random"][i]
        print(f"| {n} | {active:.3f} | {random:.3f} | {prior_cos:.3f} | {active_varying:.3f} | {random_varying:.3f} | "
              f"{prior_varying:.3f} |")
    prior.resample()  # no evidence: the prior's samples
    informed = runs["information"][0][1]
    shaped = informed.shaping(1.0)
    print("the robot's preference term, per-episode std over the candidates / the task return's std:")
    print(f"  true term w_true·Φ: {term_spread(records, true_weights):.2f}; uninformed (ŵ, no confidence, "
          f"no bound): {term_spread(records, prior.reward_weights(1.0)):.2f}; uninformed now: confidence "
          f"{prior.confidence():.2f}, term {term_spread(records, prior.shaping(1.0).weights):.2f}")
    print(f"  after {args.queries} active queries: confidence {shaped.confidence:.2f}, term {shaped.raw_spread_ratio:.2f} "
          f"before the bound, {term_spread(records, shaped.weights):.2f} after it (max 1)")
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(f"wall {time.perf_counter() - start:.0f} s, CPU {time.process_time() - cpu + children.ru_utime:.0f} s")
    print(f"cos={results['information'][-1][0]:.3f}")


if __name__ == "__main__":
    main()
