"""The predictor against its two baselines on held-out whole episodes, early in a FeedingSawyer run.

``python benchmarks/anticipation_yardstick.py --steps 16000 --out /tmp/antic``

HumanAwarePPO with its defaults except that the predictor (and the posterior) update after every rollout
(``anticipation_kwargs={"interval": 1}``), so each 4000-step rollout gives one training round. Prints, per round, the
held-out error (whole episodes held out) of the predictor, of constant velocity and of hold-last-frame (rad²).
"""
from __future__ import annotations

import argparse
import csv
import time

import torch as th
from stable_baselines3.common.logger import configure

from sb3_humanaware import HumanAwarePPO

KEYS = ("time/total_timesteps", "anticipation/val_mse", "anticipation/val_mse_constant_velocity",
        "anticipation/val_mse_hold_last_frame", "anticipation/windows")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=16_000)
    parser.add_argument("--setting", default="setting1")
    parser.add_argument("--out", required=True, help="folder for the run's progress.csv")
    args = parser.parse_args()
    th.set_num_threads(1)
    start, cpu = time.perf_counter(), time.process_time()
    model = HumanAwarePPO("MlpPolicy", "humanaware/FeedingSawyer-v0", env_kwargs={"preference": args.setting},
                          anticipation_kwargs={"interval": 1}, utility_kwargs={"interval": 1}, seed=0)
    model.set_logger(configure(args.out, ["csv"]))
    model.learn(args.steps)
    with open(f"{args.out}/progress.csv") as handle:
        rows = [row for row in csv.DictReader(handle) if row.get("anticipation/val_mse")]
    print("| steps | predictor | constant velocity | hold last frame | windows |")
    print("|---|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(f"{float(row[key]):.4g}" for key in KEYS) + " |")
    print(f"wall {time.perf_counter() - start:.0f} s, CPU {time.process_time() - cpu:.0f} s")


if __name__ == "__main__":
    main()
