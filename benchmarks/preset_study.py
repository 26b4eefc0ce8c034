"""The preset study: candidate hyperparameters side by side, as single-env runs two at a time (one per core).

``python benchmarks/preset_study.py --algo ppo --timesteps 200000 --runs runs/presets --candidates paper normalize``
trains every candidate (and seed) with ``sb3-humanaware run --algo ALGO --name ALGO-<candidate>`` from the
``paper`` preset (``--config paper``: the method's settings) plus the candidate's overrides
(:data:`CANDIDATES`), on one env with the configs' 4000-step
rollout (``n_envs:1 n_steps:4000``; a candidate may set its own), ``--jobs`` runs at a time. A run that was
interrupted resumes from its checkpoint when the study is started again; a finished one is only read.
It then prints one row per candidate and seed: success and human reward of the last 100 training episodes
(``episodes.csv``), the 20-episode evaluation's success (Wilson interval) and human reward (``eval.json``), and
the run's wall and CPU minutes (this call's; 0 for a run that was already finished).
"""
from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from command_time import run_timed

from sb3_humanaware.experiments.evaluation import format_cell, markdown_table
from sb3_humanaware.experiments.runs import RunSpec, recent_training

WIDE = "policy_kwargs:dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=nn.Tanh, log_std_init=-0.5)"
#: Each candidate's overrides of the packaged config (``--params`` words), by name.
CANDIDATES: dict[str, list[str]] = {
    "paper": [],  # the method's preset (--config paper)
    "normalize": ["normalize:True"],  # VecNormalize: observations and rewards (rl-zoo's PyBullet presets)
    "normalize_reward": ["normalize:dict(norm_obs=False, norm_reward=True)"],
    "normalize_epochs20": ["normalize:True", "n_epochs:20"],
    "normalize_batch125": ["normalize:True", "batch_size:125"],
    "normalize_lr1e-3": ["normalize:True", "learning_rate:0.001"],
    "normalize_rollout2000": ["normalize:True", "n_steps:2000", "batch_size:125"],
    "normalize_std0": ["normalize:True", "policy_kwargs:dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), "
                       "activation_fn=nn.Tanh, log_std_init=0.0)"],
    # the person's part: the robot with a person who holds still (no co-training), evaluated with it
    "normalize_still_person": ["normalize:True", "env_wrapper:[{'sb3_humanaware.common.human_in_the_loop.HumanInTheLoop': "
                               "{'human': 'still', 'reward_mode': 'misaligned', 'history_length': 0}}]",
                               "vec_env_wrapper:[]", "callback:['sb3_humanaware.common.episode_metrics.EpisodeMetrics']"],
    "normalize_wide": ["normalize:True", WIDE],
    # the learning rate annealed linearly to 0 at the budget's end (rl_zoo3's lin_ schedule; resumed runs keep it)
    "normalize_lin": ["normalize:True", "learning_rate:lin_3e-4"],
    "normalize_lin_wide": ["normalize:True", "learning_rate:lin_3e-4", WIDE],
    # an entropy bonus against the starts where the arm must change configuration (failure_modes.py)
    "normalize_lin_ent": ["normalize:True", "learning_rate:lin_3e-4", "ent_coef:0.01"],
    # and the person's learning rate annealed with the robot's progress (HumanCoTraining(learning_rate=...))
    "normalize_lin_person_lin": ["normalize:True", "learning_rate:lin_3e-4",
                                 "callback:[{'sb3_humanaware.common.co_training.HumanCoTraining': {'learning_rate': 'lin_3e-4'}}, "
                                 "'sb3_humanaware.common.episode_metrics.EpisodeMetrics']"],
}
ONE_ENV = ["n_envs:1", "n_steps:4000"]
#: Candidates trained (and so evaluated) with a person who holds still.
STILL_PERSON = frozenset({"normalize_still_person"})


def run_folder(runs: Path, algo: str, candidate: str, env: str, setting: str, seed: int) -> Path:
    return RunSpec(algo=algo, env=env, setting=setting, seed=seed, name=f"{algo}-{candidate}").folder(runs)


def train(args: argparse.Namespace, candidate: str, seed: int) -> tuple[float, float]:
    """Train and evaluate one run (resuming it if it was interrupted); its wall and CPU seconds."""
    folder = run_folder(args.runs, args.algo, candidate, args.env, args.setting, seed)
    if (folder / "eval.json").is_file():
        return 0.0, 0.0
    folder.mkdir(parents=True, exist_ok=True)
    command = ["sb3-humanaware", "run", "--algo", args.algo, "--env", args.env, "--setting", args.setting,
               "--timesteps", str(args.timesteps), "--name", f"{args.algo}-{candidate}", "--runs", str(args.runs),
               "--config", "paper",
               "--seed", str(seed), "--no-progress", "--human", "still" if candidate in STILL_PERSON else "co-trained",
               "--params", *ONE_ENV, *CANDIDATES[candidate]]
    with (folder.parent / f"seed{seed}.log").open("a") as log:
        code, wall, cpu, _ = run_timed(command, stdout=log)
    if code != 0:
        raise SystemExit(f"{candidate} seed {seed} failed (exit {code}); see {folder.parent / f'seed{seed}.log'}")
    return wall, cpu


def row(args: argparse.Namespace, candidate: str, seed: int, wall: float, cpu: float) -> list[str]:
    folder = run_folder(args.runs, args.algo, candidate, args.env, args.setting, seed)
    training = recent_training(folder)
    evaluation = json.loads((folder / "eval.json").read_text())["summary"]
    return [candidate, str(seed), f"{training['success']:.2f}", f"{training['human_reward']:.1f}",
            format_cell(*evaluation["success"]), format_cell(*evaluation["human_reward"], digits=1),
            f"{wall / 60:.1f}", f"{cpu / 60:.1f}"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="ppo", choices=("ppo", "humanaware_ppo", "ppo_coopt"))
    parser.add_argument("--env", default="humanaware/FeedingSawyer-v0")
    parser.add_argument("--setting", default="setting1")
    parser.add_argument("--timesteps", type=int, default=200_000)
    parser.add_argument("--runs", type=Path, default=Path("runs/presets"))
    parser.add_argument("--candidates", nargs="+", default=["paper", "normalize"], choices=sorted(CANDIDATES))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--jobs", type=int, default=2, help="runs at a time (one core each)")
    args = parser.parse_args()
    jobs = [(candidate, seed) for candidate in args.candidates for seed in args.seeds]
    with ThreadPoolExecutor(args.jobs) as pool:
        times = list(pool.map(lambda job: train(args, *job), jobs))
    header = ["candidate", "seed", "train success (last 100)", "train human reward (last 100)", "eval success",
              "eval human reward", "wall min", "CPU min"]
    print(f"{args.algo} on {args.env} ({args.setting}), {args.timesteps} steps, one env per run, {args.jobs} at a time\n")
    print(markdown_table(header, [row(args, *job, *time) for job, time in zip(jobs, times)]))


if __name__ == "__main__":
    sys.exit(main())
