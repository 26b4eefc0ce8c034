"""How fast and how well does the utility module infer a known preference direction?

``python benchmarks/utility_inference.py`` draws synthetic Boltzmann-rational episodes
(:func:`~sb3_humanaware.humanaware_ppo.utility.evidence.synthetic_demonstrations`: 200 demonstrations chosen from 500 candidate
episodes with a task return and five features, β = 5, per-feature scales of the envs' order) for each named setting and several seeds, runs one
posterior update with the default sampler (40 chains, 300 burn-in, thin 10, 2000 samples, float32 likelihood), and prints
cos(ŵ, w_true) and the wall time of the resample.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from humanaware_envs.preferences import PREFERENCE_SETTINGS

from sb3_humanaware.humanaware_ppo.utility.evidence import synthetic_demonstrations
from sb3_humanaware.humanaware_ppo.utility.posterior import PreferencePosterior

SCALES = np.array([1.0, 20.0, 5.0, 10.0, 2.0, 1.0])  # task return (nearly the same in every candidate), then the features
RATIONALITY = 5.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args()
    print("| setting | cos(ŵ, w_true) mean (min) | resample seconds mean (max) |")
    print("|---|---|---|")
    for name, weights in PREFERENCE_SETTINGS.items():
        weights = np.asarray(weights)
        cosines, seconds = [], []
        for seed in range(args.seeds):
            demonstrations, alternatives = synthetic_demonstrations(weights, SCALES, 200, 500, RATIONALITY, np.random.default_rng(seed))
            posterior = PreferencePosterior(5, rationality=RATIONALITY, merge_ratio=0.0, seed=seed)
            start = time.perf_counter()
            posterior.update(demonstrations, alternatives)
            seconds.append(time.perf_counter() - start)
            cosines.append(float(posterior.raw_direction() @ weights / np.linalg.norm(weights)))
        print(f"| {name} | {np.mean(cosines):.3f} ({np.min(cosines):.3f}) | {np.mean(seconds):.2f} ({np.max(seconds):.2f}) |")


if __name__ == "__main__":
    main()
