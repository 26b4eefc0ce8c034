"""Fidelity gate for physics levers: does a cheaper simulation keep the task's statistics?

``python benchmarks/fidelity.py --lever residual_threshold --seeds 20`` runs the task's scripted
robot (``humanaware_envs.scripted``) on the same seeds in a *baseline* and a *candidate* env,
interleaved in one process, and prints one Markdown table per task: success, task reward, the
progress (particles in the mouth / targets cleared), spills and each preference feature
(episode sums) as mean ± s.e.m. over the seeds, the paired difference candidate − baseline with
its s.e.m., and the verdict of the adoption rule:

    a lever passes only if, for every row, |Δ| ≤ 2 · s.e.m.(Δ) and |Δ| ≤ 5 % · |baseline mean|
    (a row where both versions agree on every seed, Δ = 0 exactly, passes).

Episodes have a fixed length of 200 steps whatever happens (``terminate_on_success=False``:
no early end at success), so the sums are comparable with full-episode statistics. Below each table: env steps per CPU-second
(``time.process_time``, env ``reset`` and ``step`` only, resets included) of both versions,
measured interleaved.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import gymnasium as gym
import humanaware_envs  # noqa: F401
import numpy as np
import pybullet as p
from humanaware_envs.registration import EPISODE_STEPS
from humanaware_envs.scripted import scripted_robot
from humanaware_envs.tasks.base import AssistiveEnv

GATE_SEMS = 2.0
GATE_FRACTION = 0.05
PYBULLET_RESIDUAL_THRESHOLD = 1e-7  # PyBullet's default solverResidualThreshold

Setup = Callable[[AssistiveEnv], None]


def _no_setup(env: AssistiveEnv) -> None:
    """Leave the env as constructed."""


def _residual_threshold(value: float) -> Setup:
    def setup(env: AssistiveEnv) -> None:
        p.setPhysicsEngineParameter(solverResidualThreshold=value, physicsClientId=env.client)
    return setup


def _food_dynamics(**dynamics: float) -> Setup:
    """``changeDynamics`` on every food / water particle (e.g. ``frictionAnchor=1``)."""
    def setup(env: AssistiveEnv) -> None:
        for body in env.particles.ids:
            p.changeDynamics(int(body), -1, **dynamics, physicsClientId=env.client)
    return setup


def _single_substep(env: AssistiveEnv) -> None:
    """One solver pass per 0.02 s stepSimulation instead of 4, with the motor gain ×4 (same joint speed)."""
    p.setPhysicsEngineParameter(numSubSteps=0, physicsClientId=env.client)
    env.motor_gain = type(env).motor_gain * max(type(env).solver_substeps, 1)


@dataclass(frozen=True)
class Version:
    """One side of a comparison: env kwargs and a setup applied to the unwrapped env after construction."""

    kwargs: dict[str, Any] = field(default_factory=dict)
    setup: Setup = _no_setup


@dataclass(frozen=True)
class Lever:
    """A physics lever: what changes, on which env ids, baseline and candidate."""

    description: str
    env_ids: tuple[str, ...]
    baseline: Version
    candidate: Version


LEVERS: dict[str, Lever] = {
    "residual_threshold": Lever(
        "PyBullet solverResidualThreshold 1e-7 (default) -> 1e-4: the solver stops iterating early",
        ("humanaware/FeedingSawyer-v0", "humanaware/DrinkingJaco-v0", "humanaware/BedBathingSawyer-v0"),
        Version(setup=_residual_threshold(PYBULLET_RESIDUAL_THRESHOLD)),
        Version(setup=_residual_threshold(1e-4)),
    ),
    "food_friction_anchor": Lever(
        "Feeding: friction anchors on the food particles (PyBullet frictionAnchor=1)",
        ("humanaware/FeedingSawyer-v0",),
        Version(),
        Version(setup=_food_dynamics(frictionAnchor=1)),
    ),
    "food_contact_threshold": Lever(
        "Feeding: food particles' contactProcessingThreshold 0 (contacts processed only when touching)",
        ("humanaware/FeedingSawyer-v0",),
        Version(),
        Version(setup=_food_dynamics(contactProcessingThreshold=0.0)),
    ),
    "placement_pool": Lever(
        "robot base and arm start drawn from the precomputed pool (envs/data/placements.npz) instead of "
        "Assistive Gym's scored search at every reset (placement='search')",
        ("humanaware/FeedingSawyer-v0", "humanaware/FeedingPR2-v0", "humanaware/FeedingBaxter-v0",
         "humanaware/FeedingPanda-v0", "humanaware/FeedingJaco-v0", "humanaware/BedBathingSawyer-v0",
         "humanaware/DrinkingSawyer-v0"),
        Version(kwargs={"placement": "search"}),
        Version(),
    ),
    "drinking_single_substep": Lever(
        "Drinking: PyBullet numSubSteps 4 -> 0 (one 0.02 s solve per stepSimulation), motor gain 0.005 -> 0.02",
        ("humanaware/DrinkingJaco-v0", "humanaware/DrinkingPanda-v0"),
        Version(),
        Version(setup=_single_substep),
    ),
    "drinking_rigid_water": Lever(
        "Drinking: water at rest in a near-upright cup held rigid in it (water='rigid_when_settled'), simulated "
        "again once the cup tilts past 20 degrees",
        ("humanaware/DrinkingSawyer-v0",),
        Version(),
        Version(kwargs={"water": "rigid_when_settled"}),
    ),
}


def run_fixed_episode(env: AssistiveEnv, seed: int) -> tuple[dict[str, float], float, int]:
    """One scripted episode of exactly ``EPISODE_STEPS`` steps; (totals, env CPU seconds, env steps)."""
    robot = scripted_robot(env)
    cpu = time.process_time()
    env.reset(seed=seed)
    env_cpu = time.process_time() - cpu
    totals = {"success": 0.0, "task_reward": 0.0, "progress": 0.0}
    features = np.zeros(len(env.preference_feature_names))
    info: dict[str, Any] = {}
    for _ in range(EPISODE_STEPS):
        action = robot()
        cpu = time.process_time()
        _, reward, _, _, info = env.step(action)
        env_cpu += time.process_time() - cpu
        totals["task_reward"] += reward
        features += info["preference_features"]
    totals["success"] = float(info["success"])
    totals["progress"] = float(info["task_progress"])
    particles = getattr(env, "particles", None)
    if particles is not None:
        totals["spilled"] = float(particles.count - particles.in_mouth - particles.live.sum())
    totals.update({f"feature/{n}": float(v) for n, v in zip(env.preference_feature_names, features)})
    return totals, env_cpu, EPISODE_STEPS


def _make(env_id: str, version: Version, impairment: str) -> AssistiveEnv:
    env = gym.make(env_id, impairment=impairment, terminate_on_success=False, **version.kwargs).unwrapped
    version.setup(env)
    return env


def compare(lever: Lever, env_id: str, seeds: int, impairment: str = "none") -> dict[str, Any]:
    """Paired episodes, baseline and candidate alternating seed by seed."""
    envs = {"baseline": _make(env_id, lever.baseline, impairment), "candidate": _make(env_id, lever.candidate, impairment)}
    rows: dict[str, dict[str, list[float]]] = {"baseline": {}, "candidate": {}}
    cpu = {"baseline": 0.0, "candidate": 0.0}
    steps = {"baseline": 0, "candidate": 0}
    for seed in range(seeds):
        for side, env in envs.items():
            totals, seconds, n = run_fixed_episode(env, seed)
            cpu[side] += seconds
            steps[side] += n
            for key, value in totals.items():
                rows[side].setdefault(key, []).append(value)
    for env in envs.values():
        env.close()
    return {"rows": rows, "steps_per_cpu_second": {s: steps[s] / cpu[s] for s in cpu}}


def gate(baseline: np.ndarray, candidate: np.ndarray) -> tuple[float, float, bool]:
    """(paired Δ mean, its s.e.m., passes the adoption rule)."""
    delta = candidate - baseline
    mean, sem = float(delta.mean()), _sem(delta)
    if np.all(delta == 0):
        return mean, sem, True
    passes = abs(mean) <= GATE_SEMS * sem and abs(mean) <= GATE_FRACTION * abs(float(baseline.mean()))
    return mean, sem, passes


def _sem(x: np.ndarray) -> float:
    return float(x.std(ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan")


def table(result: dict[str, Any]) -> tuple[str, bool]:
    """Markdown table of one comparison and whether every row passes."""
    lines = ["| metric (episode sum) | baseline | candidate | Δ (paired) | abs(Δ) / s.e.m. | abs(Δ) / abs(mean) | gate |",
             "|---|---|---|---|---|---|---|"]
    all_pass = True
    base, cand = result["rows"]["baseline"], result["rows"]["candidate"]
    for key in base:
        b, c = np.asarray(base[key]), np.asarray(cand[key])
        mean, sem, passes = gate(b, c)
        all_pass &= passes
        z = abs(mean) / sem if sem > 0 else (0.0 if mean == 0 else np.inf)
        share = abs(mean) / abs(b.mean()) if b.mean() != 0 else (0.0 if mean == 0 else np.inf)
        lines.append(f"| {key} | {b.mean():.3f} ± {_sem(b):.3f} | {c.mean():.3f} ± {_sem(c):.3f} | "
                     f"{mean:+.3f} ± {sem:.3f} | {z:.2f} | {share:.1%} | {'pass' if passes else '**fail**'} |")
    speed = result["steps_per_cpu_second"]
    lines.append("")
    lines.append(f"Env steps per CPU-second incl. reset: baseline {speed['baseline']:.1f}, candidate "
                 f"{speed['candidate']:.1f} ({speed['candidate'] / speed['baseline']:.2f}×).")
    return "\n".join(lines), all_pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--lever", choices=sorted(LEVERS), required=True)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--env", action="append", help="restrict to these env ids (default: the lever's)")
    parser.add_argument("--impairment", default="none", help="the person's impairment (default none)")
    args = parser.parse_args()
    lever = LEVERS[args.lever]
    env_ids = args.env or lever.env_ids
    unknown = sorted(set(env_ids) - set(lever.env_ids))
    if unknown:
        parser.error(f"lever {args.lever!r} does not apply to {unknown}; it applies to {list(lever.env_ids)}")
    print(f"Lever `{args.lever}`: {lever.description}. {args.seeds} paired seeds, scripted robot, "
          f"impairment {args.impairment}, {EPISODE_STEPS}-step episodes. Rule: |Δ| ≤ {GATE_SEMS:g} s.e.m.(Δ) "
          f"and |Δ| ≤ {GATE_FRACTION:.0%} of |baseline mean| on every row.\n")
    verdicts = []
    for env_id in env_ids:
        cpu = time.process_time()
        text, passes = table(compare(lever, env_id, args.seeds, args.impairment))
        verdicts.append(passes)
        print(f"### {env_id}: {'passes' if passes else 'fails'} the gate "
              f"({time.process_time() - cpu:.0f} CPU-s)\n\n{text}\n", flush=True)
    print(f"Verdict: {'adopt' if all(verdicts) else 'do not adopt'} `{args.lever}`.")


if __name__ == "__main__":
    main()
