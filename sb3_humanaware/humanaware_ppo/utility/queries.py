"""Active preference queries: which pair of episodes to show the person, and adding the answers as evidence.

The person is shown two episodes and says which it prefers; only that bit comes back (the simulated person,
:class:`~sb3_humanaware.common.oracle.PreferenceOracle`, answers from its own return). A pair is chosen by its
mutual information with (v, β) under the current samples (APReL's / Bıyık et al.'s "easy questions"
criterion) or at random, as a baseline.
"""
from __future__ import annotations

import numpy as np

from sb3_humanaware.common.oracle import PreferenceOracle
from sb3_humanaware.humanaware_ppo.settings import QUERY_SELECTIONS
from sb3_humanaware.humanaware_ppo.utility.posterior import PreferencePosterior
from sb3_humanaware.humanaware_ppo.utility.sampler import EVIDENCE_KINDS, REFRESH_SAMPLER


def query_information(posterior: PreferencePosterior, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Mutual information (bits) between the person's answer to "``first`` or ``second``?" and (v, β), over the
    posterior's samples: H(p̄) − mean_m H(p_m).

    :param first: ``(P, n + 1)`` raw records; :param second: the same shape.
    """
    difference = posterior.scaled(np.asarray(first)) - posterior.scaled(np.asarray(second))  # (P, n + 1)
    thetas = np.exp(posterior.log_rationality[:, EVIDENCE_KINDS.index("answer")])[:, None] * posterior.samples
    p = 1.0 / (1.0 + np.exp(-np.clip(difference @ thetas.T, -50, 50)))  # (P, M)
    return _entropy(p.mean(axis=1)) - _entropy(p).mean(axis=1)


def _entropy(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 1e-12, 1 - 1e-12)
    return -(p * np.log2(p) + (1 - p) * np.log2(1 - p))


def ask_queries(
    posterior: PreferencePosterior,
    candidates: np.ndarray,
    oracle: PreferenceOracle,
    n_queries: int,
    selection: str = "information",
    rng: np.random.Generator | None = None,
    asked: set[tuple[int, int]] | None = None,
) -> int:
    """Ask the person up to ``n_queries`` pairwise questions about ``candidates`` and add each answer as evidence.

    Each query is the pair of candidate episodes with the most mutual information about (v, β) under the current
    samples (``selection="information"``) or a random pair (``"random"``); after each answer the posterior is
    refreshed (:data:`REFRESH_SAMPLER`, warm-started). Only the answer (a bit) comes back from ``oracle``.

    :param candidates: ``(N, n + 1)`` raw episode records.
    :param asked: pairs (indices into ``candidates``) not to ask again; updated in place.
    :return: the number of queries asked.
    """
    if selection not in QUERY_SELECTIONS:
        raise ValueError(f"unknown query selection {selection!r}; valid: {list(QUERY_SELECTIONS)}")
    candidates = posterior.check_records(candidates)
    rng = rng if rng is not None else posterior.rng
    asked = asked if asked is not None else set()
    first, second = np.triu_indices(len(candidates), k=1)
    differs = np.any(candidates[first] != candidates[second], axis=1)
    first, second = first[differs], second[differs]
    posterior.fit_scales(candidates)
    n_asked = 0
    for _ in range(n_queries):
        open_ = np.array([(i, j) not in asked for i, j in zip(first, second)], dtype=bool)
        if not open_.any():
            break
        if selection == "random":
            pick = rng.choice(np.flatnonzero(open_))
        else:
            if not posterior.has_estimate:
                posterior.resample(REFRESH_SAMPLER)
            score = np.where(open_, query_information(posterior, candidates[first], candidates[second]), -np.inf)
            best = np.flatnonzero(score == score.max())
            pick = rng.choice(best)
        i, j = int(first[pick]), int(second[pick])
        asked.add((i, j))
        prefers_first = oracle.answer(candidates[i], candidates[j])
        chosen, other = (i, j) if prefers_first else (j, i)
        posterior.add(candidates[chosen][None], candidates[other][None, None], kind="answer")
        n_asked += 1
        if selection == "information" and n_asked < n_queries:
            posterior.resample(REFRESH_SAMPLER, warm=True)
    return n_asked
