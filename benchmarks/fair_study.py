"""The fair results study on FeedingSawyer (issue 30): its arms, and one command per run.

``python benchmarks/fair_study.py plan`` prints every arm and its training parameters.
``python benchmarks/fair_study.py run ARM --setting S --seed K`` trains the run (or resumes it from its latest
checkpoint: the same command), evaluates it on the study's starts twice (its co-trained person: ``eval.json``;
one common scripted person: ``eval-scripted-...``) and collects it into ``results/fair30/``.
``python benchmarks/fair_study.py keep`` lists what to commit of the runs in progress (studies/README.md).
``python benchmarks/fair_study.py report`` writes ``docs/RESULTS.md`` from ``results/fair30/`` alone (its
``FINDINGS.md``, written by hand from the tables, first).

Stages (issue 30): the budget pilot (PPO and co-opt, setting1, seed 0, 1M against the study's 300k); the
headroom (PPO and co-opt, 3 seeds) on setting1 and setting2, whose stakes are large (PPO's weighted preference
penalties: −22.5 and −21.6 to −30.5 per episode), and one seed each on setting0, setting3 and setting4, whose
stakes (−3.6, −0.4, −1.1) already bound their headroom below the 5 that the confirmatory stage needs (co-opt can
win back at most PPO's penalties plus the task reward PPO leaves); then every arm with 5 seeds on the settings
whose headroom is at least 5. A 300k run of FeedingSawyer costs about 1.3 CPU-hours (about 62 env steps per
CPU-second with the person co-trained, two runs side by side).

Every arm has the shipped preset's PPO settings and budget, one env per run (``n_envs: 1, n_steps: 4000``: the
same 4000-step rollouts as the preset's two workers, so that two runs share the two cores) and the same
evaluation starts. Runs live in ``studies/fair30/`` while they train (``studies/README.md``).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from humanaware_envs.preferences import PREFERENCE_SETTINGS

from sb3_humanaware.common.files import write_atomically
from sb3_humanaware.experiments import results
from sb3_humanaware.experiments.checkpoints import TrainingInterrupted
from sb3_humanaware.experiments.evaluation import markdown_table
from sb3_humanaware.experiments.runs import (
    RunSpec,
    evaluate_run,
    evaluation_name,
    finished,
    latest_checkpoint,
    train_run,
    trained_steps,
)

ENV = "humanaware/FeedingSawyer-v0"
BUDGET = 300_000
RUNS = Path("studies/fair30")
RESULTS = Path("results")
STUDY = "fair30"
PILOT_RUNS, PILOT = Path("studies/pilot30"), "pilot30"  # the budget pilot: other budgets than BUDGET
EPISODES, FIRST_SEED = 200, 2000
COMMON_PERSON = "scripted"
ONE_ENV = {"n_envs": 1, "n_steps": 4000}
#: label -> (algorithm, parameters beside ONE_ENV). Labels are the run's --name (the algorithm's key for the two
#: baselines, so that their folders are the CLI's).
ARMS: dict[str, tuple[str, dict[str, object]]] = {
    "ppo": ("ppo", {}),  # misaligned: the task reward only
    "ppo_coopt": ("ppo_coopt", {}),  # the oracle: the person's own reward (it reads the true weights)
    "humanaware_ppo-replay": ("humanaware_ppo", {"utility_kwargs": {"feedback": "replay"}}),  # the paper's method
    "humanaware_ppo": ("humanaware_ppo", {}),  # ours: demonstrations and 200 answers (feedback: both)
    "queries_only": ("humanaware_ppo", {"anticipation": False, "utility_kwargs": {"feedback": "queries"}}),
    "humanaware_ppo-no_utility": ("humanaware_ppo", {"utility": False}),  # Table 4
    "humanaware_ppo-no_anticipation": ("humanaware_ppo", {"anticipation": False}),  # Table 4
    "td3": ("td3", {}),  # Table 1's other rows, 2 seeds
    "maddpg": ("maddpg", {}),
}
#: Arms whose own config has no n_envs / n_steps (off-policy): their parameters are the shipped ones.
OFF_POLICY = {"td3", "maddpg"}


def spec(arm: str, setting: str, seed: int, budget: int = BUDGET) -> RunSpec:
    """The run of one arm on one setting and seed (``budget``: the study's, or the budget pilot's)."""
    if arm not in ARMS:
        raise SystemExit(f"unknown arm {arm!r}; the study's arms: {', '.join(ARMS)}")
    algo, params = ARMS[arm]
    return RunSpec(algo=algo, env=ENV, setting=setting, seed=seed, timesteps=budget, name="" if arm == algo else arm,
                   params={**(ONE_ENV if arm not in OFF_POLICY else {}), **params})


def run(arm: str, setting: str, seed: int, progress: bool = False, budget: int = BUDGET) -> Path:
    """Train (or resume), evaluate with the co-trained and the common person, collect; return the results folder.
    Another ``budget`` than the study's is the budget pilot: its runs go to ``studies/pilot30/``, ``results/pilot30/``."""
    runs, study = (RUNS, STUDY) if budget == BUDGET else (PILOT_RUNS, PILOT)
    folder = train_run(spec(arm, setting, seed, budget), runs, progress=progress)
    evaluate_run(folder, episodes=EPISODES, seed=FIRST_SEED, name="eval")
    evaluate_run(folder, episodes=EPISODES, human=COMMON_PERSON, seed=FIRST_SEED,
                 name=evaluation_name(COMMON_PERSON, EPISODES, FIRST_SEED, False))
    return results.collect(folder, RESULTS, study)


def kept_paths(runs: Path = RUNS) -> list[Path]:
    """What a session commits of each run under ``runs`` (studies/README.md): its files, TensorBoard, the zoo's
    logs and final model, and, while it is unfinished, its latest checkpoint only."""
    paths: list[Path] = []
    for folder in sorted(path.parent for path in runs.glob("*/*/*/seed*/run.json")):
        paths += [p for p in sorted(folder.iterdir()) if p.is_file() and p.name != "run.lock"]
        paths += [folder / "tb"] if (folder / "tb").is_dir() else []
        paths += [p for zoo_run in sorted(folder.glob("zoo/*/*")) for p in sorted(zoo_run.iterdir())
                  if p.name != "checkpoints"]
        latest = None if finished(folder) else latest_checkpoint(folder)
        paths += [latest[0]] if latest is not None else []
    return paths


def main(argv: list[str] | None = None) -> int | None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("plan", help="the arms and their parameters")
    one = commands.add_parser("run", help="train, evaluate and collect one run")
    one.add_argument("arm", choices=list(ARMS))
    one.add_argument("--setting", required=True, choices=sorted(PREFERENCE_SETTINGS))
    one.add_argument("--seed", type=int, required=True)
    one.add_argument("--progress", action="store_true")
    one.add_argument("--budget", type=int, default=BUDGET, help=f"steps (default {BUDGET:,}; another: the pilot)")
    keep = commands.add_parser("keep", help="the paths to commit of every run in studies/fair30/ (studies/README.md)")
    keep.add_argument("--runs", type=Path, default=RUNS, help=f"the runs' root (default {RUNS}; the pilot's: {PILOT_RUNS})")
    report = commands.add_parser("report", help="docs/RESULTS.md from results/fair30/")
    report.add_argument("--out", default="docs/RESULTS.md")
    args = parser.parse_args(argv)
    if args.command == "plan":
        for arm in ARMS:
            one_spec = spec(arm, "setting1", 0)
            print(f"{arm}: --algo {one_spec.algo} --params {json.dumps(one_spec.params)}")
    elif args.command == "keep":
        print("\n".join(str(path) for path in kept_paths(args.runs)))
    elif args.command == "run":
        try:
            print(f"collected: {run(args.arm, args.setting, args.seed, args.progress, args.budget)}")
        except TrainingInterrupted as interrupted:  # Ctrl-C or SIGTERM: the checkpoint is saved; the same command resumes
            print(f"fair_study run: {interrupted}", file=sys.stderr)
            return 128 + interrupted.signum
    else:
        common = evaluation_name(COMMON_PERSON, EPISODES, FIRST_SEED, False)
        text = results.report(RESULTS / STUDY, common=common)
        findings = RESULTS / STUDY / "FINDINGS.md"  # written by hand from the tables: what they show and why
        notes = findings.read_text() + "\n" if findings.is_file() else ""
        write_atomically(args.out, HEADER + notes + progress() + "\n\n" + text)
        print(f"written: {args.out}")


def progress() -> str:
    """Per arm and setting: the seeds collected under results/fair30/ and those still training in studies/fair30/."""
    rows = []
    for arm in ARMS:
        for setting in sorted(PREFERENCE_SETTINGS):
            done = sorted(int(p.parent.name.removeprefix("seed")) for p in
                          (RESULTS / STUDY).glob(f"{arm}/*/{setting}/seed*/summary.json"))
            training = []
            for run_json in sorted(RUNS.glob(f"{arm}/*/{setting}/seed*/run.json")):
                seed = int(run_json.parent.name.removeprefix("seed"))
                if seed not in done:
                    steps = trained_steps(run_json.parent)
                    training.append(f"{seed} ({steps // 1000}k)")
            if done or training:
                rows.append([arm, setting, ", ".join(map(str, done)) or "–", ", ".join(training) or "–"])
    return "### Progress\n\n" + markdown_table(["arm", "setting", f"seeds done ({BUDGET // 1000}k steps, collected)",
                                                  "seeds training (steps)"], rows)


HEADER = """# Results: does serving the inferred preference pay? (FeedingSawyer)

Generated by `python benchmarks/fair_study.py report` from the files under `results/fair30/` alone (each run's
config, evaluations with every episode, training curve and summary); edit the study there, not here. The study's
design, the arms and their commands are in `benchmarks/fair_study.py`; what is done and what is pending, in
`studies/README.md`.

"""

if __name__ == "__main__":
    sys.exit(main())
