"""The fair results study on FeedingSawyer (issue 30): its arms, its stages, and one command per run.

``python benchmarks/fair_study.py plan`` prints every arm's training parameters and the stages.
``python benchmarks/fair_study.py run ARM --setting S --seed K`` trains the run (or resumes it from its latest
checkpoint: the same command), evaluates it on the study's starts twice (its co-trained person: ``eval.json``;
one common scripted person: ``eval-scripted-...``) and collects it into ``results/fair30/``.
``python benchmarks/fair_study.py next [--count N]`` prints the commands of the next runs of the plan (paused ones
first); ``keep`` lists what to commit of the runs in progress (studies/README.md); ``report`` writes
``docs/RESULTS.md`` from ``results/fair30/`` alone (its ``FINDINGS.md``, written by hand from the tables, first).

Every arm has the shipped preset's PPO settings and budget, one env per run (``n_envs: 1, n_steps: 4000``: the
same 4000-step rollouts as the preset's two workers, so that two runs share the two cores) and the same
evaluation starts. The budget is 1M steps, chosen by the budget pilot (300k against 1M on one seed, its rule fixed
in ``results/fair30/FINDINGS.md`` before its 1M runs ended). A 1M run of PPO or co-opt on FeedingSawyer costs
about 4.5 CPU-hours (about 62 env steps per CPU-second with the person co-trained, two runs side by side; a 300k
run 1.3). Runs live in ``studies/fair30/`` while they train, the pilot's 300k runs in ``studies/pilot30/``.
"""
from __future__ import annotations

import sys

from sb3_humanaware.experiments.results import settings_with_headroom
from sb3_humanaware.experiments.study import Stage, Study

ENV = "humanaware/FeedingSawyer-v0"
BUDGET = 1_000_000
HEADROOM = ("ppo", "ppo_coopt")
#: label -> (algorithm, parameters beside the shared ones). Labels are the run's --name (the algorithm's key for
#: the two baselines, so that their folders are the CLI's).
ARMS = {
    "ppo": ("ppo", {}),  # misaligned: the task reward only
    "ppo_coopt": ("ppo_coopt", {}),  # the oracle: the person's own reward (it reads the true weights)
    "humanaware_ppo-replay": ("humanaware_ppo", {"utility_kwargs": {"feedback": "replay"}}),  # the paper's method
    # ours (feedback: both): demonstrations and answers, 10 per posterior update (every 20k steps) up to 200 in the
    # run (all 200 by 400k steps); queries_only asks as many, without anticipation or replays
    "humanaware_ppo": ("humanaware_ppo", {}),
    "queries_only": ("humanaware_ppo", {"anticipation": False, "utility_kwargs": {"feedback": "queries"}}),
    "humanaware_ppo-no_utility": ("humanaware_ppo", {"utility": False}),  # Table 4
    "humanaware_ppo-no_anticipation": ("humanaware_ppo", {"anticipation": False}),  # Table 4
    "td3": ("td3", {}),  # Table 1's other rows, 2 seeds
    "maddpg": ("maddpg", {}),
}
OURS = tuple(arm for arm in ARMS if arm not in ("td3", "maddpg"))
HEADROOM_SEEDS, ENOUGH_HEADROOM = (0, 1, 2), 5.0
#: The rule fixed before the headroom stage's data (results/fair30/FINDINGS.md, 2026-12-21 13:30 UTC): a setting is
#: confirmatory if co-opt − PPO, its mean over the headroom stage's 3 seeds, is at least 5. Read from the collected
#: results, so that the plan goes on by itself once they are in.
CONFIRMATORY = settings_with_headroom("results/fair30", ENV, HEADROOM_SEEDS, ENOUGH_HEADROOM)

STUDY = Study(
    name="fair30", pilot="pilot30", arms=ARMS, budgets={ENV: BUDGET},
    shared={"n_envs": 1, "n_steps": 4000}, own_only=frozenset({"td3", "maddpg"}),
    episodes=200, first_seed=2000, common_person="scripted",
    stages=(
        Stage("pilot", HEADROOM, (ENV,), ("setting1", "setting2"), (0,), budget=300_000,
              why="300k, the budget first planned, against 1M on seed 0: at 300k co-opt − PPO was −0.4 ± 3.6 on "
                  "setting1, at 1M +6.4 ± 2.8, so the study trains 1M (results/fair30/FINDINGS.md)"),
        Stage("method pilot", ("humanaware_ppo", "humanaware_ppo-replay"), (ENV,), ("setting1",), (0,),
              why="the issue's two targets on the one headroom measured (setting1, seed 0: +6.4 ± 2.8), before "
                  "36 CPU-hours of headroom seeds: a method that misses them is found 7 sessions sooner; the "
                  "runs are the confirmatory stage's seed 0 should setting1 keep its headroom over 3 seeds"),
        Stage("headroom", HEADROOM, (ENV,), ("setting1", "setting2"), HEADROOM_SEEDS,
              why="co-opt − PPO with 3 seeds where the stakes are large (PPO's weighted penalties −22.5 on "
                  "setting1, −21.6 to −30.5 on setting2)"),
        Stage("headroom, small stakes", HEADROOM, (ENV,), ("setting0", "setting3", "setting4"), (0,),
              why="one seed each: PPO's weighted penalties (−3.6, −0.4, −1.1) bound the headroom below 5 already "
                  "(co-opt can win back at most PPO's penalties plus the task reward PPO leaves)"),
        Stage("confirmatory", OURS, (ENV,), tuple(CONFIRMATORY), (0, 1, 2, 3, 4),
              why="every arm, 5 seeds, on the settings whose headroom over the headroom stage's 3 seeds is at "
                  "least 5 (" + (", ".join(f"{s}: {h:+.1f}" for s, h in CONFIRMATORY.items()) or
                                 "none yet: read from results/fair30 once both arms have the 3 seeds") + ")"),
        Stage("Table 1's other rows", ("td3", "maddpg"), (ENV,), tuple(CONFIRMATORY), (0, 1),
              why="2 seeds each on the confirmatory settings, each in one go (TD3's checkpoints hold no replay "
                  "buffer; MADDPG has none)"),
    ),
)

HEADER = """# Results: does serving the inferred preference pay? (FeedingSawyer)

Generated by `python benchmarks/fair_study.py report` from the files under `results/fair30/` alone (each run's
config, evaluations with every episode, training curve and summary); edit the study there, not here. The study's
design, the arms and their commands are in `benchmarks/fair_study.py`; what is done and what is pending, below
and in `studies/README.md`.

"""

if __name__ == "__main__":
    sys.exit(STUDY.main(description=__doc__, header=HEADER))
