"""Preference inference on the real env, with a trained robot and its co-trained person, against the prior.

``python benchmarks/utility_real_env.py --model runs/hap/robot.zip --setting setting1 --episodes 30``

Loads a HumanAwarePPO zip (the robot and the person trained with it), runs ``--episodes`` episodes of the
two as in training (sampled actions, each from its own seed) and estimates the posterior once (γ = 0, the
model's β and prior) from these demonstrations with each kind of alternatives of
:class:`~sb3_humanaware.humanaware_ppo.utility.update.UtilityUpdate`:

- ``replay``: each episode replayed from its seed with the same robot actions and a person who holds still;
- ``counterfactual``: as many new episodes of the robot (other seeds) with a person who holds still.

It prints the mean paired difference per record entry (what the person's motion changed, ± its standard
error), then per kind cos(ŵ, w_true) beside the cos of the prior's mean under the same feature scales, the
estimate without any evidence. Inference has added something only where the first beats the second.
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch as th

from sb3_humanaware import HumanAwarePPO, HumanInTheLoop
from sb3_humanaware.experiments.evaluation import model_human
from sb3_humanaware.humanaware_ppo.utility.evidence import episode_record, replay_record
from sb3_humanaware.humanaware_ppo.utility.posterior import PreferencePosterior


def cosine(estimate: np.ndarray, true: np.ndarray) -> float:
    norm = np.linalg.norm(estimate) * np.linalg.norm(true)
    return float(estimate @ true / norm) if norm > 0 else 0.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", required=True, help="a HumanAwarePPO zip with its co-trained person")
    parser.add_argument("--env", default="humanaware/FeedingSawyer-v0")
    parser.add_argument("--setting", default="setting1", help="the person's true preferences (as in training)")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)
    model = HumanAwarePPO.load(args.model, device="cpu")
    person = model_human(model)
    if person is None:
        raise SystemExit(f"{args.model} holds no co-trained person")
    history = model.policy.features_extractor.layout.history_length

    def make(human) -> HumanInTheLoop:
        return HumanInTheLoop(gym.make(args.env, preference=args.setting), human=human, history_length=history)

    with_person, still = make(person), make("still")
    true_weights = with_person.unwrapped.true_preference_weights()
    rng = np.random.default_rng(args.seed)
    start = time.perf_counter()
    demonstrations, replays, counterfactuals = [], [], []
    for seed in rng.integers(2**31, size=(args.episodes, 2)):
        record, actions = episode_record(with_person, model, int(seed[0]))
        demonstrations.append(record)
        replays.append(replay_record(still, int(seed[0]), actions))
        counterfactuals.append(episode_record(still, model, int(seed[1]))[0])
    demonstrations, replays, counterfactuals = map(np.asarray, (demonstrations, replays, counterfactuals))
    print(f"{3 * args.episodes} episodes in {time.perf_counter() - start:.0f} s; true weights {true_weights}")
    names = ("task_return", *with_person.feature_names)
    change = demonstrations - replays
    for name, mean, error in zip(names, change.mean(0), change.std(0, ddof=1) / np.sqrt(len(change))):
        print(f"  person's motion changed {name:18s} by {mean:+9.2f} ± {error:.2f} per episode")
    print("| alternatives | cos(ŵ, w_true) | cos(prior mean, w_true) | ŵ (unit, raw features) |")
    print("|---|---|---|---|")
    for kind, alternatives in (("replay", replays[:, None]), ("counterfactual", counterfactuals)):
        posterior = PreferencePosterior(len(true_weights), rationality=model.utility_settings.rationality,
                                        merge_ratio=0.0, prior=model.utility_settings.prior, seed=args.seed)
        posterior.update(demonstrations, alternatives)
        estimate = posterior.raw_direction()
        prior = posterior.raw_direction(posterior.prior_direction())
        print(f"| {kind} | {cosine(estimate, true_weights):+.3f} | {cosine(prior, true_weights):+.3f} | "
              f"{np.round(estimate, 3).tolist()} |")


if __name__ == "__main__":
    main()
