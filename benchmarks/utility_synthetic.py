"""Preference inference on synthetic choices made *outside* the posterior's model family.

``python benchmarks/utility_synthetic.py --seeds 5 --random-directions 5``

The generator (:func:`outside_family_choices`) is unlike :func:`~sb3_humanaware.humanaware_ppo.utility.evidence.synthetic_demonstrations`:

- raw units: a task return of spread ~50 and five features of very unequal spreads (speeds ~20, Newtons ~95
  and ~30, counts ~3, particle speeds ~1), no standardisation;
- correlated features: the magnitudes are softplus of correlated Gaussians (force with high force, hit with
  particle velocity) and the task return rises with the food's speed and falls with the hits;
- the chooser is not Boltzmann: it picks the best of 8 candidate episodes by its true utility R + w·Φ plus
  Gaussian (probit) noise whose spread is ``noise`` × the spread of the 8 utilities: 0.05 (near-argmax) or
  1.0 (noisy);
- evidence arrives in 10 updates of 10 episodes (each chosen episode against its 7 alternatives).

True weights: the five named settings and random non-negative directions (w_i = |z_i| · s_R / s_i). It prints,
per posterior configuration, the median and quartiles of cos(ŵ, w_true) after the last update and the median
after each update; the last line is ``cos=<median>`` of the defaults.
"""
from __future__ import annotations

import argparse
import resource
import time

import numpy as np
from humanaware_envs.preferences import PREFERENCE_SETTINGS

from sb3_humanaware.humanaware_ppo.utility.posterior import PreferencePosterior

#: Raw spreads: task return, then velocity, force on non-target, high forces, particle hits, particle velocity.
RAW_SPREADS = np.array([50.0, 20.0, 95.0, 30.0, 3.0, 1.0])
CANDIDATES = 8
CHOOSERS = {"near-argmax": 0.05, "noisy": 1.0}
#: Posterior configurations: the defaults, and per-round posteriors mixed with γ = 0.3, β fixed at 1.
CONFIGURATIONS = {
    "defaults (power, γ=1, β inferred)": {},
    "mixture, γ=0.3, β=1": {"merge": "mixture", "merge_ratio": 0.3, "rationality": 1.0},
}


def candidate_episodes(n: int, rng: np.random.Generator) -> np.ndarray:
    """``(n, 6)`` raw records [R, Φ]: correlated, non-Gaussian, in raw units (Φ ≤ 0)."""
    correlation = np.eye(5)
    correlation[1, 2] = correlation[2, 1] = 0.7  # force on non-target and high forces
    correlation[3, 4] = correlation[4, 3] = 0.6  # particle hits and particle velocity
    correlation[0, 1] = correlation[1, 0] = 0.4  # speed and force
    z = rng.standard_normal((n, 5)) @ np.linalg.cholesky(correlation).T
    magnitudes = np.log1p(np.exp(1.5 * z)) / 1.5  # softplus: skewed, ≥ 0
    features = -RAW_SPREADS[1:] * magnitudes
    task = RAW_SPREADS[0] * (0.5 * z[:, 4] - 0.3 * z[:, 3] + 0.8 * rng.standard_normal(n))
    return np.column_stack([task, features])


def outside_family_choices(weights: np.ndarray, noise: float, n_choices: int, rng: np.random.Generator
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Each choice: the best of ``CANDIDATES`` episodes by R + w·Φ + probit noise (``noise`` × the utilities' spread).

    :return: chosen ``(n_choices, 6)`` and their alternatives ``(n_choices, CANDIDATES − 1, 6)``.
    """
    chosen, alternatives = [], []
    for _ in range(n_choices):
        episodes = candidate_episodes(CANDIDATES, rng)
        utility = episodes[:, 0] + episodes[:, 1:] @ weights
        pick = int(np.argmax(utility + noise * utility.std() * rng.standard_normal(CANDIDATES)))
        chosen.append(episodes[pick])
        alternatives.append(np.delete(episodes, pick, axis=0))
    return np.array(chosen), np.array(alternatives)


def true_weight_sets(n_random: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The named settings and ``n_random`` random non-negative directions (in per-spread units)."""
    sets = {name: np.asarray(weights, dtype=np.float64) for name, weights in PREFERENCE_SETTINGS.items()}
    for i in range(n_random):
        sets[f"random{i}"] = np.abs(rng.standard_normal(5)) * RAW_SPREADS[0] / RAW_SPREADS[1:]
    return sets


def cosine(estimate: np.ndarray, true: np.ndarray) -> float:
    norm = np.linalg.norm(estimate) * np.linalg.norm(true)
    return float(estimate @ true / norm) if norm > 0 else 0.0


def run(weights: np.ndarray, noise: float, seed: int, updates: int = 10, per_update: int = 10,
        **posterior_kwargs) -> list[float]:
    """cos(ŵ, w_true) after each of ``updates`` updates of ``per_update`` choices."""
    rng = np.random.default_rng(seed)
    posterior = PreferencePosterior(5, seed=seed, **posterior_kwargs)
    cosines = []
    for _ in range(updates):
        chosen, alternatives = outside_family_choices(weights, noise, per_update, rng)
        posterior.update(chosen, alternatives)
        cosines.append(cosine(posterior.raw_direction(), weights))
    return cosines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=5, help="seeds per (weights, chooser)")
    parser.add_argument("--random-directions", type=int, default=5)
    parser.add_argument("--updates", type=int, default=10)
    parser.add_argument("--per-update", type=int, default=10)
    args = parser.parse_args()
    weight_sets = true_weight_sets(args.random_directions, np.random.default_rng(12345))
    start, cpu = time.perf_counter(), time.process_time()
    medians = {}
    for label, kwargs in CONFIGURATIONS.items():
        print(f"## {label}")
        print("| weights | chooser | median cos after each update | final cos median (min) |")
        print("|---|---|---|---|")
        finals = []
        for name, weights in weight_sets.items():
            for chooser, noise in CHOOSERS.items():
                curves = np.array([run(weights, noise, seed, args.updates, args.per_update, **kwargs)
                                   for seed in range(args.seeds)])
                finals.extend(curves[:, -1])
                curve = " ".join(f"{c:.2f}" for c in np.median(curves, axis=0))
                print(f"| {name} | {chooser} | {curve} | {np.median(curves[:, -1]):.3f} ({curves[:, -1].min():.3f}) |")
        quartiles = np.percentile(finals, [25, 50, 75])
        medians[label] = quartiles[1]
        print(f"all: median {quartiles[1]:.3f}, quartiles {quartiles[0]:.3f} – {quartiles[2]:.3f}, n = {len(finals)}\n")
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(f"wall {time.perf_counter() - start:.0f} s, CPU {time.process_time() - cpu + children.ru_utime:.0f} s")
    print(f"cos={medians[next(iter(CONFIGURATIONS))]:.3f}")


if __name__ == "__main__":
    main()
